"""Learning curves from runs' logs (the paper's Fig. 3), their IQM over seeds with CI bands, and their tables.

python -m formation.evaluation.curves seeds "V-3=outputs/<run>/seed_*" --out curves.png --table table.md
python -m formation.evaluation.curves curves <run> [<run> ...] --out curves.png
python -m formation.evaluation.curves time-vs-agents <run> [<run> ...] --out time.png
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402
from torch import Tensor  # noqa: E402

from formation.evaluation.metrics import iqm_ci  # noqa: E402
from formation.runs.provenance import table_header  # noqa: E402

__all__ = [
    "read_scalar",
    "plot_learning_curves",
    "time_to_threshold",
    "plot_time_vs_agents",
    "plot_seed_curves",
    "seed_table",
    "seed_groups",
    "group_colors",
]


def read_scalar(run_dir: str | Path, name: str, max_frames: float | None = None) -> tuple[list[float], list[float]]:
    """``(frames, values)`` of scalar ``name`` (e.g. ``eval/success``) from a run's CSV logs, only the
    rows at or before ``max_frames`` if given (the run as if it had stopped there)."""
    file = Path(run_dir) / "logs" / "train" / "scalars" / f"{name}.csv"
    steps, values = [], []
    if file.is_file():
        with open(file) as f:
            for row in csv.reader(f):
                if len(row) >= 2 and (max_frames is None or float(row[0]) <= max_frames):
                    steps.append(float(row[0]))
                    values.append(float(row[1]))
    return steps, values


def plot_learning_curves(
    run_dirs: Sequence[str | Path],
    path: str | Path,
    names: Sequence[str] = ("eval/success", "eval/episode_return"),
    x: str = "frames",
    compare: bool = False,
) -> Path:
    """Metrics against frames (or ``x="minutes"``) for several runs.

    Seeds of one configuration (default): each run thin, their mean bold with a min-max band
    (over frames). ``compare``: different configurations, each run its own labelled line.
    """
    fig, axes = plt.subplots(1, len(names), figsize=(5 * len(names), 3.6), squeeze=False)
    seeds = len(run_dirs) > 1 and not compare
    for ax, name in zip(axes[0], names):
        curves = []
        for run in run_dirs:
            steps, values = read_scalar(run, name)
            if x == "minutes":
                t_steps, minutes = read_scalar(run, "time/minutes")
                lookup = dict(zip(t_steps, minutes))
                steps = [lookup.get(s, float("nan")) for s in steps]
            if values:
                ax.plot(steps, values, lw=0.8 if seeds else 1.2, alpha=0.4 if seeds else 1.0, label=None if seeds else Path(run).name)
                curves.append((steps, values))
        if seeds and len(curves) > 1:
            length = min(len(v) for _, v in curves)
            stack = torch.tensor([v[:length] for _, v in curves])
            xs = curves[0][0][:length]
            ax.plot(xs, stack.mean(0), lw=2, color="black", label=f"mean of {len(curves)}")
            ax.fill_between(xs, stack.min(0).values, stack.max(0).values, alpha=0.15, color="black")
        if curves:
            ax.legend(fontsize=7)
        ax.set_xlabel(x)
        ax.set_title(name)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def time_to_threshold(
    run_dir: str | Path, threshold: float = 0.9, metric: str = "eval/success", max_frames: float | None = None
) -> tuple[float, float]:
    """``(frames, minutes)`` at which ``metric`` first reached ``threshold`` in a run (NaN if never),
    looking only at or before ``max_frames`` if given."""
    steps, values = read_scalar(run_dir, metric, max_frames)
    t_steps, minutes = read_scalar(run_dir, "time/minutes")
    at = dict(zip(t_steps, minutes))
    for step, value in zip(steps, values):
        if value >= threshold:
            return step, at.get(step, float("nan"))
    return float("nan"), float("nan")


def plot_time_vs_agents(run_dirs: Sequence[str | Path], path: str | Path, threshold: float = 0.9) -> Path:
    """Training time to a success threshold against the number of agents (paper Fig. 2), one point per run."""
    from omegaconf import OmegaConf

    points = []
    for run in run_dirs:
        n = OmegaConf.load(Path(run) / ".hydra" / "config.yaml").formation.n_agents
        points.append((n, time_to_threshold(run, threshold)[1]))
    fig, ax = plt.subplots(figsize=(5, 3.6))
    ax.plot(*zip(*sorted(points)), "o-")
    ax.set_xlabel("agents N")
    ax.set_ylabel(f"minutes to {threshold:.0%} success")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def _aligned(runs: Sequence[str | Path], metric: str, x: str = "frames", max_frames: float | None = None) -> tuple[list[float], Tensor]:
    """The evaluations of several seeds' runs at their common evaluation points: ``xs`` (frames, or
    the first run's minutes) and values ``(T, S)``, cut to the shortest run (and at ``max_frames``)."""
    series = [read_scalar(run, metric, max_frames) for run in runs]
    length = min(len(values) for _, values in series)
    xs = series[0][0][:length]
    if x == "minutes":
        lookup = dict(zip(*read_scalar(runs[0], "time/minutes")))
        xs = [lookup.get(step, float("nan")) for step in xs]
    return xs, torch.tensor([values[:length] for _, values in series]).T


