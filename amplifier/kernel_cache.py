"""numba's disk cache of the compiled kernels, made robust to damaged files.

numba loads a cached kernel by unpickling its index (``*.nbi``) and data (``*.nbc``) files;
a file cut short (a full disk, a killed process, a copy interrupted) makes every later load
raise ``UnpicklingError`` or ``EOFError``, run after run, until someone finds and deletes
the cache folder (:func:`amplifier.compiled.cache_dir`). Here a kernel whose cache entry
cannot be loaded is a cache miss instead: its damaged files are removed, numba compiles it
again and writes a fresh entry. A cache entry that cannot be written (a read-only or full
cache folder) is skipped: the kernel is compiled in memory and the next process compiles it
again. Either way the run goes on, with the same machine code.

:func:`tolerant` gives one of our dispatchers this behaviour (the user's own numba
functions keep numba's).
"""

from __future__ import annotations

import os

_BROKEN: list[str] = []
"""The cache files found damaged (and removed) in this process."""


def _remove(paths) -> None:
    for path in paths:
        try:
            os.unlink(path)
            _BROKEN.append(str(path))
        except OSError:
            pass


def _cache_class():
    """``FunctionCache`` with loads and saves that never fail a run (None when this numba
    has no such class)."""
    try:
        from numba.core.caching import FunctionCache
    except ImportError:
        return None

    class TolerantCache(FunctionCache):
        """A damaged entry is a miss (its files removed); a failed save is skipped."""

        def _entry_files(self) -> list:
            cf = getattr(self, "_cache_file", None)
            index = getattr(cf, "_index_path", None)
            files = [index] if index else []
            try:
                files += [cf._data_path(name) for name in set(cf._load_index().values())]
            except Exception:  # the index itself is damaged: its data files are unknown
                pass
            return files

        def load_overload(self, sig, target_context):
            try:
                return super().load_overload(sig, target_context)
            except Exception:  # UnpicklingError, EOFError, ...: a cut-short file
                _remove(self._entry_files())
                return None

        def save_overload(self, sig, data):
            try:
                super().save_overload(sig, data)
            except Exception:
                _remove(self._entry_files())  # a damaged index breaks every save: anew
                try:
                    super().save_overload(sig, data)
                except Exception:  # a read-only or full cache folder: compiled in memory
                    pass

    return TolerantCache


_CLASS = None


def tolerant(dispatcher):
    """``dispatcher`` (a numba ``@njit(cache=True)`` function) with a cache that never
    fails a run: see the module docstring. Returned unchanged where numba's cache is not
    the class this knows."""
    global _CLASS
    if _CLASS is None:
        _CLASS = _cache_class() or False
    cache = getattr(dispatcher, "_cache", None)
    if _CLASS and cache is not None and type(cache) is _CLASS.__mro__[1]:
        dispatcher._cache = _CLASS(dispatcher.py_func)
    return dispatcher


def broken() -> list[str]:
    """The damaged cache files removed in this process, in order."""
    return list(_BROKEN)
