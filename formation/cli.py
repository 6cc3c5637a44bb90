"""What the entry points share: the one place that converts and validates a config, run
directories, resumes, and errors as one clear line.

Every component checks its own values (the task its env/reward/formation keys, each algorithm
its ``algo`` keys, the models theirs); :func:`load_config` is the one call that types a Hydra or
checkpoint config and runs all of those checks, before any work starts.

A run directory belongs to one training process at a time (:func:`claim_run_dir`): an exclusive
``flock`` on ``<run>/.lock``. The kernel drops the lock when its process dies, so a crashed run's
lock is stale by construction and the next run takes it over; a live owner makes a second run stop
with one line. ``.hydra/`` is written only once the run owns its directory and its config is valid
(``hydra.output_subdir: null``: Hydra would write it before either is known), and a run that
fails before any work leaves no directory behind.
"""

from __future__ import annotations

import dataclasses
import fcntl
import math
import os
import shutil
import socket
import tempfile
import time
from pathlib import Path
from typing import Any

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from formation.algorithms import algorithm_class, architecture_keys
from formation.checkpoint import CheckpointError, config_mismatches, find_checkpoint, load_checkpoint, run_dir_of
from formation.config import Config, ConfigError, as_config, to_dict
from formation.env import resolve_device
from formation.models import validate_model_config
from formation.task import make_formation_from_config, validate_task_config

__all__ = ["load_config", "prepare_run", "validate", "claim_run_dir", "release_run_dir", "discard_if_unused", "RunDirError",
           "ensure_writable"]


class RunDirError(RuntimeError):
    """A run directory that another process owns, or that cannot be written."""


_LOCKS: dict[Path, int] = {}  # run directory -> the open, locked file descriptor of its .lock


def ensure_writable(directory: Path) -> None:
    """Create ``directory`` if needed and write a probe file in it (``os.access`` says yes to root)."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=directory):
            pass
    except OSError as err:
        raise RunDirError(f"{directory} is not writable ({err.strerror or err})") from None


def claim_run_dir(run_dir: Path) -> str | None:
    """Own ``run_dir`` for this process, before any work: its writability checked (and that of every
    ``checkpoints/`` folder inside), an exclusive lock on ``.lock``, the temporary files of a save
    that was killed removed. Returns the previous owner's line if its lock was stale (it died)."""
    run_dir = Path(run_dir).resolve()
    if run_dir in _LOCKS:
        return None
    ensure_writable(run_dir)
    fd = os.open(run_dir / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        owner = os.read(fd, 300).decode(errors="replace").strip() or "another process"
        os.close(fd)
        raise RunDirError(f"run directory {run_dir} is in use by {owner}; give this run another "
                          "hydra.run.dir, or wait for that one to end") from None
    previous = os.read(fd, 300).decode(errors="replace").strip() or None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"process {os.getpid()} on {socket.gethostname()}, since {time.strftime('%Y-%m-%d %H:%M:%S')}\n".encode(), 0)
    _LOCKS[run_dir] = fd
    for checkpoints in run_dir.glob("**/checkpoints"):
        ensure_writable(checkpoints)
        for stale in checkpoints.glob(".*.tmp"):  # left by a save that was killed; nobody else writes here
            stale.unlink(missing_ok=True)
    return previous


def release_run_dir(run_dir: Path) -> None:
    """Give up ``run_dir`` (the ``.lock`` file stays: unlinking it would let two runs lock two inodes)."""
    fd = _LOCKS.pop(Path(run_dir).resolve(), None)
    if fd is not None:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


_RECORDS = (".hydra", ".lock")


def discard_if_unused(directory: Path) -> None:
    """Remove ``directory`` if it holds nothing but what a run writes before its work (``.hydra/``,
    ``.lock``, Hydra's ``*.log``): a run that failed or was stopped during start-up leaves no trace.
    Call it only on a directory this process owns or created."""
    directory = Path(directory)
    if not directory.is_dir():
        return
    entries = list(directory.iterdir())
    if all(e.name in _RECORDS or (e.is_file() and e.suffix == ".log") for e in entries):
        release_run_dir(directory)
        shutil.rmtree(directory, ignore_errors=True)


