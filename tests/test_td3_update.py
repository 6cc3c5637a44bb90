"""The batched TD3 update (formation.algorithms.td3_update) is TorchRL's TD3Loss: the same loss values, the same
parameter gradients, the same parameters after whole updates (critic, actor, targets), one seed and seed-stacked."""

import math

import pytest
import torch
from tensordict import TensorDict

from formation.algorithms.td3 import TRAINS, UPDATE_KEYS
from formation.training.trainer import Trainer
from tests.test_train import TINY, compose_config

CASES = {
    "one-seed": [],
    "three-seeds": ["run.seeds=3"],
    "reward-scale": ["algo.reward_scale=0.1"],
    "x5-two-seeds": ["formation=x", "formation.n_agents=5", "run.seeds=2", "algo.gamma=0.9"],
}


def filled_trainer(tmp_path, extra, seed=0):
    """A trainer of the TINY config whose buffer holds a few collected batches, with some terminated transitions."""
    trainer = Trainer(compose_config(TINY + ["logger=none", f"seed={seed}", *extra]), tmp_path)
    td3 = trainer.algorithm
    batches = iter(trainer.collector)
    for _ in range(4):
        batch = next(batches)
        terminated = batch.get(("next", "agents", "terminated"))
        batch.set(("next", "agents", "terminated"), torch.rand(terminated.shape) < 0.3)  # TD(0) must drop their bootstrap
        td3.store(batch)
    trainer.collector.shutdown()
    return trainer, td3


def columns(batch: TensorDict) -> list[torch.Tensor]:
    return [batch.get(key).clone() for key in UPDATE_KEYS]


def autograd_loss_and_grads(loss_fn, params, k, seed=1):
    """TD3Loss's loss and the parameter gradients of K times it (the step's: each seed's own mean) by autograd."""
    torch.manual_seed(seed)  # the smoothing noise: both draw it first, with one randn_like
    for p in params:
        p.grad = None
    loss = loss_fn()
    (loss * k).backward()
    return loss.detach(), [p.grad.clone() for p in params]


def hand_loss_and_grads(loss_fn, params, seed=1):
    """The batched update's loss and the gradients its backward pass wrote into the parameters' .grad."""
    torch.manual_seed(seed)
    for p in params:
        p.grad.fill_(float("nan"))  # every entry must be written
    loss = loss_fn()
    assert not loss.requires_grad
    return loss, [p.grad.clone() for p in params]


@pytest.mark.parametrize("extra", CASES.values(), ids=CASES.keys())
def test_the_losses_and_their_gradients_are_td3loss(tmp_path, extra):
    _, td3 = filled_trainer(tmp_path, extra)
    batch = td3.sample(1)[0]
    assert batch.batch_size == (td3.n_seeds * td3.batch_env_steps,)
    obs, action, next_obs, reward, terminated = columns(batch)
    assert terminated.any() and not terminated.all()
    reference = batch.clone()
    scale = td3.config.algo.reward_scale
    reference.set(("next", "agents", "reward"), reference.get(("next", "agents", "reward")) * scale)  # as TD3.update does
    for ours, theirs, params in [
        (lambda: td3.fast.value_loss(obs, action, next_obs, reward, terminated), lambda: td3.loss.value_loss(reference)[0], td3.critic_params),
        (lambda: td3.fast.actor_loss(obs), lambda: td3.loss.actor_loss(reference)[0], td3.actor_params),
    ]:
        loss, grads = hand_loss_and_grads(ours, params)
        expected, expected_grads = autograd_loss_and_grads(theirs, params, td3.n_seeds)
        torch.testing.assert_close(loss, expected, rtol=1e-5, atol=1e-6)
        for grad, expected_grad in zip(grads, expected_grads, strict=True):
            torch.testing.assert_close(grad, expected_grad, rtol=1e-4, atol=1e-6)
        assert any(g.abs().sum() > 0 for g in grads)


