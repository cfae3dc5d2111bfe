"""The run folder of docs/reference.md: ``timeseries.csv``, ``report.json``, ``report.md``,
``scenario.yaml`` and the figures, written all at once.

:func:`write_run` builds the whole folder in a hidden temporary sibling and swaps it into
place with renames, so a reader never sees a half-written run folder. The helpers
:func:`write_json_atomic` and :func:`write_text_atomic` do the same for single files (the
comparison and sweep writers use them). Energies are in J, times in s, forces in N,
masses in kg, pressures in Pa absolute.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path
from typing import IO, Any, Callable, Mapping

import numpy as np

from amplifier import output, provenance, recording, safe_files
from amplifier.budget import RunBudget, cause, dominant
from amplifier.jsonable import to_jsonable
from amplifier.passivity import Verdict, resolved
from amplifier.trajectory import COLUMNS, Trajectory, units

REPORT_KEYS = ("scenario", "controller", "status", "reason", "t_reached", "stop_state",
               "passive", "trusted", "trust_reason", "storage", "tolerance",
               "c2", "min_supplied", "min_margin", "violations", "max_generation", "budget",
               "storages", "energy_balance", "tracking", "air", "solver", "source", "envelope", "rho",
               "diagnostics", "units")
"""The keys of ``report.json``, in the order written."""

MAX_VIOLATION_ROWS = 20
"""Violation intervals listed in ``report.md`` at most (all are in ``report.json``)."""

CAPTIONS = {
    "tracking.png": ("Position and force tracking",
                     "Top: piston position x and the human's target x_ref (m). Bottom: actuator "
                     "force Fa against the controller's target Fa_ref, with the human's force Fh "
                     "and the environment's force Fe (N)."),
    "chamber.png": ("Chamber pressure, temperature and flows",
                    "Absolute pressure (bar) with the ambient and supply levels, air temperature "
                    "(K), and the valve's mass flows (g/s) with its command u."),
    "storage.png": ("Storage functions and the passivity margin",
                    "Top: the chamber's storage functions W_ex, W_adb, W_iso and the monitor's S "
                    "(J). Middle: the supply-rate integral against -c2; red bands are the "
                    "violation intervals. Bottom: the margin supplied + c2 (J) with the ports' "
                    "cumulative contributions to it, the human's (rho + 1) integral of Fh v and "
                    "the environment's integral of Fe v, and the valve's flow exergy."),
    "exergy_balance.png": ("Exergy books",
                           "W_ex - W_ex(0) against the sum of the integrated mechanical, fluid "
                           "and thermal ports (J), each port, and the closure error below."),
    "budget.png": ("Energy budget",
                   "Waterfalls of each violation's budget from the sample before it to its worst "
                   "point, and "
                   "of the whole run (J): the margin's change as the human's scaled and real work "
                   "and the environment's, then what paid for the work the human and the "
                   "environment took out (docs/physics.md §8a)."),
    "comparison.png": ("Controllers compared",
                       "One panel per quantity: position, human force Fh, actuator force Fa, "
                       "pressure (both chambers where double-acting) and passivity margin "
                       "of each controller."),
}
"""``file name -> (title, caption)`` of the figures in ``report.md``."""


# ---------------------------------------------------------------- JSON

jsonable = to_jsonable
"""Alias of :func:`amplifier.jsonable.to_jsonable` (JSON types only)."""


def plots_module():
    """The :mod:`amplifier.plots` module, imported on first use (matplotlib is slow to load).

    Returns
    -------
    module
        :mod:`amplifier.plots`.
    """
    from amplifier import plots as _plots
    return _plots


FIGURE_DPI = 120
"""Resolution of the PNGs written by :func:`save_figure`, dots per inch."""


def save_figure(fig, path: Path, dpi: int = FIGURE_DPI) -> Path:
    """Write a matplotlib figure as a PNG atomically, then release its contents.

    The image goes to a temporary file in the same directory, then :func:`os.replace`
    gives it its name, so ``path`` is either absent, the old image or the whole new one.
    The figure is cleared afterwards (a figure of pyplot stays open: closing it is its
    owner's business).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        From :mod:`amplifier.plots`.
    path : Path
        The ``.png`` file.
    dpi : int
        Resolution, dots per inch.

    Returns
    -------
    Path
        ``path``.
    """
    write_atomic(path, lambda f: fig.savefig(f, format="png", dpi=dpi), binary=True)
    fig.clear()
    return path


def _dumps(obj: Any) -> str:
    return json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n"


# ---------------------------------------------------------------- atomic files


def write_atomic(path: Path, write: Callable[[IO], None], binary: bool = False) -> Path:
    """Write ``path`` atomically: ``write(f)`` fills a hidden temporary sibling
    (:func:`amplifier.output.temporary_name`, created with the user's umask), which is
    flushed to disk, then :func:`os.replace` gives it its name. Parent directories are
    created; temporaries of ``path`` left by a killed process are removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    output.remove_stale(path)
    tmp = output.temporary_name(path)
    fd = safe_files.create_new(tmp)  # exclusive, never through a link; 0666 & ~umask
    try:
        with (os.fdopen(fd, "wb") if binary else
              os.fdopen(fd, "w", encoding="utf-8", newline="")) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def write_text_atomic(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`write_atomic`).

    Returns
    -------
    Path
        ``path``.
    """
    return write_atomic(path, lambda f: f.write(text))


def write_json_atomic(path: Path, obj: Any) -> Path:
    """Write ``obj`` as JSON (indent 2, JSON-safe via :func:`to_jsonable`) atomically.

    Returns
    -------
    Path
        ``path``.
    """
    return write_text_atomic(path, _dumps(obj))


# ---------------------------------------------------------------- report contents


def report_dict(traj: Trajectory, verdict: Verdict, budget: RunBudget | None = None) -> dict:
    """The contents of ``report.json`` (docs/reference.md), JSON-safe.

    Parameters
    ----------
    traj : Trajectory
        The run.
    verdict : Verdict
        Its verdict from :func:`amplifier.passivity.judge`.
    budget : RunBudget, optional
        Its energy budgets (:func:`amplifier.budget.of_trajectory`): each violation gains
        ``t_from`` and ``t_worst`` s, ``budget`` J and ``cause``, and the top level ``budget`` (the whole
        run's); None: ``budget`` is null and the violations have only their interval.

    Returns
    -------
    dict
        The keys of :data:`REPORT_KEYS`: energies in J (``c2``, ``min_supplied``,
        ``min_margin``, ``max_generation``, violation ``worst``), times in s, ``tracking``
        errors in N and m, ``air.mass_used`` in kg, ``solver.wall_time`` in s. Non-finite
        numbers are ``None``. ``units`` maps every ``timeseries.csv`` column to its unit
        (:func:`amplifier.trajectory.units`, the table the CSV header follows).
    """
    failed = traj.status != "ok"
    status = traj.status if traj.status in ("ok", "incomplete") else "failed"
    n = traj.n
    t_reached = float(recording.read_block(traj.columns["t"], n - 1, n)[0]) if n else 0.0
    stop_state = None
    if failed and n:  # the last sample written: where the run stopped
        stop_state = {name: float(recording.read_block(traj.columns[name], n - 1, n)[0])
                      for name in ("t", "x", "v", "p", "T", "m") if name in traj.columns}
    out = {
        "scenario": traj.scenario,
        "controller": traj.controller,
        "status": status,
        "reason": (traj.reason or "unknown failure") if failed else None,
        "t_reached": t_reached,
        "stop_state": stop_state,
        **_with_budget(verdict.to_dict(), budget),
        "solver": traj.solver,
        "source": traj.source,
        "envelope": traj.envelope,
        "rho": traj.rho,
        "diagnostics": traj.diagnostics,
        "units": units(timeseries_columns(traj, verdict)),
    }
    return to_jsonable(out)


def _with_budget(verdict: dict, budget: RunBudget | None) -> dict:
    """The verdict's keys of ``report.json`` (:meth:`amplifier.passivity.Verdict.to_dict`)
    with the budget's: each violation's budget keys (:meth:`~amplifier.budget.
    ViolationBudget.to_dict`) where the budget has it (the same interval:
    :class:`amplifier.budget.Scan` finds the monitor's), and the whole run's ``budget``
    after ``max_generation`` (None without one)."""
    by_start = {vb.t_start: vb for vb in (budget.violations if budget is not None else [])}
    out = {}
    for key, value in verdict.items():
        if key == "violations":
            value = [dict(v, **by_start[v["t_start"]].to_dict()) if v["t_start"] in by_start
                     else v for v in value]
        out[key] = value
        if key == "max_generation":
            out["budget"] = None if budget is None else budget.whole
    return out


def timeseries_columns(traj: Trajectory, verdict: Verdict) -> dict[str, np.ndarray]:
    """The columns of ``timeseries.csv``: the trajectory's plus ``S`` and ``margin`` (J).

    Columns come in the order of :data:`~amplifier.trajectory.COLUMNS` (those the
    trajectory has), then any extra columns of the trajectory in their own order.

    Returns
    -------
    dict of str to ndarray
        ``name -> samples``, all of the same length.
    """
    extra = {"S": verdict.main.S, "margin": verdict.main.margin}
    out: dict[str, np.ndarray] = {}
    for name in COLUMNS:
        if name in extra:
            out[name] = np.asanyarray(extra[name])
        elif name in traj.columns:
            out[name] = np.asanyarray(traj.columns[name])
    for name, values in traj.columns.items():
        if name not in out:
            out[name] = np.asanyarray(values)
    return out


TIMESERIES_FORMATS = ("csv", "parquet")
"""Formats of a run folder's time series: ``timeseries.csv`` (default) or
``timeseries.parquet`` (needs pyarrow, the ``parquet`` extra)."""


def _column_arrays(columns: dict[str, np.ndarray]) -> tuple[list[str], list[np.ndarray], int]:
    """``(names, 1-D arrays, length)`` of columns to write, checked for a CSV header.

    Raises
    ------
    ValueError
        If the columns differ in length or a name contains a comma, a quote or a newline.
    """
    names = list(columns)
    for name in names:
        if any(c in name for c in ",\n\r\""):
            raise ValueError(f"column name {name!r} cannot be written to CSV")
    arrays = []
    for name in names:
        a = np.asanyarray(columns[name])
        arrays.append(a if a.ndim == 1 else np.asarray(a, dtype=float).reshape(-1))
    lengths = {len(a) for a in arrays}
    if len(lengths) > 1:
        raise ValueError("columns differ in length: "
                         + ", ".join(f"{n}={len(a)}" for n, a in zip(names, arrays)))
    return names, arrays, (lengths.pop() if lengths else 0)


def _block(arrays: list[np.ndarray], start: int, stop: int) -> np.ndarray:
    """Rows ``start:stop`` of the columns as one float64 array (read block by block from a
    spilled run's store, :func:`amplifier.recording.read_block`)."""
    return np.column_stack([np.asarray(recording.read_block(a, start, stop), dtype=float)
                            for a in arrays])


CSV_ROWS = 512
"""Rows formatted at a time by :func:`write_csv`: their Python floats and text (about 1 MB
for 40 columns) are what writing adds to the resident set."""


def write_csv(path: Path, columns: dict[str, np.ndarray]) -> Path:
    """Write columns as CSV: one header line of names, then one row per sample.

    Each number is the shortest text that reads back as the same float64 (Python's
    ``repr``: exact round trip, ``0.1`` not ``0.10000000000000001``); NaN is ``nan``.
    Rows are streamed in blocks (columns of a long run are read from their temporary
    store block by block, :func:`amplifier.recording.read_block`), so memory does not
    grow with the run. Not atomic by itself (:func:`write_run` writes into a private
    directory).

    Parameters
    ----------
    path : Path
        The file to write.
    columns : dict of str to ndarray
        ``name -> samples``, all 1-D of the same length.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        If the columns differ in length or a name contains a comma or a newline.
    """
    names, arrays, n = _column_arrays(columns)
    with open(path, "w", encoding="utf-8", newline="") as f:
        f.write(",".join(names) + "\n")
        for start, stop in recording.blocks(n, CSV_ROWS):
            rows = _block(arrays, start, stop).tolist()  # Python floats: repr is exact
            f.write("".join([",".join(map(repr, row)) + "\n" for row in rows]))
    return Path(path)


def write_parquet(path: Path, columns: dict[str, np.ndarray]) -> Path:
    """Write columns as a Parquet file: one float64 column each, the units in the schema's
    metadata (``units``: the JSON of ``name -> unit``, as ``report.json``'s), streamed in
    blocks like :func:`write_csv`.

    Parameters
    ----------
    path : Path
        The file to write.
    columns : dict of str to ndarray
        ``name -> samples``, all 1-D of the same length.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ImportError
        Without pyarrow (``pip install "amplifier[parquet]"``).
    ValueError
        If the columns differ in length.
    """
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ImportError(PARQUET_MISSING) from None
    names, arrays, n = _column_arrays(columns)
    schema = pa.schema([pa.field(name, pa.float64()) for name in names],
                       metadata={"units": json.dumps(units(names))})
    with pq.ParquetWriter(path, schema, compression="zstd") as writer:
        for start, stop in recording.blocks(n):
            block = _block(arrays, start, stop)
            writer.write_table(pa.Table.from_arrays(
                [pa.array(block[:, j]) for j in range(len(names))], schema=schema))
        if n == 0:
            writer.write_table(schema.empty_table())
    return Path(path)


PARQUET_MISSING = ("timeseries format parquet needs pyarrow, which is not installed: "
                   "pip install \"amplifier[parquet]\"")
"""The message when Parquet is asked for without pyarrow."""


def check_timeseries_format(fmt: str) -> None:
    """Refuse an unknown time-series format, or Parquet without pyarrow, before a run.

    Raises
    ------
    ValueError
        For a format not in :data:`TIMESERIES_FORMATS`.
    ImportError
        For ``parquet`` without pyarrow.
    """
    if fmt not in TIMESERIES_FORMATS:
        raise ValueError(f"format: expected one of {', '.join(TIMESERIES_FORMATS)}, got {fmt!r}")
    if fmt == "parquet":
        import importlib.util

        if importlib.util.find_spec("pyarrow") is None:
            raise ImportError(PARQUET_MISSING)


# ---------------------------------------------------------------- markdown


def _num(value: Any, unit: str = "", digits: int = 6) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return str(value)
    try:
        value = float(value)
    except (TypeError, ValueError):
        return str(value)
    if not math.isfinite(value):
        return "n/a"
    text = f"{value:.{digits}g}"
    return f"{text} {unit}" if unit else text


def _verdict_word(passive: bool) -> str:
    return "PASSIVE" if passive else "NOT PASSIVE"


def _energy(value: Any, verdict: Verdict) -> str:
    """An energy J for people: 0 below the run's energy resolution
    (:func:`amplifier.passivity.resolved`), else as :func:`_num`."""
    return _num(resolved(value, verdict.energy_resolution), "J")


def _headline(traj: Trajectory, verdict: Verdict) -> str:
    main = verdict.main
    numbers = (f"under the {verdict.storage} storage, c2 = {_energy(main.c2, verdict)}, "
               f"min margin = {_energy(main.min_margin, verdict)}")
    if traj.status == "incomplete":
        return (f"# INCOMPLETE: simulation interrupted; over the simulated part "
                f"{_verdict_word(main.passive)} {numbers}")
    if traj.status != "ok":
        return (f"# FAILED: simulation stopped; over the simulated part "
                f"{_verdict_word(main.passive)} {numbers}")
    return f"# {_verdict_word(main.passive)} {numbers}"


def envelope_text(env: dict | None) -> str:
    """The declared envelope for people: inside, outside (which bounds), or none declared
    (``env``: a trajectory's ``envelope``, :func:`amplifier.envelope.check`)."""
    if env is None:
        return "none declared by the controller"
    if env["inside"]:
        return "inside the controller's declared envelope"
    return "OUTSIDE the controller's declared envelope: " + "; ".join(env["outside"])


def _envelope_warning(traj) -> list[str]:
    """The warning under ``report.md``'s headline for a run outside its controller's
    declared envelope (its passivity has no measured support there)."""
    env = traj.envelope
    if env is None or env["inside"]:
        return []
    return [f"> **Outside the controller's declared envelope:** {'; '.join(env['outside'])}. "
            f"The controller's passivity was not measured there (its `envelope` keys, "
            f"docs/controllers.md).", ""]


def _derated_rows(traj) -> list[tuple[str, str]]:
    """The key-number row of the ``derated_fraction`` diagnostic, for a controller with it."""
    frac = (traj.diagnostics or {}).get("derated_fraction")
    if frac is None:
        return []
    return [("derated fraction", f"{frac:.1%} of the control steps held the force target off "
                                 f"the amplification law (clamped, damped, or the valve "
                                 f"gated by the tank)")]


BUDGET_ROWS = {
    "margin": "change of the margin supplied + c2",
    "human_scaled": "the human's scaled work rho * integral of Fh v (the supply rate's share)",
    "human": "the human's real work, integral of Fh v (< 0: the human absorbed it)",
    "environment": "the environment's work, integral of Fe v (< 0: it absorbed it)",
    "end_stop": "the end stops' work, integral of Fstop v",
    "kinetic": "change of the load's kinetic energy Mp v^2 / 2",
    "exergy": "change of the chamber exergy W_ex = mech + flow + heat",
    "mech": "mechanical port, integral of -Fa v (< 0: the air pushed the piston)",
    "flow": "fluid port, integral of Pi_flow (> 0: the valve let exergy in; < 0: vented)",
    "heat": "thermal port, integral of Q (1 - T0/T) (<= 0: destroyed)",
    "mech2": "the rod side's share of mech, integral of p2 A2 v",
    "flow2": "the rod side's share of flow",
    "heat2": "the rod side's share of heat",
    "friction": "dissipated by friction, integral of -Ff v (>= 0)",
    "kinetic_virtual": "change of the virtual mass's Mv v^2 / 2 in S",
    "chamber": "change of the chamber term of the monitor's storage",
    "controller": "change of the controller's own storage",
    "generation": "S's change less the margin's: what the amplifier created",
    "residual": "what the machine's books leave unexplained",
}
"""The rows of ``report.md``'s budget table: term -> meaning (J; docs/physics.md §8a)."""


def _budget_lines(verdict: Verdict, budget: RunBudget) -> list[str]:
    """``report.md``'s energy-budget section: the worst violation's and the whole run's
    budgets side by side, and how well they add up."""
    worst = budget.worst()
    columns = ([("worst violation", worst.budget)] if worst is not None else [])
    if budget.whole is not None:
        columns.append(("whole run", budget.whole))
    if not columns:
        return []
    every = [vb.budget for vb in budget.violations] + [b for _, b in columns]
    supply = max(abs(b["margin"] - (b["human_scaled"] + b["human"] + b["environment"]))
                 for b in every)
    residual = max(abs(b["residual"]) for b in every)
    lines = ["## Energy budget (docs/physics.md §8a)", "",
             "Energies in J over each interval (a violation: from the last sample before it "
             "to its worst point), 0 below the run's energy resolution but for the residual. "
             "Work of a port is done on the machine (< 0: the port took energy "
             "out); mech, flow, heat are into the chamber air; changes are end minus start.",
             "", "| term | " + " | ".join(name for name, _ in columns) + " | meaning |",
             "|---|" + "---|" * len(columns) + "---|"]
    for key, meaning in BUDGET_ROWS.items():
        if all(key in b for _, b in columns):
            shown = (lambda x: x) if key == "residual" else (  # noqa: E731
                lambda x: resolved(x, verdict.energy_resolution))
            lines.append(f"| {key} | " + " | ".join(_num(shown(b[key])) for _, b in columns)
                         + f" | {meaning} |")
    lines += ["", f"The parts add up: margin = human_scaled + human + environment to "
                  f"round-off (largest difference {_num(supply, 'J', 3)}), and the machine's "
                  f"books, human + environment + end_stop + flow + heat = kinetic + exergy + "
                  f"friction, close within {_num(residual, 'J', 3)} (the largest residual of "
                  f"these budgets).", ""]
    if budget.whole is not None:
        lines += [f"**Whole run.** {cause(budget.whole, budget.rho)}", ""]
    return lines


def _source_text(source: Mapping[str, Any] | None) -> str:
    """``report.md``'s source row: the scenario file (and bundled name) and the versions."""
    source = source or {}
    where = f"`{source.get('scenario', 'n/a')}`"
    if source.get("bundled"):
        where += f" (bundled {source['bundled']})"
    names = ("amplifier", *provenance.LIBRARIES, "python")
    versions = ", ".join(f"{n} {source[n]}" for n in names if source.get(n))
    return f"{where}; {versions}" if versions else where


def report_markdown(traj: Trajectory, verdict: Verdict, plots: list[str],
                    budget: RunBudget | None = None) -> str:
    """``report.md``: the verdict in its first line, then tables, a reading guide, figures.

    Parameters
    ----------
    traj : Trajectory
        The run.
    verdict : Verdict
        Its verdict.
    plots : list of str
        File names of the figures, relative to the run folder (e.g. ``"storage.png"``).
    budget : RunBudget, optional
        Its energy budgets: each violation opens with the sentence naming its dominant
        drain and source, and a section gives the worst violation's and the whole run's.

    Returns
    -------
    str
        Markdown text ending with a newline.
    """
    main = verdict.main
    eb = verdict.energy_balance or {}
    tracking = verdict.tracking or {}
    solver = traj.solver or {}
    t = traj.columns.get("t", np.empty(0))
    n = len(t)
    span = (f"t = {_num(recording.read_block(t, 0, 1)[0], 's')} .. "
            f"{_num(recording.read_block(t, n - 1, n)[0], 's')}, {n} samples" if n else "no samples")
    lines = [_headline(traj, verdict), ""]
    if not verdict.trusted:
        lines += [f"> **Warning: this verdict is not trusted:** {verdict.trust_reason}.", ""]
    lines += _envelope_warning(traj)
    lines.append(f"Scenario `{traj.scenario}`, controller `{traj.controller}` (rho = {_num(traj.rho)}), "
                 f"{span}, status **{traj.status}**.")
    if traj.status == "incomplete":
        lines += ["", f"> **Simulation interrupted:** {traj.reason or 'interrupted'}. "
                      "The numbers below cover the part that was simulated."]
    elif traj.status != "ok":
        lines += ["", f"> **Simulation failed:** {traj.reason or 'unknown failure'}. "
                      "The numbers below cover the part that was simulated."]
    lines.append("")

    n_viol = len(main.violations)
    if n_viol:
        first = main.violations[0]
        worst = min(v["worst"] for v in main.violations)
        viol_text = (f"{n_viol} (first from t = {_num(first['t_start'], 's')} to "
                     f"{_num(first['t_end'], 's')}, worst margin overall {_num(worst, 'J')})")
    else:
        viol_text = "0"
    rows = [
        ("c2 = S(0)", _energy(main.c2, verdict)),
        ("min supplied", _energy(verdict.min_supplied, verdict)),
        ("min margin", f"{_energy(main.min_margin, verdict)} (tolerance {_num(verdict.tolerance, 'J')})"),
        ("max generation", _energy(main.max_generation, verdict)),
        ("violations", viol_text),
    ]
    for name, sv in verdict.storages.items():
        mark = " (monitor)" if name == verdict.storage else ""
        rows.append((f"verdict under {name}{mark}",
                     f"{_verdict_word(sv.passive)}: c2 = {_energy(sv.c2, verdict)}, "
                     f"min margin = {_energy(sv.min_margin, verdict)}, "
                     f"max generation = {_energy(sv.max_generation, verdict)}"))
    rows += [
        ("exergy residual (relative)", _num(eb.get("exergy_residual"), digits=3)),
        ("energy resolution", f"{_num(verdict.energy_resolution, 'J', 3)} (energies below it "
                              f"are shown as 0)"),
        ("heat destroyed", _energy(eb.get("heat_destroyed"), verdict)),
        ("flow exergy in", _energy(eb.get("flow_exergy_in"), verdict)),
        ("mechanical work out", _energy(eb.get("mechanical_work_out"), verdict)),
    ]
    if "friction_dissipated" in eb:
        rows.append(("friction dissipated", _energy(eb.get("friction_dissipated"), verdict)))
    rows += [
        ("force RMS error", _num(tracking.get("force_rms_error"), "N")),
        ("position RMS error", _num(tracking.get("position_rms_error"), "m")),
        ("air used", _num((verdict.air or {}).get("mass_used"), "kg")),
        *_derated_rows(traj),
        ("declared envelope", envelope_text(traj.envelope)),
        ("solver", f"{solver.get('method', 'n/a')}, "
                   f"{_num(solver.get('rhs_evaluations'))} right-hand-side evaluations, "
                   f"wall time {_num(solver.get('wall_time'), 's', 3)}"),
        ("source", _source_text(traj.source)),
    ]
    lines += ["## Key numbers", "", "| quantity | value |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in rows]
    lines.append("")

    if n_viol:
        by_start = {vb.t_start: vb for vb in (budget.violations if budget else [])}
        lines += [f"## Violations ({verdict.storage} storage)", ""]
        for i, v in enumerate(main.violations[:MAX_VIOLATION_ROWS], start=1):
            vb = by_start.get(v["t_start"])
            if vb is not None:
                lines.append(f"{i}. {vb.cause}")
        if by_start:
            lines.append("")
        lines += ["| # | t_start [s] | t_end [s] | worst margin [J] | dominant drain [J] |",
                  "|---|---|---|---|---|"]
        for i, v in enumerate(main.violations[:MAX_VIOLATION_ROWS], start=1):
            vb = by_start.get(v["t_start"])
            drain = "n/a"
            if vb is not None:
                dom = dominant(vb.budget)
                drain = "none" if dom["drain"] is None else f"{dom['drain']} {_num(dom['drain_J'], digits=4)}"
            lines.append(f"| {i} | {_num(v['t_start'])} | {_num(v['t_end'])} | {_num(v['worst'])} "
                         f"| {drain} |")
        if n_viol > MAX_VIOLATION_ROWS:
            lines += ["", f"... and {n_viol - MAX_VIOLATION_ROWS} more (all are listed in report.json)."]
        lines.append("")

    if budget is not None:
        lines += _budget_lines(verdict, budget)

    lines += [
        "## How to read this", "",
        "The amplifier is passive (P11) when the energy supplied to it by the human and the "
        "environment, `supplied(t)`, the integral of the supply rate `s = ((rho+1) Fh + Fe) v`, "
        "never drops below `-c2`: they may take out at most what was stored at the start. "
        "`c2 = S(0)` is the monitor's storage function at t = 0 (kinetic energy, plus the "
        "controller's own storage, plus the chamber's available work), and "
        "`margin(t) = supplied(t) + c2` must stay `>= -tolerance`; each interval where it does "
        "not is a violation. `max generation` is the largest rise of `S - supplied` over any "
        "interval, the energy the amplifier created in its worst episode (0 when `S` proves "
        "passivity along this run). Heat transfer only ever destroys exergy (`heat <= 0`), so "
        "the exergy books balance as `W_ex - W_ex(0) = mech + flow + heat`; the exergy residual "
        "is their relative closure error, and a verdict is only as trustworthy as it is small.",
        "",
    ]

    if plots:
        lines += ["## Figures", ""]
        for name in plots:
            name = Path(name).name
            title, caption = CAPTIONS.get(name, (Path(name).stem.replace("_", " "), ""))
            lines.append(f"![{title}]({name})")
            lines.append("")
            lines.append(f"*{title}.* {caption}".rstrip())
            lines.append("")
    return "\n".join(lines).rstrip("\n") + "\n"


# ---------------------------------------------------------------- the run folder


def write_run(folder: Path, traj: Trajectory, verdict: Verdict, scenario_yaml: str, *,
              overwrite: bool = True, plots: bool = True, ambient_p: float | None = None,
              supply_p: float | None = None, ambient_T: float | None = None,
              files: Mapping[str, Path] | None = None, timeseries_format: str = "csv",
              budget: RunBudget | None = None) -> Path:
    """Write a complete run folder atomically.

    ``timeseries.csv`` (or ``timeseries.parquet``), ``report.json``, ``report.md``, ``scenario.yaml``, the figures and
    the marker :data:`amplifier.output.MARKER` (kind ``run``) are written into a fresh
    hidden sibling ``.<name>.tmp-<pid>-<random>`` (:func:`amplifier.output.new_temporary`),
    which is then renamed to ``folder`` (:func:`amplifier.output.publish`). An existing
    ``folder`` (only one carrying the marker) is first renamed aside and deleted once the
    new one is in place, so ``folder`` is always either absent, the old run or the complete
    new run. SIGINT and SIGTERM are held while writing and delivered afterwards; the
    interrupt then raised carries ``written`` (the folder). The files and the folder are flushed to disk (``fsync``) before the rename,
    so a crash cannot leave truncated files under the final name either. On any error
    (including an interrupt) the temporary directory is removed and the error re-raised.
    A failed or interrupted run (``traj.status`` ``failed`` / ``incomplete``) is written
    the same way; long runs are streamed block by block and drawn from a thinned copy
    (:func:`amplifier.recording.thinned`, :meth:`amplifier.passivity.Verdict.thinned`).

    Parameters
    ----------
    folder : Path
        The run folder; its parents are created.
    traj : Trajectory
        The run.
    verdict : Verdict
        Its verdict.
    scenario_yaml : str
        The scenario as run, every default filled in, written verbatim.
    overwrite : bool
        Replace an existing ``folder`` that carries the marker; if False, an existing
        non-empty one raises. A missing or empty ``folder`` is claimed by the rename.
    plots : bool
        Draw the PNGs (:func:`amplifier.plots.run_figures`).
    ambient_p, supply_p : float, optional
        Reference pressures for the chamber figure, Pa absolute.
    ambient_T : float, optional
        Ambient temperature for the chamber figure, K.
    files : mapping, optional
        Files copied into the folder, ``{relative name: source}`` (the scenario's tables,
        :func:`amplifier.scenario.table_files`).
    timeseries_format : {"csv", "parquet"}
        ``timeseries.csv`` (:func:`write_csv`) or ``timeseries.parquet``
        (:func:`write_parquet`, needs pyarrow).
    budget : RunBudget, optional
        The run's energy budgets (:func:`amplifier.budget.of_trajectory`, with the series
        of the plotted samples for the margin figure): written into ``report.json`` and
        ``report.md``, drawn as ``budget.png``.

    Returns
    -------
    Path
        ``folder``.

    Raises
    ------
    FileExistsError
        If ``folder`` exists and is not empty, and ``overwrite`` is False or it carries no
        marker (``folder`` is left untouched; :class:`amplifier.output.OutputTaken` when it
        appeared while writing).
    """
    folder = Path(folder)
    if not overwrite and os.path.lexists(folder) and not _empty_dir(folder):
        raise FileExistsError(f"{folder}: run folder exists (not overwriting)")
    written = False
    try:
        with output.naming(folder), output.deferred_signals():  # a late signal waits
            tmp = output.new_temporary(folder)
            try:
                series = timeseries_columns(traj, verdict)
                if timeseries_format == "parquet":
                    write_parquet(tmp / "timeseries.parquet", series)
                else:
                    write_csv(tmp / "timeseries.csv", series)
                (tmp / "report.json").write_text(_dumps(report_dict(traj, verdict, budget)),
                                                 encoding="utf-8")
                (tmp / "scenario.yaml").write_text(scenario_yaml, encoding="utf-8")
                for rel, src in (files or {}).items():  # the tables the scenario reads
                    (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(src, tmp / rel)
                names: list[str] = []
                if plots and traj.n >= 2:
                    step = recording.plot_step(traj.n)
                    thin_traj = recording.thinned(traj, step)
                    thin_verdict = verdict.thinned(step, traj.n)
                    figures = plots_module().run_figures(thin_traj, thin_verdict,
                                                         ambient_p=ambient_p, supply_p=supply_p,
                                                         ambient_T=ambient_T, budget=budget)
                    names = [save_figure(fig, tmp / name).name for name, fig in figures.items()]
                (tmp / "report.md").write_text(report_markdown(traj, verdict, names, budget),
                                               encoding="utf-8")
                output.write_marker(tmp, "run")
                output.fsync_tree(tmp)              # on disk before it gets its name
                output.publish(tmp, folder, overwrite=overwrite)
                written = True
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
    except KeyboardInterrupt as exc:  # delivered after the write: say it was written
        if written:
            output.signal_after_write(exc, folder, "finished run" if traj.status == "ok"
                                      else f"{traj.status} run")
        raise
    return folder


def _empty_dir(path: Path) -> bool:
    try:
        return path.is_dir() and not path.is_symlink() and not os.listdir(path)
    except OSError:
        return False
