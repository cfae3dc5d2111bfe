"""``hpa list``: the controllers, human and environment models and storage functions."""

from __future__ import annotations

HELP = "list controllers, human and environment models, storage functions"


def controller_lines() -> dict[str, str]:
    """One line per controller (:mod:`amplifier.controllers.registry`): its description,
    the plug-in or registration it comes from, or why it cannot be used."""
    from amplifier.controllers import registry

    lines = {}
    for e in registry.entries():
        if e.problem is not None:
            lines[e.name] = f"not usable: {e.problem}"
        elif e.origin == "bundled":
            lines[e.name] = e.cls.description
        else:
            lines[e.name] = f"{e.cls.description} [{e.origin}]"
    if not registry.bundled():
        lines["(none bundled)"] = registry.source()
    return lines


def cmd_list(args) -> int:
    from amplifier import environment, human, passivity

    def block(title, items):
        print(title)
        width = max(len(k) for k in items)
        for k, text in items.items():
            print(f"  {k:<{width}}  {text}")

    block("controllers:", controller_lines())
    block("human models:", human.DESCRIPTIONS)
    block("environment models:", environment.DESCRIPTIONS)
    block("storage functions:", {k: v[1] for k, v in passivity.STORAGES.items()})
    return 0


def register_commands(register) -> None:
    """Hook of :mod:`amplifier.cli` (``COMMAND_MODULES``): adds ``hpa list``."""
    register("list", cmd_list, HELP)
