"""Bounded-memory recording of long runs, and the passes that read them back.

A run of ``n`` output samples has about 45 columns of ``n`` floats: a 600 s run at 1 kHz
would hold some 200 MB. Short runs (at most :data:`IN_MEMORY_ROWS` samples) are kept in
memory as before. For longer ones the simulation loop writes its samples into memory
maps of unlinked temporary files (:class:`RawRecord`), whose pages are handed back to
the kernel now and then; the run's columns are then derived chunk by chunk into another
unlinked file (:class:`ColumnStore`, column-major: one column is one contiguous region).
The trajectory's ``columns`` are read-only ``numpy.memmap`` views of it
(:class:`StoredColumns`): ``traj.columns[name]`` behaves like any array, and the file
vanishes with the last view (it has no name, so nothing is left behind, not even after
``kill -9``).

Disk space is reserved before a file is mapped or written (:func:`reserve`, which is
``posix_fallocate`` or explicit writes): on a full disk the run fails at once with
:class:`SpillError` (``hpa``: exit 3, one line) instead of dying of SIGBUS when a page of
the map finds no room. Where the platform cannot make a nameless file, the spill files
are named ``.hpa-record-<pid>-*`` / ``.hpa-columns-<pid>-*`` for the instant before they
are unlinked; :func:`remove_stale` deletes any such file whose process is gone, and every
spilled record calls it on its folder.

This module only stores samples and reads them back. The heavy passes read stored
columns block by block with plain file reads rather than through the maps, so they do
not pull the whole file into the process's resident set:

- :func:`read_block` and :func:`blocks`, used by :func:`amplifier.passivity.judge` to
  feed the :class:`~amplifier.passivity.Monitor` chunk by chunk (each storage's ``S``
  and ``margin`` go to the same store, :meth:`ColumnStore.write`) and by
  :func:`amplifier.report.write_csv` to stream ``timeseries.csv``;
- :func:`plot_step` and :func:`thinned`, a thinned copy of a long run for the figures
  (:meth:`amplifier.passivity.Verdict.thinned` thins its verdict alike).
"""

from __future__ import annotations

import dataclasses
import errno
import math
import mmap
import os
import re
import tempfile
import threading
import time
import weakref
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from amplifier.output import alive
from amplifier.trajectory import Trajectory

IN_MEMORY_ROWS = 20_000
"""Runs with at most this many output samples are recorded in memory (about 7 MB)."""

CHUNK_ROWS = 8192
"""Rows per chunk of a spilled recording, and per block of the read-back passes."""

RELEASE_PERIOD = 0.05
"""Seconds between two releases of a spilled record's written pages."""

PLOT_POINTS = 20_000
"""Figures of longer runs are drawn from about this many evenly spaced samples."""

_ITEM = 8  # float64

SPILL_PREFIXES = (".hpa-record-", ".hpa-columns-")
"""Name prefixes of spill files; the creating process's id follows, then ``-``."""

STALE_AGE = 60.0
"""Seconds since its last change before a dead process's spill file is removed (a file of
a live process in another PID namespace, in the instant before it is unlinked, is young)."""

_STALE = re.compile(r"^\.hpa-(?:record|columns)-(\d+)-")


class SpillError(OSError):
    """A spilled recording found no room (or no folder) for its files.

    ``str()`` is the one line ``hpa`` prints, e.g. ``cannot record the simulation: no
    space left on device (TMPDIR=/tmp)``.
    """

    def __str__(self) -> str:
        reason = (self.strerror or "cannot write").lower()
        return f"cannot record the simulation: {reason} (TMPDIR={self.filename})"


def spill_dir(directory: str | Path | None = None) -> str:
    """The folder spill files go to: ``directory``, else ``$TMPDIR`` (``tempfile``'s)."""
    return str(directory) if directory is not None else tempfile.gettempdir()


def _spill_error(exc: OSError, directory) -> SpillError:
    return SpillError(exc.errno or errno.EIO, exc.strerror or str(exc), spill_dir(directory))


def spill_file(prefix: str, directory: str | Path | None = None):
    """A nameless (or at once unlinked) binary temporary file for spilling, unbuffered.

    Raises
    ------
    SpillError
        If the folder does not take it.
    """
    try:
        return tempfile.TemporaryFile(dir=directory, prefix=f"{prefix}{os.getpid()}-",
                                      buffering=0)
    except OSError as exc:
        raise _spill_error(exc, directory) from exc


