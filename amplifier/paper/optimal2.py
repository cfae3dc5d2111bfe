"""Theorem 1 for two chambers: the maximal work of a closed double-acting actuator
(docs/physics.md §4, §7, §10), by numerical optimal control.

The problem
-----------
Two closed chambers share one piston at position ``x`` m (docs/physics.md §10): chamber 1
(cap side, area ``A1`` m^2, length ``a1 = L1 + x`` m, ``m1`` kg of gas at ``T1`` K) and
chamber 2 (rod side, annulus ``A2 = A1 - Ar``, length ``a2 = L2 + Ls - x``, ``m2`` kg at
``T2``); the rod (area ``Ar``) lies in the atmosphere at ``patm`` Pa. Over heat schedules
``Kh1(t), Kh2(t)`` in ``[0, Kh_max]`` W/K to the ambient at ``T0`` K and a free velocity
``v(t)`` m/s, with the piston inside its stroke ``0 <= x <= Ls`` (the end stops carry the
load when it rests there), maximise the work delivered to the piston net of the atmosphere,

    W = integral (m1 R T1 / a1 - m2 R T2 / a2 - patm Ar) v dt,
    m1 cv dT1/dt = -m1 R T1 v / a1 + Kh1 (T0 - T1),
    m2 cv dT2/dt = +m2 R T2 v / a2 + Kh2 (T0 - T2),

ending at the joint dead state ``T1 = T2 = T0``, ``x = xbar`` (the force balance at ``T0``,
:func:`amplifier.physics.joint_storage.balance_length`; it must lie inside the stroke).
The bound is the joint exergy ``W_ex2`` (:func:`amplifier.physics.joint_storage.exergy`):
``W <= W_ex2`` for every process, because heat enters only from the ambient.

When is ``W_ex2`` reached? (the answer, derived)
-------------------------------------------------
A process is reversible iff heat flows into chamber ``i`` only while ``Ti = T0``. A closed
chamber's entropy ``s_i`` changes only through heat, so between heat exchanges it moves on
its isentrope, on which ``Ti = T0`` at exactly one position, ``x_i*(s_i)`` (chamber 1:
``a1* = a1 (T1/T0)^(1/(gamma-1))``; chamber 2 likewise with ``a2``). The reversible moves are
therefore: any adiabatic move (``s1, s2`` fixed), and, at ``x = x_i*``, a move along chamber
``i``'s ``T0`` isotherm, which changes ``s_i`` while the other chamber stays adiabatic. This
family connects any start to the dead state: adiabatic to ``x_1*``, chamber 1's isotherm to
``xbar`` (now ``s1`` is its dead-state value), adiabatic to ``x_2*`` (``s2`` is unchanged
so far, so ``x_2*`` is the start's), chamber 2's isotherm to ``xbar``; at ``xbar`` both
chambers are at their dead-state entropies, so at ``T0``. (Both starting at ``T0``:
``x_1* = x_2* = x``, and one isotherm of both chambers at once does it.) Its work is
``W_ex2`` in the limit ``Kh_max -> inf``, **provided ``x_1*`` and ``x_2*`` lie inside the
stroke**. If ``x_i*`` lies beyond an end stop, chamber ``i`` cannot reach ``T0`` without
heat through a finite temperature difference: the least loss is to drive the piston to that
stop (where chamber ``i``'s temperature on its isentrope, ``Ti_stop``, is closest to ``T0``)
and let heat flow at constant volume until ``Ti = T0`` (at each entropy level, heat leaves
a hot chamber (enters a cold one) at the lowest (highest) temperature its isentrope reaches
in the stroke, which is at that stop). The loss is the chamber's isochoric exergy,

    W_max = W_ex2 - sum_{i: x_i* outside [0, Ls]} m_i cv T0 phi(Ti_stop / T0),
    phi(r) = r - 1 - ln r,

(:func:`available_work`), the rest of the process staying reversible. So ``W_ex2`` is the
available storage (the maximal work, as ``Kh_max -> inf``) exactly when both ``x_i*`` lie
in the stroke; otherwise it is only a bound, by the amount above. The optimiser below
tests that claim, and the measured results are in docs/physics.md §10 and in the paper
folder's ``theorem1_double.csv``.

Transcription
-------------
As :mod:`amplifier.paper.optimal`, per chamber: nondimensional ``theta_i = Ti/T0`` and
``l_i = a_i / a_i(xbar)`` at N+1 nodes in log form, the heat ``q_ik`` (units of
``m_i R T0``) per interval; the piston couples the lengths: the decision variable is
``ln l1`` and ``l2 = (Ltot - abar l1)/(Ltot - abar)`` (``Ltot = L1 + L2 + Ls``, ``abar =
L1 + xbar``). Each chamber obeys, per interval, exactly,

- the entropy balance ``cv ln(theta_i,k+1/theta_i,k) + ln(l_i,k+1/l_i,k) = q_ik /
  theta~_ik`` (units of R; ``theta~`` the mean of the interval's end temperatures), and
- the first law: chamber ``i``'s work on interval ``k`` is ``m_i R T0 (q_ik - cv
  (theta_i,k+1 - theta_i,k))``; the rod's is ``-patm Ar (x_k+1 - x_k)``;

and the bound ``0 <= Kh_i <= Kh_max`` is the smooth inequality ``q_ik (1 - theta_i) >=
q_ik^2 / B_i`` at both ends of each interval (``B_i = Kh_max h / (m_i R)``, ``h = t_max/N``).
The stroke is a bound on the nodes (the motion between nodes is at constant velocity).

**Discrete Gouy-Stodola identity.** Summing chamber ``i``'s first law over the intervals
gives its work ``m_i R T0 (sum_k q_ik + cv (theta_i,0 - 1))``; summing its entropy balance
gives ``-cv ln theta_i,0 - ln l_i,0 = sum_k q_ik / theta~_ik``. With ``W_ex2 = sum_i m_i R T0
[cv (theta_i,0 - 1) - cv ln theta_i,0 - ln l_i,0] + patm Ar (x_0 - xbar)`` (docs/physics.md
§10, the dead state ``theta = l = 1``) the total work ``W`` of every discrete schedule obeys

    W_ex2(start) - W_ex2(end) - W = T0 S_gen = sum_i m_i R T0 sum_k q_ik (1 - theta~_ik) / theta~_ik >= 0

(``W_ex2(end) = 0``; each term is ``>= 0`` because the bound makes ``q (1 - theta) >= 0`` at
both ends of the interval, so at their mean): the optimiser cannot beat ``W_ex2`` through
discretisation. The reported work is the physical sum of the interval works; a small
node-spacing regulariser (as in the single chamber) is left out of it.

The finite ``Kh_max`` costs about ``sum_i m_i R T0 q_i^2 / Lambda_i`` (``q_i`` chamber i's
isothermal heat), so the *thermal number* ``Lambda = Kh_max t_max / ((m1 + m2) R)`` sets it;
:func:`continuation` separates that loss from a structural gap by solving at several
``Lambda`` and fitting ``gap = g_inf + c / Lambda``.

Independent check (replay)
--------------------------
The optimal schedule (piecewise-constant ``Kh1, Kh2, v`` on the N intervals) is
re-integrated with the chamber model of :func:`amplifier.physics.chamber.balance` for each
chamber (Radau, rtol 1e-10), the work a quadrature state: :func:`replay_schedule`.

Measured (:func:`default_grid`: 22 start states; the table is in docs/physics.md §10)
--------------------------------------------------------------------------------------
With :data:`FULL` (N = 24, three guesses, ``Lambda`` = 1e3..1e6, 10-20 s of CPU per state,
three quarters of it in SLSQP's own QP solves; the states are independent and
:func:`theorem1_double_grid` spreads them over processes):

- ``W <= W_ex2`` in every state, transcription and replay; the replayed work never
  exceeds :func:`available_work`'s ``W_max``. Replay and transcription agree to 5e-5 of
  ``W_ex2``, to 1.5e-3 where heat flows through a large temperature difference.
- Both chambers at ``T0``: gap 1.2e-4, 1.2e-5, 1.2e-6 at ``Lambda`` = 1e4, 1e5, 1e6 (the
  finite-conductance loss, exactly ``1/Lambda``). Of the 12 other reversible states, 6
  reach 2.4e-7..1.6e-5 at ``Lambda = 1e6`` and 5 reach 7e-5..1.5e-4, with the derived
  structure (adiabatic to one ``x_i*``, its isotherm, adiabatic to the other's, its
  isotherm; both isotherms together once they meet).
- 8 states with an ``x_i*`` beyond a stop: the optimum goes to the stop and lets heat
  through the finite temperature difference there; the gap stays at ``W_max``'s as
  ``Lambda`` grows (3-6 % of ``W_ex2`` for a chamber at 1.25 or 0.7 T0 near the far stop;
  the optimum at ``Lambda = 1e6`` is within 8e-5..2.4e-4 of it, 2.9e-4..5.3e-3 where the
  analytic gap is only 1.7e-4): a structural gap.
- SLSQP is local and the problem is not convex: on one reversible state (``W_ex2`` =
  0.25 J) it ends 9.7e-3 short at every ``Lambda``; the semi-analytic process itself,
  discretised (:func:`candidate_nodes`), reaches ``W_max``.

Conclusion: ``W_ex2`` is a storage function and an upper bound on the work everywhere; it
is the available storage (the maximal work as ``Kh_max -> inf``) iff both ``x_i*`` lie in
the stroke, and otherwise exceeds it by the isochoric loss above.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy import integrate, optimize

from amplifier.paper._blas import single_thread
from amplifier.physics import chamber, joint_storage
from amplifier.physics.storage import excess

DEFAULT_THERMAL_NUMBER = 1.0e5
"""``Lambda = Kh_max t_max / ((m1 + m2) R)``."""
ISOTHERMAL_DT = 1.0e-3
"""Chamber ``i`` is 'at T0' on an interval when ``|Ti - T0| <= ISOTHERMAL_DT * T0`` at both ends."""
FEASIBILITY = 1.0e-9
"""A point is feasible when every constraint residual is below this (nondimensional)."""
BOUND_SCALE = 1.0
BOUND_POWER = 0.0
"""The heat-bound constraints are scaled by ``BOUND_SCALE / B**BOUND_POWER`` (SLSQP is
sensitive to their scale)."""
HEAT_SHARE = 1.0e-3
"""An interval exchanges heat in chamber ``i`` when its heat exceeds this share of the
chamber's total ``|heat|`` (for :meth:`OptimalWork2.legs`)."""


