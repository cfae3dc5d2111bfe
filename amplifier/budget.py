"""The energy budget of a run: where the margin's change went, port by port (docs/physics.md §8a).

Over an interval ``[t_a, t_b]`` (a violation from the last sample before it to its worst
point, or the whole run) the budget gives, in J:

- the margin's change ``margin`` and the three terms of the supply rate that make it up
  (docs/physics.md §6), ``margin = human_scaled + human + environment``: the human's real
  work ``human`` = integral of ``Fh v``, its scaled share ``human_scaled = rho human``,
  and the environment's work ``environment`` = integral of ``Fe v``;
- the machine's books (§5, §8): ``kinetic`` the change of ``Mp v^2/2``, ``exergy`` the
  change of ``W_ex``, its ports ``mech``, ``flow``, ``heat`` (both chambers summed;
  ``mech2``, ``flow2``, ``heat2`` the rod side's share where double-acting),
  ``friction`` (dissipated, >= 0) and ``end_stop`` (integral of ``Fstop v``), which obey
  ``human + environment + end_stop + flow + heat = kinetic + exergy + friction + residual``;
- the monitor's storage (§6): ``kinetic_virtual`` the change of the virtual mass's
  ``Mv v^2/2``, ``chamber`` the change of the chamber term of the monitor's storage
  (``W_ex``, ``W_adb`` or ``W_iso``), ``controller`` the change of the controller's own
  storage, and ``generation = kinetic + kinetic_virtual + chamber + controller - margin``,
  the energy the amplifier created over the interval.

Sign convention: ``human``, ``human_scaled``, ``environment``, ``end_stop`` are work done
*on* the machine (negative: the port took energy out); ``mech``, ``flow``, ``heat`` are
into the chamber air, as the ``timeseries.csv`` columns of the same names; ``friction`` is
what friction dissipated; the rest are changes (negative: the store gave energy up).

Every term is a difference of the plant's quadratures and states (``supplied``,
``human_work``, ``stop_work``, ``mech``, ``flow``, ``heat``, ``friction``, ``v``, the
storages) between the interval's two samples, integrated with the same steps as the
physics (docs/physics.md §8), so the parts add up to the integrator's accuracy:
``margin = human_scaled + human + environment`` to round-off (``environment`` is
``supplied``'s change less the human's ``(rho + 1)`` share), and ``residual`` is the
closure of the machine's books over the interval, the mechanical (§5: ``human +
environment + end_stop = kinetic + mech + friction``) and the exergy one (§8: ``exergy =
mech + flow + heat``) together.

:class:`Scan` walks a run block by block (bounded memory on long runs, the same blocks
as :class:`amplifier.passivity.Monitor`) and keeps the samples the budgets need: the
first and last, and for each violation the sample before it and its worst point.
:func:`of_trajectory` scans a simulated run; :func:`cause` turns a budget into the
sentence ``report.md`` opens each violation with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

TERMS = ("margin", "human_scaled", "human", "environment", "end_stop", "kinetic", "exergy",
         "mech", "flow", "heat", "friction", "kinetic_virtual", "chamber", "controller",
         "generation", "residual")
"""The keys of a budget, in the order ``report.json`` writes them (J)."""

ROD_TERMS = ("mech2", "flow2", "heat2")
"""The rod side's share of ``mech``, ``flow``, ``heat`` (J), on a double-acting run only."""

DRAINS = ("human_scaled", "human", "environment")
"""The terms of the supply rate: the only ways the margin falls (docs/physics.md §6)."""

SOURCES = ("human_scaled", "human", "environment", "kinetic", "exergy", "flow", "end_stop")
"""What may pay for a drain: a supply-rate term that raises the margin, or the machine's
kinetic energy or exergy given up, the valve's flow exergy let in, the end stops' return."""

STORAGE_COLUMNS = {"exergy": "W_ex", "adiabatic": "W_adb", "isothermal": "W_iso"}
"""The column of each storage function's chamber term (:data:`amplifier.passivity.STORAGES`)."""

