"""benchmarks/campaign.py as a tool: the sensor axes and the push-pull box.

- ``--sensors`` adds its draws from a stream of their own: a variant's other parameters are
  the ones drawn without it, and every sensor value lies in its range;
- the drawn sensors reach the scenario's ``sensors`` section (noise on both force sensors);
- the push-pull box is double-acting whatever ``--actuator`` says (a single chamber cannot
  amplify a force that changes sign).
"""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from campaign_boxes import load_campaign

campaign = load_campaign()


@given(box=st.sampled_from(list(campaign.BOXES)), seed=st.integers(0, 10**6),
       i=st.integers(0, 10**4))
def test_the_sensor_axes_leave_the_other_draws_alone(box, seed, i):
    plain = campaign.draw(box, seed, i)
    noisy = campaign.draw(box, seed, i, sensors=True)
    assert {k: noisy[k] for k in plain} == plain
    for key, r in campaign.SENSORS.items():
        assert r.lo <= noisy[key] <= r.hi


@pytest.mark.parametrize("box", ["lifting", "push_pull"])
def test_the_drawn_sensors_reach_the_scenario(box):
    p = campaign.draw(box, 0, 3, sensors=True)
    s, sets = campaign.build(box, p, "force_scaling", 0.5)
    assert s.sensors.noise.v == p["noise_v"] and s.sensors.delay == p["delay"]
    assert s.sensors.noise.Fh == s.sensors.noise.Fe == p["noise_F"]
    assert s.sensors.noise.p == p["noise_p"]


@pytest.mark.parametrize("actuator", campaign.ACTUATORS)
def test_push_pull_is_double_acting(actuator):
    s, _ = campaign.build("push_pull", campaign.draw("push_pull", 0, 0), "force_scaling", 0.5,
                          actuator=actuator)
    assert s.actuator.type == "double_acting"
    assert s.environment[0].mass == campaign.draw("push_pull", 0, 0)["load"]
