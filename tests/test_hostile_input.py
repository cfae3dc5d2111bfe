"""Hostile and mistaken input: every case is exit 2 with one line, no traceback, nothing written.

Covers the YAML 1.2 number rules (in files and in ``--set``), explicit tags and control
bytes, the limits of :mod:`amplifier.limits` (file sizes, FIFOs and devices, nesting,
list lengths, ``--set`` paths, sample counts, name length, sweep counts), table files
(their folder, their contents never echoed, a byte-order mark), the "not trusted" verdict
of a run whose exergy books do not close, and the controller options that must never
silently drop a ``--set`` or ``--vary`` value.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from amplifier import cli, limits, schema
from amplifier import scenario as sc
from amplifier.scenario_yaml import Dumper, parse_value

BASE = """\
name: t
human: {model: impedance, motion: {type: sine, amplitude: 0.05, frequency: 0.5, offset: 0.1}}
controller: {type: force_scaling, rho: 4.0}
"""

SHORT = ["--set", "simulation.duration=0.05"]


def hpa(capsys, *argv) -> tuple[int, str, str]:
    """Run the real command line in this process: ``(exit code, stdout, stderr)``."""
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def refused(capsys, *argv, expect: str) -> str:
    """``argv`` exits with 2 and one line on stderr that contains ``expect``; that line."""
    code, out, err = hpa(capsys, *argv)
    lines = err.strip().splitlines()
    assert code == 2, f"exit code {code}; stderr: {err}"
    assert "Traceback" not in err + out and "internal error" not in err
    assert len(lines) == 1, err
    assert expect in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """An empty working folder (the current one) with a valid scenario.yaml in it."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "scenario.yaml").write_text(BASE)
    return tmp_path


def write(folder: Path, extra: str) -> Path:
    f = folder / "scenario.yaml"
    f.write_text(BASE + extra)
    return f


def nothing_written(folder: Path) -> None:
    left = sorted(p.name for p in folder.iterdir()) if folder.exists() else []
    assert not [n for n in left if n == "runs" or n.startswith(".")], left


# ------------------------------------------------------------------ YAML 1.2 numbers


@pytest.mark.parametrize("text, value", [("010", 10.0), ("0o10", 8.0), ("0x10", 16.0),
                                         ("+2", 2.0), ("1e1", 10.0), ("2.", 2.0)])
def test_yaml_12_integers_in_a_file_and_in_set(folder, capsys, text, value):
    f = write(folder, f"load: {{mass: {text}}}\n")
    assert sc.load(f).load.mass == value
    assert sc.load(folder / "scenario.yaml", [f"load.mass={text}"]).load.mass == value
    code, out, _ = hpa(capsys, "validate", f)
    assert code == 0 and yaml.safe_load(out)["load"]["mass"] == value


@pytest.mark.parametrize("text", ["1:30", "1_000", "0b11", "yes", "on", "2001-01-01"])
def test_yaml_11_numbers_are_strings_so_a_number_field_refuses_them(folder, capsys, text):
    f = write(folder, f"simulation: {{duration: {text}}}\n")
    refused(capsys, "validate", f, expect=f"scenario.yaml:4: simulation.duration: expected a "
                                          f"number, got '{text}'")
    refused(capsys, "run", "scenario.yaml", "--set", f"simulation.duration={text}",
            expect="simulation.duration: expected a number")
    nothing_written(folder)


@pytest.mark.parametrize("text", ["yes", "no", "on", "off", "y", "Y"])
def test_only_true_and_false_are_booleans(folder, capsys, text):
    f = write(folder, f"sensors: {{temperature_measured: {text}}}\n")
    refused(capsys, "validate", f,
            expect=f"sensors.temperature_measured: expected true or false, got '{text}'")


@pytest.mark.parametrize("text", [".inf", "-.Inf", ".NAN"])
def test_yaml_12_infinities_and_nan_are_floats_and_refused_as_not_finite(folder, capsys, text):
    refused(capsys, "validate", write(folder, f"load: {{mass: {text}}}\n"),
            expect="load.mass: must be a finite number")


@given(st.integers(0, 10 ** 12), st.integers(1, 5))
def test_leading_zeros_are_decimal(n, zeros):
    assert parse_value("0" * zeros + str(n)) == n
    assert sc.loads(BASE.replace("rho: 4.0", f"rho: {'0' * zeros}{n % 1000}")).controller.rho \
        == n % 1000


