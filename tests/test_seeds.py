"""run.seeds = K: K independent runs trained as one (seed-stacked networks, one update for all)."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.modules import MultiAgentMLP

from formation.algorithms.networks import SeedStackedMLP, _linear_names, make_critic
from formation.runs.checkpoint import load_checkpoint
from tests.test_train import PPO_TINY, TINY, compose_config, run_evaluate, run_train


@pytest.mark.parametrize(
    "centralized, share",
    [(False, True), (True, False), (False, False)],
    ids=["shared", "per-agent-centralized", "per-agent-local"],
)
def test_a_stacked_network_is_k_independent_networks(centralized, share):
    torch.manual_seed(0)

    def plain():
        shape = dict(n_agent_inputs=6, n_agent_outputs=2, n_agents=3, num_cells=[16, 16])
        return MultiAgentMLP(**shape, centralized=centralized, share_params=share, activation_class=torch.nn.ReLU)

    singles = [plain() for _ in range(3)]
    stacked = SeedStackedMLP(3, 6, 2, [16, 16], n_agents=1 if share else 3, centralized=centralized)
    for k, single in enumerate(singles):
        stacked.copy_member_from(k, single)
    x = torch.randn(3 * 5, 4, 3, 6)  # seed-major: rows 5k .. 5k + 4 are seed k's
    expected = torch.cat([single(block) for single, block in zip(singles, x.chunk(3))])
    torch.testing.assert_close(stacked(x), expected)
    back = plain()
    stacked.copy_member_to(1, back)
    torch.testing.assert_close(back(x), singles[1](x))


def _layer_map(mlp: MultiAgentMLP) -> dict[str, tuple[str, str, int]]:
    """A plain network's layer name -> the stacked network's ``(weights, biases, index)``."""
    return {name: ("weights", "biases", i) for i, name in enumerate(_linear_names(mlp))}


def _member_slices(stacked: TensorDict, k: int, single: TensorDict, names: dict | list[str], grad: bool = False, n_seeds: int = 2) -> dict:
    """Seed k's slices of a loss's parameter TensorDict of stacked networks (or of their gradients),
    keyed as in one of plain networks: plain ``(..., "params", "<layer>", "weight")`` <-> stacked
    ``(..., "weights", "<index>")`` (``names``: the linear layers' names, or a ``_layer_map``), whose seed
    dim holds ``n_seeds`` blocks (of one network, or of one per agent), and PPO's
    ``state_independent_scale`` ``(2,)`` <-> ``(K, 2)``. The tanh head's bounds are left out."""
    if isinstance(names, list):
        names = {name: ("weights", "biases", i) for i, name in enumerate(names)}
    out = {}
    for key in single.keys(True, True):
        if "params" in key:
            *prefix, _, layer, kind = key
            weights, biases, index = names[layer]
            source = stacked.get((*prefix, weights if kind == "weight" else biases, str(index)))
            matrix = kind == "weight" and weights == "weights"
            seed_dim = source.dim() - (3 if matrix else 2)  # TD3Loss puts its twin critics in front
        elif key[-1] == "state_independent_scale":
            source, seed_dim = stacked.get(key), 0
        else:
            continue
        source = source.grad if grad else source.data
        if source is None:
            out[key] = None
            continue
        per_seed = source.shape[seed_dim] // n_seeds
        out[key] = source.narrow(seed_dim, k * per_seed, per_seed).reshape(single.get(key).shape)
    return out


def _copy_member_params(stacked: TensorDict, k: int, single: TensorDict, names: list[str]) -> None:
    for key, value in _member_slices(stacked, k, single, names).items():
        single.get(key).data.copy_(value)


def test_the_seed_stack_keeps_each_seed_to_its_own_steps():
    """A collected batch ``(K * E, T)`` becomes replay items ``(E * T, K)`` with seed k's steps in column k; every
    draw, with or without replacement, gives seed k's block rows of seed k only; each seed's gradients are clipped
    as a run of its own would clip them."""
    from torchrl.data import LazyTensorStorage, ReplayBuffer

    from formation.algorithms.seeds import SeedStack

    k, e, t = 3, 4, 5
    stack = SeedStack(k)
    seed_of_row = torch.arange(k).repeat_interleave(e).unsqueeze(-1).expand(k * e, t)  # (K * E, T): sub-env block -> seed
    batch = TensorDict({"seed": seed_of_row.clone(), "step": torch.arange(k * e * t).reshape(k * e, t)}, batch_size=[k * e, t])
    items = stack.items(batch)
    assert items.batch_size == (e * t, k) and (items["seed"] == torch.arange(k)).all()
    buffer = ReplayBuffer(storage=LazyTensorStorage(100), batch_size=7)  # as the algorithms build it: (K,) per item
    buffer.extend(items)
    drawn = stack.draw(buffer, n_batches=6, size=7)  # (U, K * B), seed-major
    assert drawn.batch_size == (6, k * 7) and (drawn["seed"] == torch.arange(k).repeat_interleave(7)).all()
    for minibatch in stack.epoch(buffer, size=5):  # without replacement: each seed's rows its own permutation
        assert (minibatch["seed"] == torch.arange(k).repeat_interleave(5)).all()
    assert sorted(torch.cat([m["step"][:5] for m in stack.epoch(buffer, size=5)]).tolist()) == items["step"][:, 0].tolist()

    torch.manual_seed(0)
    stacked = torch.nn.Parameter(torch.randn(k * 2, 3))  # seed-major: rows 2k, 2k + 1 are seed k's
    stacked.grad = torch.randn(k * 2, 3) * torch.tensor([0.1, 1.0, 10.0]).repeat_interleave(2).unsqueeze(-1)
    expected = []
    for block in stacked.grad.chunk(k):
        alone = torch.nn.Parameter(torch.zeros_like(block))
        alone.grad = block.clone()
        torch.nn.utils.clip_grad_norm_([alone], 1.0)
        expected.append(alone.grad)
    stack.clip_grad_norm_([stacked], 1.0)
    assert torch.allclose(stacked.grad, torch.cat(expected), rtol=1e-5)
    with pytest.raises(ValueError, match="run.seeds = 0"):
        SeedStack(0)


def test_one_update_of_k_seeds_equals_k_independent_updates(tmp_path):
    """Same parameters, same data: one stacked TD3 update (critic, actor, targets) moves each seed's
    networks exactly as that seed's own update would (loss scaling, per-seed Adam)."""
    from formation.algorithms.td3 import TD3
    from formation.envs.native import make_env

    common = TINY + ["algo.policy_noise=0", "algo.policy_delay=1", "logger=none"]
    stacked_cfg, single_cfg = compose_config(common + ["run.seeds=2"]), compose_config(common)
    stacked = TD3(stacked_cfg, make_env(stacked_cfg, num_envs=16), 40, torch.device("cpu"))
    singles = [TD3(single_cfg, make_env(single_cfg), 40, torch.device("cpu")) for _ in range(2)]
    actor_names = _layer_map(singles[0].actor[0].module)
    critic_names = _layer_map(make_critic(3, 6, single_cfg.model)[1].module)  # layer names only

    def names_of(attr):
        return actor_names if "actor" in attr else critic_names

    for k, single in enumerate(singles):
        for attr in ("actor_network_params", "target_actor_network_params", "qvalue_network_params", "target_qvalue_network_params"):
            _copy_member_params(getattr(stacked.loss, attr), k, getattr(single.loss, attr), names_of(attr))

    env = make_env(single_cfg, num_envs=2 * 12)
    batch = env.rollout(3, break_when_any_done=False).reshape(-1)  # 72 transitions: 36 per seed
    for key in ("done", "terminated"):
        batch["next", "agents", key] = batch["next", key].unsqueeze(-2).expand(-1, env.n_agents, 1)
    blocks = batch.select(*[k for k in batch.keys(True, True) if k[0] in ("agents", "next")]).chunk(2)
    torch.manual_seed(1)
    stacked_losses = stacked.update(torch.cat([b.clone() for b in blocks]))
    single_losses = [single.update(block.clone()) for single, block in zip(singles, blocks)]
    for name in ("loss_qvalue", "loss_actor"):
        assert float(stacked_losses[name]) == pytest.approx(sum(float(s[name]) for s in single_losses) / 2, rel=1e-5)
    for k, single in enumerate(singles):
        for attr in ("actor_network_params", "target_actor_network_params", "qvalue_network_params", "target_qvalue_network_params"):
            mine = getattr(single.loss, attr)
            for key, value in _member_slices(getattr(stacked.loss, attr), k, mine, names_of(attr)).items():
                torch.testing.assert_close(value, mine.get(key).data, rtol=1e-5, atol=1e-6, msg=f"{attr} {key} seed {k}")
        # the gradients too (Adam's steps alone would not show a wrongly scaled loss)
        for attr in ("actor_network_params", "qvalue_network_params"):
            mine = getattr(single.loss, attr)
            grads = _member_slices(getattr(stacked.loss, attr), k, mine, names_of(attr), grad=True)
            assert grads
            for key, value in grads.items():
                torch.testing.assert_close(value, mine.get(key).grad, rtol=1e-4, atol=1e-7, msg=f"grad {attr} {key} seed {k}")


@pytest.mark.parametrize("algo", ["mappo", "ippo"])
@pytest.mark.parametrize("max_grad_norm", ["null", "0.5"], ids=["unclipped", "clipped"])  # 0.5: below both seeds' norms
def test_one_ppo_update_of_k_seeds_equals_k_independent_updates(tmp_path, algo, max_grad_norm):
    """Same parameters, same data: one stacked PPO batch (GAE, the advantage normalised per seed, one
    minibatch per seed, the gradient clipped per seed, Adam) moves each seed's policy, scale and value
    (centralized, per-agent networks for MAPPO; local for IPPO) exactly as that seed's own update."""
    from formation.algorithms.ppo import PPO
    from formation.envs.native import make_env

    # one minibatch of the whole batch per seed: the draw order cannot matter
    common = PPO_TINY + [f"algo={algo}", "logger=none", "algo.epochs=1", "algo.minibatch_size=100000", f"algo.max_grad_norm={max_grad_norm}"]
    stacked_cfg, single_cfg = compose_config(common + ["run.seeds=2"]), compose_config(common)
    cpu = torch.device("cpu")
    stacked = PPO(stacked_cfg, make_env(stacked_cfg, num_envs=16), 40, cpu)
    singles = [PPO(single_cfg, make_env(single_cfg), 40, cpu) for _ in range(2)]
    names = _linear_names(singles[0].actor[0].module)
    params = ("actor_network_params", "critic_network_params")
    env = make_env(single_cfg, num_envs=2 * 8)
    with torch.no_grad():
        batch = env.rollout(5, policy=singles[0].policy, break_when_any_done=False)  # (16, 5): 8 envs per seed
    for key in ("done", "terminated"):
        batch["next", "agents", key] = batch["next", key].unsqueeze(-2).expand(*batch.shape, env.n_agents, 1)
    for k, single in enumerate(singles):
        for attr in params:
            _copy_member_params(getattr(stacked.loss, attr), k, getattr(single.loss, attr), names)
        with torch.no_grad():
            single.scale.state_independent_scale.add_(0.1 * (k + 1))  # off the data's policy: a gradient for the scale
            stacked.scale.state_independent_scale[k].copy_(single.scale.state_independent_scale)
    stacked.loss.target_critic_network_params.update_(stacked.loss.critic_network_params.data)
    blocks = batch.chunk(2)
    stacked_losses = stacked.learn(torch.cat([b.clone() for b in blocks]), 40)
    single_losses = [single.learn(block.clone(), 40) for single, block in zip(singles, blocks)]
    for name in ("loss_objective", "loss_critic"):
        assert stacked_losses[name][0] == pytest.approx(sum(s[name][0] for s in single_losses) / 2, rel=1e-4)
    for k, single in enumerate(singles):
        for attr in params:
            mine = getattr(single.loss, attr)
            moved = _member_slices(getattr(stacked.loss, attr), k, mine, names)
            grads = _member_slices(getattr(stacked.loss, attr), k, mine, names, grad=True)
            assert moved and any(g is not None for g in grads.values())
            for key, value in grads.items():
                torch.testing.assert_close(value, mine.get(key).grad, rtol=1e-4, atol=1e-7, msg=f"grad {attr} {key} seed {k}")
            for key, value in moved.items():
                torch.testing.assert_close(value, mine.get(key).data, rtol=1e-4, atol=1e-6, msg=f"{attr} {key} seed {k}")


def test_a_seeds_run_keeps_each_member_and_evaluates_each(tmp_path):
    run_train(*TINY, "run.seeds=2", "run.total_frames=400", f"hydra.run.dir={tmp_path}")
    stacked = load_checkpoint(tmp_path / "checkpoints" / "last.pt")
    assert stacked["config"]["run"]["seeds"] == 2 and stacked["counters"]["frames"] == 400  # frames per seed
    assert len(stacked["counters"]["best_success"]) == 2
    for k in range(2):
        member = load_checkpoint(tmp_path / f"seed_{k}" / "checkpoints" / "last.pt")
        assert (member["config"]["seed"], member["config"]["run"]["seeds"], member["member"]["index"]) == (k, 1, k)
        assert (tmp_path / f"seed_{k}" / "checkpoints" / "best.pt").is_file()
        assert (tmp_path / f"seed_{k}" / "logs" / "train" / "scalars" / "eval" / "success.csv").is_file()
    # the two members are different policies
    first, second = (load_checkpoint(tmp_path / f"seed_{k}" / "checkpoints" / "last.pt")["actor"] for k in range(2))
    assert not torch.equal(first["module.0.module.params.0.weight"], second["module.0.module.params.0.weight"])

    run_evaluate(f"eval.run={tmp_path}", "eval.episodes=8", "eval.gif=false", f"hydra.run.dir={tmp_path}/eval_hydra")
    grouped = (tmp_path / "eval" / "rl" / "comparison.md").read_text().split("Over seeds")[1]
    assert [line.split("|")[2].strip() for line in grouped.splitlines() if line.startswith("| ") and "configuration" not in line] == ["2"]
    assert all((tmp_path / f"seed_{k}" / "eval" / "rl" / "metrics.json").is_file() for k in range(2))

    # the stacked checkpoint is for resumes; a member is not resumable on its own
    proc = run_train(f"resume={tmp_path}/seed_1", f"hydra.run.dir={tmp_path}/ignored", check=False)
    assert proc.returncode != 0 and f"is seed 1 of the 2-seed run {tmp_path}: resume that run" in proc.stderr


def test_members_evaluate_as_the_run_evaluated_them(tmp_path):
    """A member's exported last.pt, evaluated alone on the training evaluation's scenarios, scores
    what the stacked run's final evaluation gave that seed."""
    from formation.algorithms.networks import make_actor
    from formation.evaluation.evaluate import run_episodes
    from formation.evaluation.metrics import task_metrics
    from formation.training.trainer import Trainer

    config = compose_config(TINY + ["run.seeds=3", "run.total_frames=400", "run.eval_episodes=16", "logger=csv"])
    trainer = Trainer(config, tmp_path)
    trainer.train()
    final = trainer.evaluate_seeds()
    single = compose_config(TINY + ["run.eval_episodes=16"])
    from formation.envs.native import make_env

    env = make_env(single, num_envs=16, seed=single.run.eval_seed)
    for k in range(3):
        actor = make_actor(env.n_agents, env.obs_dim, env.full_action_spec_unbatched["agents", "action"], single.model)
        actor.load_state_dict(load_checkpoint(tmp_path / f"seed_{k}" / "checkpoints" / "last.pt")["actor"])
        alone = task_metrics(run_episodes(env, actor, seed=single.run.eval_seed), env.task)
        assert alone["episode_return"].mean().item() == pytest.approx(final[k]["episode_return"], rel=1e-4)
