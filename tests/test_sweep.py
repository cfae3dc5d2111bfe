"""``hpa sweep`` and ``hpa worst`` (:mod:`amplifier.sweeps`, :mod:`amplifier.worst_case`).

- axes parse and generate the grid or the seeded random points;
- a sweep's rows equal single runs of the same variants, a failed variant is a row with
  its reason and does not stop the sweep;
- ``--resume`` skips the variants already in ``results.csv`` (and a row torn by a kill);
- the Dask executor (``dask.distributed.LocalCluster`` on loopback) gives the local rows;
- the worst case written by ``hpa worst`` replays exactly with ``hpa run``.

Short simulations (0.2 s) keep the file fast; no test asserts on timings.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amplifier import comparison, runner, scenario, workers
from amplifier import sweeps as sweep
from amplifier import worst_case as worst

SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "paper-sinusoid.yaml"
DURATION = 0.2
VARY = ["environment.0.mass=5:15:lin:2", "actuator.heat_transfer.K=0.1:10:log:2"]


def _ctx(vary=VARY, overrides=()):
    return sweep.prepare(SCENARIO, vary, overrides, DURATION)


def _rows(folder: Path) -> list[dict]:
    return sweep.read_results(Path(folder) / "results.csv")[1]


RESIDUAL_ROUND_OFF = 64 * np.finfo(float).eps
"""How far two evaluations of one run's ``exergy_residual`` may differ: it is the books'
closure over their energy scale, and the compiled summary's ``W_ex`` (scalar code) and the
monitor's (numpy) may differ by a few ulps of that scale, i.e. a few eps in the ratio."""


def _key(row, paths):
    return tuple(row[p] for p in paths) + (row["controller"],)


# ------------------------------------------------------------------ axes


def test_parse_vary_forms():
    a = sweep.parse_vary("environment.1.stiffness=1e3:1e7:log:5")
    assert (a.path, a.scale, a.n) == ("environment.1.stiffness", "log", 5)
    assert a.grid() == pytest.approx([1e3, 1e4, 1e5, 1e6, 1e7])
    b = sweep.parse_vary("actuator.heat_transfer.K=0:5:lin:6")
    assert b.grid() == pytest.approx([0, 1, 2, 3, 4, 5])
    c = sweep.parse_vary("load.mass=2,3.5,1")
    assert c.scale == "list" and c.grid() == [2.0, 3.5, 1.0]
    d = sweep.parse_vary("load.mass=1:3")
    assert d.n == 0 and 1.0 <= d.at(0.5) <= 3.0
    for bad in ("load.mass", "load.mass=0:1:cubic:3", "load.mass=0:1:log:3",
                "load.mass=a:b:lin:2", "load.mass=1:2:lin:0", "=1:2:lin:2", "load..mass=1,2"):
        with pytest.raises(ValueError):
            sweep.parse_vary(bad)


def test_samples_are_seeded_and_in_the_box():
    axes = [sweep.parse_vary("a=1e3:1e7:log"), sweep.parse_vary("b=-1:2"),
            sweep.parse_vary("c=4,5,6")]
    pts = list(sweep.variants(axes, 50, seed=3))
    assert pts == list(sweep.variants(axes, 50, seed=3))
    assert pts != list(sweep.variants(axes, 50, seed=4))
    assert pts[17] == sweep.sample_variant(axes, 3, 17)
    for a, b, c in pts:
        assert 1e3 <= a <= 1e7 and -1 <= b <= 2 and c in (4.0, 5.0, 6.0)
    assert sweep.count_variants(axes, 50) == 50


def test_bad_paths_are_bad_input():
    with pytest.raises(scenario.ScenarioError) as err:
        _ctx(["actuator.nope=1:2:lin:2", "environment.3.mass=1:2:lin:2", "name=1,2"])
    text = "\n".join(err.value.problems)
    assert "actuator.nope" in text and "environment.3" in text and "not a numeric" in text


# ------------------------------------------------------------------ sweeps


