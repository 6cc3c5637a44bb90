"""Pictures: trajectories (paper Figs. 4-7), an animated episode, learning curves (Fig. 3), formations."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402
from matplotlib.collections import EllipseCollection, LineCollection  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402
from torch import Tensor  # noqa: E402

from formation.metrics import first_episode_mask, iqm_ci  # noqa: E402
from formation.shapes import Formation  # noqa: E402

__all__ = ["plot_error_histogram", "plot_seed_curves", "seed_table", "plot_trajectories", "animate_episode", "plot_learning_curves", "plot_formation", "read_scalar", "time_to_threshold", "plot_time_vs_agents"]


def _episode(rollout, index: int):
    """Positions ``(T+1, N, 2)``, goal ``(2,)`` and obstacles ``(M, 3)`` of sub-env ``index``'s first episode."""
    mask = first_episode_mask(rollout["next", "done"][index].squeeze(-1))
    length = int(mask.sum())
    path = torch.cat([rollout["agents", "position"][index, :1], rollout["next", "agents", "position"][index, :length]])
    obstacles = rollout["obstacles"][index, 0] if "obstacles" in rollout.keys() else torch.zeros(0, 3)
    return path.cpu(), rollout["goal"][index, 0].cpu(), obstacles.cpu()


#: beyond this many agents a picture draws each agent's edges to its 3 nearest partners, not the whole graph
DRAWN_GRAPH_UP_TO = 30


def _drawn_edges(final: Tensor, edges: Tensor, cooperative: Tensor) -> Tensor:
    """``(K, 2)`` the agent pairs ``i < j`` whose formation edge a picture draws, of ``final`` ``(N, 2)``, ``edges``
    ``(N, N)`` bool and ``cooperative`` ``(N,)`` bool: every one up to ``DRAWN_GRAPH_UP_TO`` agents, beyond each
    agent's 3 nearest (the complete graph of 1,000 agents is half a million lines)."""
    n = final.shape[0]
    keep = edges & cooperative.unsqueeze(0) & cooperative.unsqueeze(1) & ~torch.eye(n, dtype=torch.bool)
    if n > DRAWN_GRAPH_UP_TO:
        dist = torch.cdist(final, final).masked_fill(~keep, float("inf"))
        nearest = dist.topk(min(3, n - 1), dim=-1, largest=False)
        near = torch.zeros_like(keep).scatter_(1, nearest.indices, nearest.values.isfinite())
        keep = near | near.T
    return torch.triu(keep, diagonal=1).nonzero()


def _draw_scene(ax, path, goal, obstacles, formation: Formation, noncooperative: Sequence[int], d_safe: float, upto: int | None = None):
    """One episode on ``ax``: ``path`` ``(T + 1, N, 2)``, ``goal`` ``(2,)``, ``obstacles`` ``(M, 3)``; the agents' paths,
    final markers, d_safe discs and the final formation's edges as one collection each (1,000 agents draw in a second)."""
    t = path.shape[0] - 1 if upto is None else upto
    path = path if isinstance(path, torch.Tensor) else torch.as_tensor(path)
    final = path[t]
    n = formation.n_agents
    scripted = torch.zeros(n, dtype=torch.bool)
    scripted[list(noncooperative)] = True
    ax.add_patch(Circle(goal.tolist(), 0.25, color="red", zorder=3))
    for x, y, r in obstacles.tolist():
        if abs(x) < 1e3:
            ax.add_patch(Circle((x, y), r, color="black", zorder=2))
    pairs = _drawn_edges(final, formation.edge_mask.cpu(), ~scripted)
    ax.add_collection(LineCollection(final[pairs].numpy(), colors="tab:gray", linewidths=0.6, alpha=0.6, zorder=1))
    colours = ["tab:orange" if s else "tab:blue" for s in scripted.tolist()]
    ax.add_collection(LineCollection(path[: t + 1].transpose(0, 1).numpy(), colors=colours, linewidths=1, alpha=0.7))
    size = 9 if n <= DRAWN_GRAPH_UP_TO else max(1.5, 9 * (DRAWN_GRAPH_UP_TO / n) ** 0.5)
    for mask, marker, colour in ((~scripted, "o", "tab:blue"), (scripted, "s", "tab:orange")):
        if mask.any():
            ax.plot(*final[mask].numpy().T, ls="", marker=marker, ms=size, color=colour, zorder=4)
    ax.add_collection(EllipseCollection(d_safe, d_safe, 0.0, units="xy", offsets=final.numpy(), offset_transform=ax.transData,
                                        facecolors="none", edgecolors="tab:blue", linewidths=0.5))
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)


