"""Bad double-acting input through the real command line (docs/reference.md, actuator).

Each case is one inconsistent scenario: ``hpa validate`` exits 2 with exactly one problem
line naming the file and the field, and without a traceback; the good scenarios of each
kind validate.
"""

from __future__ import annotations

import pytest

from amplifier import cli

HEAD = "name: t\nhuman: {model: force, force: {type: constant, value: 10.0}}\n"
CLOSED = "controller: {type: closed}\n"
DOUBLE = "actuator: {type: double_acting, bore: 0.04, rod_diameter: 0.016%s}\n"

CASES = [
    ("rod-on-single", "actuator: {rod_diameter: 0.016}\n" + CLOSED, "actuator.rod_diameter",
     "double_acting only"),
    ("dead-rod-on-single", "actuator: {dead_length_rod: 0.01}\n" + CLOSED,
     "actuator.dead_length_rod", "double_acting only"),
    ("p-rod-on-single", "actuator: {initial: {p_rod: 2.0e5}}\n" + CLOSED,
     "actuator.initial.p_rod", "double_acting only"),
    ("T-rod-on-single", "actuator: {initial: {T_rod: 300.0}}\n" + CLOSED,
     "actuator.initial.T_rod", "double_acting only"),
    ("atmosphere-area-on-double", DOUBLE % ", atmosphere_area: 1.0e-3" + CLOSED,
     "actuator.atmosphere_area", "does not apply to a double-acting"),
    ("rod-as-wide-as-bore", "actuator: {type: double_acting, bore: 0.04, rod_diameter: 0.04}\n"
     + CLOSED, "actuator.rod_diameter", "must be < actuator.bore"),
    ("rod-wider-than-bore", "actuator: {type: double_acting, bore: 0.04, rod_diameter: 0.05}\n"
     + CLOSED, "actuator.rod_diameter", "must be < actuator.bore"),
    ("p-rod-above-supply", DOUBLE % ", initial: {p_rod: 9.0e5}" + "supply: {p: 6.0e5}\n" + CLOSED,
     "actuator.initial.p_rod", "must be <= supply.p"),
    ("isothermal-T-rod", DOUBLE % ", heat_transfer: {model: isothermal}, initial: {T_rod: 330.0}"
     + CLOSED, "actuator.initial.T_rod", "with heat_transfer isothermal must equal ambient.T"),
    ("five-three-on-single", "valve: {configuration: five_three}\n" + CLOSED,
     "valve.configuration", "needs actuator.type double_acting"),
    ("dual-on-single", "valve: {model: iso6358, configuration: dual_three_way}\n" + CLOSED,
     "valve.configuration", "needs actuator.type double_acting"),
    ("three-way-on-double", DOUBLE % "" + "valve: {configuration: three_way}\n" + CLOSED,
     "valve.configuration", "three_way serves one chamber"),
    ("command-rod-on-five-three", DOUBLE % "" + "controller: {type: open_loop, command: "
     "{type: constant, value: 0.1}, command_rod: {type: constant, value: 0.2}}\n",
     "controller.command_rod", "needs valve.configuration dual_three_way"),
    ("command-rod-on-single", "controller: {type: open_loop, command: {type: constant, "
     "value: 0.1}, command_rod: {type: constant, value: 0.2}}\n",
     "controller.command_rod", "needs valve.configuration dual_three_way"),
]


@pytest.mark.parametrize("text, path, words", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_double_acting_input_exits_2_with_one_line(tmp_path, capsys, text, path, words):
    f = tmp_path / "bad.yaml"
    f.write_text(HEAD + text)
    assert cli.main(["validate", str(f)]) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    problems = [ln for ln in lines if path in ln]
    assert len(problems) == 1, err
    assert "bad.yaml" in problems[0] and words in problems[0], err
    assert "Traceback" not in err


@pytest.mark.parametrize("text", [
    DOUBLE % "" + CLOSED,
    DOUBLE % ", initial: {p_rod: 3.0e5, T_rod: 310.0}" + "valve: {configuration: dual_three_way}\n"
    + "controller: {type: open_loop, command: {type: constant, value: 0.1}, command_rod: "
      "{type: constant, value: -0.2}}\n",
    "actuator: {type: double_acting}\n" + CLOSED,  # every rod-side key by default
    "actuator: {atmosphere_area: 1.0e-3}\n" + CLOSED,
])
def test_good_double_and_single_acting_input_validates(tmp_path, capsys, text):
    f = tmp_path / "good.yaml"
    f.write_text(HEAD + text)
    assert cli.main(["validate", str(f)]) == 0, capsys.readouterr().err


def test_double_acting_defaults_are_filled_in():
    from amplifier import scenario as sc

    s = sc.loads(HEAD + "actuator: {type: double_acting, bore: 0.05, dead_length: 0.02}\n" + CLOSED)
    assert s.actuator.rod_diameter == pytest.approx(0.4 * 0.05)
    assert s.actuator.dead_length_rod == 0.02
    assert s.valve.configuration == "five_three"
    assert sc.loads(sc.dump(s)) == s  # the dump repeats the run


def test_a_dumped_single_acting_scenario_switches_to_double_acting(tmp_path, capsys):
    """The run folder's scenario.yaml of a single-acting run (nulls for the rod side) takes
    ``--set actuator.type=double_acting`` with the valve configuration set alongside."""
    from amplifier import scenario as sc

    f = tmp_path / "dumped.yaml"
    f.write_text(sc.dump(sc.loads(HEAD + CLOSED)))
    s = sc.load(f, ["actuator.type=double_acting", "valve.configuration=five_three"])
    assert s.actuator.rod_diameter == pytest.approx(0.4 * s.actuator.bore)
    assert s.actuator.dead_length_rod == s.actuator.dead_length
    assert cli.main(["validate", str(f), "--set", "actuator.type=double_acting"]) == 2
    err = capsys.readouterr().err
    assert "valve.configuration" in err and "Traceback" not in err
