"""Pictures of episodes: trajectories (paper Figs. 4-7), an animated episode, the final errors, formations.

Learning curves and their tables are in ``formation.evaluation.curves``.
"""

from __future__ import annotations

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

from formation.evaluation.metrics import first_episode_mask  # noqa: E402
from formation.task.episodes import placed_obstacles  # noqa: E402
from formation.task.shapes import Formation  # noqa: E402

__all__ = ["plot_trajectories", "animate_episode", "plot_error_histogram", "plot_formation", "drawn_edges", "DRAWN_GRAPH_UP_TO"]


def _episode(rollout, index: int):
    """Positions ``(T+1, N, 2)``, goal ``(2,)`` and obstacles ``(M, 3)`` of sub-env ``index``'s first episode."""
    mask = first_episode_mask(rollout["next", "done"][index].squeeze(-1))
    length = int(mask.sum())
    path = torch.cat([rollout["agents", "position"][index, :1], rollout["next", "agents", "position"][index, :length]])
    obstacles = rollout["obstacles"][index, 0] if "obstacles" in rollout.keys() else torch.zeros(0, 3)
    return path.cpu(), rollout["goal"][index, 0].cpu(), obstacles[placed_obstacles(obstacles)].cpu()


#: beyond this many agents a picture draws each agent's edges to its 3 nearest partners, not the whole graph
DRAWN_GRAPH_UP_TO = 30


def drawn_edges(final: Tensor, edges: Tensor, cooperative: Tensor) -> Tensor:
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
    """One episode on ``ax``: ``path`` ``(T + 1, N, 2)``, ``goal`` ``(2,)``, ``obstacles`` ``(M, 3)`` (the placed ones); the agents' paths,
    final markers, d_safe discs and the final formation's edges as one collection each (1,000 agents draw in a second)."""
    t = path.shape[0] - 1 if upto is None else upto
    path = path if isinstance(path, torch.Tensor) else torch.as_tensor(path)
    final = path[t]
    n = formation.n_agents
    scripted = torch.zeros(n, dtype=torch.bool)
    scripted[list(noncooperative)] = True
    ax.add_patch(Circle(goal.tolist(), 0.25, color="red", zorder=3))
    for x, y, r in obstacles.tolist():
        ax.add_patch(Circle((x, y), r, color="black", zorder=2))
    pairs = drawn_edges(final, formation.edge_mask.cpu(), ~scripted)
    ax.add_collection(LineCollection(final[pairs].numpy(), colors="tab:gray", linewidths=0.6, alpha=0.6, zorder=1))
    colours = ["tab:orange" if s else "tab:blue" for s in scripted.tolist()]
    ax.add_collection(LineCollection(path[: t + 1].transpose(0, 1).numpy(), colors=colours, linewidths=1, alpha=0.7))
    size = 9 if n <= DRAWN_GRAPH_UP_TO else max(1.5, 9 * (DRAWN_GRAPH_UP_TO / n) ** 0.5)
    for mask, marker, colour in ((~scripted, "o", "tab:blue"), (scripted, "s", "tab:orange")):
        if mask.any():
            ax.plot(*final[mask].numpy().T, ls="", marker=marker, ms=size, color=colour, zorder=4)
    ax.add_collection(
        EllipseCollection(
            d_safe,
            d_safe,
            0.0,
            units="xy",
            offsets=final.numpy(),
            offset_transform=ax.transData,
            facecolors="none",
            edgecolors="tab:blue",
            linewidths=0.5,
        )
    )
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)


def plot_trajectories(
    rollout,
    formation: Formation,
    path: str | Path,
    episodes: Sequence[int] = (0, 1, 2, 3),
    noncooperative: Sequence[int] = (),
    d_safe: float = 1.0,
    title: str = "",
) -> Path:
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


def animate_episode(
    rollout, formation: Formation, path: str | Path, episode: int = 0, noncooperative: Sequence[int] = (), d_safe: float = 1.0, fps: int = 15
) -> Path:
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
