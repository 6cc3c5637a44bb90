"""Run directories: one owner at a time, writable before any work, nothing left by a failed start.

A run directory belongs to one training process at a time (:func:`claim_run_dir`): an exclusive
``flock`` on ``<run>/.lock``. The kernel drops the lock when its process dies, so a crashed run's
lock is stale by construction and the next run takes it over; a live owner makes a second run stop
with one line. ``train.py`` writes ``.hydra/`` (:func:`record_hydra`) only once the run owns its
directory and its config is valid (``hydra.output_subdir: null``: Hydra would write it before
either is known), and :func:`discard_if_unused` removes the directory of a run that failed or was
stopped before any work.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import socket
import tempfile
import time
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

__all__ = ["RunDirError", "ensure_writable", "claim_run_dir", "release_run_dir", "discard_if_unused", "record_hydra", "refuse_a_file_as_output_dir"]


class RunDirError(RuntimeError):
    """A run directory that another process owns, or that cannot be written."""


_LOCKS: dict[Path, int] = {}  # run directory -> the open, locked file descriptor of its .lock


def ensure_writable(directory: Path) -> None:
    """Create ``directory`` if needed and write a probe file in it (``os.access`` says yes to root)."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=directory):
            pass
    except OSError as err:
        raise RunDirError(f"{directory} is not writable ({err.strerror or err})") from None


def claim_run_dir(run_dir: Path) -> str | None:
    """Own ``run_dir`` for this process, before any work: its writability checked (and that of every
    ``checkpoints/`` folder inside), an exclusive lock on ``.lock``, the temporary files of a save
    that was killed removed. Returns the previous owner's line if its lock was stale (it died)."""
    run_dir = Path(run_dir).resolve()
    if run_dir in _LOCKS:
        return None
    ensure_writable(run_dir)
    fd = os.open(run_dir / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        owner = os.read(fd, 300).decode(errors="replace").strip() or "another process"
        os.close(fd)
        raise RunDirError(f"run directory {run_dir} is in use by {owner}; give this run another hydra.run.dir, or wait for that one to end") from None
    previous = os.read(fd, 300).decode(errors="replace").strip() or None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"process {os.getpid()} on {socket.gethostname()}, since {time.strftime('%Y-%m-%d %H:%M:%S')}\n".encode(), 0)
    _LOCKS[run_dir] = fd
    for checkpoints in run_dir.glob("**/checkpoints"):
        ensure_writable(checkpoints)
        for stale in checkpoints.glob(".*.tmp"):  # left by a save that was killed; nobody else writes here
            stale.unlink(missing_ok=True)
    return previous


def release_run_dir(run_dir: Path) -> None:
    """Give up ``run_dir`` (the ``.lock`` file stays: unlinking it would let two runs lock two inodes)."""
    fd = _LOCKS.pop(Path(run_dir).resolve(), None)
    if fd is not None:
        os.ftruncate(fd, 0)  # an owner line left in the file means its process died holding the lock
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


_RECORDS = (".hydra", ".lock")


def discard_if_unused(directory: Path) -> None:
    """Remove ``directory`` if it holds nothing but what a run writes before its work (``.hydra/``,
    ``.lock``, Hydra's ``*.log``): a run that failed or was stopped during start-up leaves no trace.
    Call it only on a directory this process owns or created."""
    directory = Path(directory)
    if not directory.is_dir():
        return
    entries = list(directory.iterdir())
    if all(e.name in _RECORDS or (e.is_file() and e.suffix == ".log") for e in entries):
        release_run_dir(directory)
        shutil.rmtree(directory, ignore_errors=True)


def record_hydra(run_dir: Path, cfg: DictConfig) -> None:
    """What Hydra's ``output_subdir`` would hold: the composed config, the overrides, Hydra's config."""
    record = run_dir / ".hydra"
    record.mkdir(parents=True, exist_ok=True)
    hydra_cfg = HydraConfig.get()
    (record / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
    (record / "overrides.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(list(hydra_cfg.overrides.task))))
    (record / "hydra.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create({"hydra": hydra_cfg})))


def refuse_a_file_as_output_dir(argv: list[str]) -> None:
    """Stop with one line when ``hydra.run.dir`` or ``hydra.sweep.dir`` on the command line ``argv`` names an
    existing file: Hydra would fail inside its own start-up with a traceback, before any of ours runs."""
    for arg in argv:
        key, _, value = arg.partition("=")
        if key.lstrip("+") in ("hydra.run.dir", "hydra.sweep.dir") and Path(value).exists() and not Path(value).is_dir():
            raise SystemExit(f"error: {key.lstrip('+')} = {value} is a file, not a directory: give the run a folder")
