"""``pi_force``: a PI loop on the measured actuator force error, with anti-windup.

What a practitioner tries first: no chamber model, no valve model, no energy books. The
desired force is the amplification law of docs/physics.md §6,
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

The law is a law module (:mod:`amplifier.controllers.protocol`): :func:`sample` over the
numbers it reads (``K_*``), its state (``S_*``), the measurement and the command arrays
(:func:`pi_law` on the single chamber; on the double-acting actuator the same PI step on
the force of both chambers, docs/physics.md §10). :class:`PIForce` calls it and
:mod:`amplifier.compiled` compiles it unchanged, so the compiled loop runs the very same
code.
"""

from __future__ import annotations

import math
import sys
from typing import Literal

import numpy as np

from amplifier.physics import mechanics
from amplifier.schema import Strict, unit
from amplifier.controllers import base, protocol
from amplifier.controllers.base import Controller, Measurement, PlantInfo
from amplifier.controllers.signals import C_U, M_FE, M_FH, M_P, M_P2, M_T, M_TEMP, M_V, M_X

# what pi_law reads (K_*: the common numbers of amplifier.controllers.base, then its own) and its state
K_MP, K_MV, K_RHO, K_PATM, K_AP, K_A1, K_PS = (base.K_MP, base.K_MV, base.K_RHO, base.K_PATM,
                                               base.K_AP, base.K_A1, base.K_PS)
K_KP, K_KI, K_OFFSET, K_DOUBLE, K_A2 = range(base.N_COMMON, base.N_COMMON + 5)
"""... kp 1/N, ki 1/(N s), the wrapper's force offset N, 1 on a double-acting actuator,
the rod-side annulus m^2 (docs/physics.md §10)."""
N_K = base.N_COMMON + 5
(S_INTEGRAL, S_T_PREV, S_ERR_PREV, S_N, S_N_SAT, S_N_HOLD, S_U, S_REF,
 S_N_OVERRIDE) = range(9)
N_S = 9


def pi_law(k, st, t, x, v, p, T, Fh, Fe):
    """The valve command of the PI loop at the sample ``(t s, x m, v m/s, p Pa, T K, Fh N,
    Fe N)``; updates the state ``st`` (``S_*``) in place. ``k`` (``K_*``): Mp kg, Mv kg,
    rho, Patm Pa, Ap m^2, A1 m^2, Ps Pa, kp 1/N, ki 1/(N s), the wrapper's force offset N.

    The force reference is ``Fa*`` of docs/physics.md §6 plus the offset, clipped to
    ``[Patm (A1 - Ap), Ps A1 - Patm Ap]`` (:meth:`Controller.amplified_force`,
    :meth:`Controller.force_range`); the error is against ``Fa = p A1 - Patm Ap`` (§5).
    """
    amplified = base.amplified_force(k[K_MP], k[K_MV], k[K_RHO], Fh, Fe)
    lo, hi = base.force_range(k[K_PATM], k[K_A1], k[K_AP], k[K_PS])
    ref = min(max(amplified + k[K_OFFSET], lo), hi)
    st[S_REF] = ref
    err = ref - mechanics.actuator_force(p, k[K_A1], k[K_PATM], k[K_AP])
    return pi_update(k, st, t, err)


def pi_update(k, st, t, err):
    """The PI step of :func:`pi_law` on the force error ``err`` N at ``t`` s: the integral
    with conditional anti-windup, the saturated command (returned), the counters."""
    kp, ki = k[K_KP], k[K_KI]
    if math.isfinite(st[S_T_PREV]) and t > st[S_T_PREV]:
        dt = t - st[S_T_PREV]
        trial = st[S_INTEGRAL] + 0.5 * (err + st[S_ERR_PREV]) * dt
        u_trial = kp * err + ki * trial
        winding = (u_trial > 1.0 and err > 0.0) or (u_trial < -1.0 and err < 0.0)
        if winding:
            st[S_N_HOLD] += 1.0
        else:
            st[S_INTEGRAL] = trial
        if ki > 0.0:
            lim = 1.0 / ki
            st[S_INTEGRAL] = min(max(st[S_INTEGRAL], -lim), lim)
    st[S_T_PREV] = t
    st[S_ERR_PREV] = err
    u = kp * err + ki * st[S_INTEGRAL]
    u = min(max(u, -1.0), 1.0)
    st[S_N] += 1.0
    if abs(u) >= 1.0:
        st[S_N_SAT] += 1.0
    st[S_U] = u
    return u


