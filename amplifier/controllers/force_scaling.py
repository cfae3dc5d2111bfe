"""``force_scaling``: the amplification law realised by a flow-inversion pressure servo.

The desired actuator force (docs/physics.md §6) makes the closed loop behave like
``ML dv/dt = (rho+1) Fh + Fe`` with ``ML = Mp + Mv``:

    Fa* = (Mp/ML) ((rho+1) Fh + Fe) - Fh - Fe

It is realised through the chamber pressure ``P* = (Fa* + Patm Ap)/A1``, limited to what
the valve can reach (``[Patm, Ps]``), by inverting the adiabatic pressure equation of the
chamber (docs/physics.md §6, §4)

    dP/dt = gamma R (Tin mdot_in - T mdot_out)/V - gamma P A1 v/V

for the flow that gives ``dP/dt = dP*/dt - lambda (P - P*)``, and the valve model for the
opening that passes that flow. ``dP*/dt`` is the backward difference of ``P*`` between
samples (a real controller has no exact force derivatives). This is the non-passive
reference of the project: nothing in it accounts for the energy of the force error.

The law is a law module (:mod:`amplifier.controllers.protocol`): :func:`sample` over the
numbers it reads (``K_*``), its state (``S_*``), the measurement and the command arrays,
on the single chamber :func:`force_scaling_law`, on the double-acting actuator
:func:`five_three_law` (one 5/3 spool) or :func:`dual_law` (two 3-way valves,
docs/physics.md §10). :class:`ForceScaling` calls it and :mod:`amplifier.compiled` compiles
it unchanged, so the compiled loop runs the very same code.
"""

from __future__ import annotations

import math
import sys
from typing import Literal

import numpy as np

from amplifier.physics import valve
from amplifier.schema import Strict, unit
from amplifier.controllers import base, protocol, signals
from amplifier.controllers.base import Controller, Measurement, PlantInfo
from amplifier.controllers.signals import C_U, C_U2, M_FE, M_FH, M_P, M_P2, M_T, M_TEMP, M_V, M_X

# what the law reads (K_*: the common numbers of amplifier.controllers.base, then its own) and its state
K_MP, K_MV, K_RHO, K_PATM, K_AP, K_A1, K_PS = (base.K_MP, base.K_MV, base.K_RHO, base.K_PATM,
                                               base.K_AP, base.K_A1, base.K_PS)
(K_TS, K_L0, K_GAMMA, K_R, K_T0, K_VALVE, K_C1, K_C2, K_PCR, K_PSI, K_GAIN, K_FF,
 K_OFFSET, K_CONFIG, K_A2, K_L2, K_STROKE) = range(base.N_COMMON, base.N_COMMON + 17)
"""... then the actuator (docs/physics.md §10): -1 single chamber, else the valve
configuration (1 five_three, 2 dual_three_way); the rod-side annulus m^2, its dead length
m, the stroke m."""
N_K = base.N_COMMON + 17
S_P_REF, S_T_PREV, S_REF, S_SUM, S_P1, S_P2, S_T_DUAL = range(7)
"""The last P* Pa (Fa* N on the double-acting actuator) and its time s, the force reference
N; on dual_three_way the pressure-sum target Pa, the last p1*, p2* Pa and their time s."""
N_S = 7
SINGLE = -1.0
"""``k[K_CONFIG]`` of a single chamber."""


def pressure_reference(k, force):
    """Chamber pressure Pa that gives actuator force ``force`` N, within ``[Patm, Ps]`` (§5)."""
    p = (force + k[K_PATM] * k[K_AP]) / k[K_A1]
    return min(max(p, k[K_PATM]), k[K_PS])


def flow_for_pressure_rate(k, x, v, p, T, dp_dt):
    """Net inflow kg/s that gives ``dP/dt = dp_dt`` Pa/s on the adiabatic chamber (§4) at
    ``x`` m, ``v`` m/s, ``p`` Pa, ``T`` K."""
    V = k[K_A1] * (k[K_L0] + x)
    need = dp_dt * V + k[K_GAMMA] * p * k[K_A1] * v  # = gamma R T_f mdot
    T_f = k[K_TS] if need > 0.0 else T
    return need / (k[K_GAMMA] * k[K_R] * T_f)


