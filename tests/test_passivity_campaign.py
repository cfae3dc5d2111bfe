"""passive_force_scaling over the operating boxes of issue 10 (benchmarks/campaign.py).

The variants are built by the campaign's own code (the boxes' base scenarios under
benchmarks/boxes/, overridden through :func:`amplifier.scenario.loads`), so these tests
check the campaign's machinery as well. Runs are short (1.5-3 s simulated).

- a hypothesis property over the ``release`` box (the human lets go mid-stroke, the
  chamber starts at atmospheric pressure, ``c2 = 0``): always passive;
- regression tests for the failure modes of issue 10, each on a variant that violated
  before the lag damper (numbers in the docstrings) and with the damper switched off still
  does, so the test can fail: human braking, spool lag, 100 Hz control;
- a hypothesis property over all four boxes (passes at the CI budget), the cases it found
  with ``--slow`` before the braking reserve's peak prediction, the delay budget's
  regression on two draws of seed 7, and the peak prediction's on three campaign
  violators;
- the ``hpa worst`` points: the lifting box's heavy loads, the start cases, and the
  pushed-back fill through the turnover on contact_lag (benchmarks/results/campaign-history.md "Fifth pass");
- the ``derated_fraction`` diagnostic reaches the trajectory's diagnostics, in ``[0, 1]``;
- the campaign script's outputs and its bad-input exit code.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import amplifier
from amplifier import runner
from campaign_boxes import box_variants, load_campaign

campaign = load_campaign()
BOXES = Path(__file__).resolve().parents[1] / "benchmarks" / "boxes"
EXAMPLES = 8 if settings.default.max_examples <= 60 else 100
"""Property budget: a few examples in CI, 100 behind ``--slow`` (each is a simulation)."""


def verdict(box: str, params: dict, duration: float, loop_limit: float | None = None,
            **config):
    """``(trajectory, verdict)`` of passive_force_scaling on one variant of ``box``;
    ``loop_limit``: the controller's ``loop_limit`` key (``X_max``; 0: the limit off)."""
    if loop_limit is not None:
        config["loop_limit"] = loop_limit
    s, _ = campaign.build(box, params, "passive_force_scaling", duration, config)
    res = runner.run(s, None, plots=False)
    assert res.trajectory.status == "ok", res.trajectory.reason
    return res.trajectory, res.verdict


@settings(max_examples=EXAMPLES, deadline=None)
@given(box_variants("release"))
def test_release_box_is_always_passive(params):
    """Let go mid-stroke, c2 = 0: the machine never gives back more than it was given."""
    tr, v = verdict("release", params, 1.5)
    assert v.main.c2 == pytest.approx(0.0, abs=1e-9)
    assert v.passive, f"{params}: min margin {v.main.min_margin:.4g} J"


# Variants that violated with the previous passive_force_scaling (tank gate only), run
# 3 s from rest at the static equilibrium.
SPOOL_LAG = {"rho": 15.54, "control_rate": 619.1, "lag": 0.00995, "load": 25.37,
             "arm": 4812.0, "frequency": 0.4954}
"""Lifting 25 kg, rho 15.5 through a 10 ms spool lag: -114 J before (force_scaling -711 J)."""
SLOW_CONTROL = {"rho": 7.496, "control_rate": 100.0, "lag": 0.00459, "load": 9.12,
                "arm": 4438.0, "frequency": 0.8836}
"""Lifting 9 kg at 100 Hz control (rho 7.5, 4.6 ms lag): -79 J before at 107 Hz."""
BRAKING = {"rho": 7.368, "control_rate": 1027.0, "lag": 0.00827, "load": 13.25,
           "arm": 4823.0, "frequency": 1.344}
"""A stiff arm (4800 N/m) braking every 1.3 Hz stroke of a 13 kg load, rho 7.4: the human
port rho Fh v drains the tank; -19.7 J before (force_scaling -150 J)."""


