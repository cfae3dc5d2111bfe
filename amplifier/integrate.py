"""Adaptive Dormand-Prince 5(4) steps over one hold interval.

Sample-and-hold control makes the right-hand side smooth only between control samples, so
the simulation integrates one hold interval at a time and every step ends on a sample
(PHYSICS.md §9: stepping onto kinks beats letting the error control find them). scipy's
``solve_ivp`` costs a restart per interval that dwarfs the physics (about 10,000 restarts
for the paper's task), so the loop is this short, allocation-free routine: the same
Dormand-Prince pair that ``scipy.integrate.RK45`` uses (Hairer, Norsett & Wanner, Solving
ODEs I, Table 5.2), written over flat arrays so that it compiles unchanged.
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
"""Element loops instead of array expressions in :func:`dopri_interval`: the same arithmetic
per element (but the order of the error-norm sums), without the temporaries that cost a
compiled step more than the physics. The compiled copy (:mod:`amplifier.compiled`) sets it;
the interpreter runs the array expressions, which are faster there."""


class IntegrationError(RuntimeError):
    """The step size fell below its floor or the state became non-finite."""


OK, MAX_STEPS, STEP_FLOOR = 0, 1, 2
"""Status codes of :func:`dopri_interval`."""


def hold_interval(f, t0: float, t1: float, y: np.ndarray, h: float, rtol: float,
                  atol: np.ndarray, h_min: float = 1e-12, max_steps: int = 100000,
                  args: tuple = ()):
    """Integrate ``dy/dt = f(t, y, dy)`` from ``t0`` to ``t1`` s, ending exactly on ``t1``.

    ``f`` writes the derivative into its third argument (``f(t, y, dy, *args)`` when
    ``args`` is given). ``h`` s is the first trial step, ``rtol`` the relative and ``atol``
    (one per state, in the state's unit) the absolute tolerance of the local error.
    Returns ``(y(t1), next step s, evaluations, steps)``; raises :class:`IntegrationError`
    when the step would fall below ``h_min`` s.
    """
    y, h, evals, steps, status, t = dopri_interval(f, t0, t1, y, h, rtol, atol, h_min,
                                                   max_steps, args)
    if status != OK:
        raise IntegrationError(failure_message(status, t, h_min, max_steps))
    return y, h, evals, steps


def failure_message(status: int, t: float, h_min: float = 1e-12, max_steps: int = 100000
                    ) -> str:
    """Why :func:`dopri_interval` stopped with ``status`` at ``t`` s (the error's text)."""
    if status == MAX_STEPS:
        return f"more than {max_steps} steps in one hold interval at t = {t:.6g} s"
    return f"step size fell below {h_min:.1e} s at t = {t:.9g} s"


def dopri_interval(f, t0, t1, y, h, rtol, atol, h_min, max_steps, args):
    """The loop of :func:`hold_interval`, raising nothing (so that it compiles unchanged).

    Returns ``(y, h, evals, steps, status, t)``: ``status`` is ``OK`` (``y = y(t1)``, ``h``
    the next step), or ``MAX_STEPS`` / ``STEP_FLOOR`` with ``y`` the input state and ``t``
    s where the integration stopped.
    """
    y0 = y
    n = y.shape[0]
    k = np.empty((7, n))
    ytmp = np.empty(n)
    ynew = np.empty(n)
    t = t0
    evals = 0
    steps = 0
    f(t, y, k[0], *args)
    evals += 1
    h = min(h, t1 - t0)
    while t < t1:
        if steps >= max_steps:
            return y0, h, evals, steps, MAX_STEPS, t
        h_trial = h
        last = t + h >= t1 - 1e-15 * max(1.0, abs(t1))
        if last:
            h = t1 - t
        for s in range(1, 7):
            if LOOPS:
                for q in range(n):
                    acc = y[q]
                    for j in range(s):
                        if A[s, j] != 0.0:
                            acc += (h * A[s, j]) * k[j, q]
                    ytmp[q] = acc
            else:
                ytmp[:] = y
                for j in range(s):
                    if A[s, j] != 0.0:
                        ytmp += (h * A[s, j]) * k[j]
            f(t + C[s] * h, ytmp, k[s], *args)
        evals += 6
        ynew[:] = ytmp  # stage 7 is evaluated at the 5th-order solution (FSAL)
        if LOOPS:
            err2 = 0.0
            for q in range(n):
                e = 0.0
                for j in range(7):
                    e += E[j] * k[j, q]
                sc = atol[q] + rtol * np.maximum(abs(y[q]), abs(ynew[q]))
                err2 += (h * e / sc) ** 2
            err = math.sqrt(err2 / n)
        else:
            err_vec = h * (E @ k)
            scale = atol + rtol * np.maximum(np.abs(y), np.abs(ynew))
            err = math.sqrt(float(np.mean((err_vec / scale) ** 2)))
        if not math.isfinite(err):
            err = math.inf
        if err <= 1.0:
            t = t1 if last else t + h
            y = ynew.copy()
            k[0] = k[6]
            steps += 1
            factor = MAX_FACTOR if err == 0.0 else min(MAX_FACTOR, SAFETY * err ** -0.2)
            if not last:
                h = h * factor
            else:
                return y, max(h * factor, h_trial, h_min), evals, steps, OK, t
        else:
            h = h * max(MIN_FACTOR, SAFETY * err ** -0.2) if math.isfinite(err) else h * MIN_FACTOR
            if h < h_min:
                return y0, h, evals, steps, STEP_FLOOR, t
    return y, h, evals, steps, OK, t