def valve_command(k, p, T, mdot):
    """Valve opening in ``[-1, 1]`` that passes ``mdot`` kg/s at ``p`` Pa, ``T`` K (§3)."""
    return valve.opening_for_flow(mdot, p, T, k[K_PS], k[K_TS], k[K_PATM], k[K_T0],
                                  int(k[K_VALVE]), k[K_C1], k[K_C2], k[K_GAMMA], k[K_R],
                                  k[K_PCR], k[K_PSI])


def force_scaling_law(k, st, t, x, v, p, T, Fh, Fe):
    """The valve command at the sample ``(t s, x m, v m/s, p Pa, T K, Fh N, Fe N)``; updates
    the state ``st`` (``S_*``: the last ``P*`` Pa and its time s, the force reference N) in
    place. ``T`` nan means no temperature sensor: ambient is assumed
    (:meth:`Controller.temperature`)."""
    T_m = T if math.isfinite(T) else k[K_T0]
    force = base.amplified_force(k[K_MP], k[K_MV], k[K_RHO], Fh, Fe) + k[K_OFFSET]  # Fa*, §6
    st[S_REF] = force
    p_ref = pressure_reference(k, force)
    dp_ref = 0.0
    if k[K_FF] != 0.0 and math.isfinite(st[S_P_REF]) and t > st[S_T_PREV]:
        dp_ref = (p_ref - st[S_P_REF]) / (t - st[S_T_PREV])
    st[S_P_REF] = p_ref
    st[S_T_PREV] = t
    dp_dt = dp_ref - k[K_GAIN] * (p - p_ref)
    return valve_command(k, p, T_m, flow_for_pressure_rate(k, x, v, p, T_m, dp_dt))


def port_pressure_rate(p, T, V, opening, ps, Ts, patm, T0, model, c1, c2, gamma, R, pcr, psi):
    """``dP/dt`` Pa/s of an adiabatic chamber at ``p`` Pa, ``T`` K, volume ``V`` m^3 from the
    flow of one 3-way port at ``opening`` in ``[-1, 1]`` (§3, §4; the volume change apart):
    ``gamma R T_f q / V`` with ``T_f`` the entering air's temperature on inflow, ``T`` on
    outflow."""
    mi, mo, T_in = valve.three_way(opening, p, T, ps, Ts, patm, T0, model, c1, c2, gamma, R,
                                   pcr, psi)
    return gamma * R * (T_in * mi - T * mo) / V


def five_three_command(k, rate, x, v, p1, T1, p2, T2):
    """The one command ``u`` in ``[-1, 1]`` of a 5/3 valve (docs/physics.md §10) whose flows
    change the actuator force at ``rate`` N/s, or as near as the valve allows.

    The flow inversion of both chambers at once: with each chamber adiabatic (§4),
    ``dFa/dt = A1 dP1/dt - A2 dP2/dt`` is, for either sign of ``u``, affine in ``|u|``
    (the flow of a port is proportional to its opening, §3): ``c0 + |u| g(sign u)`` with
    ``c0 = -gamma v (P1 A1^2/V1 + P2 A2^2/V2)`` from the motion and ``g`` from both ports
    fully open (``u = +1`` fills the cap side and vents the rod side). Pressures Pa,
    temperatures K, ``x`` m, ``v`` m/s.
    """
    A1, A2, g, R = k[K_A1], k[K_A2], k[K_GAMMA], k[K_R]
    V1 = A1 * (k[K_L0] + x)
    V2 = A2 * (k[K_L2] + k[K_STROKE] - x)
    c0 = -g * v * (p1 * A1 * A1 / V1 + p2 * A2 * A2 / V2)
    need = rate - c0
    side = 1.0 if need > 0.0 else -1.0
    model = int(k[K_VALVE])
    gain = (A1 * port_pressure_rate(p1, T1, V1, side, k[K_PS], k[K_TS], k[K_PATM], k[K_T0],
                                    model, k[K_C1], k[K_C2], g, R, k[K_PCR], k[K_PSI])
            - A2 * port_pressure_rate(p2, T2, V2, -side, k[K_PS], k[K_TS], k[K_PATM],
                                      k[K_T0], model, k[K_C1], k[K_C2], g, R, k[K_PCR],
                                      k[K_PSI]))
    if need == 0.0 or gain * side <= 0.0:  # nothing to do, or the valve cannot push that way
        return 0.0
    return side * min(need / gain, 1.0)


def measured_temperature(k, T):
    """The cap side's temperature K: measured, or ambient where it is not (``nan``)."""
    return T if math.isfinite(T) else k[K_T0]