@given(st.from_regex(r"\A(?:[0-9]{1,3}:[0-5][0-9]|[0-9]{1,3}_[0-9]{3}|yes|no|on|off|0o[0-7]+|"
                     r"0x[0-9a-f]+|[0-9]+)\Z"))
def test_dumped_strings_that_look_like_numbers_load_back_as_the_same_strings(text):
    """A description such as '010' or '1:30' survives dump and load (hpa validate output)."""
    s = sc.loads(BASE + f"description: '{text}'\n")
    assert s.description == text
    assert sc.loads(sc.dump(s)).description == text
    assert yaml.load(yaml.dump({"d": text}, Dumper=Dumper), Loader=yaml.SafeLoader)["d"] == text


# ------------------------------------------------------------------ tags and control bytes


@pytest.mark.parametrize("extra, expect", [
    ("load: {mass: !!int 'abc'}\n", "scenario.yaml:4: load.mass: the tag !!int needs an integer"),
    ("load:\n  mass: !!float 'abc'\n", "scenario.yaml:5: load.mass: the tag !!float needs a number"),
    ("sensors: {temperature_measured: !!bool 'yes'}\n", "the tag !!bool needs true or false"),
    ("description: !!binary aGk=\n", "scenario.yaml:4: description: the tag !!binary is not a plain"),
    ("description: !!timestamp 2001-01-01\n", "the tag !!timestamp is not a plain YAML type"),
])
def test_explicit_tags_that_do_not_fit_are_one_line_at_their_line(folder, capsys, extra, expect):
    refused(capsys, "validate", write(folder, extra), expect=expect)


def test_explicit_tag_in_set_names_the_override(folder, capsys):
    refused(capsys, "validate", "scenario.yaml", "--set", "load.mass=!!int abc",
            expect="--set load.mass=!!int abc: load.mass: cannot parse the value")


@pytest.mark.parametrize("char, name", [("\x00", "NUL"), ("\x1b", "ESC"), ("\x7f", "DEL"),
                                        ("\x07", "")])
def test_control_bytes_name_their_line(folder, capsys, char, name):
    line = refused(capsys, "validate", write(folder, f"\ndescription: a{char}b\n"),
                   expect="scenario.yaml:5: invalid YAML: control character")
    assert name in line
    refused(capsys, "validate", "scenario.yaml", "--set", f"description=a{char}b",
            expect="control character")


# ------------------------------------------------------------------ files that are not files


@pytest.fixture
def never_read(monkeypatch):
    """Reading a file's bytes in :func:`amplifier.limits.read_limited` fails the test."""
    def fdopen(*args, **kwargs):
        raise AssertionError("the file was read")

    monkeypatch.setattr(limits.os, "fdopen", fdopen)


def test_a_device_a_fifo_and_a_folder_are_refused_without_reading(folder, capsys, never_read):
    fifo = folder / "pipe.yaml"
    os.mkfifo(fifo)
    refused(capsys, "validate", "/dev/zero", expect="/dev/zero: not a regular file")
    refused(capsys, "validate", fifo, expect="not a regular file")  # a blocking open hangs
    refused(capsys, "validate", folder, expect="is a folder")


def test_a_large_scenario_file_is_refused_by_its_size(folder, capsys, never_read):
    f = folder / "big.yaml"
    with open(f, "w") as fh:
        fh.write(BASE + "description: ")
        fh.truncate(60 * 2 ** 20)  # 60 MiB (sparse): never read
    refused(capsys, "validate", f, expect=f"big.yaml: the scenario file is {60 * 2 ** 20} bytes")


def test_read_limited_never_reads_past_the_limit(tmp_path):
    f = tmp_path / "f"
    f.write_bytes(b"x" * 11)
    assert limits.read_limited(f, 11, "file") == b"x" * 11
    with pytest.raises(limits.InputTooLarge):
        limits.read_limited(f, 10, "file")


# ------------------------------------------------------------------ tables


def replaced(folder: Path, old: str, new: str) -> Path:
    """``folder/scenario.yaml``: the base scenario with ``old`` replaced by ``new``."""
    f = folder / "scenario.yaml"
    f.write_text(BASE.replace(old, new))
    return f


def table_scenario(folder: Path, file: str) -> Path:
    """The base scenario with its human's motion read from table ``file``."""
    return replaced(folder, "{type: sine, amplitude: 0.05, frequency: 0.5, offset: 0.1}",
                    f"{{type: table, file: '{file}'}}")


