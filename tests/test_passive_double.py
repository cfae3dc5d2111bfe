"""passive_force_scaling, energy_tank and passivity_observer on the double-acting actuator
(amplifier/controllers/passive_double.py, docs/controllers.md, docs/physics.md §10).

- the joint-exergy books: each port's ``Pi_flow,i`` (``e_m,i`` at the joint dead state)
  against the finite difference of ``W_ex2`` when air enters or leaves one chamber;
- the bundled double-acting scenarios, on both valve configurations: passive, and the
  monitor's ``S`` is the design storage (the rod side's temperature, not measured, comes
  from the controller's mass observer: with ``T2 = T0`` assumed it differs by 0.39 J on
  press-withdraw);
- the wrappers on the double-acting actuator: the joint-exergy tank is the monitor's storage,
  the observer's ``c2`` estimate is the monitor's ``c2``;
- a hypothesis property over the campaign's boxes run on the double-acting actuator.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amplifier import passivity, runner, scenario
from amplifier.simulation import simulate
from campaign_boxes import box_variants, load_campaign
from amplifier.controllers import books, passive_double
from amplifier.controllers import passive_force_scaling as pfs
from amplifier.controllers.base import PlantInfo

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
DOUBLE = ("push-pull", "press-withdraw", "release")
VALVES = ("five_three", "dual_three_way")
EXAMPLES = 6 if settings.default.max_examples <= 60 else 60
"""Property budget: a few examples in CI, more behind ``--slow`` (each is a simulation)."""


def load(name: str, *sets: str):
    path = SCENARIOS / f"{name}.yaml"
    return scenario.loads(path.read_text(encoding="utf-8"), source=str(path),
                          base_dir=path.parent, overrides=list(sets))


def judge(s, cfg):
    s = scenario.with_controller(s, cfg)
    tr = simulate(s)
    assert tr.status == "ok", tr.reason
    return tr, passivity.judge(tr, s.monitor.storage, s.monitor.tolerance)


def rho_of(s) -> float:
    for cfg in [s.controller, *(s.controllers or ())]:
        if getattr(cfg, "rho", None) is not None:
            return cfg.rho
    return 4.0


# ------------------------------------------------------------------ the joint books

PLANT = PlantInfo(R=287.0, gamma=1.4, T0=293.15, patm=101325.0, ps=6.0e5, Ts=293.15,
                  A1=math.pi * 0.02 ** 2, Ap=math.pi * 0.008 ** 2, L0=0.01, stroke=0.2, Mp=2.0,
                  valve_model=0, valve_c1=0.8, valve_c2=3e-6, pcr=0.528, period=1e-3,
                  double=True, A2=math.pi * (0.02 ** 2 - 0.008 ** 2), L2=0.015, valve_config=1)


@settings(max_examples=40, deadline=None)
@given(x=st.floats(0.0, 0.2), p1=st.floats(0.6e5, 6e5), p2=st.floats(0.6e5, 6e5),
       T1=st.floats(240.0, 400.0), T2=st.floats(240.0, 400.0), side=st.sampled_from([1, 2]),
       inflow=st.booleans())
def test_port_exergy_is_the_rate_of_the_joint_exergy(x, p1, p2, T1, T2, side, inflow):
    """``Pi_flow,i`` (e_m,i at the joint dead state) equals the change of ``W_ex2`` when a
    small mass enters (at the supply temperature) or leaves one closed, still chamber (§8,
    §10): central difference of ``W_ex2`` along the chamber's mass and energy balance."""
    k = books.plant_numbers(pfs.N_K, PLANT, 4.0, 0.0)
    k2 = passive_double.double_numbers(PLANT, 100.0)
    m1, m2 = passive_double.masses(k, k2, x, p1, T1, p2, T2)
    m, T = (m1, T1) if side == 1 else (m2, T2)
    R, g, Tin = k[books.K_R], k[books.K_GAMMA], 320.0
    cv = R / (g - 1.0)
    rate = m * 1e-3  # kg/s
    mi, mo = (rate, 0.0) if inflow else (0.0, rate)
    T_in = Tin if inflow else T

    def state(h):
        mm = m + (mi - mo) * h                                 # mass balance
        TT = (m * cv * T + (mi * (cv + R) * T_in - mo * (cv + R) * T) * h) / (mm * cv)
        return mm, TT                                          # energy balance, V fixed

    def w(h):
        mm, TT = state(h)
        a = (mm, TT, m2, T2) if side == 1 else (m1, T1, mm, TT)
        return passive_double.exergy2(k, k2, *a, x)

    h = 1e-4
    fd = (w(h) - w(-h)) / (2 * h)
    e1, e2 = passive_double.specific_exergies(k, k2, m1, T1, m2, T2, x)
    pi = passive_double.port_exergy(k, mi, mo, T_in, T, e1 if side == 1 else e2)
    assert pi == pytest.approx(fd, rel=1e-4, abs=1e-9 * (1.0 + abs(fd)) + 1e-12)


