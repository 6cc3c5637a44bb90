"""The slots handed out again when agents stop (``env.reassign_on_failure``).

A stopped agent stands where it stopped: on a slot, beside one, or between a flying agent and its slot. Success counts
the flying agents only, so the slots the stopped agents take are the ones the formation leaves empty, and which ones
is free to choose: ``failure_reassignment`` leaves empty the slots beside a stopped agent (``slots_beside``), then
those whose straight path passes one too closely (``blocked_paths``), then the farthest ones, by pair swaps batched
over episodes.
"""

from __future__ import annotations

import torch
from torch import Tensor

from formation.task.teams import SEQUENTIAL_SWAPS_UP_TO, _greedy_rounds, swap_refined_assignment

__all__ = ["blocked_paths", "failure_reassignment", "slots_beside"]

#: elements of one (E, agent, slot, stopped) chunk of ``blocked_paths``: a 1,000-agent team checks its stopped agents a few at a time
CHUNK_ELEMENTS = 2**22


def blocked_paths(starts: Tensor, ends: Tensor, points: Tensor, present: Tensor, clearance: float) -> Tensor:
    """``(E, A, K)`` bool: whether the straight path from ``starts[:, a]`` ``(E, A, 2)`` to ``ends[:, k]`` ``(E, K, 2)``
    passes closer than ``clearance`` to one of the ``points`` ``(E, P, 2)`` that are ``present`` ``(E, P)``, and closer
    than it starts (by a tenth: a start beside a point blocks only the paths that go nearer)."""
    e, a, k = starts.shape[0], starts.shape[1], ends.shape[1]
    s_max = int(present.sum(-1).max()) if present.numel() else 0
    blocked = torch.zeros(e, a, k, dtype=torch.bool, device=starts.device)
    if s_max == 0:
        return blocked
    which = present.float().topk(s_max, dim=-1)  # the present points first: (E, S)
    points, valid = points.gather(1, which.indices.unsqueeze(-1).expand(e, s_max, 2)), which.values > 0
    start = starts[:, :, None, None, :]  # (E, A, 1, 1, 2)
    path = ends[:, None, :, None, :] - start  # (E, A, K, 1, 2)
    length2 = path.square().sum(-1).clamp_min(1e-12)
    chunk = max(1, CHUNK_ELEMENTS // max(1, e * a * k))
    for first in range(0, s_max, chunk):
        p = points[:, None, None, first : first + chunk, :]  # (E, 1, 1, s, 2)
        along = (((p - start) * path).sum(-1) / length2).clamp(0.0, 1.0)  # (E, A, K, s): the nearest point of the path
        gap2 = (start + along.unsqueeze(-1) * path - p).square().sum(-1)
        start_gap2 = (p - start).square().sum(-1)  # (E, A, 1, s)
        near = (gap2 < clearance * clearance) & (gap2 < 0.81 * start_gap2) & valid[:, None, None, first : first + chunk]
        blocked |= near.any(-1)
    return blocked


def slots_beside(slots: Tensor, points: Tensor, present: Tensor, clearance: float) -> Tensor:
    """``(E, K)`` bool: the ``slots`` ``(E, K, 2)`` closer than ``clearance`` to one of the ``points`` ``(E, P, 2)`` that
    are ``present`` ``(E, P)``."""
    return (torch.cdist(slots, points) < clearance).logical_and(present.unsqueeze(-2)).any(-1)


def failure_reassignment(positions: Tensor, slots: Tensor, cooperative: Tensor, stopped: Tensor, clearance: float) -> Tensor:
    """``(E, N)`` long: the slots assigned again when agents stop, from where the agents are now, ``positions``
    ``(E, N, 2)``; slot k at ``slots[:, k]``, ``cooperative`` ``(E, N)`` the agents that fly a slot (present, not
    scripted: their slots are the ones shared; scripted agents keep their own), ``stopped`` ``(E, N)`` those of them
    that have stopped.

    A flying agent's cost of a slot is, first, whether the slot lies within ``clearance`` of a stopped agent
    (``slots_beside``, weight 3) and whether its straight path passes one that closely (``blocked_paths``, weight 1):
    a policy gives way to a neighbour from that distance on, so it would stop short of such a slot, or wait behind
    the stopped agent; then its distance. A stopped agent's slot is one the formation leaves empty.

    The stopped agents take the slots nearest to them first, the flying agents the rest by that cost (greedy); then
    two cooperative agents swap slots while that lowers the flying agents' summed cost, the squared distance in place
    of the distance (:func:`swap_refined_assignment`, a stopped agent costing nothing on any slot).
    """
    e, n = positions.shape[:2]
    cooperative, stopped = cooperative.expand(e, n), stopped.expand(e, n) & cooperative.expand(e, n)
    flying = cooperative & ~stopped
    distance = torch.cdist(positions, slots)  # (E, agent, slot)
    if n > SEQUENTIAL_SWAPS_UP_TO:  # where swap_refined_assignment works in float64: the penalty must not round the trips away
        distance = distance.double()
    # a slot beside a stopped agent outweighs two paths past one: a policy stops short of it, but may go round one
    blocked = blocked_paths(positions, slots, positions, stopped, clearance) + 3.0 * slots_beside(slots, positions, stopped, clearance).unsqueeze(1)
    allowed = cooperative.unsqueeze(-1) & cooperative.unsqueeze(-2)
    longest = distance.masked_fill(~allowed, 0.0).flatten(1).amax(-1)[:, None, None]  # (E, 1, 1)
    # nearest-first: every stopped agent's pair before every flying agent's, and a flying agent's blocked pairs last
    first = torch.where(stopped.unsqueeze(-1), distance, distance + (longest + 1.0) * (1.0 + blocked))
    slot_of = _greedy_rounds(first.masked_fill(~allowed, float("inf")))
    # lexicographic: a swap changes two agents' squared trips, so a penalty above twice the longest outweighs them
    trip = distance.square()
    cost = torch.where(flying.unsqueeze(-1), trip + (2.0 * longest.square() + 1.0) * blocked, torch.zeros_like(trip))
    return swap_refined_assignment(positions, slots, cooperative, slot_of, cost=cost)
