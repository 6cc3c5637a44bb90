"""The switches removed from the schema, each at the value that left behaviour as it is, and what a checkpoint that saved
one becomes (``docs/notes/removed-switches.md``)."""

from __future__ import annotations

from typing import Any

from formation.config.schema import ConfigError

__all__ = ["REMOVED_IN", "REMOVED_KEYS", "without_removed_keys"]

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