def test_a_shut_valve_lets_no_exergy_in():
    """The gate's safe action: every port shut costs exactly nothing, any opening costs
    or credits something (the prediction is not identically zero)."""
    k = books.plant_numbers(pfs.N_K, PLANT, 4.0, 0.0)
    k[books.K_SAFETY] = 1.5
    k2 = passive_double.double_numbers(PLANT, 100.0)
    args = (0.05, 0.1, 2e5, 293.15, 1.5e5, 293.15, 1e-3)
    assert passive_double.hold_cost(k, k2, 0.0, 0.0, *args) == 0.0
    assert passive_double.hold_cost(k, k2, 1.0, -1.0, *args) > 0.0     # fills the cap side
    # venting the cap side (2 bar) while the rod side fills: not free either way
    assert passive_double.hold_cost(k, k2, -1.0, 1.0, *args) != 0.0


@settings(max_examples=200, deadline=None)
@given(x=st.floats(0.0, 0.2), v=st.floats(-2.0, 2.0), p1=st.floats(0.6e5, 6e5),
       p2=st.floats(0.6e5, 6e5), T1=st.floats(240.0, 400.0), T2=st.floats(240.0, 400.0),
       h=st.floats(1e-5, 1e-3), shut=st.sampled_from([0.0, -0.0]))
def test_the_shut_step_is_the_adiabatic_step_with_no_flow(x, v, p1, p2, T1, T2, h, shut):
    """``closed_step`` (what the prediction after the hold runs on shut ports) gives the
    same numbers, bit for bit, as ``adiabatic_step`` with the flows the nominal valve gives
    a shut port (§3, §4): it only leaves out terms that are exact zeros."""
    k = books.plant_numbers(pfs.N_K, PLANT, 4.0, 0.0)
    k2 = passive_double.double_numbers(PLANT, 100.0)
    m1, m2 = passive_double.masses(k, k2, x, p1, T1, p2, T2)
    i1, o1, Ti1 = passive_double.port_flow(k, shut, p1, T1)
    i2, o2, Ti2 = passive_double.port_flow(k, shut, p2, T2)
    assert (i1, o1, i2, o2) == (0.0, 0.0, 0.0, 0.0)
    full = passive_double.adiabatic_step(k, k2, x, v, m1, T1, m2, T2, i1, o1, Ti1, i2, o2,
                                         Ti2, h)
    assert passive_double.closed_step(k, k2, x, v, m1, T1, m2, T2, h) == full


# ------------------------------------------------------------------ bundled scenarios


@pytest.mark.parametrize("valve", VALVES)
@pytest.mark.parametrize("name", DOUBLE)
def test_passive_force_scaling_on_the_double_acting_scenarios(name, valve):
    s = load(name, f"valve.configuration={valve}")
    tr, v = judge(s, {"type": "passive_force_scaling", "rho": rho_of(s)})
    assert v.passive, f"{name}/{valve}: min margin {v.main.min_margin:.4g} J"
    assert v.main.max_generation < 0.02  # the monitor's S is the design storage
    # the margin the controller keeps, S = Mp v^2/2 + W_ex2 + G, never below zero (G itself
    # may go below zero where the pushed-back rule moves exergy from G into W_ex2)
    S = np.asarray(tr["S_kinetic"]) + np.asarray(tr["W_ex"]) + np.asarray(tr["S_controller"])
    assert S.min() >= -1e-6
    # both directions: the force the law asked for changes sign, and the actuator follows
    fa, ref = np.asarray(tr["Fa"]), np.asarray(tr["Fa_ref"])
    assert ref.min() < -1.0 < 1.0 < ref.max()
    assert fa.min() < -1.0 < 1.0 < fa.max()


