"""The Python API of the commands that run many variants: :func:`sweep` (``hpa sweep``) and
:func:`worst` (``hpa worst``), re-exported as ``amplifier.sweep`` and ``amplifier.worst``.

Each returns what the command's folder holds: :class:`SweepResults` the rows of
``results.csv``, :class:`WorstResult` the document of ``worst.json`` and the scenario of
``worst.yaml``; ``.to_frame()`` gives a pandas DataFrame where pandas is installed. Without
``out`` nothing is left on disk; with ``out`` the folder is written as the command writes it
(docs/reference.md, "The sweep folder", "The worst folder"). Bad input raises
:class:`amplifier.scenario.ScenarioError` with the command line's lines.
"""

from __future__ import annotations

import json
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

if TYPE_CHECKING:  # the real imports are in the functions (import amplifier stays light)
    from amplifier.scenario import Scenario

__all__ = ["sweep", "worst", "SweepResults", "WorstResult"]


def _vary_lines(vary: Mapping[str, Any] | Sequence[str] | str) -> list[str]:
    """``--vary`` lines from ``{path: spec}`` (a spec text ``"LO:HI:lin:N"``, or a sequence
    of values: a list axis) or from ``PATH=SPEC`` lines."""
    from amplifier.arguments import is_number, kind

    if isinstance(vary, str):
        return [vary]
    if isinstance(vary, Mapping):
        lines = []
        for path, spec in vary.items():
            if not isinstance(spec, str):
                if not (isinstance(spec, Sequence) or hasattr(spec, "tolist")) or \
                        not all(is_number(v) for v in list(spec)):
                    raise TypeError(f"vary[{path!r}]: expected a spec 'LO:HI:lin:N' or a list "
                                    f"of numbers, got {kind(spec)}")
                spec = ",".join(repr(float(v)) for v in spec)
            lines.append(f"{path}={spec}")
        return lines
    if not isinstance(vary, Sequence) or not all(isinstance(v, str) for v in vary):
        raise TypeError(f"vary: expected a mapping {{path: spec}} or a list of 'PATH=SPEC' "
                        f"strings, got {kind(vary)}")
    return list(vary)


def _prepare(scenario, vary, overrides, duration):
    """``(ctx, axes)`` of :func:`amplifier.sweeps.prepare` for a path, a bundled name or a
    :class:`~amplifier.scenario.Scenario`, with ``overrides`` (as :func:`amplifier.load`)."""
    from amplifier.arguments import override_lines
    from amplifier.sweeps import prepare

    return prepare(scenario, _vary_lines(vary), override_lines(overrides), duration,
                   origin="overrides")


@dataclass
class SweepResults:
    """What a sweep found: the rows of its ``results.csv`` (docs/reference.md, "The sweep
    folder").

    Attributes
    ----------
    rows : list of dict
        One per (variant, controller), in variant order: ``variant``, the varied fields by
        their dotted paths (SI units), ``controller``, ``status``, ``passive``, ``c2``,
        ``min_margin``, ``max_generation`` J, ``force_rms_error`` N,
        ``position_rms_error`` m, ``air_mass_used`` kg, ``exergy_residual``,
        ``passive_exergy``, ``passive_adiabatic``, ``passive_isothermal``,
        ``inside_envelope``, ``reason`` (None where the CSV cell is empty).
    columns : list of str
        The ``results.csv`` header, in order.
    folder : Path or None
        The sweep folder written (``out``), or None in memory.
    total, computed, skipped : int
        Runs in the sweep, run now, and taken from an earlier run (``resume``).
    counts : dict of str to int
        Runs of this call by ``status``.
    """

    rows: list[dict]
    columns: list[str]
    folder: Path | None = None
    total: int = 0
    computed: int = 0
    skipped: int = 0
    counts: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        passive = sum(1 for r in self.rows if r.get("status") == "ok" and r.get("passive"))
        where = f", folder={str(self.folder)!r}" if self.folder is not None else ""
        return (f"SweepResults({len(self.rows)} runs, {passive} passive, "
                f"columns={self.columns[:4] + ['...']}{where})")

    def to_frame(self):
        """The rows as a :class:`pandas.DataFrame` with the columns of ``results.csv``
        (needs pandas)."""
        pd = _pandas("SweepResults.to_frame", "SweepResults.rows")
        return pd.DataFrame(self.rows, columns=self.columns)


