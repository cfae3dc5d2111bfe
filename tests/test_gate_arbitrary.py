"""The gate of ``passive_force_scaling`` with the tracking layer's wanted command replaced by
arbitrary commands (docs/controllers.md, "The invariant, its assumptions and what is proved").

The servo's command is swapped for a sequence held 50 ms a value, and the controller runs
in its Python class (the compiled copy would not see the swap). What the gate keeps then
is its own doing: where the machine drives a motion the human resists, the reserve holds
``rho`` times the work the human will absorb until a full vent has stopped the push
(``motion_prediction``), and the fallback vents; without that term these runs violated (the
wall-contact sequences below by -6.5 and -6.9 J).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from amplifier import api, assemble, scenario, simulation
from amplifier.controllers import passive_force_scaling as pfs
from amplifier.controllers import registry

HOLD = 0.05
"""s: how long each arbitrary command is held."""


def run_with_commands(monkeypatch, name: str, rho: float, commands, duration: float):
    """The verdict of ``passive_force_scaling`` at ``rho`` on the bundled scenario ``name``
    with its servo's command replaced by ``commands`` (each held :data:`HOLD` s)."""
    s = api.load(name, [f"simulation.duration={duration}"])
    s = scenario.with_controller(s, {"type": "passive_force_scaling", "rho": rho})
    info = assemble.plant_info(assemble.plant_model(s), 1.0 / s.simulation.control_rate)
    c = registry.build(s.controller, info, s.base_dir)
    servo, now = pfs.servo, [0.0]
    seq = np.asarray(commands, dtype=float)

    def arbitrary(k, x, v, p, T, ref, dref):
        _, e = servo(k, x, v, p, T, ref, dref)   # the force error the books need
        return float(seq[min(int(now[0] / HOLD), len(seq) - 1)]), e

    sample = c.sample

    def timed(m):
        now[0] = m.t
        return sample(m)

    monkeypatch.setattr(pfs, "servo", arbitrary)
    monkeypatch.setattr(c, "flat_law", lambda: None)
    monkeypatch.setattr(c, "sample", timed)
    return api.judge(simulation.simulate(s, c))


def seeded(seed: int, n: int) -> np.ndarray:
    """The experiment's sequences: uniform in [-1, 1], a fifth of them shut."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.0, 1.0, n) * (rng.uniform(size=n) < 0.8)


@pytest.mark.parametrize("seed", [1, 2])
def test_the_gate_prices_what_the_human_absorbs_of_an_arbitrary_push(monkeypatch, seed):
    """wall-contact at rho 8: arbitrary fillings launch the carried load into the human's
    resisting arm; the gate keeps the run passive (without that term: -6.5, -6.9 J)."""
    verdict = run_with_commands(monkeypatch, "wall-contact", 8.0, seeded(seed, 42), 2.0)
    assert verdict.passive, verdict.min_margin


@settings(max_examples=4, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rho=st.floats(2.0, 10.0),
       commands=st.lists(st.floats(0.0, 1.0), min_size=30, max_size=30))
def test_arbitrary_fillings_keep_the_run_passive(monkeypatch, rho, commands):
    """Whatever filling (or shut valve) the tracking layer asks for, the run stays passive:
    every vent is then the gate's own."""
    verdict = run_with_commands(monkeypatch, "wall-contact", rho, commands, 1.5)
    assert verdict.passive, verdict.min_margin
