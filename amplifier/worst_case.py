"""The worst-case search of ``hpa worst`` (:mod:`amplifier.cli.worst`): a box of parameters
searched for the smallest passivity margin.

::

    hpa worst SCENARIO.yaml --vary environment.1.stiffness=1e3:1e7:log \\
        --vary actuator.heat_transfer.K=0:5 [--controller NAME] [--budget 60] \\
        [--method differential_evolution|dual_annealing|direct] [--seed S] \\
        [--objective margin|fraction|retained|generation] \\
        [--duration D] [--set PATH=VALUE ...] [--jobs N] --out DIR

Each ``--vary`` is a range ``LO:HI[:lin|log]`` (a count, as in ``hpa sweep``, is ignored).
The search runs in the unit box (log axes in their logarithm) with one of scipy's global
optimisers, minimising ``min_margin`` J (or another :data:`OBJECTIVES`, ``--objective``) of
:func:`amplifier.sweeps.run_variant` (simulate
and judge, no run folder); a variant that does not run (invalid values, a failed
simulation) scores :data:`PENALTY` and is kept in the history. The budget is the number
of simulations: differential evolution (the default) gets a population and a number of
generations that fit it, evaluated in parallel over ``--jobs`` processes; the others are
serial and stop at ``maxfun = budget``.

The folder gets ``worst.yaml``, the scenario with the worst values set (and the controller
searched), every default filled in, via :func:`amplifier.scenario.dump`: ``hpa run
worst.yaml`` replays the worst case exactly, which is checked here once at the end; and
``worst.json`` with the box, the worst case and the whole history.

Exit code: 0 no violation found (the worst case is passive), 1 a violation found, 2 bad
input, 3 no variant ran; 143 / 130 on SIGTERM / SIGINT, after ``worst.json`` (and
``worst.yaml`` of the worst case so far, not replayed) is written with the runs that
finished and ``"interrupted_by"`` (also when the signal comes after the search, during
the replay of the worst case: :func:`write` raises then, and the runs are written without
the replay).
"""

from __future__ import annotations

import inspect
import json
import math
import shutil
import time
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from amplifier import workers
from amplifier import progress as progress_cli

if TYPE_CHECKING:
    from amplifier import sweeps

PENALTY = 1.0e12
"""Objective of a variant that did not run (larger than any other)."""

OBJECTIVES = ("margin", "fraction", "retained", "generation")
"""What the search minimises (``--objective``):

- ``margin``: ``min_margin`` J, the default: below 0 a violation, the deeper the worse; over
  variants that are all passive it is flat at their ``c2`` and favours light loads, where
  ``c2`` is small;
- ``fraction``: ``min_margin / c2``, the share of the bound left at the worst point (1:
  the margin never fell; 0: it touched zero; below 0 a violation, in units of ``c2``):
  ranks passive variants by how close they came, whatever their ``c2``. A ``c2`` below
  :data:`FRACTION_FLOOR` counts as it (a run that starts empty, ``c2 = 0``, scores
  ``min_margin / FRACTION_FLOOR``). Flat at 1 where the margin never falls below ``c2``,
  which is where an amplifying controller's human supplies energy from the start;
- ``retained``: ``margin_retained``, the least ratio of the margin to its own running
  maximum (:func:`amplifier.summary.retained`; 1: the ports never took back what they had
  supplied, 0: all of it, below 0 a violation): ranks passive variants by the largest share
  of the accumulated margin the human and the environment took back;
- ``generation``: ``-max_generation`` J, the largest energy the amplifier created in one
  episode (docs/reference.md), violated or not.
"""

FRACTION_FLOOR = 1.0e-6
"""J: the smallest ``c2`` the ``fraction`` objective divides by (the monitor's default
tolerance, ``monitor.tolerance``)."""

METHODS = ("differential_evolution", "dual_annealing", "direct")


