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

The law is :func:`force_scaling_law`, a function over two flat arrays (the numbers it
reads, ``K_*``; its state, ``S_*``) that :class:`ForceScaling` calls and that
:mod:`amplifier.compiled` compiles unchanged, so the compiled loop runs the very same code.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from amplifier.physics import valve
from amplifier.schema import Strict, unit
from amplifier.controllers import base
from amplifier.controllers.base import Controller, Measurement, PlantInfo

# what the law reads (K_*: the common numbers of amplifier.controllers.base, then its own) and its state
K_MP, K_MV, K_RHO, K_PATM, K_AP, K_A1, K_PS = (base.K_MP, base.K_MV, base.K_RHO, base.K_PATM,
                                               base.K_AP, base.K_A1, base.K_PS)
(K_TS, K_L0, K_GAMMA, K_R, K_T0, K_VALVE, K_C1, K_C2, K_PCR, K_PSI, K_GAIN, K_FF,
 K_OFFSET) = range(base.N_COMMON, base.N_COMMON + 13)
N_K = base.N_COMMON + 13
S_P_REF, S_T_PREV, S_REF = range(3)
N_S = 3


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


def double_acting_command(pl, force, rate, x, v, p1, T1, p2, T2):
    """The one command ``u`` in ``[-1, 1]`` of a 5/3 valve (docs/physics.md §10) whose flows
    change the actuator force at ``rate`` N/s, or as near as the valve allows.

    The flow inversion of both chambers at once: with each chamber adiabatic (§4),
    ``dFa/dt = A1 dP1/dt - A2 dP2/dt`` is, for either sign of ``u``, affine in ``|u|``
    (the flow of a port is proportional to its opening, §3): ``c0 + |u| g(sign u)`` with
    ``c0 = -gamma v (P1 A1^2/V1 + P2 A2^2/V2)`` from the motion and ``g`` from both ports
    fully open (``u = +1`` fills the cap side and vents the rod side). ``pl`` is the
    :class:`~amplifier.controllers.base.PlantInfo`; ``force`` N is unused here but kept for callers'
    symmetry with the single-chamber law.
    """
    A1, A2, g, R = pl.A1, pl.A2, pl.gamma, pl.R
    V1 = A1 * (pl.L0 + x)
    V2 = A2 * (pl.L2 + pl.stroke - x)
    c0 = -g * v * (p1 * A1 * A1 / V1 + p2 * A2 * A2 / V2)
    args = (pl.ps, pl.Ts, pl.patm, pl.T0, pl.valve_model, pl.valve_c1, pl.valve_c2, g, R,
            pl.pcr, valve.choked_flow_function(g))
    need = rate - c0
    side = 1.0 if need > 0.0 else -1.0
    gain = (A1 * port_pressure_rate(p1, T1, V1, side, *args)
            - A2 * port_pressure_rate(p2, T2, V2, -side, *args))
    if need == 0.0 or gain * side <= 0.0:  # nothing to do, or the valve cannot push that way
        return 0.0
    return side * min(need / gain, 1.0)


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
    description = "Fa* of docs/physics.md §6 through a flow-inversion pressure servo (not passive by design)"
    Config = ForceScalingConfig
    tracks_force = True

    def __init__(self, config: ForceScalingConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        self.rho = config.rho
        self.virtual_mass = config.virtual_mass
        self.law_numbers = base.law_numbers(N_K, plant, config.rho, config.virtual_mass)
        """What :func:`force_scaling_law` reads (``K_*``); the offset is refreshed at every
        sample."""
        k, pl = self.law_numbers, plant
        k[K_TS] = pl.Ts
        k[K_L0], k[K_GAMMA], k[K_R], k[K_T0] = pl.L0, pl.gamma, pl.R, pl.T0
        k[K_VALVE], k[K_C1], k[K_C2], k[K_PCR] = pl.valve_model, pl.valve_c1, pl.valve_c2, pl.pcr
        k[K_PSI] = valve.choked_flow_function(pl.gamma)
        k[K_GAIN], k[K_FF] = config.pressure_gain, 1.0 if config.feedforward else 0.0
        self.law_state = np.zeros(N_S)
        """The state of :func:`force_scaling_law` (``S_*``)."""
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.law_state[:] = math.nan
        self._dual = [math.nan] * 5
        """dual_three_way (docs/physics.md §10): the p1 + p2 target Pa, the last p1*, p2*
        Pa and their time s, the rod side's command."""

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
        if self.plant.double:
            return self._sample_double(m)
        self.law_numbers[K_OFFSET] = self.force_offset
        u = force_scaling_law(self.law_numbers, self.law_state, m.t, m.x, m.v, m.p, m.T, m.Fh,
                              m.Fe)
        self.force_reference = float(self.law_state[S_REF])
        return float(u)

    def rod_command(self, u: float) -> float:
        """The rod side's own valve command on ``dual_three_way`` (its pressure servo,
        :meth:`_sample_dual`); ``-u`` otherwise."""
        if self.plant.double and self.plant.valve_config == 2 and math.isfinite(self._dual[4]):
            return self._dual[4]
        return -u

    def _sample_dual(self, m: Measurement, ref: float) -> float:
        """Two 3-way valves (docs/controllers.md): a pressure reference per chamber from
        ``Fa*`` with the second degree of freedom fixed by the pressure sum ``p1 + p2`` at
        the first sample (the actuator's stiffness, ``gamma (p1 A1^2/V1 + p2 A2^2/V2)``,
        stays near its starting value and no air is spent on raising both sides):
        ``p1* A1 - p2* A2 = Fa* + Patm Ar``, ``p1* + p2* = S``, each within ``[Patm, Ps]``;
        then each chamber's own flow-inversion servo of :func:`force_scaling_law`."""
        pl, k, d = self.plant, self.law_numbers, self._dual
        A1, A2, patm, ps = pl.A1, pl.A2, pl.patm, pl.ps
        Ar = A1 - A2
        if not math.isfinite(d[0]):
            d[0] = m.p + m.p2
        f = ref + patm * Ar
        p1 = (f + d[0] * A2) / (A1 + A2)
        p1 = min(max(p1, patm), ps)
        p2 = (p1 * A1 - f) / A2
        if not patm <= p2 <= ps:  # the rod side at its bound, the cap side takes the force
            p2 = min(max(p2, patm), ps)
            p1 = min(max((f + p2 * A2) / A1, patm), ps)
        dp1 = dp2 = 0.0
        if self.config.feedforward and math.isfinite(d[3]) and m.t > d[3]:
            dp1, dp2 = (p1 - d[1]) / (m.t - d[3]), (p2 - d[2]) / (m.t - d[3])
        d[1], d[2], d[3] = p1, p2, m.t
        lam = self.config.pressure_gain
        T1 = self.temperature(m)
        u1 = valve_command(k, m.p, T1, flow_for_pressure_rate(
            k, m.x, m.v, m.p, T1, dp1 - lam * (m.p - p1)))
        # the rod side (§10): V2 = A2 (L2 + stroke - x), dV2/dt = -A2 v; T2 assumed ambient
        V2 = A2 * (pl.L2 + pl.stroke - m.x)
        need = (dp2 - lam * (m.p2 - p2)) * V2 - pl.gamma * m.p2 * A2 * m.v
        T_f = pl.Ts if need > 0.0 else pl.T0
        d[4] = valve.opening_for_flow(need / (pl.gamma * pl.R * T_f), m.p2, pl.T0, ps, pl.Ts,
                                      patm, pl.T0, pl.valve_model, pl.valve_c1, pl.valve_c2,
                                      pl.gamma, pl.R, pl.pcr, k[K_PSI])
        return float(u1)

    def _sample_double(self, m: Measurement) -> float:
        """The double-acting law (docs/physics.md §10, docs/controllers.md): ``Fa*`` clipped
        to :func:`amplifier.controllers.base.force_range_double` is tracked as a force, not a
        pressure: ``dFa/dt = dFa*/dt - lambda (Fa - Fa*)``, realised through both chambers'
        flows by :func:`double_acting_command` (one 5/3 command); on ``dual_three_way``
        valves a pressure servo per chamber, :meth:`_sample_dual`.
        The rod side's temperature is not measured: ambient is assumed there."""
        st = self.law_state
        lo, hi = self.force_range()
        ref = min(max(self.desired_force(m), lo), hi)
        self.force_reference = ref
        if self.plant.valve_config == 2:
            st[S_REF] = ref
            return self._sample_dual(m, ref)
        rate = 0.0
        if self.config.feedforward and math.isfinite(st[S_P_REF]) and m.t > st[S_T_PREV]:
            rate = (ref - st[S_P_REF]) / (m.t - st[S_T_PREV])
        st[S_P_REF], st[S_T_PREV], st[S_REF] = ref, m.t, ref  # here S_P_REF holds Fa* N
        rate -= self.config.pressure_gain * (self.actuator_force(m) - ref)
        return float(double_acting_command(self.plant, ref, rate, m.x, m.v, m.p,
                                           self.temperature(m), m.p2, self.plant.T0))
