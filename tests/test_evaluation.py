"""Metrics on hand-built trajectories, the classical baseline, and evaluate.py end to end."""

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from formation.config.paper import paper_env, paper_reward
from formation.envs.native import FormationEnv
from formation.evaluation.baselines import make_classical_policy
from formation.evaluation.evaluate import episode_metrics, first_episode_mask, run_episodes, summarize
from formation.task.shapes import make_formation

ROOT = Path(__file__).resolve().parents[1]
TEAM = paper_reward(name="team", c_f=-1.0, c_g=-1.0, goal_bonus="team", termination="ring_and_formation")


def hand_rollout(start, steps, done_at, reached_at=None, rewards=None):
    """One episode of N agents: positions (T, N, 2) after each step, done at step index done_at."""
    t = steps.shape[0]
    done = torch.zeros(1, t, 1, dtype=torch.bool)
    done[0, done_at] = True
    reached = torch.zeros(1, t, 1, dtype=torch.bool)
    if reached_at is not None:
        reached[0, reached_at:] = True
    reward = torch.ones(1, t, steps.shape[1], 1) if rewards is None else rewards
    return TensorDict(
        {
            ("agents", "position"): torch.cat([start.unsqueeze(0), steps[:-1]]).unsqueeze(0),
            ("next", "agents", "position"): steps.unsqueeze(0),
            ("next", "agents", "reward"): reward,
            ("next", "done"): done,
            ("next", "formation_reached"): reached,
            ("next", "rings_reached"): reached,
        },
        batch_size=[1, t],
    )


def test_first_episode_mask():
    done = torch.tensor([[False, True, False, True], [False, False, False, True]])
    assert first_episode_mask(done).tolist() == [[True, True, False, False], [True, True, True, True]]


def test_metrics_of_a_hand_built_episode():
    a_fm = torch.tensor([[0.0, 2.0], [2.0, 0.0]])
    start = torch.tensor([[0.0, 0.0], [3.0, 0.0]])
    # agent 1 walks left 0.5 per step: distances 2.5, 2.0, 1.5 (error 0.5, 0, 0.5), then the episode ends;
    # the step after the done belongs to the next episode and must be ignored
    steps = torch.tensor([[[0.0, 0.0], [2.5, 0.0]], [[0.0, 0.0], [2.0, 0.0]], [[0.0, 0.0], [1.5, 0.0]], [[0.0, 0.0], [0.1, 0.0]]])
    m = episode_metrics(hand_rollout(start, steps, done_at=2, reached_at=1), a_fm, torch.tensor([True, True]), d_safe=1.0)
    assert m["final_formation_error"].item() == pytest.approx(0.5)
    assert m["mean_formation_error"].item() == pytest.approx((0.5 + 0.0 + 0.5) / 3)
    assert m["time_to_goal"].item() == 2  # formation first held after the 2nd step
    assert m["min_distance"].item() == pytest.approx(1.5)
    assert m["collisions"].item() == 0 and m["success"].item() == 1.0
    assert m["episode_return"].item() == pytest.approx(3.0)  # 3 steps of mean reward 1
    # path ratio: agent 0 never moves (0 / clamp), agent 1 walked 1.5 in a straight line
    assert m["path_ratio"].item() == pytest.approx((0.0 + 1.0) / 2)


def test_collisions_are_counted_once_per_contact_and_spoil_success():
    a_fm = torch.tensor([[0.0, 2.0], [2.0, 0.0]])
    start = torch.tensor([[0.0, 0.0], [2.0, 0.0]])
    xs = [0.9, 0.8, 2.0, 0.5, 2.0]  # contact, same contact, apart, new contact, apart
    steps = torch.tensor([[[0.0, 0.0], [x, 0.0]] for x in xs])
    m = episode_metrics(hand_rollout(start, steps, done_at=4, reached_at=4), a_fm, torch.tensor([True, True]))
    assert m["collisions"].item() == 2
    assert m["success"].item() == 0.0 and m["min_distance"].item() == pytest.approx(0.5)


