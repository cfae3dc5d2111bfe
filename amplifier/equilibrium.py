"""Starts at the closed loop's static equilibrium: ``actuator.initial.p`` and
``human.motion.offset`` set to ``equilibrium`` (docs/reference.md, "Starting at the
equilibrium"; docs/physics.md §5, §6).

A scenario keeps the keys as written (its dump, the run folder's ``scenario.yaml`` and
``worst.yaml`` store ``equilibrium``); the numbers are resolved from the scenario as it runs,
after every ``--set``, ``--vary`` and controller choice, by :func:`resolve` where the plant
is assembled (:mod:`amplifier.assemble`, :mod:`amplifier.linear`). So a varied load, arm,
``rho`` or controller moves the start with it, and a replay resolves the same floats.

- :func:`equilibrium_start` is the one place of the formulas;
- :func:`resolve` gives the scenario with the numbers in place of the keys;
- :func:`problems` lists what makes the keys unusable (the scenario's cross-field checks).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterator

from pydantic import BaseModel

from amplifier.schema import EQUILIBRIUM, Chirp, Sine
from amplifier.scenario_errors import dotted, fmt, show

PRESSURE = ("actuator", "initial", "p")
"""Path of the initial chamber pressure key."""
OFFSET = ("human", "motion", "offset")
"""Path of the human's motion offset key."""

Issue = tuple[tuple, str, tuple[tuple, ...]]
"""``(path, message, the paths it depends on)``, as the scenario's cross-field checks."""


def force_ratio(config: BaseModel) -> float | None:
    """The force-scaling ratio ``rho`` of a controller config: its own ``rho``, or, for a
    wrapper, its inner law's (nested wrappers followed down); None where it has none."""
    while config is not None:
        rho = getattr(config, "rho", None)
        if isinstance(rho, (int, float)) and not isinstance(rho, bool):
            return float(rho)
        config = getattr(config, "inner", None)
        if not isinstance(config, BaseModel):
            return None
    return None


@dataclass(frozen=True)
class Start:
    """The static equilibrium of a scenario at ``actuator.initial.x``, at rest, ``t = 0``.

    Attributes
    ----------
    load : float
        Static load N the actuator and the human carry together: minus the environment's
        force at ``x0``, ``v = 0``, ``t = 0`` (weights of carried masses, springs and walls
        at ``x0``) and the end stop's force there.
    rho : float
        The running controller's force-scaling ratio.
    Fh, Fa : float
        The human's share ``load / (rho + 1)`` N and the actuator's ``rho load / (rho + 1)`` N.
    p : float
        Chamber pressure Pa at which the actuator force is ``Fa`` at rest (§5: ``Fa = P A1 -
        Patm Ap``; double-acting §10: ``Fa = P1 A1 - P2 A2 - Patm Ar`` at the given rod-side
        pressure ``P2``).
    offset : float or None
        The motion's offset m at which the human's static force at ``t = 0``, ``K (x_d(0) -
        x0)``, is ``Fh`` (None without an impedance human of non-zero stiffness).
    """

    load: float
    rho: float
    Fh: float
    Fa: float
    p: float
    offset: float | None


def equilibrium_start(s: Any) -> Start | None:
    """The static equilibrium start of scenario ``s`` (None if its controller has no ``rho``).

    At rest at ``x0 = actuator.initial.x`` the closed loop of docs/physics.md §6,
    ``ML dv/dt = (rho+1) Fh + Fe``, balances when ``(rho + 1) Fh = L`` with ``L = -(Fe +
    F_stop)`` the static load at ``x0`` (``v = 0``, ``t = 0``; Fe from
    :func:`amplifier.environment.forces`). The human carries ``Fh = L/(rho+1)`` and the
    actuator ``Fa = rho Fh``: for every virtual mass ``Fa* = rho Fh`` there. The chamber
    pressure that gives ``Fa`` (docs/physics.md §5, ``Fa = P A1 - Patm Ap``) is
    ``P = Patm Ap/A1 + Fa/A1``; double-acting (§10, ``Fa = P1 A1 - P2 A2 - Patm Ar``,
    ``P2`` the given ``initial.p_rod`` or ``ambient.p``) ``P1 = (Fa + P2 A2 + Patm Ar)/A1``.
    The impedance human's static force at ``t = 0`` is ``K (x_d(0) - x0)`` with
    ``x_d(0) = offset + (x_d(0) - offset)`` (0 for a sine of phase 0 or a chirp), so
    ``offset = x0 + Fh/K - (x_d(0) - offset)``. The human's damping term ``B dx_d/dt(0)``
    is the motion's start, not a static force, and is not part of the balance.

    Operation order: ``benchmarks/campaign.py`` computes the same floats.
    """
    from amplifier import environment, profiles
    from amplifier.physics import mechanics

    rho = force_ratio(s.controller)
    if rho is None:
        return None
    act, patm = s.actuator, s.ambient.p
    x0 = act.initial.x
    f, _, weight = environment.forces(environment.encode(s.environment), x0, 0.0)
    stop = mechanics.end_stop(x0, 0.0, act.stroke, act.end_stop.stiffness,
                              act.end_stop.damping)
    load = float(weight - f - stop)
    fh = load / (rho + 1.0)
    fa = rho * fh
    A1 = act.A1
    if act.double:
        p2 = patm if act.initial.p_rod is None else act.initial.p_rod
        p = (fa + p2 * act.A2 + patm * act.Ar) / A1
    else:
        p = patm * act.Ap / A1 + fa / A1
    offset = None
    h = s.human
    if h.model == "impedance" and h.stiffness > 0.0 and isinstance(h.motion, (Sine, Chirp)):
        shape = h.motion.model_dump()
        kind = shape.pop("type")
        shape["offset"] = 0.0
        start = profiles.evaluate(profiles.encode(kind, shape), 0.0)[0]
        offset = float(x0 + fh / h.stiffness - start)
    return Start(load=load, rho=rho, Fh=fh, Fa=fa, p=float(p), offset=offset)


