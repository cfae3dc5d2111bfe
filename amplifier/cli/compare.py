"""``hpa compare``: one scenario once per controller (:mod:`amplifier.comparison`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from amplifier.cli import UsageError
from amplifier.cli.common import check_format, check_out, format_args, scenario_args

HELP = "run a scenario once per controller and compare them"


def _compare_args(c: argparse.ArgumentParser) -> None:
    from amplifier import progress

    scenario_args(c)
    c.add_argument("--controllers", help="comma-separated controller names (default: the scenario's `controllers:` list)")
    c.add_argument("--out", type=Path, help="comparison folder, missing or empty (default "
                   "runs/<scenario>/comparison)")
    c.add_argument("--jobs", type=int, default=0, help="parallel processes (default: one per core)")
    c.add_argument("--overwrite", action="store_true",
                   help="replace an existing comparison folder (only a folder hpa wrote), whole")
    format_args(c)
    progress.add_arguments(c)


def cmd_compare(args) -> int:
    from amplifier import comparison, output, progress as progress_mod, scenario

    check_format(args)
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
    check_out(out, args, s, "comparison folder")
    printer = None
    if progress_mod.wanted(args):
        printer = progress_mod.Progress("hpa compare", total=len(configs), unit="controllers")
    try:
        rows, folder = comparison.compare(s, configs, out, jobs=args.jobs,
                                          overwrite=args.overwrite, progress=printer,
                                          timeseries_format=args.timeseries_format)
    except (output.OutputError, FileExistsError) as exc:
        raise UsageError(f"{exc}; the comparison was not written") from None
    from amplifier.passivity import resolved

    for row in rows:
        verdict = ("FAILED" if row["status"] != "ok" else
                   "passive" if row["passive"] else "NOT passive")
        margin = resolved(row["min_margin"], row.get("energy_resolution"))
        text = "–" if margin is None else f"{margin:.4g}"
        outside = (" (OUTSIDE its declared envelope)"
                   if row.get("inside_envelope") is False else "")
        print(f"{row['controller']:>24}: {verdict:12} min margin {text} J{outside}")
    print(f"comparison folder: {folder}")
    return 3 if any(r["status"] != "ok" for r in rows) else 0


def register_commands(register) -> None:
    """Hook of :mod:`amplifier.cli` (``COMMAND_MODULES``): adds ``hpa compare``."""
    register("compare", cmd_compare, HELP, _compare_args)
