"""train.py end to end: smoke runs, resume equality, config errors, multirun."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from formation.cli.store import as_config, register_configs
from formation.runs.checkpoint import load_checkpoint
from formation.task.shapes import FormationError

ROOT = Path(__file__).resolve().parents[1]
TINY = [
    "env.num_envs=8",
    "run.steps_per_batch=5",
    "algo.warmup_frames=80",
    "algo.batch_size=32",
    "run.eval_episodes=4",
    "run.eval_every_frames=200",
    "run.checkpoint_every_frames=200",
    "run.progress=false",
    "run.threads=1",
    "model.actor_cells=[32,32]",
    "model.critic_cells=[32,32]",
    "logger.log_every_frames=40",
]
register_configs()


def compose_config(overrides):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return as_config(compose("config", overrides=overrides))


def _run_entry_point(script: str, *args, check: bool):
    """``python <script> args...`` from the repository root, offline; its completed process (``check``: a failure raises
    with its output)."""
    proc = subprocess.run(
        [sys.executable, script, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env={"RL_WARNINGS": "False", "PATH": "", "WANDB_MODE": "offline", "MPLBACKEND": "Agg"},
    )
    if check and proc.returncode != 0:
        raise AssertionError(proc.stdout[-3000:] + proc.stderr[-3000:])
    return proc


def run_train(*overrides, check=True):
    return _run_entry_point("train.py", *overrides, check=check)


def run_evaluate(*args, check=True):
    """``python evaluate.py args...`` from the repository root, offline; its completed process."""
    return _run_entry_point("evaluate.py", *args, check=check)


# PPO's keys instead of TD3's (TINY's algo.* are TD3's)
PPO_TINY = [o for o in TINY if not o.startswith("algo.")] + ["algo.rollout_steps=5", "algo.minibatch_size=48", "algo.epochs=2"]


def tiny_for(overrides):
    """TINY, with PPO's small settings when the overrides pick algo=mappo or algo=ippo."""
    return PPO_TINY if any(o in ("algo=mappo", "algo=ippo") for o in overrides) else TINY


@pytest.mark.parametrize(
    "algo, critic, loss",
    [
        ("td3", None, "loss_qvalue"),  # the paper's local critic, the only one of TD3
        ("mappo", "centralized", "loss_critic"),
        ("ippo", "local", "loss_critic"),
    ],
)
def test_smoke_run_writes_checkpoints_and_logs(tmp_path, algo, critic, loss):
    overrides = [f"algo={algo if algo != 'td3' else 'td3_fast'}", *([f"algo.critic={critic}"] if critic else [])]
    run_train(*tiny_for(overrides), *overrides, "run.total_frames=400", f"hydra.run.dir={tmp_path}")
    for name in ("last.pt", "best.pt"):
        assert (tmp_path / "checkpoints" / name).is_file()
    assert (tmp_path / ".hydra" / "config.yaml").is_file()
    scalars = tmp_path / "logs" / "train" / "scalars"
    assert (scalars / "eval" / "success.csv").is_file() and (scalars / "train" / f"{loss}.csv").is_file()
    state = load_checkpoint(tmp_path / "checkpoints" / "last.pt")
    assert state["counters"]["frames"] == 400 and state["config"]["algo"].get("critic") == critic
    assert state["algorithm"]["counters"]["updates"] > 0


@pytest.mark.parametrize("logger, marker", [("wandb", "wandb"), ("tensorboard", "events.out.tfevents")])
def test_other_loggers_write_inside_the_run_directory(tmp_path, logger, marker):
    run_train(*TINY, "run.total_frames=200", f"logger={logger}", f"hydra.run.dir={tmp_path}")
    assert any(marker in str(p) for p in (tmp_path / "logs").rglob("*")), list((tmp_path / "logs").rglob("*"))