def reference_update(td3, batch) -> None:
    """One TD3 update through TD3Loss and SoftUpdate themselves: a critic step, every policy_delay-th an actor step
    and the target update (the mean over K seeds' rows times K: each seed's own mean loss)."""
    reward = ("next", "agents", "reward")
    batch.set(reward, batch.get(reward) * td3.config.algo.reward_scale)  # algo.reward_scale: the targets' reward factor
    td3.updates += 1
    steps = [(td3.loss.value_loss, td3.optim_critic)]
    if td3.updates % td3.config.algo.policy_delay == 0:
        steps.append((td3.loss.actor_loss, td3.optim_actor))
    for loss_fn, optimizer in steps:
        loss, _ = loss_fn(batch)
        optimizer.zero_grad(set_to_none=True)
        (loss * td3.n_seeds).backward()
        optimizer.step()
    if len(steps) == 2:
        td3.target_updater.step()


@pytest.mark.parametrize("extra", [CASES["one-seed"], CASES["three-seeds"]], ids=["one-seed", "three-seeds"])
def test_whole_updates_leave_the_parameters_td3loss_and_softupdate_leave(tmp_path, extra):
    """Four updates (two actor steps and target updates at policy_delay 2) through the batched path and through
    TD3Loss + SoftUpdate, from the same start and on the same batches: the same parameters and targets."""
    _, ours = filled_trainer(tmp_path / "a", extra)
    _, theirs = filled_trainer(tmp_path / "b", extra)
    for td3 in (ours, theirs):  # SGD: Adam's first steps are about sign(gradient), which rounding flips where it is ~0
        td3.optim_actor = td3.fast.optim_actor = torch.optim.SGD(td3.actor_params, lr=1e-4)
        td3.optim_critic = td3.fast.optim_critic = torch.optim.SGD(td3.critic_params, lr=1e-4)
    batches = ours.sample(4)
    for u in range(4):
        torch.manual_seed(10 + u)
        ours.fast_update(*columns(batches[u]))
        torch.manual_seed(10 + u)
        reference_update(theirs, batches[u].clone())
    assert ours.updates == theirs.updates == 4
    for name in ("actor_network_params", "qvalue_network_params", "target_actor_network_params", "target_qvalue_network_params"):
        mine, reference = getattr(ours.loss, name), getattr(theirs.loss, name)
        for key, value in mine.items(True, True):
            assert torch.isfinite(value).all(), f"{name} {key}"
            torch.testing.assert_close(value.data, reference.get(key).data, rtol=1e-4, atol=1e-6, msg=lambda m: f"{name} {key}: {m}")  # noqa: B023 (called at once)
    moved = TensorDict.from_module(filled_trainer(tmp_path / "c", extra)[1]._actor).data
    assert any((moved.get(k) != v).any() for k, v in TensorDict.from_module(ours._actor).data.items(True, True)), "nothing was learnt"


# Dynamo reads .grad of the layers' weight views (non-leaf reshapes of the parameters) while it traces: a UserWarning
@pytest.mark.filterwarnings("ignore:The .grad attribute of a Tensor that is not a leaf Tensor")
def test_the_compiled_update_is_the_eager_one(tmp_path, monkeypatch):
    """algo.compile=true (the cuda default; here on the CPU, without CUDA graphs): both steps under torch.compile
    leave the parameters the eager steps leave (the smoothing noise drawn as eager draws it)."""
    import torch._inductor.config as inductor

    monkeypatch.setattr(inductor, "fallback_random", True)
    _, compiled = filled_trainer(tmp_path / "a", ["algo.compile=true"])
    _, eager = filled_trainer(tmp_path / "b", ["algo.compile=false"])
    assert hasattr(compiled.fast._critic_step, "_torchdynamo_orig_callable") and not hasattr(eager.fast._critic_step, "_torchdynamo_orig_callable")
    batches = compiled.sample(4)
    for u in range(4):
        for td3 in (compiled, eager):
            torch.manual_seed(10 + u)
            td3.fast_update(*columns(batches[u]))
    for name in ("actor_network_params", "qvalue_network_params", "target_actor_network_params", "target_qvalue_network_params"):
        mine, reference = getattr(compiled.loss, name), getattr(eager.loss, name)
        for key, value in mine.items(True, True):
            torch.testing.assert_close(value.data, reference.get(key).data, rtol=1e-4, atol=1e-5, msg=lambda m: f"{name} {key}: {m}")  # noqa: B023 (called at once)


