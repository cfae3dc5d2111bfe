"""The two-chamber storage functions (docs/physics.md §10) against their textbook forms."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from amplifier.physics import joint_storage as js

R, GAMMA, T0, PATM = 287.05, 1.4, 293.15, 1.0e5
BORE, ROD, L1, L2, STROKE = 0.04, 0.016, 0.01, 0.012, 0.2
A1 = math.pi * BORE ** 2 / 4.0
AR = math.pi * ROD ** 2 / 4.0
A2 = A1 - AR
CV = R / (GAMMA - 1.0)
GEOM = dict(patm=PATM, Ar=AR, L1=L1, L2=L2, stroke=STROKE)


def state(p1, T1, p2, T2, x):
    """Masses kg of chambers at pressures Pa and temperatures K, piston at x m."""
    return p1 * A1 * (L1 + x) / (R * T1), T1, p2 * A2 * (L2 + STROKE - x) / (R * T2), T2, x


def textbook_exergy(m1, T1, m2, T2, x):
    """§10's W_ex2 as written, its balance by brentq: the independent reference."""
    f = lambda xb: m1 * R * T0 / (L1 + xb) - m2 * R * T0 / (L2 + STROKE - xb) - PATM * AR
    xb = brentq(f, -L1 + 1e-14, L2 + STROKE - 1e-14, xtol=1e-15, rtol=1e-15)
    V1, V2 = A1 * (L1 + x), A2 * (L2 + STROKE - x)
    V1b, V2b = A1 * (L1 + xb), A2 * (L2 + STROKE - xb)
    w = m1 * (CV * (T1 - T0) - T0 * (CV * math.log(T1 / T0) + R * math.log(V1 / V1b)))
    w += m2 * (CV * (T2 - T0) - T0 * (CV * math.log(T2 / T0) + R * math.log(V2 / V2b)))
    return w + PATM * AR * (x - xb)


def textbook_adiabatic(m1, T1, m2, T2, x):
    V1, V2 = A1 * (L1 + x), A2 * (L2 + STROKE - x)
    P1, P2 = m1 * R * T1 / V1, m2 * R * T2 / V2
    f = lambda xa: (P1 * (V1 / (A1 * (L1 + xa))) ** GAMMA * A1
                    - P2 * (V2 / (A2 * (L2 + STROKE - xa))) ** GAMMA * A2 - PATM * AR)
    xa = brentq(f, -L1 + 1e-14, L2 + STROKE - 1e-14, xtol=1e-15, rtol=1e-15)
    r1, r2 = V1 / (A1 * (L1 + xa)), V2 / (A2 * (L2 + STROKE - xa))
    return (m1 * CV * T1 * (1 - r1 ** (GAMMA - 1)) + m2 * CV * T2 * (1 - r2 ** (GAMMA - 1))
            - PATM * AR * (xa - x))


states = st.tuples(st.floats(0.3e5, 8e5), st.floats(220.0, 450.0), st.floats(0.3e5, 8e5),
                   st.floats(220.0, 450.0), st.floats(0.0, STROKE))


@settings(max_examples=300, deadline=None)
@given(states)
def test_exergy_is_the_textbook_form_and_non_negative(s):
    m1, T1, m2, T2, x = state(*s)
    w = js.exergy(m1, T1, m2, T2, x, R=R, gamma=GAMMA, T0=T0, **GEOM)
    ref = textbook_exergy(m1, T1, m2, T2, x)
    assert w >= 0.0
    scale = (m1 + m2) * CV * T0  # the internal energy at ambient: the formula's cancellation scale
    assert abs(w - ref) <= 1e-9 * scale


