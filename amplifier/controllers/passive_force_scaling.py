r"""``passive_force_scaling``: force scaling with passive force-error dynamics and an exergy tank.

Two layers (docs/controllers.md has the same derivation with the measured results):

1. a *tracking* layer, the force-error design of docs/physics.md §6 realised by backstepping on
   the valve flow, which is passive on the nominal model (adiabatic, exact valve, fast
   sampling) and degrades gracefully (input-to-state) under heat transfer and valve error;
2. a *passivity* layer, the exergy tank of docs/physics.md §6a, kept from measured signals,
   which throttles valve filling when the tank nears empty and so makes the amplifier
   passive by construction whatever the heat transfer, the saturation and the sampling.

Derivation of the tracking layer
--------------------------------
Plant (docs/physics.md §4-5): ``Mp dv/dt = Fa + Fh + Fe (+ Ff)``, ``Fa = P A1 - Patm Ap`` and, with
valve flow ``mdot`` entering at ``Tf`` (``Ts`` in from the supply, ``T`` out), heat ``Q``::

    dP/dt = gamma R Tf mdot / V - gamma P A1 v / V + (gamma - 1) Q / V,    V = A1 (L0 + x)

Target: ``ML dv/dt = (rho+1) Fh + Fe``, ``ML = Mp + Mv``. The actuator force that realises it
is ``Fa* = (Mp/ML) ((rho+1) Fh + Fe) - Fh - Fe``; with the force error ``e = Fa - Fa*``::

    ML dv/dt = (rho+1) Fh + Fe + (ML/Mp) e        =>   d/dt (ML v^2/2) = s + (ML/Mp) e v

with ``s = ((rho+1) Fh + Fe) v``. The cross term ``(ML/Mp) e v`` is the power the force error
feeds into the locked system. Backstepping: choose the flow so that, on the model,

    de/dt = A1 dP/dt - dFa*/dt = -Lambda e - beta v,     Lambda = lambda + kappa phi^2 + kappa_v psi^2

i.e. (flow inversion of the adiabatic pressure equation)::

    gamma R Tf mdot = (V/A1) (dFa*/dt - Lambda e - beta v) + gamma P A1 v

and the valve opening that passes ``mdot`` (the nominal valve model, saturated at [-1, 1]).
With the storage

    S6 = ML v^2/2 + Ee,        Ee = (ML / (Mp beta)) e^2 / 2

    dS6/dt = s + (ML/Mp) e v + (ML/(Mp beta)) e (-Lambda e - beta v) = s - (ML/(Mp beta)) Lambda e^2 <= s

so the design is passive with ``c^2 = S6(0)``. Unmodelled heat transfer ``Q = Kh (T0 - T)``
adds ``phi Kh`` to ``de/dt``, regressor ``phi = A1 (gamma-1) (T0 - T)/V``; a multiplicative
valve error ``delta`` (flow ``(1+delta)`` times the model's) adds ``delta psi``, regressor
``psi = A1 gamma R Tf mdot / V`` (the nominal flow's force rate, N/s). The nonlinear-damping
terms turn both into bounded residuals (complete the squares)::

    dS6/dt <= s - (ML/(Mp beta)) [lambda e^2 - Kh^2/(4 kappa) - delta^2/(4 kappa_v)]

which is input-to-state stability, not passivity: a constant power leak the tank must pay.
``beta v`` is a built-in damper of about ``1.5 beta/lambda`` N s/m (docs/physics.md §6): passivity
of this layer is paid for in tracking.

What a real controller cannot do exactly, it approximates: ``dFa*/dt`` is the (optionally
filtered) backward difference of ``Fa*`` between samples, ``Fa*`` is clipped to the force
range the valve can reach (``[Patm (A1 - Ap), Ps A1 - Patm Ap]``), the damping rate is
capped at ``1/Ts`` (docs/physics.md §6: ``Lambda Ts`` must stay below about 1.5), and the valve
saturates. Each breaks the identity above, hence the second layer. The error also decays
late, half a hold and the spool's lag ``d = Ts/2 + tau_spool`` s: ``de/dt = -Lambda e(t -
d)`` rings for ``Lambda d > 1/e``, so ``Lambda`` is capped at ``c/d`` (config
``delay_budget``, ``c = 0.15``) and, with the tank on (whose books do not depend on
``beta``), ``beta`` scaled by the same factor so the felt damper ``beta/Lambda`` stays
(docs/controllers.md, "Delay budget").

The passivity layer
-------------------
``G(t) = G(0) + integral of s - [Mp v^2/2 + W_ex](0..t)``
(:func:`amplifier.controllers.books.exergy_update`, :func:`amplifier.controllers.books.exergy_gate`)
from the sampled ``s`` (trapezoid), the measured ``v`` and the exergy of the measured
``x, p, T``. ``S_A = Mp v^2/2 + W_ex + G`` has ``dS_A/dt = s`` exactly, whatever the heat
transfer, and ``dG/dt = rho Fh v - Ff v - Pi_flow - Q (1 - T0/T)``: friction and heat only
credit it, the valve moves exergy between ``G`` and ``W_ex``, and besides the valve only a
human force against the motion (``rho Fh v < 0``) drains it. Before each hold interval the
gate predicts the exergy the command would let in (the nominal valve along the adiabatic
chamber, :func:`amplifier.controllers.books.hold_cost`) and throttles the filling so the level stays
above a reserve (``tank_reserve`` plus a running bound on the trapezoid's error); a
command whose cost bound (:func:`amplifier.controllers.books.hold_cost_bound`, the supply air's flow
exergy times the choked flow of the opening) the tank affords passes without the
prediction, which could not have refused it. It never
vents more than the servo asks unless the books are sure the tank is empty (venting with
``Ap = A1`` always credits it), and it lets the servo fill while the machine is pushed back
against the human (``v < 0``, ``Fh > 0``): there throttling would let the load come back
harder onto the human, whose power counts ``rho + 1`` times in ``s``.

What is proved and what is not. ``G >= 0`` implies passivity with ``c^2 = S_A(0)``, and the
valve alone can never empty the tank past the gate. The human port can (``rho Fh v < 0``
when the human decelerates a load the machine accelerated, or holds one the machine lets
come back): no valve action removes that drain at once, which is why the §6 layer's
damper (``beta v``, slowing every motion the machine drives) matters as much as the gate.
The guarantee is therefore by construction against the valve, the heat transfer and the
environment, and measured, not proved, against the human port (docs/controllers.md, "The
invariant, its assumptions and what is proved").

The braking reserve
-------------------
What the gate can do against the human port is not let the motion build beyond what the
tank can pay back (docs/physics.md §6b). While the machine drives the motion (``v > 0``:
the single chamber pushes along ``+x`` and cannot brake it), the human brakes it alone, and
the tank pays ``rho`` times what the human absorbs: the kinetic energy of the machine and
of the load it carries, the push the chamber keeps up while it vents (the force error
above the target over ``tau_spool + Ts``), and the exergy the lagging spool still lets in
after the command closes (the controller integrates its own command through the
configured lag). Where the human resists that motion (``Fh < 0``) the human absorbs the
air's push all along it, not only the kinetic energy at its peak: the reserve is at least
``rho`` times the predicted absorbed work (:func:`motion_prediction`). The gate holds that
reserve, :func:`braking_reserve`, on top of ``tank_reserve`` before it lets the valve fill
while the motion goes along ``+x`` (config ``braking_reserve``, default on).

The reserve is evaluated at the velocity the motion *reaches*, not the one measured
(config ``peak_prediction``, default on; :func:`peak_velocity`): the command held for the
next hold interval, then a full vent, through the spool's configured lag, along the
nominal adiabatic chamber and the motion under the held human and environment forces,
until the chamber no longer drives the motion by itself. At low control rates, with a
heavy load or a lagging spool, the air already in the chamber keeps pushing for far longer
than a hold (a full vent takes tens of milliseconds), and a load the human pushes back
(``v < 0``) turns over within it. Where that turnover's reserve exceeds the margin
``G + Mp v^2/2 + W_ex`` (what the "pushed back" rule relies on), the rule no longer holds:
the valve fills only as far as the motion does not turn over beyond what the margin pays
back (:func:`turnover_limit`, bisection), and if even a closed valve turns it over the gate
decides (it vents). That turnover is priced with the fitted carried inertia where the
``(v, Fe)`` slope says less (it reads 0 kg while the load sinks onto the human), and
predicted twice: as above, and with the carried inertia's reaction taken out of ``Fe`` at
the sample's own acceleration (:func:`turnover_prediction`; the last interval's lags a
filling that has begun to lift the load); the filling is the smaller of the two limits,
none where only the second finds that even a closed valve turns the motion over. Where
the air drives the motion by itself (``v > 0``, ``Fa + F_env > 0``) and the tank does not
hold the reserve, the valve vents fully: the motion is not amplified beyond what the tank
pays back. Reported: ``braking_peak_velocity_max`` m/s and
``tank_turnover_fraction`` (share of samples where the rule was withdrawn). The
prediction integrates the carried inertia fitted from ``Fe`` against the acceleration, a
wall's stiffness and damping fitted apart (:func:`amplifier.controllers.books.inertia_update`),
held where the fit says less (:data:`INERTIA_HOLD`); reported as
``braking_inertia_final`` kg. Where the gate would vent beyond the servo's command (the
level ``G`` below zero) but the margin ``G + Mp v^2/2 + W_ex`` covers the reserve, it
does not: the level is low because the "pushed back" rule moved exergy into the chamber,
where it carries the load, and venting it lets the load down onto the human without
raising the margin (``tank_margin_kept_fraction``).
The braking reserve's own inertia is estimated on line from
``dFe = -Me dv`` (:func:`amplifier.controllers.books.slope_update` of ``(v, Fe)``). Reported:
``braking_reserve_max`` J, ``braking_reserve_final`` J (over the samples where the reserve
is evaluated: a filling command, or one a later rule reads it for, :func:`lazy_reserve`)
and ``tank_braking_held_fraction`` (the share of samples where the reserve, and only it,
put the level the gate may spend below zero: filling shut).

The lag damper
--------------
The realised force trails its reference by about ``tau = tau_spool + Ts + 1/lambda`` (the
spool lag the plant is configured with, one hold interval, the servo's time constant):
``Fa(t) ~ Fa*(t - tau) ~ Fa* - tau dFa*/dt``. A human whose force falls as the machine
moves (an arm of stiffness ``K_h``: ``dFh/dt ~ -K_h v`` along the motion the machine makes)
then leaves a force error ``e ~ rho K_h tau v`` in phase with the velocity, and the cross
term of docs/physics.md §6, ``(ML/Mp) e v ~ rho K_h tau v^2``, is generated power: the
loop amplified ``rho + 1`` times rings, and the human brakes what the machine drove (the
tank's human-port drain of docs/physics.md §6b). The reference therefore carries a damper::

    Fa_ref = clip(Fa* - b v),     b = s_b rho K_h tau

with ``K_h`` estimated on line (least squares of ``dFh = -K_h dx`` with forgetting,
:func:`amplifier.controllers.books.slope_update` of ``(x, Fh)``) and the safety factor ``s_b`` (config
``lag_damping``, default 4) covering what the first-order estimate misses (saturation,
the hold's staircase). With ``b >= rho K_h tau`` the lag's power ``rho K_h tau v^2`` is
paid by the damper's ``b v^2``. The damper costs amplification where it acts: the share of
samples where it (or the gate) moved the reference by more than 5 % + 1 N is reported as
``derated_fraction``. It does not make the design passive by construction: a force target
out of reach (``rho Fh`` above ``Ps A1 - Patm Ap``, or below the floor) with the motion
reversing still generates, and the damper itself is a delayed velocity feedback
(docs/controllers.md has the measured campaign).

The loop's amplification
------------------------
That delayed feedback is a negative inertia ``b tau = s_b rho K_h tau^2``: the amplified
arm and the load ``M`` make a spring-mass closed through ``tau``, stable only while ``rho
K_h tau^2 / M`` is small. Where it exceeds ``X_max`` (``loop_limit``) the target and
the damper are built with ``rho_loop = X_max M / (K_h tau^2) < rho``
(:func:`loop_amplification`, the double-acting law's rule; ``M`` with the carried inertia
of the braking reserve's prediction, and not before one ``stiffness_memory`` has passed
since the first sample); the tank and the braking reserve keep the nominal ``rho``, and
the lowered amplification counts as derated. Reported: ``loop_amplification_final`` and
``loop_limited_fraction``. Beyond the limit no damper helps: the loop rings at the
supply's limit, the lag damper driving the reference there on every downstroke.

Storage reported to the monitor: ``storage() = G - Mv v^2/2``, which is the tank level
``E = G - Ee - Mv v^2/2`` plus the error energy ``Ee``: the monitor's ``S = ML v^2/2 + W_ex +
storage()`` is then exactly ``S_A``, the full design storage, and
``S - integral of s`` stays at ``c^2 = S(0)`` up to the quadrature error. ``tank_initial``
(default 0 J) is ``storage(0)``: with 0 the verdict uses the same ``c^2`` as a controller
without storage (``force_scaling``). With ``tank: false`` the gate is off and
``storage() = Ee``: the monitor's ``S = S6 + W_ex``.
"""

