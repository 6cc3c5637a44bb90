"""Parameter-shared multi-agent TD3 (the paper's Algorithm 1) composed from TorchRL parts.

Centralized training, decentralized execution: every agent's transitions go to one replay
buffer and train one shared actor; at run time each agent runs that actor on its own
observation. The pieces are TorchRL's: ``TensorDictReplayBuffer`` + ``LazyTensorStorage``,
``AdditiveGaussianModule`` exploration, ``TD3Loss`` (clipped double-Q, target-policy smoothing);
``DoneTransform`` (root done -> per-agent done for the loss) is the collector's postproc. ``TD3Loss``
defines the losses and ``SoftUpdate`` (Polyak rho) the target update; ``formation.algorithms.td3_update``
computes both in few batched operator calls (``tests/test_td3_update.py`` holds them equal). What TorchRL
leaves to the caller is here: the delayed actor update and the update-to-data ratio.

``run.seeds = K > 1`` trains K independent runs as one: seed-stacked networks
(``models.SeedStackedMLP``), a replay buffer whose items hold one transition of every seed (seed
k's column holds only seed k's data) sampled with independent indices per seed, one loss over the
seed-major batch times K (each seed's gradient is then exactly its own mean loss's), and one Adam
over the stacked parameters (elementwise, so equal to K independent ones).

``algo.deploy = target`` evaluates, saves and exports the loss's target actor, the Polyak average
of the online one, instead of the online actor itself. The collector explores around the online actor
either way, and the updates are TD3's (the copy's initialisation draws from the seed's stream, so a
seed's trajectory differs from its ``deploy=online`` one). README, "The deployed actor": the online
actor's evaluations dip when single updates move it; the average does not follow them.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Optional

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs.transforms import DoneTransform
from torchrl.modules import AdditiveGaussianModule
from torchrl.objectives import SoftUpdate, TD3Loss, ValueEstimators

from formation.algorithms.base import Algorithm
from formation.algorithms.networks import make_actor, make_critic
from formation.algorithms.td3_update import TD3Update
from formation.config.schema import AlgoConfig, Config, DeployedActor, require
from formation.envs.native import FormationEnv

__all__ = ["TD3", "TD3Config", "BUFFER_KEYS", "TRAINS", "make_exploration", "make_td3_loss", "make_replay_buffer"]

# Keys the loss reads; the buffer stores nothing else.
BUFFER_KEYS = [
    ("agents", "observation"),
    ("agents", "action"),
    ("next", "agents", "observation"),
    ("next", "agents", "reward"),
    ("next", "agents", "done"),
    ("next", "agents", "terminated"),
]
# Where an agent's action can be replaced (env.failure_prob, env.noncooperative, ...): the rows whose own action moved
# the agent, TD3Loss's loss mask (``loss_mask_key``); a stopped or scripted agent's transition says nothing about its action
TRAINS = ("agents", "trains")
# What an update reads, in TD3Update's argument order (done is the collector's; TD(0) reads terminated)
UPDATE_KEYS = [
    ("agents", "observation"),
    ("agents", "action"),
    ("next", "agents", "observation"),
    ("next", "agents", "reward"),
    ("next", "agents", "terminated"),
]


MATMUL_PRECISIONS = ("highest", "high", "medium")  # torch.set_float32_matmul_precision's
#: algo.matmul_precision=null: medium from this many agent rows an update, all seeds together (benchmarks/matmul_precision.py,
#: AMD EPYC: one seed's 258 rows 0.90-1.02x the updates/s of highest, the grid's 3 x 264 on one thread 1.52-1.57x; the
#: generalist's 3 x 516 ran its 96 k-frame profile 1.56x as fast: docs/notes/training-speed.md)
MEDIUM_FROM_ROWS = 600


def resolved_matmul_precision(precision: str | None, rows: int) -> str:
    """``algo.matmul_precision``, null resolved for an update of ``rows`` agent rows (all seeds together)."""
    if precision is not None:
        return precision
    return "medium" if rows >= MEDIUM_FROM_ROWS else "highest"


@contextmanager
def matmul_precision(precision: str):
    """``torch.set_float32_matmul_precision(precision)`` inside the block, the caller's outside: the update's matmuls
    in lower precision (``medium``: bfloat16 products, float32 sums, on a CPU with oneDNN), while collection and
    evaluation stay float32. Written by hand: torch's scopes are per backend (``torch.backends.mkldnn.flags``, which also
    sets ``enabled``; none for cuda's), its one setting for every backend is global."""
    before = torch.get_float32_matmul_precision()
    torch.set_float32_matmul_precision(precision)
    try:
        yield
    finally:
        torch.set_float32_matmul_precision(before)


