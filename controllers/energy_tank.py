"""``energy_tank``: an energy tank around any controller (Franken et al. 2011).

Franken, Stramigioli, Misra, Secchi & Macchelli, "Bilateral telemanipulation with time
delays: a two-layer approach combining passivity and transparency", IEEE Trans. Robotics
27(4), 2011: the transparency layer (here the inner controller) computes what it wants;
the passivity layer lets the actuator spend only the energy a tank holds, and fills the
tank with what the system dissipates and what it is entitled to (here the scaled human
input). The tank level is part of the storage function (``storage()``).

Books (``books``):

- ``exergy`` (default): the exergy tank of docs/physics.md §6a (:class:`controllers.books.ExergyTank`),
  ``G = G(0) + integral of s - [Mp v^2/2 + W_ex](0..t)``: filled by the scaled human input
  ``rho Fh v``, by friction and by the heat transfer (both only destroy exergy), spent by
  the exergy the valve lets in. The gate throttles the inner controller's filling to what
  the tank affords (the same gate as ``passive_force_scaling``'s). ``storage() = G - Mv v^2/2``,
  so the monitor's ``S`` is ``Mp v^2/2 + W_ex + G``. This is Franken's tank put on the port
  where a pneumatic actuator actually spends energy: the valve. The gate charges ``safety``
  (default 60) times the predicted cost of a filling step: the exergy let in can return
  through the human port, where it counts ``rho + 1`` times in ``s``; at 1.5 the tank paid
  for ``pi_force``'s limit cycle on wall-contact and made it worse (-12.95 J against
  -7.78 J; -2.84 J at 60). Measured, not derived (docs/controllers.md).
- ``mechanical`` (Franken's original port): ``E = E(0) + integral of s - [ML v^2/2](0..t)``;
  with the mechanics of docs/physics.md §5 ``dE/dt = (rho - Mv/Mp) Fh v - (Mv/Mp) Fe v -
  (ML/Mp) (Fa + Ff) v``: filled by the scaled human input and by friction, spent by the
  actuator's power ``(ML/Mp) Fa v``. When the predicted level falls below ``reserve`` while
  the actuator pushes along the motion (``v > 0``), the valve vents. The chamber's stored
  gas keeps pushing after the gate closes (a pneumatic actuator cannot drop its force at
  once), so this tank leaks: on wall-contact it makes ``force_scaling`` worse (min margin
  -5.3 J against -4.1 J). Kept for comparison. Monitor storage: ``ML v^2/2 + W_ex + E``.

Both are kept from measured signals only (the supply rate integrated by the trapezoid
rule, with its error bound held in reserve). ``storage()`` adds the inner controller's
own storage. ``diagnostics()`` reports the energy filled into and spent from the tank, its
minimum and final level, and the fraction of samples the gate overrode the inner command.
"""

from __future__ import annotations

from typing import Literal

from amplifier.schema import unit
from controllers import books
from controllers.base import Measurement, PlantInfo
from controllers.wrapper import Wrapper, WrapperConfig


class EnergyTankConfig(WrapperConfig):
    """Keys of the ``energy_tank`` wrapper."""

    type: Literal["energy_tank"]
    books: Literal["exergy", "mechanical"] = unit(
        "-", "what the tank pays for: the exergy the valve lets in (docs/physics.md §6a) or the "
        "actuator's mechanical power (Franken's original port)", default="exergy")
    initial: float = unit("J", "initial tank level (adds to c2 one for one)", default=0.0,
                          ge=0.0, allow_inf_nan=False)
    reserve: float = unit("J", "level the gate keeps in reserve, on top of the supply "
                          "integral's error bound", default=0.02, ge=0.0, allow_inf_nan=False)
    safety: float = unit("1", "factor the exergy gate charges on the predicted cost of a filling "
                         "step (and divides a venting credit by); exergy books only. The "
                         "exergy let in can come back out through the human port, where each "
                         "J counts rho+1 times in the supply rate: see docs/controllers.md",
                         default=60.0, ge=1.0, allow_inf_nan=False)


class EnergyTank(Wrapper):
    """Franken et al.'s energy tank (passivity layer) around another controller."""

    name = "energy_tank"
    description = ("wraps a controller with an energy tank (Franken et al. 2011): the actuator "
                   "spends only what the tank holds")
    Config = EnergyTankConfig

    def __init__(self, config: EnergyTankConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        if config.books == "exergy":
            self.tank = books.ExergyTank(plant, self.rho, 0.0, config.reserve,
                                         safety=config.safety)
        else:
            self.tank = books.MechanicalTank(plant, self.rho, self.virtual_mass,
                                             config.initial, config.reserve)
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.tank.reset()
        self._first = True
        self._level = self.config.initial

    def sample(self, m: Measurement) -> float:
        T = self.temperature(m)
        u = self.run_inner(m)
        if self._first and self.config.books == "exergy":
            self.tank.initial = self.config.initial + 0.5 * self.virtual_mass * m.v * m.v
        self._first = False
        level = self.tank.update(m, T)
        dt = self.plant.period if self.plant.period > 0.0 else 1.0e-4
        u = self.tank.gate(u, m, T, dt)
        self.inner.applied(u)
        if self.config.books == "exergy":
            level -= 0.5 * self.virtual_mass * m.v * m.v
        self._level = level
        return u

    def storage(self, m: Measurement) -> float:
        """Tank level J (``G - Mv v^2/2`` for exergy books, extrapolated between samples)
        plus the inner controller's storage."""
        level = self._level
        if self.config.books == "exergy" and not self._first:
            G, v = self.tank.level_at(m, self.temperature(m))
            level = G - 0.5 * self.virtual_mass * v * v
        return level + self.inner.storage(m)

    def diagnostics(self) -> dict[str, float]:
        d = self.tank.diagnostics()
        d.update(super().diagnostics())
        return d
