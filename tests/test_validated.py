"""Nothing simulates an unvalidated scenario (docs/reference.md, "The Python API").

A :class:`~amplifier.scenario.Scenario` is frozen, but pydantic's ``model_copy(update=...)``
and ``model_construct`` make one without validating. The invariants:

- every entry that simulates (``amplifier.simulate``, ``run``, ``compare``, ``sweep``,
  ``worst``, the loop :func:`amplifier.simulation.simulate` itself) refuses such a copy
  when it is not valid, with the lines ``--set`` gives for the same change, and runs it
  when it is;
- the in-memory way to vary a scenario, ``amplifier.load(scenario, overrides)`` (=
  ``Scenario.with_overrides``), gives exactly ``--set``'s lines;
- a scenario validation produced is not validated again (the sweep's thousands of
  variants pay nothing), also after pickling (worker processes) and copying.
"""

from __future__ import annotations

import copy
import pickle
import re
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

import amplifier
from amplifier import cli, scenario, simulation

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper-sinusoid.yaml"
SHORT = {"simulation.duration": 0.02}
FROM_SET = re.compile(r" \(from --set [^)]*\)$")


@pytest.fixture(scope="module")
def base() -> scenario.Scenario:
    return amplifier.load(PAPER, SHORT)


def edited(s, updates: dict):
    """``s`` with ``{dotted path: value}`` set by nested ``model_copy(update=...)`` (no
    validation at any level), as a notebook user would edit a frozen scenario."""
    tree: dict = {}
    for path, value in updates.items():
        node = tree
        *head, last = path.split(".")
        for part in head:
            node = node.setdefault(part, {})
        node[last] = value

    def apply(model, changes):
        return model.model_copy(update={
            k: apply(getattr(model, k), v) if isinstance(v, dict) else v
            for k, v in changes.items()})

    return apply(s, tree)


def set_lines(s, updates: dict) -> list[str]:
    """The lines ``--set`` gives for ``updates`` on ``s`` (the origin suffix dropped)."""
    with pytest.raises(scenario.ScenarioError) as info:
        s.with_overrides(updates)
    return [FROM_SET.sub("", line) for line in info.value.problems]


ISSUE_CASES = {
    "dead length below zero": {"actuator.dead_length": -0.005},
    "start outside the stroke": {"actuator.stroke": 0.05, "actuator.initial.x": 0.09},
    "supply below ambient": {"supply.p": 9.0e4},
}
"""The examples of issue 22, item 3: one bound, one cross-field check, one of each."""


@pytest.mark.parametrize("case", sorted(ISSUE_CASES))
def test_every_entry_refuses_an_invalid_copy_with_the_set_lines(base, case, tmp_path):
    updates = ISSUE_CASES[case]
    bad = edited(base, updates)
    expected = set_lines(base, updates)
    assert expected and all(line.startswith(f"{base.source}: ") for line in expected)
    entries = {
        "amplifier.simulate": lambda: amplifier.simulate(bad),
        "amplifier.run": lambda: amplifier.run(bad, out=tmp_path / "run"),
        "amplifier.compare": lambda: amplifier.compare(bad, ["closed"], out=tmp_path / "cmp"),
        "amplifier.compare in memory": lambda: amplifier.compare(bad, ["closed"]),
        "amplifier.sweep": lambda: amplifier.sweep(bad, {"load.mass": "1,2"}),
        "amplifier.worst": lambda: amplifier.worst(bad, {"load.mass": "1:2"}, budget=2),
        "simulation.simulate": lambda: simulation.simulate(bad),
        "amplifier.load": lambda: amplifier.load(bad),
    }
    for name, call in entries.items():
        with pytest.raises(scenario.ScenarioError) as info:
            call()
        assert info.value.problems == expected, name
    assert not any(tmp_path.iterdir())  # refused before anything is written


