"""FormationEnv: specs, dynamics, episodes, resets, seeding, scripted agents, config errors."""

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from formation.config.paper import paper_env, paper_reward
from formation.config.schema import ConfigError, ObstacleConfig
from formation.envs.native import FormationEnv, observation_dim
from formation.task.reward import formation_reward, slot_errors
from formation.task.shapes import BUILTIN_SHAPES, make_formation

TEAM = paper_reward(name="team", c_f=-1.0, c_g=-1.0, goal_bonus="team", termination="ring_and_formation")


def v3_env(**kw):
    return FormationEnv(make_formation("v"), paper_env(), kw.pop("reward", paper_reward()), seed=kw.pop("seed", 0), **kw)


def place(env, positions, goal=None):
    """Put every sub-env in the given state: positions (N, 2) or (E, N, 2)."""
    env._positions = torch.as_tensor(positions, dtype=torch.float32).expand_as(env._positions).clone()
    if goal is not None:
        env._goal = torch.as_tensor(goal, dtype=torch.float32).expand_as(env._goal).clone()


def zero_action(env):
    return TensorDict({("agents", "action"): torch.zeros(*env.batch_size, env.n_agents, 2)}, env.batch_size)


@pytest.mark.parametrize("name", sorted(BUILTIN_SHAPES))
@pytest.mark.parametrize("mode", ["paper", "slot"])
@pytest.mark.parametrize("num_envs", [1, 64])
def test_check_env_specs(name, mode, num_envs):
    env = FormationEnv(make_formation(name), paper_env(), paper_reward(), num_envs=num_envs, observation=mode, seed=1)
    check_env_specs(env, seed=0)
    n = env.n_agents
    assert env.full_observation_spec["agents", "observation"].shape == (num_envs, n, observation_dim(n, mode))
    assert env.full_action_spec["agents", "action"].shape == (num_envs, n, 2)
    assert env.full_reward_spec["agents", "reward"].shape == (num_envs, n, 1)
    assert env.full_done_spec["done"].shape == (num_envs, 1)
    action = env.full_action_spec["agents", "action"]
    assert action.space.low.min().item() == -2.0 and action.space.high.max().item() == 2.0  # Table 1


def test_check_env_specs_with_observed_obstacles_and_noise():
    env = v3_env(num_envs=8, observation="paper", obs_noise=0.1, obstacles=ObstacleConfig(count=4, observed=2, penalty=-50.0))
    check_env_specs(env, seed=0)
    assert env.obs_dim == observation_dim(3, "paper") + 6


def test_observed_neighbours_are_the_k_nearest_nearest_first():
    env = FormationEnv(
        make_formation("x"), paper_env(), paper_reward(), num_envs=2, seed=0, observation="paper", observed_neighbours=2, obs_noise=0.0
    )
    check_env_specs(env)
    place(env, [[0.0, 0.0], [5.0, 0.0], [0.0, -1.5], [9.0, 9.0], [1.0, 0.0]], goal=[3.0, 3.0])
    obs = env.step(zero_action(env))["next", "agents", "observation"][0]
    assert obs.shape[-1] == observation_dim(5, "paper", observed_neighbours=2) == 2 * 6 + 4 + 5
    # agent 0: nearest agent 4 at (1, 0), then agent 2 at (0, -1.5); the block follows the index-ordered one
    torch.testing.assert_close(obs[0, 12:16], torch.tensor([1.0, 0.0, 0.0, -1.5]))
    torch.testing.assert_close(obs[0, 16:], torch.eye(5)[0])


def test_slot_observation_layout_and_any_team_size():
    world = paper_reward(**{**TEAM.__dict__, "c_slot": -1.0, "slot_frame": "world"})
    env = FormationEnv(make_formation("v"), paper_env(), reward=world, num_envs=2, seed=0, observation="slot", observed_neighbours=3)
    check_env_specs(env)
    assert env.obs_dim == observation_dim(3, "slot", observed_neighbours=3) == observation_dim(50, "slot", observed_neighbours=3) == 13
    place(env, [[0.0, 0.0], [3.0, 0.0], [0.0, -4.0]], goal=[1.0, 1.0])
    obs = env.step(zero_action(env))["next", "agents", "observation"][0]
    offsets = env.formation.offsets
    # agent 2: goal - p, slot (goal + offset, world frame) - p, nearest others 0 (0, 4) then 1 (3, 4), a third
    # neighbour absent (0, 0), then the present flags 1, 1, 0
    goal, p2 = torch.tensor([1.0, 1.0]), torch.tensor([0.0, -4.0])
    expected = torch.cat([goal - p2, goal + offsets[2] - p2, torch.tensor([0.0, 4.0, 3.0, 4.0, 0.0, 0.0, 1.0, 1.0, 0.0])])
    torch.testing.assert_close(obs[2], expected)
    for name in ("x", "diamond"):  # the same observation vector on any formation
        other = FormationEnv(make_formation(name), paper_env(), reward=world, num_envs=2, seed=0, observation="slot", observed_neighbours=3)
        assert other.obs_dim == env.obs_dim


