"""Integration of one hold interval: RK4 with an embedded check, Dormand-Prince 5(4) behind it.

Sample-and-hold control makes the right-hand side smooth only between control samples, so
the simulation integrates one hold interval at a time and every step ends on a sample
(docs/physics.md §9: stepping onto kinks beats letting the error control find them). scipy's
``solve_ivp`` costs a restart per interval that dwarfs the physics (about 10,000 restarts
for the paper's task), so the loop is this short, allocation-free routine over flat arrays
that compiles unchanged (:mod:`amplifier.compiled`).

Two methods, chosen by ``simulation.method``:

``RK4`` (the default)
    One classic fourth-order Runge-Kutta step over the whole hold interval, checked by the
    embedded third-order solution that the stage ``k5 = f(t1, y1)`` gives for free
    (``b_hat = (1/6, 1/3, 1/3, 0, 1/6)`` satisfies the four order conditions up to order 3,
    so ``y1 - y1_hat = h (k4 - k5) / 6`` estimates the local error of the third-order
    solution, a bound on the fourth-order one that is kept). When the estimate passes the
    tolerance (the same norm as below, ``<= 1``) the step is taken; when it does not, the
    interval is integrated again by the adaptive Dormand-Prince pair. docs/physics.md §9: in free
    motion RK4 is accurate at 1 ms; in contact with stiff walls it is not, and the check
    hands those intervals to the adaptive pair. Four evaluations per interval when the
    check passes (``k1`` is the caller's), against six or more for Dormand-Prince; ``k5``
    is also the measurement at ``t1`` (the last evaluation is there).
``DOPRI5``
    The adaptive Dormand-Prince 5(4) pair that ``scipy.integrate.RK45`` uses (Hairer,
    Norsett & Wanner, Solving ODEs I, Table 5.2) over the interval, first-same-as-last.

Both take ``f(t0, y0)`` from the caller in ``work[0]`` (the loop evaluates it anyway, to
record the outputs with the new command) and end with ``f``'s last call at ``(t1, y1)``,
its derivative in ``work[FSAL]``: the outputs it wrote are the next measurement.
"""

from __future__ import annotations

import math

import numpy as np

