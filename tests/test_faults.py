"""Faults and long runs: nothing lost, nothing half-written, memory bounded, runs repeatable.

- SIGTERM / SIGINT during a run (a real ``hpa`` process): exit code 143 / 130, no
  traceback, and the run folder is absent, the previous one, or a new one marked
  ``"status": "incomplete"`` whose CSV has only complete rows.
- A full disk: the run folder cannot be written (``chmod`` where that blocks writes,
  otherwise ``OSError(ENOSPC)`` injected while writing the CSV or flushing it to disk):
  exit code 3, a clear message, no run folder and no temporary left behind, a previous
  run folder unchanged.
- A solver that cannot continue (an impossible scenario, a failing integrator, a
  non-physical state, a controller that returns NaN): ``"status": "failed"`` with the
  reason, the time and the state, everything simulated up to then written, exit code 3.
- Long runs are recorded in bounded memory (:mod:`amplifier.recording`), and the
  chunked recording gives byte-identical files; the same scenario (and seed) gives
  byte-identical ``timeseries.csv`` and the same ``report.json`` numbers.
"""

from __future__ import annotations

import csv
import errno
import json
import math
import multiprocessing
import os
import select
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from amplifier import (cli, compiled, integrate, loop, output, passivity, recording, report,
                       scenario, workers)
from amplifier import simulation as simulate_mod

ROOT = Path(__file__).resolve().parents[1]

LONG = """\
name: long-gas-spring
description: valve shut, a sinusoidal push; long enough to be interrupted
human: {model: force, force: {type: sine, amplitude: 20.0, frequency: 1.0, offset: -40.0}}
controller: {type: closed}
simulation: {duration: 600.0, output_rate: 1000.0, control_rate: 1000.0}
"""

SHORT = """\
name: short
human: {model: force, force: {type: sine, amplitude: 20.0, frequency: 1.0, offset: -40.0}}
controller: {type: closed}
simulation: {duration: 0.1}
"""

IMPOSSIBLE = """\
name: impossible
description: a 10 MN push from t = 0.05 s on a tiny dead volume; the solver cannot follow
actuator:
  dead_length: 1.0e-5
  end_stop: {stiffness: 1.0, damping: 0.0}
  heat_transfer: {model: adiabatic}
  initial: {x: 0.05, v: 0.0, p: 1.0e5}
human: {model: force, force: {type: step, before: 0.0, after: -1.0e7, time: 0.05}}
controller: {type: closed}
simulation: {duration: 0.2}
"""


def _env(**extra) -> dict:
    env = dict(os.environ)
    env.update(extra)
    return env


def _no_temporaries(folder: Path) -> None:
    left = [p.name for p in folder.iterdir() if p.name.startswith(".")]
    assert not left, f"temporaries left behind: {left}"


def check_run_folder(folder: Path, status: str) -> dict:
    """A run folder with ``status``, whose CSV rows are all complete and whose last time
    is ``t_reached``. Returns ``report.json``."""
    rep = json.loads((folder / "report.json").read_text())
    assert rep["status"] == status
    for name in ("report.md", "scenario.yaml", "timeseries.csv"):
        assert (folder / name).exists()
    with open(folder / "timeseries.csv", newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    assert header[:6] == ["t", "x", "v", "p", "T", "m"]
    assert all(len(r) == len(header) for r in body), "a row is incomplete"
    data = np.array(body, dtype=float).reshape(len(body), len(header))
    assert (folder / "timeseries.csv").read_bytes().endswith(b"\n")
    if len(body):
        t = data[:, 0]
        assert np.all(np.diff(t) > 0)
        assert t[-1] == rep["t_reached"]
        for j, name in enumerate(header):
            if name in ("p", "m", "T"):
                assert np.all(np.isfinite(data[:, j])) and np.all(data[:, j] > 0)
    if status != "ok":
        assert rep["reason"] and " t = " in rep["reason"]
        assert rep["stop_state"] is None or rep["stop_state"]["t"] == rep["t_reached"]
    return rep


# ---------------------------------------------------------------- signals


def _start_and_signal(tmp_path: Path, sig: int, extra_args=(), env=None, wait_rows=0.3):
    """Start ``hpa run`` on LONG, send ``sig`` once the simulation runs; (code, out, err)."""
    (tmp_path / "long.yaml").write_text(LONG)
    proc = subprocess.Popen(
        [sys.executable, "-m", "amplifier", "run", "long.yaml", "--out", "out", "--no-plots",
         "--progress", *extra_args],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        # a shell may have started us with SIGINT ignored; the child must see Ctrl-C
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    seen = ""
    deadline = time.monotonic() + 180
    try:
        while "s simulated (" not in seen:
            left = deadline - time.monotonic()
            assert left > 0 and proc.poll() is None, f"no progress line; stderr so far:\n{seen}"
            ready, _, _ = select.select([proc.stderr], [], [], left)
            if ready:
                line = proc.stderr.readline()
                assert line, f"hpa ended early:\n{seen}"
                seen += line
        time.sleep(wait_rows)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, out, seen + err


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)],
                         ids=["SIGTERM", "SIGINT"])
