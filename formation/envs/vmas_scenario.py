"""The formation task as a VMAS scenario of our own (VMAS is GPLv3: its API, none of its code).

``FormationScenario`` is a VMAS ``BaseScenario``: ``make_world`` builds the N agents as discs of diameter
``env.d_safe`` (a contact is eq. 7's collision) and the obstacles as landmarks, and everything else comes
from the same task core as the native env (``formation.task.FormationTask``): episodes, the non-cooperative
script and failures, reward, observation, termination. Only the step differs: VMAS integrates forces, with
contact forces between bodies when ``env.vmas.collisions`` is on.

* ``env.vmas.dynamics: kinematic``: each step the force that makes the velocity equal the command
  (drag 1, unit mass, ``force = v / dt``): without contacts this is the native step exactly.
* ``env.vmas.dynamics: pid``: VMAS's ``VelocityController`` turns the command into a force on a
  unit mass with drag: the agent lags and overshoots, as a real vehicle does.
"""

from __future__ import annotations

import torch
from torch import Tensor
from vmas.simulator.controllers.velocity_controller import VelocityController
from vmas.simulator.core import Agent, Landmark, Sphere, World
from vmas.simulator.scenario import BaseScenario

from formation.config.schema import FORMATION_SCENARIO, ConfigError, EnvConfig, VmasConfig, VmasDynamics
from formation.task import Episodes, FormationTask, Measurement

__all__ = ["FormationScenario", "validate_vmas_config", "AGENT_COLOURS"]

AGENT_COLOURS = [(0.22, 0.49, 0.72), (1.0, 0.5, 0.0), (0.3, 0.69, 0.29), (0.97, 0.51, 0.75), (0.6, 0.31, 0.64), (0.89, 0.1, 0.11), (0.87, 0.87, 0.0)]


def validate_vmas_config(config: EnvConfig) -> None:
    """Reject VMAS settings that cannot work, naming the value."""
    import vmas as vmas_package

    known = sorted(vmas_package.scenarios + vmas_package.mpe_scenarios + vmas_package.debug_scenarios)
    if config.scenario != FORMATION_SCENARIO and config.scenario not in known:
        raise ConfigError(f"env.scenario = {config.scenario!r} is neither 'formation' nor a VMAS scenario; known: formation, {', '.join(known)}")
    if config.scenario != FORMATION_SCENARIO and config.max_steps is None:
        raise ConfigError(
            f"env.max_steps = null takes the time limit from the formation, and env.scenario = {config.scenario!r} "
            "has none: give env.max_steps a number (env=navigation sets 100)"
        )
    vmas = config.vmas
    if VmasDynamics(vmas.dynamics) is VmasDynamics.kinematic and vmas.substeps != 1:
        raise ConfigError(f"env.vmas.substeps = {vmas.substeps}: kinematic dynamics set the velocity once per step, use 1 (or env.vmas.dynamics=pid)")
    if vmas.substeps < 1:
        raise ConfigError(f"env.vmas.substeps must be >= 1, got {vmas.substeps}")
    if len(vmas.pid_gains) != 3:
        raise ConfigError(f"env.vmas.pid_gains = {list(vmas.pid_gains)} must be [gain, integral time, derivative time]")
    if not 0 <= vmas.drag <= 1 or vmas.max_force <= 0:
        raise ConfigError(f"need env.vmas.drag in [0, 1] and env.vmas.max_force > 0, got {vmas.drag} and {vmas.max_force}")
    obstacles = config.obstacles
    if obstacles.count and vmas.collisions and obstacles.radius_min != obstacles.radius_max:
        raise ConfigError(
            f"env.backend = vmas with colliding obstacles: a VMAS body has one radius in every sub-env, set "
            f"env.obstacles.radius_min = radius_max (got {obstacles.radius_min} and {obstacles.radius_max})"
        )


