"""Exit codes that nothing but the verdict changes, signals in every command, and faults of
the environment as one line naming what the user can fix (docs/reference.md, "Exit codes
and signals"; docs/troubleshooting.md).

- Standard output or error gone (a reader that left, a closed descriptor) never changes
  the exit code: a NOT PASSIVE run still exits 1.
- An interrupted simulation is a result only where that is documented (``hpa run``'s
  incomplete folder): elsewhere (``hpa linear``'s check, ``hpa paper``'s task, the Python
  API) the interrupt propagates, exit 130/143 and nothing written; Ctrl-C in a loop over
  ``amplifier.simulate`` stops the loop.
- An invalid ``MPLBACKEND``, a damaged compile cache, a full or read-only disk, a deleted
  current folder: the run is kept where it can be, otherwise one line naming ``--out``, the
  file or the folder, never a hidden temporary or nothing.
- Worker processes are never more than the work or the cores, and threads of the Python API
  starting worker processes do not deadlock them.
"""

from __future__ import annotations

import errno
import json
import os
import select
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from hypothesis import given, strategies as st

import amplifier
from amplifier import cli, output, workers

ROOT = Path(__file__).resolve().parents[1]
WALL = ROOT / "scenarios" / "wall-contact.yaml"
NOT_PASSIVE = [str(WALL), "--controller", "force_scaling", "--set", "simulation.duration=0.3",
               "--no-plots"]
"""``hpa run`` of these arguments is NOT PASSIVE (exit 1): force_scaling on wall-contact."""

SHORT = """\
name: short
human: {model: force, force: {type: sine, amplitude: 20.0, frequency: 1.0, offset: -40.0}}
controller: {type: closed}
simulation: {duration: 0.05}
"""


def _hpa(args, cwd, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "amplifier", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600, **kw)


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and "internal error" not in err, err
    return lines[0]


# ---------------------------------------------------------------- standard streams


CASES = {  # arguments -> the exit code they must give whatever becomes of the output
    "run, not passive": (["run", *NOT_PASSIVE], 1),
    "validate, invalid": (["validate", str(WALL), "--set", "actuator.bore=-1"], 2),
    "scenarios": (["scenarios"], 0),
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("stream", ["reader gone", "closed"])
def test_a_lost_standard_output_never_changes_the_exit_code(tmp_path, case, stream):
    args, code = CASES[case]
    if args[0] == "run":
        args = args + ["--out", str(tmp_path / "r")]
    cmd = [sys.executable, "-m", "amplifier", *args]
    if stream == "closed":  # `hpa ... >&- 2>&-`
        proc = subprocess.Popen(cmd, cwd=tmp_path, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                preexec_fn=lambda: (os.close(1), os.close(2)))
    else:  # `hpa ... | true`: the reader has left before the first line
        r, w = os.pipe()
        os.close(r)
        proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=w, stderr=subprocess.DEVNULL)
        os.close(w)
    assert proc.wait(timeout=600) == code
    if args[0] == "run":
        assert json.loads((tmp_path / "r" / "report.json").read_text())["passive"] is False


def test_error_lines_escape_control_characters(tmp_path, capsys):
    for text in ("pa\x1b[31mper\nsinusoid", "\r\x07\x7f\u009b\u202e"):
        assert cli.main(["init", text, str(tmp_path)]) == 2
        err = capsys.readouterr().err
        line = _one_line(err)
        assert line.isprintable(), repr(line)


@given(st.text(min_size=1, max_size=30))
def test_any_name_given_to_init_is_one_printable_error_line(name):
    from amplifier import bundled
    from amplifier.cli.streams import escape

    if bundled.resolve(name) is not None:
        return
    line = escape(f"hpa init: {bundled.unknown(name)}")
    assert "\n" not in line and "\r" not in line and line.isprintable()


# ---------------------------------------------------------------- interrupts


def _stops_at(s, t_stop: float, build=None):
    """The scenario's controller, raising ``KeyboardInterrupt`` (Ctrl-C) at its first sample
    from ``t_stop`` s on (a subclass: run in Python, sampled at every control period)."""
    from amplifier import assemble
    from amplifier.controllers import registry

    period = 1.0 / s.simulation.control_rate
    ctl = (build or registry.build)(s.controller,
                                    assemble.plant_info(assemble.plant_model(s), period),
                                    s.base_dir)

    class Stops(type(ctl)):
        def sample(self, m):
            if m.t >= t_stop:
                raise KeyboardInterrupt
            return super().sample(m)

    ctl.__class__ = Stops
    return ctl