@pytest.mark.parametrize(
    "seeds, team",
    [
        (1, ["env.obs_noise=0.05"]),
        (2, []),
        (1, ["experiment=generalist", "formation.n_agents=5", "algo.batch_size=32", "run.time_limit_minutes=0", "env.noncooperative_prob=0.5"]),
        (1, ["env=vmas_pid", "env.obs_noise=0.05"]),
        (1, ["algo=mappo"]),
        (2, ["algo=mappo"]),
    ],
    ids=["one-seed", "two-seeds", "mixture", "vmas-pid-noise", "mappo", "mappo-two-seeds"],
)
def test_resumed_run_continues_exactly_where_it_stopped(tmp_path, seeds, team):
    from formation.training.trainer import Trainer

    # with the exploration noise annealing (td3_fast), so its schedule must resume too; run.seeds = 2: the
    # stacked state (networks, per-seed buffer columns, bests) resumes as exactly; a mixture: each sub-env's
    # team, slot assignment and roles resume with the episode; deploy=target (td3_fast): the deployed target
    # actor resumes too (the evaluations, hence the bests, would differ otherwise)
    ppo = tiny_for(team) is PPO_TINY
    common = team + tiny_for(team) + ["logger=none", "run.eval_every_frames=400", f"run.seeds={seeds}"]
    straight = Trainer(compose_config(common + ["run.total_frames=800"]), tmp_path / "straight")
    straight.train()
    first = Trainer(compose_config(common + ["run.total_frames=400"]), tmp_path / "resumed")
    first.train()
    state = load_checkpoint(tmp_path / "resumed" / "checkpoints" / "last.pt")
    second = Trainer(compose_config(common + ["run.total_frames=800"]), tmp_path / "resumed", resume_state=state)
    second.train()
    assert second.frames == straight.frames == 800
    assert second.updates == straight.updates
    assert second.loss_history == straight.loss_history[len(first.loss_history) :]
    assert len(second.loss_history) > 0
    assert second.best == straight.best and len(second.best) == seeds
    if not ppo:
        sigma = lambda trainer: trainer.algorithm.exploration.sigma.item()  # noqa: E731
        assert sigma(second) == sigma(straight) < sigma(first)


def test_resume_through_the_command_line(tmp_path):
    run_train(*TINY, "run.total_frames=200", f"hydra.run.dir={tmp_path}")
    proc = run_train(f"resume={tmp_path}", "run.total_frames=400", f"hydra.run.dir={tmp_path}/ignored")
    assert f"resuming from {tmp_path / 'checkpoints' / 'last.pt'}: frame 200 (per seed)" in proc.stdout  # which checkpoint, which frame
    assert load_checkpoint(tmp_path / "checkpoints" / "last.pt")["counters"]["frames"] == 400
    # a resume whose networks would not fit the checkpoint: one line, before any work
    proc = run_train(f"resume={tmp_path}", "formation.n_agents=5", f"hydra.run.dir={tmp_path}/ignored", check=False)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert (
        "the checkpoint was trained with another configuration" in proc.stderr
        and "formation.n_agents: 3 in the checkpoint, 5 requested" in proc.stderr
    )
    # last.pt holds the filled part of the replay buffer, not the whole preallocated storage
    buffer = load_checkpoint(tmp_path / "checkpoints" / "last.pt")["algorithm"]["buffer"]["data"]
    assert buffer["agents"]["observation"].untyped_storage().nbytes() == buffer["agents"]["observation"].nbytes


# Through the command line, each kind of failure once: Hydra's composition (unknown key, bad type, unknown
# group option, unknown enum value) and our checks (a value, a VMAS scenario's name)
@pytest.mark.parametrize(
    "override, message",
    [
        ("algo.gamma=2", "algo.gamma = 2.0 must lie in (0, 1]"),
        ("algo.bogus=1", "bogus"),
        ("algo.batch_size=many", "batch_size"),
        ("formation=star", "formation=star: conf/formation/ has no such option"),
        ("env.observation=radar", "radar"),
        ("env=vmas env.scenario=navigaton", "env.scenario = 'navigaton' is neither 'formation' nor a VMAS scenario"),
    ],
)
def test_bad_configs_are_rejected_before_work_starts(tmp_path, override, message):
    proc = run_train(*override.split(), f"hydra.run.dir={tmp_path}", check=False)
    assert proc.returncode != 0
    assert message in proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "checkpoints").exists()


