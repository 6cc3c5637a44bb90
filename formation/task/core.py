"""``FormationTask``: the task's constants, and its components composed into one batched step.

It holds what does not change during a run (the formation, its masks, the constants) and turns explicit
state tensors into the next ones, with no TorchRL and no environment state, so that a TorchRL ``EnvBase``
(``formation.envs.native``) and a VMAS scenario (``formation.envs.vmas_env``) wrap the same maths. Each concern is a
component that owns and checks its parameters: ``EpisodeSampler`` (starts, goals, obstacles, slots,
roles), ``Dynamics`` (the velocities flown), ``measure_errors`` and ``Rewarder`` (errors, reward, end of
episode), ``Observer`` (observations).

Which formation each episode flies, and which agent has which slot and role, is a
``formation.task.teams.Team``: the run's one team, or one per episode (a mixture of teams, greedy slot
assignment, random roles), passed explicitly to ``velocities``, ``measure`` and ``observe``.

It is also the *task description* that metrics, plots and baselines take: ``formation`` (with
``a_fm``, ``a_gfm``, offsets), ``edges``, ``active``, ``noncooperative``, ``d_safe``, and
``episode_team`` for the per-episode teams.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

import formation.task.reward as R
from formation.config.schema import EnvConfig, RewardConfig, SlotFrame, require
from formation.task.dynamics import Dynamics
from formation.task.episodes import Episodes, EpisodeSampler, with_time_limit
from formation.task.measuring import measure_errors
from formation.task.observers import Observer
from formation.task.rewarding import Rewarder
from formation.task.shapes import Formation
from formation.task.teams import MIXED, Team, TeamPool, fixed_team

__all__ = ["FormationTask", "TaskView", "Measurement", "INFO_KEYS", "validate_task_config"]

# Per-agent diagnostics, each (E, N).
INFO_KEYS = ("goal_error", "formation_error", "collisions", "r_goal", "r_formation", "r_collision", "r_obstacle")


class Measurement(NamedTuple):
    """What a state is worth: ``info`` maps INFO_KEYS to ``(E, N)``, ``reward`` ``(E, N)``; the team
    conditions ``rings``, ``formation`` (judged at d_wp) and ``terminated`` are ``(E,)`` bool."""

    info: dict[str, Tensor]
    reward: Tensor
    rings: Tensor
    formation: Tensor
    terminated: Tensor


def validate_task_config(config: EnvConfig, reward: RewardConfig, formation: Formation | TeamPool) -> None:
    """Every component's checks of the values that the types cannot reject: ranges, agent indices, combinations."""
    mixed = isinstance(formation, TeamPool)
    offsets = formation.teams.offsets if mixed else formation.offsets
    require(
        (config.num_envs >= 1, f"env.num_envs must be >= 1, got {config.num_envs}"),
        (config.max_steps is None or config.max_steps >= 1, f"env.max_steps must be >= 1 (null: from the team), got {config.max_steps}"),
        (config.d_wp > 0 and config.d_safe >= 0, f"env.d_wp must be > 0 and env.d_safe >= 0, got {config.d_wp}, {config.d_safe}"),
    )
    Dynamics.check(config, formation)
    EpisodeSampler.check(config, reward, formation)
    Observer.check(config, reward, formation)
    Rewarder.check(reward, config, offsets is not None, MIXED if mixed else formation.name)


