"""The formation task of the paper as a batched TorchRL environment.

``FormationEnv`` simulates ``E = num_envs`` independent episodes of ``N`` holonomic agents on a
plane, all in one set of tensors (no Python loop over environments or agents):

* dynamics: ``p <- p + clip(a, -v_max, v_max) * dt`` (the paper's velocity action, section 4.1.2);
* observation of agent i (section 4.1.1): planar positions ``[p_i, p_g, p_j for j != i]``
  flattened, plus a one-hot of i. The paper's policy is shared by all agents; without the one-hot
  every agent of a formation whose slots differ would see a permutation of the same positions
  and could not tell which slot is its own;
* reward: eq. 4-7 (``reward.py``), or the team variant (see ``RewardConfig``);
* episodes: random starts (no two agents closer than d_safe) and a random goal every episode,
  ``terminated`` by the configured end-of-episode condition, ``truncated`` at ``max_steps``;
* non-cooperative agents (section 5.3): their actions are replaced by a script that flies
  straight to the goal at constant speed and stops there; they keep their observation slot.

Specs are nested as TorchRL's multi-agent environments are: per-agent entries under ``"agents"``
with shape ``(E, N, ...)``, ``done``/``terminated``/``truncated`` at the root ``(E, 1)``.
"""

from __future__ import annotations

import dataclasses
import math

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from formation import reward as R
from formation.config import (
    ConfigError,
    EnvConfig,
    GoalBonus,
    ObservationMode,
    RewardConfig,
    SlotFrame,
    Termination,
)
from formation.shapes import Formation

__all__ = ["FormationEnv", "INFO_KEYS", "make_env", "make_formation_from_config", "resolve_device", "observation_dim"]

# Per-agent diagnostics written under ("agents", "info", key), each (E, N, 1).
INFO_KEYS = ("goal_error", "formation_error", "collisions", "r_goal", "r_formation", "r_collision", "r_obstacle")

_FAR_AWAY = 1.0e4  # where obstacles that found no free spot are parked (effectively absent)


def observation_dim(n_agents: int, mode: ObservationMode, observed_obstacles: int = 0, observed_neighbours: int = 0) -> int:
    """Length of one agent's observation vector."""
    positions = 2 * (n_agents + 1) if ObservationMode(mode) is ObservationMode.paper else 2 * n_agents
    return positions + 2 * observed_neighbours + n_agents + 3 * observed_obstacles


def _drop_diagonal(pairs: Tensor) -> Tensor:
    """``(E, N, N, D)`` -> ``(E, N, N - 1, D)``: row i keeps entries j != i in index order (the paper's
    observation layout). Reshape trick, no gather: the N*N - 1 entries after [0, 0] fall into N - 1
    rows of N + 1 whose last entry is the next diagonal one; 1.7-2x faster than advanced indexing here."""
    e, n, _, d = pairs.shape
    return pairs.reshape(e, n * n, d)[:, 1:].reshape(e, n - 1, n + 1, d)[:, :, :n].reshape(e, n, n - 1, d)


