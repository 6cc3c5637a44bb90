"""Teams of a mixture (formation.name: mixed): the pool, padded agents, and that a team inside a
mixture is the same task as that team alone."""

import dataclasses
import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from formation.config.paper import paper_env, paper_reward
from formation.config.schema import ConfigError, FormationConfig
from formation.envs.native import FormationEnv
from formation.evaluation.evaluate import run_episodes
from formation.evaluation.metrics import task_metrics
from formation.task.shapes import make_formation
from formation.task.teams import TeamPool, greedy_assignment, swap_refined_assignment

TEAM_SLOT = paper_reward(name="team_slot", c_f=-1.0, c_g=-1.0, goal_bonus="team", termination="ring_and_formation", c_slot=-1.0)
SLOT_OBS = paper_env(observation="slot", observed_neighbours=4)
SHAPES = ["v", "x", "diamond", "line", "circle", "grid"]


def pool(n_agents=12, shapes=SHAPES, min_agents=3):
    config = FormationConfig(name="mixed", n_agents=n_agents, shapes=list(shapes), min_agents=min_agents)
    return TeamPool(config, d_safe=1.0)


def mixed_env(num_envs=16, **kw):
    return FormationEnv(pool(**kw), SLOT_OBS, TEAM_SLOT, num_envs=num_envs, seed=0)


def test_pool_holds_every_size_each_shape_accepts_padded():
    p = pool(n_agents=10)
    assert p.names[:4] == ["v-3", "v-5", "v-7", "v-9"] and "x-9" in p.names and "diamond-10" in p.names and "x-13" not in p.names
    i = p.names.index("v-5")
    v5 = make_formation("v", 5)
    present = p.teams.present[i]
    assert present.tolist() == [True] * 5 + [False] * 5
    torch.testing.assert_close(p.teams.a_fm[i, :5, :5], v5.a_fm)
    assert (p.teams.a_fm[i, 5:] == 0).all() and not p.teams.edges[i, 5:].any() and not p.teams.edges[i, :, 5:].any()
    torch.testing.assert_close(p.teams.offsets[i, :5], v5.offsets)


def test_pool_draws_shapes_uniformly_then_sizes():
    p = pool()
    index = p.sample(torch.Generator().manual_seed(0), 60000)
    per_shape = torch.bincount(p.shape_of[index], minlength=len(SHAPES)).float() / 60000
    torch.testing.assert_close(per_shape, torch.full((6,), 1 / 6), atol=0.01, rtol=0)
    x = [k for k, name in enumerate(p.names) if name.startswith("x-")]  # x-5, x-9: half of the X draws each
    share = torch.bincount(index, minlength=len(p))[x].float()
    assert abs(share[0] / share.sum() - 0.5) < 0.03


@pytest.mark.parametrize(
    "config, message",
    [
        (dict(shapes=["v", "hexagon"]), "unknown \\['hexagon'\\]"),
        (dict(shapes=["x"], n_agents=4), "'x' takes N = 4k \\+ 1"),
        (dict(shapes=[], n_agents=12), "needs formation.n_agents"),
        (dict(min_agents=1), "min_agents"),
    ],
)
def test_bad_mixtures_are_named(config, message):
    base = dict(shapes=SHAPES, n_agents=12, min_agents=3)
    with pytest.raises(ConfigError, match=message):
        pool(**{**base, **config})


def test_mixture_needs_the_slot_observation():
    with pytest.raises(ConfigError, match="needs env.observation = slot"):
        FormationEnv(pool(), paper_env(observation="paper"), TEAM_SLOT, num_envs=2)


