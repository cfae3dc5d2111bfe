"""Output folders: choosing, checking, claiming and replacing them (docs/reference.md "Command line").

Every folder ``hpa`` writes (a run, a comparison, a sweep, a worst-case search, the paper's
figures, a linear analysis) carries the tool's marker, :data:`MARKER`, a small JSON file
``{"tool": "hpa", "version": ..., "kind": ...}``. The rules (docs/reference.md):

- ``--out DIR`` may be a missing folder or an existing empty one.
- ``--overwrite`` replaces only a folder that carries the marker; anything else (a folder
  holding other files, a file, a device, a symbolic link, the current folder or one of its
  ancestors, ``/``, the home folder, a folder that holds the scenario file) is refused with
  one line (exit code 2) and nothing is touched (:func:`check`).
- A folder is never written inside another folder ``hpa`` wrote.
- A folder is written whole or not at all: it is built in a hidden sibling
  ``.<name>.tmp-<pid>-<random>`` (:func:`temporary_name`, at most 255 bytes whatever the
  name) and renamed into place (:func:`publish`). The rename is the claim: of two processes
  writing to one missing folder the second finds it taken and gets :class:`OutputTaken`
  (exit code 2). Temporaries left by a killed process are removed by the next one that
  meets them (:func:`remove_stale`).
- Files get the user's umask (nothing here narrows permissions).
- :class:`deferred_signals` holds SIGINT and SIGTERM while a finished result is written, then
  delivers them, so a late signal does not throw a finished simulation away.
"""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import signal
import threading
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Mapping, Sequence

from amplifier import __version__

MARKER = ".hpa-output.json"
"""File name of the marker every output folder of ``hpa`` carries."""

KINDS = ("run", "comparison", "sweep", "worst", "linear", "paper")
"""The kinds of output folder, as written in the marker's ``kind``."""

NAME_BYTES = 150
"""Bytes of the target's name kept in a temporary's name (the rest fits NAME_MAX = 255)."""

_TEMP = re.compile(r"^\.(?P<stem>.*)\.(?:tmp|old)-(?P<pid>\d+)-[0-9a-z_]{8}$", re.DOTALL)


class OutputError(ValueError):
    """An output folder that must not be written or replaced (exit code 2); the message
    is one line naming the folder, the option and what was expected."""


class OutputExists(OutputError, FileExistsError):
    """The folder exists and holds files: ``hpa``'s without ``overwrite``, or anyone else's."""


class OutputTaken(OutputExists):
    """The folder appeared while the result was being built (another process won)."""


# ---------------------------------------------------------------- the marker


def marker_of(folder: Path) -> dict | None:
    """The marker of ``folder`` as a dict, or None if it has none (or not a readable one)."""
    path = Path(folder) / MARKER
    try:
        if path.is_symlink() or not path.is_file():
            return None
        with open(path, encoding="utf-8") as f:
            doc = json.loads(f.read(4096))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and doc.get("tool") == "hpa" else None


def write_marker(folder: Path, kind: str) -> Path:
    """Write the marker of a ``kind`` folder (one of :data:`KINDS`) into ``folder``."""
    if kind not in KINDS:
        raise ValueError(f"unknown output kind {kind!r}; expected one of {', '.join(KINDS)}")
    path = Path(folder) / MARKER
    path.write_text(json.dumps({"tool": "hpa", "version": __version__, "kind": kind}) + "\n",
                    encoding="utf-8")
    return path


# ---------------------------------------------------------------- checking a target


def _real(path: Path) -> Path:
    return Path(os.path.realpath(os.path.abspath(path)))


def _inside(inner: Path, outer: Path) -> bool:
    return inner == outer or outer in inner.parents


def marked_ancestor(path: Path) -> Path | None:
    """The nearest folder above ``path`` (after resolving links) that carries the marker."""
    for parent in _real(path).parents:
        if marker_of(parent) is not None:
            return parent
    return None


