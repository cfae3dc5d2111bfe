"""``hpa paper --out DIR [--fast] [--jobs N]``: regenerate the paper's figures (:mod:`amplifier.paper.figures`)."""

from __future__ import annotations

import argparse
from pathlib import Path


DEFAULT_SCENARIO = "paper-sinusoid"
"""The bundled scenario of Figures 6-7 (package data, so ``hpa paper`` runs from any folder)."""

HELP = ("regenerate the figures of Durbha & Li (2012) and the Theorem-1 check "
        "(exergy = maximal work)")


def configure(p: argparse.ArgumentParser) -> None:
    """The arguments of ``hpa paper --out DIR [--fast] [--jobs N]``."""
    from amplifier import progress

    p.add_argument("--out", type=Path, default=None,
                   help="output folder, missing or empty (default runs/paper)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing paper folder (only a folder hpa wrote)")
    progress.add_arguments(p)
    p.add_argument("--fast", action="store_true",
                   help="fewer start states, coarse optimal control, a 2 s task (seconds)")
    p.add_argument("--jobs", type=int, default=0,
                   help="processes for the start states of the two-chamber table "
                        "(default: one per core; 1 runs in this process)")
    p.add_argument("--scenario", type=Path, default=None,
                   help="task of Figures 6-7 and actuator of 3-5: a file or a bundled name "
                        "(default: the bundled paper-sinusoid)")


def register_commands(register) -> None:
    """Hook of :mod:`amplifier.cli` (``COMMAND_MODULES``): adds ``hpa paper``."""
    register("paper", run, HELP, configure)


def run(args) -> int:
    """Write the figures, the table and ``index.md``; 0 on success (errors raise)."""
    from amplifier import bundled, output, progress, workers
    from amplifier.cli import UsageError
    from amplifier.cli.common import claim_out
    from amplifier.paper import figures

    jobs = int(getattr(args, "jobs", 0) or 0)
    if jobs < 0:
        raise UsageError(f"--jobs: must be >= 0 (0: one per core), got {jobs}")
    out = Path(args.out) if args.out is not None else Path("runs") / "paper"
    overwrite = bool(getattr(args, "overwrite", False))
    scenario_path = getattr(args, "scenario", None) or bundled.resolve(DEFAULT_SCENARIO)
    claim_out(out, lambda: output.check(
        out, overwrite=overwrite, what="paper folder", option=output.option_name(args),
        protect=[output.scenario_file(scenario_path)]), output.option_name(args), "paper folder")
    printer = progress.Progress("hpa paper") if progress.wanted(args) else None
    try:
        with progress.Heartbeat(printer, "starting") as beat:
            with output.building(out, "paper", overwrite=overwrite) as tmp:  # whole or nothing
                made = figures.make_all(tmp, fast=bool(getattr(args, "fast", False)),
                                        scenario_path=scenario_path, stage=beat.stage,
                                        jobs=jobs)
    except KeyboardInterrupt as exc:  # SIGINT / SIGTERM: the workers are stopped, nothing kept
        raise workers.Stopped(workers.interrupt_name(exc),
                              f"no paper folder was written ({out} is untouched)") from None
    paths = [out / Path(p).relative_to(tmp) for p in made]
    for p in paths:
        print(p)
    print(f"paper folder: {out} (see index.md)")
    return 0
