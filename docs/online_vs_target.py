"""The online actor against TD3's target actor (its Polyak average), from the same checkpoints.

    .venv/bin/python docs/online_vs_target.py outputs/<run of run.seeds=K>/checkpoints/*.pt [--episodes 200]

A full TD3 checkpoint (``last.pt``, ``frames_*.pt`` of a run; not a seed's own ``seed_<k>/`` file)
holds both actors: the loss's online and target parameters. Each is played on the training
evaluation's own scenarios (``run.eval_seed``, ``--episodes`` per seed), which is what the run logged
as ``eval/success`` when it deployed the online actor. Prints one markdown row per checkpoint (strict
success of every seed, online / target) and, over every (checkpoint, seed) where either actor reached
0.8, how often each fell below 80 % of the better of the two (the issue's "last quarter" bar).
"""

import argparse
from pathlib import Path

import torch
from omegaconf import OmegaConf

from formation.algorithms import algorithm_class
from formation.checkpoint import load_checkpoint
from formation.cli import load_config
from formation.env import make_env
from formation.evaluation import run_episodes
from formation.metrics import task_metrics


def success_of_both(path: str, episodes: int) -> tuple[int, dict[str, list[float]]]:
    """(frames, {"online": [success per seed], "target": [...]}) of one full checkpoint."""
    state = load_checkpoint(path)
    state.pop("buffer", None)
    config = load_config(OmegaConf.create(state["config"]))
    k = config.run.seeds
    env = make_env(config, num_envs=k * config.env.num_envs)
    eval_env = make_env(config, num_envs=k * episodes, seed=config.run.eval_seed, replicas=k)
    algo = algorithm_class(config.algo.name)(config, env, config.env.num_envs * config.run.steps_per_batch,
                                             torch.device("cpu"), Path(path).parent)
    algo.load_state_dict(state)
    out = {}
    for name, params in (("online", algo.loss.actor_network_params), ("target", algo.loss.target_actor_network_params)):
        with params.to_module(algo.loss.actor_network):
            rollout = run_episodes(eval_env, algo.loss.actor_network, seed=config.run.eval_seed)
        out[name] = task_metrics(rollout, eval_env.task)["success"].reshape(k, -1).float().nanmean(-1).tolist()
    return int(state["counters"]["frames"]), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print("| checkpoint | frames (M) | online, per seed | target, per seed |\n|---|---:|---|---|")
    cells, dips, totals, lows = 0, {"online": 0, "target": 0}, {"online": 0.0, "target": 0.0}, {"online": 1.0, "target": 1.0}
    for path in args.checkpoints:
        frames, both = success_of_both(path, args.episodes)
        row = {name: " / ".join(f"{x:.3f}" for x in values) for name, values in both.items()}
        print(f"| {path} | {frames / 1e6:.2f} | {row['online']} | {row['target']} |", flush=True)
        for online, target in zip(both["online"], both["target"]):
            best = max(online, target)
            if best < 0.8:
                continue
            cells += 1
            for name, value in (("online", online), ("target", target)):
                dips[name] += value < 0.8 * best
                totals[name] += value
                lows[name] = min(lows[name], value)
    print(f"\nOver {cells} (checkpoint, seed) cells where either actor reached 0.8:")
    for name in ("online", "target"):
        print(f"* {name}: mean {totals[name] / max(cells, 1):.3f}, lowest {lows[name]:.3f}, "
              f"below 80 % of the better actor in {dips[name]} cells")


if __name__ == "__main__":
    main()
