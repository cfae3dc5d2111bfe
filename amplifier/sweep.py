"""``hpa sweep``: one scenario over a grid or a random sample of its numeric fields.

::

    hpa sweep SCENARIO.yaml --vary environment.1.stiffness=1e3:1e7:log:50 \\
        --vary actuator.heat_transfer.K=0:5:lin:6 [--controllers a,b] \\
        [--samples N --seed S] [--duration D] [--set PATH=VALUE ...] --out DIR \\
        [--executor local|dask --scheduler ADDRESS] [--jobs N] [--resume | --overwrite]

A ``--vary`` names a field by the dotted path of ``--set`` and its values: ``LO:HI:lin:N``
(N evenly spaced), ``LO:HI:log:N`` (N log-spaced, LO, HI > 0), ``LO:HI`` (a range, for
``--samples``) or ``V1,V2,...`` (a list). Without ``--samples`` the variants are the full
grid of the axes (their Cartesian product); with ``--samples N`` they are N points drawn
uniformly in the box (log-uniformly on log axes, uniformly from the list on list axes),
point ``i`` from ``numpy.random.default_rng([seed, i])``, so any point can be regenerated
alone. Every variant runs once per controller (``--controllers``; default: the scenario's
``controller:``), through :func:`amplifier.scenario.apply_overrides` and
:func:`amplifier.scenario.from_dict`, then :func:`amplifier.runner.run` without a run folder
(simulate and judge, no plots).

The sweep folder (docs/reference.md):

- ``results.csv``: one row per (variant, controller), written and flushed as each
  finishes, in completion order. Columns: the varied paths, then ``controller``,
  ``status`` (``ok``; ``failed`` when the simulation failed, judged on the part
  simulated; ``invalid`` when the values make an invalid scenario; ``error`` for anything
  else), ``passive``, ``passive_exergy``, ``passive_adiabatic``, ``passive_isothermal``,
  ``min_margin`` J, ``force_rms_error`` N, ``air_mass_used`` kg and ``reason``. Floats are
  written with ``repr`` (round-trip exact); an empty cell is a missing value.
- ``results.parquet``: the same table, when ``pyarrow`` is importable.
- ``sweep.md`` with ``verdict.png`` and ``margin.png``: maps of the verdict and the
  margin (heat maps over two axes, lines over one, scatter of the first two otherwise).

A failed variant is a row with its reason; it never stops the sweep. Memory does not grow
with the number of variants: variants are generated lazily and at most a few per worker
are in flight. ``--resume`` continues an interrupted sweep in the same folder, skipping
every (variant, controller) already in ``results.csv``, keyed on the variant's values.

SIGTERM or SIGINT (to the parent alone or to the whole process group) stops the sweep
within seconds: the variants in flight are interrupted and not written (``--resume``
redoes them), the rows already finished stay, ``sweep.md`` says so, and ``hpa`` exits 143
or 130 with one line; the workers exit quietly, also when the parent is killed
(:mod:`amplifier.workers`). A worker that crashes is replaced; its variants are retried
once, each alone.

Executors: ``local`` (default) is a pool of ``--jobs`` processes (default: all cores);
``dask`` sends the same tasks to a Dask distributed scheduler at ``--scheduler ADDRESS``
(``pip install 'dask[distributed]'``; the workers need the package and the scenario's table
files at the same paths).
"""

from __future__ import annotations

import argparse
import csv
import io
import itertools
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Sequence

from amplifier import output
from amplifier import progress as progress_cli
from amplifier import workers

RESULT_COLUMNS = ("controller", "status", "passive", "passive_exergy", "passive_adiabatic",
                  "passive_isothermal", "min_margin", "force_rms_error", "air_mass_used",
                  "reason")
"""The columns after the varied paths, in order."""

FLOAT_COLUMNS = ("min_margin", "force_rms_error", "air_mass_used")
BOOL_COLUMNS = ("passive", "passive_exergy", "passive_adiabatic", "passive_isothermal")
STATUSES = ("ok", "failed", "invalid", "error")

EXIT_OK, EXIT_BAD_INPUT, EXIT_ALL_FAILED = 0, 2, 3

BATCH_MAX = 16
"""At most this many variants go to a worker in one round trip."""