@pytest.mark.parametrize("name", ["../secret.csv", "sub/../../secret.csv", "ABS"])
def test_table_paths_stay_inside_the_scenario_folder(tmp_path, monkeypatch, capsys, name):
    inner = tmp_path / "project"
    inner.mkdir()
    monkeypatch.chdir(inner)
    (tmp_path / "secret.csv").write_text("alice,hunter2\n")
    file = str(tmp_path / "secret.csv") if name == "ABS" else name
    line = refused(capsys, "validate", table_scenario(inner, file), expect="human.motion.file:")
    assert "hunter2" not in line and "alice" not in line
    assert "outside the scenario's folder" in line or "absolute path" in line


def test_a_link_out_of_the_folder_is_refused(folder, capsys, tmp_path_factory):
    elsewhere = tmp_path_factory.mktemp("elsewhere") / "data.csv"
    elsewhere.write_text("0,1\n1,2\n")
    (folder / "data.csv").symlink_to(elsewhere)
    (folder / "zero.csv").symlink_to("/dev/zero")
    refused(capsys, "validate", table_scenario(folder, "data.csv"),
            expect="outside the scenario's folder")
    refused(capsys, "validate", table_scenario(folder, "zero.csv"),
            expect="outside the scenario's folder")


def test_table_messages_never_echo_the_contents(folder, capsys):
    (folder / "t.csv").write_text("t,value\n0,1\nalice,hunter2\n")
    line = refused(capsys, "validate", table_scenario(folder, "t.csv"),
                   expect="t.csv line 3, column 1: not a number")
    assert "hunter2" not in line
    (folder / "t.csv").write_text("t,value\n0,1\n1,hunter2\n")
    line = refused(capsys, "validate", table_scenario(folder, "t.csv"),
                   expect="t.csv line 3, column 2: not a number")
    assert "hunter2" not in line


def test_a_fifo_or_a_large_table_is_refused(folder, capsys):
    os.mkfifo(folder / "pipe.csv")
    refused(capsys, "validate", table_scenario(folder, "pipe.csv"), expect="not a regular file")
    with open(folder / "big.csv", "w") as fh:
        fh.truncate(limits.MAX_TABLE_BYTES + 1)
    refused(capsys, "validate", table_scenario(folder, "big.csv"),
            expect="more than the limit of")


def test_a_table_with_too_many_rows_is_refused(folder, capsys, monkeypatch):
    monkeypatch.setattr(schema, "MAX_TABLE_ROWS", 3)
    (folder / "long.csv").write_text("".join(f"{i},0.1\n" for i in range(4)))
    refused(capsys, "validate", table_scenario(folder, "long.csv"),
            expect="long.csv: more than 3 rows")


@pytest.mark.parametrize("header", ["", "t,value\n"])
def test_a_byte_order_mark_never_costs_a_row(tmp_path, header):
    f = tmp_path / "bom.csv"
    f.write_bytes(("\ufeff" + header + "0,0.1\n1,0.2\n2,0.3\n").encode("utf-8"))
    t, v = schema.read_table(f)
    assert list(t) == [0.0, 1.0, 2.0] and list(v) == [0.1, 0.2, 0.3]


def test_a_table_is_parsed_once_for_validation_and_the_run(folder, monkeypatch):
    (folder / "once.csv").write_text("0,0.1\n1,0.2\n")
    reads = []
    real = schema.read_limited
    monkeypatch.setattr(schema, "read_limited", lambda *a: reads.append(a) or real(*a))
    s = sc.load(table_scenario(folder, "once.csv"))
    schema.encode_profile(s.human.motion, s.base_dir)
    sc.load(folder / "scenario.yaml")
    assert len(reads) == 1


def test_a_run_folder_keeps_copies_of_its_tables_and_reruns(folder, capsys):
    (folder / "m.csv").write_text("t,value\n0,0.1\n1,0.15\n")
    f = table_scenario(folder, "m.csv")
    code, _, err = hpa(capsys, "run", f, *SHORT, "--no-plots", "--out", "r")
    assert code in (0, 1), err
    again = sc.load(folder / "r" / "scenario.yaml")
    assert (folder / "r" / again.human.motion.file).read_text() == (folder / "m.csv").read_text()


# ------------------------------------------------------------------ sizes and nesting


