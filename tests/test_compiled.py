"""The compiled core (:mod:`amplifier.compiled`) against the pure-Python reference.

- the compiled right-hand side equals :func:`amplifier.plant.evaluate` to round-off on
  random states, over every branch of the models (hypothesis);
- compiled simulations through the one loop, with the controller law compiled or the
  controller sampled in Python (the kernel's returns), equal the interpreted loop to 1e-9;
- the kernel run by the interpreter reproduces the loop exactly (this part needs no
  numba); a Python controller's storage is recorded per row with the right sample's state;
- continuous control runs a time-only law inside the right-hand side on both paths;
- numba stays optional: switched off, everything runs the pure-Python path.

No test asserts on timings.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from amplifier import compiled, human, plant, profiles, scenario, simulation
from amplifier.physics import chamber, valve
from amplifier.controllers.force_scaling import ForceScaling
from model_arrays import double_acting, A1, ENV_ROWS, PROFILES, model_arrays  # tests/model_arrays.py

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"

needs_numba = pytest.mark.skipif(not compiled.available(), reason="numba not installed "
                                 "(pip install numba) or AMPLIFIER_COMPILED=0")


@pytest.fixture(scope="module")
def kernels():
    if not compiled.available():
        pytest.skip("numba not installed")
    k = compiled.kernels()
    compiled.warmup()
    return k


# ------------------------------------------------------------------ the right-hand side

def _agree(ref: np.ndarray, got: np.ndarray) -> np.ndarray:
    """Elementwise: equal, both NaN, or equal to round-off (1e-12 relative)."""
    same = (ref == got) | (np.isnan(ref) & np.isnan(got))
    with np.errstate(invalid="ignore"):
        close = np.abs(ref - got) <= 1e-12 * np.maximum(np.abs(ref), np.abs(got))
    return same | close


@needs_numba
@settings(max_examples=200, deadline=None)
@given(heat=st.sampled_from([chamber.ADIABATIC, chamber.CONDUCTIVE, chamber.WALL,
                             chamber.ISOTHERMAL]),
       valve_model=st.sampled_from([0, 1]),
       tau=st.sampled_from([0.0, 0.01]),
       human_model=st.sampled_from([human.IMPEDANCE, human.FORCE, human.EXTERNAL]),
       profile=st.sampled_from(sorted(PROFILES)),
       envs=st.lists(st.sampled_from(sorted(ENV_ROWS)), min_size=1, max_size=3),
       coulomb=st.sampled_from([0.0, 2.0]),
       x=st.floats(-0.03, 0.25), v=st.floats(-3.0, 3.0),
       p=st.floats(2e3, 1.2e6), T=st.floats(-10.0, 600.0),
       spool=st.floats(-1.3, 1.3), u=st.floats(-1.3, 1.3), t=st.floats(0.0, 12.0),
       fh=st.floats(-300.0, 300.0), fe=st.floats(-300.0, 300.0),
       extra=st.lists(st.floats(-1e3, 1e3), min_size=plant.N_STATES - plant.SUPPLIED,
                      max_size=plant.N_STATES - plant.SUPPLIED),
       config=st.sampled_from([0, 1, 2]), u2=st.floats(-1.3, 1.3),
       p2=st.floats(2e3, 1.2e6), T2=st.floats(-10.0, 600.0))
def test_compiled_rhs_equals_reference(heat, valve_model, tau, human_model, profile, envs,
                                       coulomb, x, v, p, T, spool, u, t, fh, fe, extra,
                                       config, u2, p2, T2):
    k = compiled.kernels()
    P, hp, env = model_arrays(heat, valve_model, tau, human_model, profile, envs, coulomb)
    if config:  # the double-acting actuator (docs/physics.md §10)
        double_acting(P, config)
    y = np.zeros(plant.N_STATES)
    y[plant.X], y[plant.V], y[plant.TEMP], y[plant.SPOOL] = x, v, T, spool
    y[plant.M] = p * A1 * (0.01 + x) / (287.05 * max(T, 1.0))  # <= 0 through the dead volume
    y[plant.SUPPLIED:] = extra[: plant.N_STATES - plant.SUPPLIED]
    if config:
        y[plant.TEMP2] = T2
        y[plant.M2] = p2 * P[plant.P_A2] * (0.212 - x) / (287.05 * max(T2, 1.0))
    else:  # a single chamber writes only its own rows
        y = y[:plant.N_STATES_SINGLE].copy()
    dy_ref, out_ref = np.full(len(y), -7.0), np.full(plant.N_OUTPUTS, -7.0)
    dy, out = np.full(len(y), 7.0), np.full(plant.N_OUTPUTS, 7.0)
    with np.errstate(all="ignore"):
        plant.evaluate(t, y, plant.inputs(u, u2, fh, fe), P, hp, env, dy_ref, out_ref)
    k.evaluate(t, y, plant.inputs(u, u2, fh, fe), P, hp, env, dy, out)
    bad_dy = ~_agree(dy_ref, dy)
    bad_out = ~_agree(out_ref, out)
    assert not bad_dy.any(), [(plant.STATE_NAMES[i], dy_ref[i], dy[i]) for i in np.flatnonzero(bad_dy)]
    assert not bad_out.any(), [(plant.OUTPUT_NAMES[i], out_ref[i], out[i])
                               for i in np.flatnonzero(bad_out)]


@needs_numba
@settings(max_examples=40, deadline=None)
@given(x=st.floats(0.0, 0.2), v=st.floats(-1.0, 1.0), p=st.floats(1.2e5, 5.5e5),
       T=st.floats(250.0, 350.0), u=st.floats(-1.0, 1.0), t0=st.floats(0.0, 5.0))
@example(x=0.0, v=-1.0, p=520704.0, T=250.0, u=1.0, t0=0.0)  # into the stop: the arrays differ
def test_compiled_hold_interval_equals_reference(x, v, p, T, u, t0):
    from amplifier import integrate

    k = compiled.kernels()
    P, hp, env = model_arrays(chamber.CONDUCTIVE, 0, 0.0, human.IMPEDANCE, "sine", ["mass"], 0.0)
    y = plant.initial_state(x, v, p, T, u, P)
    atol = 1e-9 * np.maximum(np.abs(y), 1.0)
    scratch = np.empty(plant.N_OUTPUTS)

    def f(tt, yy, d):
        plant.evaluate(tt, yy, plant.inputs(u), P, hp, env, d, scratch)

    def reference(loops):
        with pytest.MonkeyPatch.context() as mp, np.errstate(all="ignore"):
            mp.setattr(integrate, "LOOPS", loops)
            return integrate.hold_interval(f, t0, t0 + 1e-3, y.copy(), 1e-4, 1e-8, atol)

    got = k.hold_interval(t0, t0 + 1e-3, y.copy(), 1e-4, 1e-8, atol, u, P, hp, env)
    # the compiled copy runs the element loops (compiled.OVERRIDES): the same IEEE operations
    # in the same order as the interpreter's loops (no fastmath, so no reassociation or
    # contraction), hence the same bits, wherever the interval goes
    loops = reference(True)
    assert got[2:] == loops[2:]  # the same evaluations and steps
    np.testing.assert_array_equal(got[0], loops[0])
    assert got[1] == loops[1]
    # the interpreter's array expressions sum the error norm in another order, so the
    # step sizes differ in their last bits and a stiff interval (the end stop, ~1e6 N/m)
    # amplifies that: measured up to 10 % of the solver's local tolerance on a stop
    # contact (1-ulp perturbations of the right-hand side move it as much). Both are the
    # same method, so they agree to that tolerance, the accuracy the run promises.
    arrays = reference(False)
    assert arrays[2:] == loops[2:]
    tolerance = 1e-8 * np.maximum(np.abs(arrays[0]), np.abs(loops[0])) + atol
    assert np.all(np.abs(arrays[0] - loops[0]) <= tolerance), (arrays[0] - loops[0]) / tolerance


# ------------------------------------------------------------------ the compiled law


@settings(max_examples=80, deadline=None)
@given(rho=st.floats(0.0, 20.0), mv=st.floats(-1.0, 5.0), gain=st.floats(1.0, 500.0),
       ff=st.booleans(), offset=st.floats(-50.0, 50.0), valve_model=st.sampled_from([0, 1]),
       kp=st.floats(0.0, 0.1), ki=st.floats(0.0, 5.0),
       ms=st.lists(st.tuples(st.floats(0.0, 0.2), st.floats(-1.0, 1.0), st.floats(1.1e5, 5.9e5),
                             st.one_of(st.floats(250.0, 350.0), st.just(math.nan)),
                             st.floats(-200.0, 400.0), st.floats(-200.0, 200.0)),
                   min_size=1, max_size=4))
def test_compiled_laws_equal_the_controllers(rho, mv, gain, ff, offset, valve_model, kp, ki, ms):
    """The laws of ``force_scaling`` and ``pi_force``, compiled (when numba is there), give
    the controllers' commands, references and states on the same samples."""
    from amplifier.controllers import force_scaling, pi_force, protocol, signals
    from amplifier.controllers.base import Measurement, PlantInfo
    from amplifier.controllers.force_scaling import ForceScalingConfig
    from amplifier.controllers.pi_force import PIForce, PIForceConfig

    c1, c2, pcr = (0.8, 2e-6, valve.critical_ratio(1.4)) if valve_model == 0 else (3e-9, 0.3, 0.3)
    info = PlantInfo(R=287.05, gamma=1.4, T0=293.15, patm=101325.0, ps=6e5, Ts=300.0, A1=A1,
                     Ap=A1, L0=0.01, stroke=0.2, Mp=2.0, valve_model=valve_model, valve_c1=c1,
                     valve_c2=c2, pcr=pcr, period=1e-3)
    k = compiled.kernels()
    fs = ForceScaling(ForceScalingConfig(type="force_scaling", rho=rho, virtual_mass=mv,
                                         pressure_gain=gain, feedforward=ff), info)
    pi = PIForce(PIForceConfig(type="pi_force", rho=rho, virtual_mass=mv, kp=kp, ki=ki), info)
    for ctl, ref_index in ((fs, force_scaling.S_REF), (pi, pi_force.S_REF)):
        ctl.reset()
        ctl.force_offset = offset
        flat = protocol.find(ctl)
        law = compiled.law_module(k, flat)
        numbers, state = flat.k.copy(), flat.st.copy()
        numbers[force_scaling.K_OFFSET if ctl is fs else pi_force.K_OFFSET] = offset
        cmd = np.zeros(signals.N_COMMAND)
        for i, (x, v, p, T, Fh, Fe) in enumerate(ms):
            t = 1e-3 * i
            m = Measurement(t=t, x=x, v=v, p=p, T=T, Fh=Fh, Fe=Fe)
            u_ref = ctl.sample(m)
            law.sample(numbers, state, protocol.measured(m), cmd)
            assert cmd[signals.C_U] == pytest.approx(u_ref, rel=1e-12, abs=1e-15), ctl.name
            np.testing.assert_allclose(state, ctl.law_state, rtol=1e-12, atol=1e-12)
            assert ctl.force_reference == pytest.approx(law.reference(numbers, state),
                                                        rel=1e-12, abs=1e-12)


