"""How a training process holds its memory: torch's large tensors on transparent huge pages, and glibc's freed
blocks kept for reuse instead of handed back to the kernel.

Why: an update streams the ensemble's activations, weights and Adam states through the cache every step; with
4 KiB pages its working set misses the TLB, and every large tensor torch frees goes back to the kernel (glibc
serves blocks over its mmap threshold by ``mmap``), so the next one of the same size is page-faulted and zeroed
afresh. The price: the process keeps its peak footprint until it exits, which a training run reaches in its first
update anyway. The ``marl-mec`` process calls it; the workers it spawns inherit it through the environment. (Its
measurements are on the documentation's performance page.)

``hold_memory`` sets, unless the environment sets them already (so a user can opt out with
``THP_MEM_ALLOC_ENABLE=0`` or their own ``MALLOC_*`` values):

- ``THP_MEM_ALLOC_ENABLE=1``: torch's CPU allocator advises huge pages for tensors of 2 MiB and more. torch reads it
  at its first large allocation, so call ``hold_memory`` before building learners and buffers;
- ``MALLOC_MMAP_MAX_=0`` and ``MALLOC_TRIM_THRESHOLD_``: glibc never maps blocks of their own and never trims its
  heap; read by glibc when a process starts (so worker processes started afterwards inherit them) and applied to
  this process through ``mallopt``.

On a libc without ``mallopt`` (macOS, musl) only the torch setting applies.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

# glibc's mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_MAX = -1, -4
_NEVER_TRIM = 2**31 - 1  # mallopt takes an int: 2 GiB of free heap top before trimming, i.e. never in practice

DEFAULTS = {"THP_MEM_ALLOC_ENABLE": "1", "MALLOC_MMAP_MAX_": "0", "MALLOC_TRIM_THRESHOLD_": str(_NEVER_TRIM)}


def hold_memory() -> dict[str, str]:
    """Apply the settings above to this process and its future children; returns the values in force."""
    for key, value in DEFAULTS.items():
        os.environ.setdefault(key, value)
    _mallopt(_M_MMAP_MAX, os.environ["MALLOC_MMAP_MAX_"])
    _mallopt(_M_TRIM_THRESHOLD, os.environ["MALLOC_TRIM_THRESHOLD_"])
    return {key: os.environ[key] for key in DEFAULTS}


def _mallopt(param: int, value: str) -> bool:
    """glibc's ``mallopt(param, value)``; False where the C library has none or the value is not an int."""
    try:
        number = int(value)
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None)
        return bool(libc.mallopt(param, number))
    except (ValueError, OSError, AttributeError):
        return False
