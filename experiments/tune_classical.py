"""Grid search of the classical controller's gains per formation, on tuning seeds (not the evaluation seed).

    .venv/bin/python experiments/tune_classical.py v x diamond [--episodes 200]

Uses the same env config as training (conf/config.yaml plus formation=<shape>, and the diamond's
150-step limit) and prints the best gains by strict success, then fewest contacts.
"""

import argparse
import itertools
import warnings
from pathlib import Path

from hydra import compose, initialize_config_dir

from formation.cli.store import as_config, register_configs
from formation.envs.native import make_env
from formation.evaluation.baselines import ClassicalGains, make_classical_policy
from formation.evaluation.evaluate import run_episodes
from formation.evaluation.metrics import task_metrics

warnings.filterwarnings("ignore")
GRID = dict(k_f=[0.01, 0.03, 0.1], k_g=[0.03, 0.1, 0.3], k_r=[3.0, 10.0, 30.0], r_rep=[1.2, 1.5, 2.0])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("shapes", nargs="+")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    register_configs()
    for shape in args.shapes:
        overrides = [f"formation={shape}"] + (["env.max_steps=150"] if shape == "diamond" else [])
        with initialize_config_dir(config_dir=str(Path(__file__).resolve().parents[1] / "conf"), version_base="1.3"):
            cfg = as_config(compose("config", overrides=overrides))
        env = make_env(cfg, num_envs=args.episodes, seed=args.seed)
        results = []
        for values in itertools.product(*GRID.values()):
            gains = ClassicalGains(*values)
            m = task_metrics(run_episodes(env, make_classical_policy(env.formation, env.config.v_max, gains), seed=args.seed), env.task)
            results.append((m["success"].mean().item(), -m["collisions"].mean().item(), values))
        results.sort(reverse=True)
        for success, contacts, values in results[:3]:
            print(f"{shape}: success {success:.3f}, contacts {-contacts:.2f}, gains {dict(zip(GRID, values))}")


if __name__ == "__main__":
    main()