def test_two_non_cooperative_agents_meeting_are_no_contact_but_touching_a_cooperative_one_is():
    """The paper's Fig. 7 sends both non-cooperative agents to the goal: they meet there in every
    episode, whatever the policy does, so success and contacts count only pairs with a cooperative agent."""
    a_fm = torch.tensor([[0.0, 2.0, 2.0], [2.0, 0.0, 2.0], [2.0, 2.0, 0.0]])
    start = torch.tensor([[0.0, 0.0], [5.0, 0.0], [8.0, 0.0]])
    meet = torch.tensor([[[0.0, 0.0], [6.0, 0.0], [6.0, 0.0]]] * 3)  # agents 1 and 2 stand on one point
    cooperative_0 = torch.tensor([True, False, False])
    m = episode_metrics(hand_rollout(start, meet, done_at=2, reached_at=2), a_fm, cooperative_0)
    assert m["collisions"].item() == 0 and m["success"].item() == 1.0
    assert m["min_distance"].item() == pytest.approx(6.0)  # agent 0 to the others, not the scripted pair's 0
    assert episode_metrics(hand_rollout(start, meet, done_at=2, reached_at=2), a_fm, torch.ones(3, dtype=torch.bool))["success"].item() == 0.0
    touch = meet.clone()
    touch[1:, 0] = torch.tensor([5.5, 0.0])  # agent 0 walks into the scripted pair at step 1
    m = episode_metrics(hand_rollout(start, touch, done_at=2, reached_at=2), a_fm, cooperative_0)
    assert m["collisions"].item() == 2 and m["success"].item() == 0.0  # two pairs, each a contact of agent 0
    # a mixture: each episode its own cooperative agents, (E, N)
    both = torch.cat([hand_rollout(start, meet, done_at=2, reached_at=2), hand_rollout(start, meet, done_at=2, reached_at=2)])
    m = episode_metrics(
        both, a_fm.expand(2, 3, 3), torch.tensor([[True, False, False], [True, True, False]]), a_gfm=None, present=torch.ones(2, 3, dtype=torch.bool)
    )
    assert m["success"].tolist() == [1.0, 0.0]


def test_obstacle_contacts_are_counted_once_per_contact_and_fail_success():
    a_fm = torch.tensor([[0.0, 2.0], [2.0, 0.0]])
    start = torch.tensor([[0.0, 0.0], [2.0, 0.0]])
    # obstacles of radius 0.5 at (0, 3) and (2, 3): an agent touches one when closer than 0.5 + d_safe / 2 = 1
    ys = [1.0, 2.5, 2.1, 1.0, 2.5, 1.0]  # apart, contact, same contact, apart, new contact, apart
    steps = torch.tensor([[[0.0, y], [2.0, y]] for y in ys])  # agent 0 below the first, agent 1 below the second
    rollout = hand_rollout(start, steps, done_at=5, reached_at=5)
    rollout["obstacles"] = torch.tensor([[0.0, 3.0, 0.5], [2.0, 3.0, 0.5]]).expand(1, 6, 2, 3)
    both = episode_metrics(rollout, a_fm, torch.tensor([True, True]), d_safe=1.0)
    assert both["obstacle_contacts"].item() == 4  # two contacts each
    only_agent_0 = episode_metrics(rollout, a_fm, torch.tensor([True, False]), d_safe=1.0)
    assert only_agent_0["obstacle_contacts"].item() == 2  # a non-cooperative agent's contacts are not counted
    assert both["success"].item() == 0.0  # the formation held at the end, but an agent touched an obstacle
    rollout["obstacles"] = torch.tensor([[0.0, 9.0, 0.5], [2.0, 9.0, 0.5]]).expand(1, 6, 2, 3)  # out of the way
    assert episode_metrics(rollout, a_fm, torch.tensor([True, True]), d_safe=1.0)["success"].item() == 1.0
    assert "obstacle_contacts" not in episode_metrics(hand_rollout(start, steps, done_at=5), a_fm, torch.tensor([True, True]))


