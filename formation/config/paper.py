"""The paper's values where the schema's defaults (what ``python train.py`` runs) are the recipe's.

The schema's defaults are the one set of defaults: ``python train.py`` with nothing on the line runs them
(``tests/test_config.py``). The paper's task, reward and TD3 constants (section 4.1, eq. 4-7, Table 1) are a named
override of them, ``env=paper reward=paper algo=td3``, whose YAML files set exactly the keys below
(``tests/test_config.py`` holds the two equal). Python callers build the paper's task with :func:`paper_env` and
:func:`paper_reward`.

The same values fill a saved config's gaps. A checkpoint holds every key the schema had when it was written; a key
below that it lacks came later, and the run ran at the key's paper value: the behaviour before the key existed, and
the schema's default until the defaults became the recipe's (:func:`with_keys_it_lacks`).
"""

from __future__ import annotations

import copy
from typing import Any

from formation.config.schema import EnvConfig, RewardConfig

__all__ = ["PAPER", "paper_env", "paper_reward", "with_keys_it_lacks"]

#: group -> {key: the paper's value}, for each key where the schema's default is another; ``algo`` applies to TD3
PAPER: dict[str, dict[str, Any]] = {
    "env": {
        "num_envs": 64,
        "max_steps": 100,
        "observation": "paper",
        "observed_neighbours": 0,
        "slot_assignment": "fixed",
        "goal_clip": 0.0,
        "neighbour_radius": 0.0,
        "agent_frame": "world",
        "reassign_on_failure": False,
    },
    "reward": {
        "name": "paper",
        "r_goal": 10.0,
        "c_f": -0.1,
        "c_g": -0.1,
        "goal_bonus": "ring",
        "termination": "ring",
        "c_slot": 0.0,
        "slot_bonus": 0.0,
        "slot_frame": "fit",
        "c_near": 0.0,
    },
    "algo": {
        "lr_actor": 1.0e-4,
        "batch_size": 1000,
        "exploration_noise": 0.1,
        "exploration_noise_end": 0.1,
        "exploration_anneal_frames": 0,
        "deploy": "online",
        "updates_per_step": 1.0,
        "warmup_frames": 5000,
        "reward_scale": 1.0,
        "matmul_precision": "highest",  # float32, as every run before the key (null takes medium at its 1,002 rows)
    },
}
_PAPER_ALGORITHM = "td3"  # the algorithm whose schema PAPER["algo"] overrides


def _typed(schema: type, values: dict[str, Any]):
    """``schema`` with ``values`` over its defaults, typed and checked by OmegaConf (``"paper"`` becomes its enum)."""
    from omegaconf import OmegaConf

    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(schema), values))


def paper_env(**overrides: Any) -> EnvConfig:
    """The paper's task (``env=paper``): absolute positions observed, agent i flies slot i, world axes, 100 steps."""
    return _typed(EnvConfig, {**PAPER["env"], **overrides})


def paper_reward(**overrides: Any) -> RewardConfig:
    """The paper's reward (``reward=paper``): eq. 4-7 with Table 1's constants and its end of episode."""
    return _typed(RewardConfig, {**PAPER["reward"], **overrides})


def with_keys_it_lacks(saved: dict[str, Any]) -> dict[str, Any]:
    """A checkpoint's saved config with each :data:`PAPER` key it lacks at the paper's value: what the run ran with,
    since the key came after it. A key it holds keeps its value; keys outside :data:`PAPER` are left to the schema."""
    out = copy.deepcopy(saved)
    algo = out.get("algo") if isinstance(out.get("algo"), dict) else {}
    for group, values in PAPER.items():
        if group == "algo" and algo.get("name", _PAPER_ALGORITHM) != _PAPER_ALGORITHM:
            continue
        node = out.setdefault(group, {})
        if isinstance(node, dict):
            for key, value in values.items():
                node.setdefault(key, value)
    return out
