"""``hpa compare``: one scenario, several controllers, one comparison folder (docs/reference.md).

The controllers run in worker processes (:class:`amplifier.workers.Pool`), no more at a
time than there are workers, so none waits queued behind another. SIGTERM or SIGINT stops
the comparison within seconds: the running simulations end at their next sample and are
written as ``"status": "incomplete"``, the controllers not started get a row saying so,
``comparison.json`` and ``comparison.md`` are written, and :class:`amplifier.workers.Stopped`
is raised (``hpa``: exit 143 / 130, one line).
"""

from __future__ import annotations

import shutil
from concurrent.futures import FIRST_COMPLETED, wait
from pathlib import Path

from amplifier import amplification, output, passivity, report, runner, scenario, workers
from amplifier import progress as progress_mod


def folder_names(configs) -> list[str]:
    """Sub-folder name of each controller: its type, with ``-2``, ``-3`` ... for repeats."""
    seen: dict[str, int] = {}
    names = []
    for cfg in configs:
        seen[cfg.type] = seen.get(cfg.type, 0) + 1
        names.append(cfg.type if seen[cfg.type] == 1 else f"{cfg.type}-{seen[cfg.type]}")
    return names


def comparison_row(label: str, result: runner.RunResult, s=None) -> dict:
    """The comparison row of docs/reference.md for one controller (energies J, forces N, kg).

    ``s`` is the scenario it ran: the amplification is measured at its human profile's
    frequency when that is a sine, else at ``Fh``'s dominant one
    (:func:`amplifier.amplification.of_trajectory`).
    """
    tr, v = result.trajectory, result.verdict
    main = v.main
    return {
        "controller": label,
        "type": tr.controller,
        "status": tr.status,
        "reason": tr.reason,
        "passive": main.passive,
        "storages": {k: sv.summary() for k, sv in v.storages.items()},
        "c2": main.c2,
        "min_margin": main.min_margin,
        "first_violation": main.violations[0]["t_start"] if main.violations else None,
        "energy_extracted": 0.0 if main.passive else max(0.0, -main.min_margin),
        "max_generation": main.max_generation,
        "force_rms_error": v.tracking["force_rms_error"],
        "position_rms_error": v.tracking["position_rms_error"],
        "air_mass_used": v.air["mass_used"],
        "heat_destroyed": v.energy_balance["heat_destroyed"],
        "exergy_residual": v.energy_balance["exergy_residual"],
        "energy_resolution": v.energy_resolution,
        **amplification.of_trajectory(tr, s).row(),
        **_felt(tr),
        "derated_fraction": (tr.diagnostics or {}).get("derated_fraction"),
        "inside_envelope": None if tr.envelope is None else tr.envelope["inside"],
        "envelope": tr.envelope,
        **drain_columns(result.budget),
        "diagnostics": tr.diagnostics,
    }


def drain_columns(books) -> dict:
    """``dominant_drain`` (the budget's key, None when passive) and ``dominant_drain_J`` (J
    it took, > 0) of the worst violation, and its ``cause`` sentence (docs/physics.md §8a;
    ``books``: a :class:`amplifier.budget.RunBudget`, or None: all None)."""
    drain, joules = (None, None) if books is None else books.dominant_drain()
    worst = None if books is None else books.worst()
    return {"dominant_drain": drain, "dominant_drain_J": joules,
            "worst_violation_cause": None if worst is None else worst.cause}


def _felt(tr) -> dict:
    """The comparison row's ``startup_peak_Fh`` N and ``slope`` (``Fa`` on ``Fh`` over
    ``rho``): :func:`amplifier.amplification.felt` of the run (None without the forces)."""
    cols = tr.columns
    if any(c not in cols for c in ("t", "Fa", "Fh")):
        return {"startup_peak_Fh": None, "slope": None}
    f = amplification.felt(cols["t"], cols["Fh"], cols["Fa"], float(tr.rho or 0.0))
    return {"startup_peak_Fh": f["startup_peak_Fh"], "slope": f["slope"]}


_SHARES = None
"""Each controller's simulated share (0..1), shared by the workers with the parent: a
``multiprocessing.Array`` of doubles set by :func:`_init_shares`, or a list in process."""


