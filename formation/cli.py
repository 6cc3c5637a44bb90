"""What the entry points share: the one place that converts and validates a config, run
directories, resumes, and errors as one clear line.

Every component checks its own values (the task its env/reward/formation keys, each algorithm
its ``algo`` keys, the models theirs); :func:`load_config` is the one call that types a Hydra or
checkpoint config and runs all of those checks, before any work starts.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from formation.algorithms import algorithm_class, architecture_keys
from formation.checkpoint import CheckpointError, config_mismatches, find_checkpoint, load_checkpoint, run_dir_of
from formation.config import Config, ConfigError, as_config, to_dict
from formation.models import validate_model_config
from formation.task import make_formation_from_config, validate_task_config

__all__ = ["load_config", "prepare_run", "validate"]


def validate(config: Config) -> None:
    """Every value check of every component, early: formation, task, model, algorithm, loop."""
    validate_task_config(config.env, config.reward, make_formation_from_config(config))
    validate_model_config(config.model)
    algorithm_class(config.algo.name).validate(config)
    checks = [
        (config.eval.policy in ("rl", "classical", "random"), f"eval.policy = {config.eval.policy!r}; known: rl, classical, random"),
        (config.run.total_frames >= 1, f"run.total_frames = {config.run.total_frames} must be >= 1"),
        (config.run.steps_per_batch >= 1, f"run.steps_per_batch = {config.run.steps_per_batch} must be >= 1"),
        (config.run.eval_episodes >= 1, f"run.eval_episodes = {config.run.eval_episodes} must be >= 1"),
        (config.run.eval_every_frames >= 1, f"run.eval_every_frames = {config.run.eval_every_frames} must be >= 1"),
        (config.run.checkpoint_every_frames >= 1, f"run.checkpoint_every_frames = {config.run.checkpoint_every_frames} must be >= 1"),
        (config.logger.log_every_frames >= 1, f"logger.log_every_frames = {config.logger.log_every_frames} must be >= 1"),
        (config.eval.episodes >= 1, f"eval.episodes = {config.eval.episodes} must be >= 1"),
    ]
    for ok, message in checks:
        if not ok:
            raise ConfigError(message)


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
    overrides = [o for o in HydraConfig.get().overrides.task if not o.startswith("resume=")]
    bad = [o for o in overrides if not _is_plain_value_override(o)]
    if bad:
        raise ConfigError(f"a resumed run keeps its config groups; only key=value overrides can change it, not {bad}")
    merged = OmegaConf.merge(OmegaConf.create(state["config"]), OmegaConf.from_dotlist(overrides))
    return merged, run_dir_of(path), state


def prepare_run(cfg: DictConfig) -> tuple[Config, Path, dict[str, Any] | None]:
    """Typed, validated config, the run directory and (for ``resume=``) the checkpoint state.

    Errors come out as one clear line (``SystemExit``), not a traceback.
    """
    try:
        state, resume = None, cfg.get("resume")
        if resume:
            cfg, run_dir, state = _resumed_config(cfg)
        else:
            run_dir = Path(HydraConfig.get().runtime.output_dir)
        config = load_config(cfg)
        if state is not None:
            diffs = config_mismatches(state["config"], to_dict(config), architecture_keys(config.algo.name))
            if diffs:
                raise CheckpointError(f"resume={resume}: the checkpoint was trained with another configuration:\n  " + "\n  ".join(diffs))
    except (ConfigError, CheckpointError, ValueError) as err:
        raise SystemExit(f"error: {err}") from None
    return config, run_dir, state
