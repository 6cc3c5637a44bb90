"""The switches removed from the schema, each at the value that left behaviour as it is, the keys moved to another
group, and what a checkpoint that saved one becomes (``docs/notes/removed-switches.md``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

from formation.config.schema import ConfigError

__all__ = ["INERT", "Removed", "REMOVED_KEYS", "Moved", "MOVED_KEYS", "in_current_keys"]

#: the neutral value of a switch that only set another removed switch: inert without it, it loads at any value
INERT = "<inert>"


@dataclass(frozen=True)
class Removed:
    """A removed key: ``neutral`` is the value that leaves behaviour as it is now (:data:`INERT`: any), ``commit`` the
    last commit whose tree had it, ``algo`` the one algorithm whose schema had it (None: a group every config has)."""

    neutral: Any
    commit: str
    algo: Optional[str] = None


_FIRST, _SECOND = "7ff5df1", "a62d051"  # issue 36's clean-up; issue 46's prune
#: switches that no preset or default used, removed with their code. A checkpoint that saved one at its neutral value
#: loads as before; one that set it otherwise stops with a line naming it and the commit to run.
REMOVED_KEYS: dict[str, Removed] = {
    "reward.margin": Removed(0.0, _FIRST),
    "reward.slot_bonus_depth": Removed(0.0, _FIRST),
    "reward.slot_bonus_radius": Removed(0.0, _FIRST),
    "reward.slot_bonus_narrow_to": Removed(0.0, _FIRST),
    "reward.slot_bonus_narrow_at": Removed(INERT, _FIRST),
    "model.slot_gain": Removed(0.0, _FIRST),
    "algo.deploy_polyak": Removed(INERT, _FIRST),
    "algo.lr_anneal_frames": Removed(0, _FIRST),
    "algo.lr_end_fraction": Removed(INERT, _FIRST),
    "algo.memmap": Removed(False, _FIRST),
    "algo.bf16": Removed(False, _FIRST),
    "env.swap_prob": Removed(0.0, _FIRST),
    "env.observe_goal": Removed(True, _FIRST),
    "formation.size_power": Removed(0.0, _FIRST),
    "run.dip_checkpoint_ratio": Removed(0.0, _FIRST),
    "run.minutes_per_agent": Removed(INERT, "6b318a7"),  # a run saved the time limit it made of it (the frame budget replaced it)
    "model.activation": Removed("relu", _SECOND),
    "model.critic_norm": Removed(False, _SECOND),
    "algo.critic": Removed("local", _SECOND, algo="td3"),
    "algo.loss_function": Removed("l2", _SECOND, algo="td3"),
    "algo.max_grad_norm": Removed(None, _SECOND, algo="td3"),
    "env.start_grid": Removed(0, _SECOND),
    "formation.edges": Removed(None, _SECOND),
    "reward.near_spares_held": Removed(False, "982b648"),  # a probe of issue 45 (docs/notes/crowds.md)
}


@dataclass(frozen=True)
class Moved:
    """A key that moved to the group it shapes: ``to`` its dotted name now, ``commit`` the last commit whose tree had the old."""

    to: str
    commit: str


#: keys that moved, same meaning and value: a checkpoint's saved value moves with them, a command line is told the new name
MOVED_KEYS: dict[str, Moved] = {
    "reward.d_wp": Moved("env.d_wp", "d06d67f"),  # the task's tolerance: success, the rings, the VMAS ring drawn
    "reward.d_safe": Moved("env.d_safe", "d06d67f"),  # the collision distance: starts, contacts, VMAS's disc size
}
#: values removed from a key that stays: ``(key, value) -> commit``
REMOVED_VALUES: dict[tuple[str, str], str] = {
    ("algo.deploy", "average"): _FIRST,
    ("env.observation", "relative"): _SECOND,
}


def _refuse(dotted: str, value: Any, commit: str) -> None:
    raise ConfigError(
        f"{dotted} = {value!r}: this switch was removed after commit {commit} (docs/notes/removed-switches.md); "
        "run that commit to use this checkpoint"
    )


def in_current_keys(plain: dict[str, Any]) -> dict[str, Any]:
    """A checkpoint's saved config in the schema's keys of now: the :data:`MOVED_KEYS` it holds under their new names,
    without the :data:`REMOVED_KEYS` it holds at their neutral values; one held at another value, or a
    :data:`REMOVED_VALUES` value, is an error that names it."""
    plain = {group: _copy(node) for group, node in plain.items()}
    for old, moved in MOVED_KEYS.items():
        (group, key), (new_group, new_key) = old.split("."), moved.to.split(".")
        if isinstance(plain.get(group), dict) and key in plain[group]:
            value = plain[group].pop(key)
            if isinstance(plain.setdefault(new_group, {}), dict):
                plain[new_group].setdefault(new_key, value)
    algo = plain.get("algo")
    algo_name = algo.get("name", "td3") if isinstance(algo, dict) else None
    for dotted, removed in REMOVED_KEYS.items():
        *path, key = dotted.split(".")
        node = plain
        for part in path:
            node = node.get(part) if isinstance(node, dict) else None
        if not isinstance(node, dict) or key not in node or (removed.algo is not None and removed.algo != algo_name):
            continue
        value = node.pop(key)
        if removed.neutral != INERT and value != removed.neutral:
            _refuse(dotted, value, removed.commit)
    for (dotted, value), commit in REMOVED_VALUES.items():
        group, key = dotted.split(".")
        if isinstance(plain.get(group), dict) and plain[group].get(key) == value:
            _refuse(dotted, value, commit)
    return plain


def _copy(node: Any) -> Any:
    return {key: _copy(value) for key, value in node.items()} if isinstance(node, dict) else node
