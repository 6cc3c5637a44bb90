"""Parameter-shared multi-agent TD3 (the paper's Algorithm 1) composed from TorchRL parts.

Centralized training, decentralized execution: every agent's transitions go to one replay
buffer and train one shared actor; at run time each agent runs that actor on its own
observation. The pieces are TorchRL's: ``Collector`` over the batched env, ``DoneTransform``
(root done -> per-agent done for the loss), ``TensorDictReplayBuffer`` + ``LazyTensorStorage``,
``AdditiveGaussianModule`` exploration, ``TD3Loss`` (clipped double-Q, target-policy smoothing),
``SoftUpdate`` (Polyak rho), TorchRL loggers. What TorchRL leaves to the caller is here: the
delayed actor update, the update-to-data ratio, evaluation, checkpoints and resumes.
"""

from __future__ import annotations

import math
import signal
import time
from contextlib import nullcontext
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import LazyMemmapStorage, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, RewardSum, StepCounter, TransformedEnv
from torchrl.envs.transforms import DoneTransform
from torchrl.modules import AdditiveGaussianModule
from torchrl.objectives import SoftUpdate, TD3Loss, ValueEstimators
from torchrl.record.loggers import get_logger
from tqdm.auto import tqdm

from formation.checkpoint import CheckpointError, config_mismatches, load_checkpoint, save_checkpoint
from formation.config import Config, CriticKind, LoggerBackend
from formation.env import make_env, resolve_device
from formation.evaluation import episode_metrics, run_episodes, summarize
from formation.models import make_actor, make_critic

__all__ = ["Trainer", "ARCHITECTURE_KEYS"]

# Config keys a checkpoint's networks (and their meaning) depend on: a resume or evaluation must agree on them.
ARCHITECTURE_KEYS = (
    "formation.name", "formation.n_agents", "env.observation", "env.observed_neighbours", "env.obstacles.observed",
    "model", "algo.critic",
)

# Keys the loss reads; the buffer stores nothing else.
_BUFFER_KEYS = [
    ("agents", "observation"),
    ("agents", "action"),
    ("next", "agents", "observation"),
    ("next", "agents", "reward"),
    ("next", "agents", "done"),
    ("next", "agents", "terminated"),
]


