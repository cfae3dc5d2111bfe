"""``hpa worst``: its arguments and the command (:mod:`amplifier.worst_case` does the search)."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from amplifier import progress as progress_cli
from amplifier.cli.common import SCENARIO_HELP, base_scenario_args, claim_out
from amplifier.worst_case import METHODS, OBJECTIVES

HELP = "search a box of parameters for the worst passivity margin (worst.yaml, worst.json)"


def configure(p: argparse.ArgumentParser) -> None:
    """The arguments of ``hpa worst``."""
    p.add_argument("scenario", help=SCENARIO_HELP)
    p.add_argument("--vary", action="append", default=[], metavar="PATH=LO:HI[:lin|log]",
                   required=True, help="a field and its range; repeatable")
    p.add_argument("--controller", help="the controller to search (default: the scenario's)")
    p.add_argument("--budget", type=int, default=60, help="simulations to spend (default 60)")
    p.add_argument("--method", choices=METHODS, default="differential_evolution",
                   help="scipy global optimiser (default differential_evolution)")
    p.add_argument("--seed", type=int, default=0, help="seed of the optimiser (default 0)")
    p.add_argument("--objective", choices=OBJECTIVES, default="margin",
                   help="what to minimise: margin (min_margin J, default), fraction (min_margin"
                        " / c2), retained (the least margin over its running maximum: ranks "
                        "passive variants by the largest share of the margin taken back) or "
                        "generation (-max_generation J)")
    base_scenario_args(p)
    p.add_argument("--jobs", type=int, default=0,
                   help="processes for differential evolution (default: one per core)")
    p.add_argument("--out", type=Path, help="folder, missing or empty (default "
                   "runs/<scenario>/worst)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing worst folder (only a folder hpa wrote)")
    progress_cli.add_arguments(p)


def run(args) -> int:
    """``hpa worst``: 0 worst case passive, 1 a violation found, 2 bad input, 3 none ran."""
    from amplifier import output, sweeps, workers
    from amplifier.limits import MAX_VARIANTS
    from amplifier.scenario import ScenarioError
    from amplifier.worst_case import SearchStopped, search, write

    problems = []
    if args.budget < 1:
        problems.append(f"{args.scenario}: --budget: must be >= 1, got {args.budget}")
    if args.budget > MAX_VARIANTS:
        problems.append(f"{args.scenario}: --budget: {args.budget} is more than the limit of "
                        f"{MAX_VARIANTS} simulations")
    if not 0 <= args.seed < 2 ** 32:
        problems.append(f"{args.scenario}: --seed: must be >= 0 and < 2**32, got {args.seed}")
    if args.jobs < 0:
        problems.append(f"{args.scenario}: --jobs: must be >= 0 (0: one per core), got "
                        f"{args.jobs}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        problems.append(f"{args.scenario}: --duration: must be a finite number > 0 s, got "
                        f"{args.duration}")
    if problems:
        raise ScenarioError(problems)
    ctx, axes = sweeps.prepare(args.scenario, args.vary, args.overrides, args.duration)
    lists = [a.path for a in axes if a.scale == "list"]
    if lists:
        raise ScenarioError([f"{args.scenario}: --vary {p}: hpa worst needs a range LO:HI"
                             for p in lists])
    if args.controller:
        sweeps._check_controllers(ctx, [args.controller])
        sweeps.check_controller_keys(ctx, [args.controller], axes, "--controller")
    out = args.out or Path("runs") / ctx.data["name"] / "worst"
    claim_out(out, lambda: output.check(
        out, overwrite=args.overwrite, what="worst folder", option=output.option_name(args),
        protect=[output.scenario_file(ctx.source, args.scenario)]),
        output.option_name(args), "worst folder")
    t0 = time.perf_counter()
    stopped_by = None
    try:
        best, history, summary = search(ctx, axes, controller=args.controller,
                                        method=args.method, budget=args.budget, seed=args.seed,
                                        jobs=args.jobs, progress=progress_cli.wanted(args),
                                        objective=args.objective)
    except SearchStopped as exc:  # what ran is written, without the replay
        best, history, summary = exc.partial
        stopped_by = exc.signal_name
    if stopped_by is None:
        tmp_id: list = []
        try:
            with output.building(out, "worst", overwrite=args.overwrite) as tmp:  # whole or nothing
                tmp_id.append(output.identity(tmp))
                doc = write(tmp, ctx, axes, args.controller, best, history, summary,
                            args.budget, args.seed, time.perf_counter() - t0)
        except KeyboardInterrupt as exc:
            # a signal during the final flush and rename waits for them (output.building):
            # then the folder is published whole, with the replay
            if tmp_id and output.identity(out) == tmp_id[0]:
                raise output.signal_after_write(exc, Path(out) / "worst.json",
                                                "finished search") from None
            # the search is over, the replay of its worst case was interrupted: the runs
            # are kept all the same, written without the replay
            stopped_by = workers.interrupt_name(exc)
            summary = dict(summary, interrupted_by=stopped_by)
    if stopped_by is not None:
        with workers.signals_ignored():  # stopping: a later signal must not lose the runs
            with output.building(out, "worst", overwrite=args.overwrite) as tmp:
                write(tmp, ctx, axes, args.controller, best, history, summary, args.budget,
                      args.seed, time.perf_counter() - t0, replay=False)
        raise workers.Stopped(stopped_by, f"the {len(history)} runs so far are in "
                                          f"{Path(out) / 'worst.json'}") from None
    if best is None:
        print(f"worst: none of {len(history)} runs finished; see {Path(out) / 'worst.json'}")
        return 3
    w = doc["worst"]
    at = ", ".join(f"{p}={v:.6g}" for p, v in w["values"].items())
    verdict = "passive" if w["passive"] else "NOT passive"
    print(f"worst: min margin {w['min_margin']:.6g} J ({verdict}) at {at} after {len(history)} runs")
    if "replay_min_margin" in w and not _same(w["replay_min_margin"], w["min_margin"]):
        print(f"worst: warning: replaying worst.yaml gives min margin {w['replay_min_margin']:.9g} J",
              file=sys.stderr)
    print(f"worst case: {Path(out) / 'worst.yaml'} (hpa run replays it)")
    return 0  # it ran: the verdict is in the line above and worst.json (docs/reference.md)


def _same(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))


def register_commands(register) -> None:
    """Hook of :mod:`amplifier.cli` (``COMMAND_MODULES``): adds ``hpa worst``."""
    register("worst", run, HELP, configure)