def de_settings(budget: int, dims: int) -> tuple[int, int]:
    """``(popsize multiplier, maxiter)`` of differential evolution within ``budget`` runs.

    scipy's population is ``max(5, popsize * dims)`` and it evaluates it once plus once per
    generation; about four generations fit, at most the default multiplier of 15.
    """
    mult = max(1, min(15, budget // (4 * dims)))
    pop = max(5, mult * dims)
    return mult, max(0, budget // pop - 1)


class BudgetSpent(Exception):
    """Raised by the objective once the budget is spent (ends a serial optimiser)."""


class SearchStopped(workers.Stopped):
    """SIGINT or SIGTERM stopped the search; :attr:`partial` is what :func:`search` would
    have returned, ``(worst entry or None, history, optimiser summary)``, so far."""

    def __init__(self, signal_name: str, partial: tuple):
        super().__init__(signal_name)
        self.partial = partial


class Search:
    """The objective over the unit box, its history and the pool it runs on."""

    def __init__(self, ctx: sweeps.Context, axes: Sequence[sweeps.Axis], controller: str | None,
                 jobs: int, budget: int, progress: bool = True, objective: str = "margin"):
        from amplifier import sweeps

        if objective not in OBJECTIVES:
            raise ValueError(f"objective: expected one of {', '.join(OBJECTIVES)}, got "
                             f"{objective!r}")
        self.objective = objective
        self.ctx, self.axes, self.controller = ctx, list(axes), controller
        self.history: list[dict] = []
        self.budget = budget
        self.progress = progress
        self.printer = progress_cli.Progress("worst", total=budget, unit="runs") if progress \
            else None
        self.t0 = time.perf_counter()
        self._pool = None
        self.jobs = jobs
        if jobs != 1:
            self._pool = workers.Pool(jobs, initializer=sweeps._init_worker, initargs=(ctx,))
        else:
            sweeps._warm(ctx)

    def values(self, z) -> tuple[float, ...]:
        """Field values at the unit-box point ``z``."""
        # an integer axis gives ints (sensors.seed), the others floats
        return tuple(a.at(min(max(float(u), 0.0), 1.0)) for a, u in zip(self.axes, z))

    def _score(self, values: Sequence[float], row: dict) -> float:
        """Record one run in the history; its objective (:data:`OBJECTIVES`)."""
        i = len(self.history)
        entry = {"i": i, "values": {a.path: float(v) for a, v in zip(self.axes, values)},
                 "status": row["status"], "passive": row.get("passive"),
                 "min_margin": row.get("min_margin"), "c2": row.get("c2"),
                 "max_generation": row.get("max_generation"),
                 "margin_retained": row.get("margin_retained"), "reason": row.get("reason")}
        entry["objective"] = objective_value(self.objective, row)
        self.history.append(entry)
        if self.printer is not None:
            best = self.best()
            self.printer.note("worst margin " + (f"{best['min_margin']:.6g} J" if best
                                                 else "none yet"))
            self.printer.set(len(self.history))
        return entry["objective"]

    def __call__(self, z) -> float:
        """The objective at one point (serial optimisers); stops the search at the budget."""
        from amplifier import sweeps

        if len(self.history) >= self.budget:
            raise BudgetSpent()
        values = self.values(z)
        return self._score(values, _result(sweeps.run_variant(self.ctx, values, self.controller)))

    def capped(self, z) -> float:
        """The objective for an optimiser written in C (DIRECT): past the budget it scores
        :data:`PENALTY` without running instead of raising, because scipy's DIRECT turns an
        exception raised in its callback into a ``SystemError`` (scipy <= 1.15 calls a few
        more points than ``maxfun``)."""
        if len(self.history) >= self.budget:
            return PENALTY
        return self(z)

    def map(self, func, points) -> list[float]:
        """``workers=`` of differential evolution: a generation in parallel.

        Points beyond the budget are not run and score :data:`PENALTY`.
        """
        from amplifier import sweeps

        points = list(points)
        room = max(0, self.budget - len(self.history))
        first = len(self.history)  # a task's index: its place in the history
        tasks = [(first + k, self.values(z), self.controller) for k, z in enumerate(points[:room])]
        if self._pool is None:
            rows = [_result(sweeps.run_variant(self.ctx, *t[1:])) for t in tasks]
        else:
            futures = [self._pool.submit(sweeps._task, (t,)) for t in tasks]
            try:
                # a variant whose worker alone was signalled is kept as not run (PENALTY)
                rows = [_only(f.result()) for f in futures]
            except KeyboardInterrupt as exc:  # keep the runs that finished
                self.interrupt(workers.interrupt_name(exc))
                for t, f in zip(tasks, futures):
                    if f.done() and not f.cancelled() and f.exception() is None:
                        row = _only(f.result())
                        if row.get("status") in sweeps.STATUSES:
                            self._score(t[1], row)
                raise
        return ([self._score(t[1], r) for t, r in zip(tasks, rows)]
                + [PENALTY] * (len(points) - len(tasks)))

    def best(self) -> dict | None:
        """The entry of the history with the smallest objective (None: no variant ran)."""
        ok = [h for h in self.history if h["objective"] < PENALTY]
        return min(ok, key=lambda h: h["objective"]) if ok else None

    def interrupt(self, signal_name: str) -> None:
        """Stop the workers on a signal (running variants end as interrupted)."""
        if self._pool is not None:
            pool, self._pool = self._pool, None
            pool.interrupt(signal_name, timeout=10.0)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self.printer is not None:
            best = self.best()
            text = f"{best['min_margin']:.6g} J" if best else "none"
            self.printer.done(f"{len(self.history)} runs in {self.printer.elapsed():.1f} s, "
                              f"worst margin {text}")
            self.printer = None


def objective_value(objective: str, row: dict) -> float:
    """The search's objective of a ``results.csv`` row (:data:`OBJECTIVES`), or
    :data:`PENALTY` for a variant that did not run."""
    margin = row.get("min_margin")
    if row.get("status") != "ok" or margin is None or not math.isfinite(margin):
        return PENALTY
    if objective == "fraction":
        return float(margin) / max(float(row.get("c2") or 0.0), FRACTION_FLOOR)
    if objective == "retained":
        kept = row.get("margin_retained")
        return PENALTY if kept is None or not math.isfinite(kept) else float(kept)
    if objective == "generation":
        gen = row.get("max_generation")
        return PENALTY if gen is None or not math.isfinite(gen) else -float(gen)
    return float(margin)


def _only(rows: list[dict]) -> dict:
    """The row of a one-variant batch (a skipped or interrupted one says so in ``reason``)."""
    row = rows[0] if rows else {"status": "incomplete", "interrupted_by": "SIGTERM"}
    if row.get("status") == "incomplete":
        row = dict(row, reason=f"interrupted by {row.get('interrupted_by', 'SIGINT')}")
    return row


def _result(row: dict) -> dict:
    """``row``, or :class:`KeyboardInterrupt` if the variant was interrupted (not a result)."""
    from amplifier import sweeps

    if row.get("status") == "incomplete":
        raise sweeps.Interrupted(row.get("interrupted_by", "SIGINT"))
    return row


def _seed_kw(func, seed: int) -> dict:
    params = inspect.signature(func).parameters
    if "rng" in params:
        return {"rng": seed}
    if "seed" in params:
        return {"seed": seed}
    return {}


def search(ctx: sweeps.Context, axes: Sequence[sweeps.Axis], *, controller: str | None = None,
           method: str = "differential_evolution", budget: int = 60, seed: int = 0,
           jobs: int = 0, progress: bool = True, objective: str = "margin"
           ) -> tuple[dict | None, list[dict], dict]:
    """Run the search minimising ``objective`` (:data:`OBJECTIVES`); ``(worst entry or
    None, history, optimiser summary)``."""
    from scipy import optimize

    dims = len(axes)
    bounds = [(0.0, 1.0)] * dims
    jobs = workers.count(jobs, budget)  # no more than the simulations and the cores
    obj = Search(ctx, axes, controller, 1 if method != "differential_evolution" else jobs,
                 budget, progress, objective)
    summary: dict = {"method": method, "objective": objective}
    try:
        if method == "differential_evolution":
            mult, maxiter = de_settings(budget, dims)
            summary.update(popsize=mult, maxiter=maxiter)
            res = optimize.differential_evolution(
                obj, bounds, popsize=mult, maxiter=maxiter, polish=False, init="latinhypercube",
                updating="deferred", workers=obj.map, **_seed_kw(optimize.differential_evolution, seed))
        elif method == "dual_annealing":
            res = optimize.dual_annealing(obj, bounds, maxfun=budget, no_local_search=True,
                                          **_seed_kw(optimize.dual_annealing, seed))
        elif method == "direct":
            res = optimize.direct(obj.capped, bounds, maxfun=budget)
        else:
            raise ValueError(f"unknown method {method!r} (one of {', '.join(METHODS)})")
        summary.update(message=str(getattr(res, "message", "")), nfev=int(getattr(res, "nfev", 0)))
    except BudgetSpent:
        summary.update(message=f"the budget of {budget} runs is spent", nfev=len(obj.history))
    except KeyboardInterrupt as exc:
        by = workers.interrupt_name(exc)
        try:
            obj.interrupt(by)  # a second signal meanwhile ends the workers at once
        except KeyboardInterrupt:
            pass
        with workers.signals_ignored():  # stopping: a later signal must not lose the runs
            obj.close()
            summary.update(message=f"interrupted by {by}", nfev=len(obj.history),
                           interrupted_by=by)
            raise SearchStopped(by, (obj.best(), obj.history, summary)) from None
    finally:
        obj.close()
    return obj.best(), obj.history, summary


def worst_scenario(ctx: sweeps.Context, values: Sequence[float], controller: str | None):
    """The validated scenario of the worst case (its description says how it was found)."""
    from amplifier import scenario, sweeps

    s = sweeps.build_scenario(ctx, values, controller)
    note = ("worst case found by hpa worst: "
            + ", ".join(f"{p}={sweeps._fmt(v)}" for p, v in zip(ctx.paths, values)))
    desc = f"{s.description.strip()} ({note})" if s.description.strip() else note
    return scenario.mark_validated(s.model_copy(update={"description": desc}))


def write(out: Path, ctx: sweeps.Context, axes: Sequence[sweeps.Axis], controller: str | None,
          best: dict | None, history: list[dict], summary: dict, budget: int, seed: int,
          wall: float, replay: bool = True) -> dict:
    """``worst.yaml`` and ``worst.json`` in ``out``; returns the JSON document."""
    from amplifier import runner, scenario, sweeps

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {
        "scenario": ctx.data.get("name"),
        "source": ctx.source,
        "controller": controller or ctx.default_controller,
        "budget": budget, "seed": seed, **summary,
        "evaluations": len(history),
        "axes": [{"path": a.path, "lo": a.lo, "hi": a.hi, "scale": a.scale} for a in axes],
        "worst": None,
        "wall_time": wall,
        "history": history,
    }
    if best is not None:
        values = [best["values"][a.path] for a in axes]
        s = worst_scenario(ctx, values, controller)
        text = scenario.dump(s, tables_dir="worst-tables")
        for rel, src in scenario.table_files(s, "worst-tables").items():  # next to worst.yaml
            (out / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, out / rel)
        (out / "worst.yaml").write_text(text, encoding="utf-8")
        worst = dict(best)
        if replay:  # what `hpa run worst.yaml` will find
            again = runner.run(scenario.load(out / "worst.yaml"), None, plots=False)
            if again.trajectory.status == "incomplete":  # a signal stopped the replay
                raise sweeps.Interrupted((again.trajectory.solver or {}).get("interrupted_by",
                                                                            "SIGINT"))
            worst["replay_min_margin"] = float(again.verdict.main.min_margin)
            worst["replay_passive"] = bool(again.verdict.passive)
        doc["worst"] = worst
    (out / "worst.json").write_text(json.dumps(doc, indent=2, allow_nan=False,
                                               default=_json_default) + "\n", encoding="utf-8")
    return doc


def _json_default(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None
    raise TypeError(type(o).__name__)