SNAPSHOT_COLUMNS = ("t", "supplied", "v", "S_kinetic", "S_controller", "W_ex", "W_adb",
                    "W_iso", "mech", "flow", "heat", "friction", "human_work", "stop_work")
"""The columns a budget reads at the ends of its interval (and ``mech2``, ``flow2``,
``heat2`` where the run has them)."""

SCAN_COLUMNS = ("t", "supplied")
"""The columns :meth:`Scan.feed` reads from every sample (the margin, for the violations)."""


def between(a: Mapping, b: Mapping, rho: float, load_mass: float, storage: str = "exergy"
            ) -> dict:
    """The budget from sample ``a`` to sample ``b`` (J; module docstring).

    Parameters
    ----------
    a, b : mapping
        The columns of :data:`SNAPSHOT_COLUMNS` at the two samples, and ``margin`` J;
        ``b``'s values may be arrays (a budget per sample).
    rho : float
        The supply rate's gain (docs/physics.md §6).
    load_mass : float
        ``Mp`` kg, the moving mass whose kinetic energy the plant integrates (§5).
    storage : str
        The monitor's storage function (a key of :data:`STORAGE_COLUMNS`).

    Returns
    -------
    dict
        The :data:`TERMS` (and :data:`ROD_TERMS` where ``a`` has them), J.
    """
    def d(name):
        return b[name] - a[name]

    margin = d("margin")
    human = d("human_work")
    human_scaled = rho * human
    environment = margin - human_scaled - human  # supplied = (rho + 1) human + environment, §6
    end_stop = d("stop_work")
    kinetic = 0.5 * load_mass * (b["v"] * b["v"] - a["v"] * a["v"])
    mech, flow, heat, friction = d("mech"), d("flow"), d("heat"), d("friction")
    exergy = d("W_ex")
    chamber = d(STORAGE_COLUMNS[storage])
    controller = d("S_controller")
    out = {
        "margin": margin, "human_scaled": human_scaled, "human": human,
        "environment": environment, "end_stop": end_stop, "kinetic": kinetic,
        "exergy": exergy, "mech": mech, "flow": flow, "heat": heat, "friction": friction,
        "kinetic_virtual": d("S_kinetic") - kinetic, "chamber": chamber,
        "controller": controller,
        "generation": d("S_kinetic") + chamber + controller - margin,
        "residual": (human + environment + end_stop + flow + heat) - (kinetic + exergy + friction),
    }
    if all(k in a for k in ROD_TERMS):
        out.update({k: d(k) for k in ROD_TERMS})
    return out


# ---------------------------------------------------------------- the cause in words


def _scale(budget: Mapping) -> float:
    """The size J of a budget: below a millionth of it a term counts as zero."""
    return max((abs(float(budget[k])) for k in TERMS if k in budget
                and math.isfinite(float(budget[k]))), default=0.0)


def dominant(budget: Mapping) -> dict:
    """The budget's dominant drain and source.

    Returns
    -------
    dict
        ``drain``: the most negative of :data:`DRAINS` (None when none is negative: the
        margin did not fall through any port), ``drain_J`` the J it took (> 0);
        ``source``: the largest positive contribution of :data:`SOURCES` (a supply-rate
        term, or ``-kinetic``, ``-exergy``, ``flow``, ``end_stop``), ``source_J`` (> 0).
    """
    floor = 1e-6 * _scale(budget)
    drains = {k: -float(budget[k]) for k in DRAINS}
    released = {"kinetic": -1.0, "exergy": -1.0}
    sources = {k: released.get(k, 1.0) * float(budget[k]) for k in SOURCES}
    out: dict = {"drain": None, "drain_J": None, "source": None, "source_J": None}
    for kind, values in (("drain", drains), ("source", sources)):
        key = max(values, key=lambda k: values[k] if math.isfinite(values[k]) else -math.inf)
        if math.isfinite(values[key]) and values[key] > floor:
            out[kind], out[f"{kind}_J"] = key, values[key]
    return out


def _j(value: float) -> str:
    return f"{abs(value):.3g} J"


