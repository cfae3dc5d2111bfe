"""The sweep itself: :func:`prepare` the axes, :func:`run_sweep` every variant through an
executor into ``results.csv`` (with ``--resume``), then the report."""

from __future__ import annotations

import itertools
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from amplifier import output
from amplifier import workers
from amplifier.progress import Progress
from amplifier.sweeps.axes import Axis, _fmt, count_variants, integer_axis, parse_vary, variants
from amplifier.sweeps.executors import DaskExecutor, InlineExecutor, LocalExecutor, batch_size
from amplifier.sweeps.report import write_report
from amplifier.sweeps.results import (INDEX_COLUMN, RESULT_COLUMNS, STATUSES, ResultWriter,
                                      header, key_of, read_results, sort_results, write_parquet)
from amplifier.sweeps.variant import Context, _warm


class Interrupted(KeyboardInterrupt):
    """The sweep was interrupted while a variant ran in this process (``--jobs 1``)."""

    def __init__(self, by: str = "SIGINT"):
        super().__init__(by)
        self.signal_name = by
        self.exit_code = 143 if by == "SIGTERM" else 130


@dataclass
class SweepResult:
    """What :func:`run_sweep` did."""

    folder: Path
    total: int
    skipped: int
    computed: int
    counts: dict = field(default_factory=dict)
    interrupted: bool = False


def prepare(scenario_path, vary: Sequence[str], overrides: Sequence[str] = (),
            duration: float | None = None, compiled: bool | None = None,
            origin: str = "--set"):
    """``(ctx, axes)`` for a sweep: the scenario loaded and every ``--vary`` checked.

    ``scenario_path`` is a file, a bundled name, or a :class:`~amplifier.scenario.Scenario`
    (its fields validated again with the overrides applied); ``origin`` names the overrides
    in messages (``--set``; ``overrides`` for the Python API). Raises ``ScenarioError`` (one
    line per problem) for bad input.
    """
    from amplifier import scenario
    from amplifier.scenario import Scenario, ScenarioError

    overrides = list(overrides)
    if duration is not None:  # its messages name --duration, not a --set never given
        overrides.append(scenario.Override(f"simulation.duration={_fmt(duration)}",
                                           f"--duration {_fmt(duration)}"))
    if isinstance(scenario_path, Scenario):
        base = scenario_path
        scenario_path = base.source
        s = base.with_overrides(overrides, origin=origin)
    else:
        s = scenario.load(scenario_path, overrides, origin=origin)
    problems, axes = [], []
    for text in vary:
        try:
            axes.append(parse_vary(text))
        except ValueError as exc:
            problems.append(f"{scenario_path}: {exc}")
    if not vary:
        problems.append(f"{scenario_path}: --vary: give at least one field to vary")
    paths = [a.path for a in axes]
    if len(set(paths)) != len(paths):
        problems.append(f"{scenario_path}: --vary: a path is given twice")
    data = scenario.to_dict(s)
    for i, (a, text) in enumerate(zip(axes, vary)):
        reason = _check_path(data, a.path)
        if reason:
            problems.append(f"{scenario_path}: --vary {a.path}: {reason}")
        elif _is_int_field(data, a.path):
            try:
                axes[i] = integer_axis(a, f"--vary {text}")
            except ValueError as exc:
                problems.append(f"{scenario_path}: {exc}")
    if problems:
        raise ScenarioError(problems)
    ctx = Context(data=data, base_dir=s.base_dir, source=str(scenario_path),
                  paths=tuple(paths), default_controller=s.controller.type, compiled=compiled,
                  integer_paths=tuple(a.path for a in axes if a.integer))
    return ctx, axes


def check_samples(source, samples: int | None) -> None:
    """Refuse a ``--samples`` count below 1 or above the limit (``ScenarioError``)."""
    from amplifier.limits import MAX_VARIANTS
    from amplifier.scenario import ScenarioError

    if samples is not None and samples < 1:
        raise ScenarioError([f"{source}: --samples: must be >= 1, got {samples}"])
    if samples is not None and samples > MAX_VARIANTS:
        raise ScenarioError([f"{source}: --samples: {samples} is more than the limit of "
                             f"{MAX_VARIANTS} variants of a sweep"])