def pi_applied(k, st, u) -> None:
    """Back-calculation against windup when a wrapper overrode the command with ``u``:
    where the applied command is smaller than asked in the direction of the error, the
    integral is set so that the PI law gives the applied command (``st`` in place)."""
    kp, ki = k[K_KP], k[K_KI]
    asked, err = st[S_U], st[S_ERR_PREV]
    if ki <= 0.0 or u == asked:
        return
    if (u < asked and err > 0.0) or (u > asked and err < 0.0):
        st[S_N_OVERRIDE] += 1.0
        lim = 1.0 / ki
        st[S_INTEGRAL] = min(max((u - kp * err) / ki, -lim), lim)


def double_pi_law(k, st, t, p, p2, Fh, Fe):
    """:func:`pi_law` on the double-acting actuator (docs/physics.md §10): the reference
    clipped to :func:`amplifier.controllers.base.force_range_double`, the error against
    ``Fa = p A1 - Patm Ar - p2 A2`` (``Ap`` holds ``Ar``)."""
    lo, hi = base.force_range_double(k[K_PATM], k[K_A1], k[K_A2], k[K_PS])
    ref = min(max(base.amplified_force(k[K_MP], k[K_MV], k[K_RHO], Fh, Fe) + k[K_OFFSET], lo),
              hi)
    st[S_REF] = ref
    return pi_update(k, st, t, ref - (p * k[K_A1] - k[K_PATM] * k[K_AP] - p2 * k[K_A2]))


# ------------------------------------------------------------------ the law protocol


def sample(k, st, m, cmd) -> None:
    """The control sample (:mod:`amplifier.controllers.protocol`)."""
    if k[K_DOUBLE] != 0.0:
        cmd[C_U] = double_pi_law(k, st, m[M_T], m[M_P], m[M_P2], m[M_FH], m[M_FE])
    else:
        cmd[C_U] = pi_law(k, st, m[M_T], m[M_X], m[M_V], m[M_P], m[M_TEMP], m[M_FH], m[M_FE])


def applied(k, st, cmd) -> None:
    """The command a wrapper applied: :func:`pi_applied`."""
    pi_applied(k, st, cmd[C_U])


def reference(k, st) -> float:
    """The force reference N of the last sample."""
    return st[S_REF]


def set_offset(k, force) -> None:
    """The force N a wrapper adds to the reference."""
    k[K_OFFSET] = force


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


class PIForce(protocol.FlatController, Controller):
    """PI control of the actuator force measured from the chamber pressure."""

    name = "pi_force"
    description = "PI loop on the measured actuator force error with anti-windup (no model)"
    Config = PIForceConfig
    tracks_force = True
    law = sys.modules[__name__]

    def __init__(self, config: PIForceConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        self.rho = config.rho
        self.virtual_mass = config.virtual_mass
        self.law_numbers = base.law_numbers(N_K, plant, config.rho, config.virtual_mass)
        """What :func:`pi_law` reads (``K_*``); the offset is refreshed at every sample."""
        self.law_numbers[K_KP], self.law_numbers[K_KI] = config.kp, config.ki
        self.law_numbers[K_DOUBLE], self.law_numbers[K_A2] = float(plant.double), plant.A2
        self.law_state = np.zeros(N_S)
        """The state of :func:`pi_law` (``S_*``)."""
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.law_state[:] = 0.0
        self.law_state[S_T_PREV] = math.nan

    def desired_force(self, m: Measurement) -> float:
        """``Fa*`` N plus any wrapper's offset, clipped to the reachable forces."""
        lo, hi = self.force_range()
        return min(max(self.amplified_force(m) + self.force_offset, lo), hi)

    def flat_law(self) -> protocol.FlatLaw:
        """This module's law over :attr:`law_numbers` and :attr:`law_state`."""
        return protocol.FlatLaw.of(self, self.law)

    def sample(self, m: Measurement) -> float:
        self.law_numbers[K_OFFSET] = self.force_offset
        u = self.run_law(m)
        self.force_reference = float(self.law_state[S_REF])
        return u

    def applied(self, u: float) -> None:
        """Back-calculation against windup when a wrapper overrode the command
        (:func:`pi_applied`)."""
        pi_applied(self.law_numbers, self.law_state, u)

    def diagnostics(self) -> dict[str, float]:
        st = self.law_state
        n = max(st[S_N], 1.0)
        return {"saturated_fraction": float(st[S_N_SAT] / n),
                "integrator_held_fraction": float(st[S_N_HOLD] / n),
                "overridden_fraction": float(st[S_N_OVERRIDE] / n),
                "integral_final": float(st[S_INTEGRAL] * self.config.ki)}
