"""The bundled scenarios: package data in ``amplifier/scenarios/`` (docs/reference.md).

A wheel carries them, so they work outside a clone of the repository (a clone also has
the top-level ``scenarios`` link to the same folder). This module lists them
(:func:`names`, :func:`describe`), resolves a bundled name to its file
(:func:`resolve`), finds the file a command's scenario argument names (:func:`locate`:
a file, else ``./NAME.yaml``, else the bundled one; :func:`note` says which), and brings the
commands ``hpa scenarios`` and ``hpa init NAME [DIR]``.
"""

from __future__ import annotations

import os
import re
from importlib import resources
from pathlib import Path

SUFFIX = ".yaml"
"""The file name ending of a bundled scenario."""

_NAME = re.compile(r"[a-z0-9_-]+")
"""What a scenario name may be (the schema's ``name`` rule)."""


def folder() -> Path:
    """The folder holding the bundled scenarios (inside the installed package).

    Raises
    ------
    RuntimeError
        If the package is not installed as plain files (e.g. imported from a zip file).
    """
    where = resources.files("amplifier").joinpath("scenarios")
    if not isinstance(where, Path):
        raise RuntimeError(f"the bundled scenarios must be plain files; the package is at {where}")
    return where


def names() -> list[str]:
    """The bundled scenarios' names, sorted (``paper-sinusoid``, ...)."""
    try:
        return sorted(p.name[:-len(SUFFIX)] for p in folder().iterdir()
                      if p.name.endswith(SUFFIX) and p.is_file())
    except (OSError, RuntimeError):
        return []


def resolve(name: str | os.PathLike) -> Path | None:
    """The file of bundled scenario ``name``, or None when ``name`` is not one.

    Only a bare name (``paper-sinusoid``, no folder, no ``.yaml``) is a bundled name;
    callers try it as a file first (docs/reference.md: a bundled name works when no such file
    exists).
    """
    text = os.fspath(name)
    if not _NAME.fullmatch(text) or text not in names():
        return None
    return folder() / f"{text}{SUFFIX}"


def locate(path_or_name: str | os.PathLike) -> tuple[Path, str | None]:
    """The file a command's ``SCENARIO`` argument names, and the bundled name it was chosen
    by (None when it was not a bundled one).

    In this order (docs/reference.md): an existing file of that path; for a bare name
    (``paper-sinusoid``), ``./NAME.yaml`` in the current folder (a copy from ``hpa init``,
    perhaps edited, wins over the original); the bundled scenario of that name. Otherwise
    the path itself (whose reading then fails with "no such file").
    """
    path = Path(path_or_name)
    if path.exists() or path.is_symlink():
        return path, None
    text = os.fspath(path_or_name)
    if _NAME.fullmatch(text):
        here = Path(f"{text}{SUFFIX}")
        if here.exists() or here.is_symlink():
            return here, None
        found = resolve(text)
        if found is not None:
            return found, text
    return path, None


def note(path_or_name: str | os.PathLike) -> str | None:
    """The line that says which scenario a bare name ran: this folder's ``NAME.yaml`` or
    the bundled one (None for a path, or a name that names nothing)."""
    text = os.fspath(path_or_name)
    path = Path(text)
    if not _NAME.fullmatch(text) or path.exists() or path.is_symlink():
        return None
    found, bundled = locate(text)
    if bundled is not None:
        return f"scenario {text}: the bundled one ({found})"
    if found != path:
        shadowed = (" (this folder's file, not the bundled scenario of that name)"
                    if resolve(text) is not None else "")
        return f"scenario {text}: ./{found}{shadowed}"
    return None


def describe(name: str) -> str:
    """One line on what bundled scenario ``name`` shows: its ``description:`` field, else
    the first line of its top comment."""
    import yaml

    path = resolve(name)
    if path is None:
        raise KeyError(name)
    text = path.read_text(encoding="utf-8")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        data = None
    if isinstance(data, dict) and isinstance(data.get("description"), str):
        return " ".join(data["description"].split())
    for line in text.splitlines():
        if line.startswith("#"):
            return line.lstrip("#").strip()
    return ""


def unknown(name: str) -> str:
    """The message for a name that is no bundled scenario, naming the available ones."""
    return (f"{name}: no bundled scenario of that name; available: {', '.join(names())} "
            f"(hpa scenarios describes them)")


def not_found_hint(name: str | os.PathLike) -> str:
    """What to add to "no such file" for ``name``: the bundled names when it looks like one."""
    text = os.fspath(name)
    if not _NAME.fullmatch(text) or not names():
        return ""
    return f", and no bundled scenario of that name (available: {', '.join(names())})"
