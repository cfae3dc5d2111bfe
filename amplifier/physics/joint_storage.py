"""Storage functions of the double-acting actuator's two chambers (docs/physics.md §10).

Chamber 1 (cap side, area ``A1`` m^2, dead length ``L1`` m) has volume ``V1 = A1 (L1 + x)``;
chamber 2 (rod side, annulus ``A2 = A1 - Ar`` m^2, dead length ``L2`` m) has ``V2 = A2 (L2 +
stroke - x)``; the rod (area ``Ar`` m^2) lies in the atmosphere at ``patm`` Pa, so ``F =
patm Ar`` N pulls the piston towards ``-x``. Every function takes floats or numpy arrays
(broadcasting) for the masses ``m1, m2`` kg, temperatures ``T1, T2`` K and the position ``x``
m, and returns J (a float for scalar input). The areas enter through the masses only (a
chamber's state is its mass, temperature and length), so no function takes ``A1`` or ``A2``.

Each storage is the work the two closed chambers deliver on their way to the force balance
of a reference process (isothermal at ``T0``, adiabatic, isothermal at the chambers' own
temperatures). The linear terms of the textbook forms cancel at the balance, so each is
evaluated as a sum of terms that are ``>= 0`` as computed (:func:`amplifier.physics.storage.excess`),
and is 0, never ``-1e-15`` J by round-off, at its own rest state.
"""

from __future__ import annotations

import numpy as np

from amplifier.physics.storage import excess

_NEWTON_ITERATIONS = 60
"""Safeguarded Newton steps for the adiabatic balance (quadratic convergence: 6-8 suffice)."""


def _scalar_or_array(value):
    return float(value) if np.ndim(value) == 0 else value


def balance_length(c1, c2, force, total):
    """Cap-side length ``a = L1 + xbar`` m of the balance ``c1/a - c2/(total - a) = force``.

    ``c1 = m1 R T1`` and ``c2 = m2 R T2`` J (``p V`` of each chamber at the balance's
    temperatures): ``c1 / a`` is chamber 1's force ``p1 A1`` N at cap-side length ``a`` m and
    ``c2 / (total - a)`` chamber 2's ``p2 A2`` N, with ``total = L1 + L2 + stroke`` m; ``force = patm Ar`` N >= 0. The balance is the smaller root of
    ``force a^2 - (force total + c1 + c2) a + c1 total = 0``, evaluated in the form
    ``2 c1 total / (b + sqrt(b^2 - 4 force c1 total))`` that does not cancel (and is
    ``c1 total / (c1 + c2)`` at ``force = 0``); it lies in ``(0, total)`` (docs/physics.md §10).
    """
    b = force * total + c1 + c2
    return 2.0 * c1 * total / (b + np.sqrt(b * b - 4.0 * force * c1 * total))


def exergy(m1, T1, m2, T2, x, *, R, gamma, T0, patm, Ar, L1, L2, stroke):
    """Joint exergy ``W_ex2`` J of the two chambers (docs/physics.md §10).

        W_ex2 = sum_i m_i [cv (Ti - T0) - T0 (cv ln(Ti/T0) + R ln(Vi(x)/Vi(xbar)))]
                + patm Ar (x - xbar)

    with ``xbar`` the balance at ``T0`` (:func:`balance_length`), evaluated in the equal form
    ``sum_i m_i [cv T0 phi(Ti/T0) + R T0 phi(Vi(x)/Vi(xbar))]``: the terms linear in ``x -
    xbar`` cancel at the balance. With chamber 2 replaced by the atmosphere it is §7's
    ``W_ex``.
    """
    return _scalar_or_array(exergy_at(m1, T1, m2, T2, x, R, gamma, T0, patm, Ar, L1, L2,
                                      stroke))


def exergy_at(m1, T1, m2, T2, x, R, gamma, T0, patm, Ar, L1, L2, stroke):
    """:func:`exergy` J as the arithmetic gives it (a float for floats, an array for arrays),
    positional arguments in the same units: what compiled code calls."""
    cv = R / (gamma - 1.0)
    total = L1 + L2 + stroke
    c1, c2 = m1 * R * T0, m2 * R * T0
    a = balance_length(c1, c2, patm * Ar, total)
    r1 = (L1 + x) / a
    r2 = (L2 + stroke - x) / (total - a)
    return (m1 * cv * T0 * excess(T1 / T0) + m2 * cv * T0 * excess(T2 / T0)
            + c1 * excess(r1) + c2 * excess(r2))


