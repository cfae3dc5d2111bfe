r"""``passive_force_scaling`` on the double-acting actuator (docs/physics.md §6, §6a, §6b, §10).

The single-chamber law of :mod:`amplifier.controllers.passive_force_scaling` with every layer carried
to two chambers; :func:`double_law` is what the controller's class calls when
``PlantInfo.double`` is set. Flat functions over the law's numbers ``k`` (those of
:mod:`amplifier.controllers.passive_force_scaling`, ``K_*``, with ``K_AP`` the rod area ``Ar`` m^2 and
``K_L0`` the cap side's dead length ``L1`` m), the extra numbers ``k2`` (``D_*`` below) and
the law's state ``st`` (the same ``S_*`` and tank ``T_*`` as the single chamber, so the
diagnostics are the same) with ``st2`` (``E_*``).

Layers
------
1. **Tracking both ways.** ``Fa* = (Mp/ML)((rho+1) Fh + Fe) - Fh - Fe`` clipped to the
   double-acting range (:func:`amplifier.controllers.base.force_range_double`), minus the lag damper
   ``b v`` of the single chamber (``b = s_b rho K_h tau``). The force-error dynamics
   ``de/dt = dFa_ref/dt - Lambda e - beta v`` (docs/physics.md §6) are realised through both
   chambers: with each chamber adiabatic (§4, §10)
   ``dFa/dt = A1 dP1/dt - A2 dP2/dt`` and

       dP1/dt = gamma R Tf1 mdot1 / V1 - gamma P1 A1 v / V1,
       dP2/dt = gamma R Tf2 mdot2 / V2 + gamma P2 A2 v / V2.

   *five_three* (one spool, ``u > 0`` fills 1 and vents 2): ``dFa/dt`` is affine in
   ``|u|`` for each sign of ``u``; the command is that affine map inverted
   (:func:`command_five_three`, the same inversion as
   :func:`amplifier.controllers.force_scaling.five_three_command`).
   *dual_three_way* (two 3-way valves): the second degree of freedom is the **pressure
   sum** ``P1 + P2``. It is held at its value at the first sample, ``Sigma0`` Pa, or moved
   the least it must be for both pressures of the force reference to lie in ``[Patm,
   Ps]``; its rate ``-lambda (P1 + P2 - Sigma*)`` and the force rate above fix both
   chambers' pressure rates, each realised by its own flow inversion (:func:`command_dual`).
   Why the sum: the actuator's stiffness ``gamma (P1 A1^2/V1 + P2 A2^2/V2)`` stays near its
   starting value, so braking needs no chamber to be filled from atmospheric pressure first
   (the 5/3 valve pays that lag at every reversal). Its exergy cost: holding a sum above
   ``2 Patm`` keeps air in both chambers whose pressure is not needed for the force; that
   air is in ``W_ex2`` (part of the books, not of the tank), and every change of force
   fills one side and vents the other, the vent destroying the exergy of the air it lets
   out (``-mdot_out e_m`` in ``Pi_flow``). A lower sum saves that air and costs stiffness.
   The decay rate ``Lambda`` keeps the single chamber's **delay budget**: ``Lambda (Ts/2 +
   tau_spool) <= c`` (``delay_budget``), ``beta`` scaled by the same factor while the tank
   books the error (docs/controllers.md, "Layer 1"): a servo that decays faster than its
   delay allows rings against the lagging spool, at the valve's limits, and the ring's
   energy leaves through the human port, ``rho`` times in the tank.

   *The loop's amplification*
   (:func:`amplifier.controllers.passive_force_scaling.loop_amplification`). The amplified
   arm makes the load a spring-mass of ``omega^2 ~ rho K_h / M`` closed through the delay
   ``tau`` by which the force trails its reference; the lag damper pays for the delay's
   phase but acts through the same delay (a negative inertia ``b tau = s_b rho K_h
   tau^2``). Where ``rho K_h tau^2 / M`` exceeds ``X_max`` (the ``loop_limit`` key) the
   target is built with ``rho_loop = X_max M / (K_h tau^2) < rho`` (``K_h`` estimated on
   line, ``M = Mp + max(Mv, 0) + Me`` with the carried inertia fitted from ``Fe`` against
   the acceleration, a wall apart, and held where the fit says less); the tank and the
   reserve keep the nominal ``rho``, and the lowered amplification counts as derated.

2. **The joint-exergy tank.** ``G = G(0) + integral of s - [Mp v^2/2 + W_ex2](0..t)``
   (docs/physics.md §10: ``W_ex2`` of the measured ``x, p1, p2`` and the temperatures; the
   rod side's is not measured and comes from an observer of its air mass,
   :func:`rod_temperature`). Its rate is ``dG/dt = rho Fh v -
   Ff v - Pi_flow1 - Pi_flow2 - Q1 (1 - T0/T1) - Q2 (1 - T0/T2)``: the valve debits both
   fluid ports. The gate (:func:`gate`) predicts both ports' exergy over the hold
   (:func:`hold_cost`, both chambers adiabatic with the velocity held, each ``e_m,i`` at the
   joint dead state ``xbar``) and scales the command towards closed (all ports shut lets
   no exergy in: the safe action on two chambers, where venting one side near the dead
   state can add exergy) until it is affordable, but for the pushed-back command of
   :func:`gate`.

   *Through the lagging spools.* With a spool lag ``tau_spool`` the opening is not the
   command: it follows it at first order from the estimated opening (integrated from the
   controller's own command history, :func:`advance_spools`) and, once the command
   closes, keeps letting air in for a few ``tau_spool``. The gate therefore prices a
   command by :func:`lagged_cost`: both openings through the lag over the hold, then
   their decay to closed over ``3 tau_spool``, ``Pi_flow1 + Pi_flow2`` along the same
   adiabatic prediction. A command passes if the tank can pay for it *and* for closing
   after it; if even closing at once costs more than the tank holds, it shuts.

   *The start-up allowance.* The monitor's margin is ``S = Mp v^2/2 + W_ex2 + G``
   (docs/physics.md §6a, §10: ``dS/dt = s``), not ``G``. The gate keeps ``G >= -alpha
   (Mp v^2/2 + W_ex2)`` instead of ``G >= 0`` (:func:`stored_allowance`, ``alpha`` the
   ``start_allowance`` key, 0.3), so the margin stays at least ``(1 - alpha) (Mp v^2/2 + W_ex2) >=
   0``, by construction against the valve (filling by ``Pi`` changes ``G + alpha W_ex2`` by
   ``-(1 - alpha) Pi``), and ``c2`` is unchanged (the tank starts empty). It lets the
   exergy already in the chambers, in ``c2`` for every controller, pay for the first
   strokes, until the tank has once held as much itself (``G_max``): then the allowance is
   gone. An empty tank would shut the valve for the first tenths of a second of a lift
   (the human lifting alone); an allowance kept for the whole run would be spent at a wall
   contact, leaving nothing to brake with (docs/controllers.md).
   While the allowance lasts, its kept share ``(1 - alpha)(Mp v^2/2 + W_ex2)`` counts
   towards ``tank_reserve`` (:func:`kept_reserve`): the margin still keeps ``tank_reserve``,
   and the reserve no longer shuts the valve at the start where the chambers start near
   ambient.

3. **The braking reserve where the actuator can brake** (docs/physics.md §6b, §10). With one
   chamber, the human brakes what the machine drove alone and the tank pays ``rho`` times
   the kinetic energy ``K``. Here ``Fa*`` asks for ``rho Fh`` when the human brakes, and the
   actuator can give it (the force range reaches below zero): the load's kinetic energy
   ``K`` is shared, ``K/(rho+1)`` through the human and ``rho K/(rho+1)`` through the
   actuator's port ``-Fa v``. The tank still pays ``rho Fh v``, i.e. ``rho K/(rho+1)``,
   while the actuator's share goes into ``W_ex2`` (compressing the side the motion closes
   on), which is in the books. So on the ideal loop the factor ``rho`` of §6b would become
   ``rho/(rho+1)`` on the kinetic energy. Where the spool lags and the valve saturates the
   braking force comes late and the human brakes nearly alone at first, so the reserve
   keeps the factor ``rho``
   (:func:`braking_reserve`), held in both directions of motion (before the valve
   drives along ``v``, whatever its sign), at the peak velocity the command's own motion
   reaches (:func:`peak_velocity`: the command held for the hold, then every port shut;
   ``peak_prediction``, as on one chamber), with the force error along the motion over the
   spool lag and one hold, and the exergy the lagging spool(s) still let in, as on one
   chamber. Its carried inertia is the declared largest one, ``envelope.carried_mass_max``
   (an assumption of the guarantee, docs/controllers.md), or the on-line estimate where
   that says more (:func:`reserve_inertia`: the fitted, held one where the fit explains
   ``Fe``, the larger of that and the slope of ``dFe`` against ``dv`` where it does not).
   The fit alone is no bound: noise, delay and a wall the load bounces off within a few
   control periods dilute it (0.7 kg read for a 22 kg load), and the reserve then misses
   most of the kinetic energy the human will brake.

4. **The turnover of a braked motion** (docs/physics.md §10). A braking command fills the
   side the motion closes on; the air it lets in turns the motion over and launches the
   load the other way, a motion the human then brakes while the tank pays ``rho`` times,
   which no reserve at the braking sample covers. The law predicts the braking command's
   motion (:func:`peak_velocity`: held for the hold, then every port shut) and, where it
   turns over, brakes only as far as the margin ``G + Mp v^2/2 + W_ex2`` less
   ``tank_reserve`` pays the braking reserve of the turned-over peak
   (:func:`turnover_limit`). Measured, not proved.

Storage reported to the monitor: ``G - Mv v^2/2``, as for the single chamber; the monitor's
``S = ML v^2/2 + W_ex2 + storage()``.
"""

