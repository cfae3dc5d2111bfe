"""Energy books a controller keeps from its own samples (docs/physics.md §6, §6a, §8).

Not a controller: the pieces that the passive controllers and the passivity wrappers share.
Everything here reads only what a :class:`~amplifier.controllers.base.Measurement` holds (``t, x, v,
p, T, Fh, Fe``, passed as floats) and the nominal plant (:class:`~amplifier.controllers.base.PlantInfo`); nothing reads
the simulator's true state.

The books are flat laws (functions over two float arrays, the numbers ``k`` and the state
``st``), so :mod:`amplifier.compiled` compiles them unchanged and the Python controllers
call the very same code:

- the *plant numbers* ``K_*`` (:func:`plant_numbers`): the common numbers of
  :mod:`amplifier.controllers.base` followed by the rest of :class:`~amplifier.controllers.base.PlantInfo`;
  every law that keeps books starts its numbers with them;
- :func:`supply_add` integrates the supply rate ``s`` from its samples (trapezoid) into a
  block of five state entries (``SI_*`` from an offset) and keeps a running bound on the
  quadrature error, the reserve a tank must hold for it;
- the *tank* (``T_*``, the first :data:`N_TANK_S` entries of a law's state; its numbers
  ``K_RESERVE``, ``K_SAFETY`` after the plant numbers):
  :func:`exergy_update`, :func:`exergy_level_at` and :func:`exergy_gate` are the exergy
  tank of docs/physics.md §6a, ``G(t) = G(0) + integral of s - [Mp v^2/2 + W_ex](0..t)``,
  with the gate that throttles filling when ``G`` nears empty (venting is the safe action
  when ``Ap = A1``); :func:`mechanical_update` and :func:`mechanical_gate` the tank of
  Franken et al. (2011) on the mechanical port, ``E(t) = E(0) + integral of s - [ML
  v^2/2](0..t)``, with the gate that lets the actuator spend only what the tank holds;
- :func:`slope_update` is an on-line least squares of ``dy = -k dx`` with forgetting (five
  state entries from an offset);
- :func:`inertia_update` estimates the carried inertia from ``Fe`` against the
  acceleration, a wall's stiffness and damping fitted apart (:data:`N_INERTIA` state
  entries from an offset).
"""

from __future__ import annotations

import math

import numpy as np

from amplifier.physics import mechanics, storage, valve
from amplifier.controllers import base
from amplifier.controllers.base import PlantInfo

# ------------------------------------------------------------------ the plant numbers
# the common numbers of amplifier.controllers.base (Mp kg, Mv kg, rho, Patm Pa, Ap m^2, A1 m^2,
# Ps Pa), then: Ts K, L0 m, gamma, R J/(kg K), T0 K, valve model, c1, c2, pcr, control
# period s (0: continuous), spool lag s, the choked orifice flow function psi (§3, P5:
# computed once, a power the flows need at every choked evaluation); then the tank's:
# reserve J, safety, pushed-back rule (1 on).
K_MP, K_MV, K_RHO, K_PATM, K_AP, K_A1, K_PS = (base.K_MP, base.K_MV, base.K_RHO, base.K_PATM,
                                               base.K_AP, base.K_A1, base.K_PS)
(K_TS, K_L0, K_GAMMA, K_R, K_T0, K_VALVE, K_C1, K_C2, K_PCR, K_PERIOD,
 K_LAG, K_PSI) = range(base.N_COMMON, base.N_COMMON + 12)
N_PLANT = base.N_COMMON + 12
K_RESERVE, K_SAFETY = range(N_PLANT, N_PLANT + 2)
N_TANK_K = N_PLANT + 2

# ------------------------------------------------------------------ the supply integral
# five entries from an offset: the integral J, its error bound J, the last sample's time s,
# its supply rate W and the one before W
SI_VALUE, SI_ERROR, SI_T, SI_S, SI_S2 = range(5)
N_SUPPLY = 5

