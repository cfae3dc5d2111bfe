"""Output folders through the real command line (docs/reference.md "Command line", docs/reference.md).

Every refusal is checked to touch nothing (the file tree and every file's bytes before and
after); the marker's round trip, the default folders, the claim by rename (two processes on
one ``--out``), stale temporaries, the umask, a signal during the write phase and the
progress convention are checked on short runs.
"""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from amplifier import cli, compiled, output, report

ROOT = Path(__file__).resolve().parents[1]
SHORT = ["--set", "simulation.duration=0.05"]
COMMANDS = ("run", "compare", "sweep", "worst", "linear", "paper")


def tree(root: Path) -> dict:
    """Every path below ``root`` (links not followed) -> its bytes, link target or "dir"."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            rel = str(p.relative_to(root))
            if p.is_symlink():
                out[rel] = "link:" + os.readlink(p)
            elif p.is_dir():
                out[rel] = "dir"
            else:
                out[rel] = p.read_bytes()
    return out


@pytest.fixture
def work(tmp_path, tmp_path_factory, monkeypatch):
    """A project folder with ``s.yaml`` (the paper's scenario), as the current folder; the
    home folder is another temporary one (matplotlib keeps its cache there). The compile
    cache stays the session's (``$XDG_CACHE_HOME`` pinned to it where the platform reads
    it): a new home's empty one would have each subprocess compile cold, a minute each."""
    text = (ROOT / "scenarios" / "paper-sinusoid.yaml").read_text(encoding="utf-8")
    (tmp_path / "s.yaml").write_text(text, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    if not os.environ.get("NUMBA_CACHE_DIR") and compiled.cache_dir().parent.name == "amplifier":
        monkeypatch.setenv("XDG_CACHE_HOME", str(compiled.cache_dir().parents[1]))
    monkeypatch.setenv("HOME", str(tmp_path_factory.mktemp("home")))
    return tmp_path


def argv(command: str, out: str | None, *extra: str, scenario: str = "s.yaml") -> list[str]:
    """The shortest useful command line of ``command`` writing to ``out``."""
    o = ["--out", out] if out is not None else []
    if command == "run":
        return ["run", scenario, *o, "--no-plots", *SHORT, *extra]
    if command == "compare":
        return ["compare", scenario, *o, "--controllers", "closed", "--jobs", "1", *SHORT, *extra]
    if command == "sweep":
        return ["sweep", scenario, *o, "--vary", "actuator.heat_transfer.K=0.5,1", "--jobs", "1",
                "--duration", "0.05", *extra]
    if command == "worst":
        return ["worst", scenario, *o, "--vary", "actuator.heat_transfer.K=0:1", "--budget", "2",
                "--jobs", "1", "--duration", "0.05", *extra]
    if command == "linear":
        return ["linear", scenario, *o, "--no-check", *extra]
    if command == "paper":
        return ["paper", *o, "--fast", "--scenario", scenario, *extra]
    raise AssertionError(command)


def refused(capsys, args: list[str], root: Path) -> str:
    """Run ``hpa args``; assert exit 2, one stderr line, no traceback, nothing touched."""
    before = tree(root)
    capsys.readouterr()
    code = cli.main(args)
    err = capsys.readouterr().err
    assert code == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert tree(root) == before
    return lines[0]


def marked(folder: Path, kind: str = "run") -> Path:
    """Make ``folder`` look like an output folder hpa wrote (holding a file)."""
    folder.mkdir(parents=True, exist_ok=True)
    output.write_marker(folder, kind)
    (folder / "report.json").write_text("{}")
    return folder


# ---------------------------------------------------------------- refusals


def _user_folder(work: Path) -> str:
    (work / "thesis").mkdir()
    (work / "thesis" / "thesis.tex").write_text("years of work")
    return "thesis"


def _plain_file(work: Path) -> str:
    (work / "notes.txt").write_text("keep me")
    return "notes.txt"


def _link_to_marked(work: Path) -> str:
    marked(work / "real")
    os.symlink(work / "real", work / "link")
    return "link"


def _link_to_user_folder(work: Path) -> str:
    _user_folder(work)
    os.symlink(work / "thesis", work / "link")
    return "link"


def _link_to_file(work: Path) -> str:
    _plain_file(work)
    os.symlink(work / "notes.txt", work / "link")
    return "link"


def _current_folder(work: Path) -> str:
    output.write_marker(work, "run")  # even a marked current folder is never replaced
    return "."


def _ancestor_of_current(work: Path, monkeypatch) -> str:
    (work / "sub" / "deeper").mkdir(parents=True)
    output.write_marker(work / "sub", "run")
    monkeypatch.chdir(work / "sub" / "deeper")
    return str(work / "sub")


def _home(work: Path) -> str:
    home = Path(os.environ["HOME"])
    output.write_marker(home, "run")  # even a marked home folder is never replaced
    return str(home)


def _holds_scenario(work: Path) -> str:
    proj = marked(work / "proj")
    (proj / "a" / "b").mkdir(parents=True)
    (proj / "a" / "b" / "s.yaml").write_bytes((work / "s.yaml").read_bytes())
    return "proj"


CASES = {
    "user-folder": _user_folder, "plain-file": _plain_file, "link-to-marked": _link_to_marked,
    "link-to-user-folder": _link_to_user_folder, "link-to-file": _link_to_file,
    "current-folder": _current_folder, "home": _home, "holds-scenario": _holds_scenario,
}


@pytest.mark.parametrize("overwrite", [False, True], ids=["plain", "overwrite"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_run_refuses_and_touches_nothing(work, capsys, case, overwrite):
    out = CASES[case](work)
    scenario = "proj/a/b/s.yaml" if case == "holds-scenario" else "s.yaml"
    line = refused(capsys, argv("run", out, *(["--overwrite"] if overwrite else []),
                                scenario=scenario), work)
    assert "--out" in line
    assert "pass --overwrite" not in line  # --overwrite would not work on any of these


def test_ancestor_of_current_folder_is_refused(work, capsys, monkeypatch):
    out = _ancestor_of_current(work, monkeypatch)
    line = refused(capsys, argv("run", out, "--overwrite", scenario=str(work / "s.yaml")), work)
    assert "current folder" in line


@pytest.mark.parametrize("out", ["/", "/dev/null"])
def test_root_and_device_are_refused(work, capsys, out):
    line = refused(capsys, argv("run", out, "--overwrite"), work)
    assert "--overwrite" not in line.split("--out", 1)[1]
    line = refused(capsys, argv("run", out), work)
    assert "pass --overwrite" not in line


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_refuses_a_user_folder(work, capsys, command):
    out = _user_folder(work)
    for extra in ([], ["--overwrite"]):
        line = refused(capsys, argv(command, out, *extra), work)
        assert "did not write" in line and "pass --overwrite" not in line


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_suggests_overwrite_for_its_marked_folder(work, capsys, command):
    marked(work / "done", "paper")
    line = refused(capsys, argv(command, "done"), work)
    assert "--overwrite" in line


def test_a_default_folder_inside_a_marked_folder_is_refused(work, capsys):
    marked(work / "runs" / "paper-sinusoid")  # a run folder of the old layout, say
    line = refused(capsys, argv("run", None), work)
    assert "lies inside" in line


# ---------------------------------------------------------------- what is written


def test_marker_round_trip_and_default_folders(work, capsys):
    assert cli.main(argv("run", None)) == 0
    folder = work / "runs" / "paper-sinusoid" / "force_scaling"
    assert output.marker_of(folder)["kind"] == "run"
    assert output.marker_of(folder.parent) is None  # runs/<name>/ is a plain container
    first = json.loads((folder / "report.json").read_text())
    for _ in range(2):
        assert cli.main(argv("run", None, "--overwrite")) == 0
        assert json.loads((folder / "report.json").read_text())["c2"] == first["c2"]
        assert output.marker_of(folder)["kind"] == "run"
    assert cli.main(argv("run", None, "--controller", "closed")) == 0
    assert output.marker_of(folder.parent / "closed")["kind"] == "run"
    assert (folder / "report.json").exists()  # the other controller's run is untouched
    assert cli.main(argv("compare", None)) == 0
    assert output.marker_of(folder.parent / "comparison")["kind"] == "comparison"
    assert sorted(p.name for p in folder.parent.iterdir()) == ["closed", "comparison",
                                                                "force_scaling"]
    assert not list(work.glob("runs/**/.*tmp-*"))


def test_compare_overwrite_replaces_the_whole_folder(work):
    assert cli.main(argv("compare", "cmp", "--controllers", "closed,force_scaling")) == 0
    assert (work / "cmp" / "force_scaling" / "report.json").exists()
    (work / "cmp" / "timeseries.csv").write_text("a single run's file")
    assert cli.main(argv("compare", "cmp", "--overwrite")) == 0
    names = sorted(p.name for p in (work / "cmp").iterdir())
    assert names == [output.MARKER, "closed", "comparison.json", "comparison.md",
                     "comparison.png"]
    assert output.marker_of(work / "cmp" / "closed")["kind"] == "run"


def test_stale_temporaries_are_removed_live_ones_kept(work):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (work / "out").mkdir()
    stale = work / f".out.tmp-{dead.pid}-ab12cd34"
    stale.mkdir()
    (stale / "timeseries.csv").write_text("half a run")
    old = work / f".out.old-{dead.pid}-0123abcd"
    old.mkdir()
    live = work / f".out.tmp-{os.getpid()}-ffffffff"  # this very process: alive
    live.mkdir()
    other = work / f".notes.tmp-{dead.pid}-ab12cd34"  # another target's: not ours to judge
    other.mkdir()
    assert cli.main(argv("run", "out")) == 0
    assert not stale.exists() and not old.exists()
    assert live.exists() and other.exists()


@given(st.text(st.characters(blacklist_characters="/\0", blacklist_categories=("Cs",)),
               min_size=1, max_size=255))
@example(".")
@example("..")
def test_temporary_names_fit_name_max(name):
    # any last path part, "." and ".." too: the temporary is a hidden sibling of the folder
    # the path names, within NAME_MAX, and recognised as that folder's by its stem
    if len(name.encode("utf-8")) > 255:
        name = name.encode("utf-8")[:255].decode("utf-8", "ignore") or "x"
    target = Path("/x/y") / name
    folder = Path(os.path.realpath(target))
    for tag in ("tmp", "old"):
        tmp = output.temporary_name(target, tag)
        assert len(tmp.name.encode("utf-8")) <= 255
        assert tmp.parent == folder.parent and tmp.name.startswith(".")
        assert tmp.name not in (".", "..")
        m = output._TEMP.match(tmp.name)
        assert m is not None and m.group("stem") == output.name_stem(folder.name)


def test_out_ending_in_dot_dot_writes_the_folder_it_names(work):
    assert cli.main(argv("run", "new/sub/..")) == 0
    assert output.marker_of(work / "new")["kind"] == "run"
    assert [p.name for p in (work / "new").iterdir() if p.name.startswith(".")] == [output.MARKER]


def test_a_long_scenario_name_runs(work):
    name = "n" * 100
    text = (work / "s.yaml").read_text().replace("name: paper-sinusoid", f"name: {name}", 1)
    assert f"name: {name}" in text
    (work / "long.yaml").write_text(text)
    assert cli.main(argv("run", None, scenario="long.yaml")) == 0
    assert output.marker_of(work / "runs" / name / "force_scaling")["kind"] == "run"
    longest = "d" * 255  # the longest folder name: its temporary is still a legal name
    assert cli.main(argv("run", longest)) == 0
    assert output.marker_of(work / longest)["kind"] == "run"


def test_two_runs_to_one_out_one_loses_with_exit_2(work):
    cmd = [sys.executable, "-m", "amplifier", *argv("run", "out")]
    procs = [subprocess.Popen(cmd, cwd=work, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(2)]
    results = [p.communicate(timeout=300) for p in procs]
    codes = sorted(p.returncode for p in procs)
    assert codes == [0, 2], results
    loser = results[[p.returncode for p in procs].index(2)][1]
    assert "Traceback" not in loser and "out" in loser
    assert output.marker_of(work / "out")["kind"] == "run"
    assert json.loads((work / "out" / "report.json").read_text())["status"] == "ok"
    assert not [p for p in work.iterdir() if ".tmp-" in p.name or ".old-" in p.name]


def test_a_folder_taken_while_writing_is_exit_2_and_left_alone(work, capsys, monkeypatch):
    real_fsync = output.fsync_tree

    def another_process_wins(folder):
        (work / "out").mkdir()
        (work / "out" / "theirs.txt").write_text("the winner's")
        real_fsync(folder)

    monkeypatch.setattr(output, "fsync_tree", another_process_wins)
    capsys.readouterr()
    assert cli.main(argv("run", "out")) == 2
    assert "appeared" in capsys.readouterr().err
    assert tree(work / "out") == {"theirs.txt": b"the winner's"}
    assert not [p for p in work.iterdir() if ".tmp-" in p.name]


def test_files_keep_the_umask(work):
    old = os.umask(0o027)
    try:
        assert cli.main(argv("run", "run")) == 0
        assert cli.main(argv("compare", "cmp")) == 0
    finally:
        os.umask(old)
    for top in (work / "run", work / "cmp"):
        for p in [top, *top.rglob("*")]:
            mode = stat.S_IMODE(p.stat().st_mode)
            assert mode == (0o750 if p.is_dir() else 0o640), (p, oct(mode))


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)],
                         ids=["SIGTERM", "SIGINT"])
def test_a_signal_during_the_write_keeps_the_finished_run(work, capsys, monkeypatch, sig, code):
    real = report.write_csv

    def write_then_signal(*args, **kwargs):
        path = real(*args, **kwargs)
        os.kill(os.getpid(), sig)  # arrives in the middle of the write phase
        return path

    monkeypatch.setattr(report, "write_csv", write_then_signal)
    capsys.readouterr()
    assert cli.main(argv("run", "out")) == code
    err = capsys.readouterr().err
    assert "finished run was written" in err and "Traceback" not in err
    rep = json.loads((work / "out" / "report.json").read_text())
    assert rep["status"] == "ok"
    assert output.marker_of(work / "out")["kind"] == "run"
    assert (work / "out" / "report.md").exists()


def test_a_signal_while_the_comparison_is_written_keeps_it(work, capsys, monkeypatch):
    real = report.write_json_atomic

    def write_then_signal(*args, **kwargs):
        path = real(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGTERM)
        return path

    monkeypatch.setattr(report, "write_json_atomic", write_then_signal)
    capsys.readouterr()
    assert cli.main(argv("compare", "cmp")) == 143
    err = capsys.readouterr().err
    assert "finished comparison was written" in err and "Traceback" not in err
    assert json.loads((work / "cmp" / "comparison.json").read_text())["controllers"]
    assert (work / "cmp" / "comparison.md").exists()
    assert output.marker_of(work / "cmp")["kind"] == "comparison"


# ---------------------------------------------------------------- messages and progress


def test_compare_names_the_controllers_option(work, capsys):
    line = refused(capsys, argv("compare", "cmp", "--controllers", "closed,nope"), work)
    assert "--controllers" in line and "nope" in line
    for blank in (",", " , ", " "):
        line = refused(capsys, argv("compare", "cmp", "--controllers", blank), work)
        assert "--controllers" in line


@pytest.mark.parametrize("command, final", [
    ("run", "and written in"), ("compare", "compared and written"), ("sweep", "2/2 runs (100%) done in"),
    ("worst", "runs in"), ("linear", "done in"), ("paper", "done in")])
def test_an_empty_out_is_accepted_and_progress_is_forced(work, capsys, command, final):
    """Every command accepts an existing empty --out (and marks it); --progress prints
    progress and a final line though stderr is not a terminal."""
    (work / "empty").mkdir()
    capsys.readouterr()
    assert cli.main(argv(command, "empty", "--progress")) in (0, 1)
    err = capsys.readouterr().err.splitlines()
    assert len(err) >= 2 and final in err[-1], err
    kind = "comparison" if command == "compare" else command
    assert output.marker_of(work / "empty")["kind"] == kind
    assert not [p for p in work.iterdir() if ".tmp-" in p.name]


@pytest.mark.parametrize("command", ["run", "sweep", "worst"])
def test_progress_is_off_off_a_terminal_and_with_no_progress(work, capsys, command):
    for out, extra in (("a", ["--no-progress"]), ("b", [])):  # stderr is not a terminal here
        capsys.readouterr()
        assert cli.main(argv(command, out, *extra)) in (0, 1)
        assert capsys.readouterr().err == ""


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_progress_is_on_by_default_on_a_terminal(work, capsys, monkeypatch, command):
    capsys.readouterr()
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert cli.main(argv(command, "a")) in (0, 1)
    err = capsys.readouterr().err
    assert "\r" in err and err.endswith("\n"), repr(err)  # one line rewritten, then ended
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert cli.main(argv(command, "b", "--no-progress")) in (0, 1)
    assert capsys.readouterr().err == ""


def test_a_default_folder_is_named_as_such(work, capsys):
    assert cli.main(argv("run", None)) == 0
    line = refused(capsys, argv("run", None), work)
    assert "runs/paper-sinusoid/force_scaling: --out (default):" in line


def test_progress_and_no_progress_exclude_each_other(work, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv("run", "x", "--progress", "--no-progress"))
    assert exc.value.code == 2
