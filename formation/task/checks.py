"""The one helper every component of the task checks its parameters with."""

from __future__ import annotations

from formation.config import ConfigError

__all__ = ["require"]


def require(*checks: tuple[bool, str]) -> None:
    """Raise ``ConfigError`` with the message of the first ``(ok, message)`` that is not ok."""
    for ok, message in checks:
        if not ok:
            raise ConfigError(message)
