"""``energy_tank``: an energy tank around any controller (Franken et al. 2011).

Franken, Stramigioli, Misra, Secchi & Macchelli, "Bilateral telemanipulation with time
delays: a two-layer approach combining passivity and transparency", IEEE Trans. Robotics
27(4), 2011: the transparency layer (here the inner controller) computes what it wants;
the passivity layer lets the actuator spend only the energy a tank holds, and fills the
tank with what the system dissipates and what it is entitled to (here the scaled human
input). The tank level is part of the storage function (``storage()``).

Books (``books``):

- ``exergy`` (default): the exergy tank of docs/physics.md §6a
  (:func:`amplifier.controllers.books.exergy_update`, :func:`amplifier.controllers.books.exergy_gate`),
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

The wrapper's own part is the flat law :func:`tank_law` (books and gate on the inner
command) with :func:`tank_storage`; its numbers are the plant and tank numbers of
:mod:`amplifier.controllers.books` followed by ``K_BOOKS``, ``K_INITIAL``, ``K_INNER`` (``N_K`` in
all), its state the tank's ``T_*`` followed by ``S_FIRST``, ``S_LEVEL`` (``N_S``). Where
the inner controller has a compiled law too, :func:`amplifier.controllers.laws.flat_law` puts the
inner law's numbers and state right after the wrapper's (``k[N_K:]``, ``st[N_S:]``) and
the compiled loop runs both (:func:`amplifier.controllers.laws.apply_law`).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from amplifier.schema import unit
from amplifier.controllers import books
from amplifier.controllers.base import Measurement, PlantInfo
from amplifier.controllers.wrapper import Wrapper, WrapperConfig

# numbers: books.N_TANK_K plant and tank numbers (K_RHO, K_MV the inner controller's), then
# the books (0 exergy, 1 mechanical), the initial level J, the inner law (amplifier.controllers.laws
# LAW_*, -1: none)
K_BOOKS, K_INITIAL, K_INNER = range(books.N_TANK_K, books.N_TANK_K + 3)
N_K = books.N_TANK_K + 3
# state: the tank's (books.T_*), then 1 before the first sample, the level J reported
S_FIRST, S_LEVEL = range(books.N_TANK_S, books.N_TANK_S + 2)
N_S = books.N_TANK_S + 2


def tank_reset(k, st) -> None:
    """Forget the wrapper's own state (the first :data:`N_S` entries of ``st``)."""
    exergy = k[K_BOOKS] == 0.0
    books.tank_reset(st, 0.0 if exergy else k[K_INITIAL])
    st[S_FIRST] = 1.0
    st[S_LEVEL] = k[K_INITIAL]


def tank_law(k, st, t, x, v, p, T, Fh, Fe, u) -> float:
    """The command the tank lets through for the inner controller's command ``u`` (in
    ``[-1, 1]``) at the sample ``(t s, x m, v m/s, p Pa, T K, Fh N, Fe N)``: books the
    sample, gates ``u``; updates ``st`` in place. ``T`` nan: ambient assumed."""
    T = T if math.isfinite(T) else k[books.K_T0]
    exergy = k[K_BOOKS] == 0.0
    Mv = k[books.K_MV]
    if st[S_FIRST] != 0.0 and exergy:
        st[books.T_INITIAL] = k[K_INITIAL] + 0.5 * Mv * v * v
    st[S_FIRST] = 0.0
    dt = books.hold_period(k)
    if exergy:
        level = books.exergy_update(k, st, t, x, v, p, T, Fh, Fe)
        u = books.exergy_gate(k, st, u, t, x, v, p, T, Fh, Fe, dt, 0.0)
        level -= 0.5 * Mv * v * v
    else:
        level = books.mechanical_update(k, st, t, x, v, p, T, Fh, Fe)
        u = books.mechanical_gate(k, st, u, t, x, v, p, T, Fh, Fe, dt)
    st[S_LEVEL] = level
    return u


