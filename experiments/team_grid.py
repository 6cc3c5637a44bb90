"""Any team from the command line: the defaults trained on a grid of teams, evaluated, drawn and tabled.

    # 1. train each team with the defaults and nothing else on the line (K stacked seeds a team, one thread)
    .venv/bin/python experiments/team_grid.py train [--teams v-3 x-5 ...] [--seeds 5] [--root outputs/team_grid]
    # 2. each seed's final policy (last.pt) on 1,000 seeded episodes, and the classical controller on the same
    .venv/bin/python experiments/team_grid.py evaluate [--teams ...]
    # 3. the shape x N map of final success (IQM over seeds) and its table
    .venv/bin/python experiments/team_grid.py report

Each team's run is ``python train.py formation=<shape> formation.n_agents=<N> run.seeds=K run.threads=1`` in
``<root>/<shape>-<N>``: the default budget, ``run.total_frames`` per seed (``run.time_limit_minutes`` as a safety net).
A team already trained (its ``checkpoints/last.pt``) or evaluated is skipped, so two ``train`` commands with disjoint
``--teams`` share the two cores. ``report`` writes ``docs/img/team_grid.png`` and ``docs/data/team_grid.md``; a team whose
run is not under ``--root`` keeps its row of the table already there (teams trained on other days or machines report
together); ``experiments/results.py collect`` takes the runs into the results table.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from formation.evaluation.metrics import iqm  # noqa: E402
from formation.runs.checkpoint import load_checkpoint  # noqa: E402
from formation.runs.provenance import table_header  # noqa: E402

#: the grid of issue 37: every built-in shape, 3 to 12 agents
TEAMS = ("v-3", "x-5", "line-6", "v-7", "circle-8", "grid-9", "diamond-10", "circle-12")
#: the classical controller's gains tuned per team (experiments/tune_classical.py); other teams take V-3's
CLASSICAL_GAINS = {"x-5": (0.03, 0.03, 30.0, 2.0), "diamond-10": (0.01, 0.1, 30.0, 2.0)}
DEFAULT_GAINS = (0.03, 0.3, 30.0, 2.0)


def _team(name: str) -> tuple[str, int]:
    shape, _, n = name.rpartition("-")
    return shape, int(n)


def _run(command: list[str], log: Path) -> None:
    print(" ".join(command), flush=True)
    with log.open("w") as out:
        code = subprocess.run(command, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT).returncode
    if code:
        raise SystemExit(f"error: exit {code}; see {log}")


def train(root: Path, teams, seeds: int) -> None:
    for name in teams:
        shape, n = _team(name)
        folder = root / name
        if (folder / "checkpoints" / "last.pt").is_file():
            continue
        root.mkdir(parents=True, exist_ok=True)
        _run(
            [
                sys.executable,
                "train.py",
                f"formation={shape}",
                f"formation.n_agents={n}",
                f"run.seeds={seeds}",
                "run.threads=1",
                "run.progress=false",
                f"hydra.run.dir={folder}",
            ],
            root / f"{name}.train.log",
        )


def evaluate(root: Path, teams, episodes: int) -> None:
    for name in teams:
        shape, n = _team(name)
        folder = root / name
        seeds = sorted(folder.glob("seed_*"))
        if not all((s / "eval" / "rl" / "metrics.json").is_file() for s in seeds):
            _run([sys.executable, "evaluate.py", f"run={folder}", f"episodes={episodes}", "eval.gif=false"], root / f"{name}.eval.log")
        classical = folder / "eval" / "classical"
        if not (classical / "metrics.json").is_file():
            k_f, k_g, k_r, r_rep = CLASSICAL_GAINS.get(name, DEFAULT_GAINS)
            _run(
                [
                    sys.executable,
                    "evaluate.py",
                    "policy=classical",
                    f"formation={shape}",
                    f"formation.n_agents={n}",
                    f"episodes={episodes}",
                    "eval.gif=false",
                    f"eval.k_f={k_f}",
                    f"eval.k_g={k_g}",
                    f"eval.k_r={k_r}",
                    f"eval.r_rep={r_rep}",
                    f"hydra.run.dir={folder / 'eval'}",
                ],
                root / f"{name}.classical.log",
            )
        for seed in seeds:  # what experiments/results.py reads beside each run's own evaluation
            (seed / "eval" / "classical").mkdir(parents=True, exist_ok=True)
            shutil.copy(classical / "metrics.json", seed / "eval" / "classical" / "metrics.json")


def success_of(metrics: Path) -> float:
    return json.loads(metrics.read_text())["summary"]["success"]["mean"]


def table_rows(table: Path) -> dict[str, str]:
    """The rows of an earlier ``report``'s table, by team (none if there is no table)."""
    if not table.is_file():
        return {}
    rows = [line for line in table.read_text().splitlines() if line.startswith("| ") and not line.startswith("| team |")]
    return {line.split("|")[1].strip(): line for line in rows}


