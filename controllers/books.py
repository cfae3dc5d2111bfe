"""Energy books a controller keeps from its own samples (docs/physics.md §6, §6a, §8).

Not a controller: the pieces that the passive controllers and the passivity wrappers share.
Everything here reads only what a :class:`~controllers.base.Measurement` holds (``x, v, p,
T, Fh, Fe``) and the nominal plant (:class:`~controllers.base.PlantInfo`); nothing reads
the simulator's true state.

- :func:`actuator_force`, :func:`supply_rate`, :func:`chamber_exergy` and
  :func:`flow_exergy_rate` evaluate measured quantities (N, W, J, W);
- :class:`SupplyIntegral` integrates the supply rate ``s`` from its samples (trapezoid) and
  keeps a running bound on the quadrature error, the reserve a tank must hold for it;
- :class:`ExergyTank` is the exergy tank of docs/physics.md §6a,
  ``G(t) = G(0) + integral of s - [Mp v^2/2 + W_ex](0..t)``, with the gate that throttles
  filling when ``G`` nears empty (venting is the safe action when ``Ap = A1``);
- :class:`MechanicalTank` is the tank of Franken et al. (2011) on the mechanical port,
  ``E(t) = E(0) + integral of s - [ML v^2/2](0..t)``, with the gate that lets the actuator
  spend only what the tank holds.
"""

from __future__ import annotations

import math

from amplifier.physics import mechanics, storage, valve
from controllers.base import Measurement, PlantInfo


def actuator_force(m: Measurement, pl: PlantInfo) -> float:
    """Measured actuator force ``P A1 - Patm Ap`` N (docs/physics.md §5)."""
    return mechanics.actuator_force(m.p, pl.A1, pl.patm, pl.Ap)


def supply_rate(m: Measurement, rho: float) -> float:
    """Measured supply rate ``((rho+1) Fh + Fe) v`` W (docs/physics.md §6, P10)."""
    return ((rho + 1.0) * m.Fh + m.Fe) * m.v


def chamber_mass(m: Measurement, T: float, pl: PlantInfo) -> float:
    """Air mass kg from the measured ``p``, ``x`` and temperature ``T`` K (P1)."""
    return m.p * pl.A1 * max(pl.L0 + m.x, 1e-9) / (pl.R * T)


def chamber_exergy(m: Measurement, T: float, pl: PlantInfo) -> float:
    """Exergy ``W_ex`` J of the chamber air at the measured state (docs/physics.md §7)."""
    x = max(m.x, 1e-9 - pl.L0)
    return float(storage.exergy(chamber_mass(m, T, pl), T, x, R=pl.R, gamma=pl.gamma,
                                T0=pl.T0, F0=pl.patm * pl.Ap, L0=pl.L0))


def flow_exergy_rate(u: float, m: Measurement, T: float, pl: PlantInfo) -> float:
    """Predicted exergy power ``Pi_flow`` W the valve lets in at opening ``u`` (docs/physics.md §8).

    Uses the nominal valve model at the measured state; linear in ``u`` on each side of 0
    (the flow is proportional to the opening), so ``u * flow_exergy_rate(1)`` for ``u > 0``.
    """
    if u == 0.0:
        return 0.0
    mass = chamber_mass(m, T, pl)
    mdot_in, mdot_out, T_in = valve.three_way(u, m.p, T, pl.ps, pl.Ts, pl.patm, pl.T0,
                                              pl.valve_model, pl.valve_c1, pl.valve_c2,
                                              pl.gamma, pl.R, pl.pcr)
    x = max(m.x, 1e-9 - pl.L0)
    return float(storage.flow_exergy_power(mdot_in, mdot_out, T_in, mass, T, x, R=pl.R,
                                           gamma=pl.gamma, T0=pl.T0, F0=pl.patm * pl.Ap,
                                           L0=pl.L0))


class SupplyIntegral:
    """The integral of the sampled supply rate ``s`` W, by the trapezoid rule, in J.

    ``error`` J is a running bound on the quadrature error: each interval adds
    ``dt |s_k - 2 s_(k-1) + s_(k-2)| / 8`` (the trapezoid's error on a kink of the size of
    the second difference; smooth stretches add ``O(dt^3)``). A tank keeps it in reserve.
    """

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        self.value = 0.0
        self.error = 0.0
        self._t = math.nan
        self._s = math.nan
        self._s2 = math.nan

    def add(self, t: float, s: float) -> float:
        """Add the sample ``s`` W at time ``t`` s; return the increment J."""
        inc = 0.0
        if math.isfinite(self._t) and t > self._t:
            dt = t - self._t
            inc = 0.5 * (self._s + s) * dt
            self.value += inc
            if math.isfinite(self._s2):
                self.error += dt * abs(s - 2.0 * self._s + self._s2) / 8.0
            else:
                self.error += dt * abs(s - self._s) / 8.0
            self._s2 = self._s
        self._t, self._s = t, s
        return inc


