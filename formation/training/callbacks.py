"""The seam for training-time behaviour, after BenchMARL's ``experiment/callback.py``.

A ``Callback`` is handed the ``Trainer`` at each hook and keeps its own state in the run's checkpoints
(``state["callbacks"][name]``), so the loop does not grow a branch per experiment and no component
reaches into another's internals. The loop calls, in order:

* ``on_setup(trainer)``: once, after the algorithm and the envs exist;
* ``on_resume(trainer, checkpoint)``: when continuing a checkpoint, after ``on_setup``;
* ``on_batch(trainer, batch, logs)``: after each collected batch has been learnt from; may add to ``logs``;
* ``on_evaluation(trainer)``: before each training evaluation; returns per-seed metrics ``(K,)`` logged as
  ``eval/<name>`` beside the evaluation's own;
* ``on_evaluated(trainer, per_seed)``: after it, with each seed's metrics (``trainer.request_stop(reason)`` ends the run);
* ``deployed(actor)``: the policy the run evaluates, saves and exports, given the one it would otherwise;
* ``state_dict()`` / ``load_state_dict(state)``: tensors and plain values only (``weights_only`` loads).

``formation.training.selection.PolicySelection`` (TD7's policy checkpoints, ``run.select_episodes``) and
``formation.training.stopping.StopWhenLearned`` (``run.stop_success``) are two.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

__all__ = ["Callback"]

Trainer = Any  # formation.training.trainer.Trainer, which imports this module: the hooks' first argument


class Callback:
    """Does nothing at every hook; subclasses override the hooks they need. ``name`` keys its checkpoint state."""

    name: str = "callback"

    def on_resume(self, trainer: Trainer, checkpoint: dict[str, Any]) -> None:
        """Continue from ``checkpoint`` (the run's whole state): by default, this callback's own saved state."""
        saved = checkpoint.get("callbacks", {}).get(self.name)
        if saved is not None:
            self.load_state_dict(saved)

    def on_setup(self, trainer: Trainer) -> None:
        """Once, before the first batch."""

    def on_batch(self, trainer: Trainer, batch: TensorDictBase, logs: dict[str, float]) -> None:
        """After each collected batch ``(K * E, T)`` has been learnt from."""

    def on_evaluation(self, trainer: Trainer) -> dict[str, torch.Tensor]:
        """Before each training evaluation: per-seed ``(K,)`` metrics to log beside it."""
        return {}

    def on_evaluated(self, trainer: Trainer, per_seed: list[dict[str, float]]) -> None:
        """After each training evaluation: each seed's metrics (``select_*`` included), in seed order."""

    def deployed(self, actor: TensorDictModuleBase) -> TensorDictModuleBase:
        """The policy the run deploys, given ``actor``, the one it would deploy without this callback."""
        return actor

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        pass