def exergy_parts(m1, T1, m2, T2, x, *, R, gamma, T0, patm, Ar, L1, L2, stroke):
    """Each chamber's part ``(W_ex_cap, W_ex_rod)`` J of the joint exergy (docs/physics.md §10).

    Chamber ``i``'s part is the exergy of its air against its own dead state at the joint
    balance ``xbar`` (temperature ``T0``, volume ``Vi(xbar)``, surroundings at the balance
    pressure ``pi(xbar) = m_i R T0 / Vi(xbar)``):

        W_i = m_i cv T0 phi(Ti/T0) + m_i R T0 phi(Vi(x)/Vi(xbar))  >= 0

    The balance pressures' work ``sum_i pi(xbar) (Vi(x) - Vi(xbar))`` is
    ``(p1(xbar) A1 - p2(xbar) A2)(x - xbar) = patm Ar (x - xbar)``, the rod's term of
    :func:`exergy`, so the parts add up to ``W_ex2`` (to round-off): the split of the joint
    storage between the cap and the rod side, each 0 only at its own dead state.
    """
    cv = R / (gamma - 1.0)
    total = L1 + L2 + stroke
    c1, c2 = m1 * R * T0, m2 * R * T0
    a = balance_length(c1, c2, patm * Ar, total)
    w1 = m1 * cv * T0 * excess(T1 / T0) + c1 * excess((L1 + x) / a)
    w2 = m2 * cv * T0 * excess(T2 / T0) + c2 * excess((L2 + stroke - x) / (total - a))
    return _scalar_or_array(w1), _scalar_or_array(w2)


def isothermal(m1, T1, m2, T2, x, *, R, patm, Ar, L1, L2, stroke):
    """Isothermal storage ``W_iso2`` J, each chamber at its own temperature (§10).

        W_iso2 = sum_i m_i R Ti ln(Vi(xi)/Vi(x)) - patm Ar (xi - x)

    with ``xi`` the balance of ``m1 R T1 / (L1 + xi) - m2 R T2 / (L2 + stroke - xi) = patm
    Ar``, evaluated as ``sum_i m_i R Ti phi(Vi(x)/Vi(xi))``. At ``T1 = T2 = T0`` it equals
    :func:`exergy`.
    """
    total = L1 + L2 + stroke
    c1, c2 = m1 * R * T1, m2 * R * T2
    a = balance_length(c1, c2, patm * Ar, total)
    w = c1 * excess((L1 + x) / a) + c2 * excess((L2 + stroke - x) / (total - a))
    return _scalar_or_array(w)


def adiabatic_balance_length(m1, T1, m2, T2, x, *, R, gamma, patm, Ar, L1, L2, stroke):
    """Cap-side length ``a = L1 + xa`` m where both chambers, closed and adiabatic from
    ``x``, balance ``patm Ar`` (docs/physics.md §10):

        p1 (V1/V1(xa))^gamma A1 - p2 (V2/V2(xa))^gamma A2 = patm Ar

    The left side falls strictly with ``a`` on ``(0, L1 + L2 + stroke)``: safeguarded Newton
    (a bisection step whenever Newton leaves the bracket), element-wise.
    """
    total = L1 + L2 + stroke
    force = patm * Ar
    a1, a2 = L1 + x, L2 + stroke - x
    # chamber forces at cap-side length a: f1 = k1 / a^gamma, f2 = k2 / (total - a)^gamma
    k1 = m1 * R * T1 / a1 * a1 ** gamma
    k2 = m2 * R * T2 / a2 * a2 ** gamma
    shape = np.broadcast(k1, k2, a1).shape
    lo = np.zeros(shape)
    hi = np.full(shape, 1.0) * total
    # start at the isothermal balance of the same chambers: close, and inside the bracket
    a = np.broadcast_to(balance_length(m1 * R * T1, m2 * R * T2, force, total), shape).copy()
    for _ in range(_NEWTON_ITERATIONS):
        b = total - a
        h = k1 / a ** gamma - k2 / b ** gamma - force
        lo = np.where(h > 0.0, a, lo)
        hi = np.where(h > 0.0, hi, a)
        dh = -gamma * (k1 / a ** (gamma + 1.0) + k2 / b ** (gamma + 1.0))
        step = a - h / dh
        inside = (step > lo) & (step < hi)
        new = np.where(inside, step, 0.5 * (lo + hi))
        if np.all(np.abs(new - a) <= 4e-16 * total):
            a = new
            break
        a = new
    return _scalar_or_array(a)


def adiabatic(m1, T1, m2, T2, x, *, R, gamma, patm, Ar, L1, L2, stroke):
    """Both-adiabatic storage ``W_adb2`` J (docs/physics.md §10).

        W_adb2 = sum_i m_i cv Ti [1 - (Vi(x)/Vi(xa))^(gamma-1)] - patm Ar (xa - x)

    at the balance ``xa`` of :func:`adiabatic_balance_length`, evaluated as
    ``sum_i m_i R Tai [phi(q_i) + (expm1(y_i) - y_i)/(gamma-1)]`` with ``q_i = Vi(x)/Vi(xa)``,
    ``y_i = -(gamma-1) ln q_i`` and ``Tai = Ti q_i^(gamma-1)`` the temperature at the balance
    (§7's single-chamber form, term by term; the linear terms cancel at the balance).
    """
    k = gamma - 1.0
    total = L1 + L2 + stroke
    a = adiabatic_balance_length(m1, T1, m2, T2, x, R=R, gamma=gamma, patm=patm, Ar=Ar,
                                 L1=L1, L2=L2, stroke=stroke)
    w = 0.0
    for m, T, q in ((m1, T1, (L1 + x) / a), (m2, T2, (L2 + stroke - x) / (total - a))):
        y = -k * np.log(q)
        w = w + m * R * T * q ** k * (excess(q) + (np.expm1(y) - y) / k)
    return _scalar_or_array(w)
