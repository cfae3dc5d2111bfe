"""The Python API (``import amplifier``) against the command line it mirrors.

- ``amplifier.load`` raises one ``ScenarioError`` whose lines are what ``hpa`` prints;
- ``simulate`` + ``judge`` give the numbers of ``hpa run``'s ``report.json`` and the
  columns of its ``timeseries.csv`` exactly, with a unit for every column;
- ``compare`` gives ``hpa compare``'s rows; ``comparison.md`` defines every column;
- importing the package is light and never changes matplotlib's backend;
- the README's Python example runs as written.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import amplifier
from amplifier import cli

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"
WALL = SCENARIOS / "wall-contact.yaml"
SHORT = {"simulation.duration": 0.3}
"""Long enough for force_scaling to violate on wall-contact (from t = 0.107 s)."""


def _set_lines(overrides: dict) -> list[str]:
    return [a for k, v in overrides.items() for a in ("--set", f"{k}={v}")]


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """``hpa run wall-contact --controller force_scaling`` (0.3 s): its report and CSV."""
    out = tmp_path_factory.mktemp("run") / "wc"
    code = cli.main(["run", str(WALL), "--controller", "force_scaling", "--out", str(out),
                     "--no-plots", *_set_lines(SHORT)])
    report = json.loads((out / "report.json").read_text())
    with open(out / "timeseries.csv", encoding="utf-8") as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1, ndmin=2)
    return code, report, header, data


@pytest.fixture(scope="module")
def api_run():
    s = amplifier.load(WALL, SHORT)
    traj = amplifier.simulate(s, controller="force_scaling")
    return s, traj, amplifier.judge(traj)


# ---------------------------------------------------------------- load


def _bad_scenario(tmp_path: Path) -> Path:
    """Two problems on two lines: a negative bore and an unknown section."""
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\n"
                    "human: {model: force, force: {type: constant, value: 1.0}}\n"
                    "controller: {type: closed}\n"
                    "actuator: {bore: -0.04}\n"
                    "not_a_section: 1\n")
    return path


def test_load_errors_raise_the_command_lines(tmp_path, capsys):
    path = _bad_scenario(tmp_path)
    assert cli.main(["validate", str(path)]) == 2
    printed = capsys.readouterr().err.strip().splitlines()
    assert len(printed) == 2 and all(line.startswith(f"{path}:") for line in printed)
    with pytest.raises(amplifier.ScenarioError) as info:
        amplifier.load(path)
    assert str(info.value).splitlines() == printed
    assert info.value.problems == printed


def test_override_mapping_equals_set_lines(tmp_path, capsys):
    overrides = {"actuator.heat_transfer.K": 2.5, "simulation.duration": 0.25}
    by_mapping = amplifier.load(WALL, overrides)
    by_lines = amplifier.load(WALL, [f"{k}={v}" for k, v in overrides.items()])
    assert by_mapping == by_lines
    assert by_mapping.actuator.heat_transfer.K == 2.5
    with pytest.raises(amplifier.ScenarioError) as info:
        amplifier.load(WALL, {"actuator.bore": -1.0})
    assert cli.main(["validate", str(WALL), "--set", "actuator.bore=-1.0"]) == 2
    api_lines = str(info.value).splitlines()
    assert "--set" not in str(info.value)  # the API's words: the override is `overrides`
    assert ([line.replace("(from overrides ", "(from --set ") for line in api_lines]
            == capsys.readouterr().err.strip().splitlines())


def test_unknown_controller_raises_scenario_error():
    s = amplifier.load(WALL, SHORT)
    with pytest.raises(amplifier.ScenarioError, match="unknown controller 'nope'"):
        amplifier.simulate(s, controller="nope")
    with pytest.raises(amplifier.ScenarioError, match="controller"):
        amplifier.simulate(s, controller={"type": "force_scaling", "rho": -1.0})


# ---------------------------------------------------------------- simulate, judge = hpa run


def test_simulate_and_judge_equal_hpa_run(cli_run, api_run):
    code, report, header, data = cli_run
    s, traj, verdict = api_run
    assert code == 1 and not verdict.passive  # force_scaling violates here
    assert verdict.c2 == report["c2"]
    assert verdict.min_margin == report["min_margin"]
    assert verdict.max_generation == report["max_generation"]
    assert verdict.min_supplied == report["min_supplied"]
    intervals = [{k: v[k] for k in ("t_start", "t_end", "worst")} for v in report["violations"]]
    assert verdict.violations == intervals and verdict.violations  # report.json adds the budget
    for name, sv in verdict.storages.items():
        assert sv.summary() == report["storages"][name]
    assert verdict.tracking == report["tracking"]
    assert verdict.air == report["air"]


def test_columns_are_the_csv_columns_and_every_one_has_a_unit(cli_run, api_run):
    _, report, header, data = cli_run
    _, traj, _ = api_run
    assert list(traj.columns) == header
    for i, name in enumerate(header):  # %.17g: the CSV holds the exact doubles
        np.testing.assert_array_equal(np.asarray(traj.columns[name], dtype=float), data[:, i],
                                      err_msg=name)
    assert list(report["units"]) == header
    assert all(isinstance(u, str) and u for u in report["units"].values()), report["units"]
    assert traj.units == report["units"]
    assert traj.units["p"] == "Pa" and traj.units["margin"] == "J" and traj.units["t"] == "s"


def test_judge_under_another_storage_and_tolerance(api_run):
    _, traj, verdict = api_run
    adiabatic = amplifier.judge(traj, storage="adiabatic")
    assert adiabatic.storage == "adiabatic"
    assert adiabatic.c2 == verdict.storages["adiabatic"].c2
    assert adiabatic.min_margin == verdict.storages["adiabatic"].min_margin
    lenient = amplifier.judge(traj, tolerance=1e9)
    assert lenient.passive and lenient.min_margin == verdict.min_margin
    with pytest.raises(ValueError, match="unknown storage function 'heat'"):
        amplifier.judge(traj, storage="heat")
    with pytest.raises(ValueError, match="tolerance"):
        amplifier.judge(traj, tolerance=-1.0)


def test_simulate_accepts_a_mapping_or_a_name(api_run):
    s, traj, _ = api_run
    config = next(c for c in [*s.controllers, s.controller] if c.type == "force_scaling")
    same = amplifier.simulate(s, controller=config.model_dump())
    np.testing.assert_array_equal(same.columns["margin"], traj.columns["margin"])
    closed = amplifier.simulate(s, controller="closed")
    assert closed.controller == "closed" and amplifier.judge(closed).passive


def test_run_writes_the_folder_and_returns_the_exit_code(tmp_path, api_run):
    s, traj, verdict = api_run
    result = amplifier.run(s, controller="force_scaling", out=tmp_path / "r", plots=False)
    assert result.exit_code == 1 and result.folder == tmp_path / "r"
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    assert report["min_margin"] == verdict.min_margin == result.verdict.min_margin
    assert list(result.trajectory.columns) == list(traj.columns)
    with pytest.raises(FileExistsError):
        amplifier.run(s, controller="force_scaling", out=tmp_path / "r", plots=False)


# ---------------------------------------------------------------- to_frame


def test_to_frame_with_pandas(api_run):
    pd = pytest.importorskip("pandas")
    _, traj, _ = api_run
    frame = traj.to_frame()
    assert isinstance(frame, pd.DataFrame)
    assert list(frame.columns) == list(traj.columns) and len(frame) == traj.n
    np.testing.assert_array_equal(frame["p"].to_numpy(), traj.columns["p"])
    assert frame.attrs["units"] == traj.units


def test_to_frame_without_pandas_says_what_to_install(api_run, monkeypatch):
    _, traj, _ = api_run
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas raises ImportError
    with pytest.raises(ImportError, match="pip install pandas"):
        traj.to_frame()


# ---------------------------------------------------------------- compare


def test_compare_equals_hpa_compare(tmp_path):
    s = amplifier.load(WALL, SHORT)
    names = ["force_scaling", "closed"]
    in_memory = amplifier.compare(s, names)
    assert [r["controller"] for r in in_memory.rows] == names and set(in_memory.runs) == set(names)
    out = tmp_path / "cmp"
    assert cli.main(["compare", str(WALL), "--controllers", ",".join(names), "--out", str(out),
                     "--jobs", "1", *_set_lines(SHORT)]) == 0
    written = json.loads((out / "comparison.json").read_text())["controllers"]
    for mine, theirs in zip(in_memory.rows, written):
        for key in ("controller", "passive", "min_margin", "first_violation",
                    "energy_extracted", "force_rms_error", "air_mass_used", "heat_destroyed"):
            assert mine[key] == theirs[key], key
    assert in_memory.rows[0]["energy_extracted"] == -in_memory.rows[0]["min_margin"] > 0
    assert in_memory.rows[1]["energy_extracted"] == 0.0

    with pytest.raises(FileExistsError, match="overwrite"):
        amplifier.compare(s, names, out=out)
    written_by_api = amplifier.compare(s, names, out=out, overwrite=True)
    assert written_by_api.folder == out and [r["min_margin"] for r in written_by_api.rows] == [
        r["min_margin"] for r in in_memory.rows]

    markdown = (out / "comparison.md").read_text()
    header = next(line for line in markdown.splitlines() if line.startswith("| controller"))
    columns = [c.strip() for c in header.strip("|").split("|")]
    defined = " ".join(line for line in markdown.splitlines() if line.startswith("- **"))
    for column in columns:
        assert column in defined, f"comparison.md does not define the column {column!r}"
    assert "0 when passive" in defined


# ---------------------------------------------------------------- import side effects


def _python(code: str, **env) -> subprocess.CompletedProcess:
    full = {**os.environ, **env}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=full, cwd=ROOT, timeout=120)


def test_import_is_light_and_keeps_the_backend():
    code = """
