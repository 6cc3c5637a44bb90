"""The documentation site as it is built: every page rendered right, the user pages free of the lab notebook, the
landing page's snippets running, as a newcomer copies them."""

import json
import re
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest

from tests.test_train import ROOT

#: outside these a page is a user page: notes are the lab notebook, data/ their evidence, the changelog a dated record
NOTEBOOK = ("notes", "data", "changelog")
#: pages whose provenance columns name commits: the results page and the shipped policies' cards
PROVENANCE = ("results", "policies")


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    subprocess.run([sys.executable, "-m", "mkdocs", "build", "--quiet", "--site-dir", str(out)], cwd=ROOT, check=True)
    return out


class _Page(HTMLParser):
    """A page's article: its paragraphs' text outside code, every table row's cells, and all its text."""

    def __init__(self):
        super().__init__()
        self.paragraphs, self.rows, self.text = [], [], []
        self._p = self._cell = self._row = None
        self._code = self._skip = 0

    def handle_starttag(self, tag, attrs):
        if tag in ("script", "style", "nav", "header", "footer"):
            self._skip += 1
        elif tag == "p":
            self._p = []
        elif tag in ("code", "pre"):
            self._code += 1
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("script", "style", "nav", "header", "footer"):
            self._skip -= 1
        elif tag == "p" and self._p is not None:
            self.paragraphs.append("".join(self._p))
            self._p = None
        elif tag in ("code", "pre"):
            self._code -= 1
        elif tag in ("td", "th") and self._row is not None:
            self._row.append("".join(self._cell))
        elif tag == "tr":
            self.rows.append(self._row)

    def handle_data(self, data):
        if self._skip:
            return
        self.text.append(data)
        if self._p is not None and not self._code:
            self._p.append(data)
        if self._cell is not None:
            self._cell.append(data)


def _pages(site: Path):
    for page in sorted(site.rglob("index.html")):
        name = page.parent.relative_to(site).as_posix()
        if name.startswith(("assets", "search")):
            continue
        parsed = _Page()
        parsed.feed(page.read_text())
        yield name, parsed


def test_no_page_shows_a_list_marker_inside_a_paragraph(site):
    """A list that Python-Markdown did not see as one (no blank line before it, a nested list indented by two)
    renders as one paragraph with literal ``*`` and ``-``."""
    marker = re.compile(r"^\s*([*-]|\d+\.)\s+\S")
    found = [f"{name}: {line.strip()[:70]}" for name, page in _pages(site) for p in page.paragraphs for line in p.splitlines() if marker.match(line)]
    assert not found, "\n".join(found)


def _letters(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]", "", text)


def test_every_configuration_key_renders_its_comment_whole(site):
    """Each row of the configuration reference shows its key's whole comment: a ``|`` or a ``<k>`` in it would
    end the cell early or vanish as a tag."""
    from formation.reference.config import reference_sections

    page = _Page()
    page.feed((site / "reference" / "config" / "index.html").read_text())
    shown = [row for row in page.rows if row and len(row) == 4 and row[0] != "key"]
    expected = [row for _, rows, _ in reference_sections() for row in rows]
    assert len(shown) == len(expected)
    for (key, _, _, comment), cells in zip(expected, shown):
        assert cells[0] == key
        assert _letters(cells[3]) == _letters(comment.replace("<br>", "")), key
    assert any("seed_<k>/" in cells[3] for cells in shown)  # a placeholder shown as written


NOTEBOOK_PATTERNS = {
    "a date": re.compile(r"\b20\d\d-\d\d-\d\d\b"),
    "an issue number": re.compile(r"\b[Ii]ssues? #?\d+"),
    "a machine path": re.compile(r"(?<![\w.])/(work|root|home|tmp|Users)/"),
    "host load": re.compile(r"host stole|busy host|beside other work|a busier host"),
    "a commit hash": re.compile(r"(?<![\w-])(?=[0-9a-f]*\d)(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}(?![\w-])"),
}


def test_the_user_pages_carry_no_lab_notebook(site):
    found = []
    for name, page in _pages(site):
        if name.startswith(NOTEBOOK):
            continue
        text = "".join(page.text)
        for what, pattern in NOTEBOOK_PATTERNS.items():
            if what == "a commit hash" and name.startswith(PROVENANCE):
                continue
            found += [f"{name}: {what}: {m.group(0)}" for m in pattern.finditer(text)]
    assert not found, "\n".join(found)


def test_the_evidence_tables_stay_out_of_search(site):
    """Search answers with pages, not with the bare tables the notes link to."""
    index = json.loads((site / "search" / "search_index.json").read_text())
    locations = {doc["location"].split("#")[0] for doc in index["docs"]}
    assert "generalist/" in locations and not any(loc.startswith("data/") for loc in locations)
    assert not any(loc.startswith("notes/") and loc.count("/") >= 3 for loc in locations)  # notes/<note>/<table>/