@pytest.mark.parametrize("valve", VALVES)
def test_energy_tank_books_the_joint_exergy(valve):
    s = load("press-withdraw", f"valve.configuration={valve}")
    tr, v = judge(s, {"type": "energy_tank", "inner": {"type": "force_scaling", "rho": 4.0}})
    assert v.passive
    assert v.main.max_generation < 0.02  # its level plus W_ex2 is the monitor's S


def test_observer_estimates_the_joint_c2():
    # start away from the dead state, so W_ex2(0) is not small
    s = load("push-pull", "actuator.initial.p=300000.0", "actuator.initial.p_rod=250000.0")
    tr, v = judge(s, {"type": "passivity_observer", "inner": {"type": "force_scaling",
                                                               "rho": 4.0}})
    c2 = tr.diagnostics["c2_estimate"]
    assert v.main.c2 > 0.5
    assert c2 == pytest.approx(v.main.c2, rel=1e-3)


# ------------------------------------------------------------------ the campaign's boxes

campaign = load_campaign()


@settings(max_examples=EXAMPLES, deadline=None)
@given(box=st.sampled_from(list(campaign.BOXES)), data=st.data(),
       valve=st.sampled_from(VALVES))
def test_campaign_boxes_on_the_double_acting_actuator_are_passive(box, data, valve):
    """Variants of every campaign box run on the double-acting actuator, either valve
    configuration, over the box's whole spool-lag range (0-10 ms): passive_force_scaling is
    passive (c2 as force_scaling's: tank empty)."""
    params = data.draw(box_variants(box))
    s, _ = campaign.build(box, params, "passive_force_scaling", 1.5,
                          actuator="double_acting", extra=[f"valve.configuration={valve}"])
    res = runner.run(s, None, plots=False)
    assert res.trajectory.status == "ok", res.trajectory.reason
    assert res.verdict.passive, (box, valve, params, res.verdict.main.min_margin)


def run_variant(box: str, seed: int, i: int, duration: float, controller="passive_force_scaling",
                valve: str = "five_three"):
    """Variant ``i`` of ``box`` drawn with ``seed`` (as benchmarks/campaign.py draws it), on
    the double-acting actuator (``valve`` its configuration), for ``duration`` s."""
    s, _ = campaign.build(box, campaign.draw(box, seed, i), controller, duration,
                          actuator="double_acting",
                          extra=[f"valve.configuration={valve}"] if valve != "five_three" else [])
    res = runner.run(s, None, plots=False)
    assert res.trajectory.status == "ok", res.trajectory.reason
    return res


def test_regression_the_servo_rings_against_a_lagging_spool():
    """Seed 0, lifting 33 (rho 15.5, 619 Hz, 9.9 ms spool lag, 25 kg, arm 4810 N/m): without
    the servo's delay budget (Lambda (Ts/2 + tau_spool) <= c) the valve saturated on 81 %
    of the samples and the tank fell to -15 J through the human port (-4.0 J by 0.8 s)."""
    res = run_variant("lifting", 0, 33, 0.8)
    assert res.verdict.passive, res.verdict.main.min_margin
    assert res.trajectory.diagnostics["saturated_fraction"] < 0.3


def test_regression_a_lagging_spool_fills_after_the_command_closed():
    """Seed 7, lifting 157 (rho 8.7, 245 Hz, 9.0 ms spool lag, 1.9 kg, arm 3720 N/m): a
    braking command the tank could afford over one hold kept filling through the lagging
    spool after it closed, the tank went below zero and the gate then shut while the human
    pulled (-0.49 J by 0.31 s). The gate prices a command through the lag and its tail
    (passive_double.lagged_cost)."""
    res = run_variant("lifting", 7, 157, 0.4)
    assert res.verdict.passive, res.verdict.main.min_margin


def test_regression_the_start_up_allowance_ends():
    """Seed 0, contact_lag 69 (rho 8.2, 811 Hz, 3.3 ms spool lag, 10.8 kg, wall 9.6e6 N/m):
    a gate that could always spend a share of the machine's own storage let the tank go
    negative at the wall and then shut while the human pulled (-0.32 J at 0.62 s). The
    allowance ends once the tank has held as much itself (passive_double.stored_allowance)."""
    res = run_variant("contact_lag", 0, 69, 0.7)
    assert res.verdict.passive, res.verdict.main.min_margin