_GAVE = {
    "human_scaled": "the human's scaled port supplied {J}",
    "human": "the human did {J} of work",
    "environment": "the environment returned {J}",
    "end_stop": "the end stops returned {J}",
    "kinetic": "the load gained {J} of kinetic energy",
    "exergy": "the chamber's exergy rose by {J}",
    "flow": "the valve let in {J} of flow exergy",
    "heat": "heat transfer added {J} of exergy",
    "friction": "friction returned {J}",
}
"""Phrases for a term of positive value (J into the machine, or a store that rose)."""

_TOOK = {
    "human_scaled": "the human's scaled port drained {J}",
    "human": "the human absorbed {J}",
    "environment": "the environment absorbed {J}",
    "end_stop": "the end stops absorbed {J}",
    "kinetic": "the load's kinetic energy gave {J}",
    "exergy": "the chamber's exergy gave {J}",
    "flow": "the valve vented {J} of flow exergy",
    "heat": "heat transfer destroyed {J} of exergy",
    "friction": "friction dissipated {J}",
}
"""Phrases for a term of negative value (J out of the machine, or a store that fell)."""


def phrase(key: str, value: float, rho: float = 0.0, budget: Mapping | None = None) -> str:
    """A budget term in words, e.g. ``"the valve vented 23 J of flow exergy"``.

    With ``budget`` given, the human port's phrase also names the other share of it (the
    real work for ``human_scaled``, the scaled share for ``human`` when ``rho > 0``) and
    the valve's the chamber's exergy change where it rose.
    """
    value = float(value)
    if key == "friction":  # dissipated energy: the column's sign is the other way round
        value = -value
    text = (_GAVE if value > 0 else _TOOK)[key].format(J=_j(value))
    if budget is None:
        return text
    if key == "human_scaled":
        real = float(budget["human"])
        verb = "did" if real > 0 else "absorbed"
        text += f" (the human {verb} {_j(real)} of real work, counted rho = {rho:g} times)"
    elif key == "human" and rho > 0.0:
        text += f" (and its scaled share {_j(float(budget['human_scaled']))}, rho = {rho:g})"
    elif key == "flow" and value > 0 and float(budget["exergy"]) > 0:
        text += f" (the chamber's exergy rose by {_j(float(budget['exergy']))})"
    return text


NARRATED = ("human_scaled", "human", "environment", "kinetic", "exergy", "flow", "heat",
            "friction", "end_stop")
"""The terms a sentence may name (the storage-side terms are in the tables only)."""

SIGNIFICANT = 0.1
"""A term is named beside the dominant drain and source when it is at least this fraction
of the larger of the two."""


