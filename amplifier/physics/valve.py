"""Valve mass flow: orifice (P5), ISO 6358, laminar region, 3-way valve (docs/physics.md §3).

All functions take floats. Pressures are absolute (Pa), temperatures in K, areas in m^2,
mass flows in kg/s. ``flow_*`` functions return the flow from the higher to the lower
pressure (always >= 0); :func:`three_way` assigns it to in/out of the chamber.
"""

from __future__ import annotations

import math

ISO_RHO0 = 1.185
"""Reference density of ISO 6358, kg/m^3."""
ISO_T0 = 293.15
"""Reference temperature of ISO 6358, K."""
R_LAMINAR = 0.999
"""Pressure ratio above which the flow is taken linear in ``1 - r`` (docs/physics.md §3)."""


def critical_ratio(gamma: float) -> float:
    """Critical pressure ratio ``(2/(gamma+1))^(gamma/(gamma-1))`` (0.528 for air), docs/physics.md §3."""
    return (2.0 / (gamma + 1.0)) ** (gamma / (gamma - 1.0))


def choked_flow_function(gamma: float) -> float:
    """``(2/(gamma+1))^((gamma+1)/(2(gamma-1)))`` (0.5787 for air): the choked orifice flow
    per unit ``Cf A Pu sqrt(gamma / (R Tu))``, docs/physics.md §3 (P5)."""
    return (2.0 / (gamma + 1.0)) ** ((gamma + 1.0) / (2.0 * (gamma - 1.0)))


def _orifice_unit(r: float, gamma: float, R: float, Tu: float, pcr: float,
                  psi: float = 0.0) -> float:
    """Orifice flow per unit ``Cf A Pu`` (kg/(s m^2 Pa)) at ratio ``r`` without the laminar region.

    ``psi`` is :func:`choked_flow_function` of ``gamma`` when the caller has it (``<= 0``:
    computed here; a power costs as much as the rest of the flow).
    """
    if r <= pcr:
        if psi <= 0.0:
            psi = choked_flow_function(gamma)
        return math.sqrt(gamma / (R * Tu)) * psi
    e = r ** (1.0 / gamma)
    arg = e * (e - r)  # r^(2/gamma) - r^((gamma+1)/gamma), one power
    return math.sqrt(2.0 * gamma / ((gamma - 1.0) * R * Tu) * max(arg, 0.0))


def orifice_flow(pu: float, pd: float, Tu: float, area: float, Cf: float, gamma: float,
                 R: float, pcr: float, r_lam: float = R_LAMINAR, psi: float = 0.0) -> float:
    """Orifice mass flow kg/s from upstream ``pu`` Pa, ``Tu`` K to downstream ``pd`` Pa (P5).

    ``area`` m^2 is the geometric opening, ``Cf`` the discharge coefficient, ``pcr`` the
    critical ratio, ``psi`` optionally :func:`choked_flow_function` of ``gamma``. ``pd > pu``
    gives 0 (callers orient the flow). Above ``r_lam`` the flow
    is linear in ``1 - r`` and meets the compressible branch continuously (docs/physics.md §3).
    """
    if area <= 0.0 or pu <= 0.0 or pd >= pu:
        return 0.0
    Tu = max(Tu, 1e-3)
    r = max(pd / pu, 0.0)
    k = Cf * area * pu
    if r > r_lam:
        return k * _orifice_unit(r_lam, gamma, R, Tu, pcr, psi) * (1.0 - r) / (1.0 - r_lam)
    return k * _orifice_unit(r, gamma, R, Tu, pcr, psi)