# ------------------------------------------------------------------ whole simulations

CASES = [("paper-sinusoid.yaml", None), ("paper-sinusoid.yaml", "closed"),
         ("wall-contact.yaml", None), ("gas-spring.yaml", None), ("hot-supply.yaml", None),
         ("free-motion.yaml", None), ("wall-contact.yaml", "pi_force"),
         ("heavy-mass.yaml", "pi_force")]


def _load(name, controller=None, duration=0.4, overrides=()):
    s = scenario.load(SCENARIOS / name, [f"simulation.duration={duration}", *overrides])
    if controller:
        s = scenario.with_controller(s, scenario.controller_by_name(s, controller))
    return s


def assert_same_trajectory(ref, got, rel=1e-9):
    assert got.status == ref.status
    assert got.reason == ref.reason, ("amplifier.compiled.Batch.run words a failure as the "
                                      "loop of amplifier.simulation.simulate does: keep them alike")
    assert got.n == ref.n
    assert got.has_force_reference == ref.has_force_reference
    for name, a in ref.columns.items():
        b = got[name]
        scale = max(float(np.max(np.abs(a))), 1e-300)
        err = float(np.max(np.abs(a - b))) / scale
        assert err <= rel, f"{name}: relative difference {err:.3g}"


@needs_numba
@pytest.mark.parametrize("name,controller", CASES)
def test_batch_simulation_equals_pure(kernels, name, controller):
    s = _load(name, controller)
    ref = simulation.simulate(s, compiled=False)
    got = simulation.simulate(s, compiled=True)
    assert "with the controller law" in got.solver["method"]
    assert "compiled" not in ref.solver["method"]
    assert_same_trajectory(ref, got)
    assert got.solver["rhs_evaluations"] == ref.solver["rhs_evaluations"]
    assert got.diagnostics.keys() == ref.diagnostics.keys()
    for key, value in ref.diagnostics.items():  # the law's state, kept by the kernel
        assert got.diagnostics[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key


@needs_numba
@pytest.mark.parametrize("name,controller", CASES[:3])
def test_interval_simulation_equals_pure(kernels, monkeypatch, name, controller):
    """A controller kept in Python: one compiled call per hold interval."""
    monkeypatch.setenv(compiled.ENV_SWITCH, "interval")
    s = _load(name, controller)
    ref = simulation.simulate(s, compiled=False)
    got = simulation.simulate(s)
    assert got.solver["method"].endswith(", compiled")
    assert_same_trajectory(ref, got)


class _ScaledForceScaling(ForceScaling):
    """A subclass: not the compiled law, so it must run in Python."""

    def sample(self, m):
        return 0.999 * super().sample(m)


@needs_numba
def test_subclassed_controller_stays_in_python(kernels):
    from amplifier import assemble

    s = _load("paper-sinusoid.yaml")
    period = 1.0 / s.simulation.control_rate
    info = assemble.plant_info(assemble.plant_model(s), period)
    ref = simulation.simulate(s, _ScaledForceScaling(s.controller, info), compiled=False)
    got = simulation.simulate(s, _ScaledForceScaling(s.controller, info))
    assert got.solver["method"].endswith(", compiled")
    assert_same_trajectory(ref, got)


@needs_numba
def test_failed_run_is_reported_alike(kernels):
    """A run that leaves the physical region fails the same way on both paths."""
    # the hand pulls the piston through a soft end stop into the dead volume
    s = _load("paper-sinusoid.yaml", duration=0.3,
              overrides=["actuator.initial.x=0.0", "actuator.initial.p=1.2e5",
                         "human.motion.offset=-0.3", "actuator.end_stop.stiffness=1e3"])
    ref = simulation.simulate(s, compiled=False)
    got = simulation.simulate(s)
    assert ref.status == "failed" and "solver" in ref.reason
    assert got.status == ref.status and got.n == ref.n
    assert got.reason.split(" at t = ")[0] == ref.reason.split(" at t = ")[0]
    assert_same_trajectory(ref, got)


@needs_numba
def test_profile_series_equals_reference(kernels):
    t = np.linspace(-1.0, 8.0, 997)
    for kind, make in PROFILES.items():
        code = make()
        ref = np.array([profiles.evaluate(code, ti)[0] for ti in t])
        np.testing.assert_array_equal(kernels.profile_series(code, t), ref, err_msg=kind)


# ------------------------------------------------------------------ without numba


@pytest.mark.parametrize("method", ["rk4", "dopri5"])
@pytest.mark.parametrize("name,controller", [("paper-sinusoid.yaml", None),
                                             ("gas-spring.yaml", None),
                                             ("wall-contact.yaml", "force_scaling"),
                                             ("wall-contact.yaml", "pi_force")])
def test_batch_kernel_in_python_reproduces_the_loop(name, controller, method):
    """The loop's ``_batch`` interpreted (no numba) gives the Python loop's numbers exactly."""
    from amplifier import assemble, integrate
    from amplifier.controllers import registry

    s = _load(name, controller, duration=0.1 if name != "wall-contact.yaml" else 0.4,
              overrides=[f"simulation.method={method}"])
    ref = simulation.simulate(s, compiled=False)
    period = 1.0 / s.simulation.control_rate
    ctl = registry.build(s.controller, assemble.plant_info(assemble.plant_model(s), period))
    model = assemble.plant_model(s, rho=ctl.rho)
    batch = compiled.batch_for(None, s, ctl, model)
    assert not batch.python
    y = assemble.initial_state(s, model)
    atol = simulation.tolerances(model, y, s.simulation.rtol)
    times, is_out, is_ctl = simulation.sample_times(s.simulation.duration, s.simulation.output_rate,
                                                  s.simulation.control_rate)
    n = int(np.count_nonzero(is_out))
    rec = [np.empty(n), np.empty((n, len(y))), np.empty((n, plant.N_OUTPUTS)),
           np.empty(n), np.empty(n), np.empty(n)]
    h = min(1e-4, times[1] - times[0])
    k, status, reason, evals, steps, has_ref, _ = batch.run(
        model, y, h, atol, s.simulation.rtol, integrate.METHODS[method], times, is_out, is_ctl,
        *rec)
    assert (k, status, evals, steps) == (ref.n, ref.status, ref.solver["rhs_evaluations"],
                                         ref.solver["steps"])
    np.testing.assert_array_equal(rec[0], ref["t"])
    outputs = plant.OUTPUTS.view(rec[2])  # the record holds a single chamber's states
    np.testing.assert_array_equal(rec[1][:, plant.X], ref["x"])
    np.testing.assert_array_equal(rec[1][:, plant.SUPPLIED], ref["supplied"])
    np.testing.assert_array_equal(outputs.p, ref["p"])
    np.testing.assert_array_equal(rec[3], ref["u"])
    assert has_ref == ref.has_force_reference


def test_switched_off_runs_the_pure_path(monkeypatch):
    monkeypatch.setenv(compiled.ENV_SWITCH, "0")
    assert not compiled.available()
    assert compiled.kernels() is None
    assert compiled.warmup() == 0.0
    with pytest.raises(ImportError):
        compiled.kernels(True)
    tr = simulation.simulate(_load("paper-sinusoid.yaml", duration=0.05))
    assert tr.status == "ok" and "compiled" not in tr.solver["method"]


@needs_numba
def test_source_stamp_covers_every_compiled_module():
    names = {p.name for p in compiled._source_files()}
    for mod in ("plant.py", "integrate.py", "valve.py", "storage.py", "chamber.py",
                "mechanics.py", "profiles.py", "environment.py", "human.py", "compiled.py",
                "layout.py", "loop.py", "signals.py", "protocol.py"):
        assert mod in names
    assert len(compiled.source_stamp()) == 64


# ------------------------------------------------------------------ the one loop


class _Counting(ForceScaling):
    """A Python controller (a subclass) with a storage of its own: the number of samples
    taken so far and the measured position, so that each row shows which sample's state
    and which measurement the loop recorded it with."""

    def reset(self):
        super().reset()
        self.n_samples = 0

    def sample(self, m):
        self.n_samples += 1
        return super().sample(m)

    def storage(self, m):
        return 1000.0 * self.n_samples + m.x


def _counting(s):
    from amplifier import assemble

    period = 1.0 / s.simulation.control_rate
    return _Counting(s.controller, assemble.plant_info(assemble.plant_model(s), period))


@pytest.mark.parametrize("use_numba", [False, pytest.param(True, marks=needs_numba)])
def test_python_controller_storage_is_recorded_per_row(use_numba):
    """Through the kernel's returns to Python: each output row records the storage of the
    controller as it was after the last control sample at or before the row, evaluated at
    the row's own measurement; rows between samples (control at 250 Hz, output at 1 kHz)
    see the state of the sample before them."""
    s = _load("paper-sinusoid.yaml", duration=0.1, overrides=["simulation.control_rate=250"])
    tr = simulation.simulate(s, _counting(s), compiled=use_numba)
    assert tr.status == "ok" and tr.n == 101
    n_before = np.floor(tr["t"] * 250.0 + 1e-9) + 1.0  # samples at or before each row
    np.testing.assert_array_equal(tr["S_controller"], 1000.0 * n_before + tr["x"])


@needs_numba
@pytest.mark.parametrize("name,controller,overrides,law", [
    ("paper-sinusoid.yaml", "passive_force_scaling", ("actuator.type=double_acting",), True),
    ("paper-sinusoid.yaml", "passive_force_scaling",
     ("actuator.type=double_acting", "valve.configuration=dual_three_way",
      "valve.time_constant=0.004", "sensors.noise.v=0.001", "sensors.delay=0.002"), True),
    ("wall-contact.yaml", "energy_tank", ("actuator.type=double_acting",), True),
    ("paper-sinusoid.yaml", None, ("sensors.delay=0.002", "sensors.noise.p=100.0"), True),
    ("paper-sinusoid.yaml", None, ("actuator.type=double_acting", "sensors.noise.p=100.0",
                                   "sensors.temperature_measured=false"), True),
])
def test_double_acting_and_sensors_compiled_equal_pure(kernels, name, controller, overrides,
                                                      law):
    """The double-acting actuator and sensors other than ideal, the law compiled: the
    compiled loop and the interpreted one give the same numbers to 1e-8, the seeded noise
    drawn alike."""
    s = _load(name, controller, duration=0.3, overrides=list(overrides))
    ref = simulation.simulate(s, compiled=False)
    got = simulation.simulate(s, compiled=True)
    assert got.solver["method"].endswith(", compiled with the controller law" if law
                                         else ", compiled")
    # 1e-8: the double-acting wall contact's supply rate differs by 1.04e-9 (the compiled
    # plant's floating-point contractions)
    assert_same_trajectory(ref, got, rel=1e-8)
    assert got.solver["rhs_evaluations"] == ref.solver["rhs_evaluations"]


@needs_numba
def test_continuous_law_compiled_equals_pure(kernels):
    """``control_rate: null`` with a ``CONTINUOUS`` law: the law in the right-hand
    side, compiled and interpreted alike; a law with a state of its own keeps sampling."""
    s = _load("gas-spring.yaml", duration=0.5, overrides=["simulation.control_rate=null",
                                                          "simulation.output_rate=100"])
    ref = simulation.simulate(s, compiled=False)
    got = simulation.simulate(s, compiled=True)
    assert "the command in the right-hand side" in got.solver["method"]
    assert got.n == 51 and got.solver["steps"] < 1000
    assert_same_trajectory(ref, got)
    fs = _load("free-motion.yaml", duration=0.05, overrides=["simulation.control_rate=null"])
    tr = simulation.simulate(fs)
    assert "per hold interval" in tr.solver["method"]
    assert tr.solver["steps"] >= 0.05 / simulation.CONTINUOUS_PERIOD