from __future__ import annotations

import math

import numpy as np

from amplifier.physics import joint_storage, valve
from amplifier.controllers import base, books
from amplifier.controllers import passive_force_scaling as pfs
from amplifier.controllers.signals import (C_U, C_U2, M_FE, M_FH, M_P, M_P2, M_T, M_TEMP,
                                           M_TEMP2, M_V, M_X)

# the extra numbers: rod-side annulus A2 m^2, rod-side dead length L2 m, stroke m, valve
# configuration (1 five_three, 2 dual_three_way), the pressure-sum gain 1/s, the share
# alpha of the machine's storage Mp v^2/2 + W_ex2 the gate may spend (:func:`stored_allowance`)
D_A2, D_L2, D_STROKE, D_CONFIG, D_SUM_GAIN, D_STORED_SHARE = range(6)
N_D = 6
# the extra state: the pressure-sum target Pa (nan before the first sample), the rod-side
# command, the estimated rod-side spool opening; the rod-side temperature observer: the
# estimated air mass kg, the net inflow kg/s at the start of the running hold, the
# estimated temperature K, the last sample's time s; the highest tank level G J so far;
# the amplification the delayed loop is run at
# (:func:`amplifier.controllers.passive_force_scaling.loop_amplification`); the rod side's
# pressure Pa and temperature K the last sample's books were taken at (:func:`double_storage`)
E_SUM, E_U2, E_SPOOL2, E_M2, E_Q2, E_T2, E_T_LAST, E_G_MAX, E_RHO_LOOP, E_P2_LAST, E_T2_LAST = (
    range(11))
N_E = 11
FIT_AGREEMENT = 0.5
"""The fit explains ``Fe`` while its inertia is at least this share of the held one
(:func:`reserve_inertia`)."""


def reserve_inertia(Mi, M_fit, Me) -> float:
    """The carried inertia kg the braking reserve prices the kinetic energy with
    (:func:`braking_reserve`).

    ``Mi`` kg the held carried inertia (the fit of
    :func:`amplifier.controllers.books.inertia_update` held where it says less, decaying
    over ``INERTIA_HOLD`` memory times), ``M_fit`` kg the fit's own value at the sample,
    ``Me`` kg the slope of ``dFe`` against ``dv``: ``Mi`` while the fit explains ``Fe``
    (``M_fit > 0`` and at least :data:`FIT_AGREEMENT` of ``Mi``: a carried mass), else
    ``max(Mi, Me)``: the fit says nothing at a run's first samples, and collapses at a wall
    in contact, where an impact lasts less than a control period and reverses the
    velocity. The slope alone is a damping in N s/m, which reads thousands of kg while a
    motion starts and would hold the valve shut at the start-up."""
    if M_fit > 0.0 and M_fit >= FIT_AGREEMENT * Mi:
        return Mi
    return max(Mi, Me)


def double_numbers(plant, sum_gain: float, stored_share: float = 0.0) -> np.ndarray:
    """``k2`` (``D_*``) from the :class:`~amplifier.controllers.base.PlantInfo` ``plant``: the
    pressure-sum gain ``sum_gain`` 1/s and the start-up allowance's share ``stored_share``
    (``alpha``; passive_force_scaling's ``start_allowance``, 0 for the wrappers' tanks)."""
    k2 = np.zeros(N_D)
    k2[D_A2], k2[D_L2], k2[D_STROKE] = plant.A2, plant.L2, plant.stroke
    k2[D_CONFIG], k2[D_SUM_GAIN] = float(plant.valve_config), sum_gain
    k2[D_STORED_SHARE] = stored_share
    return k2


def stored_allowance(k2, st, st2) -> float:
    """``max(0, alpha (Mp v^2/2 + W_ex2) - G_max)`` J at the last booked sample: what the
    gate may spend below an empty tank (module docstring, layer 2), until the tank has once
    held as much itself (``G_max`` J, its highest level so far). The monitor's margin is
    ``S = Mp v^2/2 + W_ex2 + G`` (docs/physics.md §6a, §10), so a gate that keeps ``G >=
    -alpha (Mp v^2/2 + W_ex2)`` keeps the margin at least ``(1 - alpha) (Mp v^2/2 + W_ex2)
    >= 0``; ``c2`` is unchanged (the tank still starts empty)."""
    b = st[books.T_BOOKS_LAST]
    if not (math.isfinite(b) and b > 0.0):
        return 0.0
    return max(0.0, k2[D_STORED_SHARE] * b - st2[E_G_MAX])


def kept_reserve(k, k2, allowance) -> float:
    """The part J of ``tank_reserve`` the gate still holds in the tank while it may spend
    ``allowance`` J of the machine's storage (:func:`stored_allowance`).

    ``tank_reserve`` keeps the monitor's margin ``S = Mp v^2/2 + W_ex2 + G`` above the
    gate's prediction errors. The allowance already keeps ``(1 - alpha) (Mp v^2/2 +
    W_ex2) >= (1/alpha - 1) allowance`` of the machine's own storage back, in the margin and
    out of the gate's reach; only what that falls short of ``tank_reserve`` is held in the
    tank: ``max(0, tank_reserve - (1/alpha - 1) allowance)``. The margin the gate keeps is
    still at least ``tank_reserve``, and at the start-up the reserve is no longer what shuts
    the valve where the chambers start near ambient (``W_ex2`` of a few tens of mJ)."""
    r = k[books.K_RESERVE]
    a = k2[D_STORED_SHARE]
    if allowance <= 0.0 or a <= 0.0:
        return r
    return max(0.0, r - (1.0 / a - 1.0) * allowance)


