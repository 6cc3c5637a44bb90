"""env.backend = vmas: the same task under VMAS physics, with the native env's keys and values."""

import dataclasses

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from formation.config.paper import paper_env, paper_reward
from formation.config.schema import ConfigError, ObstacleConfig, VmasConfig
from formation.envs.native import FormationEnv
from formation.envs.vmas_env import FormationVmasEnv
from formation.task.shapes import make_formation
from formation.task.teams import TeamPool

TEAM_SLOT = paper_reward(name="team_slot", c_f=-1.0, c_g=-1.0, goal_bonus="team", termination="ring_and_formation", c_slot=-1.0)


def vmas_env(formation=None, reward=None, seed=0, **env):
    physics = env.pop("vmas", VmasConfig())
    config = dataclasses.replace(paper_env(), vmas=physics, **env)
    return FormationVmasEnv(formation or make_formation("v"), config, reward or paper_reward(), seed=seed)


def actions(env, values):
    return TensorDict({("agents", "action"): values}, env.batch_size)


@pytest.mark.parametrize(
    "extra",
    [
        {},
        {"observation": "slot", "observed_neighbours": 2, "slot_assignment": "greedy", "noncooperative_prob": 0.5, "failure_prob": 0.5},
        {"obstacles": ObstacleConfig(count=3, observed=2, radius_min=0.5, radius_max=0.5, penalty=-10.0), "obs_noise": 0.1},
        {"vmas": VmasConfig(dynamics="pid", substeps=2)},
    ],
    ids=["v3", "slot-greedy-roles", "obstacles-noise", "pid"],
)
def test_check_env_specs_and_the_native_keys(extra):
    env = vmas_env(num_envs=4, **extra)
    check_env_specs(env, seed=0)
    native = FormationEnv(
        make_formation("v"), dataclasses.replace(paper_env(), num_envs=4, **{k: v for k, v in extra.items() if k != "vmas"}), paper_reward()
    )
    ours, theirs = env.full_observation_spec.keys(True, True), native.full_observation_spec.keys(True, True)
    assert set(ours) == set(theirs)
    assert set(env.full_done_spec.keys()) == {"done", "terminated", "truncated"}
    assert env.full_action_spec["agents", "action"].shape == (4, 3, 2)


def test_kinematic_without_contacts_is_the_native_env_step_for_step():
    # team_slot ends episodes at different steps: the batched partial resets must draw the native env's episodes too
    steps, e = 150, 16
    vmas = vmas_env(reward=TEAM_SLOT, num_envs=e, seed=3, vmas=VmasConfig(collisions=False))
    native = FormationEnv(make_formation("v"), paper_env(num_envs=e), TEAM_SLOT, seed=3)
    generator = torch.Generator().manual_seed(0)
    td_v, td_n = vmas.reset(), native.reset()
    partial_resets = 0
    for _ in range(steps):
        # towards the slots, with noise: episodes end at different steps
        to_slot = td_n["goal"].unsqueeze(1) + native.formation.offsets - td_n["agents", "position"]
        action = (2 * to_slot + 0.5 * torch.randn(e, 3, 2, generator=generator)).clamp(-2, 2)
        out_v, td_v = vmas.step_and_maybe_reset(actions(vmas, action))
        out_n, td_n = native.step_and_maybe_reset(actions(native, action.clone()))
        for key in [("agents", "position"), ("agents", "reward"), ("agents", "observation"), "terminated", "truncated"]:
            torch.testing.assert_close(out_v["next", key], out_n["next", key], atol=1e-4, rtol=1e-4)
        torch.testing.assert_close(td_v["agents", "position"], td_n["agents", "position"], atol=1e-4, rtol=1e-4)
        done = out_n["next", "done"]
        partial_resets += int(done.any() and not done.all())
    assert partial_resets > 0


