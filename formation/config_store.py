"""The schemas registered with Hydra, and configs typed by them.

``formation.config`` holds the groups' dataclasses; each algorithm's schema lives beside its class
(``formation.algorithms.ALGORITHMS[name].config_class``), the one registry of algorithms. This module joins
them: :func:`register_configs` stores the root schema (which ``conf/config.yaml`` starts from) and each
algorithm's (which its ``conf/algo/<name>.yaml`` starts from) in Hydra's ConfigStore; :func:`as_config`
types a Hydra config or a checkpoint's saved one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore

from formation.algorithms import ALGORITHMS
from formation.config import AlgoConfig, Config, ConfigError

__all__ = [
    "register_configs",
    "as_config",
    "default_config",
    "algorithm_schema",
    "refuse_unknown_choices",
    "without_removed_keys",
    "REMOVED_KEYS",
    "REMOVED_IN",
]

CONF = Path(__file__).resolve().parents[1] / "conf"

#: the commit whose tree last had the switches of :data:`REMOVED_KEYS` (docs/notes/removed-switches.md)
REMOVED_IN = "7ff5df1"
#: switches that no preset or default used, removed with their code: the value that left behaviour as it is now
#: (None: a setting of another removed switch, inert without it). A checkpoint that saved one at that value loads
#: as before; one that set it otherwise needs ``REMOVED_IN``.
REMOVED_KEYS: dict[str, Any] = {
    "reward.margin": 0.0,
    "reward.slot_bonus_depth": 0.0,
    "reward.slot_bonus_radius": 0.0,
    "reward.slot_bonus_narrow_to": 0.0,
    "reward.slot_bonus_narrow_at": None,
    "model.slot_gain": 0.0,
    "algo.deploy_polyak": None,
    "algo.lr_anneal_frames": 0,
    "algo.lr_end_fraction": None,
    "algo.memmap": False,
    "algo.bf16": False,
    "env.swap_prob": 0.0,
    "env.observe_goal": True,
    "formation.size_power": 0.0,
    "run.dip_checkpoint_ratio": 0.0,
    "run.minutes_per_agent": None,  # after 6b318a7: a run saved the time limit it made of it (the frame budget replaced it)
}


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


def without_removed_keys(plain: dict[str, Any]) -> dict[str, Any]:
    """A checkpoint's saved config without the :data:`REMOVED_KEYS` it holds at their neutral values; one held
    at another value is an error that names it."""
    plain = {group: dict(node) if isinstance(node, dict) else node for group, node in plain.items()}
    for dotted, neutral in REMOVED_KEYS.items():
        group, key = dotted.split(".")
        node = plain.get(group)
        if isinstance(node, dict) and key in node:
            value = node.pop(key)
            if neutral is not None and value != neutral:
                raise ConfigError(
                    f"{dotted} = {value!r}: this switch was removed after commit {REMOVED_IN} "
                    f"(docs/notes/removed-switches.md); run that commit to use this checkpoint"
                )
    if isinstance(plain.get("algo"), dict) and plain["algo"].get("deploy") == "average":
        raise ConfigError(f"algo.deploy = 'average': removed after commit {REMOVED_IN} (docs/notes/removed-switches.md)")
    return plain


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
    plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else without_removed_keys(cfg)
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


def refuse_unknown_choices(argv: list[str], conf: Path = CONF) -> None:
    """Stop with one line when the command line ``argv`` chooses an option that a config group lacks
    (``formation=hexagon``): Hydra would print its search path over a dozen lines. Sweeps (``formation=v,x``) are
    checked option by option; ``experiment=null`` is no option but allowed."""
    for arg in argv:
        key, sep, value = arg.partition("=")
        group = conf / key.lstrip("+")
        if not sep or key.startswith("~") or "/" in key or key.startswith("hydra") or not group.is_dir():
            continue
        known = sorted(p.stem for p in group.glob("*.yaml"))
        bad = [v for v in value.split(",") if v not in known and v != "null"]
        if bad:
            raise SystemExit(f"error: {key.lstrip('+')}={bad[0]}: conf/{group.name}/ has no such option; known: {', '.join(known)}")
