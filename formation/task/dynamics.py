"""Dynamics: the velocity each agent flies, from its action and its role.

The paper's holonomic agents fly ``p <- p + clip(a, -v_max, v_max) dt``; non-cooperative agents fly
its script (section 5.3: straight to the goal at constant speed), failed agents stop for good,
absent agents of a mixture never move, and in its own axes (``env.agent_frame=slot``) an agent's
action is turned back into the world's axes first.
"""

from __future__ import annotations

import torch
from torch import Tensor

from formation.config.schema import AgentFrame, EnvConfig, require
from formation.task.frames import agent_axes, from_agent_frame
from formation.task.shapes import Formation
from formation.task.teams import Team, TeamPool

__all__ = ["Dynamics"]


class Dynamics:
    """``velocities``: the action clipped to v_max, the script, failures; see the module docstring."""

    @staticmethod
    def check(config: EnvConfig, formation: Formation | TeamPool) -> None:
        """Reject the values of ``env.dt``, ``env.v_max``, ``env.noncoop_speed``, ``env.fail_step`` and the agent
        indices of ``env.noncooperative`` / ``env.failed_agents`` that the types cannot."""
        n_agents, mixed = formation.n_agents, isinstance(formation, TeamPool)
        require(
            (config.dt > 0, f"env.dt must be > 0, got {config.dt}"),
            (config.v_max > 0, f"env.v_max must be > 0, got {config.v_max}"),
            (config.noncoop_speed >= 0, f"env.noncoop_speed must be >= 0, got {config.noncoop_speed}"),
            (config.fail_step >= -1, f"env.fail_step must be a step >= 0, or -1 for never, got {config.fail_step}"),
        )
        for key in ("noncooperative", "failed_agents"):
            indices = list(getattr(config, key))
            bad = [i for i in indices if not 0 <= i < n_agents]
            require(
                (not bad, f"env.{key} = {indices} names agents {bad} outside 0..{n_agents - 1}"),
                (len(set(indices)) == len(indices), f"env.{key} = {indices} repeats an agent"),
            )
        require(
            (
                not (mixed and (config.noncooperative or config.failed_agents)),
                "formation.name = mixed draws its teams per episode: env.noncooperative / env.failed_agents name agents of one "
                "team (evaluate them on a fixed formation, e.g. formation=x)",
            ),
            (len(set(config.noncooperative) | set(config.failed_agents)) < n_agents, "at least one agent must be cooperative and never fail"),
        )

    def __init__(self, config: EnvConfig, mixed: bool) -> None:
        self.config, self.mixed = config, mixed
        self.own_axes = AgentFrame(config.agent_frame) is AgentFrame.slot

    def velocities(self, action: Tensor, positions: Tensor, goal: Tensor, steps: Tensor, team: Team, fail_at: Tensor | None = None) -> Tensor:
        """``(E, N, 2)`` the velocities flown: ``action`` ``(E, N, 2)`` clipped to v_max, replaced by the
        script for non-cooperative agents, zero for failed agents from ``env.fail_step`` on (``steps`` ``(E,)``;
        random roles: from ``fail_at`` ``(E,)``) and for absent ones."""
        v = self.config.v_max
        velocity = action.clamp(-v, v)
        if self.own_axes:  # the action is in the agent's own axes (its velocity box turns with it)
            velocity = from_agent_frame(velocity, agent_axes(team.offsets))
        if team.noncooperative.any():
            scripted = self.scripted_velocity(positions, goal)
            velocity = torch.where(team.noncooperative.unsqueeze(-1), scripted, velocity)
        if team.failing.any():
            velocity = velocity.masked_fill(self.stopped(steps, team, fail_at).unsqueeze(-1), 0.0)
        if self.mixed:
            velocity = velocity * team.present.unsqueeze(-1)
        return velocity

    def stopped(self, steps: Tensor, team: Team, fail_at: Tensor | None = None) -> Tensor:
        """``(E, N)`` bool: the failing agents that have stopped by step ``steps`` ``(E,)`` (``env.fail_step``; random
        roles: ``fail_at`` ``(E,)``)."""
        if fail_at is None:
            fail_at = torch.full_like(steps, self.config.fail_step)
        return ((steps >= fail_at) & (fail_at >= 0))[:, None] & team.failing

    def overridden(self, steps: Tensor, team: Team, fail_at: Tensor | None = None) -> Tensor:
        """``(E, N)`` bool: the present agents whose action ``velocities`` replaces at step ``steps`` (the scripted and
        the stopped ones): their transitions say nothing about what their action does."""
        replaced = team.noncooperative | self.stopped(steps, team, fail_at)
        return replaced & team.present if self.mixed else replaced

    def scripted_velocity(self, positions: Tensor, goal: Tensor) -> Tensor:
        """``(E, N, 2)`` the non-cooperative script: straight to the goal at constant speed, stopping there."""
        to_goal = goal.unsqueeze(1) - positions
        distance = torch.linalg.vector_norm(to_goal, dim=-1, keepdim=True)
        dt, speed = self.config.dt, self.config.noncoop_speed
        step = torch.minimum(distance, torch.full_like(distance, speed * dt))
        return to_goal / distance.clamp_min(1e-12) * step / dt