from __future__ import annotations

import math
import sys
from typing import Literal

import numpy as np
from pydantic import Field

from amplifier.envelope import Envelope
from amplifier.physics import mechanics, valve
from amplifier.schema import Strict, unit
from amplifier.controllers import base, books, protocol
from amplifier.controllers.base import Controller, Measurement, PlantInfo
from amplifier.controllers.signals import C_U, M_FE, M_FH, M_P, M_T, M_TEMP, M_V, M_X

# The law's numbers: the plant and tank numbers of amplifier.controllers.books (K_RHO is rho, K_MV
# Mv kg, K_RESERVE tank_reserve J, K_SAFETY the gate's factor safety), then
# lambda 1/s, beta N/m, kappa m^2/(K^2 s), kappa_v s/N^2, the feed-forward filter s, tank
# (1 on), tank_initial J, s_b, braking_reserve (1 on), stiffness_memory s, the wrapper's
# force offset N.
(K_FORCE_GAIN, K_BETA, K_KAPPA, K_KAPPA_V, K_FF_FILTER, K_TANK, K_TANK_INITIAL,
 K_LAG_DAMPING, K_BRAKING, K_MEMORY, K_OFFSET) = range(books.N_TANK_K, books.N_TANK_K + 11)
# appended: the servo's delay budget c (Lambda (Ts + tau_spool) <= c; 0: off)
K_DELAY_BUDGET = books.N_TANK_K + 11
# appended: the braking reserve at the predicted peak velocity (1 on, 0: at the measured one)
K_PEAK = books.N_TANK_K + 12
# appended: the bounds W per unit opening of the exergy the valve can let in, filling and
# venting (books.flow_exergy_bounds: the gate passes a command they clear unpredicted)
K_FILL_RATE = books.N_TANK_K + 13
K_VENT_RATE = books.N_TANK_K + 14
# appended: the held inertia's decay per hold interval, exp(-dt / (INERTIA_HOLD memory))
K_HOLD_DECAY = books.N_TANK_K + 15
# appended: X_max, the largest rho K_h tau^2 / M the amplified loop is run at (0: off;
# loop_amplification)
K_LOOP_LIMIT = books.N_TANK_K + 16
# appended: 1 where the law takes the velocity from the measured position (measured_velocity)
K_VELOCITY_FROM_X = books.N_TANK_K + 17
# appended: the declared largest carried mass kg (envelope.carried_mass_max): the double-acting
# braking reserve prices the kinetic energy with it (passive_double.braking_reserve)
K_CARRIED_MAX = books.N_TANK_K + 18
N_K = books.N_TANK_K + 19
# The law's state: the exergy tank of amplifier.controllers.books (T_*), then Fa_ref N and its time s
# at the last sample, dFa_ref/dt N/s, the storage J booked at the last sample, samples,
# saturated samples, sum e^2 N^2, largest and last Ee J, the lag damper b N s/m, derated
# samples, the estimated spool opening, the braking reserve J (last, largest), the force
# reference N; then the forgetting slopes K_h (x, Fh) and Me (v, Fe).
(S_REF_PREV, S_T_PREV, S_DREF, S_STORAGE, S_N, S_N_SAT, S_E2, S_EE_MAX, S_EE, S_DAMPING,
 S_N_DERATED, S_SPOOL, S_RESERVE, S_RESERVE_MAX, S_REF) = range(books.N_TANK_S,
                                                                books.N_TANK_S + 15)
