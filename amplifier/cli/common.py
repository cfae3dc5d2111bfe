"""What several commands share: the scenario arguments, the ``--out`` check and the
progress line of one simulation."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Callable, TypeVar

from amplifier.cli import UsageError

T = TypeVar("T")


SCENARIO_HELP = "scenario YAML file, or the name of a bundled scenario (hpa scenarios)"
"""Help of every command's ``SCENARIO`` argument (docs/reference.md)."""


def scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help=SCENARIO_HELP)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                   help="override one field by its dotted path (value parsed as YAML), repeatable")


def format_args(p: argparse.ArgumentParser) -> None:
    """``--format csv|parquet`` of the commands that write run folders (``hpa run``,
    ``hpa compare``): the time series' file (:data:`amplifier.report.TIMESERIES_FORMATS`)."""
    p.add_argument("--format", dest="timeseries_format", choices=("csv", "parquet"),
                   default="csv", help="time series as timeseries.csv (default) or "
                   "timeseries.parquet (needs pyarrow: pip install 'amplifier[parquet]')")


def check_format(args) -> None:
    """Refuse ``--format parquet`` without pyarrow before anything runs (exit 2)."""
    from amplifier import report

    try:
        report.check_timeseries_format(args.timeseries_format)
    except (ImportError, ValueError) as exc:
        raise UsageError(f"--format: {exc}") from None


def base_scenario_args(p: argparse.ArgumentParser) -> None:
    """``--duration`` and ``--set`` of the commands that run many variants of one base
    scenario (``hpa sweep``, ``hpa worst``)."""
    p.add_argument("--duration", type=float, metavar="S", help="override simulation.duration, s")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                   help="override one field of the base scenario, repeatable")


def progress_printer(duration: float, show: bool):
    """A progress callback of ``hpa run`` (:class:`amplifier.progress.Progress` in
    ``s simulated``), or None: called with the simulated time (s); ``.finish()`` prints the
    final line."""
    if not show:
        return None
    from amplifier.progress import Progress

    bar = Progress("hpa", total=duration, unit="s simulated")

    def show_t(t: float) -> None:
        bar.set(t)

    def finish(t_end: float | None = None, written: bool = True) -> None:
        t = bar.count if t_end is None else t_end
        what = "and written" if written else "(nothing written)"
        bar.done(f"simulated {t:.6g} / {duration:.6g} s {what} in {bar.elapsed():.1f} s")

    show_t.finish = finish
    show_t.printer = bar
    bar.announce(f"simulating {duration:.6g} s")
    return show_t


def end_progress(progress, t_end: float | None = None, written: bool = True) -> None:
    if progress is not None:
        progress.finish(t_end, written)


def claim_out(out: Path, check: Callable[[], T], option: str, what: str) -> T:
    """Check ``out`` with ``check()`` (touching nothing), take its lock for the rest of the
    command (:func:`amplifier.folder_lock.claim`: a second writer is refused, exit 2) and
    check it again now that no other ``hpa`` writes it; returns the second check's result."""
    from amplifier import folder_lock, output

    try:
        check()
    except output.OutputError:
        folder_lock.refuse_if_held(out, option, what)  # in use: say that first
        raise
    folder_lock.claim(out, option, what)
    return check()


def check_out(out: Path, args, s, what: str) -> None:
    """Refuse an ``--out`` (or default) folder that must not be written (exit 2), and hold
    its lock for the rest of the command (:func:`claim_out`)."""
    from amplifier import output

    def check() -> None:
        output.check(out, overwrite=bool(getattr(args, "overwrite", False)),
                     protect=[output.scenario_file(getattr(s, "source", None),
                                                   getattr(args, "scenario", None))],
                     what=what, option=output.option_name(args))

    try:
        claim_out(out, check, output.option_name(args), what)
    except output.OutputError as exc:
        raise UsageError(str(exc)) from None