def test_observed_velocities_are_the_neighbours_last_step_after_the_flags():
    world = paper_reward(**{**TEAM.__dict__, "c_slot": -1.0, "slot_frame": "world"})
    kw = dict(num_envs=2, seed=0, observation="slot", observed_neighbours=3, observed_velocities=True)
    env = FormationEnv(make_formation("v"), paper_env(), reward=world, **kw)
    check_env_specs(env)
    assert env.obs_dim == observation_dim(3, "slot", observed_neighbours=3, observed_velocities=True) == 4 + 5 * 3
    assert (env.reset()["agents", "observation"][..., 13:] == 0).all()  # a start: everyone at rest
    place(env, [[0.0, 0.0], [3.0, 0.0], [0.0, -4.0]], goal=[1.0, 1.0])
    action = zero_action(env)
    action["agents", "action"][:, 0] = torch.tensor([0.5, -1.0])  # agent 0 flies, the others hold
    obs = env.step(action)["next", "agents", "observation"][0]
    # agent 2 (0, -4): nearest agent 0, now at (0.05, -0.1), then agent 1 (3, 0), a third absent; after the flags
    # their velocities (0.5, -1) and (0, 0), and zeros for the absent one
    torch.testing.assert_close(obs[2, 4:10], torch.tensor([0.05, 3.9, 3.0, 4.0, 0.0, 0.0]))
    torch.testing.assert_close(obs[2, 10:], torch.tensor([1.0, 1.0, 0.0, 0.5, -1.0, 0.0, 0.0, 0.0, 0.0]))
    torch.testing.assert_close(obs[1, 13:15], torch.tensor([0.5, -1.0]))  # agent 1's nearest: agent 0 too
    reset = env.reset(TensorDict({"_reset": torch.tensor([[True], [False]])}, [2]))["agents", "observation"]
    assert (reset[0, :, 13:] == 0).all()
    velocities = env.get_state()["velocities"]  # only the new episodes are at rest
    assert (velocities[0] == 0).all() and (velocities[1, 0] == torch.tensor([0.5, -1.0])).all()


def test_neighbour_radius_hides_the_others_beyond_it():
    world = paper_reward(**{**TEAM.__dict__, "c_slot": -1.0, "slot_frame": "world"})
    env = FormationEnv(
        make_formation("v"), paper_env(), reward=world, num_envs=2, seed=0, observation="slot", observed_neighbours=3, neighbour_radius=3.5
    )
    place(env, [[0.0, 0.0], [3.0, 0.0], [0.0, -4.0]], goal=[1.0, 1.0])
    obs = env.step(zero_action(env))["next", "agents", "observation"][0]
    # agent 2 sees agent 0 at 4 and agent 1 at 5, both beyond 3.5: no one; agent 0 sees agent 1 at 3 only
    torch.testing.assert_close(obs[2, 4:], torch.zeros(9))
    torch.testing.assert_close(obs[0, 4:], torch.tensor([3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]))


def test_goal_clip_shortens_the_observed_goal_and_keeps_its_direction():
    world = paper_reward(**{**TEAM.__dict__, "c_slot": -1.0, "slot_frame": "world"})
    plain, clipped = (
        FormationEnv(make_formation("v"), paper_env(), reward=world, num_envs=2, seed=0, observation="slot", goal_clip=c) for c in (0.0, 4.0)
    )
    for env in (plain, clipped):
        place(env, [[0.0, 0.0], [3.0, 0.0], [0.0, -4.0]], goal=[6.0, 8.0])  # agent 0: goal 10 away; agent 1: 8.5
    a, b = (env.step(zero_action(env))["next", "agents", "observation"][0] for env in (plain, clipped))
    torch.testing.assert_close(b[0, :2], torch.tensor([2.4, 3.2]))  # (6, 8) shortened to norm 4
    torch.testing.assert_close(b[:, :2].norm(dim=-1), torch.full((3,), 4.0))
    torch.testing.assert_close(b[:, 2:], a[:, 2:])  # the slot and the rest unchanged