S_STIFFNESS = books.N_TANK_S + 15
S_INERTIA = S_STIFFNESS + books.N_SLOPE
# appended: the predicted peak velocity m/s (last, largest), samples where the predicted
# reversal withdrew the "pushed back" rule
S_PEAK = S_INERTIA + books.N_SLOPE
S_PEAK_MAX = S_PEAK + 1
S_N_REVERSAL = S_PEAK + 2
# appended: the last sample's v m/s and t s (the acceleration's backward difference)
S_V_LAST = S_PEAK + 3
S_T_LAST = S_PEAK + 4
# appended: the carried-inertia estimate of the motion's prediction (books.inertia_update)
S_ENV = S_PEAK + 5
S_MI_HELD = S_ENV + books.N_INERTIA
# appended: samples where the margin kept the air the gate would have vented
S_N_KEPT = S_MI_HELD + 1
# appended: the last sample's measured x m, p Pa and T K (ambient if not measured): the
# monitor's storage at that sample reuses the sample's books (passive_storage)
S_X_LAST = S_N_KEPT + 1
S_P_LAST = S_N_KEPT + 2
S_TT_LAST = S_N_KEPT + 3
# appended: the amplification the delayed loop ran at at the last sample (loop_amplification)
# and samples where it was lowered below rho
S_RHO_LOOP = S_N_KEPT + 4
S_N_LOOP = S_N_KEPT + 5
# appended: the first sample's time s (nan before it)
S_T0 = S_N_KEPT + 6
# appended: the last two samples' measured positions m and times s (measured_velocity; nan
# before them)
S_XV_X = S_N_KEPT + 7
S_XV_T = S_N_KEPT + 8
S_XV_X2 = S_N_KEPT + 9
S_XV_T2 = S_N_KEPT + 10
N_S = S_N_KEPT + 11


INERTIA_HOLD = 10.0
"""The carried-inertia estimate of the prediction is held, decaying over this many
``stiffness_memory`` times, where the fit says less (a wall in contact, a motion at rest)."""


class PassiveForceScalingConfig(Strict):
    """Keys of the ``passive_force_scaling`` controller."""

    type: Literal["passive_force_scaling"]
    rho: float = unit("1", "force amplification: the machine adds rho times the human force",
                      default=5.0, ge=0.0, allow_inf_nan=False)
    virtual_mass: float = unit("kg", "virtual inertia Mv added to Mp (may be negative, Mp + Mv > 0)",
                               default=0.0, allow_inf_nan=False)
    force_gain: float = unit("1/s", "lambda: decay rate of the force error e = Fa - Fa*",
                             default=150.0, gt=0.0, allow_inf_nan=False)
    velocity_coupling: float = unit("N/m", "beta in de/dt = -lambda e - beta v; error energy "
                                    "(ML/(Mp beta)) e^2/2", default=2.0e3, gt=0.0,
                                    allow_inf_nan=False)
    heat_damping: float = unit("m^2/(K^2 s)", "kappa: nonlinear damping -kappa phi^2 e for "
                               "unmodelled heat transfer, phi = A1 (gamma-1) (T0-T)/V",
                               default=0.005, ge=0.0, allow_inf_nan=False)
    valve_damping: float = unit("s/N^2", "kappa_v: nonlinear damping -kappa_v psi^2 e for valve-"
                                "model error, psi = A1 gamma R Tf mdot / V", default=1.0e-6,
                                ge=0.0, allow_inf_nan=False)
    feedforward_filter: float = unit("s", "time constant of the filter on the backward "
                                     "difference of Fa* (0: none)", default=0.0, ge=0.0,
                                     allow_inf_nan=False)
    tank: bool = unit("-", "keep the exergy tank and gate the valve with it", default=True)
    tank_initial: float = unit("J", "initial storage the tank reports (adds to c2 one for one)",
                               default=0.0, ge=0.0, allow_inf_nan=False)
    tank_reserve: float = unit("J", "level the gate keeps in reserve (noise, delay, prediction "
                               "error), on top of the quadrature-error bound", default=0.02,
                               ge=0.0, allow_inf_nan=False)
    lag_damping: float = unit("1", "safety factor s_b of the lag damper b = s_b rho K_h tau "
                              "(0: no damper; see the module docstring)", default=4.0, ge=0.0,
                              allow_inf_nan=False)
    braking_reserve: bool = unit("-", "hold in the tank, before filling while the machine "
                                 "drives the motion (v > 0), what the human's braking and the "
                                 "lagging spool will cost it (docs/physics.md §6b)", default=True)
    peak_prediction: bool = unit("-", "evaluate the braking reserve at the velocity the "
                                 "motion reaches before the chamber can have vented (the "
                                 "command held one interval, then a full vent), and withdraw "
                                 "the pushed-back rule where that motion turns over "
                                 "(docs/physics.md §6b)", default=True)
    delay_budget: float = unit("1", "c: the servo's decay rate Lambda is capped at c / (Ts/2 + "
                               "tau_spool), half the hold interval and the spool's configured "
                               "lag "
                               "(0: no cap; docs/controllers.md)", default=0.15, ge=0.0,
                               allow_inf_nan=False)
    stiffness_memory: float = unit("s", "forgetting time of the estimate K_h of the human's "
                                   "stiffness -dFh/dx", default=0.3, gt=0.0, allow_inf_nan=False)
    safety: float = unit("1", "factor the exergy gate charges on the predicted cost of a "
                         "filling (and divides a predicted credit by): the margin for the "
                         "prediction's model error", default=1.5, ge=1.0, allow_inf_nan=False)
    start_allowance: float = unit("1", "alpha, double-acting only: the share of the machine's "
                                  "own storage Mp v^2/2 + W_ex2 the gate may spend below an "
                                  "empty tank until the tank has held as much itself (0: none; "
                                  "docs/controllers.md)", default=0.3, ge=0.0, lt=1.0,
                                  allow_inf_nan=False)
    loop_limit: float = unit("1", "X_max: the largest rho K_h tau^2 / M (arm stiffness K_h, "
                             "the loop's delay tau, the moving mass M) the amplified loop is run "
                             "at; above it the target is built with a lower rho (0: no limit; "
                             "docs/controllers.md)", default=0.5, ge=0.0, allow_inf_nan=False)
    envelope: Envelope = Field(Envelope(), description=(
        "the operating envelope the law's passivity was measured in (amplifier/envelope.py; "
        "docs/controllers.md): report.json says whether a run stays inside it"))
    velocity: Literal["position", "sensor"] = unit(
        "-", "the velocity the carried inertia is fitted on: the derivative of the measured "
        "position (position: a velocity sensor's noise does not enter the fit) or the "
        "velocity sensor", default="position")