def test_three_hundred_nested_wrappers_and_nine_are_refused(folder, capsys):
    deep = "{type: force_scaling}"
    for _ in range(300):
        deep = f"{{type: energy_tank, inner: {deep}}}"
    refused(capsys, "validate", replaced(folder, "{type: force_scaling, rho: 4.0}", deep),
            expect="nested more than 32 levels deep")
    nine = "{type: force_scaling}"
    for _ in range(limits.MAX_CONTROLLER_DEPTH):
        nine = f"{{type: energy_tank, inner: {nine}}}"
    refused(capsys, "validate", replaced(folder, "{type: force_scaling, rho: 4.0}", nine),
            expect=f"scenario.yaml:3: controller: controllers wrapped more than "
                   f"{limits.MAX_CONTROLLER_DEPTH} deep")


def test_a_deeply_nested_document_names_its_line(folder, capsys):
    refused(capsys, "validate", write(folder, "description: " + "[" * 500 + "]" * 500 + "\n"),
            expect="scenario.yaml:4: description.0.0...: nested more than")


def test_a_long_set_path_is_refused(folder, capsys):
    line = refused(capsys, "validate", "scenario.yaml", "--set", ".".join(["a"] * 3000) + "=1",
                   expect="the path has 3000 parts, more than the limit of 16")
    assert len(line) < 300


def test_a_huge_environment_list_is_refused_by_the_yaml_reader(folder, capsys):
    """Refused where the YAML reader meets the entry past the limit (the line named is
    that entry's), before any model is built from the list."""
    text = BASE + "environment:\n" + "  - {model: free}\n" * 300_000
    with pytest.raises(sc.ScenarioError) as info:
        sc.loads(text, source="big.yaml")
    assert info.value.problems == [f"big.yaml:{5 + limits.MAX_YAML_LIST}: environment: a list "
                                   f"of more than {limits.MAX_YAML_LIST} entries (at most "
                                   f"{limits.MAX_YAML_LIST})"]
    (folder / "big.yaml").write_text(text)
    refused(capsys, "validate", "big.yaml", expect="big.yaml: the scenario file is")
    many = BASE + "environment:\n" + "  - {model: free}\n" * (limits.MAX_ENVIRONMENTS + 1)
    with pytest.raises(sc.ScenarioError) as info:
        sc.loads(many)
    assert info.value.problems == [f"<scenario>:4: environment: a list of "
                                   f"{limits.MAX_ENVIRONMENTS + 1} entries, more than the "
                                   f"limit of {limits.MAX_ENVIRONMENTS}"]
    assert len(sc.loads(BASE + "environment:\n" + "  - {model: free}\n" * 64).environment) == 64


@pytest.mark.parametrize("override, field", [
    ("simulation.duration=1e9", "simulation.duration: duration * output_rate"),
    # output_rate is what the user set (duration is the scenario's default): the line
    # names it
    ("simulation.output_rate=1e9", "simulation.output_rate: simulation.duration (left at its "
                                   "default): duration * output_rate"),
    ("sensors.delay=1e300", "sensors.delay: a delay of"),
    ("gas.gamma=1e6", "gas.gamma: must be <= 2"),
    ("name=" + "n" * (limits.MAX_NAME_LENGTH + 1), "name: must be at most 100 characters"),
])
def test_requests_beyond_the_limits_are_refused_at_validation(folder, capsys, override, field):
    first = "simulation.control_rate=null" if "duration" in override else "description=x"
    code, _, err = hpa(capsys, "run", "scenario.yaml", "--set", override, "--set", first)
    assert code == 2 and field in err and "Traceback" not in err and "Error" not in err, err
    assert all(line.startswith("scenario.yaml: ") for line in err.splitlines())
    nothing_written(folder)


@pytest.mark.parametrize("tau, ok", [(0.0, True), (limits.MIN_SPOOL_LAG, True), (5e-3, True),
                                     (1e-9, False), (0.5 * limits.MIN_SPOOL_LAG, False)])
def test_a_spool_lag_too_short_to_integrate_is_refused(folder, capsys, tau, ok):
    """A lag of 1 ns once made every run fail after 100000 steps in a hold interval."""
    if ok:
        assert sc.load("scenario.yaml", [f"valve.time_constant={tau!r}"]).valve.time_constant == tau
    else:
        refused(capsys, "run", "scenario.yaml", "--set", f"valve.time_constant={tau!r}",
                expect="valve.time_constant: must be 0 (an ideal spool) or >= 1e-06 s")
        nothing_written(folder)


