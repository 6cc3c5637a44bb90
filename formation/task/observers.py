"""What each agent observes (section 4.1.1 and beyond), ``(E, N, obs_dim)``.

* ``paper``: absolute positions ``[p_i, p_g, p_j (j != i)]`` plus a one-hot of the agent. The policy is
  shared: without the one-hot every agent of a formation whose slots differ would see a permutation of
  the same positions and could not tell which slot is its own;
* ``slot``: the goal, its own slot and its k nearest others, relative to it: no index, so any N.

Composed after each: the k nearest agents again (``env.observed_neighbours``; in ``slot`` mode with their
velocities of the last step, ``env.observed_velocities``), the k nearest obstacles (``env.obstacles.observed``),
each agent's own axes (``env.agent_frame=slot``) and Gaussian noise on the observed positions (``env.obs_noise``;
not on velocities).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

import formation.task.reward as R
from formation.config.schema import AgentFrame, EnvConfig, ObservationMode, RewardConfig, SlotFrame, require
from formation.task.episodes import parked_obstacles, placed_obstacles
from formation.task.frames import agent_axes, to_agent_frame
from formation.task.measuring import obstacle_distances
from formation.task.shapes import Formation
from formation.task.teams import MIXED, Team, TeamPool

__all__ = ["Observer", "observation_dim"]


def shortened(vectors: Tensor, length: float) -> Tensor:
    """``(..., 2)`` ``vectors`` with their directions kept and their lengths cut to at most ``length`` (0: as they are)."""
    if not length:
        return vectors
    norm = torch.linalg.vector_norm(vectors, dim=-1, keepdim=True)
    return vectors * (length / norm.clamp_min(1e-12)).clamp(max=1.0)


def observation_dim(
    n_agents: int, mode: ObservationMode, observed_obstacles: int = 0, observed_neighbours: int = 0, observed_velocities: bool = False
) -> int:
    """Length of one agent's observation vector (in ``slot`` mode independent of ``n_agents``)."""
    mode = ObservationMode(mode)
    if mode is ObservationMode.slot:  # goal, slot, k x (dx, dy), k x present, [k x (vx, vy)], m x (dx, dy, r)
        return 4 + (5 if observed_velocities else 3) * observed_neighbours + 3 * observed_obstacles
    return 2 * (n_agents + 1) + 2 * observed_neighbours + n_agents + 3 * observed_obstacles  # paper: p_i, p_g, p_j (j != i), one-hot


def _drop_diagonal(pairs: Tensor) -> Tensor:
    """``(E, N, N, D)`` -> ``(E, N, N - 1, D)``: row i keeps entries j != i in index order (the paper's
    observation layout). Reshape trick, no gather: the N*N - 1 entries after [0, 0] fall into N - 1
    rows of N + 1 whose last entry is the next diagonal one; 1.7-2x faster than advanced indexing here."""
    e, n, _, d = pairs.shape
    return pairs.reshape(e, n * n, d)[:, 1:].reshape(e, n - 1, n + 1, d)[:, :, :n].reshape(e, n, n - 1, d)


#: what a check of a slot-only key adds: the defaults are the slot recipe; env=paper turns every slot key off
HINT = " (env=paper: the paper's task, every slot key off)"