def margin_level(k, k2, st, allowance) -> float:
    """The margin J the gate's rules may rely on: the controller's ``S = G + Mp v^2/2 +
    W_ex2`` at the last sample (docs/physics.md §10, "The double-acting tank and reserve")
    less what the tank keeps (:func:`kept_reserve` of ``allowance`` J) and the supply
    integral's error bound."""
    return (st[books.T_LEVEL] + st[books.T_BOOKS_LAST] - kept_reserve(k, k2, allowance)
            - st[books.SI_ERROR])


def double_reset(st2) -> None:
    """Forget the extra state."""
    st2[E_SUM] = math.nan
    st2[E_U2] = 0.0
    st2[E_SPOOL2] = 0.0
    st2[E_M2] = math.nan
    st2[E_Q2] = 0.0
    st2[E_T2] = math.nan
    st2[E_T_LAST] = math.nan
    st2[E_G_MAX] = 0.0
    st2[E_RHO_LOOP] = math.nan
    st2[E_P2_LAST] = math.nan
    st2[E_T2_LAST] = math.nan


def rod_temperature(k, k2, st2, t, x, p2) -> float:
    """The rod side's temperature K, which is not measured, from an observer of its air
    mass (docs/physics.md §4, §10): the mass starts from the gas law at ``T0`` (the rod
    side starts at ambient unless configured otherwise) and integrates the nominal valve's
    net inflow at the estimated rod-side opening (trapezoid over the hold); the temperature
    is then ``p2 V2 / (R m2)`` from the measured ``p2`` Pa, kept within ``[T0/2, 2 T0]``.
    Heat needs no model here: it changes ``p2``, which is measured. Without it the joint
    books would take ``T2 = T0`` and the storage the controller reports would differ from
    the true ``W_ex2`` by up to tenths of a joule (docs/controllers.md)."""
    T0, R = k[books.K_T0], k[books.K_R]
    _, a2 = lengths(k, k2, x)
    V2 = k2[D_A2] * a2
    if not math.isfinite(st2[E_M2]):
        st2[E_M2] = p2 * V2 / (R * T0)
        st2[E_T2] = T0
    elif t > st2[E_T_LAST]:
        mi, mo, _ = port_flow(k, st2[E_SPOOL2], p2, st2[E_T2])
        st2[E_M2] = max(st2[E_M2] + 0.5 * (st2[E_Q2] + mi - mo) * (t - st2[E_T_LAST]), 1e-12)
        st2[E_T2] = min(max(p2 * V2 / (R * st2[E_M2]), 0.5 * T0), 2.0 * T0)
    st2[E_T_LAST] = t
    return st2[E_T2]


def rod_temperature_at(k, k2, st2, t, x, p2) -> float:
    """:func:`rod_temperature` between samples, without booking: the estimated mass
    extrapolated at the hold's starting inflow."""
    T0 = k[books.K_T0]
    if not math.isfinite(st2[E_M2]):
        return T0
    m2 = max(st2[E_M2] + st2[E_Q2] * max(t - st2[E_T_LAST], 0.0), 1e-12)
    _, a2 = lengths(k, k2, x)
    V2 = k2[D_A2] * a2  # as rod_temperature: at its sample the same number
    return min(max(p2 * V2 / (k[books.K_R] * m2), 0.5 * T0), 2.0 * T0)


def rod_hold_start(k, k2, st2, u1, u2, p2, T2) -> None:
    """Book the rod side's net inflow kg/s at the start of the hold at the applied
    command ``(u1, u2)`` (before the spools are advanced), for :func:`rod_temperature`."""
    opening = rod_opening(k2, u1, u2) if k[books.K_LAG] <= 0.0 else st2[E_SPOOL2]
    mi, mo, _ = port_flow(k, opening, p2, T2)
    st2[E_Q2] = mi - mo


def advance_rod_spool(k, k2, st2, u1, u2, dt) -> None:
    """Advance the estimated rod-side opening (first-order lag, §3) over a hold ``dt`` s:
    ``u2`` on dual_three_way, ``-u1`` on five_three (one spool)."""
    lag = k[books.K_LAG]
    a = min(max(rod_opening(k2, u1, u2), -1.0), 1.0)
    st2[E_SPOOL2] = a if lag <= 0.0 else a + (st2[E_SPOOL2] - a) * math.exp(-dt / lag)


def lengths(k, k2, x):
    """``(L1 + x, L2 + stroke - x)`` m, each kept above 1e-9 m."""
    return (max(k[books.K_L0] + x, 1e-9), max(k2[D_L2] + k2[D_STROKE] - x, 1e-9))


def masses(k, k2, x, p1, T1, p2, T2):
    """Air masses kg of both chambers from the gas law (P1)."""
    a1, a2 = lengths(k, k2, x)
    R = k[books.K_R]
    return p1 * k[books.K_A1] * a1 / (R * T1), p2 * k2[D_A2] * a2 / (R * T2)


def exergy2(k, k2, m1, T1, m2, T2, x) -> float:
    """Joint exergy ``W_ex2`` J (docs/physics.md §10) of masses ``m1, m2`` kg at ``T1, T2`` K
    and position ``x`` m."""
    return float(joint_storage.exergy_at(m1, T1, m2, T2, x, k[books.K_R], k[books.K_GAMMA],
                                         k[books.K_T0], k[books.K_PATM], k[books.K_AP],
                                         k[books.K_L0], k2[D_L2], k2[D_STROKE]))


def books2(k, k2, x, v, p1, T1, p2, T2) -> float:
    """``Mp v^2/2 + W_ex2`` J at the measured state (the joint-exergy tank's books)."""
    m1, m2 = masses(k, k2, x, p1, T1, p2, T2)
    return 0.5 * k[books.K_MP] * v * v + exergy2(k, k2, m1, T1, m2, T2, x)


def specific_exergies(k, k2, m1, T1, m2, T2, x):
    """``(e_m1, e_m2)`` J/kg at the joint dead state (docs/physics.md §10)::

        e_m,i = cv (Ti - T0) - T0 [cv ln(Ti/T0) + R ln(Vi(x)/Vi(xbar))]
    """
    R, T0 = k[books.K_R], k[books.K_T0]
    cv = R / (k[books.K_GAMMA] - 1.0)
    L1, L2, stroke = k[books.K_L0], k2[D_L2], k2[D_STROKE]
    total = L1 + L2 + stroke
    a = float(joint_storage.balance_length(m1 * R * T0, m2 * R * T0,
                                           k[books.K_PATM] * k[books.K_AP], total))
    a1, a2 = lengths(k, k2, x)
    e1 = cv * (T1 - T0) - T0 * (cv * math.log(T1 / T0) + R * math.log(a1 / a))
    e2 = cv * (T2 - T0) - T0 * (cv * math.log(T2 / T0) + R * math.log(a2 / (total - a)))
    return e1, e2


def port_exergy(k, mdot_in, mdot_out, T_in, T, e_m) -> float:
    """``Pi_flow,i`` W of one chamber's port (docs/physics.md §8, §10)."""
    R, T0 = k[books.K_R], k[books.K_T0]
    cv = R / (k[books.K_GAMMA] - 1.0)
    c = 1.0 - T0 / T
    return mdot_in * (c * ((cv + R) * T_in - cv * T) + e_m) - mdot_out * (c * R * T + e_m)


def port_flow(k, u, p, T):
    """``(mdot_in, mdot_out, T_in)`` of one 3-way port at opening ``u`` (§3, nominal valve)."""
    return valve.three_way(u, p, T, k[books.K_PS], k[books.K_TS], k[books.K_PATM],
                           k[books.K_T0], int(k[books.K_VALVE]), k[books.K_C1], k[books.K_C2],
                           k[books.K_GAMMA], k[books.K_R], k[books.K_PCR], k[books.K_PSI])