def batch_size(todo: int, window: int) -> int:
    """Variants per round trip for ``todo`` variants and ``window`` tasks in flight: a few,
    to spread the pickling and the parent's work, but at least four rounds per slot so that
    every core stays busy to the end; one each for small sweeps."""
    return max(1, min(BATCH_MAX, todo // (4 * window)))


# ------------------------------------------------------------------ axes and variants


@dataclass(frozen=True)
class Axis:
    """One varied field: its dotted path and its values (SI units of the field).

    ``scale`` is ``lin``, ``log`` or ``list``; ``n`` the number of grid values (0: a range
    for ``--samples`` only); ``values`` the list of a ``list`` axis. ``integer``: the field
    is an integer (``sensors.seed``): its values are ints (:func:`integer_axis`).
    """

    path: str
    lo: float
    hi: float
    scale: str = "lin"
    n: int = 0
    values: tuple[float, ...] = ()
    integer: bool = False

    def grid(self) -> list[float]:
        """The grid values, in order."""
        if self.scale == "list":
            return list(self.values)
        if self.integer:
            return [int(round(v)) for v in self._float_grid()]
        return self._float_grid()

    def _float_grid(self) -> list[float]:
        import numpy as np

        if self.n <= 0:
            raise ValueError(f"--vary {self.path}: a grid needs a count, e.g. "
                             f"{self.path}={_fmt(self.lo)}:{_fmt(self.hi)}:{self.scale}:10")
        if self.n == 1:
            return [self.lo]
        if self.scale == "log":
            return [float(v) for v in np.geomspace(self.lo, self.hi, self.n)]
        return [float(v) for v in np.linspace(self.lo, self.hi, self.n)]

    def at(self, u: float) -> float:
        """The value at ``u`` in [0, 1): uniform, log-uniform, or a list entry (the nearest
        integer on an integer axis)."""
        if self.integer and self.scale != "list":
            return int(round(self._at(u)))
        return self._at(u)

    def _at(self, u: float) -> float:
        if self.scale == "list":
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        if self.scale == "log":
            a, b = math.log(self.lo), math.log(self.hi)
            return min(max(math.exp(a + u * (b - a)), min(self.lo, self.hi)), max(self.lo, self.hi))
        return self.lo + u * (self.hi - self.lo)

    def unit_of(self, value: float) -> float:
        """Inverse of :meth:`at` for ``lin`` and ``log`` axes."""
        if self.hi == self.lo:
            return 0.0
        if self.scale == "log":
            return (math.log(value) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (value - self.lo) / (self.hi - self.lo)


def _fmt(v: float) -> str:
    return str(v) if isinstance(v, int) and not isinstance(v, bool) else repr(float(v))


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"{what}: expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{what}: expected a finite number, got {text!r}")
    return v


def parse_vary(text: str) -> Axis:
    """An :class:`Axis` from ``PATH=LO:HI[:lin|log[:N]]`` or ``PATH=V1,V2,...``.

    Raises ``ValueError`` with a one-line explanation.
    """
    if "=" not in text:
        raise ValueError(f"--vary {text!r}: expected PATH=LO:HI:lin|log:N or PATH=V1,V2,...")
    path, _, spec = text.partition("=")
    path, spec = path.strip(), spec.strip()
    if not path or any(not p for p in path.split(".")):
        raise ValueError(f"--vary {text}: the path {path!r} has an empty part")
    what = f"--vary {text}"
    if ":" not in spec:
        values = tuple(_number(v.strip(), what) for v in spec.split(",") if v.strip())
        if not values:
            raise ValueError(f"{what}: no values")
        return Axis(path, min(values), max(values), "list", len(values), values)
    parts = [p.strip() for p in spec.split(":")]
    if len(parts) > 4:
        raise ValueError(f"{what}: expected LO:HI:lin|log:N")
    lo, hi = _number(parts[0], what), _number(parts[1], what)
    scale = parts[2].lower() if len(parts) > 2 and parts[2] else "lin"
    if scale not in ("lin", "log"):
        raise ValueError(f"{what}: the scale must be lin or log, got {parts[2]!r}")
    n = 0
    if len(parts) == 4:
        try:
            n = int(parts[3])
        except ValueError:
            raise ValueError(f"{what}: the count must be an integer, got {parts[3]!r}") from None
        if n < 1:
            raise ValueError(f"{what}: the count must be >= 1, got {n}")
        from amplifier.limits import MAX_VARIANTS

        if n > MAX_VARIANTS:
            raise ValueError(f"{what}: the count {n} is more than the limit of {MAX_VARIANTS} "
                             f"variants of a sweep")
    if scale == "log" and (lo <= 0.0 or hi <= 0.0):
        raise ValueError(f"{what}: a log axis needs LO, HI > 0")
    return Axis(path, lo, hi, scale, n)


def integer_axis(a: Axis, what: str) -> Axis:
    """``a`` for an integer field: its grid (or list) must give integers.

    Raises ``ValueError`` naming ``what`` (the ``--vary``) when a value is not whole.
    """
    import dataclasses

    def whole(v: float) -> bool:
        return float(v).is_integer()

    if a.scale == "list":
        bad = [v for v in a.values if not whole(v)]
        if bad:
            raise ValueError(f"{what}: {a.path} is an integer field, got {_fmt(bad[0])}")
        return dataclasses.replace(a, integer=True, values=tuple(int(v) for v in a.values),
                                   lo=int(a.lo), hi=int(a.hi))
    if not (whole(a.lo) and whole(a.hi)):
        raise ValueError(f"{what}: {a.path} is an integer field: LO and HI must be integers")
    if a.n > 0:
        bad = [v for v in a._float_grid() if abs(v - round(v)) > 1e-9 * max(1.0, abs(v))]
        if bad:
            raise ValueError(f"{what}: {a.path} is an integer field, but this grid gives "
                             f"{bad[0]:.6g}; choose LO, HI and N so that every value is "
                             f"whole, or list the values (V1,V2,...)")
        if len(set(int(round(v)) for v in a._float_grid())) != a.n:
            raise ValueError(f"{what}: {a.path} is an integer field, but this grid repeats "
                             f"values")
    return dataclasses.replace(a, integer=True, lo=int(a.lo), hi=int(a.hi))


def grid_variants(axes: Sequence[Axis]) -> Iterator[tuple[float, ...]]:
    """The Cartesian product of the axes' grids, lazily (last axis fastest)."""
    return itertools.product(*[a.grid() for a in axes])


def sample_variant(axes: Sequence[Axis], seed: int, i: int) -> tuple[float, ...]:
    """Random point ``i`` of the box, from ``numpy.random.default_rng([seed, i])``."""
    import numpy as np

    u = np.random.default_rng([seed, i]).random(len(axes))
    return tuple(float(a.at(float(x))) for a, x in zip(axes, u))


def count_variants(axes: Sequence[Axis], samples: int | None) -> int:
    """How many variants the sweep has (per controller)."""
    if samples is not None:
        return samples
    return math.prod(len(a.values) if a.scale == "list" else len(a.grid()) if a.n <= 0
                     else a.n for a in axes)


def variants(axes: Sequence[Axis], samples: int | None, seed: int) -> Iterator[tuple[float, ...]]:
    """The variants, lazily: the grid, or ``samples`` random points."""
    if samples is None:
        return grid_variants(axes)
    return (sample_variant(axes, seed, i) for i in range(samples))


# ------------------------------------------------------------------ one variant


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

    if compiled.kernels(ctx.compiled) is not None:
        compiled.warmup()


def build_scenario(ctx: Context, values: Sequence[float], controller: str | None):
    """The validated scenario of one variant (raises ``ScenarioError`` if invalid)."""
    from amplifier import scenario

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


def run_variant(ctx: Context, values: Sequence[float], controller: str | None) -> dict:
    """Simulate and judge one variant; the ``results.csv`` row (never raises)."""
    from amplifier import runner
    from amplifier.scenario import ScenarioError

    row: dict = {p: float(v) for p, v in zip(ctx.paths, values)}
    row.update({c: None for c in RESULT_COLUMNS})
    row["controller"] = controller or ctx.default_controller
    try:
        s = build_scenario(ctx, values, controller)
        result = runner.run(s, None, plots=False)
    except ScenarioError as exc:
        row["status"], row["reason"] = "invalid", " / ".join(exc.problems)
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
    row["reason"] = tr.reason
    row["passive"] = bool(v.passive)
    for name in ("exergy", "adiabatic", "isothermal"):
        row[f"passive_{name}"] = bool(v.storages[name].passive)
    row["min_margin"] = float(v.main.min_margin)
    fr = v.tracking.get("force_rms_error")
    row["force_rms_error"] = None if fr is None else float(fr)
    row["air_mass_used"] = float(v.air["mass_used"])
    return row


def run_batch(ctx: Context, batch) -> list[dict]:
    """The rows of a batch of ``(values, controller)`` tasks, in order; it stops after an
    interrupted run (whose row says ``incomplete``), also one interrupted outside its
    simulation."""
    rows = []
    for values, controller in batch:
        try:
            rows.append(run_variant(ctx, values, controller))
        except KeyboardInterrupt as exc:
            rows.append({"status": "incomplete", "interrupted_by": workers.interrupt_name(exc)})
        if rows[-1].get("status") not in STATUSES:
            break
    return rows


def _task(batch) -> list[dict]:
    """Pool entry point: a batch of ``(values, controller)`` with the initializer's context;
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


# ------------------------------------------------------------------ results.csv


def header(paths: Sequence[str]) -> list[str]:
    """The ``results.csv`` header for these varied paths."""
    return list(paths) + list(RESULT_COLUMNS)


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "True" if value else "False"
    if isinstance(value, float):
        return repr(value)
    return " ".join(str(value).split())  # one line per row


def format_row(row: dict, columns: Sequence[str]) -> list[str]:
    return [_cell(row.get(c)) for c in columns]


def parse_row(cells: dict, paths: Sequence[str]) -> dict:
    """A ``results.csv`` row read back: floats, booleans and ``None`` for empty cells."""
    out: dict = {}
    for key, text in cells.items():
        if text is None or text == "":
            out[key] = None
        elif key in paths or key in FLOAT_COLUMNS:
            out[key] = float(text)
        elif key in BOOL_COLUMNS:
            out[key] = text == "True"
        else:
            out[key] = text
    return out


def read_results(path: Path) -> tuple[list[str], list[dict]]:
    """``(header, rows)`` of a ``results.csv`` (a torn last line is ignored)."""
    text = Path(path).read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    reader = csv.reader(io.StringIO(text))
    head = next(reader, None)
    if head is None:
        return [], []
    paths = head[: len(head) - len(RESULT_COLUMNS)]
    rows = [parse_row(dict(zip(head, r)), paths) for r in reader if len(r) == len(head)]
    return head, rows


def key_of(values: Sequence[float], controller: str) -> tuple:
    """The resume key of a (variant, controller)."""
    return tuple(float(v) for v in values) + (controller,)


class ResultWriter:
    """``results.csv`` opened for appending rows one at a time, flushed after each."""

    def __init__(self, path: Path, columns: Sequence[str], append: bool):
        self.path = Path(path)
        self.columns = list(columns)
        if append and self.path.exists():
            data = self.path.read_bytes()
            if data and not data.endswith(b"\n"):  # a row torn by a kill: drop it
                with open(self.path, "r+b") as fh:
                    fh.truncate(data.rfind(b"\n") + 1)
            self._fh = open(self.path, "a", newline="", encoding="utf-8")
            self._new = self.path.stat().st_size == 0
        else:
            self._fh = open(self.path, "w", newline="", encoding="utf-8")
            self._new = True
        self._csv = csv.writer(self._fh, lineterminator="\n")
        if self._new:
            self._csv.writerow(self.columns)
            self._fh.flush()

    def write(self, row: dict) -> None:
        self._csv.writerow(format_row(row, self.columns))
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def write_parquet(csv_path: Path, paths: Sequence[str]) -> Path | None:
    """``results.parquet`` beside ``results.csv``, streamed in batches; None without pyarrow."""
    try:
        import pyarrow as pa
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq
    except ImportError:
        return None
    types = {p: pa.float64() for p in paths}
    types.update({c: pa.float64() for c in FLOAT_COLUMNS})
    types.update({c: pa.bool_() for c in BOOL_COLUMNS})
    types.update({c: pa.string() for c in ("controller", "status", "reason")})
    out = Path(csv_path).with_suffix(".parquet")
    tmp = out.with_suffix(".parquet.tmp")
    reader = pacsv.open_csv(csv_path, convert_options=pacsv.ConvertOptions(
        column_types=types, strings_can_be_null=True, true_values=["True"],
        false_values=["False"]))
    with pq.ParquetWriter(tmp, reader.schema) as writer:
        for batch in reader:
            writer.write_batch(batch)
    os.replace(tmp, out)
    return out


# ------------------------------------------------------------------ progress


class Progress:
    """Progress on stderr: a bar with rate and ETA on a terminal, plain lines otherwise."""

    def __init__(self, total: int, done: int = 0, stream=None, label: str = "sweep"):
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.total, self.start_done, self.done = total, done, done
        self.label = label
        self.t0 = time.perf_counter()
        self._last = 0.0
        self._last_line_done = done
        self.failed = 0

    def update(self, failed: bool = False) -> None:
        self.done += 1
        self.failed += bool(failed)
        now = time.perf_counter()
        if self.tty:
            if now - self._last > 0.2 or self.done == self.total:
                self._last = now
                print("\r" + self.text(bar=True) + "\033[K", end="", file=self.stream, flush=True)
        else:
            step = max(1, self.total // 20)
            if (self.done - self._last_line_done >= step or now - self._last > 30.0
                    or self.done == self.total):
                self._last, self._last_line_done = now, self.done
                print(self.text(), file=self.stream, flush=True)

    def text(self, bar: bool = False) -> str:
        elapsed = time.perf_counter() - self.t0
        new = self.done - self.start_done
        rate = new / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = _duration(left / rate) if rate > 0 else "?"
        pct = 100.0 * self.done / self.total if self.total else 100.0
        head = f"{self.label}: "
        if bar:
            width = 24
            filled = int(width * self.done / self.total) if self.total else width
            head += "[" + "#" * filled + "." * (width - filled) + "] "
        fails = f", {self.failed} failed" if self.failed else ""
        return (f"{head}{self.done}/{self.total} ({pct:.0f}%), {rate:.2f} variants/s, "
                f"ETA {eta}{fails}")

    def close(self) -> None:
        if self.tty:
            print(file=self.stream, flush=True)


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


# ------------------------------------------------------------------ executors


class LocalExecutor:
    """A process pool; a crashed worker is replaced and its tasks are retried once."""

    def __init__(self, ctx: Context, jobs: int):
        self.ctx, self.jobs = ctx, max(1, jobs)
        self.window = 2 * self.jobs
        self._pool = None

    def _make(self):
        self._pool = workers.Pool(self.jobs, initializer=_init_worker, initargs=(self.ctx,))

    def submit(self, task):
        if self._pool is None:
            self._make()
        return self._pool.submit(_task, task)

    def wait(self, pending):
        from concurrent.futures import FIRST_COMPLETED, wait

        return wait(pending, return_when=FIRST_COMPLETED)

    def broken(self, exc: BaseException) -> bool:
        from concurrent.futures.process import BrokenProcessPool

        if isinstance(exc, BrokenProcessPool):
            self.shutdown(cancel=True)
            return True
        return False

    def interrupt(self, signal_name: str) -> None:
        """Stop on a signal: skip what has not started, interrupt what runs (its rows are
        not results) and end the workers within seconds."""
        if self._pool is not None:
            pool, self._pool = self._pool, None
            pool.interrupt(signal_name, timeout=10.0)

    def shutdown(self, cancel: bool = False) -> None:
        if self._pool is not None:
            pool, self._pool = self._pool, None
            if cancel:
                procs = pool.worker_processes()
                pool.shutdown(wait=False, cancel_futures=True)
                for p in procs:  # the workers this pool started, by their handles
                    if p.is_alive():
                        p.terminate()
                for p in procs:
                    p.join(5)
            else:
                pool.shutdown(wait=True)


class InlineExecutor(LocalExecutor):
    """``--jobs 1``: the variants run in this process, one after another."""

    def __init__(self, ctx: Context):
        super().__init__(ctx, 1)
        self.window = 1
        _warm(ctx)

    def submit(self, task):
        from concurrent.futures import Future

        fut: Future = Future()
        try:
            fut.set_result(run_batch(self.ctx, task))
        except KeyboardInterrupt:
            raise
        except Exception as exc:
            fut.set_exception(exc)
        return fut

    def wait(self, pending):
        return set(pending), set()

    def interrupt(self, signal_name: str) -> None:
        pass

    def shutdown(self, cancel: bool = False) -> None:
        pass


class DaskExecutor:
    """Tasks on a Dask distributed scheduler (``pip install 'dask[distributed]'``)."""

    def __init__(self, ctx: Context, address: str | None, jobs: int):
        try:
            from dask.distributed import Client
        except ImportError:
            raise ImportError("--executor dask needs dask.distributed: "
                              "pip install 'dask[distributed]'") from None
        if not address:
            raise ValueError("--executor dask needs --scheduler ADDRESS (e.g. tcp://host:8786)")
        self.client = Client(address, timeout="30s", set_as_default=False)
        workers = sum(self.client.nthreads().values()) or 1
        self.window = 2 * (jobs or workers)
        self._ctx = self.client.scatter(ctx, broadcast=True, hash=False)
        self._done = None

    def submit(self, task):
        from dask.distributed import as_completed

        fut = self.client.submit(_dask_task, self._ctx, task, pure=False)
        if self._done is None:
            with self.client.as_current():
                self._done = as_completed([fut])
        else:
            self._done.add(fut)
        return fut

    def wait(self, pending):
        with self.client.as_current():
            fut = next(self._done)
        return {fut}, set(pending) - {fut}

    def broken(self, exc: BaseException) -> bool:
        return False

    def interrupt(self, signal_name: str) -> None:
        self.shutdown(cancel=True)

    def shutdown(self, cancel: bool = False) -> None:
        try:
            self.client.close()
        except Exception:
            pass


# ------------------------------------------------------------------ the sweep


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
            duration: float | None = None, compiled: bool | None = None):
    """``(ctx, axes)`` for a sweep: the scenario loaded and every ``--vary`` checked.

    Raises ``ScenarioError`` (one line per problem) for bad input.
    """
    from amplifier import scenario
    from amplifier.scenario import ScenarioError

    overrides = list(overrides)
    if duration is not None:
        overrides.append(f"simulation.duration={_fmt(duration)}")
    s = scenario.load(scenario_path, overrides)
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
        for values in variants(axes, samples, seed):
            for name, label in zip(names, labels):
                if key_of(values, label) not in done:
                    yield (values, name)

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
    elif (jobs or os.cpu_count() or 1) == 1:
        ex = InlineExecutor(ctx)
    else:
        _warm(ctx)  # compile or load once here: forked workers inherit it, others load the cache
        ex = LocalExecutor(ctx, jobs or os.cpu_count() or 1)
    show = sys.stderr.isatty() if progress is None else bool(progress)
    bar = Progress(total, skipped) if show else None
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
            bar.close()
        if not interrupted:
            ex.shutdown()
        if report:
            try:
                write_parquet(csv_path, ctx.paths)
                write_report(out, ctx, axes, samples, seed, interrupted=interrupted)
            except Exception as exc:  # the CSV is the result; the report is a view of it
                print(f"hpa sweep: could not write the report: {type(exc).__name__}: {exc}",
                      file=sys.stderr)
    return SweepResult(out, total, skipped, computed, counts, interrupted)


def _tkey(task) -> tuple:
    values, name = task
    return tuple(values) + (name,)


def _error_row(ctx: Context, task, exc: BaseException) -> dict:
    values, name = task
    row = {p: float(v) for p, v in zip(ctx.paths, values)}
    row.update({c: None for c in RESULT_COLUMNS})
    row.update(controller=name or ctx.default_controller, status="error",
               reason=f"{type(exc).__name__}: {exc}")
    return row


def _record(writer: ResultWriter, counts: dict, bar: Progress | None, row: dict) -> None:
    writer.write(row)
    counts[row["status"]] = counts.get(row["status"], 0) + 1
    if bar is not None:
        bar.update(failed=row["status"] != "ok")


# ------------------------------------------------------------------ sweep.md


VERDICT_CODES = {"passive": 0, "not passive": 1, "failed": 2, "invalid": 3}
VERDICT_COLORS = ("#2ca02c", "#d62728", "#7f7f7f", "#000000")


def verdict_of(row: dict) -> str:
    """``passive``, ``not passive``, ``failed`` (simulation failed) or ``invalid``."""
    status = row.get("status")
    if status == "ok":
        return "passive" if row.get("passive") else "not passive"
    return "failed" if status == "failed" else "invalid"


def write_report(out: Path, ctx: Context, axes: Sequence[Axis], samples: int | None, seed: int,
                 interrupted: bool = False) -> Path:
    """``sweep.md`` with ``verdict.png`` and ``margin.png`` from ``results.csv``."""
    out = Path(out)
    head, rows = read_results(out / "results.csv")
    paths = list(ctx.paths)
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    lines = [f"# Sweep of {ctx.data.get('name', ctx.source)}", ""]
    if interrupted:
        lines += ["**Interrupted**: rerun the same command with `--resume` to finish it.", ""]
    total = count_variants(axes, samples)
    kind = (f"{samples} random samples (seed {seed})" if samples is not None
            else "a grid of " + " x ".join(str(len(a.grid())) for a in axes))
    lines += [f"{len(rows)} runs: {kind} over", ""]
    for a in axes:
        span = (", ".join(_fmt(v) for v in a.values) if a.scale == "list"
                else f"{_fmt(a.lo)} .. {_fmt(a.hi)} ({a.scale})")
        lines.append(f"- `{a.path}`: {span}")
    lines += ["", f"{total} variants per controller; controllers: "
              + ", ".join(f"`{c}`" for c in controllers), ""]
    lines += ["| controller | runs | passive | not passive | failed | invalid | worst min margin (J) | at |",
              "|---|---|---|---|---|---|---|---|"]
    for c in controllers:
        mine = [r for r in rows if r["controller"] == c]
        tally = {k: 0 for k in VERDICT_CODES}
        for r in mine:
            tally[verdict_of(r)] += 1
        ok = [r for r in mine if r["status"] == "ok" and r["min_margin"] is not None]
        worst = min(ok, key=lambda r: r["min_margin"]) if ok else None
        at = ", ".join(f"`{p}={worst[p]:.6g}`" for p in paths) if worst else ""
        wm = f"{worst['min_margin']:.6g}" if worst else ""
        lines.append(f"| `{c}` | {len(mine)} | {tally['passive']} | {tally['not passive']} | "
                     f"{tally['failed']} | {tally['invalid']} | {wm} | {at} |")
    lines.append("")
    if rows:
        try:
            _plots(out, rows, axes, controllers, samples, ctx)
            lines += ["## Verdict", "", "![verdict](verdict.png)", "",
                      "## Minimum margin", "",
                      "`min_margin` J under the monitor's storage function: below 0 the "
                      "human and the environment extracted more than `c2`.", "",
                      "![margin](margin.png)", ""]
        except Exception as exc:  # figures are a convenience
            lines += [f"(figures unavailable: {type(exc).__name__}: {exc})", ""]
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        lines += ["## Runs that did not finish", "", "| " + " | ".join(paths)
                  + " | controller | status | reason |",
                  "|" + "---|" * (len(paths) + 3)]
        for r in bad[:50]:
            reason = (r.get("reason") or "").replace("|", "/")
            lines.append("| " + " | ".join(f"{r[p]:.6g}" for p in paths)
                         + f" | `{r['controller']}` | {r['status']} | {reason} |")
        if len(bad) > 50:
            lines.append(f"\n... and {len(bad) - 50} more (see results.csv).")
        lines.append("")
    lines += ["Data: `results.csv`" + (", `results.parquet`" if (out / "results.parquet").exists()
                                       else "") + "."]
    path = out / "sweep.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _plots(out: Path, rows: list[dict], axes: Sequence[Axis], controllers: list[str],
           samples: int | None, ctx: Context | None = None) -> None:
    """``verdict.png`` and ``margin.png``: :func:`amplifier.plots.plot_sweep_map`, with the
    varied fields' units and bounds (:func:`amplifier.fields.field_facts`) when the base
    scenario ``ctx`` is given."""
    from amplifier import plots, report
    from amplifier.fields import field_facts

    facts = []
    if ctx is not None:
        from amplifier import scenario

        base = scenario.from_dict(ctx.data, source=ctx.source, base_dir=ctx.base_dir)
        facts = [field_facts(base, a.path) for a in axes]
    for what in ("verdict", "margin"):
        fig = plots.plot_sweep_map(what, rows, axes, controllers, samples, codes=VERDICT_CODES,
                                   colors=VERDICT_COLORS, verdict_of=verdict_of, facts=facts)
        report.save_figure(fig, out / f"{what}.png", dpi=110)


# ------------------------------------------------------------------ command line


def configure(p: argparse.ArgumentParser) -> None:
    """The arguments of ``hpa sweep``."""
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--vary", action="append", default=[], metavar="PATH=SPEC", required=True,
                   help="a field and its values: LO:HI:lin:N, LO:HI:log:N, V1,V2,... "
                        "(or LO:HI with --samples); repeatable")
    p.add_argument("--controllers", help="comma-separated controller names (default: the "
                   "scenario's `controller:`)")
    p.add_argument("--samples", type=int, metavar="N",
                   help="N random points in the box instead of the grid")
    p.add_argument("--seed", type=int, default=0, help="seed of --samples (default 0)")
    p.add_argument("--duration", type=float, metavar="S", help="override simulation.duration, s")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                   help="override one field of the base scenario, repeatable")
    p.add_argument("--out", type=Path, help="sweep folder, missing or empty (default "
                   "runs/<scenario>/sweep)")
    p.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="local processes (default) or a Dask distributed cluster")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address (--executor dask)")
    p.add_argument("--jobs", type=int, default=0,
                   help="local processes (default: one per core; 1 runs in this process)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out, skipping the variants already done")
    g.add_argument("--overwrite", action="store_true",
                   help="replace an existing sweep folder (only a folder hpa wrote) and start again")
    progress_cli.add_arguments(p)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``hpa sweep`` to an ``argparse`` subparsers object."""
    p = subparsers.add_parser("sweep", help=HELP, description=HELP)
    configure(p)
    p.set_defaults(func=run)
    return p


HELP = "run a scenario over a grid or random sample of its fields (results.csv, sweep.md)"


def run(args) -> int:
    """``hpa sweep``: 0 done (whatever the verdicts), 2 bad input, 3 no variant ran."""
    from amplifier.limits import MAX_VARIANTS
    from amplifier.scenario import ScenarioError

    if args.samples is not None and args.samples < 1:
        raise ScenarioError([f"{args.scenario}: --samples: must be >= 1, got {args.samples}"])
    if args.samples is not None and args.samples > MAX_VARIANTS:
        raise ScenarioError([f"{args.scenario}: --samples: {args.samples} is more than the "
                             f"limit of {MAX_VARIANTS} variants of a sweep"])
    if args.seed < 0:
        raise ScenarioError([f"{args.scenario}: --seed: must be >= 0, got {args.seed}"])
    if args.jobs < 0:
        raise ScenarioError([f"{args.scenario}: --jobs: must be >= 0 (0: one per core), "
                             f"got {args.jobs}"])
    if args.scheduler and args.executor != "dask":
        raise ScenarioError([f"{args.scenario}: --scheduler: needs --executor dask"])
    if args.duration is not None and not args.duration > 0:
        raise ScenarioError([f"{args.scenario}: --duration: must be > 0 s, got {args.duration}"])
    ctx, axes = prepare(args.scenario, args.vary, args.overrides, args.duration)
    if args.samples is None:
        bad = [a.path for a in axes if a.scale != "list" and a.n <= 0]
        if bad:
            raise ScenarioError([f"{args.scenario}: --vary {p}: a grid needs a count "
                                 f"(LO:HI:lin|log:N), or pass --samples N" for p in bad])
    controllers = [c.strip() for c in (args.controllers or "").split(",") if c.strip()]
    if args.controllers is not None and not controllers:
        raise ScenarioError([f"{args.scenario}: --controllers: give at least one name"])
    total = count_variants(axes, args.samples) * max(1, len(controllers))
    if total > MAX_VARIANTS:
        what = "--samples" if args.samples is not None else "--vary"
        raise ScenarioError([f"{args.scenario}: {what}: the sweep has {total} variants "
                             f"(times the --controllers), more than the limit of "
                             f"{MAX_VARIANTS}"])
    if controllers:
        _check_controllers(ctx, controllers)
        check_controller_keys(ctx, controllers, axes)
    out = args.out or Path("runs") / ctx.data["name"] / "sweep"
    claim_folder(out, args, ctx)
    try:
        res = run_sweep(ctx, axes, out, controllers=controllers, samples=args.samples,
                        seed=args.seed, executor=args.executor, scheduler=args.scheduler,
                        jobs=args.jobs, resume=args.resume, overwrite=args.overwrite,
                        progress=progress_cli.wanted(args))
    except (FileExistsError, ValueError, ImportError) as exc:
        raise ScenarioError([f"hpa sweep: {exc}"]) from None
    except KeyboardInterrupt as exc:
        raise workers.Stopped(workers.interrupt_name(exc),
                              f"the finished variants are in {Path(out) / 'results.csv'}; "
                              f"rerun with --resume to finish") from None
    c = res.counts
    ran = res.skipped + res.computed
    print(f"sweep: {ran}/{res.total} runs ({res.skipped} from an earlier run), "
          f"{c.get('ok', 0)} ok, {c.get('failed', 0)} failed, {c.get('invalid', 0)} invalid, "
          f"{c.get('error', 0)} errors in this session")
    print(f"sweep folder: {res.folder}")
    if res.computed and not c.get("ok", 0) and not res.skipped:
        return EXIT_ALL_FAILED
    return EXIT_OK


def claim_folder(out: Path, args, ctx: Context) -> None:
    """Check the sweep folder ``out`` (:func:`amplifier.output.check`) and make it ready:
    a missing or empty one, or a marked one with ``--overwrite``, becomes an empty marked
    sweep folder now; with ``--resume`` a marked sweep folder is continued as it is.

    Raises
    ------
    amplifier.output.OutputError
        A refused folder (exit code 2), nothing touched.
    """
    resume = bool(getattr(args, "resume", False))
    state = output.check(out, overwrite=bool(args.overwrite) or resume,
                         protect=[output.scenario_file(ctx.source, args.scenario)],
                         what="sweep folder", option=output.option_name(args),
                         hint="pass --resume to continue it or --overwrite to start again")
    if state == "marked" and resume:
        kind = (output.marker_of(out) or {}).get("kind")
        if kind != "sweep":
            raise output.OutputError(f"{out}: --resume: is a {kind} folder, not a sweep "
                                     f"folder; give the sweep's --out")
        return
    output.replace_with_empty(out, "sweep", overwrite=state == "marked")


def _check_controllers(ctx: Context, names: Sequence[str]) -> None:
    from amplifier import scenario

    s = scenario.from_dict(ctx.data, source=ctx.source, base_dir=ctx.base_dir)
    for n in names:
        if s.controller.type != n:
            scenario.controller_by_name(s, n)  # raises ScenarioError for an unknown name


def register_commands(register) -> None:
    """Hook of :mod:`amplifier.cli` (``COMMAND_MODULES``): adds ``hpa sweep``."""
    register("sweep", run, HELP, configure)
