"""The reward of the paper (equations 4-7) and the team variant that learns.

Every function is pure and batched over any leading dimensions ``...``:
``positions`` ``(..., N, 2)``, ``goal`` ``(..., 2)``, ``a_fm`` ``(N, N)`` or ``(..., N, N)``,
``a_gfm`` ``(N,)`` or ``(..., N)``. Rewards are per agent, ``(..., N)``.

Defaults are the constants of the paper's Table 1.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

__all__ = [
    "RewardTerms",
    "pairwise_distances",
    "goal_distances",
    "formation_reward",
    "formation_reward_terms",
    "edge_error_sums",
    "collision_counts",
    "reward_terms_from_sums",
    "formation_reached_from_errors",
    "rings_reached_from_errors",
    "rings_reached",
    "formation_reached",
    "team_reward_terms",
    "slot_targets",
    "slot_errors",
    "proximity_sums",
    "obstacle_proximity_sums",
]


class RewardTerms(NamedTuple):
    """The three terms of eq. 4, each ``(..., N)``."""

    goal: Tensor  # r_G, eq. 5
    formation: Tensor  # r_F, eq. 6
    collision: Tensor  # r_C, eq. 7

    def total(self) -> Tensor:
        return self.goal + self.formation + self.collision


def pairwise_distances(positions: Tensor) -> Tensor:
    """``(..., N, 2)`` -> ``(..., N, N)`` Euclidean distances.

    cdist's default matmul path loses precision for nearby points, and the collision test
    ``< d_safe`` must be exact: the direct path is exact, and 3x faster than a norm of differences.
    """
    return torch.cdist(positions, positions, compute_mode="donot_use_mm_for_euclid_dist")


def goal_distances(positions: Tensor, goal: Tensor) -> Tensor:
    """``(..., N, 2)``, ``(..., 2)`` -> ``(..., N)`` distance d_g of each agent to the goal."""
    return torch.linalg.vector_norm(positions - goal.unsqueeze(-2), dim=-1)


def _off_diagonal(n: int, device, edge_mask: Tensor | None) -> Tensor:
    eye = torch.eye(n, dtype=torch.bool, device=device)
    return ~eye if edge_mask is None else (edge_mask.to(device=device, dtype=torch.bool) & ~eye)


def edge_error_sums(edge_error: Tensor, edge_mask: Tensor | None = None) -> Tensor:
    """``(..., N, N)`` edge errors | |p_i - p_j| - A_FM_ij | -> ``(..., N)`` their sum over the
    formation-graph edges j != i of each agent (eq. 6 without its weight)."""
    n = edge_error.shape[-1]
    edges = _off_diagonal(n, edge_error.device, edge_mask)
    return torch.where(edges, edge_error, 0.0).sum(-1)  # not a product with the mask made floats: 1.6x faster at (20, 1000, 1000)


def collision_counts(pair_dist: Tensor, d_safe: float = 1.0) -> Tensor:
    """``(..., N, N)`` pairwise distances -> ``(..., N)`` number of others closer than d_safe (float)."""
    n = pair_dist.shape[-1]
    others = ~torch.eye(n, dtype=torch.bool, device=pair_dist.device)
    return ((pair_dist < d_safe) & others).sum(-1, dtype=pair_dist.dtype)  # summed as floats: a bool sum goes through int64, 1.7x slower


def reward_terms_from_sums(
    ring_error: Tensor,
    edge_error_sum: Tensor,
    collision_count: Tensor,
    *,
    r_goal: float = 10.0,
    r_collision: float = -50.0,
    d_wp: float = 0.5,
    c_f: float = -0.1,
    c_g: float = -0.1,
    team_done: Tensor | None = None,
    team_size: Tensor | None = None,
) -> RewardTerms:
    """Eq. 5-7 from per-agent quantities, each ``(..., N)``: ``ring_error`` = |d_g - A_GFM_i|,
    ``edge_error_sum`` (:func:`edge_error_sums`), ``collision_count`` (:func:`collision_counts`).
    The weights c_g, c_f are divided by N, or by ``team_size`` ``(..., 1)`` (padded teams of a mixture).

    With ``team_done`` ``(...)`` bool, the team variant that learns: eq. 5 loses its per-agent ring
    bonus (the shaping (c_g / N) |d_g - A_GFM_i| applies everywhere), and every agent gets r_goal
    on a step where ``team_done`` holds (typically :func:`formation_reached`). With the episode
    ending on that condition the bonus is paid exactly once.
    """
    n = ring_error.shape[-1] if team_size is None else team_size
    shaping = (c_g / n) * ring_error
    if team_done is None:
        r_g = torch.where(ring_error < d_wp, torch.full_like(ring_error, r_goal), shaping)
    else:
        r_g = shaping + r_goal * team_done.to(ring_error.dtype).unsqueeze(-1)
    return RewardTerms(r_g, (c_f / n) * edge_error_sum, r_collision * collision_count)


def formation_reward_terms(
    positions: Tensor,
    goal: Tensor,
    a_fm: Tensor,
    a_gfm: Tensor,
    *,
    r_goal: float = 10.0,
    r_collision: float = -50.0,
    d_wp: float = 0.5,
    d_safe: float = 1.0,
    c_f: float = -0.1,
    c_g: float = -0.1,
    edge_mask: Tensor | None = None,
) -> RewardTerms:
    """The terms r_G, r_F, r_C of eq. 4-7, each ``(..., N)``; see :func:`formation_reward`."""
    return _terms_from_distances(
        pairwise_distances(positions),
        goal_distances(positions, goal),
        a_fm,
        a_gfm,
        r_goal=r_goal,
        r_collision=r_collision,
        d_wp=d_wp,
        d_safe=d_safe,
        c_f=c_f,
        c_g=c_g,
        edge_mask=edge_mask,
    )


def _terms_from_distances(
    pair_dist: Tensor, goal_dist: Tensor, a_fm: Tensor, a_gfm: Tensor, *, d_safe: float, edge_mask: Tensor | None, **constants
) -> RewardTerms:
    """:func:`reward_terms_from_sums` from ``pair_dist`` ``(..., N, N)`` and ``goal_dist`` ``(..., N)``."""
    return reward_terms_from_sums(
        (goal_dist - a_gfm).abs(),
        edge_error_sums((pair_dist - a_fm).abs(), edge_mask),
        collision_counts(pair_dist, d_safe),
        **constants,
    )


def formation_reward(
    positions: Tensor,
    goal: Tensor,
    a_fm: Tensor,
    a_gfm: Tensor,
    *,
    r_goal: float = 10.0,
    r_collision: float = -50.0,
    d_wp: float = 0.5,
    d_safe: float = 1.0,
    c_f: float = -0.1,
    c_g: float = -0.1,
    edge_mask: Tensor | None = None,
) -> Tensor:
    """The paper's reward r_i = r_G + r_F + r_C (eq. 4-7), ``(..., N)``.

    * r_G = r_goal if |d_g - A_GFM_i| < d_wp, else (c_g / N) |d_g - A_GFM_i|       (eq. 5)
    * r_F = (c_f / N) sum_{j != i, (i, j) in edges} | |p_i - p_j| - A_FM_ij |      (eq. 6)
    * r_C = r_collision * #{j != i : |p_i - p_j| < d_safe}                          (eq. 7)
    """
    return formation_reward_terms(
        positions,
        goal,
        a_fm,
        a_gfm,
        r_goal=r_goal,
        r_collision=r_collision,
        d_wp=d_wp,
        d_safe=d_safe,
        c_f=c_f,
        c_g=c_g,
        edge_mask=edge_mask,
    ).total()


def rings_reached(goal_dist: Tensor, a_gfm: Tensor, active: Tensor, d_wp: float = 0.5) -> Tensor:
    """The paper's terminal condition: every active agent within d_wp of its goal distance.

    ``goal_dist`` ``(..., N)``, ``active`` ``(N,)`` bool (cooperative agents) -> ``(...)`` bool.
    """
    return rings_reached_from_errors((goal_dist - a_gfm).abs(), active, d_wp)


def formation_reached(
    pair_dist: Tensor,
    goal_dist: Tensor,
    a_fm: Tensor,
    a_gfm: Tensor,
    active: Tensor,
    d_wp: float = 0.5,
    edge_mask: Tensor | None = None,
) -> Tensor:
    """Rings reached and every formation edge between active agents within d_wp of its length.

    ``pair_dist`` ``(..., N, N)``, ``goal_dist`` ``(..., N)``, ``active`` ``(N,)`` bool -> ``(...)`` bool.
    """
    return formation_reached_from_errors((pair_dist - a_fm).abs(), (goal_dist - a_gfm).abs(), active, d_wp, edge_mask)


def rings_reached_from_errors(ring_error: Tensor, active: Tensor, d_wp: float = 0.5) -> Tensor:
    """:func:`rings_reached` from ``ring_error`` = |d_g - A_GFM| ``(..., N)``."""
    return ((ring_error < d_wp) | ~active).all(-1)


def formation_reached_from_errors(
    edge_error: Tensor, ring_error: Tensor, active: Tensor, d_wp: float = 0.5, edge_mask: Tensor | None = None
) -> Tensor:
    """:func:`formation_reached` from ``edge_error`` ``(..., N, N)`` and ``ring_error`` ``(..., N)``."""
    n = edge_error.shape[-1]
    edges = _off_diagonal(n, edge_error.device, edge_mask) & active.unsqueeze(-1) & active.unsqueeze(-2)
    worst_edge = torch.where(edges, edge_error, 0.0).flatten(-2).amax(-1)
    return rings_reached_from_errors(ring_error, active, d_wp) & (worst_edge < d_wp)


def team_reward_terms(
    pair_dist: Tensor,
    goal_dist: Tensor,
    a_fm: Tensor,
    a_gfm: Tensor,
    team_done: Tensor,
    *,
    r_goal: float = 10.0,
    r_collision: float = -50.0,
    d_safe: float = 1.0,
    c_f: float = -0.1,
    c_g: float = -0.1,
    edge_mask: Tensor | None = None,
) -> RewardTerms:
    """The variant that learns (see :func:`reward_terms_from_sums`) from ``pair_dist`` ``(..., N, N)``,
    ``goal_dist`` ``(..., N)`` and ``team_done`` ``(...)``; r_F and r_C are the paper's eq. 6 and 7."""
    return _terms_from_distances(
        pair_dist,
        goal_dist,
        a_fm,
        a_gfm,
        r_goal=r_goal,
        r_collision=r_collision,
        d_safe=d_safe,
        c_f=c_f,
        c_g=c_g,
        edge_mask=edge_mask,
        team_done=team_done,
    )


