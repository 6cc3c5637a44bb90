"""The K seeds of a ``run.seeds = K`` run, stacked in one process: how their data is laid out, drawn and clipped.

Every algorithm trains K independent runs as one: seed-stacked networks (``networks.SeedStackedMLP``, every
parameter seed-major along its first dimension), one env batch of K blocks of sub-envs (``(K * E, T)``, seed k's
block k), one replay storage holding ``(K,)`` per item, so that seed k only ever learns from seed k's steps. This
object is the one place that knows that layout; with K = 1 each of its methods is the plain one-seed operation
(the same random draws as before the stack existed).
"""

from __future__ import annotations

from typing import Iterator

import torch
from tensordict import TensorDictBase
from torchrl.data import ReplayBuffer

__all__ = ["SeedStack"]


class SeedStack:
    """K stacked seeds (``K = 1``: one plain run): the layout of their batches and their per-seed draws."""

    def __init__(self, n_seeds: int, device: torch.device | str | None = None) -> None:
        if n_seeds < 1:
            raise ValueError(f"run.seeds = {n_seeds} must be >= 1")
        self.n_seeds, self.device = n_seeds, device

    def items(self, data: TensorDictBase) -> TensorDictBase:
        """A collected batch ``(K * E, T)`` as replay items: ``(E * T,)``, or for K seeds ``(E * T, K)``, one item per
        env step holding each seed's own step (seed k's block of sub-envs in column k)."""
        return data.reshape(-1) if self.n_seeds == 1 else data.reshape(self.n_seeds, -1).transpose(0, 1)

    def draw(self, buffer: ReplayBuffer, n_batches: int, size: int) -> TensorDictBase:
        """``n_batches`` batches of ``size`` items each, uniformly with replacement (TorchRL's ``RandomSampler``'s rule),
        in one gather: ``(U, B)``, or ``(U, K * B)`` seed-major with independent indices per seed (a TorchRL sampler
        draws one index set per batch, which would tie the seeds' batches together)."""
        k, storage = self.n_seeds, buffer.storage
        if k == 1:
            rows = torch.randint(len(buffer), (n_batches * size,), device=self.device)
            return storage.get(rows).reshape(n_batches, size)
        rows = torch.randint(len(buffer), (n_batches, k, size), device=self.device)
        seeds = torch.arange(k, device=self.device).reshape(1, k, 1).expand_as(rows)
        return storage.get((rows, seeds)).reshape(n_batches, k * size)

    def epoch(self, buffer: ReplayBuffer, size: int) -> Iterator[TensorDictBase]:
        """One pass over the buffer in minibatches without replacement: ``(M,)`` from the buffer's own sampler, or for K
        seeds ``(K * M,)`` seed-major, each seed's rows from its own permutation (one sampler would give every seed the
        same index sequence)."""
        per_epoch = max(1, len(buffer) // size)
        if self.n_seeds == 1:
            for _ in range(per_epoch):
                yield buffer.sample()
            return
        k = self.n_seeds
        order = torch.rand(k, len(buffer), device=self.device).argsort(dim=1)
        seeds = torch.arange(k, device=self.device).unsqueeze(-1).expand(k, size)
        for j in range(per_epoch):
            yield buffer.storage.get((order[:, j * size : (j + 1) * size], seeds)).reshape(-1)

    def per_seed(self, values: torch.Tensor) -> torch.Tensor:
        """A seed-major tensor ``(K * M, ...)`` as ``(K, M * ...)``: each seed's values in a row of its own."""
        return values.reshape(self.n_seeds, -1)

    def clip_grad_norm_(self, params: list[torch.Tensor], max_norm: float) -> None:
        """``torch.nn.utils.clip_grad_norm_`` applied to each seed of seed-stacked parameters on its own.

        Every parameter is seed-major along its first dimension (``(K * G, ...)``, ``networks.SeedStackedMLP``):
        seed k's gradient norm is taken over its slices of all of them, and only its slices are scaled, so one
        seed's large gradient does not shrink another's (torch's clip would take one norm over all K).
        """
        k = self.n_seeds
        if k == 1:
            torch.nn.utils.clip_grad_norm_(params, max_norm)
            return
        grads = [p.grad for p in params if p.grad is not None]
        if not grads:
            return
        for g in grads:
            if g.dim() == 0 or g.shape[0] % k:
                raise ValueError(f"a parameter of shape {tuple(g.shape)} is not stacked over {k} seeds along its first dimension")
        norms = torch.stack([g.reshape(k, -1).pow(2).sum(1) for g in grads]).sum(0).sqrt()  # (K,)
        factor = (max_norm / (norms + 1e-6)).clamp(max=1.0)  # torch's rule, per seed
        for g in grads:
            g.mul_(factor.repeat_interleave(g.shape[0] // k).reshape(-1, *[1] * (g.dim() - 1)))
