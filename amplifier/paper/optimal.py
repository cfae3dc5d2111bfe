"""Theorem 1 of Durbha & Li (2012) by numerical optimal control (docs/physics.md §4, §7).

The problem (the paper's Eq. 12-15)
-----------------------------------
A closed chamber (no mass flow) holds ``m`` kg of gas at temperature ``T`` K and piston
position ``x`` m, next to an atmosphere at ``T0`` K that pushes on the piston with
``F0 = Patm Ap`` N. Over a heat-transfer schedule ``Kh(t) >= 0`` W/K and a velocity
schedule ``v(t)`` m/s, maximise the work delivered to the piston net of the atmosphere,

    W = integral (P A1 - F0) v dt,      P A1 = m R T / (L0 + x),

subject to the chamber equations of docs/physics.md §4 with ``mdot = 0``,

    m cv dT/dt = -P A1 v + Kh (T0 - T),     dx/dt = v,

ending at force equilibrium ``P A1 = F0`` and thermal equilibrium ``T = T0`` (the dead
state ``L0 + xbar = m R T0 / F0``). Theorem 1 says the supremum is the exergy ``W_ex`` of
docs/physics.md §7 (:func:`amplifier.physics.storage.exergy`), reached by an adiabatic process
to ``T0`` (Kh = 0) followed by an isothermal one at ``T0`` (Propositions 2 and 3).

The supremum is only approached as ``Kh -> inf`` (or infinitely slow motion): heat through
a finite temperature difference always destroys exergy. The numerical problem therefore
bounds ``Kh <= Kh_max`` on a horizon ``t_max`` (N intervals of at most ``t_max / N`` s);
only the *thermal number* ``Lambda = Kh_max t_max / (m R)`` matters, and the best
finite-``Lambda`` work falls short of ``W_ex`` by about ``m R T0 q^2 / Lambda``, with ``q``
the isothermal heat in units of ``m R T0``. The default ``Lambda = 1e5`` makes that gap
4e-6..1.6e-4 relative on the default grid.

Transcription
-------------
Direct transcription on N intervals, nondimensional: ``theta = T/T0``, ``l = (L0+x)/Lbar``
(1 at the dead state), energies in ``m R T0``, both states in log form. Per interval ``k``
the control is the heat ``q_k = Kh_k h_k (T0 - T~_k) / (m R T0)`` it lets in, with ``T~_k``
the mean of its end temperatures; the bound ``0 <= Kh_k <= Kh_max`` becomes the smooth
inequalities ``q_k (1 - theta) >= q_k^2 / B`` at both ends of the interval (``B = Lambda /
N``; both ends, because with the mean alone heat could flow "at T0" through an interval
whose ends straddle ``T0``, which an early version of this solver found and exploited),
and ``Kh_k`` is recovered as ``q_k m R / (h_k (1 - theta~_k))``. Each interval obeys

- the entropy balance exactly: ``cv ln(theta_k+1/theta_k) + R ln(l_k+1/l_k) = q_k / theta~_k``
  (in units of R), which makes an interval with ``q = 0`` an exact adiabat, and
- the first law exactly: the work of interval k is ``q_k - cv (theta_k+1 - theta_k) -
  (l_k+1 - l_k)``.

The two together give, for every discrete schedule, ``W_ex - W = m R T0 sum_k q_k (1 -
theta~_k)/theta~_k >= 0``: the transcription obeys the second law (Gouy-Stodola) exactly,
so an optimiser cannot "beat" the exergy through discretisation error. A trapezoidal or
Hermite-Simpson transcription of the same ODE has no such guarantee on the stiff
isothermal phase (``Kh h / (m cv)`` in the thousands, where the stability functions of
both tend to modulus 1 and the stiff mode is not damped), and a first Hermite-Simpson
attempt with free interval lengths did not converge; hence this form. A tiny regulariser (``regularisation`` times
the squared node steps in log coordinates, default 1e-5 of the energy scale) spreads the
nodes evenly along the path: the adiabatic intervals are otherwise free to slide along
their adiabat, which leaves the optimum non-unique and stalls SLSQP. The reported work is
the physical sum of the interval works, without the regulariser.

The paper writes ``Kh = u1^2`` to keep ``Kh >= 0``; here the heat is the decision variable
and the bound is an inequality constraint, because ``u1^2`` has zero gradient at the
adiabatic optimum (``u1 = 0``) and makes SLSQP crawl there.

Independent check (replay)
--------------------------
The optimal schedule (piecewise-constant ``Kh`` and ``v`` on equal intervals of ``t_max/N``
s) is re-integrated with the chamber model of :func:`amplifier.physics.chamber.balance`
(Radau, rtol 1e-10), with the work as a quadrature state. This does not use the
transcription at all and is what the tests compare with ``W_ex`` too.

What is shown, and at which tolerance (measured)
------------------------------------------------
- On the grid of :func:`default_grid` (20 start states: ``T/T0`` in 0.8..1.25, ``(L0+x)/Lbar``
  in 0.25..2.1, 0.27 g of air in the paper's 40 mm actuator) with N = 40 and ``Lambda =
  1e5``, the optimum and the replayed work agree with ``W_ex`` to a relative error below
  1e-3: measured 4e-6..1.6e-4 (16 s for the grid), and ``W <= W_ex`` always. The gap is
  the finite-``Lambda`` loss, not the transcription: it scales as ``1/Lambda`` (8e-4,
  1.6e-4, 9e-6 at ``Lambda`` = 1e4, 1e5, 1e6 on the worst state) and hardly depends on N
  (N = 12: below 7e-5 on the fast grid, 1.5 s).
- The optimal schedule is adiabatic first and isothermal after: no heat flows before ``T``
  first reaches ``T0`` (``Kh <= 1e-6 Kh_max`` there) and at most 1 % of the heat (measured:
  below 5e-4) flows on intervals where ``|T - T0| > 1e-3 T0``; the switch is where the
  closed-form adiabat reaches ``T0`` (:meth:`OptimalWork.structure`). It is found from the
  naive straight-line guess (the default) as well as from the perturbed
  adiabatic-then-isothermal path. The optimum is not unique: reversible adiabatic
  excursions from the ``T0`` isotherm and back cost nothing, and the optimiser may leave
  some.
- The adiabatic phase expands when ``T > T0`` and compresses when ``T < T0`` (Proposition 3).
- SLSQP sometimes ends with "Positive directional derivative for linesearch" on this flat
  optimum even after restarts; the result is then still within the tolerance above and is
  reported with ``success = False``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy import integrate, optimize

from amplifier.paper._blas import single_thread
from amplifier.physics import chamber, storage

DEFAULT_THERMAL_NUMBER = 1.0e5
"""``Lambda = Kh_max t_max / (m R)``: how close to reversible the bounded problem can get."""
ADIABATIC_KH = 1.0e-6
"""An interval is adiabatic when ``Kh <= ADIABATIC_KH * Kh_max``."""
ISOTHERMAL_DT = 1.0e-3
"""An interval is isothermal when ``|T - T0| <= ISOTHERMAL_DT * T0`` at both its ends
(with ``Lambda = 1e5`` the isothermal intervals sit within about 1e-4 T0 of ``T0``)."""


@dataclass(frozen=True)
class ClosedChamber:
    """A closed chamber and its surroundings (SI units, docs/physics.md §1, §7).

    Attributes
    ----------
    m : float
        Gas mass, kg.
    R, gamma : float
        Gas constant J/(kg K) and heat-capacity ratio.
    T0 : float
        Ambient temperature, K.
    F0 : float
        Atmosphere's force on the piston ``Patm Ap``, N.
    L0 : float
        Dead length, m.
    A1 : float
        Piston area m^2 (only used to report pressures and volumes).
    """

    m: float
    R: float
    gamma: float
    T0: float
    F0: float
    L0: float
    A1: float = 1.0

    @property
    def cv(self) -> float:
        """Specific heat at constant volume ``R/(gamma-1)``, J/(kg K)."""
        return self.R / (self.gamma - 1.0)

    @property
    def dead_length(self) -> float:
        """``L0 + xbar = m R T0 / F0``, m (docs/physics.md §7)."""
        return storage.dead_length(self.m, self.T0, self.R, self.F0)

    @property
    def x_dead(self) -> float:
        """Dead-state position ``xbar``, m."""
        return self.dead_length - self.L0

    @property
    def energy_unit(self) -> float:
        """``m R T0``, J: the energy scale of the nondimensional problem."""
        return self.m * self.R * self.T0

    def kw(self) -> dict:
        """Keyword arguments for :mod:`amplifier.physics.storage`."""
        return dict(R=self.R, gamma=self.gamma, T0=self.T0, F0=self.F0, L0=self.L0)

    def exergy(self, T, x):
        """``W_ex`` J at temperature ``T`` K, position ``x`` m (docs/physics.md §7)."""
        return storage.exergy(self.m, T, x, **self.kw())

    def adiabatic(self, T, x):
        """``W_adb`` J (docs/physics.md §7)."""
        return storage.adiabatic(self.m, T, x, R=self.R, gamma=self.gamma, F0=self.F0, L0=self.L0)

    def isothermal(self, T, x):
        """``W_iso`` J at the current temperature (docs/physics.md §7)."""
        return storage.isothermal(self.m, T, x, R=self.R, F0=self.F0, L0=self.L0)

    def force(self, T, x):
        """Gas force on the piston ``P A1 = m R T/(L0 + x)``, N."""
        return self.m * self.R * T / (self.L0 + x)

    def pressure(self, T, x):
        """Chamber pressure ``m R T / (A1 (L0 + x))``, Pa."""
        return self.force(T, x) / self.A1

    def volume(self, x):
        """Chamber volume ``A1 (L0 + x)``, m^3."""
        return self.A1 * (self.L0 + x)

    @classmethod
    def at(cls, p: float, T: float, x: float, *, A1: float, L0: float, patm: float, T0: float,
           Ap: float | None = None, R: float = 287.05, gamma: float = 1.4) -> "ClosedChamber":
        """The chamber holding gas at pressure ``p`` Pa, ``T`` K, position ``x`` m (P1)."""
        m = p * A1 * (L0 + x) / (R * T)
        return cls(m=m, R=R, gamma=gamma, T0=T0, F0=patm * (A1 if Ap is None else Ap), L0=L0,
                   A1=A1)


@dataclass
class OptimalWork:
    """The numerical optimum of the Theorem-1 problem from one start state.

    Attributes
    ----------
    chamber : ClosedChamber
    T_start, x_start : float
        Start state, K and m.
    work : float
        Optimal work J of the transcription (the physical sum of the interval works).
    work_replay : float
        Work J of the optimal schedule re-integrated with the chamber ODE (Radau).
    exergy : float
        ``W_ex`` J of the start state (docs/physics.md §7).
    t : ndarray, shape (N+1,)
        Node times, s (equal intervals of ``t_max / N``).
    T, x : ndarray, shape (N+1,)
        Temperature K and position m at the nodes.
    Kh : ndarray, shape (N,)
        Heat-transfer conductance W/K on each interval (piecewise constant).
    v : ndarray, shape (N,)
        Piston velocity m/s on each interval (piecewise constant).
    heat : ndarray, shape (N,)
        Heat J let into the gas on each interval.
    Kh_max, t_max, thermal_number : float
        The bound W/K, the horizon s and ``Lambda = Kh_max t_max / (m R)``.
    end_replay : tuple of float
        ``(T K, x m)`` at the end of the replay.
    success : bool
    message : str
    iterations : int
    wall_time : float
        Seconds spent in the optimiser.
    init : str
        Initial guess used (``path`` or ``naive``).
    """

    chamber: ClosedChamber
    T_start: float
    x_start: float
    work: float
    work_replay: float
    exergy: float
    t: np.ndarray
    T: np.ndarray
    x: np.ndarray
    Kh: np.ndarray
    v: np.ndarray
    heat: np.ndarray
    Kh_max: float
    t_max: float
    thermal_number: float
    end_replay: tuple
    success: bool
    message: str
    iterations: int
    wall_time: float
    init: str
    replay_t: np.ndarray = field(default=None, repr=False)
    replay_T: np.ndarray = field(default=None, repr=False)
    replay_x: np.ndarray = field(default=None, repr=False)

    @property
    def rel_error(self) -> float:
        """``(work - W_ex) / W_ex`` of the transcription's optimum (<= 0 by construction)."""
        return (self.work - self.exergy) / self.exergy

    @property
    def replay_rel_error(self) -> float:
        """``(work_replay - W_ex) / W_ex`` of the re-integrated schedule."""
        return (self.work_replay - self.exergy) / self.exergy

    def phases(self) -> list[str]:
        """Each interval's kind: ``adiabatic``, ``isothermal`` or ``mixed``.

        Isothermal: ``|T - T0| <= ISOTHERMAL_DT * T0`` at both ends; adiabatic (otherwise):
        ``Kh <= ADIABATIC_KH * Kh_max``; mixed: heat through a finite temperature difference.
        """
        T0 = self.chamber.T0
        out = []
        for k in range(len(self.Kh)):
            if max(abs(self.T[k] - T0), abs(self.T[k + 1] - T0)) <= ISOTHERMAL_DT * T0:
                out.append("isothermal")
            elif self.Kh[k] <= ADIABATIC_KH * self.Kh_max:
                out.append("adiabatic")
            else:
                out.append("mixed")
        return out

    def structure(self) -> dict:
        """Is the optimum adiabatic-then-isothermal (Propositions 2, 3)?

        The optimum is not unique: an adiabatic excursion from the ``T0`` isotherm and back
        along the same adiabat is reversible and costs nothing, so the optimiser may leave
        some. What Theorem 1 fixes is *where heat flows*: only at ``T0``, after a first
        adiabatic leg that brings ``T`` to ``T0``.

        Returns
        -------
        dict
            ``adiabatic_then_isothermal`` (bool: ``heat_off_ambient_fraction <= 1e-2`` and
            no heat before ``T`` first reaches ``T0``), ``heat_off_ambient_fraction`` (the
            share of the total ``|heat|`` let in on intervals where ``|T - T0| > 1e-3 T0``),
            ``first_leg_max_Kh_ratio`` (largest ``Kh/Kh_max`` before ``T`` first reaches
            ``T0``), ``n_adiabatic``, ``n_isothermal``, ``n_mixed``, ``switch_x`` m and
            ``switch_T`` K (first node with ``|T - T0| <= 1e-3 T0``),
            ``adiabatic_direction`` (``expansion``, ``compression`` or ``none``: the sign of
            ``switch_x - x_start``), ``max_dT_isothermal`` K (largest ``|T - T0|`` on the
            isothermal intervals).
        """
        ph = self.phases()
        T0 = self.chamber.T0
        near = np.abs(self.T - T0) <= ISOTHERMAL_DT * T0
        k_sw = int(np.argmax(near)) if near.any() else len(self.T) - 1
        heat = np.abs(self.heat)
        total = float(np.sum(heat))
        off = float(sum(heat[k] for k, p in enumerate(ph) if p != "isothermal"))
        frac = off / total if total > 0.0 else 0.0
        first = float(np.max(self.Kh[:k_sw] / self.Kh_max)) if k_sw > 0 else 0.0
        dx = self.x[k_sw] - self.x[0]
        direction = ("none" if abs(dx) < 1e-3 * self.chamber.dead_length else
                     "expansion" if dx > 0 else "compression")
        iso = [k for k, p in enumerate(ph) if p == "isothermal"]
        return {
            "adiabatic_then_isothermal": bool(frac <= 1e-2 and first <= ADIABATIC_KH),
            "heat_off_ambient_fraction": frac,
            "first_leg_max_Kh_ratio": first,
            "n_adiabatic": ph.count("adiabatic"), "n_isothermal": len(iso),
            "n_mixed": ph.count("mixed"),
            "switch_x": float(self.x[k_sw]), "switch_T": float(self.T[k_sw]),
            "adiabatic_direction": direction,
            "max_dT_isothermal": float(max((max(abs(self.T[k] - T0), abs(self.T[k + 1] - T0))
                                            for k in iso), default=0.0)),
        }

    def row(self) -> dict:
        """One row of the Theorem-1 table (J, K, m)."""
        st = self.structure()
        return {"T": self.T_start, "x": self.x_start, "T/T0": self.T_start / self.chamber.T0,
                "l0": (self.chamber.L0 + self.x_start) / self.chamber.dead_length,
                "W_ex": self.exergy, "W_opt": self.work, "rel_error": self.rel_error,
                "W_replay": self.work_replay, "replay_rel_error": self.replay_rel_error,
                "structure": st["adiabatic_then_isothermal"],
                "heat_off_ambient": st["heat_off_ambient_fraction"],
                "direction": st["adiabatic_direction"], "N": len(self.Kh),
                "iterations": self.iterations, "success": self.success,
                "wall_time": self.wall_time}