def test_signal_during_run_writes_incomplete_folder(tmp_path, sig, code, monkeypatch):
    rc, out, err = _start_and_signal(tmp_path, sig, env=_env(AMPLIFIER_COMPILED="0"))
    assert rc == code, err
    assert "Traceback" not in err
    name = "SIGTERM" if sig == signal.SIGTERM else "SIGINT"
    folder = tmp_path / "out"
    assert folder.exists(), "signalled during the simulation: the part simulated is written"
    rep = check_run_folder(folder, "incomplete")
    assert 0 < rep["t_reached"] < 600.0
    assert rep["reason"].startswith(f"interrupted by {name} at t = ")
    assert rep["solver"]["interrupted_by"] == name
    assert f"interrupted by {name}" in err and "status: incomplete" in err
    assert (folder / "report.md").read_text().startswith("# INCOMPLETE")
    _no_temporaries(tmp_path)
    # what was written is exactly what a run that ends there writes
    monkeypatch.setenv("AMPLIFIER_COMPILED", "0")
    assert cli.main(["run", str(tmp_path / "long.yaml"), "--out", str(tmp_path / "short"),
                     "--no-plots", "--set", f"simulation.duration={rep['t_reached']!r}"]) == 0
    assert (tmp_path / "short" / "timeseries.csv").read_bytes() == \
        (folder / "timeseries.csv").read_bytes()


@pytest.mark.slow
def test_sigterm_during_compiled_run(tmp_path):
    """The same on the compiled path (the kernel hands back control between chunks)."""
    rc, out, err = _start_and_signal(tmp_path, signal.SIGTERM, wait_rows=0.5)
    assert rc == 143 and "Traceback" not in err, err
    if (tmp_path / "out").exists():
        check_run_folder(tmp_path / "out", "incomplete")
    _no_temporaries(tmp_path)


def test_sigterm_with_overwrite_keeps_previous_or_writes_incomplete(tmp_path):
    (tmp_path / "long.yaml").write_text(LONG)
    previous = tmp_path / "out"
    previous.mkdir()
    (previous / "report.json").write_text('{"status": "ok", "previous": true}\n')
    output.write_marker(previous, "run")  # --overwrite replaces only a folder hpa wrote
    rc, out, err = _start_and_signal(tmp_path, signal.SIGTERM, ["--overwrite"],
                                     env=_env(AMPLIFIER_COMPILED="0"))
    assert rc == 143 and "Traceback" not in err, err
    rep = json.loads((previous / "report.json").read_text())
    if rep.get("previous"):
        assert sorted(p.name for p in previous.iterdir()) == [output.MARKER, "report.json"]
    else:
        check_run_folder(previous, "incomplete")
    _no_temporaries(tmp_path)


def test_interrupt_in_process_marks_incomplete(tmp_path, monkeypatch, capsys):
    """A KeyboardInterrupt at the 50th hold interval: the rows before it, complete."""
    monkeypatch.setenv("AMPLIFIER_COMPILED", "0")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.yaml").write_text(SHORT)
    real, calls = loop._plant_interval, [0]  # the loop's interval, interpreted

    def interrupting(*args, **kw):
        calls[0] += 1
        if calls[0] == 50:
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(loop, "_plant_interval", interrupting)
    monkeypatch.setattr(compiled, "_INTERPRETED", None)  # the loop's copies see it
    assert cli.main(["run", "s.yaml", "--out", "out", "--no-plots"]) == 130
    err = capsys.readouterr().err
    assert "interrupted by SIGINT" in err and "Traceback" not in err
    rep = check_run_folder(tmp_path / "out", "incomplete")
    assert rep["t_reached"] == pytest.approx(0.049)


