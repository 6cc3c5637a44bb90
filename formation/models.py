"""Actor and twin critics of the multi-agent TD3 (paper section 4.3, Fig. 1), from TorchRL modules.

* Actor: one MLP shared by all agents (``MultiAgentMLP(share_params=True, centralized=False)``):
  agent i's action depends only on its own observation (decentralized execution). The output
  goes through ``TanhModule``, i.e. tanh scaled to [a_Low, a_High] = [-v_max, v_max].
* Critic ``local`` (the paper): Q(o_i, a_i), one network shared by all agents.
* Critic ``centralized`` (MATD3): every agent's observation and action in, one value per agent out,
  from per-agent networks (a shared centralized network would give every agent the same value,
  which fits a team reward only; the rewards here are per agent).

TD3Loss makes the twin copy of whichever critic it is given.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import MultiAgentMLP, TanhModule

from formation.config import ConfigError, ModelConfig

__all__ = ["make_actor", "make_critic", "validate_model_config", "ACTIVATIONS"]

ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}


class _ConcatObsAction(nn.Module):
    """Concatenates observation ``(..., N, D)`` and action ``(..., N, 2)`` into the critic's input."""

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return torch.cat([observation, action], dim=-1)


def validate_model_config(config: ModelConfig) -> None:
    if config.activation not in ACTIVATIONS:
        raise ConfigError(f"model.activation = {config.activation!r}; known: {', '.join(ACTIVATIONS)}")


def _mlp(n_in: int, n_out: int, n_agents: int, cells: list[int], activation: str, *, centralized: bool, share: bool, device):
    validate_model_config(ModelConfig(activation=activation))
    return MultiAgentMLP(
        n_agent_inputs=n_in,
        n_agent_outputs=n_out,
        n_agents=n_agents,
        centralized=centralized,
        share_params=share,
        num_cells=list(cells),
        activation_class=ACTIVATIONS[activation],
        device=device,
    )


def make_actor(n_agents: int, obs_dim: int, action_spec: Bounded, config: ModelConfig, device=None) -> TensorDictSequential:
    """Shared deterministic policy: ``("agents", "observation")`` -> ``("agents", "action")`` in the spec's bounds.

    ``action_spec``: the leaf action spec of one env, shape ``(N, 2)``.
    """
    net = _mlp(obs_dim, 2, n_agents, config.actor_cells, config.activation, centralized=False, share=True, device=device)
    return TensorDictSequential(
        TensorDictModule(net, in_keys=[("agents", "observation")], out_keys=[("agents", "param")]),
        TanhModule(in_keys=[("agents", "param")], out_keys=[("agents", "action")], spec=action_spec),
    )


def make_critic(n_agents: int, obs_dim: int, config: ModelConfig, kind: str = "local", device=None) -> TensorDictSequential:
    """Q-network: ``("agents", "observation")``, ``("agents", "action")`` -> ``("agents", "state_action_value")`` ``(..., N, 1)``."""
    if kind not in ("local", "centralized"):
        raise ValueError(f"algo.critic = {kind!r}; known: local, centralized")
    centralized = kind == "centralized"
    net = _mlp(obs_dim + 2, 1, n_agents, config.critic_cells, config.activation, centralized=centralized, share=not centralized, device=device)
    return TensorDictSequential(
        TensorDictModule(_ConcatObsAction(), in_keys=[("agents", "observation"), ("agents", "action")], out_keys=[("agents", "obs_action")]),
        TensorDictModule(net, in_keys=[("agents", "obs_action")], out_keys=[("agents", "state_action_value")]),
    )
