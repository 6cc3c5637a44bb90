"""The exported onboard actor decides as the trained one does."""

import pytest
import torch
from tensordict import TensorDict

from formation.checkpoint import save_checkpoint
from formation.config import to_dict
from formation.env import make_env
from formation.export import export_actor, onboard_actor
from formation.models import make_actor
from tests.test_train import compose_config


@pytest.mark.parametrize("overrides", [[], ["formation=x", "formation.n_agents=5", "env.observed_neighbours=2", "model.activation=tanh"],
                                       ["experiment=fast_diamond10"]])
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