import sys, matplotlib
before = matplotlib.get_backend()
import amplifier
heavy = sorted(m for m in ("numba", "matplotlib.pyplot", "pydantic") if m in sys.modules)
import amplifier.plots, amplifier.report
from amplifier.plots import plot_margin
after = matplotlib.get_backend()
print(before, after, "pyplot" if "matplotlib.pyplot" in sys.modules else "-", heavy)
"""
    done = _python(code, MPLBACKEND="svg")
    assert done.returncode == 0, done.stderr
    before, after, pyplot, heavy = done.stdout.split(maxsplit=3)
    assert before == after == "svg"
    assert pyplot == "-"          # the plots never go through pyplot
    assert heavy.strip() == "[]"  # import amplifier loads neither numba, matplotlib nor pydantic


def test_drawing_keeps_a_chosen_pyplot_backend():
    code = """
import matplotlib.pyplot as plt
import amplifier
from amplifier import plots
s = amplifier.load("scenarios/free-motion.yaml", {"simulation.duration": 0.05})
traj = amplifier.simulate(s)
fig, ax = plt.subplots()
assert plots.plot_margin(traj, ax=ax) is fig
plots.run_figures(traj)
print(plt.get_backend(), plt.get_fignums())
"""
    done = _python(code, MPLBACKEND="svg")
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["svg", "[1]"]  # ours are not pyplot figures


def test_api_names_are_functions_with_signatures():
    """``amplifier.simulate`` and ``amplifier.compare`` are plain functions (their modules are
    ``amplifier.simulation`` and ``amplifier.comparison``), with real signatures and docs."""
    import inspect
    import types

    import amplifier.comparison
    import amplifier.simulation

    for name in ("load", "simulate", "judge", "run", "compare", "sweep", "worst",
                 "plant_model"):
        fn = getattr(amplifier, name)
        assert isinstance(fn, types.FunctionType), name
        assert "scenario" in inspect.signature(fn).parameters or name in ("judge", "load")
        assert fn.__doc__ and "Parameters" in fn.__doc__
    assert amplifier.simulation.simulate.__module__ == "amplifier.simulation"
    assert amplifier.comparison.comparison_row.__module__ == "amplifier.comparison"
    assert set(amplifier.__all__) >= {"load", "simulate", "judge", "run", "compare"}
    for name in amplifier.__all__:
        assert getattr(amplifier, name) is not None
    with pytest.raises(AttributeError):
        amplifier.no_such_thing  # noqa: B018


# ---------------------------------------------------------------- the README's example


def readme_python_block() -> str:
    """The ``python`` block of the README's "Python API" section."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("\n## Python API\n")
    end = text.find("\n## ", start + 1)
    section = text[start:end if end > 0 else None]
    blocks = re.findall(r"^```python[ \t]*\n(.*?)^```[ \t]*$", section, flags=re.M | re.S)
    assert len(blocks) == 1, "the Python API section has one python block"
    return blocks[0]


