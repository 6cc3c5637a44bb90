"""A run stops when it has learned: the deployed policy held the target for several evaluations in a row.

With ``run.stop_success = s > 0`` this callback of the loop (``formation.training.callbacks``) counts, per seed,
the training evaluations in a row at which the policy the run deploys scored a success rate >= s on
the fixed evaluation scenarios and, where the paired test runs (``run.select_episodes``), >= s on
its fresh scenarios too (the deployed policy's score there: the candidate's where it replaced the kept
one, else the kept one's). Once every seed's count reaches ``run.stop_evaluations`` the run stops, as at
its frame budget: it saves ``last.pt`` (the policy that held) and says why in its last lines. The
frame budget stays the cap. A V-3 run that is at 1.00 from 158 k frames otherwise spends two thirds of
its 500 k frames re-confirming what it learned.
"""

from __future__ import annotations

from typing import Any

from formation.training.callbacks import Callback

__all__ = ["StopWhenLearned", "deployed_paired_score"]


def deployed_paired_score(metrics: dict[str, float]) -> float | None:
    """The deployed policy's success rate in this evaluation's paired test (None where none ran)."""
    if "select_kept" not in metrics:
        return None
    return metrics["select_candidate"] if metrics["select_replaced"] else metrics["select_kept"]


class StopWhenLearned(Callback):
    """Stops the run once every seed's deployed policy held ``target`` for ``evaluations`` evaluations in a row."""

    name = "stop_when_learned"

    def __init__(self, target: float, evaluations: int) -> None:
        self.target, self.evaluations = target, evaluations
        self.streaks: list[int] = []
        self.metric: str | None = "success"

    def on_setup(self, trainer) -> None:
        self.streaks = [0] * trainer.n_seeds
        self.metric = trainer.score_metric if trainer.score_is_rate else None  # a return has no target rate: the budget ends it

    def holds(self, metrics: dict[str, float]) -> bool:
        """Whether one seed's evaluation (and its paired test, where one ran) is at the target."""
        paired = deployed_paired_score(metrics)
        if self.metric is None:
            return False
        return metrics[self.metric] >= self.target and (paired is None or paired >= self.target)

    def on_evaluated(self, trainer, per_seed: list[dict[str, float]]) -> None:
        self.streaks = [streak + 1 if self.holds(m) else 0 for streak, m in zip(self.streaks, per_seed)]
        if min(self.streaks) >= self.evaluations:
            seeds = "every seed's deployed policy" if len(self.streaks) > 1 else "the deployed policy"
            trainer.request_stop(f"learned: {seeds} held success >= {self.target:g} for {self.evaluations} evaluations in a row")

    def state_dict(self) -> dict[str, Any]:
        return {"streaks": list(self.streaks)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.streaks = [int(s) for s in state["streaks"]]
