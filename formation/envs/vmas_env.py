"""The formation task under VMAS physics (``env.backend: vmas``, ``env=vmas``), and VMAS's own scenarios.

``FormationVmasEnv`` is TorchRL's ``VmasEnv`` over ``formation.envs.vmas_scenario.FormationScenario`` with the
native env's keys and attributes, so the trainer, evaluation and plots run on it unchanged: the nested
``("agents", ...)`` entries, ``goal``, ``rings_reached``, ``formation_reached`` (and ``obstacles``, ``team``,
``("agents", "slot")``, ``("agents", "role")`` where they apply), and ``truncated`` at ``env.max_steps``
(``VmasEnv``'s own ``max_steps`` would report time-outs as ``terminated``). ``VmasScenarioEnv`` runs a
scenario of VMAS's own (e.g. ``navigation``) through the same trainer and evaluation.
"""

from __future__ import annotations

import contextlib
import dataclasses

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs.libs.vmas import VmasEnv

from formation.config.schema import ConfigError, EnvConfig, RewardConfig, SlotAssignment, VmasDynamics
from formation.envs.vmas_scenario import FormationScenario, validate_vmas_config
from formation.task import Episodes, FormationTask, TaskView
from formation.task.shapes import Formation
from formation.task.teams import TeamPool

__all__ = ["FormationScenario", "FormationVmasEnv", "VmasScenarioEnv", "validate_vmas_config"]


