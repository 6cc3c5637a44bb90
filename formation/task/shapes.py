"""Formation shapes: slot offsets, the formation graph and the paper's matrices A_FM and A_GFM.

A formation of N agents is described, as in section 3 of the paper, by

* ``a_fm``  ``(N, N)``: desired distance between agents i and j (adjacency matrix of G_FM),
* ``a_gfm`` ``(N,)``:   desired distance of agent i to the goal (adjacency of G_GFM),
* ``edge_mask`` ``(N, N)`` bool: the edges of G_FM that the formation term sums over: the complete
  graph, the paper's sum over all j != i (a mixture's padded teams: the present agents' pairs).

Built-in shapes are given as slot offsets relative to the goal, ``(N, 2)``, from which
``a_fm = cdist(offsets, offsets)`` and ``a_gfm = |offsets|``. Every built-in shape is rescaled so
that its closest two slots are exactly ``spacing`` apart.

The matrices only constrain distances, so a formation is defined up to rotation and reflection
about the goal: the offsets' orientation is only used for drawing and by the optional slot
shaping (``reward.c_slot``), which by default fits it to the agents.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import torch
from torch import Tensor

__all__ = ["Formation", "FormationError", "BUILTIN_SHAPES", "make_formation"]


class FormationError(ValueError):
    """A formation that cannot be built from the given parameters."""


@dataclass(frozen=True)
class Formation:
    """A formation of ``n_agents`` agents; see the module docstring for the matrices."""

    name: str
    a_fm: Tensor  # (N, N) desired pairwise distances
    a_gfm: Tensor  # (N,) desired distance of each agent to the goal
    edge_mask: Tensor  # (N, N) bool, symmetric, False on the diagonal
    offsets: Tensor | None = None  # (N, 2) slot offsets from the goal, when known

    @property
    def n_agents(self) -> int:
        return self.a_fm.shape[-1]

    @property
    def n_edges(self) -> int:
        return int(self.edge_mask.sum().item()) // 2

    def to(self, device: torch.device | str) -> "Formation":
        move = lambda t: None if t is None else t.to(device)  # noqa: E731
        return Formation(self.name, move(self.a_fm), move(self.a_gfm), move(self.edge_mask), move(self.offsets))


# --------------------------------------------------------------------------------------------
# Unit shapes: functions n -> offsets (N, 2), any scale (rescaled afterwards to the spacing).
# --------------------------------------------------------------------------------------------


def _v_shape(n: int) -> Tensor:
    """Apex (agent 0) on the goal, wings trailing at +-45 degrees: agents 2k-1, 2k on rank k."""
    half_angle = math.radians(45.0)
    points = [(0.0, 0.0)]
    for rank in range(1, (n - 1) // 2 + 1):
        back, side = -rank * math.cos(half_angle), rank * math.sin(half_angle)
        points += [(back, side), (back, -side)]
    return torch.tensor(points)


def _x_shape(n: int) -> Tensor:
    """Agent 0 on the goal, four diagonal arms of (n - 1) / 4 agents each."""
    points = [(0.0, 0.0)]
    for rank in range(1, (n - 1) // 4 + 1):
        for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
            points.append((sx * rank, sy * rank))
    return torch.tensor(points)


def _diamond_shape(n: int) -> Tensor:
    """n agents evenly spaced on the outline of a rhombus (square turned 45 degrees) around the goal,
    starting at its front vertex; for even n the shape is symmetric about the direction of travel."""
    t = torch.arange(n) * (4.0 / n)  # position along the perimeter, in side lengths
    corners = torch.tensor([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 0.0]])
    side = t.floor().long()
    frac = (t - side).unsqueeze(-1)
    return corners[side] * (1 - frac) + corners[side + 1] * frac


def _line_shape(n: int) -> Tensor:
    """A line abreast, centred on the goal."""
    x = torch.arange(n, dtype=torch.float32) - (n - 1) / 2
    return torch.stack([torch.zeros(n), x], dim=-1)


def _circle_shape(n: int) -> Tensor:
    """A regular polygon around the goal."""
    angle = torch.arange(n) * (2 * math.pi / n)
    return torch.stack([angle.cos(), angle.sin()], dim=-1)


def _grid_shape(n: int) -> Tensor:
    """The first n cells, row by row, of the smallest square-ish grid that holds n, centred on the goal."""
    cols = math.ceil(math.sqrt(n))
    idx = torch.arange(n)
    points = torch.stack([-(idx // cols).float(), (idx % cols).float()], dim=-1)
    return points - points.mean(dim=0)


def _random_shape(n: int) -> Tensor:
    """n slots at random, the same for every n: n of the G x G cells of a grid with G = ceil(sqrt(1.5 n)) (a third
    of them left empty, so the outline and the holes are irregular), each slot jittered by up to 0.3 of a cell per axis
    (any two at least 0.4 apart before rescaling to the spacing). Seeded by n: a fixed shape that no mixture trains on."""
    gen = torch.Generator().manual_seed(n)
    g = math.ceil(math.sqrt(1.5 * n))
    cells = torch.randperm(g * g, generator=gen)[:n]
    points = torch.stack([cells // g, cells % g], dim=-1).float() + 0.6 * (torch.rand(n, 2, generator=gen) - 0.5)
    return points - points.mean(dim=0)


@dataclass(frozen=True)
class _ShapeSpec:
    build: Callable[[int], Tensor]
    accepts: Callable[[int], bool]
    counts: str  # human description of the agent counts it takes
    default_n: int


BUILTIN_SHAPES: dict[str, _ShapeSpec] = {
    "v": _ShapeSpec(_v_shape, lambda n: n >= 3 and n % 2 == 1, "odd N >= 3 (paper: 3)", 3),
    "x": _ShapeSpec(_x_shape, lambda n: n >= 5 and (n - 1) % 4 == 0, "N = 4k + 1 >= 5 (paper: 5)", 5),
    "diamond": _ShapeSpec(_diamond_shape, lambda n: n >= 4 and n % 2 == 0, "even N >= 4 (paper: 10)", 10),
    "line": _ShapeSpec(_line_shape, lambda n: n >= 2, "N >= 2", 4),
    "circle": _ShapeSpec(_circle_shape, lambda n: n >= 3, "N >= 3", 6),
    "grid": _ShapeSpec(_grid_shape, lambda n: n >= 2, "N >= 2", 4),
    "random": _ShapeSpec(_random_shape, lambda n: n >= 2, "N >= 2", 20),
}


# --------------------------------------------------------------------------------------------
# Construction and validation
# --------------------------------------------------------------------------------------------


def _complete_graph(n: int) -> Tensor:
    return ~torch.eye(n, dtype=torch.bool)


def _min_pairwise_distance(offsets: Tensor) -> tuple[float, int, int]:
    dist = torch.cdist(offsets, offsets).masked_fill(torch.eye(len(offsets), dtype=torch.bool), float("inf"))
    flat = int(dist.argmin())
    i, j = divmod(flat, len(offsets))
    return float(dist[i, j]), i, j


def _check_slots(offsets: Tensor, min_distance: float) -> None:
    if offsets.ndim != 2 or offsets.shape[-1] != 2 or offsets.shape[0] < 2:
        raise FormationError(f"formation points must be a list of at least two (x, y) pairs, got shape {tuple(offsets.shape)}")
    if not torch.isfinite(offsets).all():
        raise FormationError("formation points must be finite")
    d, i, j = _min_pairwise_distance(offsets)
    if d < min_distance:
        what = "duplicate slots" if d == 0 else f"slots {d:.3g} apart, closer than d_safe = {min_distance:g}"
        raise FormationError(f"formation has {what}: agents {i} and {j} at {offsets[i].tolist()} and {offsets[j].tolist()}")


def _check_matrices(a_fm: Tensor, a_gfm: Tensor, min_distance: float) -> None:
    n = a_fm.shape[0]
    if a_fm.ndim != 2 or a_fm.shape != (n, n) or n < 2:
        raise FormationError(f"A_FM must be a square N x N matrix with N >= 2, got shape {tuple(a_fm.shape)}")
    if a_gfm.shape != (n,):
        raise FormationError(f"A_GFM must have one entry per agent ({n}), got shape {tuple(a_gfm.shape)}")
    if not (torch.isfinite(a_fm).all() and torch.isfinite(a_gfm).all()):
        raise FormationError("A_FM and A_GFM must be finite")
    if not torch.allclose(a_fm, a_fm.T):
        i, j = divmod(int((a_fm - a_fm.T).abs().argmax()), n)
        raise FormationError(f"A_FM is not symmetric: A_FM[{i}][{j}] = {a_fm[i, j]:g} but A_FM[{j}][{i}] = {a_fm[j, i]:g}")
    if (a_fm < 0).any() or (a_gfm < 0).any():
        raise FormationError("A_FM and A_GFM must be non-negative distances")
    if (a_fm.diagonal() != 0).any():
        raise FormationError("A_FM must be zero on its diagonal (an agent's distance to itself)")
    off_diag = a_fm.masked_fill(torch.eye(n, dtype=torch.bool), float("inf"))
    if (off_diag < min_distance).any():
        i, j = divmod(int(off_diag.argmin()), n)
        raise FormationError(f"A_FM[{i}][{j}] = {a_fm[i, j]:g} asks agents {i} and {j} to stand closer than d_safe = {min_distance:g}")


def from_offsets(name: str, offsets: Tensor, min_distance: float = 0.0) -> Formation:
    """A formation from slot offsets ``(N, 2)`` relative to the goal."""
    offsets = torch.as_tensor(offsets, dtype=torch.float32)
    _check_slots(offsets, min_distance)
    n = offsets.shape[0]
    return Formation(
        name=name,
        a_fm=torch.cdist(offsets, offsets),
        a_gfm=offsets.norm(dim=-1),
        edge_mask=_complete_graph(n),
        offsets=offsets,
    )


def from_matrices(name: str, a_fm, a_gfm, min_distance: float = 0.0) -> Formation:
    """A formation from explicit ``A_FM`` ``(N, N)`` and ``A_GFM`` ``(N,)``."""
    a_fm = torch.as_tensor(a_fm, dtype=torch.float32)
    a_gfm = torch.as_tensor(a_gfm, dtype=torch.float32)
    _check_matrices(a_fm, a_gfm, min_distance)
    return Formation(name=name, a_fm=a_fm, a_gfm=a_gfm, edge_mask=_complete_graph(a_fm.shape[0]))


def make_formation(
    name: str,
    n_agents: int | None = None,
    spacing: float = 2.0,
    *,
    points: Sequence[Sequence[float]] | None = None,
    a_fm: Sequence[Sequence[float]] | None = None,
    a_gfm: Sequence[float] | None = None,
    d_safe: float = 1.0,
) -> Formation:
    """Build a formation by name.

    Args:
        name: a built-in shape (``v``, ``x``, ``diamond``, ``line``, ``circle``, ``grid``) or ``custom``.
        n_agents: number of agents (built-ins); ``None`` takes the shape's paper/default count.
        spacing: distance between the two closest slots of a built-in shape.
        points: ``custom`` only, slot offsets ``[[x, y], ...]`` relative to the goal.
        a_fm: ``custom`` only, an explicit ``(N, N)`` matrix of slot distances instead of ``points``.
        a_gfm: ``custom`` only, with ``a_fm``: the ``(N,)`` distances of the slots to the goal.
        d_safe: slots (or A_FM entries) closer than this are rejected: they would force a collision.
    """
    if name == "custom":
        if (points is None) == (a_fm is None):
            raise FormationError("formation 'custom' needs either 'points' or both 'a_fm' and 'a_gfm'")
        if points is not None:
            formation = from_offsets("custom", points, d_safe)
        else:
            if a_gfm is None:
                raise FormationError("formation 'custom' with 'a_fm' also needs 'a_gfm'")
            formation = from_matrices("custom", a_fm, a_gfm, d_safe)
        if n_agents is not None and n_agents != formation.n_agents:
            raise FormationError(f"formation 'custom' defines {formation.n_agents} agents but n_agents = {n_agents}")
        return formation

    if name not in BUILTIN_SHAPES:
        known = ", ".join([*BUILTIN_SHAPES, "custom"])
        raise FormationError(f"unknown formation '{name}'; known formations: {known}")
    spec = BUILTIN_SHAPES[name]
    n = spec.default_n if n_agents is None else int(n_agents)
    if not spec.accepts(n):
        raise FormationError(f"formation '{name}' cannot take n_agents = {n}; it takes {spec.counts}")
    if spacing < d_safe:
        raise FormationError(f"formation spacing = {spacing:g} is below d_safe = {d_safe:g}: the slots themselves would collide")
    unit = spec.build(n).float()
    closest, _, _ = _min_pairwise_distance(unit)
    return from_offsets(name, unit * (spacing / closest), d_safe)
