"""MkDocs hook: the pages that are generated, never written by hand (the configuration reference, the results
page, the changelog), built from the code and the files they describe."""

import importlib.util
from pathlib import Path

from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[2]


def _results_page() -> str:
    spec = importlib.util.spec_from_file_location("results", ROOT / "experiments" / "results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.results_page(module.load_results(ROOT / "results"), links_from="docs")


def on_files(files, config):
    from formation.config_reference import markdown

    files.append(File.generated(config, "reference/config.md", content=markdown()))
    files.append(File.generated(config, "results.md", content=_results_page()))
    files.append(File.generated(config, "changelog.md", content=(ROOT / "CHANGELOG.md").read_text()))
    return files
