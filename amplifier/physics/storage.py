"""Storage functions of the chamber and the exergy power flow (PHYSICS.md §7-8, P32-P56).

Every function takes floats or numpy arrays (broadcasting) for ``m`` kg, ``T`` K and ``x``
m; ``F0 = Patm Ap`` N is the atmosphere's force on the piston, ``L0`` m the dead length,
``T0`` K the ambient temperature. Energies are in J, powers in W.
"""

from __future__ import annotations

import numpy as np


def _cv(R, gamma):
    return R / (gamma - 1.0)


def dead_length(m, T0, R, F0):
    """Dead-state length ``L0 + xbar = m R T0 / F0`` m (PHYSICS.md §7)."""
    return m * R * T0 / F0


def exergy(m, T, x, *, R, gamma, T0, F0, L0):
    """Exergy ``W_ex`` J of the chamber air (the paper's Theorem 1, PHYSICS.md §7).

        W_ex = m cv (T - T0) - m T0 [cv ln(T/T0) + R ln((L0+x)/(L0+xbar))] + F0 (x - xbar)
    """
    cv = _cv(R, gamma)
    length = L0 + x
    lbar = dead_length(m, T0, R, F0)
    return (m * cv * (T - T0) - m * T0 * (cv * np.log(T / T0) + R * np.log(length / lbar))
            + F0 * (length - lbar))


def adiabatic(m, T, x, *, R, gamma, F0, L0):
    """Adiabatic storage ``W_adb`` J: work to force equilibrium along an adiabat (§7).

        (L0 + xa)^gamma = m R T (L0+x)^(gamma-1) / F0
        W_adb = m cv T [1 - ((L0+x)/(L0+xa))^(gamma-1)] - F0 (xa - x)
    """
    cv = _cv(R, gamma)
    length = L0 + x
    la = (m * R * T * length ** (gamma - 1.0) / F0) ** (1.0 / gamma)
    return m * cv * T * (1.0 - (length / la) ** (gamma - 1.0)) - F0 * (la - length)


def isothermal(m, T, x, *, R, F0, L0):
    """Isothermal storage ``W_iso`` J at the current temperature (PHYSICS.md §7).

        L0 + xi = m R T / F0,   W_iso = m R T ln((L0+xi)/(L0+x)) - F0 (xi - x)
    """
    length = L0 + x
    li = m * R * T / F0
    return m * R * T * np.log(li / length) - F0 * (li - length)


def specific_exergy(m, T, x, *, R, gamma, T0, F0, L0):
    """``e_m = dW_ex/dm`` J/kg at fixed T and x (PHYSICS.md §8).

        e_m = cv (T - T0) - T0 [cv ln(T/T0) + R ln((L0+x)/(L0+xbar))]
    """
    cv = _cv(R, gamma)
    lbar = dead_length(m, T0, R, F0)
    return cv * (T - T0) - T0 * (cv * np.log(T / T0) + R * np.log((L0 + x) / lbar))


def flow_exergy_power(mdot_in, mdot_out, T_in, m, T, x, *, R, gamma, T0, F0, L0):
    """Exergy power ``Pi_flow`` W carried in by the valve (PHYSICS.md §8, P56).

        Pi_flow = mdot_in [(1 - T0/T)(cp Tin - cv T) + e_m] - mdot_out [(1 - T0/T) R T + e_m]
    """
    cv = _cv(R, gamma)
    cp = gamma * cv
    em = specific_exergy(m, T, x, R=R, gamma=gamma, T0=T0, F0=F0, L0=L0)
    carnot = 1.0 - T0 / T
    return mdot_in * (carnot * (cp * T_in - cv * T) + em) - mdot_out * (carnot * R * T + em)


def heat_exergy_power(Q, T, T0):
    """Exergy power ``Q (1 - T0/T)`` W of heat ``Q`` W into gas at ``T`` K (PHYSICS.md §8).

    With ``Q = Kh (T0 - T)`` it equals ``-Kh (T - T0)^2 / T <= 0``: heat only destroys exergy.
    """
    return Q * (1.0 - T0 / T)