def test_never_reached_gives_nan_time_and_summary_ignores_it():
    a_fm = torch.tensor([[0.0, 2.0], [2.0, 0.0]])
    start = torch.tensor([[0.0, 0.0], [5.0, 0.0]])
    steps = torch.tensor([[[0.0, 0.0], [5.0, 0.0]]] * 3)
    m = episode_metrics(hand_rollout(start, steps, done_at=2), a_fm, torch.tensor([True, True]))
    assert math.isnan(m["time_to_goal"].item()) and m["success"].item() == 0
    s = summarize({"x": torch.tensor([1.0, float("nan"), 3.0]), "y": torch.ones(50)})
    assert s["x"]["mean"] == 2.0 and s["x"]["n"] == 2
    assert s["y"]["ci_low"] == s["y"]["ci_high"] == 1.0


def test_classical_controller_reaches_v3_from_easy_starts():
    env = FormationEnv(make_formation("v"), paper_env(), reward=TEAM, num_envs=64, seed=0, goal_distance_min=3, goal_distance_max=4)
    policy = make_classical_policy(env.formation, env.config.v_max)
    m = episode_metrics(run_episodes(env, policy, seed=0), env.formation.a_fm, env.active_agents, 1.0)
    assert m["success"].mean() > 0.9
    random = episode_metrics(run_episodes(env, None, seed=0), env.formation.a_fm, env.active_agents, 1.0)
    assert random["success"].mean() < 0.1


def test_same_seed_same_metrics():
    def once():
        env = FormationEnv(make_formation("x"), paper_env(), reward=TEAM, num_envs=16, seed=5)
        r = run_episodes(env, make_classical_policy(env.formation, 2.0), seed=3)
        return episode_metrics(r, env.formation.a_fm, env.active_agents)

    a, b = once(), once()
    for k in a:
        torch.testing.assert_close(a[k], b[k], equal_nan=True)


def run_evaluate(*overrides, check=True):
    proc = subprocess.run(
        [sys.executable, "evaluate.py", *overrides],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env={"RL_WARNINGS": "False", "PATH": "", "WANDB_MODE": "offline", "MPLBACKEND": "Agg"},
    )
    if check and proc.returncode != 0:
        raise AssertionError(proc.stdout[-3000:] + proc.stderr[-3000:])
    return proc


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from tests.test_train import TINY, run_train

    run = tmp_path_factory.mktemp("run")
    run_train(*TINY, "run.total_frames=200", f"hydra.run.dir={run}")
    return run


@pytest.mark.parametrize("override", ["algo=mappo", "run.eval_episodes=3", "model.actor_cells=[8]", "seed=3"])
def test_training_settings_are_refused_by_an_evaluation(override):
    from formation.config.schema import ConfigError
    from formation.evaluation.evaluate import refuse_training_overrides

    refuse_training_overrides(["formation=x", "env.obs_noise=0.1", "eval.episodes=4", "device=cpu", "+reward.d_near=2"])  # they apply
    with pytest.raises(ConfigError, match=rf"^{re.escape(override)}: training settings do not apply to an evaluation"):
        refuse_training_overrides(["formation=x", override])


def test_an_evaluation_with_a_training_setting_stops_before_it_writes(tiny_run, tmp_path):
    proc = run_evaluate(f"run={tiny_run}", "algo=mappo", "eval.name=refused", f"hydra.run.dir={tmp_path}/out", check=False)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert "error: algo=mappo: training settings do not apply to an evaluation" in proc.stderr
    assert not (tiny_run / "eval" / "refused").exists()