def _record_hydra(run_dir: Path, cfg: DictConfig) -> None:
    """What Hydra's ``output_subdir`` would hold: the composed config, the overrides, Hydra's config."""
    record = run_dir / ".hydra"
    record.mkdir(parents=True, exist_ok=True)
    hydra_cfg = HydraConfig.get()
    (record / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
    (record / "overrides.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(list(hydra_cfg.overrides.task))))
    (record / "hydra.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create({"hydra": hydra_cfg})))


def _non_finite(node, prefix: str = "") -> list[str]:
    """Dotted keys of every NaN or infinite number in a config dataclass (lists included)."""
    if dataclasses.is_dataclass(node):
        return [key for f in dataclasses.fields(node) for key in _non_finite(getattr(node, f.name), f"{prefix}.{f.name}" if prefix else f.name)]
    if isinstance(node, (list, tuple)):
        return [key for i, item in enumerate(node) for key in _non_finite(item, f"{prefix}[{i}]")]
    if isinstance(node, float) and not math.isfinite(node):
        return [f"{prefix} = {node}"]
    return []


def validate(config: Config) -> None:
    """Every value check of every component, early: formation, task, model, algorithm, loop."""
    bad = _non_finite(config)
    if bad:
        raise ConfigError(f"{bad[0].split(' = ')[0]} must be a finite number, got {bad[0].split(' = ')[1]}")
    validate_task_config(config.env, config.reward, make_formation_from_config(config))
    validate_model_config(config.model)
    algorithm_class(config.algo.name).validate(config)
    checks = [
        (config.eval.policy in ("rl", "classical", "random"), f"eval.policy = {config.eval.policy!r}; known: rl, classical, random"),
        (config.run.seeds >= 1, f"run.seeds = {config.run.seeds} must be >= 1"),
        (config.run.total_frames >= 1, f"run.total_frames = {config.run.total_frames} must be >= 1"),
        (config.run.steps_per_batch >= 1, f"run.steps_per_batch = {config.run.steps_per_batch} must be >= 1"),
        (config.run.eval_episodes >= 1, f"run.eval_episodes = {config.run.eval_episodes} must be >= 1"),
        (config.run.eval_every_frames >= 1, f"run.eval_every_frames = {config.run.eval_every_frames} must be >= 1"),
        (config.run.checkpoint_every_frames >= 1, f"run.checkpoint_every_frames = {config.run.checkpoint_every_frames} must be >= 1"),
        (config.logger.log_every_frames >= 1, f"logger.log_every_frames = {config.logger.log_every_frames} must be >= 1"),
        (config.eval.episodes >= 1, f"eval.episodes = {config.eval.episodes} must be >= 1"),
        (config.eval.use in ("last", "best"), f"eval.use = {config.eval.use!r}; known: last, best"),
        (config.eval.r_rep > 0 and min(config.eval.k_f, config.eval.k_g, config.eval.k_r) >= 0,
         "the classical gains eval.k_f, eval.k_g, eval.k_r must be >= 0 and eval.r_rep > 0"),
        (config.run.time_limit_minutes >= 0, f"run.time_limit_minutes = {config.run.time_limit_minutes} must be >= 0 (0 = no limit)"),
        (config.run.keep_checkpoints >= 0, f"run.keep_checkpoints = {config.run.keep_checkpoints} must be >= 0"),
        (config.run.threads >= 0, f"run.threads = {config.run.threads} must be >= 0 (0 = torch's default)"),
        (config.logger.wandb_mode in ("offline", "online", "disabled"),
         f"logger.wandb_mode = {config.logger.wandb_mode!r}; known: offline, online, disabled"),
        (0 <= config.seed < 2**63, f"seed = {config.seed} must lie in 0 .. 2^63 - 1"),
    ]
    for ok, message in checks:
        if not ok:
            raise ConfigError(message)
    try:
        resolve_device(config.device)
    except RuntimeError as err:  # torch's parser: "Invalid device string", "Expected one of cpu, cuda, ..."
        raise ConfigError(f"device = {config.device!r} is not a device ({str(err).splitlines()[0]}); use cpu, cuda, cuda:K or auto") from None


def load_config(cfg) -> Config:
    """A typed, validated ``Config`` from a Hydra ``DictConfig``, a checkpoint's dict or a ``Config``."""
    config = as_config(cfg)
    validate(config)
    return config


def _is_plain_value_override(override: str) -> bool:
    """``run.total_frames=4000000`` or ``seed=1``: yes; ``formation=x``, ``+a=b``, ``~a``: no."""
    key = override.split("=", 1)[0]
    return "=" in override and not key.startswith(("+", "~")) and ("." in key or key in ("seed", "device"))


def _resumed_config(cfg: DictConfig) -> tuple[DictConfig, Path, dict[str, Any]]:
    """The checkpoint's own config, with this command line's plain ``key=value`` overrides on top."""
    path = find_checkpoint(cfg.resume, prefer=("last.pt", "best.pt"))
    state = load_checkpoint(path)
    if "member" in state:
        member = state["member"]
        raise CheckpointError(f"resume={cfg.resume} is seed {member['index']} of the {member['seeds']}-seed run "
                              f"{member['run']}: resume that run (resume={member['run']})")
    overrides = [o for o in HydraConfig.get().overrides.task if not o.startswith("resume=")]
    bad = [o for o in overrides if not _is_plain_value_override(o)]
    if bad:
        raise ConfigError(f"a resumed run keeps its config groups; only key=value overrides can change it, not {bad}")
    merged = OmegaConf.merge(OmegaConf.create(state["config"]), OmegaConf.from_dotlist(overrides))
    return merged, run_dir_of(path), state


def prepare_run(cfg: DictConfig) -> tuple[Config, Path, dict[str, Any] | None]:
    """Typed, validated config, the run directory (claimed for this process: see the module
    docstring) and, for ``resume=``, the checkpoint state.

    Errors come out as one clear line (``SystemExit``), not a traceback; a run that fails here
    leaves no directory behind.
    """
    hydra_dir = Path(HydraConfig.get().runtime.output_dir)
    run_dir, owned = None, False
    try:
        state, resume = None, cfg.get("resume")
        if resume:
            source, run_dir, state = _resumed_config(cfg)
        else:
            source, run_dir = cfg, hydra_dir
        claim_run_dir(run_dir)
        owned = True
        config = load_config(source)
        if state is not None:
            diffs = config_mismatches(state["config"], to_dict(config), architecture_keys(config.algo.name))
            if diffs:
                raise CheckpointError(f"resume={resume}: the checkpoint was trained with another configuration:\n  " + "\n  ".join(diffs))
        if not resume:
            _record_hydra(run_dir, cfg)
    except (ConfigError, CheckpointError, RunDirError, ValueError) as err:
        if owned and not resume:
            discard_if_unused(run_dir)
        if hydra_dir != run_dir:
            discard_if_unused(hydra_dir)  # what Hydra made for this command: a log file at most
        raise SystemExit(f"error: {err}") from None
    if hydra_dir != run_dir:
        discard_if_unused(hydra_dir)  # a resume works in the checkpoint's run directory
    return config, run_dir, state