def _init_shares(shares) -> None:
    """Pool initializer: where this worker writes the simulated share of its runs."""
    global _SHARES
    _SHARES = shares


def _share_of(index: int, duration: float):
    """The progress callback of controller ``index``: its simulated time s as a share."""
    def share(t: float) -> None:
        if _SHARES is not None:
            _SHARES[index] = t / duration if duration > 0 else 1.0
    return share


def _simulate(task):
    """One controller's run of ``task = (scenario, config, folder, format, index)``."""
    s, cfg, out, fmt, index = task
    return runner.run(scenario.with_controller(s, cfg), out, overwrite=True,
                      timeseries_format=fmt, progress=_share_of(index, s.simulation.duration))


def _one(args):
    """Worker entry point: one controller's run, or None if the comparison is stopping.

    A signal interrupts the simulation, which is then written as incomplete; one that
    lands after it (while judging or writing) returns the signal's name instead.
    """
    with workers.task():
        if workers.stopping():
            return None
        try:
            return _simulate(args)
        except KeyboardInterrupt as exc:
            return workers.interrupt_name(exc)


def not_run_row(label: str, cfg, why: str) -> dict:
    """The comparison row of a controller without a result (``"status": "incomplete"``):
    every number None, ``reason`` says why."""
    row = dict.fromkeys(["passive", "c2", "min_margin", "first_violation", "energy_extracted",
                         "max_generation", "force_rms_error", "position_rms_error",
                         "air_mass_used", "heat_destroyed", "exergy_residual",
                         "energy_resolution", "dominant_drain", "dominant_drain_J",
                         "worst_violation_cause", "inside_envelope", "envelope"])
    row.update(controller=label, type=cfg.type, status="incomplete", reason=why,
               storages={k: {"passive": None} for k in passivity.STORAGES}, diagnostics={})
    return row


def _stopped(result) -> str | None:
    """The signal that interrupted an in-process run, or None."""
    tr = getattr(result, "trajectory", None)
    if tr is not None and tr.status == "incomplete":
        return (tr.solver or {}).get("interrupted_by", "SIGINT")
    return None


def _run_all(tasks, jobs: int, tick=lambda i: None, shares=None) -> tuple[list, str | None]:
    """``(results, signal or None)``: each task's :class:`runner.RunResult`, None (not
    started) or a signal's name (interrupted before its simulation started);
    ``tick(i)`` is called as task ``i`` finishes; ``shares[i]`` follows its simulated
    share (a ``multiprocessing.Array`` the workers write)."""
    results: list = [None] * len(tasks)
    if jobs <= 1 or len(tasks) <= 1:
        _init_shares(shares)
        for i, t in enumerate(tasks):
            try:
                results[i] = _simulate(t)
            except KeyboardInterrupt as exc:
                return results, workers.interrupt_name(exc)
            by = _stopped(results[i])
            if by is not None:
                return results, by
            tick(i)
        return results, None
    from amplifier import compiled

    try:  # compiled (or loaded) here, once: forked workers inherit it, others load its cache
        compiled.prepared()
    except KeyboardInterrupt as exc:
        return results, workers.interrupt_name(exc)
    by = None
    pool = workers.Pool(min(jobs, len(tasks)), initializer=_init_shares, initargs=(shares,))
    pending: dict = {}
    try:
        try:
            queue = list(range(len(tasks)))
            while queue or pending:  # no more in flight than workers: none waits behind a run
                while queue and len(pending) < pool.jobs:
                    i = queue.pop(0)
                    pending[pool.submit(_one, tasks[i])] = i
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    i = pending.pop(fut)
                    results[i] = fut.result()
                    tick(i)
        except KeyboardInterrupt as exc:
            by = workers.interrupt_name(exc)
            pool.interrupt(by, pending)
            for fut, i in pending.items():
                if fut.done() and not fut.cancelled() and fut.exception() is None:
                    results[i] = fut.result()
    finally:
        pool.shutdown(wait=by is None, cancel_futures=True)
    return results, by