def test_evaluate_end_to_end(tiny_run, tmp_path):
    run_evaluate(f"run={tiny_run}", "episodes=8", f"hydra.run.dir={tmp_path}")  # short for eval.run / eval.episodes
    out = tiny_run / "eval" / "rl"
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["summary"]) >= {"success", "collisions", "time_to_goal", "path_ratio"}
    assert (out / "summary.md").read_text().startswith("| policy |")
    assert (out / "trajectories.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "episode.gif").read_bytes()[:3] == b"GIF"
    # the same seed gives the same metrics; a scenario override changes the scenario, not the policy
    run_evaluate(f"eval.run={tiny_run}", "eval.episodes=8", "eval.gif=false", "eval.name=again", f"hydra.run.dir={tmp_path}")
    again = json.loads((tiny_run / "eval" / "again" / "metrics.json").read_text())
    assert again["summary"] == metrics["summary"]
    run_evaluate(
        f"eval.run={tiny_run}", "eval.episodes=8", "eval.gif=false", "eval.name=noncoop", "eval.noncooperative=[2]", f"hydra.run.dir={tmp_path}"
    )
    noncoop = json.loads((tiny_run / "eval" / "noncoop" / "metrics.json").read_text())
    assert noncoop["config"]["env"]["noncooperative"] == [2]


def test_baselines_without_a_checkpoint(tmp_path):
    for policy in ("classical", "random"):
        run_evaluate(f"eval.policy={policy}", "formation=x", "eval.episodes=8", "eval.gif=false", f"hydra.run.dir={tmp_path}")
        assert json.loads((tmp_path / policy / "metrics.json").read_text())["policy"] == policy


def test_an_evaluation_that_cannot_fit_in_memory_says_so_before_it_starts(tmp_path):
    out = tmp_path / "out"
    proc = run_evaluate(
        "eval.policy=classical",
        "formation=circle",
        "formation.n_agents=100",
        "eval.episodes=100000000",
        "env.max_steps=400",
        f"hydra.run.dir={out}",
        check=False,
    )
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    line = proc.stderr.strip().splitlines()[-1]
    assert re.fullmatch(
        r"error: eval\.episodes = 100000000 of 100 agents for 400 steps need about [\d.]+ GiB and cpu has "
        r"[\d.]+ GiB free: evaluate at most about \d+ episodes",
        line,
    ), line
    assert not (out / "classical").exists()


def test_an_evaluation_is_let_through_only_with_headroom_over_its_estimate(monkeypatch):
    """Measured peaks reach 1.05 times the estimate: free memory of 1.1 times it is refused, 1.3 times it passes."""
    from types import SimpleNamespace

    import formation.evaluation.rollout as evaluation

    config = SimpleNamespace(eval=SimpleNamespace(episodes=1000), env=SimpleNamespace(max_steps=400))
    estimate = evaluation.rollout_bytes(1000, 100, 400, 16)
    monkeypatch.setattr(evaluation, "available_bytes", lambda device: int(1.1 * estimate))
    with pytest.raises(evaluation.ConfigError, match="evaluate at most about"):
        evaluation.check_fits(config, 100, 16, torch.device("cpu"))
    monkeypatch.setattr(evaluation, "available_bytes", lambda device: int(1.3 * estimate))
    evaluation.check_fits(config, 100, 16, torch.device("cpu"))


def test_mismatched_and_corrupt_checkpoints_give_clear_errors(tiny_run, tmp_path):
    proc = run_evaluate(f"eval.run={tiny_run}", "env.observed_neighbours=2", f"hydra.run.dir={tmp_path}", check=False)
    assert proc.returncode != 0 and "env.observed_neighbours: 4 in the checkpoint, 2 requested" in proc.stderr
    proc = run_evaluate(f"eval.run={tiny_run}", "env.observation=paper", f"hydra.run.dir={tmp_path}", check=False)
    assert proc.returncode != 0 and "env.observation" in proc.stderr
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"garbage")
    proc = run_evaluate(f"eval.checkpoint={bad}", f"hydra.run.dir={tmp_path}", check=False)
    assert proc.returncode != 0 and "is truncated, corrupt or not a formation checkpoint" in proc.stderr
    assert "Traceback" not in proc.stderr
    for bad_args in ([f"eval.run={tmp_path / 'nonexistent'}"], [f"eval.run={tiny_run}", "eval.episodes=0"]):
        proc = run_evaluate(*bad_args, f"hydra.run.dir={tmp_path}", check=False)
        assert proc.returncode != 0 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert "eval.episodes = 0 must be >= 1" in proc.stderr


