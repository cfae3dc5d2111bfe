"""Keeping freed memory in processes that run many simulations (sweeps, worst-case searches).

Each simulation allocates a few megabytes of records and columns and frees them at the end.
glibc's ``malloc`` serves blocks that large from fresh ``mmap`` pages, or trims them off the
heap when freed, so every run pays for faulting its pages in again: about 700 page faults
and a fifth of a 10 s variant of the paper task (measured: 11.9 ms a variant against 9.6
with the memory kept). :func:`keep_freed_memory` raises the two thresholds so that freed
blocks stay in the process for the next run. Memory then stays at the peak of one run; it
does not grow with the number of runs. Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
"""``mallopt`` parameters (glibc's ``malloc.h``)."""

TRIM_BYTES = 64 * 1024 * 1024
"""Free memory at the top of the heap kept before it is returned to the system."""

MMAP_BYTES = 32 * 1024 * 1024
"""Blocks up to this size come from the heap, not from fresh ``mmap`` pages (glibc's
largest dynamic threshold). Long runs spill their records to files (:mod:`amplifier.recording`)
well before their arrays get this large."""

_DONE = False


def keep_freed_memory() -> bool:
    """Ask glibc's allocator to keep freed blocks for reuse (once per process).

    Returns whether the settings were applied (False off Linux, without glibc, or when
    ``mallopt`` refuses them).
    """
    global _DONE
    if _DONE:
        return True
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    _DONE = bool(mallopt(M_TRIM_THRESHOLD, TRIM_BYTES)) and bool(mallopt(M_MMAP_THRESHOLD,
                                                                          MMAP_BYTES))
    return _DONE