def _circle_in_own_axes(agent_frame, goal=(3.0, -2.0)):
    """A circle-8 env (slot observation, world slots, 2 neighbours within 3) whose every agent stands 0.3 out and 0.2
    along from its own slot, the same offset in each agent's own axes; returns (env, that observation)."""
    world = paper_reward(**{**TEAM.__dict__, "c_slot": -1.0, "slot_frame": "world"})
    env = FormationEnv(
        make_formation("circle", n_agents=8),
        paper_env(),
        reward=world,
        num_envs=2,
        seed=0,
        observation="slot",
        observed_neighbours=2,
        neighbour_radius=3.0,
        goal_clip=4.0,
        agent_frame=agent_frame,
    )
    offsets = env.task.formation.offsets  # (8, 2), the slots' offsets from the goal
    radial = offsets / offsets.norm(dim=-1, keepdim=True)
    tangential = torch.stack([-radial[:, 1], radial[:, 0]], dim=-1)
    place(env, torch.tensor(goal) + offsets + 0.3 * radial + 0.2 * tangential, goal=list(goal))
    return env, env.step(zero_action(env))["next", "agents", "observation"][0]


def test_agent_frame_slot_shows_every_agent_of_a_circle_the_same_picture():
    env, obs = _circle_in_own_axes("slot")
    # in its own axes (x from the goal to its slot) every agent sees its slot at (-0.3, -0.2) and the same rest
    torch.testing.assert_close(obs[:, 2:4], torch.tensor([-0.3, -0.2]).expand(8, 2))
    # the two neighbours (left and right, equally near: in either order) and the rest of the row
    neighbours = obs[:, 4:8].reshape(8, 2, 2)
    neighbours = neighbours.gather(1, neighbours[..., 1].argsort(dim=1).unsqueeze(-1).expand(8, 2, 2))
    torch.testing.assert_close(neighbours, neighbours[:1].expand_as(neighbours))
    assert (obs[:, 8:] == 1.0).all()  # both present
    torch.testing.assert_close(obs[:, :4], obs[:1, :4].expand(8, 4))
    radius = env.task.formation.offsets.norm(dim=-1)[0].item()  # 2.61: the goal inwards, closer than the clip
    torch.testing.assert_close(obs[0, :2], torch.tensor([-(radius + 0.3), -0.2]))
    _, plain = _circle_in_own_axes("world")
    torch.testing.assert_close(plain[:, 2:4].norm(dim=-1), obs[:, 2:4].norm(dim=-1))  # the same vectors, turned
    assert not torch.allclose(plain[:, :4], plain[:1, :4].expand(8, 4))  # in world axes each agent sees its own picture


def test_agent_frame_slot_turns_the_action_into_the_world():
    env, _ = _circle_in_own_axes("slot")
    before = env._positions.clone()
    action = TensorDict({("agents", "action"): torch.tensor([1.0, 0.0]).expand(2, 8, 2).clone()}, env.batch_size)
    env.step(action)
    offsets = env.task.formation.offsets
    # local x, 1.0 for dt = 0.1: each agent moves 0.1 outwards, away from the goal along its slot's direction
    torch.testing.assert_close(env._positions - before, 0.1 * (offsets / offsets.norm(dim=-1, keepdim=True)).expand(2, 8, 2))


def test_agent_frame_slot_turns_every_observed_vector_and_nothing_else():
    """Goal, slot, neighbours and observed obstacles are the world-axes observation turned into each agent's
    axes; present flags and obstacle radii are left as they are."""
    from formation.task import agent_axes, to_agent_frame

    world = paper_reward(**{**TEAM.__dict__, "c_slot": -1.0, "slot_frame": "world"})
    kw = dict(
        reward=world,
        num_envs=4,
        seed=3,
        observation="slot",
        observed_neighbours=2,
        slot_assignment="greedy",
        obstacles=ObstacleConfig(count=3, observed=2),
    )
    plain, own = (FormationEnv(make_formation("x"), paper_env(), agent_frame=frame, **kw) for frame in ("world", "slot"))
    a, b = (env.reset()["agents", "observation"] for env in (plain, own))  # (4, 5, 4 + 3 * 2 + 3 * 2)
    axes = agent_axes(own.team.offsets)
    vectors = [slice(0, 2), slice(2, 4), slice(4, 6), slice(6, 8), slice(10, 12), slice(13, 15)]
    for block in vectors:
        torch.testing.assert_close(b[..., block], to_agent_frame(a[..., block], axes))
    for scalar in (8, 9, 12, 15):  # present flags, obstacle radii
        torch.testing.assert_close(b[..., scalar], a[..., scalar])


def test_agent_frame_slot_keeps_world_axes_on_a_slot_at_the_goal():
    from formation.task import agent_axes, from_agent_frame, to_agent_frame

    axes = agent_axes(torch.tensor([[0.0, 0.0], [0.0, 3.0], [-2.0, 0.0]]))
    torch.testing.assert_close(axes, torch.tensor([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]))
    v = torch.tensor([[1.0, 2.0], [1.0, 2.0], [1.0, 2.0]])
    torch.testing.assert_close(to_agent_frame(v, axes), torch.tensor([[1.0, 2.0], [2.0, -1.0], [-1.0, -2.0]]))
    torch.testing.assert_close(from_agent_frame(to_agent_frame(v, axes), axes), v)


