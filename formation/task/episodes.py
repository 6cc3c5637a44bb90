"""Episode sampling: random starts, goals and obstacles, which team each episode flies and which agent
takes which slot (``env.slot_assignment``), random roles, and slots assigned again when agents stop.

Every draw takes the generator it draws from, so an env's episodes depend on its seed alone.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import torch
from torch import Tensor

from formation.config.schema import EnvConfig, RewardConfig, SlotAssignment, SlotFrame, require
from formation.task.reassignment import failure_reassignment
from formation.task.shapes import Formation
from formation.task.teams import (
    MIXED,
    Team,
    TeamPool,
    greedy_assignment,
    parked_slots_to_intruders,
    random_roles,
    swap_refined_assignment,
)

__all__ = ["Episodes", "EpisodeSampler", "parked_obstacles", "placed_obstacles", "time_limit", "with_time_limit"]

_FAR_AWAY = 1.0e4  # where obstacles that found no free spot are parked (effectively absent)


def placed_obstacles(obstacles: Tensor) -> Tensor:
    """``(..., M, 3)`` obstacles -> ``(..., M)`` bool: placed, not parked far away for want of a free spot."""
    return obstacles[..., 0].abs() < _FAR_AWAY / 10


def parked_obstacles(e: int, m: int, device) -> Tensor:
    """``(E, M, 3)`` obstacles that are not there: parked far away, radius 0."""
    return torch.tensor([_FAR_AWAY, _FAR_AWAY, 0.0], device=device).expand(e, m, 3)


#: the time limit of ``env.max_steps: null`` never falls below the recipe's 150 steps, which every team of up to
#: 12 agents trained and was measured with (diamond-10's longest trip takes 94 steps at v_max)
MIN_STEPS = 150
#: the steps an episode gets beyond the farthest trip at v_max: the shipped generalist holds its formation
#: 60-110 % of the trip's steps after the start (v-15, grid-25, line-20/30, circle-50/100/200), so trip + 50
#: leaves a margin of 1.4x or more on every team measured (docs/notes/time-limit.md)
SETTLE_STEPS = 50


def start_grid_side(n_agents: int) -> int:
    """Cells per side G of the start grid: ceil(sqrt(2 N)), twice the cells there are agents."""
    return math.ceil(math.sqrt(2 * n_agents))


def time_limit(config: EnvConfig, n_agents: int, slot_radius: float) -> int:
    """The steps of an episode for ``env.max_steps: null``: the farthest trip an agent can have, from the start
    grid's corner to the farthest slot (``slot_radius``: the largest A_GFM entry) past a goal at
    ``env.goal_distance_max``, at ``env.v_max``, plus ``SETTLE_STEPS``; at least ``MIN_STEPS``."""
    pitch = 2.0 * max(config.d_safe, 0.5)
    start_radius = (start_grid_side(n_agents) - 1) * pitch / math.sqrt(2) + pitch / 2
    trip = config.goal_distance_max + start_radius + slot_radius
    return max(MIN_STEPS, math.ceil(trip / (config.v_max * config.dt)) + SETTLE_STEPS)


def with_time_limit(config: EnvConfig, formation: Formation | TeamPool) -> EnvConfig:
    """``config`` with ``max_steps`` a number: its own, or for ``null`` the team's :func:`time_limit` (of a
    mixture: its largest team's and farthest slot's)."""
    if config.max_steps is not None:
        return config
    a_gfm = formation.teams.a_gfm if isinstance(formation, TeamPool) else formation.a_gfm
    steps = time_limit(config, formation.n_agents, float(a_gfm.max()))
    return dataclasses.replace(config, max_steps=steps)


class Episodes(NamedTuple):
    """New episodes: ``starts`` ``(E, N, 2)``, ``goal`` ``(E, 2)``, ``obstacles`` ``(E, M, 3)``; of a mixture the
    pool's ``team_index`` ``(E,)``, with ``env.slot_assignment`` greedy or swap each agent's slot ``slot_of`` ``(E, N)``,
    with random roles (``env.noncooperative_prob``, ``env.failure_prob``) ``roles`` ``(E, N)`` and the
    failure step ``fail_at`` ``(E,)`` (-1: none). Each is None when it does not apply."""

    starts: Tensor
    goal: Tensor
    obstacles: Tensor
    team_index: Tensor | None
    slot_of: Tensor | None
    roles: Tensor | None
    fail_at: Tensor | None

    def repeated(self, k: int) -> "Episodes":
        """The ``E`` episodes ``k`` times over, ``(k E, ...)`` (replica blocks: stacked seeds on the same scenarios)."""
        if k == 1:
            return self
        return Episodes(*(None if t is None else t.repeat(k, *([1] * (t.dim() - 1))) for t in self))

    def where(self, mask: Tensor, other: "Episodes") -> "Episodes":
        """These episodes where ``mask`` ``(E,)`` is True, ``other``'s elsewhere (a field None here stays None)."""
        pick = lambda new, old: None if new is None else torch.where(mask.reshape(-1, *([1] * (new.dim() - 1))), new, old)  # noqa: E731
        return Episodes(*(pick(new, old) for new, old in zip(self, other)))


