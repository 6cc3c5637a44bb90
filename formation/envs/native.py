"""The formation task as a batched TorchRL environment.

``FormationEnv`` wraps the pure task core (``formation.task.FormationTask``: sampling, dynamics,
reward, observation, termination) in TorchRL's ``EnvBase``: specs, ``_reset`` / ``_step``, seeding,
partial resets and the state a resume needs. ``E = num_envs`` episodes of ``N`` agents step as one
set of tensors (no Python loop over environments or agents).

Specs are nested as TorchRL's multi-agent environments are: per-agent entries under ``"agents"``
with shape ``(E, N, ...)``, ``done``/``terminated``/``truncated`` at the root ``(E, 1)``.
``terminated`` comes from the reward's end-of-episode condition, ``truncated`` from ``max_steps``
(never ``terminated``, so TD3 bootstraps through time-outs).
"""

from __future__ import annotations

import dataclasses

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from formation.config.schema import FORMATION_SCENARIO, Config, ConfigError, EnvBackend, EnvConfig, RewardConfig, SlotAssignment
from formation.task import INFO_KEYS, Episodes, FormationTask, TaskView, make_formation_from_config, observation_dim
from formation.task.shapes import Formation

__all__ = ["FormationEnv", "INFO_KEYS", "make_env", "make_formation_from_config", "resolve_device", "observation_dim"]