def passive_reset(k, st) -> None:
    """Forget all the law's state (``st``, ``S_*`` and the tank's ``T_*``)."""
    books.tank_reset(st, 0.0)
    for i in range(books.N_TANK_S, N_S):
        st[i] = 0.0
    st[S_REF_PREV] = math.nan
    st[S_T_PREV] = math.nan
    st[S_REF] = math.nan
    books.slope_reset(st, S_STIFFNESS)
    books.slope_reset(st, S_INERTIA)
    books.inertia_reset(st, S_ENV)
    st[S_V_LAST] = math.nan
    st[S_T_LAST] = math.nan
    st[S_T0] = math.nan
    st[S_XV_X] = math.nan
    st[S_XV_T] = math.nan
    st[S_XV_X2] = math.nan
    st[S_XV_T2] = math.nan


def error_energy(k, e) -> float:
    """``Ee = (ML/(Mp beta)) e^2/2`` J for force error ``e`` N."""
    ML = k[books.K_MP] + k[books.K_MV]
    return 0.5 * ML / (k[books.K_MP] * k[K_BETA]) * e * e


def lag_time(k) -> float:
    """``tau`` s: how long the realised force trails its reference.

    The spool's configured lag, one hold interval and the servo's own time constant
    ``1/lambda`` (docs/physics.md §6, §9): ``tau = tau_spool + Ts + 1/lambda``.
    """
    return k[books.K_LAG] + k[books.K_PERIOD] + 1.0 / k[K_FORCE_GAIN]


def loop_amplification(k, K_h, M, tau) -> float:
    r"""The amplification ``rho_loop <= rho`` the single chamber's target ``Fa*`` is built
    with: ``rho`` lowered where the human closes a loop too stiff for the delay it runs
    through (docs/physics.md §6, §6b; the double-acting law's rule too).

    The human's arm ``K_h`` N/m, amplified ``rho`` times, makes the load ``M`` kg (the
    machine's and the carried inertia) a spring-mass of ``omega^2 ~ rho K_h / M`` closed
    through the delay ``tau`` s by which the force trails its reference (:func:`lag_time`).
    The lag damper ``b = s_b rho K_h tau`` pays for the delay's phase but acts through the
    same delay, ``b v(t - tau) ~ b v - b tau dv/dt``: a negative inertia ``s_b rho K_h
    tau^2``. Once ``rho K_h tau^2 / M`` is of order one no damper helps: the loop rings at
    the supply's limit, each downstroke's braking command turns into a driving one as the
    motion reverses, and the human brakes what the machine drove. So ``rho_loop = min(rho,
    X_max M / (K_h tau^2))`` (``X_max`` ``k[K_LOOP_LIMIT]``, ``loop_limit``; 0: off). The
    tank's supply rate and the braking reserve keep the nominal ``rho``: the human's force
    is amplified less, which the books credit (docs/physics.md §6a).
    """
    return delay_limited_rho(k[books.K_RHO], k[K_LOOP_LIMIT], K_h, M, tau)


def delay_limited_rho(rho, limit, K_h, M, tau) -> float:
    """``min(rho, limit M / (K_h tau^2))``: :func:`loop_amplification`'s rule for either
    actuator (``K_h`` N/m, ``M`` kg, ``tau`` s; ``limit`` ``X_max``, 0 or a non-positive
    ``K_h tau^2``: ``rho`` unchanged)."""
    need = K_h * tau * tau
    if limit <= 0.0 or need <= 0.0:
        return rho
    return min(rho, limit * M / need)


def reference_rate(k, st, ref, t) -> float:
    """Backward difference of ``Fa*`` N/s, through a first-order filter if configured."""
    if math.isfinite(st[S_REF_PREV]) and t > st[S_T_PREV]:
        dt = t - st[S_T_PREV]
        raw = (ref - st[S_REF_PREV]) / dt
        tau = k[K_FF_FILTER]
        st[S_DREF] = raw if tau <= 0.0 else st[S_DREF] + dt / (tau + dt) * (raw - st[S_DREF])
    st[S_REF_PREV] = ref
    st[S_T_PREV] = t
    return st[S_DREF]


def motion_prediction(k, st, u, x, v, p, T, Fh, F_env, M, dt, absorbed, horizon=0.3):
    r"""``(v_peak m/s, W_h J)``: the motion if the command ``u`` is held for the next hold
    interval ``dt`` s and the valve then vents fully (docs/physics.md §6b).

    ``v_peak`` as :func:`peak_velocity`. With ``absorbed`` true (else ``W_h`` 0) the
    prediction goes on past the peak and ``W_h`` is the work the human absorbs from the
    motion the machine drives: ``integral of max(0, -Fh v) dt`` while ``v > 0``, plus the
    kinetic energy ``M v^2/2`` left where it ends, which after the hold is where the
    chamber no longer drives the motion by itself (``Fa + F_env <= 0``), where the motion
    has stopped without turning over (``v <= 0``, ``dv/dt <= 0``), or at ``horizon`` s. A
    human who resists harder than the held force stops the motion sooner, over a distance
    along which the air and the environment did less work: while they drive it, the held
    force bounds the absorbed work from above. The chamber's force falls along the vent and
    ``Fh``, ``F_env`` are held, so after the hold the acceleration only falls: going on past
    the peak leaves ``v_peak`` as it was.
    """
    L0, A1, R, gamma = k[books.K_L0], k[books.K_A1], k[books.K_R], k[books.K_GAMMA]
    lag = k[books.K_LAG]
    h = min(1.0e-3, dt) if dt > 0.0 else 1.0e-3
    n_hold = max(1, int(math.ceil(dt / h))) if dt > 0.0 else 0
    n_max = n_hold + int(math.ceil(horizon / h))
    mass = p * A1 * max(L0 + x, 1e-9) / (R * T)
    a = st[S_SPOOL] if lag > 0.0 else u
    peak = v
    work = 0.0
    for i in range(n_max):
        cmd = u if i < n_hold else -1.0
        a = cmd if lag <= 0.0 else cmd + (a - cmd) * math.exp(-h / lag)
        xx = max(x, 1e-9 - L0)
        length = max(L0 + xx, 1e-9)
        pp = mass * R * T / (A1 * length)
        Fa = mechanics.actuator_force(pp, A1, k[books.K_PATM], k[books.K_AP])
        acc = (Fa + Fh + F_env) / M
        if i >= n_hold and Fa + F_env <= 0.0:
            break
        if i >= n_hold and acc <= 0.0 and (not absorbed or v <= 0.0):
            break
        mdot_in, mdot_out, T_in = valve.three_way(a, pp, T, k[books.K_PS], k[books.K_TS],
                                                  k[books.K_PATM], k[books.K_T0],
                                                  int(k[books.K_VALVE]), k[books.K_C1],
                                                  k[books.K_C2], gamma, R, k[books.K_PCR],
                                                  k[books.K_PSI])
        mass, T = books.adiabatic_step(mass, T, length, v, mdot_in, mdot_out, T_in, gamma, h)
        if v > 0.0 and Fh < 0.0:
            work -= Fh * v * h
        x = x + v * h
        v = v + acc * h
        peak = max(peak, v)
    if not absorbed:
        return peak, 0.0
    return peak, work + 0.5 * M * max(v, 0.0) ** 2


def peak_velocity(k, st, u, x, v, p, T, Fh, F_env, M, dt, horizon=0.3) -> float:
    r"""The largest velocity m/s the motion reaches if the command ``u`` is held for the
    next hold interval ``dt`` s and the valve then vents fully (docs/physics.md §6b).

    Integrates the nominal adiabatic chamber (docs/physics.md §4, the nominal valve of §3)
    together with the motion ``M dv/dt = Fa + Fh + F_env`` (``M`` kg the machine and the
    carried inertia, ``Fh`` N the human's force and ``F_env`` N the environment's without
    the carried inertia's, both held), the spool
    following its command through the configured first-order lag from its estimated
    opening ``st[S_SPOOL]``, by explicit Euler steps of at most 1 ms, from the measured
    ``x`` m, ``v`` m/s, ``p`` Pa, ``T`` K until, after the hold, the velocity stops growing or
    the chamber no longer drives the motion by itself (``Fa + F_env <= 0``: what the human
    then adds, the human's own push, credits the tank as it builds), or ``horizon`` s. What a single chamber cannot undo is the motion it builds: the
    push of the air already in the chamber and of what the spool still lets in lasts as
    long as the vent takes, and at a slow control rate, a heavy load or a small valve that
    is much longer than the hold. Returns ``max(v, v_peak)``.
    """
    return motion_prediction(k, st, u, x, v, p, T, Fh, F_env, M, dt, False, horizon)[0]