class EpisodeSampler:
    """Draws ``Episodes`` for the run's one team or a ``TeamPool``; see the module docstring."""

    @staticmethod
    def check(config: EnvConfig, reward: RewardConfig, formation: Formation | TeamPool) -> None:
        """Reject the values of ``env.goal_distance_*``, ``env.slot_assignment``, random roles,
        ``env.reassign_on_failure`` and ``env.obstacles`` that the types cannot."""
        mixed = isinstance(formation, TeamPool)
        offsets = formation.teams.offsets if mixed else formation.offsets
        name = MIXED if mixed else formation.name
        assigned = SlotAssignment(config.slot_assignment) is not SlotAssignment.fixed
        obstacles = config.obstacles
        require(
            (
                0 <= config.goal_distance_min <= config.goal_distance_max,
                f"need 0 <= env.goal_distance_min <= env.goal_distance_max, got {config.goal_distance_min} and {config.goal_distance_max}",
            ),
            (
                not assigned or offsets is not None,
                f"env.slot_assignment = {config.slot_assignment} needs slot offsets, and formation {name!r} was given only by its matrices",
            ),
            (
                0 <= config.noncooperative_prob <= 1 and 0 <= config.failure_prob <= 1,
                f"env.noncooperative_prob and env.failure_prob are probabilities in [0, 1], got {config.noncooperative_prob} and "
                f"{config.failure_prob}",
            ),
            (
                not (config.failure_prob and config.failed_agents),
                f"env.failure_prob = {config.failure_prob} draws its own failures: use it without env.failed_agents = {list(config.failed_agents)}",
            ),
            (
                not config.reassign_on_failure or assigned,
                "env.reassign_on_failure assigns the slots again when an agent stops: it needs env.slot_assignment = greedy or swap",
            ),
            (
                config.train_slot_assignment is None or assigned == (SlotAssignment(config.train_slot_assignment) is not SlotAssignment.fixed),
                f"env.train_slot_assignment = {config.train_slot_assignment} and env.slot_assignment = {config.slot_assignment}: both "
                "assign slots (greedy, swap) or neither does (fixed), so that training and evaluation envs have the same specs",
            ),
            (obstacles.count >= 0, f"env.obstacles.count must be >= 0, got {obstacles.count}"),
            (
                0 < obstacles.radius_min <= obstacles.radius_max,
                f"need 0 < env.obstacles.radius_min <= radius_max, got {obstacles.radius_min} and {obstacles.radius_max}",
            ),
        )

    def __init__(
        self, config: EnvConfig, reward: RewardConfig, formation: Formation, pool: TeamPool | None, team: Team, device: torch.device
    ) -> None:
        self.config, self.device = config, device
        self.formation, self.pool, self.team = formation, pool, team
        self.n_agents, self.n_obstacles = formation.n_agents, config.obstacles.count
        self.d_safe = config.d_safe
        #: how close a flying agent passes a stopped one on its way to a new slot: where the near-miss ramp begins
        self.clearance = reward.d_near if reward.c_near else config.d_safe
        self.slot_frame = SlotFrame(reward.slot_frame)
        self.slot_assignment = SlotAssignment(config.slot_assignment)
        self.draws_roles = config.noncooperative_prob > 0 or config.failure_prob > 0
        self.start_grid = start_grid_side(self.n_agents)

    def sample(self, rng: torch.Generator, e: int) -> Episodes:
        """``E`` new ``Episodes``; absent agents (of a mixture's smaller teams) start parked far apart."""
        team_index = self.pool.sample(rng, e) if self.pool else None
        roles = fail_at = None
        if self.draws_roles:
            cfg = self.config
            roles, fail_at = random_roles(rng, self.episode_team(team_index), e, cfg.noncooperative_prob, cfg.failure_prob, cfg.max_steps)
        starts = self.sample_starts(rng, e)
        if team_index is not None:
            present = self.pool.teams.present[team_index]  # (E, N)
            starts = torch.where(present.unsqueeze(-1), starts, self.parking)
            goal = self.sample_goals(rng, starts, present)
        else:
            goal = self.sample_goals(rng, starts)
        if self.n_obstacles:
            obstacles = self.sample_obstacles(rng, starts, goal, None if team_index is None else self.episode_team(team_index))
        else:
            obstacles = torch.zeros(e, 0, 3, device=self.device)
        slot_of = None
        if self.slot_assignment is not SlotAssignment.fixed:
            team = self.episode_team(team_index, roles=roles)
            slots = self.start_slots(starts, goal, team)
            slot_of = greedy_assignment(starts, slots, team.cooperative)
            slot_of = parked_slots_to_intruders(slot_of, team.a_gfm, team.present & team.noncooperative, team.cooperative, self.d_safe)
            if self.slot_assignment is SlotAssignment.swap:
                slot_of = swap_refined_assignment(starts, slots, team.cooperative, slot_of)
        return Episodes(starts, goal, obstacles, team_index, slot_of, roles, fail_at)

    def episode_team(self, team_index: Tensor | None, slot_of: Tensor | None = None, roles: Tensor | None = None) -> Team:
        """The team of each episode: ``pool`` rows ``team_index`` ``(E,)`` (batched), or the run's one team;
        with ``slot_of`` ``(E, N)`` its slots assigned to the agents, with ``roles`` ``(E, N)`` its random
        non-cooperative and failing agents (batched)."""
        team = self.team if team_index is None else self.pool.teams.index(team_index)
        return team.permuted(slot_of).with_roles(roles)

    def start_slots(self, starts: Tensor, goal: Tensor, team: Team) -> Tensor:
        """``(E, N, 2)`` the slots an assignment is computed for: the formation about the goal, facing the
        direction of travel (start centroid of the cooperative agents to goal; ``slot_frame: world``: unturned)."""
        offsets = team.offsets.expand(starts.shape[0], -1, -1)
        if self.slot_frame is SlotFrame.world:
            return goal.unsqueeze(1) + offsets
        weight = team.cooperative.to(starts.dtype).expand(starts.shape[:2]).unsqueeze(-1)
        heading = goal - (starts * weight).sum(1) / weight.sum(1).clamp_min(1)
        angle = torch.atan2(heading[:, 1], heading[:, 0])
        cos, sin = angle.cos().unsqueeze(-1), angle.sin().unsqueeze(-1)
        ox, oy = offsets[..., 0], offsets[..., 1]
        return goal.unsqueeze(1) + torch.stack([cos * ox - sin * oy, sin * ox + cos * oy], dim=-1)

    def failure_slots(
        self, positions: Tensor, goal: Tensor, steps: Tensor, team_index: Tensor | None, slot_of: Tensor, roles: Tensor | None, fail_at: Tensor | None
    ) -> Tensor:
        """``(E, N)`` the slots of ``env.reassign_on_failure``: ``slot_of`` ``(E, N)``, assigned again
        (:func:`formation.task.reassignment.failure_reassignment`, from ``positions`` ``(E, N, 2)``) in the episodes whose
        failing agents stop at this step, ``steps`` ``(E,)`` (``fail_at`` ``(E,)``, or ``env.fail_step``)."""
        fail_at = torch.full_like(steps, self.config.fail_step) if fail_at is None else fail_at
        now = (steps == fail_at) & (fail_at >= 0)  # (E,)
        if not now.any():  # once per failure: no assignment rounds on the other steps
            return slot_of
        team = self.episode_team(team_index, roles=roles)
        slots = self.start_slots(positions, goal, team)
        new = failure_reassignment(positions, slots, team.cooperative, team.failing, self.clearance)  # it expands the roles to (E, N)
        return torch.where(now.unsqueeze(-1), new, slot_of)

    def _rand(self, rng: torch.Generator, *shape: int) -> Tensor:
        return torch.rand(*shape, generator=rng, device=self.device)

    def sample_starts(self, rng: torch.Generator, e: int) -> Tensor:
        """``(E, N, 2)`` start positions on a jittered grid centred on the origin.

        N distinct cells of a G x G grid with pitch 2 d_safe are drawn at random, and each agent is
        jittered by at most d_safe / 2 per axis inside its cell: neighbours stay >= d_safe apart
        by construction, so no rejection loop is needed.
        """
        n, g, d_safe = self.n_agents, self.start_grid, self.d_safe
        pitch = 2.0 * max(d_safe, 0.5)
        cells = self._rand(rng, e, g * g).argsort(dim=-1)[:, :n]
        grid_xy = torch.stack([cells % g, cells // g], dim=-1).to(torch.float32)
        jitter = (self._rand(rng, e, n, 2) - 0.5) * (pitch - d_safe)
        return (grid_xy - (g - 1) / 2) * pitch + jitter

    def sample_goals(self, rng: torch.Generator, starts: Tensor, present: Tensor | None = None) -> Tensor:
        """``(E, 2)`` goals at a uniform random distance and direction from the start centroid ``starts`` ``(E, N, 2)``
        (of the ``present`` ``(E, N)`` agents)."""
        e = starts.shape[0]
        lo, hi = self.config.goal_distance_min, self.config.goal_distance_max
        distance = lo + (hi - lo) * self._rand(rng, e)
        angle = 2 * math.pi * self._rand(rng, e)
        if present is None:
            centroid = starts.mean(dim=1)
        else:
            weight = present.to(starts.dtype).unsqueeze(-1)
            centroid = (starts * weight).sum(1) / weight.sum(1)
        return centroid + distance.unsqueeze(-1) * torch.stack([angle.cos(), angle.sin()], dim=-1)

    @property
    def parking(self) -> Tensor:
        """``(N, 2)`` where absent agents stand: far away, 10 apart (no contacts among them)."""
        return torch.stack(
            [_FAR_AWAY + 10.0 * torch.arange(self.n_agents, device=self.device), torch.full((self.n_agents,), _FAR_AWAY, device=self.device)], dim=-1
        )

    def sample_obstacles(self, rng: torch.Generator, starts: Tensor, goal: Tensor, team: Team | None = None, tries: int = 16) -> Tensor:
        """``(E, M, 3)`` obstacles ``(x, y, radius)`` in a disk around the midpoint of the goal and the start centroid
        (of ``team``'s present agents: a mixture's episodes; default the run's one team), where the agents fly.

        The disk's radius is half the start-goal distance plus 2 d_safe. An obstacle must clear every start and
        every slot of the formation about the goal (``start_slots``) by d_safe; it may stand between the slots.
        (It had to clear the whole disk of the formation: for a large team that is most of the disk, so diamond-10
        placed 1.9 of 4 and grid-25 1.3; parked agents pulled a mixture's disk 900 m off.) Positions are redrawn
        (masked, vectorized) up to ``tries`` times, and an obstacle that still found no free spot is parked far away.
        """
        e, m = starts.shape[0], self.n_obstacles
        cfg, d_safe = self.config.obstacles, self.d_safe
        radius = cfg.radius_min + (cfg.radius_max - cfg.radius_min) * self._rand(rng, e, m)
        team = self.team if team is None else team
        present = team.present.expand(starts.shape[:2])
        weight = present.to(starts.dtype).unsqueeze(-1)
        centroid = (starts * weight).sum(1) / weight.sum(1)  # of the present agents: parked ones stand far away
        slots = self.start_slots(starts, goal, team)  # (E, N, 2)
        keep_clear = torch.cat([starts, slots], dim=1)  # (E, 2N, 2)
        counted = torch.cat([present, present], dim=1)  # (E, 2N)
        middle = ((centroid + goal) / 2).unsqueeze(1)
        reach = (torch.linalg.vector_norm(goal - centroid, dim=-1) / 2 + 2 * d_safe)[:, None, None]
        xy = torch.full((e, m, 2), _FAR_AWAY, device=self.device)
        placed = torch.zeros(e, m, dtype=torch.bool, device=self.device)
        for _ in range(tries):
            angle = 2 * math.pi * self._rand(rng, e, m, 1)
            candidate = middle + reach * self._rand(rng, e, m, 1).sqrt() * torch.cat([angle.cos(), angle.sin()], dim=-1)
            gap = torch.linalg.vector_norm(candidate.unsqueeze(2) - keep_clear.unsqueeze(1), dim=-1)  # (E, M, 2N)
            free = ((gap > (radius + d_safe).unsqueeze(-1)) | ~counted.unsqueeze(1)).all(-1)
            take = free & ~placed
            xy = torch.where(take.unsqueeze(-1), candidate, xy)
            placed |= take
            if bool(placed.all()):
                break
        return torch.cat([xy, radius.unsqueeze(-1)], dim=-1)
