"""The seam between the training loop and an algorithm.

The loop (``formation.trainer.Trainer``) owns collection, evaluation, checkpoints, logging,
signals and the time limit; an ``Algorithm`` owns its networks, loss, optimizers, replay or
rollout storage, update schedule and their state. Adding one means a schema in
``formation.config.ALGORITHM_SCHEMAS``, a subclass here in its own file, one line in
``formation.algorithms.ALGORITHMS`` and a ``conf/algo/<name>.yaml``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from formation.config import Config, ConfigError
from formation.env import FormationEnv

__all__ = ["Algorithm", "require"]


def require(checks: list[tuple[bool, str]]) -> None:
    """Raise ``ConfigError`` with the message of the first ``(ok, message)`` that is not ok."""
    for ok, message in checks:
        if not ok:
            raise ConfigError(message)


class Algorithm(ABC):
    """What the loop calls, once per collected batch: ``learn``; around it ``policy`` (what the
    collector runs, exploration included), ``actor`` (the deterministic policy that is evaluated,
    saved and deployed), ``log_values``, ``state_dict`` / ``load_state_dict``."""

    #: config keys (dotted prefixes) besides ``formation.task.TASK_KEYS`` that the saved networks
    #: depend on: a resume or an evaluation must agree on them
    checkpoint_keys: tuple[str, ...] = ("model",)

    def __init__(self, config: Config, env: FormationEnv, frames_per_batch: int, device: torch.device, run_dir: Path) -> None:
        self.config, self.env, self.device = config, env, device
        self.frames_per_batch, self.run_dir = frames_per_batch, Path(run_dir)

    @staticmethod
    def steps_per_batch(config: Config) -> int:
        """Batched env steps per collected batch (``run.steps_per_batch``; on-policy methods: their rollout length)."""
        return config.run.steps_per_batch

    @staticmethod
    def validate(config: Config) -> None:
        """Raise ``ConfigError`` for ``config.algo`` values that the types cannot reject."""

    @property
    @abstractmethod
    def policy(self) -> TensorDictModuleBase:
        """The collector's policy (exploration included)."""

    @property
    @abstractmethod
    def actor(self) -> TensorDictModuleBase:
        """The deterministic policy: ``("agents", "observation")`` -> ``("agents", "action")``."""

    def member_actor(self, k: int) -> TensorDictModuleBase:
        """Seed ``k``'s deterministic policy as the plain one-seed actor (``run.seeds > 1``)."""
        if self.config.run.seeds == 1:
            return self.actor
        raise NotImplementedError(f"{type(self).__name__} does not train several seeds at once (run.seeds = 1)")

    def collector_kwargs(self, frames_done: int) -> dict[str, Any]:
        """Extra ``torchrl.collectors.Collector`` arguments (e.g. random warm-up frames)."""
        return {}

    @abstractmethod
    def learn(self, batch: TensorDictBase, frames: int) -> dict[str, list[float]]:
        """Consume one collected batch ``(E, T)`` (``frames`` collected so far, it included): store it,
        run the updates that are due; returns each loss's values in this phase."""

    def log_values(self) -> dict[str, float]:
        """Scalars worth logging after each batch (noise level, learning rate, update count)."""
        return {}

    @abstractmethod
    def state_dict(self, with_buffer: bool = False) -> dict[str, Any]:
        """Tensors and plain values only: a checkpoint is loaded with ``weights_only=True``."""

    @abstractmethod
    def load_state_dict(self, state: dict[str, Any]) -> None: ...