@pytest.mark.parametrize(
    "kw, message",
    [
        (dict(observation="paper", agent_frame="slot"), "env.agent_frame = slot .* needs env.observation = slot .got paper."),
        (dict(observation="slot", agent_frame="slot"), "and reward.slot_frame = world .got fit."),
    ],
)
def test_agent_frame_slot_needs_the_slot_observation_and_world_slots(kw, message):
    with pytest.raises(ConfigError, match=message):
        FormationEnv(make_formation("v"), paper_env(), paper_reward(), num_envs=2, **kw)


@pytest.mark.parametrize(
    "kw, message",
    [
        (dict(observation="slot", observed_neighbours=3, neighbour_radius=-1.0), "env.neighbour_radius must be >= 0"),
        (dict(observation="slot", goal_clip=-1.0), "env.goal_clip must be >= 0"),
        (dict(observation="paper", goal_clip=4.0), "env.goal_clip = 4.0 needs env.observation = slot"),
        (dict(observation="slot", observed_neighbours=0, neighbour_radius=2.0), "env.observed_neighbours is 0"),
        (dict(observation="paper", observed_neighbours=2, neighbour_radius=2.0), "needs env.observation = slot"),
    ],
)
def test_bad_neighbour_radius_is_named(kw, message):
    with pytest.raises(ConfigError, match=message):
        FormationEnv(make_formation("v"), paper_env(), paper_reward(), num_envs=2, **kw)


def test_slot_observation_needs_slot_offsets():
    matrices = make_formation("custom", a_fm=[[0, 2], [2, 0]], a_gfm=[1, 1])
    with pytest.raises(ConfigError, match="env.observation = slot needs slot offsets"):
        FormationEnv(matrices, paper_env(), paper_reward(), num_envs=2, observation="slot")


def test_paper_observation_layout():
    env = v3_env(num_envs=2, observation="paper")
    td = env.reset()
    p, g = td["agents", "position"], td["goal"]
    obs = td["agents", "observation"]
    # agent 1 sees [p_1, p_g, p_0, p_2, one_hot(1)]
    expected = torch.cat([p[:, 1], g, p[:, 0], p[:, 2], torch.tensor([0.0, 1.0, 0.0]).expand(2, 3)], dim=-1)
    torch.testing.assert_close(obs[:, 1], expected)


def test_slot_observation_is_translation_invariant():
    env = FormationEnv(make_formation("x"), paper_env(), paper_reward(), num_envs=3, observation="slot", observed_neighbours=2, seed=0)
    env.reset()
    obs = env._observe(env._positions, env._goal)
    shifted = env._observe(env._positions + torch.tensor([5.0, -3.0]), env._goal + torch.tensor([5.0, -3.0]))
    torch.testing.assert_close(obs, shifted)
    p, g = env._positions, env._goal
    torch.testing.assert_close(obs[:, 0, :2], g - p[:, 0])


def test_reward_in_env_is_the_papers_function():
    env = v3_env(num_envs=16)
    td = env.rollout(3)
    pos, goal = td["next", "agents", "position"], td["next", "goal"]
    f = env.formation
    expected = formation_reward(pos, goal, f.a_fm, f.a_gfm)
    torch.testing.assert_close(td["next", "agents", "reward"].squeeze(-1), expected)
    info = td["next", "agents", "info"]
    torch.testing.assert_close((info["r_goal"] + info["r_formation"] + info["r_collision"]).squeeze(-1), expected)


def test_slot_shaping_adds_c_slot_times_slot_error_to_the_formation_term():
    slots = paper_reward(**{**TEAM.__dict__, "name": "slots", "c_slot": -2.0})
    plain, shaped = (FormationEnv(make_formation("x"), paper_env(), reward=r, num_envs=8, seed=1) for r in (TEAM, slots))
    torch.manual_seed(0)
    a = plain.rollout(3)
    torch.manual_seed(0)  # the same random actions
    b = shaped.rollout(3)
    torch.testing.assert_close(a["next", "agents", "position"], b["next", "agents", "position"])
    f = shaped.formation
    error = slot_errors(b["next", "agents", "position"], b["next", "goal"], f.offsets)
    delta = b["next", "agents", "info", "r_formation"] - a["next", "agents", "info", "r_formation"]
    torch.testing.assert_close(delta.squeeze(-1), -2.0 * error)