def adiabatic_step(k, k2, x, v, m1, T1, m2, T2, i1, o1, Ti1, i2, o2, Ti2, h):
    """One explicit Euler step of ``h`` s of both chambers adiabatic (docs/physics.md §4,
    §10), the velocity ``v`` m/s held, from position ``x`` m, masses ``m1, m2`` kg and
    temperatures ``T1, T2`` K, with each port's ``(mdot_in, mdot_out)`` kg/s and inflow
    temperature ``Ti`` K. Returns ``(x, m1, T1, m2, T2, p1, p2)`` after it (m, kg, K, Pa)."""
    g, R = k[books.K_GAMMA], k[books.K_R]
    a1, a2 = lengths(k, k2, x)
    dT1 = (i1 * (g * Ti1 - T1) - o1 * (g - 1.0) * T1) / m1 - (g - 1.0) * T1 * v / a1
    dT2 = (i2 * (g * Ti2 - T2) - o2 * (g - 1.0) * T2) / m2 + (g - 1.0) * T2 * v / a2
    m1 = max(m1 + (i1 - o1) * h, 1e-12)
    m2 = max(m2 + (i2 - o2) * h, 1e-12)
    T1 = max(T1 + dT1 * h, 1.0)
    T2 = max(T2 + dT2 * h, 1.0)
    x = x + v * h
    a1, a2 = lengths(k, k2, x)
    p1 = m1 * R * T1 / (k[books.K_A1] * a1)
    p2 = m2 * R * T2 / (k2[D_A2] * a2)
    return x, m1, T1, m2, T2, p1, p2


def closed_step(k, k2, x, v, m1, T1, m2, T2, h):
    """:func:`adiabatic_step` with both ports shut (every flow 0), the same arithmetic
    without the flow terms, which are exact zeros there: the same numbers, bit for bit,
    for less work (the predictions after the hold run on shut ports)."""
    g, R = k[books.K_GAMMA], k[books.K_R]
    a1, a2 = lengths(k, k2, x)
    T1 = max(T1 - (g - 1.0) * T1 * v / a1 * h, 1.0)
    T2 = max(T2 + (g - 1.0) * T2 * v / a2 * h, 1.0)
    m1 = max(m1, 1e-12)
    m2 = max(m2, 1e-12)
    x = x + v * h
    a1, a2 = lengths(k, k2, x)
    p1 = m1 * R * T1 / (k[books.K_A1] * a1)
    p2 = m2 * R * T2 / (k2[D_A2] * a2)
    return x, m1, T1, m2, T2, p1, p2


def hold_cost(k, k2, u1, u2, x, v, p1, T1, p2, T2, dt, max_step=1.0e-3) -> float:
    """Predicted exergy J both ports let in over a hold of ``dt`` s at openings ``u1``
    (cap side) and ``u2`` (rod side): ``Pi_flow1 + Pi_flow2`` integrated (trapezoid on Euler
    sub-steps of at most ``max_step`` s) along both chambers adiabatic (§4, §10), the
    velocity ``v`` m/s held, from the measured ``x`` m, ``p1, p2`` Pa, ``T1, T2`` K."""
    if (u1 == 0.0 and u2 == 0.0) or dt <= 0.0:
        return 0.0
    n = max(1, int(math.ceil(dt / max_step)))
    h = dt / n
    m1, m2 = masses(k, k2, x, p1, T1, p2, T2)
    cost = 0.0
    prev = 0.0
    for i in range(n + 1):
        i1, o1, Ti1 = port_flow(k, u1, p1, T1)
        i2, o2, Ti2 = port_flow(k, u2, p2, T2)
        e1, e2 = specific_exergies(k, k2, m1, T1, m2, T2, x)
        pi = port_exergy(k, i1, o1, Ti1, T1, e1) + port_exergy(k, i2, o2, Ti2, T2, e2)
        if i > 0:
            cost += 0.5 * (prev + pi) * h
        prev = pi
        if i == n:
            break
        x, m1, T1, m2, T2, p1, p2 = adiabatic_step(k, k2, x, v, m1, T1, m2, T2,
                                                   i1, o1, Ti1, i2, o2, Ti2, h)
    return cost


TAIL_LAGS = 3.0
"""How many spool time constants after the hold :func:`lagged_cost` follows the closing
spool (``exp(-3)``: 5 % of the opening left)."""
TAIL_STEPS = 6
"""Sub-steps of :func:`lagged_cost` over the tail."""


def lagged_cost(k, k2, a1, a2, u1, u2, x, v, p1, T1, p2, T2, dt, lag) -> float:
    """Predicted exergy J both ports let in when the command ``(u1, u2)`` is held for ``dt``
    s through spools that lag (first order, ``lag`` s, docs/physics.md §3) from their
    estimated openings ``(a1, a2)``, and then closed: the openings follow ``u + (a - u)
    exp(-s/lag)`` over the hold and decay to 0 over :data:`TAIL_LAGS` lags after it.
    ``Pi_flow1 + Pi_flow2`` integrated as in :func:`hold_cost` (both chambers adiabatic,
    the velocity held; trapezoid, sub-steps of at most 1 ms over the hold and
    :data:`TAIL_STEPS` over the tail). The tail is what the lagging spool still lets in
    after the command closes, which :func:`hold_cost` (the command's opening over the
    hold) does not see; with ``(u1, u2) = (0, 0)`` what is left is the cost of the spools'
    present openings alone."""
    if a1 == 0.0 and a2 == 0.0 and u1 == 0.0 and u2 == 0.0:
        return 0.0
    n1 = max(1, int(math.ceil(dt / 1.0e-3))) if dt > 0.0 else 0
    h1 = dt / n1 if n1 else 0.0
    h2 = TAIL_LAGS * lag / TAIL_STEPS
    f_end = math.exp(-dt / lag)
    m1, m2 = masses(k, k2, x, p1, T1, p2, T2)
    cost = 0.0
    prev = 0.0
    n = n1 + TAIL_STEPS
    for i in range(n + 1):
        if i <= n1:
            f = math.exp(-i * h1 / lag)
            o1, o2 = u1 + (a1 - u1) * f, u2 + (a2 - u2) * f
        else:
            f2 = math.exp(-(i - n1) * h2 / lag)
            o1, o2 = (u1 + (a1 - u1) * f_end) * f2, (u2 + (a2 - u2) * f_end) * f2
        h = h1 if i <= n1 else h2       # the step that ends at sample i
        i1, q1, Ti1 = port_flow(k, o1, p1, T1)
        i2, q2, Ti2 = port_flow(k, o2, p2, T2)
        e1, e2 = specific_exergies(k, k2, m1, T1, m2, T2, x)
        pi = port_exergy(k, i1, q1, Ti1, T1, e1) + port_exergy(k, i2, q2, Ti2, T2, e2)
        if i > 0:
            cost += 0.5 * (prev + pi) * h
        prev = pi
        if i == n:
            break
        h = h1 if i < n1 else h2       # the step that starts at sample i
        x, m1, T1, m2, T2, p1, p2 = adiabatic_step(k, k2, x, v, m1, T1, m2, T2,
                                                   i1, q1, Ti1, i2, q2, Ti2, h)
    return cost


def rod_opening(k2, u1, u2) -> float:
    """The rod side's opening: ``-u1`` on five_three (one spool), ``u2`` on dual_three_way."""
    return u2 if k2[D_CONFIG] == 2.0 else -u1


