"""The bundled scenarios as package data (:mod:`amplifier.bundled`, docs/reference.md).

- every file in ``amplifier/scenarios/`` is package data, and the clone's top-level
  ``scenarios`` folder shows the same files;
- ``hpa scenarios`` lists each one with its description, one line each;
- ``hpa init NAME [DIR]`` copies one byte for byte, never replaces a file, and refuses an
  unknown name naming the available ones (exit 2, nothing written);
- a bundled name works wherever a scenario file does; a real file of that name wins, and
  so does ``./NAME.yaml`` (a copy from ``hpa init``); a command given a bare name says on
  stderr which file it ran.
"""

from __future__ import annotations

import fnmatch
import os
import tomllib
from pathlib import Path

import pytest
import yaml
from hypothesis import given, strategies as st

from amplifier import bundled, cli, scenario
from amplifier.scenario import ScenarioError

ROOT = Path(__file__).resolve().parent.parent
PACKAGE_FOLDER = ROOT / "amplifier" / "scenarios"


def test_the_bundle_holds_the_package_folder():
    """The installed bundle (this checkout, or a non-editable install of it) has the files
    of ``amplifier/scenarios/``, byte for byte."""
    files = sorted(p.stem for p in PACKAGE_FOLDER.glob("*.yaml"))
    assert bundled.names() == files and len(files) >= 8
    for name in files:
        assert (bundled.folder() / f"{name}.yaml").read_bytes() == \
            (PACKAGE_FOLDER / f"{name}.yaml").read_bytes()


def test_every_file_of_the_bundle_is_package_data():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    globs = config["tool"]["setuptools"]["package-data"]["amplifier"]
    for p in PACKAGE_FOLDER.iterdir():
        rel = p.relative_to(ROOT / "amplifier").as_posix()
        assert any(fnmatch.fnmatch(rel, g) for g in globs), f"{rel} is not package data"


def test_the_clone_folder_shows_the_bundle():
    link = ROOT / "scenarios"
    assert link.resolve() == PACKAGE_FOLDER.resolve()
    assert sorted(p.stem for p in link.glob("*.yaml")) == bundled.names()


def test_hpa_scenarios_lists_every_scenario_with_its_description(capsys):
    assert cli.main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == bundled.names()
    for line in lines:
        name, text = line.split(None, 1)
        data = yaml.safe_load((PACKAGE_FOLDER / f"{name}.yaml").read_text())
        assert data["name"] == name
        assert text == " ".join(data["description"].split()) != ""


@pytest.mark.parametrize("name", bundled.names())
def test_hpa_init_copies_byte_for_byte_and_never_replaces(name, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["init", name]) == 0
    copy = tmp_path / f"{name}.yaml"
    assert copy.read_bytes() == (PACKAGE_FOLDER / f"{name}.yaml").read_bytes()
    assert scenario.load(copy) == scenario.load(name)
    copy.write_text("mine\n")
    capsys.readouterr()
    assert cli.main(["init", name]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and f"{name}.yaml" in err[0] and "exists" in err[0]
    assert copy.read_text() == "mine\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{name}.yaml"]