def uses_keys(s: Any) -> bool:
    """Whether ``s`` sets ``actuator.initial.p`` or ``human.motion.offset`` to ``equilibrium``."""
    return _pressure_key(s) or _offset_key(s)


def _pressure_key(s: Any) -> bool:
    return s.actuator.initial.p == EQUILIBRIUM


def _offset_key(s: Any) -> bool:
    motion = getattr(s.human, "motion", None)
    return getattr(motion, "offset", None) == EQUILIBRIUM


def resolve(s: Any) -> Any:
    """``s`` with the numbers of :func:`equilibrium_start` in place of its ``equilibrium``
    keys (``s`` itself when it has none). The copy is not re-validated: the scenario's
    cross-field checks (:func:`problems`) have already refused a start that is not usable.

    Raises
    ------
    ValueError
        If the keys cannot be resolved (what :func:`problems` reports).
    """
    if not uses_keys(s):
        return s
    issues = problems(s)
    if issues:
        raise ValueError("; ".join(f"{dotted(p)}: {m}" for p, m, _ in issues))
    start = equilibrium_start(s)
    update: dict[str, Any] = {}
    if _pressure_key(s):
        act = s.actuator
        initial = act.initial.model_copy(update={"p": start.p})
        update["actuator"] = act.model_copy(update={"initial": initial})
    if _offset_key(s):
        h = s.human
        motion = h.motion.model_copy(update={"offset": start.offset})
        update["human"] = h.model_copy(update={"motion": motion})
    new = s.model_copy(update=update)
    new._base_dir, new._source = s._base_dir, s._source
    return new


def _walk_offsets(value: Any, path: tuple) -> Iterator[tuple]:
    """Paths of every profile ``offset`` set to ``equilibrium`` inside ``value``."""
    if isinstance(value, (Sine, Chirp)):
        if value.offset == EQUILIBRIUM:
            yield path + ("offset",)
    elif isinstance(value, BaseModel):
        for name in type(value).model_fields:
            yield from _walk_offsets(getattr(value, name), path + (name,))
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            yield from _walk_offsets(item, path + (i,))


def problems(s: Any) -> list[Issue]:
    """What makes the ``equilibrium`` keys of ``s`` unusable, one issue each (empty if none).

    The keys need a controller with a force-scaling ratio ``rho`` (each of ``controllers:``
    too, which ``hpa compare`` runs), an impedance human of non-zero stiffness whose motion
    is a sine or a chirp for the offset, and a pressure ``0 < P <= supply.p``: a start the
    valve cannot reach is refused, never clamped.
    """
    issues: list[Issue] = []
    for path in _walk_offsets(s, ()):
        if path != OFFSET:
            issues.append((path, f"{EQUILIBRIUM!r} applies to {dotted(OFFSET)} (an impedance "
                           "human's motion) and actuator.initial.p only; give a number",
                           (path,)))
    keys = [k for k, used in ((PRESSURE, _pressure_key(s)), (OFFSET, _offset_key(s))) if used]
    if not keys:
        return issues
    entries = [(("controller",), s.controller)]
    entries += [(("controllers", i), c) for i, c in enumerate(s.controllers or ())]
    missing = [(prefix, c) for prefix, c in entries if force_ratio(c) is None]
    for prefix, c in missing:
        for key in keys:
            issues.append((key, f"{EQUILIBRIUM!r} needs a controller with a force-scaling "
                           f"ratio rho (the share rho/(rho+1) of the load), but {dotted(prefix)} "
                           f"is {c.type!r}, which has none; give a number", (key, prefix)))
    if missing and missing[0][0] == ("controller",):
        return issues
    start = equilibrium_start(s)
    if OFFSET in keys:
        h = s.human
        if h.stiffness <= 0.0:
            issues.append((OFFSET, f"{EQUILIBRIUM!r} needs human.stiffness > 0 N/m (the "
                           f"offset where K (offset - x0) carries the human's share), got "
                           f"{show(h.stiffness)}", (OFFSET, ("human", "stiffness"))))
    if PRESSURE in keys:
        where = (f"the static load {start.load:.6g} N at actuator.initial.x = "
                 f"{fmt(s.actuator.initial.x)} m with rho {fmt(start.rho)}")
        if not math.isfinite(start.p) or not start.p > 0.0:
            issues.append((PRESSURE, f"{EQUILIBRIUM!r} gives p = {start.p:.6g} Pa for {where}: "
                           "must be > 0 Pa; give a number", (PRESSURE,)))
        elif start.p > s.supply.p:
            issues.append((PRESSURE, f"{EQUILIBRIUM!r} gives p = {start.p:.6g} Pa for {where}: "
                           f"above supply.p ({fmt(s.supply.p)} Pa), the valve cannot fill the "
                           "chamber to it", (PRESSURE, ("supply", "p"))))
    return issues
