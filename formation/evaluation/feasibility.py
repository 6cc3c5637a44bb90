"""Slots no one can hold: an episode counted so was infeasible, not failed by the policy (the metrics'
``infeasible_slots``, :mod:`formation.evaluation.metrics`)."""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["infeasible_slots", "slots_beside_stopped"]


def slots_beside_stopped(slots: Tensor, positions: Tensor, active: Tensor, stopped: Tensor, d_safe: float) -> Tensor:
    """``(E,)`` float: the ``active`` ``(E, N)`` agents whose slot, ``slots`` ``(E, N, 2)`` (agent-indexed), lies closer
    than ``d_safe`` to a ``stopped`` ``(E, N)`` agent standing at ``positions`` ``(E, N, 2)``. The reassignment gives
    such slots to the stopped agents while there are enough of them (``formation.task.reassignment``); beyond that no
    one can hold them, and the episode was infeasible, not failed by the policy."""
    beside = (torch.cdist(slots, positions) < d_safe) & stopped.unsqueeze(-2)  # (E, agent's slot, stopped agent)
    return (beside.any(-1) & active).sum(-1).float()


def infeasible_slots(a_gfm: Tensor, active: Tensor, intruders: Tensor, d_safe: float) -> Tensor:
    """``(E,)`` float: the cooperative agents whose slot no one can take, for ``a_gfm`` ``(..., N)`` (agent-indexed: each
    agent's slot), ``active`` ``(..., N)`` and ``intruders`` ``(E, N)`` bool (present non-cooperative agents): a slot
    closer than d_safe to the goal, where the intruders park. Swap and greedy slots give such slots to the intruders
    (``teams.parked_slots_to_intruders``): a count above 0 says an episode was infeasible, not that the policy failed."""
    e, n = intruders.shape
    blocked = (active.expand(e, n) & (a_gfm.expand(e, n) < d_safe)).sum(-1)
    return (blocked * intruders.any(-1)).float()