def turnover_limit(k, st, u, x, v, p, T, e, Fh, F_env, M, Me, dt, margin, iters=8) -> float:
    """The largest filling ``w`` in ``[0, u]`` whose motion (:func:`peak_velocity`) either
    does not turn over or whose braking reserve (:func:`braking_reserve` at the peak) the
    margin ``margin`` J covers; -1 if even a closed valve does not (then the gate decides,
    docs/physics.md §6b). Bisection, ``iters`` steps."""
    def ok(w):
        vp = peak_velocity(k, st, w, x, v, p, T, Fh, F_env, M, dt)
        return vp <= 0.0 or margin >= braking_reserve(k, st, x, vp, p, T, e, Me)
    if not ok(0.0):
        return -1.0
    lo, hi = 0.0, u
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return lo


def turnover_prediction(k, st, u, x, v, p, T, Fh, Fe, Mi, M, dt):
    """``(v_peak m/s, F_env N)``: :func:`peak_velocity` of the command ``u`` with the
    environment's force ``F_env`` taken out of the measured ``Fe`` N at the sample's own
    acceleration, for the turnover of a motion the human pushes back (docs/physics.md
    §6b).

    The acceleration is the machine's equation of motion at the sample (docs/physics.md
    §5, ``Mp dv/dt = Fa + Fh + Fe``, friction left out), ``F_env = Fe + Mi dv/dt`` with
    ``Mi`` kg the fitted carried inertia. The backward difference of ``v`` is the last
    interval's mean acceleration: a hold after a filling began to lift the load it still
    reads the load sinking, books the load's inertial reaction as weight, and the
    prediction stops the chamber's push too early. ``M`` kg the machine and the carried
    inertia; the rest as :func:`peak_velocity`.
    """
    Fa = mechanics.actuator_force(p, k[books.K_A1], k[books.K_PATM], k[books.K_AP])
    F_env = Fe + Mi * (Fa + Fh + Fe) / k[books.K_MP]
    return peak_velocity(k, st, u, x, v, p, T, Fh, F_env, M, dt), F_env


def braking_reserve(k, st, x, v, p, T, e, Me) -> float:
    r"""``R`` J the tank must hold before the valve may fill (docs/physics.md §6b).

    While the machine drives the motion (``v > 0``, the single chamber pushes along
    ``+x`` and cannot brake it), the human brakes it alone: the kinetic energy
    ``(Mp + max(Mv, 0) + Me) v^2/2`` J goes out through the human port, and the tank
    pays it ``rho`` times (``dG/dt`` holds ``rho Fh v``). On top, the force the chamber
    keeps pushing while it vents, above the target (the force error ``e`` N, if
    positive), over the time the push takes to go (``tau_spool + Ts`` s, the spool's
    configured lag and one hold), also rho times; and the exergy the spool, still open
    at its estimated opening ``a`` (``st[S_SPOOL]``), lets in after the command closes
    (:func:`amplifier.controllers.books.hold_cost` over ``tau_spool``)::

        R = rho [(Mp + Mv+ + Me) v^2/2 + max(e, 0) v (tau_spool + Ts)] + cost(a, tau_spool)

    0 for ``v <= 0`` (there the chamber's push brakes the motion). ``Me`` kg is the carried
    inertia, ``x`` m, ``v`` m/s, ``p`` Pa, ``T`` K the measurement.
    """
    if v <= 0.0:
        return 0.0
    lag = k[books.K_LAG]
    M = k[books.K_MP] + max(k[books.K_MV], 0.0) + Me
    t_close = lag + k[books.K_PERIOD]
    r = k[books.K_RHO] * (0.5 * M * v * v + max(e, 0.0) * v * t_close)
    if lag > 0.0 and st[S_SPOOL] > 0.0:
        r += max(0.0, books.hold_cost(k, st[S_SPOOL], x, v, p, T, lag))
    return r


def lazy_reserve(k, st, u, x, v, p, T, e, Fh, F_env, M, Me, dt) -> float:
    """:func:`braking_reserve` J at the :func:`peak_velocity` of the command ``u`` (its
    arguments), booked in the peak's diagnostics, and at least ``rho`` times the human's
    absorbed work (:func:`motion_prediction`): what :func:`passive_law` evaluates for a command that does not
    fill only where a rule reads it."""
    v_r, W_h = motion_prediction(k, st, u, x, v, p, T, Fh, F_env, M, dt, True)
    st[S_PEAK] = v_r
    st[S_PEAK_MAX] = max(st[S_PEAK_MAX], v_r)
    return max(braking_reserve(k, st, x, v_r, p, T, e, Me), k[books.K_RHO] * W_h)


def reserve_kept_at(k, st, u, R, x, v, p, T, e, Fh, F_env, M, Me, dt, tries=3):
    """``(u', R')``: a filling ``u`` the gate shrank, checked against the reserve of its own
    motion (``R`` J was priced at the servo's larger filling), so that the command let
    through keeps the invariant at itself (docs/controllers.md, "The invariant").

    The prediction is not monotone in the opening (a larger filling can turn a motion over
    sooner, and the human absorbs less of it: 10 of 3,000 drawn states, up to 3.5 J), so
    :func:`lazy_reserve` is evaluated at ``u``; where it exceeds ``R`` the filling is shrunk
    again to what the level less that reserve affords, at most ``tries`` times, and shut
    (``u' = 0``, no filling to keep it for) where it still does not hold. The arguments
    are :func:`lazy_reserve`'s."""
    for _ in range(tries):
        R_u = lazy_reserve(k, st, u, x, v, p, T, e, Fh, F_env, M, Me, dt)
        if R_u <= R:
            return u, R
        R = R_u
        avail = books.gate_available(k, st, Fh, v, dt) - R
        if books.gate_cost(k, 0.0, x, v, p, T, dt) > avail:
            return 0.0, R
        u = books.largest_affordable(k, 1.0, 0.0, u, avail, x, v, p, T, dt)
        if u <= 0.0:
            return 0.0, R
    return 0.0, R


def advance_spool(k, st, u, dt) -> None:
    """Advance the estimated spool opening (first-order lag, docs/physics.md §3) over a
    hold interval ``dt`` s at the applied command ``u``."""
    lag = k[books.K_LAG]
    u = min(max(u, -1.0), 1.0)
    st[S_SPOOL] = u if lag <= 0.0 else u + (st[S_SPOOL] - u) * math.exp(-dt / lag)


