"""glibc's malloc keeps large tensors on its heap instead of asking the kernel for each one.

glibc serves an allocation above its mmap threshold (32 MiB at most, however it is set) with a
fresh ``mmap`` and gives it back with ``munmap`` when it is freed, so the kernel zeroes its pages
every time. PyTorch's CPU allocator caches nothing (its CUDA one does), and at 1,000 agents every
operator of every step makes and frees ``(E, N, N)`` tensors of 80 MB: half of a circle-1000
evaluation's CPU time went to the kernel (docs/notes/thousand-agents.md). Written by hand because
no library sets this: ``mallopt`` through ``ctypes``, once, at the start of ``train.py`` and
``evaluate.py``.

Nothing happens where the C library is not glibc, or where the user set any of glibc's
``MALLOC_*_`` variables or a ``glibc.malloc`` tunable (their choice then stands): ``MALLOC_PERTURB_=0``,
glibc's default, runs with glibc's defaults.
"""

from __future__ import annotations

import ctypes
import os

__all__ = ["keep_large_allocations_on_heap"]

# glibc's <malloc.h>
M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_MAX = -1, -2, -4

#: freed memory the heap keeps before it returns its top to the kernel, and what each growth adds
TRIM_THRESHOLD = 1 << 30
TOP_PAD = 256 << 20


def _glibc() -> ctypes.CDLL | None:
    """The process's C library when it is glibc, else None."""
    try:
        libc = ctypes.CDLL(None)
        libc.gnu_get_libc_version  # noqa: B018  (only glibc has it)
        libc.mallopt  # noqa: B018
    except (AttributeError, OSError):
        return None
    return libc


def keep_large_allocations_on_heap() -> bool:
    """No ``mmap`` for large blocks: they come from the heap, which keeps up to 1 GiB of freed memory.

    Returns whether glibc took the settings (False: not glibc, or the user's own malloc settings stand).
    Costs some peak memory (0.2-1.3 GB at 1,000 agents) for no page zeroing on each large tensor.
    """
    if any(name.startswith("MALLOC_") and name.endswith("_") for name in os.environ) or "glibc.malloc" in os.environ.get("GLIBC_TUNABLES", ""):
        return False
    libc = _glibc()
    if libc is None:
        return False
    return all(libc.mallopt(option, value) == 1 for option, value in ((M_MMAP_MAX, 0), (M_TRIM_THRESHOLD, TRIM_THRESHOLD), (M_TOP_PAD, TOP_PAD)))
