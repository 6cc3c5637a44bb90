"""The formation task of the paper as pure, batched torch: no TorchRL, no environment state.

``FormationTask`` holds what does not change during a run (the formation, its masks, the
constants) and turns explicit state tensors into the next ones. Every method is batched over
``E`` episodes of ``N`` agents and takes the random generator it draws from, so a TorchRL
``EnvBase`` (``formation.env``) or a VMAS scenario can wrap the same maths.

* ``sample_episodes``: random starts (no two agents closer than d_safe), a random goal, obstacles;
* ``velocities``: the action clipped to v_max, the non-cooperative script (section 5.3: straight
  to the goal at constant speed) and failed agents (stopped);
* ``measure``: reward (eq. 4-7 or the team variant, ``reward.py``), diagnostics, the team
  conditions and termination;
* ``observe``: planar positions of the agents and the goal (section 4.1.1), plus a one-hot of
  the agent. The policy is shared: without the one-hot every agent of a formation whose slots
  differ would see a permutation of the same positions and could not tell which slot is its own.
  The ``slot`` mode sees the goal, its own slot and its nearest neighbours instead: any N.

Which formation each episode flies, and which agent has which slot and role, is a
``formation.teams.Team``: the run's one team, or one per episode (a mixture of teams, greedy slot
assignment, random roles), passed explicitly to ``velocities``, ``measure`` and ``observe``.

It is also the *task description* that metrics, plots and baselines take: ``formation`` (with
``a_fm``, ``a_gfm``, offsets), ``edges``, ``active``, ``noncooperative``, ``d_safe``, and
``episode_team`` for the per-episode teams.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import Tensor

from formation import reward as R
from formation.config import (
    AgentFrame,
    ConfigError,
    EnvConfig,
    GoalBonus,
    ObservationMode,
    RewardConfig,
    SlotAssignment,
    SlotFrame,
    Termination,
)
from formation.shapes import Formation, make_formation
from formation.teams import (
    MIXED, Team, TeamPool, failure_reassignment, fixed_team, greedy_assignment, random_roles, swap_refined_assignment,
)

__all__ = [
    "FormationTask", "TaskView", "Episodes", "Measurement", "INFO_KEYS", "TASK_KEYS", "ANY_TEAM_KEYS", "observation_dim", "validate_task_config",
    "make_formation_from_config", "slot_bonus_radius", "OBSERVED_SLOT",
    "agent_axes", "to_agent_frame", "from_agent_frame",
]

# Per-agent diagnostics, each (E, N).
INFO_KEYS = ("goal_error", "formation_error", "collisions", "r_goal", "r_formation", "r_collision", "r_obstacle")

# Config keys that fix the meaning of an agent's observation: a checkpoint runs only where they agree.
TASK_KEYS = ("formation.name", "formation.n_agents", "env.observation", "env.observed_neighbours", "env.obstacles.observed",
             "env.observe_goal", "env.goal_clip", "env.neighbour_radius", "env.agent_frame", "env.scenario", "env.scenario_kwargs")
# ... of which these alone with ``env.observation: slot``, whose observation does not depend on the team
# (the observed slot does depend on how slots are oriented)
ANY_TEAM_KEYS = ("env.observation", "env.observed_neighbours", "env.obstacles.observed", "env.observe_goal", "env.goal_clip",
                 "env.neighbour_radius", "env.agent_frame", "reward.slot_frame", "env.scenario", "env.scenario_kwargs")

_FAR_AWAY = 1.0e4  # where obstacles that found no free spot are parked (effectively absent)


class Episodes(NamedTuple):
    """New episodes: ``starts`` ``(E, N, 2)``, ``goal`` ``(E, 2)``, ``obstacles`` ``(E, M, 3)``; of a mixture the
    pool's ``team_index`` ``(E,)``, with ``env.slot_assignment: greedy`` each agent's slot ``slot_of`` ``(E, N)``,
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


class Measurement(NamedTuple):
    """What a state is worth: ``info`` maps INFO_KEYS to ``(E, N)``, ``reward`` ``(E, N)``; the team
    conditions ``rings``, ``formation`` (judged at d_wp) and ``terminated`` are ``(E,)`` bool."""

    info: dict[str, Tensor]
    reward: Tensor
    rings: Tensor
    formation: Tensor
    terminated: Tensor


class TaskView:
    """What an environment of the task (``FormationEnv``, ``vmas_env.FormationVmasEnv``) shows of its
    task core ``self.task``, for the trainer, metrics, plots and baselines."""

    task: FormationTask

    @property
    def formation(self) -> Formation:
        return self.task.formation

    @property
    def n_agents(self) -> int:
        return self.task.n_agents

    @property
    def n_obstacles(self) -> int:
        return self.task.n_obstacles

    @property
    def active_agents(self) -> Tensor:
        """``(N,)`` bool: the agents whose rings and edges decide the end of an episode and success
        (neither non-cooperative nor failing)."""
        return self.task.active

    @property
    def formation_edges(self) -> Tensor:
        """``(N, N)`` bool: the formation-graph edges, diagonal excluded."""
        return self.task.edges

    @property
    def obs_dim(self) -> int:
        return self.task.obs_dim


