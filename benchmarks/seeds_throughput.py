"""Wall time of K seeds trained together (``run.seeds=K``) against one seed, side by side.

    .venv/bin/python benchmarks/seeds_throughput.py                    # V-3, K = 5, 160k frames per seed
    .venv/bin/python benchmarks/seeds_throughput.py --seeds 3 --frames 96000 formation=x formation.n_agents=5

Trains the default configuration (plus the given Hydra overrides) for the same frames per seed,
once with ``run.seeds=1`` and once with ``run.seeds=K``, alternating, ``--repeats`` times each, and
prints the median wall time of each and their ratio. Everything a real run does is included:
collection, updates, the periodic evaluations of every seed, checkpoints (without the buffer); the stop once
learned is off, so that both train the same frames.
The target: 5 seeds in <= 1.5x the wall time of one.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

warnings.filterwarnings("ignore")
ROOT = Path(__file__).resolve().parents[1]


def train_minutes(overrides: list[str]) -> float:
    """Wall minutes of one training run of ``conf/config.yaml`` + ``overrides``."""
    from formation.cli.entry import load_config
    from formation.cli.store import register_configs
    from formation.training.trainer import Trainer

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = load_config(compose("config", overrides=overrides))
    with tempfile.TemporaryDirectory() as run_dir:
        start = time.perf_counter()
        Trainer(cfg, run_dir).train()
        return (time.perf_counter() - start) / 60


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--frames", type=int, default=160_000, help="frames per seed")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()
    common = [
        "logger=none",
        "run.progress=false",
        "run.time_limit_minutes=0",
        "run.save_buffer=false",
        "run.stop_success=0",
        f"run.total_frames={args.frames}",
        *args.overrides,
    ]  # the same frames, learned or not
    minutes: dict[int, list[float]] = {1: [], args.seeds: []}
    for _ in range(args.repeats):
        for k in minutes:
            minutes[k].append(train_minutes([*common, f"run.seeds={k}"]))
            print(f"run.seeds={k}: {minutes[k][-1]:.2f} min", flush=True)
    one, many = (statistics.median(minutes[k]) for k in minutes)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, {args.frames:,} frames per seed, overrides {args.overrides or 'none'}")
    print("| run.seeds | wall minutes (median of %d) | per seed |" % args.repeats)
    print("|---:|---:|---:|")
    print(f"| 1 | {one:.2f} | {one:.2f} |")
    print(f"| {args.seeds} | {many:.2f} | {many / args.seeds:.2f} |")
    print(f"{args.seeds} seeds cost {many / one:.2f}x the wall time of one")


if __name__ == "__main__":
    main()