def compare(s, configs, out: Path, jobs: int = 0, *, overwrite: bool = False, progress=None,
            timeseries_format: str = "csv", runs: dict | None = None):
    """Run ``s`` once per controller config, in parallel; write the comparison to ``out``.

    The whole folder is built in a hidden temporary sibling and renamed into place
    (:func:`amplifier.output.new_temporary`, :func:`amplifier.output.finish`, marker kind
    ``comparison``; SIGINT and SIGTERM wait while the finished comparison is written, the
    interrupt then raised carries ``written``): each controller's run
    folder is ``out/<name>``, beside ``comparison.json``, ``comparison.md`` and the plots,
    and nothing else. ``out`` must be missing or empty, or carry the marker with
    ``overwrite`` (then it is replaced whole).

    Parameters
    ----------
    progress : amplifier.progress.Progress, optional
        Counts the controllers done, notes each one's simulated share every few seconds,
        and prints the final line.
    timeseries_format : {"csv", "parquet"}
        Each run folder's time series (:func:`amplifier.report.write_run`).
    runs : dict, optional
        Filled with ``label -> RunResult`` of each controller that ran (its trajectory,
        verdict and run folder).

    Returns ``(rows, folder)``.

    Raises
    ------
    workers.Stopped
        On SIGINT or SIGTERM during the simulations, after the comparison of what ran is
        written: the controllers that finished, the interrupted ones (``"status":
        "incomplete"``, their run folders written as such) and the ones not started (no
        run folder).
    """
    out = Path(out)
    with output.naming(out):  # a full disk names the folder, never its temporary
        return _compare(s, configs, out, jobs, overwrite, progress, timeseries_format, runs)


def _compare(s, configs, out: Path, jobs: int, overwrite: bool, progress,
             timeseries_format: str, runs: dict | None):
    names = folder_names(configs)
    tmp = output.new_temporary(out)
    published = False
    try:
        tasks = [(s, cfg, tmp / name, timeseries_format, i)
                 for i, (cfg, name) in enumerate(zip(configs, names))]
        jobs = workers.count(jobs, len(tasks))  # no more than the controllers and the cores
        import multiprocessing

        shares = multiprocessing.get_context().Array("d", len(tasks), lock=False)

        def note() -> None:  # each controller's simulated share
            progress.note(", ".join(f"{n} {100.0 * min(1.0, v):.0f}%"
                                    for n, v in zip(names, shares)))

        def tick(i: int) -> None:
            shares[i] = 1.0
            if progress is not None:
                note()
                progress.update()

        if progress is not None:
            progress.announce(f"running {len(tasks)} controller(s) on "
                              f"{min(jobs, len(tasks))} process(es)")
        with progress_mod.Ticker(progress, note if progress is not None else lambda: None):
            results, by = _run_all(tasks, jobs, tick, shares)
        with output.deferred_signals():  # the simulations are done: a late signal waits
            rows = []
            for name, cfg, result in zip(names, configs, results):
                if isinstance(result, runner.RunResult):
                    rows.append(comparison_row(name, result, s))
                elif result is None:
                    rows.append(not_run_row(name, cfg, f"not run: interrupted by {by} before "
                                                       f"it started"))
                else:
                    rows.append(not_run_row(name, cfg, f"interrupted by {result} before its "
                                                       f"simulation started; no run folder"))
            for row, cfg in zip(rows, configs):  # a wrapper's row names what it wraps
                inner = getattr(cfg, "inner", None)
                row["inner"] = getattr(inner, "type", None)
            report.write_json_atomic(tmp / "comparison.json",
                                     report.jsonable({"scenario": s.name, "controllers": rows}))
            ran = [(n, r) for n, r in zip(names, results) if isinstance(r, runner.RunResult)]
            plots = []
            if ran:
                figure = report.plots_module().plot_comparison(dict(ran))
                plots = [report.save_figure(figure, tmp / "comparison.png")]
            report.write_text_atomic(tmp / "comparison.md",
                                     comparison_markdown(s.name, rows, [p.name for p in plots]))
            output.finish(tmp, out, "comparison", overwrite=overwrite)
            published = True
    except KeyboardInterrupt as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if published:
            output.signal_after_write(exc, out, "finished comparison")
        raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    for r, name in zip(results, names):  # the folders now live under their final name
        if isinstance(r, runner.RunResult):
            r.folder = out / name
            if runs is not None:
                runs[name] = r
    if by is not None:
        raise workers.Stopped(by, f"the comparison of the controllers that ran is in "
                                  f"{out / 'comparison.json'}")
    if progress is not None:
        progress.done(f"{len(tasks)} controller(s) compared and written in "
                      f"{progress.elapsed():.1f} s")
    return rows, out


