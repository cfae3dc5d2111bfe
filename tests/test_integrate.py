"""The hold-interval integrator (:mod:`amplifier.integrate`) and what the loop takes from it.

- the RK4 step is fourth order and its embedded estimate ``h (k4 - k5) / 6`` is the local
  error of a third-order solution (it shrinks as ``h^4``);
- a step the estimate rejects is redone by the adaptive Dormand-Prince pair, which meets
  the tolerance where one RK4 step would not;
- both methods leave ``f``'s last call at ``(t1, y1)`` and ``work[FSAL] = f(t1, y1)``: the
  simulation loop takes its next measurement from there;
- the measured outputs (``p``, ``Fh``, ``Fe``) do not depend on the valve command, so the
  last stage's outputs are the measurement whatever the command (hypothesis);
- ``rk4`` and ``dopri5`` runs of bundled scenarios agree within the tolerance's reach;
- continuous control (``control_rate: null``) of an open-loop law agrees with scipy's LSODA
  on the same right-hand side and with the 0.1 ms hold, and closes the exergy books.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amplifier import human, integrate, passivity, plant, scenario, simulation
from amplifier.physics import chamber
from model_arrays import model_arrays  # the hand-built 40 mm cylinder (tests/model_arrays.py)

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def _rk4_once(f, y0, h, rtol=1e-8, atol=None):
    """One RK4 interval of ``f`` from 0 to ``h``: ``(y1, evals, steps, work)``."""
    y1 = np.array(y0, dtype=float)
    atol = np.full(y1.shape, 1e-12) if atol is None else atol
    work = integrate.workspace(y1.shape[0])
    f(0.0, y1, work[0], ())
    _, evals, steps, status, _ = integrate.interval(f, 0.0, h, y1, h, rtol, atol, 1e-14,
                                                    100000, integrate.RK4, (), work,
                                                    integrate.adaptive_for(f))
    assert status == integrate.OK
    return y1, evals, steps, work


def test_rk4_integrates_a_cubic_exactly():
    """Simpson's rule is exact for cubics: ``y' = t^3`` from 0 to h gives ``h^4 / 4``."""
    def f(t, y, d, args):
        d[0] = t ** 3

    h = 0.37
    y1, evals, steps, _ = _rk4_once(f, [0.0], h, rtol=1e-15)
    assert (evals, steps) == (4, 1)
    assert y1[0] == pytest.approx(h ** 4 / 4.0, rel=1e-14)


def test_rk4_estimate_is_fourth_order_in_h():
    """For ``y' = -y^2 + sin t`` the estimate falls 16-fold per halving of h (it is the local
    error ``~h^4`` of the embedded third-order solution), the RK4 error 32-fold."""
    def f(t, y, d, args=()):
        d[0] = -y[0] ** 2 + math.sin(t)

    def estimate_and_error(h):
        y0 = np.array([0.8])
        y1 = y0.copy()
        work = integrate.workspace(1)
        f(0.0, y1, work[0])
        # one step with a tolerance so loose that the check passes: y1 and the stages
        integrate.interval(f, 0.0, h, y1, h, 1.0, np.ones(1), 1e-14, 10, integrate.RK4, (), work,
                           integrate.adaptive_for(f))
        est = h / 6.0 * (work[3, 0] - work[integrate.FSAL, 0])
        # reference: the adaptive pair at a very tight tolerance
        ref = integrate.hold_interval(f, 0.0, h, y0, h / 10, 1e-13, np.full(1, 1e-15))[0]
        return abs(est), abs(y1[0] - ref[0])

    (e1, r1), (e2, r2) = estimate_and_error(0.2), estimate_and_error(0.1)
    assert 12.0 < e1 / e2 < 20.0
    assert 24.0 < r1 / r2 < 40.0
    assert r1 < e1  # the kept fourth-order solution is better than the estimate says


def test_rejected_rk4_step_falls_back_to_the_adaptive_pair():
    """``y' = -2000 y`` over 1 ms: RK4 in one step is 0.29 off ``exp(-2)``; the check rejects
    it and Dormand-Prince meets the tolerance."""
    lam = -2000.0

    def f(t, y, d, args):
        d[0] = lam * y[0]

    y1, evals, steps, work = _rk4_once(f, [1.0], 1e-3, rtol=1e-8, atol=np.full(1, 1e-12))
    assert steps > 1 and evals > 4
    assert y1[0] == pytest.approx(math.exp(lam * 1e-3), rel=1e-6)
    assert work[integrate.FSAL, 0] == pytest.approx(lam * y1[0], rel=1e-12)


@pytest.mark.parametrize("method", [integrate.RK4, integrate.DOPRI5])
def test_last_call_is_at_the_end_of_the_interval(method):
    """``work[FSAL]`` and the outputs ``f`` wrote last are those of ``(t1, y1)``."""
    calls = []

    def f(t, y, d, args=()):
        d[0] = y[1]
        d[1] = -50.0 * y[0] - 0.3 * y[1] + math.cos(3.0 * t)
        calls.append((t, y.copy()))

    y1 = np.array([0.1, -0.2])
    work = integrate.workspace(2)
    f(0.2, y1, work[0])
    _, _, _, status, _ = integrate.interval(f, 0.2, 0.21, y1, 1e-3, 1e-9, np.full(2, 1e-12),
                                            1e-14, 10000, method, (), work,
                                            integrate.adaptive_for(f))
    assert status == integrate.OK
    t_last, y_last = calls[-1]
    assert t_last == 0.21
    np.testing.assert_array_equal(y_last, y1)
    d = np.empty(2)
    f(0.21, y1, d)
    np.testing.assert_array_equal(work[integrate.FSAL], d)


def _plant_model():
    return model_arrays(chamber.CONDUCTIVE, 0, 0.0, human.IMPEDANCE, "sine", ["wall", "mass"],
                        20.0)


@settings(max_examples=60, deadline=None)
@given(x=st.floats(0.0, 0.2), v=st.floats(-1.0, 1.0), p=st.floats(1.05e5, 5.9e5),
       T=st.floats(250.0, 350.0), u1=st.floats(-1.0, 1.0), u2=st.floats(-1.0, 1.0),
       t=st.floats(0.0, 10.0))
def test_measured_outputs_do_not_depend_on_the_command(x, v, p, T, u1, u2, t):
    """What the loop measures from the last stage (evaluated with the old command) is what
    an evaluation with any other command gives."""
    P, hp, env = _plant_model()
    y = plant.initial_state(x, v, p, T, 0.0, P)
    dy, o1, o2 = np.empty(plant.N_STATES), np.empty(plant.N_OUTPUTS), np.empty(plant.N_OUTPUTS)
    plant.evaluate(t, y, plant.inputs(u1), P, hp, env, dy, o1)
    plant.evaluate(t, y, plant.inputs(u2), P, hp, env, dy, o2)
    for i in (plant.O_P, plant.O_FH, plant.O_FE, plant.O_FA, plant.O_ACC):
        assert o1[i] == o2[i], plant.OUTPUT_NAMES[i]


@pytest.mark.parametrize("name,controller,duration", [
    ("paper-sinusoid.yaml", None, 2.0),
    ("wall-contact.yaml", "force_scaling", 2.0),
    ("human-lets-go.yaml", "passive_force_scaling", 1.5),
])
def test_rk4_and_dopri5_runs_agree(name, controller, duration):
    """Same verdict, margins within 1e-4 J, books closed to 1e-7 J, on smooth and contact tasks; the
    contact task hands some intervals to the adaptive pair (more steps than intervals)."""
    runs = {}
    for method in ("rk4", "dopri5"):
        s = scenario.load(SCENARIOS / name, [f"simulation.duration={duration}",
                                             f"simulation.method={method}"])
        if controller:
            s = scenario.with_controller(s, scenario.controller_by_name(s, controller))
        tr = simulation.simulate(s, compiled=False)
        runs[method] = (tr, passivity.judge(tr, s.monitor.storage, s.monitor.tolerance))
    (a, va), (b, vb) = runs["rk4"], runs["dopri5"]
    assert a.status == b.status == "ok"
    assert va.passive == vb.passive
    for key in ("exergy", "adiabatic", "isothermal"):
        assert va.storages[key].min_margin == pytest.approx(vb.storages[key].min_margin,
                                                            abs=1e-4)
    assert va.energy_balance["exergy_residual"] < 1e-7
    assert "rk4" in a.solver["method"] and "dopri5" in b.solver["method"]
    intervals = a.n - 1
    if name == "wall-contact.yaml":
        assert a.solver["steps"] > intervals
    elif name == "paper-sinusoid.yaml":  # free motion: one RK4 step per interval, always
        assert a.solver["steps"] == intervals
        # five per interval, the first measurement and the last sample's record
        assert a.solver["rhs_evaluations"] <= 5 * intervals + 2


# ------------------------------------------------------------------ continuous control

VALVE_SPRING = """\
name: valve-spring-test
description: open-loop sine valve command against a spring, continuous control
actuator:
  heat_transfer: {model: conductive, K: 0.5}
  initial: {x: 0.05, v: 0.0, p: 1.5e5}