def group_colors(n: int) -> list:
    """``n`` distinct colours: the default cycle's 10, then tab20's 20, then a continuous map (a zip over
    the default cycle alone dropped every group after the tenth)."""
    if n <= 10:
        return plt.rcParams["axes.prop_cycle"].by_key()["color"][:n]
    cmap = plt.get_cmap("tab20" if n <= 20 else "turbo")
    return [cmap(i if n <= 20 else i / (n - 1)) for i in range(n)]


def plot_seed_curves(
    groups: dict[str, Sequence[str | Path]],
    path: str | Path,
    metrics: Sequence[str] = ("eval/success",),
    x: str = "frames",
    max_frames: float | None = None,
) -> Path:
    """Learning curves of configurations run over several seeds: per configuration the IQM over
    seeds with its 95 % bootstrap CI band, each seed thin; cut at ``max_frames`` if given."""
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.5 * len(metrics), 3.8), squeeze=False)
    colors = group_colors(len(groups))
    for ax, metric in zip(axes[0], metrics):
        for (label, runs), color in zip(groups.items(), colors):
            xs, values = _aligned(runs, metric, x, max_frames)
            if not len(xs):
                continue
            mid, low, high = iqm_ci(values)
            ax.plot(xs, values, lw=0.5, alpha=0.35, color=color)
            ax.plot(xs, mid, lw=2, color=color, label=f"{label} (IQM of {values.shape[1]})")
            ax.fill_between(xs, low, high, alpha=0.2, color=color)
        ax.set_xlabel(x)
        ax.set_title(metric)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def _final_success(run: str | Path, eval_names: Sequence[str] = ()) -> float:
    """The success of the policy a run ended with: ``<run>/eval/<name>/metrics.json`` (an
    ``evaluate.py`` run of ``last.pt``) of the first of ``eval_names`` present, else the run's last
    training evaluation."""
    import json

    for name in eval_names:
        file = Path(run) / "eval" / name / "metrics.json"
        if file.is_file():
            return json.loads(file.read_text())["summary"]["success"]["mean"]
    return read_scalar(run, "eval/success")[1][-1]