def cause(budget: Mapping, rho: float, t_from: float | None = None,
          t_worst: float | None = None) -> str:
    """One sentence naming the dominant drain and source of ``budget`` (:func:`dominant`).

    It opens with the margin's change (over a violation's ``t_from`` to ``t_worst`` s,
    :class:`ViolationBudget`, where given),
    names (for a fall; for a rise the source comes first, and the drains only when at
    least :data:`SIGNIFICANT` of it) the dominant drain, any other drain of :data:`DRAINS` of at least
    :data:`SIGNIFICANT` of it, then the dominant source, with their J, and the largest
    other term of :data:`NARRATED` when it is at least :data:`SIGNIFICANT` of the larger
    of the dominant two.

    Returns
    -------
    str
        E.g. ``"From t = 1.2 s, just before the violation, to its worst point at t = 1.35 s
        the margin fell by 112 J:
        the human's scaled port drained 137 J (the human absorbed 10.7 J of real work,
        counted rho = 12.8 times), the environment returned 19 J, and the valve vented
        23 J of flow exergy."``
    """
    dom = dominant(budget)
    value = {k: float(budget[k]) for k in NARRATED}
    margin = float(budget["margin"])
    change = (f"the margin fell by {_j(margin)}" if margin < 0 else
              f"the margin rose by {_j(margin)}")
    if t_from is not None and t_worst is not None:
        head = (f"From t = {t_from:.4g} s, just before the violation, to its worst point at "
                f"t = {t_worst:.4g} s {change}")
    else:
        head = change[0].upper() + change[1:]
    floor = SIGNIFICANT * max(dom["drain_J"] or 0.0, dom["source_J"] or 0.0)
    named: list[str] = []
    drains: list[str] = []
    if dom["drain"] is None:
        drains = ["no port drained it"]
    else:
        named.append(dom["drain"])
        drains = [phrase(dom["drain"], value[dom["drain"]], rho, budget)]
        for key in DRAINS:  # the other drains of the margin, the human port named once
            if key not in named and not {key, dom["drain"]} <= {"human", "human_scaled"} \
                    and -value[key] >= SIGNIFICANT * dom["drain_J"]:
                named.append(key)
                drains.append(phrase(key, value[key], rho, budget))
    sources: list[str] = []
    if dom["source"] is not None and dom["source"] not in named:
        named.append(dom["source"])
        sources.append(phrase(dom["source"], value[dom["source"]], rho, budget))
    # a fall is told by what drained it, a rise by what supplied it
    if margin < 0:
        clauses = drains + sources
    else:
        clauses = sources + ([] if dom["drain"] is None or (dom["drain_J"] < floor)
                             else drains)
    if {"human", "human_scaled"} & set(named):
        named += ["human", "human_scaled"]
    if "flow" in named and value["flow"] > 0 < value["exergy"]:
        named.append("exergy")  # in the valve's phrase
    rest = [k for k in NARRATED if k not in named and math.isfinite(value[k])
            and abs(value[k]) >= floor > 0.0]
    if rest:
        key = max(rest, key=lambda k: abs(value[k]))
        clauses.append(phrase(key, value[key], rho, budget))
    if not clauses:
        clauses = ["no port moved a measurable energy"]
    body = (", ".join(clauses[:-1]) + ", and " + clauses[-1]) if len(clauses) > 1 else clauses[0]
    return f"{head}: {body}."


# ---------------------------------------------------------------- scanning a run


@dataclass
class ViolationBudget:
    """The budget of one violation, from its start to its worst point (energies J, times s).

    Attributes
    ----------
    t_start : float
        The violation's first sample (the monitor's ``t_start``).
    t_from : float
        Where the budget starts: the last sample before ``t_start`` (the margin still
        ``>= -tolerance``), or ``t_start`` for a run violating from its first sample.
    t_worst : float
        The violation's worst point, where the budget ends.
    worst : float
        The margin there.
    budget : dict
        :func:`between` the two samples.
    cause : str
        :func:`cause` of the budget.
    """

    t_start: float
    t_from: float
    t_worst: float
    worst: float
    budget: dict
    cause: str

    def to_dict(self) -> dict:
        """``{"t_from", "t_worst", "budget", "cause"}`` as ``report.json``'s violation keys."""
        return {"t_from": self.t_from, "t_worst": self.t_worst, "budget": self.budget,
                "cause": self.cause}


@dataclass
class RunBudget:
    """The budgets of a run: each violation's and the whole run's.

    Attributes
    ----------
    storage : str
        The monitor's storage function the margins and ``chamber`` are of.
    rho : float
        The supply rate's gain.
    violations : list of ViolationBudget
        In time order, one per violation interval of the monitor (all, or only the worst
        one: :class:`Scan`'s ``keep``).
    whole : dict or None
        The budget from the first sample to the last (None without samples).
    series : dict of str to ndarray or None
        The whole-run budget's terms from ``t = 0`` to each plotted sample (``"t"`` s and
        the :data:`TERMS`, J), for the margin figure; None when not asked for.
    """

    storage: str
    rho: float
    violations: list[ViolationBudget] = field(default_factory=list)
    whole: dict | None = None
    series: dict | None = None

    def __repr__(self) -> str:
        drain, joules = self.dominant_drain()
        told = "" if drain is None else f", dominant_drain={drain!r} ({joules:.4g} J)"
        return (f"RunBudget(storage={self.storage!r}, violations={len(self.violations)}"
                f"{told})")

    def worst(self) -> ViolationBudget | None:
        """The violation with the lowest margin (the first of equals), None when passive."""
        if not self.violations:
            return None
        return min(self.violations, key=lambda v: v.worst)

    def dominant_drain(self) -> tuple[str | None, float | None]:
        """``(key, J drained)`` of the worst violation's dominant drain; ``(None, None)``
        when there is no violation or no port drained it."""
        w = self.worst()
        if w is None:
            return None, None
        dom = dominant(w.budget)
        return dom["drain"], dom["drain_J"]