def check_plan(ctx: Context, axes: Sequence[Axis], samples: int | None,
               controllers: Sequence[str]) -> None:
    """Refuse a sweep that cannot run as given (``ScenarioError``, one line per problem): a
    grid axis without a count, more variants than the limit, a controller the scenario does
    not know or one without a varied ``controller.*`` key."""
    from amplifier.limits import MAX_VARIANTS
    from amplifier.scenario import ScenarioError
    from amplifier.sweeps.variant import _check_controllers, check_controller_keys

    if samples is None:
        bad = [a.path for a in axes if a.scale != "list" and a.n <= 0]
        if bad:
            raise ScenarioError([f"{ctx.source}: --vary {p}: a grid needs a count "
                                 f"(LO:HI:lin|log:N), or pass --samples N" for p in bad])
    total = count_variants(axes, samples) * max(1, len(controllers))
    if total > MAX_VARIANTS:
        what = "--samples" if samples is not None else "--vary"
        raise ScenarioError([f"{ctx.source}: {what}: the sweep has {total} variants (times "
                             f"the --controllers), more than the limit of {MAX_VARIANTS}"])
    if controllers:
        _check_controllers(ctx, controllers)
        check_controller_keys(ctx, controllers, axes)


def claim(out: Path, *, resume: bool, overwrite: bool, protect: Sequence = (),
          option: str = "--out", fingerprint: dict | None = None) -> None:
    """Check the sweep folder ``out`` (:func:`amplifier.output.check`) and make it ready:
    a missing or empty one, or a marked one with ``overwrite``, becomes a marked sweep
    folder now, holding only the sweep's ``fingerprint`` (``sweep.json``,
    :mod:`amplifier.sweeps.fingerprint`); with ``resume`` a marked sweep folder is
    continued as it is, if it holds that same sweep.

    The caller holds the folder's lock (:mod:`amplifier.folder_lock`) from before this
    call until the sweep is done.

    Raises
    ------
    amplifier.output.OutputError
        A refused folder (exit code 2), nothing touched.
    amplifier.sweeps.fingerprint.NotTheSameSweep
        ``resume`` of a folder that holds another sweep, one line per difference.
    """
    from amplifier.sweeps import fingerprint as fp

    state = output.check(out, overwrite=overwrite or resume, protect=list(protect),
                         what="sweep folder", option=option,
                         hint="pass --resume to continue it or --overwrite to start again")
    if state == "marked" and resume:
        kind = (output.marker_of(out) or {}).get("kind")
        if kind != "sweep":
            raise output.OutputError(f"{out}: --resume: is a {kind} folder, not a sweep "
                                     f"folder; give the sweep's --out")
        if fingerprint is not None:  # option "out": the Python API's words
            fp.check(out, fingerprint, api=option == "out")
        return
    output.replace_with_empty(out, "sweep", overwrite=state == "marked",
                              files=None if fingerprint is None else {fp.FILE:
                                                                      fp.to_text(fingerprint)})


def _field_value(data, path: str):
    """The value at ``path`` of the resolved scenario (checked by :func:`_check_path`)."""
    node = data
    parts = path.split(".")
    for i, part in enumerate(parts):
        if part.isdigit() and isinstance(node, dict) and i == 1 and parts[0] == "environment":
            node = [node]
        node = node[int(part)] if isinstance(node, list) else node[part]
    return node


def _is_int_field(data, path: str) -> bool:
    """Whether the field at ``path`` holds an integer (the resolved scenario writes every
    float field as a float, so an int there is an integer field)."""
    v = _field_value(data, path)
    return isinstance(v, int) and not isinstance(v, bool)


