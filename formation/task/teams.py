"""Teams: which agents fly which formation, fixed for a run or drawn anew every episode.

A ``Team`` holds the formation's matrices and the roles of the agents, unbatched ``(N, ...)`` for
a run with one formation, or batched ``(E, N, ...)`` when every sub-env flies its own team
(``formation.name: mixed``, the generalist of the README). Teams of a mixture are padded to the
largest one: the env has ``N = formation.n_agents`` agent slots, a team of ``n <= N`` agents uses
slots ``0 .. n - 1`` and the others are *absent* (``present`` False): parked far away and apart,
never moving, never observed, never rewarded (their reward is 0, their observation zeros).

``TeamPool`` is the mixture: every (shape, size) pair the config allows, padded once at start-up;
``sample`` draws a shape uniformly, then one of its sizes uniformly, for each sub-env.

Slot assignment (``env.slot_assignment``): ``greedy_assignment`` hands out slots nearest pair first,
``swap_refined_assignment`` then swaps pairs until no swap shortens the summed squared flight
(``formation.task.reassignment`` hands them out again when agents stop: ``env.reassign_on_failure``).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from formation.config.schema import ConfigError, FormationConfig
from formation.task.shapes import BUILTIN_SHAPES, Formation, FormationError, make_formation

__all__ = [
    "Team",
    "TeamPool",
    "fixed_team",
    "greedy_assignment",
    "parked_slots_to_intruders",
    "random_roles",
    "swap_refined_assignment",
    "MIXED",
    "ROLE_COOPERATIVE",
    "ROLE_NONCOOPERATIVE",
    "ROLE_FAILING",
]

MIXED = "mixed"  # formation.name of a mixture of teams
ROLE_COOPERATIVE, ROLE_NONCOOPERATIVE, ROLE_FAILING = 0, 1, 2  # per-episode roles (env.noncooperative_prob, env.failure_prob)


class Team(NamedTuple):
    """A formation and its agents' roles, ``(..., N, ...)``; ``...`` empty or ``(E,)``."""

    a_fm: Tensor  # (..., N, N) desired pairwise distances (0 where absent)
    a_gfm: Tensor  # (..., N) desired distances to the goal
    offsets: Tensor | None  # (..., N, 2) slot offsets from the goal, None for a formation given by matrices
    edges: Tensor  # (..., N, N) bool formation-graph edges between present agents, diagonal False
    present: Tensor  # (..., N) bool: agent slots in use
    noncooperative: Tensor  # (..., N) bool: flown by the paper's script
    failing: Tensor  # (..., N) bool: stop for good at env.fail_step (random roles: the episode's failure step)

    @property
    def active(self) -> Tensor:
        """``(..., N)`` bool: the agents whose rings and edges decide the end of an episode and success."""
        return self.present & ~self.noncooperative & ~self.failing

    @property
    def cooperative(self) -> Tensor:
        """``(..., N)`` bool: the agents that fly a slot, failing ones included (until they stop, they are
        cooperative agents like the others: the start's slots are handed out among all of them)."""
        return self.present & ~self.noncooperative

    @property
    def size(self) -> Tensor:
        """``(...)`` float: the number of present agents (eq. 5-6 divide their weights by it)."""
        return self.present.sum(-1).to(self.a_gfm.dtype)

    def permuted(self, slot_of: Tensor | None) -> "Team":
        """Agent i flies slot ``slot_of[..., i]`` ``(E, N)`` long (a permutation per episode; None: slot i):
        the slot-indexed entries (offsets, A_GFM, A_FM, edges) are reordered, the agents' roles stay."""
        if slot_of is None:
            return self
        n = slot_of.shape[-1]
        batch = slot_of.shape[:-1]
        a_gfm = self.a_gfm.expand(*batch, n).gather(-1, slot_of)
        offsets = None if self.offsets is None else self.offsets.expand(*batch, n, 2).gather(-2, slot_of.unsqueeze(-1).expand(*batch, n, 2))
        rows = slot_of.unsqueeze(-1).expand(*batch, n, n)
        cols = slot_of.unsqueeze(-2).expand(*batch, n, n)
        a_fm = self.a_fm.expand(*batch, n, n).gather(-2, rows).gather(-1, cols)
        edges = self.edges.expand(*batch, n, n).gather(-2, rows).gather(-1, cols)
        return self._replace(a_fm=a_fm, a_gfm=a_gfm, offsets=offsets, edges=edges)

    def with_roles(self, roles: Tensor | None) -> "Team":
        """The team with per-episode roles ``roles`` ``(E, N)`` long (``ROLE_*``) added to its own (None: as is)."""
        if roles is None:
            return self
        return self._replace(noncooperative=self.noncooperative | (roles == ROLE_NONCOOPERATIVE), failing=self.failing | (roles == ROLE_FAILING))

    def index(self, i: Tensor) -> "Team":
        """Rows ``i`` ``(E,)`` of a pool's stacked teams ``(P, ...)`` -> ``(E, ...)``."""
        return Team(*(None if t is None else t[i] for t in self))


