"""``hpa paper --out DIR [--fast]``: regenerate the paper's figures (amplifier.paper.figures)."""

from __future__ import annotations

import argparse
from pathlib import Path


DEFAULT_SCENARIO = "paper-sinusoid"
"""The bundled scenario of Figures 6-7 (package data, so ``hpa paper`` runs from any folder)."""

HELP = ("regenerate the figures of Durbha & Li (2012) and the Theorem-1 check "
        "(exergy = maximal work)")


def configure(p: argparse.ArgumentParser) -> None:
    """The arguments of ``hpa paper --out DIR [--fast]``."""
    p.add_argument("--out", type=Path, default=Path("runs") / "paper",
                   help="output folder (default runs/paper)")
    p.add_argument("--fast", action="store_true",
                   help="fewer start states, coarse optimal control, a 2 s task (seconds)")
    p.add_argument("--scenario", type=Path, default=None,
                   help="task of Figures 6-7 and actuator of 3-5: a file or a bundled name "
                        "(default: the bundled paper-sinusoid)")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``hpa paper`` to an ``argparse`` sub-parser collection (sets ``func=run``)."""
    p = subparsers.add_parser("paper", help=HELP, description=HELP)
    configure(p)
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    p.set_defaults(func=run)
    return p


def register_commands(register) -> None:
    """Hook of :mod:`amplifier.cli` (``COMMAND_MODULES``): adds ``hpa paper``."""
    register("paper", run, HELP, configure)


def run(args) -> int:
    """Write the figures, the table and ``index.md``; 0 on success (errors raise)."""
    from amplifier import bundled
    from amplifier.paper import figures

    scenario_path = getattr(args, "scenario", None) or bundled.resolve(DEFAULT_SCENARIO)
    paths = figures.make_all(args.out, fast=bool(getattr(args, "fast", False)),
                             scenario_path=scenario_path)
    for p in paths:
        print(p)
    print(f"paper folder: {Path(args.out)} (see index.md)")
    return 0
