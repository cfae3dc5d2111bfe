"""The double-acting actuator (docs/physics.md §10): plant, books and storages.

- the exergy power of the books (``-Fa v + Pi_flow1 + Pi_flow2 + heat ports``, as the plant
  integrates them) against finite differences of :func:`amplifier.physics.joint_storage.exergy`
  along the plant's own derivatives, over random states (hypothesis);
- with the valves shut, adiabatic and without friction, both chambers keep their mass and
  the total energy is conserved; with heat, the joint exergy only falls;
- the whole simulator against an independent implementation written here from the §3,
  §4 and §10 equations (scipy ``solve_ivp``), open loop, both valve configurations;
- a run folder of a double-acting run holds the rod side's columns and closes its books.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from amplifier import assemble, plant, simulation
from amplifier import scenario as sc
from amplifier.physics import chamber, joint_storage
from model_arrays import double_acting, model_arrays  # tests/model_arrays.py

R, GAMMA, T0, PATM = 287.05, 1.4, 293.15, 101325.0
CV = R / (GAMMA - 1.0)


def _state(P, x, v, p1, T1, p2, T2, spool=0.0):
    y = plant.initial_state(x, v, p1, T1, spool, P, p2, T2)
    assert y.shape == (plant.N_STATES,)
    return y


def _joint_exergy(P, y):
    n = plant.PARAMS.view(P)
    return joint_storage.exergy(y[plant.M], y[plant.TEMP], y[plant.M2], y[plant.TEMP2],
                                y[plant.X], R=n.R, gamma=n.gamma, T0=n.T0, patm=n.patm,
                                Ar=n.A1 - n.A2, L1=n.L0, L2=n.L2, stroke=n.stroke)


@settings(max_examples=150, deadline=None)
@given(heat=st.sampled_from([chamber.ADIABATIC, chamber.CONDUCTIVE, chamber.WALL]),
       valve_model=st.sampled_from([0, 1]), config=st.sampled_from([1, 2]),
       x=st.floats(0.01, 0.19), v=st.floats(-1.0, 1.0),
       p1=st.floats(0.5e5, 5.9e5), T1=st.floats(220.0, 450.0),
       p2=st.floats(0.5e5, 5.9e5), T2=st.floats(220.0, 450.0),
       u=st.floats(-1.0, 1.0), u2=st.floats(-1.0, 1.0))
def test_book_rate_is_the_derivative_of_the_joint_exergy(heat, valve_model, config, x, v, p1,
                                                         T1, p2, T2, u, u2):
    """``dW_ex2/dt = -Fa v + Pi_flow1 + Pi_flow2 + Q1 (1 - T0/T1) + Q2 (1 - T0/T2)``."""
    P, hp, env = model_arrays(heat, valve_model, 0.0, 1, "sine", ["spring"], 0.0)
    double_acting(P, config)
    y = _state(P, x, v, p1, T1, p2, T2)
    dy, out = np.empty(plant.N_STATES), np.empty(plant.N_OUTPUTS)
    plant.evaluate(0.3, y, plant.inputs(u, u2), P, hp, env, dy, out)
    books = dy[plant.MECH] + dy[plant.FLOW] + dy[plant.HEAT]
    # central difference of W_ex2 along the plant's own state derivative
    idx = [plant.X, plant.M, plant.TEMP, plant.M2, plant.TEMP2]
    h = 1e-6 / max(1e-12, max(abs(dy[i]) / max(abs(y[i]), 1e-9) for i in idx))
    yp, ym = y.copy(), y.copy()
    for i in idx:
        yp[i] += h * dy[i]
        ym[i] -= h * dy[i]
    fd = (_joint_exergy(P, yp) - _joint_exergy(P, ym)) / (2.0 * h)
    scale = sum(abs(dy[i]) * abs(y[i]) for i in idx) * 1e-3 + abs(out[plant.O_FA] * v) + 1e-9
    # the heat ports destroy exergy: each <= 0
    assert out[plant.O_HEAT_EX] <= 1e-12 and out[plant.O_HEAT_EX2] <= 1e-12
    assert abs(books - fd) <= 1e-5 * max(scale, abs(books), abs(fd)), (books, fd)


def _da_scenario(extra: str = "", config: str = "five_three", heat: str = "adiabatic",
                 controller: str = "{type: closed}", human: str = "0.0",
                 duration: float = 1.0, friction: str = "{viscous: 0.0, coulomb: 0.0}",
                 env: str = "{model: spring, stiffness: 2000.0, damping: 0.0, rest: 0.1}",
                 rtol: float = 1e-9, initial: str = "{x: 0.08, v: 0.2, p: 2.5e5, p_rod: 1.8e5, T_rod: 330.0}"):
    text = f"""