def _pandas(what: str, instead: str):
    try:
        import pandas as pd
    except ImportError:
        raise ImportError(f"{what} needs pandas, which is not installed: pip install pandas "
                          f"(or use {instead})") from None
    return pd


def sweep(scenario: Scenario | str | Path, vary: Mapping[str, Any] | Sequence[str], *,
          controllers: Sequence[str] | None = None, samples: int | None = None, seed: int = 0,
          duration: float | None = None, overrides: Mapping[str, Any] | Sequence[str] | None = None,
          out: str | Path | None = None, overwrite: bool = False, resume: bool = False,
          jobs: int = 1, executor: str = "local", scheduler: str | None = None,
          progress: bool = False) -> SweepResults:
    """Run a scenario over a grid or a random sample of its fields, as ``hpa sweep`` does.

    Parameters
    ----------
    scenario : Scenario, str or Path
        The base scenario: from :func:`amplifier.load`, or a path or bundled name.
    vary : mapping or sequence of str
        The varied fields: ``{"environment.1.stiffness": "1e3:1e7:log:5",
        "load.mass": [2.0, 5.0]}`` (a ``--vary`` spec, or the values of a list axis), or
        ``--vary`` lines ``["load.mass=2,5"]``.
    controllers : sequence of str, optional
        Run every variant with each of these (default: the scenario's ``controller``).
    samples : int, optional
        ``samples`` random points in the box instead of the grid (seeded by ``seed``:
        point ``i`` from ``numpy.random.default_rng([seed, i])``).
    seed : int
        Seed of ``samples``.
    duration : float, optional
        Override ``simulation.duration``, s.
    overrides : mapping or sequence of str, optional
        Fields of the base scenario to override, as in :func:`amplifier.load`.
    out : str or Path, optional
        Write the sweep folder there (``results.csv``, ``sweep.md``, the maps); in memory
        when None (nothing is left on disk).
    overwrite, resume : bool
        Replace a sweep folder at ``out``, or continue the one there.
    jobs : int
        Processes (1: this process; 0: one per core).
    executor, scheduler : str
        ``local`` (default) or ``dask`` with the scheduler's address.
    progress : bool
        Progress on standard error (:mod:`amplifier.progress`).

    Returns
    -------
    SweepResults
        ``.rows`` as in ``results.csv`` (in variant order), ``.to_frame()``, ``.folder``.

    Raises
    ------
    amplifier.scenario.ScenarioError
        For a bad scenario, field, spec or controller (the lines of ``hpa sweep``), or
        ``resume`` of a folder that holds another sweep
        (:class:`amplifier.sweeps.fingerprint.NotTheSameSweep`).
    amplifier.output.OutputError
        If ``out`` may not be written (:class:`amplifier.folder_lock.FolderInUse` while
        another thread or process writes it).
    TypeError
        An argument of the wrong type, naming it (:mod:`amplifier.arguments`).
    """
    from amplifier import arguments, folder_lock, output
    from amplifier.sweeps import check_plan, check_samples, claim, read_results, run_sweep
    from amplifier.sweeps import fingerprint

    _check_common(scenario, jobs=jobs, seed=seed, duration=duration, out=out,
                  flags={"overwrite": overwrite, "resume": resume, "progress": progress})
    if samples is not None and not arguments.is_integer(samples):
        raise TypeError(f"samples: expected an integer >= 1 or None, got "
                        f"{arguments.kind(samples)}")
    check_samples(getattr(scenario, "source", scenario), samples)
    ctx, axes = _prepare(scenario, vary, overrides, duration)
    names = list(controllers or [])
    check_plan(ctx, axes, samples, names)
    kw = dict(controllers=names, samples=samples, seed=seed, executor=executor,
              scheduler=scheduler, jobs=jobs, progress=progress)
    if out is None:
        with tempfile.TemporaryDirectory(prefix="hpa-sweep-") as tmp:
            res = run_sweep(ctx, axes, Path(tmp) / "sweep", report=False, **kw)
            head, rows = read_results(res.folder / "results.csv")
        return SweepResults(rows, head, None, res.total, res.computed, res.skipped,
                            dict(res.counts))
    out = Path(out)
    fp = fingerprint.of(ctx, axes, overrides=arguments.override_lines(overrides),
                        duration=duration, samples=samples, seed=seed, controllers=names)
    with folder_lock.holding(out, "out", "sweep folder"):  # one writer (docs/reference.md)
        claim(out, resume=resume, overwrite=overwrite, option="out",
              protect=[output.scenario_file(ctx.source)], fingerprint=fp)
        res = run_sweep(ctx, axes, out, resume=resume, overwrite=overwrite, **kw)
        head, rows = read_results(out / "results.csv")
    return SweepResults(rows, head, out, res.total, res.computed, res.skipped, dict(res.counts))


