"""``actuator.initial.p: equilibrium`` and ``human.motion.offset: equilibrium``: the start at
the closed loop's static equilibrium (amplifier.equilibrium, docs/reference.md).

Through the real command line: the keys resolve after ``--set`` and with the controller that
runs, the run folder stores the keys and replays bit for bit; bad combinations exit 2 with
one line naming the field and write nothing. A property: the resolved start is at rest in
force balance (the plant's acceleration at ``t = 0`` is the human damping's push on the
motion's starting velocity only). The keys give the campaign's own start numbers.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amplifier import assemble, cli, equilibrium, plant, profiles, scenario
from campaign_boxes import load_campaign

ROOT = Path(__file__).resolve().parents[1]
LIFTING = ROOT / "benchmarks" / "boxes" / "lifting.yaml"
KEYS = ["actuator.initial.p=equilibrium", "human.motion.offset=equilibrium"]
SHORT = ["simulation.duration=0.02"]


def first_row(folder: Path) -> dict[str, float]:
    with open(folder / "timeseries.csv", newline="") as f:
        row = next(csv.DictReader(f))
    return {k: float(v) for k, v in row.items()}


def run(args: list[str]) -> int:
    return cli.main(["run", *args])


def test_keys_follow_the_overrides_and_the_controller_through_hpa_run(tmp_path):
    """Two loads and two ratios: the start's pressure and the handle's set point follow
    (Fa = P A1 - Patm Ap = rho/(rho+1) m g, K (x_d(0) - x0) = m g/(rho+1))."""
    starts = {}
    for mass, rho in ((1.0, 10.0), (7.5, 10.0), (7.5, 3.0)):
        out = tmp_path / f"m{mass}-r{rho}"
        sets = [*KEYS, *SHORT, f"environment.0.mass={mass}", f"controller.rho={rho}"]
        assert run([str(LIFTING), "--controller", "passive_force_scaling", "--out", str(out),
                    *sum((["--set", x] for x in sets), [])]) == 0
        row = first_row(out)
        s = scenario.load(LIFTING, sets)
        A1, patm = s.actuator.A1, s.ambient.p
        weight = mass * 9.81
        assert row["Fa"] == pytest.approx(rho / (rho + 1.0) * weight, rel=1e-9)
        assert row["p"] == pytest.approx(patm + rho / (rho + 1.0) * weight / A1, rel=1e-12)
        arm = s.human.stiffness
        assert arm * (row["x_ref"] - row["x"]) == pytest.approx(weight / (rho + 1.0), rel=1e-9)
        starts[(mass, rho)] = row["p"]
        stored = (out / "scenario.yaml").read_text()
        assert "p: equilibrium" in stored and "offset: equilibrium" in stored
    assert starts[(1.0, 10.0)] < starts[(7.5, 3.0)] < starts[(7.5, 10.0)]


def test_a_stored_run_with_the_keys_replays_bit_for_bit(tmp_path):
    """The run folder keeps the keys; running its scenario.yaml gives the same rows."""
    a, b = tmp_path / "a", tmp_path / "b"
    sets = [*KEYS, "simulation.duration=0.05", "environment.0.mass=2.5",
            "human.stiffness=1500"]
    assert run([str(LIFTING), "--controller", "passive_force_scaling", "--out", str(a),
                *sum((["--set", x] for x in sets), [])]) == 0
    assert run([str(a / "scenario.yaml"), "--out", str(b)]) == 0
    assert (a / "timeseries.csv").read_bytes() == (b / "timeseries.csv").read_bytes()


def test_compare_resolves_each_controller_at_its_own_rho():
    """A scenario with two ratios in ``controllers:``: each run starts at its own balance."""
    s = scenario.load(LIFTING, KEYS)
    ps = []
    for rho in (2.0, 12.0):
        r = equilibrium.resolve(scenario.with_controller(s, {"type": "energy_tank", "inner": {
            "type": "force_scaling", "rho": rho}}))
        ps.append(r.actuator.initial.p)
        assert isinstance(r.actuator.initial.p, float) and isinstance(r.human.motion.offset,
                                                                        float)
    assert ps[0] < ps[1]


BAD = [
    ("open loop has no rho", ["controller={type: open_loop, command: {type: constant, value: 0}}"],
     "actuator.initial.p: 'equilibrium' needs a controller with a force-scaling ratio rho"),
    ("a listed controller without rho",
     ["controllers=[{type: force_scaling}, {type: closed}]"],
     "actuator.initial.p: 'equilibrium' needs a controller with a force-scaling ratio rho "
     "(the share rho/(rho+1) of the load), but controllers.1 is 'closed'"),
    ("an arm without stiffness", ["human.stiffness=0"],
     "human.motion.offset: 'equilibrium' needs human.stiffness > 0 N/m"),
    ("above the supply", ["environment.0.mass=500"], "above supply.p (600000 Pa)"),
    ("a pressure <= 0", ["environment.0.gravity=-200"], "must be > 0 Pa"),
    ("the key in a force profile",
     ["human={model: force, force: {type: sine, amplitude: 1, frequency: 1, offset: equilibrium}}"],
     "human.force.offset: 'equilibrium' applies to human.motion.offset"),
    ("not a number nor the key", ["actuator.initial.p=equilibrum"],
     "actuator.initial.p: expected a number or 'equilibrium', got 'equilibrum'"),
]


@pytest.mark.parametrize("case, sets, expected", BAD, ids=[b[0] for b in BAD])
def test_bad_combinations_exit_2_with_one_line_naming_the_field(case, sets, expected, tmp_path,
                                                                capsys):
    out = tmp_path / "out"
    args = [str(LIFTING), "--out", str(out)]
    for x in [*KEYS, *sets]:
        args += ["--set", x]
    assert run(args) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if expected in line]
    assert len(lines) == 1 and lines[0].startswith(str(LIFTING)), err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_a_number_keeps_its_bounds():
    from amplifier import fields

    for bad in ("-1", "0"):
        with pytest.raises(scenario.ScenarioError,
                           match=rf"actuator.initial.p: must be > 0 Pa, got {bad} "):
            scenario.load(LIFTING, [f"actuator.initial.p={bad}"])
    assert scenario.load(LIFTING, ["actuator.initial.p=1e5"]).actuator.initial.p == 1e5
    assert fields.field_facts(scenario.load(LIFTING), "actuator.initial.p").lower == 0.0
    with pytest.raises(scenario.ScenarioError, match=r"expected a number or 'equilibrium', got true"):
        scenario.load(LIFTING, ["human.motion.offset=true"])


@settings(max_examples=40)
@given(mass=st.floats(0.1, 30.0), gravity=st.floats(0.0, 12.0), arm=st.floats(200.0, 8000.0),
       damping=st.floats(0.0, 100.0), rho=st.floats(0.0, 20.0), x0=st.floats(0.02, 0.18),
       spring=st.floats(0.0, 3000.0), rest=st.floats(0.0, 0.2), phase=st.floats(-3.1, 3.1),
       double=st.booleans())
def test_the_resolved_start_is_at_rest_in_force_balance(mass, gravity, arm, damping, rho, x0,
                                                        spring, rest, phase, double):
    """``Mtot dv/dt`` at ``t = 0`` equals ``B dx_d/dt(0)``, the motion's starting velocity
    against the arm's damping (0 without damping): every static force cancels."""
    sets = [*KEYS, f"environment=[{{model: mass, mass: {mass!r}, gravity: {gravity!r}}}, "
            f"{{model: spring, stiffness: {spring!r}, damping: 5.0, rest: {rest!r}}}]",
            f"human.stiffness={arm!r}", f"human.damping={damping!r}",
            f"human.motion.phase={phase!r}", f"controller.rho={rho!r}",
            f"actuator.initial.x={x0!r}"]
    if double:
        sets.insert(0, "actuator.type=double_acting")
    try:
        s = scenario.load(LIFTING, sets)
    except scenario.ScenarioError as exc:  # only a start the valve cannot reach is refused
        assert all("'equilibrium' gives p =" in p for p in exc.problems), exc.problems
        return
    model = assemble.plant_model(s, rho=rho)
    y = assemble.initial_state(s, model)
    dy, out = np.empty(plant.N_STATES), np.empty(plant.N_OUTPUTS)
    plant.evaluate(0.0, y, plant.inputs(0.0), model.params, model.human_profile, model.environment, dy, out)
    vd0 = profiles.evaluate(model.human_profile, 0.0)[1]
    total = s.load.mass + mass
    scale = mass * gravity + spring * abs(x0 - rest) + s.ambient.p * s.actuator.A1
    assert total * dy[plant.V] == pytest.approx(damping * vd0, abs=1e-9 * scale)
    assert dy[plant.X] == 0.0


