"""Train the shared multi-agent TD3 formation policy.

    python train.py                                   # V-3, the reward variant that learns
    python train.py formation=diamond formation.n_agents=10 seed=3
    python train.py experiment=paper_v3               # the paper's reward and Table 1, exactly
    python train.py -m seed=0,1,2 formation=v,x       # a sweep (hydra/launcher=parallel|slurm)
    python train.py resume=outputs/<date>/<time>      # continue a run
"""

import os

os.environ.setdefault("WANDB_MODE", "offline")  # nothing needs the internet unless asked

import hydra
from omegaconf import DictConfig

from formation.config import register_configs
from formation.cli import prepare_run

register_configs()


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> float:
    config, run_dir, resume_state = prepare_run(cfg)
    from formation.trainer import Trainer

    result = Trainer(config, run_dir, resume_state).train()
    print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in result.items()))
    return float(result.get("best_success", 0.0))


if __name__ == "__main__":
    main()