def hold_cost(u: float, m: Measurement, T: float, pl: PlantInfo, dt: float,
              max_step: float = 1.0e-3) -> float:
    """Predicted exergy J the valve lets in over a hold interval ``dt`` s at opening ``u``.

    Integrates ``Pi_flow`` (docs/physics.md §8) along the nominal adiabatic chamber model
    (docs/physics.md §4, no heat, the velocity held) from the measured state, by the trapezoid
    rule on Euler sub-steps of at most ``max_step`` s: the cost changes sign when the
    pressure crosses the dead state within the interval (air let into a chamber below
    atmospheric pressure first destroys exergy, then adds it).
    """
    if u == 0.0 or dt <= 0.0:
        return 0.0
    n = max(1, int(math.ceil(dt / max_step)))
    h = dt / n
    F0 = pl.patm * pl.Ap
    x, v = m.x, m.v
    mass = chamber_mass(m, T, pl)
    p = m.p
    cost = 0.0
    prev = None
    for i in range(n + 1):
        xx = max(x, 1e-9 - pl.L0)
        mdot_in, mdot_out, T_in = valve.three_way(u, p, T, pl.ps, pl.Ts, pl.patm, pl.T0,
                                                  pl.valve_model, pl.valve_c1, pl.valve_c2,
                                                  pl.gamma, pl.R, pl.pcr)
        pi = float(storage.flow_exergy_power(mdot_in, mdot_out, T_in, mass, T, xx, R=pl.R,
                                             gamma=pl.gamma, T0=pl.T0, F0=F0, L0=pl.L0))
        if prev is not None:
            cost += 0.5 * (prev + pi) * h
        prev = pi
        if i == n:
            break
        length = max(pl.L0 + xx, 1e-9)
        dT = ((mdot_in * (pl.gamma * T_in - T) - mdot_out * (pl.gamma - 1.0) * T) / mass
              - (pl.gamma - 1.0) * T * v / length)
        mass = max(mass + (mdot_in - mdot_out) * h, 1e-12)
        T = max(T + dT * h, 1.0)
        x = x + v * h
        p = mass * pl.R * T / (pl.A1 * max(pl.L0 + x, 1e-9))
    return cost


def _largest_affordable(cost, lo: float, hi: float, avail: float, iters: int = 12) -> float:
    """Bisection for the opening in ``[lo, hi]`` nearest ``hi`` with ``cost <= avail``
    (``cost(lo) <= avail`` assumed; ``cost`` taken monotone on the interval)."""
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if cost(mid) <= avail:
            lo = mid
        else:
            hi = mid
    return lo


class _Tank:
    """Bookkeeping shared by the tanks: ``level = initial + integral of s - (books - books(0))``.

    Subclasses give :meth:`books` (J at the measured state) and a ``gate``; this class
    keeps the level, its minimum and the energy filled into and spent from it (J).
    """

    def __init__(self, plant: PlantInfo, rho: float, initial: float, reserve: float):
        self.plant = plant
        self.rho = rho
        self.initial = initial
        self.reserve = reserve
        self.supply = SupplyIntegral()
        self.reset()

    def reset(self) -> None:
        self.supply.reset()
        self.level = math.nan
        self._books0 = math.nan
        self.level_min = math.inf
        self.throttled = 0
        self.samples = 0
        self.spent = 0.0
        self.filled = 0.0
        self._prev_level = math.nan

    def books(self, m: Measurement, T: float) -> float:
        """The stored energy J the tank is the complement of, at the measured state."""
        raise NotImplementedError

    def _book(self, m: Measurement, b: float) -> float:
        """Add the sample's supply rate, set the level from the books ``b`` J; return it."""
        if not math.isfinite(self._books0):
            self._books0 = b
        self.level = self.initial + self.supply.value - (b - self._books0)
        if math.isfinite(self._prev_level):
            d = self.level - self._prev_level
            if d >= 0.0:
                self.filled += d
            else:
                self.spent -= d
        self._prev_level = self.level
        self.level_min = min(self.level_min, self.level)
        return self.level

    def diagnostics(self, prefix: str = "tank_") -> dict[str, float]:
        n = max(self.samples, 1)
        return {f"{prefix}level_final": self.level, f"{prefix}level_min": self.level_min,
                f"{prefix}filled": self.filled, f"{prefix}spent": self.spent,
                f"{prefix}quadrature_reserve": self.supply.error,
                f"{prefix}throttled_fraction": self.throttled / n}


