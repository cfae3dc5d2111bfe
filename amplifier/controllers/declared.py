"""Where the controllers are declared: entry points of the group ``amplifier.controllers``.

A controller is declared by an entry point ``name = "module:Class"`` in the group
:data:`GROUP` of an installed distribution (``[project.entry-points."amplifier.controllers"]``
in its ``pyproject.toml``, docs/writing-controllers.md). This package declares its bundled
controllers the same way, and which declaration counts as *bundled* is defined by the copy
of ``amplifier`` that is imported, whatever else is installed:

1. a source tree: the imported package's folder sits beside a ``pyproject.toml`` whose
   project is ``amplifier`` (a checkout, installed editable or not installed at all, as
   pytest's ``pythonpath = ["."]`` imports it): that file's table;
2. else an installed distribution named ``amplifier`` whose files hold the imported package
   (a wheel): its metadata's entry points;
3. else none (a copy with neither: :func:`bundled` says why).

The entry points of a distribution named ``amplifier`` are never read as plug-ins: they
are this package's own, or another copy's (stale metadata of an earlier install). Every
other distribution's entry points in the group are plug-ins (:func:`plugins`). Nothing is
imported here; :mod:`amplifier.controllers.registry` loads what these name.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

GROUP = "amplifier.controllers"
"""The entry-point group of controllers."""

PACKAGE = "amplifier"
"""The distribution (and import) name of this package."""


@dataclass(frozen=True)
class Declaration:
    """One declared controller: an entry point and who declared it.

    Attributes
    ----------
    entry_point : importlib.metadata.EntryPoint
        ``name = "module:Class"`` in :data:`GROUP`; ``.load()`` imports the class.
    origin : str
        ``"bundled"``, or ``"plug-in DIST VERSION"`` for another distribution's.
    """

    entry_point: metadata.EntryPoint
    origin: str

    @property
    def name(self) -> str:
        """The controller's name (the entry point's)."""
        return self.entry_point.name

    @property
    def target(self) -> str:
        """Where the class lives, ``module:Class``."""
        return self.entry_point.value


def normalized(name: str) -> str:
    """A distribution name as packaging compares them (PEP 503: ``-_.`` runs become ``-``,
    lower case)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _entry_points(table: dict) -> list[metadata.EntryPoint]:
    return [metadata.EntryPoint(name=str(n), value=str(v), group=GROUP)
            for n, v in table.items()]


def source_tree_table(package_dir: Path) -> list[metadata.EntryPoint] | None:
    """The entry points of :data:`GROUP` in the ``pyproject.toml`` beside ``package_dir``
    (rule 1 of the module docstring), or ``None`` when there is no such file of project
    ``amplifier`` (an unreadable file counts as none)."""
    path = package_dir.parent / "pyproject.toml"
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None
    project = doc.get("project")
    if not isinstance(project, dict) or normalized(str(project.get("name", ""))) != PACKAGE:
        return None
    table = (project.get("entry-points") or {}).get(GROUP) or {}
    return _entry_points(table) if isinstance(table, dict) else []


def _holds(dist: metadata.Distribution, package_dir: Path) -> bool:
    """Whether ``dist``'s files hold the package imported from ``package_dir``."""
    try:
        init = Path(dist.locate_file(f"{PACKAGE}/__init__.py"))
        return init.resolve() == (package_dir / "__init__.py").resolve()
    except (OSError, TypeError, ValueError, NotImplementedError):
        return False


def bundled(package_dir: Path, distributions=None) -> tuple[list[Declaration], str]:
    """The bundled controllers' declarations, and where they were read.

    Parameters
    ----------
    package_dir : Path
        The folder of the imported ``amplifier`` package.
    distributions : iterable of importlib.metadata.Distribution, optional
        The installed distributions named ``amplifier`` (default: those on ``sys.path``).

    Returns
    -------
    (declarations, source)
        ``source`` names the file or distribution read; with no declarations found it
        says why (rule 3 of the module docstring).
    """
    table = source_tree_table(package_dir)
    if table is not None:
        where = f"{package_dir.parent / 'pyproject.toml'}"
    else:
        if distributions is None:
            distributions = metadata.distributions(name=PACKAGE)
        dist = next((d for d in distributions if _holds(d, package_dir)), None)
        if dist is None:
            return [], (f"the amplifier package at {package_dir} has neither a pyproject.toml "
                        f"beside it nor installed metadata: install it (pip install) to get "
                        f"its bundled controllers")
        table = [ep for ep in dist.entry_points if ep.group == GROUP]
        where = f"the installed distribution {PACKAGE} {dist.version}"
    return [Declaration(ep, "bundled") for ep in table], where


def plugins(entry_points=None) -> list[Declaration]:
    """The plug-ins: entry points of :data:`GROUP` of every installed distribution but
    ``amplifier`` (default: those ``importlib.metadata`` finds on ``sys.path``), by name."""
    if entry_points is None:
        entry_points = metadata.entry_points(group=GROUP)
    found = []
    for ep in entry_points:
        dist = getattr(ep, "dist", None)
        dist_name = dist.metadata["Name"] if dist is not None else None
        if dist_name is not None and normalized(dist_name) == PACKAGE:
            continue
        origin = (f"plug-in {dist_name} {dist.version}" if dist_name is not None
                  else "plug-in (unknown distribution)")
        found.append(Declaration(ep, origin))
    return sorted(found, key=lambda d: (d.name, d.origin))