def test_readme_python_example_runs(tmp_path):
    pytest.importorskip("pandas")
    code = readme_python_block()
    assert 'amplifier.load("wall-contact"' in code
    try:
        amplifier.load("wall-contact")
    except amplifier.ScenarioError:  # a tree without bundled names: the same file by path
        code = code.replace('amplifier.load("wall-contact"', f'amplifier.load({str(WALL)!r}')
    (tmp_path / "example.py").write_text(code, encoding="utf-8")
    done = subprocess.run([sys.executable, "example.py"], capture_output=True, text=True,
                          cwd=tmp_path, env={**os.environ, "MPLBACKEND": "Agg"}, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "force_scaling: passive False" in done.stdout
    assert "passive_force_scaling: passive True" in done.stdout
    assert (tmp_path / "wall-contact.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "runs" / "api-example" / "report.json").read_text())["units"]


# ---------------------------------------------------------------- objects: t, plot, repr, to_dict


def test_reprs_are_one_short_line(api_run):
    """``repr`` of the API's objects names what they are in one short line (no arrays)."""
    s, traj, verdict = api_run
    result = amplifier.run(s, controller="closed", plots=False)
    for obj in (traj, verdict, verdict.main, *verdict.storages.values()):
        text = repr(obj)
        assert "\n" not in text and len(text) < 200, text
    assert "wall-contact" in repr(traj) and f"samples={traj.n}" in repr(traj)
    assert "status='ok'" in repr(traj) and "duration=0.3 s" in repr(traj)
    assert len(repr(result)) < 400


def test_trajectory_t_is_the_time_column(api_run):
    _, traj, _ = api_run
    assert traj.t is traj.columns["t"] and traj.units["t"] == "s"
    assert traj.t[0] == 0.0 and np.all(np.diff(traj.t) > 0)


def test_verdict_to_dict_is_report_json_and_round_trips(cli_run, api_run):
    """``Verdict.to_dict()`` is the verdict part of ``report.json``, and JSON as it is."""
    _, report, _, _ = cli_run
    _, _, verdict = api_run
    d = verdict.to_dict()
    assert json.loads(json.dumps(d, allow_nan=False)) == d
    # report.json's violations add their energy budget (amplifier.budget) to the interval
    interval = [{k: v[k] for k in ("t_start", "t_end", "worst")} for v in report["violations"]]
    assert {k: (interval if k == "violations" else report[k]) for k in d} == d
    assert list(d) == [k for k in report if k in d]  # in report.json's order


@pytest.mark.parametrize("what", ["tracking", "chamber", "storage", "exergy_balance"])
def test_trajectory_plot_draws_each_run_figure(api_run, what):
    _, traj, verdict = api_run
    fig = traj.plot(what, verdict=verdict)
    assert len(fig.axes) >= 2 and all(ax.has_data() for ax in fig.axes)


def test_trajectory_plot_refuses_an_unknown_figure(api_run):
    with pytest.raises(ValueError, match="what"):
        api_run[1].plot("nope")


def test_comparison_plot_takes_the_comparison(tmp_path):
    """``Comparison.plot()`` and ``plots.plot_comparison(comparison)`` draw the overlay, in
    memory and from a written comparison (its ``.runs`` hold the controllers that ran)."""
    from amplifier import plots

    s = amplifier.load(WALL, SHORT)  # force_scaling violates from t = 0.107 s
    for out in (None, tmp_path / "cmp"):
        c = amplifier.compare(s, ["force_scaling", "closed"], out=out)
        assert list(c.runs) == ["force_scaling", "closed"]
        assert "\n" not in repr(c) and "force_scaling: NOT passive" in repr(c)
        for fig in (c.plot(), plots.plot_comparison(c)):
            assert len(fig.axes) >= 3 and all(ax.has_data() for ax in fig.axes)
    with pytest.raises(TypeError, match="runs"):
        plots.plot_comparison(42)


# ---------------------------------------------------------------- sweep and worst


def test_sweep_returns_results_csv_in_memory_and_with_a_folder(tmp_path):
    """``amplifier.sweep`` gives the rows of ``hpa sweep``'s ``results.csv``, the same in
    memory (nothing left on disk) as with ``out``, in variant order."""
    from amplifier import sweeps

    s = amplifier.load(WALL, {"simulation.duration": 0.05})
    vary = {"load.mass": "1:3:lin:2", "human.damping": [20.0, 50.0]}
    mine = amplifier.sweep(s, vary, controllers=["closed", "force_scaling"])
    assert mine.folder is None and "\n" not in repr(mine)
    written = amplifier.sweep(s, vary, controllers=["closed", "force_scaling"],
                              out=tmp_path / "sw")
    head, rows = sweeps.read_results(tmp_path / "sw" / "results.csv")
    assert mine.columns == written.columns == head
    assert mine.rows == written.rows == rows
    assert [(r["variant"], r["controller"]) for r in rows] == [
        (i, c) for i in range(4) for c in ("closed", "force_scaling")]
    assert (tmp_path / "sw" / "sweep.md").exists()
    pytest.importorskip("pandas")
    frame = mine.to_frame()
    assert list(frame.columns) == head and len(frame) == 8


def test_sweep_refuses_bad_input_with_the_command_lines():
    with pytest.raises(amplifier.ScenarioError, match="load.nope"):
        amplifier.sweep(WALL, {"load.nope": "1:2:lin:2"})
    with pytest.raises(amplifier.ScenarioError, match="needs a count"):
        amplifier.sweep(WALL, ["load.mass=1:2"])
    with pytest.raises(amplifier.ScenarioError, match="samples"):
        amplifier.sweep(WALL, ["load.mass=1:2"], samples=0)


def test_worst_returns_worst_json_and_the_worst_scenario(tmp_path):
    """``amplifier.worst`` gives ``worst.json``'s document and ``worst.yaml``'s scenario,
    in memory as with ``out``; the scenario replays the worst margin."""
    s = amplifier.load(WALL, {"simulation.duration": 0.05})
    kw = dict(budget=4, method="direct")
    mine = amplifier.worst(s, {"load.mass": "1:3"}, **kw)
    written = amplifier.worst(s, {"load.mass": "1:3"}, out=tmp_path / "w", **kw)
    doc = json.loads((tmp_path / "w" / "worst.json").read_text())
    assert {k: v for k, v in written.doc.items() if k != "wall_time"} == {
        k: v for k, v in doc.items() if k != "wall_time"}
    assert mine.history == written.history == doc["history"] and len(doc["history"]) == 4
    assert "\n" not in repr(mine) and mine.folder is None
    again = amplifier.run(mine.scenario, plots=False)
    assert again.verdict.min_margin == mine.worst["replay_min_margin"]


def test_plant_model_gives_to_nlsys_its_model():
    from amplifier import plant

    sysm = plant.to_nlsys(amplifier.plant_model(WALL))
    assert sysm.input_labels == ["u", "Fh", "Fe"]
    assert sysm.output_labels == ["x", "v", "p", "T", "Fa"]