class ExergyTank(_Tank):
    """The exergy tank of docs/physics.md §6a, kept from measured signals only.

    ``G(t) = G(0) + integral of s - [Mp v^2/2 + W_ex](0..t)``. With ``S_A = Mp v^2/2 + W_ex
    + G`` the books give ``dS_A/dt = s`` exactly, so the amplifier is passive with
    ``c^2 = S_A(0)`` while ``G >= 0``. ``dG/dt = rho Fh v - Ff v - Pi_flow - Q (1 - T0/T)``:
    friction and heat only credit it; the valve debits it when filling (and, with
    ``Ap = A1``, credits it when venting). The valve moves exergy between ``G`` and
    ``W_ex`` but never changes their sum: only the human port (``rho Fh v < 0``) and the
    sampling error can empty the tank behind the gate's back.

    :meth:`gate` predicts the exergy the command would let in over the next hold interval
    (:func:`hold_cost`, the nominal valve and adiabatic chamber) and keeps the level above
    a reserve (the fixed ``reserve`` J, the quadrature-error bound of the supply integral
    and the human-port drain expected over the interval):

    - near the reserve it shrinks the filling to what the tank affords, below it it shuts
      the filling; it never vents more than the controller asked, unless the tank is
      really empty (a deficit beyond the error bound), where it vents just enough to pay
      the deficit back (with ``Ap = A1`` venting always credits the tank);
    - except while the machine is pushed back against the human (``v < 0`` with
      ``Fh > 0``): there the drain ``rho Fh v`` is not the valve's, throttling would let
      the load come back harder onto the human, and filling only moves exergy from ``G``
      into ``W_ex``, which the margin ``G + Mp v^2/2 + W_ex`` still holds, so the command
      passes unchanged.

    Parameters
    ----------
    plant : PlantInfo
    rho : float
        Supply-rate gain of the controller.
    initial : float
        ``G(0)`` J.
    reserve : float
        Fixed reserve J (measurement noise, delay, the hold-interval prediction error).
    safety : float
        Factor on the predicted cost of the next hold interval (>= 1).
    """

    def __init__(self, plant: PlantInfo, rho: float, initial: float, reserve: float,
                 safety: float = 1.5, pushed_back: bool = True):
        self.pushed_back = pushed_back
        self.safety = safety
        super().__init__(plant, rho, initial, reserve)

    def reset(self) -> None:
        super().reset()
        self._t_last = math.nan
        self._ref_t = math.nan
        self.pushed = 0
        self.held = 0

    def books(self, m: Measurement, T: float) -> float:
        """``Mp v^2/2 + W_ex`` J at the measured state."""
        return 0.5 * self.plant.Mp * m.v * m.v + chamber_exergy(m, T, self.plant)

    def update(self, m: Measurement, T: float) -> float:
        """Book the sample ``m`` (temperature ``T`` K); return the tank level ``G`` J."""
        self._s_last = supply_rate(m, self.rho)
        self.supply.add(m.t, self._s_last)
        b = self.books(m, T)
        self._t_last, self._books_last, self._v_last = m.t, b, m.v
        return self._book(m, b)

    def level_at(self, m: Measurement, T: float) -> tuple[float, float]:
        """``(G, v)`` for reporting the storage at the (true) state ``m``: at a control
        sample the booked level and the velocity the controller measured; between samples
        the level extrapolated (the last supply rate held, the books' change since the
        sample taken from the reporting calls themselves where one fell on the sample, so
        sensor noise does not enter, else from the sample's books) and ``m.v``. Energies J,
        velocity m/s."""
        if not math.isfinite(self.level):
            return self.initial, m.v
        if m.t <= self._t_last:
            self._ref_books, self._ref_t = self.books(m, T), self._t_last
            return self.level, self._v_last
        base = self._ref_books if self._ref_t == self._t_last else self._books_last
        return self.level + self._s_last * (m.t - self._t_last) - (self.books(m, T) - base), m.v

    def gate(self, u: float, m: Measurement, T: float, dt: float,
             braking_reserve: float = 0.0) -> float:
        """The valve command nearest ``u`` that keeps the predicted level above the reserve.

        ``braking_reserve`` J (>= 0) is held on top of the fixed reserve before any filling
        is let in: what the human's braking of the motion and the lagging spool will still
        cost the tank (docs/physics.md §6b, :meth:`PassiveForceScaling.braking_reserve`). It
        only throttles filling; the pushed-back and empty-tank branches ignore it.
        """
        self.samples += 1
        pl = self.plant
        drain = min(0.0, self.rho * m.Fh * m.v) * dt  # human-port drain the valve cannot stop
        avail0 = self.level - self.reserve - self.supply.error + drain
        avail = avail0 - braking_reserve if u > 0.0 else avail0
        if avail < avail0 and avail < 0.0 <= avail0:
            self.held += 1
        if self.pushed_back and m.v < 0.0 and m.Fh > 0.0 and avail0 < 0.0:
            # The machine is pushed back against the human: the drain rho Fh v is not the
            # valve's, and throttling would make it worse (the human would carry more of
            # the load while it moves back). Filling only moves exergy from G to W_ex,
            # which the margin G + Mp v^2/2 + W_ex still holds: the servo goes on.
            self.pushed += 1
            return u
        def cost(uu: float) -> float:
            c = hold_cost(uu, m, T, pl, dt)
            return c * self.safety if c > 0.0 else c / self.safety

        c_u = cost(u)
        if c_u <= avail or (u <= 0.0 and c_u <= 0.0):
            return u
        if cost(0.0) <= avail:
            # Near the reserve: shrink the filling (or, where venting costs exergy, Ap < A1
            # near atmospheric pressure, the venting) to what the tank affords.
            u_g = _largest_affordable(cost, 0.0, u, avail)
        elif self.level - self.supply.error >= 0.0:
            u_g = 0.0   # below the reserve, not empty: no filling, no added venting
        else:
            # Empty (a deficit the books are sure of): vent just enough to pay it back, if
            # venting credits the tank (always with Ap = A1), else shut.
            lo = min(u, 0.0)
            c_full = cost(-1.0)
            if c_full <= avail:
                u_g = -_largest_affordable(lambda w: cost(-w), 1.0, -lo, avail)
            elif c_full < min(cost(lo), 0.0):
                u_g = -1.0
            else:
                u_g = lo if cost(lo) <= 0.0 else 0.0
        self.throttled += 1
        return u_g

    def diagnostics(self, prefix: str = "tank_") -> dict[str, float]:
        return {**super().diagnostics(prefix),
                f"{prefix}pushed_back_fraction": self.pushed / max(self.samples, 1),
                f"{prefix}braking_held_fraction": self.held / max(self.samples, 1)}


