"""``hpa scenarios`` and ``hpa init``: the bundled scenarios (:mod:`amplifier.bundled`)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from amplifier.bundled import SUFFIX, describe, names, resolve, unknown
from amplifier.cli import UsageError


def cmd_scenarios(args: argparse.Namespace) -> int:
    """``hpa scenarios``: one line per bundled scenario, its name and what it shows."""
    found = names()
    width = max((len(n) for n in found), default=0)
    for n in found:
        print(f"{n:<{width}}  {describe(n)}")
    return 0


def _init_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("name", metavar="NAME", nargs="?",
                   help="a bundled scenario (hpa scenarios lists them)")
    p.add_argument("dir", metavar="DIR", nargs="?", type=Path, default=None,
                   help="folder to copy it to (default: the current folder; created if missing)")
    p.add_argument("--controller", metavar="NAME", default=None,
                   help="instead, write a controller plug-in package named NAME into the folder "
                        "DIR (hpa init --controller NAME DIR; default DIR: amplifier-NAME; "
                        "docs/writing-controllers.md)")


def cmd_init(args: argparse.Namespace) -> int:
    """``hpa init NAME [DIR]``: copy bundled scenario NAME to ``DIR/NAME.yaml``;
    ``hpa init --controller NAME [DIR]``: write a controller package skeleton
    (:func:`init_controller`).

    Refuses (exit 2) an unknown name and an existing ``DIR/NAME.yaml`` (a file or a link,
    dangling or not); the copy is written whole or not at all: into a hidden temporary
    beside it, created exclusively under a random name (:func:`amplifier.safe_files.create_new`,
    never through a link), then hard-linked into place, which never replaces a name.
    """
    if args.controller is not None:
        if args.dir is not None:
            raise UsageError("--controller NAME takes one folder: hpa init --controller NAME DIR")
        return init_controller(args.controller, None if args.name is None else Path(args.name))
    if args.name is None:
        raise UsageError("NAME: give a bundled scenario (hpa scenarios lists them), or "
                         "--controller NAME DIR")
    args.dir = Path(".") if args.dir is None else args.dir
    from amplifier import output
    from amplifier.safe_files import create_new

    src = resolve(args.name)
    if src is None:
        raise UsageError(unknown(args.name))
    folder_ = Path(args.dir)
    if folder_.exists() and not folder_.is_dir():
        raise UsageError(f"{folder_}: not a folder")
    dest = folder_ / f"{args.name}{SUFFIX}"
    if dest.exists() or dest.is_symlink():
        raise UsageError(f"{dest}: exists; hpa init never replaces a file (remove it or "
                         f"choose another folder)")
    text = src.read_bytes()
    tmp = None
    try:
        folder_.mkdir(parents=True, exist_ok=True)
        output.remove_stale(dest)
        name = output.temporary_name(dest)
        fd = create_new(name)
        tmp = name  # ours from here: removed at the end
        with os.fdopen(fd, "wb") as f:
            f.write(text)
        try:
            os.link(tmp, dest, follow_symlinks=False)  # fails if dest appeared: never replaces
        except FileExistsError:
            raise UsageError(f"{dest}: exists; hpa init never replaces a file") from None
        except OSError:  # no hard links on this filesystem: an exclusive create instead
            _create_exclusive(dest, text)
    except OSError as exc:
        raise UsageError(f"{dest}: cannot write: {exc.strerror or exc}") from None
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
    print(dest)
    return 0


def init_controller(name: str, folder: Path | None) -> int:
    """``hpa init --controller NAME [DIR]``: the package of :mod:`amplifier.skeleton` for
    controller ``NAME`` in ``DIR`` (default ``amplifier-NAME``), a missing or empty folder,
    written whole or not at all (built in a hidden sibling and renamed into place).

    Refuses (exit 2) a name that is not a lower-case identifier or that a registered
    controller has, and a folder that exists and is not empty."""
    from amplifier import output, skeleton
    from amplifier.controllers import registry

    bad = skeleton.name_problem(name)
    if bad is not None:
        raise UsageError(f"--controller: {bad}")
    if name in registry.names():
        raise UsageError(f"--controller: {name!r} is already a controller's name "
                         f"({registry.origin(name)}; hpa list): choose another")
    folder = Path(f"amplifier-{name.replace('_', '-')}") if folder is None else folder
    if folder.is_symlink() or (folder.exists() and (not folder.is_dir() or any(folder.iterdir()))):
        raise UsageError(f"{folder}: exists and is not an empty folder; hpa init never "
                         f"replaces files (remove it or choose another folder)")
    try:
        tmp = output.new_temporary(folder)
        try:
            skeleton.write(tmp, name)
            output.fsync_tree(tmp)
            output.publish(tmp, folder)
        except BaseException:
            import shutil

            shutil.rmtree(tmp, ignore_errors=True)
            raise
    except output.OutputTaken:
        raise UsageError(f"{folder}: a folder appeared there meanwhile; it was left as it "
                         f"is") from None
    except OSError as exc:
        raise UsageError(f"{exc.filename or folder}: cannot write: {exc.strerror or exc}") from None
    print(folder)
    return 0


def _create_exclusive(dest: Path, data: bytes) -> None:
    """Write ``dest`` whole or not at all, refusing an existing file or link."""
    from amplifier.safe_files import create_new

    try:
        fd = create_new(dest)
    except FileExistsError:
        raise UsageError(f"{dest}: exists; hpa init never replaces a file") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
    except BaseException:
        dest.unlink(missing_ok=True)
        raise


def register_commands(register) -> None:
    """Hook of :mod:`amplifier.cli` (``COMMAND_MODULES``): adds ``hpa scenarios`` and
    ``hpa init``."""
    register("scenarios", cmd_scenarios, "list the bundled scenarios, one line each")
    register("init", cmd_init, "copy a bundled scenario to DIR/NAME.yaml (never replaces a "
             "file), or with --controller NAME write a controller plug-in package", _init_args)