def servo(k, x, v, p, T, ref, dref):
    """``(valve command, force error N)``: the backstepping flow of the module docstring
    at the measured ``x`` m, ``v`` m/s, ``p`` Pa, ``T`` K for the reference ``ref`` N and
    its rate ``dref`` N/s."""
    A1, gamma, period = k[books.K_A1], k[books.K_GAMMA], k[books.K_PERIOD]
    lam0, beta = k[K_FORCE_GAIN], k[K_BETA]
    V = A1 * max(k[books.K_L0] + x, 1e-9)
    e = mechanics.actuator_force(p, A1, k[books.K_PATM], k[books.K_AP]) - ref
    # nominal flow (no nonlinear damping) for the valve-error regressor psi
    rate0 = dref - lam0 * e - beta * v
    need0 = V * rate0 / A1 + gamma * p * A1 * v                     # = gamma R Tf mdot
    psi = A1 * need0 / V                                            # N/s
    phi = A1 * (gamma - 1.0) * (k[books.K_T0] - T) / V              # K/m
    lam = lam0 + k[K_KAPPA] * phi * phi + k[K_KAPPA_V] * psi * psi
    if period > 0.0:
        lam = min(lam, max(lam0, 1.0 / period))
    # the error decays through the hold (on average half an interval late) and the spool's
    # lag: Lambda times that delay must stay small (delay budget, docs/controllers.md
    # "Layer 1")
    delay = 0.5 * period + k[books.K_LAG]
    if delay > 0.0 and k[K_DELAY_BUDGET] > 0.0:
        cap = k[K_DELAY_BUDGET] / delay
        lam = min(lam, cap)
        if cap < lam0 and k[K_TANK] != 0.0:
            # keep the felt damper beta/Lambda: the tank's books do not depend on beta
            beta = beta * cap / lam0
    rate = dref - lam * e - beta * v                                # target dFa/dt
    need = V * rate / A1 + gamma * p * A1 * v
    T_f = k[books.K_TS] if need > 0.0 else T
    mdot = need / (gamma * k[books.K_R] * T_f)
    u = valve.opening_for_flow(mdot, p, T, k[books.K_PS], k[books.K_TS], k[books.K_PATM],
                               k[books.K_T0], int(k[books.K_VALVE]), k[books.K_C1],
                               k[books.K_C2], gamma, k[books.K_R], k[books.K_PCR],
                               k[books.K_PSI])
    return u, e


def measured_velocity(k, st, t, x, v) -> float:
    """The velocity m/s the law fits the carried inertia on at the sample (``t`` s, ``x`` m,
    ``v`` m/s the velocity sensor): with ``k[K_VELOCITY_FROM_X]`` set (config ``velocity:
    position``) the
    derivative of the measured position by the second-order backward difference over the
    last three samples (exact for a motion of constant acceleration, whatever the spacing;
    the first-order difference at the second sample, the sensor's ``v`` at the first), else
    the sensor's. The fits difference the velocity (``dFe = -Me dv``): a velocity sensor's
    noise over one control period reads as accelerations that swamp the load's (a 28 kg
    load read as 0.02 kg), and the loop's amplification limit then derates a loop it should
    not; the position's derivative is as exact as the position sensor. The books, the
    servo and the reserve keep the sensor's instantaneous ``v``: across a wall's bounce
    within a control period the positions' difference reads a velocity the machine never
    had."""
    if k[K_VELOCITY_FROM_X] == 0.0:
        return v
    t1, x1, t0, x0 = st[S_XV_T], st[S_XV_X], st[S_XV_T2], st[S_XV_X2]
    if math.isfinite(t1) and t > t1:
        h2 = t - t1
        if math.isfinite(t0) and t1 > t0:
            h1 = t1 - t0
            v = (x * (2.0 * h2 + h1) / (h2 * (h1 + h2)) - x1 * (h1 + h2) / (h1 * h2)
                 + x0 * h2 / (h1 * (h1 + h2)))
        else:
            v = (x - x1) / h2
    if not (math.isfinite(t1) and t == t1):  # a repeated sample keeps its history
        st[S_XV_X2], st[S_XV_T2] = x1, t1
        st[S_XV_X], st[S_XV_T] = x, t
    return v