def _fmt(x, spec=".4g"):
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "**no**"
    return format(x, spec)


COLUMN_DEFINITIONS: tuple[tuple[str, str], ...] = (
    ("controller", "the sub-folder holding its run; a wrapper names what it wraps in brackets"),
    ("status", "`ok`, or `failed` (the numbers then cover the part simulated)"),
    ("exergy, adiabatic, isothermal", "the verdict under each storage function: yes when the "
     "margin `supplied + c2` never falls below `-tolerance` (docs/physics.md §7)"),
    ("min margin J", "the minimum over t of `supplied(t) + c2` under the monitor's storage "
     "function; below 0 the human and the environment took out more than `c2` (here and "
     "in every energy column, a value below the run's energy resolution, the larger of "
     "`monitor.tolerance` and the exergy books' closure error, is shown as 0)"),
    ("first violation s", "when the margin first fell below `-tolerance` (– if never)"),
    ("extracted J", "the energy the human and the environment took out beyond `c2`: "
     "`-min margin` when not passive, 0 when passive (a margin within the tolerance "
     "extracts nothing)"),
    ("force RMS N", "root-mean-square of `Fa - Fa_ref`, against the controller's own force "
     "target (– without one): compare position RMS across controllers"),
    ("position RMS mm", "root-mean-square of `x - x_ref`, the piston against the human's "
     "motion target (– for a prescribed human force)"),
    ("air g", "supply air taken through the valve, `air_in(end) - air_in(0)`"),
    ("heat destroyed J", "exergy destroyed by heat transfer, `-heat(end)` (>= 0, "
     "docs/physics.md §8)"),
    ("gain", "the dynamic gain of the amplification: `|Fa| / |rho Fh|` at the task's "
     "frequency (below the table), from a least-squares fit of an offset, a cosine and a sine "
     "at it over the whole periods after the first; 1 is the law `Fa = rho Fh` of "
     "docs/physics.md §6 exactly (– for rho 0 or `Fh` ~0)"),
    ("phase deg", "the phase of `Fa` against `rho Fh` at that frequency, degrees; negative "
     "when `Fa` lags"),
    ("slope", "the least-squares slope of `Fa` on `Fh` after the first second, both "
     "low-passed below 5 Hz, over `rho`: 1 is `Fa = rho Fh` (– for rho 0 or a constant `Fh`)"),
    ("start-up peak N", "the largest `|Fh|` over the first 0.5 s: what the human pushes with "
     "while the machine starts"),
)
"""The columns of the table in ``comparison.md`` and what each means (written under it)."""


def _frequency_lines(rows: list[dict]) -> list[str]:
    """The sentence saying at which frequency, and why, the gain and phase were measured."""
    measured = [r for r in rows if r.get("amplification_frequency") is not None]
    if not measured:
        return ["", "No amplification frequency: no controller ran long enough to measure one."]
    sources = {r["amplification_frequency_source"] for r in measured}
    if sources == {amplification.FFT_SOURCE}:
        each = ", ".join(f"`{r['controller']}` {r['amplification_frequency']:.4g} Hz"
                         for r in measured)
        return ["", f"The gain and phase are measured at the {amplification.FFT_SOURCE} of "
                    f"each run (the human's profile is not a sine): {each}."]
    parts = sorted({(r["amplification_frequency"], r["amplification_frequency_source"])
                    for r in measured})
    return ["", "The gain and phase are measured at "
            + "; ".join(f"{f:.4g} Hz, the frequency of the scenario's `{src}`" for f, src in parts)
            + "."]


