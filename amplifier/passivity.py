"""The passivity monitor: a run in, block by block (:class:`Monitor`), a verdict out.

Against each storage function ``S`` (docs/physics.md §6-7; docs/reference.md, run folder):

- ``c2 = S(0)``, the bound on what the human and the environment may extract;
- ``margin(t) = supplied(t) + c2``, with ``supplied`` the integral of the supply rate
  ``s = ((rho+1) Fh + Fe) v``; passive when ``min margin >= -tolerance`` (P11);
- violations: the intervals where ``margin < -tolerance``, with their worst margin;
- ``max_generation``: the largest rise of ``S(t) - supplied(t)`` over any interval, the
  energy the amplifier created in its worst episode.

``S`` is the locked-system kinetic energy plus the controller's own storage plus the
chamber's available work (``W_ex``, ``W_adb`` or ``W_iso``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from amplifier.trajectory import Trajectory

STORAGES = {
    "exergy": ("W_ex", "exergy of the chamber air: the maximal work (docs/physics.md §7, Theorem 1)"),
    "adiabatic": ("W_adb", "work of an adiabatic expansion to force equilibrium (docs/physics.md §7)"),
    "isothermal": ("W_iso", "work of an isothermal expansion at the current temperature (docs/physics.md §7)"),
}


@dataclass(repr=False)
class StorageVerdict:
    """The verdict under one storage function (energies in J, times in s)."""

    storage: str
    c2: float
    min_margin: float
    passive: bool
    max_generation: float
    violations: list[dict]
    S: np.ndarray = field(repr=False)
    margin: np.ndarray = field(repr=False)

    def __repr__(self) -> str:
        return (f"StorageVerdict(storage={self.storage!r}, passive={self.passive}, "
                f"c2={self.c2:.6g} J, min_margin={self.min_margin:.6g} J, "
                f"violations={len(self.violations)})")

    def summary(self) -> dict:
        """``{"c2", "min_margin", "passive", "max_generation", "first_violation"}``."""
        return {"c2": self.c2, "min_margin": self.min_margin, "passive": self.passive,
                "max_generation": self.max_generation,
                "first_violation": self.violations[0]["t_start"] if self.violations else None}


@dataclass(repr=False)
class Verdict:
    """Everything the monitor concludes about one run (energies J, masses kg, forces N)."""

    storage: str
    tolerance: float
    main: StorageVerdict
    storages: dict[str, StorageVerdict]
    min_supplied: float
    energy_balance: dict
    tracking: dict
    air: dict
    residual_tolerance: float = 1.0e-6
    """Largest relative exergy residual (``monitor.residual_tolerance``) a trusted verdict
    may have (docs/physics.md §8)."""
    controller_storage: tuple[float, float] = (0.0, math.nan)
    """``(least value J, its time s)`` of ``S_controller``, the controller's own storage
    (nan value: not a finite number at that time): a storage function is ``>= 0``
    (docs/physics.md §6), so a value below ``-tolerance`` voids the verdict."""

    def __repr__(self) -> str:
        trust = "" if self.trusted else ", trusted=False"
        return (f"Verdict(passive={self.passive}, storage={self.storage!r}, "
                f"c2={self.c2:.6g} J, min_margin={self.min_margin:.6g} J, "
                f"violations={len(self.violations)}{trust})")

    def to_dict(self) -> dict:
        """The verdict as ``report.json`` holds it (docs/reference.md, "report.json"),
        JSON-safe: non-finite numbers are None, energies J, times s, forces N, masses kg.

        Returns
        -------
        dict
            ``passive``, ``trusted``, ``trust_reason``, ``storage``, ``tolerance``, ``c2``,
            ``min_supplied``, ``min_margin``, ``violations`` (``t_start``, ``t_end``,
            ``worst``), ``max_generation``, ``storages`` (each storage function's
            ``c2``, ``min_margin``, ``passive``, ``max_generation``, ``first_violation``),
            ``energy_balance``, ``tracking``, ``air``; :func:`json.dumps` takes it as it is
            (``allow_nan=False``).
        """
        from amplifier.jsonable import to_jsonable

        main = self.main
        return to_jsonable({
            "passive": bool(self.passive),
            "trusted": bool(self.trusted),
            "trust_reason": self.trust_reason,
            "storage": self.storage,
            "tolerance": self.tolerance,
            "c2": main.c2,
            "min_supplied": self.min_supplied,
            "min_margin": main.min_margin,
            "violations": [{"t_start": v["t_start"], "t_end": v["t_end"], "worst": v["worst"]}
                           for v in main.violations],
            "max_generation": main.max_generation,
            "storages": {name: sv.summary() for name, sv in self.storages.items()},
            "energy_balance": self.energy_balance,
            "tracking": self.tracking,
            "air": self.air,
        })

    def thinned(self, step: int, n: int) -> Verdict:
        """A copy whose ``S`` and ``margin`` arrays keep every ``step``-th of the ``n``
        samples and the last one (:func:`amplifier.recording.every`), for figures drawn
        from a thinned run (:func:`amplifier.recording.thinned`); the numbers (violation
        intervals, minima) are kept."""
        if step == 1:
            return self
        from amplifier import recording

        storages = {k: dataclasses.replace(sv, S=recording.every(sv.S, step, n),
                                           margin=recording.every(sv.margin, step, n))
                    for k, sv in self.storages.items()}
        return dataclasses.replace(self, storages=storages, main=storages[self.storage])

    @property
    def trust_reason(self) -> str | None:
        """Why the verdict cannot be trusted, or None when it can.

        The verdict is only as good as the exergy books it rests on: when their relative
        residual (docs/physics.md §8) is above :attr:`residual_tolerance`, the integration
        was not accurate enough to tell a small violation from round-off.
        """
        bad = storage_problem(self.controller_storage, self.tolerance)
        if bad is not None:
            return bad
        r = (self.energy_balance or {}).get("exergy_residual")
        if r is None or not np.isfinite(r):
            return "the exergy residual is not a finite number: the books did not close"
        if r > self.residual_tolerance:
            return (f"the exergy residual {r:.2e} is above monitor.residual_tolerance "
                    f"{self.residual_tolerance:.2e}: the integration is not accurate enough "
                    f"for the verdict (lower simulation.rtol, or use method dopri5)")
        return None

    @property
    def energy_resolution(self) -> float:
        """J below which an energy of this run is shown as 0 (:func:`energy_resolution`)."""
        value = (self.energy_balance or {}).get("energy_resolution")
        return math.nan if value is None else float(value)

    @property
    def trusted(self) -> bool:
        """True when the exergy residual is within :attr:`residual_tolerance`."""
        return self.trust_reason is None

    @property
    def passive(self) -> bool:
        """The verdict under the monitor's storage function."""
        return self.main.passive

    @property
    def c2(self) -> float:
        """``S(0)`` J under the monitor's storage function: the bound on what can be extracted."""
        return self.main.c2

    @property
    def min_margin(self) -> float:
        """The minimum over t of ``supplied(t) + c2``, J, under the monitor's storage function."""
        return self.main.min_margin

    @property
    def violations(self) -> list[dict]:
        """Intervals where ``margin < -tolerance``: ``[{"t_start", "t_end", "worst"}]`` (s, s, J)."""
        return self.main.violations

    @property
    def max_generation(self) -> float:
        """The largest rise of ``S - supplied`` over any interval, J (monitor's storage)."""
        return self.main.max_generation


