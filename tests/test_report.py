"""report.html in a real headless browser (Debian's Chromium through Playwright): it loads without console errors,
its player advances frames and plays any episode, and a screenshot shows the agents."""

import shutil
from collections import Counter

import pytest

from tests.test_train import TINY, compose_config

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """An evaluation of a tiny V-3 run, agent 2 non-cooperative, 12 episodes."""
    from formation.evaluation import evaluate_policy
    from formation.trainer import Trainer

    run = tmp_path_factory.mktemp("run")
    config = compose_config(TINY + ["logger=none", "run.total_frames=200", "eval.episodes=12", "env.noncooperative=[2]"])
    trainer = Trainer(config, run)
    trainer.train()
    out, _, _ = evaluate_policy(config, "rl", trainer.deployed.state_dict(), run / "eval" / "rl", label="tiny")
    return out / "report.html"


def test_the_report_is_one_self_contained_file(report):
    page = report.read_text()
    assert "<table>" in page and "success" in page and 'src="data:image/png;base64,' in page
    assert "http://" not in page and "https://" not in page  # nothing to fetch: it opens offline
    assert "(12 of 12 episodes playable)" not in page  # filled in by the page's script, not by hand


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is installed by `make test` (apt-get install chromium)")
def test_the_report_plays_in_a_headless_browser(report, tmp_path):
    from PIL import Image
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1100, "height": 1300})
        errors = []
        page.on("console", lambda message: errors.append(message.text) if message.type == "error" else None)
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.goto(report.as_uri())
        assert page.text_content("#playable") == "(12 of 12 episodes playable)"
        assert page.text_content("#frame").startswith("step 0 / ")
        page.click("#play")
        page.wait_for_function("document.getElementById('frame').textContent.split(' ')[1] >= 3")
        page.click("#play")  # pause
        page.fill("#episode", "7")
        page.dispatch_event("#episode", "change")
        assert page.input_value("#episode") == "7" and page.text_content("#frame").startswith("step 0 / ")
        page.locator("#step").fill("40")
        assert page.text_content("#frame").startswith("step 40 / ")
        page.locator("#player").screenshot(path=str(tmp_path / "player.png"))
        browser.close()
    assert errors == []
    raw = Image.open(tmp_path / "player.png").convert("RGB").tobytes()
    pixels = Counter(raw[i:i + 3] for i in range(0, len(raw), 3))
    blue, orange = pixels[bytes((0x1F, 0x77, 0xB4))], pixels[bytes((0xFF, 0x7F, 0x0E))]  # cooperative agents, the scripted one
    assert blue > 50 and orange > 20