def test_the_start_up_with_an_empty_tank_amplifies():
    """Seed 0, lifting 53 (rho 15.4, 580 Hz, 7.2 ms spool lag, 23 kg, 0.11 Hz): with the
    tank empty the gate shut the valve for the first 0.4 s, and the human lifted with 18.5
    N instead of 14 N (std Fh 9.8x force_scaling's). The start-up allowance lets the gate
    spend a share of the exergy already in the chambers (in c2 for every controller): the
    human's force stays within 10 % of force_scaling's, and c2 is force_scaling's."""
    fs = run_variant("lifting", 0, 53, 0.6, "force_scaling")
    res = run_variant("lifting", 0, 53, 0.6)
    assert res.verdict.passive
    assert res.verdict.main.c2 == pytest.approx(fs.verdict.main.c2, rel=1e-9)
    fh, fh_fs = np.asarray(res.trajectory["Fh"]), np.asarray(fs.trajectory["Fh"])
    assert fh.max() < 1.1 * fh_fs.max()


def run_variant_with(box: str, seed: int, i: int, duration: float, **config):
    """:func:`run_variant` with extra keys of passive_force_scaling's config."""
    s, _ = campaign.build(box, campaign.draw(box, seed, i), "passive_force_scaling",
                          duration, config, actuator="double_acting")
    res = runner.run(s, None, plots=False)
    assert res.trajectory.status == "ok", res.trajectory.reason
    return res


def test_regression_a_loop_too_stiff_for_its_delay():
    """Seed 0, lifting 123 (rho 17.8, 103 Hz, 3.4 ms spool lag, 2.1 kg, arm 4490 N/m,
    ``rho K_h tau^2 / M`` about 8): the amplified arm makes the load a spring-mass too stiff
    for the loop's delay; no lag damper can pay for it (its own negative inertia ``b tau``
    is 30 times the mass), and the loop rings at the valve's limits, a braking command
    turning into a driving one after the motion reverses. The loop is run at ``rho_loop``
    (passive_force_scaling.loop_amplification) and the lowered amplification is reported as
    derated; with the limit off (``loop_limit: 0``) the turnover limit
    (passive_double.turnover_limit) keeps the ring passive on its own."""
    res = run_variant("lifting", 0, 123, 3.0)
    assert res.verdict.passive, res.verdict.main.min_margin
    assert res.trajectory.diagnostics["derated_fraction"] > 0.5
    off = run_variant_with("lifting", 0, 123, 3.0, loop_limit=0.0)
    assert off.verdict.passive, off.verdict.main.min_margin
    assert off.trajectory.diagnostics["derated_fraction"] < res.trajectory.diagnostics[
        "derated_fraction"]


def test_regression_the_start_up_of_a_loop_too_stiff_for_its_delay():
    """Seed 0, lifting 123 again, its first 0.2 s: before the on-line estimate of the arm's
    stiffness (and so the loop limit) is there, a braking command can turn the motion over
    and drive the 2 kg load down while the human holds it. The turnover limit
    (passive_double.turnover_limit: a braking command brakes only as far as the margin
    pays back the motion it turns over) and the braking reserve priced with the fitted
    carried inertia (passive_double.reserve_inertia) keep it passive."""
    v = run_variant("lifting", 0, 123, 0.2).verdict
    assert v.passive, v.main.min_margin


@pytest.mark.parametrize("i", [125, 104])
def test_regression_the_wall_bounce_is_priced_at_the_turnover(i):
    """Seed 7, contact_stiff 125 (rho 16.8, 399 Hz, no spool lag, 10.3 kg on a 6.9e6 N/m
    wall) and 104: the load bounces off the wall on every upstroke, in less than a control
    period; the actuator brakes the rebound by filling the side the motion closes on, and
    the air it lets in turns the motion over and launches the load into the wall again,
    which the human then brakes while the tank pays ``rho`` times. With the turnover limit
    (passive_double.turnover_limit) a braking command turns the motion over only as far as
    the margin pays back, and the run stays passive."""
    v = run_variant("contact_stiff", 7, i, 0.6).verdict
    assert v.passive, v.main.min_margin


