"""The energy budget of a run (amplifier.budget, docs/physics.md §8a).

What must hold whatever the run: the parts add up (the margin is the supply rate's three
terms to round-off; the machine's books close within the integrator's tolerance), the
generation is the monitor's ``S`` less the margin, the violations are the monitor's, and the
block split of a long run changes nothing. Where the answer is known in closed form (a
constant human force, a spring and a carried load under gravity) the human's and the
environment's shares are that answer; in hand-built cases the cause names the right port.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from amplifier import bundled, budget, runner, scenario
from amplifier.sweeps import variant

CI_EXAMPLES = 20
_SLOW = settings().max_examples >= 1000
PROPERTY = settings(max_examples=settings().max_examples if _SLOW else CI_EXAMPLES,
                    deadline=None, suppress_health_check=[HealthCheck.too_slow])


def books_tolerance(s, result) -> float:
    """J the machine's books may leave unexplained over an interval of the run: the sum over
    its steps of the integrator's local error tolerance on an energy quadrature (``rtol``
    times its scale ``Ps A1 stroke``, docs/physics.md §9), times the square root of the
    number of states the error norm averages over, for each of the ten terms of (B3)."""
    a1 = math.pi * s.actuator.bore ** 2 / 4.0
    states = 17 if s.actuator.type == "double_acting" else 14
    steps = max(1, int(result.trajectory.solver["steps"]))
    return 10.0 * math.sqrt(states) * steps * s.simulation.rtol * s.supply.p * a1 * s.actuator.stroke


def budgets(result) -> list[dict]:
    rb = result.budget
    return [vb.budget for vb in rb.violations] + [rb.whole]


def at(column, t, when: float) -> float:
    return float(np.asarray(column)[int(np.searchsorted(np.asarray(t), when))])


def assert_books(s, result) -> None:
    """The invariants every budget of a run keeps (module docstring)."""
    v, rb, cols = result.verdict, result.budget, result.trajectory.columns
    assert [(x.t_start, x.worst) for x in rb.violations] == \
        [(x["t_start"], x["worst"]) for x in v.violations]
    tol = books_tolerance(s, result)
    for b in budgets(result):
        parts = b["human_scaled"] + b["human"] + b["environment"]
        size = abs(b["human_scaled"]) + abs(b["human"]) + abs(b["margin"])
        assert abs(b["margin"] - parts) <= 8 * np.finfo(float).eps * size
        assert abs(b["residual"]) <= tol, (b["residual"], tol)
        assert b["friction"] >= -tol and b["heat"] <= tol  # friction and heat only dissipate
        assert b["human_scaled"] == pytest.approx(result.trajectory.rho * b["human"], abs=1e-300)
        if s.actuator.type == "double_acting":
            assert all(k in b for k in budget.ROD_TERMS)
    S, margin, t = v.main.S, v.main.margin, cols["t"]
    for vb in rb.violations:  # generation = S's change less the margin's (B4)
        dS = at(S, t, vb.t_worst) - at(S, t, vb.t_from)
        dm = at(margin, t, vb.t_worst) - at(margin, t, vb.t_from)
        assert vb.budget["generation"] == pytest.approx(dS - dm, abs=1e-9 * (abs(dS) + abs(dm)) + 1e-12)
        assert vb.budget["margin"] == pytest.approx(dm, abs=1e-12 * abs(dm) + 1e-15)
        assert vb.t_from <= vb.t_start <= vb.t_worst


# ---------------------------------------------------------------- every bundled scenario


@pytest.mark.parametrize("name", bundled.names())
def test_budget_closes_on_every_bundled_scenario(name):
    s = scenario.load(name, ["simulation.duration=0.5"])
    result = runner.run(s, None, plots=False)
    assert result.trajectory.status == "ok"
    assert_books(s, result)


@pytest.mark.parametrize("storage", ["exergy", "adiabatic", "isothermal"])
@pytest.mark.parametrize("actuator", ["single_acting", "double_acting"])
def test_budget_closes_under_every_storage_function(storage, actuator):
    s = scenario.load("wall-contact", ["simulation.duration=0.5", f"monitor.storage={storage}",
                                       f"actuator.type={actuator}"])
    result = runner.run(s, None, plots=False)
    assert_books(s, result)
    cols = result.trajectory.columns
    column = budget.STORAGE_COLUMNS[storage]
    w = result.budget.whole
    assert w["chamber"] == pytest.approx(float(cols[column][-1] - cols[column][0]), rel=1e-12,
                                         abs=1e-12)
    assert w["exergy"] == pytest.approx(float(cols["W_ex"][-1] - cols["W_ex"][0]), rel=1e-12,
                                        abs=1e-12)


@pytest.mark.parametrize("name, extra", [("wall-contact", []), ("press-withdraw", []),
                                         ("human-lets-go", ["controller.type=force_scaling"])])
def test_the_residual_is_the_integrators_error(name, extra):
    """What the books leave unexplained shrinks with the integrator's tolerance (a term
    missing from, or of the wrong sign in, the budget's identities would not)."""
    worst = {}
    for rtol in (1e-6, 1e-10):
        s = scenario.load(name, ["simulation.duration=0.5", f"simulation.rtol={rtol}", *extra])
        result = runner.run(s, None, plots=False)
        worst[rtol] = max(abs(b["residual"]) for b in budgets(result))
        scale = max(abs(x) for b in budgets(result) for x in b.values())
    assert worst[1e-10] <= 0.2 * worst[1e-6] + 64 * np.finfo(float).eps * scale, worst


