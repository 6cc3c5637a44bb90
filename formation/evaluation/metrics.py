"""Evaluation metrics: pure functions over a rollout TensorDict.

A rollout from ``formation.evaluation.evaluate.run_episodes`` has batch shape ``(E, T)``: E episodes side by side, T =
``max_steps`` steps, so every sub-env's *first* episode is complete inside it; later steps
(after an episode ended and the env auto-reset) are masked out by :func:`first_episode_mask`.

Per-episode metrics (each ``(E,)``):

* ``success``: at the episode's last step every cooperative agent is within d_wp of its goal
  distance and every formation edge between cooperative agents within d_wp of its length, and
  no cooperative agent came closer than d_safe to another agent (or touched an obstacle) during the episode (two
  non-cooperative or failed agents meeting are not counted: no policy flies either);
* ``goal_reached``: the paper's terminal condition alone (rings) at the last step;
* ``time_to_goal``: steps until the formation condition first held (NaN if never);
* ``final_formation_error`` / ``mean_formation_error``: mean | |p_i - p_j| - A_FM_ij | over
  cooperative edges, at the last step / averaged over the episode's steps;
* ``min_distance``: smallest distance between a cooperative agent and another agent over the episode;
* ``collisions``: contacts, i.e. such pairs closer than d_safe, each counted once per contact;
* ``path_ratio``: path length over the straight start-to-end distance, mean over cooperative agents;
* ``episode_return``: sum over steps of the mean per-agent reward;
* ``final_worst_error``: at the last step, the largest ring error | |p_i - p_g| - A_GFM_i | or edge
  error over cooperative agents: success needs it below d_wp, so its distribution shows how much
  margin the policy keeps (given ``a_gfm``);
* ``obstacle_contacts`` (with obstacles in the rollout): a cooperative agent (a disc of diameter
  d_safe) touching an obstacle, counted once per contact like ``collisions``. With obstacles present, an
  episode with one is no ``success`` (the paper's success has no obstacles; its episodes draw them).
* ``infeasible_slots`` (where the env has non-cooperative agents: ``env.noncooperative``, ``env.noncooperative_prob``;
  or failing ones: ``env.failed_agents``, ``env.failure_prob``): cooperative agents whose slot lies within d_safe of
  the goal, where those agents park (``feasibility.infeasible_slots``), and flying agents whose slot lies within d_safe of
  a stopped agent at the episode's end (``feasibility.slots_beside_stopped``).
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from torch import Tensor

from formation.config.schema import SlotFrame
from formation.evaluation.feasibility import infeasible_slots, slots_beside_stopped
from formation.task.reward import pairwise_distances, slot_targets

__all__ = [
    "first_episode_mask",
    "episode_metrics",
    "scenario_metrics",
    "task_metrics",
    "METRIC_CHUNK_ELEMENTS",
    "summarize",
    "iqm",
    "iqm_ci",
    "METRICS",
    "METRIC_DEFINITIONS",
]

METRICS = (
    "success",
    "goal_reached",
    "time_to_goal",
    "final_formation_error",
    "mean_formation_error",
    "min_distance",
    "collisions",
    "path_ratio",
    "episode_return",
    "final_worst_error",
    "obstacle_contacts",
    "infeasible_slots",
    "scenario_done",
    "episode_length",
)

#: ``metric -> (unit, what it is)``: the definitions beside every table a person reads (``report.html``)
METRIC_DEFINITIONS = {
    "success": ("share of episodes", "strict success: at the last step every ring and formation edge within d_wp, and no contact during the episode"),
    "goal_reached": ("share of episodes", "the paper's terminal condition alone: every agent within d_wp of its goal distance"),
    "time_to_goal": ("steps", "until the formation condition first held (episodes where it never did left out)"),
    "final_formation_error": ("m", "mean | |p_i - p_j| - A_FM_ij | over the formation's edges, at the last step"),
    "mean_formation_error": ("m", "the same, averaged over the episode's steps"),
    "min_distance": ("m", "the smallest distance between a cooperative agent and any other agent"),
    "collisions": ("contacts per episode", "pairs closer than d_safe, each counted once per contact"),
    "path_ratio": ("ratio", "path length over the straight start-to-end distance, mean over cooperative agents"),
    "episode_return": ("reward", "sum over steps of the mean per-agent reward"),
    "final_worst_error": ("m", "the largest ring or edge error at the last step; success needs it below d_wp"),
    "obstacle_contacts": ("contacts per episode", "a cooperative agent touching an obstacle (one fails the episode's success)"),
    "infeasible_slots": (
        "agents per episode",
        "cooperative agents whose slot lies within d_safe of the goal, where non-cooperative agents park, or of a stopped agent",
    ),
    "scenario_done": ("share of episodes", "the episode ended by the scenario's own termination, not the time limit"),
    "episode_length": ("steps", "steps the episode lasted"),
}

#: the metrics' pairwise tensors ``(e, t, N, N)`` hold at most this many elements: episodes, and their steps, are measured in chunks
METRIC_CHUNK_ELEMENTS = 2**24


def first_episode_mask(done: Tensor) -> Tensor:
    """``(E, T)`` done flags -> ``(E, T)`` bool, True on the steps of each env's first episode (its done included)."""
    done = done.long()
    return (done.cumsum(-1) - done) == 0