def test_kinematic_in_the_agents_own_axes_is_the_native_env_step_for_step():
    """env.agent_frame = slot turns observations and commands in the task core: VMAS flies the same steps (and its
    bodies' velocities are the native env's observed ones)."""
    world, circle = paper_reward(slot_frame="world"), make_formation("circle", n_agents=6)
    kw = dict(num_envs=8, observation="slot", observed_neighbours=2, observed_velocities=True, agent_frame="slot")
    vmas = vmas_env(circle, world, seed=1, vmas=VmasConfig(collisions=False), **kw)
    native = FormationEnv(circle, dataclasses.replace(paper_env(), **kw), world, seed=1)
    generator = torch.Generator().manual_seed(0)
    td_v, td_n = vmas.reset(), native.reset()
    for _ in range(20):
        action = 4 * torch.rand(8, 6, 2, generator=generator) - 2
        out_v, td_v = vmas.step_and_maybe_reset(actions(vmas, action))
        out_n, td_n = native.step_and_maybe_reset(actions(native, action.clone()))
        for key in [("agents", "position"), ("agents", "observation"), ("agents", "reward")]:
            torch.testing.assert_close(out_v["next", key], out_n["next", key], atol=1e-4, rtol=1e-4)


def test_contacts_keep_bodies_apart_where_the_native_env_lets_them_pass():
    # two agents of V-3 flown head on at each other at full speed, the third parked; d_safe = 1 (bodies of radius 0.5)
    def gaps(env):
        env.reset()
        start = torch.tensor([[-3.0, 0.0], [3.0, 0.0], [0.0, 10.0]])
        if isinstance(env, FormationVmasEnv):
            env.scenario.set_bodies(start.expand(2, 3, 2), torch.zeros(2, 3, 2))
        else:
            env._positions = start.expand(2, 3, 2).clone()
        push = torch.tensor([[2.0, 0.0], [-2.0, 0.0], [0.0, 0.0]]).expand(2, 3, 2)
        signed = []  # x of agent 1 minus x of agent 0: negative once they have passed each other
        for _ in range(40):
            p = env.step(actions(env, push.clone()))["next", "agents", "position"]
            signed.append(float((p[:, 1, 0] - p[:, 0, 0]).min()))
        return torch.tensor(signed)

    assert gaps(FormationEnv(make_formation("v"), paper_env(num_envs=2), paper_reward(), seed=0))[-1] < -5  # through each other
    # VMAS: pressed together by soft contact forces (4 units/s closing speed, dt = 0.1: 0.2 of overlap at most)
    held = gaps(vmas_env(num_envs=2))
    assert held.min() > 0.7 and held[-1] > 0.7


def test_pid_dynamics_lag_the_command():
    env = vmas_env(num_envs=2, vmas=VmasConfig(dynamics="pid", collisions=False))
    start = env.reset()["agents", "position"]
    command = torch.zeros(2, 3, 2)
    command[..., 0] = 2.0
    moved = env.step(actions(env, command))["next", "agents", "position"] - start
    speed = moved[..., 0] / env.config.dt
    assert (speed > 0).all() and (speed < 1.9).all()  # a mass with drag: under the commanded 2 after one step


def test_time_out_is_truncated_not_terminated():
    env = vmas_env(num_envs=3, max_steps=5)  # the default reward's ring termination cannot hold from the starts
    env.reset()
    for step in range(5):
        out = env.step(actions(env, torch.zeros(3, 3, 2)))["next"]
        assert bool(out["truncated"].all()) == (step == 4)
        assert not out["terminated"].any()


def test_resume_state_continues_the_same_episodes():
    env = vmas_env(reward=TEAM_SLOT, num_envs=4, seed=5, obs_noise=0.05, vmas=VmasConfig(dynamics="pid", substeps=2))
    env.reset()
    generator = torch.Generator().manual_seed(1)
    moves = [actions(env, torch.rand(4, 3, 2, generator=generator) * 4 - 2) for _ in range(12)]
    for move in moves[:6]:
        env.step(move)
    state = {k: v.clone() for k, v in env.get_state().items()}
    straight = [env.step(move.clone())["next"] for move in moves[6:]]
    resumed = vmas_env(reward=TEAM_SLOT, num_envs=4, seed=99, obs_noise=0.05, vmas=VmasConfig(dynamics="pid", substeps=2))
    resumed.restore_state_on_next_reset(state)
    resumed.reset()
    for move, expected in zip(moves[6:], straight):
        out = resumed.step(move.clone())["next"]
        torch.testing.assert_close(out["agents", "position"], expected["agents", "position"])
        torch.testing.assert_close(out["agents", "observation"], expected["agents", "observation"])