class Scan:
    """A run's budgets, block by block (the module docstring).

    Feed the run's samples in consecutive blocks (:meth:`feed`), then :meth:`result`.
    The margin is ``supplied + c2`` with ``c2 = S(0)`` under ``storage``, in the monitor's
    order of operations, so the violation intervals are the monitor's
    (:class:`amplifier.passivity.Monitor`) to the bit.

    Parameters
    ----------
    rho : float
        The supply rate's gain.
    load_mass : float
        ``Mp`` kg.
    storage : str
        The monitor's storage function.
    tolerance : float
        J: a margin below ``-tolerance`` is a violation.
    keep : {"all", "worst"}
        Every violation's budget, or only the worst one's (a sweep's row).
    """

    def __init__(self, rho: float, load_mass: float, storage: str = "exergy",
                 tolerance: float = 1e-6, keep: str = "all"):
        if keep not in ("all", "worst"):
            raise ValueError(f"keep: expected 'all' or 'worst', got {keep!r}")
        if storage not in STORAGE_COLUMNS:
            raise ValueError(f"storage: expected one of {', '.join(STORAGE_COLUMNS)}, "
                             f"got {storage!r}")
        self.rho, self.load_mass, self.storage = float(rho), float(load_mass), storage
        self.tolerance, self.keep = float(tolerance), keep
        self.n = 0
        self.c2 = math.nan
        self._first: dict | None = None
        self._last: dict | None = None
        self._open: dict | None = None  # the violation still open at the block's end
        self._done: list[dict] = []

    def feed(self, block: Mapping[str, np.ndarray],
             row: Callable[[int], Mapping[str, float]] | None = None) -> None:
        """Take the next consecutive samples.

        Parameters
        ----------
        block : mapping of str to ndarray
            The :data:`SCAN_COLUMNS` of the block (1-D, one length), SI units; with
            ``row`` None also the :data:`SNAPSHOT_COLUMNS` (and the rod side's ``mech2``,
            ``flow2``, ``heat2``).
        row : callable, optional
            ``row(i)``: the :data:`SNAPSHOT_COLUMNS` at the block's ``i``-th sample, for a
            caller that does not hold them for every sample (a sweep's raw record).
        """
        t = np.asarray(block["t"], dtype=float)
        rows = len(t)
        if rows == 0:
            return
        if row is None:
            names = [k for k in SNAPSHOT_COLUMNS + ROD_TERMS if k in block]
            row = lambda i: {k: float(block[k][i]) for k in names}  # noqa: E731
        read, seen = row, {}
        row = lambda i: seen[i] if i in seen else seen.setdefault(i, read(i))  # noqa: E731
        supplied = np.asarray(block["supplied"], dtype=float)
        if self.n == 0:
            first = row(0)
            S0 = (first["S_kinetic"] + first["S_controller"]) + first[STORAGE_COLUMNS[self.storage]]
            self.c2 = float(S0)
        margin = supplied + self.c2

        def snap(i: int) -> dict:
            return dict(row(i), margin=float(margin[i]))

        if self.n == 0:
            self._first = snap(0)
        self._violations(t, margin, snap)
        self._last = snap(rows - 1)
        self.n += rows

    def _violations(self, t, margin, snap) -> None:
        """The violation intervals of the block (``margin < -tolerance``), as the monitor's."""
        bad = margin < -self.tolerance
        if not np.any(bad):
            self._close()
            return
        edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(np.int8), [0]])))
        for start, stop in zip(edges[::2], edges[1::2]):
            w = start + int(np.argmin(margin[start:stop]))
            if start == 0 and self._open is not None:  # continued from the last block
                if margin[w] < self._open["worst"]:
                    self._open.update(worst=float(margin[w]), at_worst=snap(w))
            else:
                self._close()
                # the budget starts at the last sample before the violation (margin still
                # >= -tolerance): the fall through zero is in it, even for one sample
                before = (snap(start - 1) if start > 0 else
                          self._last if self._last is not None else snap(start))
                self._open = {"t_start": float(t[start]), "worst": float(margin[w]),
                              "at_start": before, "at_worst": snap(w)}
            if stop < len(bad):
                self._close()

    def _close(self) -> None:
        if self._open is None:
            return
        if self.keep == "all" or not self._done:
            self._done.append(self._open)
        elif self._open["worst"] < self._done[0]["worst"]:
            self._done[0] = self._open
        self._open = None

    def result(self) -> RunBudget:
        """The budgets of the samples fed so far (no budget without samples)."""
        self._close()
        out = RunBudget(storage=self.storage, rho=self.rho)
        for v in self._done:
            b = between(v["at_start"], v["at_worst"], self.rho, self.load_mass, self.storage)
            t_from, t_worst = v["at_start"]["t"], v["at_worst"]["t"]
            out.violations.append(ViolationBudget(
                t_start=v["t_start"], t_from=t_from, t_worst=t_worst, worst=v["worst"],
                budget=b, cause=cause(b, self.rho, t_from, t_worst)))
        if self._first is not None:
            out.whole = between(self._first, self._last, self.rho, self.load_mass, self.storage)
        return out

    def series(self, columns: Mapping[str, np.ndarray]) -> dict:
        """The whole-run budget from the first sample to each sample of ``columns`` (the
        :data:`SNAPSHOT_COLUMNS` at any samples of the run fed, e.g. the thinned copy of
        :func:`amplifier.recording.thinned`): ``"t"`` s and the :data:`TERMS`, J."""
        cols = {k: np.asarray(v, dtype=float) for k, v in columns.items()}
        cols["margin"] = cols["supplied"] + self.c2
        out = between(self._first, cols, self.rho, self.load_mass, self.storage)
        out["t"] = cols["t"]
        return {k: np.broadcast_to(v, cols["t"].shape) for k, v in out.items()}


