"""The one place that maps controller names to classes: bundled, plug-ins and registered.

Every controller comes from a declaration, never from a scenario: the bundled ones and
the plug-ins from the entry points of the group ``amplifier.controllers``
(:mod:`amplifier.controllers.declared`), a notebook's from :func:`register`. Each class is
imported on first use (``module:Class``, as its entry point names it) and checked against
the interface (:mod:`amplifier.controllers.checks`). A name is one controller: a plug-in
that declares a bundled controller's name, or one another plug-in declares too, makes that
name unusable (it is listed with the clash, and using it is refused) rather than
shadowing either. The names are the bundled controllers in name order, then the plug-ins
in name order, then the registered ones in the order registered.

A controller that cannot be used (it fails to import, breaks the interface, or its name
clashes) stays in :func:`names`, so that a scenario naming it gets its problem
(:class:`PluginError`) rather than "unknown controller"; :func:`entries` gives each with
its problem for ``hpa list``.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path

from pydantic import BaseModel

from amplifier.controllers import checks, declared
from amplifier.controllers.base import Controller, PlantInfo

GROUP = declared.GROUP


class PluginError(ValueError):
    """A controller that cannot be used: one line naming it, where it comes from and why
    (the command line exits 2 with it)."""


@dataclass
class Entry:
    """One registered name.

    Attributes
    ----------
    name : str
        The controller's name, as scenarios write it (``type:``).
    target : str
        Where its class lives (``module:Class``), or the registered class's qualified name.
    origin : str
        ``"bundled"``, ``"plug-in DIST VERSION"`` or ``"registered"``.
    problem : str or None
        Why it cannot be used (set once loaded, or from the start for a clash).
    """

    name: str
    target: str
    origin: str
    problem: str | None = None
    load: object = field(default=None, repr=False)
    cls: type | None = field(default=None, repr=False)

    @property
    def label(self) -> str:
        """``'NAME' (ORIGIN, TARGET)`` for messages; the origin alone for a bundled one."""
        if self.origin == "bundled":
            return f"{self.name!r}"
        return f"{self.name!r} ({self.origin}, {self.target})"


_LOCK = threading.RLock()
_ENTRIES: dict[str, Entry] | None = None
_REGISTERED: dict[str, type[Controller]] = {}
_SOURCE = ""


def _package_dir() -> Path:
    import amplifier

    return Path(amplifier.__file__).resolve().parent


def _discover() -> dict[str, Entry]:
    """Every declared controller, by name (read once per process; :func:`refresh`)."""
    global _SOURCE
    found, _SOURCE = declared.bundled(_package_dir())
    entries: dict[str, Entry] = {}
    for d in sorted(found, key=lambda d: d.name):
        entries[d.name] = Entry(d.name, d.target, "bundled", load=d.entry_point.load)
    for d in declared.plugins():
        if d.name in entries:
            _clash(entries[d.name], d.origin, d.target)
            continue
        entries[d.name] = Entry(d.name, d.target, d.origin, load=d.entry_point.load)
    for name, cls in _REGISTERED.items():
        entries.setdefault(name, _registered_entry(cls))
    return entries


def _clash(entry: Entry, origin: str, target: str) -> None:
    """Mark ``entry``'s name as declared twice: neither declaration is used."""
    first = "bundled with amplifier" if entry.origin == "bundled" else \
        f"declared by {entry.origin} ({entry.target})"
    entry.problem = (f"controller {entry.name!r} is {first} and declared again by {origin} "
                     f"({target}): a name is one controller, so neither is used; uninstall "
                     f"one of them or rename its entry point")
    entry.cls = None


def _entries() -> dict[str, Entry]:
    global _ENTRIES
    with _LOCK:
        if _ENTRIES is None:
            _ENTRIES = _discover()
        return _ENTRIES


def refresh() -> None:
    """Read the declarations again (after installing a plug-in in a running process)."""
    global _ENTRIES
    with _LOCK:
        _ENTRIES = None


def source() -> str:
    """Where the bundled controllers were declared (a pyproject.toml, or the installed
    distribution), or why none were found."""
    _entries()
    return _SOURCE


def names() -> list[str]:
    """Every controller name, usable or not: bundled, plug-ins, registered."""
    return list(_entries())


def bundled() -> list[str]:
    """The names of the controllers that ship with amplifier, in name order."""
    return [n for n, e in _entries().items() if e.origin == "bundled"]