def double_reference(k, Fh, Fe):
    """``Fa*`` N plus the offset, clipped to the double-acting range
    (:func:`amplifier.controllers.base.force_range_double`, docs/physics.md §6, §10)."""
    lo, hi = base.force_range_double(k[K_PATM], k[K_A1], k[K_A2], k[K_PS])
    force = base.amplified_force(k[K_MP], k[K_MV], k[K_RHO], Fh, Fe) + k[K_OFFSET]
    return min(max(force, lo), hi)


def five_three_law(k, st, m):
    """The double-acting law on one 5/3 spool (docs/physics.md §10, docs/controllers.md):
    ``Fa*`` (:func:`double_reference`) tracked as a force, not a pressure: ``dFa/dt =
    dFa*/dt - lambda (Fa - Fa*)`` with ``Fa = p A1 - p2 A2 - Patm Ar``, realised through
    both chambers' flows by :func:`five_three_command`; the rod side's temperature is not
    measured: ambient is assumed there. Returns ``u``."""
    t = m[M_T]
    ref = double_reference(k, m[M_FH], m[M_FE])
    rate = 0.0
    if k[K_FF] != 0.0 and math.isfinite(st[S_P_REF]) and t > st[S_T_PREV]:
        rate = (ref - st[S_P_REF]) / (t - st[S_T_PREV])
    st[S_P_REF], st[S_T_PREV], st[S_REF] = ref, t, ref  # here S_P_REF holds Fa* N
    force = m[M_P] * k[K_A1] - k[K_PATM] * k[K_AP] - m[M_P2] * k[K_A2]  # §10, Ap = Ar
    rate -= k[K_GAIN] * (force - ref)
    return five_three_command(k, rate, m[M_X], m[M_V], m[M_P], measured_temperature(k, m[M_TEMP]),
                              m[M_P2], k[K_T0])


def dual_law(k, st, m, cmd) -> None:
    """Two 3-way valves (docs/physics.md §10, docs/controllers.md): a pressure reference per
    chamber from ``Fa*`` (:func:`double_reference`) with the second degree of freedom fixed
    by the pressure sum ``p1 + p2`` at the first sample (the actuator's stiffness,
    ``gamma (p1 A1^2/V1 + p2 A2^2/V2)``, stays near its starting value and no air is spent on
    raising both sides): ``p1* A1 - p2* A2 = Fa* + Patm Ar``, ``p1* + p2* = S``, each within
    ``[Patm, Ps]``; then each chamber's own flow-inversion servo of :func:`force_scaling_law`
    (the rod side's temperature assumed ambient). Writes ``u`` and ``u2``."""
    t, x, v, p, p2m = m[M_T], m[M_X], m[M_V], m[M_P], m[M_P2]
    ref = double_reference(k, m[M_FH], m[M_FE])
    st[S_REF] = ref
    A1, A2, patm, ps = k[K_A1], k[K_A2], k[K_PATM], k[K_PS]
    Ar = A1 - A2
    if not math.isfinite(st[S_SUM]):
        st[S_SUM] = p + p2m
    f = ref + patm * Ar
    p1 = (f + st[S_SUM] * A2) / (A1 + A2)
    p1 = min(max(p1, patm), ps)
    p2 = (p1 * A1 - f) / A2
    if not patm <= p2 <= ps:  # the rod side at its bound, the cap side takes the force
        p2 = min(max(p2, patm), ps)
        p1 = min(max((f + p2 * A2) / A1, patm), ps)
    dp1 = dp2 = 0.0
    if k[K_FF] != 0.0 and math.isfinite(st[S_T_DUAL]) and t > st[S_T_DUAL]:
        dp1, dp2 = (p1 - st[S_P1]) / (t - st[S_T_DUAL]), (p2 - st[S_P2]) / (t - st[S_T_DUAL])
    st[S_P1], st[S_P2], st[S_T_DUAL] = p1, p2, t
    lam = k[K_GAIN]
    T1 = measured_temperature(k, m[M_TEMP])
    cmd[C_U] = valve_command(k, p, T1, flow_for_pressure_rate(k, x, v, p, T1,
                                                              dp1 - lam * (p - p1)))
    # the rod side (§10): V2 = A2 (L2 + stroke - x), dV2/dt = -A2 v; T2 assumed ambient
    V2 = A2 * (k[K_L2] + k[K_STROKE] - x)
    gamma, R, T0 = k[K_GAMMA], k[K_R], k[K_T0]
    need = (dp2 - lam * (p2m - p2)) * V2 - gamma * p2m * A2 * v
    T_f = k[K_TS] if need > 0.0 else T0
    cmd[C_U2] = valve.opening_for_flow(need / (gamma * R * T_f), p2m, T0, ps, k[K_TS], patm, T0,
                                       int(k[K_VALVE]), k[K_C1], k[K_C2], gamma, R, k[K_PCR],
                                       k[K_PSI])