def test_load_of_a_scenario_speaks_like_set(base, capsys):
    updates = {"actuator.dead_length": -0.005}
    with pytest.raises(scenario.ScenarioError) as info:
        amplifier.load(base, updates)
    argv = ["validate", str(PAPER), "--set", "simulation.duration=0.02",
            "--set", "actuator.dead_length=-0.005"]
    assert cli.main(argv) == 2
    # the same lines, the override named in the API's words (docs/reference.md)
    cli_lines = capsys.readouterr().err.strip().splitlines()
    assert info.value.problems == [line.replace("(from --set ", "(from overrides ")
                                   for line in cli_lines]
    good = {"actuator.dead_length": 0.02, "supply.p": 5.0e5}
    assert amplifier.load(base, good) == amplifier.load(PAPER, {**SHORT, **good})
    assert base.with_overrides(good) == amplifier.load(base, good)
    assert amplifier.load(base, good).source == base.source


def test_a_copy_that_is_not_scenario_data_is_refused(base):
    for bad in (base.model_copy(update={"actuator": {"bore": -1.0}}),
                base.model_copy(update={"not_a_section": 1}),
                scenario.Scenario.model_construct(name="x")):
        with pytest.raises(scenario.ScenarioError) as info:
            amplifier.simulate(bad)
        assert info.value.problems and all(": " in line for line in info.value.problems)


NUMERIC_PATHS = ("actuator.bore", "actuator.stroke", "actuator.dead_length",
                 "actuator.initial.x", "actuator.initial.v", "actuator.heat_transfer.K",
                 "actuator.friction.viscous", "supply.p", "supply.T", "ambient.p", "ambient.T",
                 "gas.gamma", "load.mass", "valve.area_max", "human.stiffness",
                 "simulation.duration", "simulation.output_rate", "monitor.tolerance")


@given(st.dictionaries(st.sampled_from(NUMERIC_PATHS),
                       st.floats(-2.0e6, 2.0e6, allow_nan=False, allow_infinity=False),
                       min_size=1, max_size=3))
def test_a_copy_is_accepted_exactly_when_set_accepts_it(base, updates):
    copied = edited(base, updates)
    try:
        expected = base.with_overrides(updates)
    except scenario.ScenarioError as exc:
        with pytest.raises(scenario.ScenarioError) as info:
            scenario.validated(copied)
        assert info.value.problems == [FROM_SET.sub("", line) for line in exc.problems]
    else:
        assert scenario.validated(copied) == expected


def test_a_valid_copy_runs_like_the_loaded_scenario(base):
    updates = {"actuator.heat_transfer.K": 1.5}
    by_copy = amplifier.simulate(edited(base, updates))
    by_load = amplifier.simulate(amplifier.load(base, updates))
    assert by_copy.columns.keys() == by_load.columns.keys()
    for name, values in by_load.columns.items():
        assert (by_copy.columns[name] == values).all(), name


def test_a_validated_scenario_is_not_validated_again(base, monkeypatch):
    calls = []
    real = scenario.from_dict
    monkeypatch.setattr(scenario, "from_dict", lambda *a, **k: calls.append(a) or real(*a, **k))
    for same in (base, pickle.loads(pickle.dumps(base)), copy.deepcopy(base), base.model_copy(),
                 base.model_copy(deep=True)):
        assert scenario.validated(same) is same
    assert scenario.with_controller(base, {"type": "closed"}) is not None
    assert scenario.validated(scenario.with_controller(base, {"type": "closed"})) is not None
    assert calls == []
    # the copy with an update is validated again, deep or not
    for deep in (False, True):
        bad = base.model_copy(deep=deep, update={"supply": base.supply.model_copy(
            update={"p": 9.0e4})})
        with pytest.raises(scenario.ScenarioError):
            scenario.validated(bad)
    assert len(calls) == 2


def test_sweep_variants_are_validated_once(base):
    from amplifier.sweeps.numeric import NumericVariants

    variants = NumericVariants(scenario.to_dict(base), ["actuator.heat_transfer.K"],
                               base.source, base.base_dir)
    good = variants.build([2.0])
    assert good is not None and scenario.validated(good) is good
    assert good == base.with_overrides({"actuator.heat_transfer.K": 2.0})
    assert variants.build([-1.0]) is None
