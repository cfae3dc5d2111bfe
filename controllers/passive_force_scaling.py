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
saturates. Each breaks the identity above, hence the second layer.

The passivity layer
-------------------
``G(t) = G(0) + integral of s - [Mp v^2/2 + W_ex](0..t)`` (:class:`controllers.books.ExergyTank`)
from the sampled ``s`` (trapezoid), the measured ``v`` and the exergy of the measured
``x, p, T``. ``S_A = Mp v^2/2 + W_ex + G`` has ``dS_A/dt = s`` exactly, whatever the heat
transfer, and ``dG/dt = rho Fh v - Ff v - Pi_flow - Q (1 - T0/T)``: friction and heat only
credit it, the valve moves exergy between ``G`` and ``W_ex``, and besides the valve only a
human force against the motion (``rho Fh v < 0``) drains it. Before each hold interval the
gate predicts the exergy the command would let in (the nominal valve along the adiabatic
chamber, :func:`controllers.books.hold_cost`) and throttles the filling so the level stays
above a reserve (``tank_reserve`` plus a running bound on the trapezoid's error). It never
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
environment, and measured, not proved, against the human port (docs/controllers.md).

The braking reserve
-------------------
What the gate can do against the human port is not let the motion build beyond what the
tank can pay back (docs/physics.md §6b). While the machine drives the motion (``v > 0``:
the single chamber pushes along ``+x`` and cannot brake it), the human brakes it alone, and
the tank pays ``rho`` times what the human absorbs: the kinetic energy of the machine and
of the load it carries, the push the chamber keeps up while it vents (the force error
above the target over ``tau_spool + Ts``), and the exergy the lagging spool still lets in
after the command closes (the controller integrates its own command through the
configured lag). The gate holds that reserve, :meth:`PassiveForceScaling.braking_reserve`,
on top of ``tank_reserve`` before it lets the valve fill while ``v > 0`` (config
``braking_reserve``, default on). The carried load's inertia is estimated on line from
``dFe = -Me dv`` (:meth:`PassiveForceScaling.carried_mass`). Reported: ``braking_reserve_max``
J, ``braking_reserve_final`` J and ``tank_braking_held_fraction`` (the share of samples
where the reserve, and only it, put the level the gate may spend below zero: filling shut).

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
:meth:`PassiveForceScaling.human_stiffness`) and the safety factor ``s_b`` (config
``lag_damping``, default 4) covering what the first-order estimate misses (saturation,
the hold's staircase). With ``b >= rho K_h tau`` the lag's power ``rho K_h tau v^2`` is
paid by the damper's ``b v^2``. The damper costs amplification where it acts: the share of
samples where it (or the gate) moved the reference by more than 5 % + 1 N is reported as
``derated_fraction``. It does not make the design passive by construction: a force target
out of reach (``rho Fh`` above ``Ps A1 - Patm Ap``, or below the floor) with the motion
reversing still generates, and the damper itself is a delayed velocity feedback
(docs/controllers.md has the measured campaign).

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
from typing import Literal

from amplifier.physics import valve
from amplifier.schema import Strict, unit
from controllers import books
from controllers.base import Controller, Measurement, PlantInfo


class PassiveForceScalingConfig(Strict):
    """Keys of the ``passive_force_scaling`` controller."""

    type: Literal["passive_force_scaling"]
    rho: float = unit("1", "force amplification: the machine adds rho times the human force",
                      default=5.0, ge=0.0, allow_inf_nan=False)
    virtual_mass: float = unit("kg", "virtual inertia Mv added to Mp (may be negative, Mp + Mv > 0)",
                               default=0.0, allow_inf_nan=False)
    force_gain: float = unit("1/s", "lambda: decay rate of the force error e = Fa - Fa*",
                             default=100.0, gt=0.0, allow_inf_nan=False)
    velocity_coupling: float = unit("N/m", "beta in de/dt = -lambda e - beta v; error energy "
                                    "(ML/(Mp beta)) e^2/2", default=1.0e4, gt=0.0,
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
    stiffness_memory: float = unit("s", "forgetting time of the estimate K_h of the human's "
                                   "stiffness -dFh/dx", default=0.3, gt=0.0, allow_inf_nan=False)


class ForgettingSlope:
    """On-line least squares of ``dy = -k dx`` over sample-to-sample changes, with
    exponential forgetting of time constant ``memory`` s; ``k`` is never negative and 0
    until the changes say more (``sum dx^2 <= floor``). Estimates the human's stiffness
    ``K_h`` N/m from ``(x, Fh)`` and the carried inertia ``Me`` kg from ``(v, Fe)``."""

    def __init__(self, memory: float, floor: float = 1e-12) -> None:
        self.memory, self.floor = memory, floor
        self.reset()

    def reset(self) -> None:
        self._x = self._y = self._t = math.nan
        self._sxx = self._sxy = 0.0

    def update(self, t: float, x: float, y: float) -> float:
        """Take the sample ``(x, y)`` at time ``t`` s; the estimate ``k`` after it."""
        if math.isfinite(self._x) and t > self._t:
            f = math.exp(-(t - self._t) / self.memory)
            dx, dy = x - self._x, y - self._y
            self._sxx = f * self._sxx + dx * dx
            self._sxy = f * self._sxy + dx * dy
        self._x, self._y, self._t = x, y, t
        return max(0.0, -self._sxy / self._sxx) if self._sxx > self.floor else 0.0


class PassiveForceScaling(Controller):
    """Force scaling whose force-error energy is booked, gated by an exergy tank."""

    name = "passive_force_scaling"
    description = ("force scaling with passive force-error dynamics (docs/physics.md §6), a "
                   "damper against the loop's lag, its valve gated by an exergy tank (§6a)")
    Config = PassiveForceScalingConfig
    tracks_force = True

    def __init__(self, config: PassiveForceScalingConfig, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        self.rho = config.rho
        self.virtual_mass = config.virtual_mass
        self.tank = books.ExergyTank(plant, config.rho, 0.0, config.tank_reserve)
        self._stiffness = ForgettingSlope(config.stiffness_memory)  # K_h N/m from (x, Fh)
        self._inertia = ForgettingSlope(config.stiffness_memory)    # Me kg from (v, Fe)
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.tank.reset()
        self._ref_prev = math.nan
        self._t_prev = math.nan
        self._dref = 0.0
        self._storage = 0.0
        self._n = 0
        self._n_sat = 0
        self._e2 = 0.0
        self._ee_max = 0.0
        self._ee = 0.0
        self._stiffness.reset()
        self._inertia.reset()
        self._damping = 0.0
        self._n_derated = 0
        self._spool = 0.0
        self._reserve = 0.0
        self._reserve_max = 0.0

    # ----------------------------------------------------------------- the tracking layer

    def desired_force(self, m: Measurement) -> float:
        """``Fa*`` N (docs/physics.md §6) plus any wrapper's offset, clipped to :meth:`force_range`."""
        lo, hi = self.force_range()
        return min(max(self.amplified_force(m) + self.force_offset, lo), hi)

    def error_energy(self, e: float) -> float:
        """``Ee = (ML/(Mp beta)) e^2/2`` J for force error ``e`` N."""
        ML = self.plant.Mp + self.virtual_mass
        return 0.5 * ML / (self.plant.Mp * self.config.velocity_coupling) * e * e

    def _reference_rate(self, ref: float, t: float) -> float:
        """Backward difference of ``Fa*`` N/s, through a first-order filter if configured."""
        if math.isfinite(self._ref_prev) and t > self._t_prev:
            dt = t - self._t_prev
            raw = (ref - self._ref_prev) / dt
            tau = self.config.feedforward_filter
            self._dref = raw if tau <= 0.0 else self._dref + dt / (tau + dt) * (raw - self._dref)
        self._ref_prev, self._t_prev = ref, t
        return self._dref

    def lag_time(self) -> float:
        """``tau`` s: how long the realised force trails its reference.

        The spool's configured lag, one hold interval and the servo's own time constant
        ``1/lambda`` (docs/physics.md §6, §9): ``tau = tau_spool + Ts + 1/lambda``.
        """
        pl = self.plant
        return pl.spool_lag + pl.period + 1.0 / self.config.force_gain

    def human_stiffness(self, m: Measurement) -> float:
        """``K_h`` N/m: the stiffness the human's force shows against the motion.

        Least squares of the sample-to-sample changes ``dFh = -K_h dx`` with exponential
        forgetting (time constant ``stiffness_memory`` s); 0 until the motion says more,
        never negative (a human whose force grows along the motion feeds no lag energy).
        """
        return self._stiffness.update(m.t, m.x, m.Fh)

    def lag_damping(self, m: Measurement) -> float:
        """``b`` N s/m of the lag damper: ``s_b rho K_h tau`` (module docstring)."""
        return self.config.lag_damping * self.rho * self.human_stiffness(m) * self.lag_time()

    def carried_mass(self, m: Measurement) -> float:
        """``Me`` kg: the inertia the environment force shows, ``dFe = -Me dv``.

        Least squares of sample-to-sample changes with the forgetting time
        ``stiffness_memory`` s, never negative. A load carried on the machine (docs/physics.md
        §5 ``mass`` environment) moves with it, and its kinetic energy is braked through the
        human port like the machine's own; a wall in contact inflates the estimate (a
        conservative error for :meth:`braking_reserve`).
        """
        return self._inertia.update(m.t, m.v, m.Fe)

    def braking_reserve(self, m: Measurement, T: float, e: float, Me: float) -> float:
        r"""``R`` J the tank must hold before the valve may fill (docs/physics.md §6b).

        While the machine drives the motion (``v > 0``, the single chamber pushes along
        ``+x`` and cannot brake it), the human brakes it alone: the kinetic energy
        ``(Mp + max(Mv, 0) + Me) v^2/2`` J goes out through the human port, and the tank
        pays it ``rho`` times (``dG/dt`` holds ``rho Fh v``). On top, the force the chamber
        keeps pushing while it vents, above the target (the force error ``e`` N, if
        positive), over the time the push takes to go (``tau_spool + Ts`` s, the spool's
        configured lag and one hold), also rho times; and the exergy the spool, still open
        at its estimated opening ``a``, lets in after the command closes
        (:func:`controllers.books.hold_cost` over ``tau_spool``)::

            R = rho [(Mp + Mv+ + Me) v^2/2 + max(e, 0) v (tau_spool + Ts)] + cost(a, tau_spool)

        0 for ``v <= 0`` (there the chamber's push brakes the motion).
        """
        if m.v <= 0.0:
            return 0.0
        pl = self.plant
        M = pl.Mp + max(self.virtual_mass, 0.0) + Me
        t_close = pl.spool_lag + pl.period
        r = self.rho * (0.5 * M * m.v * m.v + max(e, 0.0) * m.v * t_close)
        if pl.spool_lag > 0.0 and self._spool > 0.0:
            r += max(0.0, books.hold_cost(self._spool, m, T, pl, pl.spool_lag))
        return r

    def _advance_spool(self, u: float, dt: float) -> None:
        """Advance the estimated spool opening (first-order lag, docs/physics.md §3) over a
        hold interval ``dt`` s at the applied command ``u``."""
        lag = self.plant.spool_lag
        u = min(max(u, -1.0), 1.0)
        self._spool = u if lag <= 0.0 else u + (self._spool - u) * math.exp(-dt / lag)

    def servo(self, m: Measurement, T: float, ref: float, dref: float) -> tuple[float, float]:
        """Valve command and force error N: the backstepping flow of the module docstring."""
        pl, c = self.plant, self.config
        V = pl.A1 * max(pl.L0 + m.x, 1e-9)
        e = books.actuator_force(m, pl) - ref
        # nominal flow (no nonlinear damping) for the valve-error regressor psi
        rate0 = dref - c.force_gain * e - c.velocity_coupling * m.v
        need0 = V * rate0 / pl.A1 + pl.gamma * m.p * pl.A1 * m.v       # = gamma R Tf mdot
        psi = pl.A1 * need0 / V                                         # N/s
        phi = pl.A1 * (pl.gamma - 1.0) * (pl.T0 - T) / V                # K/m
        lam = c.force_gain + c.heat_damping * phi * phi + c.valve_damping * psi * psi
        if pl.period > 0.0:
            lam = min(lam, max(c.force_gain, 1.0 / pl.period))
        rate = dref - lam * e - c.velocity_coupling * m.v               # target dFa/dt
        need = V * rate / pl.A1 + pl.gamma * m.p * pl.A1 * m.v
        T_f = pl.Ts if need > 0.0 else T
        mdot = need / (pl.gamma * pl.R * T_f)
        u = valve.opening_for_flow(mdot, m.p, T, pl.ps, pl.Ts, pl.patm, pl.T0,
                                         pl.valve_model, pl.valve_c1, pl.valve_c2, pl.gamma,
                                         pl.R, pl.pcr)
        return u, e

    # ------------------------------------------------------------------ the controller

    def sample(self, m: Measurement) -> float:
        T = self.temperature(m)
        target = self.desired_force(m)
        self._damping = b = self.lag_damping(m)
        lo, hi = self.force_range()
        ref = min(max(target - b * m.v, lo), hi)
        derated = abs(ref - target) > 0.05 * abs(target) + 1.0
        self.force_reference = ref
        dref = self._reference_rate(ref, m.t)
        u, e = self.servo(m, T, ref, dref)
        ee = self.error_energy(e)
        self._ee = ee
        self._n += 1
        self._e2 += e * e
        self._ee_max = max(self._ee_max, ee)
        if self.config.tank:
            if self._n == 1:
                self.tank.initial = self.config.tank_initial + 0.5 * self.virtual_mass * m.v * m.v
            G = self.tank.update(m, T)
            dt = self.plant.period if self.plant.period > 0.0 else 1.0e-4
            Me = self.carried_mass(m)
            R = self.braking_reserve(m, T, e, Me) if self.config.braking_reserve else 0.0
            self._reserve = R
            self._reserve_max = max(self._reserve_max, R)
            u_gated = self.tank.gate(u, m, T, dt, R)
            self._advance_spool(u_gated, dt)
            derated = derated or u_gated != u
            u = u_gated
            self._storage = G - 0.5 * self.virtual_mass * m.v * m.v
        else:
            self._storage = ee
        if abs(u) >= 1.0:
            self._n_sat += 1
        self._n_derated += derated
        return u

    def storage(self, m: Measurement) -> float:
        """``G - Mv v^2/2`` (tank level plus error energy) J; ``Ee`` without the tank.

        Between control samples the tank level is extrapolated to ``m`` (the last supply
        rate held), so the monitor's ``S`` follows the design storage at every output sample.
        """
        if self.config.tank and self._n > 0:
            G, v = self.tank.level_at(m, self.temperature(m))
            return G - 0.5 * self.virtual_mass * v * v
        return self._storage

    def diagnostics(self) -> dict[str, float]:
        n = max(self._n, 1)
        d = {"force_error_rms_sampled": math.sqrt(self._e2 / n),
             "error_energy_final": self._ee, "error_energy_max": self._ee_max,
             "saturated_fraction": self._n_sat / n,
             "derated_fraction": self._n_derated / n, "lag_damping_final": self._damping}
        if self.config.tank:
            d.update(self.tank.diagnostics())
            d.update({"braking_reserve_max": self._reserve_max,
                      "braking_reserve_final": self._reserve})
        return d
