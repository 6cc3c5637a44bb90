"""TD3's update, TorchRL's ``TD3Loss`` computed over its own parameter tensors in a few batched matmuls.

``TD3Loss`` defines the losses (``tests/test_td3_update.py`` holds this module equal to its ``value_loss``
and ``actor_loss``: loss values and parameter gradients on fixed batches, one seed and seed-stacked);
this module only computes them with fewer operator calls. At the defaults one TorchRL update makes
about 1,060 operator calls in 9 ms for 2 ms of matmuls (tensordict bookkeeping, vmap over the twin
critics, parameter loading into modules); here each network is its layers' weight tensors, read as
views of the loss's parameters, and every layer of every network of a kind is one ``baddbmm``:

* the actor ``(G, out, in)`` per layer, ``G`` = 1 or K seeds, on the seed-major rows ``(G, B * N, in)``;
* the twin critics ``(2 * G, out, in)``, both twins and all seeds in the same call;
* the backward passes by hand (``stacked_mlp_backward``: two ``bmm`` and a row sum per layer), written
  into the ``.grad`` buffers the optimizers read: autograd's graph was the largest part of a default run
  left after the batched forward (``docs/notes/training-speed.md``);
* the target update ``torch._foreach_lerp_`` over all parameters at once (``SoftUpdate`` loops over them);
* a loss mask (``trains``, TD3Loss's ``loss_mask_key``) as a per-seed weighted mean: each seed's loss is the mean
  over its own rows that train, as K separate TD3Losses would take it (one mean over all seeds would weigh a seed
  by its share of the rows); without one, the unmasked operators, bit for bit;
* no host sync: the losses come back as tensors, read once per collected batch.

Written by hand because no library computes TorchRL's TD3 losses without its per-call overhead; it covers
the networks of ``formation.algorithms.networks`` (ReLU MLPs, the local critic) and the squared TD error.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.objectives import TD3Loss

__all__ = ["TD3Update", "gradient_buffers", "mlp_layers", "stacked_mlp", "stacked_mlp_backward"]


def mlp_layers(params: TensorDictBase, lead: int, tensor=lambda p: p) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """The ``(weight, bias)`` views of every linear layer in a network's parameters, in order, as
    ``(G, out, in)`` and ``(G, out)``: ``lead`` leading dimensions (twins, seeds) folded into ``G``;
    ``tensor`` maps each parameter to the tensor viewed (``lambda p: p.grad``: the layers' gradients).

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
        w, b = tensor(weights[i]), tensor(biases[i])
        groups = w.shape[:lead].numel() * (w.shape[lead] if w.dim() == lead + 3 else 1)
        layers.append((w.view(groups, *w.shape[-2:]), b.view(groups, b.shape[-1])))
    return layers


def stacked_mlp(h: torch.Tensor, layers: list[tuple[torch.Tensor, torch.Tensor]], inputs: list | None = None) -> torch.Tensor:
    """``(G, R, in)`` -> ``(G, R, out)``: ReLU network g of the layers on its rows, one ``baddbmm`` per layer;
    ``inputs``, if given, receives each layer's input (what ``stacked_mlp_backward`` reads)."""
    last = len(layers) - 1
    for i, (w, b) in enumerate(layers):
        if inputs is not None:
            inputs.append(h)
        h = torch.baddbmm(b.unsqueeze(1), h, w.transpose(1, 2))
        if i < last:
            h = torch.relu(h)
    return h


def stacked_mlp_backward(d_out: torch.Tensor, inputs: list[torch.Tensor], layers, grads=None, input_grad: bool = False):
    """The backward pass of ``stacked_mlp``: ``d_out`` ``(G, R, out)``, the gradient of its output, to each layer's
    weight and bias gradient, written into ``grads`` (views as ``layers``; None: not wanted), and returns the
    gradient of its input ``(G, R, in)`` if ``input_grad``. Autograd's operators on autograd's operands (the
    weight's gradient as the transpose of ``input^T @ d``, the bias's a sum over the rows, ``threshold_backward``
    for the ReLU): autograd's gradients without its graph (tested; to the last bit in every case measured)."""
    d = d_out
    for i in reversed(range(len(layers))):
        if grads is not None:
            grads[i][0].copy_(torch.bmm(inputs[i].transpose(1, 2), d).transpose(1, 2))
            torch.sum(d, 1, out=grads[i][1])
        if i == 0 and not input_grad:
            return None
        d = torch.bmm(d, layers[i][0])
        if i > 0:
            d = torch.ops.aten.threshold_backward(d, inputs[i], 0)
    return d


def gradient_buffers(params: TensorDictBase) -> list[tuple[torch.nn.Parameter, torch.Tensor]]:
    """Every parameter with a zeroed ``.grad`` of its own, which the steps overwrite (no ``zero_grad``)."""
    pairs = []
    for p in params.values(True, True):
        if isinstance(p, torch.nn.Parameter):
            p.grad = torch.zeros_like(p)
            pairs.append((p, p.grad))
    return pairs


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
        self.first_critic = [(w[: len(w) // 2], b[: len(b) // 2]) for w, b in self.critics]  # the actor loss's twin
        # the gradients, written by the backward passes into buffers that stay the parameters' .grad
        self.actor_pairs = gradient_buffers(loss.actor_network_params)
        self.critic_pairs = gradient_buffers(loss.qvalue_network_params)
        self.actor_grads = mlp_layers(loss.actor_network_params, actor_lead, lambda p: p.grad)
        self.critic_grads = mlp_layers(loss.qvalue_network_params, actor_lead + 1, lambda p: p.grad)
        self.k_tensor = torch.tensor(float(n_seeds), device=self.critics[0][0].device)  # autograd's K, a float32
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
    def act(self, layers, obs: torch.Tensor, inputs: list | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """The actor on ``obs`` ``(K * B, N, D)`` -> actions ``(K * B, N, 2)`` in the bounds (``TanhModule``'s map)
        and the tanh they were mapped from (what the backward pass reads); ``inputs`` as ``stacked_mlp``'s."""
        g = len(layers[0][0])
        t = stacked_mlp(obs.reshape(g, -1, obs.shape[-1]), layers, inputs).reshape(*obs.shape[:-1], -1).tanh()
        low, high = self.action_low, self.action_high
        return low + (high - low) * (t + 1) / 2, t

    def critic_input(self, obs: torch.Tensor, action: torch.Tensor, twins: int) -> torch.Tensor:
        """``(K * B, N, D)`` and ``(K * B, N, 2)`` -> ``(T * G, B * N, D + 2)``: the rows of each seed, once per twin."""
        x = torch.cat([obs, action], dim=-1)
        return x.reshape(1, self.k, -1, x.shape[-1]).expand(twins, -1, -1, -1).reshape(twins * self.k, -1, x.shape[-1])

    def q(self, layers, obs: torch.Tensor, action: torch.Tensor, inputs: list | None = None) -> torch.Tensor:
        """Critics ``layers`` (``(T * G, ...)``: T twins of G networks) on ``(K * B, N, D)`` and ``(K * B, N, 2)``:
        ``(T, K * B, N)``."""
        twins = len(layers[0][0]) // self.k
        return stacked_mlp(self.critic_input(obs, action, twins), layers, inputs).reshape(twins, *obs.shape[:-1])

    # ---------------------------------------------------------------------------------- losses and gradients
    # each loss forward, then its parameters' gradients backward by hand (tests: TD3Loss's autograd gradients of K
    # times the same loss; to the last bit in every case measured)
    def row_weights(self, trains: torch.Tensor) -> torch.Tensor:
        """``(K * B, N)`` bool, the rows that train -> ``(K * B, N)`` each one's weight in its seed's mean (1 / the
        seed's rows that train, 0 where it does not)."""
        w = trains.reshape(self.k, -1).to(self.critics[0][0].dtype)
        return (w / w.sum(-1, keepdim=True).clamp_min(1)).view(trains.shape)

    @torch.no_grad()
    def value_loss(self, obs, action, next_obs, reward, terminated, trains=None) -> torch.Tensor:
        """``TD3Loss.value_loss``: the twins' squared TD(0) errors, summed over the twins, mean over the rows
        (``trains`` ``(K * B, N)``: over each seed's rows that train); the critics' gradients of K times it land in
        their ``.grad``. Inputs ``(K * B, N, ...)``; ``reward`` and ``terminated`` ``(K * B, N, 1)``."""
        noise = (torch.randn_like(action) * self.policy_noise).clamp(-self.noise_clip, self.noise_clip)  # TD3Loss's draw
        next_action = (self.act(self.target_actor, next_obs)[0] + noise).clamp(self.min_action, self.max_action)
        next_value = self.q(self.target_critics, next_obs, next_action).min(0)[0].unsqueeze(-1)
        if self.reward_scale != 1.0:
            reward = reward * self.reward_scale
        target = (reward + self.gamma * (~terminated).int() * next_value).squeeze(-1)  # td0_return_estimate
        inputs: list[torch.Tensor] = []
        value = self.q(self.critics, obs, action, inputs)
        error = value - target
        weights = None if trains is None else self.row_weights(trains)
        self.critic_backward(error, inputs, weights)
        if weights is None:
            return error.square().sum(0).mean()  # TD3Loss's l2 distance
        return (error.square().sum(0) * weights).sum() / self.k

    def critic_backward(self, error: torch.Tensor, inputs: list[torch.Tensor], weights: torch.Tensor | None = None) -> None:
        """The twin critics' gradients of K times the value loss from its TD errors ``(T, K * B, N)`` and the
        critics' layer inputs: mse_loss's backward, 2 (value - target) times the mean's K / rows (``weights``
        ``(K * B, N)``: times each row's weight in its seed's mean)."""
        d_value = error * (2 * (self.k_tensor / error[0].numel())) if weights is None else error * (2 * weights)
        stacked_mlp_backward(d_value.reshape(inputs[-1].shape[0], -1, 1), inputs, self.critics, self.critic_grads)

    @torch.no_grad()
    def actor_loss(self, obs: torch.Tensor, trains: torch.Tensor | None = None) -> torch.Tensor:
        """``TD3Loss.actor_loss``: minus the first critic's value of the actor's actions (critic detached), mean over
        the rows (``trains``: as ``value_loss``'s); the actor's gradients of K times it land in its ``.grad``."""
        actor_inputs: list[torch.Tensor] = []
        action, t = self.act(self.actor, obs, actor_inputs)
        critic_inputs: list[torch.Tensor] = []
        value = self.q(self.first_critic, obs, action, critic_inputs)[0]
        weights = None if trains is None else self.row_weights(trains)
        self.actor_backward(obs, t, actor_inputs, critic_inputs, weights)
        return -value.mean() if weights is None else -(value * weights).sum() / self.k

    def actor_backward(self, obs: torch.Tensor, t: torch.Tensor, actor_inputs: list, critic_inputs: list, weights: torch.Tensor | None = None):
        """The actor's gradients of K times the actor loss: the mean's -K / rows (``weights`` ``(K * B, N)``: minus each
        row's weight in its seed's mean), through the first critic to its input's action columns, then the bounds'
        map and the tanh ``t`` ``(K * B, N, 2)``, then the actor."""
        rows = critic_inputs[-1].shape[:-1]
        if weights is None:
            d_value = (-self.k_tensor / rows.numel()).expand(*rows, 1)
        else:
            d_value = -weights.reshape(*rows, 1)
        d_input = stacked_mlp_backward(d_value, critic_inputs, self.first_critic, input_grad=True)
        d_action = d_input.reshape(*obs.shape[:-1], -1)[..., obs.shape[-1] :]
        d_u = torch.ops.aten.tanh_backward(d_action / 2 * (self.action_high - self.action_low), t)
        stacked_mlp_backward(d_u.reshape(len(actor_inputs[0]), -1, d_u.shape[-1]), actor_inputs, self.actor, self.actor_grads)

    # ---------------------------------------------------------------------------------- steps
    def critic_step(self, obs, action, next_obs, reward, terminated, trains=None) -> torch.Tensor:
        """One Adam step of the twin critics; returns the loss (a tensor, per seed's mean: no host sync)."""
        return self._run(self._critic_step, self.critic_pairs, obs, action, next_obs, reward, terminated, trains)

    def actor_step(self, obs: torch.Tensor, trains: torch.Tensor | None = None) -> torch.Tensor:
        """One Adam step of the actor, then the Polyak update of every target parameter; returns the loss."""
        return self._run(self._actor_step, self.actor_pairs, obs, trains)

    def _run(self, step, pairs, *args) -> torch.Tensor:
        for p, grad in pairs:  # the buffers the gradients are written into, should anything have reset .grad
            if p.grad is not grad:
                p.grad = grad
        if not self.cudagraphs:
            return step(*args)
        torch.compiler.cudagraph_mark_step_begin()
        return step(*args).clone()  # a graph's output is overwritten by its next replay

    def _critic_step(self, obs, action, next_obs, reward, terminated, trains=None) -> torch.Tensor:
        loss = self.value_loss(obs, action, next_obs, reward, terminated, trains)
        self.optim_critic.step()
        return loss

    def _actor_step(self, obs: torch.Tensor, trains: torch.Tensor | None = None) -> torch.Tensor:
        loss = self.actor_loss(obs, trains)
        self.optim_actor.step()
        self.soft_update()
        return loss

    @torch.no_grad()
    def soft_update(self) -> None:
        """``SoftUpdate.step``: target <- target + (1 - polyak) (source - target), all parameters in one call."""
        torch._foreach_lerp_(self.targets, self.sources, self.tau)