# ---------------------------------------------------------------- random scenarios


def _probe(actuator, controller, storage, heat, F0, k, M, g, v0, x0, Mv):
    data = {
        "name": "probe",
        "actuator": {"type": actuator, "heat_transfer": heat,
                     "initial": {"x": x0, "v": v0, "p": 2.0e5}},
        "load": {"mass": 2.0},
        "human": {"model": "force", "force": {"type": "constant", "value": F0}},
        "environment": [{"model": "spring", "stiffness": k, "rest": 0.1},
                        {"model": "mass", "mass": M, "gravity": g}],
        "controller": ({"type": "closed"} if controller == "closed" else
                       {"type": controller, "rho": 4.0, "virtual_mass": Mv}),
        "monitor": {"storage": storage},
        "simulation": {"duration": 0.2},
    }
    return scenario.from_dict(data, source="probe", base_dir=Path("."))


@PROPERTY
@given(actuator=st.sampled_from(["single_acting", "double_acting"]),
       controller=st.sampled_from(["force_scaling", "passive_force_scaling", "pi_force", "closed"]),
       storage=st.sampled_from(["exergy", "adiabatic", "isothermal"]),
       heat=st.sampled_from([{"model": "conductive", "K": 0.5}, {"model": "adiabatic"},
                             {"model": "wall", "h": 30.0}]),
       F0=st.floats(-40.0, 80.0), k=st.floats(0.0, 3000.0), M=st.floats(0.1, 10.0),
       g=st.sampled_from([0.0, 9.81]), v0=st.floats(-0.4, 0.4), x0=st.floats(0.04, 0.16),
       Mv=st.floats(-1.0, 2.0))
def test_budget_matches_closed_forms_on_random_runs(actuator, controller, storage, heat, F0, k,
                                                    M, g, v0, x0, Mv):
    """A constant human force F0 and a spring and a carried load under gravity: the human's
    work is F0 dx, the environment's -k d(x - rest)^2/2 - M g dx - M d(v^2)/2, whatever the
    controller, the end stops or the valve do."""
    s = _probe(actuator, controller, storage, heat, F0, k, M, g, v0, x0, Mv)
    result = runner.run(s, None, plots=False)
    if result.trajectory.status != "ok":
        return  # a failed run is judged on its part; nothing closed-form to compare
    assert_books(s, result)
    cols = result.trajectory.columns
    x, v = np.asarray(cols["x"]), np.asarray(cols["v"])
    dx = x[-1] - x[0]
    human = F0 * dx
    env = -0.5 * k * ((x[-1] - 0.1) ** 2 - (x[0] - 0.1) ** 2) - M * g * dx - 0.5 * M * (v[-1] ** 2 - v[0] ** 2)
    w = result.budget.whole
    tol = books_tolerance(s, result)
    assert w["human"] == pytest.approx(human, abs=tol)
    assert w["environment"] == pytest.approx(env, abs=tol)
    assert w["kinetic"] == pytest.approx(0.5 * 2.0 * (v[-1] ** 2 - v[0] ** 2), abs=1e-12)


# ---------------------------------------------------------------- the scan


@pytest.fixture(scope="module")
def wall():
    s = scenario.load("wall-contact", ["simulation.duration=1.2"])
    return s, runner.run(s, None, plots=False)