def test_mixed_env_specs_and_absent_agents():
    env = mixed_env()
    check_env_specs(env)
    rollout = env.rollout(20)  # random actions
    present = env.task.pool.teams.present[rollout["team"][:, 0, 0]]  # (E, N), one episode each (no done in 20 steps)
    absent = ~present
    positions = rollout["next", "agents", "position"]
    assert (positions[:, 0] == positions[:, -1])[absent].all(), "absent agents never move"
    assert (rollout["next", "agents", "reward"].squeeze(-1).transpose(0, 1)[:, absent] == 0).all()
    assert (rollout["next", "agents", "observation"].transpose(0, 1)[:, absent] == 0).all()
    flags = rollout["next", "agents", "observation"][..., 12:16]  # the 4 present flags
    n = present.sum(-1)  # a present agent has min(4, n - 1) present neighbours
    expected = torch.minimum(n - 1, torch.tensor(4)).unsqueeze(-1).expand_as(present)
    assert (flags.sum(-1)[:, 0][present] == expected[present]).all()
    metrics = task_metrics(run_episodes(env, None, seed=0), env.task)
    assert metrics["collisions"].isfinite().all() and (metrics["min_distance"] < 100).all()


def test_a_team_in_a_mixture_is_that_team_alone():
    """Same positions, same goal: the mixture's V-5 (padded to 12) pays, sees and ends as V-5 alone."""
    mixed = mixed_env(num_envs=4)
    alone = FormationEnv(make_formation("v", 5), SLOT_OBS, TEAM_SLOT, num_envs=4, seed=0)
    mixed.reset()
    alone.reset()
    v5 = mixed.task.pool.names.index("v-5")
    mixed._team_index = torch.full((4,), v5)
    mixed._positions = mixed.task.parking.expand(4, 12, 2).clone()  # where absent agents stand
    mixed._positions[:, :5] = alone._positions
    mixed._goal = alone._goal.clone()
    action = torch.randn(4, 12, 2)
    a = mixed.step(TensorDict({("agents", "action"): action}, [4]))["next"]
    b = alone.step(TensorDict({("agents", "action"): action[:, :5]}, [4]))["next"]
    torch.testing.assert_close(a["agents", "reward"][:, :5], b["agents", "reward"])
    torch.testing.assert_close(a["agents", "observation"][:, :5], b["agents", "observation"])
    torch.testing.assert_close(a["agents", "position"][:, :5], b["agents", "position"])
    assert (a["done"] == b["done"]).all() and (a["formation_reached"] == b["formation_reached"]).all()


def test_greedy_assignment_is_a_permutation_of_the_active_agents_nearest_first():
    starts = torch.tensor([[[0.0, 0.0], [10.0, 0.0], [5.0, 5.0]]])
    slots = torch.tensor([[[9.0, 0.0], [5.0, 4.0], [1.0, 0.0]]])
    assert greedy_assignment(starts, slots, torch.ones(3, dtype=torch.bool)).tolist() == [[2, 0, 1]]
    # an agent outside the mask (non-cooperative, absent) keeps its own slot, the others share the rest
    assert greedy_assignment(starts, slots, torch.tensor([True, False, True])).tolist() == [[2, 1, 0]]
    many = greedy_assignment(torch.randn(64, 12, 2), torch.randn(64, 12, 2), torch.ones(12, dtype=torch.bool))
    assert (many.sort(-1).values == torch.arange(12)).all()


def sequential_greedy(cost):
    """The definition, one pair per round: the first cheapest free (agent, slot) pair of ``cost`` ``(agent, slot)``."""
    cost, n = cost.clone(), cost.shape[0]
    slot_of = list(range(n))
    while cost.isfinite().any():
        agent, slot = divmod(int(cost.flatten().argmin()), n)
        slot_of[agent] = slot
        cost[agent, :], cost[:, slot] = math.inf, math.inf
    return slot_of