@dataclass(frozen=True)
class ClosedPair:
    """The two closed chambers of a double-acting actuator (SI units, docs/physics.md §10).

    Attributes
    ----------
    m1, m2 : float
        Gas masses kg of chamber 1 (cap side) and chamber 2 (rod side).
    R, gamma : float
        Gas constant J/(kg K), heat-capacity ratio.
    T0, patm : float
        Ambient temperature K and pressure Pa.
    A1, Ar : float
        Bore area and rod area, m^2.
    L1, L2, stroke : float
        Dead lengths of chambers 1 and 2 and the stroke, m.
    """

    m1: float
    m2: float
    R: float
    gamma: float
    T0: float
    patm: float
    A1: float
    Ar: float
    L1: float
    L2: float
    stroke: float

    @property
    def cv(self) -> float:
        """``R/(gamma-1)``, J/(kg K)."""
        return self.R / (self.gamma - 1.0)

    @property
    def A2(self) -> float:
        """Rod-side annulus ``A1 - Ar``, m^2."""
        return self.A1 - self.Ar

    @property
    def total(self) -> float:
        """``L1 + L2 + stroke``, m."""
        return self.L1 + self.L2 + self.stroke

    @property
    def abar(self) -> float:
        """Cap-side length ``L1 + xbar`` m at the dead state (docs/physics.md §10)."""
        return float(joint_storage.balance_length(self.m1 * self.R * self.T0,
                                                  self.m2 * self.R * self.T0,
                                                  self.patm * self.Ar, self.total))

    @property
    def x_dead(self) -> float:
        """Dead-state position ``xbar``, m."""
        return self.abar - self.L1

    @property
    def energy_unit(self) -> float:
        """``(m1 + m2) R T0``, J: the energy scale of the nondimensional problem."""
        return (self.m1 + self.m2) * self.R * self.T0

    def lengths(self, x):
        """``(a1, a2) = (L1 + x, L2 + stroke - x)``, m."""
        return self.L1 + x, self.L2 + self.stroke - x

    def exergy(self, T1, T2, x):
        """``W_ex2`` J (docs/physics.md §10)."""
        return joint_storage.exergy(self.m1, T1, self.m2, T2, x, R=self.R, gamma=self.gamma,
                                    T0=self.T0, patm=self.patm, Ar=self.Ar, L1=self.L1,
                                    L2=self.L2, stroke=self.stroke)

    def force(self, T1, T2, x):
        """Net force on the piston ``P1 A1 - P2 A2 - patm Ar``, N."""
        a1, a2 = self.lengths(x)
        return self.m1 * self.R * T1 / a1 - self.m2 * self.R * T2 / a2 - self.patm * self.Ar

    def pressures(self, T1, T2, x):
        """``(P1, P2)`` Pa."""
        a1, a2 = self.lengths(x)
        return self.m1 * self.R * T1 / (self.A1 * a1), self.m2 * self.R * T2 / (self.A2 * a2)

    @classmethod
    def at(cls, p1: float, T1: float, p2: float, T2: float, x: float, *, bore: float,
           rod: float, L1: float, L2: float, stroke: float, patm: float, T0: float,
           R: float = 287.05, gamma: float = 1.4) -> "ClosedPair":
        """The pair holding gas at ``(p1 Pa, T1 K)`` and ``(p2, T2)`` at position ``x`` m (P1)."""
        A1 = math.pi * bore ** 2 / 4.0
        Ar = math.pi * rod ** 2 / 4.0
        m1 = p1 * A1 * (L1 + x) / (R * T1)
        m2 = p2 * (A1 - Ar) * (L2 + stroke - x) / (R * T2)
        return cls(m1=m1, m2=m2, R=R, gamma=gamma, T0=T0, patm=patm, A1=A1, Ar=Ar, L1=L1,
                   L2=L2, stroke=stroke)

    @classmethod
    def with_dead_state(cls, p1bar: float, xbar: float, *, bore: float, rod: float,
                        L1: float, L2: float, stroke: float, patm: float, T0: float,
                        R: float = 287.05, gamma: float = 1.4) -> "ClosedPair":
        """The pair whose dead state is at ``xbar`` m with cap-side pressure ``p1bar`` Pa
        there (the rod-side pressure follows from the force balance at ``T0``)."""
        A1 = math.pi * bore ** 2 / 4.0
        Ar = math.pi * rod ** 2 / 4.0
        p2bar = (p1bar * A1 - patm * Ar) / (A1 - Ar)
        if p2bar <= 0.0:
            raise ValueError("p1bar too low: no positive rod-side pressure balances it")
        return cls.at(p1bar, T0, p2bar, T0, xbar, bore=bore, rod=rod, L1=L1, L2=L2,
                      stroke=stroke, patm=patm, T0=T0, R=R, gamma=gamma)


