"""Bad input through the real command line: ``hpa validate`` and ``hpa run``.

Every case of :data:`CASES` is one bad scenario (or bad ``--set`` / ``--controller``)
and must give exit code 2, no traceback, a message naming the field path (and, where
there is one, the suggestion), and write nothing: the ``--out`` folder is not created and
no temporary sibling is left behind.

The cases run in-process through :func:`amplifier.cli.main` (fast); a few also run as
``python -m amplifier`` subprocesses. ``docs/troubleshooting.md`` shows the same list as
a table; regenerate it with ``python tests/test_cli_errors.py > /tmp/table.md``.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from amplifier import cli

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "troubleshooting.md"

HUMAN = "human: {model: impedance, motion: {type: sine, amplitude: 0.05, frequency: 0.5, offset: 0.1}}\n"
FORCE_HUMAN = "human: {model: force, force: {type: constant, value: 10.0}}\n"
CTRL = "controller: {type: force_scaling, rho: 4.0}\n"
GOOD = "name: t\n" + HUMAN + CTRL


def table_human(file: str) -> str:
    return f"name: t\nhuman: {{model: force, force: {{type: table, file: {file}}}}}\ncontroller: {{type: closed}}\n"


@dataclass(frozen=True)
class Case:
    """One bad input: scenario text (or bytes), extra files, CLI arguments, expectations."""

    id: str
    group: str
    text: str | bytes
    expect: tuple[str, ...]
    meaning: str
    args: tuple[str, ...] = ()
    files: dict = field(default_factory=dict)
    commands: tuple[str, ...] = ("validate", "run")
    missing_file: bool = False
    shown: str = ""
    """How the docs table shows the input (default: the lines that differ from GOOD)."""


def C(id, group, text, expect, meaning, **kw) -> Case:  # noqa: N802 - a table row
    return Case(id, group, text, tuple([expect] if isinstance(expect, str) else expect), meaning, **kw)


CASES: list[Case] = [
    # --- YAML itself
    C("yaml-unclosed-flow", "YAML syntax", "name: t\nhuman: {model: force\n",
      ["scenario.yaml:3: invalid YAML", "expected ',' or '}'"],
      "a `{...}` or `[...]` is not closed; the line is where the parser gave up"),
    C("yaml-bad-indent", "YAML syntax", "name: t\n  human: x\n", ["scenario.yaml:2: invalid YAML"],
      "indentation that YAML cannot read"),
    C("yaml-tab", "YAML syntax", "name: t\nhuman:\n\tmodel: force\n",
      ["invalid YAML", "tabs are not allowed in YAML indentation"],
      "a tab in the indentation: YAML allows spaces only"),
    C("yaml-duplicate-key", "YAML syntax", GOOD + "name: u\n",
      "scenario.yaml:4: name: duplicate key (first given at line 1)",
      "the same key twice in one mapping; YAML would silently keep the last"),
    C("yaml-duplicate-nested-key", "YAML syntax", GOOD + "actuator: {bore: 0.04, bore: 0.05}\n",
      "actuator.bore: duplicate key", "the same key twice inside a section"),
    C("yaml-not-a-mapping", "YAML syntax", "- 1\n- 2\n", "expected a mapping at the top level, got a list",
      "the document must be one mapping of sections"),
    C("yaml-empty", "YAML syntax", "", "the scenario is empty",
      "an empty file (or only comments)"),
    C("yaml-python-tag", "YAML syntax", GOOD + "description: !!python/object/apply:os.system ['ls']\n",
      ["description: the tag !!python/object/apply:os.system is refused",
       "never evaluated as code"],
      "object-constructing tags are refused: a scenario is data, never code"),
    C("yaml-python-name-tag", "YAML syntax", GOOD + "description: !!python/name:os.system ''\n",
      "description: the tag !!python/name:os.system is refused", "the same for any python/ tag"),
    C("yaml-unknown-tag", "YAML syntax", GOOD + "description: !include other.yaml\n",
      "description: the tag !include is not a plain YAML type",
      "custom tags (`!include`, ...) are not supported"),
    C("yaml-alias-loop", "YAML syntax", GOOD + "description: &a [*a]\n",
      "description.0: an alias refers to the mapping or list that contains it",
      "a recursive alias"),
    C("file-not-utf8", "YAML syntax", b"name: t\ndescription: \xff\xfe\n", "not UTF-8 text",
      "the file is not UTF-8 text"),
    C("file-missing", "YAML syntax", "", "no such file", "the scenario file does not exist",
      missing_file=True),
    # --- unknown keys
    C("unknown-key", "unknown keys", GOOD + "actuator: {bor: 0.04}\n",
      "scenario.yaml:4: actuator.bor: unknown key; did you mean 'bore'?",
      "a misspelt key: the message suggests the closest valid one"),
    C("unknown-section", "unknown keys", GOOD + "simulaton: {duration: 1.0}\n",
      "simulaton: unknown key; did you mean 'simulation'?", "a misspelt section"),
    C("unknown-controller-key", "unknown keys", "name: t\n" + HUMAN + "controller: {type: force_scaling, roh: 2.0}\n",
      "controller.roh: unknown key; did you mean 'rho'?",
      "each controller has its own keys (`hpa list` shows the controllers)"),
    C("unknown-key-no-suggestion", "unknown keys", GOOD + "load: {weight_in_pounds: 3}\n",
      ["load.weight_in_pounds: unknown key", "valid keys are 'mass'"],
      "nothing close: the valid keys are listed"),
    # --- wrong types
    C("type-string-for-number", "wrong types", GOOD + "load: {mass: heavy}\n",
      "load.mass: expected a number, got 'heavy'", "a number was expected"),
    C("type-bool-for-number", "wrong types", GOOD + "load: {mass: true}\n",
      "load.mass: expected a number, got true", "booleans are not numbers"),
    C("type-number-for-section", "wrong types", GOOD + "actuator: 5\n",
      "actuator: expected a mapping, got 5", "a section must be a mapping"),
    C("type-number-for-name", "wrong types", "name: 123\n" + HUMAN + CTRL,
      "name: expected a string, got 123", "the name is a string"),
    C("name-pattern", "wrong types", "name: Paper Sinusoid\n" + HUMAN + CTRL,
      "name: must match [a-z0-9_-]+", "names are lower-case letters, digits, `_` and `-` (used as folder names)"),
    C("type-environment", "wrong types", GOOD + "environment: 3\n",
      "environment: expected an environment mapping or a list of them",
      "`environment` is one model or a list of models"),
    # --- missing fields
    C("missing-human", "missing fields", "name: t\n" + CTRL,
      "human: required field missing (a mapping with model: impedance | force)",
      "`name`, `human` and `controller` have no defaults", shown="(no human:)"),
    C("missing-controller", "missing fields", "name: t\n" + HUMAN, "controller: required field missing",
      "no controller given", shown="(no controller:)"),
    C("missing-name", "missing fields", HUMAN + CTRL, "name: required field missing", "no name given",
      shown="(no name:)"),
    C("missing-motion", "missing fields", "name: t\nhuman: {model: impedance}\n" + CTRL,
      "human.motion: required field missing", "an impedance human needs the motion it tracks"),
    C("missing-wall-stiffness", "missing fields", GOOD + "environment: {model: wall, position: 0.1}\n",
      "environment.stiffness: required field missing", "a wall needs a stiffness"),
    C("missing-controller-type", "missing fields", "name: t\n" + HUMAN + "controller: {rho: 4.0}\n",
      "controller.type: required field missing; must be one of 'closed', 'energy_tank', "
      "'force_scaling'",
      "a controller is chosen by `type`"),
    # --- non-finite numbers
    C("nonfinite-inf", "non-finite numbers", GOOD + "actuator: {bore: .inf}\n",
      "actuator.bore: must be a finite number, got inf", "`.inf` is not a size"),
    C("nonfinite-nan", "non-finite numbers", GOOD + "load: {mass: .nan}\n",
      "load.mass: must be a finite number, got nan", "`.nan` is never a valid value"),
    C("nonfinite-negative-inf", "non-finite numbers", GOOD + "supply: {p: -.inf}\n",
      "supply.p: must be a finite number, got -inf", "nor is `-.inf`"),
    C("nonfinite-profile", "non-finite numbers", "name: t\nhuman: {model: force, force: {type: constant, value: .inf}}\n" + CTRL,
      "human.force.value: must be a finite number", "profiles need finite numbers too"),
    # --- physical ranges
    C("negative-bore", "physical ranges", GOOD + "actuator: {bore: -0.04}\n",
      "scenario.yaml:4: actuator.bore: must be > 0 m, got -0.04", "sizes are positive"),
    C("negative-stroke", "physical ranges", GOOD + "actuator: {stroke: -0.2}\n",
      "actuator.stroke: must be > 0 m, got -0.2", "the stroke is positive"),
    C("zero-dead-length", "physical ranges", GOOD + "actuator: {dead_length: 0}\n",
      "actuator.dead_length: must be > 0 m, got 0",
      "a dead volume of 0 lets the chamber volume reach 0 (infinite pressure)"),
    C("negative-mass", "physical ranges", GOOD + "load: {mass: -1.0}\n",
      "load.mass: must be > 0 kg, got -1.0", "masses are positive"),
    C("zero-env-mass", "physical ranges", GOOD + "environment: {model: mass, mass: 0}\n",
      "environment.mass: must be > 0 kg, got 0", "a carried mass is positive"),
    C("supply-below-ambient", "physical ranges", GOOD + "supply: {p: 9.0e4}\n",
      "supply.p: must be > ambient.p (101325 Pa), got 90000.0",
      "the supply must be above the atmosphere, or nothing flows in"),
    C("zero-ambient-temperature", "physical ranges", GOOD + "ambient: {T: 0}\n",
      "ambient.T: must be > 0 K, got 0", "temperatures are absolute, in K: > 0"),
    C("negative-initial-temperature", "physical ranges", GOOD + "actuator: {initial: {T: -10.0}}\n",
      "actuator.initial.T: must be > 0 K, got -10.0", "a temperature in degrees C instead of K?"),
    C("zero-supply-temperature", "physical ranges", GOOD + "supply: {T: 0.0}\n",
      "supply.T: must be > 0 K, got 0.0", "the supply temperature is absolute"),
    C("initial-x-above-stroke", "physical ranges", GOOD + "actuator: {initial: {x: 0.3}}\n",
      "actuator.initial.x: must be within the stroke, 0 <= x <= actuator.stroke (0.2 m), got 0.3",
      "the piston starts outside the cylinder"),
    C("initial-x-negative", "physical ranges", GOOD + "actuator: {initial: {x: -0.01}}\n",
      "actuator.initial.x: must be within the stroke", "x is measured from the cap end, 0 <= x"),
    C("valve-cf-zero", "physical ranges", GOOD + "valve: {Cf: 0}\n", "valve.Cf: must be > 0, got 0",
      "the discharge coefficient is in (0, 1]"),
    C("valve-cf-above-one", "physical ranges", GOOD + "valve: {Cf: 1.5}\n",
      "valve.Cf: must be <= 1, got 1.5", "no orifice passes more than the ideal flow"),
    C("valve-area-zero", "physical ranges", GOOD + "valve: {area_max: 0.0}\n",
      "valve.area_max: must be > 0 m^2, got 0.0", "a valve that never opens"),
    C("negative-friction", "physical ranges", GOOD + "actuator: {friction: {viscous: -5.0}}\n",
      "actuator.friction.viscous: must be >= 0 N s/m, got -5.0", "friction only dissipates"),
    C("gamma-one", "physical ranges", GOOD + "gas: {gamma: 1.0}\n", "gas.gamma: must be > 1, got 1.0",
      "the heat-capacity ratio of a gas is > 1"),
    C("zero-output-rate", "physical ranges", GOOD + "simulation: {output_rate: 0}\n",
      "simulation.output_rate: must be > 0 Hz, got 0", "rates are positive"),
    C("negative-duration", "physical ranges", GOOD + "simulation: {duration: -1.0}\n",
      "simulation.duration: must be > 0 s, got -1.0", "the run must last"),
    C("rtol-too-loose", "physical ranges", GOOD + "simulation: {rtol: 0.1}\n",
      "simulation.rtol: must be <= 0.01, got 0.1", "tolerances looser than 1e-2 give meaningless books"),
    C("initial-p-zero", "physical ranges", GOOD + "actuator: {initial: {p: 0}}\n",
      "actuator.initial.p: must be > 0 Pa, got 0",
      "absolute pressure: > 0 (below ambient is fine: a partial vacuum)"),
    # --- inconsistent combinations
    C("ml-not-positive", "inconsistent combinations",
      "name: t\n" + FORCE_HUMAN + "controller: {type: force_scaling, virtual_mass: -2.0}\n",
      "controller.virtual_mass: load.mass + controller.virtual_mass (ML = Mp + Mv) must be > 0 kg",
      "a virtual mass may be negative, but the locked system ML = Mp + Mv must keep a positive mass"),
    C("initial-p-above-supply", "inconsistent combinations",
      GOOD + "supply: {p: 3.0e5}\nactuator: {initial: {p: 4.0e5}}\n",
      "actuator.initial.p: must be <= supply.p (300000 Pa)",
      "the valve can never fill the chamber above the supply pressure"),
    C("isothermal-initial-temperature", "inconsistent combinations",
      GOOD + "actuator: {heat_transfer: {model: isothermal}, initial: {T: 300.0}}\n",
      "actuator.initial.T: with heat_transfer isothermal must equal ambient.T",
      "an isothermal chamber is at the ambient temperature"),
    C("ramp-backwards", "inconsistent combinations",
      "name: t\nhuman: {model: force, force: {type: ramp, start: 0, end: 1, t_start: 1, t_end: 0.5}}\n" + CTRL,
      "human.force: t_end must be > t_start", "a ramp ends after it starts"),
    C("controllers-duplicate", "inconsistent combinations",
      GOOD + "controllers: [{type: closed}, {type: closed}]\n",
      "controllers.1.type: controller 'closed' is listed twice",
      "`hpa compare` names run folders after the controllers"),
    C("controllers-empty", "inconsistent combinations", GOOD + "controllers: []\n",
      "controllers: expected a non-empty list of controller mappings", "an empty comparison"),
    # --- choices
    C("unknown-controller", "choices", "name: t\n" + HUMAN + "controller: {type: force_scalin}\n",
      "controller.type: unknown controller 'force_scalin'; did you mean 'force_scaling'?",
      "`hpa list` shows the registered controllers"),
    C("unknown-heat-model", "choices", GOOD + "actuator: {heat_transfer: {model: radiative}}\n",
      "actuator.heat_transfer.model: must be one of 'conductive', 'adiabatic', 'isothermal', 'wall'",
      "the heat-transfer models"),
    C("unknown-profile-type", "choices", GOOD.replace("type: sine", "type: sin"),
      "human.motion.type: must be one of 'constant', 'sine', 'step', 'ramp', 'chirp', 'table', got 'sin'",
      "the profile types"),
    C("unknown-environment", "choices", GOOD + "environment: {model: wal, position: 0.1}\n",
      "environment.model: must be one of 'free', 'wall', 'spring', 'mass', got 'wal'",
      "the environment models"),
    C("unknown-storage", "choices", GOOD + "monitor: {storage: exergie}\n",
      "monitor.storage: must be one of 'exergy', 'adiabatic', 'isothermal'", "the storage functions"),
    C("unknown-method", "choices", GOOD + "simulation: {method: euler}\n",
      "simulation.method: must be one of 'rk4', 'dopri5', got 'euler'",
      "the integrators of a hold interval (README, Speed)"),
    # --- profile tables
    C("table-missing", "profile tables", table_human("nope.csv"),
      "human.force.file: cannot read table file", "the CSV is looked up next to the scenario"),
    C("table-empty", "profile tables", table_human("empty.csv"),
      "human.force.file: empty.csv: the table is empty", "a header and no rows",
      files={"empty.csv": "t,value\n"}),
    C("table-unsorted", "profile tables", table_human("unsorted.csv"),
      "human.force.file: unsorted.csv: times must be strictly increasing, row 3 has t = 1.0 after 2.0",
      "the times of a table increase strictly", files={"unsorted.csv": "t,value\n0,1\n2,1\n1,0\n"}),
    C("table-not-numbers", "profile tables", table_human("words.csv"),
      "human.force.file: words.csv line 3, column 1: not a number", "only the first line may be a header; the message never shows the line itself",
      files={"words.csv": "t,value\n0,1\nsoon,2\n"}),
    C("table-nan", "profile tables", table_human("nan.csv"),
      "human.force.file: nan.csv: non-finite numbers in the table", "NaN or inf in a table",
      files={"nan.csv": "t,value\n0,1\n1,nan\n"}),
    C("table-three-columns", "profile tables", table_human("wide.csv"),
      "human.force.file: wide.csv line 2: expected 2 columns t,value, got 3", "a table has two columns",
      files={"wide.csv": "t,value\n0,1,2\n"}),
    # --- overrides and options
    C("set-unknown-path", "--set and options", GOOD, "actuator.bor: unknown key; did you mean 'bore'? (from --set actuator.bor=0.05)",
      "an override is checked like the file; the message names the override", args=("--set", "actuator.bor=0.05")),
    C("set-no-equals", "--set and options", GOOD, "--set 'actuator.bore': expected PATH=VALUE",
      "an override is PATH=VALUE", args=("--set", "actuator.bore")),
    C("set-bad-yaml", "--set and options", GOOD, "actuator.bore: cannot parse the value",
      "the value is parsed as YAML", args=("--set", "actuator.bore=[1")),
    C("set-through-scalar", "--set and options", GOOD, "name is 't', not a mapping: cannot set 'x' inside it",
      "the path runs through a value that is not a section", args=("--set", "name.x=1")),
    C("set-out-of-range", "--set and options", GOOD, "actuator.bore: must be > 0 m, got -1 (from --set actuator.bore=-1)",
      "overridden values are range-checked", args=("--set", "actuator.bore=-1")),
    C("set-empty-path", "--set and options", GOOD, "--set =3: the path '' has an empty part",
      "no path", args=("--set", "=3")),
    C("set-python-tag", "--set and options", GOOD, ["actuator.bore: cannot parse the value", "is refused"],
      "tags are refused in overrides too", args=("--set", "actuator.bore=!!python/object/apply:os.system [ls]")),
    C("set-non-finite", "--set and options", GOOD, "load.mass: must be a finite number, got inf (from --set load.mass=.inf)",
      "non-finite overrides", args=("--set", "load.mass=.inf")),
    C("set-index-out-of-range", "--set and options", GOOD, "environment.3: index 3 out of range",
      "list entries are numbered from 0", args=("--set", "environment.3.model=wall")),
    C("controller-option-unknown", "--set and options", GOOD, "--controller: unknown controller 'close'; did you mean 'closed'?",
      "`hpa run --controller NAME` takes a registered name", args=("--controller", "close"),
      commands=("run",)),
]


def _prepare(case: Case, folder: Path) -> Path:
    path = folder / "scenario.yaml"
    if not case.missing_file:
        if isinstance(case.text, bytes):
            path.write_bytes(case.text)
        else:
            path.write_text(case.text, encoding="utf-8")
    for name, text in case.files.items():
        (folder / name).write_text(text, encoding="utf-8")
    return path


def _argv(case: Case, command: str) -> list[str]:
    argv = [command, "scenario.yaml", *case.args]
    if command == "run":
        argv += ["--out", "out", "--no-plots"]
    return argv


def test_enough_distinct_cases():
    assert len(CASES) >= 40
    assert len({c.id for c in CASES}) == len(CASES)
    assert len({(c.text, c.args) for c in CASES}) == len(CASES) - 1  # file-missing has no text


@pytest.mark.parametrize("command", ["validate", "run"])
@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case, command, tmp_path, monkeypatch, capsys):
    if command not in case.commands:
        pytest.skip(f"{case.id} is an option of {', '.join(case.commands)} only")
    monkeypatch.chdir(tmp_path)
    _prepare(case, tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    code = cli.main(_argv(case, command))
    out, err = capsys.readouterr()
    assert code == 2, f"exit code {code}; stderr:\n{err}"
    assert "Traceback" not in err and "Traceback" not in out
    for text in case.expect:
        assert text in err, f"expected {text!r} in:\n{err}"
    assert err.strip(), "no message"
    assert all(line.startswith(("scenario.yaml", "hpa ")) for line in err.splitlines()), err
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == before, "something was written"
    if command == "validate":
        assert out == ""  # nothing half-printed on stdout


def test_many_problems_reported_at_once(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "scenario.yaml").write_text(
        GOOD + "actuator: {bore: -0.04, stroke: .nan, bor: 1}\nload: {mass: heavy}\n")
    assert cli.main(["validate", "scenario.yaml"]) == 2
    err = capsys.readouterr().err
    for text in ("actuator.bore:", "actuator.stroke:", "actuator.bor:", "load.mass:"):
        assert text in err
    assert len(err.splitlines()) == 4


def test_debug_flag_shows_no_traceback_for_bad_input(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "scenario.yaml").write_text(GOOD + "load: {mass: -1}\n")
    assert cli.main(["--debug", "run", "scenario.yaml", "--out", "out"]) == 2
    assert "Traceback" not in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


SUBPROCESS_CASES = ["yaml-python-tag", "unknown-key", "initial-p-above-supply", "set-unknown-path"]


@pytest.mark.parametrize("case_id", SUBPROCESS_CASES)
def test_bad_input_console(case_id, tmp_path):
    """The same through a real process (``python -m amplifier`` is ``hpa``)."""
    case = next(c for c in CASES if c.id == case_id)
    _prepare(case, tmp_path)
    for command in case.commands:
        proc = subprocess.run([sys.executable, "-m", "amplifier", *_argv(case, command)],
                              cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2, proc.stderr
        assert "Traceback" not in proc.stderr
        assert all(t in proc.stderr for t in case.expect), proc.stderr
        assert not (tmp_path / "out").exists()


def test_existing_run_folder_needs_overwrite(tmp_path, monkeypatch, capsys):
    """An existing run folder is bad input without --overwrite, and stays untouched;
    --overwrite replaces it, but never a folder holding files hpa did not write."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "scenario.yaml").write_text(
        "name: t\n" + FORCE_HUMAN + "controller: {type: closed}\nsimulation: {duration: 0.02}\n")
    assert cli.main(["run", "scenario.yaml", "--out", "out", "--no-plots"]) == 0
    (tmp_path / "out" / "report.json").write_text("previous run")
    capsys.readouterr()
    assert cli.main(["run", "scenario.yaml", "--out", "out", "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert "run folder exists" in err and "pass --overwrite" in err and "Traceback" not in err
    assert (tmp_path / "out" / "report.json").read_text() == "previous run"
    assert cli.main(["run", "scenario.yaml", "--out", "out", "--no-plots", "--overwrite"]) == 0
    assert (tmp_path / "out" / "report.json").read_text() != "previous run"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "scenario.yaml"]
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "keep.txt").write_text("a user's file")
    capsys.readouterr()
    assert cli.main(["run", "scenario.yaml", "--out", "mine", "--no-plots", "--overwrite"]) == 2
    err = capsys.readouterr().err
    assert "did not write" in err and "--overwrite" not in err.split(":", 2)[2]
    assert [p.name for p in (tmp_path / "mine").iterdir()] == ["keep.txt"]