def observation_dim(n_agents: int, mode: ObservationMode, observed_obstacles: int = 0, observed_neighbours: int = 0,
                    observe_goal: bool = True) -> int:
    """Length of one agent's observation vector (in ``slot`` mode independent of ``n_agents``)."""
    mode = ObservationMode(mode)
    if mode is ObservationMode.slot:  # (goal), slot, k x (dx, dy), k x present
        return 2 * observe_goal + 2 + 3 * observed_neighbours + 3 * observed_obstacles
    positions = 2 * (n_agents + 1) if mode is ObservationMode.paper else 2 * n_agents
    return positions + 2 * observed_neighbours + n_agents + 3 * observed_obstacles


def _drop_diagonal(pairs: Tensor) -> Tensor:
    """``(E, N, N, D)`` -> ``(E, N, N - 1, D)``: row i keeps entries j != i in index order (the paper's
    observation layout). Reshape trick, no gather: the N*N - 1 entries after [0, 0] fall into N - 1
    rows of N + 1 whose last entry is the next diagonal one; 1.7-2x faster than advanced indexing here."""
    e, n, _, d = pairs.shape
    return pairs.reshape(e, n * n, d)[:, 1:].reshape(e, n - 1, n + 1, d)[:, :, :n].reshape(e, n, n - 1, d)


#: where s_i - p_i lies in a ``slot`` observation that observes the goal (``[g - p_i, s_i - p_i, ...]``, ``_observe_slots``)
OBSERVED_SLOT = slice(2, 4)


def agent_axes(offsets: Tensor) -> Tensor:
    """``(..., N, 2)`` slot offsets from the goal -> ``(..., N, 2)`` the unit x-axis of each agent's own frame
    (``env.agent_frame=slot``): from the goal towards its slot; the world's x for a slot on the goal (the apex
    of a V, the centre of an X), which has no direction of its own."""
    norm = torch.linalg.vector_norm(offsets, dim=-1, keepdim=True)
    world_x = torch.zeros_like(offsets)
    world_x[..., 0] = 1.0
    return torch.where(norm > 1e-6, offsets / norm.clamp_min(1e-12), world_x)


def to_agent_frame(vectors: Tensor, axes: Tensor) -> Tensor:
    """World vectors ``(..., 2)`` in the frame whose x-axis is ``axes`` ``(..., 2)`` (unit, broadcast against them):
    ``(u . v, u_perp . v)`` with ``u_perp = (-u_y, u_x)``."""
    ux, uy = axes[..., 0], axes[..., 1]
    vx, vy = vectors[..., 0], vectors[..., 1]
    return torch.stack([ux * vx + uy * vy, ux * vy - uy * vx], dim=-1)


def from_agent_frame(vectors: Tensor, axes: Tensor) -> Tensor:
    """The inverse of :func:`to_agent_frame`: ``(..., 2)`` in the frame of ``axes`` -> world, ``x u + y u_perp``."""
    ux, uy = axes[..., 0], axes[..., 1]
    x, y = vectors[..., 0], vectors[..., 1]
    return torch.stack([ux * x - uy * y, uy * x + ux * y], dim=-1)


def slot_bonus_radius(reward: RewardConfig) -> float:
    """The slot bonus's radius of a config: ``reward.slot_bonus_radius``, or (0) half the paid tolerance (d_wp - margin) / 2."""
    return reward.slot_bonus_radius or (reward.d_wp - reward.margin) / 2


