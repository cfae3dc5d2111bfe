"""The summary of a run that a sweep keeps, judged from the raw record in compiled code.

A sweep needs only the verdict and a few numbers per variant (a ``results.csv`` row:
:data:`amplifier.sweeps.results.RESULT_COLUMNS`), not the time series. :func:`accumulate`
takes the simulation loop's raw record (the rows of :class:`amplifier.recording.RawRecord`:
states, outputs, valve command, force reference, controller storage) block by block and
keeps what the row is made of, per sample and without temporaries:

- each storage function ``S = 0.5 (Mp + Mv) v^2 + S_controller + W`` J with ``W`` the
  chamber's exergy, adiabatic or isothermal storage (:mod:`amplifier.physics.storage`,
  docs/physics.md §7), its ``c2 = S(0)`` J and the minimum of ``margin = supplied + c2`` J
  (docs/physics.md §6);
- the least ratio of the margin to its running maximum (``margin_retained``,
  :func:`retained`);
- the largest rise of ``S - supplied`` J over any interval (``max_generation``, the running
  minimum of that gap and the best rise above it, docs/physics.md §6);
- the exergy books' closure ``(W_ex - W_ex(0)) - (mech + flow + heat)`` J and the largest
  magnitudes of ``W_ex``, ``mech``, ``flow``, ``heat`` J, for ``exergy_residual``
  (docs/physics.md §8);
- the sums of squares of the force tracking error ``Fa - Fa_ref`` N^2 and of the position
  tracking error ``x - x_ref`` m^2 (compensated), for ``force_rms_error`` and
  ``position_rms_error``;
- the air taken from the supply (first and last ``air_in``, kg).

Every number is the one :class:`amplifier.passivity.Monitor` computes from the columns of
:func:`amplifier.simulation.columns` (same formulas, same order of operations; the storage
functions are the same code, compiled by :mod:`amplifier.compiled`); the tests hold the two
to 1e-9 J and 1e-12 relative. Plain Python over flat arrays: it runs as it is, and
:mod:`amplifier.compiled` compiles it (one of its
:data:`amplifier.compiled.SOURCE_MODULES`).
"""

from __future__ import annotations

import math

import numpy as np

from amplifier import plant
from amplifier.layout import Layout
from amplifier.physics import storage

STORAGE_CODES = {"exergy": 0, "adiabatic": 1, "isothermal": 2}
"""Index of each storage function (:data:`amplifier.passivity.STORAGES`) in the summary."""

ACC = Layout("summary")


def _per_storage(name: str, unit: str, what: str) -> int:
    """Three rows ``<name>_<storage>``, one per storage function in the order of
    :data:`STORAGE_CODES`; the index of the first."""
    first = -1
    for storage in STORAGE_CODES:
        k = ACC.add(f"{name}_{storage}", unit, f"{what}, {storage} storage")
        first = k if first < 0 else first
    return first


A_N = ACC.add("n", "1", "samples taken so far")
A_C2 = _per_storage("c2", "J", "S(0)")
A_MIN = _per_storage("min_margin", "J", "minimum of supplied + c2")
A_SQ_FORCE = ACC.add("sq_force", "N^2", "sum of (Fa - Fa_ref)^2 over the samples")
A_SQ_FORCE_C = ACC.add("sq_force_c", "N^2", "compensation term of that sum (Neumaier)")
A_AIR_FIRST = ACC.add("air_first", "kg", "air_in at the first sample")
A_AIR_LAST = ACC.add("air_last", "kg", "air_in at the last sample")
A_GAP_MIN = _per_storage("gap_min", "J", "running minimum of S - supplied")
A_GEN = _per_storage("max_generation", "J", "largest rise of S - supplied")
A_W0 = ACC.add("w_ex_first", "J", "W_ex at the first sample")
A_CLOSURE = ACC.add("max_closure", "J", "largest |W_ex - W_ex(0) - (mech + flow + heat)|")
A_ABS_W = ACC.add("max_abs_w_ex", "J", "largest |W_ex|")
A_ABS_MECH = ACC.add("max_abs_mech", "J", "largest |mech|")
A_ABS_FLOW = ACC.add("max_abs_flow", "J", "largest |flow|")
A_ABS_HEAT = ACC.add("max_abs_heat", "J", "largest |heat|")
A_SQ_POS = ACC.add("sq_position", "m^2", "sum of (x - x_ref)^2 over the samples")
A_SQ_POS_C = ACC.add("sq_position_c", "m^2", "compensation term of that sum (Neumaier)")
A_MMAX = _per_storage("max_margin", "J", "running maximum of the margin")
A_RET = _per_storage("margin_retained", "1", "least margin / its running maximum")
ACC.freeze()
N_ACC = ACC.count


