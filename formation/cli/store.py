"""The schemas registered with Hydra, and configs typed by them.

``formation.config.schema`` holds the groups' dataclasses; each algorithm's schema lives beside its class
(``formation.algorithms.ALGORITHMS[name].config_class``), the one registry of algorithms. This module joins
them: :func:`register_configs` stores the root schema (which ``conf/config.yaml`` starts from) and each
algorithm's (which its ``conf/algo/<name>.yaml`` starts from) in Hydra's ConfigStore; :func:`as_config`
types a Hydra config or a checkpoint's saved one.
"""

from __future__ import annotations

from pathlib import Path

from hydra.core.config_store import ConfigStore

from formation.algorithms import ALGORITHMS
from formation.config.removed import MOVED_KEYS, REMOVED_KEYS, in_current_keys
from formation.config.schema import AlgoConfig, Config, ConfigError

__all__ = [
    "register_configs",
    "as_config",
    "default_config",
    "algorithm_schema",
    "check_command_line",
    "in_current_keys",
    "REMOVED_KEYS",
    "MOVED_KEYS",
]

CONF = Path(__file__).resolve().parents[2] / "conf"


def algorithm_schema(name: str) -> type[AlgoConfig]:
    """The schema of algorithm ``name`` (``algo.name``)."""
    if name not in ALGORITHMS:
        raise ConfigError(f"algo.name = {name!r}; known: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name].config_class


def register_configs() -> None:
    """Register the schemas with Hydra's ConfigStore (idempotent)."""
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=Config)  # the root schema types every group below it
    # each algorithm's schema, for its conf/algo/<name>.yaml to start from (`/schema/algo_<name>@_here_`);
    # outside the `algo` group, so that Hydra's list of algo options shows only the YAML files
    for name in ALGORITHMS:
        cs.store(group="schema", name=f"algo_{name}", node=algorithm_schema(name))


def as_config(cfg) -> Config:
    """A ``Config`` dataclass from a Hydra ``DictConfig`` or a plain dict (a checkpoint's saved
    config), or a ``Config``, returned as is. The ``algo`` node is typed by the schema its ``name``
    picks. Unknown keys and wrongly typed values raise here, naming the key.
    """
    from omegaconf import DictConfig, OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    if isinstance(cfg, Config):
        return cfg
    if not isinstance(cfg, (DictConfig, dict)):
        raise TypeError(f"expected a Config, DictConfig or dict, got {type(cfg).__name__}")
    # as plain containers: a key Hydra's `+key=value` added to a typed node is then checked like any other
    plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else in_current_keys(cfg)
    algo = plain.get("algo") or {}
    schema = algorithm_schema(algo.get("name", AlgoConfig.name))
    try:
        root = OmegaConf.merge(OmegaConf.structured(Config), {"algo": OmegaConf.structured(schema)})
        return OmegaConf.to_object(OmegaConf.merge(root, plain))
    except OmegaConfBaseException as err:
        key = getattr(err, "full_key", None)
        raise ConfigError(f"{key}: {str(err).splitlines()[0]}" if key else str(err).splitlines()[0]) from None


def default_config(algo: str = AlgoConfig.name) -> Config:
    """Every key at its schema default, with the schema of algorithm ``algo``."""
    return as_config({"algo": {"name": algo}})


def check_command_line(argv: list[str], conf: Path = CONF) -> None:
    """Stop with one line when the command line ``argv`` chooses an option that a config group lacks
    (``formation=hexagon``): Hydra would print its search path over a dozen lines. Sweeps (``formation=v,x``) are
    checked option by option; ``experiment=null`` is no option but allowed. A key that moved to another group
    (``reward.d_safe=0.8``) is told its new name."""
    for arg in argv:
        key, sep, value = arg.partition("=")
        bare = key.lstrip("+")
        if bare in MOVED_KEYS:
            moved = MOVED_KEYS[bare]
            raise SystemExit(f"error: {bare} is now {moved.to} (it moved after commit {moved.commit}): {moved.to}={value}")
        group = conf / bare
        if not sep or key.startswith("~") or "/" in key or key.startswith("hydra") or not group.is_dir():
            continue
        known = sorted(p.stem for p in group.glob("*.yaml"))
        bad = [v for v in value.split(",") if v not in known and v != "null"]
        if bad:
            raise SystemExit(f"error: {bare}={bad[0]}: conf/{group.name}/ has no such option; known: {', '.join(known)}")
