"""Measuring a state: the errors of the rings and formation edges (judged at d_wp), each agent's distance
to its slot, the contacts, and the distances to obstacles. Pure functions of the state and the team."""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

import formation.task.reward as R
from formation.task.teams import Team

__all__ = ["Errors", "measure_errors", "obstacle_distances"]


class Errors(NamedTuple):
    """What a state ``(E, N, 2)`` is off by: ``ring_error`` ``(E, N)`` (|distance to the goal - A_GFM|),
    ``edge_error`` ``(E, N, N)`` (|pairwise distance - A_FM|), ``edge_error_sum`` ``(E, N)`` over each agent's edges,
    ``collisions`` ``(E, N)`` (others closer than d_safe), ``slot_error`` ``(E, N)`` (distance to its own slot; None
    when not asked for); the team conditions ``rings`` and ``formation`` ``(E,)`` bool, at d_wp."""

    ring_error: Tensor
    edge_error: Tensor
    edge_error_sum: Tensor
    collisions: Tensor
    slot_error: Tensor | None
    rings: Tensor
    formation: Tensor


def measure_errors(
    positions: Tensor, goal: Tensor, pair_dist: Tensor, team: Team, *, d_wp: float, d_safe: float, with_slots: bool = False, fit_slots: bool = True
) -> Errors:
    """The ``Errors`` of ``positions`` ``(E, N, 2)`` for ``goal`` ``(E, 2)``, ``pair_dist`` ``(E, N, N)`` its pairwise
    distances; ``with_slots``: also each agent's slot error, slots rotated about the goal to fit (``fit_slots``)
    or at goal + offset."""
    active, edges = team.active, team.edges
    edge_error = (pair_dist - team.a_fm).abs()
    ring_error = (R.goal_distances(positions, goal) - team.a_gfm).abs()
    rings = R.rings_reached_from_errors(ring_error, active, d_wp)
    formation = R.formation_reached_from_errors(edge_error, ring_error, active, d_wp, edges)
    slot_error = R.slot_errors(positions, goal, team.offsets, active, fit_slots) if with_slots else None
    return Errors(ring_error, edge_error, R.edge_error_sums(edge_error, edges), R.collision_counts(pair_dist, d_safe), slot_error, rings, formation)


def obstacle_distances(positions: Tensor, obstacles: Tensor) -> Tensor:
    """``(E, N, M)`` distance from each agent ``(E, N, 2)`` to each obstacle's centre ``(E, M, 3)``."""
    return torch.linalg.vector_norm(positions.unsqueeze(2) - obstacles[..., :2].unsqueeze(1), dim=-1)
