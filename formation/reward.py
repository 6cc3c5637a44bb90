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
    "reward_terms_from_errors",
    "formation_reached_from_errors",
    "rings_reached_from_errors",
    "team_reward_terms_from_errors",
    "rings_reached",
    "formation_reached",
    "team_reward_terms",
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


def reward_terms_from_errors(
    pair_dist: Tensor,
    edge_error: Tensor,
    ring_error: Tensor,
    *,
    r_goal: float = 10.0,
    r_collision: float = -50.0,
    d_wp: float = 0.5,
    d_safe: float = 1.0,
    c_f: float = -0.1,
    c_g: float = -0.1,
    edge_mask: Tensor | None = None,
) -> RewardTerms:
    """Eq. 5-7 from ``pair_dist`` ``(..., N, N)``, ``edge_error`` = | |p_i - p_j| - A_FM_ij | ``(..., N, N)``
    and ``ring_error`` = |d_g - A_GFM_i| ``(..., N)`` (the environment computes them once per step)."""
    n = pair_dist.shape[-1]
    r_g = torch.where(ring_error < d_wp, torch.full_like(ring_error, r_goal), (c_g / n) * ring_error)
    eye = torch.eye(n, dtype=torch.bool, device=pair_dist.device)
    edges = ~eye if edge_mask is None else edge_mask.to(device=pair_dist.device, dtype=torch.bool) & ~eye
    r_f = (c_f / n) * (edge_error * edges).sum(-1)
    r_c = r_collision * ((pair_dist < d_safe) & ~eye).sum(-1).to(pair_dist.dtype)
    return RewardTerms(r_g, r_f, r_c)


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
    pair_dist = pairwise_distances(positions)
    return reward_terms_from_errors(
        pair_dist,
        (pair_dist - a_fm).abs(),
        (goal_distances(positions, goal) - a_gfm).abs(),
        r_goal=r_goal,
        r_collision=r_collision,
        d_wp=d_wp,
        d_safe=d_safe,
        c_f=c_f,
        c_g=c_g,
        edge_mask=edge_mask,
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
    edge_ok = (edge_error < d_wp) | ~edges
    return rings_reached_from_errors(ring_error, active, d_wp) & edge_ok.flatten(-2).all(-1)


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
    """The variant that learns: eq. 5 without its per-agent ring bonus, plus a team bonus.

    r_G = (c_g / N) |d_g - A_GFM_i| everywhere (no reward for sitting on one's own ring), plus
    r_goal for every agent on a step where ``team_done`` ``(...)`` holds (typically
    :func:`formation_reached`). r_F and r_C are the paper's eq. 6 and 7. With the episode ending on
    the team condition, the bonus is paid exactly once.
    """
    return team_reward_terms_from_errors(
        pair_dist, (pair_dist - a_fm).abs(), (goal_dist - a_gfm).abs(), team_done,
        r_goal=r_goal, r_collision=r_collision, d_safe=d_safe, c_f=c_f, c_g=c_g, edge_mask=edge_mask,
    )


def team_reward_terms_from_errors(
    pair_dist: Tensor,
    edge_error: Tensor,
    ring_error: Tensor,
    team_done: Tensor,
    *,
    r_goal: float = 10.0,
    r_collision: float = -50.0,
    d_safe: float = 1.0,
    c_f: float = -0.1,
    c_g: float = -0.1,
    edge_mask: Tensor | None = None,
) -> RewardTerms:
    """:func:`team_reward_terms` from precomputed errors (see :func:`reward_terms_from_errors`)."""
    n = pair_dist.shape[-1]
    paper = reward_terms_from_errors(
        pair_dist, edge_error, ring_error, r_goal=r_goal, r_collision=r_collision,
        d_wp=0.0, d_safe=d_safe, c_f=c_f, c_g=c_g, edge_mask=edge_mask,
    )  # d_wp = 0: the ring branch of eq. 5 never fires, leaving the shaping term everywhere
    bonus = r_goal * team_done.to(pair_dist.dtype).unsqueeze(-1).expand(*team_done.shape, n)
    return RewardTerms(paper.goal + bonus, paper.formation, paper.collision)