def test_a_slot_policy_evaluates_on_teams_it_never_trained_on(tmp_path):
    """A policy of the mixture (any N) runs on V-3 and on a 15-agent circle; a slot policy with another
    number of observed neighbours is refused, naming the key."""
    from tests.test_train import TINY, run_train

    run = tmp_path / "run"
    run_train(
        *TINY,
        "experiment=generalist",
        "formation.n_agents=5",
        "run.total_frames=200",
        "run.eval_episodes=4",
        "env.noncooperative_prob=0.5",
        "env.failure_prob=0.5",
        "run.time_limit_minutes=0",
        f"hydra.run.dir={run}",
    )
    for scenario, name in ((["formation=v"], "v3"), (["formation=circle", "formation.n_agents=15"], "circle15")):
        run_evaluate(f"run={run}", *scenario, "episodes=4", "eval.gif=false", f"eval.name={name}", f"hydra.run.dir={tmp_path}")
        summary = json.loads((run / "eval" / name / "metrics.json").read_text())
        assert summary["config"]["formation"]["n_agents"] == (3 if name == "v3" else 15)
        assert (run / "eval" / name / "trajectories.png").exists()
        # the run's time limit (150) was its own team's: another team gets its own, the circle's farthest trip + 50
        trip = 8 + 5 * math.sqrt(2) + 1 + 1 / math.sin(math.pi / 15)
        assert summary["max_steps"] == (150 if name == "v3" else math.ceil(trip / 0.2) + 50) and summary["config"]["env"]["max_steps"] is None
        assert "time limit" in (run / "eval" / name / "report.html").read_text()
    # the paper's Fig. 7 written on the command line replaces the training's random roles
    run_evaluate(
        f"run={run}",
        "formation=diamond",
        "formation.n_agents=10",
        "eval.noncooperative=[8,9]",
        "episodes=4",
        "env.max_steps=120",
        "eval.gif=false",
        "eval.name=fig7",
        f"hydra.run.dir={tmp_path}",
    )
    fig7 = json.loads((run / "eval" / "fig7" / "metrics.json").read_text())
    env = fig7["config"]["env"]
    assert env["noncooperative"] == [8, 9] and env["noncooperative_prob"] == env["failure_prob"] == 0.0
    assert fig7["max_steps"] == env["max_steps"] == 120  # a number on the command line is kept
    summary = json.loads((run / "eval" / "circle15" / "metrics.json").read_text())
    assert summary["config"]["env"]["noncooperative_prob"] == 0.5  # no roles written: the training's distribution
    proc = run_evaluate(f"run={run}", "formation=v", "env.observed_neighbours=2", f"hydra.run.dir={tmp_path}", check=False)
    assert proc.returncode != 0 and "env.observed_neighbours: 4 in the checkpoint, 2 requested" in proc.stderr


def test_scenario_metrics_of_a_hand_built_rollout():
    """Episode 0 ends by the scenario itself at step 2 (then a second episode starts), episode 1 runs to the time limit."""
    from formation.evaluation.metrics import scenario_metrics

    terminated = torch.tensor([[False, True, False, False], [False, False, False, False]]).unsqueeze(-1)
    truncated = torch.tensor([[False, False, False, False], [False, False, False, True]]).unsqueeze(-1)
    reward = torch.tensor([[1.0, 3.0], [2.0, 2.0], [9.0, 9.0], [9.0, 9.0]]).expand(2, 4, 2).clone().unsqueeze(-1)  # (E, T, N, 1)
    rollout = TensorDict(
        {"next": {"terminated": terminated, "done": terminated | truncated, "agents": TensorDict({"reward": reward}, batch_size=(2, 4, 2))}},
        batch_size=(2, 4),
    )
    metrics = scenario_metrics(rollout)
    torch.testing.assert_close(metrics["episode_return"], torch.tensor([2.0 + 2.0, 2.0 + 2.0 + 9.0 + 9.0]))
    torch.testing.assert_close(metrics["episode_length"], torch.tensor([2.0, 4.0]))
    torch.testing.assert_close(metrics["scenario_done"], torch.tensor([1.0, 0.0]))