name: da-test
actuator:
  type: double_acting
  bore: 0.032
  rod_diameter: 0.012
  stroke: 0.2
  dead_length: 0.01
  dead_length_rod: 0.012
  heat_transfer: {heat}
  friction: {friction}
  initial: {initial}
valve: {{model: orifice, configuration: {config}, area_max: 3.0e-6}}
load: {{mass: 2.0}}
human: {{model: force, force: {{type: constant, value: {human}}}}}
environment: {env}
controller: {controller}
simulation: {{duration: {duration}, output_rate: 200.0, control_rate: 200.0, rtol: {rtol}}}
{extra}"""
    return sc.loads(text, "da-test.yaml")


@pytest.mark.parametrize("compiled", [False, True])
def test_valves_shut_conserve_both_masses_and_the_energy(compiled):
    s = _da_scenario(heat="{model: adiabatic}")
    traj = simulation.simulate(s, compiled=compiled)
    assert traj.status == "ok", traj.reason
    c = traj.columns
    assert np.allclose(c["m"], c["m"][0], rtol=1e-12) and np.allclose(c["m2"], c["m2"][0], rtol=1e-12)
    model = assemble.plant_model(s)
    n = model.named
    Ar = n.A1 - n.A2
    energy = (c["m"] * CV * c["T"] + c["m2"] * CV * c["T2"] + 0.5 * n.Mp * c["v"] ** 2
              + 0.5 * 2000.0 * (c["x"] - 0.1) ** 2 + n.patm * Ar * c["x"])
    assert np.ptp(energy) <= 1e-7 * np.abs(energy).max()
    assert np.ptp(c["x"]) > 0.01  # it moved: the gas springs did work
    # the books hold the exergy with no flow: mech alone
    assert np.allclose(c["flow"], 0.0) and np.allclose(c["heat"], 0.0)


def test_heat_only_destroys_the_joint_exergy_with_the_valves_shut():
    s = _da_scenario(heat="{model: wall, h: 30.0}")
    c = simulation.simulate(s).columns
    mech_energy = 0.5 * 2.0 * c["v"] ** 2 + 0.5 * 2000.0 * (c["x"] - 0.1) ** 2
    total = c["W_ex"] + mech_energy  # what the shut actuator and its spring still hold
    assert np.all(np.diff(total) <= 1e-9 * total.max())
    assert c["heat"][-1] < 0.0 and np.all(c["Q2"][1:] != 0.0)


# ---------------------------------------------------------------- an independent model


def _orifice(pu, pd, Tu, area, Cf=0.8):
    """§3 orifice flow kg/s from pu to pd with the laminar region above r = 0.999."""
    if area <= 0.0 or pd >= pu:
        return 0.0
    pcr = (2.0 / (GAMMA + 1.0)) ** (GAMMA / (GAMMA - 1.0))

    def unit(r):
        if r <= pcr:
            return math.sqrt(GAMMA / (R * Tu)) * (2.0 / (GAMMA + 1.0)) ** (
                (GAMMA + 1.0) / (2.0 * (GAMMA - 1.0)))
        return math.sqrt(2.0 * GAMMA / ((GAMMA - 1.0) * R * Tu)
                         * (r ** (2.0 / GAMMA) - r ** ((GAMMA + 1.0) / GAMMA)))

    r = pd / pu
    if r > 0.999:
        return Cf * area * pu * unit(0.999) * (1.0 - r) / 0.001
    return Cf * area * pu * unit(r)


def _port(a, p, T, ps, Ts, amax):
    """Signed flow kg/s into a chamber at p, T through a 3-way port opened a in [-1, 1],
    and the temperature of what enters."""
    if a >= 0.0:
        src, Tsrc = ps, Ts
    else:
        src, Tsrc = PATM, T0
    area = min(abs(a), 1.0) * amax
    if src >= p:
        return _orifice(src, p, Tsrc, area), Tsrc
    return -_orifice(p, src, T, area), Tsrc


def _reference(config, command, command_rod, t_grid, y0, *, D, d, L1, L2, Ls, Mp, k_env,
               rest, ps, Ts, amax, K):
    """The §10 plant from scratch: states x, v, m1, T1, m2, T2; conductive heat K W/K per
    chamber; a spring; the command held over each control interval."""
    A1 = math.pi * D * D / 4.0
    Ar = math.pi * d * d / 4.0
    A2 = A1 - Ar

    def rhs(t, y, u, u2):
        x, v, m1, T1, m2, T2 = y
        V1, V2 = A1 * (L1 + x), A2 * (L2 + Ls - x)
        p1, p2 = m1 * R * T1 / V1, m2 * R * T2 / V2
        a2 = -u if config == "five_three" else u2
        q1, Tin1 = _port(u, p1, T1, ps, Ts, amax)
        q2, Tin2 = _port(a2, p2, T2, ps, Ts, amax)
        out = []
        for q, Tin, m, T, p, dV in ((q1, Tin1, m1, T1, p1, A1 * v), (q2, Tin2, m2, T2, p2, -A2 * v)):
            mi, mo = max(q, 0.0), max(-q, 0.0)
            Q = K * (T0 - T)
            dT = (mi * (GAMMA * CV * Tin - CV * T) - mo * R * T - p * dV + Q) / (m * CV)
            out.append((mi - mo, dT))
        Fa = p1 * A1 - p2 * A2 - PATM * Ar
        acc = (Fa - k_env * (x - rest)) / Mp
        return [v, acc, out[0][0], out[0][1], out[1][0], out[1][1]]

    ys = [np.array(y0, float)]
    for t0, t1 in zip(t_grid[:-1], t_grid[1:]):
        u, u2 = command(t0), command_rod(t0)
        sol = solve_ivp(rhs, (t0, t1), ys[-1], args=(u, u2), method="LSODA", rtol=1e-10,
                        atol=[1e-12, 1e-10, 1e-14, 1e-8, 1e-14, 1e-8])
        ys.append(sol.y[:, -1])
    return np.array(ys)


@pytest.mark.parametrize("config", ["five_three", "dual_three_way"])
def test_plant_agrees_with_an_independent_implementation(config):
    ctrl = ("{type: open_loop, command: {type: sine, amplitude: 0.6, frequency: 2.0}"
            + (", command_rod: {type: sine, amplitude: 0.8, frequency: 1.5, phase: 1.0}}"
               if config == "dual_three_way" else "}"))
    s = _da_scenario(config=config, heat="{model: conductive, K: 0.4}", controller=ctrl,
                     initial="{x: 0.1, v: 0.0, p: 2.0e5, p_rod: 2.2e5, T_rod: 310.0}",
                     duration=0.6)
    traj = simulation.simulate(s)
    assert traj.status == "ok", traj.reason
    c = traj.columns
    y0 = [c[k][0] for k in ("x", "v", "m", "T", "m2", "T2")]
    ref = _reference(config, lambda t: max(-1.0, min(1.0, 0.6 * math.sin(2 * math.pi * 2.0 * t))),
                     lambda t: max(-1.0, min(1.0, 0.8 * math.sin(2 * math.pi * 1.5 * t + 1.0))),
                     c["t"], y0, D=0.032, d=0.012, L1=0.01, L2=0.012, Ls=0.2, Mp=2.0,
                     k_env=2000.0, rest=0.1, ps=s.supply.p, Ts=s.supply.T, amax=3.0e-6, K=0.4)
    for j, k in enumerate(("x", "v", "m", "T", "m2", "T2")):
        scale = np.abs(ref[:, j]).max()
        assert np.max(np.abs(c[k] - ref[:, j])) <= 2e-5 * scale, k
    assert np.ptp(c["m2"]) > 0.2 * c["m2"][0]  # the rod side's valve did work
    A2 = math.pi * (0.032 ** 2 - 0.012 ** 2) / 4.0
    assert np.allclose(c["p2"] * A2 * (0.212 - c["x"]), c["m2"] * R * c["T2"], rtol=1e-12)
    if config == "dual_three_way":
        assert np.allclose(c["u2"], [max(-1, min(1, 0.8 * math.sin(2 * math.pi * 1.5 * t + 1.0)))
                                     for t in c["t"]])


def test_rod_side_stays_finite_at_unphysical_trial_states():
    P, hp, env = model_arrays(chamber.WALL, 0, 0.0, 1, "sine", ["free"], 0.0)
    double_acting(P, 1)
    for m2, T2, x in ((-1e-4, 300.0, 0.1), (0.0, 0.0, 0.1), (1e-4, -10.0, 0.1), (1e-4, 300.0, 0.25)):
        y = _state(P, 0.1, 0.3, 2e5, 300.0, 2e5, 300.0)
        y[plant.M2], y[plant.TEMP2], y[plant.X] = m2, T2, x
        dy, out = np.empty(plant.N_STATES), np.empty(plant.N_OUTPUTS)
        with np.errstate(all="raise"):
            plant.evaluate(0.0, y, plant.inputs(0.5), P, hp, env, dy, out)
        assert np.all(np.isfinite(dy)) and np.all(np.isfinite(out))
        assert simulation.unphysical(y, P) != ""


# ---------------------------------------------------------------- whole runs


@pytest.mark.parametrize("valve, heat", [
    ("{model: orifice, configuration: dual_three_way, area_max: 3.0e-6, time_constant: 0.005}",
     "{model: isothermal}"),
    ("{model: iso6358, configuration: five_three, C: 1.0e-8, b: 0.3, time_constant: 0.003}",
     "{model: wall, h: 25.0}"),
    ("{model: iso6358, configuration: dual_three_way, C: 1.0e-8, b: 0.3}", "{model: adiabatic}"),
])
def test_books_close_for_every_valve_and_heat_model(valve, heat):
    from amplifier import passivity

    ctrl = ("{type: open_loop, command: {type: sine, amplitude: 0.7, frequency: 1.0}"
            + (", command_rod: {type: sine, amplitude: 0.5, frequency: 2.0}}"
               if "dual" in valve else "}"))
    text = f"""
