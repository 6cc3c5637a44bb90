"""run.select_episodes: the run deploys the policy kept by a paired test on fresh scenarios (formation.training.selection)."""

import copy

import torch
from tensordict import TensorDict

from formation.runs.checkpoint import load_checkpoint
from formation.training.callbacks import Callback
from formation.training.selection import PolicySelection, selection_seed
from tests.test_train import TINY, compose_config


def selector_of(trainer) -> PolicySelection:
    """The run's policy-selection callback."""
    (selector,) = [c for c in trainer.callbacks if isinstance(c, PolicySelection)]
    return selector


def _parameters(module) -> torch.Tensor:
    return torch.nn.utils.parameters_to_vector(module.parameters())


def _with(module, params: TensorDict):
    """A copy of ``module`` holding ``params``."""
    module = copy.deepcopy(module)
    params.to_module(module)
    return module


def test_the_kept_policy_follows_each_seed_unless_its_candidate_is_worse(tmp_path):
    """Per seed: a candidate within the tolerance replaces the kept policy, a worse one does not; evaluation,
    the member checkpoints and a resume all use the kept policy."""
    from formation.training.trainer import Trainer

    config = compose_config(TINY + ["run.seeds=2", "run.select_episodes=4", "run.select_tolerance=0.05", "logger=none"])
    trainer = Trainer(config, tmp_path)
    selector, candidate = selector_of(trainer), trainer.algorithm.actor
    first = TensorDict.from_module(candidate).clone()
    with torch.no_grad():
        for p in trainer.algorithm._actor.parameters():  # the learner moves: a new candidate
            p.add_(0.1)
        trainer.algorithm.loss.target_actor_network_params.data.update_(TensorDict.from_module(trainer.algorithm._actor).data)
    second = TensorDict.from_module(trainer.algorithm.actor).clone()
    # seed 0's candidate is 0.04 worse (within 0.05): replaced; seed 1's 0.2 worse: kept
    scores = iter([torch.tensor([0.56, 0.5]), torch.tensor([0.6, 0.7])])
    selector.scores = lambda actor, seed: next(scores)
    result = selector.assess(trainer.algorithm.actor)
    assert result["replaced"].tolist() == [1.0, 0.0]
    kept = TensorDict.from_module(selector.kept)
    for key, value in kept.items(True, True):
        if value.dim() and value.shape[0] == 2:
            torch.testing.assert_close(value[0], second.get(key)[0])
            torch.testing.assert_close(value[1], first.get(key)[1])
    trainer._save_member(1, "kept.pt")  # seed 1's checkpoint holds its kept policy, not its candidate
    saved = load_checkpoint(tmp_path / "seed_1" / "checkpoints" / "kept.pt")["actor"]
    old, new = (trainer.algorithm.member_actor(1, _with(selector.kept, td)).state_dict() for td in (first, second))
    assert all(torch.equal(v, old[k]) for k, v in saved.items())
    assert not all(torch.equal(v, new[k]) for k, v in saved.items())

    from formation.evaluation.evaluate import run_episodes
    from formation.evaluation.metrics import task_metrics

    def returns(actor):  # (K,) each seed's mean return on the evaluation scenarios
        rollout = run_episodes(trainer.eval_env, actor, seed=config.run.eval_seed)
        return task_metrics(rollout, trainer.eval_env.task)["episode_return"].reshape(2, -1).mean(-1)

    evaluated = torch.tensor([m["episode_return"] for m in trainer.evaluate_seeds()])
    torch.testing.assert_close(evaluated, returns(selector.kept).float())
    assert not torch.allclose(evaluated, returns(trainer.algorithm.actor).float())

    resumed = Trainer(config, tmp_path / "resumed", resume_state=trainer.state())
    assert torch.equal(_parameters(selector_of(resumed).kept), _parameters(selector.kept))
    assert selector_of(resumed).assessments == selector.assessments == 1
    assert torch.equal(_parameters(resumed.algorithm.actor), _parameters(trainer.algorithm.actor))  # the learner's own


