"""The slots handed out again when agents stop (formation.task.reassignment): which slots the formation leaves empty."""

import pytest
import torch

import formation.task.reassignment as reassignment
from formation.task.reassignment import blocked_paths, failure_reassignment, slots_beside
from formation.task.teams import _greedy_rounds, swap_refined_assignment

CLEARANCE = 1.5  # reward.d_near at the defaults


def test_a_path_is_blocked_where_it_passes_a_stopped_agent_closer_than_the_clearance_and_closer_than_it_starts():
    point, present = torch.tensor([[[2.0, 0.0]]]), torch.tensor([[True]])
    starts = torch.tensor([[[0.0, 0.0], [0.0, 0.0], [2.0, 1.2], [2.0, 1.2], [0.0, 1.4]]])
    ends = torch.tensor([[[4.0, 0.0], [0.0, 4.0], [2.0, 5.0], [2.0, -3.0], [4.0, 1.4]]])
    blocked = blocked_paths(starts, ends, point, present, CLEARANCE)  # (1, 5 starts, 5 ends)
    diagonal = blocked[0].diagonal().tolist()
    # through the point; away from it; starting beside it and going away; starting beside it and going past it;
    # passing at 1.4 from a start 2.44 away
    assert diagonal == [True, False, False, True, True]
    assert not blocked_paths(starts, ends, point, torch.tensor([[False]]), CLEARANCE).any()  # an absent point blocks nothing


def test_blocked_paths_in_chunks_of_stopped_agents_equal_one_chunk(monkeypatch):
    g = torch.Generator().manual_seed(0)
    starts, ends, points = (torch.rand(3, 12, 2, generator=g) * 10 for _ in range(3))
    present = torch.rand(3, 12, generator=g) < 0.4
    whole = blocked_paths(starts, ends, points, present, CLEARANCE)
    monkeypatch.setattr(reassignment, "CHUNK_ELEMENTS", 1)  # one stopped agent a chunk
    assert torch.equal(blocked_paths(starts, ends, points, present, CLEARANCE), whole) and whole.any() and not whole.all()


def test_slots_beside_a_stopped_agent():
    slots = torch.tensor([[[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]]])
    points = torch.tensor([[[3.0, 0.0], [0.0, 0.0]]])
    assert slots_beside(slots, points, torch.tensor([[True, False]]), CLEARANCE).tolist() == [[False, True, True]]


def test_a_stopped_agent_takes_the_slot_it_stands_on_and_the_others_share_the_rest():
    slots = torch.tensor([[[0.0, 0.0], [2.0, 0.0], [4.0, 0.0], [6.0, 0.0]]])
    # agent 0 stopped on slot 2; agent 1 scripted; agents 2, 3 fly, beside slots 0 and 1 (their own: 2 and 3)
    positions = torch.tensor([[[4.1, 0.0], [9.0, 9.0], [0.2, 1.0], [2.2, 1.0]]])
    cooperative = torch.tensor([[True, False, True, True]])
    stopped = torch.tensor([[True, False, False, False]])
    slot_of = failure_reassignment(positions, slots, cooperative, stopped, CLEARANCE)
    # the scripted agent keeps slot 1, so slots 0, 2, 3 are shared: the stopped agent on 2, the flying ones 0 and 3
    assert slot_of.tolist() == [[2, 1, 0, 3]]


def test_the_slots_beside_stopped_agents_are_the_ones_left_empty():
    """A line of four slots; agent 0 stopped between slots 1 and 2 (1.0 from each), agent 1 stopped far off. Nearest
    first, agent 1 would take slot 3 and leave a flying agent a slot beside agent 0; here both stopped agents end on
    slots 1 and 2, and the flying agents on 0 and 3."""
    slots = torch.tensor([[[0.0, 0.0], [2.0, 0.0], [4.0, 0.0], [6.0, 0.0]]])
    positions = torch.tensor([[[3.0, 0.0], [10.0, 10.0], [0.0, 2.0], [6.0, 2.0]]])
    cooperative = torch.ones(1, 4, dtype=torch.bool)
    stopped = torch.tensor([[True, True, False, False]])
    slot_of = failure_reassignment(positions, slots, cooperative, stopped, CLEARANCE)
    assert slot_of[0, 2:].tolist() == [0, 3] and sorted(slot_of[0, :2].tolist()) == [1, 2]


