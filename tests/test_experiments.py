"""Every script of experiments/ runs on a tiny trained generalist: the reproduction and analysis tools keep
working as the code changes (smoke tests: they check that a script ends and prints its table, not its numbers)."""

import json
import runpy
import sys

import pytest

from tests.test_train import ROOT, TINY, compose_config

EXPERIMENTS = ROOT / "experiments"


@pytest.fixture(scope="module")
def generalist(tmp_path_factory):
    """A two-seed generalist (teams of 3-5) trained for 400 frames, with periodic checkpoints, csv logs and a
    classical evaluation of seed 0 (what comparison_table.py reads)."""
    from formation.evaluation.evaluate import evaluate
    from formation.training.trainer import Trainer

    run = tmp_path_factory.mktemp("generalist")
    config = compose_config(
        TINY
        + [
            "experiment=generalist",
            "formation.n_agents=5",
            "algo.batch_size=32",
            "run.time_limit_minutes=0",
            "run.total_frames=400",
            "run.seeds=2",
            "logger=csv",
            "run.checkpoint_every_frames=200",
        ]
    )
    Trainer(config, run).train()
    evaluate([f"run={run / 'seed_0'}", "policy=classical", "episodes=4", "eval.gif=false"])  # evaluate.py from Python
    return run


def run_script(name: str, *argv: str, monkeypatch, capsys) -> str:
    """``experiments/<name>.py argv...`` in this process (its folder importable, as when run as a script); its output."""
    monkeypatch.setattr(sys, "argv", [name, *argv])
    monkeypatch.syspath_prepend(str(EXPERIMENTS))
    monkeypatch.chdir(ROOT)
    runpy.run_path(str(EXPERIMENTS / f"{name}.py"), run_name="__main__")
    return capsys.readouterr().out


def test_every_script_has_a_smoke_test():
    tested = {
        "comparison_table",
        "contact_diagnosis",
        "dip_rate",
        "draw_formations",
        "fingerprint",
        "generalist_map",
        "generalist_scaling",
        "generalist_table",
        "holding_diagnosis",
        "model_card",
        "results",
        "scale_suite",
        "scenarios",
        "slot_oracle",
        "team_grid",
        "tune_classical",
    }
    assert {p.stem for p in EXPERIMENTS.glob("*.py")} == tested


def test_one_scenario_catalogue_serves_every_suite(monkeypatch):
    """Every suite names scenarios of the one catalogue, and the shipped card's rows are its card suite."""
    monkeypatch.syspath_prepend(str(EXPERIMENTS))
    from scenarios import CARD, GENERALIST_TABLE, SCALE_SUITES, SCENARIOS

    named = [label for _, label in CARD] + list(GENERALIST_TABLE.values()) + [label for labels in SCALE_SUITES.values() for label in labels]
    assert set(named) <= set(SCENARIOS)
    card = json.loads((ROOT / "policies" / "generalist" / "card.json").read_text())
    assert set(card["tested_on_100"]) <= {label for _, label in CARD}


def test_tables_of_a_run(generalist, monkeypatch, capsys):
    out = run_script("comparison_table", str(generalist / "seed_0"), monkeypatch=monkeypatch, capsys=capsys)
    assert "| mixed-5 | classical |" in out  # the run's own team: in-process, the command line's formation=v is not read
    out = run_script("dip_rate", f"tiny={generalist}/seed_*", monkeypatch=monkeypatch, capsys=capsys)
    assert "| tiny | 2 |" in out


def test_results_are_collected_from_run_folders_and_rendered(generalist, monkeypatch, capsys, tmp_path):
    results, readme = tmp_path / "results", tmp_path / "README.md"
    readme.write_text("# x\n<!-- results:begin -->\nstale\n<!-- results:end -->\nafter\n")
    run_script(
        "results",
        "collect",
        f"tiny run={generalist / 'seed_0'}",
        "--rl",
        "classical",
        "--page",
        "training.md",
        "--results",
        str(results),
        monkeypatch=monkeypatch,
        capsys=capsys,
    )
    record = next(results.glob("tiny_run/*.json"))
    run_script("results", "render", "--results", str(results), "--readme", str(readme), monkeypatch=monkeypatch, capsys=capsys)
    text = readme.read_text()
    assert "stale" not in text and "| [tiny run](docs/training.md) | mixed-5 | 1 |" in text and text.endswith("after\n")
    assert record.stat().st_size < 20_000  # small enough to commit