@dataclass
class TD3Config(AlgoConfig):
    """The schema of :class:`TD3`; ``conf/algo/td3_fast.yaml`` holds its defaults (tuned for a CPU) and comments every
    key, ``conf/algo/td3.yaml`` the paper's Table 1 (``formation.config.paper.PAPER["algo"]``)."""

    name: str = "td3"  # algo=td3_fast (the default, tuned for a CPU) or algo=td3 (the paper's Table 1)
    gamma: float = 0.99
    lr_actor: float = 3.0e-4
    lr_critic: float = 1.0e-3
    polyak: float = 0.995
    buffer_size: int = 1_000_000  # agent transitions
    batch_size: int = 256  # agent transitions per gradient step
    exploration_noise: float = 0.2  # std of the Gaussian exploration noise, times v_max
    exploration_noise_end: float = 0.05  # annealed linearly to this over exploration_anneal_frames
    exploration_anneal_frames: int = 600_000  # frames over which the noise falls to exploration_noise_end (0: constant)
    policy_noise: float = 0.2  # target-policy smoothing std, times v_max (TD3's default; not in the paper)
    noise_clip: float = 0.5  # clip of the smoothing noise, times v_max
    policy_delay: int = 2  # critic steps per actor step
    deploy: DeployedActor = DeployedActor.target  # which actor is evaluated, kept as best/last and exported
    updates_per_step: float = 4.0  # gradient steps per batched env step
    warmup_frames: int = 6_400  # sub-env steps with uniform random actions before learning
    reward_scale: float = 0.1  # rewards are multiplied by this in the critic's targets
    compile: Optional[bool] = None  # torch.compile the update, with CUDA graphs on cuda (null: on cuda only; eager is faster on a CPU)
    matmul_precision: Optional[str] = None  # the update's float32 matmuls: highest | high | medium; null: by their size