# ---------------------------------------------------------- the semi-analytic answer


def ambient_position(pair: ClosedPair, i: int, T: float, x: float) -> float:
    """Position ``x_i*`` m where chamber ``i``'s isentrope through ``(T K, x m)`` reaches
    ``T0`` (not clipped to the stroke; may lie outside it): ``a_i* = a_i (T/T0)^(1/(gamma-1))``."""
    r = (T / pair.T0) ** (1.0 / (pair.gamma - 1.0))
    a1, a2 = pair.lengths(x)
    if i == 1:
        return a1 * r - pair.L1
    return pair.L2 + pair.stroke - a2 * r


def available_work(pair: ClosedPair, T1: float, T2: float, x: float) -> dict:
    """The maximal work as ``Kh_max -> inf`` by the argument of the module docstring.

    Returns
    -------
    dict
        ``W_ex2`` J; ``W_max`` J (``W_ex2`` minus the losses); ``loss1``, ``loss2`` J (the
        isochoric exergy of a chamber whose ``x_i*`` lies beyond a stop, else 0);
        ``x1_star``, ``x2_star`` m; ``stop1``, ``stop2`` (the stop position m where that
        chamber's heat flows, or None); ``T1_stop``, ``T2_stop`` K (its temperature there
        when the heat starts, or None); ``reversible`` (bool: both ``x_i*`` in the stroke).
    """
    out = {"W_ex2": float(pair.exergy(T1, T2, x))}
    a1, a2 = pair.lengths(x)
    g = pair.gamma - 1.0
    m = {1: pair.m1, 2: pair.m2}
    T = {1: T1, 2: T2}
    total_loss = 0.0
    for i in (1, 2):
        xs = ambient_position(pair, i, T[i], x)
        out[f"x{i}_star"] = xs
        stop = 0.0 if xs < 0.0 else pair.stroke if xs > pair.stroke else None
        loss, Ts = 0.0, None
        if stop is not None:
            ai, ai_stop = (a1, stop + pair.L1) if i == 1 else (a2, pair.L2 + pair.stroke - stop)
            Ts = T[i] * (ai / ai_stop) ** g
            loss = m[i] * pair.cv * pair.T0 * float(excess(Ts / pair.T0))
        out[f"stop{i}"], out[f"T{i}_stop"], out[f"loss{i}"] = stop, Ts, loss
        total_loss += loss
    out["W_max"] = out["W_ex2"] - total_loss
    out["reversible"] = out["stop1"] is None and out["stop2"] is None
    return out


