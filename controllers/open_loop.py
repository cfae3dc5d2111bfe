"""``open_loop``: the valve command follows a profile (valve characterisation, identification)."""

from __future__ import annotations

from typing import Literal

from amplifier import profiles
from amplifier.schema import Profile, Strict
from controllers.base import Controller, Measurement, PlantInfo


class OpenLoopConfig(Strict):
    """Keys of the ``open_loop`` controller.

    ``command`` is a profile of the valve command (dimensionless, -1 vents fully, +1 opens
    fully to the supply); the valve saturates it at ``[-1, 1]``.
    """

    type: Literal["open_loop"]
    command: Profile


class OpenLoop(Controller):
    """Valve command ``u(t)`` from a profile; rho = 0 (no amplification)."""

    name = "open_loop"
    description = "the valve command follows a profile; rho = 0"
    Config = OpenLoopConfig

    def __init__(self, config: OpenLoopConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        from amplifier.schema import encode_profile

        self._code = encode_profile(config.command, base_dir)

    def sample(self, m: Measurement) -> float:
        u = profiles.evaluate(self._code, m.t)[0]
        return min(max(u, -1.0), 1.0)