# ---------------------------------------------------------------- full disk


def _is_root() -> bool:
    return hasattr(os, "geteuid") and os.geteuid() == 0


@pytest.mark.skipif(_is_root() or not hasattr(os, "geteuid"),
                    reason="chmod does not stop root from writing (see the ENOSPC tests)")
def test_unwritable_output_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.yaml").write_text(SHORT)
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o500)
    try:
        code = cli.main(["run", "s.yaml", "--out", "ro/out", "--no-plots"])
    finally:
        parent.chmod(0o700)
    err = capsys.readouterr().err
    assert code == 3 and "Traceback" not in err
    assert "cannot write the run folder" in err and "Permission denied" in err
    assert list(parent.iterdir()) == []


class _FullDisk:
    """A text file that takes ``room`` characters, then fails with ENOSPC."""

    def __init__(self, path, room: int):
        self._f = open(path, "w", encoding="utf-8", newline="")
        self._room = room

    def write(self, text):
        if len(text) > self._room:
            self._f.write(text[:self._room])
            self._room = 0
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), self._f.name)
        self._room -= len(text)
        return self._f.write(text)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._f.close()
        return False

    def __getattr__(self, name):
        return getattr(self._f, name)


@pytest.mark.parametrize("previous", [False, True], ids=["fresh", "over-previous"])
def test_disk_full_while_writing_csv(tmp_path, monkeypatch, capsys, previous):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.yaml").write_text(SHORT)
    args = ["run", "s.yaml", "--out", "out", "--no-plots"]
    if previous:
        assert cli.main(args) == 0
        before = {p.name: p.read_bytes() for p in (tmp_path / "out").iterdir()}
        args.append("--overwrite")
    capsys.readouterr()
    monkeypatch.setattr(report, "open", lambda path, *a, **kw: _FullDisk(path, 5000), raising=False)
    assert cli.main(args) == 3
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "cannot write the run folder" in err and "No space left on device" in err
    if previous:
        assert {p.name: p.read_bytes() for p in (tmp_path / "out").iterdir()} == before
    else:
        assert not (tmp_path / "out").exists()
    _no_temporaries(tmp_path)