def reserve(f, size: int, directory: str | Path | None = None) -> None:
    """Make ``f`` ``size`` bytes long with every block allocated, so that later writes,
    also through a memory map, cannot meet a full disk.

    ``os.posix_fallocate`` where there is one (glibc falls back to writing where the file
    system cannot allocate), else explicit writes of zeros past the current end.

    Raises
    ------
    SpillError
        ENOSPC (or any other error) while allocating; the file is left as it was.
    """
    size = int(size)
    current = None
    try:
        current = os.fstat(f.fileno()).st_size
        if size <= current:
            return
        fallocate = getattr(os, "posix_fallocate", None)
        if fallocate is not None:
            try:
                fallocate(f.fileno(), current, size - current)
                return
            except OSError as exc:
                if exc.errno not in (errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
                    raise
        zeros = bytes(min(size - current, 1 << 20))
        at = current
        while at < size:
            _write_all(f, at, memoryview(zeros)[:min(len(zeros), size - at)])
            at += min(len(zeros), size - at)
    except OSError as exc:
        if current is not None:
            try:
                f.truncate(current)
            except OSError:
                pass
        raise _spill_error(exc, directory) from exc


def remove_stale(directory: str | Path | None = None) -> list[str]:
    """Delete the spill files in ``directory`` (default ``$TMPDIR``) left by processes
    that are gone (``.hpa-record-<pid>-*``, ``.hpa-columns-<pid>-*``, docs/reference.md: the
    temporaries of a killed run are removed by the next run that meets them).

    Returns the names removed; files of live processes, files changed in the last
    :data:`STALE_AGE` s and files this user cannot remove stay.
    """
    folder = spill_dir(directory)
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        m = _STALE.match(entry.name)
        if m is None or alive(int(m.group(1))):
            continue
        try:
            if (entry.is_file(follow_symlinks=False)
                    and now - entry.stat(follow_symlinks=False).st_mtime > STALE_AGE):
                os.unlink(entry.path)
                removed.append(entry.name)
        except OSError:
            pass
    return removed


class ColumnStore:
    """Equal-length float64 columns in an unlinked temporary file, column-major.

    Column ``j`` occupies bytes ``[j capacity 8, (j + 1) capacity 8)``; columns can be
    added at any time. The file has no name (``tempfile.TemporaryFile``): the space is
    given back when the store and every view of it are gone.

    Parameters
    ----------
    capacity : int
        Rows each column can hold.
    directory : str or Path, optional
        Where the file lives (``tempfile``'s default, ``$TMPDIR``, if None).
    """

    def __init__(self, capacity: int, directory: str | Path | None = None):
        self.capacity = int(capacity)
        self._directory = directory
        self._file = spill_file(SPILL_PREFIXES[1], directory)
        self._slots: dict[str, int] = {}

    @property
    def names(self) -> list[str]:
        """The columns, in the order they were added."""
        return list(self._slots)

    def _offset(self, name: str, row: int) -> int:
        return (self._slots[name] * self.capacity + row) * _ITEM

    def add(self, name: str) -> None:
        """Reserve a column and its disk space (no-op if it exists); :class:`SpillError`
        if the disk has no room for it."""
        if name not in self._slots:
            reserve(self._file, (len(self._slots) + 1) * self.capacity * _ITEM, self._directory)
            self._slots[name] = len(self._slots)

    def write(self, name: str, start: int, values: np.ndarray) -> None:
        """Write ``values`` into column ``name`` from row ``start`` on (adds the column)."""
        self.add(name)
        data = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
        if start < 0 or start + data.size > self.capacity:
            raise IndexError(f"rows {start}..{start + data.size} outside the store "
                             f"({self.capacity} rows)")
        try:
            _write_all(self._file, self._offset(name, start), memoryview(data).cast("B"))
        except OSError as exc:
            raise _spill_error(exc, self._directory) from exc

    def read(self, name: str, start: int, stop: int) -> np.ndarray:
        """Rows ``[start, stop)`` of column ``name`` as a fresh array (no mapping)."""
        count = max(0, stop - start)
        out = np.empty(count, dtype=np.float64)
        _read_all(self._file, self._offset(name, start), memoryview(out).cast("B"))
        return out

    def view(self, name: str, n: int) -> np.memmap:
        """The first ``n`` rows of column ``name`` as a read-only memory map.

        The map carries its origin, so :func:`read_block` can read it without mapping.
        """
        if n == 0:
            return np.empty(0)
        arr = np.memmap(self._file, dtype=np.float64, mode="r",
                        offset=self._offset(name, 0), shape=(n,))
        arr._hpa_source = (self, name)
        return arr


class StoredColumns(dict):
    """``name -> memmap`` of a spilled recording; ``store`` is the :class:`ColumnStore`.

    Pickled (e.g. back from a worker process of ``hpa compare``) it becomes a plain dict
    of in-memory arrays: the store's file cannot travel.
    """

    store: ColumnStore | None = None

    def __reduce__(self):
        return dict, ({name: np.array(values) for name, values in self.items()},)


def stored(columns: Mapping) -> ColumnStore | None:
    """The store behind ``columns`` (a trajectory's), or None for in-memory columns."""
    return getattr(columns, "store", None)


def read_block(arr, start: int, stop: int) -> np.ndarray:
    """Rows ``[start, stop)`` of a 1-D column, read from its store where it has one."""
    source = getattr(arr, "_hpa_source", None)
    if source is not None:
        store, name = source
        return store.read(name, start, min(stop, len(arr)))
    return np.asarray(arr[start:stop], dtype=float)


def blocks(n: int, rows: int = CHUNK_ROWS):
    """``(start, stop)`` of consecutive blocks covering ``range(n)``."""
    for start in range(0, n, rows):
        yield start, min(n, start + rows)


# ---------------------------------------------------------------- recording


class RawRecord:
    """The per-sample arrays a simulation loop fills, in memory or in unlinked files.

    ``arrays[name]`` has ``capacity`` rows of ``widths[name]`` values (1-D for width 1);
    the loop (Python, or compiled: a memory map is an ordinary array to numba) writes row
    ``k`` of each and moves on. Runs longer than ``in_memory_rows`` samples get writable
    memory maps of temporary files instead of arrays; :meth:`release` (called now and then
    by the loop through :meth:`ticker`) drops the pages already written from the process,
    so the resident set stays bounded, and :meth:`columns` derives the run's columns chunk
    by chunk into a :class:`ColumnStore`.

    ``arrays["t"]`` starts as NaN, so :meth:`recorded` can tell how far a loop got even
    when it was interrupted without returning its count.
    """

    def __init__(self, capacity: int, widths: Mapping[str, int], directory=None,
                 in_memory_rows: int | None = None):
        in_memory_rows = IN_MEMORY_ROWS if in_memory_rows is None else in_memory_rows
        self.capacity = int(capacity)
        self.spilled = self.capacity > in_memory_rows
        self._directory = directory
        self._files: dict[str, object] = {}
        self._releaser: threading.Thread | None = None
        self._stop: threading.Event | None = None
        self.arrays: dict[str, np.ndarray] = {}
        if self.spilled:
            remove_stale(directory)
        try:
            for name, w in widths.items():
                shape = (self.capacity,) if w == 1 else (self.capacity, w)
                if not self.spilled:
                    self.arrays[name] = (np.full(shape, np.nan) if name == "t"
                                         else np.empty(shape))
                    continue
                f = spill_file(SPILL_PREFIXES[0], directory)
                self._files[name] = f
                # every block on disk before the map exists: a full disk is an OSError
                # here, never a SIGBUS when the loop writes a page that finds no room
                reserve(f, max(1, self.capacity * w) * _ITEM, directory)
                if name == "t":
                    nan = np.full(min(self.capacity, CHUNK_ROWS), np.nan).tobytes()
                    for a, b in blocks(self.capacity):
                        _write_all(f, a * _ITEM, memoryview(nan)[:(b - a) * _ITEM])
                self.arrays[name] = np.memmap(f, dtype=np.float64, mode="r+", shape=shape)
        except SpillError:
            self.close()
            raise
        except OSError as exc:
            self.close()
            raise _spill_error(exc, directory) from exc

    def release(self) -> None:
        """Give the pages of the maps back to the kernel (the data stays in the files)."""
        advice = getattr(mmap, "MADV_DONTNEED", None)
        if not self.spilled or advice is None:
            return
        for arr in list(self.arrays.values()):
            m = getattr(arr, "_mmap", None)
            if m is not None:
                try:
                    m.madvise(advice)
                except (OSError, ValueError):
                    pass

    def ticker(self, progress):
        """``progress`` wrapped so that each call also :meth:`release` s (None stays None
        for in-memory recordings).

        A spilled record also starts a thread that releases every
        :data:`RELEASE_PERIOD` s until :meth:`close`: a compiled loop (which drops the
        GIL) may write much more between two progress calls than is worth keeping
        resident.
        """
        if not self.spilled:
            return progress
        if self._releaser is None:
            # the event first and the thread published only once started: an interrupt
            # (SIGINT, SIGTERM) between any two of these lines leaves close() either no
            # thread or a started one to join, and the event that stops an unpublished one
            if self._stop is None:
                self._stop = threading.Event()
            releaser = threading.Thread(target=_release_loop,
                                        args=(weakref.ref(self), self._stop),
                                        daemon=True, name="hpa-record-release")
            releaser.start()
            self._releaser = releaser

        def tick(t: float) -> None:
            self.release()
            if progress is not None:
                progress(t)

        return tick


    def read(self, name: str, start: int, stop: int) -> np.ndarray:
        """Rows ``[start, stop)`` of ``arrays[name]``, read from the file when spilled."""
        arr = self.arrays[name]
        if not self.spilled:
            return arr[start:stop]
        row = int(np.prod(arr.shape[1:], dtype=np.int64))
        out = np.empty((max(0, stop - start),) + arr.shape[1:])
        _read_all(self._files[name], start * row * _ITEM, memoryview(out).cast("B"))
        return out

    def recorded(self) -> int:
        """Rows whose time was written (the loop writes the time first)."""
        for a, b in blocks(self.capacity):
            t = self.read("t", a, b)
            bad = np.isnan(t)
            if np.any(bad):
                return a + int(np.argmax(bad))
        return self.capacity

    def columns(self, n: int, derive: Callable[..., Mapping[str, np.ndarray]]) -> dict:
        """The columns of the first ``n`` rows: ``derive(**{field: rows})``, which must be
        elementwise in the rows; a :class:`StoredColumns` for a spilled record."""
        if not self.spilled or n == 0:
            return dict(derive(**{name: arr[:n] for name, arr in self.arrays.items()}))
        store = ColumnStore(n, self._directory)
        for a, b in blocks(n):
            for name, values in derive(**{f: self.read(f, a, b) for f in self.arrays}).items():
                store.write(name, a, values)
        out = StoredColumns((name, store.view(name, n)) for name in store.names)
        out.store = store
        return out

    def close(self) -> None:
        """Drop the maps and the files of a spilled record (stopping the releasing thread)."""
        if self._stop is not None:
            self._stop.set()
        if self._releaser is not None:
            self._releaser.join()
            self._releaser = None
        if self.spilled:
            self.release()
            self.arrays.clear()
            for f in self._files.values():
                f.close()
            self._files.clear()


def _release_loop(ref, stop: threading.Event) -> None:
    """The releasing thread: ends on :meth:`RawRecord.close`, or once the record is gone
    (a simulation that died of an exception never closes it)."""
    while not stop.wait(RELEASE_PERIOD):
        record = ref()
        if record is None:
            return
        record.release()
        del record


def _write_all(f, offset: int, view: memoryview) -> None:
    f.seek(offset)
    while view:
        view = view[f.write(view):]


def _read_all(f, offset: int, view: memoryview) -> None:
    f.seek(offset)
    while view:
        done = f.readinto(view)
        if not done:
            raise OSError("short read from a temporary record file")
        view = view[done:]


# ---------------------------------------------------------------- figures


def every(arr, step: int, n: int) -> np.ndarray:
    """Samples ``0, step, 2 step, ...`` and the last one, read block by block."""
    parts = []
    for a, b in blocks(n, max(CHUNK_ROWS, step)):
        first = -a % step
        block = read_block(arr, a, b)
        parts.append(block[first::step])
    out = np.concatenate(parts) if parts else np.empty(0)
    if n and (n - 1) % step:
        out = np.append(out, read_block(arr, n - 1, n))
    return out


def plot_step(n: int, points: int = PLOT_POINTS) -> int:
    """Every how many samples a run of ``n`` is drawn with about ``points`` of them (1: all)."""
    return 1 if n <= points else int(math.ceil(n / points))


def thinned(traj: Trajectory, step: int) -> Trajectory:
    """A copy of ``traj`` with every ``step``-th sample of its columns and the last one
    (:func:`every`), for figures; ``traj`` itself for ``step`` 1."""
    if step == 1:
        return traj
    n = traj.n
    return dataclasses.replace(traj, columns={name: every(values, step, n)
                                              for name, values in traj.columns.items()})
