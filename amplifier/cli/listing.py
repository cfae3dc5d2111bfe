"""``hpa list``: the controllers, human and environment models and storage functions."""

from __future__ import annotations

HELP = "list controllers, human and environment models, storage functions"


def cmd_list(args) -> int:
    from amplifier import environment, human, passivity
    from amplifier.controllers import registry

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


def register_commands(register) -> None:
    """Hook of :mod:`amplifier.cli` (``COMMAND_MODULES``): adds ``hpa list``."""
    register("list", cmd_list, HELP)
