"""The shipped policies: each still scores its card, and evaluates from the command line with no override."""

import json

import pytest

from formation.deploy.policies import POLICIES, load_shipped, shipped_names
from tests.test_train import ROOT, run_evaluate

SHIPPED = shipped_names()


def test_the_generalist_ships():
    assert "generalist" in SHIPPED
    folder = POLICIES / "generalist"
    assert {"policy.pt", "actor.onnx", "card.md", "card.json"} <= {p.name for p in folder.iterdir()}
    assert sum(p.stat().st_size for p in folder.iterdir()) < 2_000_000  # the actor's weights only
    state = load_shipped("generalist")
    assert set(state) == {"actor", "config", "source"}  # nothing to resume with: no critic, optimizer or buffer
    assert state["config"]["env"]["slot_assignment"] == "swap"  # what it needs to reach its card, with no override


evaluate = run_evaluate


@pytest.mark.parametrize("name", SHIPPED)
def test_a_shipped_policy_still_scores_its_card(name, tmp_path):
    """The card's scenarios that it replays on 100 episodes (card.json, ``tested_on_100``), by the card's own
    command: a change of the task, the observation or the metrics that breaks the policy fails here. 2 points of
    margin: another CPU's rounding moves an episode or two."""
    card = json.loads((POLICIES / name / "card.json").read_text())
    overrides = {row["label"]: row["overrides"] for row in card["scenarios"]}  # the card's rows as it measured them
    for i, (label, success) in enumerate(card["tested_on_100"].items()):
        out = tmp_path / str(i)
        evaluate(f"policy={name}", *overrides[label].split(), f"episodes={card['tested_episodes']}", "eval.gif=false", f"hydra.run.dir={out}")
        measured = json.loads((out / name / "metrics.json").read_text())["summary"]["success"]["mean"]
        assert measured >= success - 0.02, f"{name} on {label}: {measured:.3f}, its card says {success:.3f}"


def test_evaluate_runs_a_shipped_policy_by_name(tmp_path):
    evaluate("policy=generalist", "formation=x", "formation.n_agents=5", "episodes=8", "eval.gif=false", f"hydra.run.dir={tmp_path}")
    metrics = json.loads((tmp_path / "generalist" / "metrics.json").read_text())
    assert metrics["config"]["formation"]["name"] == "x" and metrics["config"]["env"]["slot_assignment"] == "swap"
    assert (tmp_path / "generalist" / "report.html").is_file()
    proc = evaluate("policy=generalst", f"hydra.run.dir={tmp_path / 'typo'}", check=False)
    assert proc.returncode == 1 and proc.stderr.strip().splitlines()[-1] == (
        "error: eval.policy = 'generalst'; known: rl, classical, random and the shipped policies (policies/<name>/policy.pt): " + ", ".join(SHIPPED)
    )


def test_evaluating_a_shipped_checkpoint_writes_nothing_into_the_source_tree(tmp_path):
    before = {p.name for p in (POLICIES / "generalist").iterdir()}
    evaluate("checkpoint=policies/generalist/policy.pt", "episodes=4", "eval.gif=false", f"hydra.run.dir={tmp_path}")
    assert {p.name for p in (POLICIES / "generalist").iterdir()} == before  # no policies/generalist/eval/
    assert (tmp_path / "rl" / "metrics.json").is_file()  # under the evaluation's own output directory instead


@pytest.mark.parametrize("name", ["../../escape", "a/b", ".hidden", "..", ""])
def test_a_policy_name_is_a_plain_name(name, tmp_path):
    from formation.deploy.policies import main

    with pytest.raises(SystemExit) as stop:
        main([str(ROOT / "policies" / "generalist" / "policy.pt"), "--name", name])
    assert str(stop.value).startswith(f"error: policy name {name!r}: a plain folder name under policies/")
    assert not (ROOT / "escape").exists() and not (ROOT / "policies" / "a").exists()
