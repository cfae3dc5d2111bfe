"""Errors name what the user wrote, in the words of the interface they used.

- A problem is reported on a field the user wrote (or an option they gave): never only on a
  default they did not set (a bad ``bore`` says nothing of the ``rod_diameter`` derived from
  it), never as a ``--set`` they did not give (``--duration``), and an option's consequence
  names the option (``--frequencies``).
- The Python API raises ``TypeError``/``ValueError`` naming the argument for wrong types, in
  API words (no ``--set``, no ``--controller``); numpy scalars are numbers; non-finite
  numbers are reported as what they are.
- ``command_rod`` of an open-loop law wrapped by another controller is checked like one at
  the top.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings, strategies as st

import amplifier
from amplifier import cli

ROOT = Path(__file__).resolve().parents[1]
WALL = ROOT / "scenarios" / "wall-contact.yaml"

DOUBLE = {
    "name": "d",
    "actuator": {"type": "double_acting", "bore": 0.04, "stroke": 0.2, "dead_length": 0.01,
                 "initial": {"x": 0.1, "p": 2.0e5}},
    "valve": {"configuration": "five_three"},
    "human": {"model": "force", "force": {"type": "constant", "value": 1.0}},
    "controller": {"type": "closed"},
}
SINGLE = {
    "name": "s",
    "actuator": {"bore": 0.04, "stroke": 0.2, "dead_length": 0.01, "initial": {"x": 0.05}},
    "supply": {"p": 6.0e5},
    "ambient": {"p": 101325.0},
    "human": {"model": "force", "force": {"type": "constant", "value": 1.0}},
    "controller": {"type": "closed"},
}


def _leaves(data, prefix=()):
    for key, value in data.items():
        if isinstance(value, dict):
            yield from _leaves(value, prefix + (key,))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            yield prefix + (key,)


def _set(data, path, value):
    import copy

    data = copy.deepcopy(data)
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


def _error_paths(err: str, source: str) -> list[str]:
    """The field path each error line is about: ``file[:line]: path: message``."""
    out = []
    for line in err.strip().splitlines():
        m = re.match(re.escape(source) + r"(?::\d+)?: ([A-Za-z0-9_.]+): ", line)
        assert m, line
        out.append(m.group(1))
    return out


def _written(data, prefix="") -> set[str]:
    found = set()
    for key, value in data.items():
        path = f"{prefix}{key}"
        found.add(path)
        if isinstance(value, dict):
            found |= _written(value, path + ".")
    return found


@settings(max_examples=40, deadline=None)
@given(base=st.sampled_from([DOUBLE, SINGLE]), data=st.data(),
       bad=st.sampled_from([-1.0, 0.0, math.nan, math.inf, -math.inf, 1e30, "x"]))
def test_every_error_is_about_a_field_the_user_wrote(tmp_path_factory, base, data, bad):
    path = data.draw(st.sampled_from(list(_leaves(base))))
    scenario = _set(base, path, bad)
    f = tmp_path_factory.mktemp("w") / "s.yaml"
    f.write_text(yaml.safe_dump(scenario))
    errors = []
    try:
        amplifier.load(f)
    except amplifier.ScenarioError as exc:
        errors = exc.problems
    written = _written(scenario)
    for p in _error_paths("\n".join(errors), str(f)):
        assert p in written, (p, errors)


@pytest.mark.parametrize("command", ["sweep", "worst"])
@pytest.mark.parametrize("duration", ["inf", "nan", "-1", "1e9"])
def test_duration_errors_name_duration_not_a_set(tmp_path, capsys, command, duration):
    vary = "load.mass=1:2:lin:2" if command == "sweep" else "load.mass=1:2"
    assert cli.main([command, str(WALL), "--vary", vary, "--duration", duration, "--out",
                     str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--duration" in err and "--set" not in err, err
    assert not (tmp_path / "o").exists()


def test_frequencies_that_cannot_run_name_the_option(tmp_path, capsys):
    for f in ("1e-9",):
        assert cli.main(["linear", "paper-sinusoid", "--frequencies", f, "--out",
                         str(tmp_path / "o")]) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        # the first says which scenario the bundled name ran (docs/reference.md)
        assert lines[0].startswith("hpa linear: scenario paper-sinusoid: the bundled one")
        err = "\n".join(lines[1:])
        assert len(lines) == 2, lines
        assert "--frequencies" in err and "simulation.duration:" not in err, err


# ---------------------------------------------------------------- the Python API


@pytest.fixture(scope="module")
def short():
    return amplifier.load(WALL, {"simulation.duration": 0.05})


@pytest.fixture(scope="module")
def traj(short):
    return amplifier.simulate(short)


def _figure():
    from matplotlib.figure import Figure

    return Figure()


WRONG = {
    "simulate(dict)": (lambda s, t: amplifier.simulate({"name": "x"}), "scenario"),
    "simulate(None)": (lambda s, t: amplifier.simulate(None), "scenario"),
    "simulate(42)": (lambda s, t: amplifier.simulate(42), "scenario"),
    "simulate(b'..')": (lambda s, t: amplifier.simulate(b"wall.yaml"), "scenario"),
    "simulate(controller=5)": (lambda s, t: amplifier.simulate(s, controller=5), "controller"),
    "simulate(progress=1)": (lambda s, t: amplifier.simulate(s, progress=1), "progress"),
    "judge('x')": (lambda s, t: amplifier.judge("x"), "trajectory"),
    "judge(scenario)": (lambda s, t: amplifier.judge(s), "trajectory"),
    "judge(storage=1)": (lambda s, t: amplifier.judge(t, storage=1), "storage"),
    "judge(tolerance='1')": (lambda s, t: amplifier.judge(t, tolerance="1"), "tolerance"),
    "judge(tolerance=True)": (lambda s, t: amplifier.judge(t, tolerance=True), "tolerance"),
    "compare(jobs='2')": (lambda s, t: amplifier.compare(s, jobs="2"), "jobs"),
    "compare(jobs=1.5)": (lambda s, t: amplifier.compare(s, jobs=1.5), "jobs"),
    "compare(jobs=True)": (lambda s, t: amplifier.compare(s, jobs=True), "jobs"),
    "compare(controllers=5)": (lambda s, t: amplifier.compare(s, 5), "controllers"),
    "compare(controllers=[None])": (lambda s, t: amplifier.compare(s, [None]), "controllers[0]"),
    "compare(out=3)": (lambda s, t: amplifier.compare(s, out=3), "out"),
    "run(overwrite='no')": (lambda s, t: amplifier.run(s, overwrite="no"), "overwrite"),
    "run(out=[])": (lambda s, t: amplifier.run(s, out=[]), "out"),
    "load(5)": (lambda s, t: amplifier.load(5), "path_or_name"),
    "load(overrides=5)": (lambda s, t: amplifier.load(WALL, overrides=5), "overrides"),
    "load(overrides=bytes)": (lambda s, t: amplifier.load(WALL, overrides=b"a=1"), "overrides"),
    "load(overrides={1: 2})": (lambda s, t: amplifier.load(WALL, overrides={1: 2}), "overrides"),
    "load(overrides=[b'a=1'])": (lambda s, t: amplifier.load(WALL, overrides=[b"a=1"]),
                                 "overrides[0]"),
    "load(overrides={'a': object()})": (lambda s, t: amplifier.load(
        WALL, overrides={"load.mass": object()}), "overrides['load.mass']"),
    "sweep(vary=5)": (lambda s, t: amplifier.sweep(s, 5), "vary"),
    "sweep(vary={'load.mass': 3})": (lambda s, t: amplifier.sweep(s, {"load.mass": 3}),
                                     "vary['load.mass']"),
    "sweep(jobs='2')": (lambda s, t: amplifier.sweep(s, ["load.mass=1,2"], jobs="2"), "jobs"),
    "sweep(samples=2.5)": (lambda s, t: amplifier.sweep(s, ["load.mass=1:2"], samples=2.5),
                           "samples"),
    "sweep(resume='yes')": (lambda s, t: amplifier.sweep(s, ["load.mass=1,2"], resume="yes"),
                            "resume"),
    "worst(budget='3')": (lambda s, t: amplifier.worst(s, ["load.mass=1:2"], budget="3"),
                          "budget"),
    "worst(seed=None)": (lambda s, t: amplifier.worst(s, ["load.mass=1:2"], seed=None), "seed"),
    "plot_forces(ax=fig)": (lambda s, t: amplifier.plots.plot_forces(t, ax=_figure()), "ax"),
    "plot_chamber(fig=ax)": (lambda s, t: amplifier.plots.plot_chamber(
        t, fig=_figure().add_subplot()), "fig"),
}


@pytest.mark.parametrize("case", list(WRONG))
def test_wrong_types_raise_type_or_value_errors_naming_the_argument(short, traj, case):
    call, name = WRONG[case]
    import amplifier.plots  # noqa: F401  (a submodule, imported on use: the lambdas use it)

    with pytest.raises((TypeError, ValueError)) as info:
        call(short, traj)
    assert type(info.value) in (TypeError, ValueError), type(info.value)
    assert str(info.value).startswith(f"{name}: "), str(info.value)
    assert "--" not in str(info.value)


def test_api_errors_speak_the_api(short):
    for call in (lambda: amplifier.simulate(short, controller="nope"),
                 lambda: amplifier.load(WALL, {"actuator.bore": -1.0}),
                 lambda: amplifier.load(WALL, ["actuator.bore"])):
        with pytest.raises(amplifier.ScenarioError) as info:
            call()
        assert "--set" not in str(info.value) and "--controller" not in str(info.value)


NUMPY_NUMBERS = [np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint32, np.float16,
                 np.float32, np.float64]


@given(kind=st.sampled_from(NUMPY_NUMBERS), value=st.integers(1, 100))
def test_numpy_scalars_are_numbers_in_overrides(kind, value):
    s = amplifier.load(WALL, {"load.mass": kind(value), "sensors.seed": np.int64(value)})
    assert s.load.mass == float(kind(value)) and s.sensors.seed == value


def test_linspace_values_and_arrays_are_numbers():
    for k in np.linspace(0.1, 2.0, 3):
        assert amplifier.load(WALL, {"actuator.heat_transfer.K": k}).actuator.heat_transfer.K == k


@pytest.mark.parametrize("value, shown", [(math.nan, "nan"), (math.inf, "inf"),
                                          (-math.inf, "-inf"), (np.float32("nan"), "nan")])
def test_non_finite_numbers_are_reported_as_what_they_are(value, shown):
    with pytest.raises(amplifier.ScenarioError) as info:
        amplifier.load(WALL, {"actuator.bore": value})
    text = str(info.value)
    assert f"got {shown}" in text and "'NaN'" not in text and "'Infinity'" not in text, text


@pytest.mark.parametrize("wrapper", ["energy_tank", "passivity_observer"])
def test_command_rod_inside_a_wrapper_is_checked(tmp_path, wrapper):
    data = dict(DOUBLE, controller={"type": wrapper, "inner": {
        "type": "open_loop", "command": {"type": "constant", "value": 0.1},
        "command_rod": {"type": "constant", "value": 0.2}}})
    f = tmp_path / "w.yaml"
    f.write_text(yaml.safe_dump(data))
    with pytest.raises(amplifier.ScenarioError, match=r"controller\.inner\.command_rod: needs "
                                                     r"valve\.configuration dual_three_way"):
        amplifier.load(f)
    ok = dict(data, valve={"configuration": "dual_three_way"})
    f.write_text(yaml.safe_dump(ok))
    amplifier.load(f)
