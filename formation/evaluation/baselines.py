"""Classical decentralized distance-based formation controller: the bar the learned policy must beat.

Each agent descends the gradient of the potential

    V_i = k_f sum_j (|p_i - p_j|^2 - A_FM_ij^2)^2 + k_g (|p_i - p_g|^2 - A_GFM_i^2)^2

(the standard distance-based formation potential of the control literature, with the goal
distance as one more "edge"), plus a repulsion inside ``r_rep`` of any other agent, and the
command is clipped to ``v_max`` in norm. It uses exactly the A_FM and A_GFM of the RL policy and
the same information (positions of the agents and the goal). Where the env assigns slots to agents
(``env.slot_assignment`` greedy or swap: ``("agents", "slot")``, which the policy is told too), agent i
takes slot slot_i's rows of A_FM and A_GFM, so it is scored against the formation it was asked for.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModule
from torch import Tensor, nn

from formation.task.shapes import Formation

__all__ = ["ClassicalGains", "DistanceFormationController", "make_classical_policy"]


@dataclass
class ClassicalGains:
    k_f: float = 0.03  # formation gain
    k_g: float = 0.1  # goal-distance gain
    k_r: float = 10.0  # repulsion gain
    r_rep: float = 1.5  # repulsion radius (> d_safe)


class DistanceFormationController(nn.Module):
    """``positions`` ``(..., N, 2)``, ``goal`` ``(..., 2)``, optionally ``slot`` ``(..., N)`` (agent i flies
    slot ``slot[..., i]``; None: slot i) -> velocity commands ``(..., N, 2)``."""

    def __init__(self, formation: Formation, v_max: float, gains: ClassicalGains | None = None) -> None:
        super().__init__()
        self.gains = gains or ClassicalGains()
        self.v_max = v_max
        edges = formation.edge_mask & ~torch.eye(formation.n_agents, dtype=torch.bool, device=formation.a_fm.device)
        self.register_buffer("a_fm_sq", formation.a_fm**2)
        self.register_buffer("a_gfm_sq", formation.a_gfm**2)
        self.register_buffer("edges", edges.float())

    def forward(self, positions: Tensor, goal: Tensor, slot: Tensor | None = None) -> Tensor:
        g = self.gains
        a_fm_sq, a_gfm_sq, edges = self.a_fm_sq, self.a_gfm_sq, self.edges
        if slot is not None:  # row i of every matrix is slot_i's: (..., N, N) and (..., N)
            a_gfm_sq = a_gfm_sq[slot]
            a_fm_sq = a_fm_sq[slot.unsqueeze(-1), slot.unsqueeze(-2)]
            edges = edges[slot.unsqueeze(-1), slot.unsqueeze(-2)]
        diff = positions.unsqueeze(-2) - positions.unsqueeze(-3)  # (..., N, N, 2): p_i - p_j
        dist_sq = (diff**2).sum(-1)
        formation_grad = 4 * (((dist_sq - a_fm_sq) * edges).unsqueeze(-1) * diff).sum(-2)
        to_goal = positions - goal.unsqueeze(-2)
        goal_grad = 4 * ((to_goal**2).sum(-1) - a_gfm_sq).unsqueeze(-1) * to_goal
        dist = dist_sq.clamp_min(1e-9).sqrt()
        n = positions.shape[-2]
        near = (dist < g.r_rep) & ~torch.eye(n, dtype=torch.bool, device=positions.device)
        push = torch.where(near, (1 / dist - 1 / g.r_rep) / dist, torch.zeros_like(dist))
        repulsion = (push.unsqueeze(-1) * diff).sum(-2)
        command = -g.k_f * formation_grad - g.k_g * goal_grad + g.k_r * repulsion
        speed = torch.linalg.vector_norm(command, dim=-1, keepdim=True)
        return command * (self.v_max / speed.clamp_min(self.v_max))  # clip the norm to v_max


def make_classical_policy(formation: Formation, v_max: float, gains: ClassicalGains | None = None, assigned_slots: bool = False) -> TensorDictModule:
    """The controller as a TensorDict policy: ``("agents", "position")``, ``"goal"`` (and, with
    ``assigned_slots``, the env's ``("agents", "slot")``) -> ``("agents", "action")``."""
    return TensorDictModule(
        DistanceFormationController(formation, v_max, gains),
        in_keys=[("agents", "position"), "goal", *([("agents", "slot")] if assigned_slots else [])],
        out_keys=[("agents", "action")],
    )
