"""The declared operating envelope (amplifier/envelope.py).

- every bound flags exactly the scenario field it reads, once its value passes the bound
  (hypothesis over each bound and values on both sides), and names field, value and bound;
- a declared bound is a controller key: raising it brings a run back inside, an invalid one
  is one scenario error naming the field;
- a wrapper reads its inner controller's envelope; a controller without one has none;
- the run's report.json, report.md and summary line, hpa compare's rows, table and printout,
  and a sweep's results.csv all say whether the run stayed inside.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from hypothesis import given, settings, strategies as st

import amplifier
from amplifier import envelope

PFS = ["controller.type=passive_force_scaling"]
BASE = "push-pull"
"""A bundled double-acting scenario; with passive_force_scaling (rho 4, 1 kHz, ideal
sensors, no spool lag, no carried mass) inside the default envelope."""

FIELDS = {"rho_max": "controller.rho", "control_rate_min": "simulation.control_rate",
          "spool_lag_max": "valve.time_constant",
          "carried_mass_max": None, "sensor_delay_max": "sensors.delay",
          "velocity_noise_max": "sensors.noise.v", "force_noise_max": "sensors.noise.Fh",
          "pressure_noise_max": "sensors.noise.p", "position_noise_max": "sensors.noise.x",
          "temperature_noise_max": "sensors.noise.T"}
"""The override that sets the scenario value each bound reads (carried mass: an environment
mass model, below)."""


def _scenario(key: str, value: float, bound: float | None = None):
    over = list(PFS)
    if key == "carried_mass_max":
        over += ["environment.model=mass", f"environment.mass={value}",
                 "environment.gravity=0"]
    else:
        over.append(f"{FIELDS[key]}={value}")
    if bound is not None:
        over.append(f"controller.envelope.{key}={bound}")
    return amplifier.load(BASE, over)


def test_the_bundled_scenario_is_inside_and_declares_the_defaults():
    env = envelope.check(amplifier.load(BASE, PFS))
    assert env["inside"] and env["outside"] == []
    assert env["declared"] == envelope.Envelope().model_dump()
    assert set(env["declared"]) == {b.key for b in envelope.BOUNDS} == set(FIELDS)


@settings(max_examples=40, deadline=None)
@given(key=st.sampled_from(sorted(FIELDS)), bound=st.floats(0.5, 2.0),
       ratio=st.floats(0.25, 4.0).filter(lambda r: abs(r - 1.0) > 1e-6))
def test_each_bound_flags_its_own_field_on_the_far_side(key, bound, ratio):
    """One value on either side of one bound (the others left at values inside): flagged
    exactly when it passes the bound, by one line naming the field and the bound."""
    b = next(b for b in envelope.BOUNDS if b.key == key)
    scale = {"control_rate_min": 500.0, "rho_max": 5.0, "carried_mass_max": 10.0}.get(key, 1e-3)
    limit, value = bound * scale, bound * scale * ratio
    if key == "control_rate_min":
        value = max(value, 1.0)
    env = envelope.check(_scenario(key, value, limit))
    beyond = value > limit if b.upper else value < limit
    assert env["inside"] is (not beyond)
    assert len(env["outside"]) == (1 if beyond else 0)
    if beyond:
        line = env["outside"][0]
        assert key in line and b.field.split(".")[-1].split("/")[0] in line


def test_a_continuous_controller_counts_as_sampled_fast():
    s = amplifier.load("gas-spring", PFS + ["simulation.control_rate=null"])
    assert envelope.check(s)["inside"]


def test_an_invalid_bound_is_one_error_naming_the_field():
    with pytest.raises(amplifier.ScenarioError) as err:
        amplifier.load(BASE, PFS + ["controller.envelope.spool_lag_max=-1"])
    assert len(err.value.problems) == 1
    assert "controller.envelope.spool_lag_max" in err.value.problems[0]
    with pytest.raises(amplifier.ScenarioError, match="controller.envelope.nope"):
        amplifier.load(BASE, PFS + ["controller.envelope.nope=1"])


def test_a_wrapper_reads_its_inner_envelope_and_others_declare_none():
    def wrapped(inner: str):
        return f"controller={{type: energy_tank, inner: {{type: {inner}, rho: 4.0}}}}"

    s = amplifier.load(BASE, [wrapped("passive_force_scaling"), "sensors.delay=0.006"])
    env = envelope.check(s)
    assert not env["inside"] and env["outside"] == [
        "sensors.delay = 0.006 s is above the declared sensor_delay_max 0.004 s"]
    assert envelope.check(amplifier.load(BASE)) is None  # force_scaling declares none
    assert envelope.check(amplifier.load(BASE, [wrapped("force_scaling")])) is None


def test_the_run_folder_says_it(tmp_path):
    s = amplifier.load(BASE, PFS + ["simulation.duration=0.2", "sensors.noise.v=0.004"])
    res = amplifier.run(s, out=tmp_path / "run", plots=False)
    data = json.loads((tmp_path / "run" / "report.json").read_text())
    assert data["envelope"] == res.trajectory.envelope
    assert data["envelope"]["inside"] is False
    assert data["envelope"]["outside"] == [
        "sensors.noise.v = 0.004 m/s is above the declared velocity_noise_max 0.002 m/s"]
    md = (tmp_path / "run" / "report.md").read_text()
    assert "**Outside the controller's declared envelope:** sensors.noise.v" in md
    assert "| declared envelope | OUTSIDE" in md
    inside = amplifier.run(amplifier.load(BASE, PFS + ["simulation.duration=0.2"]),
                           out=tmp_path / "in", plots=False)
    assert inside.trajectory.envelope["inside"]
    md = (tmp_path / "in" / "report.md").read_text()
    assert "| declared envelope | inside the controller's declared envelope |" in md
    assert "Outside the controller" not in md
    plain = amplifier.run(amplifier.load(BASE, ["simulation.duration=0.2"]),
                          out=tmp_path / "fs", plots=False)
    assert json.loads((tmp_path / "fs" / "report.json").read_text())["envelope"] is None
    assert "| declared envelope | none declared by the controller |" in (
        tmp_path / "fs" / "report.md").read_text()


def test_compare_flags_a_run_outside(tmp_path):
    out = tmp_path / "cmp"
    proc = subprocess.run(
        [sys.executable, "-m", "amplifier", "compare", BASE, "--controllers",
         "force_scaling,passive_force_scaling", "--set", "simulation.duration=0.2",
         "--set", "valve.time_constant=0.02", "--out", str(out), "--jobs", "1",
         "--no-progress"], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    line = next(ln for ln in proc.stdout.splitlines() if "passive_force_scaling:" in ln)
    assert line.endswith("(OUTSIDE its declared envelope)")
    assert "OUTSIDE" not in next(ln for ln in proc.stdout.splitlines()
                                 if ln.strip().startswith("force_scaling:"))
    rows = {r["controller"]: r for r in
            json.loads((out / "comparison.json").read_text())["controllers"]}
    assert rows["force_scaling"]["inside_envelope"] is None
    assert rows["passive_force_scaling"]["inside_envelope"] is False
    md = (out / "comparison.md").read_text()
    assert ("- `passive_force_scaling`: **OUTSIDE**: valve.time_constant = 0.02 s is above "
            "the declared spool_lag_max 0.01 s") in md


def test_a_sweep_has_it_per_variant():
    table = amplifier.sweep(BASE, {"sensors.noise.v": [0.001, 0.003]},
                            controllers=["passive_force_scaling", "force_scaling"],
                            duration=0.1)
    assert "inside_envelope" in table.columns
    got = {(r["sensors.noise.v"], r["controller"]): r["inside_envelope"] for r in table.rows}
    assert got == {(0.001, "passive_force_scaling"): True,
                   (0.003, "passive_force_scaling"): False,
                   (0.001, "force_scaling"): None, (0.003, "force_scaling"): None}