class Trainer:
    """Builds everything from a ``Config`` and trains; ``resume_state`` continues a checkpoint."""

    def __init__(self, cfg: Config, run_dir: str | Path, resume_state: dict[str, Any] | None = None) -> None:
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self.ckpt_dir = self.run_dir / "checkpoints"
        if cfg.run.threads:
            torch.set_num_threads(cfg.run.threads)
        torch.manual_seed(cfg.seed)
        self.device = resolve_device(cfg.device)
        algo = cfg.algo

        base_env = make_env(cfg, device=self.device)
        self.n_agents, v_max = base_env.n_agents, base_env.config.v_max
        self.env = TransformedEnv(
            base_env,
            Compose(StepCounter(), RewardSum(in_keys=[("agents", "reward")], out_keys=[("agents", "episode_reward")])),
        )
        self.eval_env = make_env(cfg, num_envs=cfg.run.eval_episodes, seed=cfg.run.eval_seed, device=self.device)
        action_spec = base_env.full_action_spec_unbatched["agents", "action"]

        self.actor = make_actor(self.n_agents, base_env.obs_dim, action_spec, cfg.model, self.device)
        critic = make_critic(self.n_agents, base_env.obs_dim, cfg.model, CriticKind(algo.critic).value, self.device)
        frames_per_batch = base_env.batch_size[0] * cfg.run.steps_per_batch
        self.exploration = make_exploration(algo, action_spec, v_max, frames_per_batch, self.device)
        self.policy = TensorDictSequential(self.actor, self.exploration)

        self.loss = make_td3_loss(self.actor, critic, action_spec, algo, v_max)
        self.target_updater = SoftUpdate(self.loss, eps=algo.polyak)
        # The loss trains its own copy of the critic parameters, not `critic`'s.
        self.critic_params = list(self.loss.qvalue_network_params.values(True, True))
        self.actor_params = list(self.actor.parameters())
        self.optim_actor = torch.optim.Adam(self.actor_params, lr=algo.lr_actor)
        self.optim_critic = torch.optim.Adam(self.critic_params, lr=algo.lr_critic)
        # stepped once per collected batch: the learning rates follow frames, as the exploration noise does
        anneal_batches = max(1, math.ceil(algo.lr_anneal_frames / frames_per_batch))
        end = algo.lr_end_fraction if algo.lr_anneal_frames else 1.0
        self.schedulers = [
            torch.optim.lr_scheduler.LinearLR(optim, start_factor=1.0, end_factor=end, total_iters=anneal_batches)
            for optim in (self.optim_actor, self.optim_critic)
        ]

        self.buffer = make_replay_buffer(algo, self.n_agents, self.device, self.run_dir)
        self.batch_env_steps = self.buffer.batch_size

        self.frames = self.updates = self.iteration = 0
        self.best = (-math.inf, -math.inf)  # (success rate, return) of the best evaluation
        self.periodic: list[str] = []
        self.loss_history: list[tuple[int, float]] = []  # (frames, mean critic loss) per update phase
        self._update_credit = 0.0
        self.minutes = 0.0  # training wall time, summed over resumes
        self._stop_signal: str | None = None
        if resume_state is not None:
            self._load(resume_state)

        total = cfg.run.total_frames
        self.collector = Collector(
            self.env,
            self.policy,
            frames_per_batch=frames_per_batch,
            total_frames=max(frames_per_batch, total - self.frames),
            init_random_frames=max(0, algo.warmup_frames - self.frames),
            postproc=DoneTransform(reward_key=("agents", "reward"), done_keys=["done", "terminated"]),
            auto_register_policy_transforms=False,  # the policy is stateless: no InitTracker needed
            return_same_td=True,  # each batch is consumed (copied into the buffer) before the next: no clone
            device=self.device,
        )
        if resume_state is not None:
            # building the collector drew random numbers; put the RNG back where the run stopped
            torch.set_rng_state(resume_state["rng"]["torch"])
            if "cuda" in resume_state["rng"] and self.device.type == "cuda":
                torch.cuda.set_rng_state(resume_state["rng"]["cuda"], self.device)
        self.logger = self._make_logger()

    # ---------------------------------------------------------------------------------- pieces
    def _make_logger(self):
        backend = LoggerBackend(self.cfg.logger.backend)
        if backend is LoggerBackend.none:
            return None
        kwargs: dict[str, Any] = {}
        if backend is LoggerBackend.wandb:
            config = OmegaConf.to_container(OmegaConf.structured(self.cfg), resolve=True, enum_to_str=True)
            kwargs["wandb_kwargs"] = dict(project=self.cfg.logger.project, offline=self.cfg.logger.wandb_mode == "offline",
                                          mode=self.cfg.logger.wandb_mode, config=config)
        return get_logger(backend.value, logger_name=str(self.run_dir / "logs"), experiment_name="train", **kwargs)

    def _log(self, values: dict[str, float]) -> None:
        if self.logger is not None:
            for name, value in values.items():
                if value is not None and math.isfinite(value):
                    self.logger.log_scalar(name, float(value), step=self.frames)

    def update(self, batch) -> dict[str, float]:
        """One critic step, and every ``policy_delay``-th an actor step plus the target update."""
        algo = self.cfg.algo
        if algo.reward_scale != 1.0:
            batch.set(("next", "agents", "reward"), batch.get(("next", "agents", "reward")) * algo.reward_scale)
        value_loss = self._descend(self.loss.value_loss, batch, self.optim_critic, self.critic_params)
        out = {"loss_qvalue": value_loss}
        self.updates += 1
        if self.updates % algo.policy_delay == 0:
            out["loss_actor"] = self._descend(self.loss.actor_loss, batch, self.optim_actor, self.actor_params)
            self.target_updater.step()
        return out

    def _descend(self, loss_fn, batch, optimizer, params) -> float:
        """One optimizer step on ``loss_fn(batch)`` (bf16 autocast and gradient clipping as configured)."""
        algo = self.cfg.algo
        with torch.autocast(self.device.type, dtype=torch.bfloat16) if algo.bf16 else nullcontext():
            loss, _ = loss_fn(batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if algo.max_grad_norm:
            torch.nn.utils.clip_grad_norm_(params, algo.max_grad_norm)
        optimizer.step()
        return loss.item()

    def evaluate(self) -> dict[str, float]:
        """Deterministic policy on the fixed, seeded evaluation scenarios."""
        env = self.eval_env
        rollout = run_episodes(env, self.actor, seed=self.cfg.run.eval_seed)
        metrics = episode_metrics(rollout, env.formation.a_fm, env.active_agents, env.reward_config.d_safe, env.formation_edges)
        return {name: float(values.nanmean()) for name, values in metrics.items()}

    def _evaluate_and_keep_best(self) -> dict[str, float]:
        metrics = self.evaluate()
        score = (metrics["success"], metrics["episode_return"])
        if score > self.best:
            self.best = score
            self.save("best.pt")
        return metrics

    # ---------------------------------------------------------------------------------- checkpoints
    def state(self) -> dict[str, Any]:
        """Everything a resume needs except the replay buffer (see :meth:`save`)."""
        return {
            "actor": self.actor.state_dict(),
            "exploration": self.exploration.state_dict(),
            "loss": self.loss.state_dict(),
            "optim_actor": self.optim_actor.state_dict(),
            "optim_critic": self.optim_critic.state_dict(),
            "schedulers": [scheduler.state_dict() for scheduler in self.schedulers],
            "counters": {"frames": self.frames, "updates": self.updates, "iteration": self.iteration,
                         "best_success": self.best[0], "best_return": self.best[1], "update_credit": self._update_credit,
                         "minutes": self.minutes},
            "periodic": list(self.periodic),
            "rng": {"torch": torch.get_rng_state(),
                    **({"cuda": torch.cuda.get_rng_state(self.device)} if self.device.type == "cuda" else {})},
            "config": OmegaConf.to_container(OmegaConf.structured(self.cfg), resolve=True, enum_to_str=True),
            "env": self.env.base_env.get_state(),
        }

    def _load(self, state: dict[str, Any]) -> None:
        current = OmegaConf.to_container(OmegaConf.structured(self.cfg), resolve=True, enum_to_str=True)
        diffs = config_mismatches(state["config"], current, ARCHITECTURE_KEYS)
        if diffs:
            raise CheckpointError("checkpoint was trained with another configuration:\n  " + "\n  ".join(diffs))
        self.actor.load_state_dict(state["actor"])
        self.exploration.load_state_dict(state["exploration"])
        self.loss.load_state_dict(state["loss"])
        self.optim_actor.load_state_dict(state["optim_actor"])
        self.optim_critic.load_state_dict(state["optim_critic"])
        for scheduler, saved in zip(self.schedulers, state.get("schedulers", [])):
            scheduler.load_state_dict(saved)
        c = state["counters"]
        self.frames, self.updates, self.iteration = int(c["frames"]), int(c["updates"]), int(c["iteration"])
        self.best, self._update_credit = (c["best_success"], c["best_return"]), float(c["update_credit"])
        self.minutes = float(c.get("minutes", 0.0))
        self.periodic = list(state.get("periodic", []))
        if "env" in state:
            self.env.base_env.restore_state_on_next_reset(state["env"])
        if "buffer" in state:
            self._load_buffer(state["buffer"])

    def _buffer_state(self) -> dict[str, Any]:
        """The replay buffer's contents as plain tensors (TorchRL's ``dumps`` pickles its sampler
        and prefetch state, and nothing pickled may be loaded from a checkpoint)."""
        storage = self.buffer.storage
        data = storage[: len(storage)] if len(storage) else None
        return {"data": None if data is None else data.to_dict(), "writer": self.buffer._writer.state_dict()}

    def _load_buffer(self, state: dict[str, Any]) -> None:
        if state["data"] is not None:
            data = TensorDict(state["data"]).auto_batch_size_(batch_dims=1).to(self.device)
            self.buffer.extend(data)  # fills slots 0..len-1 in their saved order
        self.buffer._writer.load_state_dict(state["writer"])

    def save(self, name: str, with_buffer: bool = False) -> Path:
        state = self.state()
        if with_buffer:
            state["buffer"] = self._buffer_state()
        return save_checkpoint(state, self.ckpt_dir / name)

    def _save_periodic(self) -> None:
        name = f"frames_{self.frames:010d}.pt"
        self.save(name)
        self.periodic.append(name)
        while len(self.periodic) > self.cfg.run.keep_checkpoints:
            (self.ckpt_dir / self.periodic.pop(0)).unlink(missing_ok=True)

    # ---------------------------------------------------------------------------------- the loop
    def _on_signal(self, signum, frame) -> None:
        self._stop_signal = signal.Signals(signum).name

    def train(self) -> dict[str, float]:
        """Collect, store, update, evaluate, checkpoint until the frame budget or time limit."""
        cfg, run = self.cfg, self.cfg.run
        previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        start, start_frames, start_minutes, last_eval = time.perf_counter(), self.frames, self.minutes, {}
        next_eval = (self.frames // run.eval_every_frames + 1) * run.eval_every_frames
        next_ckpt = (self.frames // run.checkpoint_every_frames + 1) * run.checkpoint_every_frames
        next_log = self.frames + cfg.logger.log_every_frames
        bar = tqdm(total=run.total_frames, initial=self.frames, unit="frame", unit_scale=True,
                   disable=not run.progress, dynamic_ncols=True, desc="train")
        try:
            for batch in self.collector:
                self.iteration += 1
                frames = batch.numel()
                self.frames += frames
                self.buffer.extend(batch.select(*_BUFFER_KEYS).reshape(-1))
                losses: dict[str, list[float]] = {}
                if self.frames > cfg.algo.warmup_frames:
                    self._update_credit += cfg.run.steps_per_batch * cfg.algo.updates_per_step
                    n_updates, self._update_credit = int(self._update_credit), self._update_credit % 1
                    for _ in range(n_updates):
                        for k, v in self.update(self.buffer.sample()).items():
                            losses.setdefault(k, []).append(v)
                    self.exploration.step(1)
                    for scheduler in self.schedulers:
                        scheduler.step()
                self.collector.update_policy_weights_()

                logs = {f"train/{k}": sum(v) / len(v) for k, v in losses.items()}
                if losses:
                    self.loss_history.append((self.frames, logs["train/loss_qvalue"]))
                ended = batch["next", "done"].squeeze(-1)
                if ended.any():
                    logs["train/episode_return"] = batch["next", "agents", "episode_reward"].mean(-2).squeeze(-1)[ended].mean().item()
                    logs["train/episode_length"] = batch["next", "step_count"].squeeze(-1)[ended].float().mean().item()
                    logs["train/formation_reached"] = batch["next", "formation_reached"].squeeze(-1)[ended].float().mean().item()
                logs["train/exploration_sigma"] = self.exploration.sigma.item()
                logs["train/lr_actor"] = self.optim_actor.param_groups[0]["lr"]
                logs["train/updates"] = float(self.updates)

                out_of_time = bool(run.time_limit_minutes) and (
                    start_minutes + (time.perf_counter() - start) / 60 > run.time_limit_minutes)
                stopping = bool(self._stop_signal) or out_of_time or self.frames >= run.total_frames
                # a stopping run evaluates the policy it is about to save: its last words describe last.pt
                if self.frames >= next_eval or stopping:
                    next_eval = (self.frames // run.eval_every_frames + 1) * run.eval_every_frames
                    last_eval = self._evaluate_and_keep_best()
                    logs.update({f"eval/{k}": v for k, v in last_eval.items()})
                elapsed = time.perf_counter() - start
                self.minutes = start_minutes + elapsed / 60
                logs["time/minutes"] = self.minutes
                logs["time/fps"] = (self.frames - start_frames) / max(elapsed, 1e-9)
                if self.frames >= next_log or "eval/success" in logs:
                    next_log += cfg.logger.log_every_frames
                    self._log(logs)
                if self.frames >= next_ckpt:
                    next_ckpt += run.checkpoint_every_frames
                    self._save_periodic()

                bar.update(frames)
                bar.set_postfix(success=f"{last_eval.get('success', float('nan')):.2f}", updates=self.updates, refresh=False)
                if stopping:
                    break
        finally:
            bar.close()
            self.collector.shutdown()
            for s, handler in previous.items():
                signal.signal(s, handler)
            self.save("last.pt", with_buffer=run.save_buffer)
            if self._stop_signal:
                print(f"{self._stop_signal}: wrote {self.ckpt_dir / 'last.pt'}")
        return {"frames": self.frames, "updates": self.updates, **last_eval,
                "best_success": self.best[0], "minutes": self.minutes}


def make_exploration(algo, action_spec, v_max: float, frames_per_batch: int, device) -> AdditiveGaussianModule:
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


def make_td3_loss(actor, critic, action_spec, algo, v_max: float) -> TD3Loss:
    """TorchRL's TD3Loss wired for per-agent keys, with TD(0) targets and discount gamma."""
    loss = TD3Loss(
        actor,  # without the exploration module: its noise would leak into the targets
        critic,
        action_spec=action_spec,  # the leaf spec, (N, 2): the composite is misread by the constructor
        num_qvalue_nets=2,
        policy_noise=algo.policy_noise * v_max,
        noise_clip=algo.noise_clip * v_max,
        loss_function=algo.loss_function,
        delay_actor=True,
        delay_qvalue=True,
        deactivate_vmap=CriticKind(algo.critic) is CriticKind.centralized,  # per-agent nets vmap themselves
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
    return loss


def make_replay_buffer(algo, n_agents: int, device, run_dir: Path) -> TensorDictReplayBuffer:
    """The paper's B and D count agent transitions; one stored item (an env step) holds N of them,
    so the buffer holds D / N items and a batch is ceil(B / N) items."""
    batch = max(1, math.ceil(algo.batch_size / n_agents))
    capacity = max(batch, algo.buffer_size // n_agents)
    if algo.memmap:
        storage = LazyMemmapStorage(capacity, scratch_dir=Path(run_dir) / "replay_buffer_memmap")
    else:
        storage = LazyTensorStorage(capacity, device=device)
    return TensorDictReplayBuffer(storage=storage, batch_size=batch)