def test_a_mixture_of_teams_runs_under_vmas():
    from formation.config.schema import FormationConfig

    pool = TeamPool(FormationConfig(name="mixed", n_agents=6, shapes=["v", "line"], min_agents=3), d_safe=1.0)
    env = FormationVmasEnv(pool, paper_env(num_envs=8, observation="slot", observed_neighbours=2), TEAM_SLOT, seed=0)
    check_env_specs(env, seed=0)
    out = env.rollout(3)
    absent = ~pool.teams.present[out["team"][:, 0, 0]]
    assert (out["next", "agents", "reward"].squeeze(-1)[:, 0][absent] == 0).all()


@pytest.mark.parametrize(
    "physics, obstacles, message",
    [
        (VmasConfig(substeps=2), ObstacleConfig(), "env.vmas.substeps = 2"),
        (VmasConfig(), ObstacleConfig(count=2, radius_min=0.3, radius_max=0.8), "radius_min = radius_max"),
        (VmasConfig(dynamics="pid", pid_gains=[1.0]), ObstacleConfig(), "env.vmas.pid_gains = [1.0]"),
    ],
)
def test_bad_vmas_configs_raise_clear_errors(physics, obstacles, message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        vmas_env(vmas=physics, obstacles=obstacles)


def test_vmas_renderer_draws_an_episode_as_a_gif(tmp_path):
    pyglet = pytest.importorskip("pyglet")
    try:
        pyglet.lib.load_library("EGL")
    except ImportError:
        pytest.skip("no EGL for headless rendering (run under Xvfb)")
    from PIL import Image

    from formation.envs.vmas_env import render_episode

    env = vmas_env(num_envs=1, max_steps=12)
    path = render_episode(env, None, tmp_path / "episode.gif")
    with Image.open(path) as gif:
        assert gif.n_frames == 13 and gif.size == (700, 700)  # the reset and 12 steps of random actions


def navigation(**env):
    from formation.envs.vmas_env import VmasScenarioEnv

    config = paper_env(backend="vmas", scenario="navigation", scenario_kwargs={"shared_rew": False}, **{"num_envs": 4, **env})
    return VmasScenarioEnv(config, n_agents=3, seed=3)


def test_a_vmas_scenario_of_its_own_keeps_our_keys_and_time_outs():
    env = navigation(max_steps=5)
    check_env_specs(env, seed=0)
    assert env.obs_dim == 18 and env.config.v_max == 1.0 and env.task is None  # navigation: u_range 1, 12 lidar rays
    env.reset()
    for step in range(5):
        out = env.step(env.rand_action())["next"]
        assert out["agents", "reward"].shape == (4, 3, 1)
        assert bool(out["truncated"].all()) == (step == 4)  # the time-out is truncated, not terminated
        assert not out["terminated"].any()


def test_a_vmas_scenario_draws_on_its_own_random_state():
    torch.manual_seed(0)
    before = torch.get_rng_state()
    first = navigation(max_steps=4)
    first.set_seed(7)
    positions = first.reset()["agents", "observation"][..., :2]
    assert torch.equal(torch.get_rng_state(), before)  # VMAS reseeds torch's global RNG; the caller's is untouched
    torch.rand(100)  # the caller draws in between
    second = navigation(max_steps=4)
    second.set_seed(7)
    torch.testing.assert_close(second.reset()["agents", "observation"][..., :2], positions)
    second.set_seed(8)
    assert not torch.allclose(second.reset()["agents", "observation"][..., :2], positions)


def test_a_vmas_scenario_with_agent_groups_is_refused_by_name():
    from formation.envs.vmas_env import VmasScenarioEnv

    with (
        pytest.raises(ConfigError, match="env.scenario = 'simple_tag': its agents form the groups"),
        pytest.warns(UserWarning, match="passed but not used by the scenario"),
    ):  # VMAS: simple_tag has no n_agents
        VmasScenarioEnv(paper_env(backend="vmas", scenario="simple_tag", num_envs=2), n_agents=3)