def books_roundoff(s, result) -> float:
    """J by which two implementations of one run's books may differ: a sweep's row (the
    compiled summary, :mod:`amplifier.summary`) and :func:`amplifier.runner.run` (the monitor
    over the columns).

    ``min_margin = c2 + min_t supplied(t)``. ``c2 = S(0)`` holds the exergy ``W_ex(0)``, whose
    terms (``m cv T``, ``p V``, ``m cv T0 ln(T/T0)``, ...) are each at most ``pV
    gamma/(gamma-1)`` and come from ``log``/``pow`` evaluated by numba in one path and by
    numpy (SIMD code on some CPUs and numpy versions) in the other, each within a few ulp:
    ``32 eps`` of that scale bounds it. ``supplied`` is the same sum of the same products in
    both, to at most ``4 n eps max|supplied|`` if an order differs.
    """
    cols = result.trajectory.columns
    pv = abs(float(cols["m"][0]) * s.gas.R * float(cols["T"][0]))
    scale = pv * s.gas.gamma / (s.gas.gamma - 1.0) + abs(result.verdict.main.c2)
    n = len(cols["t"])
    eps = np.finfo(float).eps
    return 32 * eps * scale + 4 * n * eps * float(np.max(np.abs(cols["supplied"])))


def test_sweep_rows_equal_single_runs(tmp_path):
    ctx, axes = _ctx()
    res = sweep.run_sweep(ctx, axes, tmp_path / "sw", controllers=["force_scaling", "closed"],
                          jobs=2, progress=False)
    assert (res.total, res.computed, res.skipped) == (8, 8, 0)
    rows = _rows(tmp_path / "sw")
    with open(tmp_path / "sw" / "results.csv", newline="") as fh:
        assert next(csv.reader(fh)) == sweep.header(ctx.paths)
    assert len(rows) == 8 and len({_key(r, ctx.paths) for r in rows}) == 8
    # in variant order (the grid's, last axis fastest), each variant's controllers as given
    grid = list(sweep.variants(axes, None, 0))
    assert [(r["variant"], r["controller"]) for r in rows] == [
        (i, c) for i in range(len(grid)) for c in ("force_scaling", "closed")]
    assert all(tuple(r[p] for p in ctx.paths) == grid[r["variant"]] for r in rows)
    for r in rows:
        sets = [f"simulation.duration={DURATION}"] + [f"{p}={r[p]!r}" for p in ctx.paths]
        s = scenario.load(SCENARIO, sets)
        if r["controller"] != s.controller.type:
            s = scenario.with_controller(s, scenario.controller_by_name(s, r["controller"]))
        one = runner.run(s, None, plots=False)
        v = one.verdict
        assert r["status"] == one.trajectory.status == "ok"
        assert r["min_margin"] == pytest.approx(v.main.min_margin, rel=0,
                                                abs=books_roundoff(s, one))
        assert r["passive"] == v.passive
        for name in ("exergy", "adiabatic", "isothermal"):
            assert r[f"passive_{name}"] == v.storages[name].passive
        assert r["air_mass_used"] == v.air["mass_used"]
        assert r["force_rms_error"] == v.tracking["force_rms_error"]
        # the metrics of compare's rows, by the same names
        row = comparison.comparison_row(r["controller"], one, s)
        for name in ("c2", "max_generation", "position_rms_error"):
            assert _close(r[name], row[name], 1e-9), name
        assert abs(r["exergy_residual"] - row["exergy_residual"]) <= RESIDUAL_ROUND_OFF
        assert (r["dominant_drain"], r["dominant_drain_J"]) == one.budget.dominant_drain()
    assert (tmp_path / "sw" / "sweep.md").read_text().startswith("# Sweep of paper-sinusoid")
    for png in ("verdict.png", "margin.png"):
        assert (tmp_path / "sw" / png).stat().st_size > 1000


def test_batched_rounds_give_the_rows_of_single_variants(tmp_path):
    """36 variants on 2 processes go out a few per round trip; the rows are those of the
    same sweep run one variant at a time in this process."""
    ctx, axes = _ctx(["environment.0.mass=5:15:lin:6", "human.damping=20:70:lin:6"],
                     ["simulation.duration=0.05"])
    batched = sweep.run_sweep(ctx, axes, tmp_path / "b", jobs=2, progress=False, report=False)
    assert batched.computed == 36
    assert sweep.batch_size(36, 4) == 2  # two variants a round trip on 2 processes
    assert sweep.batch_size(8, 4) == 1 and sweep.batch_size(10**6, 4) == sweep.BATCH_MAX
    ctx1, _ = _ctx(["environment.0.mass=5:15:lin:6", "human.damping=20:70:lin:6"],
                   ["simulation.duration=0.05"])
    one = {}
    for values in sweep.variants(axes, None, 0):
        row = sweep.run_variant(ctx1, values, None)
        one[_key(row, ctx.paths)] = row
    got = {_key(r, ctx.paths): r for r in _rows(tmp_path / "b")}
    assert got.keys() == one.keys()
    for key, row in got.items():
        assert row["min_margin"] == one[key]["min_margin"]
        assert row["status"] == one[key]["status"] == "ok"