def test_a_vmas_scenario_of_its_own_trains_and_evaluates(tmp_path):
    """env=navigation (VMAS's own scenario with BenchMARL's settings): TD3 trains on it, evaluate.py reports
    its return, episode length and how often every agent reached its goal, and refuses the classical controller."""
    from tests.test_train import TINY, run_train

    run = tmp_path / "run"
    run_train(*TINY, "env=navigation", "run.total_frames=400", "logger.log_every_frames=100000", f"hydra.run.dir={run}")
    evaluations = (run / "logs" / "train" / "scalars" / "eval" / "episode_return.csv").read_text().splitlines()
    assert [int(line.split(",")[0]) for line in evaluations] == [200, 400]  # every evaluation is logged, not only success's
    run_evaluate(f"run={run}", "episodes=4", "eval.gif=false", f"hydra.run.dir={tmp_path}")
    saved = json.loads((run / "eval" / "rl" / "metrics.json").read_text())
    summary = saved["summary"]
    assert set(summary) == {"episode_return", "episode_length", "scenario_done"}
    assert saved["config"]["env"]["scenario"] == "navigation" and saved["config"]["env"]["scenario_kwargs"]["shared_rew"] is False
    assert summary["episode_length"]["mean"] == 100 or summary["scenario_done"]["mean"] > 0
    proc = run_evaluate(f"run={run}", "policy=classical", "episodes=4", f"hydra.run.dir={tmp_path}", check=False)
    assert proc.returncode != 0 and "eval.policy = classical flies the formation task" in proc.stderr


def test_the_classical_controller_commands_world_velocities_whatever_the_agent_frame(tmp_path):
    """With env.agent_frame=slot the policy acts in its own axes; the classical baseline on that config still
    flies in world axes: the same episodes, the same metrics as on the world-frame config."""
    from formation.evaluation.evaluate import evaluate_policy
    from tests.test_train import compose_config

    base = ["formation=v", "env.observation=slot", "reward.slot_frame=world", "eval.episodes=16", "eval.gif=false"]
    _, _, world = evaluate_policy(compose_config(base), "classical", out_dir=tmp_path / "world")
    _, _, own = evaluate_policy(compose_config([*base, "env.agent_frame=slot"]), "classical", out_dir=tmp_path / "slot")
    assert own == world and world["success"]["mean"] > 0.5


def test_the_classical_controller_flies_the_slots_the_env_assigned(tmp_path):
    """env.slot_assignment = greedy gives agent i slot slot_i each episode and scores it there; the classical
    baseline takes slot_i's rows of A_FM and A_GFM, so it reaches those rings as with fixed slots (it used the
    paper's indices: 0 % of the rings on the diamond preset)."""
    from formation.evaluation.evaluate import evaluate_policy
    from tests.test_train import compose_config

    base = ["formation=x", "formation.n_agents=5", "env.observation=slot", "reward.slot_frame=world", "eval.episodes=32", "eval.gif=false"]
    _, _, fixed = evaluate_policy(compose_config(base), "classical", out_dir=tmp_path / "fixed")
    _, _, greedy = evaluate_policy(compose_config([*base, "env.slot_assignment=greedy"]), "classical", out_dir=tmp_path / "greedy")
    assert fixed["goal_reached"]["mean"] > 0.5
    assert greedy["goal_reached"]["mean"] >= fixed["goal_reached"]["mean"] - 0.1