def test_near_miss_ramp_adds_to_the_collision_term():
    near = paper_reward(c_near=-10.0, d_near=1.5)
    env = v3_env(reward=near)
    place(env, [[0.0, 0.0], [1.2, 0.0], [0.0, 5.0]], goal=[9.0, 9.0])
    info = env.step(zero_action(env))["next", "agents", "info"]
    torch.testing.assert_close(info["r_collision"][0].squeeze(-1), torch.tensor([-6.0, -6.0, 0.0]))


def test_slot_shaping_needs_slot_offsets():
    formation = make_formation("v")
    no_offsets = type(formation)("custom", formation.a_fm, formation.a_gfm, formation.edge_mask, None)
    with pytest.raises(ConfigError, match="reward.c_slot = -1.0 needs slot offsets"):
        FormationEnv(no_offsets, paper_env(), reward=paper_reward(c_slot=-1.0))


def test_slot_bonus_pays_each_agent_within_half_the_tolerance_of_its_own_slot():
    world = dict(TEAM.__dict__, slot_frame="world")
    plain, bonus = (v3_env(reward=paper_reward(**{**world, "slot_bonus": b})) for b in (0.0, 0.7))
    goal = torch.tensor([9.0, 9.0])
    # agent 0 on its slot, agent 1 0.2 off (inside d_wp / 2 = 0.25), agent 2 0.3 off (outside)
    positions = goal + plain.formation.offsets + torch.tensor([[0.0, 0.0], [0.2, 0.0], [0.0, 0.3]])
    for env in (plain, bonus):
        place(env, positions, goal=goal)
    delta = bonus.step(zero_action(bonus))["next", "agents", "info", "r_goal"] - plain.step(zero_action(plain))["next", "agents", "info", "r_goal"]
    torch.testing.assert_close(delta[0].squeeze(-1), torch.tensor([0.7, 0.7, 0.0]))


def test_slot_bonus_must_be_a_bonus_and_needs_slot_offsets():
    with pytest.raises(ConfigError, match=r"reward.slot_bonus = -1.0: need a bonus >= 0"):
        v3_env(reward=paper_reward(slot_bonus=-1.0))
    formation = make_formation("v")
    no_offsets = type(formation)("custom", formation.a_fm, formation.a_gfm, formation.edge_mask, None)
    with pytest.raises(ConfigError, match="reward.slot_bonus = 1.0 needs slot offsets"):
        FormationEnv(no_offsets, paper_env(), reward=paper_reward(slot_bonus=1.0))


def test_starts_are_collision_free_and_goals_in_range():
    env = FormationEnv(make_formation("diamond"), paper_env(), paper_reward(), num_envs=512, seed=3, goal_distance_min=5, goal_distance_max=6)
    td = env.reset()
    p = td["agents", "position"]
    d = torch.cdist(p, p) + torch.eye(10) * 100
    assert d.min() >= 1.0 - 1e-6
    r = (td["goal"] - p.mean(1)).norm(dim=-1)
    assert r.min() >= 5 - 1e-4 and r.max() <= 6 + 1e-4


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-2.0, 2.0, width=32), min_size=6, max_size=6), st.floats(0.01, 0.5))
def test_positions_integrate_exactly(action, dt):
    env = v3_env(num_envs=1, dt=dt)
    td = env.reset()
    a = torch.tensor(action).reshape(1, 3, 2)
    td["agents", "action"] = a
    out = env.step(td)
    torch.testing.assert_close(out["next", "agents", "position"], td["agents", "position"] + a * dt)


def test_actions_are_clipped_to_v_max():
    env = v3_env(num_envs=1)
    td = env.reset()
    td["agents", "action"] = torch.full((1, 3, 2), 100.0)
    out = env.step(td)
    torch.testing.assert_close(out["next", "agents", "position"], td["agents", "position"] + 2.0 * 0.1)


def test_time_out_is_truncated_not_terminated():
    env = v3_env(num_envs=4, max_steps=5)
    td = env.reset()
    place(env, [[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]], goal=[50.0, 50.0])
    for t in range(5):
        td = env.step(zero_action(env))["next"]
        assert bool(td["truncated"].any()) == (t == 4)
    assert td["truncated"].all() and not td["terminated"].any() and td["done"].all()


@pytest.mark.parametrize(
    "name, n, steps",
    [
        ("v", 3, 150),  # its farthest trip takes 69 steps: the floor of 150
        # start grid G = ceil(sqrt(2 N)) of pitch 2 (corner to centre (G - 1) sqrt(2) + jitter 1), goal 8 away, farthest slot
        # R (a circle's chord 2: R = 1 / sin(pi / N)), at 0.2 a step, + 50
        ("circle", 100, math.ceil((8 + 14 * math.sqrt(2) + 1 + 1 / math.sin(math.pi / 100)) / 0.2) + 50),  # 354
        ("line", 30, math.ceil((8 + 7 * math.sqrt(2) + 1 + 29) / 0.2) + 50),  # 290: slots 29 from the line's centre
    ],
)
def test_a_null_time_limit_is_the_teams_farthest_trip_at_v_max_plus_settling(name, n, steps):
    env = FormationEnv(make_formation(name, n), paper_env(), paper_reward(), max_steps=None, num_envs=2, seed=0)
    assert env.config.max_steps == steps
    assert (
        FormationEnv(make_formation(name, n), paper_env(), paper_reward(), max_steps=77, num_envs=2, seed=0).config.max_steps == 77
    )  # a number is kept
    td = env.reset()
    for _ in range(steps - 1):
        td = env.step(zero_action(env))["next"]
        assert not td["truncated"].any()
    assert env.step(zero_action(env))["next", "truncated"].all()