def seed_table(groups: dict[str, Sequence[str | Path]], eval_names: Sequence[str] = (), max_frames: float | None = None) -> str:
    """A markdown table, one row per configuration: IQM [95 % CI] and worst seed of the minutes and
    frames to 90 % / 95 % success, of the best and of the final success, and the lowest training
    evaluation over each run's last quarter as a fraction of that run's best.

    ``max_frames`` reads every run as if it had stopped there: runs of one time limit on machines of
    different speed compare at equal frames. Then the last quarter is that of the cut run, and the
    final success is its last training evaluation (``eval_names`` are of the whole run's ``last.pt``)."""

    def cell(values: list[float], fmt: str = "{:.3g}", worst=min) -> str:
        v = torch.tensor(values, dtype=torch.float64)
        finite = v[v.isfinite()]
        if len(finite) < len(v):
            return f"{len(v) - len(finite)} of {len(v)} never"
        mid, low, high = iqm_ci(v)
        return f"{fmt.format(mid.item())} [{fmt.format(low.item())}, {fmt.format(high.item())}], worst {fmt.format(worst(values))}"

    rows = [
        "| configuration | seeds | minutes to 90 % | minutes to 95 % | frames to 90 % (M) | frames to 95 % (M) | best | final "
        "| last-quarter low / best |",
        "|---|---:|---|---|---|---|---|---|---|",
    ]
    for label, runs in groups.items():
        t90_both = [time_to_threshold(r, 0.9, max_frames=max_frames) for r in runs]
        t90 = [m for _, m in t90_both]
        t95 = [time_to_threshold(r, 0.95, max_frames=max_frames) for r in runs]
        best, low_ratio = [], []
        for r in runs:
            steps, values = read_scalar(r, "eval/success", max_frames)
            best.append(max(values))
            quarter = [v for s, v in zip(steps, values) if s >= 0.75 * steps[-1]]
            low_ratio.append(min(quarter) / max(max(values), 1e-9))
        final = [_final_success(r, eval_names) if max_frames is None else read_scalar(r, "eval/success", max_frames)[1][-1] for r in runs]
        rows.append(
            f"| {label} | {len(runs)} | {cell(t90, worst=max)} | {cell([m for _, m in t95], worst=max)} "
            f"| {cell([f / 1e6 for f, _ in t90_both], worst=max)} | {cell([f / 1e6 for f, _ in t95], worst=max)} "
            f"| {cell(best)} | {cell(final)} | {cell(low_ratio, '{:.2f}')} |"
        )
    return "\n".join(rows) + "\n"


def seed_groups(specs: Sequence[str]) -> dict[str, list[str]]:
    """``LABEL=GLOB`` specs as ``{label: sorted run directories}``; a glob that matches none is an error."""
    import glob

    groups = {}
    for spec in specs:
        label, _, pattern = spec.partition("=")
        runs = sorted(p for p in glob.glob(pattern) if Path(p).is_dir())  # a glob may also catch <run>.log files
        if not runs:
            raise SystemExit(f"error: {pattern!r} ({label}) matches no run directory")
        groups[label] = runs
    return groups


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m formation.evaluation.curves curves|time-vs-agents RUN [RUN ...] --out FILE``, or
    ``python -m formation.evaluation.curves seeds LABEL=GLOB [LABEL=GLOB ...] --out FILE [--table FILE]`` (one
    configuration per LABEL, its seeds' run directories matched by GLOB)."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m formation.evaluation.curves", description=main.__doc__)
    parser.add_argument("kind", choices=["curves", "time-vs-agents", "seeds"])
    parser.add_argument("runs", nargs="+", help="run directories (outputs/<date>/<time>); for seeds: LABEL=GLOB")
    parser.add_argument("--out", required=True)
    parser.add_argument("--x", default="frames", choices=["frames", "minutes"])
    parser.add_argument("--threshold", type=float, default=0.9)
    parser.add_argument("--metrics", nargs="+", default=["eval/success", "eval/episode_return"])
    parser.add_argument("--compare", action="store_true", help="runs of different configurations: one labelled line each, no mean")
    parser.add_argument("--table", help="seeds: also write the markdown table here")
    parser.add_argument(
        "--eval-name", nargs="+", default=["rl", "final"], help="seeds: final success from <run>/eval/<name>/metrics.json, the first name present"
    )
    parser.add_argument(
        "--frames",
        type=float,
        default=None,
        help="seeds: read every run as if it had stopped at this many frames (its last quarter, its final training evaluation)",
    )
    args = parser.parse_args(argv)
    if args.kind == "curves":
        print(plot_learning_curves(args.runs, args.out, names=args.metrics, x=args.x, compare=args.compare))
    elif args.kind == "time-vs-agents":
        print(plot_time_vs_agents(args.runs, args.out, threshold=args.threshold))
    else:
        groups = seed_groups(args.runs)
        print(plot_seed_curves(groups, args.out, metrics=args.metrics, x=args.x, max_frames=args.frames))
        table = seed_table(groups, args.eval_name, args.frames)
        print(table)
        if args.table:
            Path(args.table).write_text(table_header() + table)


if __name__ == "__main__":
    main()
