"""``passive_force_scaling``'s ``velocity`` key: the carried inertia is fitted on the
derivative of the measured position (``position``, the default) or on the velocity sensor
(``sensor``).

- with ``position``, the fits do not depend on the velocity sensor after the first sample,
  whatever its noise (property over the flat law);
- a noisy-sensor campaign variant that the sensor's velocity made violate by tens of joules
  (seed 0, lifting 33: rho 15.5, 619 Hz, 10 ms spool lag, 25 kg, velocity noise 1.4 mm/s,
  force noise 1.6 N, delay 3.8 ms) is passive with the position's (a verdict, not a number).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import amplifier
from amplifier import assemble, runner
from amplifier.controllers import books
from amplifier.controllers import passive_force_scaling as pfs
from amplifier.controllers import registry

from campaign_boxes import load_campaign


def _controller(velocity: str):
    s = amplifier.load("paper-sinusoid")
    cfg = registry.config_model("passive_force_scaling").model_validate(
        {"type": "passive_force_scaling", "rho": 4.0, "velocity": velocity})
    return registry.build(cfg, assemble.plant_info(assemble.plant_model(s), 1e-3))


def _fits(st):
    """The law's state entries of its two carried-inertia fits."""
    return np.concatenate([st[pfs.S_INERTIA:pfs.S_INERTIA + books.N_SLOPE],
                           st[pfs.S_ENV:pfs.S_ENV + books.N_INERTIA]])


@settings(max_examples=25, deadline=None)
@given(noise=st.lists(st.floats(-0.05, 0.05), min_size=40, max_size=40),
       amplitude=st.floats(0.005, 0.03))
def test_the_fits_ignore_the_velocity_sensor(noise, amplitude):
    """Two runs of the flat law over the same positions and forces, one fed a velocity
    sensor off by up to 5 cm/s, end with the same inertia fits."""
    fits = []
    for offsets in (np.zeros(len(noise)), np.asarray(noise)):
        c = _controller("position")
        k, state = c.law_numbers, c.law_state
        for i, dv in enumerate(offsets):
            t = 1e-3 * i
            x = 0.09 + amplitude * math.sin(2 * math.pi * 0.5 * t)
            v = amplitude * math.pi * math.cos(2 * math.pi * 0.5 * t) + (dv if i else 0.0)
            Fe = -98.1 - 10.0 * amplitude * math.sin(2 * math.pi * 0.5 * t)
            pfs.passive_law(k, state, t, x, v, 1.6e5, 293.15, 20.0, Fe)
        fits.append(_fits(state))
    np.testing.assert_array_equal(fits[0], fits[1])


@given(x0=st.floats(-0.1, 0.1), v0=st.floats(-1.0, 1.0), a=st.floats(-50.0, 50.0),
       h=st.lists(st.floats(1e-4, 1e-2), min_size=2, max_size=2))
def test_the_position_derivative_is_exact_at_constant_acceleration(x0, v0, a, h):
    """The second-order backward difference over unequal steps recovers the velocity of a
    motion of constant acceleration, to round-off of the positions over the steps."""
    c = _controller("position")
    k, state = c.law_numbers, c.law_state
    ts = [0.0, h[0], h[0] + h[1]]
    for t in ts:
        got = pfs.measured_velocity(k, state, t, x0 + v0 * t + 0.5 * a * t * t, 99.0)
    exact = v0 + a * ts[-1]
    scale = (abs(x0) + abs(v0) * ts[-1] + abs(a) * ts[-1] ** 2 + 1e-3) / min(h)
    assert got == pytest.approx(exact, abs=1e-12 * scale)


def test_the_sensor_velocity_is_the_sensor():
    c = _controller("sensor")
    k, state = c.law_numbers, c.law_state
    assert pfs.measured_velocity(k, state, 0.0, 0.09, 0.1) == 0.1
    assert pfs.measured_velocity(k, state, 1e-3, 0.0901, 0.3) == 0.3


def test_regression_a_noisy_velocity_sensor_no_longer_breaks_a_heavy_lift():
    campaign = load_campaign()
    p = campaign.draw("lifting", 0, 33, sensors=True)
    s, _ = campaign.build("lifting", p, "passive_force_scaling", 3.0)
    assert runner.run(s, None, plots=False).verdict.passive
    sensor, _ = campaign.build("lifting", p, "passive_force_scaling", 3.0,
                               settings={"velocity": "sensor"})
    assert not runner.run(sensor, None, plots=False).verdict.passive  # the test can fail