def test_goal_terminates_on_rings_the_paper_way():
    env = v3_env(num_envs=2)
    env.reset()
    # rings hold (distances 0, 2, 2 to the goal) but the formation is wrong (wings 4 apart, not 2 sqrt 2)
    place(env, [[0.0, 0.0], [0.0, 2.0], [0.0, -2.0]], goal=[0.0, 0.0])
    out = env.step(zero_action(env))["next"]
    assert out["terminated"].all() and not out["truncated"].any()
    assert out["rings_reached"].all() and not out["formation_reached"].any()
    torch.testing.assert_close(out["agents", "info", "r_goal"], torch.full((2, 3, 1), 10.0))


def test_team_reward_terminates_on_formation_and_pays_once():
    env = FormationEnv(make_formation("v"), paper_env(), reward=TEAM, num_envs=2, seed=0)
    env.reset()
    place(env, [[0.0, 0.0], [0.0, 2.0], [0.0, -2.0]], goal=[0.0, 0.0])
    out = env.step(zero_action(env))["next"]
    assert not out["terminated"].any()  # rings alone no longer end the episode
    assert (out["agents", "info", "r_goal"] <= 0).all()  # and earn nothing
    place(env, env.formation.offsets, goal=[0.0, 0.0])
    out = env.step(zero_action(env))["next"]
    assert out["terminated"].all()
    torch.testing.assert_close(out["agents", "reward"], torch.full((2, 3, 1), 10.0))


def test_partial_reset_touches_only_masked_envs():
    env = v3_env(num_envs=6)
    td = env.reset()
    td = env.rand_step(td)["next"]
    before_pos, before_goal, before_steps = env._positions.clone(), env._goal.clone(), env._steps.clone()
    mask = torch.tensor([True, False, False, True, False, False]).unsqueeze(-1)
    td["_reset"] = mask  # as a collector does: the last step's data plus the mask
    out = env.reset(td)
    keep = ~mask.squeeze(-1)
    torch.testing.assert_close(env._positions[keep], before_pos[keep])
    torch.testing.assert_close(out["agents", "position"][keep], before_pos[keep])
    torch.testing.assert_close(out["goal"][keep], before_goal[keep])
    assert (env._steps[keep] == before_steps[keep]).all() and (env._steps[~keep] == 0).all()
    assert not torch.allclose(out["agents", "position"][~keep], before_pos[~keep])


def test_same_seed_same_rollout_different_seed_different():
    def rollout(seed):
        env = FormationEnv(make_formation("x"), paper_env(), paper_reward(), num_envs=8, seed=seed, max_steps=10)
        torch.manual_seed(123)  # the random actions come from torch's global RNG
        return env.rollout(25, break_when_any_done=False)

    a, b, c = rollout(7), rollout(7), rollout(8)
    torch.testing.assert_close(a["next", "agents", "position"], b["next", "agents", "position"])
    torch.testing.assert_close(a["next", "agents", "reward"], b["next", "agents", "reward"])
    assert not torch.allclose(a["agents", "position"][:, 0], c["agents", "position"][:, 0])


def test_noncooperative_agents_ignore_actions_and_fly_straight_at_constant_speed():
    env = FormationEnv(make_formation("x"), paper_env(), paper_reward(), num_envs=2, noncooperative=[1, 3], noncoop_speed=1.5, seed=0)
    env.reset()
    goal = torch.tensor([10.0, 0.0])
    start = torch.tensor([[0.0, 0.0], [0.0, 5.0], [3.0, 3.0], [4.0, -3.0], [-3.0, -3.0]])
    place(env, start, goal=goal)
    positions = [start[[1, 3]]]
    for _ in range(90):
        td = TensorDict({("agents", "action"): torch.full((2, 5, 2), -2.0)}, [2])
        positions.append(env.step(td)["next", "agents", "position"][0, [1, 3]])
    path = torch.stack(positions)  # (T, 2 agents, 2)
    steps = (path[1:] - path[:-1]).norm(dim=-1)
    remaining = (start[[1, 3]] - goal).norm(dim=-1)
    for k in range(2):  # constant speed 1.5 * dt = 0.15 per step until the goal, then stopped on it
        full = int(remaining[k] / 0.15)
        torch.testing.assert_close(steps[:full, k], torch.full((full,), 0.15), atol=1e-4, rtol=0)
        assert steps[full, k].item() == pytest.approx(remaining[k].item() - 0.15 * full, abs=1e-4)
        assert (steps[full + 1 :, k] < 1e-6).all()
    torch.testing.assert_close(path[-1], goal.expand(2, 2))
    # straight line: every point is on the segment start -> goal
    direction = (goal - start[[1, 3]]) / remaining.unsqueeze(-1)
    offset = path - start[[1, 3]]
    cross = offset[..., 0] * direction[:, 1] - offset[..., 1] * direction[:, 0]
    assert cross.abs().max() < 1e-4