def fixed_team(formation: Formation, noncooperative: list[int], failing: list[int], device) -> Team:
    """The one team of a run: ``formation`` with the agents ``noncooperative`` and ``failing`` (indices)."""
    n = formation.n_agents
    agent = torch.arange(n, device=device)
    mask = lambda indices: torch.isin(agent, torch.tensor(list(indices), dtype=torch.long, device=device))  # noqa: E731
    f = formation.to(device)
    return Team(
        a_fm=f.a_fm,
        a_gfm=f.a_gfm,
        offsets=f.offsets,
        edges=f.edge_mask & ~torch.eye(n, dtype=torch.bool, device=device),
        present=torch.ones(n, dtype=torch.bool, device=device),
        noncooperative=mask(noncooperative),
        failing=mask(failing),
    )


class TeamPool:
    """The teams of ``formation.name: mixed``: each shape of ``formation.shapes`` at each size in
    ``formation.min_agents .. formation.n_agents`` that it accepts, padded to ``n_agents`` slots.

    Attributes: ``teams`` (a ``Team`` of stacked ``(P, N, ...)`` tensors), ``names`` (``"v-3"`` ...),
    ``shape_of`` ``(P,)`` shape index of each team.
    """

    def __init__(self, config: FormationConfig, d_safe: float, device="cpu") -> None:
        n_max = config.n_agents
        if n_max is None or not config.shapes:
            raise ConfigError("formation.name = mixed needs formation.n_agents (the largest team) and formation.shapes")
        unknown = [s for s in config.shapes if s not in BUILTIN_SHAPES]
        if unknown:
            raise ConfigError(f"formation.shapes = {list(config.shapes)}: unknown {unknown}; known: {', '.join(BUILTIN_SHAPES)}")
        if not 2 <= config.min_agents <= n_max:
            raise ConfigError(f"need 2 <= formation.min_agents <= formation.n_agents, got {config.min_agents} and {n_max}")
        formations, shape_of = [], []
        for s, shape in enumerate(config.shapes):
            sizes = [n for n in range(config.min_agents, n_max + 1) if BUILTIN_SHAPES[shape].accepts(n)]
            if not sizes:
                raise ConfigError(
                    f"formation.shapes: {shape!r} takes {BUILTIN_SHAPES[shape].counts}, none in "
                    f"{config.min_agents}..{n_max} (formation.min_agents..n_agents)"
                )
            for n in sizes:
                try:
                    formations.append(make_formation(shape, n, config.spacing, d_safe=d_safe))
                except FormationError as err:
                    raise ConfigError(f"formation.shapes: {err}") from None
                shape_of.append(s)
        self.n_agents, self.shapes = n_max, list(config.shapes)
        self.names = [f"{f.name}-{f.n_agents}" for f in formations]
        self.shape_of = torch.tensor(shape_of, device=device)
        self.teams = Team(*(torch.stack(parts) for parts in zip(*(self._padded(f, n_max, device) for f in formations))))

    def to(self, device) -> "TeamPool":
        pool = object.__new__(TeamPool)
        pool.n_agents, pool.shapes, pool.names = self.n_agents, self.shapes, self.names
        pool.shape_of = self.shape_of.to(device)
        pool.teams = Team(*(t.to(device) for t in self.teams))
        return pool

    def padded_formation(self, p: int) -> Formation:
        """Team ``p`` as a ``Formation`` of ``n_agents`` (absent slots: zero rows, no edges)."""
        t = self.teams
        return Formation(f"mixed ({self.names[p]}, ...)", t.a_fm[p], t.a_gfm[p], t.edges[p], t.offsets[p])

    @staticmethod
    def _padded(formation: Formation, n_max: int, device) -> tuple[Tensor, ...]:
        n = formation.n_agents
        f = formation.to(device)
        a_fm = torch.zeros(n_max, n_max, device=device)
        a_fm[:n, :n] = f.a_fm
        edges = torch.zeros(n_max, n_max, dtype=torch.bool, device=device)
        edges[:n, :n] = f.edge_mask & ~torch.eye(n, dtype=torch.bool, device=device)
        pad = lambda t: torch.cat([t, t.new_zeros(n_max - n, *t.shape[1:])])  # noqa: E731
        present = torch.arange(n_max, device=device) < n
        no = torch.zeros(n_max, dtype=torch.bool, device=device)
        return a_fm, pad(f.a_gfm), pad(f.offsets), edges, present, no, no.clone()

    def __len__(self) -> int:
        return len(self.names)

    def sample(self, rng: torch.Generator, e: int) -> Tensor:
        """``(E,)`` team indices: a shape uniformly, then one of its sizes uniformly."""
        device = self.shape_of.device
        shape = torch.randint(len(self.shapes), (e,), generator=rng, device=device)
        of_shape = self.shape_of.unsqueeze(0) == shape.unsqueeze(1)  # (E, P)
        # the largest of P uniform keys, restricted to the shape's teams: one of them, uniformly
        keys = torch.rand(e, len(self), generator=rng, device=device)
        return keys.masked_fill(~of_shape, -1.0).argmax(-1)


