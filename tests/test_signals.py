"""Signals and disk faults around worker processes and spilled recordings (real processes).

- A full ``$TMPDIR`` under a long run's spilled recording: exit 3 and one line, nothing in
  ``--out`` (a real 8 MB tmpfs where mounting is allowed; an injected ENOSPC always).
- Spill files of a SIGKILLed run do not outlive the next run.
- SIGTERM / SIGINT to ``hpa compare``, ``hpa sweep`` and ``hpa worst`` (the parent alone,
  or its whole process group as a terminal or a job manager does it): they stop within
  seconds, write what they have, exit 143 / 130 with one line and no traceback, and
  leave no worker running; ``hpa sweep --resume`` then finishes the sweep.
- Workers whose parent is SIGKILLed exit on their own.
"""

from __future__ import annotations

import csv
import errno
import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from unittest import mock

import pytest
from hypothesis import given, settings, strategies as st

from amplifier import cli, recording

LONG = """\
name: long-gas-spring
description: valve shut, a sinusoidal push; long enough to be interrupted
human: {model: force, force: {type: sine, amplitude: 20.0, frequency: 1.0, offset: -40.0}}
controller: {type: closed}
controllers:  # sampled in Python (PYTHON_SAMPLED): each takes minutes over its duration
  - {type: passive_force_scaling, rho: 5.0, virtual_mass: 0.0}
  - {type: passivity_observer, inner: {type: force_scaling, rho: 5.0, virtual_mass: 0.0}}
  - {type: energy_tank, inner: {type: force_scaling, rho: 5.0, virtual_mass: 0.0}}
simulation: {duration: 600.0, output_rate: 1000.0, control_rate: 1000.0}
"""
COMPARED = ["--set", "simulation.duration=3000", "--set", "simulation.output_rate=100"]
"""Each controller of the comparison simulates for minutes, its record stays small: every
bundled controller has a compiled law, which would finish (or record) far more in the same
time, so the comparison runs with :data:`PYTHON_SAMPLED`."""
PYTHON_SAMPLED = {**os.environ, "AMPLIFIER_COMPILED": "interval"}
"""The environment that samples every controller in Python (one compiled call per control
period: :data:`amplifier.compiled.ENV_SWITCH`)."""

linux_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                                reason="finds worker processes through Linux's /proc")

SIGNALS = {"SIGTERM": (signal.SIGTERM, 143), "SIGINT": (signal.SIGINT, 130)}
WAIT = 120.0
"""Seconds a subprocess may take to reach the point where it is signalled."""


def _write(tmp_path: Path) -> Path:
    path = tmp_path / "long.yaml"
    path.write_text(LONG)
    return path


def _start(tmp_path: Path, args, env=None) -> subprocess.Popen:
    """``hpa ARGS`` in ``tmp_path``, in its own process group (so the group can be
    signalled), with SIGINT at its default (a shell may have started us ignoring it)."""
    def child_setup():
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.setpgid(0, 0)

    return subprocess.Popen([sys.executable, "-m", "amplifier", *args], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, preexec_fn=child_setup)


def _wait_for(proc: subprocess.Popen, needle: str, timeout: float = WAIT) -> str:
    """stderr up to the first line holding ``needle``."""
    seen = ""
    deadline = time.monotonic() + timeout
    while needle not in seen:
        left = deadline - time.monotonic()
        assert left > 0 and proc.poll() is None, f"never saw {needle!r}; stderr:\n{seen}"
        ready, _, _ = select.select([proc.stderr], [], [], left)
        if ready:
            line = proc.stderr.readline()
            assert line, f"ended before {needle!r}:\n{seen}"
            seen += line
    return seen


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (Linux /proc)."""
    kids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                kids.append(int(entry.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_workers(proc: subprocess.Popen, n: int, timeout: float = WAIT) -> list[int]:
    deadline = time.monotonic() + timeout
    while True:
        kids = _children(proc.pid)
        if len(kids) >= n:
            return kids
        assert time.monotonic() < deadline and proc.poll() is None, "the workers never started"
        time.sleep(0.1)


def _cpu(pid: int) -> float:
    """CPU seconds ``pid`` has used (Linux /proc)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _wait_cpu(pids, seconds: float, timeout: float = WAIT) -> None:
    """Until every process in ``pids`` has used ``seconds`` of CPU (past its start-up)."""
    deadline = time.monotonic() + timeout
    while min(_cpu(p) for p in pids) < seconds:
        assert time.monotonic() < deadline, "the workers never got going"
        time.sleep(0.1)


