"""Storage functions of the chamber and the exergy power flow (docs/physics.md §7-8, P32-P56).

Every function takes floats or numpy arrays (broadcasting) for ``m`` kg, ``T`` K and ``x``
m; ``F0 = Patm Ap`` N is the atmosphere's force on the piston, ``L0`` m the dead length,
``T0`` K the ambient temperature. Energies are in J, powers in W.
"""

from __future__ import annotations

import numpy as np


def _cv(R, gamma):
    return R / (gamma - 1.0)


def dead_length(m, T0, R, F0):
    """Dead-state length ``L0 + xbar = m R T0 / F0`` m (docs/physics.md §7)."""
    return m * R * T0 / F0


def excess(r):
    """``phi(r) = r - 1 - ln r >= 0`` for ``r > 0``, 0 only at ``r = 1`` (docs/physics.md §7).

    Evaluated as ``d - log1p(d)`` with ``d = r - 1``: ``log1p(d) <= d`` holds for the
    rounded result too (``d`` is a float and the exact logarithm lies below it), so the
    value is never negative by round-off, and it keeps its relative accuracy near ``r = 1``
    where the textbook form cancels to noise of either sign.
    """
    d = r - 1.0
    return d - np.log1p(d)


def exergy(m, T, x, *, R, gamma, T0, F0, L0):
    """Exergy ``W_ex`` J of the chamber air (the paper's Theorem 1, docs/physics.md §7).

        W_ex = m cv (T - T0) - m T0 [cv ln(T/T0) + R ln((L0+x)/(L0+xbar))] + F0 (x - xbar)

    evaluated in the equal form ``m cv T0 phi(T/T0) + F0 (L0+xbar) phi((L0+x)/(L0+xbar))``
    (:func:`excess`; ``m R T0 = F0 (L0+xbar)``): a sum of two terms that are >= 0 as
    computed, so ``W_ex`` at the ambient state is 0, never ``-1e-15`` J by round-off.
    """
    cv = _cv(R, gamma)
    lbar = dead_length(m, T0, R, F0)
    return m * cv * T0 * excess(T / T0) + F0 * lbar * excess((L0 + x) / lbar)


def adiabatic(m, T, x, *, R, gamma, F0, L0):
    """Adiabatic storage ``W_adb`` J: work to force equilibrium along an adiabat (§7).

        (L0 + xa)^gamma = m R T (L0+x)^(gamma-1) / F0
        W_adb = m cv T [1 - ((L0+x)/(L0+xa))^(gamma-1)] - F0 (xa - x)

    evaluated in the equal form ``F0 (L0+xa) [phi(q) + (expm1(y) - y) / (gamma-1)]`` with
    ``q = (L0+x)/(L0+xa)`` and ``y = -(gamma-1) ln q`` (docs/physics.md §7): both terms are
    >= 0 as computed (:func:`excess`; ``expm1(y) >= y``), so round-off never makes it
    negative.
    """
    k = gamma - 1.0
    length = L0 + x
    la = (m * R * T * length ** k / F0) ** (1.0 / gamma)
    q = length / la
    y = -k * np.log(q)
    return F0 * la * (excess(q) + (np.expm1(y) - y) / k)


def isothermal(m, T, x, *, R, F0, L0):
    """Isothermal storage ``W_iso`` J at the current temperature (docs/physics.md §7).

        L0 + xi = m R T / F0,   W_iso = m R T ln((L0+xi)/(L0+x)) - F0 (xi - x)

    evaluated in the equal form ``F0 (L0+xi) phi((L0+x)/(L0+xi))`` (:func:`excess`), >= 0
    as computed; at ``T = T0`` it is the exergy's mechanical term, so ``W_ex = W_iso`` there.
    """
    li = m * R * T / F0
    return F0 * li * excess((L0 + x) / li)


def specific_exergy(m, T, x, *, R, gamma, T0, F0, L0):
    """``e_m = dW_ex/dm`` J/kg at fixed T and x (docs/physics.md §8).

        e_m = cv (T - T0) - T0 [cv ln(T/T0) + R ln((L0+x)/(L0+xbar))]
    """
    cv = _cv(R, gamma)
    lbar = dead_length(m, T0, R, F0)
    return cv * (T - T0) - T0 * (cv * np.log(T / T0) + R * np.log((L0 + x) / lbar))


def flow_exergy_power(mdot_in, mdot_out, T_in, m, T, x, *, R, gamma, T0, F0, L0):
    """Exergy power ``Pi_flow`` W carried in by the valve (docs/physics.md §8, P56).

        Pi_flow = mdot_in [(1 - T0/T)(cp Tin - cv T) + e_m] - mdot_out [(1 - T0/T) R T + e_m]
    """
    cv = _cv(R, gamma)
    cp = gamma * cv
    em = specific_exergy(m, T, x, R=R, gamma=gamma, T0=T0, F0=F0, L0=L0)
    carnot = 1.0 - T0 / T
    return mdot_in * (carnot * (cp * T_in - cv * T) + em) - mdot_out * (carnot * R * T + em)


def heat_exergy_power(Q, T, T0):
    """Exergy power ``Q (1 - T0/T)`` W of heat ``Q`` W into gas at ``T`` K (docs/physics.md §8).

    With ``Q = Kh (T0 - T)`` it equals ``-Kh (T - T0)^2 / T <= 0``: heat only destroys exergy.
    """
    return Q * (1.0 - T0 / T)
