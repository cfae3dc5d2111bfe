"""Linear passivity analysis of the closed loop (amplifier.linear, docs/physics.md §5, §6).

On the paper's task (``scenarios/paper-sinusoid.yaml``: rho = 4, Mp = 2 kg, Mv = 1 kg, a
10 kg load under gravity): the linearisation is finite and at rest, the sampled nonlinear
loop's small sine responses match the linear prediction in gain and phase, and the
admittance the human feels is the mass-like ``(rho+1)/((ML + Me) s)`` of the amplification
law (with the piston friction felt ``ML/Mp`` times at low frequency).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from amplifier import linear, scenario

SCEN = Path(__file__).resolve().parents[1] / "scenarios" / "paper-sinusoid.yaml"


@pytest.fixture(scope="module")
def paper():
    s = scenario.load(SCEN)
    return s, linear.analyse(s)


def test_linearisation_is_finite_and_at_rest(paper):
    s, res = paper
    for M in (res.ss.A, res.ss.B, res.ss.C, res.ss.D):
        assert np.all(np.isfinite(M))
    op = res.op
    assert op.residual < 1e-9
    # the human holds the weight through the amplifier: Fh = M g / (rho + 1)
    assert op.Fh == pytest.approx(10.0 * 9.81 / 5.0, rel=1e-9)
    assert op.Fa == pytest.approx(4.0 * 10.0 * 9.81 / 5.0, rel=1e-6)
    summary = linear.pole_summary(res.poles)
    assert summary["stable"] and summary["neutral"] == 1


def test_nonlinear_sine_responses_match_linear(paper):
    s, res = paper
    rows = linear.check_nonlinear(s, res, frequencies=(1.0, 5.0))
    for r in rows:
        assert r["status"] == "ok"
        assert abs(r["gain_error"]) < 0.05, r
        assert abs(r["phase_error_deg"]) < 3.0, r


def test_admittance_is_mass_like(paper):
    s, res = paper
    Me = (3.0 + 10.0) / 5.0  # (ML + Me) / (rho + 1), kg
    for f in (1.0, 2.0, 5.0):
        Y = res.admittance(f)[0]
        w = 2 * math.pi * f
        assert abs(Y) * w * Me == pytest.approx(1.0, rel=0.06)
        assert math.degrees(np.angle(Y)) == pytest.approx(-90.0, abs=6.0)
    # and it is the ideal law with friction within a few % over 0.1-10 Hz
    assert res.ideal_deviation["max_rel_magnitude"] < 0.03
    assert res.ideal_deviation["max_phase_deg"] < 2.0
    # at low frequency the friction, felt ML/Mp times, bounds the velocity
    c_felt = 3.0 / 2.0 * 5.0
    assert abs(res.admittance(0.005)[0]) == pytest.approx(5.0 / c_felt, rel=0.02)


def test_positive_real_checks(paper):
    s, res = paper
    f = res.freqs
    re = np.real(res.Y_jw)
    assert np.all(re[f <= 5.0] > 0.0)  # friction makes the port dissipative at low f
    assert res.continuous_limit is not None and res.continuous_limit["passes"]
    pas = res.passivity
    try:
        import cvxopt  # noqa: F401
    except ImportError:
        assert pas["available"] is False and "cvxopt" in pas["note"]
    else:
        assert pas["available"] is True


def test_linear_command_writes_its_folder(tmp_path):
    from amplifier import cli

    assert cli.main(["linear", str(SCEN), "--out", str(tmp_path), "--frequencies", "2"]) == 0
    data = json.loads((tmp_path / "linear.json").read_text())
    assert data["operating_point"]["Fh"] == pytest.approx(19.62)
    assert len(data["nonlinear_check"]) == 1
    assert (tmp_path / "admittance.png").stat().st_size > 0
    assert "Positive real" in (tmp_path / "linear.md").read_text()


def test_closed_valve_is_a_gas_spring():
    s = scenario.with_controller(scenario.load(SCEN), {"type": "closed"})
    res = linear.analyse(s, indices=False)
    assert np.all(np.isfinite(res.ss.A))
    assert linear.pole_summary(res.poles)["stable"]
    # a mass on a gas spring: a lightly damped resonance, positive real (heat and friction)
    assert np.all(np.real(res.Y_jw) > -1e-12)


def test_unknown_controller_is_refused():
    s = scenario.load(SCEN)
    s2 = scenario.with_controller(s, {"type": "open_loop", "command": {"type": "constant", "value": 0.0}})
    with pytest.raises(linear.LinearisationError):
        linear.analyse(s2)


def test_hpa_linear_exit_codes(tmp_path):
    from amplifier import cli

    assert cli.main(["linear", str(SCEN), "--out", str(tmp_path / "a"), "--no-check"]) == 0
    assert (tmp_path / "a" / "linear.json").exists()
    # an operating point outside the stroke is bad input
    assert cli.main(["linear", str(SCEN), "--x", "0.5", "--no-check", "--out", str(tmp_path / "b")]) == 2


def test_passivity_indices_agree_with_the_frequency_response(paper):
    """With cvxopt: the LMI verdicts match what the frequency response shows."""
    pytest.importorskip("cvxopt")
    s, res = paper
    pas = res.passivity
    assert pas["ispassive"] is False  # Re Y < 0 above about 10 Hz (sampling lags)
    assert pas["input_ff_index"] == pytest.approx(res.positive_real["min_re"], rel=0.05)
    gas = scenario.load(SCEN.parent / "gas-spring.yaml", ["actuator.friction.coulomb=0.0"])
    closed = linear.analyse(gas)
    # the valve is shut: a gas spring with friction and heat loss is passive
    assert closed.passivity["ispassive"] is True
    assert closed.positive_real["passes"]


# ------------------------------------------------------------- the check's trust

WALL = dict(name="wall-contact", x=0.1303)  # 0.3 mm into the bundled wall at 0.13 m


@pytest.fixture(scope="module")
def in_contact():
    s = scenario.load(WALL["name"])
    return s, linear.analyse(s, x_op=WALL["x"], indices=False, continuous_limit=False)


def test_the_check_stays_inside_the_contact_and_agrees(in_contact):
    s, res = in_contact
    rows = linear.check_nonlinear(s, res, frequencies=(1.0,))
    (row,) = rows
    depth = WALL["x"] - 0.13
    x_per_newton = linear._response(res, 1.0)["x"]
    assert row["amplitude"] * x_per_newton <= linear.SMALL_SIGNAL * depth * (1 + 1e-12)
    assert row["limited_by"] != "position"  # the 2 mm default would leave the wall
    assert row["within_tolerance"] and res.trusted and res.to_json()["trusted"] is True


def test_a_check_beyond_its_tolerance_is_not_trusted(tmp_path, monkeypatch, capsys):
    """With the small-signal limits lifted, the 2 mm check leaves the wall: the result is
    marked not trusted in linear.json, linear.md and the command's last line (exit 0)."""
    from amplifier import cli

    monkeypatch.setattr(linear, "SMALL_SIGNAL", math.inf)
    code = cli.main(["linear", WALL["name"], "--x", str(WALL["x"]), "--frequencies", "1",
                     "--out", str(tmp_path), "--no-progress"])
    assert code == 0
    data = json.loads((tmp_path / "linear.json").read_text())
    assert data["trusted"] is False and "1 Hz" in data["trust_reason"]
    assert data["nonlinear_check"][0]["within_tolerance"] is False
    assert "**Not trusted:**" in (tmp_path / "linear.md").read_text()
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("result: NOT TRUSTED")


def test_an_operating_point_on_a_wall_edge_has_no_small_signal(in_contact):
    s = scenario.load(WALL["name"])
    res = linear.analyse(s, x_op=0.13, indices=False, continuous_limit=False)
    rows = linear.check_nonlinear(s, res, frequencies=(1.0,))
    assert rows[0]["status"] == "skipped" and rows[0]["limited_by"] == "wall"
    assert not res.trusted