WORST_CONTACT_LAG = dict(rho=14.023175487746649, control_rate=178.28129674025118,
                         arm=3911.547661342269, load=5.62327357070679,
                         frequency=0.40932682560958455, lag=0.006292409157329313,
                         wall=6185564.665671345)
"""The worst point ``hpa worst`` found on the double-acting contact_lag box (budget 400,
seed 0): rho 14.0, 178 Hz, 6.3 ms spool lag, arm 3910 N/m, 5.6 kg, 0.41 Hz, a 6.2e6 N/m
wall."""


def _run_point(p, duration):
    s, _ = campaign.build("contact_lag", p, "passive_force_scaling", duration,
                          actuator="double_acting")
    return runner.run(s, None, plots=False).verdict


def test_regression_the_pushed_back_command_passes_an_empty_level():
    """WORST_CONTACT_LAG: the load rattles against the wall within a control period, the
    tank's books (sampled at 178 Hz) run above the true margin, and the tank empties while
    the human holds the load as it sinks. Shutting the valve there would let the load down
    onto the human, whose braking takes the true margin below zero. The gate lets a command
    that drives along the human's push against the motion through an empty level while the
    margin holds (passive_double.gate, ``pushed_back``): it only moves exergy from G into
    W_ex2, and the run stays passive."""
    v = _run_point(WORST_CONTACT_LAG, 1.1)
    assert v.passive, v.main.min_margin


def test_regression_the_guarded_reserve_passes_the_slope_worst_point():
    """The worst point ``hpa worst`` found on the double-acting contact_lag box with the
    braking reserve priced on the slope of ``dFe`` against ``dv`` alone (rho 18.7, 157 Hz,
    8.3 ms spool lag, arm 3740 N/m, 16.3 kg, 1.16 Hz, a 5.6e6 N/m wall). With the guarded
    fitted inertia (passive_double.reserve_inertia) the run never falls below its c2."""
    p = dict(rho=18.732889109693748, control_rate=157.31825184972962,
             arm=3739.3456117917012, load=16.335020082440572, frequency=1.1591857440609181,
             lag=0.00828740084700784, wall=5591085.232971905)
    v = _run_point(p, 0.5)
    assert v.passive and v.main.min_margin == pytest.approx(v.main.c2, rel=1e-9)


def test_regression_an_empty_tank_does_not_vent_both_sides():
    """Seed 3, contact_stiff 58 on two 3-way valves (rho 10.1, 133 Hz, 26.2 kg on a 3.2e6
    N/m wall): with the tank below zero the gate vented both sides, which credited the tank
    (it moves exergy from ``W_ex2`` into ``G``) but not the margin ``S``; the 26 kg load came
    down onto the human, whose braking drained the margin to -103 J by 2.5 s. The gate shuts
    every port instead (the air holds the load), and the run is passive."""
    res = run_variant("contact_stiff", 3, 58, 2.6, valve="dual_three_way")
    assert res.verdict.passive, res.verdict.main.min_margin
    assert np.asarray(res.trajectory["x"]).min() > 0.02


def run_noisy(box: str, seed: int, i: int, duration: float, valve: str = "five_three",
              **config):
    """:func:`run_variant_with` drawn with the campaign's sensor axes (``--sensors``: noise
    and delay), ``valve`` the configuration; the result and the scenario's envelope check
    (:func:`amplifier.envelope.check`)."""
    from amplifier import envelope

    s, _ = campaign.build(box, campaign.draw(box, seed, i, sensors=True),
                          "passive_force_scaling", duration, config or None,
                          actuator="double_acting",
                          extra=[f"valve.configuration={valve}"] if valve != "five_three" else [])
    res = runner.run(s, None, plots=False)
    assert res.trajectory.status == "ok", res.trajectory.reason
    return res, envelope.check(s)


