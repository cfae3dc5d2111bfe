"""Tests of :mod:`amplifier.scenario`: schema defaults, error messages, overrides, round trip."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from amplifier import limits
from amplifier import scenario as sc
from amplifier.scenario import ScenarioError

MINIMAL = """\
name: t
human: {model: impedance, motion: {type: sine, amplitude: 0.05, frequency: 0.5, offset: 0.1}}
controller: {type: force_scaling, rho: 4.0}
"""

HUMAN = {"model": "impedance",
         "motion": {"type": "sine", "amplitude": 0.05, "frequency": 0.5, "offset": 0.1}}


def minimal_dict(**extra) -> dict:
    d = {"name": "t", "human": dict(HUMAN), "controller": {"type": "force_scaling", "rho": 4.0}}
    d.update(extra)
    return d


def errors_of(text: str, overrides=(), base_dir: Path | None = None) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        sc.loads(text, source="scenario.yaml", base_dir=base_dir, overrides=overrides)
    problems = info.value.problems
    assert problems, "a ScenarioError must carry at least one problem"
    assert str(info.value) == "\n".join(problems)
    for p in problems:
        assert "\n" not in p
        assert "Input should" not in p and "pydantic" not in p and "http" not in p
        assert p.startswith("scenario.yaml")
    return problems


# ----------------------------------------------------------------------------- valid


def test_minimal_scenario_gets_defaults():
    s = sc.loads(MINIMAL)
    assert s.name == "t" and s.description == ""
    assert s.ambient.p == 101325.0 and s.ambient.T == 293.15
    assert s.supply.p == 6.0e5 and s.supply.T == 293.15
    assert s.gas.R == 287.05 and s.gas.gamma == 1.4
    a = s.actuator
    assert (a.bore, a.atmosphere_area, a.stroke, a.dead_length) == (0.04, None, 0.2, 0.01)
    assert a.heat_transfer == sc.ConductiveHeat(K=0.5)
    assert (a.friction.viscous, a.friction.coulomb, a.friction.coulomb_velocity) == (5.0, 0.0, 1e-3)
    assert (a.end_stop.stiffness, a.end_stop.damping) == (1.0e6, 2000.0)
    assert (a.initial.x, a.initial.v, a.initial.p, a.initial.T) == (0.05, 0.0, 1.5e5, None)
    assert a.A1 == pytest.approx(math.pi * 0.04 ** 2 / 4) and a.Ap == a.A1
    assert s.initial_temperature == 293.15
    assert isinstance(s.valve, sc.OrificeValve)
    assert (s.valve.Cf, s.valve.area_max, s.valve.p_critical, s.valve.time_constant) == \
        (0.8, 2.0e-6, None, 0.0)
    assert s.valve.critical_ratio(1.4) == pytest.approx(0.528, abs=1e-3)
    assert s.load.mass == 2.0
    assert isinstance(s.human, sc.ImpedanceHuman)
    assert (s.human.stiffness, s.human.damping) == (2000.0, 50.0)
    assert s.human.motion.type == "sine" and s.human.motion.phase == 0.0
    assert s.environment == (sc.FreeEnvironment(),)
    assert s.controller.type == "force_scaling" and s.controller.rho == 4.0
    assert s.controllers is None
    sim = s.simulation
    assert (sim.duration, sim.output_rate, sim.control_rate, sim.rtol) == (10.0, 1000.0, 1000.0, 1e-8)
    assert (s.monitor.storage, s.monitor.tolerance) == ("exergy", 1e-6)
    assert sc.controller_configs(s) == [s.controller]


def test_models_are_frozen():
    s = sc.loads(MINIMAL)
    with pytest.raises(Exception):
        s.load.mass = 3.0  # type: ignore[misc]


def test_yaml12_floats_and_iso_valve():
    s = sc.loads(MINIMAL + "supply: {p: 7e5}\nvalve: {model: iso6358, C: 2e-8}\n"
                 "environment: {model: wall, position: 0.15, stiffness: 1e6}\n")
    assert s.supply.p == 7e5
    assert s.valve == sc.Iso6358Valve(C=2e-8)
    assert s.environment == (sc.WallEnvironment(position=0.15, stiffness=1e6),)


def test_union_sections_default_their_model():
    s = sc.loads(MINIMAL + "actuator: {heat_transfer: {K: 2.0}}\nvalve: {Cf: 0.5}\n")
    assert s.actuator.heat_transfer == sc.ConductiveHeat(K=2.0)
    assert s.valve == sc.OrificeValve(Cf=0.5)


def test_environment_list_and_force_human():
    human_line = MINIMAL.splitlines()[1]
    assert human_line.startswith("human:")
    text = MINIMAL.replace(human_line,
                           "human: {model: force, force: {type: step, after: 10.0, time: 1.0}}")
    s = sc.loads(text + "environment: [{model: mass, mass: 1.0, gravity: 9.81}, "
                        "{model: wall, position: 0.1, stiffness: 1e5, damping: 10}]\n")
    assert isinstance(s.human, sc.ForceHuman) and s.human.force.after == 10.0
    assert [e.model for e in s.environment] == ["mass", "wall"]


def test_load_file_sets_source_and_base_dir(tmp_path):
    f = tmp_path / "scenario.yaml"
    f.write_text(MINIMAL)
    s = sc.load(f)
    assert s.source == str(f)
    assert s.base_dir == tmp_path.absolute()
    assert "base_dir" not in sc.dump(s) and str(tmp_path) not in sc.dump(s)


# ------------------------------------------------------------------------ round trip


def test_round_trip_minimal(tmp_path):
    s = sc.loads(MINIMAL)
    text = sc.dump(s)
    f = tmp_path / "resolved.yaml"
    f.write_text(text)
    t = sc.load(f)
    assert t == s
    assert sc.dump(t) == text
    data = yaml.safe_load(text)  # plain YAML: readable by any safe loader
    assert data["controller"]["rho"] == 4.0 and data["actuator"]["initial"]["T"] is None


def test_round_trip_full():
    text = MINIMAL.replace("rho: 4.0", "rho: 4.0, virtual_mass: -1.0") + """\