def test_disk_full_when_flushing_to_disk(tmp_path, monkeypatch, capsys):
    """Delayed allocation: the error shows at fsync; the folder never gets its name."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.yaml").write_text(SHORT)

    def no_space(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", no_space)
    assert cli.main(["run", "s.yaml", "--out", "out", "--no-plots"]) == 3
    err = capsys.readouterr().err
    assert "No space left on device" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
    _no_temporaries(tmp_path)


# ---------------------------------------------------------------- solver failures


def test_impossible_scenario_fails_cleanly(tmp_path):
    (tmp_path / "s.yaml").write_text(IMPOSSIBLE)
    proc = subprocess.run([sys.executable, "-m", "amplifier", "run", "s.yaml", "--out", "out"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 3, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "simulation failed: solver:" in proc.stderr and "status: failed" in proc.stderr
    rep = check_run_folder(tmp_path / "out", "failed")
    assert rep["reason"].startswith("solver: ")
    assert "state x=" in rep["reason"]
    assert 0.04 < rep["t_reached"] < 0.2
    assert rep["stop_state"]["t"] == rep["t_reached"]
    assert (tmp_path / "out" / "report.md").read_text().startswith("# FAILED")
    assert list((tmp_path / "out").glob("*.png")), "the figures of the part simulated"
    _no_temporaries(tmp_path)


@pytest.mark.parametrize("error, expect", [
    (integrate.IntegrationError("step size fell below 1.0e-12 s at t = 0.0305 s"),
     "solver: step size fell below"),
    (ZeroDivisionError("float division by zero"), "solver: ZeroDivisionError: float division by zero"),
    (ValueError("math domain error"), "solver: ValueError: math domain error"),
], ids=["integration-error", "zero-division", "math-domain"])
def test_failing_integrator(tmp_path, monkeypatch, capsys, error, expect):
    monkeypatch.setenv("AMPLIFIER_COMPILED", "0")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.yaml").write_text(SHORT)
    real = loop._plant_interval  # the loop's interval, interpreted

    def failing(t0, t1, *args):
        if t0 >= 0.03 - 1e-12:
            if isinstance(error, integrate.IntegrationError):  # the integrator's status
                return args[1], 0, 0, integrate.STEP_FLOOR, t0 + 5e-4
            raise error
        return real(t0, t1, *args)

    monkeypatch.setattr(loop, "_plant_interval", failing)
    monkeypatch.setattr(compiled, "_INTERPRETED", None)  # the loop's copies see it
    assert cli.main(["run", "s.yaml", "--out", "out", "--no-plots"]) == 3
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "simulation failed" in err
    assert "FAILED" in out
    rep = check_run_folder(tmp_path / "out", "failed")
    assert rep["reason"].startswith(expect)
    assert rep["t_reached"] == pytest.approx(0.03)
    assert rep["stop_state"]["m"] > 0


def test_non_physical_state(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("AMPLIFIER_COMPILED", "0")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.yaml").write_text(SHORT)
    real = loop._plant_interval  # the loop's interval, interpreted: y is its third argument

    def leaking(t0, t1, y, *args):
        result = real(t0, t1, y, *args)
        if t1 >= 0.02 - 1e-12:
            y[2] = -1e-9  # chamber mass
        return result

    monkeypatch.setattr(loop, "_plant_interval", leaking)
    monkeypatch.setattr(compiled, "_INTERPRETED", None)  # the loop's copies see it
    assert cli.main(["run", "s.yaml", "--out", "out", "--no-plots"]) == 3
    rep = check_run_folder(tmp_path / "out", "failed")
    assert rep["reason"].startswith("non-physical state at t = 0.02 s: chamber mass <= 0")
    assert rep["t_reached"] == pytest.approx(0.019)  # the bad state itself is not recorded


def test_failure_before_the_first_sample(tmp_path, monkeypatch, capsys):
    """A controller that returns NaN at t = 0: a run folder with no samples, status failed."""
    from amplifier.controllers.closed import Closed

    monkeypatch.setenv("AMPLIFIER_COMPILED", "0")
    monkeypatch.setattr(Closed, "sample", lambda self, m: math.nan)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.yaml").write_text(SHORT)
    assert cli.main(["run", "s.yaml", "--out", "out"]) == 3
    err = capsys.readouterr().err
    assert "Traceback" not in err and "non-finite command at t = 0 s" in err
    rep = check_run_folder(tmp_path / "out", "failed")
    assert rep["t_reached"] == 0.0 and rep["c2"] is None and rep["passive"] is False
    assert (tmp_path / "out" / "timeseries.csv").read_text().count("\n") == 1


# ---------------------------------------------------------------- long runs, repeatability

PAPER = (ROOT / "scenarios" / "paper-sinusoid.yaml").read_text()


def _chunked(monkeypatch, rows: int = 700, chunk: int = 256) -> None:
    monkeypatch.setattr(recording, "IN_MEMORY_ROWS", rows)
    monkeypatch.setattr(recording, "CHUNK_ROWS", chunk)


def _verdict_numbers(v) -> dict:
    out = {"min_supplied": v.min_supplied, "energy_balance": v.energy_balance,
           "air": v.air, "tracking": v.tracking}
    for k, sv in v.storages.items():
        out[k] = {**sv.summary(), "violations": sv.violations,
                  "S": np.asarray(sv.S).tolist(), "margin": np.asarray(sv.margin).tolist()}
    return out


@pytest.mark.parametrize("started", [False, True])
def test_interrupt_while_the_releaser_starts_leaves_a_record_close_can_close(
        tmp_path, monkeypatch, started):
    """A signal landing inside ``ticker`` (before or after the releasing thread starts) is
    an exception there; the ``close`` that follows neither fails nor leaves the thread."""
    record = recording.RawRecord(64, {"t": 1, "y": 2}, directory=tmp_path, in_memory_rows=8)
    assert record.spilled
    threads = []
    real_start = recording.threading.Thread.start

    def interrupted_start(thread):
        threads.append(thread)
        if started:
            real_start(thread)
        raise KeyboardInterrupt

    monkeypatch.setattr(recording.threading.Thread, "start", interrupted_start)
    with pytest.raises(KeyboardInterrupt):
        record.ticker(None)
    monkeypatch.undo()
    record.close()
    assert len(threads) == 1
    if started:
        threads[0].join(timeout=60)
    assert not threads[0].is_alive()


def test_chunked_recording_is_identical(tmp_path, monkeypatch):
    """A run spilled to disk in chunks writes the same bytes and numbers as in memory."""
    s = scenario.load(ROOT / "scenarios" / "wall-contact.yaml", ["simulation.duration=3.0"])
    mem_traj = simulate_mod.simulate(s)
    mem = passivity.judge(mem_traj)
    assert recording.stored(mem_traj.columns) is None
    _chunked(monkeypatch)
    disk_traj = simulate_mod.simulate(s)
    assert recording.stored(disk_traj.columns) is not None
    disk = passivity.judge(disk_traj)
    assert mem.main.violations, "the scenario should violate passivity (a useful check)"
    a, b = _verdict_numbers(mem), _verdict_numbers(disk)
    rms_a, rms_b = a.pop("tracking"), b.pop("tracking")
    assert a == b
    for key in rms_a:
        assert rms_b[key] == pytest.approx(rms_a[key], rel=1e-12)
    for name in mem_traj.columns:
        assert np.array_equal(mem_traj.columns[name], disk_traj.columns[name], equal_nan=True), name
    report.write_run(tmp_path / "mem", mem_traj, mem, "x", plots=False)
    report.write_run(tmp_path / "disk", disk_traj, disk, "x", plots=False)
    assert (tmp_path / "mem" / "timeseries.csv").read_bytes() == \
        (tmp_path / "disk" / "timeseries.csv").read_bytes()


def test_chunked_violations_across_chunk_edges():
    """Violation intervals found block by block equal those of the whole array."""
    rng = np.random.default_rng(3)
    for trial in range(200):
        n = int(rng.integers(1, 60))
        margin = rng.choice([-1.0, 1.0], size=n) * rng.uniform(0.5, 2.0, size=n)
        t = np.cumsum(rng.uniform(0.1, 1.0, size=n))
        expected, start = [], None  # sample by sample, the plain way
        for i in range(n + 1):
            bad = i < n and margin[i] < -0.1
            if bad and start is None:
                start = i
            elif not bad and start is not None:
                expected.append({"t_start": float(t[start]), "t_end": float(t[i - 1]),
                                 "worst": float(min(margin[start:i]))})
                start = None
        assert passivity.violation_intervals(t, margin, 0.1) == expected
        v = passivity._Violations(0.1)
        edges = sorted(set(rng.integers(0, n + 1, size=int(rng.integers(0, 6))).tolist()) | {0, n})
        for a, b in zip(edges[:-1], edges[1:]):
            v.add(t[a:b], margin[a:b])
        assert v.result() == expected, (trial, edges)


def _run_twice(tmp_path, text, name, *extra):
    (tmp_path / f"{name}.yaml").write_text(text)
    reports, csvs = [], []
    for i in range(2):
        out = tmp_path / f"{name}-{i}"
        assert cli.main(["run", str(tmp_path / f"{name}.yaml"), "--out", str(out), "--no-plots",
                         *extra]) in (0, 1)
        rep = json.loads((out / "report.json").read_text())
        rep["solver"].pop("wall_time")
        reports.append(rep)
        csvs.append((out / "timeseries.csv").read_bytes())
    return reports, csvs


def test_deterministic(tmp_path, capsys):
    text = PAPER.replace("duration: 10.0", "duration: 1.0")
    reports, csvs = _run_twice(tmp_path, text, "paper")
    assert csvs[0] == csvs[1]
    assert reports[0] == reports[1]


def test_deterministic_with_sensor_noise(tmp_path, capsys):
    if "sensors" not in scenario.Scenario.model_fields:
        pytest.skip("no sensors section in this version")
    text = PAPER.replace("duration: 10.0", "duration: 0.5") + \
        "sensors: {noise: {p: 200.0, Fh: 0.5}, seed: 7}\n"
    reports, csvs = _run_twice(tmp_path, text, "noisy")
    assert csvs[0] == csvs[1] and reports[0] == reports[1]
    other, other_csv = _run_twice(tmp_path, text.replace("seed: 7", "seed: 8"), "noisy8")
    assert other_csv[0] != csvs[0], "the seed should matter"


def _compiled_available() -> bool:
    try:
        from amplifier import compiled
        return bool(compiled.available())
    except Exception:
        return False


MEMORY_PROBE = textwrap.dedent("""
    import json, resource, sys
    from pathlib import Path
    from amplifier import recording, runner, scenario

    def status(key):
        with open("/proc/self/status") as f:
            return next(int(l.split()[1]) for l in f if l.startswith(key + ":"))

    warm = scenario.load(sys.argv[1], ["simulation.duration=25.0"])   # spilled too
    runner.run(warm, Path(sys.argv[2]) / "warm", plots=False)   # loads what a run loads
    if sys.argv[3] == "memory":
        recording.IN_MEMORY_ROWS = 10 ** 9
    try:  # Linux: the peak of this run alone, from the resident set now
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        before, peak = status("VmRSS"), lambda: status("VmHWM")
    except OSError:  # elsewhere: the growth of the process's peak
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        peak = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    s = scenario.load(sys.argv[1])
    result = runner.run(s, Path(sys.argv[2]) / "long", plots=False)
    print(json.dumps({"growth_kib": peak() - before, "n": result.trajectory.n,
                      "status": result.trajectory.status}))
