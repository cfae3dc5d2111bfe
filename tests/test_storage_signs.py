"""Storage functions are >= 0 as computed, not only on paper (docs/physics.md §7).

``W_ex``, ``W_adb`` and ``W_iso`` are mathematically >= 0 and 0 at their equilibrium
states; their textbook forms cancel to round-off of either sign there (``c2 = -1.34e-15 J``
was reported for free-motion, which starts at the ambient state). The forms the code uses
must never be negative, must be exactly 0 at equilibrium, and must equal the textbook
forms to round-off elsewhere.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

import amplifier
from amplifier.physics import storage

R, GAMMA, T0 = 287.05, 1.4, 293.15
F0 = 101325.0 * math.pi * 0.04 ** 2 / 4   # Patm A1, N
L0 = 0.01                                  # m


def textbook_exergy(m, T, x):
    cv = R / (GAMMA - 1)
    length, lbar = L0 + x, m * R * T0 / F0
    return (m * cv * (T - T0) - m * T0 * (cv * math.log(T / T0) + R * math.log(length / lbar))
            + F0 * (length - lbar))


def textbook_adiabatic(m, T, x):
    cv = R / (GAMMA - 1)
    length = L0 + x
    la = (m * R * T * length ** (GAMMA - 1) / F0) ** (1 / GAMMA)
    return m * cv * T * (1 - (length / la) ** (GAMMA - 1)) - F0 * (la - length)


def textbook_isothermal(m, T, x):
    length, li = L0 + x, m * R * T / F0
    return m * R * T * math.log(li / length) - F0 * (li - length)


def storages(m, T, x):
    return (storage.exergy(m, T, x, R=R, gamma=GAMMA, T0=T0, F0=F0, L0=L0),
            storage.adiabatic(m, T, x, R=R, gamma=GAMMA, F0=F0, L0=L0),
            storage.isothermal(m, T, x, R=R, F0=F0, L0=L0))


STATES = st.tuples(st.floats(0.0, 0.3), st.floats(150.0, 600.0))  # x m, T K
NEAR = st.floats(-1e-6, 1e-6)                                     # relative offsets


@given(STATES, st.floats(0.05, 8.0))
def test_never_negative_and_equal_to_the_textbook_forms(state, pressure_ratio):
    x, T = state
    m = pressure_ratio * F0 * (L0 + x) / (R * T)  # chamber at pressure_ratio * Patm
    values = storages(m, T, x)
    textbook = (textbook_exergy(m, T, x), textbook_adiabatic(m, T, x), textbook_isothermal(m, T, x))
    scale = m * R * T / (GAMMA - 1) + F0 * (L0 + x)  # the size of the terms that cancel, J
    for value, reference in zip(values, textbook):
        assert value >= 0.0
        assert abs(value - reference) <= 1e-12 * scale
    assert values[0] >= values[1] - 1e-12 * scale   # W_ex >= W_adb (the paper)


@given(st.floats(0.0, 0.3), NEAR, NEAR)
def test_never_negative_at_and_near_equilibrium(x, dT, dp):
    T = T0 * (1.0 + dT)
    m = (1.0 + dp) * F0 * (L0 + x) / (R * T)      # near ambient pressure and temperature
    for value in storages(m, T, x):
        assert value >= 0.0


@given(st.floats(0.0, 0.3))
def test_zero_at_the_ambient_state(x):
    m = F0 * (L0 + x) / (R * T0)
    for value in storages(m, T0, x):
        assert 0.0 <= value <= 1e-25


def test_free_motion_starts_with_c2_not_below_zero():
    """The case the issue found: free-motion starts at the ambient state, at rest."""
    path = Path(__file__).resolve().parent.parent / "scenarios" / "free-motion.yaml"
    s = amplifier.load(path, {"simulation.duration": 0.01})
    verdict = amplifier.judge(amplifier.simulate(s))
    for name, sv in verdict.storages.items():
        assert sv.c2 >= 0.0, name
    assert np.all(np.asarray(verdict.main.S) >= 0.0)
