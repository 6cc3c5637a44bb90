"""Evaluate logged checkpoints (or the classical / random baselines) offline on seeded scenarios.

    python evaluate.py eval.run=outputs/<date>/<time>                       # best.pt, 1000 episodes
    python evaluate.py eval.run=<run> eval.noncooperative=[8,9] eval.name=noncoop
    python evaluate.py eval.run=<run> env.obs_noise=0.1 env.failed_agents=[0] env.fail_step=20
    python evaluate.py eval.policy=classical formation=x                    # the baseline
    python evaluate.py eval.run=multirun/<date>/<time>                      # every run of a sweep
"""

import os

os.environ.setdefault("WANDB_MODE", "offline")

import hydra
from omegaconf import DictConfig

from formation.config import register_configs

register_configs()


@hydra.main(version_base="1.3", config_path="conf", config_name="evaluate")
def main(cfg: DictConfig) -> None:
    from formation.evaluation import evaluate_from_config

    for out_dir, table in evaluate_from_config(cfg):
        print(table)
        print(f"-> {out_dir}")


if __name__ == "__main__":
    main()