def gate_cost(k, k2, w, u1, u2, x, v, p1, T1, p2, T2, dt, a1=math.nan, a2=math.nan) -> float:
    """:func:`hold_cost` of the command scaled by ``w`` in [0, 1], charged ``k[K_SAFETY]``
    times when it costs, credited divided by it (J). With ``a1, a2`` (finite), the
    estimated openings of lagging spools, :func:`lagged_cost` instead (the hold through
    the lag, and the tail after the command closes)."""
    w1, w2 = w * u1, rod_opening(k2, w * u1, w * u2)
    lag = k[books.K_LAG]
    if math.isfinite(a1) and lag > 0.0:
        c = lagged_cost(k, k2, a1, a2, w1, w2, x, v, p1, T1, p2, T2, dt, lag)
    else:
        c = hold_cost(k, k2, w1, w2, x, v, p1, T1, p2, T2, dt)
    return c * k[books.K_SAFETY] if c > 0.0 else c / k[books.K_SAFETY]


def drive_direction(k2, u1, u2) -> float:
    """The sign of the actuator force change the command drives (+1 along +x, -1, 0):
    filling the cap side or venting the rod side raises ``Fa``."""
    d = u1 - rod_opening(k2, u1, u2)
    return 1.0 if d > 0.0 else (-1.0 if d < 0.0 else 0.0)


def force_error(k, k2, st, p1, p2) -> float:
    """``e = Fa - Fa_ref`` N at the measured pressures against the law's last reference
    (``st`` the controller's own state: not a wrapper's)."""
    return p1 * k[books.K_A1] - p2 * k2[D_A2] - k[books.K_PATM] * k[books.K_AP] - st[pfs.S_REF]


def gate(k, k2, st, u1, u2, t, x, v, p1, T1, p2, T2, Fh, Fe, dt, reserve, allowance=0.0,
         a1=math.nan, a2=math.nan, pushed_back=False):
    """The command ``(u1, u2)``, scaled towards closed as far as the tank requires.

    The level available over the hold is ``G + allowance - tank_reserve - quadrature bound
    + min(rho Fh v, 0) dt`` (as :func:`amplifier.controllers.books.exergy_gate`; ``allowance`` J the
    share of the machine's own storage the gate may spend, :func:`stored_allowance`, 0 for
    the wrappers), less ``reserve`` J (the braking reserve) when the command drives along
    the motion. ``a1, a2`` (finite), the estimated openings of lagging spools: every
    cost is :func:`lagged_cost` (through the lag, and closing after the hold), and if
    closing at once already costs more than the level, the valve shuts. Affordable:
    unchanged. Else the largest scale ``w`` in [0, 1] whose cost fits (bisection; ``w = 0``
    shuts every port and costs nothing without lag).

    *Pushed back* (``pushed_back``; the controller's own gate, not the
    wrappers'): a command that brakes the motion (it drives against ``v``) where the
    human pushes against the motion (``Fh v < 0``, the command along ``Fh``) or, on the 5/3
    valve, where the actuator's force ``Fa`` runs ahead of its reference along the motion
    (the command brings the force error ``e = Fa - Fa_ref`` back towards 0), is not
    throttled by an empty level while the margin ``G + Mp v^2/2 + W_ex2 - tank_reserve -
    quadrature bound`` is not negative. Shutting there is not safe: the shut chambers go on
    pushing the load along the motion, onto a human who then brakes it, and the tank pays ``rho``
    times; the command only moves exergy between ``G`` and ``W_ex2``, which the margin
    holds (the single chamber's rule, :func:`amplifier.controllers.books.exergy_gate`).
    The force-error case is the 5/3 valve's alone: there venting the side that pushes
    fills the other, so the gate's only other choice is to shut; two 3-way valves can vent
    one side alone, and there the case measured worse (seed 101, contact_stiff 19: passive
    without it, -10.5 J with it). What such a command launches once the motion turns over
    is priced before the gate (:func:`turnover_limit`).

    *No vent* where the tank is empty: venting both 3-way valves moves exergy from
    ``W_ex2`` into ``G`` without raising the margin ``S`` and lets the load down onto the
    human, whose braking drains ``S``; every port is shut instead.
    """
    st[books.T_SAMPLES] += 1.0
    drain = min(0.0, k[books.K_RHO] * Fh * v) * dt
    level = st[books.T_LEVEL] + allowance
    avail0 = level - kept_reserve(k, k2, allowance) - st[books.SI_ERROR] + drain
    d = drive_direction(k2, u1, u2)
    avail = avail0 - reserve if d * v > 0.0 else avail0
    if avail < avail0 and avail < 0.0 <= avail0:
        st[books.T_HELD] += 1.0
    if (pushed_back and d * v < 0.0 and avail0 < 0.0
            and (d * Fh > 0.0
                 or (k2[D_CONFIG] != 2.0 and d * force_error(k, k2, st, p1, p2) < 0.0))
            and margin_level(k, k2, st, allowance) >= 0.0):
        st[books.T_PUSHED] += 1.0
        return u1, u2
    if gate_cost(k, k2, 1.0, u1, u2, x, v, p1, T1, p2, T2, dt, a1, a2) <= avail:
        return u1, u2
    st[books.T_THROTTLED] += 1.0
    lagged = math.isfinite(a1)
    if avail >= 0.0 and (not lagged
                         or gate_cost(k, k2, 0.0, u1, u2, x, v, p1, T1, p2, T2, dt,
                                      a1, a2) <= avail):
        lo, hi = 0.0, 1.0
        for _ in range(8 if lagged else 12):
            mid = 0.5 * (lo + hi)
            if gate_cost(k, k2, mid, u1, u2, x, v, p1, T1, p2, T2, dt, a1, a2) <= avail:
                lo = mid
            else:
                hi = mid
        return lo * u1, lo * u2
    return 0.0, 0.0


PEAK_HORIZON = 0.3
"""s: how far :func:`peak_velocity` follows the motion after the hold."""


def peak_velocity(k, k2, st, st2, u1, u2, x, v, p1, T1, p2, T2, Fh, F_env, M, dt,
                  horizon=PEAK_HORIZON) -> float:
    r"""The largest velocity m/s along the command's drive direction ``s``
    (:func:`drive_direction`) the motion reaches if the command ``(u1, u2)`` is held for the
    hold ``dt`` s and both ports are then shut (docs/physics.md §6b, §10); 0 for a command
    that drives nothing.

    Both chambers adiabatic (§4, the nominal valve of §3), the spools following their
    commands through the configured lag from their estimated openings, together with the
    motion ``M dv/dt = Fa + Fh + F_env`` (``M`` kg the machine and the carried inertia,
    ``Fh`` N and ``F_env`` N, the environment's force without the carried inertia's, held),
    explicit Euler steps of at most 1 ms, until after the hold the velocity along ``s`` stops
    growing or the chambers no longer drive the motion along ``s`` by themselves (``s (Fa +
    F_env) <= 0``), or ``horizon`` s. Shutting every port is the gate's safe action; the air
    already in the chambers keeps pushing, and a braking command that fills the side the
    motion closes on launches the load the other way once the motion turns over. Returns
    ``max(s v, s v_peak)``."""
    sgn = drive_direction(k2, u1, u2)
    if sgn == 0.0:
        return 0.0
    lag = k[books.K_LAG]
    A1, A2, patm, Ap = k[books.K_A1], k2[D_A2], k[books.K_PATM], k[books.K_AP]
    h = min(1.0e-3, dt) if dt > 0.0 else 1.0e-3
    n_hold = max(1, int(math.ceil(dt / h))) if dt > 0.0 else 0
    n_max = n_hold + int(math.ceil(horizon / h))
    m1, m2 = masses(k, k2, x, p1, T1, p2, T2)
    r2 = rod_opening(k2, u1, u2)
    a1, a2 = (st[pfs.S_SPOOL], st2[E_SPOOL2]) if lag > 0.0 else (u1, r2)
    f = math.exp(-h / lag) if lag > 0.0 else 0.0
    peak = sgn * v
    for i in range(n_max):
        c1, c2 = (u1, r2) if i < n_hold else (0.0, 0.0)
        a1, a2 = c1 + (a1 - c1) * f, c2 + (a2 - c2) * f
        Fa = p1 * A1 - p2 * A2 - patm * Ap
        acc = (Fa + Fh + F_env) / M
        if i >= n_hold and (sgn * acc <= 0.0 or sgn * (Fa + F_env) <= 0.0):
            break
        if a1 == 0.0 and a2 == 0.0:  # every port shut (no lag): no flow to price
            x, m1, T1, m2, T2, p1, p2 = closed_step(k, k2, x, v, m1, T1, m2, T2, h)
        else:
            i1, o1, Ti1 = port_flow(k, a1, p1, T1)
            i2, o2, Ti2 = port_flow(k, a2, p2, T2)
            x, m1, T1, m2, T2, p1, p2 = adiabatic_step(k, k2, x, v, m1, T1, m2, T2,
                                                       i1, o1, Ti1, i2, o2, Ti2, h)
        v = v + acc * h
        peak = max(peak, sgn * v)
    return peak


