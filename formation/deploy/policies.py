"""Trained policies that ship with the code, under ``policies/<name>/``: no training, no download.

Each folder holds ``policy.pt`` (the deployed actor's weights and the config it was trained with, written by
:func:`ship`: tensors and plain values only, loaded with ``weights_only=True``), its ONNX export ``actor.onnx``,
the model card ``card.md`` and the card's numbers ``card.json`` (what ``tests/test_policies.py`` holds it to).

    python evaluate.py policy=generalist formation=circle formation.n_agents=30      # evaluate a shipped policy
    python -m formation.deploy.policies <run>/checkpoints/last.pt --name generalist        # ship a run's final policy
"""

from __future__ import annotations

import argparse
import os
import re
from pathlib import Path
from typing import Any

from formation.runs.checkpoint import CheckpointError, find_checkpoint, load_checkpoint, save_checkpoint

__all__ = ["POLICIES", "policies_root", "shipped_names", "check_policy_name", "load_shipped", "team_config", "ship", "BUILT_IN_POLICIES"]

POLICIES = Path(__file__).resolve().parents[2] / "policies"


def policies_root() -> Path:
    """``policies/`` of the repository, or the folder ``FORMATION_POLICIES`` names (a test's own)."""
    return Path(os.environ.get("FORMATION_POLICIES", POLICIES))


#: what ``eval.policy`` names besides a shipped policy
BUILT_IN_POLICIES = ("rl", "classical", "random")


_PLAIN_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


def _is_plain(name: str) -> bool:
    return bool(_PLAIN_NAME.fullmatch(name)) and ".." not in name


def check_policy_name(name: str) -> str:
    """``name`` if it is a plain folder name (letters, digits, ``_.-``; no path, no leading dot), else ``ValueError``."""
    if not _is_plain(name):
        raise ValueError(f"policy name {name!r}: a plain folder name under policies/ (letters, digits, '_', '.', '-'), not a path")
    return name


def shipped_names(root: Path | None = None) -> list[str]:
    """The names of the shipped policies: the folders of ``policies/`` with a ``policy.pt``."""
    root = root or policies_root()
    return sorted(p.parent.name for p in root.glob("*/policy.pt")) if root.is_dir() else []


def load_shipped(name: str, root: Path | None = None) -> dict[str, Any]:
    """``{"actor", "config", "source"}`` of the shipped policy ``name``; ``CheckpointError`` naming the known ones."""
    root = root or policies_root()
    path = root / name / "policy.pt"
    if not _is_plain(name) or not path.is_file():
        known = ", ".join(shipped_names(root)) or "none"
        raise CheckpointError(
            f"eval.policy = {name!r}; known: {', '.join(BUILT_IN_POLICIES)} and the shipped policies (policies/<name>/policy.pt): {known}"
        )
    return load_checkpoint(path)


def team_config(config: dict[str, Any], shape: str, n_agents: int | None, **formation: Any):
    """The typed ``Config`` of a policy's saved ``config`` flying another team: ``shape`` with ``n_agents`` agents
    (``formation`` sets the shape's other keys, e.g. ``points`` of ``shape="custom"``), with the time limit taken
    from that team (``env.max_steps = null``), as ``evaluate.py policy=<name> formation=<shape>`` does."""
    import copy

    from formation.cli.entry import load_config

    config = copy.deepcopy(config)
    config["formation"].update({"name": shape, "n_agents": n_agents, "shapes": [], **formation})
    config["env"]["max_steps"] = None
    return load_config(config)


def ship(checkpoint: str | Path, name: str, root: Path | None = None) -> dict[str, Path]:
    """Write ``policies/<name>/policy.pt`` (the checkpoint's deployed actor and config, nothing to resume with)
    and its ONNX export beside it; returns the files written."""
    from formation.deploy.export import export_actor

    check_policy_name(name)  # before anything is read or written
    path = find_checkpoint(checkpoint, prefer=("last.pt",))
    state = load_checkpoint(path)
    if "member" not in state and state["config"].get("run", {}).get("seeds", 1) > 1:
        raise CheckpointError(f"{path} holds stacked seeds: ship one member's (seed_<k>/checkpoints/last.pt)")
    folder = (root or policies_root()) / name
    small = {
        "actor": state["actor"],
        "config": state["config"],
        "source": {"checkpoint": str(path), "frames": state["counters"]["frames"], "minutes": state["counters"]["minutes"]},
    }
    written = {"policy": save_checkpoint(small, folder / "policy.pt")}
    exported = export_actor(folder / "policy.pt", folder)
    exported.pop("pt2").unlink()  # the ONNX file is what a robot loads; the .pt2 would double the folder's size
    written.update(exported)
    return written


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m formation.deploy.policies", description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", help="a run's last.pt (or the run: its last.pt)")
    parser.add_argument("--name", required=True, help="the folder under policies/")
    args = parser.parse_args(argv)
    try:
        for kind, file in ship(args.checkpoint, args.name).items():
            print(f"{kind}: {file}")
    except (CheckpointError, ValueError) as err:
        raise SystemExit(f"error: {err}") from None


if __name__ == "__main__":
    main()
