"""The one simulation loop: sample-and-hold control of the plant over a grid of times.

Plain Python over flat arrays: :func:`_batch` runs as it is under the interpreter
(``AMPLIFIER_COMPILED=0``, numba missing) and is compiled by :mod:`amplifier.compiled`
with the compiled plant and integrator. It is written against a controller law through
three module globals that each copy of this module binds (:func:`amplifier.compiled.loop_for`):

- ``law``: the controller's law module (:mod:`amplifier.controllers.protocol`); the loop
  calls ``law.sample``, ``law.reference`` and ``law.storage`` and names no controller;
- ``PYTHON``: the controller is sampled in Python: at each control sample the loop returns
  :data:`NEED_COMMAND` with the measurement in ``m`` and is called again from the same
  point with the command given;
- ``CONTINUOUS``: the law is a function of time alone (``law.CONTINUOUS``); with
  ``control_rate: null`` it runs inside the right-hand side (:func:`_law_rhs`) and the
  integrator steps freely between output samples (docs/physics.md §9).

numba folds these constants and prunes the branches they shut, so each copy compiles only
the code its law needs. At a control sample the controller sees the measurement of the
scenario's sensor model (:func:`_measure`: noise pre-drawn by numpy's seeded generator,
one row per control sample, delay by whole control periods, no temperature sensor), the
same on the compiled and the interpreted path. The monitor never sees it: the record holds
the true state.
"""

from __future__ import annotations

import math

import numpy as np

from amplifier import integrate, plant, profiles
from amplifier.layout import Layout
from amplifier.controllers import protocol
from amplifier.controllers import signals

law = protocol
"""The controller's law module: each copy of this module binds its own."""
PYTHON = True
"""The controller is sampled in Python (each copy binds it)."""
CONTINUOUS = False
"""The law is a function of time alone (each copy binds it)."""
TRACE = True
"""The loop writes the grid time and the row count into its state at every point, for an
exception's message (only the interpreter raises one); the compiled copies set it False."""

H_MIN, MAX_STEPS = 1e-12, 100000
"""The defaults of :func:`amplifier.integrate.hold_interval`."""

# batch status codes (0 is integrate.OK; 1, 2 are the integrator's)
NONFINITE_COMMAND, UNPHYSICAL, NEED_COMMAND, COMMAND_RANGE = 10, 11, 12, 13
"""Why :func:`_batch` returned before its last grid point: the law's command is not finite;
the state left the physical region; a control sample of a controller sampled in Python
(``PYTHON``): Python sets the command in ``cmd`` and ``st[S_GIVEN]`` and calls again from
the same grid index; a command outside the valve's ``[-1, 1]`` (a law saturates its own
command: the loop never clamps one)."""

# batch state layout (in/out between calls), a table as the plant's (amplifier.layout)
BSTATE = Layout("batch state")
S_U = BSTATE.add("u", "1", "valve command held now")
S_FREF = BSTATE.add("F_ref", "N", "the law's force reference at the last control sample")
S_H = BSTATE.add("h", "s", "next trial step of the integrator")
S_K = BSTATE.add("k", "1", "samples recorded so far")
S_EVALS = BSTATE.add("evals", "1", "right-hand-side evaluations so far")
S_STEPS = BSTATE.add("steps", "1", "integrator steps so far")
S_FAIL_T = BSTATE.add("fail_t", "s", "where the integrator gave up")
S_FRESH = BSTATE.add("fresh", "1", "1: scratch holds the outputs at the current (t, y)")
S_GIVEN = BSTATE.add("given", "1", "1: cmd holds the command at the first grid point, "
                     "set by Python (a controller sampled in Python)")
S_CONTINUOUS = BSTATE.add("continuous", "1", "1: the law runs inside the right-hand side "
                          "(a CONTINUOUS law with control_rate null)")
S_T = BSTATE.add("t", "s", "the grid time of the point in progress (a failure's time)")
S_RING = BSTATE.add("ring", "1", "measurements taken so far (the sensor delay's ring)")
S_NOISE = BSTATE.add("noise", "1", "next row of the pre-drawn sensor noise")
BSTATE.freeze()
N_BSTATE = BSTATE.count

