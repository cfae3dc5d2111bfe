"""``force_scaling``: the amplification law realised by a flow-inversion pressure servo.

The desired actuator force (PHYSICS.md §6) makes the closed loop behave like
``ML dv/dt = (rho+1) Fh + Fe`` with ``ML = Mp + Mv``:

    Fa* = (Mp/ML) ((rho+1) Fh + Fe) - Fh - Fe

It is realised through the chamber pressure ``P* = (Fa* + Patm Ap)/A1``, limited to what
the valve can reach (``[Patm, Ps]``), by inverting the adiabatic pressure equation of the
chamber (PHYSICS.md §6, §4)

    dP/dt = gamma R (Tin mdot_in - T mdot_out)/V - gamma P A1 v/V

for the flow that gives ``dP/dt = dP*/dt - lambda (P - P*)``, and the valve model for the
opening that passes that flow. ``dP*/dt`` is the backward difference of ``P*`` between
samples (a real controller has no exact force derivatives). This is the non-passive
reference of the project: nothing in it accounts for the energy of the force error.
"""

from __future__ import annotations

import math
from typing import Literal

from amplifier.physics import valve
from amplifier.schema import Strict, unit
from controllers.base import Controller, Measurement, PlantInfo


class ForceScalingConfig(Strict):
    """Keys of the ``force_scaling`` controller."""

    type: Literal["force_scaling"]
    rho: float = unit("1", "force amplification: the machine adds rho times the human force",
                      default=5.0, ge=0.0, allow_inf_nan=False)
    virtual_mass: float = unit("kg", "virtual inertia Mv added to Mp (may be negative, Mp + Mv > 0)",
                               default=0.0, allow_inf_nan=False)
    pressure_gain: float = unit("1/s", "bandwidth lambda of the pressure servo",
                                default=150.0, gt=0.0, allow_inf_nan=False)
    feedforward: bool = unit("-", "use the backward difference of P* as feed-forward", default=True)


class ForceScaling(Controller):
    """Amplifies the human force by ``rho + 1`` with a flow-inversion pressure servo."""

    name = "force_scaling"
    description = "Fa* of PHYSICS.md §6 through a flow-inversion pressure servo (not passive by design)"
    Config = ForceScalingConfig
    tracks_force = True

    def __init__(self, config: ForceScalingConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        self.rho = config.rho
        self.virtual_mass = config.virtual_mass
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._p_ref_prev = math.nan
        self._t_prev = math.nan

    def desired_force(self, m: Measurement) -> float:
        """``Fa*`` N for the measured human and environment forces (PHYSICS.md §6)."""
        return self.amplified_force(m) + self.force_offset

    def pressure_reference(self, force: float) -> float:
        """Chamber pressure Pa that gives actuator force ``force`` N, within ``[Patm, Ps]``."""
        pl = self.plant
        p = (force + pl.patm * pl.Ap) / pl.A1
        return min(max(p, pl.patm), pl.ps)

    def flow_for_pressure_rate(self, m: Measurement, dp_dt: float) -> float:
        """Net inflow kg/s that gives ``dP/dt = dp_dt`` Pa/s on the adiabatic chamber (§4)."""
        pl = self.plant
        V = pl.A1 * (pl.L0 + m.x)
        need = dp_dt * V + pl.gamma * m.p * pl.A1 * m.v  # = gamma R T_f mdot
        T_f = pl.Ts if need > 0.0 else self.temperature(m)
        return need / (pl.gamma * pl.R * T_f)

    def valve_command(self, m: Measurement, mdot: float) -> float:
        """Valve opening in ``[-1, 1]`` that passes ``mdot`` kg/s at the measured state."""
        pl = self.plant
        return valve.opening_for_flow(mdot, m.p, self.temperature(m), pl.ps, pl.Ts, pl.patm, pl.T0,
                                      pl.valve_model, pl.valve_c1, pl.valve_c2, pl.gamma,
                                      pl.R, pl.pcr)

    def sample(self, m: Measurement) -> float:
        force = self.desired_force(m)
        self.force_reference = force
        p_ref = self.pressure_reference(force)
        dp_ref = 0.0
        if self.config.feedforward and math.isfinite(self._p_ref_prev) and m.t > self._t_prev:
            dp_ref = (p_ref - self._p_ref_prev) / (m.t - self._t_prev)
        self._p_ref_prev, self._t_prev = p_ref, m.t
        dp_dt = dp_ref - self.config.pressure_gain * (m.p - p_ref)
        return self.valve_command(m, self.flow_for_pressure_rate(m, dp_dt))
