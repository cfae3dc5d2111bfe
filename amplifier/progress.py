"""One progress display for every long command (``run``, ``compare``, ``sweep``, ``worst``,
``paper``, ``linear``; docs/reference.md, "Progress").

Progress goes to standard error: on by default when it is a terminal (one line rewritten in
place, at most every :data:`TERMINAL_INTERVAL` s), ``--no-progress`` silences it,
``--progress`` forces it elsewhere (plain lines: one when the work starts, one at the first
step, then at most one every :data:`LINE_INTERVAL` s), and a final line always says when
the command is done. :func:`add_arguments` adds both options, :func:`wanted` reads them.

:class:`Progress` counts units of work that say what they are (``runs``, ``s simulated``,
``controllers``) out of a total, with the rate measured over the last
:data:`RATE_WINDOW` s of work (at least :data:`RATE_MIN_SPAN` s of it; before that the rate
and the time left are ``?``, so a burst of first results never gives a wild estimate), a
note (the worst margin so far, each controller's share) and a final line.
:class:`Heartbeat` keeps a line alive for work that reports no counts of its own.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from collections import deque

LINE_INTERVAL = 5.0
"""Least time between two plain progress lines off a terminal, s."""

TERMINAL_INTERVAL = 0.2
"""Least time between two rewrites of the line on a terminal, s."""

RATE_WINDOW = 30.0
"""The rate is measured over the work of the last this many seconds, s."""

RATE_MIN_SPAN = 2.0
"""No rate (nor time left) is shown before this much time of work, s."""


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
    return _is_terminal(stream or sys.stderr)


def _is_terminal(stream) -> bool:
    return bool(getattr(stream, "isatty", lambda: False)())


def duration_text(seconds: float) -> str:
    """``H:MM:SS`` or ``M:SS`` of a duration in s (``?`` when not finite)."""
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(max(0.0, seconds)))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def _count_text(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else f"{value:.4g}"


class Progress:
    """The progress of one command on ``stream`` (standard error).

    Parameters
    ----------
    label : str
        Printed first on each line (``"sweep"``).
    total : float, optional
        The units of work in all (None: unknown, only the count and the time are shown).
    unit : str
        What a unit is, plural (``"runs"``, ``"s simulated"``, ``"controllers"``).
    done_before : float
        Units already done before this command (``--resume``): counted, not in the rate.
    stream : file, optional
        Default standard error.
    """

    def __init__(self, label: str, total: float | None = None, unit: str = "runs", *,
                 done_before: float = 0.0, stream=None):
        self.label, self.total, self.unit = label, total, unit
        self.stream = stream or sys.stderr
        self.tty = _is_terminal(self.stream)
        self.count = float(done_before)
        self.start = time.perf_counter()
        self._samples: deque = deque([(self.start, self.count)])  # (time s, count) of work
        self._last_shown: float | None = None
        self._updates = 0
        self._note = ""
        self._stage = ""
        self._open = False
        self._lock = threading.Lock()

    # ------------------------------------------------------------ numbers

    def elapsed(self) -> float:
        """Wall time since the progress began, s."""
        return time.perf_counter() - self.start

    def rate(self) -> float | None:
        """Units per second over the last :data:`RATE_WINDOW` s of work, or None before
        :data:`RATE_MIN_SPAN` s of it."""
        now = time.perf_counter()
        t0, c0 = self._samples[0]
        for t, c in self._samples:  # the oldest sample inside the window
            if now - t <= RATE_WINDOW:
                t0, c0 = t, c
                break
        span = now - t0
        if span < RATE_MIN_SPAN or now - self.start < RATE_MIN_SPAN:
            return None
        return (self.count - c0) / span

    def text(self) -> str:
        """The progress line without its label."""
        parts = []
        if self._stage:
            parts.append(self._stage)
        if self.total is not None or self._updates:
            head = f"{_count_text(self.count)}"
            if self.total is not None:
                pct = 100.0 * self.count / self.total if self.total else 100.0
                head += f"/{_count_text(self.total)} {self.unit} ({pct:.0f}%)"
            else:
                head += f" {self.unit}"
            parts.append(head)
            rate = self.rate()
            if rate is None:
                parts.append(f"? {self.unit}/s")
            else:
                parts.append(f"{rate:.3g} {self.unit}/s")
            if self.total is not None:
                left = (self.total - self.count) / rate if rate else math.inf
                parts.append(f"ETA {duration_text(left)}")
        parts.append(f"{duration_text(self.elapsed())} elapsed")
        text = ", ".join(parts)
        return f"{text}; {self._note}" if self._note else text

    # ------------------------------------------------------------ changes

    def update(self, n: float = 1.0) -> None:
        """``n`` more units done."""
        self.set(self.count + n)

    def set(self, value: float) -> None:
        """The units done so far (simulated time, say)."""
        now = time.perf_counter()
        with self._lock:
            self.count = float(value)
            self._updates += 1
            if now - self._samples[-1][0] >= 0.5:  # a sample every half second of work
                self._samples.append((now, self.count))
                while len(self._samples) > 2 and now - self._samples[1][0] > RATE_WINDOW:
                    self._samples.popleft()
        self.show(force=self._updates == 1)  # the first step is shown at once

    def note(self, text: str) -> None:
        """Text shown after the numbers (the worst margin so far, each task's share)."""
        self._note = text

    def stage(self, text: str) -> None:
        """Name the current step (shown first) and show it now."""
        self._stage = text
        self.show(force=True)

    def show(self, force: bool = False) -> None:
        """Print the line now if it is due (or ``force``): rewritten in place on a terminal,
        a new line elsewhere."""
        now = time.perf_counter()
        interval = TERMINAL_INTERVAL if self.tty else LINE_INTERVAL
        with self._lock:
            if not force and self._last_shown is not None and now - self._last_shown < interval:
                return
            self._last_shown = now
            line = f"{self.label}: {self.text()}"
            if self.tty:
                print(f"\r{line}\033[K", end="", file=self.stream, flush=True)
                self._open = True
            else:
                print(line, file=self.stream, flush=True)

    def announce(self, text: str) -> None:
        """Print ``label: text`` now, once (what the work is, before its first step)."""
        with self._lock:
            self._last_shown = time.perf_counter()
            prefix, end = ("\r", "\033[K") if self.tty else ("", "")
            print(f"{prefix}{self.label}: {text}{end}", end="" if self.tty else "\n",
                  file=self.stream, flush=True)
            self._open = self.tty

    def finish(self, what: str = "done") -> None:
        """The final line of counted work: ``N/TOTAL unit (P%) done in S s; note``."""
        head = _count_text(self.count)
        if self.total is not None:
            pct = 100.0 * self.count / self.total if self.total else 100.0
            head += f"/{_count_text(self.total)} {self.unit} ({pct:.0f}%)"
        else:
            head += f" {self.unit}"
        note = f"; {self._note}" if self._note else ""
        self.done(f"{head} {what} in {self.elapsed():.1f} s{note}")

    def done(self, text: str) -> None:
        """The final line (always printed; ends the line on a terminal)."""
        with self._lock:
            prefix = "\r" if self.tty else ""
            end = "\033[K" if self.tty else ""
            print(f"{prefix}{self.label}: {text}{end}", file=self.stream, flush=True)
            self._open = False

    def close(self) -> None:
        """End a line left open on a terminal (before other output)."""
        with self._lock:
            if self._open:
                print(file=self.stream, flush=True)
                self._open = False


class Ticker:
    """``with Ticker(progress, refresh):`` calls ``refresh()`` (which may set a note) and
    shows the line every ``interval`` s from a background thread, for work whose counts
    arrive rarely (a comparison's controllers, each simulating for a while)."""

    def __init__(self, progress: Progress | None, refresh=lambda: None,
                 interval: float | None = None):
        self.progress, self.refresh = progress, refresh
        self.interval = interval if interval is not None else (
            1.0 if progress is not None and progress.tty else LINE_INTERVAL)
        self._stop = threading.Event()
        self._thread = None

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            self.refresh()
            self.progress.show()

    def __enter__(self) -> "Ticker":
        if self.progress is not None:
            self._thread = threading.Thread(target=self._run, daemon=True,
                                            name="hpa-progress")
            self._thread.start()
        return self

    def __exit__(self, *exc) -> bool:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        return False


class Heartbeat(Ticker):
    """``with Heartbeat(progress, "computing"):`` shows the stage and the elapsed time
    every few seconds for work that reports no counts, then a final line: ``done in N s``,
    or ``stopped after N s`` when the block raised. :meth:`stage` names the current step."""

    def __init__(self, progress: Progress | None, stage: str = "working",
                 interval: float | None = None):
        super().__init__(progress, interval=interval)
        self._first = stage

    def stage(self, text: str) -> None:
        """Name the current step and show it now."""
        if self.progress is not None:
            self.progress.stage(text)

    def __enter__(self) -> "Heartbeat":
        self.stage(self._first)
        super().__enter__()
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        super().__exit__(exc_type, exc, tb)
        if self.progress is not None:
            word = "done in" if exc_type is None else "stopped after"
            self.progress.done(f"{word} {self.progress.elapsed():.1f} s")
        return False