RETAINED_FLOOR = 1.0e-6
"""J: the smallest running maximum of the margin that ``margin_retained`` divides by (the
monitor's default tolerance): a run that starts empty (``c2 = 0``) scores its margin over
it until the margin has grown."""


def retained(margin: np.ndarray) -> float:
    """``margin_retained``: the least ``margin(t) / max(margin(0..t))`` over the run, 1 where
    the ports never took back what they had supplied, 0 where they took back all of it,
    below 0 a violation (docs/reference.md, ``hpa worst --objective retained``). The
    running maximum is at least :data:`RETAINED_FLOOR`."""
    m = np.asarray(margin, dtype=float)
    if m.size == 0:
        return math.nan
    return float(np.min(m / np.maximum(np.maximum.accumulate(m), RETAINED_FLOOR)))


def new() -> np.ndarray:
    """An empty accumulator (:data:`ACC` rows; minima start at +inf)."""
    acc = np.zeros(N_ACC)
    acc[A_MIN:A_MIN + 3] = math.inf
    acc[A_GAP_MIN:A_GAP_MIN + 3] = math.inf
    acc[A_GEN:A_GEN + 3] = -math.inf
    acc[A_MMAX:A_MMAX + 3] = -math.inf
    acc[A_RET:A_RET + 3] = math.inf
    return acc


def _min(a, b):
    """``np.minimum(a, b)`` of two floats: NaN propagates (as the monitor's minima)."""
    if a != a or b != b:
        return math.nan
    return a if a < b else b


def _max(a, b):
    """``np.maximum(a, b)`` of two floats: NaN propagates (as the monitor's maxima)."""
    if a != a or b != b:
        return math.nan
    return a if a > b else b


def _add_square(acc, k, e):
    """Add ``e * e`` to the compensated sum at ``acc[k]`` (its low part at ``acc[k + 1]``)."""
    sq = e * e
    s = acc[k]
    total = s + sq
    if abs(s) >= abs(sq):  # Neumaier: the low part lost in the sum
        acc[k + 1] += (s - total) + sq
    else:
        acc[k + 1] += (sq - total) + s
    acc[k] = total