def test_diagnostics_of_a_checkpoint(generalist, monkeypatch, capsys):
    checkpoint = str(generalist / "seed_0" / "checkpoints" / "last.pt")
    team = "formation=v formation.n_agents=3"
    out = run_script(
        "holding_diagnosis", checkpoint, "--episodes", "4", "--team", team, "--per-slot", "--per-agent", monkeypatch=monkeypatch, capsys=capsys
    )
    assert "oscillating" in out
    out = run_script("contact_diagnosis", checkpoint, "--episodes", "4", "--team", team, monkeypatch=monkeypatch, capsys=capsys)
    assert out.strip()


def test_the_generalist_scripts(generalist, monkeypatch, capsys, tmp_path):
    out = run_script(
        "generalist_map",
        str(generalist),
        "--episodes",
        "2",
        "--shapes",
        "v",
        "circle",
        "--sizes",
        "3",
        "5",
        "15",
        "--out",
        str(tmp_path / "map.png"),
        monkeypatch=monkeypatch,
        capsys=capsys,
    )
    assert "| circle |" in out and (tmp_path / "map.png").is_file()
    out = run_script(
        "generalist_scaling",
        str(generalist),
        "--specialist",
        f"v3={generalist}",
        "--episodes",
        "2",
        "--out",
        str(tmp_path / "scaling.png"),
        "--table",
        str(tmp_path / "scaling.md"),
        monkeypatch=monkeypatch,
        capsys=capsys,
    )
    assert (tmp_path / "scaling.png").is_file() and "| v-3 | 5 |" in (tmp_path / "scaling.md").read_text()
    out = run_script("generalist_table", str(generalist), "--episodes", "2", "--only", "v3", monkeypatch=monkeypatch, capsys=capsys)
    assert "| v-3 |" in out


def test_the_scale_suite_evaluates_each_seed_of_a_run(generalist, monkeypatch, capsys, tmp_path):
    out = run_script(
        "scale_suite",
        "validation",
        "--run",
        str(generalist),
        "--episodes",
        "2",
        "--only",
        "x-13, agent 3 non-cooperative",
        "--out",
        str(tmp_path),
        monkeypatch=monkeypatch,
        capsys=capsys,
    )
    row = json.loads((tmp_path / "validation.json").read_text())["rows"]["x-13, agent 3 non-cooperative"]
    assert set(row) == {f"{generalist.name}/seed_0", f"{generalist.name}/seed_1"} and "| x-13, agent 3 non-cooperative |" in out
    assert all(r["infeasible"] == 0.0 for r in row.values()), row  # the centre goes to the intruder


def test_the_fingerprint_of_a_case_is_its_own_twice(monkeypatch, capsys, tmp_path):
    """Two fingerprints of the defaults, each trained in its own process, are the same; a changed one is not."""
    for name in ("a", "b"):
        run_script("fingerprint", "--cases", "default", "--out", str(tmp_path / f"{name}.json"), monkeypatch=monkeypatch, capsys=capsys)
    out = run_script("fingerprint", "--compare", str(tmp_path / "a.json"), str(tmp_path / "b.json"), monkeypatch=monkeypatch, capsys=capsys)
    assert out.strip() == "default: SAME"
    changed = json.loads((tmp_path / "b.json").read_text())
    changed["default"]["losses"][-1] += 1e-6
    (tmp_path / "b.json").write_text(json.dumps(changed))
    out = run_script("fingerprint", "--compare", str(tmp_path / "a.json"), str(tmp_path / "b.json"), monkeypatch=monkeypatch, capsys=capsys)
    assert out.strip() == "default: DIFF"


def test_scripts_without_a_run(monkeypatch, capsys, tmp_path):
    run_script("draw_formations", str(tmp_path / "formations.png"), monkeypatch=monkeypatch, capsys=capsys)
    assert (tmp_path / "formations.png").is_file()
    out = run_script(
        "slot_oracle", "--formation", "v", "--agents", "3", "--episodes", "4", "--max-steps", "20", monkeypatch=monkeypatch, capsys=capsys
    )
    assert out.strip()
    out = run_script("tune_classical", "v", "--episodes", "4", monkeypatch=monkeypatch, capsys=capsys)
    assert out.count("v: success") == 3


