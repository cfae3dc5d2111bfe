"""``pi_force``: a PI loop on the measured actuator force error, with anti-windup.

What a practitioner tries first: no chamber model, no valve model, no energy books. The
desired force is the amplification law of PHYSICS.md §6,
``Fa* = (Mp/ML) ((rho+1) Fh + Fe) - Fh - Fe``, clipped to what the valve can hold
(``[Patm (A1 - Ap), Ps A1 - Patm Ap]``); the measured force is ``Fa = p A1 - Patm Ap``; the
valve command is

    u = kp (Fa* - Fa) + ki I,      dI/dt = Fa* - Fa

saturated at [-1, 1]. Anti-windup by conditional integration: the integrator holds while
the command is saturated and the error would drive it further into saturation, and
``ki I`` is clamped to [-1, 1]. When a wrapper (``energy_tank``, ``passivity_observer``)
overrides the command, it reports the applied one (:meth:`PIForce.applied`) and the
integral is back-calculated to it, so a gated PI does not wind up behind the gate.

Default gains. Near the paper's operating point (bore 40 mm, ``V = A1 * 0.1 m``, 6 bar
supply, ``Cf A = 1.6 mm^2``) a fully open valve moves the force by about
``A1 gamma R Ts mdot_max / V ~ 2.6 kN/s`` (choked flow ``mdot_max ~ 2.3 g/s``), so
``kp = 0.02 /N`` gives a loop bandwidth of about 50 rad/s (8 Hz), well below the 1 kHz
sampling and the valve's limits; ``ki = 0.4 /(N s)`` puts the integral corner a decade
lower (``Ti = kp/ki = 50 ms``), enough to remove the static error the gas spring and the
load's weight leave behind. Neither gain is scheduled with volume or pressure.
"""

from __future__ import annotations

import math
from typing import Literal

from amplifier.schema import Strict, unit
from controllers import books
from controllers.base import Controller, Measurement, PlantInfo


class PIForceConfig(Strict):
    """Keys of the ``pi_force`` controller."""

    type: Literal["pi_force"]
    rho: float = unit("1", "force amplification: the machine adds rho times the human force",
                      default=5.0, ge=0.0, allow_inf_nan=False)
    virtual_mass: float = unit("kg", "virtual inertia Mv added to Mp (may be negative, Mp + Mv > 0)",
                               default=0.0, allow_inf_nan=False)
    kp: float = unit("1/N", "proportional gain: valve command per N of force error",
                     default=0.02, ge=0.0, allow_inf_nan=False)
    ki: float = unit("1/(N s)", "integral gain: valve command per N s of integrated error",
                     default=0.4, ge=0.0, allow_inf_nan=False)


class PIForce(Controller):
    """PI control of the actuator force measured from the chamber pressure."""

    name = "pi_force"
    description = "PI loop on the measured actuator force error with anti-windup (no model)"
    Config = PIForceConfig
    tracks_force = True

    def __init__(self, config: PIForceConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        self.rho = config.rho
        self.virtual_mass = config.virtual_mass
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._integral = 0.0
        self._t_prev = math.nan
        self._err_prev = 0.0
        self._n = 0
        self._n_sat = 0
        self._n_hold = 0
        self._n_override = 0
        self._u = 0.0

    def desired_force(self, m: Measurement) -> float:
        """``Fa*`` N plus any wrapper's offset, clipped to the reachable forces."""
        lo, hi = self.force_range()
        return min(max(self.amplified_force(m) + self.force_offset, lo), hi)

    def sample(self, m: Measurement) -> float:
        c = self.config
        ref = self.desired_force(m)
        self.force_reference = ref
        err = ref - books.actuator_force(m, self.plant)
        if math.isfinite(self._t_prev) and m.t > self._t_prev:
            dt = m.t - self._t_prev
            trial = self._integral + 0.5 * (err + self._err_prev) * dt
            u_trial = c.kp * err + c.ki * trial
            winding = (u_trial > 1.0 and err > 0.0) or (u_trial < -1.0 and err < 0.0)
            if winding:
                self._n_hold += 1
            else:
                self._integral = trial
            if c.ki > 0.0:
                lim = 1.0 / c.ki
                self._integral = min(max(self._integral, -lim), lim)
        self._t_prev, self._err_prev = m.t, err
        u = c.kp * err + c.ki * self._integral
        u = min(max(u, -1.0), 1.0)
        self._n += 1
        self._n_sat += abs(u) >= 1.0
        self._u = u
        return u

    def applied(self, u: float) -> None:
        """Back-calculation against windup when a wrapper overrode the command: where the
        applied command is smaller than asked in the direction of the error, the integral is
        set so that the PI law gives the applied command."""
        c = self.config
        if c.ki <= 0.0 or u == self._u:
            return
        if (u < self._u and self._err_prev > 0.0) or (u > self._u and self._err_prev < 0.0):
            self._n_override += 1
            self._integral = (u - c.kp * self._err_prev) / c.ki
            lim = 1.0 / c.ki
            self._integral = min(max(self._integral, -lim), lim)

    def diagnostics(self) -> dict[str, float]:
        n = max(self._n, 1)
        return {"saturated_fraction": self._n_sat / n, "integrator_held_fraction": self._n_hold / n,
                "overridden_fraction": self._n_override / n,
                "integral_final": self._integral * self.config.ki}
