"""``passivity_observer``: the time-domain passivity observer and controller around any controller.

Hannaford & Ryu, "Time-domain passivity control of haptic interfaces", IEEE Trans.
Robotics and Automation 18(1), 2002. The *observer* (PO) watches the energy that has gone
into the amplifier through its (scaled) human + environment port,

    E_obs(t_k) = c2_est + sum over samples of s dt,     s = ((rho+1) Fh + Fe) v

(trapezoid over the samples), where ``c2_est = ML v^2/2 + W_ex + storage`` of the inner
controller at the first sample is the monitor's ``c2`` estimated from the measured state
(docs/physics.md §6-7): ``E_obs`` is the controller's estimate of the monitor's margin. When it
falls below ``threshold`` (default 0 J), the *passivity controller* (PC) dissipates the
excess ``W = threshold - E_obs`` with a variable damper over the next sample:

- for an inner controller that tracks a force (``force_scaling``, ``pi_force``,
  ``passive_force_scaling``): a damping force ``-alpha v`` added to its force reference,
  ``alpha = W / (v^2 dt)`` (the PC of Hannaford & Ryu), capped at ``max_damping``;
- for any other inner controller: the valve vents (``u = -1``) while ``E_obs`` is low.

The PC acts only after the observer has seen the deficit, and a pneumatic actuator realises
the damping force through its pressure servo with a lag: the PO/PC bounds the violation
rather than preventing it. ``diagnostics()`` reports the damping energy the PC commanded
(``pc_energy = sum alpha v^2 dt``), the fraction of samples it was active and the
observer's minimum. It keeps no energy of its own: ``storage()`` is the inner controller's.
"""

from __future__ import annotations

import math
from typing import Literal

from amplifier.schema import unit
from controllers import books
from controllers.base import Measurement, PlantInfo
from controllers.wrapper import Wrapper, WrapperConfig


class PassivityObserverConfig(WrapperConfig):
    """Keys of the ``passivity_observer`` wrapper."""

    type: Literal["passivity_observer"]
    max_damping: float = unit("N s/m", "largest damping alpha the passivity controller applies",
                              default=5000.0, gt=0.0, allow_inf_nan=False)
    threshold: float = unit("J", "the PC acts when the observed energy falls below this",
                            default=0.0, ge=0.0, allow_inf_nan=False)


class PassivityObserver(Wrapper):
    """Hannaford & Ryu's passivity observer/controller around another controller."""

    name = "passivity_observer"
    description = ("wraps a controller with the time-domain passivity observer/controller "
                   "(Hannaford & Ryu 2002): variable damping on the observed energy")
    Config = PassivityObserverConfig

    def __init__(self, config: PassivityObserverConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        self.supply = books.SupplyIntegral()
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.supply.reset()
        self.c2_estimate = math.nan
        self.observed = math.nan
        self.observed_min = math.inf
        self.pc_energy = 0.0
        self._alpha = 0.0
        self._t_prev = math.nan
        self._n = 0
        self._n_active = 0
        self._n_vent = 0

    def sample(self, m: Measurement) -> float:
        pl = self.plant
        self._n += 1
        self.supply.add(m.t, books.supply_rate(m, self.rho))
        dt = m.t - self._t_prev if math.isfinite(self._t_prev) else (pl.period or 1e-4)
        self._t_prev = m.t
        self.pc_energy += self._alpha * m.v * m.v * dt  # the damper set at the last sample
        vent = False
        offset = 0.0
        self._alpha = 0.0
        if math.isfinite(self.c2_estimate):
            self.observed = self.c2_estimate + self.supply.value
            self.observed_min = min(self.observed_min, self.observed)
            deficit = self.config.threshold - self.observed
            if deficit > 0.0:
                self._n_active += 1
                if self.inner.tracks_force:
                    h = pl.period if pl.period > 0.0 else 1e-4
                    v2 = m.v * m.v
                    alpha = self.config.max_damping if v2 * h <= 0.0 else deficit / (v2 * h)
                    self._alpha = min(alpha, self.config.max_damping)
                    offset = -self._alpha * m.v
                else:
                    vent = True
        u = self.run_inner(m, offset)
        if not math.isfinite(self.c2_estimate):
            ML = pl.Mp + self.virtual_mass
            T = self.temperature(m)
            self.c2_estimate = (0.5 * ML * m.v * m.v + books.chamber_exergy(m, T, pl)
                                + self.inner.storage(m))
            self.observed = self.c2_estimate + self.supply.value
            self.observed_min = min(self.observed_min, self.observed)
        if vent and m.p > pl.patm:
            self._n_vent += 1
            u = -1.0
        self.inner.applied(u)
        return u

    def diagnostics(self) -> dict[str, float]:
        n = max(self._n, 1)
        d = {"pc_energy": self.pc_energy, "pc_active_fraction": self._n_active / n,
             "pc_vent_fraction": self._n_vent / n, "observed_energy_min": self.observed_min,
             "observed_energy_final": self.observed, "c2_estimate": self.c2_estimate}
        d.update(super().diagnostics())
        return d