def test_a_crashing_worker_is_replaced_and_its_variants_retried(tmp_path, monkeypatch):
    """A variant that kills its worker process: the pool is replaced, the variants in flight
    are retried once each, the killer gets an error row, the others their results."""
    import os

    real = sweep.run_variant

    def deadly(ctx, values, controller):
        if values[0] == 10.0:
            os._exit(7)  # the worker dies as a segfault would end it
        return real(ctx, values, controller)

    monkeypatch.setattr(sweep, "run_variant", deadly)  # forked workers inherit it
    # forked, whatever threads earlier tests left (Dask's offload thread would make the
    # pool start from a forkserver, amplifier.workers.context, without the replacement)
    monkeypatch.setattr(workers, "context", lambda: multiprocessing.get_context("fork"))
    ctx, axes = _ctx(["environment.0.mass=5:15:lin:5"], ["simulation.duration=0.05"])
    res = sweep.run_sweep(ctx, axes, tmp_path / "sw", jobs=2, progress=False, report=False)
    rows = {r["environment.0.mass"]: r for r in _rows(tmp_path / "sw")}
    assert sorted(rows) == [5.0, 7.5, 10.0, 12.5, 15.0] and res.computed == 5
    assert rows[10.0]["status"] == "error" and "BrokenProcessPool" in rows[10.0]["reason"]
    assert all(rows[m]["status"] == "ok" for m in (5.0, 7.5, 12.5, 15.0))


def test_failed_variants_are_rows_and_do_not_stop_the_sweep(tmp_path):
    ctx, axes = _ctx(["actuator.bore=-0.04,0.04", "simulation.rtol=1e-8,0.5"])
    res = sweep.run_sweep(ctx, axes, tmp_path / "sw", jobs=1, progress=False)
    rows = {(r["actuator.bore"], r["simulation.rtol"]): r for r in _rows(tmp_path / "sw")}
    assert len(rows) == 4 and res.computed == 4
    bad = rows[(-0.04, 1e-8)]
    assert bad["status"] == "invalid" and "actuator.bore" in bad["reason"]
    assert bad["min_margin"] is None and bad["passive"] is None
    assert rows[(0.04, 0.5)]["status"] == "invalid"
    assert rows[(0.04, 1e-8)]["status"] == "ok"
    assert "Runs that did not finish" in (tmp_path / "sw" / "sweep.md").read_text()


def test_resume_skips_finished_variants(tmp_path, monkeypatch):
    ctx, axes = _ctx(["environment.0.mass=5:15:lin:3", "human.damping=20,50"])
    out = tmp_path / "sw"
    sweep.run_sweep(ctx, axes, out, jobs=1, progress=False, report=False)
    full = {_key(r, ctx.paths): r for r in _rows(out)}
    full_text = (out / "results.csv").read_text()
    assert len(full) == 6
    # an interrupted sweep: two rows done (in completion order), then a row torn by a kill
    lines = full_text.splitlines(keepends=True)
    (out / "results.csv").write_text("".join([lines[0], lines[3], lines[1]]) + lines[2][:17])
    with pytest.raises(FileExistsError):
        sweep.run_sweep(ctx, axes, out, jobs=1, progress=False)
    calls = []
    real = sweep.run_variant
    monkeypatch.setattr(sweep, "run_variant", lambda c, v, n: calls.append(tuple(v)) or real(c, v, n))
    res = sweep.run_sweep(ctx, axes, out, jobs=1, resume=True, progress=False)
    assert (res.skipped, res.computed) == (2, 4)
    done_before = {k[:-1] for k in (list(full)[2], list(full)[0])}
    assert len(calls) == 4 and not done_before & set(calls)
    rows = _rows(out)
    assert len(rows) == 6
    assert {_key(r, ctx.paths): r for r in rows} == full
    assert (out / "results.csv").read_text() == full_text  # the same file, in variant order
    # nothing left to do
    res = sweep.run_sweep(ctx, axes, out, jobs=1, resume=True, progress=False)
    assert (res.skipped, res.computed) == (6, 0)
    # another sweep in the same folder is refused
    other, oaxes = _ctx(["load.mass=1,2"])
    with pytest.raises(ValueError):
        sweep.run_sweep(other, oaxes, out, jobs=1, resume=True, progress=False)


