"""Train the shared multi-agent TD3 formation policy.

    python train.py                                   # V-3, the reward variant that learns
    python train.py formation=diamond formation.n_agents=10 seed=3
    python train.py experiment=paper_v3               # the paper's reward and Table 1, exactly
    python train.py run.seeds=5                       # 5 independent seeds in one process
    python train.py -m seed=0,1,2 formation=v,x       # a sweep (hydra/launcher=parallel|slurm)
    python train.py resume=outputs/<date>/<time>      # continue a run

Exit status: 0 when the run ended by its frame budget or time limit, 128 + the signal's number
when SIGINT (130) or SIGTERM (143) stopped it (``last.pt`` written, or, during start-up, nothing).
"""

import os
import sys

from formation.runs.interrupts import stop_at_once_on_signals

stop_at_once_on_signals("during start-up: stopped before training, no checkpoint written")

os.environ.setdefault("WANDB_MODE", "offline")  # nothing needs the internet unless asked

from formation.runs.allocator import keep_large_allocations_on_heap  # noqa: E402

keep_large_allocations_on_heap()  # before torch allocates: large tensors from the heap, not the kernel

import hydra  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from formation.cli.entry import prepare_run  # noqa: E402
from formation.cli.store import check_command_line, register_configs  # noqa: E402
from formation.config.schema import ConfigError  # noqa: E402
from formation.runs.rundir import discard_if_unused, refuse_a_file_as_output_dir, release_run_dir  # noqa: E402

register_configs()


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> float:
    config, run_dir, resume_state = prepare_run(cfg)
    try:
        from formation.training.trainer import Trainer

        trainer = Trainer(config, run_dir, resume_state)
    except BaseException as err:
        if resume_state is None:
            discard_if_unused(run_dir)
        release_run_dir(run_dir)
        if isinstance(err, ConfigError):  # found only once the env exists (e.g. a VMAS scenario's agent groups)
            raise SystemExit(f"error: {err}") from None
        raise
    try:
        result = trainer.train()
    finally:
        release_run_dir(run_dir)
        stop_at_once_on_signals("after training: last.pt is written")
    print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in result.items()))
    if trainer.stop_signal is not None:
        sys.exit(128 + trainer.stop_signal.value)
    return float(result.get("best_success", 0.0))


if __name__ == "__main__":
    refuse_a_file_as_output_dir(sys.argv[1:])
    check_command_line(sys.argv[1:])
    main()