class Observer:
    """``observe``: every agent's observation; see the module docstring."""

    @staticmethod
    def check(config: EnvConfig, reward: RewardConfig, formation: Formation | TeamPool) -> None:
        """Reject observation settings that the types cannot: ranges, and what each mode needs."""
        n_agents, mixed = formation.n_agents, isinstance(formation, TeamPool)
        offsets = formation.teams.offsets if mixed else formation.offsets
        name = MIXED if mixed else formation.name
        mode = ObservationMode(config.observation)
        require(
            (config.obs_noise >= 0, f"env.obs_noise must be >= 0, got {config.obs_noise}"),
            (config.neighbour_radius >= 0, f"env.neighbour_radius must be >= 0 (0: no limit), got {config.neighbour_radius}"),
            (config.goal_clip >= 0, f"env.goal_clip must be >= 0 (0: no limit), got {config.goal_clip}"),
        )
        if mode is ObservationMode.slot:  # fewer others than k: entries marked absent
            require(
                (config.observed_neighbours >= 0, f"env.observed_neighbours must be >= 0, got {config.observed_neighbours}"),
                (
                    not config.neighbour_radius or config.observed_neighbours,
                    f"env.neighbour_radius = {config.neighbour_radius} limits the observed neighbours, and env.observed_neighbours is 0",
                ),
                (
                    not config.observed_velocities or config.observed_neighbours,
                    "env.observed_velocities = true observes the neighbours' velocities, and env.observed_neighbours is 0",
                ),
                (
                    offsets is not None,
                    f"env.observation = slot needs slot offsets, and formation {name!r} was given only by its "
                    "matrices: give formation.points, or use env=paper (the paper's task, which needs none)",
                ),
            )
        else:
            require(
                (not mixed, f"formation.name = mixed (teams of several sizes) needs env.observation = slot, got {mode.value}"),
                (
                    not config.neighbour_radius,
                    f"env.neighbour_radius = {config.neighbour_radius} needs env.observation = slot (whose neighbours carry present flags), "
                    f"got {mode.value}{HINT}",
                ),
                (not config.goal_clip, f"env.goal_clip = {config.goal_clip} needs env.observation = slot, got {mode.value}{HINT}"),
                (
                    not config.observed_velocities,
                    f"env.observed_velocities = true needs env.observation = slot (whose neighbours are relative), got {mode.value}{HINT}",
                ),
                (
                    0 <= config.observed_neighbours <= n_agents - 1,
                    f"env.observed_neighbours = {config.observed_neighbours} must lie in 0..{n_agents - 1} (the other agents){HINT}",
                ),
            )
        require(
            (
                AgentFrame(config.agent_frame) is AgentFrame.world
                or (mode is ObservationMode.slot and SlotFrame(reward.slot_frame) is SlotFrame.world),
                f"env.agent_frame = {AgentFrame(config.agent_frame).value} turns each agent's axes towards its slot: it needs "
                f"env.observation = slot (got {mode.value}) and reward.slot_frame = world "
                f"(got {SlotFrame(reward.slot_frame).value}){HINT if mode is not ObservationMode.slot else ''}",
            ),
            (config.obstacles.observed >= 0, f"env.obstacles.observed = {config.obstacles.observed} must be >= 0"),
        )

    def __init__(self, config: EnvConfig, reward: RewardConfig, n_agents: int, mixed: bool, device: torch.device) -> None:
        self.config, self.n_agents, self.mixed, self.device = config, n_agents, mixed, device
        self.mode = ObservationMode(config.observation)
        self.fit_slots = SlotFrame(reward.slot_frame) is SlotFrame.fit
        self.own_axes = AgentFrame(config.agent_frame) is AgentFrame.slot
        self._one_hot = torch.eye(n_agents, device=device)
        # position entries of an observation, before the one-hot (slot mode: before the present flags): obs_noise applies to these
        k = config.observed_neighbours
        self._observed_positions = 4 + 2 * k if self.mode is ObservationMode.slot else observation_dim(n_agents, self.mode, 0, k) - n_agents

    @property
    def obs_dim(self) -> int:
        c = self.config
        return observation_dim(self.n_agents, self.mode, c.obstacles.observed, c.observed_neighbours, c.observed_velocities)

    def observe(
        self,
        positions: Tensor,
        goal: Tensor,
        obstacles: Tensor,
        rng: torch.Generator,
        pair_dist: Tensor | None,
        team: Team,
        velocities: Tensor | None = None,
    ) -> Tensor:
        """``(E, N, obs_dim)`` observation of every agent at ``positions`` ``(E, N, 2)``, ``goal`` ``(E, 2)``,
        ``obstacles`` ``(E, M, 3)``; ``pair_dist`` ``(E, N, N)``: the state's pairwise distances, if already computed;
        ``velocities`` ``(E, N, 2)``: what each agent flew in the last step (None: a start, at rest)."""
        e, n = positions.shape[:2]
        goal_b = goal.unsqueeze(1).expand(e, n, 2)
        if self.mode is ObservationMode.slot:
            return self._observe_slots(positions, goal_b, obstacles, rng, pair_dist, team, velocities)
        parts = [positions, goal_b, _drop_diagonal(positions.unsqueeze(1).expand(e, n, n, 2)).flatten(-2)]
        if self.config.observed_neighbours:
            pair_dist = R.pairwise_distances(positions) if pair_dist is None else pair_dist
            parts.append(self.nearest_neighbours(positions, pair_dist).flatten(-2))
        parts.append(self._one_hot.expand(e, n, n))
        return self._with_obstacles_and_noise(parts, positions, obstacles, rng)

    def _observe_slots(
        self,
        positions: Tensor,
        goal_b: Tensor,
        obstacles: Tensor,
        rng: torch.Generator,
        pair_dist: Tensor | None,
        team: Team,
        velocities: Tensor | None,
    ) -> Tensor:
        """``slot`` mode, ``(E, N, 4 + 3k + 3m)``: [g - p_i, s_i - p_i, the k nearest others - p_i (nearest
        first), k present flags, obstacles]; with ``env.observed_velocities`` (``(E, N, 4 + 5k + 3m)``) the k
        neighbours' ``velocities`` follow the flags (a neighbour that flies past looks unlike one that holds its
        slot: intruders, stopped agents). No agent index and no index-ordered block, so one policy runs
        on any team: the slot s_i (``reward.slot_frame``, as in the slot term) carries agent i's role.
        Absent agents are nobody's neighbour, and observe zeros. ``env.goal_clip`` c > 0 keeps the direction
        of g - p_i and shortens it to at most c, so that a slot farther from the goal than any trained one (a
        50-agent circle) looks like one trained on. ``env.neighbour_radius`` r > 0: others farther than r are
        absent too, so an agent on its slot, whose neighbours stand >= formation.spacing away, sees no one,
        whatever the team."""
        slots = R.slot_targets(positions, goal_b[:, 0], team.offsets, team.active, self.fit_slots)
        to_goal = goal_b - positions
        to_goal = shortened(to_goal, self.config.goal_clip)
        to_slot = slots - positions
        axes = agent_axes(team.offsets).expand_as(positions) if self.own_axes else None
        if axes is not None:
            to_goal, to_slot = to_agent_frame(to_goal, axes), to_agent_frame(to_slot, axes)
        parts = [to_goal, to_slot]
        k = self.config.observed_neighbours
        if k:
            pair_dist = R.pairwise_distances(positions) if pair_dist is None else pair_dist
            if self.mixed:
                pair_dist = pair_dist.masked_fill(~team.present.unsqueeze(-2), math.inf)
            if self.config.neighbour_radius:
                pair_dist = pair_dist.masked_fill(pair_dist > self.config.neighbour_radius, math.inf)
            nearest, present = self.nearest(pair_dist)
            per_neighbour = [gather_agents(positions, nearest) - positions.unsqueeze(2)]  # (E, N, f, 2) each
            if self.config.observed_velocities:
                at_rest = velocities is None  # a start: nothing to gather
                per_neighbour.append(torch.zeros_like(per_neighbour[0]) if at_rest else gather_agents(velocities, nearest))
            per_neighbour = [self.padded(v * present.unsqueeze(-1)) for v in per_neighbour]
            if axes is not None:
                per_neighbour = [to_agent_frame(v, axes.unsqueeze(2)) for v in per_neighbour]
            offsets, *neighbour_velocities = (v.flatten(-2) for v in per_neighbour)
            parts += [offsets, self.padded(present), *neighbour_velocities]
        observed = self._with_obstacles_and_noise(parts, positions, obstacles, rng, axes)
        return observed * team.present.unsqueeze(-1) if self.mixed else observed

    def _with_obstacles_and_noise(
        self, parts: list[Tensor], positions: Tensor, obstacles: Tensor, rng: torch.Generator, axes: Tensor | None = None
    ) -> Tensor:
        """``parts`` (each ``(E, N, D_j)``) + the k nearest obstacles, concatenated; obs_noise on the positions.
        ``axes`` ``(E, N, 2)``: the obstacles in each agent's own axes (:func:`agent_axes`)."""
        e, n = positions.shape[:2]
        k = self.config.obstacles.observed
        if k:
            if obstacles.shape[1] < k:  # fewer obstacles than observed (none: a policy that sees obstacles flying without)
                obstacles = torch.cat([obstacles, parked_obstacles(e, k - obstacles.shape[1], obstacles.device)], dim=1)
            dist = obstacle_distances(positions, obstacles)  # (E, N, M)
            nearest = dist.topk(k, dim=-1, largest=False).indices  # (E, N, k)
            expanded = obstacles.unsqueeze(1).expand(e, n, -1, 3)
            chosen = expanded.gather(2, nearest.unsqueeze(-1).expand(e, n, k, 3))
            offset = chosen[..., :2] - positions.unsqueeze(2)
            offset = shortened(offset, self.config.goal_clip)  # as the goal: unclipped, a far obstacle's 10-20 m broke learning
            if axes is not None:
                offset = to_agent_frame(offset, axes.unsqueeze(2))
            relative = torch.cat([offset, chosen[..., 2:]], dim=-1)
            # an obstacle that is not there (parked, or missing) is a row of zeros, as an absent neighbour is: clipped,
            # it would look like one 4 m away
            relative = relative * placed_obstacles(chosen.flatten(1, 2)).view(e, n, k, 1)
            parts.append(relative.flatten(-2))
        observed = torch.cat(parts, dim=-1)
        if self.config.obs_noise > 0:  # on the observed positions only (not the one-hot, flags or obstacles)
            p = observed[..., : self._observed_positions]
            noise = torch.randn(*p.shape, generator=rng, device=self.device)
            observed[..., : self._observed_positions] = p + self.config.obs_noise * noise
        return observed

    def nearest(self, pair_dist: Tensor) -> tuple[Tensor, Tensor]:
        """``(E, N, N)`` distances -> ``(E, N, f)`` the indices of each agent's f = min(k, N - 1) nearest others,
        nearest first, and ``(E, N, f)`` 1.0 / 0.0 present flags (0: an absent agent, at distance inf)."""
        n = pair_dist.shape[-1]
        found = min(self.config.observed_neighbours, n - 1)
        dist = pair_dist.masked_fill(torch.eye(n, dtype=torch.bool, device=pair_dist.device), math.inf)
        nearest_dist, nearest = dist.topk(found, dim=-1, largest=False)
        return nearest, nearest_dist.isfinite().to(pair_dist.dtype)

    def padded(self, per_neighbour: Tensor) -> Tensor:
        """``(E, N, f, ...)`` -> ``(E, N, k, ...)``: zeros for the neighbours missing where N - 1 < k (``slot`` mode)."""
        e, n, found = per_neighbour.shape[:3]
        missing = self.config.observed_neighbours - found
        if not missing:
            return per_neighbour
        return torch.cat([per_neighbour, per_neighbour.new_zeros(e, n, missing, *per_neighbour.shape[3:])], dim=2)

    def nearest_neighbours(self, positions: Tensor, pair_dist: Tensor) -> Tensor:
        """``paper`` mode: ``(E, N, 2)`` -> ``(E, N, k, 2)`` the absolute positions of the k nearest other agents of
        each agent, nearest first. A collision is a matter of one's nearest neighbours, which the index-ordered
        block hides behind a min over N - 1 entries. (``slot`` mode observes them relative, with present flags.)"""
        nearest, _ = self.nearest(pair_dist)  # every agent of a paper team is present, and k <= N - 1
        return gather_agents(positions, nearest)


def gather_agents(values: Tensor, indices: Tensor) -> Tensor:
    """``(E, N, D)`` per-agent values, ``(E, N, f)`` agent indices -> ``(E, N, f, D)``: row i holds the values of the agents it names."""
    e, n, d = values.shape
    return values.unsqueeze(1).expand(e, n, n, d).gather(2, indices.unsqueeze(-1).expand(*indices.shape, d))