description: "yes"
actuator:
  atmosphere_area: 1.0e-3
  heat_transfer: {model: wall, h: 12.0}
  initial: {x: 0.1, T: 300}
valve: {model: orifice, p_critical: 0.5, time_constant: 0.002}
environment: [{model: spring, stiffness: 100, rest: 0.1}, {model: mass, mass: 0.5}]
controllers:
  - {type: closed}
  - {type: open_loop, command: {type: ramp, start: 0, end: 1, t_end: 2}}
  - {type: force_scaling, rho: 2.0}
simulation: {control_rate: null, rtol: 1e-6}
monitor: {storage: adiabatic, tolerance: 0}
"""
    s = sc.loads(text)
    assert s.description == "yes" and s.simulation.control_rate is None
    t = sc.loads(sc.dump(s))
    assert t == s
    assert [c.type for c in sc.controller_configs(t)] == ["closed", "open_loop", "force_scaling"]


# ------------------------------------------------------------------------- bad input

BAD = [
    # (id, YAML appended to MINIMAL or a full replacement, overrides, expected substrings)
    ("negative bore", "actuator: {bore: -0.04}\n", (),
     ["actuator.bore: must be > 0 m, got -0.04"]),
    ("unknown key", "actuator: {bores: 0.04}\n", (),
     ["actuator.bores: unknown key; did you mean 'bore'?"]),
    ("unknown top key", "simulaton: {duration: 1}\n", (),
     ["simulaton: unknown key; did you mean 'simulation'?"]),
    ("wrong type", "load: {mass: abc}\n", (), ["load.mass: expected a number, got 'abc'"]),
    ("boolean is not a number", "load: {mass: true}\n", (), ["load.mass: expected a number"]),
    ("missing human", {"drop": "human"}, (), ["human: required field missing"]),
    ("missing name", {"drop": "name"}, (), ["name: required field missing"]),
    ("bad name", {"replace": ("name: t", "name: Bad Name")}, (), ["name: must match"]),
    ("tab in YAML", "actuator:\n\tbore: 0.04\n", (), ["scenario.yaml:5: invalid YAML", "tab"]),
    ("YAML syntax", "load: {mass: 1\n", (), ["invalid YAML"]),
    ("duplicate key", "load:\n  mass: 1.0\n  mass: 2.0\n", (),
     ["scenario.yaml:6: load.mass: duplicate key (first given at line 5)"]),
    ("python tag refused", "description: !!python/object/apply:os.system ['echo hi']\n", (),
     ["description: the tag !!python/object/apply:os.system is refused"]),
    ("unknown tag", "description: !secret x\n", (), ["description: the tag !secret"]),
    ("supply below ambient", "supply: {p: 9.0e4}\n", (),
     ["supply.p: must be > ambient.p (101325 Pa), got 90000.0"]),
    ("initial.x above stroke", "actuator: {initial: {x: 0.3}}\n", (), ["actuator.initial.x"]),
    ("initial.x negative", "actuator: {initial: {x: -0.01}}\n", (), ["actuator.initial.x"]),
    ("ML <= 0", {"replace": ("rho: 4.0", "rho: 4.0, virtual_mass: -2.0")}, (),
     ["controller.virtual_mass: load.mass + controller.virtual_mass"]),
    ("Cf > 1", "valve: {Cf: 1.5}\n", (), ["valve.Cf: must be <= 1, got 1.5"]),
    ("Cf = 0", "valve: {model: orifice, Cf: 0}\n", (), ["valve.Cf: must be > 0"]),
    ("iso b = 1", "valve: {model: iso6358, b: 1.0}\n", (), ["valve.b: must be < 1"]),
    ("non-finite", "simulation: {duration: .inf}\n", (),
     ["simulation.duration: must be a finite number, got inf"]),
    ("nan", "ambient: {T: .nan}\n", (), ["ambient.T: must be a finite number, got nan"]),
    ("gamma <= 1", "gas: {gamma: 1.0}\n", (), ["gas.gamma: must be > 1, got 1.0"]),
    ("rtol too large", "simulation: {rtol: 0.1}\n", (), ["simulation.rtol: must be <= 0.01"]),
    ("unknown controller type", {"replace": ("force_scaling", "force_scalin")}, (),
     ["controller.type: unknown controller 'force_scalin'; did you mean 'force_scaling'?",
      "'closed'"]),
    ("controller bound", {"replace": ("rho: 4.0", "rho: -1")}, (),
     ["controller.rho: must be >= 0, got -1"]),
    ("controller unknown key", {"replace": ("rho: 4.0", "rh: 4.0")}, (),
     ["controller.rh: unknown key; did you mean 'rho'?"]),
    ("controllers entry", "controllers: [{type: closed}, {type: force_scaling, rho: x}]\n", (),
     ["controllers.1.rho: expected a number, got 'x'"]),
    ("heat model", "actuator: {heat_transfer: {model: radiative}}\n", (),
     ["actuator.heat_transfer.model: must be one of 'conductive', 'adiabatic', 'isothermal', "
      "'wall', got 'radiative'"]),
    ("isothermal initial T", "actuator: {heat_transfer: {model: isothermal}, initial: {T: 300}}\n",
     (), ["actuator.initial.T: with heat_transfer isothermal must equal ambient.T"]),
    ("storage literal", "monitor: {storage: entropy}\n", (),
     ["monitor.storage: must be one of 'exergy', 'adiabatic', 'isothermal', got 'entropy'"]),
    ("profile type", {"replace": ("type: sine", "type: sin")}, (),
     ["human.motion.type: must be one of 'constant', 'sine'"]),
    ("profile bound", {"replace": ("frequency: 0.5", "frequency: -0.5")}, (),
     ["human.motion.frequency: must be >= 0 Hz, got -0.5"]),
    ("environment entry", "environment: [{model: free}, {model: wall, position: 0.1, stiffness: -1}]\n",
     (), ["environment.1.stiffness: must be > 0 N/m, got -1"]),
    ("environment mapping", "environment: {model: mass, mass: 0}\n", (),
     ["environment.mass: must be > 0 kg, got 0"]),
    ("environment missing key", "environment: {model: spring, stiffness: 1}\n", (),
     ["environment.rest: required field missing"]),
    ("bad --set path", "", ("actuator.bores=0.05",),
     ["actuator.bores: unknown key; did you mean 'bore'? (from --set actuator.bores=0.05)"]),
    ("bad --set value", "", ("actuator.bore=-1",),
     ["actuator.bore: must be > 0 m, got -1 (from --set actuator.bore=-1)"]),
    ("--set without =", "", ("actuator.bore",), ["--set 'actuator.bore': expected PATH=VALUE"]),
    ("--set through a number", "", ("load.mass.x=1",), ["load.mass"]),
    ("--set index out of range", "environment: [{model: free}]\n", ("environment.3.stiffness=1",),
     ["environment.3: index 3 out of range"]),
    ("--set python tag", "", ("description=!!python/object:os.system x",), ["is refused"]),
    ("empty document", {"text": ""}, (), ["the scenario is empty"]),
    ("top-level list", {"text": "- 1\n- 2\n"}, (), ["expected a mapping at the top level"]),
    ("two documents", "---\nname: u\n", (), ["invalid YAML", "single document"]),
    ("alias loop", "description: &a [*a]\n", (), ["description.0: an alias refers to"]),
    ("alias bomb", "x: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"x{i}: &a{i} [" + ", ".join([f"*a{i - 1}" if i > 1 else "*a"] * 10) + "]\n"
        for i in range(1, 6)), (), ["expands to"]),
    ("timestamps are strings", "description: 2001-01-01\nload: {mass: 2001-01-01}\n", (),
     ["load.mass: expected a number, got '2001-01-01'"]),
]


def _text_of(spec) -> str:
    if isinstance(spec, str):
        return MINIMAL + spec
    if "text" in spec:
        return spec["text"]
    if "drop" in spec:
        return "".join(l + "\n" for l in MINIMAL.splitlines() if not l.startswith(spec["drop"] + ":"))
    old, new = spec["replace"]
    assert old in MINIMAL
    return MINIMAL.replace(old, new)


@pytest.mark.parametrize("spec, overrides, expected", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_input_raises_scenario_error(spec, overrides, expected):
    problems = errors_of(_text_of(spec), overrides)
    joined = "\n".join(problems)
    for piece in expected:
        assert piece in joined, joined


def test_line_numbers_in_file(tmp_path):
    f = tmp_path / "scenario.yaml"
    f.write_text(MINIMAL + "actuator:\n  stroke: 0.2\n  bore: -0.04\n")
    with pytest.raises(ScenarioError) as info:
        sc.load(f)
    assert info.value.problems == [f"{f}:6: actuator.bore: must be > 0 m, got -0.04"]


def test_all_problems_reported_at_once():
    problems = errors_of(MINIMAL.replace("rho: 4.0", "rho: -1")
                         + "actuator: {bore: -1, strok: 1}\nload: {mass: 0}\nfoo: 1\n")
    joined = "\n".join(problems)
    for path in ("controller.rho", "actuator.bore", "actuator.strok", "load.mass", "foo"):
        assert f": {path}: " in joined
    assert len(problems) == 5


def test_missing_file():
    with pytest.raises(ScenarioError) as info:
        sc.load("/nonexistent/scenario.yaml")
    assert "no such file" in str(info.value)


def test_from_dict_errors_and_no_mutation():
    data = minimal_dict(actuator={"bore": -1.0})
    with pytest.raises(ScenarioError) as info:
        sc.from_dict(data, source="sweep")
    assert info.value.problems == ["sweep: actuator.bore: must be > 0 m, got -1.0"]
    assert data["actuator"] == {"bore": -1.0}
    s = sc.from_dict(minimal_dict(), overrides=["load.mass=3"])
    assert s.load.mass == 3.0
    with pytest.raises(ScenarioError):
        sc.from_dict(["not", "a", "mapping"])  # type: ignore[arg-type]


# ---------------------------------------------------------------------- table files


def test_table_profiles(tmp_path):
    (tmp_path / "motion.csv").write_text("t,value\n0,0.1\n1,0.15\n2,0.1\n")
    text = MINIMAL.replace("{type: sine, amplitude: 0.05, frequency: 0.5, offset: 0.1}",
                           "{type: table, file: motion.csv}")
    f = tmp_path / "scenario.yaml"
    f.write_text(text)
    s = sc.load(f)
    assert s.human.motion.file == "motion.csv"
    assert sc.load(f, ["human.motion.file=motion.csv"]) == s
    # a copy elsewhere works with its tables copied next to it (table_files)
    other = tmp_path / "elsewhere"
    (other / "tables").mkdir(parents=True)
    (other / "scenario.yaml").write_text(sc.dump(s, tables_dir="tables"))
    for rel, src in sc.table_files(s, "tables").items():
        (other / rel).write_bytes(src.read_bytes())
    assert sc.load(other / "scenario.yaml").human.motion.file == "tables/0-motion.csv"
    # missing and unsorted tables name the field
    problems = errors_of(text.replace("motion.csv", "missing.csv"), base_dir=tmp_path)
    assert any("human.motion.file: cannot read table file" in p for p in problems)
    (tmp_path / "bad.csv").write_text("0,0.1\n2,0.2\n1,0.3\n")
    problems = errors_of(text.replace("motion.csv", "bad.csv"), base_dir=tmp_path)
    assert any("human.motion.file:" in p and "strictly increasing" in p for p in problems)
    problems = errors_of(MINIMAL.replace("type: force_scaling, rho: 4.0",
                                         "type: open_loop, command: {type: table, file: no.csv}"),
                         base_dir=tmp_path)
    assert any("controller.command.file:" in p for p in problems)


# ------------------------------------------------------------------------- overrides


def test_set_overrides_parse_yaml_scalars():
    s = sc.loads(MINIMAL, overrides=["actuator.heat_transfer.K=2.0",
                                     "simulation.control_rate=null",
                                     "supply.p=7e5", "description=hello", "controller.rho=2"])
    assert s.actuator.heat_transfer.K == 2.0
    assert s.simulation.control_rate is None
    assert s.supply.p == 7e5 and s.description == "hello" and s.controller.rho == 2.0
    s = sc.loads(MINIMAL, overrides=["actuator.heat_transfer.model=adiabatic"])
    assert s.actuator.heat_transfer == sc.AdiabaticHeat()
    s = sc.loads(MINIMAL, overrides=["controller={type: closed}"])
    assert s.controller.type == "closed"


def test_set_overrides_list_index():
    text = MINIMAL + "environment: [{model: free}, {model: wall, position: 0.1, stiffness: 1e5}]\n"
    s = sc.loads(text, overrides=["environment.1.stiffness=1e6"])
    assert s.environment[1].stiffness == 1e6
    s = sc.loads(MINIMAL + "environment: {model: wall, position: 0.1, stiffness: 1e5}\n",
                 overrides=["environment.0.stiffness=2e5"])
    assert s.environment[0].stiffness == 2e5
    s = sc.loads(MINIMAL, overrides=["environment.0.model=wall", "environment.0.position=0.1",
                                     "environment.0.stiffness=3"])
    assert s.environment == (sc.WallEnvironment(position=0.1, stiffness=3.0),)
    s = sc.loads(MINIMAL + "controllers: [{type: closed}, {type: force_scaling}]\n",
                 overrides=["controllers.1.rho=7"])
    assert s.controllers[1].rho == 7.0


def test_apply_overrides_copy():
    data = minimal_dict()
    new = sc.apply_overrides(data, ["load.mass=4"])
    assert "load" not in data and new["load"] == {"mass": 4}
    with pytest.raises(ScenarioError):
        sc.apply_overrides(data, ["human.model.x=1"])


# ----------------------------------------------------------------------- controllers


def test_controller_selection():
    s = sc.loads(MINIMAL + "controllers: [{type: closed}, {type: force_scaling, rho: 2.0}]\n")
    assert [c.type for c in sc.controller_configs(s)] == ["closed", "force_scaling"]
    cfg = sc.controller_by_name(s, "force_scaling")
    assert cfg.rho == 2.0
    t = sc.with_controller(s, cfg)
    assert t.controller.rho == 2.0 and t.source == s.source and t.base_dir == s.base_dir
    assert sc.loads(sc.dump(t)) == t
    s = sc.loads(MINIMAL)
    assert sc.controller_by_name(s, "closed").type == "closed"
    assert sc.controller_by_name(s, "force_scaling") == s.controller
    with pytest.raises(ScenarioError, match="unknown controller 'nope'"):
        sc.controller_by_name(s, "nope")
    with pytest.raises(ScenarioError, match="command"):
        sc.controller_by_name(s, "open_loop")
    with pytest.raises(ScenarioError, match="controller.virtual_mass"):
        sc.with_controller(s, {"type": "force_scaling", "virtual_mass": -5.0})
    with pytest.raises(ScenarioError, match="controller.rho"):
        sc.with_controller(s, {"type": "force_scaling", "rho": -5.0})
    with pytest.raises(ScenarioError, match="listed twice"):
        sc.loads(MINIMAL + "controllers: [{type: closed}, {type: closed}]\n")


# ---------------------------------------------------------------- property: round trip

pos = dict(allow_nan=False, allow_infinity=False)


@st.composite
def scenarios(draw) -> dict:
    amb_p = draw(st.floats(1e3, 2e5, **pos))
    stroke = draw(st.floats(1e-3, 2.0, **pos))
    mass = draw(st.floats(1e-2, 100.0, **pos))
    heat = draw(st.one_of(
        st.builds(lambda k: {"model": "conductive", "K": k}, st.floats(0.0, 100.0, **pos)),
        st.just({"model": "adiabatic"}),
        st.just({"model": "isothermal"}),
        st.builds(lambda h: {"model": "wall", "h": h}, st.floats(0.0, 1e3, **pos))))
    initial_T = None if heat["model"] == "isothermal" else draw(
        st.one_of(st.none(), st.floats(1.0, 1e3, **pos)))
    valve = draw(st.one_of(
        st.fixed_dictionaries({
            "model": st.just("orifice"),
            "Cf": st.floats(0.0, 1.0, exclude_min=True, **pos),
            "area_max": st.floats(1e-9, 1e-3, **pos),
            "p_critical": st.one_of(st.none(), st.floats(0.0, 1.0, exclude_min=True,
                                                         exclude_max=True, **pos)),
            "time_constant": st.one_of(st.just(0.0),  # 0 or a lag the integrator can step
                                       st.floats(limits.MIN_SPOOL_LAG, 1.0, **pos))}),
        st.fixed_dictionaries({
            "model": st.just("iso6358"),
            "C": st.floats(1e-12, 1e-6, **pos),
            "b": st.floats(0.0, 1.0, exclude_max=True, **pos)})))
    env_model = st.one_of(
        st.just({"model": "free"}),
        st.fixed_dictionaries({"model": st.just("wall"), "position": st.floats(-1, 1, **pos),
                               "stiffness": st.floats(1.0, 1e8, **pos),
                               "damping": st.floats(0.0, 1e4, **pos)}),
        st.fixed_dictionaries({"model": st.just("spring"), "stiffness": st.floats(0, 1e6, **pos),
                               "rest": st.floats(-1, 1, **pos)}),
        st.fixed_dictionaries({"model": st.just("mass"), "mass": st.floats(1e-3, 100, **pos),
                               "gravity": st.floats(-20, 20, **pos)}))
    return {
        "name": draw(st.from_regex(r"[a-z0-9_-]{1,12}", fullmatch=True)),
        "description": draw(st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)),
                                    max_size=20)),
        "ambient": {"p": amb_p, "T": draw(st.floats(1.0, 1e3, **pos))},
        "supply": {"p": amb_p * (1.0 + draw(st.floats(1e-6, 100.0, **pos))),
                   "T": draw(st.floats(1.0, 1e3, **pos))},
        "gas": {"R": draw(st.floats(1.0, 1e4, **pos)),
                "gamma": draw(st.floats(1.0, 2.0, exclude_min=True, **pos))},
        "actuator": {
            "bore": draw(st.floats(1e-4, 1.0, **pos)),
            "atmosphere_area": draw(st.one_of(st.none(), st.floats(1e-6, 1.0, **pos))),
            "stroke": stroke,
            "dead_length": draw(st.floats(1e-5, 1.0, **pos)),
            "heat_transfer": heat,
            "friction": {"viscous": draw(st.floats(0.0, 1e3, **pos)),
                         "coulomb": draw(st.floats(0.0, 1e3, **pos)),
                         "coulomb_velocity": draw(st.floats(1e-6, 1.0, **pos))},
            "end_stop": {"stiffness": draw(st.floats(1.0, 1e9, **pos)),
                         "damping": draw(st.floats(0.0, 1e5, **pos))},
            "initial": {"x": stroke * draw(st.floats(0.0, 1.0, **pos)),
                        "v": draw(st.floats(-10, 10, **pos)),
                        "p": min(draw(st.floats(1.0, 1e7, **pos)), amb_p),  # <= supply.p
                        "T": initial_T}},
        "valve": valve,
        "load": {"mass": mass},
        "human": {"model": "impedance", "stiffness": draw(st.floats(0.0, 1e5, **pos)),
                  "damping": draw(st.floats(0.0, 1e3, **pos)),
                  "motion": {"type": "sine", "amplitude": draw(st.floats(-1, 1, **pos)),
                             "frequency": draw(st.floats(0.0, 100.0, **pos))}},
        "environment": draw(st.one_of(env_model, st.lists(env_model, min_size=1, max_size=3))),
        "controller": {"type": "force_scaling", "rho": draw(st.floats(0.0, 50.0, **pos)),
                       "virtual_mass": -mass * draw(st.floats(-10.0, 0.99, **pos))},
        "simulation": {"duration": draw(st.floats(1e-3, 100.0, **pos)),
                       "output_rate": draw(st.floats(1.0, 1e5, **pos)),
                       "control_rate": draw(st.one_of(st.none(), st.floats(1.0, 1e5, **pos))),
                       "rtol": draw(st.floats(0.0, 1e-2, exclude_min=True, **pos))},
        "monitor": {"storage": draw(st.sampled_from(["exergy", "adiabatic", "isothermal"])),
                    "tolerance": draw(st.floats(0.0, 1.0, **pos))},
    }


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_property_valid_values_validate_and_round_trip(data):
    s = sc.from_dict(data)
    assert s.actuator.bore == data["actuator"]["bore"]
    assert s.supply.p == data["supply"]["p"]
    text = sc.dump(s)
    t = sc.loads(text)
    assert t == s
    assert sc.dump(t) == text
    assert sc.from_dict(sc.to_dict(s)) == s


# ---------------------------------------------------------------- every problem at once

CROSS_CASES = {
    # field: (bad value of an unrelated field, cross-field problem that must still be found)
    "supply-below-ambient": ({"supply": {"p": 9.0e4}}, "supply.p: must be > ambient.p"),
    "initial-x-outside-stroke": ({"actuator": {"initial": {"x": 0.5}}}, "actuator.initial.x: must be within the stroke"),
    "ML-not-positive": ({"controller": {"type": "force_scaling", "rho": 4.0, "virtual_mass": -3.0}},
                        "controller.virtual_mass: load.mass + controller.virtual_mass"),
}


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(a[k], v) if isinstance(v, dict) and isinstance(a.get(k), dict) else v
    return out


@pytest.mark.parametrize("case", list(CROSS_CASES))
def test_cross_field_problems_are_reported_beside_field_errors(case):
    extra, expected = CROSS_CASES[case]
    data = _merge(minimal_dict(load={"mass": -1.0} if case != "ML-not-positive" else {"mass": 2.0},
                               gas={"gamma": 0.5}), extra)
    with pytest.raises(ScenarioError) as err:
        sc.from_dict(data)
    text = "\n".join(err.value.problems)
    assert "gas.gamma" in text            # the field error ...
    assert expected in text               # ... and the cross-field problem, at once


def test_no_cross_field_problem_is_made_up_by_a_default():
    # supply.p is invalid (not a number): its default must not be held against initial.p
    data = minimal_dict(supply={"p": "high"}, actuator={"initial": {"p": 7.0e5}})
    with pytest.raises(ScenarioError) as err:
        sc.from_dict(data)
    problems = err.value.problems
    assert any("supply.p" in p and "expected a number" in p for p in problems)
    assert not any("actuator.initial.p" in p for p in problems), problems


def test_an_unlisted_controller_takes_the_tasks_amplification():
    """``hpa run/compare --controller(s) NAME`` with NAME not in ``controllers:``: its
    defaults, but the scenario's rho and virtual mass, so compared controllers amplify alike;
    a listed entry keeps its own."""
    text = BASE_YAML_FOR_CONTROLLERS + "controllers: [{type: pi_force, rho: 7.0}]\n"
    s = sc.loads(text)
    unlisted = sc.controller_by_name(s, "passive_force_scaling")
    assert (unlisted.rho, unlisted.virtual_mass) == (3.0, 0.5)
    assert sc.controller_by_name(s, "pi_force").rho == 7.0
    assert sc.controller_by_name(s, "closed").type == "closed"  # has neither key


BASE_YAML_FOR_CONTROLLERS = """\
name: t
human: {model: impedance, motion: {type: sine, amplitude: 0.05, frequency: 0.5, offset: 0.1}}
controller: {type: force_scaling, rho: 3.0, virtual_mass: 0.5}
"""
