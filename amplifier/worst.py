"""``hpa worst``: search a box of parameters for the smallest passivity margin.

::

    hpa worst SCENARIO.yaml --vary environment.1.stiffness=1e3:1e7:log \\
        --vary actuator.heat_transfer.K=0:5 [--controller NAME] [--budget 60] \\
        [--method differential_evolution|dual_annealing|direct] [--seed S] \\
        [--duration D] [--set PATH=VALUE ...] [--jobs N] --out DIR

Each ``--vary`` is a range ``LO:HI[:lin|log]`` (a count, as in ``hpa sweep``, is ignored).
The search runs in the unit box (log axes in their logarithm) with one of scipy's global
optimisers, minimising ``min_margin`` J of :func:`amplifier.sweep.run_variant` (simulate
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
finished and ``"interrupted_by"``.
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import shutil
import sys
import time
from pathlib import Path
from typing import Sequence

from amplifier import output, sweep, workers
from amplifier import progress as progress_cli

PENALTY = 1.0e12
"""Objective of a variant that did not run, J (larger than any margin)."""

METHODS = ("differential_evolution", "dual_annealing", "direct")
HELP = "search a box of parameters for the worst passivity margin (worst.yaml, worst.json)"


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

    def __init__(self, ctx: sweep.Context, axes: Sequence[sweep.Axis], controller: str | None,
                 jobs: int, budget: int, progress: bool = True):
        self.ctx, self.axes, self.controller = ctx, list(axes), controller
        self.history: list[dict] = []
        self.budget = budget
        self.progress = progress
        self.printer = progress_cli.Printer("worst", every=0.5) if progress else None
        self.t0 = time.perf_counter()
        self._pool = None
        self.jobs = jobs
        if jobs != 1:
            self._pool = workers.Pool(jobs, initializer=sweep._init_worker, initargs=(ctx,))
        else:
            sweep._warm(ctx)

    def values(self, z) -> tuple[float, ...]:
        """Field values at the unit-box point ``z``."""
        # an integer axis gives ints (sensors.seed), the others floats
        return tuple(a.at(min(max(float(u), 0.0), 1.0)) for a, u in zip(self.axes, z))

    def _score(self, values: Sequence[float], row: dict) -> float:
        """Record one run in the history; its objective, J."""
        i = len(self.history)
        entry = {"i": i, "values": {a.path: float(v) for a, v in zip(self.axes, values)},
                 "status": row["status"], "passive": row.get("passive"),
                 "min_margin": row.get("min_margin"), "reason": row.get("reason")}
        self.history.append(entry)
        if self.printer is not None:
            best = self.best()
            text = f"{best['min_margin']:.6g} J" if best else "none yet"
            self.printer.update(f"{len(self.history)}/{self.budget} runs, worst margin {text}")
        if row["status"] != "ok" or row.get("min_margin") is None:
            return PENALTY
        return float(row["min_margin"])

    def __call__(self, z) -> float:
        """The objective at one point (serial optimisers); stops the search at the budget."""
        if len(self.history) >= self.budget:
            raise BudgetSpent()
        values = self.values(z)
        return self._score(values, _result(sweep.run_variant(self.ctx, values, self.controller)))

    def map(self, func, points) -> list[float]:
        """``workers=`` of differential evolution: a generation in parallel.

        Points beyond the budget are not run and score :data:`PENALTY`.
        """
        points = list(points)
        room = max(0, self.budget - len(self.history))
        tasks = [(self.values(z), self.controller) for z in points[:room]]
        if self._pool is None:
            rows = [_result(sweep.run_variant(self.ctx, *t)) for t in tasks]
        else:
            futures = [self._pool.submit(sweep._task, (t,)) for t in tasks]
            try:
                # a variant whose worker alone was signalled is kept as not run (PENALTY)
                rows = [_only(f.result()) for f in futures]
            except KeyboardInterrupt as exc:  # keep the runs that finished
                self.interrupt(workers.interrupt_name(exc))
                for t, f in zip(tasks, futures):
                    if f.done() and not f.cancelled() and f.exception() is None:
                        row = _only(f.result())
                        if row.get("status") in sweep.STATUSES:
                            self._score(t[0], row)
                raise
        return ([self._score(t[0], r) for t, r in zip(tasks, rows)]
                + [PENALTY] * (len(points) - len(tasks)))

    def best(self) -> dict | None:
        ok = [h for h in self.history if h["status"] == "ok" and h["min_margin"] is not None]
        return min(ok, key=lambda h: h["min_margin"]) if ok else None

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


def _only(rows: list[dict]) -> dict:
    """The row of a one-variant batch (a skipped or interrupted one says so in ``reason``)."""
    row = rows[0] if rows else {"status": "incomplete", "interrupted_by": "SIGTERM"}
    if row.get("status") == "incomplete":
        row = dict(row, reason=f"interrupted by {row.get('interrupted_by', 'SIGINT')}")
    return row


def _result(row: dict) -> dict:
    """``row``, or :class:`KeyboardInterrupt` if the variant was interrupted (not a result)."""
    if row.get("status") == "incomplete":
        raise sweep.Interrupted(row.get("interrupted_by", "SIGINT"))
    return row


def _seed_kw(func, seed: int) -> dict:
    params = inspect.signature(func).parameters
    if "rng" in params:
        return {"rng": seed}
    if "seed" in params:
        return {"seed": seed}
    return {}


def search(ctx: sweep.Context, axes: Sequence[sweep.Axis], *, controller: str | None = None,
           method: str = "differential_evolution", budget: int = 60, seed: int = 0,
           jobs: int = 0, progress: bool = True) -> tuple[dict | None, list[dict], dict]:
    """Run the search; ``(worst entry or None, history, optimiser summary)``."""
    import os

    from scipy import optimize

    dims = len(axes)
    bounds = [(0.0, 1.0)] * dims
    jobs = jobs or os.cpu_count() or 1
    obj = Search(ctx, axes, controller, 1 if method != "differential_evolution" else jobs,
                 budget, progress)
    summary: dict = {"method": method}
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
            res = optimize.direct(obj, bounds, maxfun=budget)
        else:
            raise ValueError(f"unknown method {method!r} (one of {', '.join(METHODS)})")
        summary.update(message=str(getattr(res, "message", "")), nfev=int(getattr(res, "nfev", 0)))
    except BudgetSpent:
        summary.update(message=f"the budget of {budget} runs is spent", nfev=len(obj.history))
    except KeyboardInterrupt as exc:
        by = workers.interrupt_name(exc)
        obj.interrupt(by)
        summary.update(message=f"interrupted by {by}", nfev=len(obj.history), interrupted_by=by)
        raise SearchStopped(by, (obj.best(), obj.history, summary)) from None
    finally:
        obj.close()
    return obj.best(), obj.history, summary


def worst_scenario(ctx: sweep.Context, values: Sequence[float], controller: str | None):
    """The validated scenario of the worst case (its description says how it was found)."""
    s = sweep.build_scenario(ctx, values, controller)
    note = ("worst case found by hpa worst: "
            + ", ".join(f"{p}={sweep._fmt(v)}" for p, v in zip(ctx.paths, values)))
    desc = f"{s.description.strip()} ({note})" if s.description.strip() else note
    return s.model_copy(update={"description": desc})


def write(out: Path, ctx: sweep.Context, axes: Sequence[sweep.Axis], controller: str | None,
          best: dict | None, history: list[dict], summary: dict, budget: int, seed: int,
          wall: float, replay: bool = True) -> dict:
    """``worst.yaml`` and ``worst.json`` in ``out``; returns the JSON document."""
    from amplifier import runner, scenario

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


# ------------------------------------------------------------------ command line


def configure(p: argparse.ArgumentParser) -> None:
    """The arguments of ``hpa worst``."""
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--vary", action="append", default=[], metavar="PATH=LO:HI[:lin|log]",
                   required=True, help="a field and its range; repeatable")
    p.add_argument("--controller", help="the controller to search (default: the scenario's)")
    p.add_argument("--budget", type=int, default=60, help="simulations to spend (default 60)")
    p.add_argument("--method", choices=METHODS, default="differential_evolution",
                   help="scipy global optimiser (default differential_evolution)")
    p.add_argument("--seed", type=int, default=0, help="seed of the optimiser (default 0)")
    p.add_argument("--duration", type=float, metavar="S", help="override simulation.duration, s")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                   help="override one field of the base scenario, repeatable")
    p.add_argument("--jobs", type=int, default=0,
                   help="processes for differential evolution (default: one per core)")
    p.add_argument("--out", type=Path, help="folder, missing or empty (default "
                   "runs/<scenario>/worst)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing worst folder (only a folder hpa wrote)")
    progress_cli.add_arguments(p)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``hpa worst`` to an ``argparse`` subparsers object."""
    p = subparsers.add_parser("worst", help=HELP, description=HELP)
    configure(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """``hpa worst``: 0 worst case passive, 1 a violation found, 2 bad input, 3 none ran."""
    from amplifier.limits import MAX_VARIANTS
    from amplifier.scenario import ScenarioError

    problems = []
    if args.budget < 1:
        problems.append(f"{args.scenario}: --budget: must be >= 1, got {args.budget}")
    if args.budget > MAX_VARIANTS:
        problems.append(f"{args.scenario}: --budget: {args.budget} is more than the limit of "
                        f"{MAX_VARIANTS} simulations")
    if not 0 <= args.seed < 2 ** 32:
        problems.append(f"{args.scenario}: --seed: must be >= 0 and < 2**32, got {args.seed}")
    if args.jobs < 0:
        problems.append(f"{args.scenario}: --jobs: must be >= 0 (0: one per core), got "
                        f"{args.jobs}")
    if args.duration is not None and not args.duration > 0:
        problems.append(f"{args.scenario}: --duration: must be > 0 s, got {args.duration}")
    if problems:
        raise ScenarioError(problems)
    ctx, axes = sweep.prepare(args.scenario, args.vary, args.overrides, args.duration)
    lists = [a.path for a in axes if a.scale == "list"]
    if lists:
        raise ScenarioError([f"{args.scenario}: --vary {p}: hpa worst needs a range LO:HI"
                             for p in lists])
    if args.controller:
        sweep._check_controllers(ctx, [args.controller])
        sweep.check_controller_keys(ctx, [args.controller], axes, "--controller")
    out = args.out or Path("runs") / ctx.data["name"] / "worst"
    output.check(out, overwrite=args.overwrite, what="worst folder", option=output.option_name(args),
                 protect=[output.scenario_file(ctx.source, args.scenario)])
    t0 = time.perf_counter()
    try:
        best, history, summary = search(ctx, axes, controller=args.controller,
                                        method=args.method, budget=args.budget, seed=args.seed,
                                        jobs=args.jobs, progress=progress_cli.wanted(args))
    except SearchStopped as exc:  # what ran is written, without the replay
        best, history, summary = exc.partial
        with output.building(out, "worst", overwrite=args.overwrite) as tmp:
            write(tmp, ctx, axes, args.controller, best, history, summary, args.budget,
                  args.seed, time.perf_counter() - t0, replay=False)
        raise workers.Stopped(exc.signal_name, f"the {len(history)} runs so far are in "
                                               f"{Path(out) / 'worst.json'}") from None
    with output.building(out, "worst", overwrite=args.overwrite) as tmp:  # whole or nothing
        doc = write(tmp, ctx, axes, args.controller, best, history, summary, args.budget,
                    args.seed, time.perf_counter() - t0)
    if best is None:
        print(f"worst: none of {len(history)} runs finished; see {Path(out) / 'worst.json'}")
        return 3
    w = doc["worst"]
    at = ", ".join(f"{p}={v:.6g}" for p, v in w["values"].items())
    verdict = "passive" if w["passive"] else "NOT passive"
    print(f"worst: min margin {w['min_margin']:.6g} J ({verdict}) at {at} after {len(history)} runs")
    if "replay_min_margin" in w and not _same(w["replay_min_margin"], w["min_margin"]):
        print(f"worst: warning: replaying worst.yaml gives min margin {w['replay_min_margin']:.9g} J",
              file=sys.stderr)
    print(f"worst case: {Path(out) / 'worst.yaml'} (hpa run replays it)")
    return 0 if w["passive"] else 1


def _same(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))


def register_commands(register) -> None:
    """Hook of :mod:`amplifier.cli` (``COMMAND_MODULES``): adds ``hpa worst``."""
    register("worst", run, HELP, configure)