# ------------------------------------------------------------------ the tank's state
# the supply integral, then the level J, the books at the first sample J, the lowest level
# J, samples throttled, samples gated, energy spent J, energy filled J, the level at the
# sample before J, G(0) J, the last supply rate W, time s, books J and velocity m/s of the
# last sample, the books a reporting call took at that sample J and its time s, samples
# let through pushed back, samples where the braking reserve held the filling
(T_LEVEL, T_BOOKS0, T_LEVEL_MIN, T_THROTTLED, T_SAMPLES, T_SPENT, T_FILLED, T_PREV_LEVEL,
 T_INITIAL, T_S_LAST, T_T_LAST, T_BOOKS_LAST, T_V_LAST, T_REF_BOOKS, T_REF_T, T_PUSHED,
 T_HELD) = range(N_SUPPLY, N_SUPPLY + 17)
N_TANK_S = N_SUPPLY + 17

# ------------------------------------------------------------------ a forgetting slope
# five entries from an offset: the last sample's x, y and time s, sum dx^2, sum dx dy
SL_X, SL_Y, SL_T, SL_XX, SL_XY = range(5)
N_SLOPE = 5


def plant_numbers(n: int, plant: PlantInfo, rho: float, virtual_mass: float) -> np.ndarray:
    """``n`` numbers with the plant numbers (``K_*`` up to :data:`N_PLANT`) filled in."""
    k = base.law_numbers(n, plant, rho, virtual_mass)
    k[K_TS], k[K_L0], k[K_GAMMA] = plant.Ts, plant.L0, plant.gamma
    k[K_R], k[K_T0] = plant.R, plant.T0
    k[K_VALVE], k[K_C1], k[K_C2] = plant.valve_model, plant.valve_c1, plant.valve_c2
    k[K_PCR] = plant.pcr
    k[K_PERIOD], k[K_LAG] = plant.period, plant.spool_lag
    k[K_PSI] = valve.choked_flow_function(plant.gamma)
    return k


def hold_period(k) -> float:
    """The hold interval s the gates predict over: the control period, 1e-4 s if continuous."""
    return k[K_PERIOD] if k[K_PERIOD] > 0.0 else 1.0e-4


# ------------------------------------------------------------------ flat books


def exergy_at(k, x, p, T) -> float:
    """Exergy ``W_ex`` J of the chamber air at the measured ``x`` m, ``p`` Pa, ``T`` K
    (docs/physics.md §7), the air mass from the gas law (P1), over the plant numbers ``k``."""
    mass = p * k[K_A1] * max(k[K_L0] + x, 1e-9) / (k[K_R] * T)
    xx = max(x, 1e-9 - k[K_L0])
    return float(storage.exergy(mass, T, xx, R=k[K_R], gamma=k[K_GAMMA], T0=k[K_T0],
                                F0=k[K_PATM] * k[K_AP], L0=k[K_L0]))


def supply_reset(st, o) -> None:
    """Empty the supply integral at offset ``o`` of the state ``st``."""
    st[o + SI_VALUE] = 0.0
    st[o + SI_ERROR] = 0.0
    st[o + SI_T] = math.nan
    st[o + SI_S] = math.nan
    st[o + SI_S2] = math.nan


def supply_add(st, o, t, s) -> float:
    """Add the supply-rate sample ``s`` W at time ``t`` s to the integral at offset ``o``;
    return the increment J.

    Trapezoid rule; the error bound ``st[o + SI_ERROR]`` J adds ``dt |s_k - 2 s_(k-1) +
    s_(k-2)| / 8`` per interval (the trapezoid's error on a kink of the size of the second
    difference; smooth stretches add ``O(dt^3)``). A tank keeps it in reserve.
    """
    inc = 0.0
    if math.isfinite(st[o + SI_T]) and t > st[o + SI_T]:
        dt = t - st[o + SI_T]
        inc = 0.5 * (st[o + SI_S] + s) * dt
        st[o + SI_VALUE] += inc
        if math.isfinite(st[o + SI_S2]):
            st[o + SI_ERROR] += dt * abs(s - 2.0 * st[o + SI_S] + st[o + SI_S2]) / 8.0
        else:
            st[o + SI_ERROR] += dt * abs(s - st[o + SI_S]) / 8.0
        st[o + SI_S2] = st[o + SI_S]
    st[o + SI_T] = t
    st[o + SI_S] = s
    return inc


def slope_reset(st, o) -> None:
    """Forget the slope estimate at offset ``o``."""
    st[o + SL_X] = math.nan
    st[o + SL_Y] = math.nan
    st[o + SL_T] = math.nan
    st[o + SL_XX] = 0.0
    st[o + SL_XY] = 0.0