# --------------------------------------------------------------------------- optimiser


def _transcription(th0: float, l0: float, N: int, B: float, cv: float, eps: float):
    """Objective, constraints and their Jacobians of the nondimensional problem.

    Decision vector ``z = [ln theta_1..N-1, ln l_1..N-1, q_0..N-1]``; node 0 is the start,
    node N the dead state (``theta = l = 1``). ``cv`` here is ``1/(gamma-1)`` (units of R).
    """
    n = N - 1
    z0s, x0s = math.log(th0), math.log(l0)
    k = np.arange(N)
    D = np.zeros((N, N + 1))
    D[k, k], D[k, k + 1] = -1.0, 1.0

    def full(z):
        ze = np.concatenate([[z0s], z[:n], [0.0]])
        xi = np.concatenate([[x0s], z[n:2 * n], [0.0]])
        return ze, xi, z[2 * n:]

    def obj(z):
        ze, xi, q = full(z)
        return -np.sum(q) + eps * N * (np.sum(np.diff(ze) ** 2) + np.sum(np.diff(xi) ** 2))

    def obj_jac(z):
        ze, xi, q = full(z)
        gz = 2.0 * eps * N * (D.T @ np.diff(ze))
        gx = 2.0 * eps * N * (D.T @ np.diff(xi))
        return np.concatenate([gz[1:-1], gx[1:-1], -np.ones(N)])

    def mean_theta(ze):
        th = np.exp(ze)
        return th, 0.5 * (th[:-1] + th[1:])

    def entropy(z):  # entropy balance per interval, units of m R
        ze, xi, q = full(z)
        _, tm = mean_theta(ze)
        return cv * np.diff(ze) + np.diff(xi) - q / tm

    def entropy_jac(z):
        ze, xi, q = full(z)
        th, tm = mean_theta(ze)
        d = 0.5 * q / tm ** 2
        Jz = cv * D
        Jz[k, k] += d * th[:-1]
        Jz[k, k + 1] += d * th[1:]
        J = np.zeros((N, 3 * n + 1))
        J[:, :n] = Jz[:, 1:-1]
        J[:, n:2 * n] = D[:, 1:-1]
        J[k, 2 * n + k] = -1.0 / tm
        return J

    def bound(z):
        # 0 <= Kh <= Kh_max at both ends of each interval: q (1 - theta) >= q^2 / B (scaled by
        # B). Both ends, so that heat cannot flow "at T0" through an interval whose mean
        # temperature is T0 while its ends straddle it (a loophole of the mean alone).
        ze, _, q = full(z)
        th = np.exp(ze)
        return np.concatenate([B * q * (1.0 - th[:-1]) - q * q, B * q * (1.0 - th[1:]) - q * q])

    def bound_jac(z):
        ze, _, q = full(z)
        th = np.exp(ze)
        Ja = np.zeros((N, N + 1))
        Jb = np.zeros((N, N + 1))
        Ja[k, k] = -B * q * th[:-1]
        Jb[k, k + 1] = -B * q * th[1:]
        J = np.zeros((2 * N, 3 * n + 1))
        J[:N, :n] = Ja[:, 1:-1]
        J[N:, :n] = Jb[:, 1:-1]
        J[k, 2 * n + k] = B * (1.0 - th[:-1]) - 2.0 * q
        J[N + k, 2 * n + k] = B * (1.0 - th[1:]) - 2.0 * q
        return J

    return full, obj, obj_jac, entropy, entropy_jac, bound, bound_jac