def _check_path(data, path: str) -> str:
    """Why ``path`` is not a numeric field of the resolved scenario ('' if it is)."""
    node = data
    parts = path.split(".")
    for i, part in enumerate(parts):
        if part.isdigit() and isinstance(node, dict) and i == 1 and parts[0] == "environment":
            node = [node]  # a single environment mapping indexed as a list
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                return f"no entry {part!r} in {'.'.join(parts[:i]) or 'the scenario'}"
            node = node[int(part)]
        elif isinstance(node, dict):
            if part not in node:
                known = ", ".join(sorted(node)) or "none"
                return f"unknown field {'.'.join(parts[:i + 1])!r} (known here: {known})"
            node = node[part]
        else:
            return f"{'.'.join(parts[:i])} is not a mapping"
    if node is not None and (isinstance(node, bool) or not isinstance(node, (int, float))):
        return f"not a numeric field (it is {node!r})"
    return ""


def run_sweep(ctx: Context, axes: Sequence[Axis], out: Path, *, controllers: Sequence[str] = (),
              samples: int | None = None, seed: int = 0, executor: str = "local",
              scheduler: str | None = None, jobs: int = 0, resume: bool = False,
              overwrite: bool = False, progress: bool | None = None,
              report: bool = True) -> SweepResult:
    """Run the sweep into folder ``out`` (see the module docstring).

    ``controllers`` empty means the scenario's ``controller:``. ``progress`` True shows
    progress on stderr (a bar on a terminal, lines otherwise), False hides it, None shows
    it when stderr is a terminal (:mod:`amplifier.progress`). A new or empty ``out`` gets
    the marker of a sweep folder (:mod:`amplifier.output`).
    Raises ``FileExistsError`` if ``out/results.csv`` exists without ``resume`` or
    ``overwrite``, ``ValueError`` if a resumed file has other columns.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if output.marker_of(out) is None and not any(os.scandir(out)):
        output.write_marker(out, "sweep")
    csv_path = out / "results.csv"
    columns = header(ctx.paths)
    names = list(controllers) or [None]
    labels = [n or ctx.default_controller for n in names]
    done: set = set()
    if csv_path.exists() and not (resume or overwrite):
        raise FileExistsError(f"{csv_path}: exists; pass --resume to continue that sweep or "
                              f"--overwrite to start again")
    if resume and csv_path.exists():
        head, rows = read_results(csv_path)
        if head and head != columns:
            raise ValueError(f"{csv_path}: its columns ({', '.join(head)}) are not this sweep's "
                             f"({', '.join(columns)}); use another --out or --overwrite")
        for r in rows:
            if r.get("status") in STATUSES:
                done.add(key_of([r[p] for p in ctx.paths], r["controller"]))
    n_var = count_variants(axes, samples)
    total = n_var * len(names)

    def tasks():
        for index, values in enumerate(variants(axes, samples, seed)):
            for name, label in zip(names, labels):
                if key_of(values, label) not in done:
                    yield (index, values, name)

    skipped = sum(1 for values in variants(axes, samples, seed) for label in labels
                  if key_of(values, label) in done) if done else 0

    def batches(size: int):
        """The tasks in tuples of ``size`` (one process round trip each)."""
        it = tasks()
        while True:
            batch = tuple(itertools.islice(it, size))
            if not batch:
                return
            yield batch

    if executor == "dask":
        ex = DaskExecutor(ctx, scheduler, jobs)
    elif workers.count(jobs, total - skipped) == 1:
        ex = InlineExecutor(ctx)
    else:
        _warm(ctx)  # compile or load once here: forked workers inherit it, others load the cache
        ex = LocalExecutor(ctx, workers.count(jobs, total - skipped))  # capped: work, cores
    show = sys.stderr.isatty() if progress is None else bool(progress)
    bar = None
    if show:
        bar = Progress("sweep", total=total, unit="runs", done_before=skipped)
        bar.announce(f"{total} runs: {n_var} variants x {len(names)} controller(s)"
                     + (f", {skipped} done before" if skipped else ""))
    writer = ResultWriter(csv_path, columns, append=resume)
    counts = {s: 0 for s in STATUSES}
    computed = 0
    interrupted = False
    attempts: dict = {}
    pending: dict = {}
    source = batches(batch_size(total - skipped, ex.window))
    retry: list = []

    def lose(batches, exc) -> int:
        """The pool died (a worker crashed): retry what was in flight once, each task
        alone; a task lost twice gets an error row. Returns the rows written."""
        written = 0
        pending.clear()
        for t in (t for b in batches for t in b):
            attempts[_tkey(t)] = attempts.get(_tkey(t), 0) + 1
            if attempts[_tkey(t)] <= 1:
                retry.append((t,))
            else:
                _record(writer, counts, bar, _error_row(ctx, t, exc))
                written += 1
        return written

    solo: set = set()  # a retried task runs alone: a worker it kills takes nothing with it

    def next_task():
        """The task to submit now, or None (the window is full, or a retry runs alone)."""
        if any(f in pending for f in solo):
            return None
        if retry:
            return None if pending else retry.pop()
        return next(source, None) if len(pending) < ex.window else None

    try:
        while True:
            while True:
                alone = bool(retry)
                task = next_task()
                if task is None:
                    break
                try:
                    fut = ex.submit(task)
                    pending[fut] = task
                    if alone:
                        solo.add(fut)
                except Exception as exc:  # the pool broke before a result told us
                    if not ex.broken(exc):
                        raise
                    computed += lose([task] + list(pending.values()), exc)
            if not pending:
                if retry:
                    continue
                break
            finished, _ = ex.wait(set(pending))
            for fut in finished:
                batch = pending.pop(fut)
                try:
                    rows = fut.result()
                except KeyboardInterrupt:
                    raise
                except BaseException as exc:
                    if ex.broken(exc):
                        computed += lose([batch] + list(pending.values()), exc)
                        break
                    rows = [_error_row(ctx, t, exc) for t in batch]
                for row in rows:
                    if row.get("status") not in STATUSES:  # an interrupted run: not a result
                        if isinstance(ex, InlineExecutor):
                            raise Interrupted(row.get("interrupted_by", "SIGINT"))
                        continue  # a worker interrupted on its own: redone by --resume
                    _record(writer, counts, bar, row)
                    computed += 1
    except KeyboardInterrupt as exc:
        interrupted = True
        ex.interrupt(workers.interrupt_name(exc))
        raise
    finally:
        writer.close()
        if bar is not None:
            bar.finish("done" if not interrupted else "stopped")
        if not interrupted:
            ex.shutdown()
            sort_results(csv_path, labels)  # finished: in variant order (--resume too)
        if report:
            try:
                with output.naming(out):
                    write_parquet(csv_path, ctx.paths)
                    write_report(out, ctx, axes, samples, seed, interrupted=interrupted)
            except Exception as exc:  # the CSV is the result; the report is a view of it
                why = (f"{output.shown_path(exc.filename)}: {exc.strerror}"
                       if isinstance(exc, OSError) and exc.filename else
                       f"{type(exc).__name__}: {exc}")
                print(f"hpa sweep: warning: could not write the report ({why}); the results "
                      f"are in {csv_path}", file=sys.stderr)
    return SweepResult(out, total, skipped, computed, counts, interrupted)


def _tkey(task) -> tuple:
    index, values, name = task
    return (index, name)


def _error_row(ctx: Context, task, exc: BaseException) -> dict:
    index, values, name = task
    row = {INDEX_COLUMN: index, **{p: float(v) for p, v in zip(ctx.paths, values)}}
    row.update({c: None for c in RESULT_COLUMNS})
    row.update(controller=name or ctx.default_controller, status="error",
               reason=f"{type(exc).__name__}: {exc}")
    return row


def _record(writer: ResultWriter, counts: dict, bar: Progress | None, row: dict) -> None:
    writer.write(row)
    counts[row["status"]] = counts.get(row["status"], 0) + 1
    if bar is not None:
        bad = sum(n for status, n in counts.items() if status != "ok")
        bar.note(f"{bad} not ok" if bad else "")
        bar.update()
