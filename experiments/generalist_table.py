"""Evaluate one generalist run (any `run.seeds`) on the scenarios of the README's table, with the
classical controller beside it, and print the Markdown table.

    .venv/bin/python experiments/generalist_table.py outputs/generalist_seeds3 [--episodes 1000] [--only v3 x5]
    .venv/bin/python experiments/generalist_table.py <run> --override env.slot_assignment=swap env.reassign_on_failure=true --tag _swap

Each scenario is one `evaluate.py` command, run in this process (printed as it runs; rerun any of them alone): the run's
last checkpoints (every `seed_<k>/`) on `--episodes` seeded episodes, results in
`<run>/seed_<k>/eval/<name>/` and, over seeds, `<run>/eval/<name>/comparison.md`; the classical
controller's in `outputs/eval/classical/<name>_<episodes>/`. A scenario already evaluated is read, not rerun.
`--override` adds settings to the generalist's scenarios (not the classical controller's), and `--tag`
keeps their results apart (`eval/<name><tag>/`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

from formation.evaluation.evaluate import evaluate
from formation.evaluation.metrics import iqm_ci

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scenarios import GENERALIST_TABLE  # noqa: E402  (this folder)
from scenarios import SCENARIOS as ALL_SCENARIOS  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

# key -> (what it is, scenario overrides): experiments/scenarios.py's rows
SCENARIOS = {key: (label, ALL_SCENARIOS[label]) for key, label in GENERALIST_TABLE.items()}


def evaluate_scenario(overrides: list[str], output_dir: Path) -> None:
    """``python evaluate.py <overrides> hydra.run.dir=<output_dir>``, in this process."""
    print(f"$ python evaluate.py {' '.join(overrides)} hydra.run.dir={output_dir}", flush=True)
    evaluate(overrides, output_dir)


def success_of(files: list[Path]) -> torch.Tensor:
    return torch.tensor([json.loads(f.read_text())["summary"]["success"]["mean"] for f in files], dtype=torch.float64)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--only", nargs="+", default=list(SCENARIOS))
    parser.add_argument("--override", nargs="+", default=[], help="more settings for the generalist, e.g. env.slot_assignment=swap")
    parser.add_argument("--tag", default="", help="suffix of the evaluation names (needed with --override)")
    args = parser.parse_args()
    if args.override and not args.tag:
        raise SystemExit("error: --override needs a --tag, or its results would be read as the run's own")
    run = Path(args.run)
    members = sorted(run.glob("seed_*")) or [run]
    rows = [
        "| scenario | generalist success: IQM [95 % CI], worst seed | per seed | collisions / episode | obstacle contacts / episode | classical |",
        "|---|---|---|---:|---:|---:|",
    ]
    for name in args.only:
        label, scenario = SCENARIOS[name]
        tagged = name + args.tag
        files = [m / "eval" / tagged / "metrics.json" for m in members]
        if not all(f.is_file() for f in files):  # the scenario as written: no random roles of the training's
            evaluate_scenario(
                [
                    f"eval.run={run}",
                    *scenario.split(),
                    "env.noncooperative_prob=0",
                    "env.failure_prob=0",
                    *args.override,
                    f"eval.episodes={args.episodes}",
                    "eval.gif=false",
                    f"eval.name={tagged}",
                ],
                run / "eval" / tagged,
            )
        classical = ROOT / "outputs" / "eval" / "classical" / f"{name}_{args.episodes}"
        if not (classical / "classical" / "metrics.json").is_file():
            generalist = json.loads(files[0].read_text())  # the limit it was evaluated with (its config may say null)
            steps = generalist.get("max_steps") or generalist["config"]["env"]["max_steps"]
            evaluate_scenario(
                ["eval.policy=classical", *scenario.split(), f"env.max_steps={steps}", f"eval.episodes={args.episodes}", "eval.gif=false"],
                classical,
            )
        values = success_of(files)
        mid, low, high = iqm_ci(values)
        summaries = [json.loads(f.read_text())["summary"] for f in files]
        collisions = sum(s["collisions"]["mean"] for s in summaries) / len(files)
        obstacles = f"{sum(s['obstacle_contacts']['mean'] for s in summaries) / len(files):.3f}" if "obstacle_contacts" in summaries[0] else "—"
        per_seed = " / ".join(f"{100 * v:.1f}" for v in values.tolist())
        baseline = success_of([classical / "classical" / "metrics.json"])[0]
        rows.append(
            f"| {label} | {100 * mid:.1f} [{100 * low:.1f}, {100 * high:.1f}], worst {100 * values.min():.1f} | "
            f"{per_seed} | {collisions:.3f} | {obstacles} | {100 * baseline:.1f} |"
        )
    print("\n".join(rows))


if __name__ == "__main__":
    main()
