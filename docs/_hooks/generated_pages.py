"""MkDocs hook: the pages that are generated, never written by hand (the configuration reference, the
catalogue, the shipped policies' cards, the results page, the changelog), built from the code and the files they describe."""

import re
from pathlib import Path

from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[2]


def _results_page() -> str:
    from formation.reference.results import load_results, results_page

    return results_page(load_results(ROOT / "results"), links_from="docs")


def on_files(files, config):
    from formation.deploy.policies import policies_root, shipped_names
    from formation.reference import catalogue
    from formation.reference.config import markdown

    files.append(File.generated(config, "reference/config.md", content=markdown()))
    files.append(File.generated(config, "reference/catalogue.md", content=catalogue.markdown()))
    for name in shipped_names():  # each shipped policy's model card, as it lies beside the policy
        files.append(File.generated(config, f"policies/{name}.md", content=(policies_root() / name / "card.md").read_text()))
    files.append(File.generated(config, "results.md", content=_results_page()))
    files.append(File.generated(config, "changelog.md", content=(ROOT / "CHANGELOG.md").read_text()))
    return files


def on_page_markdown(markdown, page, config, files):
    """The evidence tables (under ``data/``, and each note's under ``notes/<note>/``) stay out of search (a search
    answers with the pages that explain them);
    the results page shows no table of contents (its table needs the width)."""
    if page.file.src_uri.startswith("data/") or page.file.src_uri.count("/") >= 2 and page.file.src_uri.startswith("notes/"):
        page.meta.setdefault("search", {})["exclude"] = True
    if page.file.src_uri == "results.md":  # its table's ten columns take the width of the table of contents
        page.meta["hide"] = ["toc"]
    return markdown


def on_post_build(config):
    """``404.html`` carries its stylesheets inline: a server returns it for any missing address, at any depth and
    under any sub-path, where the links MkDocs writes for it (``/assets/...``, from the site root) would not resolve."""
    site = Path(config["site_dir"])
    page = site / "404.html"
    if not page.is_file():
        return

    def inline(match):
        sheet = site / match.group(1).lstrip("/")
        return f"<style>{sheet.read_text()}</style>" if sheet.is_file() else match.group(0)

    text = re.sub(r'<link rel="stylesheet" href="([^"]+\.css)"\s*/?>', inline, page.read_text())
    page.write_text(text.replace('href="/."', 'href="./"'))
