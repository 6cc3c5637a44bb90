"""Cost of one batched env step and of the policy's decision vs the number of agents N.

    .venv/bin/python benchmarks/scaling.py [--agents 3 5 10 20 50 100] [--envs 64] [--repeats 200]

The slot observation (``env.observation=slot``, k = 4 nearest others) on a circle of N agents (the
one built-in shape that takes every N >= 3), the default reward (team + slot term). Per batched
step of E sub-envs: the whole ``env.step`` (dynamics, reward, observation, TorchRL's
bookkeeping), the pairwise-distance matrix alone (the O(N^2) part: collisions, formation edges,
the k nearest), and the shared actor's forward pass over all E x N agents. Prints a Markdown
table: microseconds per batched step and per agent-step. Run it on an idle machine.
"""

from __future__ import annotations

import argparse
import time
import warnings

import torch
from tensordict import TensorDict

from formation.config import EnvConfig, ModelConfig, RewardConfig
from formation.env import FormationEnv
from formation.models import make_actor
from formation.reward import pairwise_distances
from formation.shapes import make_formation

warnings.filterwarnings("ignore")

REWARD = RewardConfig(name="team_slot", c_f=-1.0, c_g=-1.0, goal_bonus="team", termination="never", c_slot=-1.0)


def median_us(fn, repeats: int) -> float:
    """Median wall time of ``fn()`` in microseconds (after 10 warm-up calls)."""
    for _ in range(10):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(torch.tensor(times).median()) * 1e6


def measure(n: int, e: int, repeats: int) -> dict[str, float]:
    env = FormationEnv(make_formation("circle", n), EnvConfig(observation="slot", observed_neighbours=4, max_steps=10**9),
                       REWARD, num_envs=e, seed=0)
    td = env.reset()
    actor = make_actor(n, env.obs_dim, env.full_action_spec_unbatched["agents", "action"], ModelConfig())
    action = TensorDict({("agents", "action"): torch.zeros(e, n, 2)}, [e])
    positions = td["agents", "position"]
    with torch.no_grad():
        return {
            "step": median_us(lambda: env.step(action), repeats),
            "pairwise": median_us(lambda: pairwise_distances(positions), repeats),
            "policy": median_us(lambda: actor(td), repeats),
        }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", type=int, nargs="+", default=[3, 5, 10, 20, 50, 100])
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, E = {args.envs}, slot observation k = 4")
    print("| N | env step (us) | per agent-step (us) | pairwise distances (us) | policy forward (us) | policy per agent (us) |")
    print("|---:|---:|---:|---:|---:|---:|")
    for n in args.agents:
        m = measure(n, args.envs, args.repeats)
        agents = n * args.envs
        print(f"| {n} | {m['step']:,.0f} | {m['step'] / agents:.2f} | {m['pairwise']:,.0f} | {m['policy']:,.0f} | "
              f"{m['policy'] / agents:.3f} |", flush=True)


if __name__ == "__main__":
    main()