@pytest.mark.parametrize("box", ["contact_lag", "contact_stiff", "lifting"])
def test_the_keys_give_the_campaign_start(box):
    """The box base scenarios carry the keys; resolved for a drawn variant they equal the
    start numbers ``benchmarks/campaign.py`` sets (the same floats)."""
    camp = load_campaign()
    text = camp.base_text(box)
    base = scenario.loads(text, source=box, base_dir=camp.BOXES_DIR)
    assert base.actuator.initial.p == "equilibrium" and base.human.motion.offset == "equilibrium"
    for i in range(12):
        p = camp.draw(box, 0, i)
        sets = camp.overrides(box, p, base)
        numbers = dict(x.split("=", 1) for x in sets)
        keyed = [x for x in sets if not x.startswith(("actuator.initial.p=",
                                                      "human.motion.offset="))]
        s = scenario.with_controller(
            scenario.loads(text, source=box, base_dir=camp.BOXES_DIR, overrides=keyed),
            camp.controller_config("passive_force_scaling", p["rho"]))
        r = equilibrium.resolve(s)
        assert r.actuator.initial.p == float(numbers["actuator.initial.p"])
        assert r.human.motion.offset == float(numbers["human.motion.offset"])
        assert math.isfinite(r.actuator.initial.p)


@pytest.mark.parametrize("controller", [None, "passive_force_scaling"])
def test_sweep_variants_resolve_their_own_start(controller):
    """``--vary environment.0.mass`` and ``--vary controller.rho`` (the sweep's fast path
    and the one for another controller): each variant starts at its own balance, the one a
    plain ``--set`` of the same values gives."""
    from amplifier.sweeps import engine, variant

    ctx, _ = engine.prepare(LIFTING, ["environment.0.mass=1:30", "controller.rho=1:20"])
    for mass, rho in ((1.0, 1.0), (4.0, 17.0), (29.0, 6.5)):
        s = variant.build_scenario(ctx, [mass, rho], controller)
        ref = scenario.load(LIFTING, [f"environment.0.mass={mass!r}", f"controller.rho={rho!r}"])
        if controller:
            ref = scenario.with_named_controller(ref, controller)
        got, want = equilibrium.resolve(s), equilibrium.resolve(ref)
        assert got.actuator.initial.p == want.actuator.initial.p
        assert got.human.motion.offset == want.human.motion.offset
        assert want.actuator.initial.p == pytest.approx(
            s.ambient.p + rho / (rho + 1.0) * mass * 9.81 / s.actuator.A1, rel=1e-12)


def test_hpa_worst_from_the_equilibrium_replays(tmp_path):
    """``hpa worst`` over the load keeps the keys in worst.yaml, and ``hpa run worst.yaml``
    gives the margin the search found, to the last bit."""
    import json

    out = tmp_path / "worst"
    assert cli.main(["worst", str(LIFTING), "--controller", "passive_force_scaling",
                     "--vary", "environment.0.mass=1:30", "--budget", "4", "--duration",
                     "0.1", "--jobs", "1", "--no-progress", "--out", str(out)]) == 0
    text = (out / "worst.yaml").read_text()
    assert "p: equilibrium" in text and "offset: equilibrium" in text
    found = json.loads((out / "worst.json").read_text())["worst"]["min_margin"]
    assert run([str(out / "worst.yaml"), "--controller", "passive_force_scaling", "--out",
                str(tmp_path / "replay")]) == 0
    replay = json.loads((tmp_path / "replay" / "report.json").read_text())["min_margin"]
    assert replay == found
