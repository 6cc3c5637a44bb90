"""The TD3 update's rate at each ``algo.matmul_precision``, by the size of its matmuls: what ``null`` resolves from.

    .venv/bin/python benchmarks/matmul_precision.py                 # the cases below, 12 rounds each
    .venv/bin/python benchmarks/matmul_precision.py --rounds 20 --cases generalist

Each case is one process with one trainer: ``TD3.learn`` on one collected batch (its store, its gather, its
``steps_per_batch * updates_per_step`` updates), four calls per precision, the precisions alternating ``--rounds``
times, so the host's noise falls on both alike; the table gives medians. The rows of an update are all its seeds'
agent rows together: ``algo.matmul_precision=null`` takes medium from ``MEDIUM_FROM_ROWS`` of them.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

warnings.filterwarnings("ignore")
HERE = Path(__file__).resolve()
CASES = {
    "default": [],
    "2 seeds": ["run.seeds=2"],
    "the paper's batch (algo=td3), one seed": ["algo=td3"],
    "5 seeds": ["run.seeds=5"],
    "circle-12, 3 seeds, one thread (the grid)": ["formation=circle", "formation.n_agents=12", "run.seeds=3", "run.threads=1"],
    "generalist": ["experiment=generalist", "run.seeds=3"],
}
PRECISIONS = ("highest", "medium")


def measure(overrides: list[str], rounds: int) -> dict:
    """Median updates/s at each precision, alternating in this process."""
    import torch
    from hydra import compose, initialize_config_dir

    from formation.cli.store import as_config, register_configs
    from formation.runs.provenance import cpu_name
    from formation.training.trainer import Trainer

    register_configs()
    with initialize_config_dir(config_dir=str(HERE.parents[1] / "conf"), version_base="1.3"):
        cfg = as_config(compose("config", overrides=["logger=none", "run.progress=false", *overrides]))
    trainer = Trainer(cfg, tempfile.mkdtemp())
    td3, batches = trainer.algorithm, iter(trainer.collector)
    for _ in range(30):  # past the random warm-up
        batch = next(batches)
        td3.store(batch)
    trainer.collector.shutdown()
    per_call = cfg.run.steps_per_batch * cfg.algo.updates_per_step
    rates: dict[str, list[float]] = {p: [] for p in PRECISIONS}
    for _ in range(rounds):
        for precision in PRECISIONS:
            td3.matmul_precision = precision
            td3.learn(batch, 10**12)  # one call unmeasured after each switch
            start = time.perf_counter()
            for _ in range(4):
                td3.learn(batch, 10**12)
            rates[precision].append(4 * per_call / (time.perf_counter() - start))
    return {
        "rows": td3.n_seeds * td3.batch_env_steps * trainer.n_agents,
        "threads": torch.get_num_threads(),
        "cpu": cpu_name(),
        **{p: statistics.median(r) for p, r in rates.items()},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=12)
    parser.add_argument("--cases", nargs="+", default=list(CASES), help=f"of: {', '.join(CASES)}")
    parser.add_argument("--case", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case:
        print(json.dumps(measure(CASES[args.case], args.rounds)))
        return
    from formation.algorithms.td3 import resolved_matmul_precision

    results = {}
    for case in args.cases:
        command = [sys.executable, str(HERE), "--case", case, "--rounds", str(args.rounds)]
        results[case] = json.loads(subprocess.run(command, capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1])
    first = next(iter(results.values()))
    print(f"{first['cpu']}, updates/s (medians of {args.rounds} alternating rounds in one process a case)")
    print("| case | agent rows an update (all seeds) | threads | highest | medium | medium / highest | null takes |")
    print("|---|---:|---:|---:|---:|---:|---|")
    for case, r in results.items():
        print(
            f"| {case} | {r['rows']:,} | {r['threads']} | {r['highest']:,.0f} | {r['medium']:,.0f} | "
            f"{r['medium'] / r['highest']:.2f}x | {resolved_matmul_precision(None, r['rows'])} |"
        )


if __name__ == "__main__":
    main()
