"""The entry points' malloc settings: a large tensor comes from glibc's heap, not from a fresh mmap."""

import ctypes
import json
import os
import platform
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="the settings are glibc's")

# in a fresh process: the settings (or not), then the bytes glibc holds in mmapped blocks with a 100 MB tensor alive
PROBE = """
import ctypes, json, sys
from formation.runs.allocator import keep_large_allocations_on_heap

class MallInfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in
                ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]

libc = ctypes.CDLL(None)
libc.mallinfo2.restype = MallInfo2
applied = keep_large_allocations_on_heap()
import torch
before = libc.mallinfo2().hblkhd
tensor = torch.ones(25_000_000)  # 100 MB, above any threshold glibc's mmap can be given
print(json.dumps({"applied": applied, "mmapped": libc.mallinfo2().hblkhd - before, "sum": float(tensor.sum())}))
"""


def probe(env: dict[str, str]) -> dict:
    proc = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture
def clean_env() -> dict[str, str]:
    if not hasattr(ctypes.CDLL(None), "mallinfo2"):
        pytest.skip("glibc < 2.33 has no mallinfo2")
    return {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}


def test_a_large_tensor_comes_from_the_heap(clean_env):
    result = probe(clean_env)
    assert result["applied"] and result["sum"] == 25_000_000
    assert result["mmapped"] < 1 << 20, result


def test_the_users_own_malloc_settings_stand(clean_env):
    """``MALLOC_PERTURB_=0`` is glibc's default: glibc then maps the tensor as it always does."""
    result = probe({**clean_env, "MALLOC_PERTURB_": "0"})
    assert not result["applied"]
    assert result["mmapped"] >= 100_000_000, result