def energy_resolution(tolerance: float, closure_error: float) -> float:
    """The energy resolution J of a run's numbers: the larger of ``monitor.tolerance`` (the
    margin the verdict counts as 0, docs/physics.md §6) and the exergy books' closure error
    ``max |W_ex - W_ex(0) - (mech + flow + heat)|`` (how well the integrated energies are
    known, docs/physics.md §8). NaN when the books did not close (a non-finite error)."""
    return max(float(tolerance), float(closure_error)) if math.isfinite(closure_error) \
        else math.nan


def resolved(value: float | None, resolution: float | None) -> float | None:
    """``value`` J for display: 0 when its magnitude is below ``resolution`` J (round-off
    of the books, not a number to read); unchanged otherwise, and None or NaN as given."""
    if value is None or resolution is None or not math.isfinite(resolution):
        return value
    return 0.0 if abs(value) < resolution else value


# ---------------------------------------------------------------- the streaming monitor

COLUMNS_NEEDED = ("t", "supplied", "S_kinetic", "S_controller", "W_ex", "W_adb", "W_iso",
                  "mech", "flow", "heat", "friction", "air_in")
"""Columns :meth:`Monitor.feed` reads from every block (plus ``Fa``, ``Fa_ref`` with a
force reference and ``x``, ``x_ref`` with a position reference)."""


