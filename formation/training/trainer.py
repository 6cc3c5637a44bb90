"""The training loop: collect, learn, evaluate, checkpoint, log, until the budget or a signal.

``Trainer`` composes TorchRL's ``Collector`` over the batched ``FormationEnv`` (with
``StepCounter`` and ``RewardSum``) with one ``formation.algorithms.Algorithm`` (TD3 today, chosen
by ``algo.name``), which owns the networks, losses, buffer and update schedule. The loop owns what
every algorithm shares: seeded evaluation on fixed scenarios, ``best.pt`` / ``last.pt`` / periodic
checkpoints (atomic, tensors only), exact resumes, TorchRL loggers, SIGINT / SIGTERM, the time
limit and the progress bar. A stopping run evaluates the policy it saves, so its last figures
describe ``last.pt``.

``run.seeds = K > 1``: K independent runs in one (seed-stacked networks, ``K * E`` sub-envs, one
update for all K; see ``formation.algorithms.seeds``). Frames count per seed. The run directory
keeps the stacked state (``checkpoints/last.pt``, for resumes); each member k gets ``seed_<k>/``
with its own ``best.pt`` / ``last.pt`` (plain single-seed actors, what ``evaluate.py`` reads) and
its own logs (``formation.training.members``), so every per-run tool works on a member as on a run.

Training-time behaviour beyond that (policy selection, diagnostics) plugs in as a ``formation.training.callbacks.Callback``:
``callbacks_from_config`` builds the ones the config asks for, and ``Trainer(..., callbacks=[...])`` takes more.
"""

from __future__ import annotations

import math
import signal
import time
from pathlib import Path
from typing import Any, Sequence

import torch
from torchrl.collectors import Collector
from torchrl.envs import Compose, RewardSum, StepCounter, TransformedEnv
from torchrl.record.loggers import get_logger
from tqdm.auto import tqdm

from formation.algorithms import Algorithm, algorithm_class, architecture_keys
from formation.cli.store import default_config
from formation.config.schema import Config, LoggerBackend, to_dict
from formation.envs.native import make_env, resolve_device
from formation.evaluation.metrics import iqm, task_metrics
from formation.evaluation.rollout import episode_stats, mean_over_seeds, run_episodes
from formation.runs.checkpoint import CheckpointError, config_mismatches, save_checkpoint
from formation.training.callbacks import Callback
from formation.training.members import Members
from formation.training.selection import PolicySelection
from formation.training.stopping import StopWhenLearned

__all__ = ["Trainer", "callbacks_from_config"]


def callbacks_from_config(cfg: Config) -> list[Callback]:
    """The callbacks the config asks for: ``run.select_episodes > 0``, policy selection (``formation.training.selection``);
    ``run.stop_success > 0``, the stop once learned (``formation.training.stopping``), after it: it reads the paired test."""
    run = cfg.run
    return [
        *([PolicySelection(run.select_episodes, run.select_tolerance)] if run.select_episodes else []),
        *([StopWhenLearned(run.stop_success, run.stop_evaluations)] if run.stop_success else []),
    ]