def candidate_nodes(pair: ClosedPair, T1: float, T2: float, x: float, N: int,
                    first: int = 1):
    """Nodes of the semi-analytic process of :func:`available_work` (the initial guess
    ``path`` of :func:`solve`).

    Legs: adiabatic to ``x_first*`` (clipped to the stroke; if clipped, isochoric heat at the
    stop to ``T0``), the first chamber's ``T0`` isotherm to ``xbar``, adiabatic to the other
    chamber's ``x*`` (clipped likewise), its isotherm to ``xbar``. Returns ``(theta1, theta2,
    l1, q1, q2)`` (nondimensional, nodes of shape ``(N+1,)`` and heats ``(N,)``) whose
    intervals satisfy the entropy balance exactly.
    """
    T0, g = pair.T0, pair.gamma - 1.0
    xb = pair.x_dead
    # the positions the process visits (piecewise linear in x) with what happens on each leg
    pts = [(x, None)]  # (x at the leg's end, chamber at T0 on the leg or ("stop", i))
    s_first = T1 if first == 1 else T2
    other = 2 if first == 1 else 1
    for i, Ti_start in ((first, s_first), (other, T2 if other == 2 else T1)):
        # chamber i is still on its start isentrope here (the other leg was adiabatic for it)
        xs = ambient_position(pair, i, Ti_start, x)
        xc = min(max(xs, 0.0), pair.stroke)
        pts.append((xc, None))
        if xc != xs:
            pts.append((xc, ("stop", i)))
        pts.append((xb, i))
    legs = []
    for (xa, _), (xe, kind) in zip(pts[:-1], pts[1:]):
        if kind is None and abs(xe - xa) < 1e-12 * pair.stroke:
            continue
        legs.append((xa, xe, kind))
    nl = len(legs)
    counts = [N // nl + (1 if j < N % nl else 0) for j in range(nl)]
    # walk the legs: states are (theta1, theta2, x); entropies change only on heat legs
    th = np.empty((N + 1, 2))
    xs_n = np.empty(N + 1)
    a10, a20 = pair.lengths(x)
    cur = np.array([T1 / T0, T2 / T0])
    ref = np.array([a10, a20])  # lengths at which the current isentropes hold cur
    th[0], xs_n[0] = cur, x
    k = 0
    for (xa, xe, kind), c in zip(legs, counts):
        for j in range(1, c + 1):
            k += 1
            if isinstance(kind, tuple):  # isochoric at the stop
                i = kind[1] - 1
                a1, a2 = pair.lengths(xa)
                theta_stop = cur[i] * (ref[i] / (a1, a2)[i]) ** g
                thk = np.empty(2)
                for ii in (0, 1):
                    thk[ii] = cur[ii] * (ref[ii] / (a1, a2)[ii]) ** g
                thk[i] = theta_stop ** (1.0 - j / c)
                xk = xa
                th[k], xs_n[k] = thk, xk
                if j == c:
                    cur[i], ref[i] = 1.0, (a1, a2)[i]
                    cur[1 - i] = thk[1 - i]
                    ref[1 - i] = (a1, a2)[1 - i]
                continue
            xk = xa + (xe - xa) * j / c
            a1, a2 = pair.lengths(xk)
            thk = cur * (ref / np.array([a1, a2])) ** g
            if kind is not None:  # chamber kind at T0
                thk[kind - 1] = 1.0
            th[k], xs_n[k] = thk, xk
        # end of the leg: re-anchor the isentropes
        a1, a2 = pair.lengths(xs_n[k])
        cur, ref = th[k].copy(), np.array([a1, a2])
    th[-1] = 1.0
    xs_n[-1] = xb
    # the transcription lets heat through an interval only if the chamber is off T0 at
    # both its ends, so the last interval must be adiabatic for both chambers: the last
    # leg overshoots xbar a little and returns along the dead state's isentropes
    step = xs_n[-2] - xs_n[-3]
    xo = min(max(xb + 0.5 * step, 0.0), pair.stroke)
    if abs(xo - xb) > 0.0:
        xs_n[-2] = xo
        ao1, ao2 = pair.lengths(xo)
        th[-2] = ((ao1 / pair.abar) ** -g, (ao2 / (pair.total - pair.abar)) ** -g)
    a1, a2 = pair.lengths(xs_n)
    l1 = a1 / pair.abar
    l2 = a2 / (pair.total - pair.abar)
    cvn = 1.0 / g
    q = []
    for ii, l in ((0, l1), (1, l2)):
        lt = np.log(np.clip(th[:, ii], 1e-300, None))
        tm = 0.5 * (th[:-1, ii] + th[1:, ii])
        q.append((cvn * np.diff(lt) + np.diff(np.log(l))) * tm)
    return th[:, 0], th[:, 1], l1, q[0], q[1]


# ------------------------------------------------------------------------ the result


@dataclass
class OptimalWork2:
    """The numerical optimum of the two-chamber problem from one start state.

    Attributes
    ----------
    pair : ClosedPair
    T1_start, T2_start, x_start : float
        Start state, K, K, m.
    work : float
        Optimal work J of the transcription.
    work_replay : float
        Work J of the optimal schedule re-integrated with the chamber ODEs (Radau).
    exergy : float
        ``W_ex2`` J of the start state.
    entropy_generation : float
        ``T0 S_gen`` J of the discrete schedule (the Gouy-Stodola sum of the module docstring).
    t : ndarray, shape (N+1,)
        Node times, s.
    T1, T2, x : ndarray, shape (N+1,)
        Temperatures K and position m at the nodes.
    Kh1, Kh2, v : ndarray, shape (N,)
        Conductances W/K and velocity m/s per interval.
    heat1, heat2 : ndarray, shape (N,)
        Heat J let into each chamber per interval.
    Kh_max, t_max, thermal_number : float
    end_replay : tuple
        ``(T1 K, T2 K, x m)`` at the end of the replay.
    success : bool
        SLSQP converged on the point kept (a feasible initial guess counts as converged
        when no iterate beat it).
    message : str
    violation : float
        Largest residual of the constraints at the point kept (nondimensional heat).
    iterations : int
    wall_time : float
        s.
    init : str
    """

    pair: ClosedPair
    T1_start: float
    T2_start: float
    x_start: float
    work: float
    work_replay: float
    exergy: float
    entropy_generation: float
    t: np.ndarray
    T1: np.ndarray
    T2: np.ndarray
    x: np.ndarray
    Kh1: np.ndarray
    Kh2: np.ndarray
    v: np.ndarray
    heat1: np.ndarray
    heat2: np.ndarray
    Kh_max: float
    t_max: float
    thermal_number: float
    end_replay: tuple
    success: bool
    message: str
    violation: float
    iterations: int
    wall_time: float
    init: str
    z: np.ndarray = field(default=None, repr=False)
    replay_t: np.ndarray = field(default=None, repr=False)
    replay_T1: np.ndarray = field(default=None, repr=False)
    replay_T2: np.ndarray = field(default=None, repr=False)
    replay_x: np.ndarray = field(default=None, repr=False)

    @property
    def gap(self) -> float:
        """``(W_ex2 - work) / W_ex2`` (>= 0 by the discrete Gouy-Stodola identity)."""
        return (self.exergy - self.work) / self.exergy

    @property
    def replay_gap(self) -> float:
        """``(W_ex2 - work_replay) / W_ex2``."""
        return (self.exergy - self.work_replay) / self.exergy

    def legs(self) -> list[dict]:
        """The process as legs of consecutive intervals with the same heat pattern.

        Each leg: ``heat`` (``""``: adiabatic; ``"1"``, ``"2"``, ``"1+2"``: which chambers
        exchange heat, a ``*`` after a chamber's number when it does so away from ``T0``,
        i.e. through a finite temperature difference), ``x_from``, ``x_to`` m, ``intervals``.
        """
        T0 = self.pair.T0
        out = []
        tot = [max(float(np.sum(np.abs(h))), 1e-300) for h in (self.heat1, self.heat2)]
        for k in range(len(self.v)):
            tags = []
            for i, (T, h) in enumerate(((self.T1, self.heat1), (self.T2, self.heat2)), 1):
                if abs(h[k]) > HEAT_SHARE * tot[i - 1]:
                    at = max(abs(T[k] - T0), abs(T[k + 1] - T0)) <= ISOTHERMAL_DT * T0
                    tags.append(f"{i}" + ("" if at else "*"))
            tag = "+".join(tags)
            if out and out[-1]["heat"] == tag:
                out[-1]["x_to"] = float(self.x[k + 1])
                out[-1]["intervals"] += 1
            else:
                out.append({"heat": tag, "x_from": float(self.x[k]),
                            "x_to": float(self.x[k + 1]), "intervals": 1})
        return out

    def describe(self) -> str:
        """A one-line account of :meth:`legs`: ``adiabatic 0.050->0.083; heat 1 0.083->0.100; ...``."""
        parts = []
        for leg in self.legs():
            what = "adiabatic" if not leg["heat"] else "heat " + leg["heat"]
            parts.append(f"{what} {leg['x_from']:.3f}->{leg['x_to']:.3f}")
        return "; ".join(parts)

    def heat_off_ambient(self) -> float:
        """Share of the total ``|heat|`` let in while the chamber is not at ``T0``
        (``|Ti - T0| > ISOTHERMAL_DT * T0`` at an end of the interval)."""
        T0 = self.pair.T0
        off = tot = 0.0
        for T, h in ((self.T1, self.heat1), (self.T2, self.heat2)):
            far = np.maximum(np.abs(T[:-1] - T0), np.abs(T[1:] - T0)) > ISOTHERMAL_DT * T0
            off += float(np.sum(np.abs(h[far])))
            tot += float(np.sum(np.abs(h)))
        return off / tot if tot > 0.0 else 0.0

    def row(self) -> dict:
        """One row of the two-chamber Theorem-1 table (J, K, m)."""
        p = self.pair
        aw = available_work(p, self.T1_start, self.T2_start, self.x_start)
        P1, P2 = p.pressures(self.T1_start, self.T2_start, self.x_start)
        return {"T1": self.T1_start, "T2": self.T2_start, "x": self.x_start,
                "T1/T0": self.T1_start / p.T0, "T2/T0": self.T2_start / p.T0,
                "p1": P1, "p2": P2, "force": p.force(self.T1_start, self.T2_start, self.x_start),
                "xbar": p.x_dead, "m1": p.m1, "m2": p.m2,
                "x1_star": aw["x1_star"], "x2_star": aw["x2_star"],
                "W_ex2": self.exergy, "W_max_analytic": aw["W_max"],
                "analytic_gap": (self.exergy - aw["W_max"]) / self.exergy,
                "W_opt": self.work, "gap": self.gap, "W_replay": self.work_replay,
                "replay_gap": self.replay_gap,
                "replay_vs_opt": (self.work_replay - self.work) / self.exergy,
                "heat_off_ambient": self.heat_off_ambient(), "process": self.describe(),
                "N": len(self.v), "thermal_number": self.thermal_number,
                "iterations": self.iterations, "success": self.success, "init": self.init,
                "violation": self.violation,
                "wall_time": self.wall_time}


# ------------------------------------------------------------------------ optimiser


def _transcription(start, N, B1, B2, mu1, mu2, cv, abar, total, eps, wscale):
    """Objective, constraints and Jacobians of the nondimensional two-chamber problem.

    ``z = [ln theta1_1..N-1, ln theta2_1..N-1, ln l1_1..N-1, q1_0..N-1, q2_0..N-1]``;
    node 0 is the start, node N the dead state. ``cv`` is ``1/(gamma-1)``; ``mu_i =
    m_i/(m1+m2)`` weigh the chambers' heats; the objective is divided by ``wscale`` (the
    start's ``W_ex2`` in units of ``(m1+m2) R T0``), so SLSQP's tolerance is relative to it.

    SLSQP evaluates the objective and both constraints (and then their Jacobians) at the
    same point: the node quantities they share (temperatures, lengths, differences) are
    computed once per point (:class:`_Nodes`), with the same floating-point operations as
    each function alone would use, so the iterates do not depend on the caching.
    """
    n = N - 1
    u10, u20, w0 = start
    k = np.arange(N)
    D = np.zeros((N, N + 1))
    D[k, k], D[k, k + 1] = -1.0, 1.0
    nz = 3 * n + 2 * N
    s1, s2, sw, sq1, sq2 = (slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n),
                            slice(3 * n, 3 * n + N), slice(3 * n + N, nz))
    c2 = math.log(total - abar)
    # the heat bound of chamber i scaled by BOUND_SCALE / B_i**BOUND_POWER
    bscale = np.concatenate([np.full(2 * N, BOUND_SCALE / B1 ** BOUND_POWER),
                             np.full(2 * N, BOUND_SCALE / B2 ** BOUND_POWER)])
    epsN = eps * N
    last: list = [None, None]  # (z as bytes, its _Nodes)

    class _Nodes:
        """The node quantities of one point ``z`` (computed once, shared by every function)."""

        __slots__ = ("U1", "U2", "W", "q1", "q2", "dU1", "dU2", "dW", "th1", "th2", "tm1",
                     "tm2", "L2", "dL2")

        def __init__(self, z):
            self.U1 = U1 = np.concatenate([[u10], z[s1], [0.0]])
            self.U2 = U2 = np.concatenate([[u20], z[s2], [0.0]])
            self.W = W = np.concatenate([[w0], z[sw], [0.0]])
            self.q1, self.q2 = z[sq1], z[sq2]
            self.dU1, self.dU2, self.dW = U1[1:] - U1[:-1], U2[1:] - U2[:-1], W[1:] - W[:-1]
            self.th1, self.th2 = th1, th2 = np.exp(U1), np.exp(U2)
            self.tm1, self.tm2 = 0.5 * (th1[:-1] + th1[1:]), 0.5 * (th2[:-1] + th2[1:])
            a1 = abar * np.exp(W)
            self.L2, self.dL2 = np.log(total - a1) - c2, -a1 / (total - a1)

    def nodes(z) -> _Nodes:
        z = np.asarray(z, dtype=float)
        key = z.tobytes()
        if last[0] != key:  # a copy: the caller may reuse its array for the next point
            last[0], last[1] = key, _Nodes(z.copy())
        return last[1]

    def full(z):
        p = nodes(z)
        return p.U1, p.U2, p.W, p.q1, p.q2

    def obj(z):  # in units of W_ex2 (wscale = W_ex2 / ((m1 + m2) R T0))
        p = nodes(z)
        reg = np.sum(p.dU1 ** 2) + np.sum(p.dU2 ** 2) + np.sum(p.dW ** 2)
        return (-(mu1 * np.sum(p.q1) + mu2 * np.sum(p.q2)) + eps * N * reg) / wscale

    def obj_jac(z):
        p = nodes(z)
        g = np.empty(nz)
        # (D.T @ d)[1:-1] = d[:-1] - d[1:] (D has one -1 and one +1 per row)
        g[s1] = (2.0 * epsN) * (p.dU1[:-1] - p.dU1[1:])
        g[s2] = (2.0 * epsN) * (p.dU2[:-1] - p.dU2[1:])
        g[sw] = (2.0 * epsN) * (p.dW[:-1] - p.dW[1:])
        g[sq1] = -mu1
        g[sq2] = -mu2
        return g / wscale

    def entropy(z):
        p = nodes(z)
        dL2 = p.L2[1:] - p.L2[:-1]
        return np.concatenate([cv * p.dU1 + p.dW - p.q1 / p.tm1,
                               cv * p.dU2 + dL2 - p.q2 / p.tm2])

    def entropy_jac(z):
        p = nodes(z)
        J = np.zeros((2 * N, nz))
        for r, (th, tm, q, su, sq) in enumerate(((p.th1, p.tm1, p.q1, s1, sq1),
                                                  (p.th2, p.tm2, p.q2, s2, sq2))):
            d = 0.5 * q / tm ** 2
            Jz = cv * D
            Jz[k, k] += d * th[:-1]
            Jz[k, k + 1] += d * th[1:]
            rows = slice(r * N, (r + 1) * N)
            J[rows, su] = Jz[:, 1:-1]
            J[rows, sq] = np.diag(-1.0 / tm)
        J[0:N, sw] = D[:, 1:-1]
        J[N:2 * N, sw] = (D * p.dL2[None, :])[:, 1:-1]
        return J

    def bound(z):
        p = nodes(z)
        out = []
        for th, q, B in ((p.th1, p.q1, B1), (p.th2, p.q2, B2)):
            qq = q * q
            Bq = B * q
            out += [Bq * (1.0 - th[:-1]) - qq, Bq * (1.0 - th[1:]) - qq]
        return np.concatenate(out) * bscale

    def bound_jac(z):
        p = nodes(z)
        J = np.zeros((4 * N, nz))
        for r, (th, q, B, su, sq) in enumerate(((p.th1, p.q1, B1, s1, sq1),
                                                (p.th2, p.q2, B2, s2, sq2))):
            Ja = np.zeros((N, N + 1))
            Jb = np.zeros((N, N + 1))
            Ja[k, k] = -B * q * th[:-1]
            Jb[k, k + 1] = -B * q * th[1:]
            ra = slice(2 * r * N, (2 * r + 1) * N)
            rb = slice((2 * r + 1) * N, (2 * r + 2) * N)
            J[ra, su] = Ja[:, 1:-1]
            J[rb, su] = Jb[:, 1:-1]
            J[ra, sq] = np.diag(B * (1.0 - th[:-1]) - 2.0 * q)
            J[rb, sq] = np.diag(B * (1.0 - th[1:]) - 2.0 * q)
        return J * bscale[:, None]

    return full, obj, obj_jac, entropy, entropy_jac, bound, bound_jac


