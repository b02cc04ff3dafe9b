"""Keep freed memory in the process, so that loops of large temporaries stop page-faulting.

glibc's ``malloc`` serves every block above its mmap threshold (128 KiB at first) with fresh
pages from the kernel and hands them back on ``free``; the next allocation of the same size
faults every page in again. Evaluations that predict with a GP, step torch policies or build
per-step arrays do that hundreds of thousands of times: measured on one robust-evaluation
task, 3.1 million minor page faults and 4.2 s of system time beside 7.5 s of user time.
Raising the mmap and trim thresholds lets freed blocks be reused: 0.1 million faults and
0.5 s. Elsewhere than glibc this is a no-op.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools

__all__ = ["MMAP_THRESHOLD", "reuse_freed_memory"]

# glibc's upper limit for M_MMAP_THRESHOLD on 64-bit systems (blocks above it are still mmapped)
MMAP_THRESHOLD = 32 * 1024 * 1024
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


@functools.cache
def reuse_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds for this process (once); False where the C
    library has no ``mallopt`` or refuses the values."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        mallopt(_M_TRIM_THRESHOLD, 2 * MMAP_THRESHOLD)
    )