class FormationScenario(BaseScenario):
    """The formation task as a VMAS scenario; see the module docstring.

    VMAS asks for observations, rewards and infos one agent at a time; the task core computes them
    for all agents at once (after every physics step and reset), and the per-agent calls slice
    that cache.
    """

    def make_world(self, batch_dim: int, device: torch.device, *, task: FormationTask, replicas: int = 1, **kwargs) -> World:
        if kwargs:
            raise ConfigError(f"FormationScenario: unknown arguments {sorted(kwargs)}")
        self.task, self.replicas = task, replicas
        config: EnvConfig = task.config
        physics: VmasConfig = config.vmas
        self.dynamics = VmasDynamics(physics.dynamics)
        kinematic = self.dynamics is VmasDynamics.kinematic
        self.rng = torch.Generator(device=device)
        self.rng.manual_seed(0)
        world = World(batch_dim, device, dt=config.dt, substeps=physics.substeps, drag=1.0 if kinematic else physics.drag)
        radius = task.d_safe / 2
        for i in range(task.n_agents):
            agent = Agent(
                name=f"agent_{i}",
                collide=physics.collisions,
                shape=Sphere(radius),
                mass=1.0,
                u_range=config.v_max,
                f_range=None if kinematic else physics.max_force,
                color=AGENT_COLOURS[i % len(AGENT_COLOURS)],
            )
            if not kinematic:
                agent.controller = VelocityController(agent, world, tuple(physics.pid_gains), "standard")
            world.add_agent(agent)
        self._index = {agent.name: i for i, agent in enumerate(world.agents)}
        obstacle_radius = config.obstacles.radius_max
        for j in range(task.n_obstacles):
            world.add_landmark(
                Landmark(name=f"obstacle_{j}", collide=physics.collisions, movable=False, shape=Sphere(obstacle_radius), color=(0.4, 0.4, 0.4))
            )
        self.steps = torch.zeros(batch_dim, dtype=torch.long, device=device)
        self.overridden = torch.zeros(batch_dim, task.n_agents, dtype=torch.bool, device=device)  # whose action the last step replaced
        self.episodes: Episodes | None = None
        self._cache: tuple[Measurement, Tensor] | None = None
        return world

    # ------------------------------------------------------------------------------ state
    @property
    def positions(self) -> Tensor:
        """``(E, N, 2)`` where the agents are (VMAS keeps one tensor per agent)."""
        return torch.stack([agent.state.pos for agent in self.world.agents], dim=1)

    @property
    def velocities(self) -> Tensor:
        """``(E, N, 2)`` the agents' velocities (after a step: the last step's)."""
        return torch.stack([agent.state.vel for agent in self.world.agents], dim=1)

    @property
    def team(self):
        """The current episodes' ``teams.Team`` (as ``FormationEnv.team``)."""
        _, _, _, team_index, slot_of, roles, _ = self.episodes
        return self.task.episode_team(team_index, slot_of, roles)

    def set_bodies(self, positions: Tensor, velocities: Tensor, mask: Tensor | None = None) -> None:
        """Agent states ``(E, N, 2)`` where ``mask`` ``(E,)`` (all if None); obstacles from the episodes."""
        keep = (lambda new, old: new) if mask is None else (lambda new, old: torch.where(mask.unsqueeze(-1), new, old))  # noqa: E731
        for i, agent in enumerate(self.world.agents):
            agent.state.pos = keep(positions[:, i], agent.state.pos)
            agent.state.vel = keep(velocities[:, i], agent.state.vel)
            if self.dynamics is VmasDynamics.pid:
                controller = agent.controller
                controller.accum_errs = keep(torch.zeros_like(controller.accum_errs), controller.accum_errs)
                controller.prev_err = keep(torch.zeros_like(controller.prev_err), controller.prev_err)
        obstacles = self.episodes.obstacles
        for j, landmark in enumerate(self.world.landmarks):
            landmark.state.pos = obstacles[:, j, :2].contiguous()
        self._refresh()

    def reset_where(self, mask: Tensor | None) -> None:
        """New episodes where ``mask`` ``(E,)`` is True (all if None): batched, no loop over sub-envs."""
        e = self.world.batch_dim
        episodes = self.task.sample_episodes(self.rng, e // self.replicas).repeated(self.replicas)
        if mask is not None and self.episodes is not None:
            episodes = episodes.where(mask, self.episodes)
            self.steps = torch.where(mask, 0, self.steps)
        else:
            mask, self.steps = None, torch.zeros_like(self.steps)
        self.episodes = episodes
        self.set_bodies(episodes.starts, torch.zeros_like(episodes.starts), mask)

    def reset_world_at(self, env_index: int | None = None) -> None:
        mask = None
        if env_index is not None:
            mask = torch.zeros(self.world.batch_dim, dtype=torch.bool, device=self.world.device)
            mask[env_index] = True
        self.reset_where(mask)

    def _refresh(self) -> None:
        goal, obstacles = self.episodes.goal, self.episodes.obstacles
        velocities = self.velocities if self.task.config.observed_velocities else None
        self._cache = self.task.measure_and_observe(self.positions, goal, obstacles, self.rng, self.team, velocities)

    # ------------------------------------------------------------------------------ step
    def process_action(self, agent: Agent) -> None:
        """The task's velocities for all agents (clip, script, failures) on the first agent's call, then
        each agent's force: the one that sets that velocity (kinematic), or the PID's."""
        agents = self.world.agents
        if agent is agents[0]:
            action = torch.stack([a.action.u for a in agents], dim=1)
            self._velocity = self.task.velocities(action, self.positions, self.episodes.goal, self.steps, self.team, self.episodes.fail_at)
            if self.task.overrides_actions:
                self.overridden = self.task.overridden(self.steps, self.team, self.episodes.fail_at)
        velocity = self._velocity[:, self._index[agent.name]]
        if self.dynamics is VmasDynamics.kinematic:
            agent.action.u = velocity * agent.mass / self.world.dt  # drag 1 zeroes the old velocity first
        else:
            agent.action.u = velocity
            agent.controller.process_force()

    def post_step(self) -> None:
        self.steps = self.steps + 1
        self._refresh()

    @property
    def measured(self) -> Measurement:
        return self._cache[0]

    def observation(self, agent: Agent) -> Tensor:
        return self._cache[1][:, self._index[agent.name]]

    def reward(self, agent: Agent) -> Tensor:
        return self.measured.reward[:, self._index[agent.name]]

    def done(self) -> Tensor:
        return self.measured.terminated

    def info(self, agent: Agent) -> dict[str, Tensor]:
        i = self._index[agent.name]
        return {key: value[:, i] for key, value in self.measured.info.items()}

    def extra_render(self, env_index: int = 0):
        """The goal and the formation's slots (fitted like the slot term) for VMAS's renderer."""
        from vmas.simulator import rendering

        import formation.task.reward as R

        goal = self.episodes.goal[env_index]
        geoms = []
        marker = rendering.make_circle(0.15)
        marker.add_attr(rendering.Transform(translation=tuple(goal.tolist())))
        marker.set_color(0.0, 0.0, 0.0)
        geoms.append(marker)
        team = self.team
        if team.offsets is not None:
            offsets = team.offsets[env_index] if team.offsets.dim() == 3 else team.offsets
            active = team.active[env_index] if team.active.dim() == 2 else team.active
            slots = R.slot_targets(self.positions[env_index : env_index + 1], goal[None], offsets, active, True)[0]
            for slot in slots[active]:
                ring = rendering.make_circle(self.task.config.d_wp, filled=False)
                ring.add_attr(rendering.Transform(translation=tuple(slot.tolist())))
                ring.set_color(0.5, 0.5, 0.5)
                geoms.append(ring)
        return geoms
