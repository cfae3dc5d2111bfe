"""Where a run came from, and what its wall time counts (docs/reference.md, "The run folder").

- ``report.json``'s ``source``: the scenario file (absolute) and the bundled name it was
  chosen by, the package's version and those of numpy, scipy, numba, control and Python,
  as installed; ``report.md`` shows them;
- a compile the disk cache will not spare is announced on stderr before it starts, once:
  not again once the cache holds the kernels for these sources and this CPU;
- ``solver.wall_time`` is the simulation alone: the compile (or cache load) is done before
  its clock starts.
"""

from __future__ import annotations

import json
import platform
import types
from importlib import metadata
from pathlib import Path

import pytest

import amplifier
from amplifier import cli, compiled, provenance, scenario, simulation

ROOT = Path(__file__).resolve().parent.parent
SHORT = ["--set", "simulation.duration=0.02", "--no-plots"]


def _report(folder: Path) -> dict:
    return json.loads((folder / "report.json").read_text())


def test_source_names_the_file_and_the_versions(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", str(ROOT / "scenarios" / "gas-spring.yaml"), "--out", "a",
                     *SHORT]) in (0, 1)
    assert cli.main(["run", "gas-spring", "--out", "b", *SHORT]) in (0, 1)
    by_path, by_name = _report(tmp_path / "a")["source"], _report(tmp_path / "b")["source"]
    assert by_path["scenario"] == str((ROOT / "scenarios" / "gas-spring.yaml").absolute())
    assert by_path["bundled"] is None
    assert by_name["bundled"] == "gas-spring"
    assert Path(by_name["scenario"]).resolve() == (ROOT / "amplifier" / "scenarios"
                                                   / "gas-spring.yaml").resolve()
    for src in (by_path, by_name):
        assert src["amplifier"] == amplifier.__version__
        assert src["python"] == platform.python_version()
        for name in ("numpy", "scipy", "numba", "control"):
            assert src[name] == metadata.version(name)
    md = (tmp_path / "b" / "report.md").read_text()
    assert by_name["scenario"] in md and f"numba {by_name['numba']}" in md


def test_source_of_a_scenario_varied_in_memory(tmp_path):
    s = amplifier.load("gas-spring", {"simulation.duration": 0.02})
    varied = amplifier.load(s, {"load.mass": 3.0})
    assert provenance.source(varied) == provenance.source(s)
    assert provenance.source(scenario.from_dict(scenario.to_dict(s)))["scenario"] == "<scenario>"


@pytest.fixture
def fresh_process(monkeypatch, tmp_path):
    """This process as if new (no kernels called yet), with an empty cache folder for the
    ready marker (the compiled code itself stays where it is)."""
    if compiled.kernels() is None:
        pytest.skip("numba is not installed")
    monkeypatch.setattr(compiled, "_WARMED", None)
    monkeypatch.setattr(compiled, "cache_dir", lambda: tmp_path)
    return tmp_path


def test_a_cold_cache_is_announced_once(fresh_process, monkeypatch, capsys):
    s = amplifier.load("gas-spring", {"simulation.duration": 0.02})
    amplifier.simulate(s)
    err = capsys.readouterr().err
    assert err.count("compiling the simulator's core") == 1 and str(fresh_process) in err
    amplifier.simulate(s)  # the same process: nothing to say
    monkeypatch.setattr(compiled, "_WARMED", None)  # the next process, the cache warm
    amplifier.simulate(s)
    assert "compiling" not in capsys.readouterr().err
    assert len(list(fresh_process.glob("ready-*"))) == 1


def test_wall_time_is_the_simulation_alone(fresh_process, monkeypatch):
    """A compile of 1000 s on a clock of its own: the run's wall time does not see it."""
    clock = {"t": 0.0}
    real_warmup = compiled.warmup
    calls = []

    def slow_warmup(notify=None):
        calls.append(notify)
        clock["t"] += 1000.0
        return real_warmup(notify)

    def perf_counter():
        clock["t"] += 1e-6
        return clock["t"]

    monkeypatch.setattr(compiled, "warmup", slow_warmup)
    fake = types.SimpleNamespace(perf_counter=perf_counter)
    monkeypatch.setattr(simulation, "time", fake)
    monkeypatch.setattr(compiled, "time", fake)  # the law's loop times its first use too
    traj = simulation.simulate(amplifier.load("gas-spring", {"simulation.duration": 0.02}))
    assert len(calls) == 1
    assert 0.0 < traj.solver["wall_time"] < 1000.0


def test_a_cold_cache_is_announced_once_by_a_parallel_compare(fresh_process, tmp_path, capfd):
    """hpa compare compiles (or loads) the core in the parent before its workers start:
    one notice (and one compile), not one per worker (capfd: the workers' standard error
    too)."""
    s = amplifier.load("gas-spring", {"simulation.duration": 0.02})
    amplifier.compare(s, ["force_scaling", "closed"], out=tmp_path / "c", jobs=2)
    err = capfd.readouterr().err
    assert err.count("compiling the simulator's core") == 1, err
