"""``hpa schema``: the scenario's JSON Schema for editors (docs/reference.md).

- it prints one JSON document on stdout, exit 0, which is a valid Draft 2020-12 schema;
- it never flags a scenario the loader accepts (every bundled scenario, its ``hpa
  validate`` dump with every default filled in, and random valid variants): an editor's
  warning is always a real problem;
- it refuses what the loader refuses field by field (unknown keys, wrong types, unknown
  controllers); the cross-field checks stay the loader's;
- ``controller`` offers exactly the registered controllers.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from amplifier import cli, scenario
from amplifier.controllers import registry
from amplifier.json_schema import scenario_schema
from amplifier.scenario_yaml import parse_yaml

ROOT = Path(__file__).resolve().parent.parent
BUNDLED = sorted((ROOT / "amplifier" / "scenarios").glob("*.yaml"))


@pytest.fixture(scope="module")
def validator() -> jsonschema.Draft202012Validator:
    schema = scenario_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def document(path: Path) -> dict:
    """The scenario as the loader reads it (YAML 1.2 numbers: ``6.0e5`` is a float)."""
    data, _, problems = parse_yaml(path.read_text(encoding="utf-8"), str(path))
    assert not problems
    return data


def test_hpa_schema_prints_the_schema():
    proc = subprocess.run([sys.executable, "-m", "amplifier", "schema"], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0 and proc.stderr == ""
    printed = json.loads(proc.stdout)
    assert printed == json.loads(json.dumps(scenario_schema()))
    jsonschema.Draft202012Validator.check_schema(printed)
    assert printed["required"] == ["name", "human", "controller"]


@pytest.mark.parametrize("path", BUNDLED, ids=[p.stem for p in BUNDLED])
def test_bundled_scenarios_and_their_dumps_fit_the_schema(validator, path):
    assert list(validator.iter_errors(document(path))) == []
    dumped = yaml.safe_load(scenario.dump(scenario.load(path)))  # the dump is plain YAML
    assert list(validator.iter_errors(dumped)) == []


NUMERIC_PATHS = ("actuator.bore", "actuator.stroke", "actuator.dead_length",
                 "actuator.initial.x", "actuator.heat_transfer.K", "actuator.friction.viscous",
                 "supply.p", "ambient.T", "gas.gamma", "load.mass", "valve.area_max",
                 "human.stiffness", "human.damping", "simulation.output_rate",
                 "monitor.tolerance", "controller.rho")


def _set(data: dict, path: str, value) -> dict:
    out = json.loads(json.dumps(data))
    node = out
    *head, last = path.split(".")
    for part in head:
        node = node.setdefault(part, {})
    node[last] = value
    return out


@given(st.dictionaries(st.sampled_from(NUMERIC_PATHS),
                       st.floats(-1.0e6, 1.0e6, allow_nan=False, allow_infinity=False),
                       min_size=1, max_size=3))
def test_the_schema_never_flags_what_the_loader_accepts(validator, updates):
    data = document(ROOT / "scenarios" / "paper-sinusoid.yaml")
    for path, value in updates.items():
        data = _set(data, path, value)
    try:
        scenario.from_dict(data)
    except scenario.ScenarioError:
        return  # refused: the schema may or may not see why (cross-field checks)
    assert list(validator.iter_errors(data)) == []


@pytest.mark.parametrize("path, value", [
    ("actuator.not_a_key", 1.0),         # unknown key
    ("not_a_section", {}),               # unknown section
    ("actuator.bore", "forty"),          # a string for a number
    ("actuator.bore", -0.04),            # a bound
    ("controller.type", "no_such_law"),  # an unregistered controller
    ("controller.not_a_key", 1.0),       # a key the controller does not take
    ("environment", []),                 # no environment model at all
    ("human.model", "robot"),            # an unknown model
])
def test_the_schema_refuses_what_the_loader_refuses_field_by_field(validator, path, value):
    data = _set(document(ROOT / "scenarios" / "paper-sinusoid.yaml"), path, value)
    with pytest.raises(scenario.ScenarioError):
        scenario.from_dict(data)
    assert list(validator.iter_errors(data)) != []


def test_controller_offers_the_registered_controllers(validator):
    schema = scenario_schema()
    mapping = schema["$defs"]["Controller"]["discriminator"]["mapping"]
    assert sorted(mapping) == sorted(registry.names())
    base = document(ROOT / "scenarios" / "paper-sinusoid.yaml")
    needs = {"command": {"type": "constant", "value": 0.0}, "inner": {"type": "force_scaling"}}
    for name in registry.names():
        fields = registry.config_model(name).model_fields
        raw = {"type": name, **{k: v for k, v in needs.items() if k in fields}}
        data = {**base, "controller": raw, "controllers": [raw]}
        scenario.from_dict(data)  # valid for the loader
        assert list(validator.iter_errors(data)) == [], name


def test_hpa_help_lists_schema(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    assert "schema" in capsys.readouterr().out
