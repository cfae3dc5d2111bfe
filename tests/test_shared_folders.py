"""Output folders in a folder others can write to: nothing written outside, one writer at a
time, ``--resume`` only of the same sweep (docs/reference.md, "Output folders" and "The
sweep folder").

- Nothing is created or written through a planted name: exclusive creation refuses any
  name that is taken (a file, a link dangling or not); a link, FIFO, socket or device
  inside a folder that is reused (``--resume``, ``--overwrite``) is refused with exit 2
  before anything is read or written, and never blocks.
- A folder being written is locked: a second writer, whichever command and whichever way
  (``--overwrite``, ``--resume``, a plain second run, the Python API from another thread),
  is refused with exit 2 naming the folder and the holder's pid, and touches nothing.
- ``--resume`` refuses a sweep that is not the one in the folder, naming each difference;
  the same sweep resumes.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import amplifier
from amplifier import cli, folder_lock, output, safe_files

SHORT = """\
name: short
human: {model: force, force: {type: sine, amplitude: 20.0, frequency: 1.0, offset: -40.0}}
controller: {type: closed}
controllers: [{type: closed}, {type: force_scaling, rho: 2.0}]
simulation: {duration: 0.05}
"""

LONG_SWEEP = ["--vary", "load.mass=1:2:lin:4", "--duration", "3000", "--jobs", "1",
              "--no-progress", "--set", "simulation.output_rate=100", "--set", "sensors.seed=1"]
"""A sweep whose first variant takes minutes (a ``sensors`` section other than the default
keeps the controller in Python): it holds its folder while the test acts."""


def _scenario(tmp_path: Path, text: str = SHORT) -> Path:
    path = tmp_path / "short.yaml"
    path.write_text(text)
    return path


def _sweep(path: Path, out: Path, *extra: str) -> list[str]:
    return ["sweep", str(path), "--vary", "load.mass=1:2:lin:2", "--duration", "0.05",
            "--jobs", "1", "--no-progress", "--out", str(out), *extra]


def _tree(folder: Path) -> dict:
    """Every entry below ``folder`` (not following links): name -> (kind, size, mtime)."""
    out = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            p = Path(root) / name
            st_ = os.lstat(p)
            out[str(p.relative_to(folder))] = (stat.S_IFMT(st_.st_mode), st_.st_size,
                                               st_.st_mtime_ns)
    return out


# ---------------------------------------------------------------- nothing written outside


PLANTS = ("dangling link", "link to a file", "file")


def _plant(path: Path, kind: str, outside: Path) -> None:
    if kind == "dangling link":
        path.symlink_to(outside)
    elif kind == "link to a file":
        outside.write_text("keep me\n")
        path.symlink_to(outside)
    else:
        path.write_text("someone else's\n")


@pytest.mark.parametrize("kind", PLANTS)
def test_exclusive_creation_never_writes_through_a_taken_name(tmp_path, kind):
    outside = tmp_path / "outside" / "target"
    outside.parent.mkdir()
    name = tmp_path / "name"
    _plant(name, kind, outside)
    before = outside.read_bytes() if outside.exists() else None
    with pytest.raises(FileExistsError):
        safe_files.create_new(name)
    assert (outside.read_bytes() if outside.exists() else None) == before


@pytest.mark.parametrize("kind", PLANTS)
def test_init_never_writes_through_a_planted_name(tmp_path, kind, capsys):
    outside = tmp_path / "outside" / "victim.txt"
    outside.parent.mkdir()
    shared = tmp_path / "shared"
    shared.mkdir()
    _plant(shared / "paper-sinusoid.yaml", kind, outside)
    before = outside.read_bytes() if outside.exists() else None
    assert cli.main(["init", "paper-sinusoid", str(shared)]) == 2
    assert (outside.read_bytes() if outside.exists() else None) == before
    assert not any(p.name.startswith(".") for p in shared.iterdir())  # no temporary left


def test_init_temporaries_are_random_and_exclusive(tmp_path, monkeypatch):
    """Every temporary ``hpa init`` makes is created with O_EXCL under a fresh name."""
    made = []
    real = safe_files.create_new

    def spy(path, *a):
        made.append(Path(path).name)
        return real(path, *a)

    monkeypatch.setattr(safe_files, "create_new", spy)
    for i in range(3):
        assert cli.main(["init", "paper-sinusoid", str(tmp_path / str(i))]) == 0
    temporaries = [n for n in made if n.startswith(".")]
    assert len(temporaries) == 3 and len(set(t.rsplit("-", 1)[1] for t in temporaries)) == 3


def _special(path: Path, kind: str, outside: Path) -> None:
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "socket":
        s = socket.socket(socket.AF_UNIX)
        s.bind(str(path))
        s.close()
    elif kind == "dangling link":
        path.symlink_to(outside)
    else:
        outside.write_text("keep me\n")
        path.symlink_to(outside)


SPECIAL = ("fifo", "socket", "dangling link", "link to a file")
SWEEP_FILES = ("results.csv", "sweep.md", "sweep.json", "verdict.png", "results.parquet")


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory):
    base = tmp_path_factory.mktemp("done")
    path = _scenario(base)
    out = base / "sw"
    assert cli.main(_sweep(path, out)) == 0
    return path, out


@pytest.mark.parametrize("name", SWEEP_FILES)
@pytest.mark.parametrize("kind", SPECIAL)
@pytest.mark.parametrize("how", ["--resume", "--overwrite"])
def test_a_reused_sweep_folder_with_a_non_regular_entry_is_refused(tmp_path, finished_sweep,
                                                                   name, kind, how, capsys):
    path, done = finished_sweep
    out = tmp_path / "sw"
    out.mkdir()
    for p in done.iterdir():
        if p.is_file():
            (out / p.name).write_bytes(p.read_bytes())
    outside = tmp_path / "outside.txt"
    target = out / name
    if target.exists():
        target.unlink()
    _special(target, kind, outside)
    before_outside = outside.read_bytes() if outside.exists() else None
    before = _tree(out)
    code = cli.main(_sweep(path, out, how))  # a FIFO would block forever if opened
    err = capsys.readouterr().err
    assert code == 2, err
    assert str(target) in err and len(err.strip().splitlines()) == 1, err
    assert _tree(out) == before
    assert (outside.read_bytes() if outside.exists() else None) == before_outside
    assert sorted(p.name for p in tmp_path.iterdir()) == ["outside.txt", "sw"] or \
        sorted(p.name for p in tmp_path.iterdir()) == ["sw"]


@pytest.mark.parametrize("kind", SPECIAL)
def test_overwrite_of_a_run_folder_with_a_non_regular_entry_is_refused(tmp_path, kind, capsys):
    path = _scenario(tmp_path)
    out = tmp_path / "r"
    assert cli.main(["run", str(path), "--out", str(out), "--no-plots"]) == 0
    _special(out / "extra", kind, tmp_path / "outside.txt")
    before = _tree(out)
    assert cli.main(["run", str(path), "--out", str(out), "--no-plots", "--overwrite"]) == 2
    assert "extra" in capsys.readouterr().err
    assert _tree(out) == before


def test_a_results_file_that_no_sweep_wrote_is_one_line(tmp_path, finished_sweep, capsys):
    path, done = finished_sweep
    for i, tail in enumerate([b"1.0,closed,ok," + b"x" * 200_000 + b"\n",
                              b"\xff\xfe\xfd\n", b'"unterminated\n']):
        out = tmp_path / f"sw{i}"
        out.mkdir()
        for p in done.iterdir():
            if p.is_file():
                (out / p.name).write_bytes(p.read_bytes())
        with open(out / "results.csv", "ab") as f:
            f.write(tail)
        code = cli.main(_sweep(path, out, "--resume"))
        err = capsys.readouterr().err
        assert code in (0, 2), err
        assert "internal error" not in err and "Traceback" not in err, err
        if code == 2:
            assert len(err.strip().splitlines()) == 1 and "results.csv" in err


# ---------------------------------------------------------------- one writer at a time


COMMANDS = {
    "run": lambda p, o: ["run", str(p), "--out", str(o), "--no-plots"],
    "run --overwrite": lambda p, o: ["run", str(p), "--out", str(o), "--no-plots", "--overwrite"],
    "compare": lambda p, o: ["compare", str(p), "--out", str(o), "--jobs", "1"],
    "sweep": lambda p, o: _sweep(p, o),
    "sweep --resume": lambda p, o: _sweep(p, o, "--resume"),
    "sweep --overwrite": lambda p, o: _sweep(p, o, "--overwrite"),
    "worst": lambda p, o: ["worst", str(p), "--vary", "load.mass=1:2", "--budget", "2",
                           "--duration", "0.05", "--jobs", "1", "--out", str(o)],
    "linear": lambda p, o: ["linear", str(p), "--no-check", "--out", str(o)],
    "paper": lambda p, o: ["paper", "--fast", "--out", str(o)],
}


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("existing", [False, True])
def test_a_folder_held_by_another_writer_is_refused_naming_the_holder(tmp_path, command,
                                                                      existing, capsys):
    """Whether the folder is new or one hpa wrote (which a plain second run would refuse
    anyway), the refusal names the writer holding it."""
    path = _scenario(tmp_path)
    out = tmp_path / "out"
    if existing:
        out.mkdir()
        output.write_marker(out, "sweep" if command.startswith("sweep") else "run")
    before = _tree(out) if existing else None
    lock = folder_lock.acquire(out)
    try:
        code = cli.main(COMMANDS[command](path, out))
        err = capsys.readouterr().err
    finally:
        folder_lock.release(lock)
    assert code == 2, err
    assert str(out) in err and f"pid {os.getpid()}" in err, err
    assert len(err.strip().splitlines()) == 1, err
    if existing:
        assert _tree(out) == before
    else:
        assert not os.path.lexists(out)


def test_a_lock_is_released_and_a_dead_holders_file_taken_over(tmp_path):
    out = tmp_path / "out"
    lock = folder_lock.acquire(out)
    with pytest.raises(folder_lock.FolderInUse):
        folder_lock.acquire(out)
    folder_lock.release(lock)
    assert not os.path.lexists(folder_lock.lock_path(out))  # nothing left beside it
    folder_lock.lock_path(out).write_text('{"pid": 999999999}\n')  # left by a killed process
    folder_lock.release(folder_lock.acquire(out))


@pytest.mark.parametrize("kind", ["dangling link", "fifo"])
def test_a_planted_lock_file_is_refused(tmp_path, kind):
    out = tmp_path / "out"
    outside = tmp_path / "outside.txt"
    _special(folder_lock.lock_path(out), kind, outside)
    with pytest.raises(output.OutputError, match="lock file"):
        folder_lock.acquire(out)
    assert not outside.exists()


def test_python_api_threads_writing_one_folder(tmp_path):
    s = amplifier.load(_scenario(tmp_path))
    out = tmp_path / "r"
    held = threading.Event()
    release = threading.Event()

    def holder():
        with folder_lock.holding(out):
            held.set()
            release.wait(60)

    t = threading.Thread(target=holder)
    t.start()
    try:
        held.wait(60)
        with pytest.raises(folder_lock.FolderInUse, match="in use"):
            amplifier.run(s, out=out, plots=False)
        with pytest.raises(folder_lock.FolderInUse, match="in use"):
            amplifier.compare(s, out=out)
    finally:
        release.set()
        t.join()
    assert amplifier.run(s, out=out, plots=False).folder == out


def _wait_for(path: Path, proc, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while not os.path.lexists(path):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "the first sweep never took its folder"
        time.sleep(0.1)


def test_a_running_sweep_keeps_its_folder_and_its_rows(tmp_path):
    """A real second process: --overwrite, --resume and a plain sweep into the folder of a
    running sweep are refused naming that sweep's pid; the running sweep's folder is
    untouched."""
    path = _scenario(tmp_path)
    out = tmp_path / "sw"
    first = subprocess.Popen([sys.executable, "-m", "amplifier", "sweep", str(path), *LONG_SWEEP,
                              "--out", str(out)], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(out / "results.csv", first)  # its header written: the first variant runs
        before = _tree(out)
        for extra in (["--overwrite"], ["--resume"], []):
            done = subprocess.run([sys.executable, "-m", "amplifier", "sweep", str(path),
                                   *LONG_SWEEP, "--out", str(out), *extra],
                                  capture_output=True, text=True, timeout=300)
            assert done.returncode == 2, done.stderr
            assert f"pid {first.pid}" in done.stderr and str(out) in done.stderr, done.stderr
        assert _tree(out) == before and first.poll() is None
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=120)


def test_a_sweep_whose_folder_vanished_does_not_report_success(tmp_path, monkeypatch, capsys):
    from amplifier.sweeps import engine

    path = _scenario(tmp_path)
    out = tmp_path / "sw"
    real = engine.run_sweep

    def and_then_removed(ctx, axes, folder, **kw):
        res = real(ctx, axes, folder, **kw)
        os.rename(folder, tmp_path / "elsewhere")  # another program, ignoring the lock
        return res

    monkeypatch.setattr(engine, "run_sweep", and_then_removed)  # hpa sweep imports it when run
    assert cli.main(_sweep(path, out)) == 3
    err = capsys.readouterr().err
    assert "lost" in err and str(out) in err


# ---------------------------------------------------------------- resuming the same sweep


CHANGES = {
    "--set": lambda args, p: args + ["--set", "load.mass=3"],
    "--duration": lambda args, p: [a if a != "0.05" else "0.06" for a in args],
    "--vary": lambda args, p: [a if a != "load.mass=1:2:lin:2" else "load.mass=1:2:lin:3"
                               for a in args],
    "--samples": lambda args, p: [a if a != "load.mass=1:2:lin:2" else "load.mass=1:2"
                                  for a in args] + ["--samples", "2"],
    "--controllers": lambda args, p: args + ["--controllers", "closed,force_scaling"],
    "the scenario": lambda args, p: (p.write_text(SHORT.replace("amplitude: 20.0",
                                                               "amplitude: 21.0")), args)[1],
}


@pytest.mark.parametrize("change", list(CHANGES))
def test_resume_refuses_another_sweep_naming_what_differs(tmp_path, change, capsys):
    path = _scenario(tmp_path)
    out = tmp_path / "sw"
    args = _sweep(path, out)
    assert cli.main(args) == 0
    rows = (out / "results.csv").read_bytes()
    capsys.readouterr()
    code = cli.main(CHANGES[change](args, path) + ["--resume"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert change in err and str(out) in err, err
    assert (out / "results.csv").read_bytes() == rows


def test_resume_of_the_same_sweep_continues_and_of_an_unmarked_one_refuses(tmp_path, capsys):
    path = _scenario(tmp_path)
    out = tmp_path / "sw"
    assert cli.main(_sweep(path, out, "--set", "load.mass=1.5")) == 0
    lines = (out / "results.csv").read_text().splitlines()
    (out / "results.csv").write_text("\n".join(lines[:-1]) + "\n")  # as if killed
    assert cli.main(_sweep(path, out, "--set", "load.mass=1.5", "--resume")) == 0
    assert sorted((out / "results.csv").read_text().splitlines()) == sorted(lines)
    (out / "sweep.json").unlink()
    capsys.readouterr()
    assert cli.main(_sweep(path, out, "--set", "load.mass=1.5", "--resume")) == 2
    assert "sweep.json" in capsys.readouterr().err


@settings(max_examples=20, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed_a=st.integers(0, 2 ** 31), seed_b=st.integers(0, 2 ** 31),
       samples=st.one_of(st.none(), st.integers(1, 50)))
def test_fingerprints_differ_exactly_where_the_sweeps_do(seed_a, seed_b, samples):
    from amplifier.sweeps import fingerprint
    from amplifier.sweeps.axes import Axis
    from amplifier.sweeps.variant import Context

    ctx = Context(data={"name": "x", "a": 1.0}, base_dir=Path("."), source="x.yaml",
                  paths=("a",), default_controller="closed")
    axes = [Axis("a", 1.0, 2.0, "lin", 0 if samples else 3)]
    a = fingerprint.of(ctx, axes, samples=samples, seed=seed_a)
    b = fingerprint.of(ctx, axes, samples=samples, seed=seed_b)
    diffs = fingerprint.differences(json.loads(fingerprint.to_text(a)), b)
    # the seed matters to random samples only
    assert bool(diffs) == (samples is not None and seed_a != seed_b)
    assert all("--seed" in d for d in diffs)


def test_the_python_api_resumes_only_the_same_sweep_and_holds_its_folder(tmp_path):
    from amplifier.sweeps.fingerprint import NotTheSameSweep

    s = amplifier.load(_scenario(tmp_path))
    out = tmp_path / "sw"
    first = amplifier.sweep(s, ["load.mass=1,2"], duration=0.05, out=out)
    again = amplifier.sweep(s, ["load.mass=1,2"], duration=0.05, out=out, resume=True)
    assert again.skipped == first.total and again.rows == first.rows
    with pytest.raises(NotTheSameSweep, match="duration differs") as info:
        amplifier.sweep(s, ["load.mass=1,2"], duration=0.06, out=out, resume=True)
    assert "--" not in str(info.value)  # the API's words
    with folder_lock.holding(out):
        with pytest.raises(folder_lock.FolderInUse):
            amplifier.sweep(s, ["load.mass=1,2"], duration=0.05, out=out, overwrite=True)
        with pytest.raises(folder_lock.FolderInUse):
            amplifier.worst(s, ["load.mass=1:2"], budget=2, duration=0.05, out=out,
                            overwrite=True)
