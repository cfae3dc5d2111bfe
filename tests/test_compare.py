"""Tests of ``hpa compare`` (amplifier.comparison) with the project's controllers.

The comparison runs each controller in its own process: configs (wrappers included) must
pickle, every row must carry the contract's keys, a wrapper's row names what it wraps, and
the verdicts must be the ones a single run gives.
"""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from amplifier import comparison, passivity, scenario as sc
from amplifier.simulation import simulate

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
ROW_KEYS = {"controller", "status", "passive", "storages", "min_margin", "first_violation",
            "energy_extracted", "force_rms_error", "position_rms_error", "air_mass_used",
            "heat_destroyed", "dominant_drain", "dominant_drain_J", "worst_violation_cause"}


@pytest.fixture(scope="module")
def lets_go(tmp_path_factory):
    """human-lets-go (0.6 s) compared over its five controllers, two worker processes."""
    s = sc.load(SCENARIOS / "human-lets-go.yaml", ["simulation.duration=0.6"])
    out = tmp_path_factory.mktemp("cmp")
    rows, folder = comparison.compare(s, sc.controller_configs(s), out, jobs=2)
    return s, rows, folder


def test_every_config_pickles():
    for path in sorted(SCENARIOS.glob("*.yaml")):
        s = sc.load(path)
        for cfg in sc.controller_configs(s):
            assert pickle.loads(pickle.dumps(cfg)) == cfg
        assert pickle.loads(pickle.dumps(s)) == s


def test_compare_rows_follow_the_contract(lets_go):
    s, rows, folder = lets_go
    assert [r["controller"] for r in rows] == [c.type for c in s.controllers]
    for r in rows:
        assert ROW_KEYS <= set(r) and r["status"] == "ok"
        assert (folder / r["controller"] / "report.json").is_file()
    data = json.loads((folder / "comparison.json").read_text())
    assert data["scenario"] == "human-lets-go" and len(data["controllers"]) == len(rows)
    by = {r["controller"]: r for r in data["controllers"]}
    assert by["passivity_observer"]["inner"] == "force_scaling"
    assert by["energy_tank"]["diagnostics"]["tank_filled"] > 0.0
    assert by["passive_force_scaling"]["passive"] is True
    assert by["force_scaling"]["passive"] is False and by["force_scaling"]["first_violation"]
    for r in data["controllers"]:  # the worst violation's dominant drain, none when passive
        assert (r["dominant_drain"] is None) == r["passive"]
        assert (r["dominant_drain_J"] or 0.0) >= 0.0
    fs = by["force_scaling"]
    assert fs["dominant_drain"] in ("human_scaled", "human", "environment")
    assert fs["worst_violation_cause"] in (folder / "comparison.md").read_text()
    table = (folder / "comparison.md").read_text()
    assert "| energy_tank (force_scaling) | ok |" in table
    assert "| passive_force_scaling | ok | yes |" in table


def test_compare_verdicts_equal_single_runs(lets_go):
    s, rows, _ = lets_go
    for r, cfg in zip(rows, s.controllers):
        v = passivity.judge(simulate(sc.with_controller(s, cfg)))
        assert r["passive"] == v.passive
        assert r["min_margin"] == pytest.approx(v.main.min_margin, abs=1e-12)


def test_cli_compare_by_name_uses_the_scenario_entries(tmp_path):
    scen = tmp_path / "short.yaml"
    text = (SCENARIOS / "human-lets-go.yaml").read_text().replace("duration: 3.0", "duration: 0.3")
    scen.write_text(text)
    out = tmp_path / "cmp"
    res = subprocess.run([sys.executable, "-m", "amplifier", "compare", str(scen), "--controllers",
                          "passive_force_scaling,energy_tank", "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    rows = json.loads((out / "comparison.json").read_text())["controllers"]
    assert [r["controller"] for r in rows] == ["passive_force_scaling", "energy_tank"]
    assert rows[1]["inner"] == "force_scaling"  # the scenario's entry, not a default