def discrete_work(pair: ClosedPair, theta1, theta2, l1, q1, q2) -> tuple[float, float]:
    """Work and entropy generation of a discrete schedule (nondimensional nodes, module
    docstring): the work ``W`` J by the first law of each interval (chamber works plus the
    rod's ``-patm Ar dx``), and ``T0 S_gen = sum_i m_i R T0 sum_k q_ik (1 - theta~_ik) /
    theta~_ik`` J. When every interval obeys the entropy balance and the schedule ends at
    the dead state, ``W_ex2(start) - W = T0 S_gen`` (the discrete Gouy-Stodola identity)."""
    cvn = 1.0 / (pair.gamma - 1.0)
    theta1, theta2, l1 = (np.asarray(a, dtype=float) for a in (theta1, theta2, l1))
    x = pair.abar * l1 - pair.L1
    work = (pair.m1 * pair.R * pair.T0 * (np.sum(q1) - cvn * (theta1[-1] - theta1[0]))
            + pair.m2 * pair.R * pair.T0 * (np.sum(q2) - cvn * (theta2[-1] - theta2[0]))
            - pair.patm * pair.Ar * (x[-1] - x[0]))
    sgen = 0.0
    for m, th, q in ((pair.m1, theta1, q1), (pair.m2, theta2, q2)):
        tm = 0.5 * (th[:-1] + th[1:])
        sgen += m * pair.R * pair.T0 * float(np.sum(np.asarray(q) * (1.0 - tm) / tm))
    return float(work), float(sgen)


def entropy_heats(pair: ClosedPair, theta1, theta2, l1):
    """The heats ``(q1, q2)`` (units of ``m_i R T0``) that make every interval of the node
    path obey each chamber's entropy balance exactly (module docstring)."""
    cvn = 1.0 / (pair.gamma - 1.0)
    l1 = np.asarray(l1, dtype=float)
    l2 = (pair.total - pair.abar * l1) / (pair.total - pair.abar)
    out = []
    for th, l in ((np.asarray(theta1, dtype=float), l1), (np.asarray(theta2, dtype=float), l2)):
        out.append((cvn * np.diff(np.log(th)) + np.diff(np.log(l))) * 0.5 * (th[:-1] + th[1:]))
    return out[0], out[1]