class FormationTask:
    """The task's constants and its batched maths; see the module docstring.

    Args:
        formation: the target formation (``shapes.make_formation``), or a ``TeamPool``: every episode
            draws its own team from it (``formation.name: mixed``).
        config: environment parameters (dynamics, episodes, observation, scripted agents); ``self.config`` is it
            with ``max_steps`` a number (``null``: the team's time limit, :func:`formation.task.episodes.time_limit`).
        reward: reward constants and variant.
        device: where the constant tensors live.
    """

    def __init__(self, formation: Formation | TeamPool, config: EnvConfig, reward: RewardConfig, device: torch.device | str = "cpu") -> None:
        validate_task_config(config, reward, formation)
        config = with_time_limit(config, formation)
        dev = torch.device(device)
        self.config, self.reward_config, self.device = config, reward, dev
        self.pool = formation.to(dev) if isinstance(formation, TeamPool) else None
        # a mixture's description (plots, baselines) is its first team padded; its episodes carry their own
        self.formation = self.pool.padded_formation(0) if self.pool else formation.to(dev)
        self.n_agents = formation.n_agents
        self.n_obstacles = config.obstacles.count
        mixed = self.pool is not None
        #: the run's one team (of a mixture: the pool's teams are drawn per episode by ``sample_episodes``)
        self.team = fixed_team(self.formation, config.noncooperative, config.failed_agents, dev)
        self.active, self.edges = self.team.active, self.team.edges

        self.episodes = EpisodeSampler(config, reward, self.formation, self.pool, self.team, dev)
        self.dynamics = Dynamics(config, mixed)
        self.rewarder = Rewarder(reward, config, mixed)
        self.observer = Observer(config, reward, self.n_agents, mixed, dev)
        self.draws_roles = self.episodes.draws_roles
        # env.reassign_on_failure where an agent can fail: elsewhere (the generalist preset trains without
        # failures) the per-step check of failure_slots would be work for nothing
        self.reassigns = config.reassign_on_failure and (config.failure_prob > 0 or (bool(config.failed_agents) and config.fail_step >= 0))
        #: whether an agent's action can be replaced (a script, a failure): the envs then say whose was (``overridden``)
        self.overrides_actions = self.draws_roles or bool(config.noncooperative) or (bool(config.failed_agents) and config.fail_step >= 0)

    # ------------------------------------------------------------------------------ description
    @property
    def a_fm(self) -> Tensor:
        """``(N, N)`` desired pairwise distances."""
        return self.formation.a_fm

    @property
    def d_safe(self) -> float:
        return self.config.d_safe

    @property
    def noncooperative(self) -> list[int]:
        return list(self.config.noncooperative)

    @property
    def obs_dim(self) -> int:
        return self.observer.obs_dim

    # ------------------------------------------------------------------------------ episodes
    def sample_episodes(self, rng: torch.Generator, e: int) -> Episodes:
        """``E`` new ``Episodes`` (``EpisodeSampler.sample``)."""
        return self.episodes.sample(rng, e)

    def episode_team(self, team_index: Tensor | None, slot_of: Tensor | None = None, roles: Tensor | None = None) -> Team:
        """The team of each episode (``EpisodeSampler.episode_team``)."""
        return self.episodes.episode_team(team_index, slot_of, roles)

    def start_slots(self, starts: Tensor, goal: Tensor, team: Team) -> Tensor:
        """``(E, N, 2)`` the slots an assignment is computed for (``EpisodeSampler.start_slots``)."""
        return self.episodes.start_slots(starts, goal, team)

    def failure_slots(
        self, positions: Tensor, goal: Tensor, steps: Tensor, team_index: Tensor | None, slot_of: Tensor, roles: Tensor | None, fail_at: Tensor | None
    ) -> Tensor:
        """``(E, N)`` the slots after this step's failures (``EpisodeSampler.failure_slots``)."""
        return self.episodes.failure_slots(positions, goal, steps, team_index, slot_of, roles, fail_at)

    @property
    def parking(self) -> Tensor:
        """``(N, 2)`` where absent agents stand."""
        return self.episodes.parking

    # ------------------------------------------------------------------------------ one step
    def velocities(
        self, action: Tensor, positions: Tensor, goal: Tensor, steps: Tensor, team: Team | None = None, fail_at: Tensor | None = None
    ) -> Tensor:
        """``(E, N, 2)`` the velocities flown (``Dynamics.velocities``); ``team``: the episodes' (default: the run's one)."""
        return self.dynamics.velocities(action, positions, goal, steps, self.team if team is None else team, fail_at)

    def overridden(self, steps: Tensor, team: Team | None = None, fail_at: Tensor | None = None) -> Tensor:
        """``(E, N)`` bool: the present agents whose action ``velocities`` replaces at step ``steps`` (``Dynamics.overridden``)."""
        return self.dynamics.overridden(steps, self.team if team is None else team, fail_at)

    def measure(self, positions: Tensor, goal: Tensor, obstacles: Tensor, pair_dist: Tensor, team: Team | None = None) -> Measurement:
        """Reward, diagnostics, team conditions and termination of the state ``positions`` ``(E, N, 2)``,
        ``goal`` ``(E, 2)``, ``obstacles`` ``(E, M, 3)``; ``pair_dist`` ``(E, N, N)`` its pairwise distances;
        ``team`` the episodes' (default: the run's one team). Absent agents get reward 0."""
        team = self.team if team is None else team
        rewarder = self.rewarder
        errors = measure_errors(
            positions,
            goal,
            pair_dist,
            team,
            d_wp=self.config.d_wp,
            d_safe=self.config.d_safe,
            with_slots=rewarder.needs_slot_errors,
            fit_slots=rewarder.slot_frame is SlotFrame.fit,
        )
        reward, terms, r_obstacle = rewarder.reward(errors, pair_dist, positions, obstacles, team)
        info = {
            "goal_error": errors.ring_error,
            "formation_error": errors.edge_error_sum / team.edges.sum(-1, dtype=errors.edge_error_sum.dtype).clamp_min(1),
            "collisions": errors.collisions,
            "r_goal": terms.goal,
            "r_formation": terms.formation,
            "r_collision": terms.collision,
            "r_obstacle": r_obstacle,
        }
        return Measurement(info, reward, errors.rings, errors.formation, rewarder.terminated(errors))

    def observe(
        self,
        positions: Tensor,
        goal: Tensor,
        obstacles: Tensor,
        rng: torch.Generator,
        pair_dist: Tensor | None = None,
        team: Team | None = None,
        velocities: Tensor | None = None,
    ) -> Tensor:
        """``(E, N, obs_dim)`` observation of every agent (``Observer.observe``); ``team``: the episodes' (default: the run's
        one); ``velocities`` ``(E, N, 2)``: the last step's (None: at rest)."""
        return self.observer.observe(positions, goal, obstacles, rng, pair_dist, self.team if team is None else team, velocities)

    def measure_and_observe(
        self, positions: Tensor, goal: Tensor, obstacles: Tensor, rng: torch.Generator, team: Team | None = None, velocities: Tensor | None = None
    ) -> tuple[Measurement, Tensor]:
        """Everything a step computes from the new state: its ``Measurement`` and the observation ``(E, N, obs_dim)``."""
        pair_dist = R.pairwise_distances(positions)  # (E, N, N), shared by the reward and the observation
        measured = self.measure(positions, goal, obstacles, pair_dist, team)
        return measured, self.observe(positions, goal, obstacles, rng, pair_dist, team, velocities)


class TaskView:
    """What an environment of the task (``FormationEnv``, ``vmas_env.FormationVmasEnv``) shows of its
    task core ``self.task``, for the trainer, metrics, plots and baselines."""

    task: FormationTask
    #: the metric (``formation.evaluation.metrics``) that scores a policy on this env: the best checkpoint, the paired
    #: test and the stop once learned read it, and nothing else asks which metrics an evaluation has
    score_metric = "success"
    score_is_rate = True  # a share of episodes in [0, 1]: what run.stop_success compares with its target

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