def test_selection_changes_what_is_deployed_but_never_the_learning(tmp_path):
    """The same run with and without run.select_episodes: the online actor and the critics end equal (the test's
    rollouts and every checkpoint fork the RNG); last.pt's actor is the kept policy, the learner's own in its algorithm state; the
    paired test's scores are logged."""
    from formation.training.trainer import Trainer

    base = TINY + ["run.seeds=2", "run.total_frames=600", "logger=csv"]
    torch.manual_seed(0)
    plain = Trainer(compose_config(base), tmp_path / "plain")
    plain.train()
    torch.manual_seed(0)
    selecting = Trainer(compose_config(base + ["run.select_episodes=6"]), tmp_path / "selecting")
    selecting.train()
    assert torch.equal(_parameters(plain.algorithm._actor), _parameters(selecting.algorithm._actor))
    assert all(torch.equal(a, b) for a, b in zip(plain.algorithm.critic_params, selecting.algorithm.critic_params))
    assert selector_of(selecting).assessments == 3  # every 200 frames
    state = load_checkpoint(tmp_path / "selecting" / "checkpoints" / "last.pt")
    assert all(torch.equal(v, selector_of(selecting).kept.state_dict()[k]) for k, v in state["actor"].items())
    assert all(torch.equal(v, selecting.algorithm._actor.state_dict()[k]) for k, v in state["algorithm"]["actor"].items())
    assert state["callbacks"]["policy_selection"]["assessments"] == 3
    logged = tmp_path / "selecting" / "seed_0" / "logs" / "train" / "scalars" / "eval"
    assert {"select_candidate.csv", "select_kept.csv", "select_replaced.csv"} <= {p.name for p in logged.iterdir()}


def test_each_assessment_has_new_scenarios_and_never_the_evaluations():
    seeds = {selection_seed(3, i, 12345) for i in range(100)}
    assert len(seeds) == 100 and 12345 not in seeds
    assert selection_seed(0, 12345 - 1_000_003, 12345) != 12345


def test_a_resume_may_start_or_stop_selecting(tmp_path):
    """Resumed with run.select_episodes from a run that did not select, the kept policy starts as the policy the run
    deployed; resumed without it from one that did, the learner gets its own deployed actor back, not the kept one."""
    from formation.training.trainer import Trainer

    plain, selecting = (
        compose_config(TINY + ["logger=none", "algo.deploy=online"] + extra) for extra in (["run.select_episodes=0"], ["run.select_episodes=4"])
    )
    before = Trainer(plain, tmp_path / "a")
    with torch.no_grad():
        for p in before.algorithm.actor.parameters():
            p.add_(0.1)
    after = Trainer(selecting, tmp_path / "b", resume_state=before.state())
    assert torch.equal(_parameters(selector_of(after).kept), _parameters(before.algorithm.actor))
    assert selector_of(after).assessments == 0

    with torch.no_grad():
        for p in selector_of(after).kept.parameters():  # the kept policy moves away from the learner's
            p.sub_(0.3)
    back = Trainer(plain, tmp_path / "c", resume_state=after.state())
    assert torch.equal(_parameters(back.algorithm.actor), _parameters(after.algorithm.actor))


class Counting(Callback):
    """Counts the hooks it sees and keeps the count in the checkpoint."""

    name = "counting"

    def __init__(self):
        self.setups, self.batches, self.evaluations = 0, 0, 0

    def on_setup(self, trainer):
        self.setups += 1

    def on_batch(self, trainer, batch, logs):
        self.batches += 1
        logs["train/counted"] = float(self.batches)

    def on_evaluation(self, trainer):
        self.evaluations += 1
        return {"counted": torch.full((trainer.n_seeds,), float(self.evaluations))}

    def state_dict(self):
        return {"batches": self.batches}

    def load_state_dict(self, state):
        self.batches = state["batches"]


def test_a_callback_plugs_into_the_loop_and_its_state_resumes(tmp_path):
    """Trainer(callbacks=[...]): every hook is called (setup once, each batch, each evaluation, its metrics beside the
    evaluation's), its state rides in last.pt, and a resume hands it back; the run itself is unchanged."""
    from formation.training.trainer import Trainer

    config = compose_config(TINY + ["logger=none", "run.total_frames=400"])
    counting = Counting()
    trainer = Trainer(config, tmp_path / "a", callbacks=[counting])
    result = trainer.train()
    plain = Trainer(config, tmp_path / "b")
    plain.train()
    assert trainer.loss_history == plain.loss_history
    assert (counting.setups, counting.batches, counting.evaluations) == (1, 10, 2)  # 10 batches of 40, evaluated at 200 and 400
    assert result["counted"] == 2.0
    state = load_checkpoint(tmp_path / "a" / "checkpoints" / "last.pt")
    assert state["callbacks"]["counting"] == {"batches": 10}
    again = Counting()
    Trainer(config, tmp_path / "c", resume_state=state, callbacks=[again])
    assert again.batches == 10 and again.setups == 1