@settings(max_examples=300, deadline=None)
@given(states)
def test_the_chambers_parts_add_up_to_the_joint_exergy(s):
    """Each chamber's part (its air against its dead state at the joint balance) is >= 0,
    and the two add up to W_ex2 (the rod's term is the balance pressures' work), to the
    round-off of the terms summed."""
    m1, T1, m2, T2, x = state(*s)
    w1, w2 = js.exergy_parts(m1, T1, m2, T2, x, R=R, gamma=GAMMA, T0=T0, **GEOM)
    w = js.exergy(m1, T1, m2, T2, x, R=R, gamma=GAMMA, T0=T0, **GEOM)
    assert w1 >= 0.0 and w2 >= 0.0
    assert abs((w1 + w2) - w) <= 8 * np.finfo(float).eps * max(w1 + w2, w, 1e-300)


@settings(max_examples=300, deadline=None)
@given(states)
def test_adiabatic_is_the_textbook_form_and_below_the_exergy(s):
    m1, T1, m2, T2, x = state(*s)
    w = js.adiabatic(m1, T1, m2, T2, x, R=R, gamma=GAMMA, **GEOM)
    ref = textbook_adiabatic(m1, T1, m2, T2, x)
    scale = (m1 * T1 + m2 * T2) * CV
    assert w >= 0.0
    assert abs(w - ref) <= 1e-9 * scale
    # an adiabatic process is one of the processes the exergy bounds (heat only to T0)
    assert js.exergy(m1, T1, m2, T2, x, R=R, gamma=GAMMA, T0=T0, **GEOM) >= w - 1e-12 * scale


@settings(max_examples=200, deadline=None)
@given(st.floats(0.3e5, 8e5), st.floats(0.3e5, 8e5), st.floats(0.0, STROKE))
def test_isothermal_equals_exergy_at_ambient(p1, p2, x):
    m1, T1, m2, T2, x = state(p1, T0, p2, T0, x)
    wi = js.isothermal(m1, T1, m2, T2, x, R=R, **GEOM)
    we = js.exergy(m1, T1, m2, T2, x, R=R, gamma=GAMMA, T0=T0, **GEOM)
    assert wi >= 0.0
    assert abs(wi - we) <= 1e-12 * max(we, (m1 + m2) * R * T0)


@settings(max_examples=200, deadline=None)
@given(st.floats(0.3e5, 8e5), st.floats(0.0, STROKE), st.floats(220.0, 450.0))
def test_every_storage_is_zero_at_its_rest_state(p1, x, T):
    # chamber 2's pressure that balances chamber 1 and the rod's atmosphere force at x
    p2 = (p1 * A1 - PATM * AR) / A2
    if p2 <= 1e3:
        return
    m1, T1, m2, T2, x = state(p1, T, p2, T, x)
    scale = (m1 + m2) * CV * T
    assert js.isothermal(m1, T1, m2, T2, x, R=R, **GEOM) <= 1e-13 * scale
    assert js.adiabatic(m1, T1, m2, T2, x, R=R, gamma=GAMMA, **GEOM) <= 1e-13 * scale
    m1, T1, m2, T2, x = state(p1, T0, p2, T0, x)
    assert js.exergy(m1, T1, m2, T2, x, R=R, gamma=GAMMA, T0=T0, **GEOM) <= 1e-13 * scale


def test_arrays_broadcast_like_scalars():
    rng = np.random.default_rng(1)
    n = 50
    s = state(rng.uniform(0.5e5, 8e5, n), rng.uniform(250, 400, n), rng.uniform(0.5e5, 8e5, n),
              rng.uniform(250, 400, n), rng.uniform(0.0, STROKE, n))
    for f, kw in ((js.exergy, dict(gamma=GAMMA, T0=T0)), (js.adiabatic, dict(gamma=GAMMA)),
                  (js.isothermal, {})):
        arr = f(*s, R=R, **kw, **GEOM)
        one = [f(*(c[i] for c in s), R=R, **kw, **GEOM) for i in range(n)]
        assert isinstance(one[0], float)
        np.testing.assert_allclose(arr, one, rtol=1e-13, atol=0.0)


def test_balance_length_without_a_rod_is_the_pressure_split():
    # no rod force: c1/a = c2/(total - a)  ->  a = c1 total / (c1 + c2)
    assert math.isclose(js.balance_length(3.0, 1.0, 0.0, 0.4), 0.3, rel_tol=1e-15)