def test_a_sweep_evaluates_as_a_table_of_what_was_swept(tmp_path):
    """A sweep of two teams, each job two stacked seeds: evaluated, every member gets a row named by its job's
    overrides, and each team its own IQM over its two seeds."""
    run_train("-m", *TINY, "run.total_frames=120", "run.seeds=2", "formation=v,line", "formation.n_agents=3", f"hydra.sweep.dir={tmp_path}")
    jobs = sorted(p for p in tmp_path.iterdir() if p.is_dir() and not p.name.startswith("."))
    assert len(jobs) == 2
    members = [load_checkpoint(j / f"seed_{k}" / "checkpoints" / "last.pt")["config"] for j in jobs for k in (0, 1)]
    assert sorted((c["seed"], c["formation"]["name"]) for c in members) == [(0, "line"), (0, "v"), (1, "line"), (1, "v")]

    run_evaluate(f"run={tmp_path}", "episodes=4", "eval.gif=false", f"hydra.run.dir={tmp_path}/eval_hydra")
    table = (tmp_path / "eval" / "rl" / "comparison.md").read_text()
    grouped = table.split("Over seeds")[1]
    # one row per configuration, named by what was swept (the overrides every job shares said once), two seeds each
    assert table.startswith("Every run: env.num_envs=8 ") and "formation.n_agents=3" in table.splitlines()[0]
    assert "run.seeds" not in table  # stacking seeds is not a configuration
    for shape in ("v", "line"):
        rows = [line for line in grouped.splitlines() if line.startswith(f"| formation={shape} |")]
        assert len(rows) == 1 and "| 2 |" in rows[0], grouped
    rows = [line for line in grouped.splitlines() if line.startswith("| ") and "| seeds |" not in line]
    assert "seed=" not in table and len(rows) == 2, table  # never an IQM across configurations


# The learning tests' task: easy enough to learn in a minute, hard enough that a random policy fails.
EASY_TASK = [
    "formation=line",
    "formation.n_agents=2",
    "env.goal_distance_min=1",
    "env.goal_distance_max=2",
    "env.max_steps=40",
    "env.num_envs=32",
    "run.total_frames=160000",
    "run.eval_every_frames=20000",
    "run.eval_episodes=100",
    "algo.warmup_frames=2000",
    "algo.exploration_anneal_frames=60000",
    "reward.c_slot=-1",
    "run.threads=1",
    "logger=none",
    "run.progress=false",
    "run.save_buffer=false",
]


def test_short_training_really_learns(tmp_path):
    """The defaults' stop once learned on an easy task: the run stops well inside its frame budget (a cap,
    not a time), and the policy each seed's run ends with succeeds far more often than a random one.
    Seeds 0, 1 and 2, stacked in one run (`run.seeds=3`; one update of K stacked seeds equals K
    independent ones, tests/test_seeds.py), so three trajectories cost about one. Measured (AMD EPYC,
    0.4.0): base seeds 0, 3, 6 and 9 stopped learned at 80k, 60k, 60k and 60k frames (60k: the
    third evaluation, the earliest a stop can come), every member's final policy at 1.0. Before the stop
    (0.3.x) the run trained all 160k frames: seeds 0-4 stacked, 1.0 each. Hence the 160k budget stays as
    the cap, the stop must come by 120k, and a 0.9 bar for every member: room for another CPU's rounding.
    If learning breaks, the run trains to the cap and both assertions fail."""
    from formation.evaluation.evaluate import episode_metrics, run_episodes
    from formation.training.trainer import Trainer

    trainer = Trainer(compose_config(EASY_TASK + ["seed=0", "run.seeds=3"]), tmp_path)
    result = trainer.train()
    assert result["learned"] and result["frames"] <= 120_000, result
    env = trainer.eval_env
    random = episode_metrics(run_episodes(env, None, seed=1), env.formation.a_fm, env.active_agents)["success"]
    assert random.mean().item() < 0.15
    final = [m["success"] for m in trainer.evaluate_seeds()]  # the final policies, not only the best checkpoints
    assert min(final) >= 0.9, final
    assert result["success_worst"] == min(final), result  # what the run reports at its end is what it saved