def check(out: Path, *, overwrite: bool = False, protect: Sequence[Path] = (),
          option: str = "--out", what: str = "output folder",
          hint: str = "pass --overwrite to replace it") -> str:
    """Check that ``out`` may be written (or, with ``overwrite``, replaced); touch nothing.

    Parameters
    ----------
    out : Path
        The folder to write.
    overwrite : bool
        Whether ``--overwrite`` was given.
    protect : sequence of Path
        Files that must survive (the scenario file): a folder holding one is refused.
    option : str
        The option that named ``out``, for the messages.
    what : str
        What the folder is ("run folder", "comparison folder", ...), for the messages.
    hint : str
        What to do about a marked folder without ``overwrite`` (the end of that message).

    Returns
    -------
    str
        ``"missing"``, ``"empty"`` or ``"marked"`` (an existing folder ``hpa`` wrote, to be
        replaced; only with ``overwrite``).

    Raises
    ------
    OutputError
        One line: ``out`` is a link, a file, a device, a protected folder, lies inside
        another output folder, holds files ``hpa`` did not write, exists without
        ``overwrite``, or holds an entry that is a link, a FIFO, a socket or a device
        (:class:`amplifier.safe_files.NotRegularFile`).
    """
    out = Path(out)
    head = f"{out}: {option}:"
    if out.is_symlink():
        raise OutputError(f"{head} is a symbolic link (to {os.readlink(out)}); give a folder "
                          f"path that is not a link")
    real = _real(out)
    try:
        cwd = _real(Path.cwd())
    except FileNotFoundError:  # the current folder was deleted: it cannot be --out either
        cwd = None
    if real == Path(real.anchor):
        raise OutputError(f"{head} is the root folder; choose a new or empty folder")
    try:
        home = _real(Path.home())
    except (RuntimeError, KeyError):  # no home folder known
        home = None
    if real == home:
        raise OutputError(f"{head} is the home folder; choose a new or empty folder")
    if cwd is not None and _inside(cwd, real):
        raise OutputError(f"{head} is the current folder or holds it; choose a new or empty "
                          f"folder")
    for p in protect:
        if p is not None and _inside(_real(Path(p)), real):
            raise OutputError(f"{head} holds the scenario file {p}; choose a new or empty "
                              f"folder")
    above = marked_ancestor(out)
    if above is not None:
        kind = (marker_of(above) or {}).get("kind", "output")
        raise OutputError(f"{head} lies inside {above}, a {kind} folder hpa wrote; choose a "
                          f"folder outside it")
    if not os.path.lexists(out):
        parent = real.parent
        while not os.path.lexists(parent) and parent != parent.parent:
            parent = parent.parent
        if not parent.is_dir():
            raise OutputError(f"{head} cannot be created: {parent} is not a folder")
        return "missing"
    if not out.is_dir():
        kind = "a file" if out.is_file() else "not a folder (a device or special file)"
        raise OutputError(f"{head} is {kind}; give a new or empty folder")
    try:
        entries = sorted(os.listdir(out))
    except OSError as exc:
        raise OutputError(f"{head} cannot be read ({exc.strerror}); give a new or empty "
                          f"folder") from None
    if not entries:
        return "empty"
    marker = marker_of(out)
    if marker is None:
        sample = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
        raise OutputExists(f"{head} exists and holds files hpa did not write ({sample}); "
                          f"give a new or empty folder")
    if not overwrite:
        raise OutputExists(f"{head} {what} exists (a {marker.get('kind', 'output')} folder hpa "
                          f"wrote); {hint}")
    from amplifier.safe_files import check_entries

    check_entries(out, option)  # a link, FIFO or device planted inside: refused, untouched
    return "marked"


# ---------------------------------------------------------------- temporaries


def folder_path(target: Path) -> Path:
    """``target`` as a folder with a name of its own: a path whose last part is ``..`` or
    that is ``.`` (``Path`` drops inner ``.`` parts) names the folder the OS resolves it to,
    so its temporaries are siblings of that folder and the final rename has a real name
    to claim (renaming onto ``..`` would fail)."""
    target = Path(target)
    if target.name in ("", ".."):
        return Path(os.path.realpath(target))
    return target


def name_stem(name: str) -> str:
    """``name`` cut to :data:`NAME_BYTES` bytes (a whole character at the end), for the
    hidden siblings of a target (temporaries, lock files)."""
    data = name.encode("utf-8", "surrogateescape")[:NAME_BYTES]
    return data.decode("utf-8", "ignore")


def temporary_name(target: Path, tag: str = "tmp") -> Path:
    """A fresh hidden sibling of ``target``: ``.<name>.<tag>-<pid>-<8 hex>``, the name cut
    to :data:`NAME_BYTES` bytes so the whole stays within NAME_MAX (255 bytes)."""
    target = folder_path(target)
    return target.parent / f".{name_stem(target.name)}.{tag}-{os.getpid()}-{uuid.uuid4().hex[:8]}"