def _run_python(*args: str, timeout: int = 300) -> str:
    """``python args...`` from the repository root, as a newcomer runs a snippet; its stdout (a failure: its stderr)."""
    proc = subprocess.run(
        [sys.executable, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        env={"PATH": "", "OMP_NUM_THREADS": "1", "RL_WARNINGS": "False"},
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_the_landing_page_snippets_run_and_the_readme_has_them():
    """The docs home's Python snippets (the shipped policy flying a team; onnxruntime on a robot) are the README's,
    and each runs as a newcomer copies it, from the repository root."""
    blocks = _python_blocks((ROOT / "docs" / "index.md").read_text())
    readme = (ROOT / "README.md").read_text()
    assert len(blocks) == 2 and all(block in readme for block in blocks)
    outputs = [_run_python("-c", block) for block in blocks]
    flown = re.fullmatch(r"success (\d\.\d\d), contacts per episode (\d\.\d{3})\n", outputs[0])
    assert flown and float(flown.group(1)) >= 0.9, outputs[0]  # circle-30: 1.00 on 20 episodes (AMD EPYC)
    velocity = re.fullmatch(r"velocity command \[\s*(\S+)\s+(\S+)\s*\]\n", outputs[1])
    assert velocity and float(velocity.group(1)) > 0 and float(velocity.group(2)) > 0, outputs[1]  # towards the goal


def test_the_catalogue_lists_every_option_of_every_group_and_every_shipped_policy(site):
    from formation.deploy.policies import shipped_names
    from formation.reference.catalogue import CONF, GROUPS

    page = _Page()
    page.feed((site / "reference" / "catalogue" / "index.html").read_text())
    rows = {cells[0].removesuffix(" (default)"): cells[1] for cells in page.rows if cells and len(cells) == 2}
    options = [f"{group}={path.stem}" for group in GROUPS for path in (CONF / group).glob("*.yaml")]
    assert options and all(rows.get(option, "").endswith(".") for option in options), set(options) - set(rows)
    assert "formation=v (default)" in "".join(page.text) and "experiment=generalist (default)" not in "".join(page.text)
    for name in shipped_names():
        assert name in rows and (site / "policies" / name / "index.html").is_file()  # its card, a page of the site


_RUN_EACH = """
import sys, traceback
for path in sys.argv[1:]:
    try:
        exec(compile(open(path).read(), path, "exec"), {"__name__": "__main__"})
    except Exception:
        traceback.print_exc()
        sys.exit(f"the example in {path} failed")
"""


def test_every_api_page_opens_with_an_example_that_runs(tmp_path):
    """Each page of the API reference has a Python example, and each runs from the repository root (one process,
    a fresh namespace each)."""
    pages = sorted((ROOT / "docs" / "reference" / "api").glob("*.md"))
    examples = []
    for page in pages:
        if page.name == "index.md":
            continue
        blocks = _python_blocks(page.read_text())
        assert blocks, f"{page.name} has no example"
        examples.append(tmp_path / f"{page.stem}.py")
        examples[-1].write_text(blocks[0])
    _run_python("-c", _RUN_EACH, *map(str, examples), timeout=600)


def test_the_api_reference_covers_every_module_of_the_package():
    entries = [
        line.removeprefix("::: ").strip()
        for page in (ROOT / "docs" / "reference" / "api").glob("*.md")
        for line in page.read_text().splitlines()
        if line.startswith("::: ")
    ]
    files = [p.relative_to(ROOT).with_suffix("") for p in (ROOT / "formation").rglob("*.py") if not p.name.startswith("_")]
    modules = [".".join(f.parts) for f in files]
    missing = [m for m in modules if not any(e == m or e.startswith(m + ".") for e in entries)]  # the module or a class of it
    assert not missing, missing


def test_the_tables_of_the_user_pages_fit_a_1280_px_screen(site):
    """In Chromium at 1,280 px no table of a user page scrolls sideways (the notes' evidence may)."""
    import shutil

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("Chromium is installed by `make test` (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    wide = {}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        for name, _ in _pages(site):
            if name.startswith(NOTEBOOK) or name == ".":
                continue
            page.goto((site / name / "index.html").as_uri())
            over = page.evaluate(
                "() => [...document.querySelectorAll('article .md-typeset__scrollwrap')].filter(w => w.scrollWidth > w.clientWidth + 1).length"
            )
            if over:
                wide[name] = over
        browser.close()
    assert not wide, wide


def test_the_404_page_renders_styled_under_any_sub_path_and_nothing_is_fetched_from_the_internet(site):
    page = (site / "404.html").read_text()
    assert "<style>" in page and not re.search(r'<link rel="stylesheet" href="/', page)  # its styles inline
    for name in ("index.html", "404.html", "generalist/index.html"):
        text = (site / name).read_text()
        assert not re.search(r'<(link|script)[^>]+(href|src)="https?://', text), name  # no fonts or scripts from outside