def _mixture_env(num_envs):
    """A mixture of teams with greedy slots and random roles: every key a metric reads."""
    from formation.config.schema import FormationConfig
    from formation.task.teams import TeamPool

    pool = TeamPool(FormationConfig(name="mixed", n_agents=7, shapes=["v", "x", "circle"], min_agents=3), d_safe=1.0)
    env_config = paper_env(
        observation="slot",
        observed_neighbours=2,
        slot_assignment="greedy",
        max_steps=30,
        noncooperative_prob=0.5,
        failure_prob=0.5,
        reassign_on_failure=True,
    )
    return FormationEnv(pool, env_config, TEAM, num_envs=num_envs, seed=0)


def test_the_kept_rollout_is_env_rollout_without_the_observations():
    """run_episodes keeps only ROLLOUT_KEYS, step by step, and its steps are those of env.rollout."""
    from formation.evaluation.evaluate import ROLLOUT_KEYS
    from formation.evaluation.metrics import task_metrics

    env = _mixture_env(num_envs=8)
    torch.manual_seed(0)  # random actions draw from torch's generator
    kept = run_episodes(env, None, seed=3)
    torch.manual_seed(0)
    env.set_seed(3)
    full = env.rollout(env.config.max_steps, None, break_when_any_done=False)
    assert ("next", "agents", "observation") in full.keys(True) and ("next", "agents", "observation") not in kept.keys(True)
    assert set(kept.keys(True, True)) <= set(ROLLOUT_KEYS) and kept.batch_size == full.batch_size
    for key in kept.keys(True, True):
        assert torch.equal(kept[key], full[key]), key
    torch.manual_seed(0)
    assert torch.equal(run_episodes(env, None, seed=3, keys=None)["next", "agents", "observation"], full["next", "agents", "observation"])
    ours, theirs = task_metrics(kept, env.task), task_metrics(full, env.task)
    for name in ours:
        torch.testing.assert_close(ours[name], theirs[name], equal_nan=True, rtol=0, atol=0)


def test_metrics_in_chunks_equal_metrics_at_once():
    """Chunks of episodes and of steps change no metric of a mixture with slots and random roles: contacts that span
    two chunks of steps are counted once (a 1,000-agent rollout is measured a few steps at a time)."""
    from formation.evaluation.metrics import task_metrics

    env = _mixture_env(num_envs=12)
    rollout = run_episodes(env, None, seed=4)
    whole = task_metrics(rollout, env.task, chunk_elements=2**40)
    assert whole["collisions"].sum() > 0  # random actions: contacts, so the carry across chunks is exercised
    n = env.n_agents
    for elements in (5 * n * n, 5 * 7 * n * n, 12 * 64 * n * n):  # 5 episodes a step at a time, 5 x 7 steps, 12 x 64
        chunked = task_metrics(rollout, env.task, chunk_elements=elements)
        for name in whole:
            torch.testing.assert_close(chunked[name], whole[name], equal_nan=True, rtol=0, atol=0, msg=f"{name}, {elements}")


def test_compiled_metrics_are_the_eager_ones():
    """``env.compile``'s metrics (the pairwise maths through torch.compile, steps padded to whole chunks of 7) count
    the same contacts and successes as the eager ones, and the same errors and distances to float rounding."""
    from formation.evaluation.metrics import task_metrics

    env = _mixture_env(num_envs=6)
    rollout = run_episodes(env, None, seed=4)
    eager = task_metrics(rollout, env.task)
    compiled = task_metrics(rollout, env.task, chunk_elements=6 * 7 * env.n_agents**2, compiled=True)
    assert eager["collisions"].sum() > 0
    for name in ("success", "collisions", "goal_reached", "time_to_goal"):
        assert torch.equal(compiled[name].nan_to_num(-1), eager[name].nan_to_num(-1)), name
    for name in eager:
        torch.testing.assert_close(compiled[name], eager[name], equal_nan=True, rtol=1e-5, atol=1e-5, msg=name)