class FormationEnv(TaskView, EnvBase):
    """Batched formation-control environment; see the module docstring.

    Args:
        formation: the target formation (``shapes.make_formation``), or a ``teams.TeamPool``: each
            episode draws its team (shape and size, padded to the pool's N), reported as ``"team"``.
        config: environment parameters; keyword ``overrides`` replace its fields.
        reward: reward constants and variant (default: the paper's, Table 1).
        device: where every tensor lives.
        seed: seeds the environment's own generator (default: drawn from torch's global RNG).
        replicas: the sub-envs are ``replicas`` equal blocks that start the same episodes (the
            evaluation of ``run.seeds`` stacked policies: every seed on the same scenarios).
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
        replicas: int = 1,
        **overrides,
    ) -> None:
        config = dataclasses.replace(config or EnvConfig(), **overrides)
        if replicas < 1 or config.num_envs % replicas:
            raise ConfigError(f"env: {config.num_envs} sub-envs cannot form {replicas} equal replica blocks")
        self.replicas = replicas
        reward = reward or RewardConfig()
        super().__init__(device=device, batch_size=torch.Size([config.num_envs]))
        self.task = FormationTask(formation, config, reward, self.device)
        self.config, self.reward_config = self.task.config, reward  # max_steps a number

        e, n, dev = config.num_envs, self.n_agents, self.device
        self._positions = torch.zeros(e, n, 2, device=dev)
        self._goal = torch.zeros(e, 2, device=dev)
        self._obstacles = torch.zeros(e, self.n_obstacles, 3, device=dev)
        self._steps = torch.zeros(e, dtype=torch.long, device=dev)
        self._velocities = torch.zeros(e, n, 2, device=dev)  # flown in the last step (env.observed_velocities observes them)
        self._observation: Tensor | None = None  # the last one returned
        self._team_key = None  # what self.team was built from
        self.mixed = self.task.pool is not None
        self._team_index = torch.zeros(e, dtype=torch.long, device=dev) if self.mixed else None
        self.assigned = SlotAssignment(config.slot_assignment) is not SlotAssignment.fixed
        self._slot_of = torch.arange(n, device=dev).expand(e, n).clone() if self.assigned else None
        self.draws_roles = self.task.draws_roles
        self._roles = torch.zeros(e, n, dtype=torch.long, device=dev) if self.draws_roles else None
        self._fail_at = torch.full((e,), -1, dtype=torch.long, device=dev) if self.draws_roles else None
        # torch.compile of the per-step maths: ~1.6x on it at E = 1024, N = 10, after ~20 s of compiling
        measure = self.task.measure_and_observe
        self._compute = torch.compile(measure, dynamic=False) if config.compile else measure
        self._make_specs()
        self.set_seed(int(torch.empty((), dtype=torch.int64).random_().item()) if seed is None else seed)

    # ------------------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        e, n = self.batch_size[0], self.n_agents
        dev = self.device
        flag = lambda: Categorical(2, shape=(e, 1), dtype=torch.bool, device=dev)  # noqa: E731
        per_agent = lambda *s: Unbounded(shape=(e, n, *s), device=dev)  # noqa: E731
        info = Composite({k: per_agent(1) for k in INFO_KEYS}, shape=(e, n), device=dev)
        agents_obs = Composite(observation=per_agent(self.obs_dim), position=per_agent(2), info=info, shape=(e, n), device=dev)
        if self.assigned:  # which slot each agent flies this episode (metrics need it)
            agents_obs["slot"] = Categorical(n, shape=(e, n), dtype=torch.long, device=dev)
        if self.draws_roles:  # teams.ROLE_*: cooperative, non-cooperative or failing this episode
            agents_obs["role"] = Categorical(3, shape=(e, n), dtype=torch.long, device=dev)
        if self.task.overrides_actions:  # whose action the last step replaced (scripted, stopped): TD3's losses leave them out
            agents_obs["overridden"] = Categorical(2, shape=(e, n), dtype=torch.bool, device=dev)
        observation = {
            "agents": agents_obs,
            "goal": Unbounded(shape=(e, 2), device=dev),
            "rings_reached": flag(),
            "formation_reached": flag(),
        }
        if self.n_obstacles:
            observation["obstacles"] = Unbounded(shape=(e, self.n_obstacles, 3), device=dev)
        if self.mixed:  # which of the pool's teams each episode flies (metrics need it)
            observation["team"] = Categorical(len(self.task.pool), shape=(e, 1), dtype=torch.long, device=dev)
        self.observation_spec = Composite(observation, shape=(e,), device=dev)
        v = self.config.v_max
        self.action_spec = Composite(
            agents=Composite(action=Bounded(-v, v, shape=(e, n, 2), device=dev), shape=(e, n)),
            shape=(e,),
            device=dev,
        )
        self.reward_spec = Composite(agents=Composite(reward=per_agent(1), shape=(e, n)), shape=(e,), device=dev)
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=(e,), device=dev)

    # ------------------------------------------------------------------------------ seeding
    def _set_seed(self, seed: int | None) -> None:
        self._rng = torch.Generator(device=self.device)
        self._rng.manual_seed(int(seed) if seed is not None else 0)

    def _observe(self, positions: Tensor, goal: Tensor) -> Tensor:
        """``(E, N, obs_dim)`` what the agents would observe in the state ``positions``, ``goal``."""
        return self.task.observe(positions, goal, self._obstacles, self._rng, team=self.team, velocities=self._velocities)

    @property
    def team(self):
        """The current episodes' ``teams.Team``: batched ``(E, ...)`` for a mixture or assigned slots, else the run's one.
        Built again only when episodes start or slots change: the state tensors are replaced, never mutated, so their
        identity says when (the (E, N, N) gathers of A_FM and the edges cost a 1,000-agent step 15 %)."""
        key = (self._team_index, self._slot_of, self._roles)
        if self._team_key is None or any(now is not then for now, then in zip(key, self._team_key)):
            self._team_key, self._team = key, self.task.episode_team(*key)
        return self._team

    def _output(self, info, rings, formation, observation, overridden: Tensor | None = None) -> TensorDict:
        e, n = self.batch_size[0], self.n_agents
        self._observation = observation  # the resume state keeps it (its noise is drawn)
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
        if self.mixed:
            out["team"] = self._team_index.unsqueeze(-1)
        if self.assigned:
            out["agents", "slot"] = self._slot_of
        if self.draws_roles:
            out["agents", "role"] = self._roles
        if self.task.overrides_actions:  # a reset's: nobody has flown yet
            out["agents", "overridden"] = torch.zeros(e, n, dtype=torch.bool, device=self.device) if overridden is None else overridden
        return out

    # ------------------------------------------------------------------------------ checkpoints
    def get_state(self) -> dict[str, Tensor]:
        """The simulation state and RNG, for exact resumes."""
        state = {
            "positions": self._positions,
            "goal": self._goal,
            "obstacles": self._obstacles,
            "steps": self._steps,
            "velocities": self._velocities,
            "rng": self._rng.get_state(),
            "observation": self._observation,
        }
        if self.mixed:
            state["team_index"] = self._team_index
        if self.assigned:
            state["slot_of"] = self._slot_of
        if self.draws_roles:
            state["roles"], state["fail_at"] = self._roles, self._fail_at
        return state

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
            pending = None
            self._start_episodes(None if reset is None else reset.reshape(-1))
        measured, observation = self._compute(self._positions, self._goal, self._obstacles, self._rng, self.team, self._velocities)
        if pending is not None and pending.get("observation") is not None:  # what the stopped run's policy would have seen next
            observation = pending["observation"].to(self.device)
            self._rng.set_state(pending["rng"])  # its observation noise was drawn before the stop
        out = self._output(measured.info, measured.rings, measured.formation, observation)
        no = torch.zeros(self.batch_size[0], 1, dtype=torch.bool, device=self.device)
        out.update({"done": no, "terminated": no.clone(), "truncated": no.clone()})
        return out

    def _load_state(self, state: dict[str, Tensor]) -> None:
        dev = self.device
        self._positions, self._goal = state["positions"].to(dev), state["goal"].to(dev)
        self._obstacles, self._steps = state["obstacles"].to(dev), state["steps"].to(dev)
        self._velocities = state["velocities"].to(dev) if "velocities" in state else torch.zeros_like(self._positions)  # older runs
        if self.mixed:
            self._team_index = state["team_index"].to(dev)
        if self.assigned:
            self._slot_of = state["slot_of"].to(dev)
        if self.draws_roles:
            self._roles, self._fail_at = state["roles"].to(dev), state["fail_at"].to(dev)
        self._rng.set_state(state["rng"])

    def _start_episodes(self, mask: Tensor | None) -> None:
        """New random episodes in the sub-envs where ``mask`` ``(E,)`` is True (all if None)."""
        episodes = self.task.sample_episodes(self._rng, self.batch_size[0] // self.replicas).repeated(self.replicas)
        if mask is not None:
            current = Episodes(self._positions, self._goal, self._obstacles, self._team_index, self._slot_of, self._roles, self._fail_at)
            episodes = episodes.where(mask, current)
            self._steps = torch.where(mask, 0, self._steps)
            self._velocities = torch.where(mask.view(-1, 1, 1), 0.0, self._velocities)
        else:
            self._steps = torch.zeros_like(self._steps)
            self._velocities = torch.zeros_like(self._velocities)
        (self._positions, self._goal, self._obstacles, self._team_index, self._slot_of, self._roles, self._fail_at) = episodes

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.task.reassigns:  # agents that stop now leave their slots to the others
            self._slot_of = self.task.failure_slots(
                self._positions, self._goal, self._steps, self._team_index, self._slot_of, self._roles, self._fail_at
            )
        team = self.team
        velocity = self.task.velocities(tensordict.get(("agents", "action")), self._positions, self._goal, self._steps, team, self._fail_at)
        overridden = self.task.overridden(self._steps, team, self._fail_at) if self.task.overrides_actions else None
        self._positions = self._positions + velocity * self.config.dt
        self._steps, self._velocities = self._steps + 1, velocity

        measured, observation = self._compute(self._positions, self._goal, self._obstacles, self._rng, team, self._velocities)
        terminated = measured.terminated
        truncated = (self._steps >= self.config.max_steps) & ~terminated

        out = self._output(measured.info, measured.rings, measured.formation, observation, overridden)
        out.set(("agents", "reward"), measured.reward.unsqueeze(-1))
        out.update(
            {
                "terminated": terminated.unsqueeze(-1),
                "truncated": truncated.unsqueeze(-1),
                "done": (terminated | truncated).unsqueeze(-1),
            }
        )
        return out


def make_env(config: Config, *, num_envs: int | None = None, seed: int | None = None, device=None, replicas: int = 1, **overrides) -> FormationEnv:
    """A ``FormationEnv`` from a typed ``Config`` (``formation``, ``env``, ``reward``, ``seed``, ``device``); with
    ``env.backend: vmas`` the same task under VMAS physics (``formation.envs.vmas_env.FormationVmasEnv``, the same keys);
    with ``env.scenario`` another than ``formation``, that scenario of VMAS's own (``formation.envs.vmas_env.VmasScenarioEnv``).

    ``num_envs``, ``seed``, ``device`` and ``overrides`` (EnvConfig fields) take precedence over the
    config, so that evaluation envs can share a training config.
    """
    if num_envs is not None:
        overrides["num_envs"] = num_envs
    if EnvBackend(config.env.backend) is EnvBackend.vmas and config.env.scenario != FORMATION_SCENARIO:
        from formation.envs.vmas_env import VmasScenarioEnv  # a scenario of VMAS's own: no task core

        return VmasScenarioEnv(
            dataclasses.replace(config.env, **overrides),
            config.formation.n_agents,
            device=resolve_device(device or config.device),
            seed=config.seed if seed is None else seed,
            replicas=replicas,
        )
    if EnvBackend(config.env.backend) is EnvBackend.vmas:
        from formation.envs.vmas_env import FormationVmasEnv  # VMAS is imported only when asked for

        return FormationVmasEnv(
            make_formation_from_config(config),
            dataclasses.replace(config.env, **overrides),
            config.reward,
            device=resolve_device(device or config.device),
            seed=config.seed if seed is None else seed,
            replicas=replicas,
        )
    return FormationEnv(
        make_formation_from_config(config),
        config.env,
        config.reward,
        device=resolve_device(device or config.device),
        seed=config.seed if seed is None else seed,
        replicas=replicas,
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