def _take_last(x: Tensor, last: Tensor) -> Tensor:
    """``x`` ``(E, T, ...)``, ``last`` ``(E,)`` step indices -> ``(E, ...)``."""
    index = last.view(-1, *([1] * (x.ndim - 1))).expand(-1, 1, *x.shape[2:])
    return x.gather(1, index).squeeze(1)


def _pair_chunk(
    positions: Tensor, before: Tensor, a_fm: Tensor, edges: Tensor, counted: Tensor, n_edges: Tensor, d_safe: float
) -> tuple[Tensor, ...]:
    """:func:`pair_step_stats` of ``t`` steps ``(E, t, N, 2)``; ``before`` ``(E, 1, N, N)`` the close pairs of the step before.
    Returns the five ``(E, t)`` statistics and this chunk's last close pairs."""
    if torch.compiler.is_compiling():  # one fused pass over the pairs; cdist is an opaque kernel to the compiler
        pair = torch.linalg.vector_norm(positions.unsqueeze(-2) - positions.unsqueeze(-3), dim=-1)
    else:
        pair = pairwise_distances(positions)  # (E, t, N, N)
    error = (pair - a_fm).abs().masked_fill(~edges, 0.0)
    close = (pair < d_safe) & counted
    previous = torch.cat([before, close[:, :-1]], dim=1)
    return (
        error.sum((-1, -2)) / n_edges,
        error.flatten(-2).amax(-1),
        (close & ~previous).flatten(-2).sum(-1, dtype=pair.dtype),
        close.flatten(-2).any(-1),
        pair.masked_fill(~counted, math.inf).flatten(-2).min(-1).values,
        close[:, -1:],
    )


_compiled_pair_chunk = None


