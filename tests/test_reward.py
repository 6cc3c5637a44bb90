"""Eq. 4-7 against hand-computed values, and properties of the reward."""

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from formation.task.reward import (
    formation_reached,
    formation_reward,
    formation_reward_terms,
    goal_distances,
    obstacle_proximity_sums,
    pairwise_distances,
    proximity_sums,
    rings_reached,
    slot_errors,
    slot_targets,
    team_reward_terms,
)

A_FM = torch.tensor([[0.0, 2.0, 2.0], [2.0, 0.0, 2.0], [2.0, 2.0, 0.0]])
A_GFM = torch.tensor([0.0, 2.0, 2.0])
GOAL = torch.zeros(2)
# agent 0 on its ring (|0.2 - 0| < d_wp), agents 1 and 2 off theirs; agents 0 and 2 collide
POS = torch.tensor([[0.2, 0.0], [3.0, 0.0], [0.0, 0.9]])


def test_hand_computed_terms_cover_every_branch():
    terms = formation_reward_terms(POS, GOAL, A_FM, A_GFM)
    n, c = 3, -0.1
    # eq. 5: r_goal on the ring, (C_g / N) |d_g - A_GFM| off it
    expected_goal = [10.0, c / n * abs(3.0 - 2.0), c / n * abs(0.9 - 2.0)]
    # eq. 6: (C_f / N) sum_j | |p_i - p_j| - A_FM_ij |
    d01, d02, d12 = 2.8, math.sqrt(0.2**2 + 0.9**2), math.sqrt(3.0**2 + 0.9**2)
    expected_formation = [
        c / n * (abs(d01 - 2) + abs(d02 - 2)),
        c / n * (abs(d01 - 2) + abs(d12 - 2)),
        c / n * (abs(d02 - 2) + abs(d12 - 2)),
    ]
    # eq. 7: r_collision for every j closer than d_safe = 1 (only the pair 0-2, 0.92 apart)
    expected_collision = [-50.0, 0.0, -50.0]
    torch.testing.assert_close(terms.goal, torch.tensor(expected_goal))
    torch.testing.assert_close(terms.formation, torch.tensor(expected_formation))
    torch.testing.assert_close(terms.collision, torch.tensor(expected_collision))
    total = [g + f + col for g, f, col in zip(expected_goal, expected_formation, expected_collision)]
    torch.testing.assert_close(formation_reward(POS, GOAL, A_FM, A_GFM), torch.tensor(total))


def test_boundaries_are_strict():
    # |d_g - A_GFM| == d_wp exactly is *not* on the ring; distance == d_safe exactly is no collision
    pos = torch.tensor([[0.0, 0.0], [2.5, 0.0], [0.0, 1.0]])
    terms = formation_reward_terms(pos, GOAL, A_FM, A_GFM)
    assert terms.goal[1].item() == pytest.approx(-0.1 / 3 * 0.5)
    assert terms.collision.tolist() == [0.0, 0.0, 0.0]


def test_table1_constants_are_the_defaults_and_can_be_changed():
    custom = formation_reward_terms(POS, GOAL, A_FM, A_GFM, r_goal=1.0, r_collision=-2.0, c_g=-3.0, c_f=-4.0, d_safe=0.5, d_wp=0.1)
    assert custom.goal[0].item() == pytest.approx(-3.0 / 3 * 0.2)  # 0.2 > d_wp = 0.1: off the ring now
    assert custom.collision.tolist() == [0.0, 0.0, 0.0]  # 0.92 > d_safe = 0.5
    d01, d02 = 2.8, math.sqrt(0.85)
    assert custom.formation[0].item() == pytest.approx(-4.0 / 3 * (abs(d01 - 2) + abs(d02 - 2)))


def test_edge_mask_restricts_the_formation_sum():
    mask = torch.tensor([[False, True, False], [True, False, False], [False, False, False]])
    terms = formation_reward_terms(POS, GOAL, A_FM, A_GFM, edge_mask=mask)
    assert terms.formation[2].item() == 0.0
    assert terms.formation[0].item() == pytest.approx(-0.1 / 3 * 0.8)


def test_batched_leading_dimensions_and_batched_matrices():
    pos = torch.randn(4, 5, 3, 2)
    goal = torch.randn(4, 5, 2)
    batched = formation_reward(pos, goal, A_FM.expand(4, 5, 3, 3), A_GFM.expand(4, 5, 3))
    assert batched.shape == (4, 5, 3)
    torch.testing.assert_close(batched[2, 3], formation_reward(pos[2, 3], goal[2, 3], A_FM, A_GFM))