def test_the_team_grid_reports_what_its_runs_measured(generalist, monkeypatch, capsys, tmp_path):
    """A grid of one team whose run (the tiny generalist's two seeds) is trained and evaluated: train and evaluate
    skip it (no subprocess), report tables and draws it, beside a team whose row an earlier report wrote."""
    root = tmp_path / "grid"
    (root / "v-3").mkdir(parents=True)
    for member in ("seed_0", "seed_1"):
        (root / "v-3" / member).symlink_to(generalist / member)
    (root / "v-3" / "checkpoints").symlink_to(generalist / "checkpoints")
    (root / "v-3" / "eval" / "classical").mkdir(parents=True)
    (root / "v-3" / "eval" / "classical" / "metrics.json").write_bytes((generalist / "seed_0" / "eval" / "classical" / "metrics.json").read_bytes())
    for member in ("seed_0", "seed_1"):  # what `evaluate` would have written
        rl = generalist / member / "eval" / "rl"
        rl.mkdir(parents=True, exist_ok=True)
        (rl / "metrics.json").write_bytes((generalist / "seed_0" / "eval" / "classical" / "metrics.json").read_bytes())
    earlier = "| x-5 | 3 | 99.7, 99.6, 99.8 | 99.7 | 99.6 | 96.4 | 0.50 | 33.3 |"  # a team reported before, its run elsewhere
    (tmp_path / "docs" / "data").mkdir(parents=True)
    (tmp_path / "docs" / "data" / "team_grid.md").write_text("| team | ... |\n|---|\n| v-3 | 9 | stale |\n" + earlier + "\n")
    for command, teams in (("train", ["v-3"]), ("evaluate", ["v-3"]), ("report", ["v-3", "x-5"])):
        out = run_script(
            "team_grid", command, "--teams", *teams, "--root", str(root), "--docs", str(tmp_path / "docs"), monkeypatch=monkeypatch, capsys=capsys
        )
    rows = out.strip().splitlines()[2:]
    assert rows[0].startswith("| v-3 | 2 |") and rows[1] == earlier and (tmp_path / "docs" / "img" / "team_grid.png").is_file()


def test_a_model_card_of_a_shipped_policy(generalist, monkeypatch, capsys, tmp_path):
    """Ship the tiny generalist's seed 0 into a policies folder of its own and write its card on three scenarios of 4
    episodes; the one with a bar (v-15) on both seeds of its run, the shipped seed's from its own row."""
    from formation.deploy.policies import ship

    monkeypatch.setenv("FORMATION_POLICIES", str(tmp_path))  # evaluate.py policy=tiny, in the script's subprocesses, too
    ship(generalist / "seed_0" / "checkpoints" / "last.pt", "tiny")
    out = run_script(
        "model_card",
        "tiny",
        "--run",
        str(generalist),
        "--episodes",
        "4",
        "--tested-episodes",
        "4",
        "--only",
        "v-3",
        "diamond-10",
        "v-15",
        monkeypatch=monkeypatch,
        capsys=capsys,
    )
    card = (tmp_path / "tiny" / "card.md").read_text()
    assert "v-3: " in out and "| v-3 | trained |" in card and "| diamond-10 | trained |" in card
    data = json.loads((tmp_path / "tiny" / "card.json").read_text())
    shipped_row = next(r for r in data["scenarios"] if r["label"] == "v-15")
    seed_1 = json.loads((generalist / "seed_1" / "eval" / "card" / "metrics.json").read_text())["summary"]["success"]["mean"]
    assert data["over_seeds"] == {"v-15": {"seed_0": shipped_row["success"], "seed_1": seed_1}}
    assert "## Over the run's seeds" in card and "| v-15 | " in card.split("## Over the run's seeds")[1]
    # the card describes the policy it is of: this one trained on teams of 3-5 observing its 4 nearest, its seed chosen
    # as the default says
    assert "a mixture of teams of 3-5 agents in six shapes" in card and "its 4 nearest neighbours within 1.8" in card
    assert "`seed_0` is the shipped policy, chosen before any evaluation." in card
    assert (tmp_path / "tiny" / "actor.onnx").is_file() and not (tmp_path / "tiny" / "actor.pt2").exists()
    # rows measured again (--only) leave the others at their own commit, and the card keeps how its seed was chosen
    data["source"]["chosen"] = "chosen by hand"
    for row in data["scenarios"]:
        row["commit"] = "0ld"
    (tmp_path / "tiny" / "card.json").write_text(json.dumps(data))
    run_script("model_card", "tiny", "--run", str(generalist), "--episodes", "4", "--only", "v-3", monkeypatch=monkeypatch, capsys=capsys)
    again = json.loads((tmp_path / "tiny" / "card.json").read_text())
    commits = {r["label"]: r["commit"] for r in again["scenarios"]}
    assert commits["diamond-10"] == commits["v-15"] == "0ld" != commits["v-3"] and again["source"]["chosen"] == "chosen by hand"
    card = (tmp_path / "tiny" / "card.md").read_text()
    assert f"at commits `{commits['v-3']}`, `0ld` (each row's in card.json)" in card and "chosen by hand" in card