def test_short_mappo_training_really_learns(tmp_path):
    """algo=mappo on the same task and bar: the final policies of seeds 0 and 1, stacked in one run,
    after 100k frames. Measured one seed at a time on seeds 0-4 (Intel Xeon): 0.38-0.69 at 20k
    frames, 0.90-1.0 at 40k, 1.0 from 60k on; stacked, seeds 0-4 (AMD EPYC): 0.83-0.99 at 40k,
    all 1.0 at 100k; with today's default reward=hold_slot: 1.0 / 1.0 / 0.97 / 1.0 / 1.0 at 100k, and 0.99 / 1.0 / 0.99 / 1.0 / 1.0
    once the member checkpoints stopped drawing from the run's RNG. Hence 100k."""
    from formation.training.trainer import Trainer

    task = [o for o in EASY_TASK if not o.startswith(("algo.", "run.total_frames"))]
    trainer = Trainer(compose_config(task + ["algo=mappo", "run.total_frames=100000", "seed=0", "run.seeds=2"]), tmp_path)
    trainer.train()
    final = [m["success"] for m in trainer.evaluate_seeds()]
    assert min(final) >= 0.9, final


def test_the_last_words_describe_the_saved_policy(tmp_path):
    """A run that stops between two evaluations evaluates before it stops: the figures it returns
    and logs last are those of last.pt."""
    from formation.algorithms.networks import make_actor
    from formation.evaluation.evaluate import episode_metrics, run_episodes
    from formation.training.trainer import Trainer

    config = compose_config(TINY + ["run.total_frames=440", "run.eval_every_frames=200", "run.eval_episodes=16"])
    trainer = Trainer(config, tmp_path)
    result = trainer.train()
    assert result["frames"] == 440  # 11 batches of 40: the last scheduled evaluation was at 400
    env = trainer.eval_env
    actor = make_actor(env.n_agents, env.obs_dim, env.full_action_spec_unbatched["agents", "action"], config.model)
    actor.load_state_dict(load_checkpoint(tmp_path / "checkpoints" / "last.pt")["actor"])
    saved = episode_metrics(run_episodes(env, actor, seed=config.run.eval_seed), env.formation.a_fm, env.active_agents)
    assert result["episode_return"] == pytest.approx(saved["episode_return"].mean().item())
    assert result["success"] == saved["success"].mean().item()
    logged = (tmp_path / "logs" / "train" / "scalars" / "eval" / "episode_return.csv").read_text().split()
    assert int(float(logged[-1].split(",")[0])) == 440