class TD3(Algorithm):
    """Shared actor, twin local critics, one replay buffer for all agents."""

    config_class = TD3Config
    checkpoint_keys = ("model",)

    def __init__(self, config: Config, env: FormationEnv, frames_per_batch: int, device: torch.device) -> None:
        super().__init__(config, env, frames_per_batch, device)
        algo: TD3Config = config.algo
        n, v_max = env.n_agents, env.config.v_max
        action_spec = env.full_action_spec_unbatched["agents", "action"]

        self._actor = make_actor(n, env.obs_dim, action_spec, config.model, device, n_seeds=self.n_seeds)
        critic = make_critic(n, env.obs_dim, config.model, device, n_seeds=self.n_seeds)
        self.exploration = make_exploration(algo, action_spec, v_max, frames_per_batch, device)
        self._policy = TensorDictSequential(self._actor, self.exploration)

        self.loss = make_td3_loss(self._actor, critic, action_spec, algo, v_max)
        # the masked losses only where an action can be replaced: elsewhere the update is the unmasked one, bit for bit
        self.masked = bool(getattr(getattr(env, "task", None), "overrides_actions", False))
        self.buffer_keys = BUFFER_KEYS + [TRAINS] if self.masked else BUFFER_KEYS
        self.update_keys = UPDATE_KEYS + [TRAINS] if self.masked else UPDATE_KEYS
        # the loss's target updater (TorchRL warns about a loss without one); the update runs its step as one
        # _foreach_lerp_ (TD3Update.soft_update), and the tests run this one beside it
        self.target_updater = SoftUpdate(self.loss, eps=algo.polyak)
        # the deployed target actor as a module of its own, refreshed from the loss's target parameters
        # when asked for (`actor`)
        self.deploy = DeployedActor(algo.deploy)
        self._deployed = self._actor
        if self.deploy is not DeployedActor.online:
            self._deployed = make_actor(n, env.obs_dim, action_spec, config.model, device, n_seeds=self.n_seeds)
            self._deployed.load_state_dict(self._actor.state_dict())
            self._deployed.requires_grad_(False)
        # The loss trains its own copy of the critic parameters, not `critic`'s.
        self.critic_params = list(self.loss.qvalue_network_params.values(True, True))
        self.actor_params = list(self._actor.parameters())
        # fused: one kernel for all parameters (CPU since torch 2.4; 1.1x the updates/s of the per-parameter loop here);
        # capturable on cuda: the step count stays on the device, so that a CUDA graph can hold the step
        adam = dict(fused=True, capturable=device.type == "cuda")
        self.optim_actor = torch.optim.Adam(self.actor_params, lr=algo.lr_actor, **adam)
        self.optim_critic = torch.optim.Adam(self.critic_params, lr=algo.lr_critic, **adam)

        self.buffer = make_replay_buffer(algo, n, device)
        self.batch_env_steps = self.buffer.batch_size
        self.matmul_precision = resolved_matmul_precision(algo.matmul_precision, self.n_seeds * self.batch_env_steps * n)
        self.updates = 0
        self._update_credit = 0.0
        # TD3Loss's losses and SoftUpdate's step in few batched operator calls (td3_update)
        self.fast = TD3Update(
            self.loss,
            n_seeds=self.n_seeds,
            gamma=algo.gamma,
            reward_scale=algo.reward_scale,
            polyak=algo.polyak,
            optim_actor=self.optim_actor,
            optim_critic=self.optim_critic,
        )
        if algo.compile or (algo.compile is None and device.type == "cuda"):
            self.fast.compile(cudagraphs=device.type == "cuda")

    @staticmethod
    def validate(config: Config) -> None:
        algo = config.algo
        checks = [
            (0 < algo.gamma <= 1, f"algo.gamma = {algo.gamma} must lie in (0, 1]"),
            (0 <= algo.polyak < 1, f"algo.polyak = {algo.polyak} must lie in [0, 1)"),
            (algo.batch_size >= 1, f"algo.batch_size = {algo.batch_size} must be >= 1"),
            (algo.buffer_size >= algo.batch_size, f"algo.buffer_size = {algo.buffer_size} is smaller than algo.batch_size = {algo.batch_size}"),
            (algo.policy_delay >= 1, f"algo.policy_delay = {algo.policy_delay} must be >= 1"),
            (algo.updates_per_step >= 0, f"algo.updates_per_step = {algo.updates_per_step} must be >= 0"),
            (algo.lr_actor > 0 and algo.lr_critic > 0, "algo.lr_actor and algo.lr_critic must be > 0"),
            (
                algo.exploration_noise >= 0 and algo.exploration_noise_end >= 0,
                f"algo.exploration_noise = {algo.exploration_noise} and algo.exploration_noise_end = {algo.exploration_noise_end} must be >= 0",
            ),
            (algo.exploration_anneal_frames >= 0, f"algo.exploration_anneal_frames = {algo.exploration_anneal_frames} must be >= 0"),
            (
                algo.policy_noise >= 0 and algo.noise_clip >= 0,
                f"algo.policy_noise = {algo.policy_noise} and algo.noise_clip = {algo.noise_clip} must be >= 0",
            ),
            (algo.warmup_frames >= 0, f"algo.warmup_frames = {algo.warmup_frames} must be >= 0"),
            (algo.reward_scale > 0, f"algo.reward_scale = {algo.reward_scale} must be > 0"),
            (
                algo.matmul_precision is None or algo.matmul_precision in MATMUL_PRECISIONS,
                f"algo.matmul_precision = {algo.matmul_precision!r} is none of {', '.join(MATMUL_PRECISIONS)} (or null)",
            ),
        ]
        require(*checks)

    @property
    def policy(self) -> TensorDictSequential:
        return self._policy

    @property
    def actor(self) -> TensorDictSequential:
        """The deployed actor (``algo.deploy``): the online actor, or a copy of the target actor's current
        parameters."""
        if self.deploy is DeployedActor.target:
            TensorDict.from_module(self._deployed).data.update_(self.loss.target_actor_network_params.data)
        return self._deployed

    def collector_kwargs(self, frames_done: int) -> dict[str, Any]:
        return {
            # the collector counts the frames of all seeds; the warm-up is per seed
            "init_random_frames": self.n_seeds * max(0, self.config.algo.warmup_frames - frames_done),
            "postproc": DoneTransform(reward_key=("agents", "reward"), done_keys=["done", "terminated"]),
        }

    # ---------------------------------------------------------------------------------- learning
    def store(self, batch: TensorDictBase) -> None:
        """Copy the keys the loss reads of a collected batch ``(E, T)`` (``(K * E, T)`` seed-major
        for K seeds) into the replay buffer: one item per env step, ``(K,)`` per item for K seeds."""
        data = batch.select(*BUFFER_KEYS)
        if self.masked:
            data.set(TRAINS, ~batch.get(("next", "agents", "overridden")))
        self.buffer.extend(self.seeds.items(data))

    def sample(self, n_updates: int = 1) -> TensorDictBase:
        """``n_updates`` training batches in one gather from the storage: ``(U, B)`` items, or ``(U, K * B)``
        seed-major for K seeds (``SeedStack.draw``: one gather for all the updates of a collected batch instead of a
        sampler call per update, independent indices per seed)."""
        return self.seeds.draw(self.buffer, n_updates, self.buffer.batch_size)

    def learn(self, batch: TensorDictBase, frames: int) -> dict[str, list[float]]:
        """Store the batch; after the warm-up, ``steps_per_batch * updates_per_step`` updates (the
        fraction carried over), then one step of the exploration schedule. The losses are read from
        the device once per batch."""
        algo = self.config.algo
        self.store(batch)
        losses: dict[str, list[torch.Tensor]] = {}
        if frames > algo.warmup_frames:
            self._update_credit += self.config.run.steps_per_batch * algo.updates_per_step
            n_updates, self._update_credit = int(self._update_credit), self._update_credit % 1
            if n_updates:
                data = self.sample(n_updates)
                columns = [data.get(key) for key in self.update_keys]
                with matmul_precision(self.matmul_precision):
                    for u in range(n_updates):
                        out = self.fast_update(*(c[u] for c in columns))
                        for name, value in out.items():
                            losses.setdefault(name, []).append(value)
            self.exploration.step(1)
        return {name: torch.stack(values).tolist() for name, values in losses.items()}

    def update(self, batch: TensorDictBase) -> dict[str, torch.Tensor]:
        """One update on a batch ``(B,)`` (``(K * B,)`` seed-major)."""
        return self.fast_update(*(batch.get(key) for key in self.update_keys))

    def fast_update(self, obs, action, next_obs, reward, terminated, trains=None) -> dict[str, torch.Tensor]:
        """One critic step, and every ``policy_delay``-th an actor step plus the target update (``td3_update``);
        ``trains`` ``(K * B, N)``: the loss mask (None: every row)."""
        out = {"loss_qvalue": self.fast.critic_step(obs, action, next_obs, reward, terminated, trains)}
        self.updates += 1
        if self.updates % self.config.algo.policy_delay == 0:
            out["loss_actor"] = self.fast.actor_step(obs, trains)
        return out

    def log_values(self) -> dict[str, float]:
        return {
            "train/exploration_sigma": self.exploration.sigma.item(),
            "train/lr_actor": self.optim_actor.param_groups[0]["lr"],
            "train/updates": float(self.updates),
        }

    # ---------------------------------------------------------------------------------- state
    def state_dict(self, with_buffer: bool = False) -> dict[str, Any]:
        state = {
            "actor": self._actor.state_dict(),  # the online actor (the deployed target actor is the loss's)
            "exploration": self.exploration.state_dict(),
            "loss": self.loss.state_dict(),
            "optim_actor": self.optim_actor.state_dict(),
            "optim_critic": self.optim_critic.state_dict(),
            "counters": {"updates": self.updates, "update_credit": self._update_credit},
        }
        if with_buffer:
            state["buffer"] = self._buffer_state()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self._actor.load_state_dict(state["actor"])
        self.exploration.load_state_dict(state["exploration"])
        self.loss.load_state_dict(state["loss"])
        self.optim_actor.load_state_dict(state["optim_actor"])
        self.optim_critic.load_state_dict(state["optim_critic"])
        self.updates = int(state["counters"]["updates"])
        self._update_credit = float(state["counters"]["update_credit"])
        if "buffer" in state:
            self._load_buffer(state["buffer"])

    def _buffer_state(self) -> dict[str, Any]:
        """The replay buffer's contents as plain tensors (TorchRL's ``dumps`` pickles its sampler
        and prefetch state, and nothing pickled may be loaded from a checkpoint)."""
        storage = self.buffer.storage
        # a copy of the filled part: the slice is a view, and torch.save would write the whole preallocated storage
        data = storage[: len(storage)].clone() if len(storage) else None
        return {"data": None if data is None else data.to_dict(), "writer": self.buffer._writer.state_dict()}

    def _load_buffer(self, state: dict[str, Any]) -> None:
        if state["data"] is not None:
            data = TensorDict(state["data"]).auto_batch_size_(batch_dims=1 if self.n_seeds == 1 else 2).to(self.device)
            if self.masked and TRAINS not in data.keys(True):  # written before the loss mask: every row trained then
                data.set(TRAINS, torch.ones(data.get(("agents", "observation")).shape[:-1], dtype=torch.bool, device=self.device))
            data = data.select(*self.buffer_keys)
            self.buffer.extend(data)  # fills slots 0..len-1 in their saved order
        self.buffer._writer.load_state_dict(state["writer"])