class FormationVmasEnv(TaskView, VmasEnv):
    """TorchRL's ``VmasEnv`` over ``FormationScenario`` with ``FormationEnv``'s keys, attributes and
    resume state; the arguments are ``FormationEnv``'s.

    ``VmasEnv`` resets a partial batch one sub-env at a time and stacks N per-agent TensorDicts
    every step; here a partial reset is one batched call, and the step's outputs are the
    scenario's batched tensors, set once.
    """

    def __init__(
        self,
        formation: Formation | TeamPool,
        config: EnvConfig,
        reward: RewardConfig,
        *,
        device: torch.device | str = "cpu",
        seed: int | None = None,
        replicas: int = 1,
    ) -> None:
        validate_vmas_config(config)
        if replicas < 1 or config.num_envs % replicas:
            raise ConfigError(f"env: {config.num_envs} sub-envs cannot form {replicas} equal replica blocks")
        task = FormationTask(formation, config, reward, device)
        if task.reassigns:
            raise ConfigError("env.reassign_on_failure = true with failing agents is implemented for env.backend = native only")
        self.task, self.config, self.reward_config, self.replicas = task, task.config, reward, replicas  # max_steps a number
        self.mixed = task.pool is not None
        self.assigned = SlotAssignment(config.slot_assignment) is not SlotAssignment.fixed
        self.draws_roles = task.draws_roles
        self._pending_state = None
        super().__init__(
            FormationScenario(),
            num_envs=config.num_envs,
            continuous_actions=True,
            max_steps=None,
            device=device,
            seed=seed,
            clamp_actions=True,
            task=task,
            replicas=replicas,
        )
        # VmasEnv hands the seed to VMAS alone; the scenario's generator (episodes, noise) is ours
        self.set_seed(int(torch.empty((), dtype=torch.int64).random_().item()) if seed is None else seed)

    @property
    def team(self):
        return self.scenario.team

    # ------------------------------------------------------------------------------ specs
    def _make_specs(self, env) -> None:
        super()._make_specs(env)
        n, dev = self.task.n_agents, self.device
        obs = self.full_observation_spec_unbatched
        obs["agents", "position"] = Unbounded(shape=(n, 2), device=dev)
        obs["goal"] = Unbounded(shape=(2,), device=dev)
        flag = lambda: Categorical(2, shape=(1,), dtype=torch.bool, device=dev)  # noqa: E731
        obs["rings_reached"], obs["formation_reached"] = flag(), flag()
        if self.n_obstacles:
            obs["obstacles"] = Unbounded(shape=(self.n_obstacles, 3), device=dev)
        if self.mixed:
            obs["team"] = Categorical(len(self.task.pool), shape=(1,), dtype=torch.long, device=dev)
        if self.assigned:
            obs["agents", "slot"] = Categorical(n, shape=(n,), dtype=torch.long, device=dev)
        if self.draws_roles:
            obs["agents", "role"] = Categorical(3, shape=(n,), dtype=torch.long, device=dev)
        if self.task.overrides_actions:  # as FormationEnv's
            obs["agents", "overridden"] = Categorical(2, shape=(n,), dtype=torch.bool, device=dev)
        self.full_observation_spec_unbatched = obs
        self.full_done_spec_unbatched = Composite(done=flag(), terminated=flag(), truncated=flag(), device=dev)

    def _set_seed(self, seed: int | None) -> None:
        super()._set_seed(seed)  # VMAS's own random state (it draws nothing in this scenario)
        self.scenario.rng.manual_seed(int(seed) if seed is not None else 0)

    # ------------------------------------------------------------------------------ outputs
    def _output(self, with_reward: bool) -> TensorDict:
        scenario = self.scenario
        measured, observation = scenario._cache
        episodes, e, n = scenario.episodes, self.batch_size[0], self.n_agents
        agents = {
            "observation": observation,
            "position": scenario.positions,
            "info": TensorDict({k: v.unsqueeze(-1) for k, v in measured.info.items()}, batch_size=(e, n)),
        }
        if with_reward:
            agents["reward"] = measured.reward.unsqueeze(-1)
        if self.assigned:
            agents["slot"] = episodes.slot_of
        if self.draws_roles:
            agents["role"] = episodes.roles
        if self.task.overrides_actions:  # a reset's: nobody has flown yet
            agents["overridden"] = scenario.overridden if with_reward else torch.zeros_like(scenario.overridden)
        out = {
            "agents": TensorDict(agents, batch_size=(e, n)),
            "goal": episodes.goal,
            "rings_reached": measured.rings.unsqueeze(-1),
            "formation_reached": measured.formation.unsqueeze(-1),
        }
        if self.n_obstacles:
            out["obstacles"] = episodes.obstacles
        if self.mixed:
            out["team"] = episodes.team_index.unsqueeze(-1)
        return TensorDict(out, batch_size=(e,), device=self.device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        reset = None if tensordict is None else tensordict.get("_reset", None)
        if self._pending_state is not None and reset is None:
            self._load_state(self._pending_state)
            self._pending_state = None
        elif reset is None or bool(reset.all()):
            self._env.reset(return_observations=False)  # VMAS resets its world, then the scenario draws episodes
        else:
            self.scenario.reset_where(reset.reshape(-1))
        out = self._output(with_reward=False)
        no = torch.zeros(self.batch_size[0], 1, dtype=torch.bool, device=self.device)
        out.update({"done": no, "terminated": no.clone(), "truncated": no.clone()})
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get(("agents", "action"))
        self._env.step(list(action.unbind(dim=1)))  # physics; the scenario refreshes its cache in post_step
        out = self._output(with_reward=True)
        terminated = self.scenario.measured.terminated
        truncated = (self.scenario.steps >= self.config.max_steps) & ~terminated
        out.update({"terminated": terminated.unsqueeze(-1), "truncated": truncated.unsqueeze(-1), "done": (terminated | truncated).unsqueeze(-1)})
        return out

    # ------------------------------------------------------------------------------ checkpoints
    def get_state(self) -> dict[str, Tensor]:
        """The simulation state and RNG, for exact resumes (as ``FormationEnv.get_state``, plus velocities)."""
        scenario = self.scenario
        episodes = scenario.episodes
        state = {
            "positions": scenario.positions,
            "velocities": scenario.velocities,
            "goal": episodes.goal,
            "obstacles": episodes.obstacles,
            "steps": scenario.steps,
            "rng": scenario.rng.get_state(),
            "observation": scenario._cache[1],
        }
        for key, value in (
            ("team_index", episodes.team_index),
            ("slot_of", episodes.slot_of),
            ("roles", episodes.roles),
            ("fail_at", episodes.fail_at),
        ):
            if value is not None:
                state[key] = value
        if scenario.dynamics is VmasDynamics.pid:
            controllers = [a.controller for a in scenario.world.agents]
            state["pid_integral"] = torch.stack([c.accum_errs for c in controllers], 1)
            state["pid_previous_error"] = torch.stack([c.prev_err for c in controllers], 1)
        return state

    def restore_state_on_next_reset(self, state: dict[str, Tensor]) -> None:
        """Make the next full ``reset()`` return ``state`` instead of new episodes (see ``FormationEnv``)."""
        self._pending_state = state

    def _load_state(self, state: dict[str, Tensor]) -> None:
        scenario, dev = self.scenario, self.device
        get = lambda key: state[key].to(dev) if key in state else None  # noqa: E731
        positions = get("positions")
        scenario.episodes = Episodes(positions, get("goal"), get("obstacles"), get("team_index"), get("slot_of"), get("roles"), get("fail_at"))
        scenario.steps = get("steps")
        velocities = get("velocities")
        scenario.set_bodies(positions, torch.zeros_like(positions) if velocities is None else velocities)
        if scenario.dynamics is VmasDynamics.pid and "pid_integral" in state:
            for i, agent in enumerate(scenario.world.agents):
                agent.controller.accum_errs = get("pid_integral")[:, i].clone()
                agent.controller.prev_err = get("pid_previous_error")[:, i].clone()
        if "observation" in state:  # what the stopped run's policy would have seen next (its noise already drawn)
            scenario._cache = (scenario.measured, get("observation"))
        scenario.rng.set_state(state["rng"])  # after set_bodies' refresh, which drew noise of its own


@torch.no_grad()
def render_episode(env: FormationVmasEnv | VmasScenarioEnv, policy, path, env_index: int = 0, fps: int = 10):
    """One episode of ``policy`` (None: random) drawn by VMAS's own renderer, as a GIF at ``path``.

    Headless through EGL where it is available (as here), else it needs a display (e.g. Xvfb). The
    view is fixed on the start-to-goal stretch of sub-env ``env_index``, so the camera does not jump.
    """
    from PIL import Image
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    td = env.reset()
    scenario = env.scenario
    if env.task is not None:  # VMAS's own scenarios set their view themselves
        start = scenario.positions[env_index].mean(0)
        goal = scenario.episodes.goal[env_index]
        reach = float(scenario.team.a_gfm.max()) + scenario.task.d_safe
        scenario.render_origin = tuple(((start + goal) / 2).tolist())
        half_width = float((goal - start).norm() / 2 + reach + 1.0)
        scenario.viewer_zoom = half_width**0.5  # VMAS shows max(zoom^2, what fits the agents) either side of the origin
    frames = [env._env.render(mode="rgb_array", env_index=env_index)]
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(env.config.max_steps):
            td = env.step(policy(td) if policy is not None else env.rand_action(td))
            frames.append(env._env.render(mode="rgb_array", env_index=env_index))
            td = td["next"]
            if bool(td["done"][env_index]):
                break
    images = [Image.fromarray(frame) for frame in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return path


class VmasScenarioEnv(VmasEnv):
    """A scenario of VMAS's own (``env=vmas env.scenario=navigation``) behind the interface the trainer,
    the algorithms and ``evaluate.py`` use: one agent group ``"agents"``, time-outs at
    ``env.max_steps`` as ``truncated`` (``VmasEnv``'s own ``max_steps`` reports them as ``terminated``,
    and TD3 would not bootstrap through them), and no task core (``task`` is None: the metrics are the
    return, the episode length and how often the scenario ended the episode itself; see
    ``formation.evaluation.metrics.scenario_metrics``).

    VMAS scenarios draw their episodes from torch's global random state, and VMAS's ``seed`` resets
    it; each call into VMAS here runs on a random state of this env's own, so that seeding an
    evaluation env does not replay the trainer's exploration noise, and the env's episodes depend on
    its seed alone. A scenario's episodes are not saved in checkpoints: a resumed run continues the
    learner exactly and starts new episodes. With ``replicas`` (stacked seeds) every seed is
    evaluated on episodes of its own, not on copies of the same ones.
    """

    score_metric = "episode_return"  # a scenario of VMAS's own has no success: its return scores a policy
    score_is_rate = False  # so run.stop_success never fires: such a run trains its budget

    task = None
    mixed = False
    n_obstacles = 0

    def __init__(self, config: EnvConfig, n_agents: int, *, device: torch.device | str = "cpu", seed: int | None = None, replicas: int = 1) -> None:
        validate_vmas_config(config)
        self.replicas = replicas
        self._own_state: tuple[Tensor, ...] | None = None  # (CPU, [CUDA]) generator states
        self._rng_device = torch.device(device)
        with self._own_random_state():
            super().__init__(
                config.scenario,
                num_envs=config.num_envs,
                continuous_actions=True,
                max_steps=None,
                device=device,
                seed=seed,
                n_agents=n_agents,
                **dict(config.scenario_kwargs),
            )
        if list(self.group_map) != ["agents"] or isinstance(self.observation_spec["agents", "observation"], Composite):
            raise ConfigError(
                f"env.scenario = {config.scenario!r}: its agents form the groups {dict(self.group_map)}; the "
                "trainer needs one group 'agents' whose agents each observe one tensor"
            )
        high = self.full_action_spec_unbatched["agents", "action"].space.high
        if high.shape[-1] != 2 or not bool((high == high.flatten()[0]).all()):
            raise ConfigError(
                f"env.scenario = {config.scenario!r}: its actions {tuple(high.shape)} in [-{high.tolist()}, ...] "
                "are not one 2-D velocity bounded alike on both axes"
            )
        self.config = dataclasses.replace(config, v_max=float(high.flatten()[0]))  # the algorithms scale their noise by it
        self._steps = torch.zeros(self.batch_size[0], dtype=torch.long, device=self.device)

    @property
    def obs_dim(self) -> int:
        return self.full_observation_spec_unbatched["agents", "observation"].shape[-1]

    @contextlib.contextmanager
    def _own_random_state(self):
        """Run VMAS on this env's random state, and leave the caller's as it was."""
        cuda = [self._rng_device] if self._rng_device.type == "cuda" else []
        with torch.random.fork_rng(devices=cuda, device_type="cuda"):
            if self._own_state is not None:
                torch.set_rng_state(self._own_state[0])
                if cuda:
                    torch.cuda.set_rng_state(self._own_state[1], self._rng_device)
            yield
            self._own_state = (torch.get_rng_state(), *([torch.cuda.get_rng_state(self._rng_device)] if cuda else []))

    def _make_specs(self, env) -> None:
        super()._make_specs(env)
        flag = Categorical(2, shape=(1,), dtype=torch.bool, device=self.device)
        self.full_done_spec_unbatched = Composite(done=flag.clone(), terminated=flag.clone(), truncated=flag.clone(), device=self.device)

    def _set_seed(self, seed: int | None) -> None:
        with self._own_random_state():
            super()._set_seed(seed)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        reset = None if tensordict is None else tensordict.get("_reset", None)
        with self._own_random_state():
            out = super()._reset(tensordict, **kwargs)
        self._steps = torch.zeros_like(self._steps) if reset is None else torch.where(reset.reshape(-1), 0, self._steps)
        no = torch.zeros(self.batch_size[0], 1, dtype=torch.bool, device=self.device)
        out.update({"done": no, "terminated": no.clone(), "truncated": no.clone()})
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        with self._own_random_state():
            out = super()._step(tensordict)
        self._steps = self._steps + 1
        terminated = out["terminated"].reshape(-1, 1)
        truncated = (self._steps >= self.config.max_steps).unsqueeze(-1) & ~terminated
        out.update({"terminated": terminated, "truncated": truncated, "done": terminated | truncated})
        return out

    def get_state(self) -> dict[str, Tensor]:
        """Nothing: a foreign scenario's episodes cannot be saved (see the class docstring)."""
        return {}

    def restore_state_on_next_reset(self, state: dict[str, Tensor]) -> None:
        """A resumed run starts new episodes (the learner, its buffer and RNG are restored exactly)."""
