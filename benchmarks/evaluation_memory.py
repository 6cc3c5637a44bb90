"""Peak memory of an evaluation against the number of agents N and of episodes E.

    .venv/bin/python benchmarks/evaluation_memory.py [--agents 10 30 100] [--episodes 100 1000] [--steps 400]
                                                     [--policy classical] [--run <run dir>]

Each cell is one ``evaluate.py`` process (a circle of N agents, E episodes of ``--steps`` steps, no GIF),
its peak resident memory read from the kernel (``os.wait4``) beside what ``formation.evaluation.rollout.rollout_bytes``
(the estimate an evaluation refuses by) predicted. Prints a Markdown table; ``--run`` evaluates a run's
policy instead of the classical controller.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def peak_rss(command: list[str]) -> tuple[float, float, int, str]:
    """Run ``command`` in the repository; return (its peak RSS in GiB, wall seconds, exit code, the tail of its stderr)."""
    start = time.perf_counter()
    process = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)  # the child's own rusage: its peak RSS, not this process's
    process.returncode = os.waitstatus_to_exitcode(status)
    errors = process.stderr.read().decode()[-2000:]
    process.stderr.close()
    return usage.ru_maxrss / 2**20, time.perf_counter() - start, process.returncode, errors


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", type=int, nargs="+", default=[10, 30, 100])
    parser.add_argument("--episodes", type=int, nargs="+", default=[100, 1000])
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--policy", default="classical", choices=["classical", "random"])
    parser.add_argument("--run", default=None, help="a run directory: evaluate its policy")
    args = parser.parse_args()

    from formation.evaluation.rollout import rollout_bytes

    print("| N | episodes | steps | peak RSS (GiB) | estimate (GiB) | wall (s) |\n|---:|---:|---:|---:|---:|---:|")
    for n in args.agents:
        for e in args.episodes:
            with tempfile.TemporaryDirectory() as out:
                who = [f"eval.run={args.run}", f"eval.name=memory_{n}_{e}"] if args.run else [f"eval.policy={args.policy}"]
                command = [
                    sys.executable,
                    "evaluate.py",
                    *who,
                    "formation=circle",
                    f"formation.n_agents={n}",
                    f"eval.episodes={e}",
                    f"env.max_steps={args.steps}",
                    "eval.gif=false",
                    f"hydra.run.dir={out}",
                ]
                rss, wall, code, errors = peak_rss(command)
                if code:
                    sys.stderr.write(errors)
            obs_dim = 3 + 3 + 4 * 3  # the slot observation with 4 neighbours, about: the estimate's observation term is small
            estimate = rollout_bytes(e, n, args.steps, obs_dim) / 2**30
            cell = f"{rss:.2f}" if code == 0 else f"exit {code}"
            print(f"| {n} | {e} | {args.steps} | {cell} | {estimate:.2f} | {wall:.0f} |", flush=True)


if __name__ == "__main__":
    main()
