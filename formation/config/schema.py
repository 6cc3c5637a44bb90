"""Typed configuration schema, registered with Hydra's ConfigStore.

Each group of ``conf/`` has a dataclass here (an algorithm's, beside its class in ``formation/algorithms/``);
the YAML files in ``conf/<group>/`` mirror them key for key with a comment each. The defaults here are the one set of
defaults: what ``python train.py`` runs, the recipe that learns any team, which each group's default file holds
(``tests/test_config.py``); the paper's task, reward and Table 1 are a named override, ``env=paper reward=paper
algo=td3`` (``formation.config.paper``). Because ``conf/config.yaml`` starts from the root
schema that ``formation.cli.store`` registers, Hydra rejects unknown keys and wrongly typed values before
any work starts; ``formation.cli.entry.validate`` checks the values that a type cannot (ranges, indices, combinations).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Dict, List, Optional

__all__ = [
    "ObservationMode",
    "Termination",
    "GoalBonus",
    "SlotFrame",
    "SlotAssignment",
    "AgentFrame",
    "EnvBackend",
    "VmasDynamics",
    "DeployedActor",
    "VmasConfig",
    "FormationConfig",
    "ObstacleConfig",
    "EnvConfig",
    "RewardConfig",
    "CriticKind",
    "LoggerBackend",
    "AlgoConfig",
    "ModelConfig",
    "RunConfig",
    "LoggerConfig",
    "EvalConfig",
    "Config",
    "ConfigError",
    "require",
    "FORMATION_SCENARIO",
    "to_dict",
]


class ConfigError(ValueError):
    """A configuration value that is well typed but not usable."""


def require(*checks: tuple[bool, str]) -> None:
    """Raise ``ConfigError`` with the message of the first ``(ok, message)`` that is not ok: how every component
    checks the values of its parameters that the types cannot."""
    for ok, message in checks:
        if not ok:
            raise ConfigError(message)


FORMATION_SCENARIO = "formation"  # env.scenario of the formation task itself (the other names are VMAS's scenarios)


class ObservationMode(str, Enum):
    paper = "paper"  # absolute positions [p_i, p_g, p_j (j != i)] + one-hot of i
    slot = "slot"  # beyond the paper, any N: goal and own slot relative to p_i + the k nearest others (no index, no one-hot)


class Termination(str, Enum):
    ring = "ring"  # the paper's: every cooperative agent within d_wp of its goal distance
    ring_and_formation = "ring_and_formation"  # ... and every formation edge within d_wp
    never = "never"  # hold the formation until the time limit (truncation only)


class GoalBonus(str, Enum):
    ring = "ring"  # the paper's eq. 5: r_goal for every step an agent sits on its own ring
    team = "team"  # r_goal to every agent on steps where the whole team holds rings + formation


class SlotAssignment(str, Enum):
    fixed = "fixed"  # agent i flies slot i (the paper's A_FM indices)
    greedy = "greedy"  # each episode, slots assigned to agents from their starts (nearest pairs first)
    swap = "swap"  # greedy, then pair swaps while one lowers the summed squared start-to-slot distance (CAPT)


class SlotFrame(str, Enum):
    fit = "fit"  # slots rotated about the goal to best fit the agents (orientation free, as the paper's)
    world = "world"  # slots at goal + offset (orientation fixed in the world frame)


class AgentFrame(str, Enum):
    world = "world"  # every agent observes and acts in the world's axes
    slot = "slot"  # each in its own axes, x from the goal towards its slot (slot observation, world slots): rotation-equivariant


class EnvBackend(str, Enum):
    native = "native"  # formation/envs/native.py: p <- p + clip(a) dt, no contact forces
    vmas = "vmas"  # formation/envs/vmas_env.py: the same task as a VMAS scenario, stepped by VMAS physics


class VmasDynamics(str, Enum):
    kinematic = "kinematic"  # the force that makes the velocity the command (the native step, plus contact forces)
    pid = "pid"  # VMAS's VelocityController: a PID on the velocity error drives a mass with drag (lag, overshoot)


@dataclass
class VmasConfig:
    dynamics: VmasDynamics = VmasDynamics.kinematic
    collisions: bool = True  # physical contacts: agents are discs of diameter env.d_safe, obstacles colliding landmarks
    substeps: int = 1  # physics substeps per env step (kinematic needs 1: the velocity is set once per step)
    pid_gains: List[float] = field(default_factory=lambda: [2.0, 6.0, 0.002])  # VelocityController, standard form
    drag: float = 0.25  # pid only: velocity damping per step (VMAS's default)
    max_force: float = 20.0  # pid only: force bound (also bounds the integrator's windup)


@dataclass
class FormationConfig:
    name: str = "v"
    n_agents: Optional[int] = 3
    spacing: float = 2.0
    # nested lists typed Any: OmegaConf refuses ints inside List[List[float]] (``[[0, 0], [2, 0]]``);
    # formation.task.make_formation_from_config checks that they hold numbers
    points: Optional[List[Any]] = None
    a_fm: Optional[List[Any]] = None
    a_gfm: Optional[List[float]] = None
    # name = mixed (formation/task/teams.py): every episode its own team, a shape of `shapes` at a size in
    # min_agents .. n_agents (the env's agent slots; smaller teams are padded)
    shapes: List[str] = field(default_factory=list)
    min_agents: int = 3


@dataclass
class ObstacleConfig:
    count: int = 0
    radius_min: float = 0.3  # obstacle radii drawn uniformly in [radius_min, radius_max]
    radius_max: float = 0.8  # ... the largest radius
    observed: int = 0  # k nearest obstacles in each agent's observation (relative x, y, radius)
    penalty: float = 0.0  # reward per step per obstacle an agent touches (0 = not penalised)
    near_penalty: float = 0.0  # reward per step per obstacle times its near-miss ramp (0 at near_margin of clearance, 1 at contact)
    near_margin: float = 0.5  # the clearance at which that ramp begins (the agents' reward.d_near - env.d_safe at the defaults)


@dataclass
class EnvConfig:
    backend: EnvBackend = EnvBackend.native
    vmas: VmasConfig = field(default_factory=VmasConfig)  # backend = vmas only
    # backend = vmas only: "formation" (ours), or a scenario of VMAS's own (e.g. navigation) with
    # formation.n_agents agents, scenario_kwargs passed to it, and none of the formation task's keys
    scenario: str = FORMATION_SCENARIO
    scenario_kwargs: Dict[str, Any] = field(default_factory=dict)
    num_envs: int = 48
    max_steps: Optional[int] = None  # null: from the team (formation.task.episodes.time_limit)
    dt: float = 0.1
    v_max: float = 2.0
    goal_distance_min: float = 4.0
    goal_distance_max: float = 8.0
    d_wp: float = 0.5  # tolerance on goal distances and formation edges: success, eq. 5's rings, the team bonus (paper: d_wap)
    d_safe: float = 1.0  # collision distance: eq. 7's contact, the start grid's spacing, VMAS's disc diameter (paper)
    observation: ObservationMode = ObservationMode.slot  # what each agent observes (ObservationMode)
    observed_neighbours: int = 4  # beyond the paper: the k nearest other agents, nearest first (x, y)
    observed_velocities: bool = False  # slot observation only: each observed neighbour's velocity of the last step too
    slot_assignment: SlotAssignment = SlotAssignment.swap  # beyond the paper: which agent flies which slot
    train_slot_assignment: Optional[SlotAssignment] = None  # the training episodes' assignment where it is another (null: slot_assignment's)
    goal_clip: float = 4.0  # slot observation only: the observed goal shortened to at most this norm, direction kept (0: no limit)
    neighbour_radius: float = 1.8  # slot observation only: others farther than this are observed as absent (0: no limit)
    agent_frame: AgentFrame = AgentFrame.slot  # slot observation only: the axes an agent observes and acts in (AgentFrame)
    obs_noise: float = 0.0
    noncooperative: List[int] = field(default_factory=list)
    noncoop_speed: float = 1.0
    failed_agents: List[int] = field(default_factory=list)
    fail_step: int = -1  # step at which failed_agents stop for good (-1 = never)
    reassign_on_failure: bool = True  # beyond the paper: when an agent stops, slots are assigned again (task.reassignment)
    noncooperative_prob: float = 0.0  # beyond the paper: per episode, one random agent is non-cooperative with this probability
    failure_prob: float = 0.0  # ... and one other stops for good at a random step in [0, max_steps / 2)
    obstacles: ObstacleConfig = field(default_factory=ObstacleConfig)
    compile: bool = False  # torch.compile the step's maths (pays for long runs at large E; ~20 s to compile)


@dataclass
class RewardConfig:
    name: str = "hold_slot"  # a label for logs and tables (the keys below define the reward)
    r_goal: float = 1.0
    r_collision: float = -50.0
    c_f: float = -1.0
    c_g: float = -1.0
    goal_bonus: GoalBonus = GoalBonus.team
    termination: Termination = Termination.never
    c_slot: float = -1.0  # beyond the paper: weight of each agent's distance to its slot (0 = off)
    slot_bonus: float = 1.0  # beyond the paper: paid to an agent every step it is within d_wp / 2 of its own slot (0 = off)
    slot_frame: SlotFrame = SlotFrame.world
    c_near: float = -25.0  # beyond the paper: per pair, times the near-miss ramp (0 at d_near, 1 at d_safe); 0 = off
    d_near: float = 1.5  # where the near-miss ramp starts (> d_safe)


class CriticKind(str, Enum):  # PPO's value (TD3's critic is the paper's local Q(o_i, a_i))
    local = "local"  # IPPO: V(o_i), shared by all agents
    centralized = "centralized"  # MAPPO: all observations in, one value per agent


class DeployedActor(str, Enum):
    online = "online"  # the actor the gradient steps move (TD3's Algorithm 1)
    target = "target"  # its Polyak average, the target actor of the loss (rate algo.polyak)


class LoggerBackend(str, Enum):
    csv = "csv"
    wandb = "wandb"
    tensorboard = "tensorboard"
    none = "none"


@dataclass
class AlgoConfig:
    """What every algorithm's schema has: ``name`` picks the algorithm class in ``formation.algorithms.ALGORITHMS``,
    and its schema, ``config_class``, which lives beside it (``TD3Config`` in ``formation/algorithms/td3.py``)."""

    name: str = "td3"  # which algorithm: td3 | mappo | ippo (formation.algorithms.ALGORITHMS)


@dataclass
class ModelConfig:
    actor_cells: List[int] = field(default_factory=lambda: [128, 128])
    critic_cells: List[int] = field(default_factory=lambda: [128, 128])


@dataclass
class RunConfig:
    seeds: int = 1  # independent runs trained together in one process (seed-stacked networks); > 1: seed_<k>/ per member
    total_frames: int = 500_000  # sub-env steps (per seed): the run's budget; 0: none (the time limit ends the run)
    steps_per_batch: int = 5  # batched env steps per collection
    time_limit_minutes: float = 60.0  # a safety net: stop after this much training wall time, summed over resumes (0 = no limit)
    eval_every_frames: int = 32_000  # a seeded training evaluation every this many frames (per seed)
    eval_episodes: int = 200
    eval_seed: int = 12345
    keep_checkpoints: int = 3  # periodic checkpoints kept besides last and best
    checkpoint_every_frames: int = 320_000  # checkpoints/frames_<F>.pt every this many frames
    select_episodes: int = (
        100  # > 0: policy checkpoints (formation.training.selection): deploy the kept policy, tested on this many fresh scenarios per evaluation
    )
    select_tolerance: float = 0.02  # the candidate replaces the kept policy unless its success rate there is lower by more than this
    stop_success: float = 0.99  # > 0: stop once every seed's deployed policy held this success rate (evaluation and paired test) ...
    stop_evaluations: int = 3  # ... for this many training evaluations in a row (formation.training.stopping)
    save_buffer: bool = True  # keep the replay buffer with last.pt for exact resumes
    progress: bool = True
    threads: int = 0  # torch threads (0 = torch's default)


@dataclass
class LoggerConfig:
    backend: LoggerBackend = LoggerBackend.csv
    project: str = "formation"
    wandb_mode: str = "offline"
    log_every_frames: int = 10_000


@dataclass
class EvalConfig:
    run: Optional[str] = None  # a run directory (or a sweep directory: every run in it)
    checkpoint: Optional[str] = None  # a checkpoint file instead of run
    use: str = "last"  # which checkpoint of a run: last (what it ended with, the product) | best (its best training evaluation)
    policy: str = "rl"  # rl | classical | random
    episodes: int = 1000
    seed: int = 2024
    name: Optional[str] = None  # results go to <run>/eval/<name> (default: the policy, rl-best for eval.use=best)
    noncooperative: Optional[List[int]] = None  # shortcut for env.noncooperative
    gif: bool = True
    k_f: float = 0.03  # classical controller gains (formation/evaluation/baselines.py)
    k_g: float = 0.1
    k_r: float = 10.0
    r_rep: float = 1.5


@dataclass
class Config:
    formation: FormationConfig = field(default_factory=FormationConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    algo: AlgoConfig = field(default_factory=AlgoConfig)  # typed by the schema of algo.name (formation.cli.store.as_config)
    model: ModelConfig = field(default_factory=ModelConfig)
    run: RunConfig = field(default_factory=RunConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    seed: int = 0
    device: str = "cpu"  # cpu | cuda | cuda:K | auto
    resume: Optional[str] = None  # run directory or checkpoint file to continue
    eval: EvalConfig = field(default_factory=EvalConfig)


def to_dict(config: Config) -> dict[str, Any]:
    """The config as plain containers (enums as strings): for checkpoints, logs and comparisons."""
    from omegaconf import OmegaConf

    return OmegaConf.to_container(OmegaConf.structured(config), resolve=True, enum_to_str=True)