def test_noncooperative_agents_are_excluded_from_termination():
    env = FormationEnv(make_formation("v"), paper_env(), paper_reward(), num_envs=1, noncooperative=[2], seed=0)
    env.reset()
    place(env, [[0.0, 0.0], [0.0, 2.0], [30.0, 30.0]], goal=[0.0, 0.0])
    env._goal = torch.zeros(1, 2)
    out = env.step(zero_action(env))["next"]
    assert out["terminated"].all()


def test_failed_agent_stops_at_fail_step():
    env = v3_env(num_envs=1, failed_agents=[0], fail_step=3)
    env.reset()
    moves = []
    for _ in range(6):
        before = env._positions.clone()
        td = TensorDict({("agents", "action"): torch.ones(1, 3, 2)}, [1])
        env.step(td)
        moves.append((env._positions - before).norm(dim=-1)[0])
    moves = torch.stack(moves)
    assert (moves[:3, 0] > 0).all() and (moves[3:, 0] == 0).all() and (moves[:, 1:] > 0).all()


def test_obstacles_are_placed_clear_of_starts_and_penalised():
    env = v3_env(num_envs=64, goal_distance_min=8, goal_distance_max=10, obstacles=ObstacleConfig(count=2, observed=1, penalty=-50.0))
    td = env.reset()
    obs, p = td["obstacles"], td["agents", "position"]
    placed = obs[..., 0] < 1e3
    assert placed.float().mean() > 0.9
    gap = torch.cdist(obs[..., :2], p) - obs[..., 2:]
    assert (gap[placed] > 1.0).all()
    # put agent 0 on obstacle 0: it is penalised, and sees it as its nearest obstacle
    place(env, env._positions)
    env._positions[:, 0] = env._obstacles[:, 0, :2]
    out = env.step(zero_action(env))["next"]
    assert (out["agents", "info", "r_obstacle"][placed[:, 0], 0] <= -50).all()


@pytest.mark.parametrize("team", [["formation=diamond", "formation.n_agents=10"], ["experiment=generalist"]], ids=["diamond-10", "mixture"])
def test_every_obstacle_finds_room_where_the_team_flies(team):
    """Obstacles clear every start and every slot by d_safe, and may stand between the slots: they had to clear the
    whole disk of the formation, which left a large team's no room (diamond-10 placed 1.9 of 4); a mixture's are
    drawn around the episode's own present agents (its parked agents pulled them 900 m off). They stand where the
    agents fly: most lie within 1 m of some agent's straight path to its slot."""
    from formation.envs.native import make_env
    from tests.test_train import compose_config

    env = make_env(compose_config([*team, "env.obstacles.count=4", "env.obstacles.observed=4"]), num_envs=500, seed=0)
    td = env.reset()
    obstacles, goal, starts = td["obstacles"], td["goal"], td["agents", "position"]
    placed = obstacles[..., 0].abs() < 1e3
    assert placed.float().mean() > 0.95
    present = env.team.present.expand(starts.shape[:2])
    team_index = td["team"].squeeze(-1) if "team" in td.keys() else None
    slots = env.task.start_slots(starts, goal, env.task.episode_team(team_index))  # (E, N, 2) slot k
    slot_of = td["agents", "slot"]
    assigned = slots.gather(1, slot_of.unsqueeze(-1).expand(-1, -1, 2))  # (E, N, 2) each agent's slot
    for points in (starts, slots):
        gap = torch.cdist(obstacles[..., :2], points).masked_fill(~present.unsqueeze(1), math.inf) - obstacles[..., 2:]  # (E, M, N)
        assert (gap > env.config.d_safe)[placed].all()
    ab = (assigned - starts).unsqueeze(1)  # (E, 1, N, 2)
    p = obstacles[..., None, :2] - starts.unsqueeze(1)  # (E, M, N, 2)
    t = ((p * ab).sum(-1) / ab.square().sum(-1).clamp_min(1e-9)).clamp(0, 1)
    to_path = (p - t.unsqueeze(-1) * ab).norm(dim=-1).masked_fill(~present.unsqueeze(1), math.inf).amin(-1)  # (E, M)
    assert (to_path - obstacles[..., 2] - env.config.d_safe / 2 < 1.0)[placed].float().mean() > 0.75