def pair_step_stats(
    positions: Tensor,
    start: Tensor,
    a_fm: Tensor,
    edges: Tensor,
    counted: Tensor,
    d_safe: float,
    chunk_elements: int | None = None,
    compiled: bool = False,
) -> dict[str, Tensor]:
    """What the metrics read of the pairwise distances, per step, each ``(E, T)``: ``edge_error`` (mean | |p_i - p_j| -
    A_FM_ij | over ``edges``), ``worst_edge`` (its max), ``new_contacts`` (``counted`` pairs closer than d_safe that were
    not at the step before; before the first step: at ``start``), ``any_close`` and ``min_distance`` (the closest
    ``counted`` pair: ``counted`` is upper-triangular, the distances symmetric).

    ``positions`` ``(E, T, N, 2)`` after each step, ``start`` ``(E, N, 2)``; ``a_fm``, ``edges``, ``counted``: ``(N, N)`` or
    ``(E, N, N)``. The steps are taken ``t`` at a time with ``E t N^2 <= chunk_elements`` (the contacts carry the
    last step's pairs across), so a 1,000-agent rollout of 2,000 steps needs no ``(E, T, N, N)`` tensor.
    ``compiled``: each chunk through ``torch.compile`` (one fused pass over its pairs instead of about ten; a
    1,000-agent evaluation's metrics would otherwise take longer than its episodes). The steps are padded to whole
    chunks (the last step repeated, its results dropped) so that one shape is compiled."""
    global _compiled_pair_chunk
    e, t, n = positions.shape[:3]
    before = ((pairwise_distances(start) < d_safe) & counted).unsqueeze(1)  # (E, 1, N, N): the pairs close at the start
    a_fm, edges, counted = (x.unsqueeze(1) if x.dim() == 3 else x for x in (a_fm, edges, counted))  # (E, N, N) -> (E, 1, N, N)
    n_edges = edges.sum((-1, -2)).clamp_min(1)  # (E, 1) or ()
    step_chunk = min(t, max(1, (chunk_elements or METRIC_CHUNK_ELEMENTS) // max(1, e * n * n)))
    chunk = _pair_chunk
    if compiled:
        _compiled_pair_chunk = _compiled_pair_chunk or torch.compile(_pair_chunk, dynamic=False)
        chunk = _compiled_pair_chunk
        padding = -t % step_chunk
        positions = torch.cat([positions, positions[:, -1:].expand(e, padding, n, 2)], dim=1) if padding else positions
    names = ("edge_error", "worst_edge", "new_contacts", "any_close", "min_distance")
    out = None  # allocated once: small results kept chunk by chunk between its big temporaries fragment the heap (GBs)
    for s in range(0, positions.shape[1], step_chunk):
        *stats, before = chunk(positions[:, s : s + step_chunk], before, a_fm, edges, counted, n_edges, d_safe)
        if out is None:
            out = [x.new_empty(e, positions.shape[1]) for x in stats]
        for kept, x in zip(out, stats):
            kept[:, s : s + x.shape[1]] = x
    return {name: kept[:, :t] for name, kept in zip(names, out)}


def episode_metrics(
    rollout: TensorDictBase,
    a_fm: Tensor,
    active: Tensor,
    d_safe: float = 1.0,
    edge_mask: Tensor | None = None,
    a_gfm: Tensor | None = None,
    present: Tensor | None = None,
    chunk_elements: int | None = None,
    compiled: bool = False,
) -> dict[str, Tensor]:
    """Per-episode metrics ``(E,)`` of the first episode of every sub-env; see the module docstring.

    ``rollout``: batch ``(E, T)`` with ``("agents", "position")``, ``("next", "agents", "position")``,
    ``("next", "agents", "reward")``, ``("next", "done")``, ``("next", "rings_reached")`` and
    ``("next", "formation_reached")``. ``a_fm`` ``(N, N)``; ``active`` ``(N,)`` bool (cooperative agents).
    With ``a_gfm`` ``(N,)`` and ``"goal"`` in the rollout, also ``final_worst_error``. Each episode
    its own team (a mixture): ``a_fm`` ``(E, N, N)``, ``active`` ``(E, N)``, ``edge_mask`` ``(E, N, N)``,
    ``a_gfm`` ``(E, N)``, and ``present`` ``(E, N)`` (the return averages over present agents).
    ``chunk_elements``: the pairwise tensors are built a few steps at a time, ``(E, t, N, N)`` of at most this
    many elements (default ``METRIC_CHUNK_ELEMENTS``), so that no ``(E, T, N, N)`` tensor is ever whole; ``compiled``:
    through ``torch.compile`` (:func:`pair_step_stats`).
    """
    per_step = (lambda t: t.unsqueeze(1)) if active.dim() == 2 else (lambda t: t)  # (E, ...) -> (E, 1, ...) against (E, T, ...)
    done = rollout["next", "done"].squeeze(-1)
    mask = first_episode_mask(done)  # (E, T)
    last = mask.sum(-1) - 1  # (E,) index of the episode's last step
    steps = mask.float()

    positions = rollout["next", "agents", "position"]  # (E, T, N, 2)
    start = rollout["agents", "position"][:, 0]  # (E, N, 2)
    n = positions.shape[-2]
    eye = torch.eye(n, dtype=torch.bool, device=positions.device)
    edges = (~eye if edge_mask is None else edge_mask & ~eye) & active.unsqueeze(-1) & active.unsqueeze(-2)
    # Pairs with at least one cooperative agent: two scripted agents (the paper's Fig. 7 sends both
    # non-cooperative agents to the goal, where they meet in every episode) are no policy's contact.
    upper = torch.triu(torch.ones(n, n, dtype=torch.bool, device=positions.device), diagonal=1)
    counted = upper & (active.unsqueeze(-1) | active.unsqueeze(-2))  # (N, N) or (E, N, N)
    pairs = pair_step_stats(positions, start, a_fm, edges, counted, d_safe, chunk_elements, compiled)
    edge_error = pairs["edge_error"]  # (E, T)

    reached = rollout["next", "formation_reached"].squeeze(-1) & mask
    first_reach = torch.where(reached.any(-1), reached.float().argmax(-1).float() + 1, torch.full_like(last, math.nan, dtype=torch.float))
    contacts = (pairs["new_contacts"] * mask).sum(-1)  # (E,)
    collided = (pairs["any_close"] & mask).any(-1)
    min_distance = pairs["min_distance"].masked_fill(~mask, math.inf).min(-1).values

    path = torch.cat([start.unsqueeze(1), positions], dim=1)
    step_len = torch.linalg.vector_norm(path[:, 1:] - path[:, :-1], dim=-1) * steps.unsqueeze(-1)  # (E, T, N)
    straight = torch.linalg.vector_norm(_take_last(positions, last) - start, dim=-1)  # (E, N)
    ratio = step_len.sum(1) / straight.clamp_min(1e-3)
    path_ratio = (ratio * active).sum(-1) / active.sum(-1)

    reward = rollout["next", "agents", "reward"].squeeze(-1)  # (E, T, N)
    reward = reward.mean(-1) if present is None else reward.sum(-1) / per_step(present.sum(-1))  # (E, T)
    final_formation = _take_last(rollout["next", "formation_reached"].squeeze(-1), last)
    extra = {}
    if a_gfm is not None and "goal" in rollout.keys():
        ring_error = (torch.linalg.vector_norm(positions - rollout["goal"].unsqueeze(-2), dim=-1) - per_step(a_gfm)).abs()  # (E, T, N)
        worst_ring = ring_error.masked_fill(~per_step(active), 0.0).amax(-1)
        extra["final_worst_error"] = _take_last(torch.maximum(worst_ring, pairs["worst_edge"]), last)
    if "obstacles" in rollout.keys() and rollout["obstacles"].shape[-2]:
        extra["obstacle_contacts"] = obstacle_contacts(start, positions, rollout["obstacles"], per_step(active), mask, d_safe)
    success = final_formation & ~collided
    if "obstacle_contacts" in extra:  # with obstacles present, touching one fails the episode too
        success = success & (extra["obstacle_contacts"] == 0)
    return {
        "success": success.float(),
        "goal_reached": _take_last(rollout["next", "rings_reached"].squeeze(-1), last).float(),
        "time_to_goal": first_reach,
        "final_formation_error": _take_last(edge_error, last),
        "mean_formation_error": (edge_error * steps).sum(-1) / steps.sum(-1),
        "min_distance": min_distance,
        "collisions": contacts.float(),
        "path_ratio": path_ratio,
        "episode_return": (reward * steps).sum(-1),
        **extra,
    }


def obstacle_contacts(start: Tensor, positions: Tensor, obstacles: Tensor, active: Tensor, mask: Tensor, d_safe: float) -> Tensor:
    """``(E,)`` contacts of cooperative agents with obstacles, each counted once per contact.

    ``start`` ``(E, N, 2)``, ``positions`` ``(E, T, N, 2)`` after each step, ``obstacles`` ``(E, T, M, 3)``
    ``(x, y, radius)``, ``active`` ``(N,)`` or ``(E, 1, N)`` bool, ``mask`` ``(E, T)`` the steps counted.
    """

    def touching(p: Tensor, o: Tensor) -> Tensor:  # (..., N, 2), (..., M, 3) -> (..., N, M)
        return torch.cdist(p, o[..., :2]) < o[..., 2].unsqueeze(-2) + d_safe / 2

    now = touching(positions, obstacles) & active.unsqueeze(-1)  # (E, T, N, M)
    before = torch.cat([touching(start, obstacles[:, 0]).unsqueeze(1), now[:, :-1]], dim=1)
    return ((now & ~before).flatten(-2).sum(-1) * mask).sum(-1).float()


def scenario_metrics(rollout: TensorDictBase) -> dict[str, Tensor]:
    """Per-episode metrics ``(E,)`` of a scenario without a task core (``env.scenario=navigation``):
    ``episode_return`` (summed mean per-agent reward), ``episode_length`` (steps) and ``scenario_done``
    (1 where the scenario ended the episode itself before the time limit; navigation: every agent on
    its goal), of the first episode of every sub-env of an ``(E, T)`` rollout."""
    done = rollout["next", "done"].squeeze(-1)
    mask = first_episode_mask(done)
    steps = mask.float()
    last = mask.sum(-1) - 1
    reward = rollout["next", "agents", "reward"].squeeze(-1).mean(-1)  # (E, T)
    return {
        "episode_return": (reward * steps).sum(-1),
        "episode_length": steps.sum(-1),
        "scenario_done": _take_last(rollout["next", "terminated"].squeeze(-1), last).float(),
    }


def task_metrics(rollout: TensorDictBase, task, chunk_elements: int = METRIC_CHUNK_ELEMENTS, compiled: bool = False) -> dict[str, Tensor]:
    """:func:`episode_metrics` of a rollout of ``task`` (a ``formation.task.FormationTask``); of a mixture, with each episode's team;
    with assigned slots, each episode's slots at its end; ``task`` None (a VMAS scenario of VMAS's own): :func:`scenario_metrics`.

    Episodes, and their steps, are measured in chunks whose ``(e, t, N, N)`` pairwise tensors hold at most
    ``chunk_elements`` elements each (every metric is per episode: the chunks change no value), so the memory stays
    that of the rollout. ``compiled``: the pairwise maths through ``torch.compile`` (``env.compile``: at a thousand agents).
    """
    if task is None:
        return scenario_metrics(rollout)
    e = rollout.batch_size[0]
    n = rollout["next", "agents", "position"].shape[-2]
    per_chunk = max(1, chunk_elements // (n * n))  # episodes of which one step's pairs fit
    if e <= per_chunk:
        return _task_metrics(rollout, task, chunk_elements, compiled)
    parts = [_task_metrics(rollout[i : i + per_chunk], task, chunk_elements, compiled) for i in range(0, e, per_chunk)]
    return {name: torch.cat([part[name] for part in parts]) for name in parts[0]}


def _task_metrics(rollout: TensorDictBase, task, chunk_elements: int, compiled: bool) -> dict[str, Tensor]:
    team_index = rollout["team"][:, 0, 0] if "team" in rollout.keys() else None
    slot_of = None
    last = first_episode_mask(rollout["next", "done"].squeeze(-1)).sum(-1) - 1  # (E,) each episode's last step
    if ("agents", "slot") in rollout.keys(True):  # the slots at the episode's end (env.reassign_on_failure changes them)
        slot_of = _take_last(rollout["next", "agents", "slot"], last)
    roles = rollout["agents", "role"][:, 0] if ("agents", "role") in rollout.keys(True) else None
    team = task.episode_team(team_index, slot_of, roles)  # all None: the run's one team
    if team_index is not None or slot_of is not None or roles is not None:  # each episode its own team, slots or roles
        metrics = episode_metrics(
            rollout,
            team.a_fm,
            team.active.expand(team.a_gfm.shape),
            task.d_safe,
            team.edges,
            team.a_gfm,
            team.present.expand(team.a_gfm.shape),
            chunk_elements,
            compiled,
        )
    else:
        metrics = episode_metrics(
            rollout, task.a_fm, task.active, task.d_safe, task.edges, task.formation.a_gfm, chunk_elements=chunk_elements, compiled=compiled
        )
    e, infeasible = rollout.batch_size[0], []  # the key in every chunk where intruders or failures are possible
    if task.config.noncooperative or task.config.noncooperative_prob > 0:
        intruders = (team.present & team.noncooperative).expand(e, -1)  # (E, N)
        infeasible.append(infeasible_slots(team.a_gfm, team.active, intruders, task.d_safe))
    if (task.config.failed_agents or task.config.failure_prob > 0) and team.offsets is not None:
        positions, goal = _take_last(rollout["next", "agents", "position"], last), _take_last(rollout["goal"], last)
        fit = task.rewarder.slot_frame is SlotFrame.fit
        slots = slot_targets(positions, goal, team.offsets, team.active, fit)  # (E, N, 2) each agent's slot at the end
        stopped = (team.present & team.failing).expand(e, -1)  # every failure step falls inside the episode
        infeasible.append(slots_beside_stopped(slots, positions, team.active.expand(e, -1), stopped, task.d_safe))
    if infeasible:
        metrics["infeasible_slots"] = sum(infeasible)
    return metrics


def summarize(metrics: dict[str, Tensor], n_boot: int = 1000, seed: int = 0) -> dict[str, dict[str, float]]:
    """Mean and 95 % bootstrap CI over episodes of each metric (NaNs, e.g. never reached, ignored)."""
    gen = torch.Generator().manual_seed(seed)
    out = {}
    for name, values in metrics.items():
        v = values.detach().double().cpu()
        v = v[~v.isnan()]
        if v.numel() == 0:
            out[name] = {"mean": math.nan, "ci_low": math.nan, "ci_high": math.nan, "n": 0}
            continue
        idx = torch.randint(v.numel(), (n_boot, v.numel()), generator=gen)
        boot = v[idx].mean(-1)
        out[name] = {
            "mean": float(v.mean()),
            "ci_low": float(boot.quantile(0.025)),
            "ci_high": float(boot.quantile(0.975)),
            "n": int(v.numel()),
        }
    return out


def iqm(values: Tensor) -> Tensor:
    """Interquartile mean over the last dimension ``(..., S)`` -> ``(...)``: the mean of what is left
    after ``floor(S / 4)`` values are cut from each end (``scipy.stats.trim_mean(x, 0.25)``, rliable's
    IQM). Written here in torch: rliable and scipy would be two dependency trees for ten lines."""
    s = values.shape[-1]
    cut = s // 4
    return values.sort(-1).values[..., cut : s - cut].mean(-1)


def iqm_ci(values: Tensor, n_boot: int = 2000, seed: int = 0, level: float = 0.95) -> tuple[Tensor, Tensor, Tensor]:
    """IQM over seeds ``(..., S)`` and its percentile bootstrap CI, seeds resampled with replacement
    (rliable's recipe for one task): returns ``(iqm, low, high)``, each ``(...)``."""
    gen = torch.Generator().manual_seed(seed)
    v = values.detach().double().cpu()
    s = v.shape[-1]
    idx = torch.randint(s, (n_boot, s), generator=gen)
    boot = iqm(v[..., idx])  # (..., n_boot)
    tail = (1 - level) / 2
    return iqm(v), boot.quantile(tail, dim=-1), boot.quantile(1 - tail, dim=-1)