def _finish(proc: subprocess.Popen, timeout: float) -> tuple[int, str, str, float]:
    """Wait at most ``timeout`` s; ``(code, stdout, stderr, seconds taken)``."""
    t0 = time.monotonic()
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"still running {timeout} s after the signal")
    return proc.returncode, out, err, time.monotonic() - t0


def _all_gone(pids, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while any(_alive(p) for p in pids):
        left = [p for p in pids if _alive(p)]
        assert time.monotonic() < deadline, f"workers still running: {left}"
        time.sleep(0.1)


def _quiet(err: str) -> None:
    assert "Traceback" not in err and "Terminated" not in err and "Error" not in err, err


def _signal(proc: subprocess.Popen, sig: int, group: bool) -> None:
    if group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)


# ---------------------------------------------------------------- a full $TMPDIR


SPILLED = ["run", "long.yaml", "--out", "out", "--no-plots"]
NO_SPACE = "hpa run: cannot record the simulation: no space left on device (TMPDIR="


@pytest.fixture
def tiny_tmpfs(tmp_path):
    """An 8 MB tmpfs: room for the record's time column (4.8 MB), not for the rest."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    try:
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8M", "tmpfs", str(mnt)],
                              capture_output=True, timeout=30)
    except (OSError, subprocess.SubprocessError) as exc:
        pytest.skip(f"cannot mount a tmpfs here: {exc}")
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True, timeout=30)


def test_full_tmpdir_is_a_clean_failure(tmp_path, tiny_tmpfs):
    _write(tmp_path)
    env = dict(os.environ, TMPDIR=str(tiny_tmpfs))
    done = subprocess.run([sys.executable, "-m", "amplifier", *SPILLED], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=WAIT)
    assert done.returncode == 3, (done.returncode, done.stderr)  # not 135, "Bus error"
    assert done.stderr.splitlines() == [f"{NO_SPACE}{tiny_tmpfs})"]
    assert not (tmp_path / "out").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    assert list(tiny_tmpfs.iterdir()) == []


@pytest.mark.parametrize("fail_at", [0, 1, 5, 6, 12],
                         ids=["time", "states", "last-raw", "first-column", "later-column"])
def test_no_space_for_a_spill_file(tmp_path, monkeypatch, capsys, fail_at):
    """ENOSPC at the ``fail_at``-th allocation (the six raw arrays, then the columns)."""
    calls = []
    real = getattr(os, "posix_fallocate", None)

    def fallocate(fd, offset, length):
        calls.append(length)
        if len(calls) > fail_at:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        if real is None:  # a platform without it: just grow the file
            return os.ftruncate(fd, offset + length)
        return real(fd, offset, length)

    monkeypatch.setattr(os, "posix_fallocate", fallocate, raising=False)
    monkeypatch.setattr(recording, "IN_MEMORY_ROWS", 10)  # 100 samples spill
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # $TMPDIR, as tempfile cached it
    monkeypatch.chdir(tmp_path)
    _write(tmp_path)
    code = cli.main(SPILLED + ["--set", "simulation.duration=0.1"])
    err = capsys.readouterr().err
    assert code == 3
    assert err.splitlines() == [f"{NO_SPACE}{tmp_path})"]
    assert len(calls) == fail_at + 1
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.yaml"]


@settings(max_examples=30)
@given(head=st.binary(max_size=64), sizes=st.lists(st.integers(0, 3 << 20), max_size=3),
       fallocate=st.booleans())
def test_reserve_grows_a_file_and_keeps_its_bytes(head, sizes, fallocate):
    """With ``posix_fallocate`` or without it (explicit writes): the file is as long as the
    largest size asked for (never shorter than it was), its bytes kept, the rest zeros."""
    with tempfile.TemporaryFile(buffering=0) as f, \
            mock.patch.object(os, "posix_fallocate", create=True,
                              new=getattr(os, "posix_fallocate", None) if fallocate else None):
        f.write(head)
        for size in sizes:
            recording.reserve(f, size)
        f.seek(0)
        data = f.read()
    assert len(data) == max([len(head), *sizes])
    assert data[:len(head)] == head and not data[len(head):].strip(b"\0")


# ---------------------------------------------------------------- SIGKILL


def _dead_pid() -> int:
    p = subprocess.Popen(["true"])
    p.wait()
    return p.pid


def test_spill_files_of_killed_runs_are_removed(tmp_path):
    """SIGKILL mid-simulation leaves no spill file; planted ones of dead processes are
    removed by the next spilled run, a live process's stays."""
    _write(tmp_path)
    spill = tmp_path / "spill"
    spill.mkdir()
    env = dict(os.environ, TMPDIR=str(spill))
    proc = _start(tmp_path, SPILLED + ["--progress"], env=env)
    _wait_for(proc, "s simulated (")
    proc.kill()
    proc.communicate(timeout=30)
    assert list(spill.iterdir()) == []  # the record's files never had a name
    dead = _dead_pid()
    stale = [f".hpa-record-{dead}-x1y2", f".hpa-columns-{dead}-z3"]
    mine = f".hpa-record-{os.getpid()}-live"
    old = time.time() - 2 * recording.STALE_AGE
    for name in stale + [mine, "unrelated.txt"]:
        (spill / name).write_bytes(b"\0" * 64)
        os.utime(spill / name, (old, old))
    done = subprocess.run([sys.executable, "-m", "amplifier", *SPILLED, "--overwrite",
                           "--set", "simulation.duration=21"],  # 21001 samples: spilled
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=WAIT)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in spill.iterdir()) == sorted([mine, "unrelated.txt"])
    assert json.loads((tmp_path / "out" / "report.json").read_text())["status"] == "ok"