def nearest_first(positions, slots, cooperative, stopped):
    """The rule before: the stopped agents take the slots nearest to them first, the flying agents share the rest
    (greedy, then swaps of the squared trips among the flying ones)."""
    cost = torch.cdist(positions, slots)
    cost = torch.where(stopped.unsqueeze(-1), cost, cost + cost.amax((-1, -2), keepdim=True) + 1.0)
    cost = cost.masked_fill(~(cooperative.unsqueeze(-1) & cooperative.unsqueeze(-2)), float("inf"))
    return swap_refined_assignment(positions, slots, cooperative & ~stopped, _greedy_rounds(cost))


@pytest.mark.parametrize("n", [15, 80])  # one swap a round, and the mutual swaps of large teams in float64
def test_no_more_flying_agents_beside_stopped_ones_than_nearest_first_and_every_slot_once(n):
    g = torch.Generator().manual_seed(n)
    e = 64
    slots = torch.stack(torch.meshgrid(torch.arange(n // 5) * 2.0, torch.arange(5) * 2.0, indexing="ij"), -1).reshape(1, -1, 2).expand(e, -1, -1)
    positions = slots + (torch.rand(e, n, 2, generator=g) - 0.5) * 6.0  # on the way in, stopped among the slots
    cooperative = torch.rand(e, n, generator=g) > 0.05
    stopped = (torch.rand(e, n, generator=g) < 0.2) & cooperative
    new = failure_reassignment(positions, slots, cooperative, stopped, CLEARANCE)
    old = nearest_first(positions, slots, cooperative, stopped)
    assert (new.sort(-1).values == torch.arange(n)).all()  # a permutation of the slots
    assert torch.equal(new[~cooperative], torch.arange(n).expand(e, n)[~cooperative])  # the scripted keep their own
    beside = slots_beside(slots, positions, stopped, CLEARANCE)  # (E, slot)
    flying = cooperative & ~stopped
    on_beside = lambda slot_of: (beside.gather(1, slot_of) & flying).sum(-1)  # noqa: E731
    assert (on_beside(new) <= on_beside(old)).all() and (on_beside(new) < on_beside(old)).any()


def test_a_flying_agent_on_a_slot_within_d_safe_of_a_stopped_agent_counts_as_infeasible():
    """A line of five slots, agents 1, 2 and 4 stopped 0.5 beside slots 1 and 2 and on slot 4. Where flying agent 0
    holds slot 1 (episode 0) no one can: the metrics count it; where the stopped agents hold the slots beside them
    (episode 1, the reassignment's choice) nothing is counted."""
    from formation.evaluation.feasibility import slots_beside_stopped

    slots = torch.tensor([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0], [6.0, 0.0], [8.0, 0.0]]).expand(2, 5, 2)
    positions = torch.tensor([[0.0, 3.0], [2.0, 0.5], [4.0, 0.5], [6.0, 3.0], [8.0, 0.0]]).expand(2, 5, 2)
    stopped = torch.tensor([False, True, True, False, True]).expand(2, 5)
    slot_of = torch.tensor([[1, 0, 2, 3, 4], [0, 1, 2, 3, 4]])
    ends = slots.gather(1, slot_of.unsqueeze(-1).expand(2, 5, 2))  # (E, N, 2) each agent's slot
    assert slots_beside_stopped(ends, positions, ~stopped, stopped, d_safe=1.0).tolist() == [1.0, 0.0]
