"""Every bundled controller's compiled law gives the verdicts of the same law run by its
Python class (docs/reference.md, ``AMPLIFIER_COMPILED``).

``AMPLIFIER_COMPILED=interval`` keeps the controller in Python (its class calls the flat
law through the interpreter, one compiled call per hold interval); the default runs the
law inside the compiled batch loop (the law module, :mod:`amplifier.controllers.protocol`).
Both must give the
same trajectory, the same controller storage per output row (``S_controller``), the same
margin and the same diagnostics.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from amplifier import api, compiled

needs_numba = pytest.mark.skipif(compiled.kernels() is None, reason="numba not available")

FS = {"type": "force_scaling"}
PI = {"type": "pi_force"}
PFS = {"type": "passive_force_scaling"}
OPEN = {"type": "open_loop", "command": {"type": "sine", "amplitude": 0.5, "frequency": 2.0}}
INNERS = {"force_scaling": FS, "pi_force": PI, "passive_force_scaling": PFS,
          "closed": {"type": "closed"}, "open_loop": OPEN}


def _run(monkeypatch, scenario_name, controller, overrides, python: bool):
    if python:
        monkeypatch.setenv(compiled.ENV_SWITCH, "interval")
    else:
        monkeypatch.delenv(compiled.ENV_SWITCH, raising=False)
    s = api.load(scenario_name, overrides)
    tr = api.simulate(s, controller)
    return tr, api.judge(tr)


def assert_same_run(monkeypatch, scenario_name, controller, overrides=()):
    """The compiled law and the Python class agree: margin within 1e-9 J, storage and
    diagnostics within 1e-9 relative."""
    overrides = list(overrides)
    ref, v_ref = _run(monkeypatch, scenario_name, controller, overrides, python=True)
    got, v_got = _run(monkeypatch, scenario_name, controller, overrides, python=False)
    assert "with the controller law" in got.solver["method"], controller
    assert "with the controller law" not in ref.solver["method"]
    assert got.status == ref.status and got.reason == ref.reason
    assert v_got.min_margin == pytest.approx(v_ref.min_margin, abs=1e-9), controller
    assert v_got.passive == v_ref.passive
    for name in ("S_controller", "u", "x", "p"):
        a, b = np.asarray(ref[name]), np.asarray(got[name])
        scale = max(float(np.max(np.abs(a))), 1e-12)
        assert float(np.max(np.abs(a - b))) <= 1e-9 * scale, (controller, name)
    assert got.diagnostics.keys() == ref.diagnostics.keys()
    for key, value in ref.diagnostics.items():
        if math.isfinite(value):
            assert got.diagnostics[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        else:
            assert got.diagnostics[key] == value or math.isnan(got.diagnostics[key]), key
    return ref, got


@needs_numba
@pytest.mark.parametrize("controller", [
    PFS, dict(PFS, tank=False), dict(PFS, feedforward_filter=0.01, braking_reserve=False),
    {"type": "energy_tank", "inner": FS}, {"type": "energy_tank", "inner": PI},
    {"type": "energy_tank", "books": "mechanical", "initial": 0.5, "inner": PI},
    {"type": "energy_tank", "inner": PFS}, {"type": "energy_tank", "inner": OPEN},
    {"type": "passivity_observer", "inner": FS}, {"type": "passivity_observer", "inner": PI},
    {"type": "passivity_observer", "inner": PFS},
    {"type": "passivity_observer", "inner": {"type": "closed"}},
], ids=lambda c: c["type"] + ("-" + c["inner"]["type"] if "inner" in c else ""))
def test_compiled_law_equals_the_class(monkeypatch, controller):
    ref, got = assert_same_run(monkeypatch, "wall-contact", controller,
                               ["simulation.duration=0.4"])
    if controller.get("tank", True) and controller["type"] != "passivity_observer":
        # the kernel records the controller's storage (a tank level), not zeros
        assert np.any(np.asarray(got["S_controller"]) != 0.0)


@needs_numba
@settings(max_examples=8, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(scenario_name=st.sampled_from(["wall-contact", "heavy-mass", "human-lets-go",
                                      "hot-supply", "slow-control"]),
       wrapper=st.sampled_from([None, "energy_tank", "passivity_observer"]),
       inner=st.sampled_from(sorted(INNERS)),
       rho=st.floats(1.0, 15.0), lag=st.sampled_from([0.0, 1e-3, 5e-3]),
       rate=st.sampled_from([150.0, 500.0, 1000.0, "null"]))
def test_compiled_laws_on_drawn_variants(monkeypatch, scenario_name, wrapper, inner, rho, lag,
                                         rate):
    """Hypothesis-drawn variants (rho, spool lag, control rate or continuous control, inner
    law): same verdict."""
    base = dict(INNERS[inner])
    if inner not in ("closed", "open_loop"):
        base["rho"] = rho
    if wrapper is None and inner in ("closed", "open_loop"):
        base = dict(PFS, rho=rho)
    controller = base if wrapper is None else {"type": wrapper, "inner": base}
    assert_same_run(monkeypatch, scenario_name, controller,
                    ["simulation.duration=0.25", f"simulation.control_rate={rate}",
                     f"valve.time_constant={lag}"])


@needs_numba
@pytest.mark.parametrize("controller", [
    {"type": "energy_tank", "inner": {"type": "passivity_observer", "inner": FS}},
    {"type": "passivity_observer", "inner": {"type": "energy_tank", "inner": PI}},
])
def test_wrapper_around_a_wrapper_compiles(monkeypatch, controller):
    """A wrapper of a wrapper composes by the same substitution (its ``inner`` the inner
    wrapper's compiled copy): compiled, and the same run as its classes in Python."""
    assert_same_run(monkeypatch, "wall-contact", controller, ["simulation.duration=0.2"])


# ------------------------------------------------------------------ the laws on samples

MEASUREMENTS = st.lists(st.tuples(st.floats(0.0, 0.15), st.floats(-0.5, 0.5),
                                  st.floats(0.9e5, 6e5), st.floats(250.0, 350.0),
                                  st.floats(-300.0, 300.0), st.floats(-300.0, 100.0)),
                        min_size=2, max_size=30)
LAW_CONFIGS = [
    dict(PFS, rho=8.0), dict(PFS, rho=8.0, tank=False), dict(PFS, feedforward_filter=0.01),
    {"type": "energy_tank", "inner": dict(FS, rho=8.0)},
    {"type": "energy_tank", "inner": dict(PI, rho=8.0)},
    {"type": "energy_tank", "books": "mechanical", "initial": 0.2, "inner": dict(PI, rho=8.0)},
    {"type": "energy_tank", "inner": PFS},
    {"type": "passivity_observer", "inner": dict(FS, rho=8.0)},
    {"type": "passivity_observer", "inner": dict(PI, rho=8.0)},
    {"type": "passivity_observer", "inner": PFS},
    {"type": "passivity_observer", "inner": {"type": "closed"}},
]


LAW_PLANTS = {"single": {}, "five_three": {"double": True, "valve_config": 1},
              "dual_three_way": {"double": True, "valve_config": 2}}
"""The actuators a law is drawn on (docs/physics.md §10): a 16 mm rod on the double-acting
ones, ``Ap = Ar``."""
DOUBLE_CONFIGS = [FS, dict(PI, rho=8.0), OPEN, {"type": "closed"},
                  {"type": "energy_tank", "inner": dict(FS, rho=8.0)},
                  {"type": "energy_tank", "inner": PI},
                  {"type": "energy_tank", "books": "mechanical", "inner": PI},
                  {"type": "passivity_observer", "inner": dict(FS, rho=8.0)},
                  {"type": "passivity_observer", "inner": {"type": "closed"}},
                  {"type": "passivity_observer", "inner": {"type": "energy_tank", "inner": FS}},
                  PFS, dict(PFS, rho=12.0), {"type": "energy_tank", "inner": PFS},
                  {"type": "passivity_observer", "inner": PFS}]


def _info(actuator, lag, period):
    from amplifier.controllers.base import PlantInfo

    A1, Ar = 1.26e-3, math.pi * 0.016 ** 2 / 4.0
    extra = LAW_PLANTS[actuator]
    double = bool(extra)
    return PlantInfo(R=287.05, gamma=1.4, T0=293.15, patm=101325.0, ps=6e5, Ts=300.0,
                     A1=A1, Ap=Ar if double else A1, L0=0.01, stroke=0.2, Mp=2.0,
                     valve_model=0, valve_c1=0.8, valve_c2=2e-6, pcr=0.528, period=period,
                     spool_lag=lag, A2=A1 - Ar if double else 0.0, L2=0.012 if double else 0.0,
                     **extra)


@needs_numba
@settings(max_examples=40, deadline=None)
@given(case=st.one_of(st.tuples(st.just("single"), st.sampled_from(LAW_CONFIGS + DOUBLE_CONFIGS)),
                      st.tuples(st.sampled_from(["five_three", "dual_three_way"]),
                                st.sampled_from(DOUBLE_CONFIGS))),
       ms=MEASUREMENTS, p2s=st.lists(st.floats(0.9e5, 6e5), min_size=30, max_size=30),
       lag=st.sampled_from([0.0, 2e-3]), period=st.sampled_from([0.0, 1e-3, 1e-2]))
def test_compiled_law_on_drawn_samples(case, ms, p2s, lag, period):
    """On arbitrary measurements (every gate branch: throttled, empty, pushed back), on
    each actuator, the compiled law module gives the class's commands (both valves), state,
    force reference and storage (between samples too)."""
    from amplifier.controllers import protocol, registry, signals
    from amplifier.controllers.base import Measurement

    actuator, config = case
    info = _info(actuator, lag, period)
    cfg = registry.config_model(config["type"]).model_validate(config)
    ref, twin = registry.build(cfg, info), registry.build(cfg, info)
    flat = protocol.find(twin)
    assert flat is not None, config
    fn = compiled.law_module(compiled.kernels(), flat)
    k, state = flat.k, flat.st
    cmd = np.zeros(signals.N_COMMAND)
    double = info.double
    h = period or 1e-4
    for i, (x, v, p, T, Fh, Fe) in enumerate(ms):
        t = h * i
        p2 = p2s[i] if double else math.nan
        m = Measurement(t=t, x=x, v=v, p=p, T=T, Fh=Fh, Fe=Fe, p2=p2)
        u_ref = ref.sample(m)
        protocol.preset(cmd)
        fn.sample(k, state, protocol.measured(m), cmd)
        assert cmd[signals.C_U] == pytest.approx(u_ref, rel=1e-12, abs=1e-15)
        if info.valve_config == 2:
            assert protocol.rod_side(cmd) == pytest.approx(ref.rod_command(u_ref), rel=1e-12,
                                                           abs=1e-15)
        parts = [ref]
        while hasattr(parts[-1], "inner"):
            parts.append(parts[-1].inner)
        own = np.concatenate([c.law_state for c in parts])
        np.testing.assert_allclose(state[:len(own)], own, rtol=1e-12, atol=1e-12)
        ref_f = fn.reference(k, state)
        assert (math.isnan(ref_f) and math.isnan(ref.force_reference)) or ref_f == pytest.approx(
            ref.force_reference, rel=1e-12, abs=1e-12)
        # the storage at the sample and half a period later (another state)
        for dt, (xs, vs) in ((0.0, (x, v)), (0.5 * h, (x + 0.001, 0.9 * v))):
            m = Measurement(t=t + dt, x=xs, v=vs, p=p, T=T, Fh=Fh, Fe=Fe, p2=p2)
            s_ref = ref.storage(m)
            s_got = fn.storage(k, state, protocol.measured(m))
            assert s_got == pytest.approx(s_ref, rel=1e-12, abs=1e-12)
    d_ref, d_twin = ref.diagnostics(), twin.diagnostics()  # the twin's views of the arrays
    assert d_twin.keys() == d_ref.keys()
    for key, value in d_ref.items():
        assert d_twin[key] == pytest.approx(value, rel=1e-12, abs=1e-12, nan_ok=True), key