def passive_law(k, st, t, x, v, p, T, Fh, Fe) -> float:
    """The valve command at the sample ``(t s, x m, v m/s, p Pa, T K, Fh N, Fe N)``; updates
    the state ``st`` (``S_*``, the tank's ``T_*``) in place. ``T`` nan means no temperature
    sensor: ambient is assumed. The tracking layer, the lag damper, the exergy tank with its
    gate and braking reserve of the module docstring, in that order; the velocity is
    :func:`measured_velocity` in the carried inertia's fits."""
    v_fit = measured_velocity(k, st, t, x, v)
    T = T if math.isfinite(T) else k[books.K_T0]
    Mp, Mv, rho = k[books.K_MP], k[books.K_MV], k[books.K_RHO]
    lo, hi = base.force_range(k[books.K_PATM], k[books.K_A1], k[books.K_AP], k[books.K_PS])
    # one forgetting factor for the estimates updated at this sample (books.forgetting)
    t_prev = st[S_STIFFNESS + books.SL_T]
    f = books.forgetting(t_prev, k[K_MEMORY], t)
    K_h = books.slope_update_by(st, S_STIFFNESS, f, 1e-12, t, x, Fh)
    # the carried inertia kg (the motion's prediction below, and the loop's amplification):
    # fitted from Fe against the acceleration, a wall's stiffness and damping fitted apart
    # (books.inertia_update), and held where the fit says less
    f_e = (f if st[S_ENV + books.IN_T] == t_prev
           else books.forgetting(st[S_ENV + books.IN_T], k[K_MEMORY], t))
    Mi = max(books.inertia_update_by(st, S_ENV, f_e, t, x, v_fit, Fe),
             st[S_MI_HELD] * k[K_HOLD_DECAY])
    st[S_MI_HELD] = Mi
    tau = lag_time(k)
    # before the fits have had one memory time to see the carried load the limit is not
    # applied: lowered on an inertia not yet seen it let a heavy load sink onto the human
    if not math.isfinite(st[S_T0]):
        st[S_T0] = t
    rho_loop = (loop_amplification(k, K_h, Mp + max(Mv, 0.0) + Mi, tau)
                if t - st[S_T0] >= k[K_MEMORY] else rho)
    st[S_RHO_LOOP] = rho_loop
    target = min(max(base.amplified_force(Mp, Mv, rho_loop, Fh, Fe) + k[K_OFFSET], lo), hi)
    b = k[K_LAG_DAMPING] * rho_loop * K_h * tau
    st[S_DAMPING] = b
    ref = min(max(target - b * v, lo), hi)
    # derated: the reference moved from the target at the nominal rho by more than 5 % + 1 N
    # (the lag damper, or the loop's lowered amplification)
    nominal = target
    if rho_loop < rho:
        st[S_N_LOOP] += 1.0
        nominal = min(max(base.amplified_force(Mp, Mv, rho, Fh, Fe) + k[K_OFFSET], lo), hi)
    derated = abs(ref - nominal) > 0.05 * abs(nominal) + 1.0
    st[S_REF] = ref
    dref = reference_rate(k, st, ref, t)
    u, e = servo(k, x, v, p, T, ref, dref)
    ee = error_energy(k, e)
    st[S_EE] = ee
    st[S_N] += 1.0
    st[S_E2] += e * e
    st[S_EE_MAX] = max(st[S_EE_MAX], ee)
    if k[K_TANK] != 0.0:
        if st[S_N] == 1.0:
            st[books.T_INITIAL] = k[K_TANK_INITIAL] + 0.5 * Mv * v * v
        G = books.exergy_update(k, st, t, x, v, p, T, Fh, Fe)
        st[S_X_LAST], st[S_P_LAST], st[S_TT_LAST] = x, p, T
        dt = books.hold_period(k)
        v_last, t_last = st[S_V_LAST], st[S_T_LAST]
        acc = (v - v_last) / (t - t_last) if math.isfinite(v_last) and t > t_last else 0.0
        st[S_V_LAST], st[S_T_LAST] = v, t
        f_i = (f if st[S_INERTIA + books.SL_T] == t_prev
               else books.forgetting(st[S_INERTIA + books.SL_T], k[K_MEMORY], t))
        Me = books.slope_update_by(st, S_INERTIA, f_i, 1e-12, t, v_fit, Fe)
        # Mi: the carried inertia the motion's prediction integrates (docs/physics.md §6b),
        # updated above
        pushed_back = 1.0
        hold = -1.0
        v_r = v
        W_h = 0.0
        # With the prediction, a command that does not fill (u <= 0) leaves the gate's
        # decision independent of the reserve: it is evaluated only where a later rule
        # asks for it (R < 0: not yet)
        lazy = k[K_BRAKING] != 0.0 and k[K_PEAK] != 0.0 and u <= 0.0
        R = -1.0
        if k[K_BRAKING] != 0.0 and k[K_PEAK] != 0.0 and not lazy:
            # the reserve at the velocity the motion reaches before the chamber can have
            # vented (docs/physics.md §6b): the carried inertia's force Me dv/dt taken out of
            # the measured Fe, the rest held
            # and at least rho times the work the human absorbs from it (motion_prediction)
            v_r, W_h = motion_prediction(k, st, u, x, v, p, T, Fh, Fe + Mi * acc,
                                         Mp + max(Mv, 0.0) + Mi, dt, True)
            st[S_PEAK] = v_r
            st[S_PEAK_MAX] = max(st[S_PEAK_MAX], v_r)
        if not lazy:
            R = (max(braking_reserve(k, st, x, v_r, p, T, e, Me), rho * W_h)
                 if k[K_BRAKING] != 0.0 else 0.0)
        v_t, F_t = v_r, Fe + Mi * acc
        if v < 0.0 and u > 0.0 and k[K_BRAKING] != 0.0 and k[K_PEAK] != 0.0:
            # the turnover's own prediction (turnover_prediction): the carried inertia's
            # reaction taken out of Fe at the sample's acceleration, not the last
            # interval's (which lags a filling that has just begun to lift the load)
            v_t, F_t = turnover_prediction(k, st, u, x, v, p, T, Fh, Fe, Mi,
                                           Mp + max(Mv, 0.0) + Mi, dt)
        if v < 0.0 < max(v_r, v_t) and u > 0.0:
            # the motion the human pushes back turns over within the horizon: filling
            # drives what only the human can brake. The "pushed back" rule (filling moves
            # exergy from G into W_ex, which the margin G + Mp v^2/2 + W_ex still holds)
            # holds only while that margin also covers the braking to come
            margin = (st[books.T_LEVEL] + st[books.T_BOOKS_LAST] - k[books.K_RESERVE]
                      - st[books.SI_ERROR])
            # the load the turnover launches is the one the prediction carries: the
            # braking is priced with the fitted carried inertia where the (v, Fe) slope
            # says less (it reads 0 kg while the load is pushed back onto the human)
            Me_t = max(Me, Mi)
            R_t = max(R, braking_reserve(k, st, x, max(v_r, v_t), p, T, e, Me_t))
            if margin < R_t:
                pushed_back = 0.0
                st[S_N_REVERSAL] += 1.0
                # the largest filling that does not turn the motion over beyond what the
                # margin pays back, under either prediction: it keeps carrying the load
                # the human pushes back (venting, or shutting, would leave it to the
                # human alone); where only the turnover's own prediction says even a
                # closed valve turns it over, the valve stays shut (no filling, and no
                # vent beyond it)
                M_t = Mp + max(Mv, 0.0) + Mi
                hold = turnover_limit(k, st, u, x, v, p, T, e, Fh, Fe + Mi * acc,
                                      M_t, Me_t, dt, margin)
                if hold >= 0.0 and F_t != Fe + Mi * acc:
                    hold_t = turnover_limit(k, st, hold, x, v, p, T, e, Fh, F_t, M_t,
                                            Me_t, dt, margin)
                    hold = hold_t if hold_t >= 0.0 else 0.0
        if hold >= 0.0:
            u_gated = hold
        else:
            # R < 0 (not evaluated) is never read: the gate reads the reserve only for u > 0
            u_gated = books.exergy_gate_bounded(
                k, st, u, t, x, v, p, T, Fh, Fe, dt, R, pushed_back,
                books.hold_cost_bound(u, dt, k[K_FILL_RATE], k[K_VENT_RATE]))
            if 0.0 < u_gated < u and k[K_BRAKING] != 0.0 and k[K_PEAK] != 0.0:
                u_gated, R = reserve_kept_at(k, st, u_gated, R, x, v, p, T, e, Fh,
                                             Fe + Mi * acc, Mp + max(Mv, 0.0) + Mi, Me, dt)
        if (k[K_PEAK] != 0.0 and u_gated < min(u, 0.0) and R < 0.0):
            R = lazy_reserve(k, st, u, x, v, p, T, e, Fh, Fe + Mi * acc,
                             Mp + max(Mv, 0.0) + Mi, Me, dt)
        if (k[K_PEAK] != 0.0 and u_gated < min(u, 0.0)
                and (st[books.T_LEVEL] + st[books.T_BOOKS_LAST] - k[books.K_RESERVE]
                     - st[books.SI_ERROR]) >= R):
            # the gate vents beyond the servo's command because the level G is below
            # zero, but the margin G + Mp v^2/2 + W_ex (what the verdict judges) still
            # covers the braking reserve: the level is low because the "pushed back" rule
            # moved exergy into the chamber, where it carries a heavy load. Venting it
            # would not raise the margin (it moves W_ex back into G) and would let the load
            # down onto the human, whose push against the motion drains it rho + 1 times:
            # no filling, no vent beyond the servo's (docs/physics.md §6b)
            u_gated = min(u, 0.0)
            st[S_N_KEPT] += 1.0
        if (k[K_PEAK] != 0.0 and v > 0.0 and u_gated > -1.0 and R < 0.0
                and mechanics.actuator_force(p, k[books.K_A1], k[books.K_PATM],
                                             k[books.K_AP]) + Fe + Mi * acc > 0.0):
            R = lazy_reserve(k, st, u, x, v, p, T, e, Fh, Fe + Mi * acc,
                             Mp + max(Mv, 0.0) + Mi, Me, dt)
        if (k[K_PEAK] != 0.0 and v > 0.0 and u_gated > -1.0
                and mechanics.actuator_force(p, k[books.K_A1], k[books.K_PATM],
                                             k[books.K_AP]) + Fe + Mi * acc > 0.0
                and st[books.T_LEVEL] - k[books.K_RESERVE] - st[books.SI_ERROR] < R
                and books.gate_cost(k, -1.0, x, v, p, T, dt) <= 0.0):
            # the air in the chamber drives the motion by itself (Fa + F_env > 0) and the
            # braking it will cost is not in the tank: vent fully, the motion the machine
            # drives is not amplified beyond what the tank pays back (docs/physics.md §6b)
            u_gated = -1.0
        if R >= 0.0:
            st[S_RESERVE] = R
            st[S_RESERVE_MAX] = max(st[S_RESERVE_MAX], R)
        advance_spool(k, st, u_gated, dt)
        derated = derated or u_gated != u
        u = u_gated
        st[S_STORAGE] = G - 0.5 * Mv * v * v
    else:
        st[S_STORAGE] = ee
    if abs(u) >= 1.0:
        st[S_N_SAT] += 1.0
    if derated:
        st[S_N_DERATED] += 1.0
    return u


def passive_storage(k, st, t, x, v, p, T, Fh, Fe) -> float:
    """``G - Mv v^2/2`` (tank level plus error energy) J at the state ``(t, x, v, p, T,
    Fh, Fe)``; ``Ee`` without the tank. Between control samples the tank level is
    extrapolated (the last supply rate held, :func:`amplifier.controllers.books.exergy_level_at`),
    so the monitor's ``S`` follows the design storage at every output sample."""
    if k[K_TANK] != 0.0 and st[S_N] > 0.0:
        T = T if math.isfinite(T) else k[books.K_T0]
        if (t <= st[books.T_T_LAST] and x == st[S_X_LAST] and v == st[books.T_V_LAST]
                and p == st[S_P_LAST] and T == st[S_TT_LAST]
                and math.isfinite(st[books.T_LEVEL])):
            # the state the sample measured
            return books.level_at_sample(st) - 0.5 * k[books.K_MV] * v * v
        G, vv = books.exergy_level_at(k, st, t, x, v, p, T)
        return G - 0.5 * k[books.K_MV] * vv * vv
    return st[S_STORAGE]