def _check_common(scenario, *, jobs, seed, duration, out, flags: Mapping[str, Any]) -> None:
    """The argument types :func:`sweep` and :func:`worst` share (:mod:`amplifier.arguments`):
    ``TypeError``/``ValueError`` naming the argument."""
    from amplifier import arguments

    arguments.scenario_source(scenario)
    arguments.jobs(jobs)
    if not arguments.is_integer(seed):
        raise TypeError(f"seed: expected an integer >= 0, got {arguments.kind(seed)}")
    if duration is not None and not arguments.is_number(duration):
        raise TypeError(f"duration: expected a number > 0 s or None, got "
                        f"{arguments.kind(duration)}")
    arguments.folder(out)
    for name, value in flags.items():
        arguments.flag(value, name)


@dataclass
class WorstResult:
    """What a worst-case search found: the document of ``worst.json`` and the scenario of
    ``worst.yaml`` (docs/reference.md, "The worst folder").

    Attributes
    ----------
    doc : dict
        ``worst.json``: ``scenario``, ``controller``, ``budget``, ``seed``, ``method``,
        ``evaluations``, ``axes``, ``worst`` (the worst entry: ``values``, ``min_margin``
        J, ``passive``, with ``replay_min_margin`` and ``replay_passive``), ``wall_time``
        s, ``history``.
    scenario : Scenario or None
        The worst case's scenario (``worst.yaml``: ``amplifier.run(result.scenario)``
        replays it), None when no variant ran.
    folder : Path or None
        The worst folder written (``out``), or None in memory.
    """

    doc: dict
    scenario: Any = None
    folder: Path | None = None

    def __repr__(self) -> str:
        w = self.worst
        text = ("none" if w is None else
                f"min_margin={w['min_margin']:.6g} J ({'passive' if w['passive'] else 'NOT passive'}) "
                f"at {w['values']}")
        where = f", folder={str(self.folder)!r}" if self.folder is not None else ""
        return f"WorstResult({len(self.history)} runs, worst {text}{where})"

    @property
    def worst(self) -> dict | None:
        """The worst entry of the history (``worst.json``'s ``worst``), or None."""
        return self.doc.get("worst")

    @property
    def history(self) -> list[dict]:
        """Every evaluation: ``i``, ``values``, ``status``, ``passive``, ``min_margin`` J,
        ``reason``."""
        return self.doc.get("history", [])

    def to_frame(self):
        """The history as a :class:`pandas.DataFrame`, one row per evaluation, the varied
        fields as columns by their dotted paths (needs pandas)."""
        pd = _pandas("WorstResult.to_frame", "WorstResult.history")
        flat = [{"i": h["i"], **h["values"], **{k: v for k, v in h.items()
                                                 if k not in ("i", "values")}}
                for h in self.history]
        return pd.DataFrame(flat)


