"""Each agent's own axes (``env.agent_frame=slot``): x from the goal towards its slot.

In its own axes every agent of a circle sees one picture, whatever its place; the env turns what an
agent observes into its axes and its command back into the world's, with these three functions.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["agent_axes", "to_agent_frame", "from_agent_frame"]


def agent_axes(offsets: Tensor) -> Tensor:
    """``(..., N, 2)`` slot offsets from the goal -> ``(..., N, 2)`` the unit x-axis of each agent's own frame
    (``env.agent_frame=slot``): from the goal towards its slot; the world's x for a slot on the goal (the apex
    of a V, the centre of an X), which has no direction of its own."""
    norm = torch.linalg.vector_norm(offsets, dim=-1, keepdim=True)
    world_x = torch.zeros_like(offsets)
    world_x[..., 0] = 1.0
    return torch.where(norm > 1e-6, offsets / norm.clamp_min(1e-12), world_x)


def to_agent_frame(vectors: Tensor, axes: Tensor) -> Tensor:
    """World vectors ``(..., 2)`` in the frame whose x-axis is ``axes`` ``(..., 2)`` (unit, broadcast against them):
    ``(u . v, u_perp . v)`` with ``u_perp = (-u_y, u_x)``."""
    ux, uy = axes[..., 0], axes[..., 1]
    vx, vy = vectors[..., 0], vectors[..., 1]
    return torch.stack([ux * vx + uy * vy, ux * vy - uy * vx], dim=-1)


def from_agent_frame(vectors: Tensor, axes: Tensor) -> Tensor:
    """The inverse of :func:`to_agent_frame`: ``(..., 2)`` in the frame of ``axes`` -> world, ``x u + y u_perp``."""
    ux, uy = axes[..., 0], axes[..., 1]
    x, y = vectors[..., 0], vectors[..., 1]
    return torch.stack([ux * x - uy * y, uy * x + ux * y], dim=-1)
