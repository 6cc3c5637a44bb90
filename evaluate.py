"""Evaluate logged checkpoints (or the classical / random baselines) offline on seeded scenarios.

python evaluate.py run=outputs/<date>/<time>                            # last.pt, 1000 episodes (eval.use=best: best.pt)
python evaluate.py checkpoint=<file> policy=classical episodes=200      # run/checkpoint/policy/episodes
                                                                        #   are short for eval.<key>
python evaluate.py eval.run=<run> eval.noncooperative=[8,9] eval.name=noncoop
python evaluate.py eval.run=<run> env.obs_noise=0.1 env.failed_agents=[0] env.fail_step=20
python evaluate.py eval.policy=classical formation=x                    # the baseline
python evaluate.py eval.run=multirun/<date>/<time>                      # every run of a sweep
python evaluate.py eval.run=<run of run.seeds=K>                        # every seed_<k>/, and their IQM
"""

import os
import sys
from pathlib import Path

from formation.runs.interrupts import stop_at_once_on_signals

# each file an evaluation writes is written whole: what is there after an interrupt is complete
stop_at_once_on_signals("during evaluation: stopped; the results written so far are complete")

os.environ.setdefault("WANDB_MODE", "offline")

from formation.runs.allocator import keep_large_allocations_on_heap

keep_large_allocations_on_heap()  # before torch allocates: large tensors from the heap, not the kernel

import hydra
from omegaconf import DictConfig

from formation.cli.entry import expand_short_keys  # run=, checkpoint=, policy=, episodes= for eval.*
from formation.cli.store import check_command_line, register_configs
from formation.runs.rundir import refuse_a_file_as_output_dir

register_configs()


@hydra.main(version_base="1.3", config_path="conf", config_name="evaluate")
def main(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    from formation.evaluation.evaluate import evaluate_from_config

    this = HydraConfig.get()
    for out_dir, table in evaluate_from_config(cfg, this.overrides.task, Path(this.runtime.output_dir)):
        print(table)
        print(f"-> {out_dir}")


if __name__ == "__main__":
    sys.argv = [sys.argv[0], *expand_short_keys(sys.argv[1:])]
    refuse_a_file_as_output_dir(sys.argv[1:])
    check_command_line(sys.argv[1:])
    main()
