"""``closed``: the valve stays shut and the chamber is a gas spring (rho = 0).

Its law (:mod:`amplifier.controllers.protocol`) is a function of time alone
(``CONTINUOUS``): with ``control_rate: null`` it runs inside the right-hand side.
"""

from __future__ import annotations

import sys
from typing import Literal

import numpy as np

from amplifier.schema import Strict
from amplifier.controllers import protocol
from amplifier.controllers.base import Controller, Measurement
from amplifier.controllers.signals import C_U, M_T

CONTINUOUS = True
"""The command is a function of time alone."""


def command(k, t, cmd) -> None:
    """Shut at every ``t`` s; the rod side follows (``-u``, docs/physics.md §10)."""
    cmd[C_U] = 0.0


def sample(k, st, m, cmd) -> None:
    """The control sample: :func:`command`."""
    command(k, m[M_T], cmd)


class ClosedConfig(Strict):
    """Keys of the ``closed`` controller: none but ``type``."""

    type: Literal["closed"]


class Closed(Controller):
    """Valve shut: ``u = 0`` at every sample; the machine does not amplify (rho 0)."""

    name = "closed"
    description = "valve shut: the chamber is a gas spring, rho = 0"
    Config = ClosedConfig
    law = sys.modules[__name__]

    def __init__(self, config, plant, base_dir=None):
        super().__init__(config, plant, base_dir)
        self.law_numbers = np.zeros(1)
        """The law reads no numbers."""
        self.law_state = np.zeros(1)
        """The law keeps no state."""

    def flat_law(self) -> protocol.FlatLaw:
        """This module's law."""
        return protocol.FlatLaw.of(self, self.law)

    def sample(self, m: Measurement) -> float:
        return 0.0
