"""``hpa linear``: its arguments and the command (:mod:`amplifier.linear` does the analysis)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from amplifier.cli import UsageError
from amplifier.cli.common import SCENARIO_HELP, claim_out

HELP = "linearise the closed loop about an equilibrium and check the passivity of the human's port"


def configure(p: argparse.ArgumentParser) -> None:
    """The arguments of ``hpa linear SCENARIO.yaml [--out DIR] [--x X] [--set ...]``."""
    p.add_argument("scenario", help=SCENARIO_HELP)
    p.add_argument("--out", type=Path, help="output folder, missing or empty (default "
                   "runs/<scenario>/linear)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing linear folder (only a folder hpa wrote)")
    p.add_argument("--x", dest="x_op", type=float, help="operating position m (default: initial x)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                   help="override one field by its dotted path (value parsed as YAML), repeatable")
    p.add_argument("--frequencies", default="0.2,1,5",
                   help="comma-separated Hz of the nonlinear sine check (default 0.2,1,5)")
    p.add_argument("--no-check", action="store_true", help="skip the nonlinear sine check")
    from amplifier import progress

    progress.add_arguments(p)


def register_commands(register) -> None:
    """Hook of :mod:`amplifier.cli` (``COMMAND_MODULES``): adds ``hpa linear``."""
    register("linear", run, HELP, configure)


def frequencies(text: str) -> list[float]:
    """The ``--frequencies`` list, Hz: finite positive numbers, comma-separated.

    Raises
    ------
    UsageError
        One line naming the option, for anything else.
    """
    values = []
    for part in (p.strip() for p in text.split(",")):
        try:
            f = float(part)
        except ValueError:
            f = math.nan
        if not (math.isfinite(f) and f > 0.0):
            raise UsageError(f"--frequencies: expected comma-separated frequencies > 0 Hz "
                             f"(e.g. 0.2,1,5), got {text!r}")
        values.append(f)
    return values


def run(args) -> int:
    """``hpa linear``: write the analysis folder; 0 on success.

    Errors raise (``ScenarioError``; :class:`amplifier.cli.UsageError` for a scenario that
    cannot be linearised), which :func:`amplifier.cli.main` turns into exit code 2.
    """
    from amplifier import output, progress, scenario
    from amplifier.linear import LinearisationError, analyse, check_nonlinear, write

    freqs = frequencies(str(getattr(args, "frequencies", "0.2,1,5")))
    s = scenario.load(args.scenario, getattr(args, "overrides", []) or [])
    out = getattr(args, "out", None) or Path("runs") / s.name / "linear"
    overwrite = bool(getattr(args, "overwrite", False))
    claim_out(out, lambda: output.check(
        out, overwrite=overwrite, what="linear folder", option=output.option_name(args),
        protect=[output.scenario_file(s.source, args.scenario)]),
        output.option_name(args), "linear folder")
    printer = progress.Progress("hpa linear") if progress.wanted(args) else None
    with progress.Heartbeat(printer, "linearising") as beat:
        try:
            res = analyse(s, x_op=getattr(args, "x_op", None))
        except LinearisationError as exc:  # bad input for this command: exit 2 under hpa
            raise UsageError(str(exc)) from None
        if not getattr(args, "no_check", False):
            beat.stage("nonlinear sine check (simulations)")
            check_nonlinear(s, res, freqs, option="--frequencies")
        beat.stage("writing")
        with output.building(out, "linear", overwrite=overwrite) as tmp:  # whole or nothing
            write(res, tmp)
    paths = [out / "linear.json", out / "linear.md", out / "admittance.png"]
    pr = res.positive_real
    print(f"{s.name} / {res.controller}: scaled port positive real: "
          f"{'yes' if pr['passes'] else 'NO'} (min Re Y = {pr['min_re']:.4g} m/(N s) at "
          f"{pr['f_min']:.4g} Hz); ispassive: "
          f"{res.passivity['ispassive'] if res.passivity.get('available') else 'skipped (no cvxopt)'}")
    for r in res.nonlinear:
        if r["status"] == "skipped":
            print(f"  {r['f']:g} Hz: skipped, the operating point sits on a kink "
                  f"({r['limited_by']})")
            continue
        print(f"  {r['f']:g} Hz ({r['amplitude']:.3g} N, limited by {r['limited_by']}): gain "
              f"error {100 * r['gain_error']:+.2f} %, phase error {r['phase_error_deg']:+.2f} deg"
              + ("" if r["within_tolerance"] else " (beyond tolerance)"))
    print(f"linear folder: {paths[0].parent}")
    print(trust_line(res))
    return 0


def trust_line(res) -> str:
    """The command's last line: whether the nonlinear check bears the linear result out."""
    if not res.nonlinear:
        return "result: not checked against the nonlinear loop (--no-check)"
    if res.trusted:
        freqs = ", ".join(f"{r['f']:g}" for r in res.nonlinear)
        return (f"result: trusted (the nonlinear sine check agrees within its tolerance at "
                f"{freqs} Hz)")
    return f"result: NOT TRUSTED: {res.trust_reason}"