class _Violations:
    """Violation intervals (``margin < -tolerance``) of one storage, found block by block.

    ``t`` s, ``margin`` J; an interval open at the end of one block continues in the next.
    """

    def __init__(self, tolerance: float):
        self.tolerance = tolerance
        self.found: list[dict] = []
        self.open: dict | None = None

    def add(self, t: np.ndarray, margin: np.ndarray) -> None:
        """Take the next block of samples."""
        bad = margin < -self.tolerance
        if np.any(bad):
            edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(np.int8), [0]])))
            for start, stop in zip(edges[::2], edges[1::2]):
                worst = float(np.min(margin[start:stop]))
                if start == 0 and self.open is not None:
                    self.open["worst"] = min(self.open["worst"], worst)
                else:
                    self._close()
                    self.open = {"t_start": float(t[start]), "t_end": math.nan, "worst": worst}
                if stop < len(bad):
                    self.open["t_end"] = float(t[stop - 1])
                    self._close()
                else:
                    self.open["t_end"] = float(t[-1])
        elif len(bad):
            self._close()

    def _close(self) -> None:
        if self.open is not None:
            self.found.append(self.open)
            self.open = None

    def result(self) -> list[dict]:
        """``[{"t_start", "t_end", "worst"}]`` (s, s, J), in time order."""
        self._close()
        return self.found


class _Generation:
    """``max over t1 <= t2 of gap(t2) - gap(t1)`` (J), block by block (NaN propagates)."""

    def __init__(self):
        self.run_min = math.inf
        self.best = -math.inf

    def add(self, gap: np.ndarray) -> None:
        """Take the next block of ``gap = S - supplied`` J."""
        if len(gap):
            cm = np.minimum(np.minimum.accumulate(gap), self.run_min)
            self.best = float(np.maximum(self.best, np.max(gap - cm)))
            self.run_min = float(cm[-1])


def violation_intervals(t: np.ndarray, margin: np.ndarray, tolerance: float) -> list[dict]:
    """Intervals where ``margin < -tolerance``: ``[{"t_start", "t_end", "worst"}]`` (s, s, J)."""
    v = _Violations(tolerance)
    v.add(np.asarray(t), np.asarray(margin))
    return v.result()


def max_generation(S: np.ndarray, supplied: np.ndarray) -> float:
    """Largest rise of ``S - supplied`` over any interval ``[t1, t2]``, ``t1 <= t2`` (J)."""
    g = _Generation()
    g.add(np.asarray(S) - np.asarray(supplied))
    return g.best if len(S) else math.nan


class _MemorySeries:
    """Where :class:`Monitor` keeps each storage's ``S`` and ``margin`` (J) by default: in
    memory (the same ``write``/``view`` as :class:`amplifier.recording.ColumnStore`)."""

    def __init__(self):
        self.parts: dict[str, list[np.ndarray]] = {}

    def write(self, name: str, start: int, values: np.ndarray) -> None:
        self.parts.setdefault(name, []).append(values)

    def view(self, name: str, n: int) -> np.ndarray:
        parts = self.parts.get(name, [])
        if len(parts) == 1:
            return parts[0]
        return np.concatenate(parts) if parts else np.empty(0)


def _nanmin(a: float, b) -> float:
    return float(np.minimum(a, b))  # NaN propagates, as in np.min over the whole run


def _nanmax(a: float, b) -> float:
    return float(np.maximum(a, b))