@pytest.mark.parametrize("count", [0, 1])
def test_an_obstacle_that_is_not_there_is_observed_as_zeros(count):
    """More obstacles observed than there are (none: a policy that sees obstacles, flying without), or one parked far
    away for want of room: its row is zeros, as an absent neighbour's (clipped, it looked like one 4 m away)."""
    env = v3_env(num_envs=8, observation="slot", obstacles=ObstacleConfig(count=count, observed=2))
    check_env_specs(env)
    obs = env.reset()["agents", "observation"]
    assert obs.shape[-1] == 4 + 3 * 2
    rows = obs[..., 4:].unflatten(-1, (2, 3))  # (E, N, 2, 3), nearest first
    assert (rows[..., count:, :] == 0).all()
    if count:
        assert (rows[..., 0, 2] > 0).all(), "the placed obstacle is seen with its radius"
        env._obstacles = env._obstacles.clone()
        env._obstacles[:, 0, :2] = 1.0e4  # parked
        obs = env.step(zero_action(env))["next", "agents", "observation"]
        assert (obs[..., 4:] == 0).all()


def test_a_near_miss_with_an_obstacle_costs_its_ramp_and_contact_the_penalty_beside():
    """env.obstacles.near_penalty: per obstacle, times the ramp on the clearance (from env.obstacles.near_margin, 0.5
    at the defaults); env.obstacles.penalty on contact; an agent far from every obstacle pays neither."""
    obstacles = ObstacleConfig(count=1, radius_min=0.5, radius_max=0.5, penalty=-50.0, near_penalty=-10.0)
    env = v3_env(num_envs=4, goal_distance_min=8, goal_distance_max=10, obstacles=obstacles)
    env.reset()
    place(env, env._positions)
    centre = env._obstacles[:, 0, :2]
    env._positions = env._positions.clone()
    env._positions[:, 0] = centre + torch.tensor([1.2, 0.0])  # 0.2 from contact: the ramp's 0.6
    env._positions[:, 1] = centre + torch.tensor([0.0, 0.9])  # in contact: the ramp's 1 and the penalty
    far = (env._positions[:, 2] - centre).norm(dim=-1) > 1.5 + 1e-3
    out = env.step(zero_action(env))["next"]
    r_obstacle = out["agents", "info", "r_obstacle"][..., 0]  # (E, N)
    torch.testing.assert_close(r_obstacle[:, 0], torch.full((4,), -6.0))
    torch.testing.assert_close(r_obstacle[:, 1], torch.full((4,), -60.0))
    assert far.all() and (r_obstacle[:, 2] == 0).all()


@pytest.mark.parametrize(
    "overrides, message",
    [
        (dict(noncooperative=[5]), "env.noncooperative = [5] names agents [5] outside 0..2"),
        (dict(noncooperative=[0, 1, 2]), "at least one agent must be cooperative"),
        (dict(num_envs=0), "env.num_envs must be >= 1, got 0"),
        (dict(goal_distance_min=5.0, goal_distance_max=1.0), "goal_distance_min <= env.goal_distance_max"),
        (dict(obstacles=ObstacleConfig(count=1, observed=-1)), "env.obstacles.observed = -1 must be >= 0"),
        (dict(reward=paper_reward(c_near=-1.0, d_near=0.5)), "reward.d_near = 0.5 must exceed env.d_safe = 1.0"),
        (dict(obstacles=ObstacleConfig(count=1, near_penalty=-1.0, near_margin=0.0)), "env.obstacles.near_margin = 0.0 must be > 0"),
        (dict(observed_velocities=True), "env.observed_velocities = true needs env.observation = slot"),
        (dict(observation="slot", observed_neighbours=0, observed_velocities=True), "env.observed_neighbours is 0"),
    ],
)
def test_bad_env_configs_raise_clear_errors(overrides, message):
    with pytest.raises(ConfigError) as err:
        v3_env(**overrides)
    assert message in str(err.value)


def test_compiled_step_matches_eager():
    eager = v3_env(num_envs=4, seed=3)
    compiled = v3_env(num_envs=4, seed=3, compile=True)
    torch.manual_seed(0)
    a = eager.rollout(5)
    torch.manual_seed(0)
    b = compiled.rollout(5)
    torch.testing.assert_close(a["next", "agents", "observation"], b["next", "agents", "observation"])
    torch.testing.assert_close(a["next", "agents", "reward"], b["next", "agents", "reward"])
