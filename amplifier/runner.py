"""One run, end to end: scenario -> simulate -> judge -> run folder.

The only module that strings the pipeline together; :mod:`amplifier.cli` parses arguments
and maps the outcome to exit codes, :mod:`amplifier.comparison` runs several of these.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from amplifier import budget, passivity, recording, report, scenario, workers
from amplifier.simulation import simulate
from amplifier.trajectory import Trajectory

EXIT_PASSIVE, EXIT_VIOLATED, EXIT_BAD_INPUT, EXIT_FAILED = 0, 1, 2, 3
EXIT_SIGNAL = {"SIGINT": 130, "SIGTERM": 143}
"""Exit codes of a run stopped by a signal (``status: incomplete``): 128 + the signal."""


@dataclass
class RunResult:
    """What one run produced: the trajectory, the verdict, its energy budgets
    (:mod:`amplifier.budget`) and where it was written."""

    trajectory: Trajectory
    verdict: passivity.Verdict
    folder: Path | None
    budget: budget.RunBudget | None = None

    @property
    def exit_code(self) -> int:
        """0 passive, 1 passivity violated, 3 simulation failed (docs/reference.md); 130 or 143
        for a run interrupted by SIGINT or SIGTERM (written as ``status: incomplete``)."""
        if self.trajectory.status == "incomplete":
            return EXIT_SIGNAL.get((self.trajectory.solver or {}).get("interrupted_by"), 130)
        if self.trajectory.status != "ok":
            return EXIT_FAILED
        return EXIT_PASSIVE if self.verdict.passive else EXIT_VIOLATED


def default_out(s, controller: str | None = None) -> Path:
    """``runs/<scenario name>/<controller>`` under the current directory (docs/reference.md,
    docs/reference.md): ``controller`` or the type of the scenario's controller.
    ``runs/<scenario name>/`` is a plain container, never a run folder."""
    return Path("runs") / s.name / (controller or s.controller.type)


def run(s, out: Path | None, *, overwrite: bool = False, plots: bool = True,
        progress=None, timeseries_format: str = "csv", keep_interrupted: bool = True
        ) -> RunResult:
    """Simulate scenario ``s``, judge it, and write its run folder to ``out`` (if not None).

    The run's energy budgets (:func:`amplifier.budget.of_trajectory`) go with the verdict
    into the result and the run folder. A failed simulation is still judged on the part
    simulated and written with
    ``status: failed``; an interrupted one (Ctrl-C, SIGTERM) likewise with
    ``status: incomplete`` (``hpa run``'s documented behaviour), or, with
    ``keep_interrupted`` False, not at all: the interrupt propagates. Long runs are judged
    and written block by block (:mod:`amplifier.recording`,
    :class:`amplifier.passivity.Monitor`), so memory stays bounded.
    ``timeseries_format`` is ``csv`` or ``parquet`` (:func:`amplifier.report.write_run`).
    """
    traj = simulate(s, progress=progress, keep_interrupted=keep_interrupted)
    with workers.finishing():  # in a worker process, a signal now no longer discards the run
        verdict = passivity.judge(traj, s.monitor.storage, s.monitor.tolerance,
                                  s.monitor.residual_tolerance)
        books = budget.of_trajectory(traj, s.load.mass, s.monitor.storage, s.monitor.tolerance,
                                     plot_points=recording.PLOT_POINTS if out is not None
                                     and plots else None)
        folder = None
        if out is not None:
            folder = report.write_run(Path(out), traj, verdict,
                                      scenario.dump(s, tables_dir="tables"),
                                      overwrite=overwrite, plots=plots, ambient_p=s.ambient.p,
                                      supply_p=s.supply.p, ambient_T=s.ambient.T,
                                      files=scenario.table_files(s, "tables"),
                                      timeseries_format=timeseries_format, budget=books)
    return RunResult(traj, verdict, folder, books)