def _drain_lines(rows: list[dict]) -> list[str]:
    """Where each violating controller's worst violation lost its energy (the sentence of
    its ``report.md``, docs/physics.md §8a)."""
    told = [r for r in rows if r.get("worst_violation_cause")]
    if not told:
        return []
    return ["", "Where the energy went in each controller's worst violation (its dominant "
                "drain, from the budget of its `report.json`):", ""] + [
        f"- `{r['controller']}` (`{r['dominant_drain']}`, {r['dominant_drain_J']:.4g} J): "
        f"{r['worst_violation_cause']}" if r.get("dominant_drain") else
        f"- `{r['controller']}`: {r['worst_violation_cause']}" for r in told]


def _envelope_lines(rows: list[dict]) -> list[str]:
    """Each controller that declares an operating envelope: whether the run stayed inside
    it, and which bounds a run outside it exceeds (:func:`amplifier.envelope.check`)."""
    told = [r for r in rows if r.get("envelope") is not None]
    if not told:
        return []
    return ["", "Declared operating envelopes (the controller's `envelope` keys: where its "
                "passivity was measured):", ""] + [
        f"- `{r['controller']}`: inside" if r["envelope"]["inside"] else
        f"- `{r['controller']}`: **OUTSIDE**: {'; '.join(r['envelope']['outside'])}"
        for r in told]


def comparison_markdown(name: str, rows: list[dict], plots: list[str]) -> str:
    """The comparison as a Markdown table, every column defined under it, then the plots.

    Parameters
    ----------
    name : str
        The scenario's name.
    rows : list of dict
        The rows of ``comparison.json`` (:func:`comparison_row`, plus ``inner``).
    plots : list of str
        File names of the overlay figures, relative to the comparison folder.

    Returns
    -------
    str
        Markdown text.
    """
    lines = [f"# Comparison on `{name}`", "",
             "Verdict under each storage function (passive when the margin `supplied + c2` never "
             "falls below `-tolerance`); energies in J, forces in N, air in g.", "",
             "| controller | status | exergy | adiabatic | isothermal | min margin J | first violation s "
             "| extracted J | force RMS N | position RMS mm | air g | heat destroyed J | gain "
             "| phase deg | slope | start-up peak N |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        st = r["storages"]
        pos = None if r["position_rms_error"] is None else 1e3 * r["position_rms_error"]
        label = r["controller"] + (f" ({r['inner']})" if r.get("inner") else "")
        energy = lambda key: _fmt(passivity.resolved(r[key], r.get("energy_resolution")))  # noqa: E731
        lines.append(" | ".join([
            f"| {label}", r["status"], _fmt(st["exergy"]["passive"]),
            _fmt(st["adiabatic"]["passive"]), _fmt(st["isothermal"]["passive"]),
            energy("min_margin"), _fmt(r["first_violation"]), energy("energy_extracted"),
            _fmt(r["force_rms_error"]), _fmt(pos),
            _fmt(None if r["air_mass_used"] is None else 1e3 * r["air_mass_used"]),
            energy("heat_destroyed"), _fmt(r.get("amplification_gain"), ".3g"),
            _fmt(r.get("amplification_phase_deg"), ".3g"), _fmt(r.get("slope"), ".3g"),
            _fmt(r.get("startup_peak_Fh"), ".3g") + " |"]))
    lines += [""] + [f"- **{name}**: {meaning}" for name, meaning in COLUMN_DEFINITIONS]
    lines += _frequency_lines(rows)
    derated = [r for r in rows if r.get("derated_fraction") is not None]
    if derated:
        lines += ["", "Share of the control steps the controller held its force target off the "
                      "amplification law (`derated_fraction`): " + ", ".join(
                          f"`{r['controller']}` {r['derated_fraction']:.1%}" for r in derated)
                  + "."]
    lines += _drain_lines(rows)
    lines += _envelope_lines(rows)
    failed = [r for r in rows if r["status"] != "ok"]
    for r in failed:
        lines += ["", f"- `{r['controller']}` {r['status']}: {r['reason']}"]
    lines += ["", "Each controller's run folder (report, time series, plots) is the sub-folder of "
              "its name.", ""]
    for p in plots:
        lines += [f"![{p}]({p})", ""]
    return "\n".join(lines)