def slot_targets(positions: Tensor, goal: Tensor, offsets: Tensor, active: Tensor | None = None, fit_rotation: bool = True) -> Tensor:
    """``(..., N, 2)`` slot positions g + R(theta) o_i of the formation around the goal.

    ``positions`` ``(..., N, 2)``, ``goal`` ``(..., 2)``, ``offsets`` o ``(N, 2)`` or ``(..., N, 2)``, ``active``
    ``(N,)`` or ``(..., N)`` bool.
    With ``fit_rotation``, theta is the rotation about the goal that best fits the slots to the
    active agents' current positions in least squares (2-D Procrustes, closed form: theta =
    atan2(sum o x q, sum o . q) with q = p - g): the formation's orientation stays free, as in the
    paper's distance-only A_FM / A_GFM. Without it theta = 0 (orientation fixed in the world frame).
    """
    if not fit_rotation:
        return goal.unsqueeze(-2) + offsets
    q = positions - goal.unsqueeze(-2)
    ox, oy = offsets[..., 0], offsets[..., 1]
    weight = torch.ones_like(q[..., 0]) if active is None else active.to(q.dtype).expand_as(q[..., 0])
    cross = (weight * (ox * q[..., 1] - oy * q[..., 0])).sum(-1)
    dot = (weight * (ox * q[..., 0] + oy * q[..., 1])).sum(-1)
    theta = torch.atan2(cross, dot)
    cos, sin = theta.cos().unsqueeze(-1), theta.sin().unsqueeze(-1)
    rotated = torch.stack([cos * ox - sin * oy, sin * ox + cos * oy], dim=-1)
    return goal.unsqueeze(-2) + rotated