class Monitor:
    """The passivity monitor, fed a run block by block (docs/physics.md §6-8).

    ``feed(block)`` takes the next consecutive samples (a mapping of column name to
    equal-length arrays, the names of :data:`COLUMNS_NEEDED`); ``verdict()`` concludes. An
    in-memory run is one block; a spilled one (:mod:`amplifier.recording`) is fed chunk by
    chunk with its ``S`` and ``margin`` written to ``series``.

    Every number is independent of how the run is split into blocks, exactly (minima,
    maxima, ``c2``, the running minimum of ``max_generation``, the violation intervals, the
    exergy closure and residual, the last values), except the root-mean-square tracking
    errors, whose sums of squares are added block by block (equal to round-off; exact for
    one block).

    Parameters
    ----------
    storage : str
        The storage function judged by (a key of :data:`STORAGES`; all are computed).
    tolerance : float
        J: a margin below ``-tolerance`` is a violation.
    residual_tolerance : float
        Relative exergy residual above which the verdict is not trusted.
    force_reference, position_reference : bool
        Whether ``Fa_ref`` / ``x_ref`` are real targets (their tracking errors are reported).
    series : object, optional
        Where each storage's ``S`` and ``margin`` go, as columns ``S:<storage>`` and
        ``margin:<storage>``: anything with ``write(name, start, values)`` and
        ``view(name, n)`` (an :class:`amplifier.recording.ColumnStore`); in memory if None.
    """

    def __init__(self, storage: str = "exergy", tolerance: float = 1e-6,
                 residual_tolerance: float = 1e-6, *, force_reference: bool = False,
                 position_reference: bool = False, series=None):
        if storage not in STORAGES:
            raise ValueError(f"storage: unknown storage function {storage!r}; expected one of "
                             + ", ".join(repr(k) for k in STORAGES))
        self.storage, self.tolerance = storage, tolerance
        self.residual_tolerance = residual_tolerance
        self.force_reference, self.position_reference = force_reference, position_reference
        self.series = _MemorySeries() if series is None else series
        self.n = 0
        self._c2: dict[str, float] = {}
        self._min_margin = dict.fromkeys(STORAGES, math.inf)
        self._generation = {k: _Generation() for k in STORAGES}
        self._violations = {k: _Violations(tolerance) for k in STORAGES}
        self._min_supplied = math.inf
        self._first: dict[str, float] = {}
        self._last: dict[str, float] = {}
        self._max_abs = dict.fromkeys(("W_ex", "mech", "flow", "heat"), 0.0)
        self._max_closure = 0.0
        self._sq_force = self._sq_pos = 0.0
        self._controller = (0.0, math.nan)

    def feed(self, block: Mapping[str, np.ndarray]) -> None:
        """Take the next consecutive samples of the run (``block[name]``: 1-D arrays of one
        length, SI units as in :data:`amplifier.trajectory.COLUMNS`)."""
        col = lambda name: np.asarray(block[name], dtype=float)  # noqa: E731
        t, supplied = col("t"), col("supplied")
        rows = len(t)
        if rows == 0:
            return
        a = self.n
        own = col("S_controller")
        self._controller = least(self._controller, t, own)
        base = col("S_kinetic") + own
        self._min_supplied = _nanmin(self._min_supplied, np.min(supplied))
        for k, (column, _) in STORAGES.items():
            S = base + col(column)
            if a == 0:
                self._c2[k] = float(S[0])
            margin = supplied + self._c2[k]
            self.series.write(f"S:{k}", a, S)
            self.series.write(f"margin:{k}", a, margin)
            self._min_margin[k] = _nanmin(self._min_margin[k], np.min(margin))
            self._generation[k].add(S - supplied)
            self._violations[k].add(t, margin)
        w, mech, flow, heat = col("W_ex"), col("mech"), col("flow"), col("heat")
        if a == 0:
            self._first = {"W_ex": float(w[0]), "air_in": float(col("air_in")[0])}
        closure = (w - self._first["W_ex"]) - (mech + flow + heat)
        self._max_closure = _nanmax(self._max_closure, np.max(np.abs(closure)))
        for key, arr in (("W_ex", w), ("mech", mech), ("flow", flow), ("heat", heat)):
            self._max_abs[key] = _nanmax(self._max_abs[key], np.max(np.abs(arr)))
        if self.force_reference:
            self._sq_force += float(np.sum((col("Fa") - col("Fa_ref")) ** 2))
        if self.position_reference:
            self._sq_pos += float(np.sum((col("x") - col("x_ref")) ** 2))
        self._last = {name: float(col(name)[-1])
                      for name in ("W_ex", "mech", "flow", "heat", "friction", "air_in")}
        self.n += rows

    def verdict(self) -> Verdict:
        """The verdict on the samples fed so far: every number NaN (``null`` in
        ``report.json``) and not passive when there were none."""
        n, tol = self.n, self.tolerance
        if n == 0:
            return empty_verdict(self.storage, tol, self.residual_tolerance)
        verdicts = {}
        for k in STORAGES:
            verdicts[k] = StorageVerdict(
                storage=k, c2=self._c2[k], min_margin=self._min_margin[k],
                passive=bool(self._min_margin[k] >= -tol),
                max_generation=self._generation[k].best,
                violations=self._violations[k].result(),
                S=self.series.view(f"S:{k}", n), margin=self.series.view(f"margin:{k}", n))
        last, m = self._last, self._max_abs
        scale = m["W_ex"] + m["mech"] + m["flow"] + m["heat"]
        energy_balance = {
            "exergy_residual": self._max_closure / scale if scale > 0 else 0.0,
            "exergy_closure_error": self._max_closure,
            "energy_resolution": energy_resolution(tol, self._max_closure),
            "heat_destroyed": -last["heat"],
            "flow_exergy_in": last["flow"],
            "mechanical_work_out": -last["mech"],
            "friction_dissipated": last["friction"],
            "exergy_change": last["W_ex"] - self._first["W_ex"],
        }
        tracking = {
            "force_rms_error": math.sqrt(self._sq_force / n) if self.force_reference else None,
            "position_rms_error": math.sqrt(self._sq_pos / n) if self.position_reference else None,
        }
        return Verdict(storage=self.storage, tolerance=tol, main=verdicts[self.storage],
                       storages=verdicts, min_supplied=self._min_supplied,
                       energy_balance=energy_balance, tracking=tracking,
                       air={"mass_used": last["air_in"] - self._first["air_in"]},
                       residual_tolerance=self.residual_tolerance,
                       controller_storage=self._controller)