def accumulate(acc, states, outputs, ref, xref, ctrl, ML, R, gamma, T0, F0, L0):
    """Take the next block of the raw record into ``acc`` (:func:`new`), in place.

    ``states`` (rows by :data:`amplifier.plant.STATES`), ``outputs`` (rows by
    :data:`amplifier.plant.OUTPUTS`), ``ref`` the force reference N (NaN: none, ``Fa`` is
    its own reference as in :func:`amplifier.simulation.columns`), ``xref`` the human's
    motion target m (NaN: none, ``x`` is its own), ``ctrl`` the controller's storage J; ``ML`` kg the locked mass ``Mp + virtual_mass``, ``R`` J/(kg K), ``gamma``,
    ``T0`` K, ``F0 = patm Ap`` N, ``L0`` m as in :mod:`amplifier.physics.storage`.
    """
    n0 = acc[A_N]
    rows = states.shape[0]
    for i in range(rows):
        x = states[i, plant.X]
        v = states[i, plant.V]
        m = states[i, plant.M]
        T = states[i, plant.TEMP]
        supplied = states[i, plant.SUPPLIED]
        base = 0.5 * ML * v * v + ctrl[i]
        w_ex = 0.0
        for k in range(3):
            if k == 0:
                w = storage.exergy(m, T, x, R=R, gamma=gamma, T0=T0, F0=F0, L0=L0)
                w_ex = w
            elif k == 1:
                w = storage.adiabatic(m, T, x, R=R, gamma=gamma, F0=F0, L0=L0)
            else:
                w = storage.isothermal(m, T, x, R=R, F0=F0, L0=L0)
            S = base + w
            if n0 == 0.0 and i == 0:
                acc[A_C2 + k] = S
            margin = supplied + acc[A_C2 + k]
            acc[A_MIN + k] = _min(acc[A_MIN + k], margin)
            acc[A_MMAX + k] = _max(acc[A_MMAX + k], margin)
            acc[A_RET + k] = _min(acc[A_RET + k],
                                  margin / _max(acc[A_MMAX + k], RETAINED_FLOOR))
            gap = S - supplied
            acc[A_GAP_MIN + k] = _min(acc[A_GAP_MIN + k], gap)
            acc[A_GEN + k] = _max(acc[A_GEN + k], gap - acc[A_GAP_MIN + k])
        mech = states[i, plant.MECH]
        flow = states[i, plant.FLOW]
        heat = states[i, plant.HEAT]
        if n0 == 0.0 and i == 0:
            acc[A_W0] = w_ex
        acc[A_CLOSURE] = _max(acc[A_CLOSURE], abs((w_ex - acc[A_W0]) - (mech + flow + heat)))
        acc[A_ABS_W] = _max(acc[A_ABS_W], abs(w_ex))
        acc[A_ABS_MECH] = _max(acc[A_ABS_MECH], abs(mech))
        acc[A_ABS_FLOW] = _max(acc[A_ABS_FLOW], abs(flow))
        acc[A_ABS_HEAT] = _max(acc[A_ABS_HEAT], abs(heat))
        fa = outputs[i, plant.O_FA]
        r = ref[i]
        _add_square(acc, A_SQ_FORCE, fa - (r if math.isfinite(r) else fa))
        xr = xref[i]
        _add_square(acc, A_SQ_POS, x - (xr if math.isfinite(xr) else x))
        air = states[i, plant.AIR_IN]
        if n0 == 0.0 and i == 0:
            acc[A_AIR_FIRST] = air
        acc[A_AIR_LAST] = air
    acc[A_N] = n0 + rows


def result(acc: np.ndarray, storage_name: str, tolerance: float,
           force_reference: bool, position_reference: bool = False) -> dict:
    """The row's numbers from an accumulator, as the monitor's verdict gives them.

    ``passive``, ``passive_<storage>`` for each storage function; ``c2``, ``min_margin`` and
    ``max_generation`` J of ``storage_name``; ``force_rms_error`` N (None without a force
    reference), ``position_rms_error`` m (None without a position reference),
    ``air_mass_used`` kg and ``exergy_residual`` (relative, docs/physics.md §8). Every number
    NaN, nothing passive, for a run without samples.
    """
    n = int(acc[A_N])
    row: dict = {}
    for name, k in STORAGE_CODES.items():
        mm = float(acc[A_MIN + k]) if n else math.nan
        row[f"passive_{name}"] = bool(mm >= -tolerance)
        row[f"min_margin_{name}"] = mm
    k = STORAGE_CODES[storage_name]
    row["passive"] = row[f"passive_{storage_name}"]
    row["min_margin"] = row[f"min_margin_{storage_name}"]
    row["c2"] = float(acc[A_C2 + k]) if n else math.nan
    row["max_generation"] = float(acc[A_GEN + k]) if n else math.nan
    row["margin_retained"] = float(acc[A_RET + k]) if n else math.nan
    sq = float(acc[A_SQ_FORCE] + acc[A_SQ_FORCE_C])
    row["force_rms_error"] = (math.sqrt(sq / n) if force_reference and n else None)
    sq = float(acc[A_SQ_POS] + acc[A_SQ_POS_C])
    row["position_rms_error"] = (math.sqrt(sq / n) if position_reference and n else None)
    row["air_mass_used"] = float(acc[A_AIR_LAST] - acc[A_AIR_FIRST]) if n else math.nan
    scale = float(acc[A_ABS_W] + acc[A_ABS_MECH] + acc[A_ABS_FLOW] + acc[A_ABS_HEAT])
    row["exergy_residual"] = (float(acc[A_CLOSURE]) / scale if scale > 0 else 0.0) if n \
        else math.nan
    return row