def turnover_limit(k, k2, st, st2, u1, u2, x, v, p1, T1, p2, T2, e, Fh, F_env, M, Me, dt,
                   margin, iters=8) -> float:
    """The largest scale ``w`` in ``[0, 1]`` of a braking command ``(u1, u2)`` (one that
    drives against the motion) whose motion (:func:`peak_velocity`) does not turn over, or
    whose braking reserve at the turned-over peak (:func:`braking_reserve`) the margin
    ``margin`` J covers: braking beyond it launches the load the other way, and the human
    then brakes alone what the machine drove (docs/physics.md §6b). Bisection, ``iters``
    steps; 0 if even a small braking turns it over (the gate then decides)."""
    d = drive_direction(k2, u1, u2)

    def ok(w):
        vp = peak_velocity(k, k2, st, st2, w * u1, w * u2, x, v, p1, T1, p2, T2, Fh, F_env,
                           M, dt)
        return vp <= 0.0 or margin >= braking_reserve(k, k2, st, st2, x, d * vp, p1, T1,
                                                      p2, T2, e, Me)
    if ok(1.0):
        return 1.0
    lo, hi = 0.0, 1.0
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return lo


def braking_reserve(k, k2, st, st2, x, v, p1, T1, p2, T2, e, Me) -> float:
    r"""``R`` J the tank holds before the valve drives along the motion (module docstring,
    layer 3)::

        R = rho (Mp + Mv+ + Me) v^2/2 + rho max(e sign v, 0) |v| (tau_spool + Ts)
            + cost(spools, tau_spool)

    On the ideal loop the factor on the kinetic energy would be ``rho/(rho+1)`` (the
    actuator brakes ``rho`` times with the human, module docstring); the braking force
    arrives through a lagging, saturated spool, so the human brakes nearly alone at first,
    and the reserve keeps the single chamber's factor ``rho``. Held in both directions of
    motion (the actuator drives both ways).

    ``e`` N the force error, ``Me`` kg the carried inertia (:func:`reserve_inertia`); the last
    term the exergy the lagging spool(s) let in at their estimated openings over
    ``tau_spool``
    (:func:`hold_cost`)."""
    if v == 0.0:
        return 0.0
    rho = k[books.K_RHO]
    lag = k[books.K_LAG]
    M = k[books.K_MP] + max(k[books.K_MV], 0.0) + Me
    r = rho * 0.5 * M * v * v  # not rho/(rho+1): see the docstring
    r += rho * max(e * math.copysign(1.0, v), 0.0) * abs(v) * (lag + k[books.K_PERIOD])
    if lag > 0.0:
        a1, a2 = st[pfs.S_SPOOL], st2[E_SPOOL2]
        if a1 != 0.0 or a2 != 0.0:
            r += max(0.0, hold_cost(k, k2, a1, a2, x, v, p1, T1, p2, T2, lag))
    return r


def pressure_rate_gain(k, u, p, T, V):
    """``dP/dt`` Pa/s one port at opening ``u`` gives an adiabatic chamber of volume ``V``
    m^3 (§3, §4; the volume change apart)."""
    mi, mo, T_in = port_flow(k, u, p, T)
    return k[books.K_GAMMA] * k[books.K_R] * (T_in * mi - T * mo) / V


def command_five_three(k, k2, rate, x, v, p1, T1, p2, T2) -> float:
    """The 5/3 command ``u`` whose flows change ``Fa`` at ``rate`` N/s, or as near as the
    valve allows (the inversion of :func:`amplifier.controllers.force_scaling.five_three_command`,
    over the law's numbers)."""
    A1, A2, g = k[books.K_A1], k2[D_A2], k[books.K_GAMMA]
    a1, a2 = lengths(k, k2, x)
    V1, V2 = A1 * a1, A2 * a2
    c0 = -g * v * (p1 * A1 * A1 / V1 + p2 * A2 * A2 / V2)
    need = rate - c0
    if need == 0.0:
        return 0.0
    side = 1.0 if need > 0.0 else -1.0
    gain = A1 * pressure_rate_gain(k, side, p1, T1, V1) - A2 * pressure_rate_gain(k, -side, p2, T2, V2)
    if gain * side <= 0.0:
        return 0.0
    return side * min(need / gain, 1.0)


def chamber_opening(k, need, p, T) -> float:
    """The opening of one 3-way port passing ``need = gamma R Tf mdot`` W (§3)."""
    T_f = k[books.K_TS] if need > 0.0 else T
    mdot = need / (k[books.K_GAMMA] * k[books.K_R] * T_f)
    return valve.opening_for_flow(mdot, p, T, k[books.K_PS], k[books.K_TS], k[books.K_PATM],
                                  k[books.K_T0], int(k[books.K_VALVE]), k[books.K_C1],
                                  k[books.K_C2], k[books.K_GAMMA], k[books.K_R],
                                  k[books.K_PCR], k[books.K_PSI])


def sum_target(k, k2, st2, ref, p1, p2) -> float:
    """The pressure-sum target ``Sigma*`` Pa: the sum at the first sample, moved the least
    so that both pressures of ``ref`` N with that sum lie in ``[Patm, Ps]``."""
    if not math.isfinite(st2[E_SUM]):
        st2[E_SUM] = p1 + p2
    A1, A2, patm, ps = k[books.K_A1], k2[D_A2], k[books.K_PATM], k[books.K_PS]
    f = ref + patm * k[books.K_AP]                        # = p1 A1 - p2 A2
    # p1 = (f + S A2)/(A1 + A2), p2 = (S A1 - f)/(A1 + A2): both in [patm, ps] for S in
    s_lo = max(((A1 + A2) * patm - f) / A2, ((A1 + A2) * patm + f) / A1)
    s_hi = min(((A1 + A2) * ps - f) / A2, ((A1 + A2) * ps + f) / A1)
    return min(max(st2[E_SUM], s_lo), max(s_lo, s_hi))


def command_dual(k, k2, st2, ref, rate, x, v, p1, T1, p2, T2):
    """``(u1, u2)`` of two 3-way valves: ``A1 dP1/dt - A2 dP2/dt = rate`` N/s and ``dP1/dt +
    dP2/dt = -lambda_s (P1 + P2 - Sigma*)`` (:func:`sum_target`), each chamber's pressure
    rate by its own flow inversion (module docstring, layer 1)."""
    A1, A2, g = k[books.K_A1], k2[D_A2], k[books.K_GAMMA]
    rs = -k2[D_SUM_GAIN] * (p1 + p2 - sum_target(k, k2, st2, ref, p1, p2))
    r1 = (rate + A2 * rs) / (A1 + A2)
    r2 = (A1 * rs - rate) / (A1 + A2)
    a1, a2 = lengths(k, k2, x)
    V1, V2 = A1 * a1, A2 * a2
    u1 = chamber_opening(k, V1 * r1 + g * p1 * A1 * v, p1, T1)
    u2 = chamber_opening(k, V2 * r2 - g * p2 * A2 * v, p2, T2)
    return u1, u2


