"""The Dask executor for real: ``hpa sweep --executor dask --scheduler ADDRESS``.

A ``dask.distributed.LocalCluster`` of two worker processes on the loopback address runs a
small sweep through the command line; its rows must equal those of the local process pool
on the same variants (``dask[distributed]`` is in the ``test`` extra). Short simulations
keep it quick; nothing here asserts on timings.
"""

from __future__ import annotations

import sys
from pathlib import Path

import distributed  # the test extra brings it: a missing one is a failure, not a skip

from amplifier import cli
from amplifier import sweeps as sweep

SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "paper-sinusoid.yaml"
ARGS = ["--vary", "environment.0.mass=5:15", "--vary", "actuator.heat_transfer.K=0.1:10:log",
        "--samples", "5", "--seed", "3", "--controllers", "force_scaling,closed",
        "--duration", "0.2", "--no-progress"]


def _rows(folder: Path) -> dict[tuple, dict]:
    paths, rows = sweep.read_results(folder / "results.csv")
    keyed = {tuple(r[p] for p in ("environment.0.mass", "actuator.heat_transfer.K",
                                  "controller")): r for r in rows}
    assert len(keyed) == len(rows)
    return keyed


def _worker_ran_a_task() -> bool:
    """On a worker: whether a sweep task ran there (it leaves its context behind)."""
    mod = sys.modules.get("amplifier.sweeps.variant")  # where the worker keeps its context
    return mod is not None and getattr(mod, "_CONTEXT", None) is not None


def test_dask_sweep_through_the_cli_gives_the_local_rows(tmp_path, capsys):
    assert cli.main(["sweep", str(SCENARIO), *ARGS, "--jobs", "2",
                     "--out", str(tmp_path / "local")]) == 0
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        assert cli.main(["sweep", str(SCENARIO), *ARGS, "--executor", "dask",
                         "--scheduler", cluster.scheduler_address,
                         "--out", str(tmp_path / "dask")]) == 0
        with distributed.Client(cluster.scheduler_address) as client:
            ran_here = client.run(_worker_ran_a_task)  # {worker address: bool}
    out = capsys.readouterr().out
    assert "sweep: 10/10 runs" in out
    assert len(ran_here) == 2 and any(ran_here.values())  # the variants ran on the cluster
    local, remote = _rows(tmp_path / "local"), _rows(tmp_path / "dask")
    assert len(local) == 10
    assert {r["status"] for r in local.values()} == {"ok"}
    assert remote == local  # every cell, floats written round-trip exact
