"""``closed``: the valve stays shut and the chamber is a gas spring (rho = 0)."""

from __future__ import annotations

from typing import Literal

from amplifier.schema import Strict
from amplifier.controllers.base import Controller, Measurement


class ClosedConfig(Strict):
    """Keys of the ``closed`` controller: none but ``type``."""

    type: Literal["closed"]


class Closed(Controller):
    """Valve shut: ``u = 0`` at every sample; the machine does not amplify (rho 0)."""

    name = "closed"
    description = "valve shut: the chamber is a gas spring, rho = 0"
    Config = ClosedConfig

    def sample(self, m: Measurement) -> float:
        return 0.0