@settings(max_examples=25, deadline=None)
@given(cuts=st.lists(st.integers(1, 1200), max_size=8, unique=True))
def test_block_split_changes_nothing(wall, cuts):
    s, result = wall
    tr = result.trajectory
    edges = [0] + sorted(cuts) + [tr.n]
    scan = budget.Scan(tr.rho, s.load.mass, s.monitor.storage, s.monitor.tolerance)
    for a, b in zip(edges[:-1], edges[1:]):
        if b > a:
            scan.feed({k: np.asarray(c)[a:b] for k, c in tr.columns.items()})
    split = scan.result()
    assert split.whole == result.budget.whole
    assert [v.budget for v in split.violations] == [v.budget for v in result.budget.violations]


@pytest.mark.parametrize("points", [50, 10 ** 6])
def test_the_margin_figure_s_series_is_the_budget_from_the_start(wall, points):
    """At every plotted sample (thinned or all), the series is the whole-run budget up to
    there: its margin is the monitor's less c2, its last sample the whole run's budget."""
    s, result = wall
    tr = result.trajectory
    rb = budget.of_trajectory(tr, s.load.mass, s.monitor.storage, s.monitor.tolerance,
                              plot_points=points)
    step = 1 if tr.n <= points else math.ceil(tr.n / points)
    t = np.asarray(tr.columns["t"])
    idx = np.searchsorted(t, rb.series["t"])
    assert np.array_equal(t[idx], rb.series["t"]) and idx[-1] == tr.n - 1
    assert len(idx) == len(range(0, tr.n, step)) + (1 if (tr.n - 1) % step else 0)
    margin = np.asarray(result.verdict.main.margin)
    assert np.allclose(rb.series["margin"], margin[idx] - margin[0], rtol=0, atol=1e-12)
    parts = rb.series["human_scaled"] + rb.series["human"] + rb.series["environment"]
    assert np.allclose(parts, rb.series["margin"], rtol=0, atol=1e-12)
    assert {k: float(v[-1]) for k, v in rb.series.items() if k != "t"} == rb.whole


def test_the_sweep_row_names_the_drain_hpa_run_does(wall):
    """The compiled sweep reads the columns of only the samples a budget needs; its row's
    dominant drain is the run's."""
    s, result = wall
    pytest.importorskip("numba")
    from amplifier import compiled

    kernels = compiled.kernels(None)
    if kernels is None:
        pytest.skip("no compiled kernels")
    _, numbers = variant.summarize(s, kernels.summary)
    assert not numbers["passive"]
    assert (numbers["dominant_drain"], numbers["dominant_drain_J"]) == result.budget.dominant_drain()


def test_sweep_rows_carry_the_dominant_drain(tmp_path):
    """results.csv's dominant_drain and dominant_drain_J are the budget's of the variant's
    worst violation, as a single run gives them (empty when passive)."""
    from amplifier import sweeps as sweep

    ctx, axes = sweep.prepare("wall-contact", ["controller.rho=2,10"], (), 0.6)
    sweep.run_sweep(ctx, axes, tmp_path / "sw", controllers=["force_scaling", "pi_force"],
                    jobs=1, progress=False, report=False)
    rows = sweep.read_results(tmp_path / "sw" / "results.csv")[1]
    assert len(rows) == 4 and any(r["dominant_drain"] for r in rows)
    for r in rows:
        assert r["status"] == "ok"
        s = scenario.load("wall-contact", ["simulation.duration=0.6"])
        if r["controller"] != s.controller.type:
            s = scenario.with_controller(s, scenario.controller_by_name(s, r["controller"]))
        s = scenario.from_dict(scenario.apply_overrides(
            scenario.to_dict(s), [f"controller.rho={r['controller.rho']!r}"]),
            source="wall-contact", base_dir=s.base_dir)
        one = runner.run(s, None, plots=False)
        assert (r["dominant_drain"], r["dominant_drain_J"]) == one.budget.dominant_drain()
        assert (r["dominant_drain"] is None) == r["passive"]


def test_a_passive_run_has_no_drain():
    s = scenario.load("paper-sinusoid", ["simulation.duration=0.5"])
    result = runner.run(s, None, plots=False)
    assert result.verdict.passive and result.budget.violations == []
    assert result.budget.dominant_drain() == (None, None)


# ---------------------------------------------------------------- the run folder


