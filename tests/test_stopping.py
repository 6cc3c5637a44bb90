"""A run stops when it has learned (formation.training.stopping): every seed's deployed policy held the target, on the
evaluation and in the paired test, for run.stop_evaluations evaluations in a row; the frame budget stays the cap."""

from types import SimpleNamespace

import pytest

from formation.runs.checkpoint import load_checkpoint
from formation.training.stopping import StopWhenLearned, deployed_paired_score
from formation.training.trainer import Trainer, callbacks_from_config
from tests.test_train import TINY, compose_config


class StubTrainer(SimpleNamespace):
    def request_stop(self, reason):
        self.reason = reason


def evaluation(success, kept=None, candidate=None, replaced=0.0):
    metrics = {"success": success}
    if kept is not None:
        metrics.update(select_kept=kept, select_candidate=candidate, select_replaced=replaced)
    return metrics


def test_the_paired_score_is_the_deployed_policys():
    assert deployed_paired_score(evaluation(1.0)) is None
    assert deployed_paired_score(evaluation(1.0, kept=0.9, candidate=1.0, replaced=1.0)) == 1.0  # the candidate replaced it
    assert deployed_paired_score(evaluation(1.0, kept=0.9, candidate=0.5, replaced=0.0)) == 0.9  # the kept one stays


def test_every_seed_must_hold_for_the_evaluations_in_a_row():
    stop = StopWhenLearned(0.99, 3)
    trainer = StubTrainer(n_seeds=2, reason=None, score_metric="success", score_is_rate=True)
    stop.on_setup(trainer)
    held, missed = evaluation(1.0, 1.0, 1.0, 1.0), evaluation(0.985, 1.0, 1.0, 1.0)
    paired_low = evaluation(1.0, kept=0.97, candidate=1.0, replaced=0.0)  # the evaluation holds, the paired test does not agree
    for seeds in ([held, held], [held, missed], [held, held], [held, paired_low], [held, held], [held, held]):
        stop.on_evaluated(trainer, seeds)
        assert trainer.reason is None, stop.streaks
    assert stop.streaks == [6, 2]
    stop.on_evaluated(trainer, [held, held])
    assert trainer.reason == "learned: every seed's deployed policy held success >= 0.99 for 3 evaluations in a row"
    restored = StopWhenLearned(0.99, 3)
    restored.load_state_dict(stop.state_dict())
    assert restored.streaks == [7, 3]


def test_a_score_that_is_no_rate_never_stops_a_run():
    """A scenario of VMAS's own scores by its return: a target success rate means nothing there, the budget ends it."""
    stop = StopWhenLearned(0.99, 1)
    trainer = StubTrainer(n_seeds=1, reason=None, score_metric="episode_return", score_is_rate=False)
    stop.on_setup(trainer)
    stop.on_evaluated(trainer, [{"episode_return": 50.0}])
    assert trainer.reason is None


def test_the_defaults_stop_once_learned_and_zero_trains_to_the_budget():
    names = lambda overrides: [type(c).__name__ for c in callbacks_from_config(compose_config(overrides))]  # noqa: E731
    assert names([]) == ["PolicySelection", "StopWhenLearned"]  # after the paired test, whose scores it reads
    assert names(["run.stop_success=0"]) == ["PolicySelection"]


class AlwaysHolds(StopWhenLearned):
    def holds(self, metrics):
        return True


@pytest.mark.parametrize("seeds", [1, 2])
def test_a_run_that_has_learned_stops_saves_its_policy_and_says_why(tmp_path, capsys, seeds):
    config = compose_config(TINY + ["logger=none", "run.total_frames=4000", "run.stop_success=0", f"run.seeds={seeds}"])
    trainer = Trainer(config, tmp_path, callbacks=[AlwaysHolds(0.99, 3)])
    result = trainer.train()
    assert result["frames"] == 600 and result["learned"]  # evaluations at 200, 400, 600 frames; the budget was 4,000
    out = capsys.readouterr().out
    assert "stopped at 600 of run.total_frames = 4000 frames" in out and "for 3 evaluations in a row" in out, out
    saved = load_checkpoint(tmp_path / "checkpoints" / "last.pt")
    assert saved["counters"]["frames"] == 600 and saved["callbacks"]["stop_when_learned"]["streaks"] == [3] * seeds


def test_a_run_that_does_not_learn_says_it_reached_its_budget(tmp_path, capsys):
    trainer = Trainer(compose_config(TINY + ["logger=none", "run.total_frames=400"]), tmp_path)
    result = trainer.train()
    assert result["frames"] == 400 and not result["learned"]
    assert "stopped at the frame budget, run.total_frames = 400" in capsys.readouterr().out
