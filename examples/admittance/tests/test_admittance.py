"""The admittance plug-in as installed: registered by its entry point, run compiled as in
Python, and the virtual system's statics and storage as the law defines them."""

import math

import numpy as np
import pytest

import amplifier
from amplifier import compiled
from amplifier.controllers import registry

DOUBLE = {"actuator.type": "double_acting", "actuator.rod_diameter": 0.016,
          "valve.configuration": "five_three"}
PUSH = -10.0
"""N: the human pushes toward -x, which a single-acting cylinder can resist."""


def test_the_entry_point_registers_it():
    assert "admittance" in registry.names()
    assert registry.problem("admittance") is None
    assert registry.origin("admittance").startswith("plug-in amplifier-admittance")


@pytest.mark.parametrize("actuator", [{}, DOUBLE], ids=["single", "five_three"])
def test_compiled_as_in_python(actuator, monkeypatch):
    """The flat law in the compiled loop and the class's Python sample give the same
    commands on the same samples."""
    s = amplifier.load("paper-sinusoid", {"simulation.duration": 0.3, **actuator})
    got = amplifier.simulate(s, "admittance")
    monkeypatch.setenv("AMPLIFIER_COMPILED", "interval")
    ref = amplifier.simulate(s, "admittance")
    assert got.status == ref.status == "ok"
    if compiled.available():
        assert got.solver["method"].endswith("compiled with the controller law")
    np.testing.assert_allclose(got["u"], ref["u"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got["Fa_ref"], ref["Fa_ref"], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("actuator", [{}, DOUBLE], ids=["single", "five_three"])
def test_a_constant_push_settles_on_the_virtual_spring(actuator):
    """Under a constant push F the virtual system rests at ``x_r + (rho+1) F / K`` with
    the spring's energy ``K d^2 / 2`` as the controller's storage, and the piston follows
    it: within the servo's static force error over the tracking stiffness ``Mp w^2``
    (about 0.1 N over 1800 N/m here, 6e-5 m)."""
    rho, K, B = 1.0, 1000.0, 100.0  # 1, N/m, N s/m: settled well within the 3 s
    s = amplifier.load("paper-sinusoid", {
        "human": {"model": "force", "force": {"type": "constant", "value": PUSH}},
        "environment": {"model": "free"}, "simulation.duration": 3.0, **actuator})
    traj = amplifier.simulate(s, {"type": "admittance", "rho": rho, "stiffness": K,
                                  "damping": B})
    assert traj.status == "ok", traj.reason
    x0 = traj["x"][0]
    d = (rho + 1.0) * PUSH / K
    assert traj.diagnostics["virtual_position"] == pytest.approx(x0 + d, abs=1e-9)
    spring = traj["S_controller"]
    assert np.all(spring >= 0.0) and spring[-1] == pytest.approx(0.5 * K * d * d, rel=1e-6)
    assert abs(traj["x"][-1] - (x0 + d)) < 1e-4
    assert math.isfinite(amplifier.judge(traj).min_margin)
