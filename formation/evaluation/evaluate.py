"""Offline evaluation: what ``evaluate.py`` does, callable from Python.

``evaluate_policy`` plays a policy's seeded episodes (``formation.evaluation.rollout``), computes their metrics
(``formation.evaluation.metrics``) and writes them with their bootstrap CIs, the pictures and ``report.html``;
``evaluate_from_config`` resolves runs, sweeps, checkpoints and shipped policies from a command line;
``evaluate(["run=outputs/<run>", "episodes=200"])`` is ``python evaluate.py`` from Python, without a Hydra app.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Iterator, Sequence

from omegaconf import DictConfig, OmegaConf

from formation.algorithms import architecture_keys
from formation.algorithms.networks import load_policy, make_actor
from formation.cli.entry import compose_dict, expand_short_keys, load_config
from formation.cli.store import default_config
from formation.config.schema import AgentFrame, Config, ConfigError, EnvBackend, ObservationMode, to_dict
from formation.deploy.policies import BUILT_IN_POLICIES, load_shipped
from formation.envs.native import make_env
from formation.evaluation.baselines import ClassicalGains, make_classical_policy
from formation.evaluation.comparison import comparison_table, swept_overrides
from formation.evaluation.metrics import METRICS, episode_metrics, first_episode_mask, summarize, task_metrics
from formation.evaluation.plots import animate_episode, plot_error_histogram, plot_trajectories
from formation.evaluation.report import episodes_for_player, write_report
from formation.evaluation.rollout import ROLLOUT_KEYS, check_fits, rollout_bytes, run_episodes
from formation.runs.checkpoint import CheckpointError, config_mismatches, find_checkpoint, load_checkpoint, run_dir_of
from formation.runs.provenance import provenance
from formation.runs.rundir import RunDirError, ensure_writable

__all__ = [
    "run_episodes",
    "ROLLOUT_KEYS",
    "rollout_bytes",
    "check_fits",
    "evaluate_policy",
    "evaluate",
    "evaluate_from_config",
    "results_dir",
    "episode_metrics",
    "first_episode_mask",
    "summarize",
    "METRICS",
]


# ------------------------------------------------------------------------------------ the CLI's work

_SCENARIO_PREFIXES = ("env.", "formation.", "reward.")
_SCENARIO_GROUPS = ("formation=", "env=", "reward=")
_APPLIES_TO_EVALUATION = (*_SCENARIO_PREFIXES, *_SCENARIO_GROUPS, "eval.", "device=")


def _markdown(label: str, summary: dict[str, dict[str, float]]) -> str:
    names = [n for n in METRICS if n in summary]
    header = "| policy | " + " | ".join(names) + " |\n|---|" + "---:|" * len(names) + "\n"
    cells = [f"{summary[n]['mean']:.3g} [{summary[n]['ci_low']:.3g}, {summary[n]['ci_high']:.3g}]" for n in names]
    return header + f"| {label} | " + " | ".join(cells) + " |\n"


#: where results of a run inside the source tree (a shipped policy's folder) are not written: the code
_SOURCE_TREE = Path(__file__).resolve().parents[2]
_RESULT_FOLDERS = ("outputs", "multirun")


def results_dir(run_dir: Path, name: str, output_dir: Path) -> Path:
    """``<run>/eval/<name>``: an evaluation's results beside its run, or ``<output_dir>/<name>`` (Hydra's
    ``outputs/eval/...``) where the run lies inside the source tree outside ``outputs/`` and ``multirun/``:
    an evaluation never writes into the code (``eval.checkpoint=policies/generalist/policy.pt``)."""
    run = run_dir.resolve()
    in_source = run.is_relative_to(_SOURCE_TREE) and not any(run.is_relative_to(_SOURCE_TREE / f) for f in _RESULT_FOLDERS)
    return output_dir / name if in_source else run_dir / "eval" / name


def evaluate_policy(config: Config, policy_kind: str, actor_state=None, out_dir=None, label: str = ""):
    """Run ``config.eval.episodes`` seeded episodes of one policy; write metrics.json, summary.md, PNG, GIF."""
    ev = config.eval
    out = Path(out_dir)
    if policy_kind != "rl" and AgentFrame(config.env.agent_frame) is not AgentFrame.world:
        # the classical controller and random actions command world velocities: only the policy acts in its own axes
        config = dataclasses.replace(config, env=dataclasses.replace(config.env, agent_frame=AgentFrame.world))
    probe = make_env(config, num_envs=1)  # its sizes, before E sub-envs are allocated
    check_fits(config, probe.n_agents, probe.obs_dim, probe.device, probe.config.max_steps)
    ensure_writable(out)  # before the episodes, not after
    env = make_env(config, num_envs=ev.episodes, seed=ev.seed)
    task = env.task
    if policy_kind == "rl":
        policy = make_actor(env.n_agents, env.obs_dim, env.full_action_spec_unbatched["agents", "action"], config.model, env.device)
        load_policy(policy, actor_state)
    elif policy_kind == "classical":
        if task is None:
            raise ConfigError(f"eval.policy = classical flies the formation task; env.scenario = {config.env.scenario!r} has none")
        policy = make_classical_policy(
            task.formation,
            env.config.v_max,
            ClassicalGains(ev.k_f, ev.k_g, ev.k_r, ev.r_rep),
            assigned_slots=("agents", "slot") in env.observation_spec.keys(True),
        )
    elif policy_kind == "random":
        policy = None
    else:
        raise ConfigError(f"eval.policy = {policy_kind!r}; known: rl, classical, random")
    rollout = run_episodes(env, policy, seed=ev.seed)
    metrics = task_metrics(rollout, task, compiled=env.config.compile)
    summary = summarize(metrics)
    origin = provenance(str(env.device))
    (out / "metrics.json").write_text(
        json.dumps(
            {"policy": policy_kind, "summary": summary, "config": to_dict(config), "max_steps": env.config.max_steps, "provenance": origin}, indent=2
        )
    )
    table = _markdown(label or policy_kind, summary)
    (out / "summary.md").write_text(table)
    title = f"{label or policy_kind}: {task.formation.name}-{task.n_agents}" if task is not None else f"{label or policy_kind}: {config.env.scenario}"
    limit = "" if config.env.max_steps is not None else " (from the team: env.max_steps = null)"
    facts = {**origin, "episodes": ev.episodes, "time limit": f"{env.config.max_steps} steps{limit}", "scenario seed": ev.seed}
    if task is None:  # a VMAS scenario of its own: no formation to draw; VMAS's renderer draws the episode
        if ev.gif:
            from formation.envs.vmas_env import render_episode

            render_episode(make_env(config, num_envs=1, seed=ev.seed), policy, out / "episode_vmas.gif")
        write_report(out, title, summary, None, facts)
        return out, table, summary
    plot_error_histogram(metrics["final_worst_error"], config.env.d_wp, out / "errors.png", title=title)
    if not env.mixed:  # the pictures draw one formation; evaluate the policy on a fixed team for them
        plot_trajectories(rollout, task.formation, out / "trajectories.png", noncooperative=task.noncooperative, d_safe=task.d_safe, title=title)
        if ev.gif:
            animate_episode(rollout, task.formation, out / "episode.gif", noncooperative=task.noncooperative, d_safe=task.d_safe)
            if EnvBackend(config.env.backend) is EnvBackend.vmas:  # and one drawn by VMAS's renderer
                from formation.envs.vmas_env import render_episode

                render_episode(make_env(config, num_envs=1, seed=ev.seed), policy, out / "episode_vmas.gif")
    write_report(out, title, summary, episodes_for_player(rollout, task, metrics, fit_slots=policy_kind == "classical"), facts)
    return out, table, summary


def _command_line_scenario(task: Sequence[str]) -> tuple[list[str], list[str]]:
    """The scenario overrides of the command line ``task`` (``env.*``, ``formation.*``, ``reward.*``) and the
    scenario groups it chose (``formation=x``): what an evaluation changes of a run's config."""
    return [o for o in task if o.startswith(_SCENARIO_PREFIXES)], [o.split("=", 1)[0] for o in task if o.startswith(_SCENARIO_GROUPS)]


