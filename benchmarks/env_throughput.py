"""Agent-steps/s of FormationEnv, of the same task under VMAS (`env=vmas`) and of VMAS `navigation`,
all through TorchRL, random actions.

    .venv/bin/python benchmarks/env_throughput.py [--agents 3 10] [--envs 1 64 1024 4096] [--seconds 2]

Both environments are driven by the same `torchrl.collectors.Collector` (`return_same_td=True`,
as in the trainer) with a `RandomPolicy`
over the env's action spec, interleaved in one run (host noise is large here: compare within a
run). A "frame" is one sub-environment step; agent-steps = frames x N. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import time
import warnings

import torch
from torchrl.collectors import Collector
from torchrl.envs.libs.vmas import VmasEnv
from torchrl.envs.utils import RandomPolicy

from formation.config.paper import paper_env, paper_reward
from formation.envs.native import FormationEnv
from formation.envs.vmas_env import FormationVmasEnv
from formation.task.shapes import make_formation

warnings.filterwarnings("ignore")


def formation_env(n: int, e: int, compile: bool = False):
    shape = "v" if n % 2 else "diamond"
    return FormationEnv(make_formation(shape, n), paper_env(), paper_reward(), num_envs=e, seed=0, compile=compile)


def formation_vmas_env(n: int, e: int):
    """The formation task under VMAS physics: kinematic, contacts on (``env=vmas``'s defaults)."""
    shape = "v" if n % 2 else "diamond"
    return FormationVmasEnv(make_formation(shape, n), paper_env(num_envs=e), paper_reward(), seed=0)


def vmas_env(n: int, e: int):
    return VmasEnv("navigation", num_envs=e, n_agents=n, continuous_actions=True, max_steps=None, device="cpu", seed=0)


def env_steps_per_second(env, seconds: float) -> float:
    """Sub-environment steps per second of a Collector over ``env`` (median of timed batches)."""
    e = env.batch_size[0]
    steps_per_batch = max(1, min(100, 4096 // e))
    # return_same_td: the trainer's setting (each batch is consumed before the next), no clone per batch
    collector = Collector(env, RandomPolicy(env.full_action_spec), frames_per_batch=e * steps_per_batch, total_frames=-1, return_same_td=True)
    rates, start = [], time.perf_counter()
    it = iter(collector)
    next(it)  # warm-up
    while time.perf_counter() - start < seconds or len(rates) < 3:
        t = time.perf_counter()
        batch = next(it)
        rates.append(batch.numel() / (time.perf_counter() - t))
    collector.shutdown()
    return float(torch.tensor(rates).median())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", type=int, nargs="+", default=[3, 10])
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 64, 1024, 4096])
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--compile", action="store_true", help="also FormationEnv with env.compile=true")
    args = parser.parse_args()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    extra = " FormationEnv compiled | ratio |" if args.compile else ""
    print("| N | E | FormationEnv agent-steps/s | formation task under VMAS | VMAS navigation | native / navigation |" + extra)
    print("|---|---|---:|---:|---:|---:|" + ("---:|---:|" if args.compile else ""))
    for n in args.agents:
        for e in args.envs:
            ours = env_steps_per_second(formation_env(n, e), args.seconds) * n
            under_vmas = env_steps_per_second(formation_vmas_env(n, e), args.seconds) * n
            theirs = env_steps_per_second(vmas_env(n, e), args.seconds) * n
            row = f"| {n} | {e} | {ours:,.0f} | {under_vmas:,.0f} | {theirs:,.0f} | {ours / theirs:.1f}x |"
            if args.compile:
                compiled = env_steps_per_second(formation_env(n, e, compile=True), args.seconds) * n
                row += f" {compiled:,.0f} | {compiled / theirs:.1f}x |"
            print(row, flush=True)


if __name__ == "__main__":
    main()