def tank_storage(k, st, t, x, v, p, T, Fh, Fe) -> float:
    """The tank level J at the state ``(t, x, v, p, T, Fh, Fe)`` (``G - Mv v^2/2`` for
    exergy books, extrapolated between samples), without the inner controller's storage."""
    level = st[S_LEVEL]
    if k[K_BOOKS] == 0.0 and st[S_FIRST] == 0.0:
        T = T if math.isfinite(T) else k[books.K_T0]
        G, vv = books.exergy_level_at(k, st, t, x, v, p, T)
        level = G - 0.5 * k[books.K_MV] * vv * vv
    return level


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
    """Franken et al.'s energy tank (passivity layer) around another controller: a thin
    wrapper around :func:`tank_law` and :func:`tank_storage`."""

    name = "energy_tank"
    description = ("wraps a controller with an energy tank (Franken et al. 2011): the actuator "
                   "spends only what the tank holds")
    Config = EnergyTankConfig

    def __init__(self, config: EnergyTankConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        k = books.plant_numbers(N_K, plant, self.rho, self.virtual_mass)
        k[books.K_RESERVE], k[books.K_SAFETY] = config.reserve, config.safety
        k[books.K_PUSHED_BACK] = 1.0
        k[K_BOOKS] = 0.0 if config.books == "exergy" else 1.0
        k[K_INITIAL], k[K_INNER] = config.initial, -1.0
        self.law_numbers = k
        """What :func:`tank_law` reads (``K_*``)."""
        self.law_state = np.zeros(N_S)
        """The state of :func:`tank_law` (``S_*``, the tank's ``T_*``)."""
        self._double = None
        if plant.double and config.books == "exergy":  # the joint exergy, docs/physics.md §10
            from amplifier.controllers import passive_double
            self._double = (passive_double, passive_double.double_numbers(plant, 0.0),
                            np.zeros(passive_double.N_E))
        self.reset()

    def reset(self) -> None:
        super().reset()
        tank_reset(self.law_numbers, self.law_state)
        if self._double is not None:
            self._double[0].double_reset(self._double[2])

    def sample(self, m: Measurement) -> float:
        u = self.run_inner(m)
        if self._double is not None:
            # the joint-exergy tank gates both ports (amplifier.controllers.passive_double.tank_gate)
            mod, k2, st2 = self._double
            k, st = self.law_numbers, self.law_state
            if st[S_FIRST] != 0.0:
                st[books.T_INITIAL] = k[K_INITIAL] + 0.5 * k[books.K_MV] * m.v * m.v
            st[S_FIRST] = 0.0
            u, _ = mod.tank_gate(k, k2, st, st2, m.t, m.x, m.v, m.p, m.T, m.p2, m.Fh, m.Fe,
                                 u, self.inner.rod_command(u))
            self.inner.applied(u)
            return float(u)
        u = float(tank_law(self.law_numbers, self.law_state, m.t, m.x, m.v, m.p, m.T, m.Fh,
                           m.Fe, u))
        self.inner.applied(u)
        return u

    def storage(self, m: Measurement) -> float:
        """Tank level J (``G - Mv v^2/2`` for exergy books, extrapolated between samples)
        plus the inner controller's storage; the joint-exergy tank's on the double-acting
        actuator."""
        if self._double is not None:
            mod, k2, st2 = self._double
            level = (float(mod.tank_level(self.law_numbers, k2, self.law_state, st2, m.t, m.x,
                                          m.v, m.p, m.T, m.p2))
                     if self.law_state[S_FIRST] == 0.0 else float(self.law_state[S_LEVEL]))
            return level + self.inner.storage(m)
        level = float(tank_storage(self.law_numbers, self.law_state, m.t, m.x, m.v, m.p, m.T,
                                   m.Fh, m.Fe))
        return level + self.inner.storage(m)

    def rod_command(self, u: float) -> float:
        """The rod side's gated command on dual_three_way; ``-u`` otherwise."""
        if self._double is not None and self.plant.valve_config == 2:
            mod, _, st2 = self._double
            return float(st2[mod.E_U2])
        return -u

    def diagnostics(self) -> dict[str, float]:
        d = books.tank_diagnostics(self.law_state, self.config.books == "exergy")
        d.update(super().diagnostics())
        return d