def test_medium_matmul_precision_holds_inside_the_updates_only(tmp_path, monkeypatch):
    """algo.matmul_precision=medium (what null takes for stacked seeds and the generalist): the updates' matmuls take bfloat16 products where oneDNN
    has them, close to float32 (the losses within 1 %, the gradients' direction kept), and the caller's float32 holds
    outside ``learn`` (the collector, the evaluations)."""
    from formation.algorithms.td3 import matmul_precision

    sizes = ["model.actor_cells=[128,128]", "model.critic_cells=[128,128]", "algo.batch_size=256"]  # oneDNN's, not TINY's
    trainer = Trainer(compose_config(TINY + sizes + ["logger=none", "algo.matmul_precision=medium", "algo.warmup_frames=0"]), tmp_path)
    td3 = trainer.algorithm
    collected = next(iter(trainer.collector))
    trainer.collector.shutdown()
    inside = []
    update = td3.fast_update
    monkeypatch.setattr(td3, "fast_update", lambda *a: inside.append(torch.get_float32_matmul_precision()) or update(*a))
    td3.learn(collected, 10**12)
    assert inside and set(inside) == {"medium"} and torch.get_float32_matmul_precision() == "highest"

    obs, action, next_obs, reward, terminated = columns(td3.sample(1)[0])
    results = {}
    for precision in ("highest", "medium"):
        with matmul_precision(precision):
            results[precision] = hand_loss_and_grads(lambda: td3.fast.value_loss(obs, action, next_obs, reward, terminated), td3.critic_params)
    (exact, exact_grads), (reduced, reduced_grads) = results["highest"], results["medium"]
    torch.testing.assert_close(reduced, exact, rtol=1e-2, atol=0)
    flat = [torch.cat([g.flatten() for g in grads]) for grads in (reduced_grads, exact_grads)]
    cosine = torch.nn.functional.cosine_similarity(*flat, dim=0)
    assert cosine > 0.999
    if torch.ops.mkldnn._is_mkldnn_bf16_supported():  # where oneDNN has bfloat16 kernels, the setting must take effect
        assert reduced != exact


def test_matmul_precision_null_takes_medium_from_600_rows_of_all_seeds(tmp_path):
    """null (the default): a default run (one seed, 258 rows) stays float32; three stacked seeds of a team's rows
    (the grid's runs), and the generalist's 3 x 516, take medium; a value given stays."""
    from formation.algorithms.td3 import resolved_matmul_precision

    assert [resolved_matmul_precision(None, rows) for rows in (258, 516, 3 * 264, 3 * 516)] == ["highest", "highest", "medium", "medium"]
    assert resolved_matmul_precision("highest", 3 * 516) == "highest"
    seeds = Trainer(compose_config(TINY + ["logger=none", "run.seeds=3", "algo.batch_size=256"]), tmp_path).algorithm
    assert seeds.n_seeds * seeds.batch_env_steps * 3 == 3 * 258 and seeds.matmul_precision == "medium"


def masked_reference(td3, loss_fn, batch):
    """TD3Loss's elementwise loss under its loss mask (reduction "none": the masked rows zero), each seed's mean over
    its own rows that train, the seeds' mean: with one seed TD3Loss's own masked mean."""
    td3.loss.reduction = "none"
    try:
        elementwise = loss_fn(batch)[0]  # (K * B, N)
    finally:
        td3.loss.reduction = "mean"
    k, trains = td3.n_seeds, batch.get(TRAINS)
    return (elementwise.reshape(k, -1).sum(-1) / trains.reshape(k, -1).sum(-1).clamp_min(1)).mean()


