"""One progress convention for every long command (``run``, ``compare``, ``sweep``, ``worst``,
``paper``, ``linear``; docs/reference.md).

Progress goes to standard error: on by default when it is a terminal (one line rewritten in
place), ``--no-progress`` silences it, ``--progress`` forces it elsewhere (plain lines, at
most one a second), and a final line says when the command is done. :func:`add_arguments`
adds both options, :func:`wanted` reads them, :class:`Printer` prints, :class:`Heartbeat`
keeps a line alive (elapsed seconds, s) for work that reports no progress of its own.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``--progress`` and ``--no-progress`` (mutually exclusive, ``args.progress``:
    True, False or None for "when standard error is a terminal")."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--progress", dest="progress", action="store_const", const=True,
                   default=None, help="report progress on stderr even when it is not a "
                                      "terminal (default: only on a terminal)")
    g.add_argument("--no-progress", dest="progress", action="store_const", const=False,
                   help="no progress on stderr")


def wanted(args, stream=None) -> bool:
    """Whether to show progress: ``args.progress`` if given, else whether ``stream``
    (standard error) is a terminal."""
    choice = getattr(args, "progress", None)
    if choice is not None:
        return bool(choice)
    stream = stream or sys.stderr
    return bool(getattr(stream, "isatty", lambda: False)())


class Printer:
    """Progress lines of one command on ``stream`` (standard error).

    Parameters
    ----------
    label : str
        Printed first on each line (``"hpa run"``).
    stream : file, optional
        Default standard error.
    every : float
        Least time between two plain (non-terminal) lines, s.
    """

    def __init__(self, label: str, stream=None, every: float = 1.0):
        self.label = label
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every = every
        self.start = time.perf_counter()
        self._last = None
        self._open = False
        self._lock = threading.Lock()

    def elapsed(self) -> float:
        """Wall time since the printer was made, s."""
        return time.perf_counter() - self.start

    def update(self, text: str, force: bool = False) -> None:
        """Show ``text`` (rewritten in place on a terminal; a new line elsewhere, at most
        one per ``every`` s unless ``force``)."""
        now = time.perf_counter()
        with self._lock:
            if self.tty:
                print(f"\r{self.label}: {text}\033[K", end="", file=self.stream, flush=True)
                self._open = True
            elif force or self._last is None or now - self._last >= self.every:
                print(f"{self.label}: {text}", file=self.stream, flush=True)
            else:
                return
            self._last = now

    def done(self, text: str) -> None:
        """The final line (always printed, ends the line on a terminal)."""
        with self._lock:
            if self.tty:
                print(f"\r{self.label}: {text}\033[K", file=self.stream, flush=True)
            else:
                print(f"{self.label}: {text}", file=self.stream, flush=True)
            self._open = False

    def close(self) -> None:
        """End a line left open on a terminal (before other output)."""
        with self._lock:
            if self._open:
                print(file=self.stream, flush=True)
                self._open = False


class Heartbeat:
    """``with Heartbeat(printer, "computing"):`` shows the stage and the elapsed seconds
    every ``interval`` s from a background thread, then a final line.

    :meth:`stage` names the current step. The final line says ``done in N s``, or
    ``stopped after N s`` when the block raised.
    """

    def __init__(self, printer: Printer | None, stage: str = "working", interval: float = 1.0):
        self.printer = printer
        self._stage = stage
        self.interval = interval
        self._stop = threading.Event()
        self._thread = None

    def stage(self, text: str) -> None:
        """Name the current step and show it now."""
        self._stage = text
        self._tick(force=True)

    def _tick(self, force: bool = False) -> None:
        if self.printer is not None:
            self.printer.update(f"{self._stage} ({self.printer.elapsed():.0f} s)", force=force)

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            self._tick()

    def __enter__(self) -> "Heartbeat":
        if self.printer is not None:
            self._tick(force=True)
            self._thread = threading.Thread(target=self._run, daemon=True)
            self._thread.start()
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self.printer is not None:
            word = "done in" if exc_type is None else "stopped after"
            self.printer.done(f"{word} {self.printer.elapsed():.1f} s")
        return False
