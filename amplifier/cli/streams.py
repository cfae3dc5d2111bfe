"""Standard output and error of a command: their faults never change its exit code.

The exit code of ``hpa`` is the verdict's or the documented error's (docs/reference.md,
"Exit codes and signals"); what happens to the lines it prints must not change it:

- a reader that left (``hpa run ... | head -c0``, ``| true``: ``EPIPE``), a closed or
  broken descriptor (``>&-``), a full disk under a redirected output: the stream is
  dropped from then on (:class:`Forgiving`, its descriptor pointed at ``/dev/null`` so that
  the interpreter's last flush is quiet too) and the command goes on to its own exit code;
- a standard descriptor that is closed when ``hpa`` starts is opened on ``/dev/null``
  first (:func:`open_missing`), so that no file the command opens later takes its number
  and receives its prints.

:func:`escape` makes one line of text that came from the user (a name, a path, a value)
safe to print: control characters are written as escapes (``\\x1b``, ``\\n``), so an
error is one line and never drives the terminal.
"""

from __future__ import annotations

import os
import sys
from typing import Any, TextIO

_NAMES = ("stdin", "stdout", "stderr")


def open_missing() -> None:
    """Open ``/dev/null`` on each of descriptors 0, 1, 2 that is closed, and give Python a
    stream on it where it has none (``sys.stdout`` is None when ``hpa`` starts with
    ``>&-``)."""
    for fd, name in enumerate(_NAMES):
        try:
            os.fstat(fd)
            missing = False
        except OSError:
            missing = True
            try:
                null = os.open(os.devnull, os.O_RDWR)
            except OSError:
                continue
            if null != fd:
                os.dup2(null, fd)
                os.close(null)
        if getattr(sys, name) is None or missing:
            try:
                setattr(sys, name, open(fd, "r" if fd == 0 else "w", encoding="utf-8",
                                        errors="backslashreplace", closefd=False))
            except OSError:
                pass


class Forgiving:
    """A text stream whose write and flush faults drop the stream instead of raising.

    Everything else (``isatty``, ``fileno``, ``encoding`` ...) is the wrapped stream's.

    Attributes
    ----------
    lost : bool
        Whether a write failed (what followed went nowhere).
    """

    def __init__(self, stream: TextIO):
        self._stream = stream
        self.lost = False

    def _lose(self) -> None:
        self.lost = True
        try:  # the interpreter flushes at exit: let that find /dev/null, quietly
            null = os.open(os.devnull, os.O_WRONLY)
            try:
                os.dup2(null, self._stream.fileno())
            finally:
                os.close(null)
        except (OSError, ValueError, AttributeError):
            pass

    def write(self, text: str) -> int:
        if not self.lost:
            try:
                return self._stream.write(text)
            except (OSError, ValueError):  # EPIPE, EBADF, ENOSPC; ValueError: closed
                self._lose()
        return len(text)

    def writelines(self, lines) -> None:
        for line in lines:
            self.write(line)

    def flush(self) -> None:
        if not self.lost:
            try:
                self._stream.flush()
            except (OSError, ValueError):
                self._lose()

    def isatty(self) -> bool:
        try:
            return not self.lost and self._stream.isatty()
        except (OSError, ValueError):
            return False

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


class forgiving_streams:
    """``with forgiving_streams():`` runs a command with ``sys.stdout`` and ``sys.stderr``
    wrapped in :class:`Forgiving`; the streams are put back at the end."""

    def __enter__(self) -> "forgiving_streams":
        open_missing()
        self._old = (sys.stdout, sys.stderr)
        sys.stdout, sys.stderr = (s if isinstance(s, Forgiving) else Forgiving(s)
                                  for s in self._old)
        return self

    def __exit__(self, *exc) -> bool:
        for s in (sys.stdout, sys.stderr):
            s.flush()
        sys.stdout, sys.stderr = self._old
        return False


def escape(text: str) -> str:
    """``text`` with its control characters (C0, DEL, C1) written as Python escapes, so that
    it prints as one line and sends nothing to the terminal (``\\x1b[2J`` stays text)."""
    if text.isprintable():
        return text
    out = []
    for ch in text:
        if ch.isprintable() or ch == " ":
            out.append(ch)
        elif ch == "\t":
            out.append("\\t")
        else:
            code = ord(ch)
            out.append({10: "\\n", 13: "\\r"}.get(code) or
                       (f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"))
    return "".join(out)