# the sensor model (the scenario's sensors section), a table of numbers
SENSORS = Layout("sensor")
Z_IDEAL = SENSORS.add("ideal", "1", "1: the controller reads the true state")
Z_TEMPERATURE = SENSORS.add("temperature", "1", "1: the chamber temperature is measured")
Z_ROD = SENSORS.add("rod", "1", "1: a rod side (its pressure drawn a noise of its own)")
Z_X = SENSORS.add("x", "m", "standard deviation of the position noise")
Z_V = SENSORS.add("v", "m/s", "standard deviation of the velocity noise")
Z_P = SENSORS.add("p", "Pa", "standard deviation of each pressure's noise")
Z_TEMP = SENSORS.add("T", "K", "standard deviation of the temperature noise")
Z_FH = SENSORS.add("Fh", "N", "standard deviation of the human force noise")
Z_FE = SENSORS.add("Fe", "N", "standard deviation of the environment force noise")
SENSORS.freeze()
N_SENSORS = SENSORS.count
NOISE_COLUMNS = ("x", "v", "p", "T", "Fh", "Fe", "p2")
"""The columns of a row of pre-drawn standard normal noise, in the order they are drawn
(``p2`` only with a rod side)."""


# ----------------------------------------------------------------------- the plant's kernels
# Shared by every copy (they name no law): compiled once.


def _plant_rhs(t, y, dy, args):
    """``dy/dt`` of the plant in the ``f(t, y, dy, args)`` form of the integrator, ``args``
    being ``(w, P, hp, env, scratch)``: the inputs ``w`` held."""
    w, P, hp, env, scratch = args
    plant.evaluate(t, y, w, P, hp, env, dy, scratch)


def _plant_adaptive(t0, t1, y, h, rtol, atol, h_min, max_steps, args, work):
    """:func:`integrate.dopri_interval` of the plant: the fallback of the RK4 step, compiled
    as a function of its own (see :func:`integrate.interval`)."""
    return integrate.dopri_interval(_plant_rhs, t0, t1, y, h, rtol, atol, h_min, max_steps,
                                    args, work)


def _plant_interval(t0, t1, y, h, rtol, atol, w, P, hp, env, scratch, method, work):
    """One hold interval of the plant with the inputs ``w`` (:func:`integrate.interval`;
    ``work[0]`` holds ``f(t0, y)``, ``scratch`` ends with the outputs at ``(t1, y1)``)."""
    return integrate.interval(_plant_rhs, t0, t1, y, h, rtol, atol, H_MIN, MAX_STEPS, method,
                              (w, P, hp, env, scratch), work, _plant_adaptive)


def _plant_step(t0, t1, y, h, rtol, atol, w, P, hp, env, scratch, method, work):
    """:func:`_plant_interval` (``y`` becomes ``y(t1)``, left as it is on failure);
    returns ``(h, evals, steps, status, t)``: scalars only, cheap to hand back to Python."""
    return _plant_interval(t0, t1, y, h, rtol, atol, w, P, hp, env, scratch, method, work)


def _evaluate(t, y, w, P, hp, env, dy, out):
    """:func:`amplifier.plant.evaluate` compiled once for every copy of the loop (the
    loop calls it once per control sample; between them the integrator's last stage
    serves)."""
    plant.evaluate(t, y, w, P, hp, env, dy, out)


def _profile_series(code, t, out):
    """``out[i] = f(t[i])`` of an encoded profile (:func:`amplifier.profiles.evaluate`)."""
    for i in range(t.shape[0]):
        out[i] = profiles.evaluate(code, t[i])[0]


def _true_measurement(t, y, out, m):
    """What ideal sensors read at ``t`` s from the state ``y`` and the outputs ``out``, into
    ``m`` (:data:`amplifier.controllers.signals.MEASUREMENT`; ``p2`` nan on a single
    chamber, ``T2`` nan: not measured). These outputs do not depend on the valve command,
    so any evaluation at ``(t, y)`` serves."""
    m[signals.M_T] = t
    m[signals.M_X] = y[plant.X]
    m[signals.M_V] = y[plant.V]
    m[signals.M_P] = out[plant.O_P]
    m[signals.M_TEMP] = y[plant.TEMP]
    m[signals.M_FH] = out[plant.O_FH]
    m[signals.M_FE] = out[plant.O_FE]
    m[signals.M_P2] = out[plant.O_P2] if y.shape[0] > plant.N_STATES_SINGLE else math.nan
    m[signals.M_TEMP2] = math.nan


