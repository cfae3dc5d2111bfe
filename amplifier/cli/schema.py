"""``hpa schema``: the scenario's JSON Schema on standard output (for editors)."""

from __future__ import annotations

import json
import sys

HELP = "print the scenario's JSON Schema (for editors' completion and checks)"


def cmd_schema(args) -> int:
    from amplifier.json_schema import scenario_schema

    sys.stdout.write(json.dumps(scenario_schema(), indent=2, ensure_ascii=False) + "\n")
    return 0


def register_commands(register) -> None:
    """Hook of :mod:`amplifier.cli` (``COMMAND_MODULES``): adds ``hpa schema``."""
    register("schema", cmd_schema, HELP)
