"""``hpa validate``: check a scenario and print it with every default filled in."""

from __future__ import annotations

import sys

from amplifier.cli.common import scenario_args

HELP = "check a scenario and print it with every default filled in"


def cmd_validate(args) -> int:
    from amplifier import scenario

    s = scenario.load(args.scenario, args.overrides)
    sys.stdout.write(scenario.dump(s))
    return 0


def register_commands(register) -> None:
    """Hook of :mod:`amplifier.cli` (``COMMAND_MODULES``): adds ``hpa validate``."""
    register("validate", cmd_validate, HELP, scenario_args)