# ------------------------------------------------------------------ the law protocol
# (the single chamber's; that of the double-acting actuator is in
# amplifier.controllers.passive_double)


def sample(k, st, m, cmd) -> None:
    """The control sample (:mod:`amplifier.controllers.protocol`): :func:`passive_law`."""
    cmd[C_U] = passive_law(k, st, m[M_T], m[M_X], m[M_V], m[M_P], m[M_TEMP], m[M_FH], m[M_FE])


def storage(k, st, m) -> float:
    """:func:`passive_storage` J at the state ``m``."""
    return passive_storage(k, st, m[M_T], m[M_X], m[M_V], m[M_P], m[M_TEMP], m[M_FH], m[M_FE])


def reference(k, st) -> float:
    """The force reference N of the last sample."""
    return st[S_REF]


def set_offset(k, force) -> None:
    """The force N a wrapper adds to the reference."""
    k[K_OFFSET] = force


class PassiveForceScaling(Controller):
    """Force scaling whose force-error energy is booked, gated by an exergy tank.

    A thin wrapper around :func:`passive_law`: :attr:`law_numbers` and :attr:`law_state`
    hold everything; :meth:`storage` and :meth:`diagnostics` read them.
    """

    name = "passive_force_scaling"
    description = ("force scaling with passive force-error dynamics (docs/physics.md §6), a "
                   "damper against the loop's lag, its valve gated by an exergy tank (§6a)")
    Config = PassiveForceScalingConfig
    tracks_force = True
    law = sys.modules[__name__]

    def __init__(self, config: PassiveForceScalingConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        self.rho = config.rho
        self.virtual_mass = config.virtual_mass
        c = config
        k = books.plant_numbers(N_K, plant, c.rho, c.virtual_mass)
        k[books.K_RESERVE], k[books.K_SAFETY] = c.tank_reserve, c.safety
        k[K_FORCE_GAIN], k[K_BETA] = c.force_gain, c.velocity_coupling
        k[K_KAPPA], k[K_KAPPA_V] = c.heat_damping, c.valve_damping
        k[K_FF_FILTER] = c.feedforward_filter
        k[K_TANK], k[K_TANK_INITIAL] = float(c.tank), c.tank_initial
        k[K_LAG_DAMPING], k[K_BRAKING] = c.lag_damping, float(c.braking_reserve)
        k[K_MEMORY] = c.stiffness_memory
        k[K_DELAY_BUDGET] = c.delay_budget
        k[K_PEAK] = float(c.peak_prediction)
        k[K_FILL_RATE], k[K_VENT_RATE] = books.flow_exergy_bounds(k)
        k[K_HOLD_DECAY] = math.exp(-books.hold_period(k) / (INERTIA_HOLD * c.stiffness_memory))
        k[K_LOOP_LIMIT] = c.loop_limit
        k[K_VELOCITY_FROM_X] = 1.0 if c.velocity == "position" else 0.0
        k[K_CARRIED_MAX] = c.envelope.carried_mass_max
        st = np.zeros(N_S)
        self._double = None
        if plant.double:  # docs/physics.md §10: the law of amplifier.controllers.passive_double
            from amplifier.controllers import passive_double
            k = np.concatenate([k, passive_double.double_numbers(plant, c.force_gain,
                                                                 c.start_allowance)])
            st = np.zeros(N_S + passive_double.N_E)
            self._double = passive_double
        self.law_numbers = k
        """What the law reads (``K_*``, then on the double-acting actuator the ``D_*`` of
        :mod:`amplifier.controllers.passive_double`); the offset is refreshed at every
        sample."""
        self.law_state = st
        """The law's state (``S_*``, the tank's ``T_*``, then on the double-acting actuator the
        ``E_*`` of :mod:`amplifier.controllers.passive_double`)."""
        self.reset()

    def reset(self) -> None:
        super().reset()
        passive_reset(self.law_numbers, self.law_state)
        if self._double is not None:
            self._double.double_reset(self.law_state[N_S:])

    def flat_law(self) -> protocol.FlatLaw | None:
        """This module's law on the single chamber, that of
        :mod:`amplifier.controllers.passive_double` on the double-acting actuator."""
        law = self.law if self._double is None else self._double
        return protocol.FlatLaw.of(self, law)

    def desired_force(self, m: Measurement) -> float:
        """``Fa*`` N (docs/physics.md §6) plus any wrapper's offset, clipped to
        :meth:`force_range`."""
        lo, hi = self.force_range()
        return min(max(self.amplified_force(m) + self.force_offset, lo), hi)

    def error_energy(self, e: float) -> float:
        """``Ee = (ML/(Mp beta)) e^2/2`` J for force error ``e`` N."""
        return error_energy(self.law_numbers, e)

    def lag_time(self) -> float:
        """``tau = tau_spool + Ts + 1/lambda`` s (:func:`lag_time`)."""
        return lag_time(self.law_numbers)

    def sample(self, m: Measurement) -> float:
        self.law_numbers[K_OFFSET] = self.force_offset
        if self._double is not None:  # docs/physics.md §10
            k, st = self.law_numbers, self.law_state
            u = self._double.double_law(k, k[N_K:], st, st[N_S:], m.t, m.x, m.v, m.p, m.T,
                                        m.p2, math.nan, m.Fh, m.Fe)
            self.force_reference = float(self.law_state[S_REF])
            return float(u)
        u = passive_law(self.law_numbers, self.law_state, m.t, m.x, m.v, m.p, m.T, m.Fh, m.Fe)
        self.force_reference = float(self.law_state[S_REF])
        return float(u)

    def storage(self, m: Measurement) -> float:
        """``G - Mv v^2/2`` (tank level plus error energy) J; ``Ee`` without the tank
        (:func:`passive_storage`; :func:`amplifier.controllers.passive_double.double_storage` on the
        double-acting actuator)."""
        if self._double is not None:
            k, st = self.law_numbers, self.law_state
            return float(self._double.double_storage(k, k[N_K:], st, st[N_S:], m.t, m.x, m.v,
                                                     m.p, m.T, m.p2, math.nan))
        return float(passive_storage(self.law_numbers, self.law_state, m.t, m.x, m.v, m.p,
                                     m.T, m.Fh, m.Fe))

    def rod_command(self, u: float) -> float:
        """The rod side's command on dual_three_way (the pressure-sum servo of
        :mod:`amplifier.controllers.passive_double`); ``-u`` otherwise."""
        if self._double is not None and self.plant.valve_config == 2:
            return float(self.law_state[N_S + self._double.E_U2])
        return -u

    def diagnostics(self) -> dict[str, float]:
        st = self.law_state
        n = max(st[S_N], 1.0)
        d = {"force_error_rms_sampled": math.sqrt(st[S_E2] / n),
             "error_energy_final": float(st[S_EE]), "error_energy_max": float(st[S_EE_MAX]),
             "saturated_fraction": float(st[S_N_SAT] / n),
             "derated_fraction": float(st[S_N_DERATED] / n),
             "lag_damping_final": float(st[S_DAMPING])}
        if self.config.tank:
            d.update(books.tank_diagnostics(st, True))
            d.update({"braking_reserve_max": float(st[S_RESERVE_MAX]),
                      "braking_reserve_final": float(st[S_RESERVE]),
                      "braking_peak_velocity_max": float(st[S_PEAK_MAX]),
                      "tank_turnover_fraction": float(st[S_N_REVERSAL] / n),
                      "braking_inertia_final": float(st[S_MI_HELD]),
                      "tank_margin_kept_fraction": float(st[S_N_KEPT] / n)})
        if self._double is None:
            d.update({"loop_amplification_final": float(st[S_RHO_LOOP]),
                      "loop_limited_fraction": float(st[S_N_LOOP] / n)})
        return d