def _measure(mt, m, sens, ring, noise, st):
    """The controller's reading ``m`` of the true measurement ``mt`` through the sensor
    model ``sens`` (:data:`SENSORS`), both :data:`amplifier.controllers.signals.MEASUREMENT`
    arrays.

    Ideal sensors read ``mt``. Delay: the measurement taken ``ring.shape[0] - 1`` control
    samples earlier (the first one until there is such a sample), kept in the ring
    ``ring``. Noise: the next row ``st[S_NOISE]`` of ``noise`` (standard normal draws,
    :data:`NOISE_COLUMNS`) times each channel's standard deviation, added to the delayed
    reading; no temperature sensor reads ``nan``. The sample's time is its own."""
    if sens[Z_IDEAL] != 0.0:
        for j in range(m.shape[0]):
            m[j] = mt[j]
        return
    size = ring.shape[0]
    c = int(st[S_RING])
    slot = ring[c % size]
    for j in range(mt.shape[0]):
        slot[j] = mt[j]
    c += 1
    st[S_RING] = c
    src = ring[0] if c < size else ring[c % size]
    r = int(st[S_NOISE])
    st[S_NOISE] = r + 1
    z = noise[r]
    m[signals.M_T] = mt[signals.M_T]
    m[signals.M_X] = src[signals.M_X] + z[0] * sens[Z_X]
    m[signals.M_V] = src[signals.M_V] + z[1] * sens[Z_V]
    m[signals.M_P] = src[signals.M_P] + z[2] * sens[Z_P]
    m[signals.M_TEMP] = (src[signals.M_TEMP] + z[3] * sens[Z_TEMP] if sens[Z_TEMPERATURE] != 0.0
                         else math.nan)
    m[signals.M_FH] = src[signals.M_FH] + z[4] * sens[Z_FH]
    m[signals.M_FE] = src[signals.M_FE] + z[5] * sens[Z_FE]
    m[signals.M_P2] = src[signals.M_P2] + z[6] * sens[Z_P] if sens[Z_ROD] != 0.0 else math.nan
    m[signals.M_TEMP2] = math.nan


def _hold(cmd, w, dual):
    """The law's commands into the plant's inputs ``w``: ``u``, and on ``dual_three_way``
    the rod side's (:func:`amplifier.controllers.protocol.rod_side`); 0 elsewhere, where
    the plant ignores it."""
    w[plant.I_U] = cmd[signals.C_U]
    w[plant.I_U2] = protocol.rod_side(cmd) if dual else 0.0


# ----------------------------------------------------------------------- the law's kernels
# Each copy of this module compiles its own (they call ``law``).


def _law_rhs(t, y, dy, args):
    """:func:`_plant_rhs` with the command of the ``CONTINUOUS`` law at ``t`` s
    (``law.command``), ``args`` being ``(k, cmd, w, P, hp, env, scratch)``."""
    k, cmd, w, P, hp, env, scratch = args
    protocol.preset(cmd)
    law.command(k, t, cmd)
    _hold(cmd, w, P[plant.P_VALVE_CONFIG] == 2.0)
    plant.evaluate(t, y, w, P, hp, env, dy, scratch)


def _law_adaptive(t0, t1, y, h, rtol, atol, h_min, max_steps, args, work):
    """:func:`_plant_adaptive` over :func:`_law_rhs`."""
    return integrate.dopri_interval(_law_rhs, t0, t1, y, h, rtol, atol, h_min, max_steps,
                                    args, work)


def _law_interval(t0, t1, y, h, rtol, atol, k, cmd, w, P, hp, env, scratch, method, work):
    """:func:`_plant_interval` with the ``CONTINUOUS`` law inside the right-hand side
    (:func:`_law_rhs`). A copy of the integrator of its own: a branch on the law in one
    shared right-hand side costs the held case 8 % (measured)."""
    return integrate.interval(_law_rhs, t0, t1, y, h, rtol, atol, H_MIN, MAX_STEPS, method,
                              (k, cmd, w, P, hp, env, scratch), work, _law_adaptive)


