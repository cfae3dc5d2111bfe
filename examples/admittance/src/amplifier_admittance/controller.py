"""The ``admittance`` controller: its scenario keys and the class that declares its law.

A scenario selects it with ``controller: {type: admittance, rho: 4, damping: 30}``; the
keys, their units and defaults are :class:`AdmittanceConfig`. The law is
:mod:`amplifier_admittance.law`, run compiled inside the simulator's loop around its force
servo (``force_scaling`` with ``rho = 0``); :meth:`Admittance.sample` is the same law for
the interpreter (``AMPLIFIER_COMPILED=0`` or ``interval``).
"""

from __future__ import annotations

import math
from typing import Literal, Optional

import numpy as np

from amplifier.controllers import base, protocol
from amplifier.controllers.base import Controller, Measurement, PlantInfo
from amplifier.controllers.force_scaling import ForceScaling, ForceScalingConfig
from amplifier.schema import Strict, unit

from amplifier_admittance import law


class AdmittanceConfig(Strict):
    """Keys of the ``admittance`` controller (SI units)."""

    type: Literal["admittance"]
    rho: float = unit("1", "force amplification: the virtual system is driven by (rho+1) Fh "
                      "+ Fe", default=5.0, ge=0.0, allow_inf_nan=False)
    virtual_mass: float = unit("kg", "Mv: the virtual mass is Mp + Mv (may be negative, "
                               "Mp + Mv > 0)", default=0.0, allow_inf_nan=False)
    damping: float = unit("N s/m", "virtual damper B", default=20.0, ge=0.0,
                          allow_inf_nan=False)
    stiffness: float = unit("N/m", "virtual spring K toward the rest position", default=0.0,
                            ge=0.0, allow_inf_nan=False)
    rest: Optional[float] = unit("m", "rest position x_r of the virtual spring; null: the "
                                 "piston's position at the first sample", default=None,
                                 allow_inf_nan=False)
    bandwidth: float = unit("rad/s", "w: bandwidth of the piston's tracking of the virtual "
                            "motion", default=30.0, gt=0.0, allow_inf_nan=False)
    pressure_gain: float = unit("1/s", "bandwidth of the force servo (force_scaling's "
                                "pressure_gain)", default=150.0, gt=0.0, allow_inf_nan=False)


class Admittance(Controller):
    """A virtual mass-spring-damper driven by the amplified port force, which the piston
    tracks through the project's flow-inversion force servo."""

    name = "admittance"
    description = ("admittance control (Hogan 1985): a virtual mass-spring-damper driven by "
                   "(rho+1) Fh + Fe, tracked through the flow-inversion servo")
    Config = AdmittanceConfig
    tracks_force = True
    law = law

    def __init__(self, config: AdmittanceConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        self.rho = config.rho
        self.virtual_mass = config.virtual_mass
        self.servo = ForceScaling(ForceScalingConfig(
            type="force_scaling", rho=0.0, virtual_mass=0.0,
            pressure_gain=config.pressure_gain), plant)
        """The force servo: with rho 0 and no virtual mass its reference is its offset."""
        k = base.law_numbers(law.N_K, plant, config.rho, config.virtual_mass)
        k[law.K_DAMPING], k[law.K_STIFFNESS] = config.damping, config.stiffness
        k[law.K_REST] = math.nan if config.rest is None else config.rest
        k[law.K_BANDWIDTH] = config.bandwidth
        self.law_numbers = k
        """What the law reads (``law.K_*``)."""
        self.law_state = np.full(law.N_S, math.nan)
        """The law's state (``law.S_*``)."""
        self.reset()

    def reset(self) -> None:
        super().reset()
        law.reset(self.law_state)
        self.servo.reset()

    def flat_law(self) -> protocol.FlatLaw:
        """The law around the servo's flat law (the arrays joined, the law's first)."""
        return protocol.FlatLaw.wrapping(self, self.law, protocol.find(self.servo))

    def sample(self, m: Measurement) -> float:
        self.law_numbers[law.K_OFFSET] = self.force_offset
        force = law.reference_force(self.law_numbers, self.law_state, m.t, m.x, m.v, m.Fh,
                                    m.Fe)
        self.servo.force_offset = force
        u = self.servo.sample(m)
        self.force_reference = force
        return u

    def rod_command(self, u: float) -> float:
        """The servo's rod-side command (its own on ``dual_three_way``)."""
        return self.servo.rod_command(u)

    def storage(self, m: Measurement) -> float:
        """The virtual spring's energy J."""
        return float(law.spring_energy(self.law_numbers, self.law_state))

    def diagnostics(self) -> dict[str, float]:
        st = self.law_state
        return {"virtual_position": float(st[law.S_X]),
                "virtual_velocity": float(st[law.S_V]),
                "spring_energy": float(law.spring_energy(self.law_numbers, st))}