def _load(entry: Entry) -> None:
    if entry.cls is not None or entry.problem is not None:
        return
    try:
        cls = entry.load()
    except (Exception, SystemExit) as exc:  # a plug-in's import: its problem, one line
        entry.problem = (f"controller {entry.label} fails to import: "
                         f"{type(exc).__name__}: {_first_line(exc)}")
        return
    problems = checks.class_problems(cls, entry.name)
    if problems:
        entry.problem = f"controller {entry.label}: " + "; ".join(problems)
        return
    entry.cls = cls


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else "(no message)"


def entries() -> list[Entry]:
    """Every controller, loaded (``problem`` set where it cannot be used), for ``hpa list``."""
    with _LOCK:
        found = list(_entries().values())
        for e in found:
            _load(e)
        return found


def problem(name: str) -> str | None:
    """Why controller ``name`` cannot be used, or None (``KeyError`` if there is none)."""
    with _LOCK:
        entry = _entries()[name]
        _load(entry)
        return entry.problem


def get(name: str) -> type[Controller]:
    """The controller class registered as ``name``.

    Raises
    ------
    KeyError
        If no controller has that name.
    PluginError
        If it cannot be used (fails to import, breaks the interface, clashes).
    """
    with _LOCK:
        entry = _entries()[name]
        _load(entry)
        if entry.problem is not None:
            raise PluginError(entry.problem)
        return entry.cls


def config_model(name: str) -> type[BaseModel]:
    """The pydantic model of the scenario keys of controller ``name`` (as :func:`get`)."""
    return get(name).Config


def label(name: str) -> str:
    """How messages name controller ``name``: ``'NAME'``, with its origin and class for a
    plug-in or a registered one."""
    entry = _entries().get(name)
    return repr(name) if entry is None else entry.label


def origin(name: str) -> str:
    """``"bundled"``, ``"plug-in DIST VERSION"`` or ``"registered"``."""
    return _entries()[name].origin


def build(config: BaseModel, plant: PlantInfo, base_dir=None) -> Controller:
    """Instantiate the controller that ``config`` (a validated ``Config``) describes.

    Raises :class:`PluginError` when its constructor fails or what it built breaks the
    interface (:func:`amplifier.controllers.checks.instance_problems`)."""
    name = config.type
    cls = get(name)
    entry = _entries()[name]
    try:
        ctl = cls(config, plant, base_dir)
    except Exception as exc:
        raise PluginError(f"controller {entry.label} failed to start: "
                          f"{type(exc).__name__}: {_first_line(exc)}") from exc
    problems = checks.instance_problems(ctl)
    if problems:
        raise PluginError(f"controller {entry.label}: " + "; ".join(problems))
    return ctl


def _registered_entry(cls: type) -> Entry:
    target = f"{getattr(cls, '__module__', '?')}.{getattr(cls, '__qualname__', cls)!s}"
    return Entry(cls.name, target, "registered", cls=cls)


def register(cls: type[Controller]) -> type[Controller]:
    """Register controller class ``cls`` under its ``name`` in this process (a notebook's
    controller); returns ``cls``, so it serves as a class decorator.

    Registering a class again under a name it registered before replaces it (a cell run
    again). The class is checked as a plug-in's is.

    Raises
    ------
    TypeError
        If ``cls`` is not a controller class.
    ValueError
        If it breaks the interface, or its name is a bundled controller's or a plug-in's.
    """
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise TypeError(f"register_controller: expected a subclass of "
                        f"amplifier.controllers.base.Controller, got {cls!r}")
    name = cls.name
    if not isinstance(name, str) or not name:
        raise ValueError(f"register_controller: {cls.__qualname__} has no name (set the "
                         f"class attribute name)")
    problems = checks.class_problems(cls, name)
    if problems:
        raise ValueError(f"register_controller: {name!r}: " + "; ".join(problems))
    with _LOCK:
        entries = _entries()
        held = entries.get(name)
        if held is not None and held.origin != "registered":
            what = "a bundled controller" if held.origin == "bundled" else held.origin
            raise ValueError(f"register_controller: {name!r} is already {what}'s name "
                             f"({held.target}): choose another name")
        _REGISTERED[name] = cls
        entries[name] = _registered_entry(cls)
    return cls


def unregister(name: str) -> None:
    """Forget a controller registered with :func:`register` (``KeyError`` if none)."""
    with _LOCK:
        del _REGISTERED[name]
        _entries().pop(name, None)