def identity(path: Path) -> tuple | None:
    """``(device, inode)`` of ``path`` (not following a link), None if it is missing: a
    folder being built is the published one when they are equal (it was renamed), and a
    folder written in place is still the one claimed while they stay equal."""
    try:
        st = os.lstat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


def shown_path(path) -> str:
    """``path`` as the user knows it: a hidden temporary among its parts
    (``.<name>.tmp-<pid>-<random>``) is shown as the target it is built for, so that a
    message names ``runs/r/timeseries.csv``, never ``runs/.r.tmp-15229-c8b40c2f/...``."""
    text = os.fsdecode(path) if isinstance(path, (bytes, os.PathLike)) else str(path)
    parts = text.split(os.sep)
    for i, part in enumerate(parts):
        m = _TEMP.match(part)
        if m:
            parts[i] = m.group("stem")
    return os.sep.join(parts)


@contextmanager
def naming(folder: Path) -> Iterator[None]:
    """Inside the block, an ``OSError`` that names no file (a failed ``write``, ``flush`` or
    ``fsync``: a full disk) is raised again naming ``folder``, and one that names a hidden
    temporary names the target instead (:func:`shown_path`): an error message never names
    a temporary or nothing. Errors of this module (refused folders) pass unchanged."""
    try:
        yield
    except (OutputError, FileExistsError):
        raise
    except OSError as exc:
        name = exc.filename
        shown = shown_path(folder) if name is None else shown_path(name)
        if name is not None and shown == (name if isinstance(name, str) else os.fsdecode(name)):
            raise
        try:
            new = type(exc)(exc.errno, exc.strerror or str(exc), shown)
        except TypeError:  # an OSError subclass with another constructor
            raise exc from None
        raise new from exc


def alive(pid: int) -> bool:
    """Whether process ``pid`` may still be running (this one, or one that exists or that
    we may not signal); the test behind every stale-temporary clean-up."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (OSError, OverflowError):  # not ours to signal, or not a pid at all: keep its files
        return True
    return True


def remove_stale(target: Path) -> list[Path]:
    """Remove the temporaries of ``target`` left by processes no longer alive.

    Returns
    -------
    list of Path
        What was removed.
    """
    target = folder_path(target)
    stem = name_stem(target.name)
    removed = []
    try:
        entries = list(os.scandir(target.parent))
    except OSError:
        return removed
    for entry in entries:
        m = _TEMP.match(entry.name)
        if not m or m.group("stem") != stem or alive(int(m.group("pid"))):
            continue
        try:
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(entry.path)
            else:
                os.unlink(entry.path)
            removed.append(Path(entry.path))
        except OSError:
            pass
    return removed


def new_temporary(target: Path) -> Path:
    """Create the empty hidden sibling folder a result is built in (parents created, stale
    temporaries of ``target`` removed, permissions from the umask)."""
    target = folder_path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale(target)
    tmp = temporary_name(target)
    os.mkdir(tmp, 0o777)
    return tmp


# ---------------------------------------------------------------- publishing


def fsync_dir(path: Path) -> None:
    """Flush a directory's entries to disk where the OS allows it (POSIX)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def fsync_tree(folder: Path) -> None:
    """Flush every file below ``folder`` and the folders themselves to disk."""
    for root, dirs, files in os.walk(folder):
        for name in files:
            path = os.path.join(root, name)
            if not os.path.islink(path):
                with open(path, "rb") as f:
                    os.fsync(f.fileno())
        fsync_dir(Path(root))


_TAKEN = (errno.EEXIST, errno.ENOTEMPTY, errno.ENOTDIR, errno.EISDIR)


def publish(tmp: Path, target: Path, *, overwrite: bool = False) -> None:
    """Rename the finished folder ``tmp`` to ``target``.

    A missing or empty ``target`` is claimed by the rename itself (atomic). An existing
    ``target`` carrying the marker is replaced with ``overwrite``: moved aside, ``tmp``
    renamed in, the old one deleted (put back if the rename fails).

    Raises
    ------
    OutputTaken
        ``target`` holds something else (another process wrote it meanwhile, or it is not
        replaceable); ``tmp`` is left for the caller to remove.
    """
    tmp, target = Path(tmp), folder_path(target)
    try:
        os.rename(tmp, target)
        fsync_dir(target.parent)
        return
    except OSError as exc:
        if exc.errno not in _TAKEN:
            raise
    taken = OutputTaken(f"{target}: --out: a folder appeared there while this result was "
                        f"written (another hpa process?); it was left as it is")
    if not overwrite or target.is_symlink() or marker_of(target) is None:
        raise taken
    old = temporary_name(target, "old")
    try:
        os.rename(target, old)
    except FileNotFoundError:  # another process moved it meanwhile
        raise taken from None
    try:
        os.rename(tmp, target)
    except OSError as exc:
        try:
            os.rename(old, target)
        except OSError:
            pass
        if exc.errno in _TAKEN:
            raise taken from None
        raise
    fsync_dir(target.parent)
    shutil.rmtree(old, ignore_errors=True)