def refuse_training_overrides(task: list[str]) -> None:
    """``ConfigError`` naming the overrides of ``task`` that an evaluation cannot apply: the algorithm, the
    networks, the loop, the logger and the seed are the checkpoint's own (``algo=mappo`` would be ignored)."""
    ignored = [o for o in task if not o.lstrip("+~").startswith(_APPLIES_TO_EVALUATION)]
    if ignored:
        raise ConfigError(
            f"{' '.join(ignored)}: training settings do not apply to an evaluation, which runs the checkpoint's "
            "own algorithm, networks and seeds; an evaluation takes env.*, formation.*, reward.*, eval.* and device"
        )


_WRITTEN_ROLE_KEYS = ("env.noncooperative=", "env.failed_agents=", "env.fail_step=")
_RANDOM_ROLE_KEYS = ("noncooperative_prob", "failure_prob")


def _writes_roles(scenario: list[str], ev) -> bool:
    """Whether this command line names non-cooperative or failing agents (``eval.noncooperative``,
    ``env.noncooperative``, ``env.failed_agents``, ``env.fail_step``)."""
    return ev.noncooperative is not None or any(o.startswith(_WRITTEN_ROLE_KEYS) for o in scenario)


def _changes_team(scenario: list[str], groups: list[str]) -> bool:
    """Whether this command line flies another team than the run's (``formation=...``, ``formation.*``)."""
    return "formation" in groups or any(o.startswith("formation.") for o in scenario)


