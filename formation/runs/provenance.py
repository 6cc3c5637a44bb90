"""Where a number comes from: the commit, the command, the CPU, the library versions, the date.

Written beside every evaluation (``metrics.json``'s ``provenance``) and every run (``<run>/provenance.json``), so
that a results table generated from run folders (``experiments/results.py``) carries each number's origin.
"""

from __future__ import annotations

import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

__all__ = ["provenance", "cpu_name", "git_commit", "command_line", "table_header"]

ROOT = Path(__file__).resolve().parents[2]


def git_commit(root: Path = ROOT) -> str:
    """The checkout's commit (``+dirty`` with uncommitted changes to tracked files), or ``unknown`` outside git."""
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short=12", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=root, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit + ("+dirty" if dirty else "")


def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo``; elsewhere what ``platform`` says)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def command_line() -> str:
    """This process's command as a user would type it: ``python -m <module> ...`` or ``python <script> ...``."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    program = ["-m", spec.name] if spec is not None and spec.name != "__main__" else [Path(sys.argv[0]).name]
    return "python " + " ".join(shlex.quote(a) for a in [*program, *sys.argv[1:]])


def table_header(command: str | None = None) -> str:
    """The line that heads a written evidence table (``docs/notes/<note>/*.md``, ``docs/data/*.md``): the command
    that wrote it, the commit and the CPU, so that the table can be rerun after its run folders are gone."""
    return f"Written by `{command or command_line()}` at commit `{git_commit()}` on {cpu_name()}.\n\n"


def provenance(device: str = "cpu") -> dict[str, str]:
    """This process's origin of its numbers, as plain strings."""
    import torch

    try:
        import torchrl

        torchrl_version = torchrl.__version__
    except ImportError:  # pragma: no cover - a dependency
        torchrl_version = "unknown"
    return {
        "commit": git_commit(),
        "command": command_line(),
        "cpu": cpu_name(),
        "device": device,
        "torch": torch.__version__,
        "torchrl": torchrl_version,
        "date": time.strftime("%Y-%m-%d"),
    }
