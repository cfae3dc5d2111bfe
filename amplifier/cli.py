"""The ``hpa`` command line (docs/reference.md): argument parsing, signals and exit codes only.

Subcommands are registered in one place, :data:`COMMANDS`, with :func:`register`: a name,
a one-line help, a function that adds the subcommand's arguments to its
``argparse`` parser, and the function that runs it and returns the exit code. A module
that brings its own subcommand (e.g. ``amplifier.sweep`` for ``hpa sweep``) defines
``register_commands(register)`` and is listed in :data:`COMMAND_MODULES`; modules that do
not exist (yet) are skipped.

Exit codes (docs/reference.md): 0 passive / ran, 1 passivity violated, 2 bad input, 3 the
simulation failed (or its results could not be written), 130 interrupted by SIGINT
(Ctrl-C), 143 stopped by SIGTERM. SIGTERM is turned into an interrupt
(:class:`Terminated`), so a run stops at the next sample and writes what it simulated
as an incomplete run folder (``"status": "incomplete"``) instead of dying half-way.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import traceback
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from amplifier import __version__

EXIT_BAD_INPUT = 2
EXIT_FAILED = 3
EXIT_SIGINT = 130
EXIT_SIGTERM = 143


class UsageError(Exception):
    """Bad input found by the command line itself (exit code 2)."""


class CommandFailed(Exception):
    """A command that could not finish for a reason outside the input (exit code 3)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C so that a run stops cleanly.

    The simulation loop stops at the next sample and the run is written as incomplete
    (:func:`amplifier.simulate.simulate` reads :attr:`signal_name`).
    """

    signal_name = "SIGTERM"
    exit_code = EXIT_SIGTERM


def _raise_terminated(signum, frame):
    # Only this process: the commands with worker processes (compare, sweep, worst) stop
    # their workers themselves (amplifier.workers.Pool.interrupt), and a worker never
    # runs this handler (amplifier.workers.init replaces it).
    raise Terminated()


class _SigtermAsInterrupt:
    """While active (main thread only), SIGTERM raises :class:`Terminated`."""

    def __enter__(self):
        self._old = None
        try:
            self._old = signal.signal(signal.SIGTERM, _raise_terminated)
        except (ValueError, OSError, AttributeError):  # not the main thread, or no SIGTERM
            self._old = None
        return self

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)
        return False


# ---------------------------------------------------------------- the registry


@dataclass(frozen=True)
class Command:
    """One subcommand: ``hpa NAME ...``."""

    name: str
    help: str
    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


COMMANDS: dict[str, Command] = {}
"""The subcommands, in the order ``hpa --help`` lists them."""

COMMAND_MODULES: tuple[str, ...] = ("amplifier.bundled", "amplifier.sweep", "amplifier.worst", "amplifier.linear",
                                     "amplifier.paper.cli")
"""Modules that may add subcommands through ``register_commands(register)``."""


def register(name: str, run: Callable[[argparse.Namespace], int], help: str,
             configure: Callable[[argparse.ArgumentParser], None] | None = None) -> Command:
    """Add (or replace) subcommand ``name``; ``run(args)`` returns the exit code."""
    cmd = Command(name, help, configure or (lambda p: None), run)
    COMMANDS[name] = cmd
    return cmd


def _load_command_modules() -> None:
    for module in COMMAND_MODULES:
        try:
            mod = importlib.import_module(module)
            hook = getattr(mod, "register_commands", None)
            if hook is not None:
                hook(register)
        except ModuleNotFoundError as exc:
            if exc.name is not None and module.startswith(exc.name):
                continue  # not there (yet)
            print(f"hpa: warning: the commands of {module} are unavailable: {exc}", file=sys.stderr)
        except Exception as exc:  # a broken add-on must not take the other commands down
            print(f"hpa: warning: the commands of {module} are unavailable: "
                  f"{type(exc).__name__}: {exc}", file=sys.stderr)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hpa", description="Simulate passivity-controlled pneumatic "
                                "human power amplifiers and judge their passivity.")
    p.add_argument("--version", action="version", version=f"hpa {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for cmd in COMMANDS.values():
        c = sub.add_parser(cmd.name, help=cmd.help, description=cmd.help)
        cmd.configure(c)
        c.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help=argparse.SUPPRESS)
    return p


# ---------------------------------------------------------------- progress


def _progress_printer(duration: float, show: bool):
    """A progress callback of ``hpa run`` (:mod:`amplifier.progress`), or None: called with
    the simulated time (s); ``.finish()`` prints the final line."""
    if not show:
        return None
    from amplifier.progress import Printer

    printer = Printer("hpa", every=0.0)  # simulate() calls at most every 0.5 s
    state = {"t": 0.0}

    def show_t(t: float) -> None:
        state["t"] = t
        pct = 100.0 * t / duration if duration > 0 else 100.0
        wall = printer.elapsed()
        eta = f", about {wall * (duration - t) / t:.0f} s to go" if t > 0 and wall > 2 else ""
        printer.update(f"simulated {t:.3f} / {duration:.6g} s ({pct:.0f}%{eta})")

    def finish(t_end: float | None = None, written: bool = True) -> None:
        t = state["t"] if t_end is None else t_end
        what = "and written" if written else "(nothing written)"
        printer.done(f"simulated {t:.6g} / {duration:.6g} s {what} in {printer.elapsed():.1f} s")

    show_t.finish = finish
    show_t.printer = printer
    printer.update(f"simulating {duration:.6g} s", force=True)
    return show_t


def _end_progress(progress, t_end: float | None = None, written: bool = True) -> None:
    if progress is not None:
        progress.finish(t_end, written)


# ---------------------------------------------------------------- output folders


def _check_out(out: Path, args, s, what: str) -> None:
    """Refuse an ``--out`` (or default) folder that must not be written (exit 2)."""
    from amplifier import output

    try:
        output.check(out, overwrite=bool(getattr(args, "overwrite", False)),
                     protect=[output.scenario_file(getattr(s, "source", None),
                                                   getattr(args, "scenario", None))],
                     what=what, option=output.option_name(args))
    except output.OutputError as exc:
        raise UsageError(str(exc)) from None


# ---------------------------------------------------------------- commands


def _scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                   help="override one field by its dotted path (value parsed as YAML), repeatable")


def _run_args(r: argparse.ArgumentParser) -> None:
    from amplifier import progress

    _scenario_args(r)
    r.add_argument("--out", type=Path, help="run folder, missing or empty (default "
                   "runs/<scenario>/<controller>)")
    r.add_argument("--controller", help="run this controller instead of the scenario's `controller:`")
    r.add_argument("--overwrite", action="store_true",
                   help="replace an existing run folder (only a folder hpa wrote)")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    progress.add_arguments(r)


def cmd_run(args) -> int:
    from amplifier import output, progress as progress_mod, recording, runner, scenario

    if args.controller:  # --set controller.* goes to the controller that runs
        s = scenario.load_with_controller(args.scenario, args.overrides, args.controller)
    else:
        s = scenario.load(args.scenario, args.overrides)
    out = args.out or runner.default_out(s, args.controller)
    _check_out(out, args, s, "run folder")
    progress = _progress_printer(s.simulation.duration, progress_mod.wanted(args))
    try:
        result = runner.run(s, out, overwrite=args.overwrite, plots=not args.no_plots,
                            progress=progress)
    except (output.OutputError, FileExistsError) as exc:
        _end_progress(progress, written=False)
        raise UsageError(f"{exc}; the simulation was not written") from None
    except recording.SpillError:  # no room for the recording ($TMPDIR): nothing written
        _end_progress(progress, written=False)
        raise
    except OSError as exc:
        _end_progress(progress, written=False)
        where = f" ({exc.filename})" if exc.filename else ""
        raise CommandFailed(f"{out}: cannot write the run folder: {exc.strerror or exc}{where}; "
                            f"nothing was written there (a previous run folder is unchanged)"
                            ) from exc
    except KeyboardInterrupt as exc:
        _end_progress(progress, written=getattr(exc, "written", None) is not None)
        raise
    _end_progress(progress, s.simulation.duration if result.trajectory.status == "ok" else None)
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
    """One line: scenario, controller, verdict, c2 and min margin (J)."""
    tr, v = result.trajectory, result.verdict
    if tr.status == "incomplete":
        head = f"INCOMPLETE ({tr.reason})"
    elif tr.status != "ok":
        head = f"FAILED ({tr.reason})"
    else:
        head = "PASSIVE" if v.passive else f"NOT PASSIVE ({len(v.main.violations)} violation(s))"
    trust = "" if v.trusted else f" (NOT TRUSTED: {v.trust_reason})"
    return (f"{tr.scenario} / {tr.controller}: {head} under {v.storage} storage: "
            f"c2 = {v.main.c2:.6g} J, min margin = {v.main.min_margin:.6g} J, "
            f"exergy residual = {v.energy_balance['exergy_residual']:.2e}{trust}")


def _compare_args(c: argparse.ArgumentParser) -> None:
    from amplifier import progress

    _scenario_args(c)
    c.add_argument("--controllers", help="comma-separated controller names (default: the scenario's `controllers:` list)")
    c.add_argument("--out", type=Path, help="comparison folder, missing or empty (default "
                   "runs/<scenario>/comparison)")
    c.add_argument("--jobs", type=int, default=0, help="parallel processes (default: one per core)")
    c.add_argument("--overwrite", action="store_true",
                   help="replace an existing comparison folder (only a folder hpa wrote), whole")
    progress.add_arguments(c)


def cmd_compare(args) -> int:
    from amplifier import compare, output, progress as progress_mod, scenario

    if args.controllers is not None:  # --set controller.* goes to each controller that runs
        names = [n.strip() for n in args.controllers.split(",") if n.strip()]
        if not names:
            raise UsageError(f"--controllers: expected comma-separated controller names, "
                             f"got {args.controllers!r}")
        own = [o for o in args.overrides if o.partition("=")[0].strip().startswith("controller.")]
        s = scenario.load(args.scenario, [o for o in args.overrides if o not in own])
        configs = [scenario.with_named_controller(s, n, own, "--controllers").controller
                   for n in names]
    else:
        s = scenario.load(args.scenario, args.overrides)
        configs = scenario.controller_configs(s)
    out = args.out or Path("runs") / s.name / "comparison"
    _check_out(out, args, s, "comparison folder")
    printer = None
    if progress_mod.wanted(args):
        printer = progress_mod.Printer("hpa compare")
    try:
        rows, folder = compare.compare(s, configs, out, jobs=args.jobs,
                                       overwrite=args.overwrite, progress=printer)
    except (output.OutputError, FileExistsError) as exc:
        raise UsageError(f"{exc}; the comparison was not written") from None
    for row in rows:
        verdict = ("FAILED" if row["status"] != "ok" else
                   "passive" if row["passive"] else "NOT passive")
        print(f"{row['controller']:>24}: {verdict:12} min margin {row['min_margin']:.4g} J")
    print(f"comparison folder: {folder}")
    return 3 if any(r["status"] != "ok" for r in rows) else 0


def cmd_validate(args) -> int:
    from amplifier import scenario

    s = scenario.load(args.scenario, args.overrides)
    sys.stdout.write(scenario.dump(s))
    return 0


def cmd_list(args) -> int:
    from amplifier import environment, human, passivity
    from controllers import registry

    def block(title, items):
        print(title)
        width = max(len(k) for k in items)
        for k, text in items.items():
            print(f"  {k:<{width}}  {text}")

    block("controllers:", {n: registry.get(n).description for n in registry.names()})
    block("human models:", human.DESCRIPTIONS)
    block("environment models:", environment.DESCRIPTIONS)
    block("storage functions:", {k: v[1] for k, v in passivity.STORAGES.items()})
    return 0


register("run", cmd_run, "simulate one scenario with one controller and write its run folder",
         _run_args)
register("compare", cmd_compare, "run a scenario once per controller and compare them",
         _compare_args)
register("validate", cmd_validate, "check a scenario and print it with every default filled in",
         _scenario_args)
register("list", cmd_list, "list controllers, human and environment models, storage functions")


# ---------------------------------------------------------------- entry point


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``hpa``; returns the exit code of docs/reference.md."""
    if "matplotlib" not in sys.modules:  # headless figures; a backend chosen by the user stays
        os.environ.setdefault("MPLBACKEND", "Agg")
    _load_command_modules()
    args = _parser().parse_args(argv)
    from amplifier.output import OutputError
    from amplifier.scenario import ScenarioError

    with _SigtermAsInterrupt(), warnings.catch_warnings():
        # numpy's RuntimeWarnings (overflow, invalid value) never reach the user raw: a
        # run that goes wrong says so in its status and reason
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            return COMMANDS[args.command].run(args)
        except ScenarioError as exc:
            for line in exc.problems:
                print(line, file=sys.stderr)
            return EXIT_BAD_INPUT
        except (UsageError, OutputError) as exc:  # OutputError: a refused --out (exit 2)
            print(f"hpa {args.command}: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except CommandFailed as exc:
            if args.debug:
                traceback.print_exc()
            print(f"hpa {args.command}: {exc}", file=sys.stderr)
            return EXIT_FAILED
        except KeyboardInterrupt as exc:
            by = getattr(exc, "signal_name", "SIGINT")
            written = getattr(exc, "written", None)
            detail = getattr(exc, "detail", None)  # what the command wrote (workers.Stopped)
            if written is not None:
                what = (f" after the {getattr(exc, 'written_what', 'finished run')} was "
                        f"written to {written}")
            elif detail:
                what = f"; {detail}"
            else:
                what = "; no run folder was written" if args.command == "run" else ""
            print(f"hpa {args.command}: interrupted by {by}{what}", file=sys.stderr)
            return getattr(exc, "exit_code", EXIT_SIGTERM if by == "SIGTERM" else EXIT_SIGINT)
        except OSError as exc:
            if args.debug:
                traceback.print_exc()
            from amplifier.recording import SpillError

            if isinstance(exc, SpillError):  # e.g. a full $TMPDIR: one line, exit 3
                print(f"hpa {args.command}: {exc}", file=sys.stderr)
            else:
                print(f"hpa {args.command}: {exc.filename or ''}: {exc.strerror or exc}",
                      file=sys.stderr)
            return EXIT_FAILED
        except Exception as exc:  # an internal error: one line, traceback on request
            if args.debug:
                traceback.print_exc()
            print(f"hpa {args.command}: internal error: {type(exc).__name__}: {exc} (rerun with --debug)",
                  file=sys.stderr)
            return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