def test_team_conditions_and_team_bonus():
    slots = torch.tensor([[0.0, 0.0], [-math.sqrt(3), 1.0], [-math.sqrt(3), -1.0]])  # equilateral, side 2
    pd, gd = pairwise_distances(slots), goal_distances(slots, GOAL)
    active = torch.ones(3, dtype=torch.bool)
    assert rings_reached(gd, A_GFM, active) and formation_reached(pd, gd, A_FM, A_GFM, active)
    # rings hold but the wings sit on the same side: formation edge 1-2 is wrong
    wrong = torch.tensor([[0.0, 0.0], [0.0, 2.0], [2.0, 0.0]])
    pdw, gdw = pairwise_distances(wrong), goal_distances(wrong, GOAL)
    assert rings_reached(gdw, A_GFM, active) and not formation_reached(pdw, gdw, A_FM, A_GFM, active)
    # ... unless agent 2 is inactive (non-cooperative)
    assert formation_reached(pdw, gdw, A_FM, A_GFM, torch.tensor([True, True, False]))

    team = team_reward_terms(pd, gd, A_FM, A_GFM, torch.tensor(True))
    assert team.goal.tolist() == pytest.approx([10.0, 10.0, 10.0])  # bonus, shaping is 0 on the slots
    off = team_reward_terms(pdw, gdw, A_FM, A_GFM, torch.tensor(False))
    # no bonus for sitting on one's own ring: only the shaping term, here 0 on exact rings
    assert off.goal.tolist() == pytest.approx([0.0, 0.0, 0.0])
    assert off.formation[1].item() < 0


coords = st.floats(-20, 20, allow_nan=False, allow_infinity=False, width=32)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(coords, coords), min_size=2, max_size=8), st.randoms(use_true_random=False))
def test_reward_is_finite_and_collision_term_is_symmetric(points, rnd):
    pos = torch.tensor(points)
    n = pos.shape[0]
    a_fm = torch.rand(n, n)
    a_fm = (a_fm + a_fm.T) * (1 - torch.eye(n))
    a_gfm = torch.rand(n)
    terms = formation_reward_terms(pos, torch.zeros(2), a_fm, a_gfm)
    assert torch.isfinite(terms.total()).all()
    # every colliding pair is penalised on both sides: the team's collision sum is an even multiple of r_collision
    pairs = terms.collision.sum() / -50.0
    assert pairs.item() == pytest.approx(2 * round(pairs.item() / 2))
    # relabelling agents relabels the collision term
    perm = list(range(n))
    rnd.shuffle(perm)
    perm = torch.tensor(perm)
    permuted = formation_reward_terms(pos[perm], torch.zeros(2), a_fm[perm][:, perm], a_gfm[perm])
    torch.testing.assert_close(permuted.collision, terms.collision[perm])


def _rotate(points, theta):
    c, s = math.cos(theta), math.sin(theta)
    return torch.stack([c * points[..., 0] - s * points[..., 1], s * points[..., 0] + c * points[..., 1]], -1)


def test_slot_targets_fit_the_rotation_and_world_frame_does_not():
    offsets = torch.tensor([[0.0, 0.0], [-1.0, 1.0], [-1.0, -1.0]])
    goal = torch.tensor([3.0, -1.0])
    on_slots = goal + _rotate(offsets, 0.9)  # the formation, turned 0.9 rad about the goal
    assert slot_errors(on_slots, goal, offsets).max() < 1e-5
    # world frame: slot 1 sits at goal + (-1, 1), sqrt(2) from the goal like the rotated agent
    expected = torch.linalg.vector_norm(on_slots - (goal + offsets), dim=-1)
    torch.testing.assert_close(slot_errors(on_slots, goal, offsets, fit_rotation=False), expected)
    assert expected[1] > 0.8  # 2 sqrt(2) sin(0.45)


def test_slot_fit_is_least_squares_and_ignores_inactive_agents():
    offsets = torch.tensor([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    goal = torch.zeros(2)
    positions = _rotate(offsets, 0.3) + torch.tensor([[0.0, 0.0], [0.0, 0.0], [5.0, 5.0]])  # agent 2 astray
    active = torch.tensor([True, True, False])
    targets = slot_targets(positions, goal, offsets, active)
    torch.testing.assert_close(targets[:2], positions[:2])  # the fit follows the two active agents only
    # the fitted angle minimises the squared slot errors: small turns only increase them
    best = (slot_errors(positions, goal, offsets) ** 2).sum()
    for turn in (-0.01, 0.01):
        moved = (torch.linalg.vector_norm(positions - _rotate(slot_targets(positions, goal, offsets), turn), dim=-1) ** 2).sum()
        assert moved > best


def test_near_miss_ramp_is_zero_outside_d_near_one_at_d_safe_and_linear_between():
    positions = torch.tensor([[0.0, 0.0], [1.2, 0.0], [0.0, 3.0], [0.0, 3.5]])  # 0-1 at 1.2, 2-3 at 0.5
    near = proximity_sums(pairwise_distances(positions), d_safe=1.0, d_near=1.5)
    # (1.5 - 1.2) / 0.5 = 0.6 for the pair 0-1; the pair 2-3 is inside d_safe: capped at 1
    torch.testing.assert_close(near, torch.tensor([0.6, 0.6, 1.0, 1.0]))


def test_the_obstacle_ramp_is_zero_beyond_the_margin_one_at_contact_and_linear_between():
    # one obstacle of radius 0.5 at the origin: contact below 0.5 + d_safe / 2 = 1.0, the ramp from 1.5 (the margin, 0.5, more)
    distance = torch.tensor([[[0.8], [1.2], [1.5], [3.0]]])  # (E, N, M): inside, on the ramp, at its edge, far
    near = obstacle_proximity_sums(distance, torch.tensor([[0.5]]), d_safe=1.0, margin=0.5)
    torch.testing.assert_close(near, torch.tensor([[1.0, 0.6, 0.0, 0.0]]))