def report(root: Path, teams, docs: Path = ROOT / "docs") -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, cells = (
        [
            "| team | seeds | final strict success, % (each seed) | IQM, % | worst, % | classical, % | frames per seed (M) | minutes |",
            "|---|---:|---|---:|---:|---:|---:|---:|",
        ],
        {},
    )
    earlier = table_rows(docs / "data" / "team_grid.md")
    for name in teams:
        folder = root / name
        seeds = sorted(folder.glob("seed_*"))
        values = [success_of(s / "eval" / "rl" / "metrics.json") for s in seeds if (s / "eval" / "rl" / "metrics.json").is_file()]
        if not values:
            if name in earlier:  # measured before, its run not here: its row and IQM as they were
                rows.append(earlier[name])
                cells[name] = float(earlier[name].split("|")[4]) / 100
            continue
        counters = [load_checkpoint(s / "checkpoints" / "last.pt")["counters"] for s in seeds]
        frames, minutes = [c["frames"] for c in counters], max(c["minutes"] for c in counters)  # stacked: one clock
        cells[name] = mid = float(iqm(torch.tensor(values)))
        classical_file = folder / "eval" / "classical" / "metrics.json"
        classical = success_of(classical_file) if classical_file.is_file() else float("nan")
        shown = ", ".join(f"{100 * v:.1f}" for v in values)
        rows.append(
            f"| {name} | {len(values)} | {shown} | {100 * mid:.1f} | {100 * min(values):.1f} | {100 * classical:.1f} | "
            f"{sum(frames) / len(frames) / 1e6:.2f} | {minutes:.1f} |"
        )
    order = [_team(t)[0] for t in TEAMS]
    shapes = sorted({_team(t)[0] for t in cells}, key=lambda s: order.index(s) if s in order else len(order))
    sizes = sorted({_team(t)[1] for t in cells})
    grid = torch.full((len(shapes), len(sizes)), float("nan"))
    for name, value in cells.items():
        shape, n = _team(name)
        grid[shapes.index(shape), sizes.index(n)] = 100 * value
    fig, ax = plt.subplots(figsize=(1.0 + 0.8 * len(sizes), 0.8 + 0.55 * len(shapes)))
    ax.imshow(grid.numpy(), cmap="RdYlGn", vmin=50, vmax=100, aspect="auto")
    for i in range(len(shapes)):
        for j in range(len(sizes)):
            if not grid[i, j].isnan():
                ax.text(j, i, f"{float(grid[i, j]):.1f}", ha="center", va="center", fontsize=9)
    ax.set_xticks(range(len(sizes)), [str(n) for n in sizes])
    ax.set_yticks(range(len(shapes)), shapes)
    ax.set_xlabel("agents N")
    ax.set_title("defaults: final strict success, % (IQM of seeds)", fontsize=10)
    fig.tight_layout()
    for folder in ("img", "data"):
        (docs / folder).mkdir(parents=True, exist_ok=True)
    fig.savefig(docs / "img" / "team_grid.png", dpi=120)
    table = "\n".join(rows) + "\n"
    (docs / "data" / "team_grid.md").write_text(table_header() + table)
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("command", choices=["train", "evaluate", "report"])
    parser.add_argument("--teams", nargs="+", default=list(TEAMS))
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--root", type=Path, default=ROOT / "outputs" / "team_grid")
    parser.add_argument("--docs", type=Path, default=ROOT / "docs", help="report: where img/team_grid.png and data/team_grid.md go")
    args = parser.parse_args()
    bad = [t for t in args.teams if not t.rpartition("-")[2].isdigit()]
    if bad:
        raise SystemExit(f"error: --teams {' '.join(bad)}: a team is <shape>-<N>, e.g. circle-12")
    if args.command == "train":
        train(args.root, args.teams, args.seeds)
    elif args.command == "evaluate":
        evaluate(args.root, args.teams, args.episodes)
    else:
        print(report(args.root, args.teams, args.docs))


if __name__ == "__main__":
    main()
