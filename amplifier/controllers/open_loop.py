"""``open_loop``: the valve command follows a profile (valve characterisation, identification).

Its law (:mod:`amplifier.controllers.protocol`) is a function of time alone
(``CONTINUOUS``): with ``control_rate: null`` it runs inside the right-hand side. Its
numbers ``k`` are the length of the encoded ``command`` profile (:mod:`amplifier.profiles`),
1 if a ``command_rod`` profile follows, then the encoded profiles.
"""

from __future__ import annotations

import math
import sys
from typing import Literal, Optional

import numpy as np

from amplifier import profiles
from amplifier.schema import Profile, Strict, unit
from amplifier.controllers import protocol
from amplifier.controllers.base import Controller, Measurement, PlantInfo
from amplifier.controllers.signals import C_U, C_U2, M_T

K_LENGTH, K_ROD, K_CODE = 0, 1, 2
"""``k``: the command profile's code length, 1 with a rod-side profile, the codes from here."""
CONTINUOUS = True
"""The command is a function of time alone."""


def command(k, t, cmd) -> None:
    """The profiles at ``t`` s, each clamped to ``[-1, 1]``: ``u``, and ``u2`` where a
    ``command_rod`` profile is given (else the rod side follows, ``-u``)."""
    n = int(k[K_LENGTH])
    cmd[C_U] = protocol.clip(profiles.evaluate(k[K_CODE:K_CODE + n], t)[0])
    if k[K_ROD] != 0.0:
        cmd[C_U2] = protocol.clip(profiles.evaluate(k[K_CODE + n:], t)[0])


def sample(k, st, m, cmd) -> None:
    """The control sample: :func:`command` at the sample's time."""
    command(k, m[M_T], cmd)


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
    law = sys.modules[__name__]

    def __init__(self, config: OpenLoopConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        from amplifier.schema import encode_profile

        self._code = encode_profile(config.command, base_dir)
        self._code_rod = (None if config.command_rod is None
                          else encode_profile(config.command_rod, base_dir))
        self._t = math.nan
        codes = [self._code] + ([] if self._code_rod is None else [self._code_rod])
        self.law_numbers = np.concatenate([[len(self._code), float(len(codes) > 1)], *codes])
        """The law's numbers (``K_*``)."""
        self.law_state = np.zeros(1)
        """The law keeps no state."""

    def flat_law(self) -> protocol.FlatLaw:
        """This module's law over :attr:`law_numbers`."""
        return protocol.FlatLaw.of(self, self.law)

    def sample(self, m: Measurement) -> float:
        self._t = m.t
        u = profiles.evaluate(self._code, m.t)[0]
        return min(max(u, -1.0), 1.0)

    def rod_command(self, u: float) -> float:
        """The ``command_rod`` profile at the last sample, or ``-u`` without one."""
        if self._code_rod is None:
            return -u
        return min(max(profiles.evaluate(self._code_rod, self._t)[0], -1.0), 1.0)