def worst(scenario: Scenario | str | Path, vary: Mapping[str, Any] | Sequence[str], *,
          controller: str | None = None, method: str = "differential_evolution",
          budget: int = 60, seed: int = 0, duration: float | None = None,
          overrides: Mapping[str, Any] | Sequence[str] | None = None,
          out: str | Path | None = None, overwrite: bool = False, jobs: int = 1,
          progress: bool = False, objective: str = "margin") -> WorstResult:
    """Search a box of parameters for the smallest passivity margin, as ``hpa worst`` does.

    Parameters
    ----------
    scenario : Scenario, str or Path
        The base scenario: from :func:`amplifier.load`, or a path or bundled name.
    vary : mapping or sequence of str
        The box: ``{"human.force.amplitude": "10:30", "environment.1.stiffness":
        "1e3:1e7:log"}`` (ranges ``LO:HI[:lin|log]``), or ``--vary`` lines.
    controller : str, optional
        The controller to search (default: the scenario's).
    method : {"differential_evolution", "dual_annealing", "direct"}
        scipy's global optimiser.
    budget : int
        Simulations to spend (>= 1).
    seed : int
        Seed of the optimiser.
    duration : float, optional
        Override ``simulation.duration``, s.
    overrides : mapping or sequence of str, optional
        Fields of the base scenario to override, as in :func:`amplifier.load`.
    out : str or Path, optional
        Write the worst folder there (``worst.yaml``, ``worst.json``); in memory when None.
    overwrite : bool
        Replace a worst folder at ``out``.
    jobs : int
        Processes for differential evolution (1: this process; 0: one per core).
    progress : bool
        Progress on standard error (:mod:`amplifier.progress`).
    objective : {"margin", "fraction", "retained", "generation"}
        What to minimise (:data:`amplifier.worst_case.OBJECTIVES`): ``min_margin`` J, its
        share of ``c2``, the least share of its running maximum the margin kept, or
        ``-max_generation`` J.

    Returns
    -------
    WorstResult
        ``.doc`` (``worst.json``), ``.worst``, ``.history``, ``.scenario`` (the worst case,
        replayed once as ``hpa worst`` does), ``.to_frame()``.

    Raises
    ------
    amplifier.scenario.ScenarioError
        For a bad scenario, field, range, controller, method or budget.
    amplifier.output.OutputError
        If ``out`` may not be written (:class:`amplifier.folder_lock.FolderInUse` while
        another thread or process writes it).
    TypeError
        An argument of the wrong type, naming it (:mod:`amplifier.arguments`).
    """
    from amplifier import arguments, folder_lock, output, worst_case
    from amplifier.limits import MAX_VARIANTS
    from amplifier.scenario import ScenarioError
    from amplifier.sweeps.variant import _check_controllers, check_controller_keys

    _check_common(scenario, jobs=jobs, seed=seed, duration=duration, out=out,
                  flags={"overwrite": overwrite, "progress": progress})
    if not arguments.is_integer(budget):
        raise TypeError(f"budget: expected an integer >= 1, got {arguments.kind(budget)}")
    source = getattr(scenario, "source", scenario)
    problems = []
    if method not in worst_case.METHODS:
        problems.append(f"{source}: method: expected one of {', '.join(worst_case.METHODS)}, "
                        f"got {method!r}")
    if objective not in worst_case.OBJECTIVES:
        problems.append(f"{source}: objective: expected one of "
                        f"{', '.join(worst_case.OBJECTIVES)}, got {objective!r}")
    if not 1 <= budget <= MAX_VARIANTS:
        problems.append(f"{source}: budget: must be >= 1 and <= {MAX_VARIANTS}, got {budget}")
    if problems:
        raise ScenarioError(problems)
    ctx, axes = _prepare(scenario, vary, overrides, duration)
    lists = [a.path for a in axes if a.scale == "list"]
    if lists:
        raise ScenarioError([f"{source}: vary {p}: a worst-case search needs a range LO:HI"
                             for p in lists])
    if controller:
        _check_controllers(ctx, [controller])
        check_controller_keys(ctx, [controller], axes, "controller")
    if out is None:
        return _search(ctx, axes, controller, method, objective, budget, seed, jobs, progress,
                       None)
    out = Path(out)
    with folder_lock.holding(out, "out", "worst folder"):  # one writer (docs/reference.md)
        output.check(out, overwrite=overwrite, what="worst folder", option="out",
                     protect=[output.scenario_file(ctx.source)],
                     hint="pass overwrite=True to replace it")
        return _search(ctx, axes, controller, method, objective, budget, seed, jobs, progress,
                       out, overwrite)


def _search(ctx, axes, controller, method, objective, budget, seed, jobs, progress, out,
            overwrite=False) -> WorstResult:
    """The search of :func:`worst` and its folder (``out``), or in memory (None)."""
    from amplifier import output, worst_case

    t0 = time.perf_counter()
    best, history, summary = worst_case.search(ctx, axes, controller=controller, method=method,
                                               budget=budget, seed=seed, jobs=jobs,
                                               progress=progress, objective=objective)
    wall = time.perf_counter() - t0

    def written(folder: Path) -> WorstResult:
        doc = worst_case.write(folder, ctx, axes, controller, best, history, summary, budget,
                               seed, wall)
        worst_s = (None if best is None else worst_case.worst_scenario(
            ctx, [best["values"][a.path] for a in axes], controller))
        return WorstResult(json.loads(json.dumps(doc, default=worst_case._json_default)),
                           worst_s, out)

    if out is None:
        with tempfile.TemporaryDirectory(prefix="hpa-worst-") as tmp:
            return written(Path(tmp))
    with output.building(out, "worst", overwrite=overwrite) as tmp:  # whole or nothing
        return written(tmp)
