"""Where each agent of a deterministic policy comes to rest, checkpoint after checkpoint.

    .venv/bin/python docs/fixed_point_trace.py outputs/amd_v3_near_dense/seed_{0,2} --from-frames 1000000 \
        --out docs/fixed_point_v3.png --csv docs/fixed_point_v3.csv

For every ``frames_*.pt`` of each seed directory (a run trained with ``run.checkpoint_every_frames``
equal to ``run.eval_every_frames`` has one per evaluation), on ``evaluate.py``'s seeded scenarios:
strict success, and for each agent its mean final distance to its slot (the slot term's slot: fitted
or world frame as the run's config says) and the spread of that distance over the episodes. A spread
near 0 means every episode ends in the same place: the team comes to rest at a fixed point of the
joint deterministic policy (the observation is relative, so the start is forgotten), and whether
that fixed point lies inside d_wp decides all of those episodes at once.
"""

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from formation.checkpoint import load_checkpoint  # noqa: E402
from formation.cli import load_config  # noqa: E402
from formation.config import SlotFrame, register_configs  # noqa: E402
from formation.metrics import task_metrics  # noqa: E402
from formation.reward import slot_errors  # noqa: E402
from holding_diagnosis import play  # noqa: E402  (this folder)


def rest_points(path: Path, episodes: int) -> dict:
    """Strict success and per-agent final slot error (mean and std over episodes, each ``(N,)``) of one checkpoint."""
    state = load_checkpoint(path)
    config = load_config(OmegaConf.create(state["config"]))
    env, rollout, team = play(state, config, episodes)
    fit = SlotFrame(config.reward.slot_frame) is SlotFrame.fit
    error = slot_errors(rollout["next", "agents", "position"][:, -1], rollout["goal"][:, -1], team.offsets, None, fit)  # (E, N)
    success = task_metrics(rollout, env.task)["success"].nanmean().item()
    return {"frames": state["counters"]["frames"], "success": success, "mean": error.mean(0), "std": error.std(0),
            "d_wp": config.reward.d_wp}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("seed_dirs", nargs="+", type=Path, help="single-seed run directories (each seed_<k>/ of a run.seeds run)")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--from-frames", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--csv", type=Path, default=None)
    args = parser.parse_args()
    register_configs()
    torch.set_num_threads(1)
    traces = {}
    for seed_dir in args.seed_dirs:
        paths = sorted((seed_dir / "checkpoints").glob("frames_*.pt"))
        paths = [p for p in paths if int(p.stem.split("_")[1]) >= args.from_frames]
        if not paths:
            raise SystemExit(f"{seed_dir}: no checkpoints frames_*.pt at or after {args.from_frames} frames")
        traces[seed_dir] = [rest_points(p, args.episodes) for p in paths]

    fig, axes = plt.subplots(len(traces), 1, figsize=(8, 3.2 * len(traces)), squeeze=False, sharex=True)
    for ax, (seed_dir, trace) in zip(axes[:, 0], traces.items()):
        frames = [t["frames"] / 1e6 for t in trace]
        for i in range(trace[0]["mean"].numel()):
            mean = torch.stack([t["mean"][i] for t in trace])
            std = torch.stack([t["std"][i] for t in trace])
            ax.plot(frames, mean, label=f"agent {i}")
            ax.fill_between(frames, mean - std, mean + std, alpha=0.2)
        ax.axhline(trace[0]["d_wp"], color="k", ls="--", lw=1, label="d_wp")
        ax.set_ylabel("final slot error")
        ax.set_title(str(seed_dir))
        twin = ax.twinx()
        twin.plot(frames, [t["success"] for t in trace], color="gray", lw=2, alpha=0.6, label="success")
        twin.set_ylim(-0.02, 1.02)
        twin.set_ylabel("strict success", color="gray")
        ax.legend(loc="upper left", fontsize=7)
    axes[-1, 0].set_xlabel("frames per seed (M)")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    if args.csv:
        with args.csv.open("w", newline="") as f:
            writer = csv.writer(f)
            n = next(iter(traces.values()))[0]["mean"].numel()
            writer.writerow(["seed_dir", "frames", "success", *[f"slot_error_{i}" for i in range(n)], *[f"spread_{i}" for i in range(n)]])
            for seed_dir, trace in traces.items():
                for t in trace:
                    writer.writerow([seed_dir, t["frames"], f"{t['success']:.3f}", *[f"{v:.3f}" for v in t["mean"].tolist()],
                                     *[f"{v:.3f}" for v in t["std"].tolist()]])
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
