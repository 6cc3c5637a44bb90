"""Policy checkpoints after TD7 (Fujimoto et al. 2023, "For SALE"): the run deploys the policy it kept.

With ``run.select_episodes = M > 0`` this callback of the loop (``formation.training.callbacks``) keeps a policy beside the learner's deployed actor
(``algo.deploy``, the candidate). At every training evaluation both play the same M fresh scenarios,
new ones each time and never the evaluation's; the candidate replaces the kept policy of its seed
unless its success rate there is lower by more than ``run.select_tolerance``. Evaluation,
``best.pt`` / ``last.pt`` and export then use the kept policy, so a dip of the learner (README, "The
dips come at a steady rate") is not deployed, and a candidate as good as the kept one is.

TD7 compares a candidate's worst return over its own training episodes with the kept policy's
stored score; here both play the same scenarios, so the comparison is paired and the kept policy's
score is never a lucky old draw. Nothing of it touches the learner: the global RNG is forked around
it, so a run's learning trajectory is the same with and without it. Written here, not taken from a
library: TorchRL has no policy-checkpoint component.
"""

from __future__ import annotations

import copy
from typing import Any

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase

from formation.envs.native import make_env
from formation.evaluation.metrics import task_metrics
from formation.evaluation.rollout import run_episodes
from formation.training.callbacks import Callback

__all__ = ["PolicySelection", "selection_seed"]


def selection_seed(seed: int, index: int, eval_seed: int) -> int:
    """The scenario seed of assessment ``index`` of the run with ``seed``: a new one each time, never ``eval_seed``."""
    value = 1_000_003 * (seed + 1) + index
    return value + 1 if value == eval_seed else value


def per_seed_score(rollout, task, n_seeds: int, metric: str) -> torch.Tensor:
    """``(K,)`` each seed's mean of ``metric`` (the env's ``score_metric``: the success rate, or a VMAS scenario's own
    return) over its block of a seed-major rollout."""
    return task_metrics(rollout, task)[metric].reshape(n_seeds, -1).float().nanmean(-1)


class PolicySelection(Callback):
    """The kept policy of each of K seeds, and the paired test that replaces it: a ``Callback`` of the loop.

    The kept policy starts as a copy of the learner's deployed actor (a seed-stacked ``models.make_actor``
    actor for K > 1, its parameters seed-major along dim 0); a copy, so that building it draws nothing from
    the RNG. A run that resumes a checkpoint that did not select starts from the policy that run deployed.
    """

    name = "policy_selection"

    def __init__(self, episodes: int, tolerance: float) -> None:
        self.episodes, self.tolerance = episodes, tolerance
        self.kept: TensorDictModuleBase | None = None
        self.assessments = 0

    def on_setup(self, trainer) -> None:
        cfg = trainer.cfg
        self.n_seeds, self.seed, self.eval_seed = cfg.run.seeds, cfg.seed, cfg.run.eval_seed
        self.env = make_env(cfg, num_envs=self.n_seeds * self.episodes, seed=cfg.run.eval_seed, device=trainer.device, replicas=self.n_seeds)
        self.kept = copy.deepcopy(trainer.algorithm.actor).requires_grad_(False)

    def on_resume(self, trainer, checkpoint: dict[str, Any]) -> None:
        saved = checkpoint.get("callbacks", {}).get(self.name)
        self.load_state_dict(saved if saved is not None else {"actor": checkpoint["actor"], "assessments": 0})

    def on_evaluation(self, trainer) -> dict[str, torch.Tensor]:
        """The paired test of the learner's deployed actor against the kept one: ``select_*`` per seed."""
        return {f"select_{name}": value for name, value in self.assess(trainer.algorithm.actor).items()}

    def deployed(self, actor: TensorDictModuleBase) -> TensorDictModuleBase:
        return self.kept

    def scores(self, actor: TensorDictModuleBase, seed: int) -> torch.Tensor:
        """``(K,)`` each seed's score of ``actor`` on the scenarios of ``seed``."""
        return per_seed_score(run_episodes(self.env, actor, seed=seed), self.env.task, self.n_seeds, self.env.score_metric)

    def assess(self, candidate: TensorDictModuleBase) -> dict[str, torch.Tensor]:
        """Both policies on this assessment's scenarios; each seed's kept policy becomes the candidate's
        unless the candidate scores lower by more than the tolerance. Returns ``(K,)`` tensors: ``candidate``
        and ``kept`` (the scores, the kept one's before any replacement) and ``replaced`` (1.0 / 0.0)."""
        seed = selection_seed(self.seed, self.assessments, self.eval_seed)
        self.assessments += 1
        with torch.random.fork_rng(devices=[self.env.device] if self.env.device.type == "cuda" else []):
            new, old = self.scores(candidate, seed), self.scores(self.kept, seed)
        replaced = new >= old - self.tolerance
        self.replace(candidate, replaced)
        return {"candidate": new, "kept": old, "replaced": replaced.float()}

    @torch.no_grad()
    def replace(self, candidate: TensorDictModuleBase, replaced: torch.Tensor) -> None:
        """Copy the candidate's parameters into the kept policy for the seeds where ``replaced`` ``(K,)`` is true."""
        kept, new = TensorDict.from_module(self.kept), TensorDict.from_module(candidate)
        if self.n_seeds == 1:
            if replaced.item():
                kept.data.update_(new.data)
            return
        for key, value in kept.items(True, True):
            fresh = new.get(key)
            # seed-major parameters; the action bounds (N, 2), equal in both, may pass here when N = K: no harm
            if value.dim() and value.shape[0] == self.n_seeds:
                mask = replaced.to(value.device).reshape(-1, *([1] * (value.dim() - 1)))
                value.data.copy_(torch.where(mask, fresh.data, value.data))

    def state_dict(self) -> dict[str, Any]:
        return {"actor": self.kept.state_dict(), "assessments": self.assessments}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.kept.load_state_dict(state["actor"])
        self.assessments = int(state["assessments"])