def validate_task_config(config: EnvConfig, reward: RewardConfig, formation: Formation | TeamPool) -> None:
    """Reject values that the types cannot: ranges, agent indices, combinations."""
    n_agents = formation.n_agents
    mixed = isinstance(formation, TeamPool)
    offsets = formation.teams.offsets if mixed else formation.offsets
    name = MIXED if mixed else formation.name

    def check(ok: bool, message: str) -> None:
        if not ok:
            raise ConfigError(message)

    check(config.num_envs >= 1, f"env.num_envs must be >= 1, got {config.num_envs}")
    check(config.max_steps >= 1, f"env.max_steps must be >= 1, got {config.max_steps}")
    check(config.dt > 0, f"env.dt must be > 0, got {config.dt}")
    check(config.v_max > 0, f"env.v_max must be > 0, got {config.v_max}")
    check(
        0 <= config.goal_distance_min <= config.goal_distance_max,
        f"need 0 <= env.goal_distance_min <= env.goal_distance_max, got {config.goal_distance_min} and {config.goal_distance_max}",
    )
    check(config.obs_noise >= 0, f"env.obs_noise must be >= 0, got {config.obs_noise}")
    check(config.noncoop_speed >= 0, f"env.noncoop_speed must be >= 0, got {config.noncoop_speed}")
    check(
        SlotAssignment(config.slot_assignment) is SlotAssignment.fixed or offsets is not None,
        f"env.slot_assignment = {config.slot_assignment} needs slot offsets, and formation {name!r} was given only by its matrices",
    )
    check(config.start_grid >= 0, f"env.start_grid must be >= 0 (0 = automatic), got {config.start_grid}")
    check(config.fail_step >= -1, f"env.fail_step must be a step >= 0, or -1 for never, got {config.fail_step}")
    for key in ("noncooperative", "failed_agents"):
        indices = list(getattr(config, key))
        bad = [i for i in indices if not 0 <= i < n_agents]
        check(not bad, f"env.{key} = {indices} names agents {bad} outside 0..{n_agents - 1}")
        check(len(set(indices)) == len(indices), f"env.{key} = {indices} repeats an agent")
    check(
        0 <= config.noncooperative_prob <= 1 and 0 <= config.failure_prob <= 1,
        f"env.noncooperative_prob and env.failure_prob are probabilities in [0, 1], got {config.noncooperative_prob} and "
        f"{config.failure_prob}",
    )
    check(
        not (config.failure_prob and config.failed_agents),
        f"env.failure_prob = {config.failure_prob} draws its own failures: use it without env.failed_agents = {list(config.failed_agents)}",
    )
    check(
        not (mixed and (config.noncooperative or config.failed_agents)),
        "formation.name = mixed draws its teams per episode: env.noncooperative / env.failed_agents name agents of one "
        "team (evaluate them on a fixed formation, e.g. formation=x)",
    )
    check(
        len(set(config.noncooperative) | set(config.failed_agents)) < n_agents,
        "at least one agent must be cooperative and never fail",
    )
    check(
        not config.reassign_on_failure or SlotAssignment(config.slot_assignment) is not SlotAssignment.fixed,
        "env.reassign_on_failure assigns the slots again when an agent stops: it needs env.slot_assignment = greedy or swap",
    )
    check(0 <= config.swap_prob <= 1, f"env.swap_prob is a probability in [0, 1], got {config.swap_prob}")
    check(
        not config.swap_prob or SlotAssignment(config.slot_assignment) is SlotAssignment.greedy,
        f"env.swap_prob = {config.swap_prob} swap-refines a share of the greedy assignments: it needs env.slot_assignment = greedy, "
        f"got {SlotAssignment(config.slot_assignment).value}",
    )
    grid = config.start_grid or math.ceil(math.sqrt(2 * n_agents))
    check(grid * grid >= n_agents, f"env.start_grid = {grid} has {grid * grid} start cells for {n_agents} agents")
    check(config.neighbour_radius >= 0, f"env.neighbour_radius must be >= 0 (0: no limit), got {config.neighbour_radius}")
    check(config.goal_clip >= 0, f"env.goal_clip must be >= 0 (0: no limit), got {config.goal_clip}")
    if ObservationMode(config.observation) is ObservationMode.slot:  # fewer others than k: entries marked absent
        check(config.observed_neighbours >= 0, f"env.observed_neighbours must be >= 0, got {config.observed_neighbours}")
        check(
            not config.neighbour_radius or config.observed_neighbours,
            f"env.neighbour_radius = {config.neighbour_radius} limits the observed neighbours, and env.observed_neighbours is 0",
        )
        check(
            offsets is not None,
            f"env.observation = slot needs slot offsets, and formation {name!r} was given only by its "
            "matrices: give formation.points, or use env.observation=relative",
        )
    else:
        check(not mixed, f"formation.name = mixed (teams of several sizes) needs env.observation = slot, got {ObservationMode(config.observation).value}")
        check(
            not config.neighbour_radius,
            f"env.neighbour_radius = {config.neighbour_radius} needs env.observation = slot (whose neighbours carry present flags), "
            f"got {ObservationMode(config.observation).value}",
        )
        check(not config.goal_clip, f"env.goal_clip = {config.goal_clip} needs env.observation = slot, got {ObservationMode(config.observation).value}")
        check(
            0 <= config.observed_neighbours <= n_agents - 1,
            f"env.observed_neighbours = {config.observed_neighbours} must lie in 0..{n_agents - 1} (the other agents)",
        )
    check(
        AgentFrame(config.agent_frame) is AgentFrame.world
        or (ObservationMode(config.observation) is ObservationMode.slot and SlotFrame(reward.slot_frame) is SlotFrame.world),
        f"env.agent_frame = {AgentFrame(config.agent_frame).value} turns each agent's axes towards its slot: it needs "
        f"env.observation = slot (got {ObservationMode(config.observation).value}) and reward.slot_frame = world "
        f"(got {SlotFrame(reward.slot_frame).value})",
    )
    obstacles = config.obstacles
    check(obstacles.count >= 0, f"env.obstacles.count must be >= 0, got {obstacles.count}")
    check(
        0 < obstacles.radius_min <= obstacles.radius_max,
        f"need 0 < env.obstacles.radius_min <= radius_max, got {obstacles.radius_min} and {obstacles.radius_max}",
    )
    check(
        0 <= obstacles.observed <= obstacles.count,
        f"env.obstacles.observed = {obstacles.observed} must lie in 0..obstacles.count = {obstacles.count}",
    )
    check(reward.d_wp > 0 and reward.d_safe >= 0, f"reward.d_wp must be > 0 and reward.d_safe >= 0, got {reward.d_wp}, {reward.d_safe}")
    check(0 <= reward.margin < reward.d_wp, f"reward.margin = {reward.margin} must lie in [0, reward.d_wp = {reward.d_wp})")
    check(
        not reward.c_near or reward.d_near > reward.d_safe,
        f"reward.d_near = {reward.d_near} must exceed reward.d_safe = {reward.d_safe} when reward.c_near != 0",
    )
    check(math.isfinite(reward.slot_bonus) and reward.slot_bonus >= 0,
          f"reward.slot_bonus = {reward.slot_bonus}: need a bonus >= 0 (0 = off)")
    check(0 <= reward.slot_bonus_depth <= 1,
          f"reward.slot_bonus_depth = {reward.slot_bonus_depth} must lie in [0, 1] (0 = a step, 1 = a cone)")
    check(0 <= reward.slot_bonus_radius <= (reward.d_wp - reward.margin) / 2,
          f"reward.slot_bonus_radius = {reward.slot_bonus_radius} must lie in [0, (d_wp - margin) / 2 = "
          f"{(reward.d_wp - reward.margin) / 2:g}] (0 = all of it): beyond, a slot held no longer implies its edges")
    radius = slot_bonus_radius(reward)
    check(0 <= reward.slot_bonus_narrow_to <= radius,
          f"reward.slot_bonus_narrow_to = {reward.slot_bonus_narrow_to} must lie in [0, the bonus radius {radius:g}] (0 = never narrow)")
    check(not reward.slot_bonus_narrow_to or reward.slot_bonus,
          f"reward.slot_bonus_narrow_to = {reward.slot_bonus_narrow_to} narrows the slot bonus, and reward.slot_bonus is 0")
    check(0 < reward.slot_bonus_narrow_at <= 1,
          f"reward.slot_bonus_narrow_at = {reward.slot_bonus_narrow_at} is a success rate in (0, 1]")
    for key in ("c_slot", "slot_bonus"):  # the terms measured from each agent's slot
        value = getattr(reward, key)
        check(
            not (value and offsets is None),
            f"reward.{key} = {value} needs slot offsets, and formation {name!r} "
            f"was given only by its matrices: set reward.{key}=0 or give formation.points",
        )