@pytest.mark.parametrize("integers", [False, True])  # integer positions: ties everywhere
def test_greedy_assignment_in_rounds_hands_out_the_slots_the_one_pair_at_a_time_definition_does(integers):
    gen = torch.Generator().manual_seed(1)
    for n in (2, 7, 30, 90):
        draw = (lambda: torch.randint(0, 4, (16, n, 2), generator=gen).float()) if integers else (lambda: torch.randn(16, n, 2, generator=gen))  # noqa: B023 (called at once)
        starts, slots, active = draw(), draw(), torch.rand(16, n, generator=gen) > 0.2
        rounds = greedy_assignment(starts, slots, active)
        cost = torch.cdist(starts, slots).masked_fill(~(active.unsqueeze(-1) & active.unsqueeze(-2)), math.inf)
        assert rounds.tolist() == [sequential_greedy(c) for c in cost]


def test_swap_refinement_of_a_large_team_swaps_many_pairs_a_round_and_ends_pair_stable():
    """Beyond SEQUENTIAL_SWAPS_UP_TO agents the rounds swap every mutual best pair: still a permutation that
    no pair swap improves, cheaper than greedy's."""
    from formation.task.teams import SEQUENTIAL_SWAPS_UP_TO

    gen = torch.Generator().manual_seed(2)
    n = SEQUENTIAL_SWAPS_UP_TO + 16
    starts, slots = torch.rand(4, n, 2, generator=gen) * 20, torch.rand(4, n, 2, generator=gen) * 20 + 8
    active = torch.ones(n, dtype=torch.bool)
    greedy = greedy_assignment(starts, slots, active)
    swapped = swap_refined_assignment(starts, slots, active, greedy)
    assert (swapped.sort(-1).values == torch.arange(n)).all()
    after = squared_cost(starts, slots, swapped)
    assert (after < squared_cost(starts, slots, greedy) - 1e-3).all()
    cost = torch.cdist(starts, slots).square()
    own = cost.gather(2, swapped.unsqueeze(-1)).squeeze(-1)  # (E, N)
    theirs = cost.gather(2, swapped.unsqueeze(1).expand(4, n, n))  # (E, i, j): agent i on j's slot
    gain = own.unsqueeze(-1) + own.unsqueeze(-2) - theirs - theirs.transpose(1, 2)
    assert gain.max() <= 1e-3 * after.max()  # no swap of two agents lowers the sum