def storage_problem(least: tuple[float, float], tolerance: float) -> str | None:
    """Why a controller's own storage voids a verdict, or None: its least value J and the
    time s of it (:func:`least`) below ``-tolerance`` J, or not a finite number. A storage
    function is ``>= 0`` (docs/physics.md §6), so a margin it enters proves nothing."""
    low, when = least
    if math.isfinite(low) and low >= -tolerance:
        return None
    what = f"went negative ({low:.6g} J)" if math.isfinite(low) else "is not a finite number"
    return (f"the controller's own storage S_controller {what} at t = {when:.6g} s: a "
            f"storage function is >= 0 (docs/physics.md §6), so the margin it enters "
            f"proves nothing")


def least(held: tuple[float, float], t: np.ndarray, values: np.ndarray) -> tuple[float, float]:
    """``(value, time)`` of the least of ``held`` and ``values`` at times ``t``; the first
    non-finite value wins over any number (it cannot be judged)."""
    if not math.isfinite(held[0]):
        return held
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.argmax(bad))
        return math.nan, float(t[i])
    i = int(np.argmin(values))
    return (float(values[i]), float(t[i])) if values[i] < held[0] else held


def empty_verdict(storage: str = "exergy", tolerance: float = 1e-6,
                  residual_tolerance: float = 1e-6) -> Verdict:
    """The verdict on a run that stopped before its first sample: every number NaN
    (``null`` in ``report.json``), not passive."""
    nan = math.nan
    storages = {k: StorageVerdict(storage=k, c2=nan, min_margin=nan, passive=False,
                                  max_generation=nan, violations=[],
                                  S=np.empty(0), margin=np.empty(0))
                for k in STORAGES}
    balance = dict.fromkeys(("exergy_residual", "exergy_closure_error", "energy_resolution",
                             "heat_destroyed",
                             "flow_exergy_in", "mechanical_work_out", "friction_dissipated",
                             "exergy_change"), nan)
    return Verdict(storage=storage, tolerance=tolerance, main=storages[storage],
                   storages=storages, min_supplied=nan, energy_balance=balance,
                   tracking={"force_rms_error": None, "position_rms_error": None},
                   air={"mass_used": nan}, residual_tolerance=residual_tolerance)


def monitor_for(traj: Trajectory, storage: str = "exergy", tolerance: float = 1e-6,
                residual_tolerance: float = 1e-6, series=None) -> Monitor:
    """A :class:`Monitor` set up for ``traj`` (its references), not fed yet."""
    return Monitor(storage, tolerance, residual_tolerance,
                   force_reference=traj.has_force_reference,
                   position_reference=traj.has_position_reference, series=series)


def judge(traj: Trajectory, storage: str = "exergy", tolerance: float = 1e-6,
          residual_tolerance: float = 1e-6) -> Verdict:
    """Judge a trajectory under ``storage`` (and report the others alongside).

    ``tolerance`` J is the margin below ``-tolerance`` that counts as a violation;
    ``residual_tolerance`` (relative) the exergy residual above which the verdict is
    reported as not trusted (:attr:`Verdict.trusted`). An in-memory trajectory is fed to
    the :class:`Monitor` as one block; a spilled one (:mod:`amplifier.recording`) block
    by block from its store, into which each storage's ``S`` and ``margin`` are written
    too, so memory stays bounded.
    """
    from amplifier import recording  # recording stores samples; it does not judge

    cols = traj.columns
    store = recording.stored(cols)
    monitor = monitor_for(traj, storage, tolerance, residual_tolerance, series=store)
    names = list(COLUMNS_NEEDED)
    if traj.has_force_reference:
        names += ["Fa", "Fa_ref"]
    if traj.has_position_reference:
        names += ["x", "x_ref"]
    n = traj.n
    if store is None:
        monitor.feed({name: cols[name] for name in names})
    else:
        for a, b in recording.blocks(n):
            monitor.feed({name: recording.read_block(cols[name], a, b) for name in names})
    return monitor.verdict()
