"""Checkpoints: written atomically, loaded with ``weights_only=True``, checked against the config.

A checkpoint is a plain dict of tensors, numbers, strings and nested dicts (no pickled objects),
so ``torch.load(..., weights_only=True)`` can read it and a checkpoint can never run code.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import torch

from formation.config.paper import with_keys_it_lacks
from formation.config.removed import in_current_keys

__all__ = ["CheckpointError", "save_checkpoint", "load_checkpoint", "find_checkpoint", "run_dir_of", "config_mismatches"]


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, corrupt, or from another configuration."""


def save_checkpoint(state: dict[str, Any], path: str | Path) -> Path:
    """Write ``state`` to ``path`` atomically: a temporary file in the same folder, then a rename.

    A crash mid-write leaves the previous checkpoint intact, never a half-written one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(state, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Load a checkpoint written by :func:`save_checkpoint`, tensors only (``weights_only=True``)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # the weights-only unpickler fails on foreign bytes with any kind of error
        # torch's own message suggests retrying with weights_only=False: only its unpickler's line is kept
        lines = [
            line.strip()
            for line in str(err).splitlines()
            if line.strip() and not line.startswith(("Weights only load failed", "Check the documentation", "Please file an issue"))
        ]
        reason = lines[0].removeprefix("WeightsUnpickler error:").strip() if lines else type(err).__name__
        if "GLOBAL" in reason or "global" in reason:
            raise CheckpointError(
                f"checkpoint {path} holds objects other than tensors and plain values, refused "
                f"(a checkpoint must never be able to run code): {reason}"
            ) from None
        raise CheckpointError(f"checkpoint {path} is truncated, corrupt or not a formation checkpoint ({reason})") from None
    if not isinstance(state, dict) or "config" not in state or "actor" not in state:
        raise CheckpointError(f"checkpoint {path} is not a formation checkpoint (no actor/config inside)")
    # a key moved since it was saved moves, a switch removed since (at its neutral value) goes, a key added since
    # comes at its paper value
    state["config"] = with_keys_it_lacks(in_current_keys(state["config"]))
    return state


def find_checkpoint(run_or_file: str | Path, prefer: tuple[str, ...] = ("best.pt", "last.pt")) -> Path:
    """A checkpoint file from a file path, or from a run directory (``checkpoints/best.pt`` else ``last.pt``)."""
    path = Path(run_or_file)
    if path.is_file():
        return path
    if not path.exists():
        raise CheckpointError(f"{path} does not exist")
    for name in prefer:
        for candidate in (path / "checkpoints" / name, path / name):
            if candidate.is_file():
                return candidate
    raise CheckpointError(f"no checkpoint ({' or '.join(prefer)}) in {path}/checkpoints")


def run_dir_of(checkpoint: str | Path) -> Path:
    """The run directory a checkpoint belongs to (``<run>/checkpoints/x.pt`` -> ``<run>``)."""
    path = Path(checkpoint)
    return path.parent.parent if path.parent.name == "checkpoints" else path.parent


def _flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    out = {}
    for key, value in d.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def config_mismatches(saved: dict, current: dict, keys: tuple[str, ...], defaults: dict) -> list[str]:
    """``'key: saved -> current'`` for each of ``keys`` (dotted prefixes) whose values differ.

    A key that the checkpoint lacks was added to the schema after it was written: it is compared
    at its schema default (``defaults``, the nested dict of ``formation.cli.store.default_config``), the behaviour
    the checkpoint was trained with (:func:`load_checkpoint` has already filled those whose default is not the
    paper's value, ``formation.config.paper``).
    """
    defaults = _flatten(defaults)
    a, b = _flatten(saved), _flatten(current)
    diffs = []
    for name in sorted(set(a) | set(b)):
        old, new = a.get(name, defaults.get(name)), b.get(name, defaults.get(name))
        if any(name == k or name.startswith(k + ".") for k in keys) and old != new:
            diffs.append(f"{name}: {old!r} in the checkpoint, {new!r} requested")
    return diffs
