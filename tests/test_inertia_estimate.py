"""The carried-inertia estimate of passive_force_scaling's peak prediction
(:func:`amplifier.controllers.books.inertia_update`, docs/physics.md §6b)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amplifier.controllers import books


@settings(max_examples=20, deadline=None)
@given(mass=st.floats(1.0, 30.0), wall=st.floats(0.0, 1.0e5), damping=st.floats(0.0, 200.0),
       f1=st.floats(0.3, 3.0), f2=st.floats(5.0, 15.0))
def test_inertia_estimate_recovers_the_carried_mass_beside_a_wall(mass, wall, damping, f1, f2):
    """books.inertia_update on a carried mass under gravity pressed on a linear wall:
    ``Fe = -m (dv/dt + g) - k x - c v`` sampled at 500 Hz; the wall's terms are fitted
    apart, so the estimate is the mass, within 15 % (the backward difference of the velocity
    at 500 Hz, a light mass on the wall)."""
    st_ = np.zeros(books.N_INERTIA)
    books.inertia_reset(st_, 0)
    w1, w2 = 2 * math.pi * f1, 2 * math.pi * f2
    est = 0.0
    for i in range(1500):
        t = i / 500.0
        x = 0.02 * math.sin(w1 * t) + 0.002 * math.sin(w2 * t)
        v = 0.02 * w1 * math.cos(w1 * t) + 0.002 * w2 * math.cos(w2 * t)
        a = -0.02 * w1 * w1 * math.sin(w1 * t) - 0.002 * w2 * w2 * math.sin(w2 * t)
        Fe = -mass * (a + 9.81) - wall * x - damping * v
        est = books.inertia_update(st_, 0, 0.3, t, x, v, Fe)
    assert est == pytest.approx(mass, rel=0.15)