def test_parquet_matches_csv(tmp_path):
    pa = pytest.importorskip("pyarrow.parquet")
    ctx, axes = _ctx(["environment.0.mass=5,15"])
    sweep.run_sweep(ctx, axes, tmp_path / "sw", jobs=1, progress=False)
    table = pa.read_table(tmp_path / "sw" / "results.parquet").to_pylist()
    assert [r["min_margin"] for r in table] == [r["min_margin"] for r in _rows(tmp_path / "sw")]
    assert all(isinstance(r["passive"], bool) for r in table)


def test_cli_sweep(tmp_path, capsys):
    from amplifier import cli

    out = tmp_path / "sw"
    argv = ["sweep", str(SCENARIO), "--vary", "environment.0.mass=5:15", "--samples", "3",
            "--seed", "7", "--duration", str(DURATION), "--jobs", "1", "--out", str(out)]
    assert cli.main(argv) == 0
    assert "sweep folder" in capsys.readouterr().out
    values = [r["environment.0.mass"] for r in _rows(out)]
    axis = sweep.parse_vary("environment.0.mass=5:15")
    assert values == [sweep.sample_variant([axis], 7, i)[0] for i in range(3)]
    assert cli.main(argv) == 2  # the folder exists: --resume or --overwrite
    assert cli.main(argv + ["--resume"]) == 0
    assert cli.main(argv[:2] + ["--vary", "load.nope=1:2:lin:2", "--out", str(tmp_path / "x")]) == 2
    assert cli.main(argv[:2] + ["--vary", "load.mass=1:2", "--out", str(tmp_path / "y")]) == 2
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


# ------------------------------------------------------------------ worst case


def test_de_settings_fit_the_budget():
    for budget in (10, 24, 60, 200):
        for dims in (1, 2, 3, 5):
            mult, maxiter = worst.de_settings(budget, dims)
            pop = max(5, mult * dims)
            assert pop * (maxiter + 1) <= max(budget, pop)


@pytest.mark.parametrize("method", ["differential_evolution", "direct"])
def test_worst_case_replays_exactly(tmp_path, method):
    ctx, axes = _ctx(["controller.rho=1:20:log", "human.damping=0:200"])
    best, history, summary = worst.search(ctx, axes, method=method, budget=10, seed=1,
                                          jobs=1, progress=False)
    assert best is not None and len(history) <= 10
    assert best["min_margin"] == min(h["min_margin"] for h in history if h["status"] == "ok")
    doc = worst.write(tmp_path, ctx, axes, None, best, history, summary, 10, 1, 0.0)
    assert json.loads((tmp_path / "worst.json").read_text())["worst"]["values"] == best["values"]
    s = scenario.load(tmp_path / "worst.yaml")
    assert s.controller.rho == best["values"]["controller.rho"]
    assert s.human.damping == best["values"]["human.damping"]
    again = runner.run(s, None, plots=False)
    # the search scored by the compiled summary, the replay by the monitor: the same run
    assert again.verdict.main.min_margin == doc["worst"]["replay_min_margin"]
    assert doc["worst"]["replay_min_margin"] == pytest.approx(best["min_margin"], rel=0,
                                                              abs=books_roundoff(s, again))


def test_cli_worst(tmp_path, capsys):
    from amplifier import cli

    argv = ["worst", str(SCENARIO), "--vary", "human.damping=0:200", "--budget", "6",
            "--duration", str(DURATION), "--jobs", "1", "--out", str(tmp_path), "--no-progress"]
    code = cli.main(argv)
    doc = json.loads((tmp_path / "worst.json").read_text())
    assert code == 0  # ran, whatever the worst case's verdict (docs/reference.md)
    assert doc["evaluations"] == len(doc["history"]) <= 6
    assert math.isfinite(doc["worst"]["min_margin"])
    assert "worst.yaml" in capsys.readouterr().out
    assert cli.main(argv) == 2  # worst.json exists
    assert cli.main(argv[:2] + ["--vary", "human.damping=1,2", "--out", str(tmp_path / "b")]) == 2