def make_exploration(algo: TD3Config, action_spec, v_max: float, frames_per_batch: int, device) -> AdditiveGaussianModule:
    """Gaussian exploration noise of std ``exploration_noise * v_max``, annealed linearly."""
    return AdditiveGaussianModule(
        spec=action_spec,
        sigma_init=float(algo.exploration_noise * v_max),
        sigma_end=float(min(algo.exploration_noise_end, algo.exploration_noise) * v_max),
        # annealed once per collected batch: AdditiveGaussianModule.step(n) loops n times in Python
        annealing_num_steps=max(1, algo.exploration_anneal_frames // frames_per_batch),
        action_key=("agents", "action"),
        device=device,
    )


def make_td3_loss(actor, critic, action_spec, algo: TD3Config, v_max: float) -> TD3Loss:
    """TorchRL's TD3Loss wired for per-agent keys, with TD(0) targets and discount gamma."""
    loss = TD3Loss(
        actor,  # without the exploration module: its noise would leak into the targets
        critic,
        action_spec=action_spec,  # the leaf spec, (N, 2): the composite is misread by the constructor
        num_qvalue_nets=2,
        policy_noise=algo.policy_noise * v_max,
        noise_clip=algo.noise_clip * v_max,
        loss_function="l2",  # Algorithm 1, line 15: the squared TD error (TD3Loss's default is smooth_l1)
        delay_actor=True,
        delay_qvalue=True,
    )
    loss.set_keys(
        action=("agents", "action"),
        state_action_value=("agents", "state_action_value"),
        reward=("agents", "reward"),
        done=("agents", "done"),
        terminated=("agents", "terminated"),
        priority=("agents", "td_error"),
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=algo.gamma)
    loss.loss_mask_key = TRAINS  # a batch without it is reduced over every row
    return loss


def make_replay_buffer(algo: TD3Config, n_agents: int, device) -> TensorDictReplayBuffer:
    """The paper's B and D count agent transitions; one stored item (an env step) holds N of them,
    so the buffer holds D / N items and a batch is ceil(B / N) items."""
    batch = max(1, math.ceil(algo.batch_size / n_agents))
    capacity = max(batch, algo.buffer_size // n_agents)
    return TensorDictReplayBuffer(storage=LazyTensorStorage(capacity, device=device), batch_size=batch)
