"""The face: a README a newcomer reads, whose results table is the one generated from results/, and whose links hold."""

import re

from tests.test_train import ROOT

README = ROOT / "README.md"


def _results_module():
    from formation.reference import results

    return results


def test_the_readme_table_is_the_one_generated_from_results():
    results = _results_module()
    text = README.read_text()
    block = text.split(results.BEGIN, 1)[1].split(results.END, 1)[0].strip()
    assert block == results.table(results.load_results(ROOT / "results"), "README"), (
        "README's results table differs from results/: run `python experiments/results.py render`"
    )


def test_the_readme_is_short_and_its_links_hold():
    text = README.read_text()
    assert len(text.splitlines()) < 300
    targets = [t.split("#")[0] for t in re.findall(r"\]\(([^)\s]+)\)", text) if not t.startswith(("http", "#"))]
    missing = [t for t in targets if not (ROOT / t).exists()]
    assert targets and not missing, missing


def test_every_note_opens_with_its_summary():
    for note in (ROOT / "docs" / "notes").glob("*.md"):
        if note.name == "index.md":
            continue
        lines = note.read_text().splitlines()
        assert lines[0].startswith("# ") and lines[1] == "" and lines[2] and not lines[2].startswith("#"), note.name


def test_every_evidence_table_is_headed_by_its_command_and_commit():
    """A note's tables (``docs/notes/<note>/*.md``, ``docs/data/*.md``) outlive the run folders they were built from:
    each opens with the command that wrote it and a commit, and each picture or table is named by a page."""
    tables = sorted([*(ROOT / "docs" / "notes").glob("*/*.md"), *(ROOT / "docs" / "data").glob("*.md")])
    unheaded = [t.relative_to(ROOT) for t in tables if not re.match(r"Written by `python .+`.*commit `[0-9a-f]{7,}", t.read_text())]
    assert len(tables) > 40 and not unheaded, unheaded
    pages = "".join(p.read_text() for p in [README, *(ROOT / "docs").glob("*.md"), *(ROOT / "docs" / "notes").glob("*.md")])
    evidence = [*tables, *(ROOT / "docs" / "notes").glob("*/*.png"), *(ROOT / "docs" / "notes").glob("*/*.csv")]
    orphans = [e.relative_to(ROOT) for e in evidence if e.name not in pages]
    assert not orphans, f"named by no page: {orphans}"


def test_every_list_on_the_pages_starts_after_a_blank_line():
    """Python-Markdown joins a list to the paragraph above it unless a blank line parts them: the items would
    render as one paragraph with literal ``*`` and ``-``."""
    item = re.compile(r"^\s*(\* |- |\d+\. )")
    for page in (ROOT / "docs").rglob("*.md"):
        lines, fence = page.read_text().splitlines(), False
        for i, line in enumerate(lines):
            fence ^= line.startswith("```")
            if fence or i == 0 or not item.match(line):
                continue
            above = lines[i - 1]
            starts_a_list = not item.match(above) and not above.startswith(("  ", "|", "#", "<"))
            assert not (above.strip() and starts_a_list and not line.startswith(" ")), f"{page.relative_to(ROOT)}:{i + 1}: {line[:60]}"


def test_code_blocks_on_the_user_pages_wrap_instead_of_scrolling(tmp_path):
    """The site as a browser shows it (Debian's Chromium, 1280 px): no code block is wider than its box."""
    import shutil
    import subprocess
    import sys

    import pytest

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("Chromium is installed by `make test` (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    subprocess.run([sys.executable, "-m", "mkdocs", "build", "--quiet", "--site-dir", str(tmp_path)], cwd=ROOT, check=True)
    pages = ["getting-started", "training", "evaluation", "generalist"]
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        wide = {}
        for name in pages:
            page.goto((tmp_path / name / "index.html").as_uri())
            blocks = page.evaluate("() => [...document.querySelectorAll('pre > code')].map(c => c.scrollWidth > c.clientWidth + 1)")
            assert blocks, name  # the page has code blocks to check
            wide[name] = sum(blocks)
        browser.close()
    assert not any(wide.values()), wide