def _naive_guess(th0, l10, N, cv, abar, total):
    """Straight line from the start to the dead state in (ln theta1, ln theta2, ln l1),
    with the heats that balance each chamber's entropy."""
    W = np.linspace(math.log(l10), 0.0, N + 1)
    U1 = np.linspace(math.log(th0[0]), 0.0, N + 1)
    U2 = np.linspace(math.log(th0[1]), 0.0, N + 1)
    a1 = abar * np.exp(W)
    L2 = np.log((total - a1) / (total - abar))
    qs = []
    for U, L in ((U1, W), (U2, L2)):
        th = np.exp(U)
        qs.append((cv * np.diff(U) + np.diff(L)) * 0.5 * (th[:-1] + th[1:]))
    return np.concatenate([U1[1:-1], U2[1:-1], W[1:-1], qs[0], qs[1]])


def _feasible(th, l, q, B, cv, sweeps: int = 30):
    """Move an initial guess into the heat bound: the nodes of a heated interval get
    ``|1 - theta| >= |q| / B`` (on the side the heat's sign needs), the heats are then
    re-balanced with the entropy equation; the start and end nodes stay."""
    th, q = th.copy(), q.copy()
    for _ in range(sweeps):
        need = np.zeros(len(th))
        sgn = np.zeros(len(th))
        for k in range(len(q)):
            if abs(q[k]) <= 1e-12:  # adiabatic interval: no bound to meet
                continue
            for j in (k, k + 1):
                if abs(q[k]) / B * 1.05 > need[j]:
                    need[j], sgn[j] = 1.05 * abs(q[k]) / B, np.sign(q[k])
        # heat in (q > 0) needs theta <= 1 - need, heat out theta >= 1 + need
        lo = np.where(sgn < 0, 1.0 + need, -np.inf)
        hi = np.where(sgn > 0, 1.0 - need, np.inf)
        th[1:-1] = np.clip(th[1:-1], lo[1:-1], hi[1:-1])
        tm = 0.5 * (th[:-1] + th[1:])
        q = (cv * np.diff(np.log(th)) + np.diff(np.log(l))) * tm
    return th, q


def solve(pair: ClosedPair, T1: float, T2: float, x: float, *, N: int = 32,
          t_max: float = 1.0, thermal_number: float = DEFAULT_THERMAL_NUMBER,
          init: str = "naive", regularisation: float = 1.0e-5, maxiter: int = 3000,
          ftol: float = 1e-13, restarts: int = 2, replay: bool = True,
          warm: "OptimalWork2 | None" = None) -> OptimalWork2:
    """Maximal work of the closed double-acting actuator from ``(T1 K, T2 K, x m)``.

    Parameters
    ----------
    pair : ClosedPair
    T1, T2 : float
        Start temperatures, K.
    x : float
        Start position, m, inside the stroke; the dead state must lie inside it too.
    N : int
        Number of intervals (>= 4).
    t_max : float
        Horizon, s (``N`` equal intervals).
    thermal_number : float
        ``Lambda = Kh_max t_max / ((m1 + m2) R)``.
    init : {"naive", "path1", "path2"}
        Initial guess: a straight line in log coordinates (knows nothing of the answer), or
        the semi-analytic process of :func:`candidate_nodes` with chamber 1 (``path1``) or
        2 (``path2``) brought to ``T0`` first.
    regularisation : float
        Weight of the node-spacing regulariser (units of the start's ``W_ex2``).
    maxiter, ftol, restarts
        SLSQP settings; a stalled SLSQP is restarted ``restarts`` times from where it stopped.
    replay : bool
        Re-integrate the optimal schedule with the chamber ODEs.
    warm : OptimalWork2, optional
        Start from this solution's nodes (same state and N; a continuation in ``Lambda``:
        a solution at a lower ``Lambda`` satisfies the looser bound of a higher one).

    Returns
    -------
    OptimalWork2
    """
    if N < 4:
        raise ValueError("N must be >= 4")
    if not (0.0 <= x <= pair.stroke) or T1 <= 0.0 or T2 <= 0.0:
        raise ValueError("start state must have T1, T2 > 0 and 0 <= x <= stroke")
    xb = pair.x_dead
    if not (0.0 <= xb <= pair.stroke):
        raise ValueError(f"the dead state xbar = {xb:.4g} m lies outside the stroke")
    T0 = pair.T0
    cvn = 1.0 / (pair.gamma - 1.0)
    abar, total = pair.abar, pair.total
    th0 = (T1 / T0, T2 / T0)
    l10 = (pair.L1 + x) / abar
    if max(abs(th0[0] - 1.0), abs(th0[1] - 1.0), abs(l10 - 1.0)) < 1e-12:
        raise ValueError("the start state is the dead state: W_ex2 = 0")
    M = pair.m1 + pair.m2
    mu1, mu2 = pair.m1 / M, pair.m2 / M
    wscale = float(pair.exergy(T1, T2, x)) / pair.energy_unit
    B1, B2 = thermal_number / (N * mu1), thermal_number / (N * mu2)
    full, obj, obj_jac, ent, ent_jac, bnd, bnd_jac = _transcription(
        (math.log(th0[0]), math.log(th0[1]), math.log(l10)), N, B1, B2, mu1, mu2, cvn, abar,
        total, regularisation * wscale, wscale)
    if warm is not None:
        if len(warm.v) != N:
            raise ValueError("warm start needs the same N")
        z0 = warm.z.copy()
    elif init == "naive":
        z0 = _naive_guess(th0, l10, N, cvn, abar, total)
    elif init in ("path1", "path2"):
        t1, t2, l1, q1, q2 = candidate_nodes(pair, T1, T2, x, N, first=int(init[-1]))
        t1, q1 = _feasible(t1, l1, q1, B1, cvn)
        t2, q2 = _feasible(t2, (total - abar * l1) / (total - abar), q2, B2, cvn)
        z0 = np.concatenate([np.log(t1[1:-1]), np.log(t2[1:-1]), np.log(l1[1:-1]), q1, q2])
    else:
        raise ValueError(f"init must be 'naive', 'path1' or 'path2', got {init!r}")
    n = N - 1
    wlo, whi = math.log(pair.L1 / abar), math.log((pair.L1 + pair.stroke) / abar)
    bounds = ([(-3.0, 3.0)] * (2 * n) + [(wlo, whi)] * n + [(None, None)] * (2 * N))
    z0[2 * n:3 * n] = np.clip(z0[2 * n:3 * n], wlo, whi)
    cons = [{"type": "eq", "fun": ent, "jac": ent_jac},
            {"type": "ineq", "fun": bnd, "jac": bnd_jac}]
    wall0 = time.perf_counter()
    nit = 0
    scale_b = np.concatenate([np.full(2 * N, B1 ** (1.0 - BOUND_POWER)),
                              np.full(2 * N, B2 ** (1.0 - BOUND_POWER))]) * BOUND_SCALE

    def violation(zz):
        # largest residual of the entropy balances and of the heat bound (units of the heat)
        return max(float(np.max(np.abs(ent(zz)))),
                   float(np.max(np.maximum(0.0, -bnd(zz) / scale_b))))

    def heat_work(zz):
        _, _, _, a, b = full(zz)
        return mu1 * float(np.sum(a)) + mu2 * float(np.sum(b))

    with single_thread(), np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        z = z0
        # keep the feasible point of largest work seen (SLSQP is not monotone: a stalled
        # run can end worse than a feasible warm start)
        cands = [(z0, True, "initial guess")]
        res = None
        for _attempt in range(1 + restarts):
            res = optimize.minimize(obj, z, jac=obj_jac, method="SLSQP", bounds=bounds,
                                    constraints=cons, options={"maxiter": maxiter, "ftol": ftol})
            nit += int(res.nit)
            if np.all(np.isfinite(res.x)):
                z = res.x
                cands.append((z, bool(res.success), str(res.message)))
            if res.success:
                break
        feas = [c for c in cands if violation(c[0]) <= FEASIBILITY]
        if feas:
            z, ok, msg = max(feas, key=lambda c: heat_work(c[0]))
        else:
            z, ok, msg = cands[-1]
            ok, msg = False, "no feasible point: " + msg
    viol = violation(z)
    wall = time.perf_counter() - wall0
    U1, U2, Wn, q1, q2 = full(z)
    t1, t2 = np.exp(U1), np.exp(U2)
    a1 = abar * np.exp(Wn)
    xn = a1 - pair.L1
    E1, E2 = pair.m1 * pair.R * T0, pair.m2 * pair.R * T0
    work, sgen = discrete_work(pair, t1, t2, np.exp(Wn), q1, q2)
    tm1, tm2 = 0.5 * (t1[:-1] + t1[1:]), 0.5 * (t2[:-1] + t2[1:])
    h = t_max / N
    Khs = []
    for q, tm, B, m in ((q1, tm1, B1, pair.m1), (q2, tm2, B2, pair.m2)):
        den = 1.0 - tm
        with np.errstate(divide="ignore", invalid="ignore"):
            b = np.where(np.abs(den) > 1e-300, q / den, B)
        b = np.clip(np.nan_to_num(b, nan=0.0, posinf=B, neginf=0.0), 0.0, B)
        Khs.append(b * m * pair.R / h)
    Kh_max = thermal_number * M * pair.R / t_max
    out = OptimalWork2(pair=pair, T1_start=T1, T2_start=T2, x_start=x, work=float(work),
                       work_replay=math.nan, exergy=float(pair.exergy(T1, T2, x)),
                       entropy_generation=float(sgen), t=np.linspace(0.0, t_max, N + 1),
                       T1=T0 * t1, T2=T0 * t2, x=xn, Kh1=Khs[0], Kh2=Khs[1],
                       v=np.diff(xn) / h, heat1=E1 * q1, heat2=E2 * q2, Kh_max=Kh_max,
                       t_max=t_max, thermal_number=thermal_number,
                       end_replay=(math.nan, math.nan, math.nan), success=bool(ok),
                       message=msg, violation=viol, iterations=nit, wall_time=wall, init=init,
                       z=np.asarray(z, dtype=float).copy())
    if replay:
        w, tt, TT1, TT2, xx = replay_schedule(pair, T1, T2, x, out.t, out.Kh1, out.Kh2, out.v)
        out.work_replay = w
        out.end_replay = (float(TT1[-1]), float(TT2[-1]), float(xx[-1]))
        out.replay_t, out.replay_T1, out.replay_T2, out.replay_x = tt, TT1, TT2, xx
    return out


