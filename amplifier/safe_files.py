"""Files inside output folders, created and opened without following links.

An output folder may sit in a folder other people can write to (a shared ``runs/``, a
group project). Nothing ``hpa`` writes may then be redirected outside the folder the user
asked for, and nothing it reads back may block it (docs/reference.md, "Output folders"):

- a new file is created exclusively (``O_CREAT | O_EXCL``): a name already taken, by a
  file or by a symbolic link (dangling or not), is never written through
  (:func:`create_new`);
- an existing file of an output folder (``results.csv`` of a resumed sweep) is opened with
  ``O_NOFOLLOW | O_NONBLOCK`` and must be a regular file: a link, a FIFO, a socket or a
  device is refused (:class:`NotRegularFile`, exit code 2) before a byte is read or written
  (:func:`open_regular`);
- a folder that is written in place (a resumed sweep) is checked entry by entry first
  (:func:`check_entries`).

``O_NOFOLLOW`` and ``O_EXCL`` are POSIX; where the platform lacks ``O_NOFOLLOW`` the
``lstat`` checks still refuse a link, without the guarantee against a swap in between.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import IO

from amplifier.output import OutputError

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)


class NotRegularFile(OutputError):
    """A file of an output folder that is a link, a FIFO, a socket or a device (exit code 2)."""


def kind_of(mode: int) -> str:
    """What a file of this ``st_mode`` is, in words: ``a symbolic link``, ``a FIFO`` ..."""
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISREG(mode):
        return "a regular file"
    return "a special file"


def _refuse(path: Path, mode: int, option: str) -> NotRegularFile:
    return NotRegularFile(f"{path}: {option}: is {kind_of(mode)}, not a regular file hpa "
                          f"wrote; remove it (hpa never reads or writes through it)")


def create_new(path: Path, mode: int = 0o666) -> int:
    """Create ``path`` exclusively and return its descriptor, open for writing.

    ``O_CREAT | O_EXCL`` (with ``O_NOFOLLOW``): fails with ``FileExistsError`` when the name
    is taken, also by a symbolic link, so nothing is ever written through a planted link.
    The permissions are ``mode`` less the user's umask.
    """
    return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW | _CLOEXEC, mode)


def open_regular(path: Path, mode: str = "r", *, option: str = "--out",
                 encoding: str | None = "utf-8", newline: str | None = None) -> IO:
    """Open an existing regular file of an output folder, never through a link.

    Parameters
    ----------
    path : Path
        The file.
    mode : str
        ``"r"``, ``"rb"``, ``"a"``, ``"ab"``, ``"r+b"``.
    option : str
        The option that named the folder, for the message.
    encoding, newline
        As for :func:`open` (text modes).

    Raises
    ------
    NotRegularFile
        ``path`` is a symbolic link, a FIFO, a socket or a device (nothing read or written).
    FileNotFoundError
        ``path`` does not exist.
    """
    path = Path(path)
    flags = {"r": os.O_RDONLY, "rb": os.O_RDONLY, "a": os.O_WRONLY | os.O_APPEND,
             "ab": os.O_WRONLY | os.O_APPEND, "r+b": os.O_RDWR}[mode]
    try:
        fd = os.open(path, flags | _NOFOLLOW | _NONBLOCK | _CLOEXEC)
    except OSError as exc:
        try:
            st = os.lstat(path)
        except OSError:
            raise exc from None
        if not stat.S_ISREG(st.st_mode):  # ELOOP: a link; ENXIO: a FIFO without a reader
            raise _refuse(path, st.st_mode, option) from None
        raise
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or (not _NOFOLLOW and os.path.islink(path)):
            raise _refuse(path, os.lstat(path).st_mode, option)
        if _NONBLOCK:
            os.set_blocking(fd, True)
        if "b" in mode:
            return os.fdopen(fd, mode, buffering=-1)
        return os.fdopen(fd, mode, encoding=encoding, newline=newline)
    except BaseException:
        os.close(fd)
        raise


def check_entries(folder: Path, option: str = "--out") -> None:
    """Refuse an output folder that holds anything but regular files and folders.

    Every entry below ``folder`` is looked at without following links (``lstat``); the
    first that is a link, a FIFO, a socket or a device raises.

    Raises
    ------
    NotRegularFile
        Naming the entry and what it is.
    """
    for root, dirs, files in os.walk(folder, followlinks=False):
        for name in sorted(dirs) + sorted(files):
            path = Path(root) / name
            try:
                mode = os.lstat(path).st_mode
            except FileNotFoundError:
                continue
            if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
                raise _refuse(path, mode, option)