def plot_trajectories(rollout, formation: Formation, path: str | Path, episodes: Sequence[int] = (0, 1, 2, 3),
                      noncooperative: Sequence[int] = (), d_safe: float = 1.0, title: str = "") -> Path:
    """A grid of episodes: agents blue circles with their paths, goal red, obstacles black,
    non-cooperative agents orange squares, the final formation's edges grey (PNG)."""
    episodes = [e for e in episodes if e < rollout.batch_size[0]]
    fig, axes = plt.subplots(1, len(episodes), figsize=(4 * len(episodes), 4), squeeze=False)
    for ax, e in zip(axes[0], episodes):
        positions, goal, obstacles = _episode(rollout, e)
        _draw_scene(ax, positions, goal, obstacles, formation, noncooperative, d_safe)
        ax.set_title(f"episode {e} ({positions.shape[0] - 1} steps)", fontsize=9)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def animate_episode(rollout, formation: Formation, path: str | Path, episode: int = 0,
                    noncooperative: Sequence[int] = (), d_safe: float = 1.0, fps: int = 15) -> Path:
    """An animated GIF of one episode."""
    positions, goal, obstacles = _episode(rollout, episode)
    fig, ax = plt.subplots(figsize=(5, 5))
    lo = (torch.minimum(positions.flatten(0, 1).min(0).values, goal) - 1.5).tolist()  # floats for matplotlib
    hi = (torch.maximum(positions.flatten(0, 1).max(0).values, goal) + 1.5).tolist()

    def draw(t):
        ax.clear()
        _draw_scene(ax, positions, goal, obstacles, formation, noncooperative, d_safe, upto=t)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_title(f"step {t}")

    anim = FuncAnimation(fig, draw, frames=positions.shape[0], interval=1000 / fps)
    anim.save(path, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return Path(path)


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


def plot_learning_curves(run_dirs: Sequence[str | Path], path: str | Path, names: Sequence[str] = ("eval/success", "eval/episode_return"),
                         x: str = "frames", compare: bool = False) -> Path:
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
                ax.plot(steps, values, lw=0.8 if seeds else 1.2, alpha=0.4 if seeds else 1.0,
                        label=None if seeds else Path(run).name)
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


def plot_error_histogram(worst_error: Tensor, d_wp: float, path: str | Path, title: str = "") -> Path:
    """Histogram of each episode's final worst ring / edge error ``(E,)`` with the tolerance d_wp:
    how deep inside the tolerance the policy ends, and how many episodes end just outside it."""
    fig, ax = plt.subplots(figsize=(5, 3.4))
    values = worst_error.detach().cpu().clamp(max=3 * d_wp)
    ax.hist(values.tolist(), bins=60, range=(0, 3 * d_wp), color="tab:blue")
    ax.axvline(d_wp, color="red", lw=1, label=f"d_wp = {d_wp:g}")
    inside = (worst_error < d_wp).float().mean().item()
    near = ((worst_error >= d_wp) & (worst_error < 1.5 * d_wp)).float().mean().item()
    ax.set_title(f"{title}\n{inside:.1%} inside d_wp, {near:.1%} within 1.5 d_wp outside", fontsize=9)
    ax.set_xlabel("final worst ring / edge error (clipped at 3 d_wp)")
    ax.set_ylabel("episodes")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_formation(formation: Formation, ax) -> None:
    """The slots of a formation with its A_FM edges, the goal in red."""
    p = formation.offsets
    n = formation.n_agents
    for i in range(n):
        for j in range(i + 1, n):
            if formation.edge_mask[i, j]:
                ax.plot(*p[[i, j]].T, color="tab:gray", lw=0.5, alpha=0.5)
    ax.scatter(p[:, 0], p[:, 1], s=120, color="tab:blue", zorder=3)
    for i in range(n):
        ax.annotate(str(i), p[i].tolist(), ha="center", va="center", color="white", fontsize=7, zorder=4)
    ax.scatter([0], [0], marker="x", color="red", zorder=5)
    ax.set_aspect("equal")
    ax.set_title(f"{formation.name} (N = {n})")
    r = float(p.abs().max()) + 1.0
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)


def time_to_threshold(run_dir: str | Path, threshold: float = 0.9, metric: str = "eval/success",
                      max_frames: float | None = None) -> tuple[float, float]:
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


def _aligned(runs: Sequence[str | Path], metric: str, x: str = "frames",
             max_frames: float | None = None) -> tuple[list[float], Tensor]:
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


def plot_seed_curves(groups: dict[str, Sequence[str | Path]], path: str | Path, metrics: Sequence[str] = ("eval/success",),
                     x: str = "frames", max_frames: float | None = None) -> Path:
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

    rows = ["| configuration | seeds | minutes to 90 % | minutes to 95 % | frames to 90 % (M) | frames to 95 % (M) | best | final "
            "| last-quarter low / best |",
            "|---|---:|---|---|---|---|---|---|---|"]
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
        final = [_final_success(r, eval_names) if max_frames is None else read_scalar(r, "eval/success", max_frames)[1][-1]
                 for r in runs]
        rows.append(f"| {label} | {len(runs)} | {cell(t90, worst=max)} | {cell([m for _, m in t95], worst=max)} "
                    f"| {cell([f / 1e6 for f, _ in t90_both], worst=max)} | {cell([f / 1e6 for f, _ in t95], worst=max)} | {cell(best)} | {cell(final)} | {cell(low_ratio, '{:.2f}')} |")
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
    """``python -m formation.plots curves|time-vs-agents RUN [RUN ...] --out FILE``, or
    ``python -m formation.plots seeds LABEL=GLOB [LABEL=GLOB ...] --out FILE [--table FILE]`` (one
    configuration per LABEL, its seeds' run directories matched by GLOB)."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m formation.plots", description=main.__doc__)
    parser.add_argument("kind", choices=["curves", "time-vs-agents", "seeds"])
    parser.add_argument("runs", nargs="+", help="run directories (outputs/<date>/<time>); for seeds: LABEL=GLOB")
    parser.add_argument("--out", required=True)
    parser.add_argument("--x", default="frames", choices=["frames", "minutes"])
    parser.add_argument("--threshold", type=float, default=0.9)
    parser.add_argument("--metrics", nargs="+", default=["eval/success", "eval/episode_return"])
    parser.add_argument("--compare", action="store_true", help="runs of different configurations: one labelled line each, no mean")
    parser.add_argument("--table", help="seeds: also write the markdown table here")
    parser.add_argument("--eval-name", nargs="+", default=["rl", "final"],
                        help="seeds: final success from <run>/eval/<name>/metrics.json, the first name present")
    parser.add_argument("--frames", type=float, default=None,
                        help="seeds: read every run as if it had stopped at this many frames (its last quarter, its final training evaluation)")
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
            Path(args.table).write_text(table)


if __name__ == "__main__":
    main()
