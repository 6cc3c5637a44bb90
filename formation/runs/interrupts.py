"""What SIGINT / SIGTERM do before the training loop takes them over: stop at once, in one line.

Imported first by the entry points (it imports nothing heavy), so that a Ctrl-C while torch and
Hydra load, or while a run is being built, ends with one line and exit status 128 + the signal
(130 / 143) instead of a KeyboardInterrupt traceback. ``formation.training.trainer.Trainer.train`` installs
its own handlers (finish the batch, write ``last.pt``) for the loop.
"""

from __future__ import annotations

import os
import signal
import sys

__all__ = ["stop_at_once_on_signals"]


def stop_at_once_on_signals(what: str) -> None:
    """From now on, SIGINT / SIGTERM print ``<SIGNAL> <what>`` to stderr and exit 128 + the signal."""

    def stop(signum, frame):
        print(f"{signal.Signals(signum).name} {what}", file=sys.stderr)
        os._exit(128 + signum)  # no traceback, no cleanup that could half-write a file

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, stop)