def slope_update(st, o, memory, floor, t, x, y) -> float:
    """On-line least squares of ``dy = -k dx`` over sample-to-sample changes, with
    exponential forgetting of time constant ``memory`` s (state at offset ``o``): take the
    sample ``(x, y)`` at time ``t`` s and return the estimate ``k`` after it, never negative
    and 0 until the changes say more (``sum dx^2 <= floor``). Estimates the human's
    stiffness ``K_h`` N/m from ``(x, Fh)`` and the carried inertia ``Me`` kg from ``(v, Fe)``."""
    f = forgetting(st[o + SL_T], memory, t)
    return slope_update_by(st, o, f, floor, t, x, y)


def forgetting(t_last, memory, t) -> float:
    """The forgetting factor ``exp(-(t - t_last)/memory)`` of an update at ``t`` s after one
    at ``t_last`` s (``memory`` s); 1 where there is no earlier update (``t_last`` nan)."""
    if math.isfinite(t_last) and t > t_last:
        return math.exp(-(t - t_last) / memory)
    return 1.0


def slope_update_by(st, o, f, floor, t, x, y) -> float:
    """:func:`slope_update` with its forgetting factor ``f`` given (:func:`forgetting` of
    the last sample's time ``st[o + SL_T]``): several estimates updated at the same times
    share it."""
    if math.isfinite(st[o + SL_X]) and t > st[o + SL_T]:
        dx, dy = x - st[o + SL_X], y - st[o + SL_Y]
        st[o + SL_XX] = f * st[o + SL_XX] + dx * dx
        st[o + SL_XY] = f * st[o + SL_XY] + dx * dy
    st[o + SL_X] = x
    st[o + SL_Y] = y
    st[o + SL_T] = t
    return max(0.0, -st[o + SL_XY] / st[o + SL_XX]) if st[o + SL_XX] > floor else 0.0


# ------------------------------------------------------------------ the carried inertia
# from an offset: the last sample's t s, x m, v m/s, Fe N; the last interval's mean x m,
# mean v m/s, mean Fe N and acceleration m/s^2 (nan until known); the forgetting sums of
# the regressors' products (acc acc, acc x, acc v, x x, x v, v v) and of their products
# with dFe (acc, x, v)
(IN_T, IN_X, IN_V, IN_F, IN_XM, IN_VM, IN_FM, IN_A, IN_AA, IN_AX, IN_AV, IN_XX, IN_XV,
 IN_VV, IN_AF, IN_XF, IN_VF) = range(17)
N_INERTIA = 17


def inertia_reset(st, o) -> None:
    """Forget the carried-inertia estimate at offset ``o``."""
    for i in range(N_INERTIA):
        st[o + i] = 0.0
    for i in (IN_T, IN_X, IN_V, IN_F, IN_XM, IN_VM, IN_FM, IN_A):
        st[o + i] = math.nan


def inertia_update(st, o, memory, t, x, v, Fe, ridge=1.0e-6) -> float:
    r"""On-line estimate of the carried inertia ``Me`` kg from the environment's force
    ``Fe`` N, one that a wall in contact does not enter (docs/physics.md §6b).

    A carried mass obeys ``Fe = -Me dv/dt + F0`` (its weight ``F0`` constant) and a wall
    in contact ``Fe = -k x - c v + F0``: over the sample-to-sample changes of the
    interval means (the backward difference of ``v`` is the interval's mean acceleration,
    so ``Fe``, ``x`` and ``v`` are averaged over the same interval)::

        dFe = -Me d(dv/dt) - k dx - c dv

    a least squares over the three regressors with exponential forgetting of time
    constant ``memory`` s (state at offset ``o``, :data:`N_INERTIA` entries), solved on
    the regressors scaled to unit variance with a small ``ridge`` on the wall's two (so
    a motion that does not tell them apart is read as inertia). Takes the sample
    ``(t s, x m, v m/s, Fe N)``; returns ``Me >= 0`` kg, 0 until the changes say more.
    """
    return inertia_update_by(st, o, forgetting(st[o + IN_T], memory, t), t, x, v, Fe, ridge)