def advance_spools(k, k2, st, st2, u1, u2, dt) -> None:
    """Advance the estimated spool openings (first-order lag, §3) over a hold ``dt`` s."""
    pfs.advance_spool(k, st, u1, dt)
    advance_rod_spool(k, k2, st2, u1, u2, dt)


def tank_update(k, k2, st, t, x, v, p1, T1, p2, T2, Fh, Fe) -> float:
    """Book the sample in the joint-exergy tank; return ``G`` J."""
    s = ((k[books.K_RHO] + 1.0) * Fh + Fe) * v  # the supply rate W (docs/physics.md §6)
    st[books.T_S_LAST] = s
    books.supply_add(st, 0, t, s)
    b = books2(k, k2, x, v, p1, T1, p2, T2)
    st[books.T_T_LAST] = t
    st[books.T_BOOKS_LAST] = b
    st[books.T_V_LAST] = v
    return books.tank_book(st, b)


def double_law(k, k2, st, st2, t, x, v, p1, T1, p2, T2, Fh, Fe) -> float:
    """The cap-side (or 5/3) command at the sample; the rod side's command is left in
    ``st2[E_U2]`` (dual_three_way). ``T1`` nan: ambient assumed; ``T2`` is ambient (not
    measured). The layers of the module docstring, in the order of
    :func:`amplifier.controllers.passive_force_scaling.passive_law`."""
    T0 = k[books.K_T0]
    T1 = T1 if math.isfinite(T1) else T0
    T2 = T2 if math.isfinite(T2) else rod_temperature(k, k2, st2, t, x, p2)
    Mp, Mv, rho = k[books.K_MP], k[books.K_MV], k[books.K_RHO]
    A1, A2 = k[books.K_A1], k2[D_A2]
    lo, hi = base.force_range_double(k[books.K_PATM], A1, A2, k[books.K_PS])
    K_h = books.slope_update(st, pfs.S_STIFFNESS, k[pfs.K_MEMORY], 1e-12, t, x, Fh)
    Me = books.slope_update(st, pfs.S_INERTIA, k[pfs.K_MEMORY], 1e-12, t, v, Fe)
    tau = pfs.lag_time(k)
    # the carried inertia kg, fitted from Fe against the acceleration, a wall apart, and
    # held where the fit says less (a wall in contact), as the single chamber's prediction
    M_fit = books.inertia_update(st, pfs.S_ENV, k[pfs.K_MEMORY], t, x, v, Fe)
    Mi = max(M_fit, st[pfs.S_MI_HELD] * k[pfs.K_HOLD_DECAY])
    st[pfs.S_MI_HELD] = Mi
    rho_loop = pfs.loop_amplification(k, K_h, Mp + max(Mv, 0.0) + Mi, tau)
    st2[E_RHO_LOOP] = rho_loop
    target = min(max(base.amplified_force(Mp, Mv, rho_loop, Fh, Fe) + k[pfs.K_OFFSET], lo), hi)
    b = k[pfs.K_LAG_DAMPING] * rho_loop * K_h * tau
    st[pfs.S_DAMPING] = b
    ref = min(max(target - b * v, lo), hi)
    # derated: the reference moved from the target at the nominal rho by more than 5 % + 1 N
    # (the lag damper, or the loop's lowered amplification)
    nominal = (target if rho_loop == rho else
               min(max(base.amplified_force(Mp, Mv, rho, Fh, Fe) + k[pfs.K_OFFSET], lo), hi))
    derated = abs(ref - nominal) > 0.05 * abs(nominal) + 1.0
    st[pfs.S_REF] = ref
    dref = pfs.reference_rate(k, st, ref, t)
    # the force-error dynamics de/dt = dref - Lambda e - beta v (docs/physics.md §6)
    e = force_error(k, k2, st, p1, p2)
    a1, _ = lengths(k, k2, x)
    phi = A1 * (k[books.K_GAMMA] - 1.0) * (T0 - T1) / (A1 * a1)
    lam0 = k[pfs.K_FORCE_GAIN]
    lam = lam0 + k[pfs.K_KAPPA] * phi * phi
    period = k[books.K_PERIOD]
    if period > 0.0:
        lam = min(lam, max(lam0, 1.0 / period))
    beta = k[pfs.K_BETA]
    # the delay budget of the single chamber's servo (docs/controllers.md, "Layer 1"):
    # Lambda (Ts/2 + tau_spool) <= c, beta scaled with it while the tank books the error
    delay = 0.5 * period + k[books.K_LAG]
    if delay > 0.0 and k[pfs.K_DELAY_BUDGET] > 0.0:
        cap = k[pfs.K_DELAY_BUDGET] / delay
        lam = min(lam, cap)
        if cap < lam0 and k[pfs.K_TANK] != 0.0:
            beta = beta * cap / lam0
    rate = dref - lam * e - beta * v
    if k2[D_CONFIG] == 2.0:
        u1, u2 = command_dual(k, k2, st2, ref, rate, x, v, p1, T1, p2, T2)
    else:
        u1 = command_five_three(k, k2, rate, x, v, p1, T1, p2, T2)
        u2 = -u1
    ee = pfs.error_energy(k, e)
    st[pfs.S_EE] = ee
    st[pfs.S_N] += 1.0
    st[pfs.S_E2] += e * e
    st[pfs.S_EE_MAX] = max(st[pfs.S_EE_MAX], ee)
    if k[pfs.K_TANK] != 0.0:
        if st[pfs.S_N] == 1.0:
            st[books.T_INITIAL] = k[pfs.K_TANK_INITIAL] + 0.5 * Mv * v * v
        G = tank_update(k, k2, st, t, x, v, p1, T1, p2, T2, Fh, Fe)
        st[pfs.S_X_LAST], st[pfs.S_P_LAST], st[pfs.S_TT_LAST] = x, p1, T1
        st2[E_P2_LAST], st2[E_T2_LAST] = p2, T2
        st2[E_G_MAX] = max(st2[E_G_MAX], G)
        dt = books.hold_period(k)
        allowance = stored_allowance(k2, st, st2)
        Mr = max(reserve_inertia(Mi, M_fit, Me), k[pfs.K_CARRIED_MAX])
        d = drive_direction(k2, u1, u2)
        v_last, t_last = st[pfs.S_V_LAST], st[pfs.S_T_LAST]
        st[pfs.S_V_LAST], st[pfs.S_T_LAST] = v, t
        # the motion's prediction (peak_velocity): the carried inertia's reaction Mi dv/dt
        # taken out of Fe
        acc = (v - v_last) / (t - t_last) if math.isfinite(v_last) and t > t_last else 0.0
        F_env = Fe + Mi * acc
        M_m = Mp + max(Mv, 0.0) + Mi
        if k[pfs.K_BRAKING] != 0.0 and d * v < 0.0:
            # a braking command: the velocity the motion reaches along the command's drive
            # once it turns over, the command held and then every port shut
            v_p = peak_velocity(k, k2, st, st2, u1, u2, x, v, p1, T1, p2, T2, Fh, F_env,
                                M_m, dt)
            st[pfs.S_PEAK_MAX] = max(st[pfs.S_PEAK_MAX], v_p)
            if v_p > 0.0:
                # a braking command that turns the motion over launches the load the other
                # way: only as far as the margin G + Mp v^2/2 + W_ex2 pays its braking back
                margin = margin_level(k, k2, st, allowance)
                if margin < braking_reserve(k, k2, st, st2, x, d * v_p, p1, T1, p2, T2, e, Mr):
                    w = turnover_limit(k, k2, st, st2, u1, u2, x, v, p1, T1, p2, T2, e, Fh,
                                       F_env, M_m, Mr, dt, margin)
                    u1, u2 = w * u1, w * u2
                    st[pfs.S_N_REVERSAL] += 1.0
                    derated = True
        R = (braking_reserve(k, k2, st, st2, x, v, p1, T1, p2, T2, e, Mr)
             if k[pfs.K_BRAKING] != 0.0 else 0.0)
        if k[pfs.K_BRAKING] != 0.0 and k[pfs.K_PEAK] != 0.0 and d * v > 0.0:
            # a command that drives along the motion: the reserve at the peak velocity its
            # motion reaches, the command held and then every port shut (peak_prediction)
            v_p = peak_velocity(k, k2, st, st2, u1, u2, x, v, p1, T1, p2, T2, Fh, F_env,
                                M_m, dt)
            st[pfs.S_PEAK_MAX] = max(st[pfs.S_PEAK_MAX], v_p)
            if v_p > abs(v):
                R = max(R, braking_reserve(k, k2, st, st2, x, d * v_p, p1, T1, p2, T2, e, Mr))
        st[pfs.S_RESERVE] = R
        st[pfs.S_RESERVE_MAX] = max(st[pfs.S_RESERVE_MAX], R)
        # the gate prices the command through the lagging spools (lagged_cost)
        lagged = k[books.K_LAG] > 0.0
        s1 = st[pfs.S_SPOOL] if lagged else math.nan
        s2 = st2[E_SPOOL2] if lagged else math.nan
        g1, g2 = gate(k, k2, st, u1, u2, t, x, v, p1, T1, p2, T2, Fh, Fe, dt, R,
                      allowance, s1, s2, True)
        derated = derated or g1 != u1 or g2 != u2
        u1, u2 = g1, g2
        st[pfs.S_STORAGE] = G - 0.5 * Mv * v * v
    else:
        st[pfs.S_STORAGE] = ee
    st2[E_U2] = u2
    rod_hold_start(k, k2, st2, u1, u2, p2, T2)
    advance_spools(k, k2, st, st2, u1, u2, books.hold_period(k))
    if max(abs(u1), abs(u2)) >= 1.0:
        st[pfs.S_N_SAT] += 1.0
    if derated:
        st[pfs.S_N_DERATED] += 1.0
    return u1


