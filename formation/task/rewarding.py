"""The reward and the end of an episode, from a state's ``Errors``.

The paper's eq. 4-7 (``formation.task.reward``: the ring bonus, the formation and goal terms, the collision
penalty) or the team variant (``reward.goal_bonus: team``), plus what the research kept beyond it: each
agent's distance to its slot (``reward.c_slot``), a bonus for holding it (``reward.slot_bonus``), a
near-miss ramp before the collision cliff (``reward.c_near``) and an obstacle penalty, on contact and on a near miss. The episode ends
on the rings, on rings and formation, or never (``reward.termination``).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

import formation.task.reward as R
from formation.config.schema import EnvConfig, GoalBonus, RewardConfig, SlotFrame, Termination, require
from formation.task.measuring import Errors, obstacle_distances
from formation.task.teams import Team

__all__ = ["Rewarder"]


class Rewarder:
    """``reward``: ``(E, N)`` per agent and its terms; ``terminated``: ``(E,)``; see the module docstring."""

    @staticmethod
    def check(reward: RewardConfig, env: EnvConfig, has_offsets: bool, name: str) -> None:
        """Reject the values of ``reward.*`` that the types cannot; ``has_offsets``: the formation ``name`` has slots."""
        require(
            (
                not reward.c_near or reward.d_near > env.d_safe,
                f"reward.d_near = {reward.d_near} must exceed env.d_safe = {env.d_safe} when reward.c_near != 0",
            ),
            (
                not env.obstacles.near_penalty or env.obstacles.near_margin > 0,
                f"env.obstacles.near_margin = {env.obstacles.near_margin} must be > 0 when env.obstacles.near_penalty != 0",
            ),
            (math.isfinite(reward.slot_bonus) and reward.slot_bonus >= 0, f"reward.slot_bonus = {reward.slot_bonus}: need a bonus >= 0 (0 = off)"),
        )
        for key in ("c_slot", "slot_bonus"):  # the terms measured from each agent's slot
            value = getattr(reward, key)
            require(
                (
                    not (value and not has_offsets),
                    f"reward.{key} = {value} needs slot offsets, and formation {name!r} "
                    f"was given only by its matrices: set reward.{key}=0 or give formation.points",
                )
            )

    def __init__(self, reward: RewardConfig, env: EnvConfig, mixed: bool) -> None:
        self.config, self.mixed = reward, mixed
        self.obstacle_penalty = env.obstacles.penalty if env.obstacles.count else 0.0
        self.obstacle_near_penalty = env.obstacles.near_penalty if env.obstacles.count else 0.0
        self.obstacle_near_margin = env.obstacles.near_margin
        self.termination = Termination(reward.termination)
        self.goal_bonus = GoalBonus(reward.goal_bonus)
        self.slot_frame = SlotFrame(reward.slot_frame)
        self.d_wp, self.d_safe = env.d_wp, env.d_safe  # the task's tolerance and collision distance
        #: half the tolerance: within it of its slot, an agent's rings and edges hold whatever the others do
        self.slot_bonus_radius = env.d_wp / 2

    @property
    def needs_slot_errors(self) -> bool:
        return bool(self.config.c_slot or self.config.slot_bonus)

    def reward(self, errors: Errors, pair_dist: Tensor, positions: Tensor, obstacles: Tensor, team: Team) -> tuple[Tensor, R.RewardTerms, Tensor]:
        """``(E, N)`` each agent's reward, its terms (goal, formation, collision) and the obstacle penalty ``(E, N)``.
        ``pair_dist`` ``(E, N, N)``, ``positions`` ``(E, N, 2)``, ``obstacles`` ``(E, M, 3)``; absent agents get 0."""
        rc = self.config
        terms = R.reward_terms_from_sums(
            errors.ring_error,
            errors.edge_error_sum,
            errors.collisions,
            r_goal=rc.r_goal,
            r_collision=rc.r_collision,
            d_wp=self.d_wp,
            c_f=rc.c_f,
            c_g=rc.c_g,
            team_done=errors.formation if self.goal_bonus is GoalBonus.team else None,
            team_size=team.size.unsqueeze(-1) if self.mixed else None,
        )
        if rc.c_slot:
            terms = terms._replace(formation=terms.formation + rc.c_slot * errors.slot_error)
        if rc.slot_bonus:  # the team bonus pays nobody while one agent is off; this pays each agent that
            # holds its own place (within half the tolerance: every slot there implies its rings and edges)
            paid = R.slot_bonus_shares(errors.slot_error, self.slot_bonus_radius)
            terms = terms._replace(goal=terms.goal + rc.slot_bonus * paid)
        if rc.c_near:
            near = R.proximity_sums(pair_dist, self.d_safe, rc.d_near)
            terms = terms._replace(collision=terms.collision + rc.c_near * near)
        reward = terms.total()

        r_obstacle = torch.zeros_like(reward)
        if self.obstacle_penalty or self.obstacle_near_penalty:
            distance = obstacle_distances(positions, obstacles)  # (E, N, M)
            if self.obstacle_penalty:
                touching = distance < obstacles[..., 2].unsqueeze(1) + self.d_safe / 2
                r_obstacle = r_obstacle + self.obstacle_penalty * touching.sum(-1).to(reward.dtype)
            if self.obstacle_near_penalty:  # a near-miss ramp as the agents' (reward.c_near), toward obstacles
                near = R.obstacle_proximity_sums(distance, obstacles[..., 2], self.d_safe, self.obstacle_near_margin)
                r_obstacle = r_obstacle + self.obstacle_near_penalty * near
            reward = reward + r_obstacle
        if self.mixed:  # absent agents: no reward
            reward = reward * team.present
        return reward, terms, r_obstacle

    def terminated(self, errors: Errors) -> Tensor:
        """``(E,)`` bool: the episode ends (``reward.termination``)."""
        if self.termination is Termination.ring:
            return errors.rings
        if self.termination is Termination.ring_and_formation:
            return errors.formation
        return torch.zeros_like(errors.rings)