class MechanicalTank(_Tank):
    """The energy tank of Franken et al. (2011) on the amplifier's mechanical port.

    ``E(t) = E(0) + integral of s - [ML v^2/2](0..t)``: with ``S = ML v^2/2 + E`` the books
    give ``dS/dt = s``, passive while ``E >= 0``. Expanded with the mechanics of
    docs/physics.md §5, ``dE/dt = (rho - Mv/Mp) Fh v - (Mv/Mp) Fe v - (ML/Mp) (Fa + Ff) v``: the
    tank is filled by the scaled human input and by friction, and the actuator spends
    ``(ML/Mp) Fa v`` from it. :meth:`gate` lets the actuator spend only what the tank holds:
    when the predicted level falls below the reserve while the actuator pushes along the
    motion, it vents (a pneumatic actuator cannot drop its force at once: the gas spring
    keeps pushing after the gate closes, which is where this tank leaks).
    """

    def __init__(self, plant: PlantInfo, rho: float, virtual_mass: float, initial: float,
                 reserve: float):
        self.virtual_mass = virtual_mass
        super().__init__(plant, rho, initial, reserve)

    def books(self, m: Measurement, T: float) -> float:
        """``ML v^2/2`` J, the locked system's kinetic energy at the measured velocity."""
        return 0.5 * (self.plant.Mp + self.virtual_mass) * m.v * m.v

    def update(self, m: Measurement, T: float) -> float:
        """Book the sample ``m``; return the tank level ``E`` J."""
        self.supply.add(m.t, supply_rate(m, self.rho))
        return self._book(m, self.books(m, T))

    def gate(self, u: float, m: Measurement, T: float, dt: float) -> float:
        """``u``, or a full vent where the actuator would spend more than the tank holds."""
        self.samples += 1
        pl = self.plant
        Mv = self.virtual_mass
        ML = pl.Mp + Mv
        rate = ((self.rho - Mv / pl.Mp) * m.Fh * m.v - Mv / pl.Mp * m.Fe * m.v
                - ML / pl.Mp * actuator_force(m, pl) * m.v)
        avail = self.level - self.reserve - self.supply.error + min(rate, 0.0) * dt
        if avail >= 0.0:
            return u
        self.throttled += 1
        if m.v > 0.0:
            return -1.0 if m.p > pl.patm else min(u, 0.0)
        return u
