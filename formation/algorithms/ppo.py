"""MAPPO and IPPO (``algo=mappo``, ``algo=ippo``) composed from TorchRL parts, as TorchRL's
``sota-implementations/multiagent/mappo_ippo.py`` does.

One policy shared by all agents: the shared MLP of ``models.make_actor`` gives the location of a
``TanhNormal`` in [-v_max, v_max], with a learned state-independent scale
(``AddStateIndependentNormalScale``), inside TorchRL's ``ProbabilisticActor``. Its deterministic
action, ``v_max * tanh(loc)``, is exactly ``make_actor``'s ``TanhModule`` output, so the actor that
is evaluated, saved and exported is ``make_actor``'s, sharing that MLP: a PPO checkpoint loads
wherever a TD3 one does. The value is a ``MultiAgentMLP`` (``models.make_mlp``): centralized (MAPPO: every agent's
observation in, one value per agent out, per-agent networks since rewards are per agent) or
local (IPPO: one network on the agent's own observation). ``ClipPPOLoss`` with GAE; each collected
batch ``(E, T)`` is used for ``epochs`` passes of minibatches drawn without replacement.

``run.seeds = K > 1`` stacks K independent runs as TD3 does (``formation.algorithms.td3``):
seed-stacked policy, scale and value (``models.SeedStackedMLP``, per-agent networks for the
centralized value), GAE over the seed-major batch ``(K * E, T)``, minibatches drawn per seed from
its own rows, the advantage normalised per seed, the loss times K, gradients clipped per seed, one
Adam over the stacked parameters.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any, Optional

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from tensordict.nn.distributions import AddStateIndependentNormalScale
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers import SamplerWithoutReplacement
from torchrl.envs.transforms import DoneTransform
from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from formation.algorithms.base import Algorithm
from formation.algorithms.networks import make_actor, make_mlp
from formation.config.schema import AlgoConfig, Config, CriticKind, require
from formation.envs.native import FormationEnv

__all__ = ["PPO", "PPOConfig"]

# ClipPPOLoss warns when the advantage has dimensions beyond the batch's (here the agents): normalising over
# the agents too is what is meant (one policy shared by all of them); silenced where the loss runs
_ADVANTAGE_OVER_AGENTS = "You requested advantage normalization"

LOG_PROB_KEY = ("agents", "action_log_prob")
# what ClipPPOLoss reads from a minibatch once the advantage and value target are in it
MINIBATCH_KEYS = (("agents", "observation"), ("agents", "action"), LOG_PROB_KEY, ("agents", "advantage"), ("agents", "value_target"))


class SeedStackedNormalScale(torch.nn.Module):
    """``AddStateIndependentNormalScale`` (exp mapping) with one learned log-scale per seed:
    ``loc`` ``(K * B, ..., 2)`` seed-major -> ``(loc, scale)``, seed k's rows scaled by
    ``exp(state_independent_scale[k])``. Written by hand: TensorDict's module holds one scale."""

    def __init__(self, n_seeds: int, size: int, init_value: float, device=None) -> None:
        super().__init__()
        self.n_seeds = n_seeds
        self.state_independent_scale = torch.nn.Parameter(torch.full((n_seeds, size), float(init_value), device=device))

    def forward(self, loc: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        scale = self.state_independent_scale.exp().clamp_min(1e-4)  # the library's lower bound
        blocks = loc.reshape(self.n_seeds, -1, loc.shape[-1])
        return loc, scale.unsqueeze(1).expand_as(blocks).reshape(loc.shape)


@dataclass
class PPOConfig(AlgoConfig):
    """The schema of :class:`PPO` (MAPPO / IPPO); ``conf/algo/mappo.yaml`` holds its defaults and comments every key."""

    name: str = "mappo"  # algo=mappo (centralized value) or algo=ippo (local value)
    critic: CriticKind = CriticKind.centralized  # centralized: MAPPO | local: IPPO
    gamma: float = 0.99
    gae_lambda: float = 0.95
    lr: float = 3.0e-4
    rollout_steps: int = 50  # batched env steps per collected batch (replaces run.steps_per_batch)
    epochs: int = 10  # passes over each batch
    minibatch_size: int = 4096  # agent transitions per gradient step
    clip_epsilon: float = 0.2
    entropy_coeff: float = 0.0
    critic_coeff: float = 1.0
    normalize_advantage: bool = True
    max_grad_norm: Optional[float] = 1.0
    reward_scale: float = 0.1
    init_log_std: float = -0.5  # log std of the policy's pre-tanh Gaussian at the start


class PPO(Algorithm):
    """Shared stochastic policy, centralized (MAPPO) or local (IPPO) value, on-policy updates."""

    config_class = PPOConfig
    checkpoint_keys = ("model", "algo.critic")

    def __init__(self, config: Config, env: FormationEnv, frames_per_batch: int, device: torch.device) -> None:
        super().__init__(config, env, frames_per_batch, device)
        algo: PPOConfig = config.algo
        n, obs_dim = env.n_agents, env.obs_dim
        action_spec = env.full_action_spec_unbatched["agents", "action"]
        v_max = env.config.v_max
        k = self.n_seeds

        self._actor = make_actor(n, obs_dim, action_spec, config.model, device, n_seeds=k)  # deterministic: v_max tanh(loc)
        loc_net = self._actor[0].module  # the shared MLP, trained through the stochastic policy below
        if k == 1:
            self.scale = scale = AddStateIndependentNormalScale(2, init_value=algo.init_log_std, device=device)
        else:
            self.scale = scale = SeedStackedNormalScale(k, 2, algo.init_log_std, device=device)
        self._policy = ProbabilisticActor(
            TensorDictSequential(
                TensorDictModule(loc_net, in_keys=[("agents", "observation")], out_keys=[("agents", "loc")]),
                TensorDictModule(scale, in_keys=[("agents", "loc")], out_keys=[("agents", "loc"), ("agents", "scale")]),
            ),
            in_keys={"loc": ("agents", "loc"), "scale": ("agents", "scale")},
            out_keys=[("agents", "action")],
            spec=action_spec,
            distribution_class=TanhNormal,
            distribution_kwargs={"low": -v_max, "high": v_max},
            return_log_prob=True,
            log_prob_key=LOG_PROB_KEY,
        )
        centralized = CriticKind(algo.critic) is CriticKind.centralized
        value_net = make_mlp(
            obs_dim,
            1,
            n,
            config.model.critic_cells,
            centralized=centralized,
            share=not centralized,
            device=device,
            n_seeds=k,
        )
        self.value = ValueOperator(value_net, in_keys=[("agents", "observation")], out_keys=[("agents", "state_value")])

        self.loss = ClipPPOLoss(
            self._policy,
            self.value,
            clip_epsilon=algo.clip_epsilon,
            entropy_bonus=algo.entropy_coeff > 0,
            entropy_coeff=algo.entropy_coeff or None,
            critic_coeff=algo.critic_coeff,
            loss_critic_type="smooth_l1",
            normalize_advantage=algo.normalize_advantage and k == 1,  # K seeds: per seed, in `_minibatches`
        )
        self.loss.set_keys(
            reward=("agents", "reward"),
            action=("agents", "action"),
            sample_log_prob=LOG_PROB_KEY,
            value=("agents", "state_value"),
            done=("agents", "done"),
            terminated=("agents", "terminated"),
            advantage=("agents", "advantage"),
            value_target=("agents", "value_target"),
        )
        self.loss.make_value_estimator(ValueEstimators.GAE, gamma=algo.gamma, lmbda=algo.gae_lambda)
        self.optim = torch.optim.Adam(self.loss.parameters(), lr=algo.lr)

        items = frames_per_batch  # one item per sub-env step, N agent transitions each (per seed: K seeds' columns)
        self.minibatch_items = max(1, min(items, math.ceil(algo.minibatch_size / n)))
        self.buffer = TensorDictReplayBuffer(
            storage=LazyTensorStorage(items, device=device), sampler=SamplerWithoutReplacement(), batch_size=self.minibatch_items
        )
        self.params = list(self.loss.parameters())
        self.updates = 0

    @staticmethod
    def steps_per_batch(config: Config) -> int:
        return config.algo.rollout_steps

    @staticmethod
    def validate(config: Config) -> None:
        algo = config.algo
        checks = [
            (
                0 < algo.gamma <= 1 and 0 <= algo.gae_lambda <= 1,
                f"need algo.gamma in (0, 1] and algo.gae_lambda in [0, 1], got {algo.gamma} and {algo.gae_lambda}",
            ),
            (algo.lr > 0, f"algo.lr = {algo.lr} must be > 0"),
            (algo.rollout_steps >= 1, f"algo.rollout_steps = {algo.rollout_steps} must be >= 1"),
            (algo.epochs >= 1, f"algo.epochs = {algo.epochs} must be >= 1"),
            (algo.minibatch_size >= 1, f"algo.minibatch_size = {algo.minibatch_size} must be >= 1"),
            (algo.clip_epsilon > 0, f"algo.clip_epsilon = {algo.clip_epsilon} must be > 0"),
            (
                algo.entropy_coeff >= 0 and algo.critic_coeff > 0,
                f"need algo.entropy_coeff >= 0 and algo.critic_coeff > 0, got {algo.entropy_coeff} and {algo.critic_coeff}",
            ),
            (algo.max_grad_norm is None or algo.max_grad_norm > 0, f"algo.max_grad_norm = {algo.max_grad_norm} must be > 0 (or null)"),
            (algo.reward_scale > 0, f"algo.reward_scale = {algo.reward_scale} must be > 0"),
            (
                algo.name != "ippo" or CriticKind(algo.critic) is CriticKind.local,
                f"algo.name = ippo has a local critic (independent learners); algo.critic = {CriticKind(algo.critic).value} is algo=mappo",
            ),
        ]
        require(*checks)

    @property
    def policy(self) -> ProbabilisticActor:
        return self._policy

    @property
    def actor(self) -> TensorDictSequential:
        return self._actor

    def collector_kwargs(self, frames_done: int) -> dict[str, Any]:
        # the loss reads per-agent done flags; the env sets them at the root
        return {"postproc": DoneTransform(reward_key=("agents", "reward"), done_keys=["done", "terminated"])}

    def learn(self, batch: TensorDictBase, frames: int) -> dict[str, list[float]]:
        """GAE over the batch ``(E, T)``, then ``epochs`` passes of shuffled minibatches."""
        algo = self.config.algo
        batch = batch.exclude(("agents", "episode_reward"), ("next", "agents", "episode_reward"))
        if algo.reward_scale != 1.0:
            batch.set(("next", "agents", "reward"), batch.get(("next", "agents", "reward")) * algo.reward_scale)
        with torch.no_grad():
            self.loss.value_estimator(batch, params=self.loss.critic_network_params, target_params=self.loss.target_critic_network_params)
        self.buffer.empty()
        data = batch.select(*MINIBATCH_KEYS)  # what the loss reads once GAE is done, nothing else
        self.buffer.extend(self.seeds.items(data))
        losses: dict[str, list[float]] = {}
        for _ in range(algo.epochs):
            for minibatch in self._minibatches():
                with warnings.catch_warnings():
                    warnings.filterwarnings("ignore", message=_ADVANTAGE_OVER_AGENTS, category=UserWarning)
                    values = self.loss(minibatch)
                total = values["loss_objective"] + values["loss_critic"] + values.get("loss_entropy", 0.0)
                if self.n_seeds > 1:
                    total = total * self.n_seeds  # the mean over K seeds' rows, times K: each seed's own mean loss
                self.optim.zero_grad(set_to_none=True)
                total.backward()
                if algo.max_grad_norm:
                    self.seeds.clip_grad_norm_(self.params, algo.max_grad_norm)
                self.optim.step()
                self.updates += 1
                for key in ("loss_objective", "loss_critic", "loss_entropy"):
                    if key in values:
                        losses.setdefault(key, []).append(values[key].item())
        return losses

    def _minibatches(self):
        """One epoch of minibatches (``SeedStack.epoch``: ``(M,)``, or ``(K * M,)`` seed-major for K seeds), for K
        seeds each seed's advantage normalised over its own rows (the loss's own normalisation would pool them)."""
        for minibatch in self.seeds.epoch(self.buffer, self.minibatch_items):
            if self.n_seeds > 1 and self.config.algo.normalize_advantage:  # ClipPPOLoss's rule (mean, std over all elements), per seed
                advantage = minibatch.get(("agents", "advantage"))
                blocks = self.seeds.per_seed(advantage)
                blocks = (blocks - blocks.mean(1, keepdim=True)) / blocks.std(1, keepdim=True).clamp_min(1e-6)
                minibatch.set(("agents", "advantage"), blocks.reshape(advantage.shape))
            yield minibatch

    def log_values(self) -> dict[str, float]:
        return {
            "train/action_scale": self.scale.state_independent_scale.exp().mean().item(),
            "train/lr_actor": self.optim.param_groups[0]["lr"],
            "train/updates": float(self.updates),
        }

    def state_dict(self, with_buffer: bool = False) -> dict[str, Any]:
        # nothing carries over between on-policy batches: no buffer to save
        return {
            "actor": self._actor.state_dict(),
            "loss": self.loss.state_dict(),
            "optim": self.optim.state_dict(),
            "counters": {"updates": self.updates},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self._actor.load_state_dict(state["actor"])
        self.loss.load_state_dict(state["loss"])
        self.optim.load_state_dict(state["optim"])
        self.updates = int(state["counters"]["updates"])
