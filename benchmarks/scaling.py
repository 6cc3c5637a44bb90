"""What a team of N agents costs: the episode start, one batched env step, the policy's decision, peak memory.

    .venv/bin/python benchmarks/scaling.py [--agents 10 100 256 1000 4096] [--envs 20] [--steps 10] [--compile]

The shipped generalist's config and actor (``policies/generalist``: slot observation, k = 4 nearest others,
the default reward) on a circle of N agents, E sub-envs, the time limit from the team (``env.max_steps: null``).
Per N, in a process of its own (so that its peak resident memory is its own): the reset (random starts and the
swap slot assignment), the median of ``--steps`` env steps with the policy's actions (after 3 warm-up steps;
``--compile``: ``env.compile=true``, the per-step maths through ``torch.compile``), the policy's forward pass, and
the process's peak RSS. Prints a Markdown table. Run it on an idle machine. Each child keeps large tensors on
glibc's heap as ``evaluate.py`` does (``formation.runs.allocator``); ``MALLOC_PERTURB_=0`` gives glibc's defaults.

What stays O(N^2) per step: the formation term and success over the complete formation graph (eq. 6, A_FM is
N x N), collisions and the near-miss ramp from the dense distance matrix. At E = 20 one (E, N, N) float
tensor is 80 MB at N = 1,000 and 1.3 GB at 4,096.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
import warnings

import torch

warnings.filterwarnings("ignore")


def measure(n: int, e: int, steps: int, compile_step: bool) -> dict[str, float]:
    """One N in this process: seconds of the reset, median seconds of an env step and of the policy, peak RSS GiB."""
    from omegaconf import OmegaConf

    from formation.algorithms.networks import load_policy, make_actor
    from formation.cli.entry import load_config
    from formation.deploy.policies import load_shipped
    from formation.envs.native import make_env

    shipped = load_shipped("generalist")
    config = OmegaConf.to_container(OmegaConf.create(shipped["config"]))
    config["formation"] = {"name": "circle", "n_agents": n, "spacing": 2.0}
    config["env"].update(max_steps=None, compile=compile_step)
    config = load_config(config)
    env = make_env(config, num_envs=e, seed=0)
    actor = make_actor(env.n_agents, env.obs_dim, env.full_action_spec_unbatched["agents", "action"], config.model, env.device)
    load_policy(actor, shipped["actor"])
    with torch.no_grad():
        start = time.perf_counter()
        td = env.reset()
        reset = time.perf_counter() - start
        step_times, policy_times = [], []
        for t in range(3 + steps):
            start = time.perf_counter()
            td.update(actor(td))
            middle = time.perf_counter()
            _, td = env.step_and_maybe_reset(td)
            if t >= 3:
                policy_times.append(middle - start)
                step_times.append(time.perf_counter() - middle)
    return {
        "max_steps": env.config.max_steps,
        "reset_s": reset,
        "step_s": statistics.median(step_times),
        "policy_s": statistics.median(policy_times),
        "peak_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", type=int, nargs="+", default=[10, 100, 256, 1000, 4096])
    parser.add_argument("--envs", type=int, default=20, help="sub-envs E stepped together (an evaluation's episodes)")
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--compile", action="store_true", help="env.compile=true")
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)  # one N, in a child process
    args = parser.parse_args()
    if args.one:
        from formation.runs.allocator import keep_large_allocations_on_heap

        keep_large_allocations_on_heap()  # as the entry points: large tensors from the heap, not the kernel
        print(json.dumps(measure(args.one, args.envs, args.steps, args.compile)))
        return
    step = "env step, compiled (ms)" if args.compile else "env step (ms)"
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, E = {args.envs}, a circle of N, the shipped generalist")
    print(f"| N | time limit (steps) | reset (s) | {step} | per agent-step (us) | policy (ms) | an episode's steps (s) | peak RSS (GiB) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n in args.agents:
        child = [sys.executable, __file__, "--one", str(n), "--envs", str(args.envs), "--steps", str(args.steps)]
        done = subprocess.run(child + (["--compile"] if args.compile else []), capture_output=True, text=True)
        if done.returncode:
            print(f"| {n} | failed: {(done.stderr.strip().splitlines() or ['?'])[-1][:120]} |||||||", flush=True)
            continue
        m = json.loads(done.stdout.strip().splitlines()[-1])
        per_step = m["step_s"] + m["policy_s"]
        print(
            f"| {n:,} | {m['max_steps']} | {m['reset_s']:.2f} | {m['step_s'] * 1e3:,.1f} | {m['step_s'] * 1e6 / (n * args.envs):.2f} | "
            f"{m['policy_s'] * 1e3:,.1f} | {per_step * m['max_steps']:,.0f} | {m['peak_gib']:.2f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
