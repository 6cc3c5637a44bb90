"""Training algorithms behind one interface (``base.Algorithm``), chosen by ``algo.name``."""

from formation.algorithms.base import Algorithm
from formation.algorithms.ppo import PPO
from formation.algorithms.td3 import TD3
from formation.config.schema import ConfigError
from formation.task import ANY_TEAM_KEYS, TASK_KEYS

__all__ = ["Algorithm", "ALGORITHMS", "algorithm_class", "architecture_keys"]

# algo.name -> class, the one registry: its schema is the class's config_class (formation.cli.store)
ALGORITHMS: dict[str, type[Algorithm]] = {"td3": TD3, "mappo": PPO, "ippo": PPO}


def algorithm_class(name: str) -> type[Algorithm]:
    if name not in ALGORITHMS:
        raise ConfigError(f"algo.name = {name!r}; known: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]


def architecture_keys(algo_name: str, any_team: bool = False) -> tuple[str, ...]:
    """Config keys (dotted prefixes) a checkpoint's networks and their meaning depend on: a resume or
    an evaluation must agree on them. ``any_team``: a policy of ``env.observation: slot`` evaluated on
    another formation or agent count (a resume keeps its team: the replay buffer holds its N)."""
    return ("algo.name", *(ANY_TEAM_KEYS if any_team else TASK_KEYS), *algorithm_class(algo_name).checkpoint_keys)
