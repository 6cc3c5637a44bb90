"""Actor and twin critics of the multi-agent TD3 (paper section 4.3, Fig. 1), from TorchRL modules.

* Actor: one MLP shared by all agents (``MultiAgentMLP(share_params=True, centralized=False)``):
  agent i's action depends only on its own observation (decentralized execution). The output
  goes through ``TanhModule``, i.e. tanh scaled to [a_Low, a_High] = [-v_max, v_max].
* Critic (the paper's): Q(o_i, a_i), one network shared by all agents; TD3Loss makes its twin.
* ``make_mlp`` builds MAPPO's centralized value too: every agent's observation in, one value per agent
  out, from per-agent networks (a shared centralized network would give every agent the same value,
  which fits a team reward only; the rewards here are per agent).

With ``n_seeds = K > 1`` (``run.seeds``, independent training runs in one process) every network
is a ``SeedStackedMLP``: K parameter sets, one per seed, applied by batched matmuls to the K blocks
of a seed-major batch ``(K * B, N, D)``. ``member_actor`` turns seed k's parameters back into the
plain actor that ``evaluate.py`` and the exports load.
"""

from __future__ import annotations

import math

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import MultiAgentMLP, TanhModule

from formation.config.schema import ConfigError, ModelConfig

__all__ = ["make_actor", "make_critic", "make_mlp", "member_actor", "load_policy", "SeedStackedMLP", "validate_model_config"]


class _ConcatObsAction(nn.Module):
    """Concatenates observation ``(..., N, D)`` and action ``(..., N, 2)`` into the critic's input."""

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return torch.cat([observation, action], dim=-1)


class SeedStackedMLP(nn.Module):
    """K independent MLPs, one per seed, applied to the K blocks of a seed-major batch.

    Input ``(K * B, ..., N, n_in)`` (rows ``k * B .. (k + 1) * B - 1`` belong to seed k), output
    ``(K * B, ..., N, n_out)``. ``n_agents = 1``: one network per seed shared by the agents (as
    ``MultiAgentMLP(share_params=True)``); ``n_agents = N``: N networks per seed, one per agent
    (``share_params=False``), each on its own agent's input or, ``centralized``, on every agent's
    input concatenated (``(N * n_in)``, ``MultiAgentMLP``'s order). Layer l holds ``weight_l``
    ``(K * n_agents, out, in)`` and ``bias_l`` ``(K * n_agents, out)``, seed-major, initialised as
    ``nn.Linear`` is; ReLU between the layers (the paper's). Written by hand because it is
    the cost of every seed run: ``MultiAgentMLP(share_params=False)`` (vmap over parameter sets) made a 5-seed TD3 update
    2.1x a one-seed update here, these batched matmuls 1.5x (2 cores, 128 cells, 258 rows a seed).
    """

    def __init__(
        self,
        n_seeds: int,
        n_in: int,
        n_out: int,
        cells: list[int],
        device=None,
        *,
        n_agents: int = 1,
        centralized: bool = False,
    ) -> None:
        super().__init__()
        if centralized and n_agents == 1:
            raise ConfigError("a centralized stacked network needs one network per agent (n_agents = N)")
        self.n_seeds, self.n_agents, self.centralized = n_seeds, n_agents, centralized
        sizes = [n_in * (n_agents if centralized else 1), *cells, n_out]
        self.weights, self.biases = nn.ParameterList(), nn.ParameterList()
        nets = n_seeds * n_agents
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1 / math.sqrt(fan_in)  # nn.Linear's default init, for weight and bias
            self.weights.append(nn.Parameter(torch.empty(nets, fan_out, fan_in, device=device).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(nets, fan_out, device=device).uniform_(-bound, bound)))

    def _layers(self, h: torch.Tensor) -> torch.Tensor:
        """``(nets, B, in)`` -> ``(nets, B, out)``: every network on its own rows."""
        for layer, (weight, bias) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(bias.unsqueeze(1), h, weight.transpose(1, 2))
            if layer < len(self.weights) - 1:
                h = torch.relu(h)
        return h

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        k, n = self.n_seeds, self.n_agents
        if n == 1:
            lead = x.shape[:-1]
            h = self._layers(x.reshape(k, -1, x.shape[-1]))
            return h.reshape(*lead, h.shape[-1])
        *lead, agents, dim = x.shape
        if agents != n:
            raise ValueError(f"SeedStackedMLP holds networks for {n} agents; the input has {agents}: {tuple(x.shape)}")
        h = x.reshape(k, -1, n, dim)  # (K, B, N, D)
        if self.centralized:
            h = h.reshape(k, -1, 1, n * dim).expand(-1, -1, n, -1)  # every agent's network sees all agents
        h = self._layers(h.transpose(1, 2).reshape(k * n, -1, h.shape[-1]))  # (K * N, B, out)
        return h.reshape(k, n, -1, h.shape[-1]).transpose(1, 2).reshape(*lead, n, h.shape[-1])

    def copy_member_to(self, k: int, mlp: MultiAgentMLP) -> None:
        """Write seed ``k``'s parameters into a ``MultiAgentMLP`` of the same sizes (and sharing)."""
        g = self.n_agents
        for name, weight, bias in self._named_parameter_pairs(mlp):
            for target, source in ((mlp.params[name]["weight"], weight), (mlp.params[name]["bias"], bias)):
                target.data.copy_(source.data[k * g : (k + 1) * g].reshape(target.shape))

    def copy_member_from(self, k: int, mlp: MultiAgentMLP) -> None:
        """Seed ``k``'s parameters := those of a ``MultiAgentMLP`` of the same sizes (and sharing)."""
        g = self.n_agents
        for name, weight, bias in self._named_parameter_pairs(mlp):
            for source, target in ((mlp.params[name]["weight"], weight), (mlp.params[name]["bias"], bias)):
                target.data[k * g : (k + 1) * g].copy_(source.data.reshape(g, *target.shape[1:]))

    def _named_parameter_pairs(self, mlp: MultiAgentMLP) -> list[tuple[str, nn.Parameter, nn.Parameter]]:
        """``(name in mlp, weight, bias)`` of every linear layer."""
        return list(zip(_linear_names(mlp), self.weights, self.biases))