def test_an_interrupted_simulation_propagates_unless_kept(tmp_path):
    from amplifier import simulation

    s = amplifier.load(WALL, {"simulation.duration": 0.2})
    with pytest.raises(KeyboardInterrupt):
        simulation.simulate(s, _stops_at(s, 0.05))
    kept = simulation.simulate(s, _stops_at(s, 0.05), keep_interrupted=True)
    assert kept.status == "incomplete" and 0.0 < kept.columns["t"][-1] < 0.2


def test_ctrl_c_stops_a_notebook_loop(tmp_path):
    s = amplifier.load(WALL, {"simulation.duration": 0.2})
    done = []
    with pytest.raises(KeyboardInterrupt):
        for t_stop in (0.05, 0.1, 0.15):
            done.append(amplifier.simulate(s, _stops_at(s, t_stop)))
    assert done == []


def test_ctrl_c_in_api_run_writes_the_incomplete_folder_then_raises(tmp_path, monkeypatch):
    from amplifier.controllers import registry

    s = amplifier.load(WALL, {"simulation.duration": 0.2})
    real = registry.build
    monkeypatch.setattr(registry, "build",
                        lambda cfg, plant, base_dir=None: _stops_at(s, 0.05, real))
    with pytest.raises(KeyboardInterrupt) as info:
        amplifier.run(s, out=tmp_path / "r", plots=False)
    assert info.value.written == tmp_path / "r"
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    assert report["status"] == "incomplete"
    with pytest.raises(KeyboardInterrupt):
        amplifier.compare(s, ["closed", "force_scaling"])


def _signal_at(cmd: list[str], marker: str, cwd: Path, sig=signal.SIGTERM,
               after: float = 0.3) -> tuple[int, str]:
    """Start ``hpa`` with ``--progress``, send ``sig`` once ``marker`` is on standard
    error (and ``after`` s more); ``(exit code, standard error)``."""
    proc = subprocess.Popen([sys.executable, "-m", "amplifier", *cmd], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = ""
    deadline = time.monotonic() + 300
    while marker not in seen:
        assert proc.poll() is None, (proc.returncode, seen + proc.communicate()[1])
        assert time.monotonic() < deadline, seen
        if select.select([proc.stderr], [], [], 1.0)[0]:
            seen += proc.stderr.readline()
    time.sleep(after)
    proc.send_signal(sig)
    _, rest = proc.communicate(timeout=300)
    return proc.returncode, seen + rest


@pytest.mark.parametrize("command, marker", [
    (["linear", "paper-sinusoid", "--frequencies", "0.05,0.1"], "nonlinear sine check"),
    (["paper", "--fast"], "figures 6-7"),
], ids=["linear's nonlinear check", "paper --fast's task"])
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)],
                         ids=["SIGTERM", "SIGINT"])
def test_a_signal_in_any_command_gives_its_code_and_writes_nothing(tmp_path, command, marker,
                                                                   sig, code):
    out = tmp_path / "out"
    rc, err = _signal_at(command + ["--out", str(out), "--progress"], marker, tmp_path, sig)
    if rc == 0:  # the command finished before the signal came: nothing to judge
        pytest.skip("finished before the signal")
    assert rc == code, err
    assert "Traceback" not in err and "internal error" not in err, err
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


# ---------------------------------------------------------------- the environment


def test_an_invalid_mplbackend_never_loses_a_finished_run(tmp_path):
    done = _hpa(["run", *NOT_PASSIVE[:-1], "--out", "r"], tmp_path,
                env={**os.environ, "MPLBACKEND": "no-such-backend"})
    assert done.returncode == 1, done.stderr
    assert sorted(p.name for p in (tmp_path / "r").glob("*.png"))


