"""``sweep.md`` with ``verdict.png`` and ``margin.png``: maps of the verdict and the margin
(heat maps over two axes, lines over one, scatter of the first two otherwise)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from amplifier.sweeps.axes import Axis, _fmt, count_variants
from amplifier.sweeps.results import read_results
from amplifier.sweeps.variant import Context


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
    from amplifier import report

    return report.write_text_atomic(out / "sweep.md", "\n".join(lines) + "\n")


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
