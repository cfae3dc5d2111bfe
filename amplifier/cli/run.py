"""``hpa run``: one scenario, one controller, one run folder (:mod:`amplifier.runner`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from amplifier.cli import CommandFailed, UsageError
from amplifier.cli.common import (check_format, check_out, end_progress, format_args,
                                  progress_printer, scenario_args)

HELP = "simulate one scenario with one controller and write its run folder"


def _run_args(r: argparse.ArgumentParser) -> None:
    from amplifier import progress

    scenario_args(r)
    r.add_argument("--out", type=Path, help="run folder, missing or empty (default "
                   "runs/<scenario>/<controller>)")
    r.add_argument("--controller", help="run this controller instead of the scenario's `controller:`")
    r.add_argument("--overwrite", action="store_true",
                   help="replace an existing run folder (only a folder hpa wrote)")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    format_args(r)
    progress.add_arguments(r)


def cmd_run(args) -> int:
    from amplifier import output, progress as progress_mod, recording, runner, scenario

    check_format(args)
    if args.controller:  # --set controller.* goes to the controller that runs
        s = scenario.load_with_controller(args.scenario, args.overrides, args.controller)
    else:
        s = scenario.load(args.scenario, args.overrides)
    out = args.out or runner.default_out(s, args.controller)
    check_out(out, args, s, "run folder")
    progress = progress_printer(s.simulation.duration, progress_mod.wanted(args))
    try:
        result = runner.run(s, out, overwrite=args.overwrite, plots=not args.no_plots,
                            progress=progress, timeseries_format=args.timeseries_format)
    except (output.OutputError, FileExistsError) as exc:
        end_progress(progress, written=False)
        raise UsageError(f"{exc}; the simulation was not written") from None
    except recording.SpillError:  # no room for the recording ($TMPDIR): nothing written
        end_progress(progress, written=False)
        raise
    except OSError as exc:
        end_progress(progress, written=False)
        shown = output.shown_path(exc.filename) if exc.filename else ""
        where = f" ({shown})" if shown and shown != str(out) else ""
        raise CommandFailed(f"{out}: cannot write the run folder: {exc.strerror or exc}{where}; "
                            f"nothing was written there (a previous run folder is unchanged)"
                            ) from exc
    except KeyboardInterrupt as exc:
        end_progress(progress, written=getattr(exc, "written", None) is not None)
        raise
    end_progress(progress, s.simulation.duration if result.trajectory.status == "ok" else None)
    print(summary_line(result))
    print(f"run folder: {result.folder}")
    tr = result.trajectory
    if tr.status == "incomplete":
        print(f"hpa run: {tr.reason}; the part simulated was written to {result.folder} "
              f"(status: incomplete)", file=sys.stderr)
    elif tr.status != "ok":
        print(f"hpa run: simulation failed: {tr.reason}; the part simulated was written to "
              f"{result.folder} (status: failed)", file=sys.stderr)
    return result.exit_code


def summary_line(result) -> str:
    """One line: scenario, controller, verdict, c2 and min margin (J; 0 below the run's
    energy resolution, :func:`amplifier.passivity.resolved`)."""
    tr, v = result.trajectory, result.verdict
    if tr.status == "incomplete":
        head = f"INCOMPLETE ({tr.reason})"
    elif tr.status != "ok":
        head = f"FAILED ({tr.reason})"
    else:
        head = "PASSIVE" if v.passive else f"NOT PASSIVE ({len(v.main.violations)} violation(s))"
    from amplifier.passivity import resolved

    trust = "" if v.trusted else f" (NOT TRUSTED: {v.trust_reason})"
    env = tr.envelope
    if env is not None and not env["inside"]:
        trust += f" (OUTSIDE the controller's declared envelope: {'; '.join(env['outside'])})"
    c2, margin = (resolved(x, v.energy_resolution) for x in (v.main.c2, v.main.min_margin))
    return (f"{tr.scenario} / {tr.controller}: {head} under {v.storage} storage: "
            f"c2 = {c2:.6g} J, min margin = {margin:.6g} J, "
            f"exergy residual = {v.energy_balance['exergy_residual']:.2e}{trust}")


def register_commands(register) -> None:
    """Hook of :mod:`amplifier.cli` (``COMMAND_MODULES``): adds ``hpa run``."""
    register("run", cmd_run, HELP, _run_args)