def test_regression_the_reserve_prices_the_declared_carried_mass():
    """Seed 101, contact_lag 56 with noisy sensors (rho 18.7, 908 Hz, 4 ms spool lag, 22.1
    kg against a 6.4e6 N/m wall, Fh and Fe noise 1.1 N, delay 2.6 ms): the load bounces off
    the wall within a few control periods and the on-line fit of the carried inertia reads
    0.7 kg. A braking reserve priced with the fit let the tank fall to -29 J while the human
    held the rebounding load, and the margin to -22.9 J by 0.49 s. The reserve prices the
    kinetic energy with the declared ``envelope.carried_mass_max`` (30 kg by default; the
    fit where it says more), and the run is passive. Declaring an envelope that the scenario
    leaves (5 kg) brings the violation back, and the report says the run is outside it."""
    res, inside = run_noisy("contact_lag", 101, 56, 0.6)
    assert inside["inside"] and res.verdict.passive, res.verdict.main.min_margin
    light, outside = run_noisy("contact_lag", 101, 56, 0.6, envelope={"carried_mass_max": 5.0})
    assert not light.verdict.passive and not outside["inside"]
    assert any("mass" in line for line in outside["outside"]), outside


def test_regression_a_braking_command_that_relieves_the_force_error_passes():
    """Seed 303, lifting 66 with noisy sensors (rho 16.0, 1654 Hz, 5.9 ms spool lag, 29.5
    kg, velocity noise 1.2 mm/s, Fh noise 1.3 N, delay 2.7 ms): the human eases off while
    the load rises, the reference falls 240 N below the actuator's force, and the servo
    vents the cap side (filling the rod side) to brake. Priced as a filling, that command
    was shut with the tank below zero; the shut chambers pushed the 29.5 kg load on up into
    the human, who then pulled against it, and the margin fell to -5.4 J by 1.02 s. A
    command that brakes the motion and brings the force back towards its reference passes
    an empty level while the margin holds (passive_double.gate, ``pushed_back``): it moves
    exergy between ``G`` and ``W_ex2``, which the margin holds, and the run is passive."""
    res, inside = run_noisy("lifting", 303, 66, 1.1)
    assert inside["inside"] and res.verdict.passive, res.verdict.main.min_margin


def test_regression_a_driving_command_is_priced_at_its_peak():
    """Seed 303, push_pull 0 with noisy sensors (rho 18.2, 132 Hz, 3.4 ms spool lag, 5.6 kg
    on a spring, the machine starting at ambient pressure: ``c2`` = 0): a command that
    drives along a slow motion held a reserve for the kinetic energy at the measured
    velocity, a 7.6 ms hold later the load was moving several times faster, and the human
    braked it while the tank paid ``rho`` times (the margin fell to -2.5 J by 0.68 s).
    Priced at the peak velocity of the command's own motion (``peak_prediction``, as on
    one chamber) the run is passive; without the prediction it is not."""
    res, inside = run_noisy("push_pull", 303, 0, 0.8)
    assert inside["inside"] and res.verdict.passive, res.verdict.main.min_margin
    off, _ = run_noisy("push_pull", 303, 0, 0.8, peak_prediction=False)
    assert not off.verdict.passive


def test_regression_two_three_way_valves_keep_the_pushed_back_rule_narrow():
    """Seed 101, contact_stiff 19 on two 3-way valves with noisy sensors (rho 12.2, 1817 Hz,
    28.1 kg on a stiff wall): with the force-error case of the pushed-back rule (the 5/3
    valve's) the braking fillings it let through an empty level took the tank to -14 J and
    the margin to -10.5 J by 2.47 s. Two 3-way valves can vent the pushing side alone; the
    rule stays the human's there, and the run is passive."""
    res, inside = run_noisy("contact_stiff", 101, 19, 2.5, valve="dual_three_way")
    assert inside["inside"] and res.verdict.passive, res.verdict.main.min_margin


@settings(max_examples=200, deadline=None)
@given(Mi=st.floats(0.0, 100.0), M_fit=st.floats(0.0, 100.0), Me=st.floats(0.0, 5000.0))
def test_the_reserve_inertia_is_the_fit_where_it_explains_the_force(Mi, M_fit, Me):
    """Guarded: the held fitted inertia ``Mi`` where the fit agrees with it (``M_fit >=
    FIT_AGREEMENT Mi > 0``), else the larger of ``Mi`` and the slope ``Me``; never below
    ``Mi``; the other two modes are ``Mi`` and ``Me``."""
    Mi = max(Mi, M_fit)        # the held value is never below the fit's own
    r = passive_double.reserve_inertia(Mi, M_fit, Me)
    assert r >= Mi
    if M_fit > 0.0 and M_fit >= passive_double.FIT_AGREEMENT * Mi:
        assert r == Mi
    else:
        assert r == max(Mi, Me)


