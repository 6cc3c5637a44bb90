"""The exported onboard actor decides as the trained one does."""

import pytest
import torch
from tensordict import TensorDict

from formation.algorithms.networks import make_actor
from formation.config.schema import to_dict
from formation.deploy.export import export_actor, onboard_actor
from formation.envs.native import make_env
from formation.runs.checkpoint import save_checkpoint
from tests.test_train import compose_config

WORLD_AXES = ["env=paper"]


@pytest.mark.parametrize(
    "overrides",
    [
        WORLD_AXES,
        [*WORLD_AXES, "formation=x", "formation.n_agents=5", "env.observed_neighbours=2"],
        ["env.agent_frame=world"],
    ],
)
def test_exported_actors_give_the_eager_actions(tmp_path, overrides):
    config = compose_config(overrides)
    env = make_env(config, num_envs=1)
    torch.manual_seed(0)
    actor = make_actor(env.n_agents, env.obs_dim, env.full_action_spec_unbatched["agents", "action"], config.model)
    save_checkpoint({"actor": actor.state_dict(), "config": to_dict(config)}, tmp_path / "checkpoints" / "last.pt")

    observations = 3 * torch.randn(64, env.n_agents, env.obs_dim)  # large enough to reach the tanh's saturation
    with torch.no_grad():
        eager = actor(TensorDict({("agents", "observation"): observations}, [64]))["agents", "action"].reshape(-1, 2)
        flat = observations.reshape(-1, env.obs_dim)  # every agent decides alone
        module, obs_dim = onboard_actor({"actor": actor.state_dict(), "config": to_dict(config)})
        assert obs_dim == env.obs_dim
        torch.testing.assert_close(module(flat), eager)

        written = export_actor(tmp_path / "checkpoints" / "last.pt", tmp_path / "export")
        exported = torch.export.load(written["pt2"]).module()
        torch.testing.assert_close(exported(flat), eager)
        torch.testing.assert_close(exported(flat[:1]), eager[:1])  # one agent alone: the batch size is free

    import onnxruntime as ort

    session = ort.InferenceSession(str(written["onnx"]), providers=["CPUExecutionProvider"])
    onnx_actions = torch.from_numpy(session.run(None, {"observation": flat.numpy()})[0])
    torch.testing.assert_close(onnx_actions, eager, rtol=1e-4, atol=1e-5)
    assert eager.abs().max() <= config.env.v_max


@pytest.mark.parametrize(
    "overrides",
    [
        [],
        ["formation=diamond", "formation.n_agents=10", "env.obstacles.count=2", "env.obstacles.observed=1"],
        ["formation=diamond", "formation.n_agents=10", "env.observed_velocities=true", "env.obstacles.count=2", "env.obstacles.observed=1"],
    ],
)
def test_an_own_axes_export_takes_world_vectors_and_gives_the_world_velocity_the_env_flies(tmp_path, overrides):
    """The onboard contract: the env's observation in world axes (the same config with env.agent_frame=world) and
    the agent's slot offset in, the world velocity that the env flies for the policy out."""
    from formation.task import agent_axes

    config = compose_config(overrides)  # the defaults: the slot observation in each agent's own axes
    world = compose_config([*overrides, "env.agent_frame=world"])
    env, world_env = make_env(config, num_envs=8, seed=3), make_env(world, num_envs=8, seed=3)
    torch.manual_seed(0)
    actor = make_actor(env.n_agents, env.obs_dim, env.full_action_spec_unbatched["agents", "action"], config.model)
    save_checkpoint({"actor": actor.state_dict(), "config": to_dict(config)}, tmp_path / "checkpoints" / "last.pt")
    state, world_state = env.reset(), world_env.reset()
    # a first step, so that the agents move (and their velocities are observed): random own-axes commands, and the
    # world velocities they flew as the world env's commands (within v_max on each axis: none is clipped)
    state["agents", "action"] = 2 * torch.rand(state["agents", "position"].shape, generator=torch.Generator().manual_seed(1)) - 1
    state = env.step(state)["next"]
    world_state["agents", "action"] = (state["agents", "position"] - world_state["agents", "position"]) / config.env.dt
    world_state = world_env.step(world_state)["next"]
    torch.testing.assert_close(state["agents", "position"], world_state["agents", "position"])
    offsets = env.task.formation.offsets[state["agents", "slot"]]  # (E, N, 2): each agent's assigned slot - the goal
    with torch.no_grad():
        state = actor(state)
        before = state["agents", "position"].clone()
        flown = (env.step(state)["next", "agents", "position"] - before) / config.env.dt  # (E, N, 2) world velocity
        observation, offset = world_state["agents", "observation"].reshape(-1, env.obs_dim), offsets.reshape(-1, 2)
        module, _ = onboard_actor({"actor": actor.state_dict(), "config": to_dict(config)})
        torch.testing.assert_close(module(observation, offset), flown.reshape(-1, 2), rtol=1e-4, atol=1e-5)
        assert not torch.allclose(agent_axes(offsets), torch.tensor([1.0, 0.0]).expand_as(offsets))  # some agents turned
        written = export_actor(tmp_path / "checkpoints" / "last.pt", tmp_path / "export")
        exported = torch.export.load(written["pt2"]).module()
        torch.testing.assert_close(exported(observation, offset), flown.reshape(-1, 2), rtol=1e-4, atol=1e-5)

    import onnxruntime as ort

    session = ort.InferenceSession(str(written["onnx"]), providers=["CPUExecutionProvider"])
    onnx_actions = session.run(None, {"observation": observation.numpy(), "slot_offset": offset.numpy()})[0]
    torch.testing.assert_close(torch.from_numpy(onnx_actions), flown.reshape(-1, 2), rtol=1e-4, atol=1e-5)