""")


FULL_FRACTION = 1 / 3
"""A spilled run's peak growth must stay below this fraction of holding it in memory."""


def _full_kib(n: int) -> float:
    """What holding ``n`` samples costs, KiB: about 50 floats each (the recorded states and
    outputs, the derived columns and the monitor's arrays; a 600 s run measured 47 before
    the energy budget's two quadratures and three columns, which a 60 s run held in memory
    measures at 10 % more)."""
    return n * 50 * 8 / 1024


def _memory_growth(tmp_path, duration: float, mode: str) -> dict:
    (tmp_path / "long.yaml").write_text(LONG.replace("duration: 600.0", f"duration: {duration}"))
    proc = subprocess.run([sys.executable, "-c", MEMORY_PROBE, str(tmp_path / "long.yaml"),
                           str(tmp_path / mode), mode], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_long_run_memory_is_bounded(tmp_path, request):
    """Peak RSS growth of a 60 s run at 1 kHz stays far below what holding it costs."""
    if not (_compiled_available() or request.config.getoption("--slow")):
        pytest.skip("the pure-Python loop takes ~15 s for this run: run with --slow")
    got = _memory_growth(tmp_path, 60.0, "chunked")
    assert got["status"] == "ok" and got["n"] == 60001
    assert got["growth_kib"] < FULL_FRACTION * _full_kib(got["n"]), (got, _full_kib(got["n"]))


@pytest.mark.slow
def test_long_run_memory_in_memory_mode_for_reference(tmp_path):
    """The same run held in memory grows by about the full size: the probe can tell."""
    held = _memory_growth(tmp_path, 60.0, "memory")
    chunked = _memory_growth(tmp_path, 60.0, "chunked")
    assert held["growth_kib"] > 0.7 * _full_kib(held["n"]), (held, _full_kib(held["n"]))
    assert chunked["growth_kib"] < 0.25 * held["growth_kib"], (chunked, held)


def test_compare_with_spilled_runs_in_worker_processes(tmp_path, monkeypatch, capsys):
    """Spilled trajectories come back from ``hpa compare``'s worker processes intact."""
    _chunked(monkeypatch, rows=300, chunk=128)  # forked workers inherit the thresholds
    # forked, whatever threads earlier tests left (amplifier.workers.context)
    monkeypatch.setattr(workers, "context", lambda: multiprocessing.get_context("fork"))
    plots = report.plots_module()  # figures are not the point here, and cost seconds
    monkeypatch.setattr(plots, "run_figures", lambda *a, **kw: {})
    monkeypatch.setattr(plots, "plot_comparison", lambda *a, **kw: plots._new_figure(1.0, 1.0))
    (tmp_path / "c.yaml").write_text(PAPER.replace("duration: 10.0", "duration: 0.5"))
    assert cli.main(["compare", str(tmp_path / "c.yaml"), "--out", str(tmp_path / "cmp"),
                     "--controllers", "force_scaling,closed", "--jobs", "2"]) == 0
    rows = json.loads((tmp_path / "cmp" / "comparison.json").read_text())["controllers"]
    assert [r["status"] for r in rows] == ["ok", "ok"]
    for name in ("force_scaling", "closed"):
        check_run_folder(tmp_path / "cmp" / name, "ok")