def slot_errors(positions: Tensor, goal: Tensor, offsets: Tensor, active: Tensor | None = None, fit_rotation: bool = True) -> Tensor:
    """``(..., N)`` distance of each agent to its slot (:func:`slot_targets`).

    A shaping signal beyond the paper: every agent's error depends on its own position (the
    fitted rotation only weakly on the others'), where eq. 6's pairwise sum depends on N - 1 others.
    All slot errors below d_wp / 2 imply every edge of A_FM and every ring of A_GFM within d_wp.
    """
    return torch.linalg.vector_norm(positions - slot_targets(positions, goal, offsets, active, fit_rotation), dim=-1)


def slot_bonus_shares(slot_error: Tensor, radius: float) -> Tensor:
    """``(..., N)`` slot errors -> ``(..., N)`` 1.0 for each agent within ``radius`` of its own slot, else 0.0:
    the share of the slot bonus it is paid (a step: the same pay anywhere inside)."""
    return (slot_error < radius).to(slot_error.dtype)


def proximity_sums(pair_dist: Tensor, d_safe: float = 1.0, d_near: float = 1.5) -> Tensor:
    """``(..., N, N)`` pairwise distances -> ``(..., N)`` sum over others j of how far inside the
    margin d_near agent j is, as a fraction of the margin: clamp((d_near - d_ij) / (d_near - d_safe), 0, 1).

    A shaping signal beyond the paper: eq. 7 is a cliff at d_safe that a critic must learn
    exactly; this ramp starts before it, so the action gradient points away from a collision
    while it can still be avoided. It is 1 per pair at d_safe and stays 1 inside it.
    """
    n = pair_dist.shape[-1]
    others = ~torch.eye(n, dtype=torch.bool, device=pair_dist.device)
    ramp = ((d_near - pair_dist) / (d_near - d_safe)).clamp(0.0, 1.0)
    return (ramp * others).sum(-1)


def obstacle_proximity_sums(obstacle_dist: Tensor, radii: Tensor, d_safe: float = 1.0, margin: float = 0.5) -> Tensor:
    """``(E, N, M)`` agent-to-obstacle centre distances and ``(E, M)`` radii -> ``(E, N)`` sum over the obstacles of
    ``proximity_sums``'s ramp on the clearance: 0 at ``margin`` from contact (an agent, a disc of diameter d_safe,
    touches an obstacle within its radius + d_safe / 2), 1 at contact and inside."""
    contact = radii.unsqueeze(1) + d_safe / 2
    return ((contact + margin - obstacle_dist) / margin).clamp(0.0, 1.0).sum(-1)
