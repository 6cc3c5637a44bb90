"""Policy checkpoints after TD7 (Fujimoto et al. 2023, "For SALE"): the run deploys the policy it kept.

With ``run.select_episodes = M > 0`` the loop keeps a policy beside the learner's deployed actor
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

from formation.config import Config
from formation.env import make_env
from formation.evaluation import run_episodes
from formation.metrics import task_metrics

__all__ = ["PolicySelector", "selection_seed"]


def selection_seed(seed: int, index: int, eval_seed: int) -> int:
    """The scenario seed of assessment ``index`` of the run with ``seed``: a new one each time, never ``eval_seed``."""
    value = 1_000_003 * (seed + 1) + index
    return value + 1 if value == eval_seed else value


def per_seed_score(rollout, task, n_seeds: int) -> torch.Tensor:
    """``(K,)`` each seed's success rate over its block of a seed-major rollout (a scenario of VMAS's own,
    without a success metric: the mean episode return)."""
    metrics = task_metrics(rollout, task)
    values = metrics["success"] if "success" in metrics else metrics["episode_return"]
    return values.reshape(n_seeds, -1).float().nanmean(-1)


class PolicySelector:
    """The kept policy of each of K seeds, and the paired test that replaces it.

    The kept policy starts as a copy of ``candidate`` (a seed-stacked ``models.make_actor`` actor for K > 1,
    its parameters seed-major along dim 0); a copy, so that building it draws nothing from the RNG.
    """

    def __init__(self, cfg: Config, candidate: TensorDictModuleBase, device: torch.device) -> None:
        self.cfg, self.n_seeds = cfg, cfg.run.seeds
        self.tolerance = cfg.run.select_tolerance
        self.env = make_env(cfg, num_envs=self.n_seeds * cfg.run.select_episodes, seed=cfg.run.eval_seed, device=device,
                            replicas=self.n_seeds)
        self.kept = copy.deepcopy(candidate).requires_grad_(False)
        self.assessments = 0

    @property
    def actor(self) -> TensorDictModuleBase:
        return self.kept

    def scores(self, actor: TensorDictModuleBase, seed: int) -> torch.Tensor:
        """``(K,)`` each seed's score of ``actor`` on the scenarios of ``seed``."""
        return per_seed_score(run_episodes(self.env, actor, seed=seed), self.env.task, self.n_seeds)

    def assess(self, candidate: TensorDictModuleBase) -> dict[str, torch.Tensor]:
        """Both policies on this assessment's scenarios; each seed's kept policy becomes the candidate's
        unless the candidate scores lower by more than the tolerance. Returns ``(K,)`` tensors: ``candidate``
        and ``kept`` (the scores, the kept one's before any replacement) and ``replaced`` (1.0 / 0.0)."""
        seed = selection_seed(self.cfg.seed, self.assessments, self.cfg.run.eval_seed)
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