def test_remove_stale_keeps_live_young_and_foreign_files(tmp_path):
    dead = _dead_pid()
    old = time.time() - 2 * recording.STALE_AGE
    for name in (f".hpa-record-{dead}-a", f".hpa-columns-{dead}-b", f".hpa-record-{os.getpid()}-c",
                 f".hpa-recordx-{dead}-d", f"hpa-record-{dead}-e"):
        (tmp_path / name).write_bytes(b"")
        os.utime(tmp_path / name, (old, old))
    (tmp_path / f".hpa-record-{dead}-young").write_bytes(b"")
    (tmp_path / f".hpa-record-{dead}-dir").mkdir()
    removed = recording.remove_stale(tmp_path)
    assert sorted(removed) == sorted([f".hpa-record-{dead}-a", f".hpa-columns-{dead}-b"])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([
        f".hpa-record-{os.getpid()}-c", f".hpa-recordx-{dead}-d", f"hpa-record-{dead}-e",
        f".hpa-record-{dead}-young", f".hpa-record-{dead}-dir"])


# ---------------------------------------------------------------- hpa compare


@linux_proc
@pytest.mark.parametrize("name, group", [
    ("SIGTERM", False), pytest.param("SIGINT", True, marks=pytest.mark.slow)],
    ids=["SIGTERM-parent", "SIGINT-group"])
def test_compare_stops_promptly_and_writes_what_ran(tmp_path, name, group):
    sig, code = SIGNALS[name]
    _write(tmp_path)
    proc = _start(tmp_path, ["compare", "long.yaml", "--out", "cmp", "--jobs", "2", *COMPARED],
                  env=PYTHON_SAMPLED)
    kids = _wait_workers(proc, 2)
    _wait_cpu(kids, 4.0)  # most likely both simulating; the third waits for a free worker
    _signal(proc, sig, group)
    rc, out, err, took = _finish(proc, 20.0)
    assert rc == code, err
    _quiet(err)
    assert err.splitlines() == [f"hpa compare: interrupted by {name}; the comparison of the "
                                f"controllers that ran is in cmp/comparison.json"]
    assert took < 15.0
    _all_gone(kids)
    rows = json.loads((tmp_path / "cmp" / "comparison.json").read_text())["controllers"]
    assert [r["controller"] for r in rows] == ["passive_force_scaling", "passivity_observer",
                                                 "energy_tank"]
    assert all(r["status"] == "incomplete" for r in rows)
    for r in rows[:2]:  # interrupted: written as such (or, still starting up, not at all)
        folder = tmp_path / "cmp" / r["controller"]
        if r["reason"] == f"interrupted by {name} before its simulation started; no run folder":
            assert not folder.exists()
            continue
        assert r["reason"].startswith(f"interrupted by {name} at t = "), r["reason"]
        rep = json.loads((folder / "report.json").read_text())
        assert rep["status"] == "incomplete" and 0 < rep["t_reached"] < 3000.0
    assert rows[2]["reason"] == f"not run: interrupted by {name} before it started"
    assert rows[2]["min_margin"] is None and not (tmp_path / "cmp" / "energy_tank").exists()
    table = (tmp_path / "cmp" / "comparison.md").read_text()
    assert "| energy_tank (force_scaling) | incomplete |" in table