def greedy_assignment(starts: Tensor, slots: Tensor, active: Tensor) -> Tensor:
    """``(E, N)`` long: the slot each agent flies, among the ``active`` ``(..., N)`` agents and their slots,
    from ``starts`` ``(E, N, 2)`` and slot positions ``slots`` ``(E, N, 2)``: the nearest free (agent, slot)
    pair first, N rounds. Inactive agents keep their own slot.

    Written by hand: an optimal assignment (scipy's linear_sum_assignment) solves one episode at a
    time; greedy rounds are batched over episodes, and nearest-first already removes most crossings.
    """
    e, n = starts.shape[:2]
    active = active.expand(e, n)
    cost = torch.cdist(starts, slots)  # (E, agent, slot)
    return _greedy_rounds(cost.masked_fill(~(active.unsqueeze(-1) & active.unsqueeze(-2)), float("inf")))


def _greedy_rounds(cost: Tensor) -> Tensor:
    """``(E, agent, slot)`` costs, inf where a pair is not allowed -> ``(E, N)`` slot of each agent: the
    cheapest free pair first; an agent left without a finite pair keeps its own slot.

    Each round takes every pair that is the first minimum of both its row and its column: nearest-first
    takes each such pair (no pair it takes before reaches that row or column more cheaply), so the rounds give
    the sequential greedy's slots exactly, ties included, in far fewer than N rounds (the global first
    minimum is always among them)."""
    e, n = cost.shape[:2]
    cost = cost.clone()
    slot_of = torch.arange(n, device=cost.device).expand(e, n).clone()
    index = torch.arange(n, device=cost.device)
    for _ in range(n):
        row_min, best_slot = cost.min(-1)  # (E, agent): min's index is the first minimum
        col_min, best_agent = cost.min(-2)  # (E, slot)
        take = (best_agent.gather(1, best_slot) == index) & row_min.isfinite()  # (E, agent)
        if not take.any():
            break
        taken = (best_slot.gather(1, best_agent) == index) & col_min.isfinite()  # (E, slot): the same pairs
        slot_of = torch.where(take, best_slot, slot_of)
        cost.masked_fill_(take.unsqueeze(-1) | taken.unsqueeze(-2), float("inf"))
    return slot_of


