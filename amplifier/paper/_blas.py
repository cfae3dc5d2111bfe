"""Run small dense linear algebra on one BLAS thread.

SLSQP on the Theorem-1 problems factorises matrices of about 100 x 100 thousands of
times. With OpenBLAS threads on a busy machine (other processes on every core) each call
waits for its threads and the solve becomes 10-50 times slower (measured: 40 s instead of
1 s). :func:`single_thread` lowers the thread count of every OpenBLAS loaded in the process
for the duration of a ``with`` block and restores it after; where the library or its
symbols cannot be found it does nothing (Linux only; ``threadpoolctl`` is not a
dependency).
"""

from __future__ import annotations

import contextlib
import ctypes

_NAMES = [("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
          ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
          ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
          ("openblas_get_num_threads", "openblas_set_num_threads")]


def _libraries() -> list[tuple]:
    """``(get, set)`` function pairs of the OpenBLAS libraries loaded in this process."""
    paths = set()
    try:
        with open("/proc/self/maps", encoding="utf-8") as f:
            for line in f:
                part = line.split()
                if len(part) >= 6 and "openblas" in part[-1].lower():
                    paths.add(part[-1])
    except OSError:
        return []
    found = []
    for path in sorted(paths):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get_name, set_name in _NAMES:
            get = getattr(lib, get_name, None)
            put = getattr(lib, set_name, None)
            if get is not None and put is not None:
                get.restype = ctypes.c_int
                put.argtypes = [ctypes.c_int]
                found.append((get, put))
                break
    return found


@contextlib.contextmanager
def single_thread():
    """Context manager: one OpenBLAS thread inside, the previous count restored after."""
    libs = _libraries()
    saved = []
    for get, put in libs:
        try:
            saved.append((put, int(get())))
            put(1)
        except Exception:  # pragma: no cover - a foreign library: leave it alone
            continue
    try:
        yield
    finally:
        for put, n in saved:
            try:
                put(n)
            except Exception:  # pragma: no cover
                pass