def of_trajectory(traj, load_mass: float, storage: str = "exergy", tolerance: float = 1e-6,
                  keep: str = "all", plot_points: int | None = None) -> RunBudget:
    """The budgets of a simulated run (:class:`amplifier.trajectory.Trajectory`).

    Parameters
    ----------
    traj : Trajectory
        The run; its columns are read block by block (a spilled run stays on disk).
    load_mass : float
        ``Mp`` kg (the scenario's ``load.mass``).
    storage, tolerance : str, float
        The monitor's storage function and tolerance J (``monitor.storage``,
        ``monitor.tolerance``).
    keep : {"all", "worst"}
        As :class:`Scan`.
    plot_points : int, optional
        Also keep the whole-run budget at the samples the figures draw
        (:func:`amplifier.recording.plot_step` with this many points): every term is a
        difference of columns, so a thinned copy of them gives it exactly.
    """
    from amplifier import recording

    n = traj.n
    scan = Scan(traj.rho, load_mass, storage, tolerance, keep=keep)
    names = [k for k in SNAPSHOT_COLUMNS + ROD_TERMS if k in traj.columns]
    for a, b in recording.blocks(n):
        def row(i, a=a):  # a budget's end: one sample of the columns, read where it lies
            return {k: float(recording.read_block(traj.columns[k], a + i, a + i + 1)[0])
                    for k in names}
        scan.feed({k: recording.read_block(traj.columns[k], a, b) for k in SCAN_COLUMNS}, row)
    out = scan.result()
    if plot_points is not None and n:
        step = recording.plot_step(n, plot_points)
        out.series = scan.series({k: recording.every(traj.columns[k], step, n) for k in names})
    return out
