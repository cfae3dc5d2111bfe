"""The ``hpa`` command line (CONTRACT.md): argument parsing and exit codes only."""

from __future__ import annotations

import argparse
import sys
import traceback
from pathlib import Path

from amplifier import __version__

EXIT_BAD_INPUT = 2


class UsageError(Exception):
    """Bad input found by the command line itself (exit code 2)."""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hpa", description="Simulate passivity-controlled pneumatic "
                                "human power amplifiers and judge their passivity.")
    p.add_argument("--version", action="version", version=f"hpa {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    r = sub.add_parser("run", help="simulate one scenario with one controller and write its run folder")
    r.add_argument("scenario", help="scenario YAML file")
    r.add_argument("--out", type=Path, help="run folder (default runs/<scenario>[/<controller>])")
    r.add_argument("--controller", help="run this controller instead of the scenario's `controller:`")
    r.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                   help="override one field by its dotted path (value parsed as YAML), repeatable")
    r.add_argument("--overwrite", action="store_true", help="replace an existing run folder")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    r.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)

    c = sub.add_parser("compare", help="run a scenario once per controller and compare them")
    c.add_argument("scenario")
    c.add_argument("--controllers", help="comma-separated controller names (default: the scenario's `controllers:` list)")
    c.add_argument("--out", type=Path, help="comparison folder (default runs/<scenario>)")
    c.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE")
    c.add_argument("--jobs", type=int, default=0, help="parallel processes (default: one per core)")
    c.add_argument("--overwrite", action="store_true", help="replace existing run folders")
    c.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)

    v = sub.add_parser("validate", help="check a scenario and print it with every default filled in")
    v.add_argument("scenario")
    v.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE")
    v.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)

    ls = sub.add_parser("list", help="list controllers, human and environment models, storage functions")
    ls.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    return p


def _progress_printer(duration: float):
    """A progress callback for terminals (None when stderr is not a terminal)."""
    if not sys.stderr.isatty():
        return None

    def show(t: float) -> None:
        print(f"\r  simulated {t:8.3f} / {duration:.3f} s", end="", file=sys.stderr, flush=True)

    return show


def cmd_run(args) -> int:
    from amplifier import runner, scenario

    s = scenario.load(args.scenario, args.overrides)
    if args.controller:
        s = scenario.with_controller(s, scenario.controller_by_name(s, args.controller))
    out = args.out or runner.default_out(s, args.controller)
    if out.exists() and not args.overwrite:
        raise UsageError(f"{out}: run folder exists; pass --overwrite to replace it")
    progress = _progress_printer(s.simulation.duration)
    result = runner.run(s, out, overwrite=args.overwrite, plots=not args.no_plots, progress=progress)
    if progress:
        print(file=sys.stderr)
    print(summary_line(result))
    print(f"run folder: {result.folder}")
    return result.exit_code


def summary_line(result) -> str:
    """One line: scenario, controller, verdict, c2 and min margin (J)."""
    tr, v = result.trajectory, result.verdict
    if tr.status != "ok":
        head = f"FAILED ({tr.reason})"
    else:
        head = "PASSIVE" if v.passive else f"NOT PASSIVE ({len(v.main.violations)} violation(s))"
    return (f"{tr.scenario} / {tr.controller}: {head} under {v.storage} storage: "
            f"c2 = {v.main.c2:.6g} J, min margin = {v.main.min_margin:.6g} J, "
            f"exergy residual = {v.energy_balance['exergy_residual']:.2e}")


def cmd_compare(args) -> int:
    from amplifier import compare, scenario

    s = scenario.load(args.scenario, args.overrides)
    if args.controllers:
        configs = [scenario.controller_by_name(s, n.strip()) for n in args.controllers.split(",") if n.strip()]
    else:
        configs = scenario.controller_configs(s)
    out = args.out or Path("runs") / s.name
    if out.exists() and not args.overwrite:
        raise UsageError(f"{out}: comparison folder exists; pass --overwrite to replace it")
    rows, folder = compare.compare(s, configs, out, jobs=args.jobs)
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


COMMANDS = {"run": cmd_run, "compare": cmd_compare, "validate": cmd_validate, "list": cmd_list}


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``hpa``; returns the exit code of CONTRACT.md."""
    args = _parser().parse_args(argv)
    from amplifier.scenario import ScenarioError

    try:
        return COMMANDS[args.command](args)
    except ScenarioError as exc:
        for line in exc.problems:
            print(line, file=sys.stderr)
        return EXIT_BAD_INPUT
    except UsageError as exc:
        print(f"hpa {args.command}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("hpa: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        if args.debug:
            traceback.print_exc()
        print(f"hpa {args.command}: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 3
    except Exception as exc:  # an internal error: one line, traceback on request
        if args.debug:
            traceback.print_exc()
        print(f"hpa {args.command}: internal error: {type(exc).__name__}: {exc} (rerun with --debug)",
              file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