def test_a_damaged_compile_cache_is_rebuilt(tmp_path):
    """A numba cache file cut short is a cache miss, not an error, run after run."""
    pytest.importorskip("numba")
    mod = tmp_path / "kern.py"
    mod.write_text(textwrap.dedent("""\
        import numba
        from amplifier import kernel_cache

        @numba.njit(cache=True)
        def twice(x):
            return 2.0 * x

        twice = kernel_cache.tolerant(twice)
        print(twice(21.0))
        """))
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def call() -> str:
        done = subprocess.run([sys.executable, str(mod)], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        return done.stdout.strip()

    assert call() == "42.0"
    files = [p for p in (tmp_path / "cache").rglob("*") if p.suffix in (".nbi", ".nbc")]
    assert files
    for suffix in (".nbc", ".nbi"):
        for p in files:
            if p.suffix == suffix:
                p.write_bytes(p.read_bytes()[:7])
        assert call() == "42.0"
        assert call() == "42.0"


def _full_disk(monkeypatch, where: str) -> None:
    """Make the next fsync, or the next write of a file, fail as on a full disk (an OSError
    that names no file)."""
    def fail(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    if where == "fsync":
        monkeypatch.setattr(os, "fsync", fail)
    else:
        monkeypatch.setattr(output, "write_marker", fail)


def _read_only(monkeypatch) -> None:
    real = os.mkdir

    def mkdir(path, *a, **k):
        if ".tmp-" in os.fspath(path):
            raise OSError(errno.EROFS, "Read-only file system", os.fspath(path))
        return real(path, *a, **k)

    monkeypatch.setattr(os, "mkdir", mkdir)


WRITERS = {
    "run": lambda p, o: ["run", str(p), "--out", str(o), "--no-plots"],
    "compare": lambda p, o: ["compare", str(p), "--out", str(o), "--jobs", "1"],
    "sweep": lambda p, o: ["sweep", str(p), "--vary", "load.mass=1:2:lin:2", "--jobs", "1",
                           "--out", str(o), "--no-progress"],
    "worst": lambda p, o: ["worst", str(p), "--vary", "load.mass=1:2", "--budget", "2",
                           "--jobs", "1", "--out", str(o), "--no-progress"],
    "linear": lambda p, o: ["linear", str(p), "--no-check", "--out", str(o)],
}


@pytest.mark.parametrize("command", list(WRITERS))
@pytest.mark.parametrize("fault", ["full disk at fsync", "full disk at the marker",
                                   "read-only"])
def test_a_disk_fault_names_the_folder_or_the_file(tmp_path, monkeypatch, capsys, command,
                                                   fault):
    path = tmp_path / "short.yaml"
    path.write_text(SHORT)
    out = tmp_path / "o"
    if fault == "read-only":
        _read_only(monkeypatch)
    else:
        _full_disk(monkeypatch, "fsync" if "fsync" in fault else "marker")
    code = cli.main(WRITERS[command](path, out))
    monkeypatch.undo()
    err = capsys.readouterr().err
    assert code == 3, err
    line = _one_line(err)
    assert ".tmp-" not in line and ": :" not in line, line
    assert str(out) in line, line
    assert not out.exists() or command == "sweep"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_a_deleted_current_folder(tmp_path):
    gone = tmp_path / "gone"
    script = (f"import os, sys; os.mkdir({str(gone)!r}); os.chdir({str(gone)!r}); "
              f"os.rmdir({str(gone)!r}); "
              f"from amplifier import cli; sys.exit(cli.main(sys.argv[1:]))")

    def hpa(*args):
        return subprocess.run([sys.executable, "-c", script, *args], capture_output=True,
                              text=True, timeout=600, cwd=tmp_path)

    ok = hpa("validate", str(WALL))
    assert ok.returncode == 0, ok.stderr
    ran = hpa("run", str(WALL), "--set", "simulation.duration=0.05", "--no-plots",
              "--out", str(tmp_path / "r"))
    assert ran.returncode == 0, ran.stderr
    relative = hpa("run", str(WALL), "--set", "simulation.duration=0.05", "--no-plots")
    assert relative.returncode == 3
    assert "current folder" in _one_line(relative.stderr)


@given(requested=st.integers(0, 1000), work=st.integers(0, 1000))
def test_worker_counts_are_capped_at_the_work_and_the_cores(requested, work):
    n = workers.count(requested, work)
    assert 1 <= n <= max(1, min(work, workers.cores()))
    assert n == max(1, min(requested or workers.cores(), workers.cores(), max(1, work)))


def test_sweep_jobs_500_for_two_variants_starts_at_most_two(tmp_path, monkeypatch):
    started = []
    real = workers.Pool.__init__

    def spy(self, jobs, *a, **k):
        started.append(jobs)
        real(self, jobs, *a, **k)

    monkeypatch.setattr(workers.Pool, "__init__", spy)
    path = tmp_path / "short.yaml"
    path.write_text(SHORT)
    assert cli.main(["sweep", str(path), "--vary", "load.mass=1:2:lin:2", "--jobs", "500",
                     "--out", str(tmp_path / "sw"), "--no-progress"]) == 0
    assert all(n <= min(2, workers.cores()) for n in started)


def test_threads_running_while_compare_starts_workers_do_not_deadlock(tmp_path):
    """amplifier.run in one thread while another calls amplifier.compare(jobs=2): the
    workers start from a forkserver (no lock of the running thread inherited). A hang is
    caught by the subprocess's timeout, not timed."""
    script = tmp_path / "threads.py"
    script.write_text(textwrap.dedent(f"""\
        import threading
        import amplifier

        def runs(s):
            for _ in range(3):
                amplifier.run(s, plots=False)

        if __name__ == "__main__":
            s = amplifier.load({str(WALL)!r}, {{"simulation.duration": 0.1}})
            t = threading.Thread(target=runs, args=(s,))
            t.start()
            c = amplifier.compare(s, ["force_scaling", "closed"], jobs=2, out="cmp")
            t.join()
            print(len(c.rows))
        """))
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0 and done.stdout.strip() == "2", done.stderr