def validate_env_config(config: EnvConfig, reward: RewardConfig, n_agents: int) -> None:
    """Reject values that the types cannot: ranges, agent indices, combinations."""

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
    for key in ("noncooperative", "failed_agents"):
        indices = list(getattr(config, key))
        bad = [i for i in indices if not 0 <= i < n_agents]
        check(not bad, f"env.{key} = {indices} names agents {bad} outside 0..{n_agents - 1}")
        check(len(set(indices)) == len(indices), f"env.{key} = {indices} repeats an agent")
    check(
        len(set(config.noncooperative) | set(config.failed_agents)) < n_agents,
        "at least one agent must be cooperative and never fail",
    )
    grid = config.start_grid or math.ceil(math.sqrt(2 * n_agents))
    check(grid * grid >= n_agents, f"env.start_grid = {grid} has {grid * grid} start cells for {n_agents} agents")
    check(
        0 <= config.observed_neighbours <= n_agents - 1,
        f"env.observed_neighbours = {config.observed_neighbours} must lie in 0..{n_agents - 1} (the other agents)",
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
    check(
        not reward.c_near or reward.d_near > reward.d_safe,
        f"reward.d_near = {reward.d_near} must exceed reward.d_safe = {reward.d_safe} when reward.c_near != 0",
    )


class FormationEnv(EnvBase):
    """Batched formation-control environment; see the module docstring.

    Args:
        formation: the target formation (``shapes.make_formation``).
        config: environment parameters; keyword ``overrides`` replace its fields.
        reward: reward constants and variant (default: the paper's, Table 1).
        device: where every tensor lives.
        seed: seeds the environment's own generator (default: drawn from torch's global RNG).
    """

    batch_locked = True

    def __init__(
        self,
        formation: Formation,
        config: EnvConfig | None = None,
        reward: RewardConfig | None = None,
        *,
        device: torch.device | str = "cpu",
        seed: int | None = None,
        **overrides,
    ) -> None:
        config = dataclasses.replace(config or EnvConfig(), **overrides)
        reward = reward or RewardConfig()
        n = formation.n_agents
        validate_env_config(config, reward, n)
        if reward.c_slot and formation.offsets is None:
            raise ConfigError(
                f"reward.c_slot = {reward.c_slot} needs slot offsets, and formation {formation.name!r} "
                "was given only by its matrices: set reward.c_slot=0 or give formation.points"
            )
        super().__init__(device=device, batch_size=torch.Size([config.num_envs]))
        self.config, self.reward_config = config, reward
        self.formation = formation.to(self.device)
        self.n_agents = n
        self.observation_mode = ObservationMode(config.observation)
        self.termination = Termination(reward.termination)
        self.goal_bonus = GoalBonus(reward.goal_bonus)
        self.slot_frame = SlotFrame(reward.slot_frame)
        self.n_obstacles = config.obstacles.count
        self.start_grid = config.start_grid or math.ceil(math.sqrt(2 * n))

        dev = self.device
        agent = torch.arange(n, device=dev)
        self._noncoop = torch.isin(agent, torch.tensor(list(config.noncooperative), dtype=torch.long, device=dev))
        self._fails = torch.isin(agent, torch.tensor(list(config.failed_agents), dtype=torch.long, device=dev))
        # agents whose rings and edges decide the end of the episode
        self._active = ~(self._noncoop | self._fails)
        # position entries of an observation, before the one-hot: obs_noise applies to these
        self._observed_positions = observation_dim(n, self.observation_mode, 0, config.observed_neighbours) - n
        self._one_hot = torch.eye(n, device=dev)
        self._edges = self.formation.edge_mask & ~torch.eye(n, dtype=torch.bool, device=dev)
        self._edge_count = self._edges.sum(-1).clamp_min(1)

        e = config.num_envs
        self._positions = torch.zeros(e, n, 2, device=dev)
        self._goal = torch.zeros(e, 2, device=dev)
        self._obstacles = torch.zeros(e, self.n_obstacles, 3, device=dev)
        self._steps = torch.zeros(e, dtype=torch.long, device=dev)
        # torch.compile of the per-step maths: ~1.6x on it at E = 1024, N = 10, after ~20 s of compiling
        self._compute = torch.compile(self._compute_eager, dynamic=False) if config.compile else self._compute_eager
        self._make_specs()
        self.set_seed(int(torch.empty((), dtype=torch.int64).random_().item()) if seed is None else seed)

    # ------------------------------------------------------------------------------ specs
    @property
    def active_agents(self) -> Tensor:
        """``(N,)`` bool: the agents whose rings and edges decide the end of an episode and success
        (neither non-cooperative nor failing)."""
        return self._active

    @property
    def formation_edges(self) -> Tensor:
        """``(N, N)`` bool: the formation-graph edges, diagonal excluded."""
        return self._edges

    @property
    def obs_dim(self) -> int:
        return observation_dim(self.n_agents, self.observation_mode, self.config.obstacles.observed, self.config.observed_neighbours)

    def _make_specs(self) -> None:
        e, n = self.batch_size[0], self.n_agents
        dev = self.device
        flag = lambda: Categorical(2, shape=(e, 1), dtype=torch.bool, device=dev)  # noqa: E731
        per_agent = lambda *s: Unbounded(shape=(e, n, *s), device=dev)  # noqa: E731
        info = Composite({k: per_agent(1) for k in INFO_KEYS}, shape=(e, n), device=dev)
        agents_obs = Composite(
            observation=per_agent(self.obs_dim), position=per_agent(2), info=info, shape=(e, n), device=dev
        )
        observation = {
            "agents": agents_obs,
            "goal": Unbounded(shape=(e, 2), device=dev),
            "rings_reached": flag(),
            "formation_reached": flag(),
        }
        if self.n_obstacles:
            observation["obstacles"] = Unbounded(shape=(e, self.n_obstacles, 3), device=dev)
        self.observation_spec = Composite(observation, shape=(e,), device=dev)
        v = self.config.v_max
        self.action_spec = Composite(
            agents=Composite(action=Bounded(-v, v, shape=(e, n, 2), device=dev), shape=(e, n)),
            shape=(e,),
            device=dev,
        )
        self.reward_spec = Composite(
            agents=Composite(reward=per_agent(1), shape=(e, n)), shape=(e,), device=dev
        )
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=(e,), device=dev)

    # ------------------------------------------------------------------------------ seeding
    def _set_seed(self, seed: int | None) -> None:
        self._rng = torch.Generator(device=self.device)
        self._rng.manual_seed(int(seed) if seed is not None else 0)

    def _rand(self, *shape: int) -> Tensor:
        return torch.rand(*shape, generator=self._rng, device=self.device)

    def _randn(self, *shape: int) -> Tensor:
        return torch.randn(*shape, generator=self._rng, device=self.device)

    # ------------------------------------------------------------------------------ scenarios
    def _sample_starts(self) -> Tensor:
        """``(E, N, 2)`` start positions on a jittered grid centred on the origin.

        N distinct cells of a G x G grid with pitch 2 d_safe are drawn at random, and each agent is
        jittered by at most d_safe / 2 per axis inside its cell: neighbours stay >= d_safe apart
        by construction, so no rejection loop is needed.
        """
        e, n, g = self.batch_size[0], self.n_agents, self.start_grid
        d_safe = self.reward_config.d_safe
        pitch = 2.0 * max(d_safe, 0.5)
        cells = self._rand(e, g * g).argsort(dim=-1)[:, :n]
        grid_xy = torch.stack([cells % g, cells // g], dim=-1).to(torch.float32)
        jitter = (self._rand(e, n, 2) - 0.5) * (pitch - d_safe)
        return (grid_xy - (g - 1) / 2) * pitch + jitter

    def _sample_goals(self, starts: Tensor) -> Tensor:
        """``(E, 2)`` goals at a uniform random distance and direction from the start centroid."""
        e = self.batch_size[0]
        lo, hi = self.config.goal_distance_min, self.config.goal_distance_max
        distance = lo + (hi - lo) * self._rand(e)
        angle = 2 * math.pi * self._rand(e)
        return starts.mean(dim=1) + distance.unsqueeze(-1) * torch.stack([angle.cos(), angle.sin()], dim=-1)

    def _sample_obstacles(self, starts: Tensor, goal: Tensor, tries: int = 16) -> Tensor:
        """``(E, M, 3)`` obstacles ``(x, y, radius)`` in a disk around the start-goal midpoint.

        The disk's radius is half the start-goal distance plus 2 d_safe. An obstacle must clear
        every start by d_safe and the formation around the goal; positions are redrawn (masked,
        vectorized) up to ``tries`` times, and an obstacle that still found no free spot is parked
        far away.
        """
        e, m = self.batch_size[0], self.n_obstacles
        cfg, d_safe = self.config.obstacles, self.reward_config.d_safe
        radius = cfg.radius_min + (cfg.radius_max - cfg.radius_min) * self._rand(e, m)
        centroid = starts.mean(dim=1)
        middle = ((centroid + goal) / 2).unsqueeze(1)
        reach = (torch.linalg.vector_norm(goal - centroid, dim=-1) / 2 + 2 * d_safe)[:, None, None]
        goal_clearance = self.formation.a_gfm.max() + d_safe
        xy = torch.full((e, m, 2), _FAR_AWAY, device=self.device)
        placed = torch.zeros(e, m, dtype=torch.bool, device=self.device)
        for _ in range(tries):
            angle = 2 * math.pi * self._rand(e, m, 1)
            candidate = middle + reach * self._rand(e, m, 1).sqrt() * torch.cat([angle.cos(), angle.sin()], dim=-1)
            to_starts = torch.linalg.vector_norm(candidate.unsqueeze(2) - starts.unsqueeze(1), dim=-1)  # (E, M, N)
            to_goal = torch.linalg.vector_norm(candidate - goal.unsqueeze(1), dim=-1)
            free = (to_starts > (radius + d_safe).unsqueeze(-1)).all(-1) & (to_goal > radius + goal_clearance)
            take = free & ~placed
            xy = torch.where(take.unsqueeze(-1), candidate, xy)
            placed |= take
            if bool(placed.all()):
                break
        return torch.cat([xy, radius.unsqueeze(-1)], dim=-1)

    # ------------------------------------------------------------------------------ measures
    def _measure(self, positions: Tensor, goal: Tensor, pair_dist: Tensor) -> tuple[dict[str, Tensor], Tensor, Tensor, Tensor]:
        """Reward and diagnostics of a state.

        Returns ``(info, reward, rings, formation)``: ``info`` maps INFO_KEYS to ``(E, N)``,
        ``reward`` ``(E, N)``, the team conditions ``rings`` and ``formation`` ``(E,)`` bool.
        """
        rc = self.reward_config
        edge_error = (pair_dist - self.formation.a_fm).abs()
        ring_error = (R.goal_distances(positions, goal) - self.formation.a_gfm).abs()
        rings = R.rings_reached_from_errors(ring_error, self._active, rc.d_wp)
        formation = R.formation_reached_from_errors(edge_error, ring_error, self._active, rc.d_wp, self._edges)
        # what the learner is paid for and stopped by: the same conditions at the tighter d_wp - margin
        d_goal = rc.d_wp - rc.margin
        if rc.margin:
            rings_goal = R.rings_reached_from_errors(ring_error, self._active, d_goal)
            formation_goal = R.formation_reached_from_errors(edge_error, ring_error, self._active, d_goal, self._edges)
        else:
            rings_goal, formation_goal = rings, formation
        edge_error_sum = R.edge_error_sums(edge_error, self._edges)
        collisions = R.collision_counts(pair_dist, rc.d_safe)
        terms = R.reward_terms_from_sums(
            ring_error, edge_error_sum, collisions, r_goal=rc.r_goal, r_collision=rc.r_collision, d_wp=d_goal,
            c_f=rc.c_f, c_g=rc.c_g, team_done=formation_goal if self.goal_bonus is GoalBonus.team else None,
        )
        if rc.c_slot:
            slot_error = R.slot_errors(
                positions, goal, self.formation.offsets, self._active, self.slot_frame is SlotFrame.fit
            )
            terms = terms._replace(formation=terms.formation + rc.c_slot * slot_error)
        if rc.c_near:
            near = R.proximity_sums(pair_dist, rc.d_safe, rc.d_near)
            terms = terms._replace(collision=terms.collision + rc.c_near * near)
        reward = terms.total()

        r_obstacle = torch.zeros_like(reward)
        if self.n_obstacles and self.config.obstacles.penalty:
            touching = self._obstacle_distances(positions) < self._obstacles[..., 2].unsqueeze(1) + rc.d_safe / 2
            r_obstacle = self.config.obstacles.penalty * touching.sum(-1).to(reward.dtype)
            reward = reward + r_obstacle

        info = {
            "goal_error": ring_error,
            "formation_error": edge_error_sum / self._edge_count,
            "collisions": collisions,
            "r_goal": terms.goal,
            "r_formation": terms.formation,
            "r_collision": terms.collision,
            "r_obstacle": r_obstacle,
        }
        if self.termination is Termination.ring:
            terminated = rings_goal
        elif self.termination is Termination.ring_and_formation:
            terminated = formation_goal
        else:
            terminated = torch.zeros_like(rings)
        return info, reward, rings, formation, terminated

    def _obstacle_distances(self, positions: Tensor) -> Tensor:
        """``(E, N, M)`` distance from each agent to each obstacle's centre."""
        return torch.linalg.vector_norm(positions.unsqueeze(2) - self._obstacles[..., :2].unsqueeze(1), dim=-1)

    def _observe(self, positions: Tensor, goal: Tensor, pair_dist: Tensor | None = None) -> Tensor:
        """``(E, N, obs_dim)`` observation of every agent (section 4.1.1, plus slot one-hot).

        ``pair_dist`` ``(E, N, N)``: the step's pairwise distances, if already computed."""
        e, n = positions.shape[:2]
        goal_b = goal.unsqueeze(1).expand(e, n, 2)
        if self.observation_mode is ObservationMode.paper:
            parts = [positions, goal_b, _drop_diagonal(positions.unsqueeze(1).expand(e, n, n, 2)).flatten(-2)]
        else:
            parts = [goal_b - positions, _drop_diagonal(positions.unsqueeze(1) - positions.unsqueeze(2)).flatten(-2)]
        if self.config.observed_neighbours:
            pair_dist = R.pairwise_distances(positions) if pair_dist is None else pair_dist
            parts.append(self._nearest_neighbours(positions, pair_dist).flatten(-2))
        parts.append(self._one_hot.expand(e, n, n))
        k = self.config.obstacles.observed
        if k:
            dist = self._obstacle_distances(positions)  # (E, N, M)
            nearest = dist.topk(k, dim=-1, largest=False).indices  # (E, N, k)
            obstacles = self._obstacles.unsqueeze(1).expand(e, n, -1, 3)
            chosen = obstacles.gather(2, nearest.unsqueeze(-1).expand(e, n, k, 3))
            relative = torch.cat([chosen[..., :2] - positions.unsqueeze(2), chosen[..., 2:]], dim=-1)
            parts.append(relative.flatten(-2))
        observed = torch.cat(parts, dim=-1)
        if self.config.obs_noise > 0:  # on the observed positions only (not the one-hot or obstacles)
            p = observed[..., : self._observed_positions]
            observed[..., : self._observed_positions] = p + self.config.obs_noise * self._randn(*p.shape)
        return observed

    def _nearest_neighbours(self, positions: Tensor, pair_dist: Tensor) -> Tensor:
        """``(E, N, k, 2)`` the k nearest other agents of each agent, nearest first: relative to it
        (``relative`` mode) or absolute (``paper``). A collision is a matter of one's nearest
        neighbours, which the index-ordered block hides behind a min over N - 1 entries."""
        e, n = positions.shape[:2]
        k = self.config.observed_neighbours
        dist = pair_dist.masked_fill(torch.eye(n, dtype=torch.bool, device=positions.device), math.inf)
        nearest = dist.topk(k, dim=-1, largest=False).indices  # (E, N, k)
        chosen = positions.unsqueeze(1).expand(e, n, n, 2).gather(2, nearest.unsqueeze(-1).expand(e, n, k, 2))
        return chosen - positions.unsqueeze(2) if self.observation_mode is ObservationMode.relative else chosen

    def _compute_eager(self, positions: Tensor, goal: Tensor):
        """Everything a step computes from the new state: ``(info, reward, rings, formation, observation)``."""
        pair_dist = R.pairwise_distances(positions)  # (E, N, N), shared by the reward and the observation
        info, reward, rings, formation, terminated = self._measure(positions, goal, pair_dist)
        return info, reward, rings, formation, terminated, self._observe(positions, goal, pair_dist)

    def _output(self, info, rings, formation, observation) -> TensorDict:
        e, n = self.batch_size[0], self.n_agents
        agents = TensorDict(
            {
                "observation": observation,
                "position": self._positions,  # state tensors are replaced each step, never mutated: no copy
                "info": TensorDict({k: v.unsqueeze(-1) for k, v in info.items()}, batch_size=(e, n)),
            },
            batch_size=(e, n),
        )
        out = TensorDict(
            {
                "agents": agents,
                "goal": self._goal,
                "rings_reached": rings.unsqueeze(-1),
                "formation_reached": formation.unsqueeze(-1),
            },
            batch_size=(e,),
            device=self.device,
        )
        if self.n_obstacles:
            out["obstacles"] = self._obstacles
        return out

    # ------------------------------------------------------------------------------ checkpoints
    def get_state(self) -> dict[str, Tensor]:
        """The simulation state and RNG, for exact resumes."""
        return {
            "positions": self._positions, "goal": self._goal, "obstacles": self._obstacles,
            "steps": self._steps, "rng": self._rng.get_state(),
        }

    def restore_state_on_next_reset(self, state: dict[str, Tensor]) -> None:
        """Make the next full ``reset()`` return ``state`` instead of new episodes.

        A collector resets its env when it is built; this lets a resumed run's collector start
        from the interrupted episodes rather than fresh ones.
        """
        self._pending_state = state

    # ------------------------------------------------------------------------------ EnvBase API
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        reset = None if tensordict is None else tensordict.get("_reset", None)
        pending = getattr(self, "_pending_state", None)
        if pending is not None and reset is None:
            self._pending_state = None
            self._load_state(pending)
        else:
            self._start_episodes(None if reset is None else reset.reshape(-1))
        info, _, rings, formation, _, observation = self._compute(self._positions, self._goal)
        out = self._output(info, rings, formation, observation)
        no = torch.zeros(self.batch_size[0], 1, dtype=torch.bool, device=self.device)
        out.update({"done": no, "terminated": no.clone(), "truncated": no.clone()})
        return out

    def _load_state(self, state: dict[str, Tensor]) -> None:
        dev = self.device
        self._positions, self._goal = state["positions"].to(dev), state["goal"].to(dev)
        self._obstacles, self._steps = state["obstacles"].to(dev), state["steps"].to(dev)
        self._rng.set_state(state["rng"])

    def _start_episodes(self, mask: Tensor | None) -> None:
        """New random episodes in the sub-envs where ``mask`` ``(E,)`` is True (all if None)."""
        starts = self._sample_starts()
        goal = self._sample_goals(starts)
        obstacles = self._sample_obstacles(starts, goal) if self.n_obstacles else self._obstacles
        if mask is None:
            self._positions, self._goal, self._obstacles = starts, goal, obstacles
            self._steps = torch.zeros_like(self._steps)
        else:
            self._positions = torch.where(mask[:, None, None], starts, self._positions)
            self._goal = torch.where(mask[:, None], goal, self._goal)
            self._obstacles = torch.where(mask[:, None, None], obstacles, self._obstacles)
            self._steps = torch.where(mask, 0, self._steps)

    def _scripted_velocity(self, positions: Tensor, goal: Tensor) -> Tensor:
        """``(E, N, 2)`` the non-cooperative script: straight to the goal at constant speed, stopping there."""
        to_goal = goal.unsqueeze(1) - positions
        distance = torch.linalg.vector_norm(to_goal, dim=-1, keepdim=True)
        dt, speed = self.config.dt, self.config.noncoop_speed
        step = torch.minimum(distance, torch.full_like(distance, speed * dt))
        return to_goal / distance.clamp_min(1e-12) * step / dt

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        v = self.config.v_max
        velocity = tensordict.get(("agents", "action")).clamp(-v, v)
        if self._noncoop.any():
            scripted = self._scripted_velocity(self._positions, self._goal)
            velocity = torch.where(self._noncoop[:, None], scripted, velocity)
        if self.config.fail_step >= 0 and self._fails.any():
            stopped = (self._steps >= self.config.fail_step)[:, None] & self._fails  # (E, N)
            velocity = velocity.masked_fill(stopped.unsqueeze(-1), 0.0)
        self._positions = self._positions + velocity * self.config.dt
        self._steps = self._steps + 1

        info, reward, rings, formation, terminated, observation = self._compute(self._positions, self._goal)
        truncated = (self._steps >= self.config.max_steps) & ~terminated

        out = self._output(info, rings, formation, observation)
        out.set(("agents", "reward"), reward.unsqueeze(-1))
        out.update(
            {
                "terminated": terminated.unsqueeze(-1),
                "truncated": truncated.unsqueeze(-1),
                "done": (terminated | truncated).unsqueeze(-1),
            }
        )
        return out


def make_formation_from_config(cfg) -> Formation:
    """The ``Formation`` that ``cfg.formation`` describes (``cfg``: Config or Hydra DictConfig)."""
    from formation.config import as_config
    from formation.shapes import make_formation

    config = as_config(cfg)
    f = config.formation
    return make_formation(
        f.name, f.n_agents, f.spacing, points=f.points, a_fm=f.a_fm, a_gfm=f.a_gfm, edges=f.edges,
        d_safe=config.reward.d_safe,
    )


def make_env(cfg, *, num_envs: int | None = None, seed: int | None = None, device=None, **overrides) -> FormationEnv:
    """A ``FormationEnv`` from the Hydra config (``formation``, ``env``, ``reward``, ``seed``, ``device``).

    ``num_envs``, ``seed``, ``device`` and ``overrides`` (EnvConfig fields) take precedence over the
    config, so that evaluation envs can share a training config.
    """
    from formation.config import as_config

    config = as_config(cfg)
    if num_envs is not None:
        overrides["num_envs"] = num_envs
    return FormationEnv(
        make_formation_from_config(config),
        config.env,
        config.reward,
        device=resolve_device(device or config.device),
        seed=config.seed if seed is None else seed,
        **overrides,
    )


def resolve_device(name: str | torch.device) -> torch.device:
    """``cpu`` | ``cuda`` | ``cuda:K`` | ``auto`` (cuda when available) -> a torch device."""
    if str(name) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device = {name} but CUDA is not available on this machine (use device=cpu or auto)")
    return device