name: da-books
actuator:
  type: double_acting
  heat_transfer: {heat}
  initial: {{x: 0.1, p: 2.0e5, p_rod: 2.5e5}}
valve: {valve}
human: {{model: force, force: {{type: constant, value: 0.0}}}}
environment: {{model: spring, stiffness: 1000.0, rest: 0.1}}
controller: {ctrl}
simulation: {{duration: 1.0}}
"""
    s = sc.loads(text)
    traj = simulation.simulate(s)
    assert traj.status == "ok", traj.reason
    verdict = passivity.judge(traj, "exergy", 1e-6)
    assert verdict.energy_balance["exergy_residual"] < 1e-6
    assert np.all(np.diff(traj["heat"]) <= 1e-12 * max(1.0, np.abs(traj["W_ex"]).max()))
    assert np.ptp(traj["m2"]) > 0.05 * traj["m2"][0]  # the rod side's valve moved air
    if "isothermal" in heat:
        assert np.allclose(traj["T2"], s.ambient.T) and np.allclose(traj["T"], s.ambient.T)
    if "dual" in valve:
        assert "u2" in traj.columns and np.ptp(traj["u2"]) > 0.5


@pytest.mark.parametrize("kind, tolerance", [("force_scaling", 0.15), ("pi_force", 0.5)])
def test_force_controllers_realise_fa_in_both_directions(kind, tolerance):
    """On push-pull the forces are a few N: the model-based inversion tracks them within
    15 %, the model-free PI (default gains, tuned for the paper's tens of N) within 50 %."""
    s = sc.load("push-pull", [f"controller.type={kind}", "simulation.duration=3.0"])
    traj = simulation.simulate(s)
    assert traj.status == "ok", traj.reason
    fa, ref, fh = traj["Fa"], traj["Fa_ref"], traj["Fh"]
    later = traj["t"] > 0.5
    assert fh[later].min() < -0.5 and fh[later].max() > 0.5  # the human pushes and pulls
    assert fa[later].min() < -3.0 and fa[later].max() > 3.0  # and so does the actuator
    err = np.sqrt(np.mean((fa - ref)[later] ** 2)) / np.sqrt(np.mean(ref[later] ** 2))
    assert err < tolerance, err


def test_every_controller_runs_on_a_switched_single_acting_task(tmp_path, capsys):
    """``hpa compare`` of a single-acting task switched by one option: every controller
    runs (or fails with a line), none raises."""
    from amplifier import cli

    code = cli.main(["compare", "human-lets-go", "--set", "actuator.type=double_acting",
                     "--set", "simulation.duration=0.4", "--out", str(tmp_path / "cmp")])
    captured = capsys.readouterr()
    assert code in (0, 1), captured.err
    assert "Traceback" not in captured.err
    reports = sorted((tmp_path / "cmp").glob("*/report.json"))
    assert len(reports) == 5
    import json

    for r in reports:
        rep = json.loads(r.read_text())
        assert rep["status"] == "ok" and rep["energy_balance"]["exergy_residual"] < 1e-6


def test_linearised_double_acting_loop_matches_the_sampled_one():
    """``hpa linear`` on the double-acting loop: the force-rate inversion of both chambers
    linearised about the push-pull rest point predicts the sampled nonlinear loop."""
    from amplifier import linear

    s = sc.load("push-pull")
    res = linear.analyse(s, indices=False, continuous_limit=False)
    assert res.op.p2 is not None and res.op.residual < 1e-9
    assert np.all(np.real(res.poles) < 1e-6)  # stable (the neutral position pole aside)
    assert res.ideal_deviation["max_rel_magnitude"] < 0.05
    rows = linear.check_nonlinear(s, res, frequencies=(1.0,), settle_periods=0.5,
                                  fit_periods=1.0)
    assert rows[0]["status"] == "ok"
    assert abs(rows[0]["gain_error"]) < 0.01 and abs(rows[0]["phase_error_deg"]) < 1.0


@settings(max_examples=12, deadline=None)
@given(config=st.sampled_from(["five_three", "dual_three_way"]),
       heat=st.sampled_from(["{model: adiabatic}", "{model: conductive, K: 0.8}",
                             "{model: wall, h: 30.0}", "{model: isothermal}"]),
       valve=st.sampled_from(["orifice", "iso6358"]),
       rod=st.floats(0.005, 0.03), p1=st.floats(1.05e5, 5.5e5), p2=st.floats(1.05e5, 5.5e5),
       x0=st.floats(0.03, 0.17), amp=st.floats(0.1, 1.0), freq=st.floats(0.5, 4.0))
def test_random_double_acting_runs_keep_the_invariants(config, heat, valve, rod, p1, p2, x0,
                                                       amp, freq):
    """Random rods, pressures, valves and heat models: the run ends, both chambers obey the
    gas law, W_ex2 >= W_adb2 >= 0 and the books close (docs/physics.md §10)."""
    from amplifier import passivity

    rod_cmd = (f", command_rod: {{type: sine, amplitude: {amp}, frequency: {2 * freq}}}"
               if config == "dual_three_way" else "")
    text = f"""
name: da-random
actuator:
  type: double_acting
  bore: 0.04
  rod_diameter: {rod}
  heat_transfer: {heat}
  initial: {{x: {x0}, p: {p1}, p_rod: {p2}}}
valve: {{model: {valve}, configuration: {config}}}
human: {{model: force, force: {{type: constant, value: 0.0}}}}
environment: {{model: spring, stiffness: 3000.0, damping: 20.0, rest: 0.1}}
controller: {{type: open_loop, command: {{type: sine, amplitude: {amp}, frequency: {freq}}}{rod_cmd}}}
simulation: {{duration: 0.5, output_rate: 500.0}}
"""
    s = sc.loads(text)
    traj = simulation.simulate(s)
    assert traj.status == "ok", traj.reason
    A1 = s.actuator.A1
    A2 = s.actuator.A2
    R = s.gas.R
    np.testing.assert_allclose(traj["p"] * A1 * (0.01 + traj["x"]), traj["m"] * R * traj["T"],
                               rtol=1e-12)
    np.testing.assert_allclose(traj["p2"] * A2 * (0.21 - traj["x"]), traj["m2"] * R * traj["T2"],
                               rtol=1e-12)
    scale = max(1.0, float(np.abs(traj["W_ex"]).max()))
    assert np.all(traj["W_adb"] >= -1e-12 * scale)
    assert np.all(traj["W_ex"] >= traj["W_adb"] - 1e-9 * scale)
    verdict = passivity.judge(traj, "exergy", 1e-6)
    assert verdict.energy_balance["exergy_residual"] < 1e-6


def test_dual_three_way_force_scaling_holds_the_pressure_sum():
    """force_scaling on two 3-way valves fixes the second degree of freedom: the pressure
    sum stays at its start while Fa* is tracked both ways, with less air than one 5/3."""
    runs = {}
    for config in ("five_three", "dual_three_way"):
        s = sc.load("push-pull", [f"valve.configuration={config}", "simulation.duration=3.0"])
        runs[config] = simulation.simulate(s)
    dual, five = runs["dual_three_way"], runs["five_three"]
    total = dual["p"] + dual["p2"]
    assert np.ptp(total) < 0.02 * total[0]
    assert np.ptp(five["p"] + five["p2"]) > 0.3 * total[0]  # the 5/3 leaves it free
    later = dual["t"] > 0.5
    err = np.sqrt(np.mean((dual["Fa"] - dual["Fa_ref"])[later] ** 2))
    assert err < 0.15 * np.sqrt(np.mean(dual["Fa_ref"][later] ** 2))
    assert dual["air_in"][-1] < five["air_in"][-1]
    assert "u2" in dual.columns and np.ptp(dual["u2"]) > 0.05