def test_swap_refinement_of_a_1000_agent_circle_ends():
    """Its squared trips are ~1e5: in float32 the rounding of the gains swapped a pair back and forth for N^2 rounds."""
    n, gen = 1000, torch.Generator().manual_seed(0)
    g = math.ceil(math.sqrt(2 * n))
    cells = torch.rand(4, g * g, generator=gen).argsort(-1)[:, :n]
    starts = torch.stack([cells % g, cells // g], -1).float() * 2 - (g - 1)
    slots = make_formation("circle", n).offsets.expand(4, n, 2) + 6.0
    active = torch.ones(n, dtype=torch.bool)
    swapped = swap_refined_assignment(starts, slots, active, greedy_assignment(starts, slots, active), max_rounds=150)
    assert torch.equal(swapped, swap_refined_assignment(starts, slots, active, swapped, max_rounds=1))  # stable within 150 rounds


def squared_cost(starts, slots, slot_of):
    """``(E,)`` summed squared distance of each agent's start to its assigned slot."""
    return (starts - slots.gather(1, slot_of.unsqueeze(-1).expand(-1, -1, 2))).square().sum((-1, -2))


def test_swap_refinement_uncrosses_the_paths_greedy_leaves():
    # greedy takes the nearest pair (agent 0 -> slot 1, 0.96 away) and leaves agent 1 to fly through agent 0
    # to slot 0; swapping them costs 1.1 + 2.25 squared instead of 0.92 + 12.25
    starts = torch.tensor([[[1.05, 0.1], [3.5, 0.0]]])
    slots = torch.tensor([[[0.0, 0.0], [2.0, 0.0]]])
    active = torch.ones(2, dtype=torch.bool)
    greedy = greedy_assignment(starts, slots, active)
    assert greedy.tolist() == [[1, 0]]
    assert swap_refined_assignment(starts, slots, active, greedy).tolist() == [[0, 1]]


def test_swap_refinement_is_a_permutation_no_pair_swap_improves_and_inactive_agents_keep_their_slot():
    gen = torch.Generator().manual_seed(0)
    starts, slots = torch.rand(128, 9, 2, generator=gen) * 10, torch.rand(128, 9, 2, generator=gen) * 10
    active = torch.ones(9, dtype=torch.bool)
    active[4] = False
    greedy = greedy_assignment(starts, slots, active)
    swapped = swap_refined_assignment(starts, slots, active, greedy)
    assert (swapped.sort(-1).values == torch.arange(9)).all() and (swapped[:, 4] == 4).all()
    before, after = squared_cost(starts, slots, greedy), squared_cost(starts, slots, swapped)
    assert (after <= before + 1e-4).all() and (after < before - 1e-4).float().mean() > 0.5  # greedy is rarely pair-stable
    for i in range(9):  # the stopping condition: no swap of two active agents lowers the sum
        for j in range(i + 1, 9):
            if active[i] and active[j]:
                other = swapped.clone()
                other[:, [i, j]] = other[:, [j, i]]
                assert (squared_cost(starts, slots, other) >= after - 1e-4).all()


def test_reassign_on_failure_frees_the_slot_a_stopped_agent_blocks():
    """X-5, agent 4 stops at step 2 standing on agent 0's slot: from that step agent 4 holds slot 0 and
    the others the rest, and the team placed on them holds the formation (success follows the new slots)."""
    config = dataclasses.replace(SLOT_OBS, slot_assignment="greedy", failed_agents=[4], fail_step=2, reassign_on_failure=True)
    env = FormationEnv(make_formation("x", 5), config, dataclasses.replace(TEAM_SLOT, slot_frame="world"), num_envs=8, seed=0)
    check_env_specs(env)
    td = env.reset()
    before = td["agents", "slot"].clone()
    zero = TensorDict({("agents", "action"): torch.zeros(8, 5, 2)}, [8])
    env.step(zero)  # step 0 -> 1: nothing stops
    assert (env._slot_of == before).all()
    slots = env._goal.unsqueeze(1) + env.task.team.offsets  # (E, N, 2) slot k at [:, k] (world frame)
    blocked = before[:, 0]  # agent 0's slot
    positions = env._positions.clone()
    positions[:, 4] = slots[torch.arange(8), blocked]  # agent 4 stands on it when it stops
    env._positions = positions
    env.step(zero)  # step 1 -> 2
    out = env.step(zero)  # step 2: agent 4 stops, the slots are assigned again
    slot_of = out["next", "agents", "slot"]
    assert (slot_of[:, 4] == blocked).all() and (slot_of.sort(-1).values == torch.arange(5)).all()
    team = env.team
    env._positions = torch.where(team.active.unsqueeze(-1), env._goal.unsqueeze(1) + team.offsets, env._positions)
    assert env.step(zero)["next", "formation_reached"].all()


def test_reassign_on_failure_needs_assigned_slots():
    config = dataclasses.replace(SLOT_OBS, failed_agents=[4], fail_step=2, reassign_on_failure=True)
    with pytest.raises(ConfigError, match="env.reassign_on_failure .* needs env.slot_assignment = greedy or swap"):
        FormationEnv(make_formation("x", 5), config, TEAM_SLOT, num_envs=2, seed=0)


def test_assigned_slots_shorten_the_flight_and_metrics_follow_them():
    """V-5 with greedy assignment: the summed start-to-slot distance falls, and an episode placed on its
    assigned slots counts as the formation (the metrics read each episode's assignment)."""
    fixed = FormationEnv(make_formation("v", 5), SLOT_OBS, TEAM_SLOT, num_envs=256, seed=0)
    greedy = FormationEnv(make_formation("v", 5), dataclasses.replace(SLOT_OBS, slot_assignment="greedy"), TEAM_SLOT, num_envs=256, seed=0)
    check_env_specs(greedy)
    fixed.set_seed(0)
    greedy.set_seed(0)
    a, b = fixed.reset(), greedy.reset()
    torch.testing.assert_close(a["agents", "position"], b["agents", "position"])  # the same episodes
    slots = greedy.task.start_slots(b["agents", "position"], b["goal"], greedy.task.team)
    own = (b["agents", "position"] - slots).norm(dim=-1).sum(-1)
    assigned = (b["agents", "position"] - slots.gather(1, b["agents", "slot"].unsqueeze(-1).expand(-1, -1, 2))).norm(dim=-1).sum(-1)
    assert (assigned <= own + 1e-4).float().mean() > 0.9 and assigned.mean() < 0.9 * own.mean()  # measured 0.93, 0.87
    team = greedy.team
    greedy._positions = b["goal"].unsqueeze(1) + team.offsets  # every agent on its assigned slot
    out = greedy.step(TensorDict({("agents", "action"): torch.zeros(256, 5, 2)}, [256]))
    assert out["next", "formation_reached"].all()
    swap = FormationEnv(make_formation("v", 5), dataclasses.replace(SLOT_OBS, slot_assignment="swap"), TEAM_SLOT, num_envs=256, seed=0)
    check_env_specs(swap)
    swap.set_seed(0)
    c = swap.reset()
    torch.testing.assert_close(c["agents", "position"], b["agents", "position"])
    assert (
        squared_cost(c["agents", "position"], slots, c["agents", "slot"]) <= squared_cost(b["agents", "position"], slots, b["agents", "slot"]) + 1e-4
    ).all()


def test_random_roles_one_scripted_and_one_failing_agent_per_episode():
    config = dataclasses.replace(SLOT_OBS, noncooperative_prob=1.0, failure_prob=1.0, max_steps=40)
    env = FormationEnv(make_formation("x", 5), config, TEAM_SLOT, num_envs=64, seed=0)
    check_env_specs(env)
    env.set_seed(0)
    rollout = env.rollout(40, break_when_any_done=False)  # random actions: no episode ends (a collision-free X in 40 random steps is unlikely)
    roles = rollout["agents", "role"][:, 0]  # (E, N)
    assert ((roles == 1).sum(-1) == 1).all() and ((roles == 2).sum(-1) == 1).all()
    assert (rollout["agents", "role"] == roles.unsqueeze(1)).all(), "roles hold for the episode"
    positions = torch.cat([rollout["agents", "position"][:, :1], rollout["next", "agents", "position"]], dim=1)  # (E, T + 1, N, 2)
    speed = (positions[:, 1:] - positions[:, :-1]).norm(dim=-1) / 0.1  # (E, T, N)
    scripted = speed.transpose(1, 2)[roles == 1]  # (E, T): constant speed 1 until the goal
    assert ((scripted - 1.0).abs() < 1e-3).float().mean() > 0.9
    failing = speed.transpose(1, 2)[roles == 2]  # (E, T): stopped from its failure step on
    steps = torch.arange(40)
    stopped = steps.unsqueeze(0) >= env._fail_at.unsqueeze(1)
    assert (env._fail_at >= 0).all() and (env._fail_at < 20).all()
    assert (failing[stopped] == 0).all() and (failing[~stopped] > 0).float().mean() > 0.9
    # whose action each step replaced: the scripted agent every step, the failing one from its failure step on
    overridden = rollout["next", "agents", "overridden"].transpose(1, 2)  # (E, N, T)
    assert overridden[roles == 1].all() and (overridden[roles == 2] == stopped).all() and not overridden[roles == 0].any()
    assert not rollout["agents", "overridden"][:, 0].any(), "a reset's: nobody has flown yet"
    # the episodes' success ignores both: the metrics read the roles
    team = env.task.episode_team(None, None, roles)
    assert (team.active.sum(-1) == 3).all()


def test_a_slot_where_the_intruders_park_goes_to_an_intruder():
    """A non-cooperative agent flies to the goal and parks there: the grid's centre slot (on the goal) goes to it,
    not to a cooperative agent that could never take it; the others keep a full assignment (a permutation)."""
    from formation.task.teams import parked_slots_to_intruders

    grid = make_formation("grid", 9)
    centre = int(grid.a_gfm.argmin())
    assert float(grid.a_gfm[centre]) < 1.0
    slot_of = torch.stack([torch.arange(9), torch.arange(9).roll(1), torch.arange(9)])  # (3, 9): agent 4 / 5 / 4 on the centre
    intruders = torch.zeros(3, 9, dtype=torch.bool)
    intruders[0, 0] = intruders[1, 8] = True  # episode 2: no intruder
    active = ~intruders
    fixed = parked_slots_to_intruders(slot_of, grid.a_gfm, intruders, active, radius=1.0)
    assert fixed[0, 0] == centre and fixed[1, 8] == centre and torch.equal(fixed[2], slot_of[2])
    assert fixed[0, 4] == 0 and fixed[1, 5] == slot_of[1, 8]  # the two swapped their slots
    assert all(sorted(row.tolist()) == list(range(9)) for row in fixed)
    # the metric: with the swap no slot is infeasible; on fixed slots (no swap) the centre's holder is counted
    from formation.evaluation.feasibility import infeasible_slots

    a_gfm_of = lambda s: grid.a_gfm[s]  # noqa: E731  (each agent's slot's A_GFM)
    assert infeasible_slots(a_gfm_of(fixed), active, intruders, 1.0).tolist() == [0.0, 0.0, 0.0]
    assert infeasible_slots(a_gfm_of(slot_of), active, intruders, 1.0).tolist() == [1.0, 1.0, 0.0]


def test_intruders_parked_inside_a_grid_leave_no_infeasible_slot_in_an_evaluation():
    """Swap slots with agent 0 non-cooperative on grid-9: every episode's centre slot is agent 0's (0 infeasible);
    on fixed slots agent 4 holds it in every episode (1 infeasible, which the metrics report)."""
    for assignment, expected in (("swap", 0.0), ("fixed", 1.0)):
        env = FormationEnv(
            make_formation("grid", 9),
            dataclasses.replace(SLOT_OBS, slot_assignment=assignment, noncooperative=[0], max_steps=5),
            TEAM_SLOT,
            num_envs=8,
            seed=0,
        )
        metrics = task_metrics(run_episodes(env, None, seed=1), env.task)
        assert metrics["infeasible_slots"].tolist() == [expected] * 8, assignment


@pytest.mark.parametrize("assignment", ["greedy", "swap"])
def test_a_failing_agent_gets_its_start_slot_like_any_cooperative_agent(assignment):
    """Until it stops, a failing agent is one of the team: the start's slots are handed out among all the
    cooperative agents, failing ones included. (It kept its own index's slot, wherever that lay: circle-50 with
    ten failing agents crossed the team, 2.1 contacts an episode, 17.5 % success.)"""
    config = dataclasses.replace(SLOT_OBS, slot_assignment=assignment)
    failing = dataclasses.replace(config, failed_agents=[0, 3, 6], fail_step=-1)
    slots = {}
    for name, c in (("none", config), ("failing", failing)):
        env = FormationEnv(make_formation("circle", 12), c, TEAM_SLOT, num_envs=64, seed=0)
        env.set_seed(0)
        slots[name] = env.reset()["agents", "slot"]
    assert (slots["failing"] == slots["none"]).all()  # the same nearest-first slots, whoever will fail
    assert (slots["none"][:, [0, 3, 6]] != torch.tensor([0, 3, 6])).any()  # not their own index's slot