def test_the_longest_name_is_valid(folder):
    assert sc.load("scenario.yaml", ["name=" + "n" * limits.MAX_NAME_LENGTH]).name == \
        "n" * limits.MAX_NAME_LENGTH


def test_the_continuous_control_rate_is_the_simulations():
    from amplifier.simulation import CONTINUOUS_PERIOD

    assert limits.CONTINUOUS_CONTROL_RATE * CONTINUOUS_PERIOD == pytest.approx(1.0)


# ------------------------------------------------------------------ trusted verdicts


def test_a_verdict_whose_books_do_not_close_is_not_trusted(folder, capsys):
    """A 1e13 N/m arm: PASSIVE, but the exergy residual is far above 1e-6."""
    args = ["run", "scenario.yaml", "--set", "human.stiffness=1e13", "--set",
            "simulation.duration=0.1", "--no-plots"]
    code, out, _ = hpa(capsys, *args, "--out", "stiff")
    report = json.loads((folder / "stiff" / "report.json").read_text())
    assert report["energy_balance"]["exergy_residual"] > 1e-6
    assert report["trusted"] is False and "residual_tolerance" in report["trust_reason"]
    assert code == (0 if report["passive"] else 1)
    assert "NOT TRUSTED" in out.splitlines()[0]
    md = (folder / "stiff" / "report.md").read_text().splitlines()
    assert md[0].startswith("# ") and "not trusted" in md[2]
    # a looser tolerance trusts the same run; the exit code is the verdict's either way
    code2, out2, _ = hpa(capsys, *args, "--out", "loose", "--set",
                         "monitor.residual_tolerance=1e-2")
    loose = json.loads((folder / "loose" / "report.json").read_text())
    assert loose["trusted"] is True and loose["trust_reason"] is None and code2 == code
    assert "TRUSTED" not in out2


def test_residual_tolerance_must_be_positive(folder, capsys):
    refused(capsys, "validate", "scenario.yaml", "--set", "monitor.residual_tolerance=0",
            expect="monitor.residual_tolerance: must be > 0")


# ------------------------------------------------------------------ controller options


def test_run_controller_gets_the_set_controller_values(folder, capsys):
    s = sc.load_with_controller("scenario.yaml", ["controller.rho=2.5"], "passive_force_scaling")
    assert s.controller.type == "passive_force_scaling" and s.controller.rho == 2.5
    refused(capsys, "run", "scenario.yaml", "--controller", "closed", "--set", "controller.rho=2",
            expect="controller.rho: unknown key; valid keys are 'type' (from --set "
                   "controller.rho=2) with --controller closed")
    refused(capsys, "run", "scenario.yaml", "--controller", "pi_force", "--set",
            "controller.type=closed", expect="conflicts with --controller pi_force")
    refused(capsys, "run", "scenario.yaml", "--controller", "pi_force", "--set",
            "controller={type: closed}", expect="conflicts with --controller pi_force")
    nothing_written(folder)


# ------------------------------------------------------------------ sweep options


def sweep(capsys, *args, expect: str) -> str:
    return refused(capsys, "sweep", "scenario.yaml", *args, "--out", "sw", expect=expect)


@pytest.mark.parametrize("args, expect", [
    (["--vary", "load.mass=1:2:lin:1000000000"], "--vary load.mass=1:2:lin:1000000000: the count"),
    (["--vary", "load.mass=1:2:lin:1000", "--vary", "actuator.bore=0.01:0.1:lin:10000"],
     "--vary: the sweep has 10000000 variants"),
    (["--vary", "load.mass=1:2", "--samples", "2000000"], "--samples: 2000000 is more than"),
    (["--vary", "load.mass=1:2", "--samples", "2", "--seed", "-1"], "--seed: must be >= 0"),
    (["--vary", "load.mass=1,2", "--jobs", "-2"], "--jobs: must be >= 0"),
    (["--vary", "sensors.seed=0:3:lin:3"], "--vary sensors.seed=0:3:lin:3: sensors.seed is an "
                                           "integer field, but this grid gives 1.5"),
    (["--vary", "sensors.seed=0,1.5"], "sensors.seed is an integer field, got 1.5"),
    (["--vary", "controller.rho=1,2", "--controllers", "force_scaling,closed"],
     "controller.rho: unknown key; valid keys are 'type' (from --vary controller.rho=1.0) "
     "with --controllers closed"),
])
def test_sweep_option_errors_name_the_option(folder, capsys, args, expect):
    sweep(capsys, *args, expect=expect)
    assert not (folder / "sw").exists()


