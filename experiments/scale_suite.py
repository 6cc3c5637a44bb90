"""The generalist at scale: crowds, intruders inside the formation, failures and a thousand agents, for one or more
policies side by side (the shipped one, each seed of a run), one ``evaluate.py`` process a row.

    .venv/bin/python experiments/scale_suite.py bars --policy generalist --run outputs/crowd30_k6 [--episodes 200]
    .venv/bin/python experiments/scale_suite.py validation --run outputs/<run>         # which seed ships
    .venv/bin/python experiments/scale_suite.py thousand --policy generalist --episodes 20

``bars``: the scenarios the generalist's scale targets are set on (lines, dense lattices, large circles, random
slots, intruders parked inside filled shapes, failing agents). ``validation``: a suite fixed before the run it
chooses from was evaluated, disjoint from the model card's rows and from ``bars``: a seed is chosen on it, then
measured on the others. ``thousand``: 1,000 agents (``env.compile=true``: the step's and the metrics' pairwise maths
compiled). Every row: strict success % [95 % CI], contacts per episode, infeasible slots where intruders are, the time
limit, wall seconds and peak memory of its process (read from the kernel). Results in ``<out>/<suite>.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
from evaluation_memory import peak_rss  # noqa: E402  (benchmarks/: the peak memory of a child process)
from scenarios import SCALE_SUITES  # noqa: E402  (this folder)
from scenarios import SCENARIOS as ALL_SCENARIOS  # noqa: E402

from formation.runs.checkpoint import run_dir_of  # noqa: E402

#: suite -> [(label, overrides)]: experiments/scenarios.py's rows
SUITES = {name: [(label, ALL_SCENARIOS[label]) for label in labels] for name, labels in SCALE_SUITES.items()}


#: every row flies the scenario it writes: no random roles from a run that trained with them
NO_RANDOM_ROLES = ("env.noncooperative_prob=0", "env.failure_prob=0")


def evaluate(source: str, overrides: str, episodes: int) -> dict:
    """One row for one policy (``policy=<name>`` or ``eval.checkpoint=<path>``), in its own process."""
    with tempfile.TemporaryDirectory() as out:
        command = [
            sys.executable,
            "evaluate.py",
            source,
            *overrides.split(),
            *NO_RANDOM_ROLES,  # the row's own scenario, whatever random roles a run trained with
            f"episodes={episodes}",
            "eval.gif=false",
            "eval.name=suite",
            f"hydra.run.dir={out}",
        ]
        peak_gib, seconds, code, errors = peak_rss(command)
        if code:
            return {"error": errors.strip().splitlines()[-1] if errors.strip() else f"exit {code}"}
        found = list(Path(out).rglob("metrics.json"))  # policy=<name> writes under the run dir; a checkpoint under its run's eval/
        checkpoint = source.removeprefix("eval.checkpoint=")
        path = found[0] if found else run_dir_of(Path(checkpoint)) / "eval" / "suite" / "metrics.json"
        metrics = json.loads(path.read_text())
    s = metrics["summary"]
    return {
        "success": s["success"]["mean"],
        "ci": [s["success"]["ci_low"], s["success"]["ci_high"]],
        "contacts": s["collisions"]["mean"],
        "infeasible": s.get("infeasible_slots", {}).get("mean"),
        "max_steps": metrics["max_steps"],
        "seconds": seconds,
        "peak_gib": peak_gib,
        "command": f"python evaluate.py {source} {overrides} episodes={episodes}",
    }


def cell(row: dict) -> str:
    if "error" in row:
        return f"error: {row['error'][:60]}"
    infeasible = "" if row["infeasible"] is None else f", {row['infeasible']:.2f} infeasible"
    return (
        f"{100 * row['success']:.1f} [{100 * row['ci'][0]:.1f}, {100 * row['ci'][1]:.1f}], {row['contacts']:.3f} contacts{infeasible} "
        f"({row['max_steps']} steps, {row['seconds']:.0f} s, {row['peak_gib']:.2f} GiB)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("suite", choices=sorted(SUITES))
    parser.add_argument("--policy", nargs="*", default=[], help="shipped policies by name (policies/<name>)")
    parser.add_argument("--run", nargs="*", default=[], type=Path, help="training runs: each seed's last.pt (a one-seed run: its own)")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--only", nargs="*", help="labels of the rows to run")
    parser.add_argument("--out", type=Path, default=ROOT / "outputs" / "scale_suite")
    args = parser.parse_args()
    sources = {name: f"policy={name}" for name in args.policy}
    for run in args.run:  # each seed_<k>/ of a run.seeds run, or a one-seed run itself
        members = sorted(run.glob("seed_*")) or [run]
        sources |= {f"{run.name}/{m.name}" if m != run else run.name: f"eval.checkpoint={m / 'checkpoints' / 'last.pt'}" for m in members}
    rows = [(label, o) for label, o in SUITES[args.suite] if args.only is None or label in args.only]
    args.out.mkdir(parents=True, exist_ok=True)
    results = {}
    print(f"| scenario | {' | '.join(sources)} |\n|---|" + "---|" * len(sources), flush=True)
    for label, overrides in rows:
        results[label] = {name: evaluate(source, overrides, args.episodes) for name, source in sources.items()}
        print(f"| {label} | " + " | ".join(cell(r) for r in results[label].values()) + " |", flush=True)
        (args.out / f"{args.suite}.json").write_text(json.dumps({"episodes": args.episodes, "rows": results}, indent=1) + "\n")


if __name__ == "__main__":
    main()