#: up to this many agents, one swap per round (the best of each episode); beyond, every pair of agents that are
#: each other's best swap in the round: the sequential rounds' slots unchanged for every team trained or carded so
#: far, and a 1,000-agent episode assigned in seconds instead of thousands of rounds of (N, N) work
SEQUENTIAL_SWAPS_UP_TO = 64


def swap_refined_assignment(
    starts: Tensor, slots: Tensor, active: Tensor, slot_of: Tensor, max_rounds: int | None = None, cost: Tensor | None = None
) -> Tensor:
    """``(E, N)`` long: ``slot_of`` ``(E, N)`` (e.g. :func:`greedy_assignment`) improved by swapping the slots
    of two active agents while a swap lowers the summed squared distance from ``starts`` ``(E, N, 2)`` to
    ``slots`` ``(E, N, 2)`` (slot k at ``slots[:, k]``), or the summed ``cost`` ``(E, agent, slot)`` where one is
    given: per round the best swap of each episode, or beyond
    ``SEQUENTIAL_SWAPS_UP_TO`` agents every pair that is each other's best swap (disjoint, so their gains add).

    At the end no swap of two agents lowers that sum. That pairwise condition is all the collision
    argument of CAPT (Turpin, Michael & Kumar 2014) uses: on straight paths flown in the same time, two
    agents whose starts and slots are more than 2 sqrt(2) r apart never come within 2 r. Nearest-first
    greedy has no such property: its last pairs take what is left, across the others' paths. Written by
    hand: the optimal assignment (Hungarian) solves one episode at a time; these rounds are batched over
    episodes (at most ``max_rounds``, default N^2; each lowers the sum, so they end).
    """
    e, n = starts.shape[:2]
    active = active.expand(e, n)
    pair = active.unsqueeze(-1) & active.unsqueeze(-2) & ~torch.eye(n, dtype=torch.bool, device=starts.device)
    cost = torch.cdist(starts, slots).square() if cost is None else cost  # (E, agent, slot)
    tolerance = 1e-9
    if n > SEQUENTIAL_SWAPS_UP_TO:  # float32's rounding of a 1,000-agent circle's squared trips (~1e5) swaps back and forth
        cost = cost.double()
        tolerance = 1e-9 * cost.flatten(1).amax(-1)  # (E,)
    slot_of = slot_of.clone()
    rows = torch.arange(e, device=starts.device)
    agents = torch.arange(n, device=starts.device)
    for _ in range(n * n if max_rounds is None else max_rounds):
        own = cost.gather(2, slot_of.unsqueeze(-1)).squeeze(-1)  # (E, N) each agent's cost on its slot
        theirs = cost.gather(2, slot_of.unsqueeze(1).expand(e, n, n))  # (E, i, j) agent i on j's slot
        gain = own.unsqueeze(-1) + own.unsqueeze(-2) - theirs - theirs.transpose(1, 2)  # (E, i, j), symmetric
        gain = gain.masked_fill(~pair, 0.0)
        best, flat = gain.flatten(1).max(-1)  # (E,): each episode's best swap
        one = best > tolerance
        if not one.any():
            break
        if n > SEQUENTIAL_SWAPS_UP_TO:  # every pair of agents that are each other's best swap (disjoint)
            row_best, partner = gain.max(-1)  # (E, i)
            mutual = (partner.gather(1, partner) == agents) & (row_best > tolerance.unsqueeze(-1))
            slot_of = torch.where(mutual, slot_of.gather(1, partner), slot_of)
            one &= ~mutual.any(-1)  # where a tie hid every mutual pair: the episode's best swap alone
        r, i, j = rows[one], (flat // n)[one], (flat % n)[one]
        slot_i, slot_j = slot_of[r, i], slot_of[r, j]
        slot_of[r, i], slot_of[r, j] = slot_j, slot_i
    return slot_of


def parked_slots_to_intruders(slot_of: Tensor, a_gfm: Tensor, noncooperative: Tensor, active: Tensor, radius: float) -> Tensor:
    """``(E, N)`` long: ``slot_of`` ``(E, N)`` with every slot closer than ``radius`` to the goal (``a_gfm`` ``(..., N)``,
    slot-indexed) that an ``active`` agent holds swapped with the slot of a ``noncooperative`` agent (both ``(..., N)``
    bool) that holds none such. A non-cooperative agent flies to the goal and parks there: a cooperative agent
    sent to a slot within d_safe of it could never take it (a grid's centre slot, a V's apex, an X's centre).

    One swap per episode a round, at most as many rounds as such slots (one or two for shapes whose slots are
    >= d_safe apart); episodes with more such slots than non-cooperative agents keep the rest (the metrics count
    them: ``infeasible_slots``)."""
    e, n = slot_of.shape
    blocked = a_gfm.expand(e, n) < radius  # (E, slot)
    if not bool((blocked.any(-1) & noncooperative.expand(e, n).any(-1)).any()):
        return slot_of
    slot_of = slot_of.clone()
    rows = torch.arange(e, device=slot_of.device)
    for _ in range(int(blocked.sum(-1).max())):
        on_blocked = blocked.gather(1, slot_of)  # (E, agent)
        holder = active.expand(e, n) & on_blocked
        intruder = noncooperative.expand(e, n) & ~on_blocked
        swap = holder.any(-1) & intruder.any(-1)
        if not swap.any():
            break
        h, q = holder.float().argmax(-1)[swap], intruder.float().argmax(-1)[swap]  # the first of each
        r = rows[swap]
        slot_h, slot_q = slot_of[r, h], slot_of[r, q]
        slot_of[r, h], slot_of[r, q] = slot_q, slot_h
    return slot_of


def random_roles(rng: torch.Generator, team: Team, e: int, noncooperative_prob: float, failure_prob: float, max_steps: int) -> tuple[Tensor, Tensor]:
    """Per-episode roles ``(E, N)`` long and failure steps ``(E,)`` long (-1: none).

    With probability ``noncooperative_prob`` one cooperative agent of the episode's ``team`` (drawn
    uniformly) is non-cooperative; with ``failure_prob`` another one fails at a step uniform in
    ``[0, max_steps // 2)``. A team keeps at least two cooperative agents (smaller ones get no role).
    """
    device = team.a_gfm.device
    active = team.active.expand(e, team.a_gfm.shape[-1])
    n = active.shape[-1]
    keys = torch.rand(e, n, generator=rng, device=device).masked_fill(~active, -1.0)
    first, second = keys.topk(2, dim=-1).indices.unbind(-1)  # two distinct cooperative agents
    enough = active.sum(-1) >= 4  # two roles leave >= 2 cooperative
    draw = torch.rand(e, 3, generator=rng, device=device)
    noncoop = (draw[:, 0] < noncooperative_prob) & enough
    failing = (draw[:, 1] < failure_prob) & enough
    roles = torch.zeros(e, n, dtype=torch.long, device=device)
    rows = torch.arange(e, device=device)
    roles[rows[noncoop], first[noncoop]] = ROLE_NONCOOPERATIVE
    roles[rows[failing], second[failing]] = ROLE_FAILING
    fail_at = torch.where(failing, (draw[:, 2] * (max_steps // 2)).long(), torch.full_like(rows, -1))
    return roles, fail_at
