"""One writer per output folder: a lock held while a command writes it (docs/reference.md,
"Output folders").

A command that writes ``DIR`` (a run, a comparison, a sweep, ...) first takes an exclusive
``flock`` on the hidden file ``.DIR.lock`` beside it, and holds it until its result is in
place. A second writer of the same folder (a concurrent run, ``--overwrite`` or
``--resume`` while a sweep still runs) cannot take it and is refused at once with one line
naming the folder and the holder's pid (:class:`FolderInUse`, exit code 2), before it
simulates anything or touches the folder. The lock sits beside the folder rather than in it
because the folder itself is replaced by a rename when a result is published (and does not
exist yet for a new one).

The lock file holds ``{"pid", "command", "since"}`` of its holder, for that message. The
holder removes it when it is done; the kernel drops the lock of a process that dies, and
the next writer takes the file over. Since a file that is removed can still be locked by
whoever opened it just before, :func:`acquire` checks after locking that the name still
refers to the file it locked, and starts again otherwise. The file is opened with
``O_NOFOLLOW | O_NONBLOCK``: a link or a FIFO planted under that name is refused.

Locks are advisory: they keep ``hpa`` processes (and threads of the Python API) from
writing one folder at once, not other programs. Where ``fcntl.flock`` does not exist
(Windows), there is no lock.
"""

from __future__ import annotations

import json
import os
import stat
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from amplifier import output

try:
    import fcntl
except ImportError:  # not POSIX
    fcntl = None

_FLAGS = (os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
          | getattr(os, "O_CLOEXEC", 0))
ATTEMPTS = 20
"""How often :func:`acquire` starts again when the lock file was replaced under it."""


class FolderInUse(output.OutputError):
    """Another process (or thread) is writing the folder (exit code 2)."""


@dataclass
class Lock:
    """A held lock: the open lock file and its path."""

    path: Path
    fd: int | None


def lock_path(target: Path) -> Path:
    """The lock file of output folder ``target``: ``.<name>.lock`` beside it."""
    target = output.folder_path(Path(target))  # 'new/sub/..' locks 'new', not inside it
    return target.parent / f".{output.name_stem(target.name)}.lock"


def _holder(fd: int) -> str:
    """Who holds the lock, from its file: ``pid 123: hpa sweep, since 14:02:11``."""
    try:
        doc = json.loads(os.pread(fd, 4096, 0).decode("utf-8", "replace") or "{}")
    except (OSError, ValueError):
        doc = {}
    if not isinstance(doc, dict) or not isinstance(doc.get("pid"), int):
        return "pid unknown"
    text = f"pid {doc['pid']}"
    if isinstance(doc.get("command"), str):
        text += f": {doc['command']}"
    if isinstance(doc.get("since"), str):
        text += f", since {doc['since']}"
    return text


def _in_use(target: Path, option: str, what: str, fd: int) -> FolderInUse:
    """The refusal of a held folder: one line naming it and its holder (read from ``fd``)."""
    return FolderInUse(f"{target}: {option}: the {what} is in use by another hpa process "
                       f"({_holder(fd)}); wait for it to finish or choose another folder")


def _command() -> str:
    argv = [os.path.basename(sys.argv[0] or "python")] + sys.argv[1:2]
    return " ".join(a for a in argv if a.isprintable() and len(a) < 60)[:80]


def acquire(target: Path, option: str = "--out", what: str = "output folder") -> Lock:
    """Take the lock of output folder ``target`` now, or refuse (never waits).

    Creates ``target``'s parent folders if needed (as writing the folder would).

    Parameters
    ----------
    target : Path
        The output folder (missing or not).
    option : str
        The option that named it, for the message (``--out``, ``out``).
    what : str
        What the folder is ("sweep folder", ...), for the message.

    Raises
    ------
    FolderInUse
        Another process or thread holds it: one line naming the folder and the holder.
    amplifier.output.OutputError
        The lock file's name is taken by a link, a folder or a special file.
    """
    target = Path(target)
    if fcntl is None:
        return Lock(lock_path(target), None)
    path = lock_path(target)
    path.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(ATTEMPTS):
        try:
            fd = os.open(path, _FLAGS, 0o666)
        except OSError as exc:
            try:
                mode = os.lstat(path).st_mode
            except OSError:
                raise exc from None
            from amplifier.safe_files import kind_of

            raise output.OutputError(f"{target}: {option}: its lock file {path} is "
                                     f"{kind_of(mode)}; remove it") from None
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode):
                from amplifier.safe_files import kind_of

                raise output.OutputError(f"{target}: {option}: its lock file {path} is "
                                         f"{kind_of(st.st_mode)}; remove it")
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise _in_use(target, option, what, fd) from None
            try:
                now = os.stat(path, follow_symlinks=False)
            except FileNotFoundError:
                now = None
            if now is None or (now.st_dev, now.st_ino) != (st.st_dev, st.st_ino):
                os.close(fd)  # its holder removed it meanwhile: lock the one there now
                continue
            info = {"pid": os.getpid(), "command": _command(),
                    "since": time.strftime("%Y-%m-%d %H:%M:%S")}
            if threading.current_thread() is not threading.main_thread():
                info["thread"] = threading.current_thread().name
            os.ftruncate(fd, 0)
            os.pwrite(fd, (json.dumps(info) + "\n").encode("utf-8"), 0)
            return Lock(path, fd)
        except BaseException:
            try:
                os.close(fd)
            except OSError:
                pass
            raise
    raise FolderInUse(f"{target}: {option}: the {what} is in use (its lock file {path} keeps "
                      f"being replaced); wait for the other process to finish")


def refuse_if_held(target: Path, option: str = "--out", what: str = "output folder") -> None:
    """Raise :class:`FolderInUse` if another process or thread holds ``target``'s lock;
    touch nothing (no file is created). For a command refused for another reason, so that
    it says the folder is in use, the more useful of the two."""
    if fcntl is None:
        return
    try:
        fd = os.open(lock_path(target), os.O_RDONLY | (_FLAGS & ~(os.O_RDWR | os.O_CREAT)))
    except OSError:
        return
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            raise _in_use(target, option, what, fd) from None
    finally:
        os.close(fd)


def release(lock: Lock) -> None:
    """Remove the lock file and drop the lock (in that order: see the module docstring)."""
    if lock.fd is None:
        return
    fd, lock.fd = lock.fd, None
    try:
        st = os.fstat(fd)
        now = os.stat(lock.path, follow_symlinks=False)
        if (now.st_dev, now.st_ino) == (st.st_dev, st.st_ino):
            os.unlink(lock.path)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextmanager
def holding(target: Path, option: str = "--out", what: str = "output folder") -> Iterator[Lock]:
    """``with holding(out): ...`` holds the lock of ``out`` for the block (:func:`acquire`)."""
    lock = acquire(target, option, what)
    try:
        yield lock
    finally:
        release(lock)


_HELD: list[Lock] = []
"""Locks taken by :func:`claim`, released by :func:`release_claimed`."""


def claim(target: Path, option: str = "--out", what: str = "output folder") -> Lock:
    """Take the lock of ``target`` for the rest of the command: :func:`amplifier.cli.main`
    releases it (:func:`release_claimed`) once the command has returned."""
    lock = acquire(target, option, what)
    _HELD.append(lock)
    return lock


def release_claimed() -> None:
    """Release every lock taken by :func:`claim`, newest first."""
    while _HELD:
        release(_HELD.pop())
