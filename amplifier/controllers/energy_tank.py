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
command) with :func:`tank_storage`, and on the double-acting actuator the joint-exergy
tank of :func:`amplifier.controllers.passive_double.tank_gate`; its numbers are the plant
and tank numbers of :mod:`amplifier.controllers.books` followed by ``K_BOOKS``,
``K_INITIAL``, ``K_DOUBLE``, ``K_OFFSET`` and the double-acting numbers (``K2``: the
``D_*`` of :mod:`amplifier.controllers.passive_double`; ``N_K`` in all), its state the
tank's ``T_*`` followed by ``S_FIRST``, ``S_LEVEL`` and the double-acting state (``ST2``:
the ``E_*``; ``N_S``). As a law module (:mod:`amplifier.controllers.protocol`) it runs the
inner law through the module global ``inner``, whose numbers and state follow the
wrapper's (``k[N_K:]``, ``st[N_S:]``): :func:`sample`, :func:`storage`.
"""

from __future__ import annotations

import math
import sys
from typing import Literal

import numpy as np

from amplifier.schema import unit
from amplifier.controllers import books, passive_double, protocol
from amplifier.controllers.base import Measurement, PlantInfo
from amplifier.controllers.signals import C_U, C_U2, M_FE, M_FH, M_P, M_P2, M_T, M_TEMP, M_V, M_X
from amplifier.controllers.wrapper import Wrapper, WrapperConfig

# numbers: books.N_TANK_K plant and tank numbers (K_RHO, K_MV the inner controller's), then
# the books (0 exergy, 1 mechanical), the initial level J, 1 for the joint-exergy tank of a
# double-acting actuator, the force offset N an outer wrapper sets, the double-acting numbers
K_BOOKS, K_INITIAL, K_DOUBLE, K_OFFSET = range(books.N_TANK_K, books.N_TANK_K + 4)
K2 = books.N_TANK_K + 4
N_K = K2 + passive_double.N_D
# state: the tank's (books.T_*), then 1 before the first sample, the level J reported, the
# double-acting state
S_FIRST, S_LEVEL = range(books.N_TANK_S, books.N_TANK_S + 2)
ST2 = books.N_TANK_S + 2
N_S = ST2 + passive_double.N_E

inner = protocol
"""The inner law module (:mod:`amplifier.controllers.protocol`): each compiled
composition binds its own."""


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


def double_gate(k, st, t, x, v, p, T, p2, Fh, Fe, u, u2):
    """The joint-exergy tank on the double-acting actuator (docs/physics.md §10): books the
    sample and gates the inner command ``(u, u2)`` with
    :func:`amplifier.controllers.passive_double.tank_gate`; returns the gated ``u`` (the
    rod side's is ``st[ST2 + E_U2]``)."""
    k2, st2 = k[K2:K2 + passive_double.N_D], st[ST2:ST2 + passive_double.N_E]
    if st[S_FIRST] != 0.0:
        st[books.T_INITIAL] = k[K_INITIAL] + 0.5 * k[books.K_MV] * v * v
    st[S_FIRST] = 0.0
    u, _ = passive_double.tank_gate(k, k2, st, st2, t, x, v, p, T, p2, Fh, Fe, u, u2)
    return u


def double_level(k, st, t, x, v, p, T, p2) -> float:
    """The joint-exergy tank's level J at the state (``G - Mv v^2/2``, extrapolated between
    samples), without the inner controller's storage."""
    if st[S_FIRST] != 0.0:
        return st[S_LEVEL]
    k2, st2 = k[K2:K2 + passive_double.N_D], st[ST2:ST2 + passive_double.N_E]
    return passive_double.tank_level(k, k2, st, st2, t, x, v, p, T, p2)


def tank_storage(k, st, t, x, v, p, T, Fh, Fe) -> float:
    """The tank level J at the state ``(t, x, v, p, T, Fh, Fe)`` (``G - Mv v^2/2`` for
    exergy books, extrapolated between samples), without the inner controller's storage."""
    level = st[S_LEVEL]
    if k[K_BOOKS] == 0.0 and st[S_FIRST] == 0.0:
        T = T if math.isfinite(T) else k[books.K_T0]
        G, vv = books.exergy_level_at(k, st, t, x, v, p, T)
        level = G - 0.5 * k[books.K_MV] * vv * vv
    return level


# ------------------------------------------------------------------ the law protocol


def sample(k, st, m, cmd) -> None:
    """The control sample (:mod:`amplifier.controllers.protocol`): the inner law's command,
    clipped, then gated by the tank; the inner law is told what was applied."""
    ki, si = k[N_K:], st[N_S:]
    inner.set_offset(ki, k[K_OFFSET])
    protocol.preset(cmd)
    inner.sample(ki, si, m, cmd)
    u = protocol.clip(cmd[C_U])
    t, x, v, p, T, Fh, Fe = m[M_T], m[M_X], m[M_V], m[M_P], m[M_TEMP], m[M_FH], m[M_FE]
    if k[K_DOUBLE] != 0.0:
        cmd[C_U2] = -u if not math.isfinite(cmd[C_U2]) else cmd[C_U2]
        T1 = T if math.isfinite(T) else k[books.K_T0]
        u = double_gate(k, st, t, x, v, p, T1, m[M_P2], Fh, Fe, u, cmd[C_U2])
        cmd[C_U] = u
        if k[K2 + passive_double.D_CONFIG] == 2.0:
            cmd[C_U2] = st[ST2 + passive_double.E_U2]
        else:
            cmd[C_U2] = -u
    else:
        u = tank_law(k, st, t, x, v, p, T, Fh, Fe, u)
        cmd[C_U] = u
        cmd[C_U2] = -u
    inner.applied(ki, si, cmd)


def storage(k, st, m) -> float:
    """The tank level J plus the inner law's storage."""
    t, x, v, p, T = m[M_T], m[M_X], m[M_V], m[M_P], m[M_TEMP]
    if k[K_DOUBLE] != 0.0:
        level = double_level(k, st, t, x, v, p, T, m[M_P2])
    else:
        level = tank_storage(k, st, t, x, v, p, T, m[M_FH], m[M_FE])
    return level + inner.storage(k[N_K:], st[N_S:], m)


def reference(k, st) -> float:
    """The inner law's force reference N."""
    return inner.reference(k[N_K:], st[N_S:])


def applied(k, st, cmd) -> None:
    """An outer wrapper's applied command, passed on to the inner law."""
    inner.applied(k[N_K:], st[N_S:], cmd)


def set_offset(k, force) -> None:
    """The force N an outer wrapper adds, passed on to the inner law at each sample."""
    k[K_OFFSET] = force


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

    law = sys.modules[__name__]

    def __init__(self, config: EnergyTankConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        k = books.plant_numbers(N_K, plant, self.rho, self.virtual_mass)
        k[books.K_RESERVE], k[books.K_SAFETY] = config.reserve, config.safety
        k[K_BOOKS] = 0.0 if config.books == "exergy" else 1.0
        k[K_INITIAL] = config.initial
        # the joint exergy, docs/physics.md §10
        k[K_DOUBLE] = 1.0 if plant.double and config.books == "exergy" else 0.0
        if plant.double:
            k[K2:K2 + passive_double.N_D] = passive_double.double_numbers(plant, 0.0)
        self.law_numbers = k
        """What the tank reads (``K_*``)."""
        self.law_state = np.zeros(N_S)
        """The tank's state (``S_*``, the tank's ``T_*``, the double-acting ``E_*``)."""
        self._rod = math.nan
        self.reset()

    @property
    def _double(self) -> bool:
        return self.law_numbers[K_DOUBLE] != 0.0

    def reset(self) -> None:
        super().reset()
        tank_reset(self.law_numbers, self.law_state)
        if self._double:
            passive_double.double_reset(self.law_state[ST2:])
        self._rod = math.nan

    def flat_law(self) -> protocol.FlatLaw | None:
        """The tank around the inner controller's flat law (None where it has none)."""
        found = protocol.find(self.inner)
        return None if found is None else protocol.FlatLaw.wrapping(self, self.law, found)

    def sample(self, m: Measurement) -> float:
        u = self.run_inner(m)
        k, st = self.law_numbers, self.law_state
        if self._double:  # the joint-exergy tank gates both ports
            u = float(double_gate(k, st, m.t, m.x, m.v, m.p, self.temperature(m), m.p2, m.Fh,
                                  m.Fe, u, self.inner.rod_command(u)))
            self._rod = float(st[ST2 + passive_double.E_U2])
            self.inner.applied(u)
            return u
        u = float(tank_law(k, st, m.t, m.x, m.v, m.p, m.T, m.Fh, m.Fe, u))
        self.inner.applied(u)
        return u

    def storage(self, m: Measurement) -> float:
        """Tank level J (``G - Mv v^2/2`` for exergy books, extrapolated between samples)
        plus the inner controller's storage; the joint-exergy tank's on the double-acting
        actuator."""
        k, st = self.law_numbers, self.law_state
        if self._double:
            level = float(double_level(k, st, m.t, m.x, m.v, m.p, self.temperature(m), m.p2))
        else:
            level = float(tank_storage(k, st, m.t, m.x, m.v, m.p, m.T, m.Fh, m.Fe))
        return level + self.inner.storage(m)

    def rod_command(self, u: float) -> float:
        """The rod side's gated command on dual_three_way; ``-u`` otherwise."""
        if self._double and self.plant.valve_config == 2:
            return self._rod
        return -u

    def diagnostics(self) -> dict[str, float]:
        d = books.tank_diagnostics(self.law_state, self.config.books == "exergy")
        d.update(super().diagnostics())
        return d