# ---------------------------------------------------------------- hpa sweep / hpa worst


SWEEP = ["sweep", "long.yaml", "--vary", "human.force.amplitude=10:30:lin:4", "--duration", "60",
         "--jobs", "2", "--out", "sw"]


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@linux_proc
@pytest.mark.parametrize("group", [True, False], ids=["process-group", "parent"])
def test_sweep_sigterm_is_quiet_and_resumable(tmp_path, group):
    _write(tmp_path)
    proc = _start(tmp_path, SWEEP + ["--progress"])  # progress lines off a terminal too
    kids = _wait_workers(proc, 2)
    _wait_for(proc, "sweep: 1/4")  # one row written, the other worker mid-variant
    _signal(proc, signal.SIGTERM, group)
    # the workers stop at once (measured: 0.05 s); the command then writes the interrupted
    # sweep's report, two matplotlib figures: CPU work of 2-4 s on a quiet machine that a
    # loaded CI runner stretches, so the command's own end gets a generous bound
    _all_gone(kids, timeout=10.0)
    rc, out, err, took = _finish(proc, 60.0)
    assert rc == 143, err
    _quiet(err)
    assert [line for line in err.splitlines() if not line.startswith("sweep: ")] == [
        "hpa sweep: interrupted by SIGTERM; the finished variants are in sw/results.csv; "
        "rerun with --resume to finish"]  # after the progress lines, one line
    rows = _rows(tmp_path / "sw" / "results.csv")
    assert 1 <= len(rows) < 4 and all(r["status"] == "ok" for r in rows)
    assert "**Interrupted**" in (tmp_path / "sw" / "sweep.md").read_text()
    done = subprocess.run([sys.executable, "-m", "amplifier", *SWEEP, "--resume", "--no-progress"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=WAIT)
    assert done.returncode == 0, done.stderr
    rows = _rows(tmp_path / "sw" / "results.csv")
    assert sorted(float(r["human.force.amplitude"]) for r in rows) == pytest.approx(
        [10.0, 10.0 + 20 / 3, 10.0 + 40 / 3, 30.0])


@linux_proc
def test_worst_sigterm_to_the_group_writes_the_history(tmp_path):
    _write(tmp_path)
    proc = _start(tmp_path, ["worst", "long.yaml", "--vary", "human.force.amplitude=10:30",
                             "--budget", "40", "--duration", "20", "--jobs", "2", "--out", "w",
                             "--progress"])
    kids = _wait_workers(proc, 2)
    _wait_for(proc, "worst: 1/40 runs")
    _signal(proc, signal.SIGTERM, True)
    rc, out, err, took = _finish(proc, 20.0)
    assert rc == 143, err
    _quiet(err)
    tail = err.splitlines()[-1]
    assert tail.startswith("hpa worst: interrupted by SIGTERM; the ") and tail.endswith(
        " runs so far are in w/worst.json")
    assert not any(line.startswith("hpa worst:") for line in err.splitlines()[:-1])
    _all_gone(kids)
    doc = json.loads((tmp_path / "w" / "worst.json").read_text())
    assert doc["interrupted_by"] == "SIGTERM" and 1 <= doc["evaluations"] < 40
    assert all(h["status"] == "ok" or h["reason"] == "interrupted by SIGTERM"
               for h in doc["history"]), [(h["status"], h.get("reason")) for h in doc["history"]
                                          if h["status"] != "ok"]
    # a run whose worker alone saw the signal first is kept as not run (no margin)
    assert doc["worst"]["min_margin"] == min(h["min_margin"] for h in doc["history"]
                                             if h["status"] == "ok")


def _small_worst(tmp_path, monkeypatch, capsys) -> tuple[int, str]:
    """A five-run worst search of the long scenario in ``tmp_path``, in this process;
    its exit code and stderr."""
    monkeypatch.chdir(tmp_path)
    _write(tmp_path)
    code = cli.main(["worst", "long.yaml", "--vary", "human.force.amplitude=10:30",
                     "--budget", "5", "--duration", "0.2", "--jobs", "1", "--out", "w",
                     "--no-progress"])
    return code, capsys.readouterr().err


@pytest.mark.parametrize("how", ["raised", "incomplete"])
def test_worst_interrupted_during_the_replay_keeps_the_runs(tmp_path, monkeypatch, capsys, how):
    """A signal after the search, while the worst case is replayed: the runs are written
    (without the replay) and the command stops with 143, as during the search."""
    from amplifier import runner

    real = runner.run

    def interrupted(s, out, **kw):
        if how == "raised":  # e.g. while the replay is set up
            raise cli.Terminated()
        result = real(s, out, **kw)  # the simulation itself stopped by the signal
        result.trajectory.status = "incomplete"
        result.trajectory.solver["interrupted_by"] = "SIGTERM"
        return result

    monkeypatch.setattr(runner, "run", interrupted)
    code, err = _small_worst(tmp_path, monkeypatch, capsys)
    assert code == 143, err
    assert err.splitlines() == ["hpa worst: interrupted by SIGTERM; the 5 runs so far are in "
                                "w/worst.json"]
    doc = json.loads((tmp_path / "w" / "worst.json").read_text())
    assert doc["interrupted_by"] == "SIGTERM" and doc["evaluations"] == 5
    assert all(h["status"] == "ok" for h in doc["history"])
    assert "replay_min_margin" not in doc["worst"]
    assert (tmp_path / "w" / "worst.yaml").exists()


def test_worst_signal_held_until_the_folder_is_published(tmp_path, monkeypatch, capsys):
    """A signal during the final flush and rename of the worst folder waits for it: the
    finished search is kept whole (with its replay) and the command says so."""
    from amplifier import output

    real = output.finish

    def finish_then_signal(*a, **kw):
        real(*a, **kw)
        signal.raise_signal(signal.SIGTERM)  # held by output.building until here

    monkeypatch.setattr(output, "finish", finish_then_signal)
    code, err = _small_worst(tmp_path, monkeypatch, capsys)
    assert code == 143, err
    assert err.splitlines() == ["hpa worst: interrupted by SIGTERM after the finished search "
                                "was written to w/worst.json"]
    doc = json.loads((tmp_path / "w" / "worst.json").read_text())
    assert "interrupted_by" not in doc and "replay_min_margin" in doc["worst"]


@pytest.mark.parametrize("name", ["SIGTERM", "SIGINT"])
def test_an_interrupt_lost_in_a_c_callback_is_delivered_again(name):
    """A signal whose handler runs inside a C callback (llvmlite's object-cache callback
    while numba loads a kernel, say) raises where Python prints "Exception ignored" and
    drops it; the command would go on as if never signalled. It is delivered again and
    interrupts once the callback has returned."""
    import ctypes

    sig, _ = SIGNALS[name]
    ran_on = []

    @ctypes.CFUNCTYPE(None)
    def callback():
        signal.raise_signal(sig)  # its handler raises in here, and the exception is lost
        ran_on.append(True)

    with cli._SigtermAsInterrupt(), pytest.raises(KeyboardInterrupt) as caught:
        callback()
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            time.sleep(0.01)
    assert not ran_on  # the handler did raise inside the callback
    assert getattr(caught.value, "signal_name", "SIGINT") == name


def test_a_worker_interrupt_lost_in_a_c_callback_stops_the_task():
    """The same in a worker process: the task is interrupted after the callback (the lost
    interrupt does not count as the task's one)."""
    import ctypes

    from amplifier import workers

    old = signal.signal(signal.SIGTERM, workers._on_signal)
    workers.redeliver_lost_signals()

    @ctypes.CFUNCTYPE(None)
    def callback():
        signal.raise_signal(signal.SIGTERM)

    try:
        with pytest.raises(workers.WorkerInterrupt) as caught, workers.task():
            callback()
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:
                time.sleep(0.01)
        assert caught.value.signal_name == "SIGTERM"
    finally:
        signal.signal(signal.SIGTERM, old)


@linux_proc
def test_workers_exit_with_a_killed_parent(tmp_path):
    _write(tmp_path)
    proc = _start(tmp_path, SWEEP + ["--no-progress"])
    kids = _wait_workers(proc, 2)
    time.sleep(1.0)
    proc.kill()
    proc.communicate(timeout=30)
    _all_gone(kids, timeout=5.0)


@linux_proc
@pytest.mark.slow  # the full paper's first stages take 20 s before the table starts
def test_paper_sigterm_to_the_group_stops_the_table_and_writes_nothing(tmp_path):
    """``hpa paper --jobs 2`` signalled while its workers solve the two-chamber table: it
    stops within seconds with 143 and one line, no worker left, and no paper folder (it
    is written whole or not at all), nor a temporary one."""
    proc = _start(tmp_path, ["paper", "--out", "paper", "--jobs", "2", "--progress"])
    _wait_for(proc, "Theorem 1 for two chambers")
    kids = _wait_workers(proc, 2)
    _wait_cpu(kids, 1.0)  # both solving a start state
    _signal(proc, signal.SIGTERM, True)
    rc, out, err, took = _finish(proc, 20.0)
    assert rc == 143, err
    _quiet(err)
    assert err.splitlines()[-1] == ("hpa paper: interrupted by SIGTERM; no paper folder was "
                                    "written (paper is untouched)")
    assert took < 15.0
    _all_gone(kids)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def _nap(seconds: float, tag: int) -> int:
    """A task of :func:`amplifier.paper.parallel.map_ordered` (module level: picklable)."""
    time.sleep(seconds)
    return tag


def test_paper_pool_keeps_the_order_of_the_states():
    from amplifier.paper import parallel

    items = [(0.3, 0), (0.0, 1), (0.1, 2), (0.0, 3)]  # the first finishes last
    done = []
    assert parallel.map_ordered(_nap, items, jobs=2,
                                done=lambda k, n: done.append((k, n))) == [0, 1, 2, 3]
    assert done == [(k, 4) for k in range(1, 5)]
    assert parallel.map_ordered(_nap, items, jobs=1) == [0, 1, 2, 3]


def _descendants(pid: int) -> set[int]:
    found, todo = set(), [pid]
    while todo:
        for kid in _children(todo.pop()):
            if kid not in found:
                found.add(kid)
                todo.append(kid)
    return found


def _pool_workers(me: int, before: set[int]) -> list[int]:
    """The worker processes started since ``before``: the leaves among this process's new
    descendants (a forkserver is their parent, not a worker; nor is the resource tracker)."""
    new = _descendants(me) - before
    parents = set()
    for p in new:
        try:
            parents.add(int((Path("/proc") / str(p) / "stat").read_text().rsplit(")", 1)[1]
                            .split()[1]))
        except OSError:
            pass
    workers_ = []
    for p in new - parents:
        try:
            cmd = (Path("/proc") / str(p) / "cmdline").read_bytes()
        except OSError:
            continue
        if b"resource_tracker" not in cmd:
            workers_.append(p)
    return workers_


@linux_proc
@pytest.mark.parametrize("start", ["fork", "forkserver"])
def test_paper_pool_stops_its_workers_on_sigterm(start, monkeypatch):
    """SIGTERM to the process solving the start states (as ``hpa paper`` turns it into an
    interrupt): the interrupt is raised within seconds and no worker is left, whichever
    way the workers started (:func:`amplifier.workers.context`: fork from the command
    line, a forkserver where other threads run)."""
    import multiprocessing
    import threading

    from amplifier import workers
    from amplifier.paper import parallel

    if workers.count(2, 4) < 2:
        pytest.skip("one core: the start states are solved in this process")
    monkeypatch.setattr(workers, "context", lambda: multiprocessing.get_context(start))
    me = os.getpid()
    before = _descendants(me)  # other tests may have left processes of their own
    pool: list = []

    def signal_me():
        pool.extend(_pool_workers(me, before))  # the pool's workers
        os.kill(me, signal.SIGTERM)

    timer = threading.Timer(1.0 if start == "fork" else 5.0, signal_me)
    t0 = time.monotonic()
    with cli._SigtermAsInterrupt(), pytest.raises(KeyboardInterrupt) as caught:
        timer.start()
        parallel.map_ordered(_nap, [(60.0, k) for k in range(4)], jobs=2)
    timer.join()
    assert getattr(caught.value, "signal_name", None) == "SIGTERM"
    assert time.monotonic() - t0 < timer.interval + 10.0
    assert len(pool) == 2
    _all_gone(pool, timeout=5.0)