def test_hpa_init_into_a_new_folder_and_bad_targets(tmp_path, capsys):
    assert cli.main(["init", "gas-spring", str(tmp_path / "a" / "b")]) == 0
    assert (tmp_path / "a" / "b" / "gas-spring.yaml").is_file()
    plain = tmp_path / "file"
    plain.write_text("x")
    capsys.readouterr()
    assert cli.main(["init", "gas-spring", str(plain)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and str(plain) in err[0]
    assert plain.read_text() == "x"


@pytest.fixture(scope="module")
def in_empty_folder(tmp_path_factory):
    """The current folder is an empty one (no file shadows a name), for the module."""
    old = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("empty"))
    yield
    os.chdir(old)


@given(st.from_regex(r"[a-z0-9_-]{1,20}", fullmatch=True))
def test_unknown_names_are_refused_naming_the_available_ones(in_empty_folder, name):
    if name in bundled.names():
        assert scenario.load(name).name == name
        return
    with pytest.raises(ScenarioError) as info:
        scenario.load(name)
    (line,) = info.value.problems
    assert line.startswith(f"{name}: no such file") and all(n in line for n in bundled.names())


def test_hpa_init_unknown_name(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["init", "no-such-scenario"]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert "no-such-scenario" in line and all(n in line for n in bundled.names())
    assert list(tmp_path.iterdir()) == []


def test_a_bundled_name_works_from_any_folder_and_a_file_wins(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    s = scenario.load("wall-contact", ["simulation.duration=0.5"])
    assert s.name == "wall-contact" and s.simulation.duration == 0.5
    assert s == scenario.load(PACKAGE_FOLDER / "wall-contact.yaml", ["simulation.duration=0.5"])
    import amplifier

    if hasattr(amplifier, "load"):  # the Python API (docs/reference.md) resolves it too
        assert amplifier.load("wall-contact").name == "wall-contact"
    text = (PACKAGE_FOLDER / "gas-spring.yaml").read_text().replace("name: gas-spring",
                                                                    "name: my-own")
    (tmp_path / "wall-contact").write_text(text)
    assert scenario.load("wall-contact").name == "my-own"


def test_commands_take_a_bundled_name(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["validate", "gas-spring"]) == 0
    assert yaml.safe_load(capsys.readouterr().out)["name"] == "gas-spring"
    code = cli.main(["run", "gas-spring", "--set", "simulation.duration=0.2", "--no-plots",
                     "--out", str(tmp_path / "r")])
    assert code in (0, 1)
    assert (tmp_path / "r" / "report.json").is_file()


@pytest.mark.parametrize("command", ["run", "validate", "compare", "sweep", "worst", "linear"])
def test_a_name_prefers_this_folders_file_and_says_which_ran(command, tmp_path, monkeypatch,
                                                              capsys):
    """``hpa init NAME`` then an edit then ``hpa CMD NAME`` runs the edited copy, says so on
    stderr, and records it in report.json's source; without the copy, the bundled one."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(cli, "COMMANDS", {})  # nothing runs: only which file was chosen
    seen = []

    def record(args):
        seen.append(scenario.load(args.scenario))
        return 0

    cli._load_command_modules()
    real = cli.COMMANDS[command]
    cli.register(command, record, real.help, real.configure)
    monkeypatch.setattr(cli, "_load_command_modules", lambda: None)
    extra = {"sweep": ["--vary", "load.mass=1,2"], "worst": ["--vary", "load.mass=1:2"]}
    assert cli.main([command, "gas-spring", *extra.get(command, [])]) == 0
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith(f"hpa {command}: scenario gas-spring: the bundled one (")
    assert seen[-1].bundled == "gas-spring"
    assert cli.main(["init", "gas-spring"]) == 0
    edited = (tmp_path / "gas-spring.yaml").read_text().replace("name: gas-spring",
                                                                  "name: my-gas-spring")
    (tmp_path / "gas-spring.yaml").write_text(edited)
    capsys.readouterr()
    assert cli.main([command, "gas-spring", *extra.get(command, [])]) == 0
    (line,) = capsys.readouterr().err.splitlines()
    assert line == (f"hpa {command}: scenario gas-spring: ./gas-spring.yaml (this folder's "
                    f"file, not the bundled scenario of that name)")
    assert seen[-1].name == "my-gas-spring" and seen[-1].bundled is None
    # a path is what it says: no line
    assert cli.main([command, "gas-spring.yaml", *extra.get(command, [])]) == 0
    assert capsys.readouterr().err == ""


def test_the_locate_order(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert bundled.locate("wall-contact") == (PACKAGE_FOLDER / "wall-contact.yaml",
                                              "wall-contact")
    (tmp_path / "wall-contact.yaml").write_text("x")
    assert bundled.locate("wall-contact") == (Path("wall-contact.yaml"), None)
    (tmp_path / "wall-contact").write_text("x")  # a file of exactly that name wins
    assert bundled.locate("wall-contact") == (Path("wall-contact"), None)
    assert bundled.note("wall-contact") is None
    assert bundled.locate("no-such") == (Path("no-such"), None)
    (tmp_path / "mine.yaml").write_text("x")  # a name that is only this folder's
    assert bundled.note("mine") == "scenario mine: ./mine.yaml"


@pytest.mark.parametrize("name", bundled.names())
def test_every_bundled_scenario_loads_by_name_from_an_empty_folder(name, tmp_path, monkeypatch):
    """Validation reads a scenario's table files, so a table missing from the bundle fails."""
    monkeypatch.chdir(tmp_path)
    s = scenario.load(name)
    assert s.name == name and s.base_dir.resolve() == bundled.folder().resolve()


def test_hpa_paper_defaults_to_the_bundled_task():
    from amplifier.cli import paper as paper_cli
    from amplifier.paper import figures

    default = bundled.resolve(paper_cli.DEFAULT_SCENARIO)
    assert default is not None and default.is_file()
    assert figures.SCENARIO.resolve() == default.resolve()