def inertia_update_by(st, o, f, t, x, v, Fe, ridge=1.0e-6) -> float:
    """:func:`inertia_update` with its forgetting factor ``f`` given (:func:`forgetting` of
    the last sample's time ``st[o + IN_T]``)."""
    if math.isfinite(st[o + IN_T]) and t > st[o + IN_T]:
        dt = t - st[o + IN_T]
        a = (v - st[o + IN_V]) / dt
        xm = 0.5 * (x + st[o + IN_X])
        vm = 0.5 * (v + st[o + IN_V])
        fm = 0.5 * (Fe + st[o + IN_F])
        if math.isfinite(st[o + IN_A]):
            da, dx, dv = a - st[o + IN_A], xm - st[o + IN_XM], vm - st[o + IN_VM]
            dF = fm - st[o + IN_FM]
            st[o + IN_AA] = f * st[o + IN_AA] + da * da
            st[o + IN_AX] = f * st[o + IN_AX] + da * dx
            st[o + IN_AV] = f * st[o + IN_AV] + da * dv
            st[o + IN_XX] = f * st[o + IN_XX] + dx * dx
            st[o + IN_XV] = f * st[o + IN_XV] + dx * dv
            st[o + IN_VV] = f * st[o + IN_VV] + dv * dv
            st[o + IN_AF] = f * st[o + IN_AF] + da * dF
            st[o + IN_XF] = f * st[o + IN_XF] + dx * dF
            st[o + IN_VF] = f * st[o + IN_VF] + dv * dF
        st[o + IN_A] = a
        st[o + IN_XM] = xm
        st[o + IN_VM] = vm
        st[o + IN_FM] = fm
    st[o + IN_T] = t
    st[o + IN_X] = x
    st[o + IN_V] = v
    st[o + IN_F] = Fe
    saa, sxx, svv = st[o + IN_AA], st[o + IN_XX], st[o + IN_VV]
    if not (saa > 1e-12 and sxx > 0.0 and svv > 0.0):
        return 0.0
    # scaled normal equations: unit diagonal, ridge on the wall's regressors
    na, nx, nv = math.sqrt(saa), math.sqrt(sxx), math.sqrt(svv)
    m11 = 1.0
    m12 = st[o + IN_AX] / (na * nx)
    m13 = st[o + IN_AV] / (na * nv)
    m22 = 1.0 + ridge
    m23 = st[o + IN_XV] / (nx * nv)
    m33 = 1.0 + ridge
    b1 = st[o + IN_AF] / na
    b2 = st[o + IN_XF] / nx
    b3 = st[o + IN_VF] / nv
    c11 = m22 * m33 - m23 * m23
    c12 = m13 * m23 - m12 * m33
    c13 = m12 * m23 - m13 * m22
    det = m11 * c11 + m12 * c12 + m13 * c13
    if not det > 1e-12:
        return 0.0
    y1 = (c11 * b1 + c12 * b2 + c13 * b3) / det   # the scaled coefficient of d(dv/dt)
    return max(0.0, -y1 / na)


def adiabatic_step(mass, T, length, v, mdot_in, mdot_out, T_in, gamma, h):
    """One explicit Euler step of ``h`` s of the nominal adiabatic chamber (docs/physics.md
    §4): air mass ``mass`` kg at ``T`` K in a chamber of length ``length`` m moving at ``v``
    m/s, with ``mdot_in, mdot_out`` kg/s through the valve and inflow at ``T_in`` K.
    Returns ``(mass kg, T K)`` after it."""
    dT = ((mdot_in * (gamma * T_in - T) - mdot_out * (gamma - 1.0) * T) / mass
          - (gamma - 1.0) * T * v / length)
    return max(mass + (mdot_in - mdot_out) * h, 1e-12), max(T + dT * h, 1.0)