def _batch(i0, i1, times, is_out, is_ctl, y, rtol, atol, method, P, hp, env, k, lst, st, cmd,
           w, m, mo, sens, ring, noise, rec_t, rec_states, rec_outputs, rec_u, rec_ref,
           rec_ctrl, work, out, scratch):
    """Grid points ``i0 .. i1-1`` of the simulation loop: the one integrator loop.

    Per grid point: at a control sample, measure (:func:`_measure` of the outputs at ``(t,
    y)`` in ``scratch``, left there by the interval before, or by :meth:`Batch.run` before
    the first sample: ``st[S_FRESH]`` says they are there; ``mo`` holds the true one) and
    sample the law
    (``law.sample`` over its numbers ``k`` and state ``lst``, into ``cmd``; its force
    reference ``law.reference``), or with ``PYTHON`` return ``NEED_COMMAND`` and let Python
    sample the controller (it calls again from the same point with ``cmd`` set and
    ``st[S_GIVEN]``); the commands become the plant's inputs ``w``, a command that is not
    finite or lies outside ``[-1, 1]`` ends the batch (``NONFINITE_COMMAND``,
    ``COMMAND_RANGE``); without a spool lag the spool is the command. Then evaluate
    ``f(t, y)`` into ``work[0]`` and ``out``
    (between control samples the last stage's, first-same-as-last); at an output sample,
    record (the law's storage ``law.storage`` at the true state ``mo``; :meth:`Batch.store`
    records it for a controller sampled in Python); integrate the interval to the next grid
    point and check the state is physical.

    With ``st[S_CONTINUOUS]`` set (a ``CONTINUOUS`` law, ``control_rate: null``) the grid
    holds the output samples only, the law runs inside the right-hand side and the
    integrator steps freely between them; the command is recorded at each sample.

    ``y``, ``st`` (``S_*``), ``lst``, ``cmd``, ``w``, the sensor ``ring`` and ``scratch`` are
    updated in place. Returns ``(status, i)``: 0 and ``i1`` when done, else the code and
    the grid index where the run stopped (``y`` is then the last good state).
    """
    n = times.shape[0]
    h = st[S_H]
    kk = int(st[S_K])
    fresh = st[S_FRESH] != 0.0
    continuous = st[S_CONTINUOUS] != 0.0
    given = st[S_GIVEN] != 0.0  # Python sampled the controller at the first point
    st[S_GIVEN] = 0.0
    dual = P[plant.P_VALVE_CONFIG] == 2.0  # dual_three_way: the rod side's own command
    for i in range(i0, i1):
        t = times[i]
        if TRACE:
            st[S_T] = t
        sample = is_ctl[i] or continuous
        if given:
            given = False
            _hold(cmd, w, dual)
        elif sample:
            _true_measurement(t, y, scratch, mo)
            _measure(mo, m, sens, ring, noise, st)
            if PYTHON:
                st[S_H] = h
                st[S_K] = kk
                st[S_FRESH] = 1.0 if fresh else 0.0
                return NEED_COMMAND, i
            protocol.preset(cmd)
            law.sample(k, lst, m, cmd)
            st[S_FREF] = law.reference(k, lst)
            _hold(cmd, w, dual)
        if sample:
            u = w[plant.I_U]
            st[S_U] = u
            if not (math.isfinite(u) and math.isfinite(w[plant.I_U2])):
                st[S_H] = h
                st[S_K] = kk
                return NONFINITE_COMMAND, i
            if not (-1.0 <= u <= 1.0 and -1.0 <= w[plant.I_U2] <= 1.0):
                st[S_H] = h
                st[S_K] = kk
                return COMMAND_RANGE, i
            if P[plant.P_TAU] <= 0.0:
                y[plant.SPOOL] = min(max(u, -1.0), 1.0)
        if fresh and not is_ctl[i]:  # same command: f(t, y) is the last stage's
            for j in range(y.shape[0]):
                work[0, j] = work[integrate.FSAL, j]
            for j in range(out.shape[0]):
                out[j] = scratch[j]
        else:
            _evaluate(t, y, w, P, hp, env, work[0], out)
            st[S_EVALS] += 1
        if is_out[i]:
            for j in range(y.shape[0]):  # element loops: no overlap check, no temporary
                rec_states[kk, j] = y[j]
            for j in range(out.shape[0]):
                rec_outputs[kk, j] = out[j]
            rec_u[kk] = w[plant.I_U]
            rec_ref[kk] = st[S_FREF]
            if PYTHON:
                rec_ctrl[kk] = 0.0
            else:
                _true_measurement(t, y, out, mo)
                rec_ctrl[kk] = law.storage(k, lst, mo)
            rec_t[kk] = t  # last: a row counts once its time is written
            kk += 1
            if TRACE:
                st[S_K] = kk
        if i + 1 == n:
            break
        if CONTINUOUS:
            if continuous:
                h, n_eval, n_step, status, t_stop = _law_interval(
                    t, times[i + 1], y, h, rtol, atol, k, cmd, w, P, hp, env, scratch, method,
                    work)
            else:
                h, n_eval, n_step, status, t_stop = _plant_step(
                    t, times[i + 1], y, h, rtol, atol, w, P, hp, env, scratch, method, work)
        else:
            h, n_eval, n_step, status, t_stop = _plant_step(
                t, times[i + 1], y, h, rtol, atol, w, P, hp, env, scratch, method, work)
        if status != 0:
            st[S_H] = h
            st[S_K] = kk
            st[S_FAIL_T] = t_stop
            st[S_FRESH] = 0.0
            return status, i
        fresh = True
        st[S_EVALS] += n_eval
        st[S_STEPS] += n_step
        bad = False
        for j in range(y.shape[0]):
            if not math.isfinite(y[j]):
                bad = True
        if y.shape[0] > plant.N_STATES_SINGLE and (  # the rod side (§10)
                y[plant.M2] <= 0.0 or y[plant.TEMP2] <= 0.0
                or P[plant.P_L2] + P[plant.P_STROKE] - y[plant.X] <= 0.0):
            bad = True
        if bad or y[plant.M] <= 0.0 or y[plant.TEMP] <= 0.0 or P[plant.P_L0] + y[plant.X] <= 0.0:
            st[S_H] = h
            st[S_K] = kk
            st[S_FRESH] = 0.0
            return UNPHYSICAL, i + 1
    st[S_H] = h
    st[S_K] = kk
    st[S_FRESH] = 1.0 if fresh else 0.0
    return 0, i1