def test_sweep_processes_keep_freed_memory():
    """Sweep workers keep freed blocks (no page faults per variant); on glibc it applies."""
    import platform
    import resource

    from amplifier import heap

    applied = heap.keep_freed_memory()
    if not (platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"):
        pytest.skip("glibc's mallopt only")
    assert applied and heap.keep_freed_memory()  # idempotent
    ctx, axes = _ctx(["environment.0.mass=5:15:lin:3"], ["simulation.duration=10.0"])
    values = next(iter(sweep.variants(axes, None, 0)))
    sweep.run_variant(ctx, values, None)  # the first run faults its pages in
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(3):
        sweep.run_variant(ctx, values, None)
    # without the setting, each 10 s run faults in ~780 pages (2,356 for these three, measured)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before < 100


# ------------------------------------------------------------------ the compiled summary


def _close(a, b, rel):
    """``a`` equals ``b`` to ``rel`` relative (both None, or both numbers)."""
    if a is None or b is None:
        return a is b
    return abs(a - b) <= rel * max(abs(a), abs(b), 1e-300)


@pytest.mark.parametrize("controller, sets", [("force_scaling", ()),
                                              ("passive_force_scaling", ()),
                                              ("force_scaling", ("actuator.type=double_acting",))])
def test_summary_rows_equal_the_monitor_on_the_full_trajectory(tmp_path, controller, sets):
    """A sweep's rows, judged from the raw record in compiled code (:mod:`amplifier.summary`),
    equal the streaming :class:`amplifier.passivity.Monitor` on the run's full trajectory
    (``hpa run``'s path): over two axes, for a compiled law and a Python controller (whose
    own storage, the tank, enters every storage function), and for a double-acting cylinder
    (its joint storages, judged by the streaming monitor block by block)."""
    from amplifier import passivity
    from amplifier.simulation import simulate

    ctx, axes = _ctx(["controller.rho=1:6:lin:2", "actuator.heat_transfer.K=0.05:5:log:2"],
                     list(sets))
    res = sweep.run_sweep(ctx, axes, tmp_path / "sw", controllers=[controller], jobs=1,
                          progress=False, report=False)
    assert res.computed == 4
    for r in _rows(tmp_path / "sw"):
        given = [*sets, f"simulation.duration={DURATION}"] + [f"{p}={r[p]!r}" for p in ctx.paths]
        s = scenario.load(SCENARIO, given)
        if controller != s.controller.type:
            s = scenario.with_named_controller(s, controller, [f"controller.rho={r['controller.rho']!r}"])
        traj = simulate(s)
        m = passivity.monitor_for(traj, s.monitor.storage, s.monitor.tolerance)
        m.feed(traj.columns)
        v = m.verdict()
        assert r["status"] == traj.status == "ok"
        assert r["passive"] == v.passive
        for name in ("exergy", "adiabatic", "isothermal"):
            assert r[f"passive_{name}"] == v.storages[name].passive
        assert _close(r["min_margin"], v.main.min_margin, 1e-9)
        assert _close(r["force_rms_error"], v.tracking["force_rms_error"], 1e-12)
        assert _close(r["air_mass_used"], v.air["mass_used"], 1e-12)
        assert _close(r["c2"], v.main.c2, 1e-9)
        assert _close(r["max_generation"], v.main.max_generation, 1e-9)
        assert _close(r["position_rms_error"], v.tracking["position_rms_error"], 1e-12)
        assert abs(r["exergy_residual"] - v.energy_balance["exergy_residual"]) <= RESIDUAL_ROUND_OFF
        if controller == "passive_force_scaling":
            assert np.any(traj.columns["S_controller"] != 0.0)  # the tank is in S


def test_summary_is_the_same_block_by_block():
    """:func:`amplifier.summary.accumulate` fed a record in blocks (a spilled run) gives the
    numbers of one block: the minima and ``c2`` exactly, the sum of squares to round-off."""
    from amplifier import compiled, plant, summary
    from amplifier.simulation import simulate

    s = scenario.load(SCENARIO, [f"simulation.duration={DURATION}"])
    traj = simulate(s)
    c = traj.columns
    n = traj.n
    states = np.zeros((n, plant.N_STATES))
    outputs = np.zeros((n, plant.N_OUTPUTS))
    for name in ("x", "v", "m", "T", "supplied", "air_in", "mech", "flow", "heat"):
        states[:, plant.STATES.index(name)] = c[name]
    outputs[:, plant.O_FA] = c["Fa"]
    ref = np.where(c["Fa_ref"] == c["Fa"], np.nan, c["Fa_ref"])
    xref = np.ascontiguousarray(c["x_ref"])
    ctrl = np.ascontiguousarray(c["S_controller"])
    k = compiled.kernels()
    acc = k.summary if k is not None else summary.accumulate
    p = s.actuator
    consts = (s.load.mass + 0.0, 287.05, 1.4, 293.15, 1e5 * p.Ap, p.dead_length)
    whole, parts = summary.new(), summary.new()
    acc(whole, states, outputs, ref, xref, ctrl, *consts)
    for a, b in ((0, 7), (7, 8), (8, n)):
        acc(parts, states[a:b].copy(), outputs[a:b].copy(), ref[a:b].copy(), xref[a:b].copy(),
            ctrl[a:b].copy(), *consts)
    exact = [summary.A_N, summary.A_AIR_FIRST, summary.A_AIR_LAST, summary.A_W0,
             summary.A_CLOSURE, summary.A_ABS_W, summary.A_ABS_MECH, summary.A_ABS_FLOW,
             summary.A_ABS_HEAT] + [summary.A_C2 + i for i in range(3)] + [
        summary.A_MIN + i for i in range(3)] + [summary.A_GEN + i for i in range(3)]
    assert [whole[i] for i in exact] == [parts[i] for i in exact]
    r1 = summary.result(whole, "exergy", 1e-6, True, True)
    r2 = summary.result(parts, "exergy", 1e-6, True, True)
    for name in ("force_rms_error", "position_rms_error"):
        assert r1[name] == pytest.approx(r2[name], rel=1e-14)
    empty = summary.result(summary.new(), "exergy", 1e-6, True, True)
    assert empty["force_rms_error"] is None and empty["position_rms_error"] is None


_NUMERIC_CTX = sweep.prepare(SCENARIO, ["actuator.stroke=0.05:0.3", "controller.rho=1:5",
                                         "environment.0.mass=5:15"])


@settings(max_examples=25, deadline=None)
@given(stroke=st.floats(0.01, 0.4), rho=st.floats(-2.0, 30.0), mass=st.floats(-5.0, 50.0))
def test_numeric_variants_equal_a_full_validation(stroke, rho, mass):
    """A variant built from the validated base (:mod:`amplifier.sweeps.numeric`) is the
    scenario a full validation of the overridden data gives, and invalid exactly when that
    validation refuses it (out-of-bounds numbers, cross-field checks such as the initial
    position within the stroke)."""
    from amplifier.sweeps.numeric import NumericVariants

    ctx, _ = _NUMERIC_CTX
    nv = NumericVariants(ctx.data, ctx.paths, ctx.source, ctx.base_dir)
    values = [stroke, rho, mass]
    fast = nv.build(values)
    data = scenario.apply_overrides(ctx.data, [f"{p}={v!r}" for p, v in zip(ctx.paths, values)])
    try:
        slow = scenario.from_dict(data, source=ctx.source, base_dir=ctx.base_dir)
    except scenario.ScenarioError:
        slow = None
    assert (fast is None) == (slow is None)
    if fast is not None:
        assert fast == slow
        assert (fast.source, fast.base_dir) == (slow.source, slow.base_dir)


def test_valid_variants_are_not_validated_whole_nor_judged_in_python(tmp_path, monkeypatch):
    """The fast path is the one taken: with the scenario's own controller no valid variant
    goes through :func:`amplifier.scenario.from_dict` or the Python monitor; an invalid one
    does (for its error line). The pure-Python path judges as ``hpa run`` does."""
    from amplifier import compiled, passivity

    if compiled.kernels() is None:
        pytest.skip("the pure-Python path (no numba, or AMPLIFIER_COMPILED=0)")

    ctx, axes = _ctx(["controller.rho=1:6:lin:3", "actuator.stroke=0.05,0.2"])
    calls = {"from_dict": 0, "judge": 0}
    real_from_dict, real_judge = scenario.from_dict, passivity.judge

    def counting_from_dict(*a, **kw):
        calls["from_dict"] += 1
        return real_from_dict(*a, **kw)

    def counting_judge(*a, **kw):
        calls["judge"] += 1
        return real_judge(*a, **kw)

    monkeypatch.setattr(scenario, "from_dict", counting_from_dict)
    monkeypatch.setattr(passivity, "judge", counting_judge)
    sweep.run_sweep(ctx, axes, tmp_path / "sw", jobs=1, progress=False, report=False)
    rows = _rows(tmp_path / "sw")
    bad = [r for r in rows if r["status"] == "invalid"]
    assert len(rows) == 6 and len(bad) == 3  # the initial position is outside a 5 cm stroke
    assert all("actuator.initial.x" in r["reason"] for r in bad)
    # the base once (its validation for the fast path) and each invalid variant once
    assert calls == {"from_dict": 1 + len(bad), "judge": 0}
