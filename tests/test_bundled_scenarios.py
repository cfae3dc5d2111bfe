"""Every bundled scenario validates, runs, keeps the physical invariants and closes its books.

The paper scenario also has to reproduce the shape of the paper's Figures 6 and 7: the
chamber temperature swings around ambient, and the exergy storage stays above the
adiabatic storage, both positive, throughout.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from amplifier import passivity, runner, scenario
from amplifier.simulation import simulate
from amplifier.trajectory import COLUMNS

SCENARIOS = sorted((Path(__file__).resolve().parent.parent / "scenarios").glob("*.yaml"))


def test_there_are_bundled_scenarios():
    names = {p.stem for p in SCENARIOS}
    assert {"paper-sinusoid", "free-motion", "wall-contact", "hot-supply", "gas-spring"} <= names


@pytest.fixture(scope="module")
def runs():
    """Each bundled scenario simulated once with its own controller and judged."""
    out = {}
    for path in SCENARIOS:
        s = scenario.load(path)
        traj = simulate(s)
        out[path.stem] = (s, traj, passivity.judge(traj, s.monitor.storage, s.monitor.tolerance))
    return out


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_bundled_scenario_runs_and_keeps_the_invariants(path, runs):
    s, traj, verdict = runs[path.stem]
    assert s.name == path.stem
    assert traj.status == "ok", traj.reason
    for name in ("p", "m", "T"):
        assert np.all(np.isfinite(traj[name])) and np.all(traj[name] > 0), name
    scale = max(1.0, float(np.max(np.abs(traj["W_ex"]))))
    assert np.all(traj["W_ex"] >= -1e-12 * scale)
    assert np.all(traj["W_ex"] >= traj["W_adb"] - 1e-12 * scale)
    assert verdict.energy_balance["exergy_residual"] < 1e-6
    # heat only destroys exergy (docs/physics.md §8)
    assert np.all(np.diff(traj["heat"]) <= 1e-15 * scale)
    # the chamber obeys the ideal gas law (docs/physics.md §2)
    A1 = s.actuator.A1
    pv = traj["p"] * A1 * (s.actuator.dead_length + traj["x"])
    np.testing.assert_allclose(pv, traj["m"] * s.gas.R * traj["T"], rtol=1e-12)


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_bundled_scenario_dump_round_trips(path):
    s = scenario.load(path)
    assert scenario.loads(scenario.dump(s), base_dir=path.parent) == s


def test_paper_scenario_reproduces_figures_6_and_7(runs):
    s, traj, verdict = runs["paper-sinusoid"]
    T0 = s.ambient.T
    later = traj["t"] > 1.0
    # Figure 6: the temperature swings around ambient
    assert traj["T"][later].min() < T0 < traj["T"][later].max()
    # Figure 7: exergy above adiabatic storage, both positive, throughout
    assert np.all(traj["W_adb"] > 0)
    assert np.all(traj["W_ex"] > traj["W_adb"])
    assert verdict.passive
    assert verdict.energy_balance["heat_destroyed"] > 0


def test_run_twice_gives_identical_numbers(tmp_path):
    s = scenario.load(SCENARIOS[0].parent / "paper-sinusoid.yaml", ["simulation.duration=1.0"])
    a = runner.run(s, tmp_path / "a", plots=False)
    b = runner.run(s, tmp_path / "b", plots=False)
    assert (tmp_path / "a" / "timeseries.csv").read_bytes() == (tmp_path / "b" / "timeseries.csv").read_bytes()
    ja = json.loads((tmp_path / "a" / "report.json").read_text())
    jb = json.loads((tmp_path / "b" / "report.json").read_text())
    for key in ("c2", "min_margin", "min_supplied", "max_generation", "energy_balance", "storages"):
        assert ja[key] == jb[key], key
    assert a.exit_code == b.exit_code == runner.EXIT_PASSIVE


def test_run_folder_has_the_contract_columns(tmp_path):
    s = scenario.load(SCENARIOS[0].parent / "gas-spring.yaml", ["simulation.duration=0.5"])
    runner.run(s, tmp_path / "run", plots=False)
    header = (tmp_path / "run" / "timeseries.csv").read_text().splitlines()[0].split(",")
    contract = ("t x v p T m u mdot_in mdot_out Q Fh Fe Fa Fa_ref s supplied W_ex W_adb "
                "W_iso S margin").split()
    assert set(contract) <= set(header)
    assert set(header) <= set(COLUMNS)
    replay = scenario.load(tmp_path / "run" / "scenario.yaml")
    assert replay == s