def test_troubleshooting_lists_every_case():
    text = DOC.read_text(encoding="utf-8")
    missing = [c.id for c in CASES if f"`{c.id}`" not in text]
    assert not missing, (f"docs/troubleshooting.md lacks {missing}; regenerate the table with "
                         f"`python tests/test_cli_errors.py`")


# ---------------------------------------------------------------- the docs table


def render_table() -> str:
    """The Markdown table of docs/troubleshooting.md, with the real messages."""
    import contextlib
    import io
    import os
    import tempfile

    rows = ["| case | input | message (`hpa validate`, exit code 2) | what it means |",
            "|---|---|---|---|"]
    group = None
    for case in CASES:
        with tempfile.TemporaryDirectory() as d:
            folder = Path(d)
            _prepare(case, folder)
            err = io.StringIO()
            cwd = os.getcwd()
            os.chdir(folder)
            try:
                with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                    cli.main(_argv(case, case.commands[0]))
            finally:
                os.chdir(cwd)
            message = err.getvalue().strip().replace(str(folder.resolve()), "<dir>").replace(d, "<dir>")
        if case.group != group:
            group = case.group
            rows.append(f"| **{group}** | | | |")
        if case.shown:
            shown = case.shown
        elif case.missing_file:
            shown = "(no file)"
        elif isinstance(case.text, bytes):
            shown = "(bytes that are not UTF-8)"
        else:
            lines = [ln for ln in case.text.splitlines() if ln + "\n" not in (HUMAN, CTRL, FORCE_HUMAN)
                     and ln != "name: t"]
            shown = " ⏎ ".join(lines).replace("\t", "→")
        if case.args:
            shown = (shown + " " if shown and case.text != GOOD else "") + " ".join(case.args)
        cell = lambda s: s.replace("|", "\\|")  # noqa: E731
        rows.append(f"| `{case.id}` | `{cell(shown) or ' '}` | `{cell(message)}` | {cell(case.meaning)} |")
    return "\n".join(rows) + "\n"


if __name__ == "__main__":
    sys.stdout.write(render_table())


def test_a_closed_pipe_on_stdout_is_not_an_error():
    """``hpa scenarios | head -1``: the reader leaves early; hpa says nothing and exits 0."""
    import os
    import subprocess
    import sys

    r, w = os.pipe()
    os.close(r)  # every write to w now fails with EPIPE
    try:
        proc = subprocess.run([sys.executable, "-m", "amplifier", "scenarios"], stdout=w,
                              stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(w)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
