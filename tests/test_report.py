"""The run folder writer (amplifier.report) and its figures (amplifier.plots).

Synthetic trajectories only: the numbers need not be physical, the columns must exist.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amplifier import passivity, plots, report
from amplifier.trajectory import COLUMNS, Trajectory

SCENARIO_YAML = "name: synthetic\nhuman: {model: force, force: {type: constant, value: 1.0}}\n"


def make_traj(n: int = 500, *, violating: bool = False, status: str = "ok",
              reason: str | None = None) -> Trajectory:
    """A synthetic run on t in [0, 1] s with every column of COLUMNS except S and margin.

    The storages are constant (c2 = 1 J under every storage function). Passive runs have
    ``supplied = t^2 >= 0``; violating runs have ``supplied = -2 sin(pi t)``, below
    ``-c2 = -1 J`` for ``1/6 < t < 5/6``.
    """
    t = np.linspace(0.0, 1.0, n)
    rng = np.random.default_rng(1)
    cols = {name: rng.normal(size=n) * 10.0 ** rng.integers(-6, 6) for name in COLUMNS
            if name not in ("S", "margin")}
    cols["t"] = t
    cols["x"] = 0.1 + 0.05 * np.sin(2 * np.pi * 0.5 * t)
    cols["x_ref"] = cols["x"] + 1e-3 * np.cos(3 * t)
    cols["p"] = 2e5 + 1e4 * np.sin(t)
    cols["T"] = 293.15 + np.sin(5 * t)
    cols["u"] = np.clip(np.sin(7 * t), -1, 1)
    cols["S_kinetic"] = np.zeros(n)
    cols["S_controller"] = np.zeros(n)
    cols["W_ex"] = np.ones(n)
    cols["W_adb"] = np.full(n, 0.8)
    cols["W_iso"] = np.full(n, 0.9)
    cols["supplied"] = -2.0 * np.sin(np.pi * t) if violating else t ** 2
    cols["mech"] = -0.1 * t
    cols["flow"] = 0.15 * t
    cols["heat"] = -0.05 * t
    cols["air_in"] = 1e-4 * t
    cols["friction"] = 0.01 * t
    cols["third_decimal"] = np.full(n, 1.0 / 3.0)  # an extra column beyond COLUMNS
    traj = Trajectory(scenario="synthetic", controller="force_scaling" if not violating else "bad",
                      columns=cols, rho=4.0, status=status, reason=reason,
                      has_force_reference=True, has_position_reference=True,
                      solver={"method": "rk4", "rhs_evaluations": 4 * n, "steps": n,
                              "wall_time": 0.01, "rtol": np.float64(1e-8)},
                      diagnostics={"gain": np.float32(2.0), "nan": float("nan"),
                                   "inf": np.inf, "arr": np.array([1, 2, 3]),
                                   "flag": np.bool_(True)})
    return traj


def judged(**kw) -> tuple[Trajectory, passivity.Verdict]:
    traj = make_traj(**kw)
    return traj, passivity.judge(traj, "exergy", 1e-6)


def strict_json(path: Path) -> dict:
    def no_constant(name):
        raise AssertionError(f"non-standard JSON constant {name} in {path}")
    return json.loads(path.read_text(), parse_constant=no_constant)


def siblings(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.parent.iterdir() if p.name.startswith(f".{folder.name}"))


# ---------------------------------------------------------------- the run folder


def test_write_run_files_and_contents(tmp_path):
    traj, verdict = judged()
    folder = tmp_path / "runs" / "synthetic" / "force_scaling"      # parents created
    out = report.write_run(folder, traj, verdict, SCENARIO_YAML, ambient_p=101325.0, supply_p=6e5)
    assert out == folder
    for name in ("timeseries.csv", "report.json", "report.md", "scenario.yaml", "tracking.png",
                 "chamber.png", "storage.png", "exergy_balance.png"):
        assert (folder / name).is_file(), name
        assert (folder / name).stat().st_size > 0, name
    assert (folder / "scenario.yaml").read_text() == SCENARIO_YAML
    assert siblings(folder) == []                                   # no temp left behind

    # CSV: header in COLUMNS order (S, margin included), extras after, exact numbers
    header = (folder / "timeseries.csv").read_text().splitlines()[0].split(",")
    expected = list(COLUMNS) + ["third_decimal"]
    assert header == expected
    data = np.loadtxt(folder / "timeseries.csv", delimiter=",", skiprows=1)
    assert data.shape == (traj.n, len(expected))
    columns = report.timeseries_columns(traj, verdict)
    for i, name in enumerate(expected):
        np.testing.assert_allclose(data[:, i], columns[name], rtol=1e-15, atol=0, err_msg=name)
    np.testing.assert_array_equal(data[:, header.index("S")], verdict.main.S)
    np.testing.assert_array_equal(data[:, header.index("margin")], verdict.main.margin)

    # report.json
    rep = strict_json(folder / "report.json")
    assert list(rep) == list(report.REPORT_KEYS)
    assert rep["status"] == "ok" and rep["reason"] is None
    assert rep["passive"] is True and rep["violations"] == []
    assert rep["storage"] == "exergy" and rep["tolerance"] == 1e-6
    assert rep["c2"] == pytest.approx(1.0)
    assert rep["min_margin"] == pytest.approx(1.0)
    assert set(rep["storages"]) == {"exergy", "adiabatic", "isothermal"}
    assert rep["storages"]["adiabatic"]["c2"] == pytest.approx(0.8)
    for key in ("exergy_residual", "heat_destroyed", "flow_exergy_in", "mechanical_work_out"):
        assert isinstance(rep["energy_balance"][key], float)
    assert rep["air"]["mass_used"] == pytest.approx(1e-4)
    assert rep["solver"]["method"] == "rk4" and rep["solver"]["rtol"] == 1e-8
    assert rep["rho"] == 4.0
    assert rep["diagnostics"] == {"gain": 2.0, "nan": None, "inf": None, "arr": [1, 2, 3],
                                  "flag": True}

    md = (folder / "report.md").read_text()
    first = md.splitlines()[0]
    assert first.startswith("# PASSIVE under the exergy storage") and "c2 = 1 J" in first
    assert "NOT PASSIVE" not in md
    for png in ("tracking.png", "chamber.png", "storage.png", "exergy_balance.png"):
        assert f"]({png})" in md


def test_overwrite_false_raises_and_leaves_folder_untouched(tmp_path):
    traj, verdict = judged()
    folder = tmp_path / "run"
    report.write_run(folder, traj, verdict, SCENARIO_YAML, plots=False)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    other, other_verdict = judged(violating=True)
    with pytest.raises(FileExistsError):
        report.write_run(folder, other, other_verdict, "name: other\n", overwrite=False)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    assert siblings(folder) == []


def test_overwrite_replaces_whole_folder(tmp_path):
    folder = tmp_path / "run"
    traj, verdict = judged()
    report.write_run(folder, traj, verdict, SCENARIO_YAML)
    (folder / "stale.txt").write_text("from an older run")
    bad, bad_verdict = judged(violating=True)
    report.write_run(folder, bad, bad_verdict, "name: other\n", plots=False)
    assert not (folder / "stale.txt").exists()
    assert not (folder / "storage.png").exists()                    # the old PNGs went too
    assert (folder / "scenario.yaml").read_text() == "name: other\n"
    assert strict_json(folder / "report.json")["passive"] is False
    assert siblings(folder) == []


@pytest.mark.parametrize("existing", [False, True])
def test_failure_while_writing_leaves_nothing(tmp_path, monkeypatch, existing):
    traj, verdict = judged()
    folder = tmp_path / "run"
    if existing:
        report.write_run(folder, traj, verdict, SCENARIO_YAML, plots=False)
        before = {p.name: p.read_bytes() for p in folder.iterdir()}

    def boom(*args, **kwargs):
        raise RuntimeError("plotting exploded")

    monkeypatch.setattr(plots, "run_figures", boom)
    with pytest.raises(RuntimeError, match="plotting exploded"):
        report.write_run(folder, traj, verdict, "name: new\n")
    assert siblings(folder) == []
    if existing:
        assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    else:
        assert not folder.exists()
        assert list(tmp_path.iterdir()) == []


def test_violating_run(tmp_path):
    traj, verdict = judged(violating=True)
    folder = tmp_path / "bad"
    report.write_run(folder, traj, verdict, SCENARIO_YAML)
    rep = strict_json(folder / "report.json")
    assert rep["passive"] is False
    t = traj["t"]
    dt = t[1] - t[0]
    assert len(rep["violations"]) == 1
    v = rep["violations"][0]
    # margin = 1 - 2 sin(pi t) < -1e-6  <=>  1/6 < t < 5/6 (up to the tolerance)
    assert v["t_start"] > 1 / 6 and v["t_start"] - 1 / 6 <= dt
    assert v["t_end"] < 5 / 6 and 5 / 6 - v["t_end"] <= dt
    assert v["worst"] == pytest.approx(-1.0, abs=1e-4)
    inside = traj["supplied"] + 1.0 < -1e-6
    assert v["t_start"] == t[inside][0] and v["t_end"] == t[inside][-1]
    assert rep["min_margin"] == pytest.approx(-1.0, abs=1e-4)
    assert rep["min_supplied"] == pytest.approx(-2.0, abs=1e-4)
    assert rep["max_generation"] > 0

    md = (folder / "report.md").read_text()
    assert md.splitlines()[0].startswith("# NOT PASSIVE under the exergy storage")
    assert "## Violations" in md
    assert f"| 1 | {v['t_start']:.6g} | {v['t_end']:.6g} |" in md


def test_failed_run_report(tmp_path):
    traj, verdict = judged(status="failed", reason="solver failure at t = 0.5 s: T <= 0")
    rep = report.report_dict(traj, verdict)
    assert rep["status"] == "failed" and rep["reason"].startswith("solver failure")
    md = report.report_markdown(traj, verdict, [])
    assert md.splitlines()[0].startswith("# FAILED")
    assert "solver failure at t = 0.5 s" in md


def test_many_violations_truncated_in_markdown():
    traj = make_traj(n=400)
    traj.columns["supplied"] = np.where(np.arange(400) % 4 == 1, -5.0, 0.0)
    verdict = passivity.judge(traj)
    assert len(verdict.main.violations) == 100
    md = report.report_markdown(traj, verdict, ["storage.png"])
    assert "| 20 |" in md and "| 21 |" not in md
    assert "80 more" in md
    assert len(report.report_dict(traj, verdict)["violations"]) == 100


# ---------------------------------------------------------------- helpers


def test_to_jsonable():
    obj = {1: np.float64("nan"), "a": (np.int64(3), np.array([[1.5, np.inf]])),
           "p": Path("x/y"), "s": {np.float32(0.5)}}
    out = report.to_jsonable(obj)
    assert out == {"1": None, "a": [3, [[1.5, None]]], "p": "x/y", "s": [0.5]}
    json.dumps(out, allow_nan=False)


def test_atomic_helpers(tmp_path):
    path = tmp_path / "deep" / "dir" / "comparison.json"
    report.write_json_atomic(path, {"x": np.float64(1.25), "y": float("nan")})
    assert strict_json(path) == {"x": 1.25, "y": None}
    report.write_json_atomic(path, {"x": 2})
    assert strict_json(path) == {"x": 2}
    text_path = tmp_path / "comparison.md"
    report.write_text_atomic(text_path, "# hello\n")
    assert text_path.read_text() == "# hello\n"
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == ["comparison.json",
                                                                         "comparison.md"]


def test_write_csv_rejects_ragged(tmp_path):
    with pytest.raises(ValueError):
        report.write_csv(tmp_path / "x.csv", {"a": np.zeros(3), "b": np.zeros(4)})


def test_write_csv_exact_on_wide_range(tmp_path):
    rng = np.random.default_rng(0)
    cols = {f"c{i}": rng.normal(size=10_001) * 10.0 ** rng.integers(-12, 12) for i in range(31)}
    report.write_csv(tmp_path / "big.csv", cols)
    data = np.loadtxt(tmp_path / "big.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data, np.column_stack(list(cols.values())))


@settings(max_examples=40, deadline=None)
@given(values=st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64),
                       min_size=1, max_size=40))
def test_write_csv_writes_the_shortest_exact_text(tmp_path_factory, values):
    """Every cell of ``timeseries.csv`` is the shortest text of its float64 (``repr``):
    it reads back as the same number, bit for bit, NaN as ``nan``."""
    path = tmp_path_factory.mktemp("csv") / "x.csv"
    a = np.array(values, dtype=float)
    report.write_csv(path, {"a": a, "b": -a})
    lines = path.read_text().splitlines()
    assert lines[0] == "a,b" and len(lines) == len(values) + 1
    for line, value in zip(lines[1:], values):
        cells = line.split(",")
        assert cells == [repr(float(value)), repr(-float(value))]
        back = np.array([float(c) for c in cells])
        np.testing.assert_array_equal(back, [value, -value])


def test_parquet_timeseries_holds_the_csv_columns_and_units(tmp_path):
    """``--format parquet``: the run folder has ``timeseries.parquet`` instead of the CSV,
    the same float64 columns and the units of ``report.json`` in its metadata."""
    pq = pytest.importorskip("pyarrow.parquet")
    traj, verdict = judged(n=300)
    report.write_run(tmp_path / "csv", traj, verdict, SCENARIO_YAML, plots=False)
    report.write_run(tmp_path / "pq", traj, verdict, SCENARIO_YAML, plots=False,
                     timeseries_format="parquet")
    assert not (tmp_path / "pq" / "timeseries.csv").exists()
    table = pq.read_table(tmp_path / "pq" / "timeseries.parquet")
    header = (tmp_path / "csv" / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert table.column_names == header
    data = np.loadtxt(tmp_path / "csv" / "timeseries.csv", delimiter=",", skiprows=1)
    for j, name in enumerate(header):
        np.testing.assert_array_equal(table.column(name).to_numpy(), data[:, j])
    units = json.loads(table.schema.metadata[b"units"])
    assert units == strict_json(tmp_path / "pq" / "report.json")["units"]


def test_parquet_without_pyarrow_is_refused_before_a_run(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "pyarrow" else real(name, *a))
    with pytest.raises(ImportError, match=r"amplifier\[parquet\]"):
        report.check_timeseries_format("parquet")
    with pytest.raises(ValueError, match="format"):
        report.check_timeseries_format("xlsx")
    report.check_timeseries_format("csv")


@settings(max_examples=60, deadline=None)
@given(value=st.floats(allow_nan=False, allow_infinity=False),
       tolerance=st.floats(0.0, 1e3), closure=st.floats(0.0, 1e3))
def test_energies_below_the_resolution_are_shown_as_zero(value, tolerance, closure):
    """The energy resolution is the larger of the tolerance and the books' closure error;
    an energy is shown as 0 exactly when its magnitude is below it, else unchanged."""
    r = passivity.energy_resolution(tolerance, closure)
    assert r == max(tolerance, closure)
    shown = passivity.resolved(value, r)
    assert shown == (0.0 if abs(value) < r else value)
    assert passivity.resolved(None, r) is None and passivity.resolved(value, None) == value


def test_report_md_shows_round_off_energies_as_zero(tmp_path):
    """A ``c2`` of round-off size (a chamber at its dead state) is 0 J in ``report.md``, its
    exact value stays in ``report.json``."""
    traj = make_traj(n=200)
    for name in ("W_ex", "W_adb", "W_iso"):
        traj.columns[name] = np.full(traj.n, 4.2e-31)
    traj.columns["supplied"] = np.zeros(traj.n)
    verdict = passivity.judge(traj)
    assert verdict.energy_resolution >= verdict.tolerance > abs(verdict.c2) > 0
    report.write_run(tmp_path / "r", traj, verdict, SCENARIO_YAML, plots=False)
    first = (tmp_path / "r" / "report.md").read_text().splitlines()[0]
    assert "c2 = 0 J" in first and "min margin = 0 J" in first
    doc = strict_json(tmp_path / "r" / "report.json")
    assert doc["c2"] == verdict.c2 and doc["energy_balance"]["energy_resolution"] > 0


# ---------------------------------------------------------------- plots


def test_decimate_keeps_extremes():
    t = np.linspace(0, 1, 100_001)
    y = np.sin(20 * t)
    y[54_321] = 7.0
    td, yd = plots.decimate(t, y)
    assert len(td) <= plots.MAX_POINTS + 2
    assert np.all(np.diff(td) > 0)
    assert yd.max() == 7.0 and yd.min() == y.min()
    assert td[0] == 0.0 and td[-1] == 1.0


def test_run_figures_on_long_run(tmp_path):
    traj = make_traj(n=10_001, violating=True)
    verdict = passivity.judge(traj)
    figures = plots.run_figures(traj, verdict, ambient_p=101325.0, supply_p=6e5,
                                ambient_T=293.15)
    assert list(figures) == ["tracking.png", "chamber.png", "storage.png", "exergy_balance.png"]
    paths = [report.save_figure(fig, tmp_path / name) for name, fig in figures.items()]
    assert all(p.stat().st_size > 10_000 for p in paths)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(figures)  # no temporaries


def test_plot_comparison(tmp_path):
    runs = [(name, *judged(violating=bad)) for name, bad in (("good", False), ("bad", True))]
    fig = plots.plot_comparison(runs)
    double = "p2" in runs[0][1].columns  # make_traj has every column: the rod side too
    assert len(fig.axes) == (6 if double else 5) and all(ax.has_data() for ax in fig.axes)
    assert fig.axes[0].get_legend() is not None and fig.axes[-1].get_legend() is not None
    assert report.save_figure(fig, tmp_path / "comparison.png").stat().st_size > 10_000


def test_plots_do_not_leak_figures_or_style():
    import matplotlib
    before = dict(matplotlib.rcParams)
    traj, verdict = judged(n=50)
    plots.run_figures(traj, verdict)
    after = dict(matplotlib.rcParams)
    assert {k for k in before if before[k] != after[k]} == set()
    import sys
    if "matplotlib.pyplot" in sys.modules:
        assert sys.modules["matplotlib.pyplot"].get_fignums() == []


def test_tiny_run_still_plots(tmp_path):
    traj, verdict = judged(n=2)
    report.write_run(tmp_path / "tiny", traj, verdict, SCENARIO_YAML)
    assert (tmp_path / "tiny" / "storage.png").is_file()
    assert not math.isnan(strict_json(tmp_path / "tiny" / "report.json")["c2"])