def _linear_names(mlp: MultiAgentMLP) -> list[str]:
    """Names of the linear layers inside a ``MultiAgentMLP`` (its parameter keys), in order."""
    return [name for name, module in mlp._empty_net.named_modules() if isinstance(module, nn.Linear)]


def validate_model_config(config: ModelConfig) -> None:
    for key in ("actor_cells", "critic_cells"):
        cells = list(getattr(config, key))
        if any(c < 1 for c in cells):
            raise ConfigError(f"model.{key} = {cells}: every hidden layer needs >= 1 cell ([] = no hidden layer)")


def make_mlp(
    n_in: int,
    n_out: int,
    n_agents: int,
    cells: list[int],
    *,
    centralized: bool,
    share: bool,
    device,
    n_seeds: int = 1,
):
    """A multi-agent ReLU MLP ``(..., N, n_in)`` -> ``(..., N, n_out)``: ``MultiAgentMLP`` for one seed, a
    ``SeedStackedMLP`` over a seed-major batch for ``n_seeds > 1``."""
    if n_seeds > 1:
        if centralized and share:
            raise ConfigError("run.seeds > 1 stacks shared local networks and per-agent networks; not a shared centralized one")
        return SeedStackedMLP(n_seeds, n_in, n_out, cells, device=device, n_agents=1 if share else n_agents, centralized=centralized)
    return MultiAgentMLP(
        n_agent_inputs=n_in,
        n_agent_outputs=n_out,
        n_agents=n_agents,
        centralized=centralized,
        share_params=share,
        num_cells=list(cells),
        activation_class=nn.ReLU,
        device=device,
    )


def make_actor(n_agents: int, obs_dim: int, action_spec: Bounded, config: ModelConfig, device=None, n_seeds: int = 1) -> TensorDictSequential:
    """Shared deterministic policy: ``("agents", "observation")`` -> ``("agents", "action")`` in the spec's bounds.

    ``action_spec``: the leaf action spec of one env, shape ``(N, 2)``; ``n_seeds > 1``: one policy
    per seed over a seed-major batch.
    """
    net = make_mlp(obs_dim, 2, n_agents, config.actor_cells, centralized=False, share=True, device=device, n_seeds=n_seeds)
    return TensorDictSequential(
        TensorDictModule(net, in_keys=[("agents", "observation")], out_keys=[("agents", "param")]),
        TanhModule(in_keys=[("agents", "param")], out_keys=[("agents", "action")], spec=action_spec),
    )


def load_policy(actor: TensorDictSequential, state: dict) -> TensorDictSequential:
    """Load a ``make_actor`` state into ``actor``, whatever number of agents either was built for.

    The network is shared by all agents, so its weights do not depend on N; only ``TanhModule``'s
    action bounds are stored per agent ``(N, 2)``: the checkpoint's (equal for every agent) are
    broadcast to ``actor``'s N.
    """
    own = actor.state_dict()
    fitted = {}
    for key, value in state.items():
        if key.endswith(("_action_low", "_action_high")) and key in own and value.shape != own[key].shape:
            value = value[:1].expand_as(own[key]).clone()
        fitted[key] = value
    actor.load_state_dict(fitted)
    return actor


def make_critic(n_agents: int, obs_dim: int, config: ModelConfig, device=None, n_seeds: int = 1) -> TensorDictSequential:
    """The paper's local Q-network Q(o_i, a_i), shared by the agents: ``("agents", "observation")``, ``("agents", "action")``
    -> ``("agents", "state_action_value")`` ``(..., N, 1)``."""
    net = make_mlp(obs_dim + 2, 1, n_agents, config.critic_cells, centralized=False, share=True, device=device, n_seeds=n_seeds)
    return TensorDictSequential(
        TensorDictModule(_ConcatObsAction(), in_keys=[("agents", "observation"), ("agents", "action")], out_keys=[("agents", "obs_action")]),
        TensorDictModule(net, in_keys=[("agents", "obs_action")], out_keys=[("agents", "state_action_value")]),
    )


def member_actor(
    stacked: TensorDictSequential, k: int, n_agents: int, obs_dim: int, action_spec: Bounded, config: ModelConfig, device=None
) -> TensorDictSequential:
    """Seed ``k``'s policy of a ``make_actor(..., n_seeds=K)`` actor, as the plain ``make_actor`` actor."""
    actor = make_actor(n_agents, obs_dim, action_spec, config, device)
    stacked[0].module.copy_member_to(k, actor[0].module)
    return actor
