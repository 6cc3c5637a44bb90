"""The members of a ``run.seeds = K`` run: seed k's folder ``seed_<k>/``, its logger and its one-seed checkpoints.

A stacked run keeps its stacked state in its own ``checkpoints/`` (for resumes); each member gets a folder that every
per-run tool reads as a run of its own: ``best.pt``, ``last.pt`` and periodic checkpoints holding seed k's plain
one-seed actor and config, and its own logs. With one seed the run directory is its only member and nothing is
written twice. The algorithm's side of the stack (batches, draws, clipping) is ``formation.algorithms.seeds``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

from tensordict.nn import TensorDictModuleBase

from formation.config.schema import Config, LoggerBackend, to_dict
from formation.runs.checkpoint import save_checkpoint

__all__ = ["Members"]


class Members:
    """Seed k's folder, logger and checkpoints, for k < K (``run.seeds``); ``make_logger(folder)`` builds a logger."""

    def __init__(self, cfg: Config, run_dir: Path, make_logger: Callable[[Path], Any]) -> None:
        self.cfg, self.run_dir, self.n_seeds = cfg, Path(run_dir), cfg.run.seeds
        # the same backend in each member's folder; wandb keeps one run (the root's), the names prefixed seed_<k>/
        separate = self.n_seeds > 1 and LoggerBackend(cfg.logger.backend) in (LoggerBackend.csv, LoggerBackend.tensorboard)
        self.loggers = [make_logger(self.dir(k)) for k in range(self.n_seeds)] if separate else []

    @property
    def stacked(self) -> bool:
        """Whether the run has members of its own (K > 1)."""
        return self.n_seeds > 1

    def dir(self, k: int) -> Path:
        """Where seed ``k``'s checkpoints and logs go: the run directory itself for one seed."""
        return self.run_dir if self.n_seeds == 1 else self.run_dir / f"seed_{k}"

    def logger_and_prefix(self, k: int, run_logger: Any) -> tuple[Any, str]:
        """Where seed ``k``'s scalars go: its own logger, or the run's under ``seed_<k>/``."""
        return (self.loggers[k], "") if self.loggers else (run_logger, f"seed_{k}/")

    def save(self, k: int, name: str, actor: TensorDictModuleBase, counters: dict[str, Any]) -> Path:
        """Seed ``k``'s one-seed checkpoint ``seed_<k>/checkpoints/<name>``: its plain ``actor``, its own config
        (``seed + k``, one seed) and ``counters``, and where it came from (what evaluation and resumes check)."""
        config = to_dict(self.cfg)
        config["seed"], config["run"]["seeds"] = self.cfg.seed + k, 1
        state = {
            "actor": actor.state_dict(),
            "config": config,
            "counters": counters,
            "member": {"run": str(self.run_dir), "index": k, "seeds": self.n_seeds},
        }
        return save_checkpoint(state, self.dir(k) / "checkpoints" / name)

    def remove(self, name: str) -> None:
        """Each member's ``checkpoints/<name>`` (a periodic checkpoint past ``run.keep_checkpoints``)."""
        if self.stacked:
            for k in range(self.n_seeds):
                (self.dir(k) / "checkpoints" / name).unlink(missing_ok=True)