@pytest.mark.parametrize("params", [SPOOL_LAG, SLOW_CONTROL, BRAKING],
                         ids=["spool_lag", "100Hz", "human_braking"])
def test_failure_modes_of_issue_10_are_passive(params):
    _, v = verdict("lifting", params, 3.0)
    assert v.passive, f"min margin {v.main.min_margin:.4g} J"
    # the lag damper, the servo's delay budget and the braking reserve's peak prediction
    # each fix it; without all three it violates
    _, off = verdict("lifting", params, 3.0, lag_damping=0.0, delay_budget=0.0,
                     peak_prediction=False)
    assert not off.passive  # the test can fail


def test_derated_fraction_is_reported():
    tr, _ = verdict("lifting", SPOOL_LAG, 1.0)
    d = tr.diagnostics["derated_fraction"]
    assert 0.0 < d <= 1.0  # a stiff arm behind a 10 ms lag: the damper acts
    assert tr.diagnostics["lag_damping_final"] >= 0.0
    tr, _ = verdict("lifting", {**SPOOL_LAG, "lag": 0.0, "arm": 500.0, "rho": 1.0}, 1.0,
                    tank=False, lag_damping=0.0)
    assert tr.diagnostics["derated_fraction"] == 0.0  # neither damper nor gate


def test_campaign_writes_its_table(tmp_path):
    out = tmp_path / "c"
    code = campaign.main(["--n", "1", "--boxes", "release,lifting", "--controllers",
                          "passive_force_scaling", "--duration", "0.3", "--out", str(out)])
    assert code == 0
    md = (out / "campaign.md").read_text()
    assert "| release | passive_force_scaling |" in md and "| lifting |" in md
    rows = (out / "variants.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 2  # header, 2 boxes x (passive_force_scaling + reference)


def test_campaign_bad_options_exit_2(tmp_path, capsys):
    assert campaign.main(["--boxes", "nowhere", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "--boxes" in err and "nowhere" in err
    assert not (tmp_path / "x").exists()


def test_campaign_range_narrows_a_parameter(tmp_path):
    """``--range NAME=LO:HI`` draws within the new range (the box's scale kept), the same
    variants otherwise; a bad range is refused, nothing written."""
    wide = [campaign.draw("lifting", 3, i) for i in range(30)]
    narrow = [campaign.draw("lifting", 3, i, {"control_rate": (100.0, 160.0)})
              for i in range(30)]
    assert all(100.0 <= p["control_rate"] <= 160.0 for p in narrow)
    assert all({**w, "control_rate": 0} == {**n, "control_rate": 0} for w, n in zip(wide, narrow))
    # the same draw in [0, 1) on the log scale: the ordering of the rates is kept
    assert (sorted(range(30), key=lambda i: wide[i]["control_rate"])
            == sorted(range(30), key=lambda i: narrow[i]["control_rate"]))
    out = tmp_path / "c"
    assert campaign.main(["--n", "1", "--boxes", "lifting", "--controllers",
                          "passive_force_scaling", "--duration", "0.2", "--range",
                          "control_rate=100:160", "--out", str(out)]) == 0
    assert "--range control_rate=100:160" in (out / "campaign.md").read_text()
    for bad in ["control_rate=0:160", "wall=1:2", "rho=5", "rho=a:b", "rho=9:5"]:
        assert campaign.main(["--boxes", "lifting", "--range", bad,
                              "--out", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad").exists()


# Variants of the campaign (seed 0) that violated with the lag damper and the gate alone:
# the human brakes a motion the machine drove, and the tank pays it rho times through the
# human port (docs/physics.md §6b). The gate's braking reserve (config ``braking_reserve``)
# holds that cost in the tank before it lets the valve fill while v > 0.
BRAKING_LIFT = {"rho": 18.75, "control_rate": 1295.0, "lag": 0.005296, "load": 6.777,
                "arm": 3785.0, "frequency": 0.9163}
"""Lifting 6.8 kg at rho 18.7 with a stiff arm (3800 N/m): -124 J without the reserve."""
BRAKING_WALL = {"rho": 12.47, "control_rate": 128.7, "lag": 0.0, "wall": 3.683e6,
                "load": 17.96, "arm": 3445.0, "frequency": 0.235}
"""An 18 kg load carried into a 3.7e6 N/m wall, rho 12.5, 129 Hz: -19 J without it."""
OLD_GAINS = {"force_gain": 100.0, "velocity_coupling": 1.0e4}
"""The layer-1 gains under which BRAKING_WALL was found (the defaults before issue 10's
gain work): at the current defaults (150 /s, 2000 N/m) this variant violates by 28 J even
with the reserve (benchmarks/results/campaign-history.md), so the regression pins the gains it is about."""


@pytest.mark.parametrize(("box", "params"), [("lifting", BRAKING_LIFT),
                                             ("contact_stiff", BRAKING_WALL)],
                         ids=["lifting", "wall"])
def test_human_braking_reserve_keeps_it_passive(box, params):
    gains = OLD_GAINS if box == "contact_stiff" else {}
    tr, v = verdict(box, params, 3.0, **gains)
    assert v.passive, f"min margin {v.main.min_margin:.4g} J"
    assert tr.diagnostics["braking_reserve_max"] > 0.0
    assert 0.0 < tr.diagnostics["tank_braking_held_fraction"] <= 1.0  # the reserve acted
    # the reserve, the servo's delay budget, the peak prediction's rules (the margin
    # keeping the air the gate would vent) and the loop's amplification limit
    # (amplifier.controllers.passive_force_scaling.loop_amplification) each fix it; without all
    # four it violates
    _, off = verdict(box, params, 3.0, braking_reserve=False, delay_budget=0.0,
                     peak_prediction=False, loop_limit=0.0, **gains)
    assert not off.passive and off.main.min_margin < -1.0


# The worst violators of an unseen seed (7) before the servo's delay budget: a loop that
# rings because its own decay rate Lambda outruns the hold and the spool's lag
# (docs/controllers.md, "Layer 1"). Exact campaign draws, so they replay the table.
@pytest.mark.parametrize(("box", "i"), [("lifting", 91), ("contact_lag", 47)],
                         ids=["lifting-746Hz-8ms", "wall-169Hz-6ms"])
def test_delay_budget_keeps_the_ringing_loop_passive(box, i):
    params = campaign.draw(box, 7, i)
    _, v = verdict(box, params, 3.0)
    assert v.passive, f"min margin {v.main.min_margin:.4g} J"
    # the loop's amplification limit fixes it too (docs/controllers.md): off here
    _, off = verdict(box, params, 3.0, delay_budget=0.0, peak_prediction=False,
                     loop_limit=0.0)
    assert not off.passive and off.main.min_margin < -5.0


@settings(max_examples=EXAMPLES, deadline=None)
@given(st.data())
@pytest.mark.parametrize("box", list(campaign.BOXES))
def test_every_box_is_passive(box, data):
    """Issue 10 item 1: any variant of any box (3 s from the static equilibrium, the tank
    empty, the same c2 as force_scaling) passes the exergy verdict.

    Passes at the CI budget; with ``--slow`` (100 examples a box) it found the two small
    cases below (100-120 Hz control, a light load, a soft arm) before the braking reserve's
    peak prediction, and finds the open case below after it."""
    params = data.draw(box_variants(box), label="params")
    tr, v = verdict(box, params, 3.0)
    assert v.passive, f"{box} {params}: min margin {v.main.min_margin:.4g} J"


# What the property found with --slow (shrunk) before the braking reserve's peak
# prediction: small violations on a 1 kg load at 116 Hz control, strict xfails until then.
SLOW_PROPERTY_CASES = [
    ("contact_lag", {"rho": 16.0, "control_rate": 115.58428452718766, "lag": 0.0078125,
                     "wall": 22026.465794806718, "load": 1.0, "arm": 500.0, "frequency": 0.25}),
    ("lifting", {"rho": 11.0, "control_rate": 115.58428452718766, "lag": 0.0, "load": 1.0,
                 "arm": 500.0, "frequency": 0.125}),
    # found after the peak prediction (-0.59 J then, a strict xfail); passive since the
    # prediction's carried inertia is fitted against the acceleration
    ("lifting", {"rho": 15.0, "control_rate": 100.42136666458902, "lag": 0.0,
                 "load": 1.0, "arm": 500.0, "frequency": 0.125}),
    # found at the CI budget after the turnover was priced with the fitted inertia (-0.034
    # J, the same before it): a pushed-back fill at 116 Hz turned over, the last
    # interval's acceleration booked the load's inertial reaction as weight; passive since
    # the turnover's own prediction (benchmarks/results/campaign-history.md "Fifth pass")
    ("contact_stiff", {"rho": 13.5625, "control_rate": 115.58428452718766, "lag": 0.0,
                       "wall": 22026.465794806718, "load": 2.0, "arm": 3696.0,
                       "frequency": 0.125}),
]


@pytest.mark.parametrize(("box", "params"), SLOW_PROPERTY_CASES,
                         ids=["contact_lag", "lifting", "lifting-100Hz-1kg",
                              "contact_stiff-116Hz-2kg"])
def test_cases_found_by_the_slow_property_are_passive(box, params):
    _, v = verdict(box, params, 3.0)
    assert v.passive, f"min margin {v.main.min_margin:.4g} J"


# The violators of the campaign (seeds 0, 7, 11; 23 unseen then) at the delay budget: the
# human brakes, rho times in the tank, a motion the chamber goes on driving after the
# command closes (the air already in it and what the lagging spool still lets in, through a
# vent that takes longer than a hold at 100-150 Hz), or that a filling let in while the
# human pushed the load back turned over (lifting 123 of seed 0: a 2 kg load on a
# 4500 N/m arm at rho 17.8 and 103 Hz, the servo's ring of "Layer 1"). The braking reserve
# at the predicted peak
# velocity (docs/physics.md §6b, config ``peak_prediction``) removes them; exact campaign
# draws, so they replay the tables.
PEAK_CASES = [("lifting", 0, 123), ("contact_stiff", 7, 117), ("contact_lag", 11, 197),
              ("contact_lag", 23, 193)]
TURNOVER_CASES = {("contact_stiff", 7, 117), ("contact_lag", 23, 193), ("lifting", 0, 123)}
"""Where the turnover rule acts (on lifting 123 since its prediction takes the carried
inertia's reaction out at the sample's acceleration, benchmarks/results/campaign-history.md "Fifth pass")."""


@pytest.mark.parametrize(("box", "seed", "i"), PEAK_CASES,
                         ids=["lift-103Hz-2kg", "wall-147Hz-25kg", "wall-101Hz-6ms",
                              "wall-121Hz-9ms"])
def test_braking_reserve_at_the_peak_velocity_keeps_it_passive(box, seed, i):
    params = campaign.draw(box, seed, i)
    tr, v = verdict(box, params, 3.0)
    assert v.passive, f"min margin {v.main.min_margin:.4g} J"
    d = tr.diagnostics
    assert d["braking_peak_velocity_max"] > 0.0
    # the turnover rule acts on two wall variants and the light lift
    turnover = d["tank_turnover_fraction"]
    if (box, seed, i) in TURNOVER_CASES:
        assert 0.0 < turnover <= 1.0
    # the loop's amplification limit fixes these too, down to -0.9 J: off here
    _, off = verdict(box, params, 3.0, peak_prediction=False, loop_limit=0.0)
    assert not off.passive and off.main.min_margin < -5.0


# What ``hpa worst`` found over the lifting box (its base scenario, budget 400,
# benchmarks/results/campaign-history.md), heavy loads on a soft arm sinking onto the end stop with
# the human pushing up under them:
# - 26.6 kg at 111 Hz, -21.5 J: the peak prediction, with the carried inertia from the
#   (v, Fe) slope (negative there, so 0 kg), saw a turnover in every hold and the valve
#   alternated between a small filling and a vent. With the inertia fitted against the
#   acceleration (books.inertia_update) only the start is left: the load falls onto the
#   human before the second control sample can fill (-0.39 J);
# - 24.7 kg at 160 Hz, -14.8 J once that was fixed: the "pushed back" rule had moved the
#   tank's exergy into the chamber (level G -11 J, margin G + W_ex +0.7 J) and the gate
#   vented it as if the tank were empty whenever v > 0, letting the load down onto the
#   human. Where the margin covers the braking reserve the gate no longer vents beyond the
#   servo's command: +0.42 J, passive.
WORST_LIFT_INERTIA = {"simulation.control_rate": 111.3641963054661,
                      "valve.time_constant": 0.007130932052933307,
                      "human.stiffness": 853.1892859246873,
                      "environment.0.mass": 26.64123600926809,
                      "human.motion.frequency": 1.2835775346774434}
WORST_LIFT_VENT = {"simulation.control_rate": 160.126, "valve.time_constant": 0.00971077,
                   "human.stiffness": 742.388, "environment.0.mass": 24.6767,
                   "human.motion.frequency": 1.39244}


BASE_START = {"actuator.initial.p": 172293.0, "human.motion.offset": 0.1}
"""The lifting box's start where these points were found: the rest pressure for 10 kg
(before the base scenario started at ``equilibrium``, benchmarks/results/campaign-history.md "Fourth pass")."""


def worst_lift(params: dict):
    """``(trajectory, verdict)`` of passive_force_scaling on the lifting box's base
    scenario (as ``hpa worst`` ran it, from :data:`BASE_START`) with ``params`` overridden."""
    s = amplifier.load(str(BOXES / "lifting.yaml"), overrides={**BASE_START, **params})
    tr = amplifier.simulate(s, controller="passive_force_scaling")
    assert tr.status == "ok", tr.reason
    return tr, amplifier.judge(tr)


def test_worst_lifting_point_sees_the_heavy_load():
    tr, v = worst_lift(WORST_LIFT_INERTIA)
    # only the start's transient is left (< 0.5 J); -21.5 J with the (v, Fe) inertia
    assert v.main.min_margin > -0.5, v.main.min_margin
    assert all(w["t_start"] < 1.0 for w in v.main.violations), v.main.violations
    carried = WORST_LIFT_INERTIA["environment.0.mass"]
    assert 0.8 * carried < tr.diagnostics["braking_inertia_final"] < 1.2 * carried


def test_worst_lifting_point_keeps_the_air_that_carries_the_load():
    tr, v = worst_lift(WORST_LIFT_VENT)
    assert v.passive, f"min margin {v.main.min_margin:.4g} J"  # -14.8 J when vented
    assert 0.0 < tr.diagnostics["tank_margin_kept_fraction"] <= 1.0


# The minima ``hpa worst`` finds at the current code, both in the first 0.2 s from the
# boxes' base start (the rest pressure, 89 N, whatever the load: a 1 kg load launched by
# the air the chamber holds at t = 0; a full vent from t = 0 does no better, docs/
# benchmarks/results/campaign-history.md "Fourth pass"): -5.31 J and -3.41 J. Started at the variant's
# equilibrium, as the campaign starts it, each is passive.
START_CASES = [("lifting", {"rho": 10.0, "control_rate": 1449.69, "lag": 0.00956212,
                            "load": 1.00639, "arm": 2449.33, "frequency": 0.505664}),
               ("contact_lag", {"rho": 10.0, "control_rate": 284.348, "lag": 0.00191503,
                                "wall": 14289.4, "load": 1.00533, "arm": 749.86,
                                "frequency": 0.260202})]


@pytest.mark.parametrize(("box", "params"), START_CASES, ids=["lifting-1kg", "wall-1kg"])
def test_worst_points_are_passive_from_their_equilibrium(box, params):
    _, v = verdict(box, params, 3.0)
    assert v.passive, f"min margin {v.main.min_margin:.4g} J"


# What ``hpa worst`` found over the contact_lag box from the equilibrium start (budget
# 400, search seed 1, benchmarks/results/campaign-history.md "Fifth pass"): at 108 Hz a 2.24 kg load sinks
# slightly with the human pushing it up, the "pushed back" rule fills toward rho Fh, the
# load turns over while the spool is still open and the air launches it against the
# human: -0.168 J at 0.64 s. The turnover rule acted but priced the braking with the
# (v, Fe) slope's inertia (0 kg while the load is pushed back); priced with the fitted
# carried inertia it throttles the fill. 1 s holds the whole episode.
WORST_CONTACT_TURNOVER = {"simulation.control_rate": 108.06332910773028,
                          "valve.time_constant": 0.0033771759116995666,
                          "human.stiffness": 3711.7003579918182,
                          "environment.0.mass": 2.2423390085564643,
                          "human.motion.frequency": 0.13319620417940037,
                          "environment.1.stiffness": 28941.03502447618,
                          "simulation.duration": 1.0}


def _from_equilibrium(box: str, overrides: dict):
    """``passive_force_scaling`` on the box base ``box`` with ``overrides``, started from the
    closed loop's equilibrium keys, as ``hpa worst`` searches; ``(trajectory, verdict)``."""
    s = amplifier.load(str(BOXES / f"{box}.yaml"), overrides=overrides)
    assert s.actuator.initial.p == "equilibrium" == s.human.motion.offset
    tr = amplifier.simulate(s, controller="passive_force_scaling")
    assert tr.status == "ok", tr.reason
    return tr, amplifier.judge(tr)


def test_pushed_back_fill_through_the_turnover_is_passive():
    tr, v = _from_equilibrium("contact_lag", WORST_CONTACT_TURNOVER)
    assert v.passive, f"min margin {v.main.min_margin:.4g} J"  # -0.168 J before
    assert tr.diagnostics["braking_inertia_final"] > 0.0  # the reserve sees a carried inertia


# The low control rates' stress (docs/controllers.md, "Layer 3: the lag damper and the
# single chamber"; `benchmarks/campaign.py --range control_rate=100:160 ...`): at 103 Hz
# with an 8.3 ms spool lag and a stiff arm (4760 N/m) at rho 18.6, rho K_h tau^2 / M is
# about 10 and the loop rings at the supply's limit: the lag damper drives the reference
# to its bound on every downstroke, the human pulls 100-150 N against the chamber and the
# margin swings by ~50 J a period, -2.65 J at the end of 3 s. With the loop's
# amplification limited (amplifier.controllers.passive_force_scaling.loop_amplification) it is
# passive. From the equilibrium keys, as `hpa worst` searches.
LOW_RATE_LIFT = {"controller.rho": 18.552436600633513,
                 "simulation.control_rate": 102.7842829171322,
                 "valve.time_constant": 0.008344458535982726,
                 "environment.0.mass": 3.546828208448542,
                 "human.stiffness": 4756.388413623785,
                 "human.motion.frequency": 0.478227096734254,
                 "simulation.duration": 3.0}


def test_low_rate_limit_cycle_is_passive():
    tr, v = _from_equilibrium("lifting", LOW_RATE_LIFT)
    assert v.passive, f"min margin {v.main.min_margin:.4g} J"
    # the limit is what acts: the loop ran below the nominal rho most of the time
    assert tr.diagnostics["loop_limited_fraction"] > 0.5
    assert tr.diagnostics["loop_amplification_final"] < LOW_RATE_LIFT["controller.rho"]