def solve_best(pair: ClosedPair, T1: float, T2: float, x: float,
               inits=("naive", "path1", "path2"), **kw) -> OptimalWork2:
    """:func:`solve` from each initial guess; the one with the largest work (the problem is
    not convex: the order in which the chambers reach ``T0`` gives distinct local optima)."""
    best = None
    for init in inits:
        r = solve(pair, T1, T2, x, init=init, **kw)
        if best is None or r.work > best.work:
            best = r
    return best


def replay_schedule(pair: ClosedPair, T1: float, T2: float, x: float, t: np.ndarray,
                    Kh1: np.ndarray, Kh2: np.ndarray, v: np.ndarray, rtol: float = 1e-10):
    """Integrate both closed chambers under piecewise-constant ``Kh1, Kh2, v``.

    Each chamber is :func:`amplifier.physics.chamber.balance` with ``mdot = 0``; chamber 2
    as a chamber of length ``L2 + stroke - x`` (position ``-x``, velocity ``-v``). The work
    ``integral (P1 A1 - P2 A2 - patm Ar) v dt`` is a quadrature state (Radau per interval).

    Returns
    -------
    work : float
        J.
    t, T1, T2, x : ndarray
        Dense record (s, K, K, m), 16 points per interval.
    """
    p = pair
    L2s = p.L2 + p.stroke

    def rhs(_t, y, k1, k2, vel):
        TT1, TT2, xx, _ = y
        _, d1, _ = chamber.balance(p.m1, TT1, xx, vel, 0.0, 0.0, p.T0, k1, False, p.T0,
                                   1.0, p.L1, p.R, p.gamma)
        _, d2, _ = chamber.balance(p.m2, TT2, -xx, -vel, 0.0, 0.0, p.T0, k2, False, p.T0,
                                   1.0, L2s, p.R, p.gamma)
        return [d1, d2, vel, p.force(TT1, TT2, xx) * vel]

    y = np.array([T1, T2, x, 0.0])
    rec = [[t[0]], [T1], [T2], [x]]
    scale = np.array([p.T0, p.T0, p.total, p.energy_unit])
    for k in range(len(v)):
        sol = integrate.solve_ivp(rhs, (t[k], t[k + 1]), y, method="Radau", rtol=rtol,
                                  atol=rtol * scale,
                                  args=(float(Kh1[k]), float(Kh2[k]), float(v[k])),
                                  t_eval=np.linspace(t[k], t[k + 1], 17)[1:])
        if not sol.success:
            raise RuntimeError(f"replay failed on interval {k}: {sol.message}")
        y = sol.y[:, -1]
        rec[0].extend(sol.t)
        for j in range(3):
            rec[j + 1].extend(sol.y[j])
    return (float(y[3]),) + tuple(np.array(r) for r in rec)


# ------------------------------------------------------------------------ the table


def paper_pair(*, T0: float = 293.15, patm: float = 101325.0, p1bar: float = 3.0e5,
               xbar: float = 0.1, R: float = 287.05, gamma: float = 1.4) -> ClosedPair:
    """The realistic actuator of the table: 40 mm bore, 16 mm rod, 200 mm stroke, 10 mm
    dead lengths, with its dead state at ``xbar`` m and cap pressure ``p1bar`` Pa there."""
    return ClosedPair.with_dead_state(p1bar, xbar, bore=0.04, rod=0.016, L1=0.01, L2=0.01,
                                      stroke=0.2, patm=patm, T0=T0, R=R, gamma=gamma)


GRID = [
    # (T1/T0, T2/T0, x m): both at T0, both hot, both cold, opposite sides, each on both
    # sides of the dead state (x < xbar: the force pushes, x > xbar: it pulls at T0)
    (1.0, 1.0, 0.05), (1.0, 1.0, 0.16),
    (1.15, 1.15, 0.06), (1.15, 1.15, 0.14),
    (0.87, 0.87, 0.06), (0.87, 0.87, 0.14),
    (1.15, 0.87, 0.06), (1.15, 0.87, 0.14),
    (0.87, 1.15, 0.06), (0.87, 1.15, 0.14),
    (1.05, 0.95, 0.10), (0.95, 1.05, 0.10),
    (1.0, 1.2, 0.10), (1.2, 1.0, 0.10),
    (1.1, 1.1, 0.10), (0.9, 0.9, 0.10),
    # beyond the reach of an adiabat: x_i* outside the stroke (a structural gap)
    (1.25, 1.0, 0.17), (1.0, 1.25, 0.03),
    (0.8, 1.0, 0.01), (1.0, 0.8, 0.19),
    (1.25, 0.8, 0.17), (0.7, 1.0, 0.005),
]
"""Start states of the default table on :func:`paper_pair` (xbar = 0.1 m)."""

FAST_GRID = [(1.0, 1.0, 0.05), (1.15, 0.87, 0.06)]
"""Start states of ``hpa paper --fast``."""


