"""The C heap's settings for a process that solves DP plans again and again.

One look-ahead plan (900 samples, 151 SoC nodes, 61 torques) allocates ~3.6 MB of arrays and
frees them before the next plan: the candidate and static tables (~440 kB each), the cost-to-go
table (~1.1 MB). With glibc's default settings those blocks are mapped fresh from the kernel
(above the mmap threshold) or the heap top they freed is returned to the kernel (above the trim
threshold), so every plan touches ~930 new pages, each a page fault on first write (measured on
a virtual machine: ~4.6 ms of a ~32 ms plan, as much as the whole forward pass, the static table
and the candidate construction together). :func:`keep_freed_blocks` raises both thresholds once
per process, so that freed blocks up to :data:`MMAP_THRESHOLD` are reused by the next plan:
the process keeps up to :data:`TRIM_THRESHOLD` of freed memory instead of returning it.
Arithmetic is untouched (the same numbers in reused memory). Only glibc has these settings
(``mallopt``); elsewhere this does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

M_TRIM_THRESHOLD = -1  # glibc malloc.h
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 8 * 1024 * 1024  # bytes: blocks up to this size come from the heap
TRIM_THRESHOLD = 32 * 1024 * 1024  # bytes: free heap top kept before returning it

_done: list[bool] = []


def keep_freed_blocks() -> bool:
    """Raise glibc's mmap and trim thresholds (module docstring), once per process; whether
    they are set (False where the C library is not glibc)."""
    if _done:
        return _done[0]
    ok = False
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
            mallopt = libc.mallopt
        except (OSError, AttributeError):  # not glibc (no mallopt)
            mallopt = None
        if mallopt is not None:
            mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
            mallopt.restype = ctypes.c_int
            ok = bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
                mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD)
            )
    _done.append(ok)
    return ok


__all__ = ["MMAP_THRESHOLD", "TRIM_THRESHOLD", "keep_freed_blocks"]