def _initial_guess(th0: float, l0: float, N: int, gamma: float, cv: float, init: str,
                   perturbation: float, seed: int) -> np.ndarray:
    """Decision vector of the initial guess (see :func:`solve`)."""
    rng = np.random.default_rng(seed)
    k = np.arange(N)
    if init == "path":
        # the adiabatic-then-isothermal path itself, perturbed
        l1 = l0 * th0 ** (1.0 / (gamma - 1.0))
        N1 = max(1, N // 4) if abs(th0 - 1.0) > 1e-12 else 0
        la = np.linspace(l0, l1, N1 + 1)
        li = np.exp(np.linspace(math.log(l1), 0.0, N - N1 + 1))
        ln = np.concatenate([la, li[1:]])
        thn = np.where(np.arange(N + 1) <= N1, th0 * (l0 / ln) ** (gamma - 1.0), 1.0)
        q = np.where(k < N1, 0.0, np.log(ln[1:] / ln[:-1]))
        thn = thn * np.exp(0.1 * perturbation * rng.standard_normal(N + 1))
        ln = ln * np.exp(perturbation * rng.standard_normal(N + 1))
        q = q * (1.0 + perturbation * rng.standard_normal(N))
    elif init == "naive":
        # a straight line in (ln T, ln l) with the heat that balances its entropy
        ln = np.exp(np.linspace(math.log(l0), 0.0, N + 1))
        thn = np.exp(np.linspace(math.log(th0), 0.0, N + 1))
        q = (cv * np.diff(np.log(thn)) + np.diff(np.log(ln))) * 0.5 * (thn[:-1] + thn[1:])
    else:
        raise ValueError(f"init must be 'path' or 'naive', got {init!r}")
    return np.concatenate([np.log(thn[1:-1]), np.log(ln[1:-1]), q])


def solve(ch: ClosedChamber, T: float, x: float, *, N: int = 40, t_max: float = 1.0,
          thermal_number: float = DEFAULT_THERMAL_NUMBER, init: str = "naive",
          perturbation: float = 0.05, seed: int = 0, regularisation: float = 1.0e-5,
          maxiter: int = 2000, ftol: float = 1e-13, restarts: int = 2,
          replay: bool = True) -> OptimalWork:
    """Maximal work of the closed chamber from ``(T, x)`` by direct transcription.

    Parameters
    ----------
    ch : ClosedChamber
        Gas mass and surroundings.
    T : float
        Start temperature, K.
    x : float
        Start position, m (``L0 + x > 0``). Must not be the dead state itself.
    N : int
        Number of intervals (>= 2). The result is nearly independent of N (the adiabatic
        intervals are exact); 8-16 is enough for tests, 40 for the paper's table.
    t_max : float
        Horizon, s; each interval lasts ``t_max / N``.
    thermal_number : float
        ``Lambda = Kh_max t_max / (m R)``; ``Kh_max = Lambda m R / t_max`` W/K.
    init : {"naive", "path"}
        Initial guess: a straight line from the start to the dead state in log
        coordinates with the heat that balances its entropy, which knows nothing of the
        answer (the default: it converges best), or the adiabatic-then-isothermal path
        itself, perturbed by ``perturbation`` (relative, seeded by ``seed``).
    regularisation : float
        Weight of the node-spacing regulariser (units of ``m R T0``).
    maxiter : int
        SLSQP iteration limit.
    ftol : float
        SLSQP tolerance on the objective (units of ``m R T0``).
    restarts : int
        How many times a stalled SLSQP is restarted from where it stopped.
    replay : bool
        Re-integrate the optimal schedule with the chamber ODE (see module docstring).

    Returns
    -------
    OptimalWork
    """
    if N < 2:
        raise ValueError("N must be >= 2")
    if ch.L0 + x <= 0.0 or T <= 0.0:
        raise ValueError("start state must have T > 0 and L0 + x > 0")
    Lbar = ch.dead_length
    th0, l0 = T / ch.T0, (ch.L0 + x) / Lbar
    if abs(th0 - 1.0) < 1e-12 and abs(l0 - 1.0) < 1e-12:
        raise ValueError("the start state is the dead state: W_ex = 0")
    cvn = 1.0 / (ch.gamma - 1.0)
    B = thermal_number / N
    full, obj, obj_jac, ent, ent_jac, bnd, bnd_jac = _transcription(th0, l0, N, B, cvn,
                                                                    regularisation)
    z0 = _initial_guess(th0, l0, N, ch.gamma, cvn, init, perturbation, seed)
    wall0 = time.perf_counter()
    cons = [{"type": "eq", "fun": ent, "jac": ent_jac},
            {"type": "ineq", "fun": bnd, "jac": bnd_jac}]
    nit = 0
    with single_thread(), np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        z = z0
        for _attempt in range(1 + restarts):
            # a stalled SLSQP (line-search failure on the flat optimum) often goes on when
            # restarted from where it stopped with a fresh quasi-Newton Hessian
            res = optimize.minimize(obj, z, jac=obj_jac, method="SLSQP", constraints=cons,
                                    options={"maxiter": maxiter, "ftol": ftol})
            nit += int(res.nit)
            if np.all(np.isfinite(res.x)):
                z = res.x
            if res.success:
                break
        res.x = z
    wall = time.perf_counter() - wall0
    ze, xi, q = full(res.x)
    th, ln = np.exp(ze), np.exp(xi)
    tm = 0.5 * (th[:-1] + th[1:])
    E = ch.energy_unit
    work = E * (np.sum(q) + cvn * (th0 - 1.0) - (1.0 - l0))
    h = t_max / N
    den = 1.0 - tm
    with np.errstate(divide="ignore", invalid="ignore"):
        b = np.where(np.abs(den) > 1e-300, q / den, B)
    b = np.clip(np.nan_to_num(b, nan=0.0, posinf=B, neginf=0.0), 0.0, B)
    Kh = b * ch.m * ch.R / h
    Kh_max = B * ch.m * ch.R / h
    Tn = ch.T0 * th
    xn = Lbar * ln - ch.L0
    v = np.diff(xn) / h
    t = np.linspace(0.0, t_max, N + 1)
    out = OptimalWork(chamber=ch, T_start=T, x_start=x, work=float(work), work_replay=math.nan,
                      exergy=float(ch.exergy(T, x)), t=t, T=Tn, x=xn, Kh=Kh, v=v, heat=E * q,
                      Kh_max=Kh_max, t_max=t_max, thermal_number=thermal_number,
                      end_replay=(math.nan, math.nan), success=bool(res.success),
                      message=str(res.message), iterations=nit, wall_time=wall,
                      init=init)
    if replay:
        w, tt, TT, xx = replay_schedule(ch, T, x, t, Kh, v)
        out.work_replay = w
        out.end_replay = (float(TT[-1]), float(xx[-1]))
        out.replay_t, out.replay_T, out.replay_x = tt, TT, xx
    return out


def replay_schedule(ch: ClosedChamber, T: float, x: float, t: np.ndarray, Kh: np.ndarray,
                    v: np.ndarray, rtol: float = 1e-10):
    """Integrate the closed chamber under piecewise-constant ``Kh`` and ``v`` (docs/physics.md §4).

    Uses :func:`amplifier.physics.chamber.balance` with ``mdot = 0`` and Radau per interval;
    the work ``integral (P A1 - F0) v dt`` is a quadrature state.

    Parameters
    ----------
    ch : ClosedChamber
    T, x : float
        Start temperature K and position m.
    t : ndarray, shape (N+1,)
        Interval boundaries, s.
    Kh, v : ndarray, shape (N,)
        Conductance W/K and velocity m/s on each interval.
    rtol : float
        Relative tolerance of the integrator.

    Returns
    -------
    work : float
        J.
    t, T, x : ndarray
        The dense record (s, K, m), 16 points per interval.
    """
    A1 = 1.0  # balance() only needs P A1 v = m R T v / (L0 + x): any A1 with V = A1 (L0+x)

    def rhs(_t, y, kh, vel):
        TT, xx, _ = y
        _, dT, _ = chamber.balance(ch.m, TT, xx, vel, 0.0, 0.0, ch.T0, kh, False, ch.T0,
                                   A1, ch.L0, ch.R, ch.gamma)
        return [dT, vel, (ch.force(TT, xx) - ch.F0) * vel]

    y = np.array([T, x, 0.0])
    rec_t, rec_T, rec_x = [t[0]], [T], [x]
    scale = np.array([ch.T0, ch.dead_length, ch.energy_unit])
    for k in range(len(Kh)):
        sol = integrate.solve_ivp(rhs, (t[k], t[k + 1]), y, method="Radau", rtol=rtol,
                                  atol=rtol * scale, args=(float(Kh[k]), float(v[k])),
                                  t_eval=np.linspace(t[k], t[k + 1], 17)[1:])
        if not sol.success:
            raise RuntimeError(f"replay failed on interval {k}: {sol.message}")
        y = sol.y[:, -1]
        rec_t.extend(sol.t)
        rec_T.extend(sol.y[0])
        rec_x.extend(sol.y[1])
    return float(y[2]), np.array(rec_t), np.array(rec_T), np.array(rec_x)


# ------------------------------------------------------------- the paths of Props 2, 3


def adiabat_to_ambient(ch: ClosedChamber, T: float, x: float) -> tuple[float, float]:
    """Where the adiabat through ``(T, x)`` reaches ``T0``, and the work on the way.

    ``T (L0+x)^(gamma-1) = T0 (L0+x1)^(gamma-1)`` (the paper's Eq. 50), work net of the
    atmosphere ``W1 = m cv (T - T0) - F0 (x1 - x)`` (Eq. 48).

    Returns
    -------
    x1 : float
        Position m where ``T = T0``: ``x1 > x`` (expansion) iff ``T > T0`` (Proposition 3).
    W1 : float
        Work J delivered on the adiabatic leg.
    """
    L1 = (ch.L0 + x) * (T / ch.T0) ** (1.0 / (ch.gamma - 1.0))
    x1 = L1 - ch.L0
    return x1, ch.m * ch.cv * (T - ch.T0) - ch.F0 * (x1 - x)


def isotherm_to_dead(ch: ClosedChamber, x1: float) -> float:
    """Work J of the isothermal leg at ``T0`` from ``x1`` m to the dead state (Eq. 49)."""
    L1, Lbar = ch.L0 + x1, ch.dead_length
    return ch.m * ch.R * ch.T0 * math.log(Lbar / L1) - ch.F0 * (Lbar - L1)


@dataclass
class PathWalk:
    """A numerically walked process of the closed chamber (SI units).

    Attributes
    ----------
    name : str
    x, T : ndarray
        Positions m and temperatures K along the path.
    work : float
        ``integral (P A1 - F0) dx`` J, integrated with the path.
    legs : list of (str, int)
        Name of each leg and the index where it starts.
    """

    name: str
    x: np.ndarray
    T: np.ndarray
    work: float
    legs: list


def walk(ch: ClosedChamber, T: float, x: float, process: str, rtol: float = 1e-11) -> PathWalk:
    """Walk a process with the chamber ODE (:func:`amplifier.physics.chamber.balance`).

    ``x`` is the independent variable (``v = +-1``); the work ``integral (m R T/(L0+x) -
    F0) dx`` is a quadrature state; legs end on events.

    Parameters
    ----------
    ch : ClosedChamber
    T, x : float
        Start temperature K and position m.
    process : {"optimal", "adiabatic", "isothermal"}
        ``optimal``: adiabatic (Kh = 0) until ``T = T0``, then isothermal at ``T0`` to the
        dead state (Theorem 1); ``adiabatic``: adiabatic to force equilibrium ``P A1 = F0``;
        ``isothermal``: isothermal at the current ``T`` to force equilibrium.
    rtol : float

    Returns
    -------
    PathWalk
    """
    A1 = 1.0

    def leg(T_a, x_a, x_end_guess, isothermal, event):
        direction = 1.0 if x_end_guess > x_a else -1.0

        def rhs(_s, y):
            TT, xx, _ = y
            _, dT, _ = chamber.balance(ch.m, TT, xx, direction, 0.0, 0.0, ch.T0, 0.0,
                                       isothermal, ch.T0, A1, ch.L0, ch.R, ch.gamma)
            return [dT, direction, (ch.force(TT, xx) - ch.F0) * direction]

        span = abs(x_end_guess - x_a)
        if span == 0.0:
            return np.array([T_a]), np.array([x_a]), 0.0
        ev = (lambda s, y: event(y)) if event is not None else None
        if ev is not None:
            ev.terminal = True
        sol = integrate.solve_ivp(rhs, (0.0, 1.01 * span + 1e-12), [T_a, x_a, 0.0],
                                  method="DOP853", rtol=rtol,
                                  atol=[rtol * ch.T0, rtol * ch.dead_length, rtol * ch.energy_unit],
                                  events=ev, dense_output=True)
        s_end = sol.t_events[0][0] if ev is not None and len(sol.t_events[0]) else span
        s = np.linspace(0.0, s_end, 200)
        y = sol.sol(s)
        return y[0], y[1], float(y[2, -1])

    force_eq = lambda y: ch.force(y[0], y[1]) - ch.F0  # noqa: E731
    if process == "optimal":
        x1, _ = adiabat_to_ambient(ch, T, x)
        Ta, xa, wa = leg(T, x, x1, False, (lambda y: y[0] - ch.T0)
                         if abs(T - ch.T0) > 1e-12 * ch.T0 else None)
        Ti, xi, wi = leg(ch.T0, float(xa[-1]), ch.x_dead, True, force_eq)
        return PathWalk("adiabatic to T0, then isothermal", np.concatenate([xa, xi[1:]]),
                        np.concatenate([Ta, np.full(len(xi) - 1, ch.T0)]), wa + wi,
                        [("adiabatic", 0), ("isothermal", len(xa) - 1)])
    if process == "adiabatic":
        La = (ch.m * ch.R * T * (ch.L0 + x) ** (ch.gamma - 1.0) / ch.F0) ** (1.0 / ch.gamma)
        Ta, xa, wa = leg(T, x, La - ch.L0, False, force_eq)
        return PathWalk("adiabatic to force equilibrium", xa, Ta, wa, [("adiabatic", 0)])
    if process == "isothermal":
        Li = ch.m * ch.R * T / ch.F0
        Ti, xi, wi = leg(T, x, Li - ch.L0, True, force_eq)
        return PathWalk(f"isothermal at {T:.1f} K", xi, np.full(len(xi), T), wi,
                        [("isothermal", 0)])
    raise ValueError(f"unknown process {process!r}")


# --------------------------------------------------------------------------- the table


def default_grid(ch: ClosedChamber, fast: bool = False) -> list[tuple[float, float]]:
    """Start states ``(T K, x m)`` above and below ambient for the Theorem-1 table.

    Temperatures ``T0 x {0.8, 0.9, 1.0, 1.1, 1.25}`` and positions with ``(L0+x)/Lbar`` in
    ``{0.25, 0.6, 1.4, 2.1}`` (``fast``: ``{0.85, 1.2} x {0.5, 1.5}`` plus ``(T0, 0.5)``).
    """
    if fast:
        ratios = [(0.85, 0.5), (1.2, 0.5), (1.2, 1.5), (1.0, 0.5)]
    else:
        ratios = [(a, b) for a in (0.8, 0.9, 1.0, 1.1, 1.25) for b in (0.25, 0.6, 1.4, 2.1)]
    Lbar = ch.dead_length
    return [(a * ch.T0, b * Lbar - ch.L0) for a, b in ratios]


def theorem1_grid(ch: ClosedChamber, states=None, *, fast: bool = False, N: int | None = None,
                  **kw) -> list[OptimalWork]:
    """Solve the Theorem-1 problem from each start state (:func:`default_grid` by default).

    ``N`` defaults to 40 (12 when ``fast``); further keywords go to :func:`solve`.
    """
    states = default_grid(ch, fast) if states is None else states
    N = (12 if fast else 40) if N is None else N
    return [solve(ch, T, x, N=N, **kw) for T, x in states]
