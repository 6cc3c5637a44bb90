"""What the entry points share: config validation, run directories, resumes, clear errors."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from formation.checkpoint import CheckpointError, find_checkpoint, load_checkpoint, run_dir_of
from formation.config import Config, ConfigError, as_config

__all__ = ["prepare_run", "validate"]


def validate(config: Config) -> None:
    """Build the formation and a one-env environment: every value error surfaces here, early."""
    from formation.env import make_env
    from formation.models import ACTIVATIONS

    make_env(config, num_envs=1)
    algo = config.algo
    checks = [
        (config.model.activation in ACTIVATIONS, f"model.activation = {config.model.activation!r}; known: {', '.join(ACTIVATIONS)}"),
        (algo.loss_function in ("l1", "l2", "smooth_l1"), f"algo.loss_function = {algo.loss_function!r}; known: l1, l2, smooth_l1"),
        (config.eval.policy in ("rl", "classical", "random"), f"eval.policy = {config.eval.policy!r}; known: rl, classical, random"),
        (0 < algo.gamma <= 1, f"algo.gamma = {algo.gamma} must lie in (0, 1]"),
        (0 <= algo.polyak < 1, f"algo.polyak = {algo.polyak} must lie in [0, 1)"),
        (algo.batch_size >= 1, f"algo.batch_size = {algo.batch_size} must be >= 1"),
        (algo.buffer_size >= algo.batch_size, f"algo.buffer_size = {algo.buffer_size} is smaller than algo.batch_size = {algo.batch_size}"),
        (algo.policy_delay >= 1, f"algo.policy_delay = {algo.policy_delay} must be >= 1"),
        (algo.updates_per_step >= 0, f"algo.updates_per_step = {algo.updates_per_step} must be >= 0"),
        (algo.lr_actor > 0 and algo.lr_critic > 0, "algo.lr_actor and algo.lr_critic must be > 0"),
        (0 < algo.lr_end_fraction <= 1, f"algo.lr_end_fraction = {algo.lr_end_fraction} must lie in (0, 1]"),
        (algo.lr_anneal_frames >= 0, f"algo.lr_anneal_frames = {algo.lr_anneal_frames} must be >= 0"),
        (config.run.total_frames >= 1, f"run.total_frames = {config.run.total_frames} must be >= 1"),
        (config.run.steps_per_batch >= 1, f"run.steps_per_batch = {config.run.steps_per_batch} must be >= 1"),
        (config.run.eval_episodes >= 1, f"run.eval_episodes = {config.run.eval_episodes} must be >= 1"),
    ]
    for ok, message in checks:
        if not ok:
            raise ConfigError(message)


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
    merged = OmegaConf.merge(OmegaConf.structured(Config), state["config"], OmegaConf.from_dotlist(overrides))
    return merged, run_dir_of(path), state


def prepare_run(cfg: DictConfig) -> tuple[Config, Path, dict[str, Any] | None]:
    """Typed, validated config, the run directory and (for ``resume=``) the checkpoint state.

    Errors come out as one clear line (``SystemExit``), not a traceback.
    """
    try:
        state = None
        if cfg.get("resume"):
            cfg, run_dir, state = _resumed_config(cfg)
        else:
            run_dir = Path(HydraConfig.get().runtime.output_dir)
        config = as_config(cfg)
        validate(config)
    except (ConfigError, CheckpointError, ValueError) as err:
        raise SystemExit(f"error: {err}") from None
    return config, run_dir, state
