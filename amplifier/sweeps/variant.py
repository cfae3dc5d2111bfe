"""One variant of a sweep: what a worker process runs (simulate and judge, no run folder).

:class:`Context` travels to the workers once (the process pool's initializer, or scattered
to Dask); :func:`run_variant` makes the ``results.csv`` row of one variant, never raising.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from amplifier import workers
from amplifier.sweeps.axes import Axis, _fmt
from amplifier.sweeps.results import INDEX_COLUMN, RESULT_COLUMNS, STATUSES


@dataclass
class Context:
    """What every task needs: the base scenario as plain data and how to name things."""

    data: dict
    base_dir: Path
    source: str
    paths: tuple[str, ...]
    default_controller: str
    compiled: bool | None = None
    integer_paths: tuple[str, ...] = ()
    """The varied paths that are integer fields: their values are written as ints."""


_CONTEXT: Context | None = None


def _init_worker(ctx: Context) -> None:
    """Process-pool initializer (after :func:`amplifier.workers.init`, which makes signals
    stop the running variant quietly): keep the context, load the compiled kernels once."""
    global _CONTEXT
    _CONTEXT = ctx
    _warm(ctx)


def _warm(ctx: Context) -> None:
    """Prepare this process for many variants: keep freed memory, load the compiled code."""
    from amplifier import heap

    heap.keep_freed_memory()
    if ctx.compiled is False:
        return
    from amplifier import compiled

    compiled.prepared(ctx.compiled)  # a cold compile says so (once: the parent)


_NUMERIC: tuple = (None, None)
"""``(context, NumericVariants)`` of the context this process builds variants of."""


def _numeric(ctx: Context):
    """The :class:`~amplifier.sweeps.numeric.NumericVariants` of ``ctx`` (made once per
    process), or None when its base scenario does not validate."""
    global _NUMERIC
    if _NUMERIC[0] is not ctx:
        from amplifier.scenario import ScenarioError
        from amplifier.sweeps.numeric import NumericVariants

        try:
            built = NumericVariants(ctx.data, ctx.paths, ctx.source, ctx.base_dir)
        except ScenarioError:
            built = None
        _NUMERIC = (ctx, built)
    return _NUMERIC[1]


def build_scenario(ctx: Context, values: Sequence[float], controller: str | None):
    """The validated scenario of one variant (raises ``ScenarioError`` if invalid).

    With the scenario's own controller, built from the validated base by re-validating the
    varied sections only (:mod:`amplifier.sweeps.numeric`); an invalid variant, or one with
    another controller, by applying the overrides and validating it all (the error lines
    are those of ``--set``).
    """
    from amplifier import scenario

    if not controller or controller == ctx.default_controller:
        numeric = _numeric(ctx)
        if numeric is not None:
            s = numeric.build([int(round(v)) if p in ctx.integer_paths else float(v)
                               for p, v in zip(ctx.paths, values)])
            if s is not None:
                return s
    overrides = [f"{p}={_fmt(int(round(v)) if p in ctx.integer_paths else v)}"
                 for p, v in zip(ctx.paths, values)]
    own: list[str] = []
    if controller and controller != ctx.default_controller:
        # varied controller.* keys go to the controller that runs, not only to the
        # scenario's own `controller:` (its `controllers:` entry or defaults otherwise)
        own = [o for o in overrides if o.startswith("controller.")]
        overrides = [o for o in overrides if not o.startswith("controller.")]
    data = scenario.apply_overrides(ctx.data, overrides)
    s = scenario.from_dict(data, source=ctx.source, base_dir=ctx.base_dir)
    if controller and s.controller.type != controller:
        s = scenario.with_named_controller(s, controller, own, "--controllers")
    return s


def _check_controllers(ctx: Context, names: Sequence[str]) -> None:
    """Raise ``ScenarioError`` for a controller name the scenario does not know."""
    from amplifier import scenario

    s = scenario.from_dict(ctx.data, source=ctx.source, base_dir=ctx.base_dir)
    for n in names:
        if s.controller.type != n:
            scenario.controller_by_name(s, n)  # raises ScenarioError for an unknown name


def check_controller_keys(ctx: Context, names: Sequence[str], axes: Sequence[Axis],
                          option: str = "--controllers") -> None:
    """Every controller of ``names`` takes every varied ``controller.*`` key.

    Raises
    ------
    ScenarioError
        Naming the ``--vary`` and ``option`` (``--controllers``, ``--controller``) for a
        controller that has no such key, or an unknown controller name.
    """
    from amplifier import scenario
    from amplifier.scenario import ScenarioError

    s = scenario.from_dict(ctx.data, source=ctx.source, base_dir=ctx.base_dir)
    own = [f"{a.path}={_fmt(a.grid()[0] if a.scale == 'list' or a.n > 0 else a.at(0.0))}"
           for a in axes if a.path.startswith("controller.")]
    problems: list[str] = []
    for n in names:
        if s.controller.type != n:
            try:
                scenario.with_named_controller(s, n, own, option)
            except ScenarioError as exc:
                problems += [p.replace("--set ", "--vary ") for p in exc.problems]
    if problems:
        raise ScenarioError(problems)


def _summary_kernel(ctx: Context):
    """The compiled :func:`amplifier.summary.accumulate`, or None on the pure-Python path
    (``ctx.compiled`` False, no numba, ``AMPLIFIER_COMPILED=0``), which judges as ``hpa run``
    does (:func:`amplifier.runner.run`)."""
    if ctx.compiled is False:
        return None
    from amplifier import compiled

    k = compiled.kernels(ctx.compiled)
    return None if k is None else k.summary


def summarize(s, accumulate) -> tuple:
    """Simulate scenario ``s`` keeping only the sweep's summary: ``(trajectory, numbers)``.

    The trajectory has no columns (:func:`amplifier.simulation.simulate` with ``derive``);
    ``numbers`` are :func:`amplifier.summary.result`'s (those of :func:`verdict_numbers`)
    and the worst violation's ``dominant_drain`` and ``dominant_drain_J`` J
    (:class:`amplifier.budget.Scan`, which reads the columns of only the samples at a
    budget's ends), computed block by block
    by ``accumulate`` (the compiled :func:`amplifier.summary.accumulate`) from the raw
    record, equal to the monitor's verdict on the full trajectory (docs/physics.md §6-7).
    """
    import numpy as np

    from amplifier import budget, passivity, plant, summary
    from amplifier import simulation as sim_mod
    from amplifier.simulation import simulate

    acc = summary.new()
    monitor: list = []  # the Python monitor, for what the summary does not cover
    scans: list = []  # the worst violation's budget (docs/physics.md §8a)
    own = [(0.0, float("nan"))]  # the least controller storage J and its time s

    def derive(s, model, controller, fast):
        p = model.named
        scan = budget.Scan(controller.rho, p.Mp, s.monitor.storage, s.monitor.tolerance,
                           keep="worst")
        scans.append(scan)
        if getattr(p, "actuator", 0.0) != 0.0:
            # a double-acting cylinder: its joint storages (docs/physics.md §10) are not in
            # the compiled summary; the columns block by block into the streaming monitor
            mon = passivity.Monitor(s.monitor.storage, s.monitor.tolerance,
                                    s.monitor.residual_tolerance, force_reference=True,
                                    position_reference=s.human.model == "impedance")
            monitor.append(mon)

            def fed(t, states, outputs, u, ref, ctrl):
                cols = sim_mod.columns(s, model, controller, t, states, outputs, u, ref, ctrl,
                                       fast=fast)
                mon.feed(cols)
                scan.feed(cols)
                return {}

            return fed
        consts = (float(p.Mp + controller.virtual_mass), float(p.R), float(p.gamma),
                  float(p.T0), float(p.patm * p.Ap), float(p.L0))
        tracks_motion = s.human.model == "impedance"

        def block(t, states, outputs, u, ref, ctrl):
            t = np.ascontiguousarray(t, dtype=float)
            own[0] = passivity.least(own[0], t, ctrl)  # the controller's storage, J
            # the human's motion target m (NaN: a force human, no position error)
            xref = (fast.profile_series(model.human_profile, t) if tracks_motion
                    else np.full(len(t), np.nan))
            accumulate(acc, np.ascontiguousarray(states), np.ascontiguousarray(outputs),
                       np.ascontiguousarray(ref), np.ascontiguousarray(xref, dtype=float),
                       np.ascontiguousarray(ctrl), *consts)

            def row(i):  # the columns of one sample, for the budget's ends only
                one = sim_mod.columns(s, model, controller, t[i:i + 1], states[i:i + 1],
                                      outputs[i:i + 1], u[i:i + 1], ref[i:i + 1],
                                      ctrl[i:i + 1], fast=fast)
                return {k: float(one[k][0]) for k in budget.SNAPSHOT_COLUMNS}

            scan.feed({"t": t, "supplied": states[:, plant.SUPPLIED]}, row)
            return {}

        return block

    tr = simulate(s, derive=derive)
    drain, joules = scans[0].result().dominant_drain() if scans else (None, None)
    if not monitor:
        numbers = summary.result(acc, s.monitor.storage, s.monitor.tolerance,
                                 tr.has_force_reference, tr.has_position_reference)
        numbers.update(dominant_drain=drain, dominant_drain_J=joules,
                       reason=_reason(tr, passivity.storage_problem(own[0],
                                                                    s.monitor.tolerance)))
        return tr, numbers
    v = monitor[0].verdict()
    if not tr.has_force_reference:
        v.tracking["force_rms_error"] = None
    if not tr.has_position_reference:
        v.tracking["position_rms_error"] = None
    numbers = verdict_numbers(v)
    numbers.update(dominant_drain=drain, dominant_drain_J=joules,
                   reason=_reason(tr, passivity.storage_problem(v.controller_storage,
                                                                v.tolerance)))
    return tr, numbers


def _reason(tr, flag: str | None) -> str | None:
    """A row's ``reason``: why the run failed or stopped, and why its verdict proves
    nothing (a controller's storage below zero, :func:`amplifier.passivity.storage_problem`)."""
    return "; ".join(text for text in (tr.reason, flag) if text) or None


def verdict_numbers(v) -> dict:
    """The numbers of a ``results.csv`` row from a :class:`amplifier.passivity.Verdict`: the
    verdict under each storage function, ``c2``, ``min_margin``, ``max_generation`` J,
    ``force_rms_error`` N, ``position_rms_error`` m (None without their references),
    ``air_mass_used`` kg and ``exergy_residual`` (the names of ``comparison.json``'s rows)."""
    from amplifier import passivity, summary

    def number(value):
        return None if value is None else float(value)

    numbers = {f"passive_{k}": bool(v.storages[k].passive) for k in passivity.STORAGES}
    numbers.update(passive=bool(v.passive), c2=float(v.main.c2),
                   min_margin=float(v.main.min_margin),
                   max_generation=float(v.main.max_generation),
                   margin_retained=summary.retained(v.main.margin),
                   force_rms_error=number(v.tracking.get("force_rms_error")),
                   position_rms_error=number(v.tracking.get("position_rms_error")),
                   air_mass_used=float(v.air["mass_used"]),
                   exergy_residual=float(v.energy_balance["exergy_residual"]))
    return numbers


def run_variant(ctx: Context, values: Sequence[float], controller: str | None) -> dict:
    """Simulate and judge one variant; the ``results.csv`` row (never raises).

    On the compiled path the verdict is judged from the raw record in compiled code
    (:func:`summarize`), without the time series; otherwise by :func:`amplifier.runner.run`
    (no run folder). The rows are the same.
    """
    from amplifier import passivity, runner
    from amplifier.controllers.registry import PluginError
    from amplifier.scenario import ScenarioError

    row: dict = {p: float(v) for p, v in zip(ctx.paths, values)}
    row.update({c: None for c in RESULT_COLUMNS})
    row["controller"] = controller or ctx.default_controller
    try:
        s = build_scenario(ctx, values, controller)
        accumulate = _summary_kernel(ctx)
        if accumulate is not None:
            tr, numbers = summarize(s, accumulate)
            if tr.status == "incomplete":
                return {"status": "incomplete",
                        "interrupted_by": tr.solver.get("interrupted_by", "SIGINT")}
            row["status"] = tr.status
            row.update({c: numbers[c] for c in RESULT_COLUMNS if c in numbers})
            row["margin_retained"] = numbers["margin_retained"]  # hpa worst's, not a column
            row["inside_envelope"] = _inside(tr)
            return row
        result = runner.run(s, None, plots=False)
    except ScenarioError as exc:
        row["status"], row["reason"] = "invalid", " / ".join(exc.problems)
        return row
    except PluginError as exc:  # a controller that cannot be used: bad input
        row["status"], row["reason"] = "invalid", str(exc)
        return row
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # an internal error in one variant must not stop the sweep
        row["status"], row["reason"] = "error", f"{type(exc).__name__}: {exc}"
        return row
    tr, v = result.trajectory, result.verdict
    if tr.status == "incomplete":  # interrupted (Ctrl-C, SIGTERM): not a result
        return {"status": "incomplete", "interrupted_by": tr.solver.get("interrupted_by", "SIGINT")}
    row["status"] = tr.status
    row["reason"] = _reason(tr, passivity.storage_problem(v.controller_storage, v.tolerance))
    row.update(verdict_numbers(v))
    row["dominant_drain"], row["dominant_drain_J"] = result.budget.dominant_drain()
    row["inside_envelope"] = _inside(tr)
    return row


def _inside(tr) -> bool | None:
    """A row's ``inside_envelope``: the run inside its controller's declared envelope (None
    where the controller declares none; :func:`amplifier.envelope.check`)."""
    return None if tr.envelope is None else bool(tr.envelope["inside"])


def run_batch(ctx: Context, batch) -> list[dict]:
    """The rows of a batch of ``(variant, values, controller)`` tasks, in order, each with
    its ``variant`` index; it stops after an interrupted run (whose row says
    ``incomplete``), also one interrupted outside its simulation."""
    from amplifier import sweeps  # run_variant looked up on the package: a replacement
    #                              (a test's monkeypatch) reaches forked workers too
    rows = []
    for index, values, controller in batch:
        try:
            row = sweeps.run_variant(ctx, values, controller)
        except KeyboardInterrupt as exc:
            row = {"status": "incomplete", "interrupted_by": workers.interrupt_name(exc)}
        rows.append(row)
        if row.get("status") not in STATUSES:
            break
        row[INDEX_COLUMN] = index
    return rows


def _task(batch) -> list[dict]:
    """Pool entry point: a batch of ``(variant, values, controller)`` with the initializer's context;
    nothing once the sweep is stopping (:func:`amplifier.workers.stopping`)."""
    with workers.task():
        if workers.stopping():
            return []
        return run_batch(_CONTEXT, batch)


def _dask_task(ctx: Context, batch) -> list[dict]:
    """Dask entry point: the context travels with the task (scattered once)."""
    global _CONTEXT
    if _CONTEXT is not ctx:
        _CONTEXT = ctx
        _warm(ctx)
    return run_batch(ctx, batch)