@contextmanager
def building(target: Path, kind: str, *, overwrite: bool = False) -> Iterator[Path]:
    """Build a ``kind`` folder in a temporary and publish it as ``target`` on success.

    ``with building(out, "worst") as tmp: write files into tmp`` writes the marker, flushes
    the files and renames ``tmp`` to ``out`` (:func:`publish`) when the block ends without
    an error; on any error (an interrupt too) ``tmp`` is removed and ``out`` untouched.
    SIGINT and SIGTERM are held during the final flush and rename.
    """
    with naming(target):
        tmp = new_temporary(target)
        try:
            yield tmp
            with deferred_signals():
                finish(tmp, target, kind, overwrite=overwrite)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise


def finish(tmp: Path, target: Path, kind: str, *, overwrite: bool = False) -> None:
    """Mark the finished ``kind`` folder ``tmp``, flush it to disk and publish it as
    ``target`` (:func:`publish`)."""
    write_marker(tmp, kind)
    fsync_tree(tmp)
    publish(tmp, target, overwrite=overwrite)


def replace_with_empty(target: Path, kind: str, *, overwrite: bool = False,
                       files: Mapping[str, str] | None = None) -> Path:
    """Make ``target`` a marked ``kind`` folder now, empty but for ``files`` (``{name:
    text}``; a sweep fills it as it goes): a missing or empty one is claimed, a marked one
    replaced with ``overwrite``."""
    with naming(target):
        return _replace_with_empty(target, kind, overwrite, files)


def _replace_with_empty(target: Path, kind: str, overwrite: bool,
                        files: Mapping[str, str] | None) -> Path:
    tmp = new_temporary(target)
    try:
        for name, text in (files or {}).items():
            (tmp / name).write_text(text, encoding="utf-8")  # a fresh folder of ours
        write_marker(tmp, kind)
        publish(tmp, target, overwrite=overwrite)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return Path(target)


# ---------------------------------------------------------------- signals


class deferred_signals:
    """Hold SIGINT and SIGTERM inside the block; deliver the first one at its end.

    Only in the main thread (elsewhere it does nothing). A signal that arrived is raised
    again with :func:`signal.raise_signal` after the previous handlers are back, so it does
    what it would have done, only once the block is finished. If the block raises, the
    block's error wins and the held signal is dropped.

    Attributes
    ----------
    pending : list of int
        The signals that arrived, in order.
    """

    SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM") if hasattr(signal, n))

    def __enter__(self) -> "deferred_signals":
        self.pending: list[int] = []
        self._old: dict = {}
        if threading.current_thread() is not threading.main_thread():
            return self
        for sig in self.SIGNALS:
            try:
                self._old[sig] = signal.signal(sig, self._hold)
            except (ValueError, OSError):
                pass
        return self

    def _hold(self, signum, frame) -> None:
        self.pending.append(signum)

    def __exit__(self, exc_type, exc, tb) -> bool:
        for sig, handler in self._old.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
        if self.pending and exc_type is None:
            signal.raise_signal(self.pending[0])
        return False


def signal_after_write(exc: BaseException, folder: Path,
                       what: str = "finished run") -> BaseException:
    """Note on an interrupt raised after ``folder`` was written that it was: ``written``
    (the folder) and ``written_what`` ("finished run", "incomplete run", "finished
    comparison")."""
    try:
        exc.written = Path(folder)
        exc.written_what = what
    except AttributeError:
        pass
    return exc


def option_name(args) -> str:
    """``--out`` when the user gave it, else ``--out (default)``, for the messages."""
    return "--out" if getattr(args, "out", None) is not None else "--out (default)"


def scenario_file(*candidates) -> Path | None:
    """The first candidate that is an existing file (the scenario a command read), or None."""
    for c in candidates:
        if c and Path(c).is_file():
            return Path(c)
    return None
