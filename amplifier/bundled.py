"""The bundled scenarios: package data in ``amplifier/scenarios/`` (docs/reference.md).

A wheel carries them, so they work outside a clone of the repository (a clone also has
the top-level ``scenarios`` link to the same folder). This module lists them
(:func:`names`, :func:`describe`), resolves a bundled name to its file
(:func:`resolve`, used by :func:`amplifier.scenario.load` when no file of that name
exists), and brings the commands ``hpa scenarios`` and ``hpa init NAME [DIR]``.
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