@pytest.mark.parametrize("seeds", [1, 2], ids=["target", "target-two-seeds"])
def test_the_deployed_actor_is_the_polyak_average(tmp_path, seeds):
    """algo.deploy=target (td3_fast's): what is evaluated and saved as last.pt (each seed's too) acts
    as the loss's target actor, not as the online one; the online actor is saved beside it for resumes."""
    import torch
    from tensordict import TensorDict

    from formation.algorithms.networks import make_actor
    from formation.training.trainer import Trainer

    config = compose_config(TINY + ["run.total_frames=400", f"run.seeds={seeds}"])
    assert config.algo.deploy == "target" and config.algo.polyak == 0.995
    trainer = Trainer(config, tmp_path)
    trainer.train()
    algo, env = trainer.algorithm, trainer.eval_env
    obs = TensorDict({("agents", "observation"): torch.randn(seeds * 6, env.n_agents, env.obs_dim)}, batch_size=[seeds * 6])
    act = lambda actor, td: actor(td.clone())["agents", "action"]  # noqa: E731
    with algo.loss.target_actor_network_params.to_module(algo.loss.actor_network):
        target = act(algo.loss.actor_network, obs)
    online = act(algo._actor, obs)
    assert not torch.allclose(target, online, atol=1e-4)  # 80 updates: the average lags the online actor
    torch.testing.assert_close(act(algo.actor, obs), target)

    saved = load_checkpoint(tmp_path / "checkpoints" / "last.pt")
    spec = env.full_action_spec_unbatched["agents", "action"]
    for state, expected in ((saved["actor"], target), (saved["algorithm"]["actor"], online)):
        actor = make_actor(env.n_agents, env.obs_dim, spec, config.model, n_seeds=seeds)
        actor.load_state_dict(state)
        torch.testing.assert_close(act(actor, obs), expected)
    if seeds > 1:  # seed 1's own checkpoint: the target actor's block of seed 1 (seed-major rows 6-11)
        member = make_actor(env.n_agents, env.obs_dim, spec, config.model)
        member.load_state_dict(load_checkpoint(tmp_path / "seed_1" / "checkpoints" / "last.pt")["actor"])
        torch.testing.assert_close(act(member, obs[6:]), target[6:])


def test_each_seed_keeps_its_periodic_checkpoints_without_changing_the_run(tmp_path):
    """run.seeds = 2: every periodic checkpoint is also written per seed (seed_<k>/checkpoints/frames_<F>.pt,
    a one-seed checkpoint evaluate.py takes), pruned with the stacked ones, and writing them leaves the
    trajectory as it was (the member actor is built under a forked RNG)."""
    from formation.training.trainer import Trainer

    common = TINY + ["logger=none", "run.total_frames=600", "run.seeds=2", "run.keep_checkpoints=2"]
    rare = Trainer(compose_config(common + ["run.checkpoint_every_frames=100000"]), tmp_path / "rare")
    rare.train()
    often = Trainer(compose_config(common), tmp_path / "often")
    often.train()
    assert often.loss_history == rare.loss_history and often.best == rare.best
    stacked = sorted(p.name for p in (tmp_path / "often" / "checkpoints").glob("frames_*.pt"))
    assert stacked == ["frames_0000000400.pt", "frames_0000000600.pt"]  # every 200 frames, the oldest (200) pruned
    for k in range(2):
        folder = tmp_path / "often" / f"seed_{k}" / "checkpoints"
        assert sorted(p.name for p in folder.glob("frames_*.pt")) == stacked
        state = load_checkpoint(folder / "frames_0000000400.pt")
        assert state["member"]["index"] == k and state["counters"]["frames"] == 400 and state["config"]["seed"] == k
    assert not list((tmp_path / "rare" / "seed_0" / "checkpoints").glob("frames_*.pt"))


