"""Where a run came from: its scenario's origin and the versions that computed it.

``report.json``'s ``source`` (docs/reference.md, "The run folder") holds what someone needs
to tell two runs of one scenario name apart, or to repeat one: the scenario file (or the
bundled name it was chosen by), the package version, and the versions of the libraries
whose numbers enter the result (numpy, scipy, numba, python-control) and of Python.
Versions are read from the installed distributions' metadata, without importing them.
"""

from __future__ import annotations

import functools
import platform
from importlib import metadata
from pathlib import Path

from amplifier import __version__

LIBRARIES = ("numpy", "scipy", "numba", "control")
"""The distributions whose versions ``source`` records (None where one is not installed)."""


@functools.lru_cache(maxsize=1)
def _versions() -> tuple[tuple[str, str | None], ...]:
    out: dict[str, str | None] = {}
    for name in LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return tuple(out.items())


def library_versions() -> dict[str, str | None]:
    """``{distribution: version}`` for :data:`LIBRARIES` (None when not installed), read
    once per process."""
    return dict(_versions())


def source(s) -> dict:
    """``report.json``'s ``source`` for scenario ``s``.

    Returns
    -------
    dict
        ``scenario``: the file the scenario was read from, absolute (``<scenario>`` for
        one built in memory); ``bundled``: the bundled
        name it was chosen by, else None; ``amplifier``: this package's version; one key
        per :data:`LIBRARIES` entry; ``python``: the interpreter's version.
    """
    path = Path(getattr(s, "source", "<scenario>"))
    return {"scenario": str(path.absolute()) if path.is_file() else str(path),
            "bundled": getattr(s, "bundled", None),
            "amplifier": __version__, **library_versions(),
            "python": platform.python_version()}