def iso6358_flow(pu: float, pd: float, Tu: float, C: float, b: float, scale: float = 1.0,
                 r_lam: float = R_LAMINAR) -> float:
    """ISO 6358 mass flow kg/s with sonic conductance ``C`` m^3/(s Pa), critical ratio ``b``.

    ``scale`` in [0, 1] is the valve opening (conductance scales with area). A laminar
    region above ``r_lam`` removes the infinite slope at ``r = 1`` (docs/physics.md §3).
    """
    if scale <= 0.0 or pu <= 0.0 or pd >= pu:
        return 0.0
    Tu = max(Tu, 1e-3)
    r = max(pd / pu, 0.0)
    k = scale * C * ISO_RHO0 * pu * math.sqrt(ISO_T0 / Tu)
    if r <= b:
        return k
    if r > r_lam:
        base = math.sqrt(max(1.0 - ((r_lam - b) / (1.0 - b)) ** 2, 0.0))
        return k * base * (1.0 - r) / (1.0 - r_lam)
    return k * math.sqrt(max(1.0 - ((r - b) / (1.0 - b)) ** 2, 0.0))


def port_flow(p_source: float, T_source: float, p_chamber: float, T_chamber: float,
              opening: float, model: int, c1: float, c2: float, gamma: float, R: float,
              pcr: float, psi: float = 0.0) -> float:
    """Signed flow into the chamber through one port, kg/s (positive in).

    ``model`` 0 is the orifice (``c1 = Cf``, ``c2 = area_max`` m^2), 1 is ISO 6358 (``c1 = C``,
    ``c2 = b``). ``opening`` in [0, 1]. Flow reverses when the chamber pressure exceeds the
    source's; outflow leaves at the chamber temperature (docs/physics.md §3).
    """
    if opening <= 0.0:
        return 0.0
    if p_source >= p_chamber:
        pu, pd, Tu, sign = p_source, p_chamber, T_source, 1.0
    else:
        pu, pd, Tu, sign = p_chamber, p_source, T_chamber, -1.0
    if model == 0:
        return sign * orifice_flow(pu, pd, Tu, opening * c2, c1, gamma, R, pcr, R_LAMINAR, psi)
    return sign * iso6358_flow(pu, pd, Tu, c1, c2, opening)


def three_way(a: float, p: float, T: float, ps: float, Ts: float, patm: float, T0: float,
              model: int, c1: float, c2: float, gamma: float, R: float, pcr: float,
              psi: float = 0.0):
    """3-way proportional valve (docs/physics.md §3).

    ``a`` in [-1, 1] is the spool opening: ``a > 0`` connects the chamber to the supply
    (``ps`` Pa, ``Ts`` K), ``a < 0`` to the exhaust at ``patm`` Pa (air drawn back in comes
    at ambient ``T0`` K). Returns ``(mdot_in, mdot_out, T_in)``: flows kg/s, both ``>= 0``,
    and the temperature K of the entering air.
    """
    if a >= 0.0:
        q = port_flow(ps, Ts, p, T, min(a, 1.0), model, c1, c2, gamma, R, pcr, psi)
        T_in = Ts
    else:
        q = port_flow(patm, T0, p, T, min(-a, 1.0), model, c1, c2, gamma, R, pcr, psi)
        T_in = T0
    if q >= 0.0:
        return q, 0.0, T_in
    return 0.0, -q, T_in


def opening_for_flow(mdot: float, p: float, T: float, ps: float, Ts: float, patm: float,
                     T0: float, model: int, c1: float, c2: float, gamma: float, R: float,
                     pcr: float, psi: float = 0.0) -> float:
    """The spool opening in [-1, 1] whose net flow into the chamber is ``mdot`` kg/s.

    Flow is proportional to opening for both valve forms, so the inverse is one division;
    the result is saturated at the valve limits. Used by flow-inversion controllers.
    """
    if mdot > 0.0:
        full = port_flow(ps, Ts, p, T, 1.0, model, c1, c2, gamma, R, pcr, psi)
        if full <= 0.0:
            return 1.0 if p < ps else 0.0
        return min(mdot / full, 1.0)
    if mdot < 0.0:
        full = -port_flow(patm, T0, p, T, 1.0, model, c1, c2, gamma, R, pcr, psi)
        if full <= 0.0:
            return -1.0 if p > patm else 0.0
        return -min(-mdot / full, 1.0)
    return 0.0