def _turnover_state(data):
    k = books.plant_numbers(pfs.N_K, PLANT, data.draw(st.floats(1.0, 20.0), "rho"), 0.0)
    k[books.K_PERIOD] = data.draw(st.floats(5e-4, 1e-2), "period")
    k[books.K_LAG] = data.draw(st.sampled_from([0.0, 2e-3, 8e-3]), "lag")
    k2 = passive_double.double_numbers(PLANT, 100.0)
    stt = np.zeros(pfs.N_S)
    st2 = np.zeros(passive_double.N_E)
    stt[pfs.S_SPOOL] = data.draw(st.floats(-1.0, 1.0), "spool")
    st2[passive_double.E_SPOOL2] = -stt[pfs.S_SPOOL]
    x = data.draw(st.floats(0.01, 0.19), "x")
    v = data.draw(st.floats(-0.5, 0.5), "v")
    p1 = data.draw(st.floats(1.2e5, 5.9e5), "p1")
    p2 = data.draw(st.floats(1.2e5, 5.9e5), "p2")
    return k, k2, stt, st2, x, v, p1, p2


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_the_turnover_limit_brakes_only_as_far_as_the_margin_pays(data):
    """``turnover_limit`` returns a scale in ``[0, 1]`` at which the braking command's motion
    (``peak_velocity``: the command held for the hold, then every port shut) either does not
    turn over or has its braking reserve covered by the margin; 1 where the full command
    already does. ``peak_velocity`` never reads less than the velocity along the drive, and
    a shut command drives nothing."""
    k, k2, stt, st2, x, v, p1, p2 = _turnover_state(data)
    T = PLANT.T0
    u1 = data.draw(st.floats(-1.0, 1.0).filter(lambda u: u != 0.0), "u1")
    Fh = data.draw(st.floats(-100.0, 100.0), "Fh")
    F_env = data.draw(st.floats(-500.0, 500.0), "F_env")
    M = data.draw(st.floats(1.0, 40.0), "M")
    margin = data.draw(st.floats(0.0, 20.0), "margin")
    e = data.draw(st.floats(-50.0, 50.0), "e")
    dt = books.hold_period(k)
    pv = passive_double.peak_velocity
    assert pv(k, k2, stt, st2, 0.0, 0.0, x, v, p1, T, p2, T, Fh, F_env, M, dt) == 0.0
    d = passive_double.drive_direction(k2, u1, -u1)
    vp = pv(k, k2, stt, st2, u1, -u1, x, v, p1, T, p2, T, Fh, F_env, M, dt)
    assert vp >= d * v
    w = passive_double.turnover_limit(k, k2, stt, st2, u1, -u1, x, v, p1, T, p2, T, e, Fh,
                                      F_env, M, 0.0, dt, margin)
    assert 0.0 <= w <= 1.0
    vw = pv(k, k2, stt, st2, w * u1, -w * u1, x, v, p1, T, p2, T, Fh, F_env, M, dt)
    reserve = passive_double.braking_reserve(k, k2, stt, st2, x, d * vw, p1, T, p2, T, e, 0.0)
    assert w == 0.0 or vw <= 0.0 or margin >= reserve
    full = pv(k, k2, stt, st2, u1, -u1, x, v, p1, T, p2, T, Fh, F_env, M, dt)
    if full <= 0.0:
        assert w == 1.0


def test_campaign_runs_the_boxes_on_the_double_acting_actuator(tmp_path, capsys):
    out = tmp_path / "c"
    code = campaign.main(["--n", "1", "--boxes", "release", "--controllers",
                          "passive_force_scaling", "--duration", "0.5", "--actuator",
                          "double_acting", "--set", "valve.configuration=dual_three_way",
                          "--out", str(out)])
    assert code == 0
    text = (out / "variants.csv").read_text(encoding="utf-8")
    assert "actuator.type=double_acting" in text and "valve.configuration=dual_three_way" in text
    assert "--actuator double_acting" in (out / "campaign.md").read_text(encoding="utf-8")


def test_campaign_refuses_a_bad_override(tmp_path, capsys):
    out = tmp_path / "c"
    code = campaign.main(["--n", "1", "--boxes", "release", "--actuator", "double_acting",
                          "--set", "valve.configuration=nine_way", "--out", str(out)])
    assert code == 2 and not out.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "valve.configuration" in err[0] and "nine_way" in err[0]