# ----------------------------------------------------------------------- what a stop means


def unphysical(y, P) -> str:
    """Why state ``y`` is not physical ('' if it is): non-finite, ``m, T <= 0``, ``L0 + x <= 0``
    (and on a double-acting actuator ``m2, T2 <= 0``, ``L2 + stroke - x <= 0``, §10): the
    check :func:`_batch` makes after every hold interval, in words."""
    vals = y.tolist()  # the common case, cheaply: a finite sum has no nan or inf in it
    double = len(vals) > plant.N_STATES_SINGLE
    if (math.isfinite(sum(vals)) and vals[plant.M] > 0.0 and vals[plant.TEMP] > 0.0
            and P[plant.P_L0] + vals[plant.X] > 0.0
            and (not double or (vals[plant.M2] > 0.0 and vals[plant.TEMP2] > 0.0
                                and P[plant.P_L2] + P[plant.P_STROKE] - vals[plant.X] > 0.0))):
        return ""
    if not np.all(np.isfinite(y)):
        return "non-finite state"
    if y[plant.M] <= 0.0:
        return "chamber mass <= 0"
    if y[plant.TEMP] <= 0.0:
        return "temperature <= 0 K"
    if P[plant.P_L0] + y[plant.X] <= 0.0:
        return "chamber volume <= 0 (piston through the dead volume)"
    if double and y[plant.M2] <= 0.0:
        return "rod-side chamber mass <= 0"
    if double and y[plant.TEMP2] <= 0.0:
        return "rod-side temperature <= 0 K"
    if double and P[plant.P_L2] + P[plant.P_STROKE] - y[plant.X] <= 0.0:
        return "rod-side chamber volume <= 0 (piston through the rod-side dead volume)"
    return ""


def state_text(y) -> str:
    """The physical states as ``x=... m, v=... m/s, m=... kg, T=... K`` (and ``m2``, ``T2``)."""
    text = (f"x={y[plant.X]:.6g} m, v={y[plant.V]:.6g} m/s, m={y[plant.M]:.6g} kg, "
            f"T={y[plant.TEMP]:.6g} K")
    if len(y) > plant.N_STATES_SINGLE:
        text += f", m2={y[plant.M2]:.6g} kg, T2={y[plant.TEMP2]:.6g} K"
    return text


SHARED = ("_plant_rhs", "_plant_adaptive", "_plant_interval", "_plant_step", "_evaluate",
          "_profile_series", "_true_measurement", "_measure", "_hold")
"""The kernels every copy shares, compiled once: a law's copy of :func:`_batch` calls the
plant's hold interval (:func:`_plant_step`) and right-hand side (:func:`_evaluate`)
without compiling them again."""
SPECIALISED = ("_law_rhs", "_law_adaptive", "_law_interval", "_batch")
"""The kernels each copy compiles for its own ``law``."""