def test_an_integer_field_sweeps_over_integers(folder, capsys):
    code, _, err = hpa(capsys, "sweep", "scenario.yaml", "--vary", "sensors.seed=0:3:lin:2",
                       "--set", "simulation.duration=0.01", "--set", "sensors.noise.p=10",
                       "--jobs", "1", "--no-progress", "--out", "sw")
    assert code == 0, err
    head, *rows = (folder / "sw" / "results.csv").read_text().splitlines()
    at = head.split(",").index("sensors.seed")
    assert [float(r.split(",")[at]) for r in rows] == [0.0, 3.0]
    assert all(",ok," in r for r in rows)


def test_a_varied_controller_key_reaches_the_controller_that_runs(folder):
    from amplifier import sweeps as sw

    ctx, axes = sw.prepare(folder / "scenario.yaml", ["controller.rho=1,2.5"])
    s = sw.build_scenario(ctx, (2.5,), "passive_force_scaling")
    assert s.controller.type == "passive_force_scaling" and s.controller.rho == 2.5
    assert sw.build_scenario(ctx, (2.5,), None).controller.rho == 2.5
    ctx, axes = sw.prepare(folder / "scenario.yaml", ["sensors.seed=0:4:lin:3"])
    assert axes[0].grid() == [0, 2, 4] and all(type(v) is int for v in axes[0].grid())
    assert isinstance(axes[0].at(0.3), int)


@pytest.mark.parametrize("args, expect", [
    (["--budget", "2000000"], "--budget: 2000000 is more than the limit"),
    (["--seed", "-1"], "--seed: must be >= 0"),
    (["--jobs", "-3"], "--jobs: must be >= 0"),
    (["--vary", "controller.rho=1:2", "--controller", "closed"],
     "(from --vary controller.rho=1.0) with --controller closed"),
])
def test_worst_option_errors_name_the_option(folder, capsys, args, expect):
    refused(capsys, "worst", "scenario.yaml", "--vary", "load.mass=1:2", *args, "--out", "w",
            expect=expect)
    assert not (folder / "w").exists()


def test_worst_varies_an_integer_field_over_integers(folder):
    from amplifier import sweeps as sw
    from amplifier import worst_case as worst

    ctx, axes = sw.prepare(folder / "scenario.yaml", ["sensors.seed=0:9"])
    search = worst.Search(ctx, axes, None, jobs=1, budget=1, progress=False)
    try:
        values = [search.values([u]) for u in (0.0, 0.37, 1.0)]
    finally:
        search.close()
    assert values == [(0,), (3,), (9,)] and all(type(v[0]) is int for v in values)
    # the worst case is rebuilt from the row's (float) values: still an integer there
    assert worst.worst_scenario(ctx, (3.0,), None).sensors.seed == 3


@pytest.mark.parametrize("text", ["1.0", "0x1.8", "'3'", "true"])
def test_an_integer_field_says_it_wants_an_integer(folder, capsys, text):
    refused(capsys, "validate", write(folder, f"sensors: {{seed: {text}}}\n"),
            expect="scenario.yaml:4: sensors.seed: expected an integer, got")


def test_compare_controllers_get_the_set_controller_values(folder, capsys):
    refused(capsys, "compare", "scenario.yaml", "--controllers", "force_scaling,closed",
            "--set", "controller.rho=2", "--out", "cmp",
            expect="controller.rho: unknown key; valid keys are 'type' (from --set "
                   "controller.rho=2) with --controllers closed")
    assert not (folder / "cmp").exists()


@pytest.mark.parametrize("text", ["a,b", "1,,2", "0", "-1", "inf", "nan", ""])
def test_linear_frequencies_that_are_not_positive_numbers_name_the_option(folder, capsys, text):
    refused(capsys, "linear", "scenario.yaml", "--frequencies", text,
            expect="--frequencies: expected comma-separated frequencies > 0 Hz")
    nothing_written(folder)


def test_linear_frequencies_are_read_as_given():
    from amplifier.cli.linear import frequencies

    assert frequencies("0.2, 1,5e0") == [0.2, 1.0, 5.0]