def default_grid(pair: ClosedPair | None = None, fast: bool = False):
    """``(pair, [(T1 K, T2 K, x m), ...])`` of the two-chamber Theorem-1 table."""
    pair = paper_pair() if pair is None else pair
    g = FAST_GRID if fast else GRID
    return pair, [(a * pair.T0, b * pair.T0, x) for a, b, x in g]


@dataclass
class Ladder:
    """One start state solved along a continuation in ``Lambda`` (:func:`continuation`).

    Attributes
    ----------
    result : OptimalWork2
        The best solution at the reported thermal number, replayed with the chamber ODEs.
    gaps : dict
        ``{Lambda: relative gap (W_ex2 - W)/W_ex2}``, the best over the initial guesses.
    gap_inf : float
        The gap extrapolated to ``Lambda -> inf``: ``g_inf + c/Lambda`` through the gaps at
        the two highest thermal numbers. Meaningful only when the optimiser found the same
        local optimum at both; a negative value flags that it did not (a better one at the
        higher ``Lambda``), and then the gap at the highest ``Lambda`` is the estimate.
    analytic : dict
        :func:`available_work` of the start state.
    by_init : dict
        ``{init: {Lambda: gap}}`` of each initial guess's ladder (``naive`` knows nothing
        of the answer; ``path1``/``path2`` start from the semi-analytic process); NaN where
        the point SLSQP ended on is infeasible.
    """

    result: OptimalWork2
    gaps: dict
    gap_inf: float
    analytic: dict
    by_init: dict = field(default_factory=dict)

    @property
    def analytic_gap(self) -> float:
        """``(W_ex2 - W_max) / W_ex2`` of the semi-analytic process (0 when reversible)."""
        return (self.analytic["W_ex2"] - self.analytic["W_max"]) / self.analytic["W_ex2"]

    def row(self) -> dict:
        """:meth:`OptimalWork2.row` with the gaps per ``Lambda`` and the extrapolation."""
        r = self.result.row()
        for lam, g in sorted(self.gaps.items()):
            r[f"gap_L{int(round(math.log10(lam)))}"] = g
        r["gap_inf"] = self.gap_inf
        if "naive" in self.by_init:
            g = self.by_init["naive"].get(self.result.thermal_number, math.nan)
            # a feasible schedule has gap >= 0 (Gouy-Stodola): a negative one was infeasible
            r["gap_naive"] = g if g >= 0.0 else math.nan
        r["structural"] = not self.analytic["reversible"]
        return r


def _better(r: OptimalWork2, old: "OptimalWork2 | None") -> bool:
    """Is ``r`` better than ``old``: feasible beats infeasible; among feasible the larger
    work, among infeasible the smaller violation."""
    if old is None:
        return True
    fr, fo = r.violation <= FEASIBILITY, old.violation <= FEASIBILITY
    if fr != fo:
        return fr
    return r.work > old.work if fr else r.violation < old.violation


def continuation(pair: ClosedPair, T1: float, T2: float, x: float, *, N: int = 24,
                 thermal_numbers=(1.0e3, 1.0e4, 1.0e5, 1.0e6),
                 report: float = DEFAULT_THERMAL_NUMBER, inits=("naive", "path1", "path2"),
                 **kw) -> Ladder:
    """Solve from each initial guess at each ``Lambda``; keep the best feasible per
    ``Lambda``. The ``naive`` guess walks up the thermal numbers, each step warm-started
    from the previous one (the low-``Lambda`` problem is smoother, and its solution is
    feasible for the looser bound of the next); ``path1``/``path2`` start afresh at each.

    SLSQP on the full problem from a cold start often stalls in a local optimum (e.g. a
    heat exchange away from ``T0`` at the end); the ladder and the three guesses remove
    most of that (measured on the default grid, see docs/physics.md §10). Keys ``gap_L4``
    etc. in :meth:`Ladder.row` are the gaps at ``Lambda = 1e4`` etc.
    """
    best: dict = {}
    naive_gaps: dict = {}
    for init in inits:
        r = None
        for lam in sorted(thermal_numbers):
            # the uninformed guess walks up the ladder (warm starts); the semi-analytic ones
            # start afresh at each Lambda (measured: SLSQP keeps their structure better so)
            r = solve(pair, T1, T2, x, N=N, init=init, thermal_number=lam,
                      warm=r if init == "naive" else None, replay=False, **kw)
            if _better(r, best.get(lam)):
                best[lam] = r
            feasible = r.violation <= FEASIBILITY
            naive_gaps.setdefault(init, {})[lam] = r.gap if feasible else math.nan
    # a feasible schedule at a lower Lambda is feasible at a higher one (Kh <= Kh_max is
    # looser there): the best per Lambda is at least as good as the best below it
    lams = sorted(best)
    for lo, hi in zip(lams[:-1], lams[1:]):
        if _better(best[lo], best[hi]):
            best[hi] = best[lo]
    gaps = {lam: best[lam].gap for lam in best}
    use = sorted(gaps)[-2:]
    if len(use) == 2:
        # g = g_inf + c / Lambda through the two highest thermal numbers
        (la, lb), (ga, gb) = use, (gaps[use[0]], gaps[use[1]])
        g_inf = (lb * gb - la * ga) / (lb - la)
    else:
        g_inf = gaps[use[0]]
    rep = best[min(best, key=lambda lam: abs(math.log(lam / report)))]
    w, tt, TT1, TT2, xx = replay_schedule(pair, T1, T2, x, rep.t, rep.Kh1, rep.Kh2, rep.v)
    rep.work_replay = w
    rep.end_replay = (float(TT1[-1]), float(TT2[-1]), float(xx[-1]))
    rep.replay_t, rep.replay_T1, rep.replay_T2, rep.replay_x = tt, TT1, TT2, xx
    return Ladder(result=rep, gaps=gaps, gap_inf=float(g_inf),
                  analytic=available_work(pair, T1, T2, x), by_init=naive_gaps)


FAST = {"N": 8, "thermal_numbers": (1.0e4, 1.0e5), "inits": ("naive",), "maxiter": 300,
        "restarts": 0, "ftol": 1e-12}
"""Settings of ``hpa paper --fast`` (a few seconds)."""
FULL = {"N": 24, "thermal_numbers": (1.0e3, 1.0e4, 1.0e5, 1.0e6),
        "inits": ("naive", "path1", "path2"), "maxiter": 600, "restarts": 1, "ftol": 1e-12}
"""Settings of the full table."""


def _ladder(pair: ClosedPair, T1: float, T2: float, x: float, opts: dict) -> Ladder:
    """:func:`continuation` with the settings ``opts`` (a process pool's task)."""
    return continuation(pair, T1, T2, x, **opts)


def theorem1_double_grid(pair: ClosedPair | None = None, states=None, *, fast: bool = False,
                         jobs: int = 1, progress=None, **kw) -> tuple[ClosedPair, list[Ladder]]:
    """:func:`continuation` from each start state of :func:`default_grid`.

    Settings :data:`FULL` (or :data:`FAST`), overridden by keywords. The start states are
    independent: ``jobs`` processes solve them (0: one per core, 1: in this process;
    :func:`amplifier.paper.parallel.map_ordered`), with the same ladders whatever ``jobs``.
    ``progress(finished, total)`` is called after each state. Returns the pair and the
    ladders, in the order of the states.
    """
    from amplifier.paper import parallel

    pair, grid = default_grid(pair, fast)
    states = grid if states is None else states
    opts = dict(FAST if fast else FULL)
    opts.update(kw)
    items = [(pair, T1, T2, x, opts) for T1, T2, x in states]
    return pair, parallel.map_ordered(_ladder, items, jobs=jobs, done=progress)