class FormationTask:
    """The task's constants and its batched maths; see the module docstring.

    Args:
        formation: the target formation (``shapes.make_formation``), or a ``TeamPool``: every episode
            draws its own team from it (``formation.name: mixed``).
        config: environment parameters (dynamics, episodes, observation, scripted agents).
        reward: reward constants and variant.
        device: where the constant tensors live.
    """

    def __init__(self, formation: Formation | TeamPool, config: EnvConfig, reward: RewardConfig, device: torch.device | str = "cpu") -> None:
        validate_task_config(config, reward, formation)
        dev = torch.device(device)
        n = formation.n_agents
        self.config, self.reward_config, self.device = config, reward, dev
        self.pool = formation.to(dev) if isinstance(formation, TeamPool) else None
        # a mixture's description (plots, baselines) is its first team padded; its episodes carry their own
        self.formation = self.pool.padded_formation(0) if self.pool else formation.to(dev)
        self.n_agents = n
        self.observation_mode = ObservationMode(config.observation)
        self.termination = Termination(reward.termination)
        self.goal_bonus = GoalBonus(reward.goal_bonus)
        self.slot_frame = SlotFrame(reward.slot_frame)
        self.slot_assignment = SlotAssignment(config.slot_assignment)
        self.own_axes = AgentFrame(config.agent_frame) is AgentFrame.slot
        self.draws_roles = config.noncooperative_prob > 0 or config.failure_prob > 0
        # env.reassign_on_failure where an agent can fail: elsewhere (the generalist preset trains without
        # failures) the per-step check of failure_slots would be work for nothing
        self.reassigns = config.reassign_on_failure and (config.failure_prob > 0 or (bool(config.failed_agents) and config.fail_step >= 0))
        self.n_obstacles = config.obstacles.count
        #: the slot bonus's radius: a number, or ``(E, 1)`` per episode once set by ``set_slot_bonus_radius``
        self.slot_bonus_radius: float | Tensor = slot_bonus_radius(reward)
        self.start_grid = config.start_grid or math.ceil(math.sqrt(2 * n))

        #: the run's one team (of a mixture: the pool's teams are drawn per episode by ``sample_episodes``)
        self.team = fixed_team(self.formation, config.noncooperative, config.failed_agents, dev)
        self.active = self.team.active
        self.edges = self.team.edges
        self._one_hot = torch.eye(n, device=dev)
        # position entries of an observation, before the one-hot (slot mode: before the present flags): obs_noise applies to these
        k = config.observed_neighbours
        if self.observation_mode is ObservationMode.slot:
            self._observed_positions = 2 * config.observe_goal + 2 + 2 * k
        else:
            self._observed_positions = observation_dim(n, self.observation_mode, 0, k) - n

    # ------------------------------------------------------------------------------ description
    @property
    def a_fm(self) -> Tensor:
        """``(N, N)`` desired pairwise distances."""
        return self.formation.a_fm

    @property
    def d_safe(self) -> float:
        return self.reward_config.d_safe

    @property
    def noncooperative(self) -> list[int]:
        return list(self.config.noncooperative)

    @property
    def obs_dim(self) -> int:
        return observation_dim(self.n_agents, self.observation_mode, self.config.obstacles.observed, self.config.observed_neighbours,
                               self.config.observe_goal)

    def set_slot_bonus_radius(self, radius: Tensor) -> None:
        """The slot bonus's radius per episode from now on, ``radius`` ``(E,)`` (``reward.slot_bonus_narrow_to``:
        the trainer narrows it seed by seed)."""
        self.slot_bonus_radius = radius.to(self.device, torch.float32).unsqueeze(-1)

    # ------------------------------------------------------------------------------ episodes
    def sample_episodes(self, rng: torch.Generator, e: int) -> Episodes:
        """``E`` new ``Episodes``; absent agents (of a mixture's smaller teams) start parked far apart."""
        team_index = self.pool.sample(rng, e) if self.pool else None
        roles = fail_at = None
        if self.draws_roles:
            cfg = self.config
            roles, fail_at = random_roles(rng, self.episode_team(team_index), e, cfg.noncooperative_prob, cfg.failure_prob, cfg.max_steps)
        starts = self.sample_starts(rng, e)
        if team_index is not None:
            present = self.pool.teams.present[team_index]  # (E, N)
            starts = torch.where(present.unsqueeze(-1), starts, self._parking)
            goal = self.sample_goals(rng, starts, present)
        else:
            goal = self.sample_goals(rng, starts)
        if self.n_obstacles:
            obstacles = self.sample_obstacles(rng, starts, goal)
        else:
            obstacles = torch.zeros(e, 0, 3, device=self.device)
        slot_of = None
        if self.slot_assignment is not SlotAssignment.fixed:
            team = self.episode_team(team_index, roles=roles)
            slots = self.start_slots(starts, goal, team)
            slot_of = greedy_assignment(starts, slots, team.active)
            if self.slot_assignment is SlotAssignment.swap:
                slot_of = swap_refined_assignment(starts, slots, team.active, slot_of)
            elif self.config.swap_prob:  # a share of episodes with swap slots: fewer crossings there, the rest still teach avoidance
                swapped = self._rand(rng, e) < self.config.swap_prob
                slot_of = torch.where(swapped.unsqueeze(-1), swap_refined_assignment(starts, slots, team.active, slot_of), slot_of)
        return Episodes(starts, goal, obstacles, team_index, slot_of, roles, fail_at)

    def start_slots(self, starts: Tensor, goal: Tensor, team: Team) -> Tensor:
        """``(E, N, 2)`` the slots an assignment is computed for: the formation about the goal, facing the
        direction of travel (start centroid of the active agents to goal; ``slot_frame: world``: unturned)."""
        offsets = team.offsets.expand(starts.shape[0], -1, -1)
        if self.slot_frame is SlotFrame.world:
            return goal.unsqueeze(1) + offsets
        weight = team.active.to(starts.dtype).expand(starts.shape[:2]).unsqueeze(-1)
        heading = goal - (starts * weight).sum(1) / weight.sum(1).clamp_min(1)
        angle = torch.atan2(heading[:, 1], heading[:, 0])
        cos, sin = angle.cos().unsqueeze(-1), angle.sin().unsqueeze(-1)
        ox, oy = offsets[..., 0], offsets[..., 1]
        return goal.unsqueeze(1) + torch.stack([cos * ox - sin * oy, sin * ox + cos * oy], dim=-1)

    def failure_slots(self, positions: Tensor, goal: Tensor, steps: Tensor, team_index: Tensor | None, slot_of: Tensor,
                      roles: Tensor | None, fail_at: Tensor | None) -> Tensor:
        """``(E, N)`` the slots of ``env.reassign_on_failure``: ``slot_of`` ``(E, N)``, assigned again
        (:func:`formation.teams.failure_reassignment`, from ``positions`` ``(E, N, 2)``) in the episodes whose
        failing agents stop at this step, ``steps`` ``(E,)`` (``fail_at`` ``(E,)``, or ``env.fail_step``)."""
        fail_at = torch.full_like(steps, self.config.fail_step) if fail_at is None else fail_at
        now = (steps == fail_at) & (fail_at >= 0)  # (E,)
        if not now.any():  # once per failure: no assignment rounds on the other steps
            return slot_of
        team = self.episode_team(team_index, roles=roles)
        e, n = positions.shape[:2]
        cooperative = (team.present & ~team.noncooperative).expand(e, n)
        new = failure_reassignment(positions, self.start_slots(positions, goal, team), cooperative, team.failing.expand(e, n))
        return torch.where(now.unsqueeze(-1), new, slot_of)

    def episode_team(self, team_index: Tensor | None, slot_of: Tensor | None = None, roles: Tensor | None = None) -> Team:
        """The team of each episode: ``pool`` rows ``team_index`` ``(E,)`` (batched), or the run's one team;
        with ``slot_of`` ``(E, N)`` its slots assigned to the agents, with ``roles`` ``(E, N)`` its random
        non-cooperative and failing agents (batched)."""
        team = self.team if team_index is None else self.pool.teams.index(team_index)
        return team.permuted(slot_of).with_roles(roles)

    def _rand(self, rng: torch.Generator, *shape: int) -> Tensor:
        return torch.rand(*shape, generator=rng, device=self.device)

    def sample_starts(self, rng: torch.Generator, e: int) -> Tensor:
        """``(E, N, 2)`` start positions on a jittered grid centred on the origin.

        N distinct cells of a G x G grid with pitch 2 d_safe are drawn at random, and each agent is
        jittered by at most d_safe / 2 per axis inside its cell: neighbours stay >= d_safe apart
        by construction, so no rejection loop is needed.
        """
        n, g = self.n_agents, self.start_grid
        d_safe = self.reward_config.d_safe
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
    def _parking(self) -> Tensor:
        """``(N, 2)`` where absent agents stand: far away, 10 apart (no contacts among them)."""
        return torch.stack([_FAR_AWAY + 10.0 * torch.arange(self.n_agents, device=self.device),
                            torch.full((self.n_agents,), _FAR_AWAY, device=self.device)], dim=-1)

    def sample_obstacles(self, rng: torch.Generator, starts: Tensor, goal: Tensor, tries: int = 16) -> Tensor:
        """``(E, M, 3)`` obstacles ``(x, y, radius)`` in a disk around the start-goal midpoint.

        The disk's radius is half the start-goal distance plus 2 d_safe. An obstacle must clear
        every start by d_safe and the formation around the goal; positions are redrawn (masked,
        vectorized) up to ``tries`` times, and an obstacle that still found no free spot is parked
        far away.
        """
        e, m = starts.shape[0], self.n_obstacles
        cfg, d_safe = self.config.obstacles, self.reward_config.d_safe
        radius = cfg.radius_min + (cfg.radius_max - cfg.radius_min) * self._rand(rng, e, m)
        centroid = starts.mean(dim=1)
        middle = ((centroid + goal) / 2).unsqueeze(1)
        reach = (torch.linalg.vector_norm(goal - centroid, dim=-1) / 2 + 2 * d_safe)[:, None, None]
        goal_clearance = self.formation.a_gfm.max() + d_safe
        xy = torch.full((e, m, 2), _FAR_AWAY, device=self.device)
        placed = torch.zeros(e, m, dtype=torch.bool, device=self.device)
        for _ in range(tries):
            angle = 2 * math.pi * self._rand(rng, e, m, 1)
            candidate = middle + reach * self._rand(rng, e, m, 1).sqrt() * torch.cat([angle.cos(), angle.sin()], dim=-1)
            to_starts = torch.linalg.vector_norm(candidate.unsqueeze(2) - starts.unsqueeze(1), dim=-1)  # (E, M, N)
            to_goal = torch.linalg.vector_norm(candidate - goal.unsqueeze(1), dim=-1)
            free = (to_starts > (radius + d_safe).unsqueeze(-1)).all(-1) & (to_goal > radius + goal_clearance)
            take = free & ~placed
            xy = torch.where(take.unsqueeze(-1), candidate, xy)
            placed |= take
            if bool(placed.all()):
                break
        return torch.cat([xy, radius.unsqueeze(-1)], dim=-1)

    # ------------------------------------------------------------------------------ dynamics
    def velocities(self, action: Tensor, positions: Tensor, goal: Tensor, steps: Tensor, team: Team | None = None,
                   fail_at: Tensor | None = None) -> Tensor:
        """``(E, N, 2)`` the velocities flown: ``action`` ``(E, N, 2)`` clipped to v_max, replaced by the
        script for non-cooperative agents, zero for failed agents from ``env.fail_step`` on (``steps`` ``(E,)``;
        random roles: from ``fail_at`` ``(E,)``) and for absent ones. ``team``: the episodes' (default: the
        run's one team)."""
        team = self.team if team is None else team
        v = self.config.v_max
        velocity = action.clamp(-v, v)
        if self.own_axes:  # the action is in the agent's own axes (its velocity box turns with it)
            velocity = from_agent_frame(velocity, agent_axes(team.offsets))
        if team.noncooperative.any():
            scripted = self.scripted_velocity(positions, goal)
            velocity = torch.where(team.noncooperative.unsqueeze(-1), scripted, velocity)
        if team.failing.any():
            if fail_at is None:
                fail_at = torch.full_like(steps, self.config.fail_step)
            stopped = ((steps >= fail_at) & (fail_at >= 0))[:, None] & team.failing  # (E, N)
            velocity = velocity.masked_fill(stopped.unsqueeze(-1), 0.0)
        if self.pool is not None:
            velocity = velocity * team.present.unsqueeze(-1)
        return velocity

    def scripted_velocity(self, positions: Tensor, goal: Tensor) -> Tensor:
        """``(E, N, 2)`` the non-cooperative script: straight to the goal at constant speed, stopping there."""
        to_goal = goal.unsqueeze(1) - positions
        distance = torch.linalg.vector_norm(to_goal, dim=-1, keepdim=True)
        dt, speed = self.config.dt, self.config.noncoop_speed
        step = torch.minimum(distance, torch.full_like(distance, speed * dt))
        return to_goal / distance.clamp_min(1e-12) * step / dt

    # ------------------------------------------------------------------------------ measures
    def measure(self, positions: Tensor, goal: Tensor, obstacles: Tensor, pair_dist: Tensor, team: Team | None = None) -> Measurement:
        """Reward, diagnostics, team conditions and termination of the state ``positions`` ``(E, N, 2)``,
        ``goal`` ``(E, 2)``, ``obstacles`` ``(E, M, 3)``; ``pair_dist`` ``(E, N, N)`` its pairwise distances;
        ``team`` the episodes' (default: the run's one team). Absent agents get reward 0."""
        rc = self.reward_config
        team = self.team if team is None else team
        active, edges = team.active, team.edges
        edge_error = (pair_dist - team.a_fm).abs()
        ring_error = (R.goal_distances(positions, goal) - team.a_gfm).abs()
        rings = R.rings_reached_from_errors(ring_error, active, rc.d_wp)
        formation = R.formation_reached_from_errors(edge_error, ring_error, active, rc.d_wp, edges)
        # what the learner is paid for and stopped by: the same conditions at the tighter d_wp - margin
        d_goal = rc.d_wp - rc.margin
        if rc.margin:
            rings_goal = R.rings_reached_from_errors(ring_error, active, d_goal)
            formation_goal = R.formation_reached_from_errors(edge_error, ring_error, active, d_goal, edges)
        else:
            rings_goal, formation_goal = rings, formation
        edge_error_sum = R.edge_error_sums(edge_error, edges)
        collisions = R.collision_counts(pair_dist, rc.d_safe)
        terms = R.reward_terms_from_sums(
            ring_error, edge_error_sum, collisions, r_goal=rc.r_goal, r_collision=rc.r_collision, d_wp=d_goal,
            c_f=rc.c_f, c_g=rc.c_g, team_done=formation_goal if self.goal_bonus is GoalBonus.team else None,
            team_size=team.size.unsqueeze(-1) if self.pool is not None else None,
        )
        if rc.c_slot or rc.slot_bonus:
            slot_error = R.slot_errors(positions, goal, team.offsets, active, self.slot_frame is SlotFrame.fit)
            if rc.c_slot:
                terms = terms._replace(formation=terms.formation + rc.c_slot * slot_error)
            if rc.slot_bonus:  # the team bonus pays nobody while one agent is off; this pays each agent that
                # holds its own place (within half the tolerance: every slot there implies its rings and edges)
                paid = R.slot_bonus_shares(slot_error, self.slot_bonus_radius, rc.slot_bonus_depth)
                terms = terms._replace(goal=terms.goal + rc.slot_bonus * paid)
        if rc.c_near:
            near = R.proximity_sums(pair_dist, rc.d_safe, rc.d_near)
            terms = terms._replace(collision=terms.collision + rc.c_near * near)
        reward = terms.total()

        r_obstacle = torch.zeros_like(reward)
        if self.n_obstacles and self.config.obstacles.penalty:
            touching = self.obstacle_distances(positions, obstacles) < obstacles[..., 2].unsqueeze(1) + rc.d_safe / 2
            r_obstacle = self.config.obstacles.penalty * touching.sum(-1).to(reward.dtype)
            reward = reward + r_obstacle

        if self.pool is not None:  # absent agents: no reward
            reward = reward * team.present

        if self.termination is Termination.ring:
            terminated = rings_goal
        elif self.termination is Termination.ring_and_formation:
            terminated = formation_goal
        else:
            terminated = torch.zeros_like(rings)
        info = {
            "goal_error": ring_error,
            "formation_error": edge_error_sum / edges.sum(-1).clamp_min(1),
            "collisions": collisions,
            "r_goal": terms.goal,
            "r_formation": terms.formation,
            "r_collision": terms.collision,
            "r_obstacle": r_obstacle,
        }
        return Measurement(info, reward, rings, formation, terminated)

    @staticmethod
    def obstacle_distances(positions: Tensor, obstacles: Tensor) -> Tensor:
        """``(E, N, M)`` distance from each agent ``(E, N, 2)`` to each obstacle's centre ``(E, M, 3)``."""
        return torch.linalg.vector_norm(positions.unsqueeze(2) - obstacles[..., :2].unsqueeze(1), dim=-1)

    # ------------------------------------------------------------------------------ observations
    def observe(self, positions: Tensor, goal: Tensor, obstacles: Tensor, rng: torch.Generator,
                pair_dist: Tensor | None = None, team: Team | None = None) -> Tensor:
        """``(E, N, obs_dim)`` observation of every agent (section 4.1.1, plus slot one-hot).

        ``pair_dist`` ``(E, N, N)``: the state's pairwise distances, if already computed; ``team``: the
        episodes' (default: the run's one team)."""
        e, n = positions.shape[:2]
        goal_b = goal.unsqueeze(1).expand(e, n, 2)
        if self.observation_mode is ObservationMode.slot:
            return self._observe_slots(positions, goal_b, obstacles, rng, pair_dist, self.team if team is None else team)
        if self.observation_mode is ObservationMode.paper:
            parts = [positions, goal_b, _drop_diagonal(positions.unsqueeze(1).expand(e, n, n, 2)).flatten(-2)]
        else:
            parts = [goal_b - positions, _drop_diagonal(positions.unsqueeze(1) - positions.unsqueeze(2)).flatten(-2)]
        if self.config.observed_neighbours:
            pair_dist = R.pairwise_distances(positions) if pair_dist is None else pair_dist
            parts.append(self.nearest_neighbours(positions, pair_dist).flatten(-2))
        parts.append(self._one_hot.expand(e, n, n))
        return self._with_obstacles_and_noise(parts, positions, obstacles, rng)

    def _observe_slots(self, positions: Tensor, goal_b: Tensor, obstacles: Tensor, rng: torch.Generator,
                       pair_dist: Tensor | None, team: Team) -> Tensor:
        """``slot`` mode, ``(E, N, 4 + 3k + 3m)``: [g - p_i, s_i - p_i, the k nearest others - p_i (nearest
        first), k present flags, obstacles]. No agent index and no index-ordered block, so one policy runs
        on any team: the slot s_i (``reward.slot_frame``, as in the slot term) carries agent i's role.
        Absent agents are nobody's neighbour, and observe zeros. ``env.observe_goal=false`` drops g - p_i
        (whose norm at the slot is the formation's size): the rest looks the same on a formation of any size;
        ``env.goal_clip`` c > 0 keeps its direction and shortens it to at most c, so that a slot farther
        from the goal than any trained one (a 50-agent circle) looks like one trained on.
        ``env.neighbour_radius`` r > 0: others farther than r are absent too, so an agent on its slot, whose
        neighbours stand >= formation.spacing away, sees no one, whatever the team."""
        slots = R.slot_targets(positions, goal_b[:, 0], team.offsets, team.active, self.slot_frame is SlotFrame.fit)
        to_goal = goal_b - positions
        if self.config.goal_clip:
            norm = torch.linalg.vector_norm(to_goal, dim=-1, keepdim=True)
            to_goal = to_goal * (self.config.goal_clip / norm.clamp_min(1e-12)).clamp(max=1.0)
        to_slot = slots - positions
        axes = agent_axes(team.offsets).expand_as(positions) if self.own_axes else None
        if axes is not None:
            to_goal, to_slot = to_agent_frame(to_goal, axes), to_agent_frame(to_slot, axes)
        parts = [to_goal, to_slot] if self.config.observe_goal else [to_slot]
        k = self.config.observed_neighbours
        if k:
            pair_dist = R.pairwise_distances(positions) if pair_dist is None else pair_dist
            if self.pool is not None:
                pair_dist = pair_dist.masked_fill(~team.present.unsqueeze(-2), math.inf)
            if self.config.neighbour_radius:
                pair_dist = pair_dist.masked_fill(pair_dist > self.config.neighbour_radius, math.inf)
            neighbours, present = self.nearest_neighbours(positions, pair_dist, with_presence=True)
            if axes is not None:
                neighbours = to_agent_frame(neighbours, axes.unsqueeze(2))
            parts += [neighbours.flatten(-2), present]
        observed = self._with_obstacles_and_noise(parts, positions, obstacles, rng, axes)
        return observed * team.present.unsqueeze(-1) if self.pool is not None else observed

    def _with_obstacles_and_noise(self, parts: list[Tensor], positions: Tensor, obstacles: Tensor, rng: torch.Generator,
                                  axes: Tensor | None = None) -> Tensor:
        """``parts`` (each ``(E, N, D_j)``) + the k nearest obstacles, concatenated; obs_noise on the positions.
        ``axes`` ``(E, N, 2)``: the obstacles in each agent's own axes (:func:`agent_axes`)."""
        e, n = positions.shape[:2]
        k = self.config.obstacles.observed
        if k:
            dist = self.obstacle_distances(positions, obstacles)  # (E, N, M)
            nearest = dist.topk(k, dim=-1, largest=False).indices  # (E, N, k)
            expanded = obstacles.unsqueeze(1).expand(e, n, -1, 3)
            chosen = expanded.gather(2, nearest.unsqueeze(-1).expand(e, n, k, 3))
            offset = chosen[..., :2] - positions.unsqueeze(2)
            if axes is not None:
                offset = to_agent_frame(offset, axes.unsqueeze(2))
            relative = torch.cat([offset, chosen[..., 2:]], dim=-1)
            parts.append(relative.flatten(-2))
        observed = torch.cat(parts, dim=-1)
        if self.config.obs_noise > 0:  # on the observed positions only (not the one-hot, flags or obstacles)
            p = observed[..., : self._observed_positions]
            noise = torch.randn(*p.shape, generator=rng, device=self.device)
            observed[..., : self._observed_positions] = p + self.config.obs_noise * noise
        return observed

    def nearest_neighbours(self, positions: Tensor, pair_dist: Tensor, with_presence: bool = False):
        """``(E, N, 2)`` -> ``(E, N, k, 2)`` the k nearest other agents of each agent, nearest first: absolute
        (``paper`` mode) or relative to it (the others). A collision is a matter of one's nearest
        neighbours, which the index-ordered block hides behind a min over N - 1 entries.

        With ``with_presence`` also ``(E, N, k)`` 1.0 / 0.0 flags: with fewer than k others (``slot`` mode
        lets k exceed N - 1) the missing entries are (0, 0) with flag 0."""
        e, n = positions.shape[:2]
        k = self.config.observed_neighbours
        found = min(k, n - 1)
        dist = pair_dist.masked_fill(torch.eye(n, dtype=torch.bool, device=positions.device), math.inf)
        nearest_dist, nearest = dist.topk(found, dim=-1, largest=False)  # (E, N, found)
        chosen = positions.unsqueeze(1).expand(e, n, n, 2).gather(2, nearest.unsqueeze(-1).expand(e, n, found, 2))
        if self.observation_mode is not ObservationMode.paper:
            chosen = chosen - positions.unsqueeze(2)
        present = nearest_dist.isfinite().to(positions.dtype)  # inf: an absent agent (teams of a mixture)
        chosen = chosen * present.unsqueeze(-1)
        if found < k:
            chosen = torch.cat([chosen, chosen.new_zeros(e, n, k - found, 2)], dim=2)
            present = torch.cat([present, present.new_zeros(e, n, k - found)], dim=2)
        return (chosen, present) if with_presence else chosen

    def measure_and_observe(self, positions: Tensor, goal: Tensor, obstacles: Tensor, rng: torch.Generator,
                            team: Team | None = None) -> tuple[Measurement, Tensor]:
        """Everything a step computes from the new state: its ``Measurement`` and the observation ``(E, N, obs_dim)``."""
        pair_dist = R.pairwise_distances(positions)  # (E, N, N), shared by the reward and the observation
        return (self.measure(positions, goal, obstacles, pair_dist, team),
                self.observe(positions, goal, obstacles, rng, pair_dist, team))


def _number_rows(value, key: str) -> list[list[float]] | None:
    """``formation.points`` / ``formation.a_fm``: a list of lists of numbers (ints welcome), as floats."""
    if value is None:
        return None
    ok = isinstance(value, (list, tuple)) and all(isinstance(row, (list, tuple)) for row in value)
    if not ok or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for row in value for x in row):
        raise ConfigError(f"{key} = {value!r} must be a list of lists of numbers, e.g. [[0, 0], [2, 0]]")
    return [[float(x) for x in row] for row in value]


def make_formation_from_config(config) -> Formation | TeamPool:
    """The ``Formation`` that ``config.formation`` (a typed ``Config``) describes, or the ``TeamPool``
    of ``formation.name: mixed``."""
    f = config.formation
    if f.name == MIXED:
        return TeamPool(f, config.reward.d_safe)
    return make_formation(
        f.name, f.n_agents, f.spacing, points=_number_rows(f.points, "formation.points"),
        a_fm=_number_rows(f.a_fm, "formation.a_fm"), a_gfm=f.a_gfm, edges=f.edges, d_safe=config.reward.d_safe,
    )
