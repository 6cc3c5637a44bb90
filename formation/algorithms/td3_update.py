"""TD3's update, TorchRL's ``TD3Loss`` computed over its own parameter tensors in a few batched matmuls.

``TD3Loss`` defines the losses (``tests/test_td3_update.py`` holds this module equal to its ``value_loss``
and ``actor_loss``: loss values and parameter gradients on fixed batches, one seed and seed-stacked);
this module only computes them with fewer operator calls. At the defaults one TorchRL update makes
about 1,060 operator calls in 9 ms for 2 ms of matmuls (tensordict bookkeeping, vmap over the twin
critics, parameter loading into modules); here each network is its layers' weight tensors, read as
views of the loss's parameters, so the gradients land on the tensors the optimizers hold and the
checkpoints save, and every layer of every network of a kind is one ``baddbmm``:

* the actor ``(G, out, in)`` per layer, ``G`` = 1 or K seeds, on the seed-major rows ``(G, B * N, in)``;
* the twin critics ``(2 * G, out, in)``, both twins and all seeds in the same call;
* the target update ``torch._foreach_lerp_`` over all parameters at once (``SoftUpdate`` loops over them);
* no host sync: the losses come back as tensors, read once per collected batch.

Written by hand because no library computes TorchRL's TD3 losses without its per-call overhead; it covers
the networks of ``formation.algorithms.networks`` (ReLU MLPs, the local critic) and the squared TD error.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from torchrl.objectives import TD3Loss

__all__ = ["TD3Update", "mlp_layers", "stacked_mlp"]


def mlp_layers(params: TensorDictBase, lead: int) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """The ``(weight, bias)`` views of every linear layer in a network's parameters, in order, as
    ``(G, out, in)`` and ``(G, out)``: ``lead`` leading dimensions (twins, seeds) folded into ``G``.

    Reads both layouts of ``formation.algorithms.networks``: ``MultiAgentMLP`` (``params.<i>.weight``, no seed
    dimension) and ``SeedStackedMLP`` (``weights.<i>`` ``(K, out, in)``).
    """
    weights, biases = {}, {}
    for key, value in params.items(True, True):
        if key[-1] == "weight" and "params" in key:
            weights[int(key[-2])] = value
        elif key[-1] == "bias" and "params" in key:
            biases[int(key[-2])] = value
        elif len(key) >= 2 and key[-2] == "weights":
            weights[int(key[-1])] = value
        elif len(key) >= 2 and key[-2] == "biases":
            biases[int(key[-1])] = value
    if not weights or sorted(weights) != sorted(biases):
        raise ValueError(f"no linear layers found in parameters with keys {list(params.keys(True, True))}")
    layers = []
    for i in sorted(weights):
        w, b = weights[i], biases[i]
        groups = w.shape[:lead].numel() * (w.shape[lead] if w.dim() == lead + 3 else 1)
        layers.append((w.reshape(groups, *w.shape[-2:]), b.reshape(groups, b.shape[-1])))
    return layers


def stacked_mlp(h: torch.Tensor, layers: list[tuple[torch.Tensor, torch.Tensor]]) -> torch.Tensor:
    """``(G, R, in)`` -> ``(G, R, out)``: ReLU network g of the layers on its rows, one ``baddbmm`` per layer."""
    last = len(layers) - 1
    for i, (w, b) in enumerate(layers):
        h = torch.baddbmm(b.unsqueeze(1), h, w.transpose(1, 2))
        if i < last:
            h = torch.relu(h)
    return h


class TD3Update:
    """The critic step, the actor step and the target update of TD3 over a ``TD3Loss``'s parameters.

    ``loss``: the ``TD3Loss`` of ``formation.algorithms.td3.make_td3_loss`` (twin local critics, TD(0)
    targets); ``n_seeds``: K, the seed-major blocks of a batch ``(K * B, N, ...)``; ``gamma``,
    ``reward_scale``: the targets' discount and reward factor; the optimizers hold the loss's actor and
    critic parameters.
    """

    def __init__(
        self,
        loss: TD3Loss,
        *,
        n_seeds: int,
        gamma: float,
        reward_scale: float,
        optim_actor: torch.optim.Optimizer,
        optim_critic: torch.optim.Optimizer,
        polyak: float,
    ) -> None:
        self.loss, self.k = loss, n_seeds
        self.gamma, self.reward_scale = gamma, reward_scale
        self.optim_actor, self.optim_critic = optim_actor, optim_critic
        self.policy_noise, self.noise_clip = float(loss.policy_noise), float(loss.noise_clip)
        self.min_action, self.max_action = loss.min_action, loss.max_action  # (N, 2)
        actor_lead = 1 if n_seeds > 1 else 0
        self.actor = mlp_layers(loss.actor_network_params, actor_lead)
        self.target_actor = mlp_layers(loss.target_actor_network_params, actor_lead)
        self.critics = mlp_layers(loss.qvalue_network_params, actor_lead + 1)  # (2 * G, out, in): twins outermost
        self.target_critics = mlp_layers(loss.target_qvalue_network_params, actor_lead + 1)
        tanh = loss.actor_network[-1]
        key = "_".join(tanh.out_keys[0]) if isinstance(tanh.out_keys[0], tuple) else tanh.out_keys[0]
        self.action_low, self.action_high = getattr(tanh, f"{key}_low"), getattr(tanh, f"{key}_high")
        # SoftUpdate's pairs: every parameter (not the action bounds) with its target
        pairs = [
            (s, t)
            for name in ("actor_network_params", "qvalue_network_params")
            for s, t in zip(getattr(loss, name).values(True, True), getattr(loss, "target_" + name).values(True, True))
            if isinstance(s, torch.nn.Parameter)
        ]
        self.sources = [s.data for s, _ in pairs]
        self.targets = [t.data for _, t in pairs]
        self.tau = 1.0 - polyak
        self.cudagraphs = False

    def compile(self, cudagraphs: bool) -> None:
        """``torch.compile`` both steps, as TorchRL's sota scripts and LeanRL do; ``cudagraphs``: in CUDA graphs
        (``mode="reduce-overhead"``, a capturable Adam, ``cudagraph_mark_step_begin`` before each step)."""
        self.cudagraphs = cudagraphs
        mode = "reduce-overhead" if cudagraphs else None
        self._critic_step = torch.compile(self._critic_step, mode=mode)
        self._actor_step = torch.compile(self._actor_step, mode=mode)

    # ---------------------------------------------------------------------------------- networks
    def act(self, layers, obs: torch.Tensor) -> torch.Tensor:
        """The actor on ``obs`` ``(K * B, N, D)`` -> actions ``(K * B, N, 2)`` in the bounds (``TanhModule``'s map)."""
        g = len(layers[0][0])
        h = stacked_mlp(obs.reshape(g, -1, obs.shape[-1]), layers).reshape(*obs.shape[:-1], -1)
        low, high = self.action_low, self.action_high
        return low + (high - low) * (h.tanh() + 1) / 2

    def q(self, layers, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Critics ``layers`` (``(T * G, ...)``: T twins of G networks) on ``(K * B, N, D)`` and ``(K * B, N, 2)``:
        ``(T, K * B, N)``."""
        x = torch.cat([obs, action], dim=-1)
        g = self.k  # seed groups: 1 for one seed
        twins = len(layers[0][0]) // g
        x = x.reshape(1, g, -1, x.shape[-1]).expand(twins, -1, -1, -1).reshape(twins * g, -1, x.shape[-1])
        return stacked_mlp(x, layers).reshape(twins, *obs.shape[:-1])

    # ---------------------------------------------------------------------------------- losses
    def value_loss(self, obs, action, next_obs, reward, terminated) -> torch.Tensor:
        """``TD3Loss.value_loss``: the twins' squared TD(0) errors, summed over the twins, mean over the rows.
        Inputs ``(K * B, N, ...)``; ``reward`` and ``terminated`` ``(K * B, N, 1)``."""
        noise = (torch.randn_like(action) * self.policy_noise).clamp(-self.noise_clip, self.noise_clip)  # TD3Loss's draw
        with torch.no_grad():
            next_action = (self.act(self.target_actor, next_obs) + noise).clamp(self.min_action, self.max_action)
            next_value = self.q(self.target_critics, next_obs, next_action).min(0)[0].unsqueeze(-1)
            if self.reward_scale != 1.0:
                reward = reward * self.reward_scale
            target = (reward + self.gamma * (~terminated).int() * next_value).squeeze(-1)  # td0_return_estimate
        value = self.q(self.critics, obs, action)
        return F.mse_loss(value, target.expand_as(value), reduction="none").sum(0).mean()  # TD3Loss's l2 distance

    def actor_loss(self, obs: torch.Tensor) -> torch.Tensor:
        """``TD3Loss.actor_loss``: minus the first critic's value of the actor's actions (critic detached)."""
        first = [(w.detach()[: len(w) // 2], b.detach()[: len(b) // 2]) for w, b in self.critics]
        return -self.q(first, obs, self.act(self.actor, obs))[0].mean()

    # ---------------------------------------------------------------------------------- steps
    def critic_step(self, obs, action, next_obs, reward, terminated) -> torch.Tensor:
        """One Adam step of the twin critics; returns the loss (a tensor, per seed's mean: no host sync)."""
        return self._run(self._critic_step, obs, action, next_obs, reward, terminated)

    def actor_step(self, obs: torch.Tensor) -> torch.Tensor:
        """One Adam step of the actor, then the Polyak update of every target parameter; returns the loss."""
        return self._run(self._actor_step, obs)

    def _run(self, step, *args) -> torch.Tensor:
        if not self.cudagraphs:
            return step(*args)
        torch.compiler.cudagraph_mark_step_begin()
        return step(*args).clone()  # a graph's output is overwritten by its next replay

    def _critic_step(self, obs, action, next_obs, reward, terminated) -> torch.Tensor:
        loss = self.value_loss(obs, action, next_obs, reward, terminated)
        self.optim_critic.zero_grad(set_to_none=True)
        (loss * self.k).backward()  # K seeds: each seed's gradient is its own mean loss's
        self.optim_critic.step()
        return loss.detach()

    def _actor_step(self, obs: torch.Tensor) -> torch.Tensor:
        loss = self.actor_loss(obs)
        self.optim_actor.zero_grad(set_to_none=True)
        (loss * self.k).backward()
        self.optim_actor.step()
        self.soft_update()
        return loss.detach()

    @torch.no_grad()
    def soft_update(self) -> None:
        """``SoftUpdate.step``: target <- target + (1 - polyak) (source - target), all parameters in one call."""
        torch._foreach_lerp_(self.targets, self.sources, self.tau)