C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
A = np.array([
    [0, 0, 0, 0, 0, 0],
    [1 / 5, 0, 0, 0, 0, 0],
    [3 / 40, 9 / 40, 0, 0, 0, 0],
    [44 / 45, -56 / 15, 32 / 9, 0, 0, 0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0, 0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0],
    [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
])
B = A[6]
E = np.array([71 / 57600, 0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40])
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 5.0
LOOPS = False
"""Element loops instead of array expressions: the same arithmetic per element (but the
order of the error-norm sums), without the temporaries that cost a compiled step more than
the physics. The compiled copy (:mod:`amplifier.compiled`) sets it; the interpreter runs the
array expressions, which are faster there."""

DOPRI5, RK4 = 0, 1
"""Method codes (``simulation.method``: ``"dopri5"``, ``"rk4"``)."""
METHODS = {"dopri5": DOPRI5, "rk4": RK4}

FSAL, YTMP, YNEW, N_WORK = 6, 7, 8, 9
"""Rows of the workspace (``N_WORK`` by the number of states): stages ``0..6``, ``f(t1, y1)``
in ``FSAL`` on return, the trial state, the new state."""


class IntegrationError(RuntimeError):
    """The step size fell below its floor or the state became non-finite."""


OK, MAX_STEPS, STEP_FLOOR = 0, 1, 2
"""Status codes of :func:`interval`."""


def workspace(n: int) -> np.ndarray:
    """A workspace for :func:`interval` over ``n`` states."""
    return np.zeros((N_WORK, n))


def hold_interval(f, t0: float, t1: float, y: np.ndarray, h: float, rtol: float,
                  atol: np.ndarray, h_min: float = 1e-12, max_steps: int = 100000,
                  args: tuple = (), method: int = DOPRI5):
    """Integrate ``dy/dt = f(t, y, dy)`` from ``t0`` to ``t1`` s, ending exactly on ``t1``.

    ``f`` writes the derivative into its third argument (``f(t, y, dy, *args)`` when
    ``args`` is given; :func:`interval` itself calls ``f(t, y, dy, args)``, the tuple as
    one argument, which lets the compiled path inline ``f``). ``h`` s is the first trial step of the adaptive pair, ``rtol`` the
    relative and ``atol`` (one per state, in the state's unit) the absolute tolerance of
    the local error; ``method`` is ``DOPRI5`` or ``RK4`` (see the module docstring).
    Returns ``(y(t1), next step s, evaluations, steps)``; raises :class:`IntegrationError`
    when the step would fall below ``h_min`` s.
    """
    def g(t, yy, dy, a):
        f(t, yy, dy, *a)

    work = workspace(y.shape[0])
    y = np.array(y, dtype=float)
    f(t0, y, work[0], *args)
    h, evals, steps, status, t = interval(g, t0, t1, y, h, rtol, atol, h_min, max_steps,
                                          method, args, work, adaptive_for(g))
    if status != OK:
        raise IntegrationError(failure_message(status, t, h_min, max_steps))
    return y, h, evals + 1, steps


def failure_message(status: int, t: float, h_min: float = 1e-12, max_steps: int = 100000
                    ) -> str:
    """Why :func:`interval` stopped with ``status`` at ``t`` s (the error's text)."""
    if status == MAX_STEPS:
        return f"more than {max_steps} steps in one hold interval at t = {t:.6g} s"
    return f"step size fell below {h_min:.1e} s at t = {t:.9g} s"


def _error_norm(y, ynew, err_stage, scale_h, rtol, atol):
    """RMS over the states of ``scale_h * err_stage / (atol + rtol max(|y|, |ynew|))``."""
    n = y.shape[0]
    if LOOPS:
        err2 = 0.0
        for q in range(n):
            sc = atol[q] + rtol * max(abs(y[q]), abs(ynew[q]))
            err2 += (scale_h * err_stage[q] / sc) ** 2
        err = math.sqrt(err2 / n)
    else:
        scale = atol + rtol * np.maximum(np.abs(y), np.abs(ynew))
        err = math.sqrt(float(np.mean((scale_h * err_stage / scale) ** 2)))
    return err if math.isfinite(err) else math.inf


def adaptive_for(f):
    """The ``adaptive`` argument of :func:`interval` for ``f``: :func:`dopri_interval` over it."""
    def adaptive(t0, t1, y, h, rtol, atol, h_min, max_steps, args, work):
        return dopri_interval(f, t0, t1, y, h, rtol, atol, h_min, max_steps, args, work)

    return adaptive


def interval(f, t0, t1, y, h, rtol, atol, h_min, max_steps, method, args, work, adaptive):
    """One hold interval from ``t0`` to ``t1`` s, raising nothing (so that it compiles).

    ``f(t, y, dy, args)`` writes ``dy/dt`` into ``dy``; ``work`` (:func:`workspace`) holds
    ``f(t0, y)`` in row 0 on entry. On ``OK`` ``y`` becomes ``y(t1)`` (in place), the last
    call of ``f`` was at ``(t1, y(t1))`` and ``work[FSAL]`` holds its derivative; otherwise
    ``y`` is left as it was. Returns ``(h, evals, steps, status, t)``: the adaptive pair's
    next trial step, the evaluations made here, ``OK`` or ``MAX_STEPS`` / ``STEP_FLOOR``,
    and the time s where it stopped.

    ``adaptive(t0, t1, y, h, rtol, atol, h_min, max_steps, args, work)`` is
    :func:`dopri_interval` over ``f`` (:func:`adaptive_for`): the compiled path passes its own
    compiled copy, which keeps the pair's code out of the RK4 step (measured: 15 % of a run).
    """
    evals = 0
    if method == RK4:
        hh = t1 - t0
        k, ytmp, ynew = work, work[YTMP], work[YNEW]
        n = y.shape[0]
        tm = t0 + 0.5 * hh
        # one call site of f for the four stages: the compiled path inlines f, once
        for s in range(1, 5):
            if s < 4:  # k2, k3, k4 at y + c h k_(s-1), c = 1/2, 1/2, 1
                c = 1.0 if s == 3 else 0.5
                if LOOPS:
                    for q in range(n):
                        ytmp[q] = y[q] + (c * hh) * k[s - 1, q]
                else:
                    ytmp[:] = y + (c * hh) * k[s - 1]
                z, ts, row = ytmp, (t1 if s == 3 else tm), s
            else:  # the RK4 solution, and k5 = f(t1, y1) there
                if LOOPS:
                    for q in range(n):
                        ynew[q] = y[q] + (hh / 6.0) * (k[0, q] + 2.0 * (k[1, q] + k[2, q])
                                                       + k[3, q])
                else:
                    ynew[:] = y + (hh / 6.0) * (k[0] + 2.0 * (k[1] + k[2]) + k[3])
                z, ts, row = ynew, t1, FSAL
            f(ts, z, k[row], args)
        if LOOPS:
            for q in range(n):
                ytmp[q] = k[3, q] - k[FSAL, q]
        else:
            ytmp[:] = k[3] - k[FSAL]
        evals = 4
        if _error_norm(y, ynew, ytmp, hh / 6.0, rtol, atol) <= 1.0:
            _copy(ynew, y)
            return h, evals, 1, OK, t1
        # rejected: the adaptive pair redoes the interval from the same k1 (row 0 intact)
    ynew, h, n_eval, steps, status, t = adaptive(t0, t1, y, h, rtol, atol, h_min, max_steps,
                                                 args, work)
    if status == OK:
        _copy(ynew, y)
    return h, evals + n_eval, steps, status, t


def _copy(src, dst):
    """``dst[:] = src`` (an element loop when compiled: no overlap check, no temporary)."""
    if LOOPS:
        for q in range(src.shape[0]):
            dst[q] = src[q]
    else:
        dst[:] = src


def dopri_interval(f, t0, t1, y, h, rtol, atol, h_min, max_steps, args, work):
    """The adaptive Dormand-Prince 5(4) loop over ``t0 .. t1`` (see :func:`interval`)."""
    n = y.shape[0]
    k, ytmp, ynew = work, work[YTMP], work[YNEW]
    ycur = work[YNEW]  # the accepted state
    _copy(y, ycur)
    t = t0
    evals = 0
    steps = 0
    h = min(h, t1 - t0)
    while t < t1:
        if steps >= max_steps:
            return ynew, h, evals, steps, MAX_STEPS, t
        h_trial = h
        last = t + h >= t1 - 1e-15 * max(1.0, abs(t1))
        if last:
            h = t1 - t
        base = ycur
        for s in range(1, 7):
            if LOOPS:
                for q in range(n):
                    acc = base[q]
                    for j in range(s):
                        if A[s, j] != 0.0:
                            acc += (h * A[s, j]) * k[j, q]
                    ytmp[q] = acc
            else:
                ytmp[:] = base
                for j in range(s):
                    if A[s, j] != 0.0:
                        ytmp += (h * A[s, j]) * k[j]
            ts = t1 if (last and C[s] == 1.0) else t + C[s] * h
            f(ts, ytmp, k[s], args)
        evals += 6
        # stage 7 is evaluated at the 5th-order solution (ytmp, FSAL)
        if LOOPS:
            err2 = 0.0
            for q in range(n):
                e = 0.0
                for j in range(7):
                    e += E[j] * k[j, q]
                sc = atol[q] + rtol * max(abs(base[q]), abs(ytmp[q]))
                err2 += (h * e / sc) ** 2
            err = math.sqrt(err2 / n)
        else:
            err_vec = h * (E @ k[:7])
            scale = atol + rtol * np.maximum(np.abs(base), np.abs(ytmp))
            err = math.sqrt(float(np.mean((err_vec / scale) ** 2)))
        if not math.isfinite(err):
            err = math.inf
        if err <= 1.0:
            t = t1 if last else t + h
            _copy(ytmp, ycur)
            steps += 1
            factor = MAX_FACTOR if err == 0.0 else min(MAX_FACTOR, SAFETY * err ** -0.2)
            if last:
                return ycur, max(h * factor, h_trial, h_min), evals, steps, OK, t
            _copy(k[6], k[0])
            h = h * factor
        else:
            h = h * max(MIN_FACTOR, SAFETY * err ** -0.2) if math.isfinite(err) else h * MIN_FACTOR
            if h < h_min:
                return ycur, h, evals, steps, STEP_FLOOR, t
    return ycur, h, evals, steps, OK, t