def _member_index(member: Path) -> int:
    """``seed_12`` -> 12: the members of a ``run.seeds`` run in their order (seed_10 after seed_9)."""
    tail = member.name.removeprefix("seed_")
    return int(tail) if tail.isdigit() else -1


def _members_or_run(run: Path, prefer: tuple[str, ...]) -> list[Path]:
    """The ``prefer`` checkpoint of each member ``seed_<k>/`` of a ``run.seeds`` run, in seed order, or the run's own."""
    members = sorted((d.parent for d in run.glob("seed_*/checkpoints")), key=_member_index)
    return [find_checkpoint(member, prefer) for member in members] if members else [find_checkpoint(run, prefer)]


def _checkpoints_of(ev) -> list[Path]:
    """``eval.checkpoint``, or the ``eval.use`` checkpoint of the run ``eval.run``: of each member
    ``seed_<k>/`` of a ``run.seeds`` run, of every run in a sweep (a folder of runs, each one seed or
    stacked seeds), or of the run itself."""
    if ev.checkpoint:
        return [find_checkpoint(ev.checkpoint)]
    if ev.use not in ("last", "best"):
        raise ConfigError(f"eval.use = {ev.use!r}; known: last, best")
    prefer = ("last.pt", "best.pt") if ev.use == "last" else ("best.pt", "last.pt")
    root = Path(ev.run)
    try:
        return _members_or_run(root, prefer)
    except CheckpointError:
        if not root.is_dir():
            raise
        runs = sorted(d for d in root.iterdir() if (d / "checkpoints").is_dir())
        if not runs:
            raise
        return [path for run in runs for path in _members_or_run(run, prefer)]


def _check_fits_architecture(saved: dict, config: Config, what: str) -> None:
    """``CheckpointError`` listing the keys of the requested scenario that the saved policy's networks cannot take."""
    any_team = ObservationMode(config.env.observation) is ObservationMode.slot
    diffs = config_mismatches(saved, to_dict(config), architecture_keys(config.algo.name, any_team), to_dict(default_config(config.algo.name)))
    if diffs:
        raise CheckpointError(f"{what} does not fit the requested scenario:\n  " + "\n  ".join(diffs))