load: {mass: 2.0}
human: {model: force, force: {type: constant, value: 0.0}}
environment: {model: spring, stiffness: 20000.0, damping: 20.0, rest: 0.1}
controller:
  type: open_loop
  command: {type: sine, amplitude: 0.2, frequency: 1.0, offset: 0.0}
simulation: {duration: 1.0, output_rate: 100.0, control_rate: null, rtol: 1.0e-7}
"""


def _valve_spring(*overrides):
    return scenario.loads(VALVE_SPRING, source="valve-spring-test.yaml",
                          overrides=list(overrides))


def _solve_ivp_reference(s, rtol: float):
    """The same plant and command under scipy's LSODA: ``plant.evaluate`` as the right-hand
    side, the open-loop command evaluated at each call (the bench's baseline's way)."""
    from scipy.integrate import solve_ivp

    from amplifier import assemble, profiles
    from amplifier.controllers import registry

    model = assemble.plant_model(s)
    ctl = registry.build(s.controller, assemble.plant_info(model, simulation.CONTINUOUS_PERIOD))
    P, hp, env = model.params, model.human_profile, model.environment
    y0 = assemble.initial_state(s, model)
    scratch = np.empty(plant.N_OUTPUTS)

    def f(t, y):
        dy = np.empty(len(y))  # a single-acting run's states (plant.N_STATES_SINGLE)
        u = min(max(profiles.evaluate(ctl._code, t)[0], -1.0), 1.0)
        plant.evaluate(t, y, plant.inputs(u), P, hp, env, dy, scratch)
        return dy

    t_out = simulation.sample_times(s.simulation.duration, s.simulation.output_rate,
                                  s.simulation.output_rate)[0]
    sol = solve_ivp(f, (0.0, s.simulation.duration), y0, method="LSODA", rtol=rtol,
                    atol=simulation.tolerances(model, y0, rtol), t_eval=t_out)
    assert sol.success
    return sol


def _largest_relative_difference(tr, y: np.ndarray) -> float:
    """Over ``x, v, m, T``: each channel's largest deviation over its largest magnitude."""
    worst = 0.0
    for name, row in (("x", plant.X), ("v", plant.V), ("m", plant.M), ("T", plant.TEMP)):
        worst = max(worst, float(np.max(np.abs(tr[name] - y[row])) / np.max(np.abs(y[row]))))
    return worst


