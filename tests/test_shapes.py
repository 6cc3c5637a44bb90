"""A_FM / A_GFM of the built-in formations, and the errors for bad ones."""

import math
import re

import pytest
import torch

from formation.task.shapes import BUILTIN_SHAPES, FormationError, make_formation

S2 = math.sqrt(2)


def test_v3_matrices():
    f = make_formation("v", 3, spacing=2.0)
    torch.testing.assert_close(f.a_gfm, torch.tensor([0.0, 2.0, 2.0]))
    expected = torch.tensor([[0, 2, 2], [2, 0, 2 * S2], [2, 2 * S2, 0]])
    torch.testing.assert_close(f.a_fm, expected.float())


def test_x5_matrices():
    f = make_formation("x", 5, spacing=2.0)
    torch.testing.assert_close(f.a_gfm, torch.tensor([0.0, 2.0, 2.0, 2.0, 2.0]))
    # corners at (+-sqrt2, +-sqrt2): neighbours 2 sqrt2 apart, opposite corners 4 apart
    assert f.a_fm[1, 2].item() == pytest.approx(2 * S2)
    assert f.a_fm[1, 3].item() == pytest.approx(4.0)


def test_diamond10_is_a_symmetric_rhombus_outline():
    f = make_formation("diamond", 10, spacing=2.0)
    p = f.offsets
    # on the rhombus |x| + |y| = R, symmetric about the direction of travel (x axis)
    radius = p.abs().sum(-1)
    torch.testing.assert_close(radius, radius[0].expand(10))
    mirrored = p * torch.tensor([1.0, -1.0])
    assert torch.cdist(mirrored, p).min(-1).values.max() < 1e-5
    torch.testing.assert_close(f.a_gfm, p.norm(dim=-1))


@pytest.mark.parametrize("name", sorted(BUILTIN_SHAPES))
def test_every_builtin_is_consistent(name):
    f = make_formation(name, spacing=2.5)
    n = f.n_agents
    torch.testing.assert_close(f.a_fm, f.a_fm.T)
    assert (f.a_fm.diagonal() == 0).all()
    off = f.a_fm[~torch.eye(n, dtype=torch.bool)]
    assert off.min().item() == pytest.approx(2.5, rel=1e-5)  # spacing = closest two slots
    torch.testing.assert_close(f.a_fm, torch.cdist(f.offsets, f.offsets), atol=1e-5, rtol=0)
    assert f.edge_mask.sum().item() == n * (n - 1)  # complete graph by default


def test_paper_counts_are_the_defaults():
    assert [make_formation(s).n_agents for s in ("v", "x", "diamond")] == [3, 5, 10]
    assert make_formation("v", 7).n_agents == 7


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(name="star"), "unknown formation 'star'; known formations: v, x, diamond"),
        (dict(name="v", n_agents=4), "formation 'v' cannot take n_agents = 4; it takes odd N >= 3"),
        (dict(name="x", n_agents=6), "it takes N = 4k + 1 >= 5"),
        (dict(name="diamond", n_agents=7), "it takes even N >= 4"),
        (dict(name="v", spacing=0.5), "spacing = 0.5 is below d_safe = 1"),
        (dict(name="custom", points=[[0, 0], [0, 0], [3, 3]]), "duplicate slots: agents 0 and 1"),
        (dict(name="custom", points=[[0, 0], [0.5, 0], [3, 3]]), "closer than d_safe"),
        (dict(name="custom", a_fm=[[0, 2], [3, 0]], a_gfm=[1, 1]), "A_FM is not symmetric: A_FM[0][1] = 2 but A_FM[1][0] = 3"),
        (dict(name="custom", a_fm=[[0, -2], [-2, 0]], a_gfm=[1, 1]), "non-negative"),
        (dict(name="custom", a_fm=[[0, 2], [2, 0]], a_gfm=[1, 1, 1]), "A_GFM must have one entry per agent"),
        (dict(name="custom"), "needs either 'points' or both"),
        (dict(name="custom", points=[[0, 0], [2, 0]], n_agents=3), "defines 2 agents but n_agents = 3"),
    ],
)
def test_bad_formations_raise_clear_errors(kwargs, message):
    with pytest.raises(FormationError, match=re.escape(message)):
        make_formation(**kwargs)


def test_custom_from_points_has_the_complete_graph():
    f = make_formation("custom", points=[[0, 0], [2, 0], [0, 2]])
    assert f.n_edges == 3 and f.edge_mask[1, 0] and f.edge_mask[1, 2] and not f.edge_mask[1, 1]
    torch.testing.assert_close(f.a_gfm, torch.tensor([0.0, 2.0, 2.0]))
