"""The progress line of a sweep (on stderr; :mod:`amplifier.progress`)."""

from __future__ import annotations

import sys
import time



class Progress:
    """Progress on stderr: a bar with rate and ETA on a terminal, plain lines otherwise."""

    def __init__(self, total: int, done: int = 0, stream=None, label: str = "sweep"):
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.total, self.start_done, self.done = total, done, done
        self.label = label
        self.t0 = time.perf_counter()
        self._last = 0.0
        self._last_line_done = done
        self.failed = 0

    def update(self, failed: bool = False) -> None:
        self.done += 1
        self.failed += bool(failed)
        now = time.perf_counter()
        if self.tty:
            if now - self._last > 0.2 or self.done == self.total:
                self._last = now
                print("\r" + self.text(bar=True) + "\033[K", end="", file=self.stream, flush=True)
        else:
            step = max(1, self.total // 20)
            if (self.done - self._last_line_done >= step or now - self._last > 30.0
                    or self.done == self.total):
                self._last, self._last_line_done = now, self.done
                print(self.text(), file=self.stream, flush=True)

    def text(self, bar: bool = False) -> str:
        elapsed = time.perf_counter() - self.t0
        new = self.done - self.start_done
        rate = new / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = _duration(left / rate) if rate > 0 else "?"
        pct = 100.0 * self.done / self.total if self.total else 100.0
        head = f"{self.label}: "
        if bar:
            width = 24
            filled = int(width * self.done / self.total) if self.total else width
            head += "[" + "#" * filled + "." * (width - filled) + "] "
        fails = f", {self.failed} failed" if self.failed else ""
        return (f"{head}{self.done}/{self.total} ({pct:.0f}%), {rate:.2f} variants/s, "
                f"ETA {eta}{fails}")

    def close(self) -> None:
        if self.tty:
            print(file=self.stream, flush=True)


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"