def test_continuous_open_loop_is_integrated_in_the_right_hand_side():
    """``control_rate: null`` with an open-loop law: the command is evaluated inside the
    right-hand side, the integrator steps freely between output samples (far fewer steps
    than 0.1 ms holds), the result agrees with a tight LSODA solution of the same plant to
    1e-5 (a global error; the run's local rtol is 1e-7) and with the 0.1 ms sample-and-hold
    run to 5e-4 (the hold's own error, first order in the period), and the exergy books
    close."""
    s = _valve_spring()
    tr = simulation.simulate(s)
    assert tr.status == "ok"
    assert "the command in the right-hand side" in tr.solver["method"]
    assert tr.n == 101
    assert tr.solver["steps"] < s.simulation.duration / simulation.CONTINUOUS_PERIOD / 5
    ref = _solve_ivp_reference(s, rtol=1e-10)
    np.testing.assert_array_equal(tr["t"], ref.t)
    assert _largest_relative_difference(tr, ref.y) < 1e-5
    # the command recorded at each sample is the law's at that time
    np.testing.assert_allclose(tr["u"], 0.2 * np.sin(2 * np.pi * tr["t"]), atol=1e-12)
    verdict = passivity.judge(tr, s.monitor.storage, s.monitor.tolerance)
    assert verdict.energy_balance["exergy_residual"] < 1e-6
    held_rate = 1.0 / simulation.CONTINUOUS_PERIOD
    held = simulation.simulate(_valve_spring(f"simulation.control_rate={held_rate}"))
    assert "per hold interval" in held.solver["method"]
    np.testing.assert_array_equal(held["t"], tr["t"])
    assert _largest_relative_difference(held, _rows(tr)) < 5e-4


def _rows(tr) -> np.ndarray:
    """A trajectory's ``x, v, m, T`` as rows indexed like the plant's states."""
    y = np.zeros((plant.N_STATES, tr.n))
    for name, row in (("x", plant.X), ("v", plant.V), ("m", plant.M), ("T", plant.TEMP)):
        y[row] = tr[name]
    return y
