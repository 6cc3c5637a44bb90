"""The seam between the training loop and an algorithm.

The loop (``formation.training.trainer.Trainer``) owns collection, evaluation, checkpoints, logging,
signals and the time limit; an ``Algorithm`` owns its networks, loss, optimizers, replay or
rollout storage, update schedule and their state. Adding one means a file of its own in this folder with
its schema (a dataclass of ``formation.config.schema.AlgoConfig``) beside its subclass of ``Algorithm`` (which names
the schema as ``config_class``), one line in ``formation.algorithms.ALGORITHMS`` and a ``conf/algo/<name>.yaml``
that starts from ``/schema/algo_<name>`` and sets every key of the schema to its default.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from formation.algorithms.networks import member_actor
from formation.algorithms.seeds import SeedStack
from formation.config.schema import AlgoConfig, Config
from formation.envs.native import FormationEnv

__all__ = ["Algorithm"]


class Algorithm(ABC):
    """What the loop calls, once per collected batch: ``learn``; around it ``policy`` (what the
    collector runs, exploration included), ``actor`` (the deterministic policy that is evaluated,
    saved and deployed), ``log_values``, ``state_dict`` / ``load_state_dict``."""

    #: the schema of ``config.algo`` (a dataclass of ``formation.config.schema.AlgoConfig``), beside the class in its file
    config_class: type = AlgoConfig
    #: config keys (dotted prefixes) besides ``formation.task.TASK_KEYS`` that the saved networks
    #: depend on: a resume or an evaluation must agree on them
    checkpoint_keys: tuple[str, ...] = ("model",)

    def __init__(self, config: Config, env: FormationEnv, frames_per_batch: int, device: torch.device) -> None:
        self.config, self.env, self.device = config, env, device
        self.frames_per_batch = frames_per_batch
        #: the run's K stacked seeds: their batches' layout, their per-seed draws and clipping
        self.seeds = SeedStack(config.run.seeds, device)
        self.n_seeds = self.seeds.n_seeds

    @staticmethod
    def steps_per_batch(config: Config) -> int:
        """Batched env steps per collected batch (``run.steps_per_batch``; on-policy methods: their rollout length)."""
        return config.run.steps_per_batch

    @staticmethod  # noqa: B027 (an optional hook: most algorithms have nothing to check)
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

    def member_actor(self, k: int, actor: TensorDictModuleBase | None = None) -> TensorDictModuleBase:
        """Seed ``k``'s deterministic policy (of ``actor``, a module like ``self.actor``; default ``self.actor``)
        as the plain one-seed actor; for ``run.seeds > 1``, it must be a seed-stacked ``models.make_actor`` actor."""
        actor = self.actor if actor is None else actor
        if self.config.run.seeds == 1:
            return actor
        env = self.env
        return member_actor(actor, k, env.n_agents, env.obs_dim, env.full_action_spec_unbatched["agents", "action"], self.config.model, self.device)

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
        """Tensors and plain values only: a checkpoint is loaded with ``weights_only=True``. ``actor``: the learner's
        own actor (the trainer saves the deployed policy beside it, as the checkpoint's ``actor``)."""

    @abstractmethod
    def load_state_dict(self, state: dict[str, Any]) -> None: ...
