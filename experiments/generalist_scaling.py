"""Training time to 90 % success against N: one specialist run per team beside one generalist run for
every team (the paper's future work 1, its Fig. 2 turned around). Prints a Markdown table, draws a figure.

    .venv/bin/python experiments/generalist_scaling.py outputs/generalist_v3_seeds3 \
        --specialist v3=outputs/v3_target_seeds5 --specialist x5=outputs/x5_target_seeds5 \
        --specialist v7=outputs/v7_seeds5 --specialist diamond10=outputs/d10_target_seeds5 \
        --out docs/img/scaling_generalist.png --table docs/data/scaling_generalist.md

Specialists: per seed (`seed_<k>/`), the first 200-episode training evaluation at or above the
threshold, read from the run's logs. The generalist trains on the mixture, so it has no such log per
team: each seed's periodic checkpoints (`seed_<k>/checkpoints/frames_*.pt`, then `last.pt`) are played
on the team's own 200 seeded episodes (eval seed 12345), and the first at or above the threshold
counts. Its time is that of the one run, which covers every team at once. Frames are per seed: env
steps of one sub-env times the sub-envs, whatever the team's N (the generalist's sub-envs hold 12
agent slots).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402
from generalist_table import SCENARIOS  # noqa: E402  (this folder)
from hydra import compose, initialize_config_dir  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from formation.algorithms.networks import load_policy, make_actor  # noqa: E402
from formation.cli.entry import load_config  # noqa: E402
from formation.cli.store import register_configs  # noqa: E402
from formation.config.schema import ObservationMode  # noqa: E402
from formation.envs.native import make_env  # noqa: E402
from formation.evaluation.curves import read_scalar, time_to_threshold  # noqa: E402
from formation.evaluation.evaluate import run_episodes  # noqa: E402
from formation.evaluation.metrics import iqm, summarize, task_metrics  # noqa: E402
from formation.runs.checkpoint import load_checkpoint  # noqa: E402
from formation.runs.provenance import table_header  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def members(run: Path) -> list[Path]:
    """``seed_<k>/`` of a stacked run in seed order, or the run itself."""
    found = sorted(run.glob("seed_*"), key=lambda p: int(p.name.removeprefix("seed_")))
    return found or [run]


def team_config(run_config: dict, overrides: str, episodes: int, eval_seed: int):
    """The generalist's config flying one fixed team, e.g. ``overrides = "formation=x formation.n_agents=5"``
    (no random roles); ``env.*`` keys in ``overrides`` (fixed roles such as ``env.failed_agents``, or
    ``env.slot_assignment``) and ``eval.noncooperative`` replace the run's too."""
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        composed = compose("config", overrides=overrides.split())
    merged = OmegaConf.create(run_config)
    merged.formation = composed.formation
    merged.env.noncooperative_prob = merged.env.failure_prob = 0.0
    for key in (o.split("=", 1)[0] for o in overrides.split() if o.startswith("env.")):  # roles, slot_assignment ...
        OmegaConf.update(merged, key, OmegaConf.select(composed, key))
    if composed.eval.noncooperative is not None:  # evaluate.py's spelling of env.noncooperative
        merged.env.noncooperative = list(composed.eval.noncooperative)
    merged.eval.episodes, merged.eval.seed = episodes, eval_seed
    return load_config(merged)


def team_player(run_config: dict, overrides: str, episodes: int, eval_seed: int):
    """A function ``checkpoint state -> strict success`` of a slot policy on one fixed team, its
    ``episodes`` seeded episodes built once."""
    config = team_config(run_config, overrides, episodes, eval_seed)
    if ObservationMode(config.env.observation) is not ObservationMode.slot:
        raise SystemExit(f"error: env.observation = {config.env.observation}: only a slot policy flies other teams")
    env = make_env(config, num_envs=episodes, seed=eval_seed)
    actor = make_actor(env.n_agents, env.obs_dim, env.full_action_spec_unbatched["agents", "action"], config.model, env.device)

    def success(state: dict) -> float:
        load_policy(actor, state["actor"])
        return summarize(task_metrics(run_episodes(env, actor, seed=eval_seed), env.task))["success"]["mean"]

    return success


