"""The ``hpa`` command line (docs/reference.md): argument parsing, signals and exit codes only.

One module per command (:mod:`amplifier.cli.run`, ``compare``, ``validate``, ``listing``
(``hpa list``), ``bundled`` (``hpa scenarios``, ``hpa init``), ``schema``, ``sweep``, ``worst``,
``linear``, ``paper``) holds its ``argparse`` wiring and the function that runs it; this
package holds what they share: the exit codes, the errors, the signals and the registry.
Subcommands are registered in one place, :data:`COMMANDS`, with :func:`register`: a name,
a one-line help, a function that adds the subcommand's arguments to its ``argparse``
parser, and the function that runs it and returns the exit code. Each module listed in
:data:`COMMAND_MODULES` defines ``register_commands(register)``; :func:`main` loads them
(:func:`_load_command_modules`), a module that does not exist is skipped.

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
    (:func:`amplifier.simulation.simulate` reads :attr:`signal_name`).
    """

    signal_name = "SIGTERM"
    exit_code = EXIT_SIGTERM


def _raise_terminated(signum, frame):
    # Only this process: the commands with worker processes (compare, sweep, worst, paper) stop
    # their workers themselves (amplifier.workers.Pool.interrupt), and a worker never
    # runs this handler (amplifier.workers.init replaces it).
    raise Terminated()


class _SigtermAsInterrupt:
    """While active (main thread only), SIGTERM raises :class:`Terminated`."""

    def __enter__(self):
        from amplifier import workers

        workers.redeliver_lost_signals()  # an interrupt raised inside a C callback is not lost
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

COMMAND_MODULES: tuple[str, ...] = tuple(f"amplifier.cli.{m}" for m in (
    "run", "compare", "validate", "listing", "bundled", "schema", "sweep", "worst", "linear",
    "paper"))
"""Modules that add subcommands through ``register_commands(register)``, in the order
``hpa --help`` lists them: one module per command (its arguments, and the function that
runs it and maps the outcome to an exit code)."""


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


# ---------------------------------------------------------------- entry point


def _say_which_scenario(args: argparse.Namespace) -> None:
    """One line on stderr when the ``SCENARIO`` argument is a bare name: whether it ran
    ``./NAME.yaml`` or the bundled scenario (:func:`amplifier.bundled.note`)."""
    name = getattr(args, "scenario", None)
    if isinstance(name, str):
        from amplifier import bundled

        line = bundled.note(name)
        if line:
            print(f"hpa {args.command}: {line}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``hpa``; returns the exit code of docs/reference.md.

    The exit code is the command's whatever becomes of its standard output and error (a
    reader that left, a closed descriptor: :mod:`amplifier.cli.streams`). The figures are
    drawn with Agg whatever ``MPLBACKEND`` says (the command line shows no window; an
    invalid name there would otherwise fail once the simulation is done).
    """
    from amplifier.cli.streams import forgiving_streams

    if "matplotlib" not in sys.modules:
        os.environ["MPLBACKEND"] = "Agg"
    with forgiving_streams():
        _load_command_modules()
        args = _parser().parse_args(argv)
        from amplifier import folder_lock

        try:
            return _run_command(args)
        finally:
            folder_lock.release_claimed()  # the output folders this command claimed


def _say(command: str | None, text: str) -> None:
    """One error line on standard error, ``hpa COMMAND: text`` (just ``text`` when
    ``command`` is None), each line of it escaped (:func:`amplifier.cli.streams.escape`):
    what came from the user never splits the line or reaches the terminal as control
    characters."""
    from amplifier.cli.streams import escape

    for line in str(text).split("\n") if command is None else [str(text)]:
        print(escape(line if command is None else f"hpa {command}: {line}"), file=sys.stderr)


def _os_error_text(exc: OSError) -> str:
    """An ``OSError`` in the user's terms: the file it names (a hidden temporary shown as
    its target), or what to fix when it names none."""
    from amplifier.output import shown_path

    reason = exc.strerror or str(exc)
    if exc.filename is not None:
        return f"{shown_path(exc.filename)}: {reason}"
    try:
        os.getcwd()
    except OSError:
        return (f"the current folder no longer exists (deleted or moved: {reason}); cd into "
                f"an existing folder and run the command again")
    return f"{reason} (no file named by the system)"


def _run_command(args: argparse.Namespace) -> int:
    """Run the parsed command; its exit code, every error mapped to one (docs/reference.md)."""
    from amplifier.controllers.registry import PluginError
    from amplifier.output import OutputError
    from amplifier.scenario import ScenarioError

    with _SigtermAsInterrupt(), warnings.catch_warnings():
        # numpy's RuntimeWarnings (overflow, invalid value) never reach the user raw: a
        # run that goes wrong says so in its status and reason
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            _say_which_scenario(args)
            return COMMANDS[args.command].run(args)
        except ScenarioError as exc:
            for line in exc.problems:
                _say(None, line)
            return EXIT_BAD_INPUT
        except (UsageError, OutputError, PluginError) as exc:
            # OutputError: a refused --out; PluginError: a controller that cannot be used
            _say(args.command, str(exc))
            return EXIT_BAD_INPUT
        except CommandFailed as exc:
            if args.debug:
                traceback.print_exc()
            _say(args.command, str(exc))
            return EXIT_FAILED
        except KeyboardInterrupt as exc:
            from amplifier import workers

            workers.quiet_half_built()  # an interrupted compile: no noise at exit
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
            _say(args.command, f"interrupted by {by}{what}")
            return getattr(exc, "exit_code", EXIT_SIGTERM if by == "SIGTERM" else EXIT_SIGINT)
        except OSError as exc:
            if args.debug:
                traceback.print_exc()
            from amplifier.recording import SpillError

            if isinstance(exc, SpillError):  # e.g. a full $TMPDIR: one line, exit 3
                _say(args.command, str(exc))
            else:
                _say(args.command, _os_error_text(exc))
            return EXIT_FAILED
        except Exception as exc:  # an internal error: one line, traceback on request
            if args.debug:
                traceback.print_exc()
            _say(args.command, f"internal error: {type(exc).__name__}: {exc} (rerun with "
                               f"--debug)")
            return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