class Trainer:
    """Builds everything from a ``Config`` and trains; ``resume_state`` continues a checkpoint; ``callbacks``
    come after those of :func:`callbacks_from_config`."""

    def __init__(self, cfg: Config, run_dir: str | Path, resume_state: dict[str, Any] | None = None, callbacks: Sequence[Callback] = ()) -> None:
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self.ckpt_dir = self.run_dir / "checkpoints"
        if cfg.run.threads:
            torch.set_num_threads(cfg.run.threads)
        torch.manual_seed(cfg.seed)
        self.device = resolve_device(cfg.device)

        self.n_seeds = k = cfg.run.seeds
        training = {"slot_assignment": cfg.env.train_slot_assignment} if cfg.env.train_slot_assignment is not None else {}
        base_env = make_env(cfg, num_envs=k * cfg.env.num_envs, device=self.device, **training)  # seed-major blocks of E
        self.n_agents = base_env.n_agents
        self.env = TransformedEnv(
            base_env,
            Compose(StepCounter(), RewardSum(in_keys=[("agents", "reward")], out_keys=[("agents", "episode_reward")])),
        )
        # every seed's policy on the same evaluation scenarios
        self.score_metric, self.score_is_rate = base_env.score_metric, base_env.score_is_rate  # success, or a VMAS scenario's return
        self.eval_env = make_env(cfg, num_envs=k * cfg.run.eval_episodes, seed=cfg.run.eval_seed, device=self.device, replicas=k)
        algorithm = algorithm_class(cfg.algo.name)
        frames_per_batch = cfg.env.num_envs * algorithm.steps_per_batch(cfg)  # per seed
        self.algorithm: Algorithm = algorithm(cfg, base_env, frames_per_batch, self.device)
        self.callbacks = [*callbacks_from_config(cfg), *callbacks]
        for callback in self.callbacks:
            callback.on_setup(self)

        self.frames = self.iteration = 0  # frames per seed
        self.best = [(-math.inf, -math.inf)] * k  # per seed: (success rate, return) of the best evaluation
        self.periodic: list[str] = []
        self.loss_history: list[tuple[int, float]] = []  # (frames, mean of the first loss) per update phase
        self.minutes = 0.0  # training wall time, summed over resumes
        self._stop_signal: str | None = None
        self.stop_reason: str | None = None  # set by request_stop: the run ends after this batch
        if resume_state is not None:
            self._load(resume_state)

        kwargs = self.algorithm.collector_kwargs(self.frames)
        if kwargs.get("init_random_frames"):  # TorchRL acts at random for whole batches anyway (and warns): round up to them
            kwargs["init_random_frames"] = -(-kwargs["init_random_frames"] // (k * frames_per_batch)) * k * frames_per_batch
        self.collector = Collector(
            self.env,
            self.algorithm.policy,
            frames_per_batch=k * frames_per_batch,
            total_frames=-1,  # endless: the loop stops the run (its frame budget, time limit or a signal)
            auto_register_policy_transforms=False,  # the policy is stateless: no InitTracker needed
            return_same_td=True,  # each batch is consumed (copied into storage) before the next: no clone
            device=self.device,
            **kwargs,
        )
        if resume_state is not None:
            # building the collector drew random numbers; put the RNG back where the run stopped
            torch.set_rng_state(resume_state["rng"]["torch"])
            if "cuda" in resume_state["rng"] and self.device.type == "cuda":
                torch.cuda.set_rng_state(resume_state["rng"]["cuda"], self.device)
        self.logger = self._make_logger(self.run_dir)
        self.members = Members(cfg, self.run_dir, self._make_logger)  # seed_<k>/: folder, logger, one-seed checkpoints

    @property
    def updates(self) -> int:
        return self.algorithm.updates

    # ---------------------------------------------------------------------------------- pieces
    def _make_logger(self, directory: Path):
        backend = LoggerBackend(self.cfg.logger.backend)
        if backend is LoggerBackend.none:
            return None
        kwargs: dict[str, Any] = {}
        if backend is LoggerBackend.wandb:
            kwargs["wandb_kwargs"] = dict(
                project=self.cfg.logger.project,
                offline=self.cfg.logger.wandb_mode == "offline",
                mode=self.cfg.logger.wandb_mode,
                config=to_dict(self.cfg),
            )
        return get_logger(backend.value, logger_name=str(directory / "logs"), experiment_name="train", **kwargs)

    def _log(self, values: dict[str, float], logger=None, prefix: str = "") -> None:
        logger = logger or self.logger
        if logger is not None:
            for name, value in values.items():
                if value is not None and math.isfinite(value):
                    logger.log_scalar(prefix + name, float(value), step=self.frames)

    def _log_member(self, k: int, values: dict[str, float]) -> None:
        if self.members.stacked:
            logger, prefix = self.members.logger_and_prefix(k, self.logger)
            self._log(values, logger, prefix)

    @property
    def deployed(self):
        """The deterministic policy the run evaluates, saves and exports: the algorithm's, as the callbacks
        pass it on (policy selection deploys the policy it kept)."""
        actor = self.algorithm.actor
        for callback in self.callbacks:
            actor = callback.deployed(actor)
        return actor

    def evaluate_seeds(self) -> list[dict[str, float]]:
        """Each seed's deployed policy on the fixed, seeded evaluation scenarios (the same for all)."""
        rollout = run_episodes(self.eval_env, self.deployed, seed=self.cfg.run.eval_seed)
        metrics = task_metrics(rollout, self.eval_env.task)
        per_seed = {name: self.algorithm.seeds.per_seed(values).nanmean(-1).tolist() for name, values in metrics.items()}
        return [{name: values[k] for name, values in per_seed.items()} for k in range(self.n_seeds)]

    def _evaluate_and_keep_best(self) -> list[dict[str, float]]:
        extra = {name: values for callback in self.callbacks for name, values in callback.on_evaluation(self).items()}
        per_seed = self.evaluate_seeds()
        for k, metrics in enumerate(per_seed):
            metrics.update({name: values[k].item() for name, values in extra.items()})  # e.g. eval/select_*
            score = (metrics[self.score_metric], metrics["episode_return"])  # the return breaks ties
            if score > self.best[k]:
                self.best[k] = score
                if self.n_seeds == 1:
                    self.save("best.pt")
                else:
                    self._save_member(k, "best.pt")
        for callback in self.callbacks:
            callback.on_evaluated(self, per_seed)
        return per_seed

    def request_stop(self, reason: str) -> None:
        """End the run after the current batch, as at its frame budget (``last.pt``, final evaluation); ``reason``
        is its last line."""
        self.stop_reason = reason

    # ---------------------------------------------------------------------------------- checkpoints
    def state(self, with_buffer: bool = False) -> dict[str, Any]:
        """Everything a resume needs (the replay buffer only ``with_buffer``): ``actor``, the deployed policy (what
        evaluation and export load), ``algorithm``, the algorithm's own state, ``callbacks``, each callback's."""
        best_success, best_return = ([b[i] for b in self.best] for i in (0, 1))
        if self.n_seeds == 1:
            best_success, best_return = best_success[0], best_return[0]
        return {
            "actor": self.deployed.state_dict(),
            "algorithm": self.algorithm.state_dict(with_buffer=with_buffer),
            "callbacks": {c.name: state for c in self.callbacks if (state := c.state_dict())},
            "counters": {
                "frames": self.frames,
                "iteration": self.iteration,
                "best_success": best_success,
                "best_return": best_return,
                "minutes": self.minutes,
            },
            "periodic": list(self.periodic),
            "rng": {"torch": torch.get_rng_state(), **({"cuda": torch.cuda.get_rng_state(self.device)} if self.device.type == "cuda" else {})},
            "config": to_dict(self.cfg),
            "env": self.env.base_env.get_state(),
        }

    def _load(self, state: dict[str, Any]) -> None:
        diffs = config_mismatches(
            state["config"], to_dict(self.cfg), architecture_keys(self.cfg.algo.name), to_dict(default_config(self.cfg.algo.name))
        )
        if diffs:
            raise CheckpointError("checkpoint was trained with another configuration:\n  " + "\n  ".join(diffs))
        if "algorithm" not in state:
            raise CheckpointError(
                "checkpoint was written before the algorithm's state had its own key (formation < 0.2): it can be evaluated and exported, not resumed"
            )
        for callback in self.callbacks:
            callback.on_resume(self, state)
        self.algorithm.load_state_dict(state["algorithm"])
        c = state["counters"]
        self.frames, self.iteration = int(c["frames"]), int(c["iteration"])
        success, ret = c["best_success"], c["best_return"]
        self.best = list(zip(success, ret)) if isinstance(success, list) else [(success, ret)]
        self.minutes = float(c.get("minutes", 0.0))
        self.periodic = list(state.get("periodic", []))
        if "env" in state:
            self.env.base_env.restore_state_on_next_reset(state["env"])

    def save(self, name: str, with_buffer: bool = False) -> Path:
        return save_checkpoint(self.state(with_buffer), self.ckpt_dir / name)

    def _save_member(self, k: int, name: str) -> Path:
        """Seed ``k``'s policy as a one-seed checkpoint (actor and config: what evaluation needs).

        A member's actor is built fresh, and building draws from the global RNG: forked, so that no
        checkpoint (best, dip, periodic, last) changes the run's trajectory."""
        with torch.random.fork_rng(devices=[self.device] if self.device.type == "cuda" else []):
            actor = self.algorithm.member_actor(k, self.deployed)
        counters = {
            "frames": self.frames,
            "iteration": self.iteration,
            "best_success": self.best[k][0],
            "best_return": self.best[k][1],
            "minutes": self.minutes,
        }
        return self.members.save(k, name, actor, counters)

    def _save_periodic(self) -> None:
        """``checkpoints/frames_<F>.pt`` and, in a stacked run, each seed's own ``seed_<k>/checkpoints/frames_<F>.pt``
        (evaluable like any one-seed checkpoint); the oldest beyond ``run.keep_checkpoints`` go."""
        name = f"frames_{self.frames:010d}.pt"
        self.save(name)
        if self.n_seeds > 1:
            for k in range(self.n_seeds):
                self._save_member(k, name)
        self.periodic.append(name)
        while len(self.periodic) > self.cfg.run.keep_checkpoints:
            old = self.periodic.pop(0)
            (self.ckpt_dir / old).unlink(missing_ok=True)
            self.members.remove(old)

    # ---------------------------------------------------------------------------------- the loop
    def _on_signal(self, signum, frame) -> None:
        self._stop_signal = signal.Signals(signum).name

    @property
    def stop_signal(self) -> signal.Signals | None:
        """The signal (SIGINT / SIGTERM) that stopped the last ``train()``, if one did."""
        return signal.Signals[self._stop_signal] if self._stop_signal else None

    def train(self) -> dict[str, float]:
        """Collect, store, update, evaluate, checkpoint until the frame budget or time limit."""
        cfg, run = self.cfg, self.cfg.run
        previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        start, start_frames, start_minutes, last_eval, seed_evals = time.perf_counter(), self.frames, self.minutes, {}, []
        next_eval = (self.frames // run.eval_every_frames + 1) * run.eval_every_frames
        limit_minutes, out_of_time = run.time_limit_minutes, False
        next_ckpt = (self.frames // run.checkpoint_every_frames + 1) * run.checkpoint_every_frames
        next_log = self.frames + cfg.logger.log_every_frames
        bar = tqdm(
            total=run.total_frames or None,
            initial=self.frames,
            unit="frame",
            unit_scale=True,
            disable=not run.progress,
            dynamic_ncols=True,
            desc="train",
        )
        try:
            for batch in self.collector:
                self.iteration += 1
                frames = batch.numel() // self.n_seeds
                self.frames += frames
                losses = self.algorithm.learn(batch, self.frames)
                self.collector.update_policy_weights_()

                logs = {f"train/{k}": sum(v) / len(v) for k, v in losses.items()}
                if losses:
                    self.loss_history.append((self.frames, logs[f"train/{next(iter(losses))}"]))
                logs.update(episode_stats(batch))
                member_logs = [episode_stats(block) for block in batch.chunk(self.n_seeds)] if self.n_seeds > 1 else []
                logs.update(self.algorithm.log_values())
                for callback in self.callbacks:
                    callback.on_batch(self, batch, logs)

                out_of_time = bool(limit_minutes) and start_minutes + (time.perf_counter() - start) / 60 > limit_minutes
                stopping = bool(self._stop_signal) or out_of_time or 0 < run.total_frames <= self.frames
                # a stopping run evaluates the policy it is about to save: its last words describe last.pt
                evaluated = self.frames >= next_eval or stopping
                if evaluated:
                    next_eval = (self.frames // run.eval_every_frames + 1) * run.eval_every_frames
                    seed_evals = self._evaluate_and_keep_best()
                    last_eval = mean_over_seeds(seed_evals)
                    logs.update({f"eval/{k}": v for k, v in last_eval.items()})
                    for stats, metrics in zip(member_logs, seed_evals):
                        stats.update({f"eval/{k}": v for k, v in metrics.items()})
                    stopping = stopping or self.stop_reason is not None
                elapsed = time.perf_counter() - start
                self.minutes = start_minutes + elapsed / 60
                logs["time/minutes"] = self.minutes
                logs["time/fps"] = (self.frames - start_frames) / max(elapsed, 1e-9)  # per seed
                if self.frames >= next_log or evaluated:
                    next_log += cfg.logger.log_every_frames
                    self._log(logs)
                    for k, stats in enumerate(member_logs):
                        self._log_member(k, {**stats, "time/minutes": logs["time/minutes"], "time/fps": logs["time/fps"]})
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
            self.save("last.pt", with_buffer=run.save_buffer)  # a second signal meanwhile only sets the flag again
            if self.n_seeds > 1:
                for k in range(self.n_seeds):
                    self._save_member(k, "last.pt")
            for s, handler in previous.items():
                signal.signal(s, handler)
            if self._stop_signal:
                print(f"{self._stop_signal}: wrote {self.ckpt_dir / 'last.pt'} at {self.frames} frames")
            elif self.stop_reason is not None:
                print(f"stopped at {self.frames} of run.total_frames = {run.total_frames} frames, {self.minutes:.1f} minutes: {self.stop_reason}")
            elif 0 < run.total_frames <= self.frames:
                print(
                    f"stopped at the frame budget, run.total_frames = {run.total_frames}, {self.minutes:.1f} minutes"
                    + (f": not learned by run.stop_success = {run.stop_success:g}" if run.stop_success else "")
                )
            elif out_of_time and self.frames < run.total_frames:  # the budget is frames: a cut run depends on the machine's load
                print(
                    f"run.time_limit_minutes = {limit_minutes:g} ended the run at {self.frames} of run.total_frames = "
                    f"{run.total_frames} frames: this machine ran slower than the budget needs (0 lifts the limit)"
                )
        result = {
            "frames": self.frames,
            "updates": self.updates,
            "learned": self.stop_reason is not None,
            **last_eval,
            "best_success": sum(b[0] for b in self.best) / self.n_seeds,
            "minutes": self.minutes,
        }
        if self.n_seeds > 1 and seed_evals:
            name = self.score_metric
            final = torch.tensor([m[name] for m in seed_evals], dtype=torch.float64)
            result.update({"seeds": self.n_seeds, f"{name}_iqm": float(iqm(final)), f"{name}_worst": float(final.min())})
            for k, metrics in enumerate(seed_evals):
                print(f"seed_{k}: {name}={metrics[name]:.4g} best_success={self.best[k][0]:.4g} -> {self.members.dir(k)}")
        return result