# ------------------------------------------------------------------ the law protocol


def sample(k, st, m, cmd) -> None:
    """The control sample (:mod:`amplifier.controllers.protocol`): the single chamber's
    :func:`force_scaling_law`, or on the double-acting actuator :func:`five_three_law` or
    :func:`dual_law`."""
    config = k[K_CONFIG]
    if config == SINGLE:
        cmd[C_U] = force_scaling_law(k, st, m[M_T], m[M_X], m[M_V], m[M_P], m[M_TEMP],
                                     m[M_FH], m[M_FE])
    elif config == 2.0:
        dual_law(k, st, m, cmd)
    else:
        cmd[C_U] = five_three_law(k, st, m)


def reference(k, st) -> float:
    """The force reference N of the last sample."""
    return st[S_REF]


def set_offset(k, force) -> None:
    """The force N a wrapper adds to ``Fa*``."""
    k[K_OFFSET] = force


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


class ForceScaling(protocol.FlatController, Controller):
    """Amplifies the human force by ``rho + 1`` with a flow-inversion pressure servo."""

    name = "force_scaling"
    description = "Fa* of docs/physics.md §6 through a flow-inversion pressure servo (not passive by design)"
    Config = ForceScalingConfig
    tracks_force = True
    law = sys.modules[__name__]

    def __init__(self, config: ForceScalingConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        self.rho = config.rho
        self.virtual_mass = config.virtual_mass
        self.law_numbers = base.law_numbers(N_K, plant, config.rho, config.virtual_mass)
        """What the law reads (``K_*``); the offset is refreshed at every sample."""
        k, pl = self.law_numbers, plant
        k[K_TS] = pl.Ts
        k[K_L0], k[K_GAMMA], k[K_R], k[K_T0] = pl.L0, pl.gamma, pl.R, pl.T0
        k[K_VALVE], k[K_C1], k[K_C2], k[K_PCR] = pl.valve_model, pl.valve_c1, pl.valve_c2, pl.pcr
        k[K_PSI] = valve.choked_flow_function(pl.gamma)
        k[K_GAIN], k[K_FF] = config.pressure_gain, 1.0 if config.feedforward else 0.0
        k[K_CONFIG] = float(pl.valve_config) if pl.double else SINGLE
        k[K_A2], k[K_L2], k[K_STROKE] = pl.A2, pl.L2, pl.stroke
        self.law_state = np.zeros(N_S)
        """The state of the law (``S_*``)."""
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.law_state[:] = math.nan
        self._command()[:] = math.nan

    def flat_law(self) -> protocol.FlatLaw:
        """This module's law over :attr:`law_numbers` and :attr:`law_state`."""
        return protocol.FlatLaw.of(self, self.law)

    def desired_force(self, m: Measurement) -> float:
        """``Fa*`` N for the measured human and environment forces (docs/physics.md §6)."""
        return self.amplified_force(m) + self.force_offset

    def pressure_reference(self, force: float) -> float:
        """Chamber pressure Pa that gives actuator force ``force`` N, within ``[Patm, Ps]``."""
        return pressure_reference(self.law_numbers, force)

    def flow_for_pressure_rate(self, m: Measurement, dp_dt: float) -> float:
        """Net inflow kg/s that gives ``dP/dt = dp_dt`` Pa/s on the adiabatic chamber (§4)."""
        return flow_for_pressure_rate(self.law_numbers, m.x, m.v, m.p, self.temperature(m),
                                      dp_dt)

    def valve_command(self, m: Measurement, mdot: float) -> float:
        """Valve opening in ``[-1, 1]`` that passes ``mdot`` kg/s at the measured state."""
        return valve_command(self.law_numbers, m.p, self.temperature(m), mdot)

    def sample(self, m: Measurement) -> float:
        self.law_numbers[K_OFFSET] = self.force_offset
        u = self.run_law(m)
        self.force_reference = float(self.law_state[S_REF])
        return u