def test_the_run_folder_reports_each_violation_s_budget(tmp_path):
    from amplifier import cli, report

    out = tmp_path / "wc"
    assert cli.main(["run", "wall-contact", "--set", "simulation.duration=0.6", "--out", str(out),
                     "--no-progress"]) == 1
    rep = json.loads((out / "report.json").read_text())
    assert set(report.REPORT_KEYS) - {"reason", "t_reached", "stop_state", "trust_reason"} <= set(rep)
    assert set(budget.TERMS) == set(rep["budget"])
    md = (out / "report.md").read_text()
    for v in rep["violations"]:
        assert {"t_start", "t_end", "worst", "t_from", "t_worst", "budget", "cause"} <= set(v)
        assert set(budget.TERMS) == set(v["budget"]) and v["t_from"] < v["t_start"] <= v["t_worst"]
        assert f"1. {v['cause']}" in md  # the violation opens with its sentence
    assert rep["violations"] and "![Energy budget](budget.png)" in md
    assert (out / "budget.png").stat().st_size > 10_000


# ---------------------------------------------------------------- hand-built causes


FILL = {"name": "fill-against-wall", "actuator": {"initial": {"x": 0.1, "v": 0.0, "p": 101325.0}},
        "load": {"mass": 2.0}, "human": {"model": "force", "force": {"type": "constant", "value": 0.0}},
        "environment": {"model": "wall", "position": 0.1, "stiffness": 1.0e5},
        "controller": {"type": "open_loop", "command": {"type": "constant", "value": 1.0}},
        "simulation": {"duration": 0.3}}

BRAKE = {"name": "brake-unpowered", "supply": {"p": 101425.0},
         "actuator": {"initial": {"x": 0.1, "v": 0.3, "p": 101325.0}}, "load": {"mass": 5.0},
         "human": {"model": "impedance", "stiffness": 2000.0, "damping": 100.0,
                   "motion": {"type": "constant", "value": 0.1}},
         "controller": {"type": "force_scaling", "rho": 4.0, "virtual_mass": 0.0},
         "simulation": {"duration": 0.3}}


def _run(data, **changes):
    s = scenario.from_dict(dict(data, **changes), source=data["name"], base_dir=Path("."))
    return s, runner.run(s, None, plots=False)


def test_a_valve_that_only_fills_against_a_wall_drains_into_the_environment():
    """The valve fills the chamber (c2 = 0 at the dead state) and the piston presses into a
    wall: the wall absorbs what the valve let in."""
    s, result = _run(FILL)
    assert not result.verdict.passive
    worst = result.budget.worst()
    dom = budget.dominant(worst.budget)
    assert (dom["drain"], dom["source"]) == ("environment", "flow")
    assert "the environment absorbed" in worst.cause and "the valve let in" in worst.cause
    assert_books(s, result)


def test_a_human_who_brakes_an_unpowered_load_drains_the_scaled_port():
    """A moving load, a supply at ambient pressure (nothing to power it) and rho = 4: the
    human's braking is counted five times; the load's kinetic energy paid for it."""
    s, result = _run(BRAKE)
    assert not result.verdict.passive
    dom = budget.dominant(result.budget.worst().budget)
    assert (dom["drain"], dom["source"]) == ("human_scaled", "kinetic")
    assert_books(s, result)


def test_a_human_who_brakes_a_closed_cylinder_absorbs_the_motion():
    """rho = 0, the valve shut: the human takes the load's kinetic energy, within c2."""
    s, result = _run(BRAKE, controller={"type": "closed"})
    assert result.verdict.passive
    dom = budget.dominant(result.budget.whole)
    assert (dom["drain"], dom["source"]) == ("human", "kinetic")
    assert result.budget.whole["human_scaled"] == 0.0
    assert_books(s, result)


# ---------------------------------------------------------------- the sentence


TERM = st.floats(-1e3, 1e3, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(values=st.fixed_dictionaries({k: TERM for k in budget.TERMS}), rho=st.floats(0.0, 20.0))
def test_the_cause_names_the_dominant_drain_and_source(values, rho):
    b = dict(values, human_scaled=rho * values["human"])
    b["margin"] = b["human_scaled"] + b["human"] + b["environment"]
    text = budget.cause(b, rho, 1.0, 2.0)
    assert text.startswith("From t = 1 s") and text.endswith(".")
    dom = budget.dominant(b)
    told = {"source": True,  # a rise is told by its source; its drain only when significant
            "drain": b["margin"] < 0 or dom["source"] is None
            or (dom["drain_J"] or 0.0) >= budget.SIGNIFICANT * dom["source_J"]}
    for kind in ("drain", "source"):
        key = dom[kind]
        if key is not None:
            assert dom[f"{kind}_J"] > 0
            if told[kind]:
                assert budget.phrase(key, b[key]) in text
    if dom["drain"] is not None:
        assert b[dom["drain"]] == min(b[k] for k in budget.DRAINS)