def level_at(k, k2, st, t, x, v, p1, T1, p2, T2):
    """``(G J, v m/s)`` for reporting the storage at the state between samples
    (:func:`amplifier.controllers.books.exergy_level_at` on the joint books)."""
    if not math.isfinite(st[books.T_LEVEL]):
        return st[books.T_INITIAL], v
    if t <= st[books.T_T_LAST]:
        st[books.T_REF_BOOKS] = books2(k, k2, x, v, p1, T1, p2, T2)
        st[books.T_REF_T] = st[books.T_T_LAST]
        return st[books.T_LEVEL], st[books.T_V_LAST]
    ref = (st[books.T_REF_BOOKS] if st[books.T_REF_T] == st[books.T_T_LAST]
           else st[books.T_BOOKS_LAST])
    return (st[books.T_LEVEL] + st[books.T_S_LAST] * (t - st[books.T_T_LAST])
            - (books2(k, k2, x, v, p1, T1, p2, T2) - ref)), v


def double_storage(k, k2, st, st2, t, x, v, p1, T1, p2, T2) -> float:
    """``G - Mv v^2/2`` J (``Ee`` without the tank), as
    :func:`amplifier.controllers.passive_force_scaling.passive_storage` on the joint books."""
    if k[pfs.K_TANK] != 0.0 and st[pfs.S_N] > 0.0:
        T0 = k[books.K_T0]
        T1 = T1 if math.isfinite(T1) else T0
        if not math.isfinite(T2):
            T2 = rod_temperature_at(k, k2, st2, t, x, p2)
        if (t <= st[books.T_T_LAST] and x == st[pfs.S_X_LAST] and v == st[books.T_V_LAST]
                and p1 == st[pfs.S_P_LAST] and T1 == st[pfs.S_TT_LAST]
                and p2 == st2[E_P2_LAST] and T2 == st2[E_T2_LAST]
                and math.isfinite(st[books.T_LEVEL])):
            # the state the sample measured, as the single chamber's storage
            return books.level_at_sample(st) - 0.5 * k[books.K_MV] * v * v
        G, vv = level_at(k, k2, st, t, x, v, p1, T1, p2, T2)
        return G - 0.5 * k[books.K_MV] * vv * vv
    return st[pfs.S_STORAGE]


def tank_gate(k, k2, st, st2, t, x, v, p1, T1, p2, Fh, Fe, u1, u2):
    """A wrapper's joint-exergy tank (:mod:`amplifier.controllers.energy_tank` on the double-acting
    actuator): book the sample in ``G = G(0) + integral of s - [Mp v^2/2 + W_ex2]`` and gate
    the inner controller's command ``(u1, u2)`` with :func:`gate` (no braking reserve);
    return ``(u1, u2)``. ``st`` holds the tank's ``T_*``, ``st2`` the ``E_*`` (the rod
    side's temperature observer); ``T1`` nan: ambient assumed."""
    T0 = k[books.K_T0]
    T1 = T1 if math.isfinite(T1) else T0
    T2 = rod_temperature(k, k2, st2, t, x, p2)
    tank_update(k, k2, st, t, x, v, p1, T1, p2, T2, Fh, Fe)
    dt = books.hold_period(k)
    u1, u2 = gate(k, k2, st, u1, u2, t, x, v, p1, T1, p2, T2, Fh, Fe, dt, 0.0)
    st2[E_U2] = u2
    rod_hold_start(k, k2, st2, u1, u2, p2, T2)
    advance_rod_spool(k, k2, st2, u1, u2, dt)
    return u1, u2


def tank_level(k, k2, st, st2, t, x, v, p1, T1, p2) -> float:
    """``G - Mv v^2/2`` J of :func:`tank_gate`'s tank at the state (extrapolated between
    samples, :func:`level_at`)."""
    T0 = k[books.K_T0]
    T1 = T1 if math.isfinite(T1) else T0
    G, vv = level_at(k, k2, st, t, x, v, p1, T1, p2, rod_temperature_at(k, k2, st2, t, x, p2))
    return G - 0.5 * k[books.K_MV] * vv * vv


# ------------------------------------------------------------------ the law module
# (amplifier.controllers.protocol): what the compiled loop runs on the double-acting
# actuator. Its numbers are the single chamber's ``K_*`` followed by ``D_*`` (``k[pfs.N_K:]``),
# its state the single chamber's ``S_*`` followed by ``E_*`` (``st[pfs.N_S:]``).


def sample(k, st, m, cmd) -> None:
    """The control sample: :func:`double_law`; the rod side's command of dual_three_way in
    ``cmd[C_U2]`` (five_three leaves it to the protocol's ``-u``)."""
    k2, st2 = k[pfs.N_K:], st[pfs.N_S:]
    cmd[C_U] = double_law(k, k2, st, st2, m[M_T], m[M_X], m[M_V], m[M_P], m[M_TEMP], m[M_P2],
                          m[M_TEMP2], m[M_FH], m[M_FE])
    if k2[D_CONFIG] == 2.0:
        cmd[C_U2] = st2[E_U2]


def storage(k, st, m) -> float:
    """:func:`double_storage` J at the state ``m``."""
    return double_storage(k, k[pfs.N_K:], st, st[pfs.N_S:], m[M_T], m[M_X], m[M_V], m[M_P],
                          m[M_TEMP], m[M_P2], m[M_TEMP2])


def reference(k, st) -> float:
    """The force reference N of the last sample."""
    return st[pfs.S_REF]


def set_offset(k, force) -> None:
    """The force N a wrapper adds to the reference."""
    k[pfs.K_OFFSET] = force