def generalist_times(run: Path, team: str, threshold: float, episodes: int, eval_seed: int) -> list[tuple]:
    """Per seed: ``(frames, minutes)`` of the first checkpoint reaching ``threshold`` on ``team`` (NaN:
    none did), then ``(frames, minutes)`` of its last checkpoint."""
    seeds = members(run)
    play = team_player(load_checkpoint(seeds[0] / "checkpoints" / "last.pt")["config"], SCENARIOS[team][1], episodes, eval_seed)
    out = []
    for member in seeds:
        files = sorted((member / "checkpoints").glob("frames_*.pt")) + [member / "checkpoints" / "last.pt"]
        hit, end = (math.nan, math.nan), (math.nan, math.nan)
        for file in files:
            state = load_checkpoint(file)
            success = play(state)
            frames, minutes = end = state["counters"]["frames"], state["counters"]["minutes"]
            print(f"{member.name} {team} {frames:>9} frames {minutes:6.1f} min: {success:.3f}", flush=True)
            if success >= threshold and math.isnan(hit[0]):
                hit = (frames, minutes)
        out.append((*hit, *end))
    return out


def specialist_times(run: Path, threshold: float) -> tuple[int, list[tuple]]:
    """N of the run's team and, per seed, ``(frames, minutes)`` to ``threshold`` from its training log
    (NaN: never) and at the end of the run."""
    n = load_checkpoint(members(run)[0] / "checkpoints" / "last.pt")["config"]["formation"]["n_agents"]
    out = []
    for member in members(run):
        frames, minutes = read_scalar(member, "time/minutes")
        out.append((*time_to_threshold(member, threshold), frames[-1], minutes[-1]))
    return n, out


def summary(values: list[float]) -> str:
    """IQM and worst over seeds; seeds that never reached the threshold named as such."""
    done = torch.tensor([v for v in values if not math.isnan(v)], dtype=torch.float64)
    never = len(values) - len(done)
    if not len(done):
        return f"{never} of {never} never"
    text = f"{iqm(done):.3g} (worst {done.max():.3g})"
    return text + (f", {never} of {len(values)} never" if never else "")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("generalist", type=Path)
    parser.add_argument("--specialist", action="append", default=[], metavar="TEAM=RUN", help="a team of SCENARIOS and its specialist run")
    parser.add_argument("--threshold", type=float, default=0.9)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--eval-seed", type=int, default=12345)
    parser.add_argument("--out", type=Path, default=Path("docs/img/scaling_generalist.png"))
    parser.add_argument("--table", type=Path)
    args = parser.parse_args()
    register_configs()
    torch.set_num_threads(1)

    rows = [
        "| team | N | specialist: M frames to 90 % | specialist: minutes | generalist: M frames to 90 % | generalist: minutes |",
        "|---|---:|---|---|---|---|",
    ]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    total_minutes = load_checkpoint(members(args.generalist)[0] / "checkpoints" / "last.pt")["counters"]["minutes"]
    for spec in args.specialist:
        team, run = spec.split("=", 1)
        n, special = specialist_times(Path(run), args.threshold)
        general = generalist_times(args.generalist, team, args.threshold, args.episodes, args.eval_seed)
        for ax, i in zip(axes, (0, 1)):
            scale = 1e-6 if i == 0 else 1.0
            for x, points, marker, color in ((n - 0.12, special, "o", "C0"), (n + 0.12, general, "s", "C1")):
                ys = [p[i] * scale for p in points if not math.isnan(p[i])]
                ax.plot([x] * len(ys), ys, marker, color=color, alpha=0.35, ms=4)
                never = [p[2 + i] * scale for p in points if math.isnan(p[i])]  # not by the end: a lower bound
                ax.plot([x] * len(never), never, "x", color=color, ms=6)
                if ys:
                    ax.plot([x], [iqm(torch.tensor(ys, dtype=torch.float64))], marker, color=color, ms=9, mfc="none", mew=2)
        rows.append(
            f"| {SCENARIOS[team][0]} | {n} | {summary([p[0] / 1e6 for p in special])} | {summary([p[1] for p in special])} "
            f"| {summary([p[0] / 1e6 for p in general])} | {summary([p[1] for p in general])} |"
        )
    axes[1].axhline(total_minutes, color="C1", ls="--", lw=1, label=f"the generalist's whole run ({total_minutes:.0f} min, every team)")
    for ax, label in zip(axes, ("M frames per seed", "minutes (of the stacked run)")):
        ax.set_xlabel("agents N")
        ax.set_ylabel(f"{label} to {args.threshold:.0%} success")
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    axes[0].plot([], [], "o", color="C0", label="specialist: one run per team (seeds thin, IQM ring)")
    axes[0].plot([], [], "s", color="C1", label="generalist: one run, each team evaluated")
    axes[0].plot([], [], "x", color="gray", label="not reached by the end of the run (drawn at the end)")
    for ax in axes:
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    table = "\n".join(rows)
    print(table)
    print(f"-> {args.out}")
    if args.table:
        args.table.write_text(table_header() + table + "\n")


if __name__ == "__main__":
    main()