@pytest.mark.parametrize("seeds", [1, 3])
@pytest.mark.parametrize("masked_share", [0.0, 0.3])
def test_the_masked_losses_are_td3loss_under_its_loss_mask(tmp_path, seeds, masked_share):
    """Where an action can be replaced (env.failure_prob), the rows that do not train (stopped, scripted) leave both
    losses: TD3Loss's own masked mean (loss_mask_key) per seed, its values and gradients; with nothing masked, the
    unmasked TD3Loss's."""
    trainer = Trainer(compose_config(TINY + ["logger=none", "env.failure_prob=0.5", f"run.seeds={seeds}"]), tmp_path)
    td3 = trainer.algorithm
    assert td3.masked and TRAINS in td3.update_keys
    batches = iter(trainer.collector)
    for _ in range(4):
        batch = next(batches)
        overridden = ("next", "agents", "overridden")
        batch.set(overridden, torch.rand(batch.get(overridden).shape) < masked_share)
        td3.store(batch)
    trainer.collector.shutdown()
    batch = td3.sample(1)[0]
    obs, action, next_obs, reward, terminated, trains = (batch.get(key).clone() for key in td3.update_keys)
    assert trains.dtype == torch.bool and trains.shape == obs.shape[:-1]
    assert trains.all() if masked_share == 0 else (0.5 < trains.float().mean() < 0.9)
    reference = batch.clone()
    reference.set(("next", "agents", "reward"), reference.get(("next", "agents", "reward")) * td3.config.algo.reward_scale)
    unmasked = reference.exclude(TRAINS)
    for ours, theirs, params in [
        (lambda: td3.fast.value_loss(obs, action, next_obs, reward, terminated, trains), td3.loss.value_loss, td3.critic_params),
        (lambda: td3.fast.actor_loss(obs, trains), td3.loss.actor_loss, td3.actor_params),
    ]:
        loss, grads = hand_loss_and_grads(ours, params)
        expected, expected_grads = autograd_loss_and_grads(lambda: masked_reference(td3, theirs, reference), params, td3.n_seeds)  # noqa: B023
        torch.testing.assert_close(loss, expected, rtol=1e-5, atol=1e-6)
        for grad, expected_grad in zip(grads, expected_grads, strict=True):
            torch.testing.assert_close(grad, expected_grad, rtol=1e-4, atol=1e-6)
        if seeds == 1:  # TorchRL's own reduction under the mask
            torch.testing.assert_close(loss, autograd_loss_and_grads(lambda: theirs(reference)[0], params, 1)[0], rtol=1e-5, atol=1e-6)  # noqa: B023
        if masked_share == 0:  # nothing masked: the unmasked loss
            torch.testing.assert_close(loss, autograd_loss_and_grads(lambda: theirs(unmasked)[0], params, 1)[0], rtol=1e-5, atol=1e-6)  # noqa: B023
        else:
            assert not torch.allclose(loss, autograd_loss_and_grads(lambda: theirs(unmasked)[0], params, 1)[0])  # noqa: B023


def test_runs_without_replaced_actions_store_and_train_unmasked(tmp_path):
    """A run where no action can be replaced (the defaults, the generalist) keeps the unmasked update: no mask key."""
    td3 = filled_trainer(tmp_path, [])[1]
    assert not td3.masked and TRAINS not in td3.buffer.storage[:1].keys(True) and td3.update_keys == UPDATE_KEYS


def test_a_buffer_written_before_the_mask_resumes_with_every_row_training(tmp_path):
    """A checkpoint's buffer without the mask key (written before it) loads with every row training, and the run
    stores and learns on."""
    state = filled_trainer(tmp_path / "a", ["env.failure_prob=0.5"])[1].state_dict(with_buffer=True)
    del state["buffer"]["data"]["agents"]["trains"]
    trainer = Trainer(compose_config(TINY + ["logger=none", "seed=0", "env.failure_prob=0.5"]), tmp_path / "b")
    td3 = trainer.algorithm
    td3.load_state_dict(state)
    stored = len(td3.buffer)
    assert stored > 0 and td3.buffer.storage[:stored].get(TRAINS).all()
    losses = td3.learn(next(iter(trainer.collector)), frames=10**6)
    trainer.collector.shutdown()
    assert len(td3.buffer) > stored and losses["loss_qvalue"] and all(math.isfinite(x) for x in losses["loss_qvalue"])