def test_sigterm_writes_a_last_checkpoint(tmp_path):
    import signal
    import time

    proc = subprocess.Popen(
        [sys.executable, "train.py", *TINY, "run.total_frames=10000000", "logger=none", f"hydra.run.dir={tmp_path}"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={"RL_WARNINGS": "False", "PATH": "", "WANDB_MODE": "offline"},
    )
    deadline = time.time() + 120
    while not (tmp_path / "checkpoints" / "best.pt").exists() and time.time() < deadline:
        time.sleep(0.2)  # best.pt appears at the first evaluation: training is under way
    proc.send_signal(signal.SIGTERM)
    output, _ = proc.communicate(timeout=120)
    assert proc.returncode == 143, output[-2000:]  # 128 + SIGTERM: a script can tell it from a finished run
    assert "SIGTERM: wrote" in output
    frames = load_checkpoint(tmp_path / "checkpoints" / "last.pt")["counters"]["frames"]
    assert 0 < frames < 10_000_000


def test_experiment_presets_win_over_the_root_config():
    paper = compose_config(["experiment=paper_v3"])
    assert (paper.reward.name, paper.reward.c_g, paper.reward.goal_bonus.value, paper.reward.termination.value) == ("paper", -0.1, "ring", "ring")
    algo = paper.algo  # Table 1
    assert (algo.batch_size, algo.gamma, algo.lr_actor, algo.lr_critic, algo.polyak, algo.buffer_size, algo.exploration_noise, algo.noise_clip) == (
        1000,
        0.99,
        1e-4,
        1e-3,
        0.995,
        1_000_000,
        0.1,
        0.5,
    )
    assert paper.env.observation.value == "paper"
    assert (paper.env.slot_assignment.value, paper.env.agent_frame.value, paper.env.max_steps, paper.run.select_episodes) == (
        "fixed",
        "world",
        100,
        0,
    )
    generalist = compose_config(["experiment=generalist"])
    assert (generalist.formation.name, generalist.algo.batch_size, generalist.run.total_frames) == ("mixed", 512, 1_400_000)
    defaults = compose_config([])
    assert generalist.reward == defaults.reward and generalist.env.train_slot_assignment.value == "greedy"  # the defaults' recipe,
    assert dataclasses.replace(generalist.env, train_slot_assignment=None, num_envs=defaults.env.num_envs, max_steps=None) == defaults.env  # greedy
    assert (generalist.env.max_steps, defaults.env.max_steps) == (150, None)  # the shipped generalist's episodes; the defaults' from the team
    crowds = compose_config(["experiment=generalist_crowds"])  # the generalist's recipe on teams of up to 30
    assert (crowds.formation.n_agents, crowds.env.max_steps, crowds.env.observed_neighbours, crowds.run.total_frames) == (30, None, 6, 1_400_000)
    assert crowds.reward == generalist.reward and crowds.env.train_slot_assignment.value == "greedy"
    failures = compose_config(["experiment=generalist_failures"])  # the generalist's recipe with failing agents, velocities seen
    assert dataclasses.replace(failures.env, failure_prob=0.0, observed_velocities=False) == generalist.env
    assert (failures.env.failure_prob, failures.env.observed_velocities, failures.algo, failures.run) == (0.3, True, generalist.algo, generalist.run)
    # the shipped generalist's collection (24 envs x 10 steps x 2 updates), trained to its whole budget
    assert (generalist.env.num_envs, generalist.run.steps_per_batch, generalist.algo.updates_per_step, generalist.run.stop_success) == (
        24,
        10,
        2.0,
        0,
    )


@pytest.mark.parametrize("team", ["formation=v formation.n_agents=3", "formation=x formation.n_agents=5", "formation=circle formation.n_agents=12"])
def test_the_defaults_fly_any_team_on_one_frame_budget(team):
    """Nothing but the team on the line: the slot recipe (any N, own axes, swap slots, the paired test), 500 k frames per
    seed whatever the team (a seed's result does not depend on the machine's load), 60 minutes as a safety net."""
    from formation.cli.entry import load_config

    config = load_config(compose_config(team.split()))
    assert (config.env.observation.value, config.env.agent_frame.value, config.env.slot_assignment.value) == ("slot", "slot", "swap")
    assert (config.reward.name, config.run.select_episodes) == ("hold_slot", 100)
    assert (config.run.total_frames, config.run.time_limit_minutes) == (500_000, 60)


def test_a_run_cut_by_its_time_limit_before_its_frame_budget_says_so(tmp_path):
    proc = run_train(*TINY, "run.total_frames=10000000", "run.time_limit_minutes=0.002", "logger=none", f"hydra.run.dir={tmp_path}")
    assert "run.time_limit_minutes = 0.002 ended the run at" in proc.stdout, proc.stdout[-2000:]
    assert "of run.total_frames = 10000000 frames" in proc.stdout and (tmp_path / "checkpoints" / "last.pt").is_file()


@pytest.mark.parametrize(
    "argv, line",
    [
        (
            ["formation=hexagon"],
            "error: formation=hexagon: conf/formation/ has no such option; known: circle, custom, diamond, grid, line, mixed, random, v, x",
        ),
        (["-m", "formation=v,hex"], "error: formation=hex: conf/formation/ has no such option"),
        (["formation=x", "formation.n_agents=6"], "error: formation 'x' cannot take n_agents = 6; it takes N = 4k + 1 >= 5 (paper: 5)"),
        (["env.observation=paper"], "error: env.neighbour_radius = 1.8 needs env.observation = slot"),
    ],
)
def test_a_team_or_option_that_cannot_be_flown_stops_in_one_line_and_writes_nothing(tmp_path, argv, line):
    proc = run_train(*argv, f"hydra.run.dir={tmp_path / 'run'}", f"hydra.sweep.dir={tmp_path / 'sweep'}", check=False)
    assert proc.returncode == 1 and proc.stderr.strip().splitlines()[-1].startswith(line), proc.stderr[-2000:]
    assert len(proc.stderr.strip().splitlines()) == 1 and not list(tmp_path.iterdir())


@pytest.mark.parametrize("preset", sorted(p.stem for p in (ROOT / "conf" / "experiment").glob("*.yaml")))
def test_every_experiment_preset_builds_its_env(preset):
    from formation.cli.entry import validate
    from formation.envs.native import make_env

    config = compose_config([f"experiment={preset}"])
    validate(config)
    env = make_env(config, num_envs=2)
    assert env.rollout(3)["next", "agents", "reward"].isfinite().all()


@pytest.mark.parametrize(
    "override, message",
    [
        ("env.v_max=inf", "env.v_max must be a finite number, got inf"),
        ("env.dt=nan", "env.dt must be a finite number, got nan"),
        ("reward.r_goal=nan", "reward.r_goal must be a finite number, got nan"),
        ("env.fail_step=-7", "env.fail_step must be a step >= 0, or -1 for never, got -7"),
        ("algo.exploration_noise=-0.1", "algo.exploration_noise = -0.1 and algo.exploration_noise_end = 0.05 must be >= 0"),
        ("algo.policy_noise=-1", "algo.policy_noise = -1.0 and algo.noise_clip = 0.5 must be >= 0"),
        ("algo.warmup_frames=-1", "algo.warmup_frames = -1 must be >= 0"),
        ("algo.reward_scale=0", "algo.reward_scale = 0.0 must be > 0"),
        ("algo=mappo algo.max_grad_norm=0", "algo.max_grad_norm = 0.0 must be > 0 (or null)"),
        ("model.critic_cells=[128,0]", "model.critic_cells = [128, 0]: every hidden layer needs >= 1 cell"),
        ("run.time_limit_minutes=-1", "run.time_limit_minutes = -1.0 must be >= 0 (0 = no limit)"),
        ("run.keep_checkpoints=-1", "run.keep_checkpoints = -1 must be >= 0"),
        ("run.threads=-1", "run.threads = -1 must be >= 0"),
        ("run.seeds=0", "run.seeds = 0 must be >= 1"),
        ("logger.wandb_mode=loud", "logger.wandb_mode = 'loud'; known: offline, online, disabled"),
        ("device=tpu", "device = 'tpu' is not a device"),
        ("device=cuda:x", "device = 'cuda:x' is not a device"),
        ("seed=-1", "seed = -1 must lie in 0 .. 2^63 - 1"),
        ("eval.use=worst", "eval.use = 'worst'; known: last, best"),
        (
            "formation=custom formation.n_agents=null formation.points=[[0,a],[2,0]]",
            "formation.points = [[0, 'a'], [2, 0]] must be a list of lists of numbers",
        ),
        (
            "formation=custom formation.n_agents=null formation.points=[[0,0],[2]]",
            "formation.points = [[0, 0], [2]]: row 1 has 1 numbers, every row needs 2",
        ),
        (
            "formation=custom formation.n_agents=null formation.points=null formation.a_fm=[[0,2],[2]] formation.a_gfm=[0,2]",
            "formation.a_fm = [[0, 2], [2]]: row 1 has 1 numbers, every row needs 2",
        ),
        ("run.select_tolerance=2", "run.select_tolerance = 2.0 must lie in [0, 1)"),
        ("env.noncooperative_prob=1.5", "env.noncooperative_prob and env.failure_prob are probabilities in [0, 1], got 1.5"),
        ("env.failure_prob=0.5 env.failed_agents=[1]", "env.failure_prob = 0.5 draws its own failures"),
        ("experiment=generalist formation.shapes=[v,star]", "formation.shapes = ['v', 'star']: unknown ['star']"),
        ("experiment=generalist env.observation=paper", "formation.name = mixed (teams of several sizes) needs env.observation = slot"),
        ("experiment=generalist env.noncooperative=[1]", "formation.name = mixed draws its teams per episode"),
        ("experiment=generalist formation.min_agents=13", "need 2 <= formation.min_agents <= formation.n_agents, got 13 and 12"),
        # these went through a train.py subprocess each, 8.5 s of start-up: train.py runs this same check
        ("formation.n_agents=4", "formation 'v' cannot take n_agents = 4; it takes odd N >= 3"),
        ("env.noncooperative=[7]", "env.noncooperative = [7] names agents [7] outside 0..2"),
        ("reward.d_near=0.5 reward.c_near=-1", "reward.d_near = 0.5 must exceed env.d_safe = 1.0"),
        ("+algo.bach_size=10", "algo.bach_size: Key 'bach_size' not in 'TD3Config'"),
        ("+seed2=3", "seed2: Key 'seed2' not in 'Config'"),
        ("env.num_envs=0", "env.num_envs must be >= 1, got 0"),
        ("run.eval_every_frames=0", "run.eval_every_frames = 0 must be >= 1"),
        ("env.scenario=navigation", "env.scenario = 'navigation' is a VMAS scenario: it needs env=vmas"),
    ],
)
def test_bad_values_are_named(override, message):
    """In-process, the same path as train.py's: one ConfigError (a shape's own FormationError) naming the key and the value."""
    from formation.cli.entry import load_config
    from formation.config.schema import ConfigError

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("evaluate", overrides=override.split())
    with pytest.raises((ConfigError, FormationError)) as err:  # FormationError: a ValueError of formation.shapes
        load_config(cfg)
    assert message in str(err.value)


def test_integer_points_and_the_list_of_formations(tmp_path):
    from formation.cli.entry import load_config
    from formation.task import make_formation_from_config

    config = load_config(compose_config(["formation=custom", "formation.n_agents=null", "formation.points=[[0,0],[2,0],[1,2]]"]))
    assert make_formation_from_config(config).n_agents == 3
    proc = run_train("formation=star", f"hydra.run.dir={tmp_path}", check=False)
    assert proc.returncode != 0 and "known: circle, custom, diamond, grid, line, mixed, random, v, x" in proc.stderr
    assert "base_" not in proc.stderr  # the schemas are not offered as formations


def test_the_generalist_trains_on_greedy_slots_and_is_evaluated_on_swap_slots(tmp_path):
    from formation.config.schema import SlotAssignment
    from formation.training.trainer import Trainer

    trainer = Trainer(compose_config(TINY + ["experiment=generalist", "formation.n_agents=5", "logger=none", "run.time_limit_minutes=0"]), tmp_path)
    assert trainer.env.base_env.task.episodes.slot_assignment is SlotAssignment.greedy
    assert trainer.eval_env.task.episodes.slot_assignment is SlotAssignment.swap
    assert trainer.eval_env.config.slot_assignment is SlotAssignment.swap
