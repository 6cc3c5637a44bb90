"""What the entry points share: the one place that converts and validates a config, run
directories, resumes, and errors as one clear line.

Every component checks its own values (the task its env/reward/formation keys, each algorithm
its ``algo`` keys, the models theirs); :func:`load_config` is the one call that types a Hydra or
checkpoint config and runs all of those checks, before any work starts.

:func:`prepare_run` claims the run directory (``formation.runs.rundir``: one owner, writable) before
any work, and a run that fails there leaves no directory behind.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from formation.algorithms import algorithm_class, architecture_keys
from formation.algorithms.networks import validate_model_config
from formation.cli.store import as_config, default_config
from formation.config.schema import FORMATION_SCENARIO, Config, ConfigError, EnvBackend, to_dict
from formation.envs.native import resolve_device
from formation.runs.checkpoint import CheckpointError, config_mismatches, find_checkpoint, load_checkpoint, run_dir_of
from formation.runs.provenance import provenance
from formation.runs.rundir import RunDirError, claim_run_dir, discard_if_unused, record_hydra
from formation.task import make_formation_from_config, validate_task_config

__all__ = ["load_config", "prepare_run", "validate"]


#: ``evaluate.py``'s keys taken without their ``eval.`` prefix (``run=`` would otherwise be the training config's
#: ``run`` group, the loop settings), with what each is
EVALUATE_SHORT_KEYS = {
    "run": "a run directory (each `seed_<k>/` of a stacked run, each run of a sweep folder)",
    "checkpoint": "one checkpoint file",
    "policy": "`rl` (the checkpoint), `classical`, `random`, or a shipped policy's name",
    "episodes": "seeded episodes, batched in one env (1,000 by default)",
}


def expand_short_keys(argv: list[str]) -> list[str]:
    """``run=x`` -> ``eval.run=x`` for each of ``EVALUATE_SHORT_KEYS`` on an ``evaluate.py`` command line."""
    return [f"eval.{a}" if "=" in a and a.split("=", 1)[0] in EVALUATE_SHORT_KEYS else a for a in argv]


def _non_finite(node, key: str = "") -> list[tuple[str, float]]:
    """``(dotted key, value)`` of every NaN or infinite number in a config dataclass (lists included)."""
    if dataclasses.is_dataclass(node):
        return [bad for f in dataclasses.fields(node) for bad in _non_finite(getattr(node, f.name), f"{key}.{f.name}" if key else f.name)]
    if isinstance(node, (list, tuple)):
        return [bad for i, item in enumerate(node) for bad in _non_finite(item, f"{key}[{i}]")]
    return [(key, node)] if isinstance(node, float) and not math.isfinite(node) else []


def validate(config: Config) -> None:
    """Every value check of every component, early: formation, task, model, algorithm, loop."""
    for key, value in _non_finite(config)[:1]:
        raise ConfigError(f"{key} must be a finite number, got {value}")
    validate_task_config(config.env, config.reward, make_formation_from_config(config))
    if config.env.scenario != FORMATION_SCENARIO and EnvBackend(config.env.backend) is not EnvBackend.vmas:
        raise ConfigError(f"env.scenario = {config.env.scenario!r} is a VMAS scenario: it needs env=vmas (env.backend = vmas)")
    if EnvBackend(config.env.backend) is EnvBackend.vmas:
        from formation.envs.vmas_env import validate_vmas_config  # VMAS is imported only when asked for

        validate_vmas_config(config.env)
    validate_model_config(config.model)
    algorithm_class(config.algo.name).validate(config)
    checks = [
        (config.run.seeds >= 1, f"run.seeds = {config.run.seeds} must be >= 1"),
        (config.run.total_frames >= 0, f"run.total_frames = {config.run.total_frames} must be >= 0 (0: no frame budget)"),
        (
            config.run.total_frames or config.run.time_limit_minutes,
            "run.total_frames = 0 (no frame budget) needs a time limit: set run.time_limit_minutes > 0",
        ),
        (config.run.steps_per_batch >= 1, f"run.steps_per_batch = {config.run.steps_per_batch} must be >= 1"),
        (config.run.eval_episodes >= 1, f"run.eval_episodes = {config.run.eval_episodes} must be >= 1"),
        (config.run.eval_every_frames >= 1, f"run.eval_every_frames = {config.run.eval_every_frames} must be >= 1"),
        (config.run.checkpoint_every_frames >= 1, f"run.checkpoint_every_frames = {config.run.checkpoint_every_frames} must be >= 1"),
        (config.logger.log_every_frames >= 1, f"logger.log_every_frames = {config.logger.log_every_frames} must be >= 1"),
        (config.eval.episodes >= 1, f"eval.episodes = {config.eval.episodes} must be >= 1"),
        (config.eval.use in ("last", "best"), f"eval.use = {config.eval.use!r}; known: last, best"),
        (
            config.eval.r_rep > 0 and min(config.eval.k_f, config.eval.k_g, config.eval.k_r) >= 0,
            "the classical gains eval.k_f, eval.k_g, eval.k_r must be >= 0 and eval.r_rep > 0",
        ),
        (config.run.time_limit_minutes >= 0, f"run.time_limit_minutes = {config.run.time_limit_minutes} must be >= 0 (0 = no limit)"),
        (config.run.keep_checkpoints >= 0, f"run.keep_checkpoints = {config.run.keep_checkpoints} must be >= 0"),
        (0 <= config.run.stop_success <= 1, f"run.stop_success = {config.run.stop_success} must lie in [0, 1] (0: train to the budget)"),
        (config.run.stop_evaluations >= 1, f"run.stop_evaluations = {config.run.stop_evaluations} must be >= 1"),
        (config.run.select_episodes >= 0, f"run.select_episodes = {config.run.select_episodes} must be >= 0 (0: no policy checkpoints)"),
        (
            0 <= config.run.select_tolerance < 1,
            f"run.select_tolerance = {config.run.select_tolerance} must lie in [0, 1) (a difference of success rates)",
        ),
        (config.run.threads >= 0, f"run.threads = {config.run.threads} must be >= 0 (0 = torch's default)"),
        (
            config.logger.wandb_mode in ("offline", "online", "disabled"),
            f"logger.wandb_mode = {config.logger.wandb_mode!r}; known: offline, online, disabled",
        ),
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


def compose_dict(overrides: list[str] | tuple[str, ...] = (), config_name: str = "config") -> DictConfig:
    """The composed, untyped config of ``python train.py <overrides>`` (``config_name="evaluate"``: ``evaluate.py``'s),
    from ``conf/`` with Hydra's compose API: no Hydra app, no run directory. An unknown option is one line."""
    from hydra import compose, initialize_config_dir

    from formation.cli.store import check_command_line, register_configs

    register_configs()
    check_command_line(list(overrides))
    with initialize_config_dir(config_dir=str(Path(__file__).resolve().parents[2] / "conf"), version_base="1.3"):
        return compose(config_name, overrides=list(overrides))


def compose_config(overrides: list[str] | tuple[str, ...] = (), config_name: str = "config") -> Config:
    """The typed, validated ``Config`` that ``python train.py <overrides>`` runs (``config_name="evaluate"``:
    ``evaluate.py``'s): ``compose_dict`` checked by ``load_config``."""
    return load_config(compose_dict(overrides, config_name))


def _is_plain_value_override(override: str) -> bool:
    """``run.total_frames=4000000`` or ``seed=1``: yes; ``formation=x``, ``+a=b``, ``~a``: no."""
    key = override.split("=", 1)[0]
    return "=" in override and not key.startswith(("+", "~")) and ("." in key or key in ("seed", "device"))


def _resumed_config(cfg: DictConfig) -> tuple[DictConfig, Path, dict[str, Any]]:
    """The checkpoint's own config, with this command line's plain ``key=value`` overrides on top; says on stdout
    which checkpoint and frame the run continues from."""
    path = find_checkpoint(cfg.resume, prefer=("last.pt", "best.pt"))
    state = load_checkpoint(path)
    if "member" in state:
        member = state["member"]
        raise CheckpointError(
            f"resume={cfg.resume} is seed {member['index']} of the {member['seeds']}-seed run "
            f"{member['run']}: resume that run (resume={member['run']})"
        )
    overrides = [o for o in HydraConfig.get().overrides.task if not o.startswith("resume=")]
    bad = [o for o in overrides if not _is_plain_value_override(o)]
    if bad:
        raise ConfigError(f"a resumed run keeps its config groups; only key=value overrides can change it, not {bad}")
    merged = OmegaConf.merge(OmegaConf.create(state["config"]), OmegaConf.from_dotlist(overrides))
    counters = state.get("counters", {})
    print(
        f"resuming from {path}: frame {counters.get('frames', 0):,} (per seed), {counters.get('minutes', 0.0):.1f} training minutes so far",
        flush=True,
    )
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
            diffs = config_mismatches(
                state["config"], to_dict(config), architecture_keys(config.algo.name), to_dict(default_config(config.algo.name))
            )
            if diffs:
                raise CheckpointError(f"resume={resume}: the checkpoint was trained with another configuration:\n  " + "\n  ".join(diffs))
        if not resume:
            record_hydra(run_dir, cfg)
            (run_dir / "provenance.json").write_text(json.dumps(provenance(config.device), indent=1) + "\n")  # experiments/results.py
    except (ConfigError, CheckpointError, RunDirError, ValueError) as err:
        if owned and not resume:
            discard_if_unused(run_dir)
        if hydra_dir != run_dir:
            discard_if_unused(hydra_dir)  # what Hydra made for this command: a log file at most
        raise SystemExit(f"error: {err}") from None
    if hydra_dir != run_dir:
        discard_if_unused(hydra_dir)  # a resume works in the checkpoint's run directory
    return config, run_dir, state
