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

The wrapper's own part is two flat functions around the inner controller's sample,
:func:`observer_before` (the observer and the damper's offset) and :func:`observer_after`
(the first sample's ``c2_est`` and the vent), and :func:`after_double` on the
double-acting actuator; its numbers are the plant numbers of
:mod:`amplifier.controllers.books` followed by ``K_MAX_DAMPING``, ``K_THRESHOLD``,
``K_TRACKS``, ``K_DOUBLE``, ``K_OFFSET`` and the double-acting numbers (``K2``: the ``D_*``
of :mod:`amplifier.controllers.passive_double`; ``N_K``), its state the supply integral
followed by ``S_*`` (``N_S``). As a law module (:mod:`amplifier.controllers.protocol`) it
runs the inner law through the module global ``inner``, whose numbers and state follow the
wrapper's (``k[N_K:]``, ``st[N_S:]``): :func:`sample`.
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

# numbers: books.N_PLANT plant numbers (K_RHO, K_MV the inner controller's), then the
# largest damping N s/m, the threshold J, 1 if the inner controller tracks a force, 1 on a
# double-acting actuator, the force offset N an outer wrapper sets, the double-acting numbers
K_MAX_DAMPING, K_THRESHOLD, K_TRACKS, K_DOUBLE, K_OFFSET = range(books.N_PLANT,
                                                                books.N_PLANT + 5)
K2 = books.N_PLANT + 5
N_K = K2 + passive_double.N_D
# state: the supply integral (books.SI_*), then c2_est J, the observed energy J (last,
# lowest), the damping energy commanded J, the damping alpha N s/m set at the last sample,
# its time s, samples, samples active, samples vented, 1 if this sample vents
(S_C2, S_OBSERVED, S_OBSERVED_MIN, S_PC_ENERGY, S_ALPHA, S_T_PREV, S_N, S_N_ACTIVE, S_N_VENT,
 S_VENT) = range(books.N_SUPPLY, books.N_SUPPLY + 10)
N_S = books.N_SUPPLY + 10

inner = protocol
"""The inner law module (:mod:`amplifier.controllers.protocol`): each compiled
composition binds its own."""


def observer_reset(k, st) -> None:
    """Forget the wrapper's own state (the first :data:`N_S` entries of ``st``)."""
    books.supply_reset(st, 0)
    for i in range(books.N_SUPPLY, N_S):
        st[i] = 0.0
    st[S_C2] = math.nan
    st[S_OBSERVED] = math.nan
    st[S_OBSERVED_MIN] = math.inf
    st[S_T_PREV] = math.nan


def observer_before(k, st, t, x, v, p, T, Fh, Fe) -> float:
    """The observer at the sample ``(t s, x m, v m/s, p Pa, T K, Fh N, Fe N)``, before the
    inner controller runs: books the supply rate and the damping energy, and returns the
    offset N the passivity controller adds to the inner force reference (``-alpha v``; for
    an inner controller that tracks no force it marks the sample to vent instead)."""
    st[S_N] += 1.0
    books.supply_add(st, 0, t, ((k[books.K_RHO] + 1.0) * Fh + Fe) * v)
    dt = t - st[S_T_PREV] if math.isfinite(st[S_T_PREV]) else books.hold_period(k)
    st[S_T_PREV] = t
    st[S_PC_ENERGY] += st[S_ALPHA] * v * v * dt  # the damper set at the last sample
    vent = False
    offset = 0.0
    st[S_ALPHA] = 0.0
    if math.isfinite(st[S_C2]):
        observed = st[S_C2] + st[books.SI_VALUE]
        st[S_OBSERVED] = observed
        st[S_OBSERVED_MIN] = min(st[S_OBSERVED_MIN], observed)
        deficit = k[K_THRESHOLD] - observed
        if deficit > 0.0:
            st[S_N_ACTIVE] += 1.0
            if k[K_TRACKS] != 0.0:
                h = books.hold_period(k)
                v2 = v * v
                alpha = k[K_MAX_DAMPING] if v2 * h <= 0.0 else deficit / (v2 * h)
                st[S_ALPHA] = min(alpha, k[K_MAX_DAMPING])
                offset = -st[S_ALPHA] * v
            else:
                vent = True
    st[S_VENT] = 1.0 if vent else 0.0
    return offset


def observer_after(k, st, t, x, v, p, T, Fh, Fe, u, inner_storage) -> float:
    """The command after the inner controller's ``u``: at the first sample ``c2_est`` from
    the measured state and the inner controller's storage ``inner_storage`` J (read only
    while ``st[S_C2]`` is nan), then the vent the observer asked for (``u = -1`` while the
    chamber is above atmospheric pressure)."""
    if not math.isfinite(st[S_C2]):
        T = T if math.isfinite(T) else k[books.K_T0]
        ML = k[books.K_MP] + k[books.K_MV]
        st[S_C2] = 0.5 * ML * v * v + books.exergy_at(k, x, p, T) + inner_storage
        observed = st[S_C2] + st[books.SI_VALUE]
        st[S_OBSERVED] = observed
        st[S_OBSERVED_MIN] = min(st[S_OBSERVED_MIN], observed)
    if st[S_VENT] != 0.0 and p > k[books.K_PATM]:
        st[S_N_VENT] += 1.0
        u = -1.0
    return u


def after_double(k, st, t, x, v, p, T, p2, u, inner_storage) -> float:
    """:func:`observer_after` on the double-acting actuator (docs/physics.md §10): ``c2_est =
    ML v^2/2 + W_ex2 + storage`` (the rod side at ambient temperature, as it starts unless
    configured otherwise), and the PC's vent for an inner controller that tracks no force
    is the valve shut (``u = 0``): a 5/3 valve cannot vent both chambers, and its ``u = -1``
    fills the rod side. ``T`` nan: ambient assumed."""
    if not math.isfinite(st[S_C2]):
        T1 = T if math.isfinite(T) else k[books.K_T0]
        k2 = k[K2:K2 + passive_double.N_D]
        ML = k[books.K_MP] + k[books.K_MV]
        st[S_C2] = (passive_double.books2(k, k2, x, v, p, T1, p2, k[books.K_T0])
                    + 0.5 * (ML - k[books.K_MP]) * v * v + inner_storage)
        st[S_OBSERVED] = st[S_C2] + st[books.SI_VALUE]
        st[S_OBSERVED_MIN] = min(st[S_OBSERVED_MIN], st[S_OBSERVED])
    if st[S_VENT] != 0.0:
        st[S_N_VENT] += 1.0
        u = 0.0
    return u


# ------------------------------------------------------------------ the law protocol


def sample(k, st, m, cmd) -> None:
    """The control sample (:mod:`amplifier.controllers.protocol`): the observer, the inner
    law with the damper's offset, the vent; the inner law is told what was applied."""
    ki, si = k[N_K:], st[N_S:]
    t, x, v, p, T, Fh, Fe = m[M_T], m[M_X], m[M_V], m[M_P], m[M_TEMP], m[M_FH], m[M_FE]
    offset = observer_before(k, st, t, x, v, p, T, Fh, Fe)
    inner.set_offset(ki, k[K_OFFSET] + offset)
    protocol.preset(cmd)
    inner.sample(ki, si, m, cmd)
    u = protocol.clip(cmd[C_U])
    u2 = -u if not math.isfinite(cmd[C_U2]) else cmd[C_U2]
    inner_storage = 0.0
    if not math.isfinite(st[S_C2]):
        inner_storage = inner.storage(ki, si, m)
    if k[K_DOUBLE] != 0.0:
        u = after_double(k, st, t, x, v, p, T, m[M_P2], u, inner_storage)
        cmd[C_U] = u
        if k[K2 + passive_double.D_CONFIG] == 2.0:
            cmd[C_U2] = 0.0 if st[S_VENT] != 0.0 else u2
        else:
            cmd[C_U2] = -u
    else:
        u = observer_after(k, st, t, x, v, p, T, Fh, Fe, u, inner_storage)
        cmd[C_U] = u
        cmd[C_U2] = -u
    inner.applied(ki, si, cmd)


def storage(k, st, m) -> float:
    """The inner law's storage J (the observer keeps no energy of its own)."""
    return inner.storage(k[N_K:], st[N_S:], m)


def reference(k, st) -> float:
    """The inner law's force reference N."""
    return inner.reference(k[N_K:], st[N_S:])


def applied(k, st, cmd) -> None:
    """An outer wrapper's applied command, passed on to the inner law."""
    inner.applied(k[N_K:], st[N_S:], cmd)


def set_offset(k, force) -> None:
    """The force N an outer wrapper adds, passed on to the inner law at each sample."""
    k[K_OFFSET] = force


class PassivityObserverConfig(WrapperConfig):
    """Keys of the ``passivity_observer`` wrapper."""

    type: Literal["passivity_observer"]
    max_damping: float = unit("N s/m", "largest damping alpha the passivity controller applies",
                              default=5000.0, gt=0.0, allow_inf_nan=False)
    threshold: float = unit("J", "the PC acts when the observed energy falls below this",
                            default=0.0, ge=0.0, allow_inf_nan=False)


class PassivityObserver(Wrapper):
    """Hannaford & Ryu's passivity observer/controller around another controller: a thin
    wrapper around :func:`observer_before` and :func:`observer_after`."""

    name = "passivity_observer"
    description = ("wraps a controller with the time-domain passivity observer/controller "
                   "(Hannaford & Ryu 2002): variable damping on the observed energy")
    Config = PassivityObserverConfig

    law = sys.modules[__name__]

    def __init__(self, config: PassivityObserverConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        k = books.plant_numbers(N_K, plant, self.rho, self.virtual_mass)
        k[K_MAX_DAMPING], k[K_THRESHOLD] = config.max_damping, config.threshold
        k[K_TRACKS] = 1.0 if self.inner.tracks_force else 0.0
        k[K_DOUBLE] = float(plant.double)
        if plant.double:
            k[K2:K2 + passive_double.N_D] = passive_double.double_numbers(plant, 0.0)
        self.law_numbers = k
        """What the observer reads (``K_*``)."""
        self.law_state = np.zeros(N_S)
        """The observer's state (``S_*``, the supply integral's ``SI_*``)."""
        self.reset()

    def reset(self) -> None:
        super().reset()
        observer_reset(self.law_numbers, self.law_state)

    def flat_law(self) -> protocol.FlatLaw | None:
        """The observer around the inner controller's flat law (None where it has none)."""
        found = protocol.find(self.inner)
        return None if found is None else protocol.FlatLaw.wrapping(self, self.law, found)

    @property
    def c2_estimate(self) -> float:
        """``c2_est`` J: the monitor's ``c2`` estimated at the first sample (nan before)."""
        return float(self.law_state[S_C2])

    def sample(self, m: Measurement) -> float:
        k, st = self.law_numbers, self.law_state
        offset = observer_before(k, st, m.t, m.x, m.v, m.p, m.T, m.Fh, m.Fe)
        u = self.run_inner(m, offset)
        inner_storage = 0.0 if math.isfinite(st[S_C2]) else self.inner.storage(m)
        if self.plant.double:  # docs/physics.md §10: the joint exergy, both chambers
            u = float(after_double(k, st, m.t, m.x, m.v, m.p, m.T, m.p2, u, inner_storage))
            self._shut = st[S_VENT] != 0.0
        else:
            u = float(observer_after(k, st, m.t, m.x, m.v, m.p, m.T, m.Fh, m.Fe, u,
                                     inner_storage))
        self.inner.applied(u)
        return u

    def rod_command(self, u: float) -> float:
        """The inner controller's rod-side command on dual_three_way (0 while the PC shuts
        the valve); ``-u`` otherwise."""
        if self.plant.double and self.plant.valve_config == 2:
            return 0.0 if getattr(self, "_shut", False) else self.inner.rod_command(u)
        return -u

    def diagnostics(self) -> dict[str, float]:
        st = self.law_state
        n = max(st[S_N], 1.0)
        d = {"pc_energy": float(st[S_PC_ENERGY]), "pc_active_fraction": float(st[S_N_ACTIVE] / n),
             "pc_vent_fraction": float(st[S_N_VENT] / n),
             "observed_energy_min": float(st[S_OBSERVED_MIN]),
             "observed_energy_final": float(st[S_OBSERVED]), "c2_estimate": float(st[S_C2])}
        d.update(super().diagnostics())
        return d
