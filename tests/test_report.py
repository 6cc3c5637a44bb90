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
    from formation.evaluation.evaluate import evaluate_policy
    from formation.training.trainer import Trainer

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
    pixels = Counter(raw[i : i + 3] for i in range(0, len(raw), 3))
    blue, orange = pixels[bytes((0x1F, 0x77, 0xB4))], pixels[bytes((0xFF, 0x7F, 0x0E))]  # cooperative agents, the scripted one
    assert blue > 50 and orange > 20


@pytest.fixture(scope="module")
def classical_report(tmp_path_factory):
    """The classical controller on X-5, 12 episodes: it keeps distances only, so it flies the formation turned or
    mirrored, in an orientation of its own."""
    from formation.evaluation.evaluate import evaluate_policy

    config = compose_config(["formation=x", "formation.n_agents=5", "eval.episodes=12", "eval.gif=false"])
    out, _, summary = evaluate_policy(config, "classical", out_dir=tmp_path_factory.mktemp("classical") / "classical")
    assert 0 < summary["success"]["mean"] < 1  # episodes of both outcomes to list
    return out / "report.html"


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is installed by `make test` (apt-get install chromium)")
def test_the_player_lists_outcomes_and_draws_the_slots_the_controller_flies(classical_report):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 390, "height": 844})  # a phone
        errors = []
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.goto(classical_report.as_uri())
        outcomes = page.evaluate("() => [...document.querySelectorAll('#outcomes tbody tr')].map(r => r.children[1].textContent)")
        assert len(outcomes) == 12 and {"success", "failure"} <= set(outcomes)
        # the jump to the next failure lands on one, and says so
        page.click("#nextfail")
        current = int(page.input_value("#episode"))
        assert outcomes[current] == "failure" and page.text_content("#outcome").startswith("failure")
        # every successful episode ends with each cooperative agent inside the d_wp ring of the slot drawn for it
        for episode in [e for e, o in enumerate(outcomes) if o == "success"]:
            page.fill("#episode", str(episode))
            page.dispatch_event("#episode", "change")
            far = page.evaluate("""() => { const path = DATA.paths[episode], last = path[path.length - 1], slots = drawnSlots();
                return Math.max(...slots.map((s, i) => DATA.scripted[episode][i] ? 0 : Math.hypot(s[0] - last[i][0], s[1] - last[i][1]))); }""")
            assert far <= page.evaluate("() => DATA.d_wp"), (episode, far)
        # on a phone the page does not scroll sideways, and the canvas fits the screen
        assert page.evaluate("() => document.documentElement.scrollWidth") <= 390
        assert page.evaluate("() => document.getElementById('player').getBoundingClientRect().width") <= 390
        browser.close()
    assert errors == []


def test_an_episode_larger_than_the_players_budget_plays_every_few_steps_and_its_last():
    """A 1,000-agent episode is more numbers than the page embeds: the player gets every k-th step and the last one,
    each frame labelled with its step, instead of a page too large to open."""
    from formation.envs.native import make_env
    from formation.evaluation.report import episodes_for_player
    from formation.evaluation.rollout import run_episodes

    env = make_env(compose_config(["formation=v", "formation.n_agents=3", "env.max_steps=9"]), num_envs=2, seed=0)
    rollout = run_episodes(env, None, seed=0)
    whole = episodes_for_player(rollout, env.task)
    assert whole["playable"] == 2 and whole["stride"] == 1 and whole["steps"][0] == list(range(10))
    per_episode = 10 * 3 * 2  # (steps + 1) x agents x 2 coordinates
    strided = episodes_for_player(rollout, env.task, limit=per_episode // 3)
    assert strided["playable"] == 1 and strided["stride"] == 3 and strided["steps"] == [[0, 3, 6, 9]]
    assert strided["paths"][0] == [whole["paths"][0][t] for t in (0, 3, 6, 9)]
    odd = episodes_for_player(rollout, env.task, limit=per_episode // 4)  # stride 4: 0, 4, 8 and the last, 9
    assert odd["steps"] == [[0, 4, 8, 9]] and len(odd["paths"][0]) == 4
