"""``hpa compare``: one scenario, several controllers, one comparison folder (CONTRACT.md)."""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from amplifier import report, runner, scenario


def folder_names(configs) -> list[str]:
    """Sub-folder name of each controller: its type, with ``-2``, ``-3`` ... for repeats."""
    seen: dict[str, int] = {}
    names = []
    for cfg in configs:
        seen[cfg.type] = seen.get(cfg.type, 0) + 1
        names.append(cfg.type if seen[cfg.type] == 1 else f"{cfg.type}-{seen[cfg.type]}")
    return names


def comparison_row(label: str, result: runner.RunResult) -> dict:
    """The comparison row of CONTRACT.md for one controller (energies J, forces N, kg)."""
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
        "diagnostics": tr.diagnostics,
    }


def _one(args):
    s, cfg, out = args
    return runner.run(scenario.with_controller(s, cfg), out, overwrite=True)


def compare(s, configs, out: Path, jobs: int = 0):
    """Run ``s`` once per controller config, in parallel; write the comparison to ``out``.

    Returns ``(rows, folder)``. Each controller's run folder is ``out/<name>``.
    """
    out = Path(out)
    names = folder_names(configs)
    tasks = [(s, cfg, out / name) for cfg, name in zip(configs, names)]
    jobs = jobs or min(len(tasks), os.cpu_count() or 1)
    if jobs > 1 and len(tasks) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            results = list(pool.map(_one, tasks))
    else:
        results = [_one(t) for t in tasks]
    rows = [comparison_row(n, r) for n, r in zip(names, results)]
    for row, cfg in zip(rows, configs):  # a wrapper's row names what it wraps
        inner = getattr(cfg, "inner", None)
        row["inner"] = getattr(inner, "type", None)
    out.mkdir(parents=True, exist_ok=True)
    report.write_json_atomic(out / "comparison.json", report.jsonable({"scenario": s.name, "controllers": rows}))
    figure = report.plots_module().plot_comparison(
        [(n, r.trajectory, r.verdict) for n, r in zip(names, results)])
    plots = [report.save_figure(figure, out / "comparison.png")]
    report.write_text_atomic(out / "comparison.md", comparison_markdown(s.name, rows, [p.name for p in plots]))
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
     "function; below 0 the human and the environment took out more than `c2`"),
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
)
"""The columns of the table in ``comparison.md`` and what each means (written under it)."""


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
             "| extracted J | force RMS N | position RMS mm | air g | heat destroyed J |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        st = r["storages"]
        pos = None if r["position_rms_error"] is None else 1e3 * r["position_rms_error"]
        label = r["controller"] + (f" ({r['inner']})" if r.get("inner") else "")
        lines.append(" | ".join([
            f"| {label}", r["status"], _fmt(st["exergy"]["passive"]),
            _fmt(st["adiabatic"]["passive"]), _fmt(st["isothermal"]["passive"]),
            _fmt(r["min_margin"]), _fmt(r["first_violation"]), _fmt(r["energy_extracted"]),
            _fmt(r["force_rms_error"]), _fmt(pos), _fmt(1e3 * r["air_mass_used"]),
            _fmt(r["heat_destroyed"]) + " |"]))
    lines += [""] + [f"- **{name}**: {meaning}" for name, meaning in COLUMN_DEFINITIONS]
    failed = [r for r in rows if r["status"] != "ok"]
    for r in failed:
        lines += ["", f"- `{r['controller']}` failed: {r['reason']}"]
    lines += ["", "Each controller's run folder (report, time series, plots) is the sub-folder of "
              "its name.", ""]
    for p in plots:
        lines += [f"![{p}]({p})", ""]
    return "\n".join(lines)


# ``amplifier.compare(...)`` is the Python API's function (docs/reference.md): this module,
# which Python binds to that name on import, is made callable as it.
from amplifier import api as _api  # noqa: E402

_api.make_callable(__name__, _api.compare)
