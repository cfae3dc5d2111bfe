"""``open_loop``: the valve command follows a profile (valve characterisation, identification)."""

from __future__ import annotations

import math
from typing import Literal, Optional


from amplifier import profiles
from amplifier.schema import Profile, Strict, unit
from amplifier.controllers.base import Controller, Measurement, PlantInfo


class OpenLoopConfig(Strict):
    """Keys of the ``open_loop`` controller.

    ``command`` is a profile of the valve command (dimensionless, -1 vents fully, +1 opens
    fully to the supply); the valve saturates it at ``[-1, 1]``. ``command_rod`` is the
    rod-side valve's, for a double-acting actuator with ``dual_three_way`` valves
    (docs/physics.md §10).
    """

    type: Literal["open_loop"]
    command: Profile
    command_rod: Optional[Profile] = unit(
        "1", "the rod-side valve's command profile (valve.configuration dual_three_way "
        "only); null: -command, as a 5/3 valve would", default=None)


class OpenLoop(Controller):
    """Valve command ``u(t)`` from a profile; rho = 0 (no amplification)."""

    name = "open_loop"
    description = "the valve command follows a profile; rho = 0"
    Config = OpenLoopConfig

    def __init__(self, config: OpenLoopConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        from amplifier.schema import encode_profile

        self._code = encode_profile(config.command, base_dir)
        self._code_rod = (None if config.command_rod is None
                          else encode_profile(config.command_rod, base_dir))
        self._t = math.nan

    def sample(self, m: Measurement) -> float:
        self._t = m.t
        u = profiles.evaluate(self._code, m.t)[0]
        return min(max(u, -1.0), 1.0)

    def rod_command(self, u: float) -> float:
        """The ``command_rod`` profile at the last sample, or ``-u`` without one."""
        if self._code_rod is None:
            return -u
        return min(max(profiles.evaluate(self._code_rod, self._t)[0], -1.0), 1.0)
