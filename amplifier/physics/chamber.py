"""Chamber mass and energy balance and heat-transfer models (docs/physics.md §4, P2-P4).

Heat-transfer model codes (used in the flat parameter vector of :mod:`amplifier.plant`):
``ADIABATIC`` (Kh = 0), ``CONDUCTIVE`` (constant Kh W/K), ``WALL`` (h W/(m^2 K) times the
wetted wall area, so Kh changes with x) and ``ISOTHERMAL`` (Kh -> inf: T stays at T0 and
Q is whatever keeps it there).
"""

from __future__ import annotations

import math

ADIABATIC = 0
CONDUCTIVE = 1
WALL = 2
ISOTHERMAL = 3
HEAT_MODELS = {"adiabatic": ADIABATIC, "conductive": CONDUCTIVE, "wall": WALL,
               "isothermal": ISOTHERMAL}


def volume(x: float, A1: float, L0: float) -> float:
    """Chamber volume ``A1 (L0 + x)`` m^3 from position x m, area A1 m^2, dead length L0 m (§1)."""
    return A1 * (L0 + x)


def wall_area(x: float, A1: float, bore: float, L0: float) -> float:
    """Wetted wall area ``2 A1 + pi D (L0 + x)`` m^2 of the chamber (docs/physics.md §4)."""
    return 2.0 * A1 + math.pi * bore * (L0 + x)


def conductance(model: int, k: float, x: float, A1: float, bore: float, L0: float) -> float:
    """Heat-transfer conductance Kh W/K (docs/physics.md §4, P4).

    ``k`` is Kh W/K for ``CONDUCTIVE`` and the film coefficient h W/(m^2 K) for ``WALL``.
    ``ISOTHERMAL`` returns ``inf``; its heat is found by :func:`balance` instead.
    """
    return model_conductance(model, k, wall_area(x, A1, bore, L0) if model == WALL else 0.0)


def model_conductance(model: int, k: float, area: float) -> float:
    """Kh W/K of the heat model ``model`` with coefficient ``k`` (W/K conductive, W/(m^2 K)
    wall) over the wetted ``area`` m^2 (read by ``WALL`` only); ``inf`` isothermal, 0
    adiabatic (docs/physics.md §4)."""
    if model == CONDUCTIVE:
        return k
    if model == WALL:
        return k * area
    if model == ISOTHERMAL:
        return math.inf
    return 0.0


def rod_wall_area(length: float, A2: float, bore: float, rod: float) -> float:
    """Wetted wall area ``2 A2 + pi (D + d) length`` m^2 of the rod-side chamber (§10):
    the annulus ``A2`` m^2 on piston and head, the bore ``D`` m and the rod ``d`` m over the
    chamber's own length ``L2 + stroke - x`` m (docs/physics.md §4, §10)."""
    return 2.0 * A2 + math.pi * (bore + rod) * length


def conductance_rod(model: int, k: float, length: float, A2: float, bore: float,
                    rod: float) -> float:
    """Heat-transfer conductance Kh W/K of the rod-side chamber (docs/physics.md §10).

    The same model and coefficient ``k`` as :func:`conductance` (W/K conductive, W/(m^2 K)
    wall over :func:`rod_wall_area`); ``length`` m is the chamber's own length.
    """
    return model_conductance(model, k,
                             rod_wall_area(length, A2, bore, rod) if model == WALL else 0.0)


def balance(m: float, T: float, x: float, v: float, mdot_in: float, mdot_out: float,
            T_in: float, Kh: float, isothermal: bool, T0: float, A1: float, L0: float,
            R: float, gamma: float):
    """Mass and energy balance of the chamber (docs/physics.md §4, P2-P4).

    Parameters are SI: mass kg, temperature K, position m, velocity m/s, flows kg/s,
    conductance W/K. Returns ``(dm/dt kg/s, dT/dt K/s, Q W)`` with ``Q`` the heat into the
    gas: ``Kh (T0 - T)``, or for the isothermal model the heat that holds ``dT/dt = 0``.

        m cv dT/dt = mdot_in (cp Tin - cv T) - mdot_out R T - P A1 v + Q
    """
    cv = R / (gamma - 1.0)
    cp = gamma * cv
    length = max(L0 + x, 1e-12)
    p_dV = m * R * T * v / length  # P A1 v, W
    work = mdot_in * (cp * T_in - cv * T) - mdot_out * R * T - p_dV
    dm = mdot_in - mdot_out
    if isothermal:
        return dm, 0.0, -work
    Q = Kh * (T0 - T)
    dT = (work + Q) / (max(m, 1e-300) * cv)
    return dm, dT, Q
