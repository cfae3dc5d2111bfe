"""``hpa sweep``: its arguments, the sweep folder's claim and the command (:mod:`amplifier.sweeps`
does the work)."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

from amplifier import progress as progress_cli
from amplifier.cli.common import SCENARIO_HELP, base_scenario_args, claim_out

if TYPE_CHECKING:
    from amplifier.sweeps.variant import Context


EXIT_OK, EXIT_BAD_INPUT, EXIT_ALL_FAILED = 0, 2, 3


def configure(p: argparse.ArgumentParser) -> None:
    """The arguments of ``hpa sweep``."""
    p.add_argument("scenario", help=SCENARIO_HELP)
    p.add_argument("--vary", action="append", default=[], metavar="PATH=SPEC", required=True,
                   help="a field and its values: LO:HI:lin:N, LO:HI:log:N, V1,V2,... "
                        "(or LO:HI with --samples); repeatable")
    p.add_argument("--controllers", help="comma-separated controller names (default: the "
                   "scenario's `controller:`)")
    p.add_argument("--samples", type=int, metavar="N",
                   help="N random points in the box instead of the grid")
    p.add_argument("--seed", type=int, default=0, help="seed of --samples (default 0)")
    base_scenario_args(p)
    p.add_argument("--out", type=Path, help="sweep folder, missing or empty (default "
                   "runs/<scenario>/sweep)")
    p.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="local processes (default) or a Dask distributed cluster")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address (--executor dask)")
    p.add_argument("--jobs", type=int, default=0,
                   help="local processes (default: one per core; 1 runs in this process)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out, skipping the variants already done")
    g.add_argument("--overwrite", action="store_true",
                   help="replace an existing sweep folder (only a folder hpa wrote) and start again")
    progress_cli.add_arguments(p)


HELP = "run a scenario over a grid or random sample of its fields (results.csv, sweep.md)"


def run(args) -> int:
    """``hpa sweep``: 0 done (whatever the verdicts), 2 bad input, 3 no variant ran."""
    from amplifier import output, workers
    from amplifier.scenario import ScenarioError
    from amplifier.sweeps import fingerprint
    from amplifier.sweeps.engine import check_plan, check_samples, prepare, run_sweep

    check_samples(args.scenario, args.samples)
    if args.seed < 0:
        raise ScenarioError([f"{args.scenario}: --seed: must be >= 0, got {args.seed}"])
    if args.jobs < 0:
        raise ScenarioError([f"{args.scenario}: --jobs: must be >= 0 (0: one per core), "
                             f"got {args.jobs}"])
    if args.scheduler and args.executor != "dask":
        raise ScenarioError([f"{args.scenario}: --scheduler: needs --executor dask"])
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ScenarioError([f"{args.scenario}: --duration: must be a finite number > 0 s, "
                             f"got {args.duration}"])
    ctx, axes = prepare(args.scenario, args.vary, args.overrides, args.duration)
    controllers = [c.strip() for c in (args.controllers or "").split(",") if c.strip()]
    if args.controllers is not None and not controllers:
        raise ScenarioError([f"{args.scenario}: --controllers: give at least one name"])
    check_plan(ctx, axes, args.samples, controllers)
    out = args.out or Path("runs") / ctx.data["name"] / "sweep"
    claim_folder(out, args, ctx, fingerprint.of(
        ctx, axes, overrides=args.overrides, duration=args.duration, samples=args.samples,
        seed=args.seed, controllers=controllers))
    claimed = output.identity(out)
    try:
        with output.naming(out):  # a full disk names the folder or the file
            res = run_sweep(ctx, axes, out, controllers=controllers, samples=args.samples,
                            seed=args.seed, executor=args.executor, scheduler=args.scheduler,
                            jobs=args.jobs, resume=args.resume, overwrite=args.overwrite,
                            progress=progress_cli.wanted(args))
    except (FileExistsError, ValueError, ImportError) as exc:
        raise ScenarioError([f"hpa sweep: {exc}"]) from None
    except KeyboardInterrupt as exc:
        raise workers.Stopped(workers.interrupt_name(exc),
                              f"the finished variants are in {Path(out) / 'results.csv'}; "
                              f"rerun with --resume to finish") from None
    kept(out, claimed)
    c = res.counts
    ran = res.skipped + res.computed
    print(f"sweep: {ran}/{res.total} runs ({res.skipped} from an earlier run), "
          f"{c.get('ok', 0)} ok, {c.get('failed', 0)} failed, {c.get('invalid', 0)} invalid, "
          f"{c.get('error', 0)} errors in this session")
    print(f"sweep folder: {res.folder}")
    if res.computed and not c.get("ok", 0) and not res.skipped:
        return EXIT_ALL_FAILED
    return EXIT_OK


def claim_folder(out: Path, args, ctx: Context, fp: dict | None = None) -> None:
    """Check the sweep folder ``out`` (:func:`amplifier.output.check`) and make it ready:
    a missing or empty one, or a marked one with ``--overwrite``, becomes a marked sweep
    folder now, holding only the sweep's fingerprint ``fp``
    (:mod:`amplifier.sweeps.fingerprint`); with ``--resume`` a marked sweep folder is
    continued as it is, if its fingerprint is ``fp`` (the same sweep).

    The folder's lock is held for the rest of the command
    (:func:`amplifier.cli.common.claim_out`): a second ``--overwrite``, ``--resume`` or
    sweep into it is refused while this one runs.

    Raises
    ------
    amplifier.output.OutputError
        A refused folder (exit code 2), nothing touched;
        :class:`amplifier.folder_lock.FolderInUse` when another process writes it.
    amplifier.sweeps.fingerprint.NotTheSameSweep
        ``--resume`` of a folder that holds another sweep (exit code 2), one line per
        difference.
    """
    from amplifier import output
    from amplifier.sweeps.engine import claim

    resume = bool(getattr(args, "resume", False))
    option = output.option_name(args)
    protect = [output.scenario_file(ctx.source, args.scenario)]
    claim_out(out, lambda: output.check(
        out, overwrite=bool(args.overwrite) or resume, protect=protect, what="sweep folder",
        option=option, hint="pass --resume to continue it or --overwrite to start again"),
        option, "sweep folder")
    claim(out, resume=resume, overwrite=bool(args.overwrite), protect=protect, option=option,
          fingerprint=fp)


def kept(out: Path, claimed: tuple | None) -> None:
    """Refuse to report success for rows that are gone: the sweep folder must still be the
    one claimed (no other program replaced or removed it) and hold a regular
    ``results.csv``.

    Raises
    ------
    amplifier.cli.CommandFailed
        Exit code 3, naming the folder.
    """
    import stat

    from amplifier import output
    from amplifier.cli import CommandFailed

    try:
        csv_ok = stat.S_ISREG(os.lstat(Path(out) / "results.csv").st_mode)
    except OSError:
        csv_ok = False
    if output.identity(out) != claimed or not csv_ok:
        raise CommandFailed(f"{out}: the sweep folder was removed or replaced by another "
                            f"program while the sweep ran; its results are lost")


def register_commands(register) -> None:
    """Hook of :mod:`amplifier.cli` (``COMMAND_MODULES``): adds ``hpa sweep``."""
    register("sweep", run, HELP, configure)