def hold_cost(k, u, x, v, p, T, dt, max_step=1.0e-3) -> float:
    """Predicted exergy J the valve lets in over a hold interval ``dt`` s at opening ``u``,
    from the measured ``x`` m, ``v`` m/s, ``p`` Pa, ``T`` K (plant numbers ``k``).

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
    L0, A1, R, gamma = k[K_L0], k[K_A1], k[K_R], k[K_GAMMA]
    F0 = k[K_PATM] * k[K_AP]
    mass = p * A1 * max(L0 + x, 1e-9) / (R * T)
    cost = 0.0
    prev = 0.0
    for i in range(n + 1):
        xx = max(x, 1e-9 - L0)
        mdot_in, mdot_out, T_in = valve.three_way(u, p, T, k[K_PS], k[K_TS], k[K_PATM],
                                                  k[K_T0], int(k[K_VALVE]), k[K_C1],
                                                  k[K_C2], gamma, R, k[K_PCR], k[K_PSI])
        pi = float(storage.flow_exergy_power(mdot_in, mdot_out, T_in, mass, T, xx, R=R,
                                             gamma=gamma, T0=k[K_T0], F0=F0, L0=L0))
        if i > 0:
            cost += 0.5 * (prev + pi) * h
        prev = pi
        if i == n:
            break
        mass, T = adiabatic_step(mass, T, max(L0 + xx, 1e-9), v, mdot_in, mdot_out, T_in,
                                 gamma, h)
        x = x + v * h
        p = mass * R * T / (A1 * max(L0 + x, 1e-9))
    return cost


def gate_cost(k, u, x, v, p, T, dt) -> float:
    """:func:`hold_cost` as the exergy gate charges it: times ``k[K_SAFETY]`` when it costs,
    divided by it when it credits (J)."""
    c = hold_cost(k, u, x, v, p, T, dt)
    return c * k[K_SAFETY] if c > 0.0 else c / k[K_SAFETY]


def largest_affordable(k, sign, lo, hi, avail, x, v, p, T, dt, iters=12) -> float:
    """Bisection for the ``w`` in ``[lo, hi]`` nearest ``hi`` with ``gate_cost(sign w) <=
    avail`` J (``gate_cost(sign lo) <= avail`` assumed; the cost taken monotone there)."""
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if gate_cost(k, sign * mid, x, v, p, T, dt) <= avail:
            lo = mid
        else:
            hi = mid
    return lo


def tank_reset(st, initial) -> None:
    """Reset the tank (the first :data:`N_TANK_S` entries of ``st``) to ``G(0) = initial`` J."""
    supply_reset(st, 0)
    for i in range(N_SUPPLY, N_TANK_S):
        st[i] = 0.0
    st[T_LEVEL] = math.nan
    st[T_BOOKS0] = math.nan
    st[T_LEVEL_MIN] = math.inf
    st[T_PREV_LEVEL] = math.nan
    st[T_INITIAL] = initial
    st[T_S_LAST] = math.nan
    st[T_T_LAST] = math.nan
    st[T_BOOKS_LAST] = math.nan
    st[T_V_LAST] = math.nan
    st[T_REF_BOOKS] = math.nan
    st[T_REF_T] = math.nan


def tank_book(st, b) -> float:
    """Set the level from the books ``b`` J (``level = G(0) + integral of s - (b - b(0))``),
    book what was filled and spent; return the level J."""
    if not math.isfinite(st[T_BOOKS0]):
        st[T_BOOKS0] = b
    level = st[T_INITIAL] + st[SI_VALUE] - (b - st[T_BOOKS0])
    st[T_LEVEL] = level
    if math.isfinite(st[T_PREV_LEVEL]):
        d = level - st[T_PREV_LEVEL]
        if d >= 0.0:
            st[T_FILLED] += d
        else:
            st[T_SPENT] -= d
    st[T_PREV_LEVEL] = level
    st[T_LEVEL_MIN] = min(st[T_LEVEL_MIN], level)
    return level


def exergy_books(k, x, v, p, T) -> float:
    """``Mp v^2/2 + W_ex`` J at the measured state (the exergy tank's books)."""
    return 0.5 * k[K_MP] * v * v + exergy_at(k, x, p, T)


def exergy_update(k, st, t, x, v, p, T, Fh, Fe) -> float:
    """Book the sample in the exergy tank (temperature ``T`` K, finite); return ``G`` J."""
    s = ((k[K_RHO] + 1.0) * Fh + Fe) * v  # the supply rate W (docs/physics.md §6)
    st[T_S_LAST] = s
    supply_add(st, 0, t, s)
    b = exergy_books(k, x, v, p, T)
    st[T_T_LAST] = t
    st[T_BOOKS_LAST] = b
    st[T_V_LAST] = v
    return tank_book(st, b)


def level_at_sample(st) -> float:
    """The level J a reporting call at a control sample returns where it is given the
    state the sample measured: the sample's books are its reference (what
    :func:`exergy_level_at` would compute again), taken without computing them."""
    st[T_REF_BOOKS] = st[T_BOOKS_LAST]
    st[T_REF_T] = st[T_T_LAST]
    return st[T_LEVEL]


def exergy_level_at(k, st, t, x, v, p, T):
    """``(G J, v m/s)`` for reporting the storage at the (true) state: at a control sample
    the booked level and the velocity the controller measured; between samples the level
    extrapolated (the last supply rate held, the books' change since the sample taken from
    the reporting calls themselves where one fell on the sample, so sensor noise does not
    enter, else from the sample's books) and ``v``."""
    if not math.isfinite(st[T_LEVEL]):
        return st[T_INITIAL], v
    if t <= st[T_T_LAST]:
        st[T_REF_BOOKS] = exergy_books(k, x, v, p, T)
        st[T_REF_T] = st[T_T_LAST]
        return st[T_LEVEL], st[T_V_LAST]
    ref = st[T_REF_BOOKS] if st[T_REF_T] == st[T_T_LAST] else st[T_BOOKS_LAST]
    return (st[T_LEVEL] + st[T_S_LAST] * (t - st[T_T_LAST])
            - (exergy_books(k, x, v, p, T) - ref)), v


def exergy_gate(k, st, u, t, x, v, p, T, Fh, Fe, dt, braking_reserve) -> float:
    """The valve command nearest ``u`` that keeps the predicted level above the reserve
    (:func:`exergy_gate_rule` with its "pushed back" rule)."""
    return exergy_gate_rule(k, st, u, t, x, v, p, T, Fh, Fe, dt, braking_reserve, 1.0)


def flow_exergy_bounds(k) -> tuple[float, float]:
    r"""Upper bounds W per unit opening of the exergy power ``Pi_flow`` the valve can let
    in (docs/physics.md §8), whatever the chamber's state: ``(filling, venting)``.

    With ``e_m = cv (T - T0) - cp T0 ln(T/T0) + R T0 ln(A1 p / F0)`` (the gas law in
    :func:`amplifier.physics.storage.specific_exergy`), air entering at ``Tin`` carries
    ``(1 - T0/T)(cp Tin - cv T) + e_m``, whose derivative in ``T`` is ``cp T0 (Tin - T)/T^2``:
    at most ``cp T0 phi(Tin/T0) + R T0 ln(A1 p / F0)`` (at ``T = Tin``), with ``p <= ps``
    from the supply and ``p <= Patm`` from the exhaust. Air leaving carries ``-(cp T0
    phi(T/T0) + R T0 ln(A1 p / F0)) <= 0`` where ``A1 p >= F0`` (from the chamber to the
    supply, ``p > ps``; to the exhaust, ``p > Patm``, if ``A1 >= Ap``). The mass flow is at
    most the choked flow of the full opening from the source (the nominal valve of §3,
    :func:`amplifier.physics.valve.port_flow` into an empty chamber). A bound is ``inf``
    where its sign argument fails (``A1 ps < Patm Ap``, or ``A1 < Ap`` for venting).
    """
    A1, R, gamma, T0, patm = k[K_A1], k[K_R], k[K_GAMMA], k[K_T0], k[K_PATM]
    F0 = patm * k[K_AP]
    ps, Ts = k[K_PS], k[K_TS]
    cp = gamma * R / (gamma - 1.0)
    model = int(k[K_VALVE])
    fill = math.inf
    if A1 * ps >= F0 and Ts > 0.0 and T0 > 0.0:
        r = Ts / T0 - 1.0
        e_in = cp * T0 * (r - math.log1p(r)) + R * T0 * math.log(A1 * ps / F0)
        q = valve.port_flow(ps, Ts, 0.0, Ts, 1.0, model, k[K_C1], k[K_C2], gamma, R,
                            k[K_PCR], k[K_PSI])
        fill = q * max(e_in, 0.0)
    vent = math.inf
    if A1 >= k[K_AP] and T0 > 0.0:
        e_in = R * T0 * math.log(A1 / k[K_AP])
        q = valve.port_flow(patm, T0, 0.0, T0, 1.0, model, k[K_C1], k[K_C2], gamma, R,
                            k[K_PCR], k[K_PSI])
        vent = q * max(e_in, 0.0)
    return fill, vent


BOUND_SLACK = 1.0e-6
"""Relative slack J/J of :func:`hold_cost_bound` over the rounding of the computed cost
(on top of :data:`BOUND_FLOOR`)."""
BOUND_FLOOR = 1.0e-9
"""Absolute slack J of :func:`hold_cost_bound` (the rounding of the computed cost is about
1e-13 J at physical states)."""


def hold_cost_bound(u, dt, fill_rate, vent_rate) -> float:
    """An upper bound J of :func:`hold_cost` at opening ``u`` over ``dt`` s from the
    per-opening bounds ``fill_rate, vent_rate`` W of :func:`flow_exergy_bounds`: the
    trapezoid of ``Pi_flow`` samples over ``dt`` is at most ``dt`` times their bound, plus
    the slack for rounding (:data:`BOUND_SLACK`, :data:`BOUND_FLOOR`)."""
    if u == 0.0 or dt <= 0.0:
        return 0.0
    rate = fill_rate if u > 0.0 else vent_rate
    return dt * min(abs(u), 1.0) * rate * (1.0 + BOUND_SLACK) + BOUND_FLOOR


def exergy_gate_rule(k, st, u, t, x, v, p, T, Fh, Fe, dt, braking_reserve,
                     pushed_back) -> float:
    """:func:`exergy_gate_bounded` without a bound on the command's cost."""
    return exergy_gate_bounded(k, st, u, t, x, v, p, T, Fh, Fe, dt, braking_reserve,
                               pushed_back, math.inf)


def gate_available(k, st, Fh, v, dt) -> float:
    """What the tank may spend over the next hold ``dt`` s before any braking reserve (J): the
    level less the fixed reserve, the supply integral's error bound and the human-port drain
    ``rho Fh v dt`` the valve cannot stop (where negative), at the measured ``Fh`` N and
    ``v`` m/s (docs/physics.md §6a, §6b)."""
    drain = min(0.0, k[K_RHO] * Fh * v) * dt
    return st[T_LEVEL] - k[K_RESERVE] - st[SI_ERROR] + drain


def exergy_gate_bounded(k, st, u, t, x, v, p, T, Fh, Fe, dt, braking_reserve,
                        pushed_back, cost_bound) -> float:
    """The valve command nearest ``u`` that keeps the predicted level above the reserve.

    Predicts the exergy the command would let in over the hold interval ``dt`` s
    (:func:`hold_cost`, the nominal valve and adiabatic chamber) and keeps the level above
    a reserve (``k[K_RESERVE]`` J, the quadrature-error bound of the supply integral and
    the human-port drain expected over the interval):

    - near the reserve it shrinks the filling to what the tank affords, below it it shuts
      the filling; it never vents more than the controller asked, unless the tank is
      really empty (a deficit beyond the error bound), where it vents just enough to pay
      the deficit back (with ``Ap = A1`` venting always credits the tank);
    - except while the machine is pushed back against the human (``v < 0`` with ``Fh >
      0``, ``pushed_back`` non-zero): there the drain ``rho Fh v`` is not the valve's,
      throttling would let the load come back harder onto the human, and filling only
      moves exergy from ``G`` into ``W_ex``, which the margin ``G + Mp v^2/2 + W_ex`` still
      holds, so the command passes unchanged.

    ``braking_reserve`` J (>= 0) is held on top of the fixed reserve before any filling is
    let in: what the human's braking of the motion and the lagging spool will still cost
    the tank (docs/physics.md §6b, :func:`amplifier.controllers.passive_force_scaling.braking_reserve`).
    It only throttles filling; the pushed-back and empty-tank branches ignore it.

    ``cost_bound`` J (``inf``: none) is an upper bound of :func:`hold_cost` of ``u``
    (:func:`hold_cost_bound`): where the gate's charge of it fits in what the tank may
    spend, ``u`` passes without the prediction, which then could not have refused it (the
    same decision, for a fraction of the cost).
    """
    st[T_SAMPLES] += 1.0
    avail0 = gate_available(k, st, Fh, v, dt)
    avail = avail0 - braking_reserve if u > 0.0 else avail0
    if avail < avail0 and avail < 0.0 <= avail0:
        st[T_HELD] += 1.0
    if pushed_back != 0.0 and v < 0.0 and Fh > 0.0 and avail0 < 0.0:
        # The machine is pushed back against the human: the drain rho Fh v is not the
        # valve's, and throttling would make it worse (the human would carry more of the
        # load while it moves back). Filling only moves exergy from G to W_ex, which the
        # margin G + Mp v^2/2 + W_ex still holds: the servo goes on.
        st[T_PUSHED] += 1.0
        return u
    if cost_bound * k[K_SAFETY] <= avail or (u <= 0.0 and cost_bound <= 0.0):
        return u   # gate_cost(u) <= the bound's charge <= avail: it would pass
    c_u = gate_cost(k, u, x, v, p, T, dt)
    if c_u <= avail or (u <= 0.0 and c_u <= 0.0):
        return u
    if gate_cost(k, 0.0, x, v, p, T, dt) <= avail:
        # Near the reserve: shrink the filling (or, where venting costs exergy, Ap < A1
        # near atmospheric pressure, the venting) to what the tank affords.
        u_g = largest_affordable(k, 1.0, 0.0, u, avail, x, v, p, T, dt)
    elif st[T_LEVEL] - st[SI_ERROR] >= 0.0:
        u_g = 0.0   # below the reserve, not empty: no filling, no added venting
    else:
        # Empty (a deficit the books are sure of): vent just enough to pay it back, if
        # venting credits the tank (always with Ap = A1), else shut.
        lo = min(u, 0.0)
        c_full = gate_cost(k, -1.0, x, v, p, T, dt)
        if c_full <= avail:
            u_g = -largest_affordable(k, -1.0, 1.0, -lo, avail, x, v, p, T, dt)
        elif c_full < min(gate_cost(k, lo, x, v, p, T, dt), 0.0):
            u_g = -1.0
        else:
            u_g = lo if gate_cost(k, lo, x, v, p, T, dt) <= 0.0 else 0.0
    st[T_THROTTLED] += 1.0
    return u_g


def mechanical_update(k, st, t, x, v, p, T, Fh, Fe) -> float:
    """Book the sample in the mechanical tank (books ``ML v^2/2`` J); return ``E`` J."""
    supply_add(st, 0, t, ((k[K_RHO] + 1.0) * Fh + Fe) * v)
    return tank_book(st, 0.5 * (k[K_MP] + k[K_MV]) * v * v)


def mechanical_gate(k, st, u, t, x, v, p, T, Fh, Fe, dt) -> float:
    """``u``, or a full vent where the actuator would spend more than the tank holds.

    ``dE/dt = (rho - Mv/Mp) Fh v - (Mv/Mp) Fe v - (ML/Mp) (Fa + Ff) v`` (docs/physics.md
    §5): when the level predicted over ``dt`` s falls below the reserve while the actuator
    pushes along the motion (``v > 0``), the valve vents.
    """
    st[T_SAMPLES] += 1.0
    Mp, Mv = k[K_MP], k[K_MV]
    ML = Mp + Mv
    Fa = mechanics.actuator_force(p, k[K_A1], k[K_PATM], k[K_AP])
    rate = ((k[K_RHO] - Mv / Mp) * Fh * v - Mv / Mp * Fe * v - ML / Mp * Fa * v)
    avail = st[T_LEVEL] - k[K_RESERVE] - st[SI_ERROR] + min(rate, 0.0) * dt
    if avail >= 0.0:
        return u
    st[T_THROTTLED] += 1.0
    if v > 0.0:
        return -1.0 if p > k[K_PATM] else min(u, 0.0)
    return u


def tank_diagnostics(st, exergy: bool, prefix: str = "tank_") -> dict[str, float]:
    """The tank's numbers for the report: final and lowest level J, energy filled and
    spent J, the quadrature reserve J, the fractions of gated samples throttled (and, for
    the exergy tank, let through pushed back and held by the braking reserve)."""
    n = max(st[T_SAMPLES], 1.0)
    d = {f"{prefix}level_final": float(st[T_LEVEL]), f"{prefix}level_min": float(st[T_LEVEL_MIN]),
         f"{prefix}filled": float(st[T_FILLED]), f"{prefix}spent": float(st[T_SPENT]),
         f"{prefix}quadrature_reserve": float(st[SI_ERROR]),
         f"{prefix}throttled_fraction": float(st[T_THROTTLED] / n)}
    if exergy:
        d[f"{prefix}pushed_back_fraction"] = float(st[T_PUSHED] / n)
        d[f"{prefix}braking_held_fraction"] = float(st[T_HELD] / n)
    return d