def evaluate_from_config(cfg: DictConfig, overrides: Sequence[str] = (), output_dir: Path | None = None) -> Iterator[tuple[Path, str]]:
    """Everything ``evaluate.py`` does for ``cfg``, the config composed from the command line ``overrides`` (whose
    ``env.*``, ``formation.*``, ``reward.*`` and ``device`` are laid over a run's own config): yields ``(out_dir,
    markdown table)`` per evaluation. ``output_dir`` (default ``outputs/eval``; ``evaluate.py``: Hydra's run
    directory) takes the results that do not go beside their run: the baselines', a shipped policy's."""
    overrides = list(overrides)
    scenario, groups = _command_line_scenario(overrides)
    ev = cfg.eval
    device = any(o.startswith("device=") for o in overrides)
    output_dir = Path(output_dir) if output_dir is not None else Path("outputs") / "eval"

    def with_eval(config_dict) -> Config:
        """A run's config with this command line's scenario and evaluation settings on top."""
        merged = OmegaConf.create(config_dict)
        for group in groups:  # a whole group chosen on the command line replaces the run's
            merged[group] = cfg[group]
        merged = OmegaConf.merge(merged, OmegaConf.from_dotlist(scenario))
        merged.eval = ev
        if device:  # where to evaluate is this command line's choice
            merged.device = cfg.device
        if ev.noncooperative is not None:
            merged.env.noncooperative = list(ev.noncooperative)
        if _changes_team(scenario, groups) and not any(o.startswith("env.max_steps=") for o in scenario):
            merged.env.max_steps = None  # the run's time limit was its own team's: another team gets its own
        if _writes_roles(scenario, ev):  # a written scenario replaces the training's random roles
            for key in _RANDOM_ROLE_KEYS:
                if not any(o.startswith(f"env.{key}=") for o in scenario):
                    merged.env[key] = 0.0
        return load_config(merged)

    try:
        refuse_training_overrides(overrides)
        if ev.policy not in BUILT_IN_POLICIES:  # a policy of policies/, its own config with this command line's scenario
            state = load_shipped(ev.policy)  # or one line naming the known ones
            config = with_eval(state["config"])
            _check_fits_architecture(state["config"], config, f"policies/{ev.policy}")
            out, table, _ = evaluate_policy(config, "rl", state["actor"], output_dir / (ev.name or ev.policy), label=ev.policy)
            yield out, table
            return
        if ev.policy != "rl" and not (ev.run or ev.checkpoint):
            config = with_eval(OmegaConf.to_container(cfg, resolve=True))
            out, table, _ = evaluate_policy(config, ev.policy, out_dir=output_dir / (ev.name or ev.policy))
            yield out, table
            return
        if not (ev.run or ev.checkpoint):
            raise ConfigError("eval.policy = rl needs eval.run=<run dir> or eval.checkpoint=<file>")
        rows = []
        name = ev.name or (f"{ev.policy}-best" if ev.use == "best" and not ev.checkpoint else ev.policy)
        for path in _checkpoints_of(ev):
            state = load_checkpoint(path)
            seeds = state["config"].get("run", {}).get("seeds", 1)
            if seeds > 1:
                raise CheckpointError(
                    f"checkpoint {path} holds {seeds} stacked seeds (for resumes); evaluate its run "
                    f"directory, eval.run={run_dir_of(path)}, to evaluate each seed_<k>/"
                )
            config = with_eval(state["config"])
            _check_fits_architecture(state["config"], config, f"checkpoint {path}")
            run_dir = run_dir_of(path)
            configuration, seed = swept_overrides(run_dir), state["config"].get("seed", 0)
            label = f"{ev.policy} {' '.join(configuration) or 'defaults'} seed {seed}"
            out, table, summary = evaluate_policy(config, ev.policy, state["actor"], results_dir(run_dir, name, output_dir), label=label)
            rows.append((configuration, seed, summary))
            yield out, table
        if len(rows) > 1:
            comparison = results_dir(Path(ev.run), name, output_dir)
            comparison.mkdir(parents=True, exist_ok=True)
            table = comparison_table(rows)
            (comparison / "comparison.md").write_text(table)
            yield comparison, table
    except (ConfigError, CheckpointError, RunDirError, ValueError) as err:
        raise SystemExit(f"error: {err}") from None


def evaluate(overrides: Sequence[str], output_dir: Path | None = None) -> list[tuple[Path, str]]:
    """``python evaluate.py <overrides>`` from Python, without a Hydra app: ``evaluate(["run=outputs/<run>",
    "formation=x", "episodes=200", "eval.gif=false"])`` (the short keys ``run``, ``checkpoint``, ``policy``,
    ``episodes`` included); ``(out_dir, markdown table)`` per evaluation. Results that do not go beside their run go
    to ``output_dir``, by default ``outputs/eval/<date>/<time>`` as ``evaluate.py``'s do."""
    overrides = expand_short_keys(list(overrides))
    cfg = compose_dict(overrides, "evaluate")
    output_dir = output_dir if output_dir is not None else Path("outputs") / "eval" / time.strftime("%Y-%m-%d/%H-%M-%S")
    return list(evaluate_from_config(cfg, overrides, output_dir))
