"""The figures of Durbha & Li (2012), regenerated (docs/physics.md §4, §7).

:func:`make_all` writes, as PNG and SVG, with an ``index.md`` that captions each:

- ``fig3_pv_hot``, ``fig4_pv_cold``: pressure-volume diagrams of a closed chamber above
  and below ambient temperature. The optimal process (adiabatic to ``T0``, then isothermal
  at ``T0`` to the dead state, Theorem 1) against the alternatives: adiabatic only (the
  paper's purple line: the adiabat continued past ``T0`` to force equilibrium) and
  isothermal only at the current temperature. The paths are walked numerically with the
  chamber ODE (:func:`amplifier.paper.optimal.walk`); the shaded area between the optimal
  path and the atmosphere line ``F0/A1`` is its work, and every legend entry prints the
  work of its path, numeric and closed form (docs/physics.md §7).
- ``fig5_phase``: the phase plot of the optimal process, position against temperature,
  from a grid of start states to the dead state: the optimal-control solutions of
  :func:`amplifier.paper.optimal.theorem1_grid` (nodes) over the analytic adiabats.
- ``fig6_temperature``, ``fig7_storage``: the paper's sinusoidal task
  (``scenarios/paper-sinusoid.yaml``, simulated by :func:`amplifier.simulation.simulate`): the
  chamber temperature, and the exergy against the adiabatic storage along it.
- ``theorem1.csv``/``theorem1.json`` and a table in ``index.md``: optimal-control work vs
  the closed-form exergy on a grid of start states, with the relative errors.
- ``fig5_phase_double``, ``theorem1_double.csv``/``theorem1_double.json`` and a section in
  ``index.md``: Theorem 1 for two chambers (beyond the paper, docs/physics.md §10): the
  optimal processes of a closed double-acting actuator (:mod:`amplifier.paper.optimal2`)
  and their gap to the joint exergy ``W_ex2``.

Figures use the matplotlib object API on the Agg canvas (no pyplot state).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from amplifier.paper import optimal, optimal2

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "paper-sinusoid.yaml"
"""The paper's task (Figures 6, 7) and the actuator of Figures 3-5: the bundled scenario
(package data, :mod:`amplifier.bundled`)."""


def _figure(w: float = 7.0, h: float = 5.0) -> Figure:
    fig = Figure(figsize=(w, h), constrained_layout=True)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, out: Path, stem: str) -> list[Path]:
    paths = []
    for ext in ("png", "svg"):
        p = out / f"{stem}.{ext}"
        kw = {"dpi": 120} if ext == "png" else {"metadata": {"Date": None}}
        fig.savefig(p, **kw)
        paths.append(p)
    return paths


def paper_chamber(s=None, p: float = 3.0e5, x: float = 0.05) -> optimal.ClosedChamber:
    """The closed chamber of the paper's actuator holding air at ``p`` Pa, ``T0``, ``x`` m.

    Bore, dead length, gas and ambient come from scenario ``s`` (default: the paper's).
    """
    if s is None:
        from amplifier import scenario

        s = scenario.load(SCENARIO)
    A1 = math.pi * s.actuator.bore ** 2 / 4.0
    Ap = A1 if s.actuator.atmosphere_area is None else s.actuator.atmosphere_area
    return optimal.ClosedChamber.at(p, s.ambient.T, x, A1=A1, L0=s.actuator.dead_length,
                                    patm=s.ambient.p, T0=s.ambient.T, Ap=Ap, R=s.gas.R,
                                    gamma=s.gas.gamma)


# ------------------------------------------------------------------ Figures 3 and 4


def pv_figure(ch: optimal.ClosedChamber, T: float, x: float, title: str) -> tuple[Figure, dict]:
    """Pressure-volume diagram of the processes from ``(T, x)`` (Figures 3, 4).

    Returns the figure and ``{process: (numeric work J, closed-form work J)}``.
    """
    fig = _figure(7.5, 5.2)
    ax = fig.add_subplot()
    to_cm3 = 1e6
    patm_line = ch.F0 / ch.A1
    works = {}
    opt = optimal.walk(ch, T, x, "optimal")
    adb = optimal.walk(ch, T, x, "adiabatic")
    iso = optimal.walk(ch, T, x, "isothermal")
    x1, w1 = optimal.adiabat_to_ambient(ch, T, x)
    w2 = optimal.isotherm_to_dead(ch, x1)
    works["optimal"] = (opt.work, float(ch.exergy(T, x)))
    works["adiabatic"] = (adb.work, float(ch.adiabatic(T, x)))
    works["isothermal"] = (iso.work, float(ch.isothermal(T, x)))
    works["legs"] = (w1, w2)

    def pv(w):
        return ch.volume(w.x) * to_cm3, ch.pressure(w.T, w.x) / 1e5

    k = opt.legs[1][1]
    V, P = pv(opt)
    ax.fill_between(V, P, patm_line / 1e5, color="tab:red", alpha=0.12,
                    label="area between optimal path and atmosphere = W_ex")
    ax.plot(V[:k + 1], P[:k + 1], color="tab:red", lw=2.2,
            label=f"adiabatic to T0 (W1 = {w1:.4g} J)")
    ax.plot(V[k:], P[k:], color="tab:blue", lw=2.2,
            label=f"then isothermal at T0 (W2 = {w2:.4g} J): total {opt.work:.5g} J "
                  f"(W_ex = {works['optimal'][1]:.5g} J)")
    Va, Pa = pv(adb)
    ax.plot(Va, Pa, color="tab:purple", ls="--", lw=1.6,
            label=f"adiabatic only, past T0: {adb.work:.5g} J (W_adb = {works['adiabatic'][1]:.5g} J)")
    Vi, Pi = pv(iso)
    ax.plot(Vi, Pi, color="tab:green", ls=":", lw=1.8,
            label=f"isothermal only at {T:.0f} K: {iso.work:.5g} J (W_iso = {works['isothermal'][1]:.5g} J)")
    ax.axhline(patm_line / 1e5, color="k", lw=0.8)
    ax.annotate("atmosphere F0/A1", (Vi.min() if Vi.min() < V.min() else V.min(), patm_line / 1e5),
                xytext=(0, -12), textcoords="offset points", fontsize=8)
    marks = [("V0", ch.volume(x), ch.pressure(T, x)), ("V1", ch.volume(x1), ch.pressure(ch.T0, x1)),
             ("Vbar (dead state)", ch.volume(ch.x_dead), ch.F0 / ch.A1)]
    for name, Vm, Pm in marks:
        ax.plot(Vm * to_cm3, Pm / 1e5, "ko", ms=4)
        ax.annotate(name, (Vm * to_cm3, Pm / 1e5), xytext=(5, 5), textcoords="offset points",
                    fontsize=9)
    ax.set_xlabel("chamber volume V [cm^3]")
    ax.set_ylabel("pressure P [bar, absolute]")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7.5, loc="upper right")
    ax.grid(True, alpha=0.3)
    return fig, works


# ---------------------------------------------------------------------- Figure 5


def phase_figure(ch: optimal.ClosedChamber, results: list) -> Figure:
    """Position against temperature of the optimal processes (Figure 5)."""
    fig = _figure(7.0, 5.0)
    ax = fig.add_subplot()
    xb, T0 = ch.x_dead, ch.T0
    for r in results:
        # the analytic adiabat from the start state to T0 (docs/physics.md §7, the paper's Eq. 50)
        x1, _ = optimal.adiabat_to_ambient(ch, r.T_start, r.x_start)
        L = np.linspace(ch.L0 + r.x_start, ch.L0 + x1, 100)
        TT = r.T_start * ((ch.L0 + r.x_start) / L) ** (ch.gamma - 1.0)
        ax.plot(L - ch.L0 - xb, TT - T0, color="0.6", lw=3.0, alpha=0.4, zorder=0)
        if r.replay_x is not None:
            line, = ax.plot(r.replay_x - xb, r.replay_T - T0, "-", lw=1.2)
            ax.plot(r.x - xb, r.T - T0, ".", ms=4, color=line.get_color())
        else:
            ax.plot(r.x - xb, r.T - T0, ".-", ms=4)
        ax.plot(r.x[0] - xb, r.T[0] - T0, "ks", ms=4)
    ax.plot(0.0, 0.0, "r*", ms=12, label="dead state (x = xbar, T = T0)")
    ax.axhline(0.0, color="tab:blue", lw=0.8, label="isotherm T = T0")
    ax.plot([], [], color="0.6", lw=3.0, alpha=0.4, label="adiabat of each start state (closed form)")
    ax.plot([], [], "k.-", lw=1.2, label="optimal schedule replayed with the chamber ODE (dots: nodes)")
    ax.plot([], [], "ks", ms=4, label="start states")
    ax.set_xlabel("x - xbar [m]")
    ax.set_ylabel("T - T0 [K]")
    ax.set_title("Optimal processes (numerical optimal control, nodes): adiabatic to T0, "
                 "then isothermal", fontsize=9.5)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    lo = min(float(np.min(r.T)) for r in results) - T0
    hi = max(float(np.max(r.T)) for r in results) - T0
    ax.set_ylim(lo - 5, hi + 5)
    return fig


# ------------------------------------------------------------------ Figures 6 and 7


def simulate_task(path: Path | None = None, duration: float | None = None):
    """Simulate the paper's task; returns ``(scenario, Trajectory)``."""
    from amplifier import scenario, simulation

    over = [] if duration is None else [f"simulation.duration={duration}"]
    s = scenario.load(path or SCENARIO, over)
    return s, simulation.simulate(s)


def temperature_figure(s, tr) -> Figure:
    """Chamber temperature along the sinusoidal task (Figure 6)."""
    c = tr.columns
    fig = _figure(7.0, 5.0)
    ax1, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
    ax1.plot(c["t"], c["T"], label="chamber air T")
    ax1.axhline(s.ambient.T, color="k", lw=0.8, ls="--", label=f"ambient T0 = {s.ambient.T:g} K")
    ax1.set_ylabel("temperature [K]")
    ax1.legend(fontsize=8)
    ax1.grid(True, alpha=0.3)
    ax1.set_title(f"{s.name}: temperature along the sinusoidal task "
                  f"(heat transfer {s.actuator.heat_transfer.model})", fontsize=10)
    ax2.plot(c["t"], c["x"], color="tab:gray", label="x")
    if "x_ref" in c:
        ax2.plot(c["t"], c["x_ref"], color="tab:orange", ls=":", label="human's motion x_d")
    ax2.set_ylabel("position [m]")
    ax2.set_xlabel("time [s]")
    ax2.legend(fontsize=8)
    ax2.grid(True, alpha=0.3)
    return fig


def storage_figure(s, tr) -> Figure:
    """Exergy against the adiabatic storage along the task (Figure 7)."""
    c = tr.columns
    fig = _figure(7.0, 4.5)
    ax = fig.add_subplot()
    ax.plot(c["t"], c["W_ex"], label="exergy W_ex (optimised model, Theorem 1)")
    ax.plot(c["t"], c["W_adb"], ls="--", label="adiabatic storage W_adb (non-optimised)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("storage function [J]")
    ax.set_title(f"{s.name}: W_ex >= W_adb >= 0 along the task "
                 f"(min W_ex - W_adb = {float(np.min(c['W_ex'] - c['W_adb'])):.3g} J)",
                 fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    return fig


# ------------------------------------------------------------------------- table


def theorem1_rows(ch: optimal.ClosedChamber, fast: bool = False):
    """The Theorem-1 check on the default grid: ``(results, rows)``."""
    res = optimal.theorem1_grid(ch, fast=fast)
    return res, [r.row() for r in res]


def _table_md(rows: list[dict]) -> str:
    head = ("| T/T0 | (L0+x)/Lbar | T K | x m | W_ex J | W_opt J | rel. error | replay J | "
            "replay rel. error | adiabatic then isothermal | adiabatic leg | N | SLSQP ok |")
    lines = [head, "|" + "---|" * 13]
    for r in rows:
        lines.append(f"| {r['T/T0']:.3g} | {r['l0']:.3g} | {r['T']:.2f} | {r['x']:.4f} | "
                     f"{r['W_ex']:.6g} | {r['W_opt']:.6g} | {r['rel_error']:.2e} | "
                     f"{r['W_replay']:.6g} | {r['replay_rel_error']:.2e} | "
                     f"{'yes' if r['structure'] else 'NO'} | {r['direction']} | {r['N']} | "
                     f"{'yes' if r['success'] else 'stalled'} |")
    return "\n".join(lines)


# ----------------------------------------------------- Theorem 1 for two chambers


def phase_figure_double(pair: optimal2.ClosedPair, ladders: list) -> Figure:
    """Position against both chambers' temperatures along the optimal processes of the
    closed double-acting actuator (like Figure 5; docs/physics.md §10)."""
    fig = _figure(11.0, 5.0)
    axes = fig.subplots(1, 2, sharey=False)
    xb, T0 = pair.x_dead, pair.T0
    for L in ladders:
        r = L.result
        ls = "--" if not L.analytic["reversible"] else "-"
        for ax, TT, Tn, Ts in ((axes[0], r.replay_T1, r.T1, r.T1_start),
                               (axes[1], r.replay_T2, r.T2, r.T2_start)):
            line, = ax.plot(r.replay_x - xb, TT - T0, ls, lw=1.1)
            ax.plot(r.x - xb, Tn - T0, ".", ms=3.5, color=line.get_color())
            ax.plot(r.x_start - xb, Ts - T0, "ks", ms=3.5)
    for i, ax in enumerate(axes, 1):
        ax.plot(0.0, 0.0, "r*", ms=12, label="dead state (x = xbar, T1 = T2 = T0)")
        ax.axhline(0.0, color="tab:blue", lw=0.8, label=f"T{i} = T0")
        for xs in (0.0, pair.stroke):
            ax.axvline(xs - xb, color="k", lw=1.0, ls=":")
        ax.plot([], [], "k-", lw=1.1, label="optimal schedule, replayed (dots: nodes)")
        ax.plot([], [], "k--", lw=1.1, label="start beyond an adiabat's reach (structural gap)")
        ax.plot([], [], "ks", ms=3.5, label="start states")
        ax.set_xlabel("x - xbar [m] (dotted: end stops)")
        ax.set_ylabel(f"T{i} - T0 [K] (chamber {i}, {'cap' if i == 1 else 'rod'} side)")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle("Theorem 1 for two chambers: optimal processes of a closed double-acting "
                 "actuator (numerical optimal control)", fontsize=10)
    return fig


def _table_double_md(rows: list[dict]) -> str:
    lams = sorted(k for k in rows[0] if k.startswith("gap_L"))
    head = ("| T1/T0 | T2/T0 | x m | force N | W_ex2 J | W_opt J | gap | replay gap | "
            + " | ".join(f"gap Lambda=1e{k[5:]}" for k in lams)
            + " | gap Lambda->inf | analytic gap | naive-start gap | process |")
    lines = [head, "|" + "---|" * (12 + len(lams))]
    for r in rows:
        lines.append(f"| {r['T1/T0']:.3g} | {r['T2/T0']:.3g} | {r['x']:.3f} | {r['force']:.1f} | "
                     f"{r['W_ex2']:.5g} | {r['W_opt']:.5g} | {r['gap']:.2e} | "
                     f"{r['replay_gap']:.2e} | "
                     + " | ".join(f"{r[k]:.2e}" for k in lams)
                     + f" | {r['gap_inf']:.2e} | {r['analytic_gap']:.2e} | "
                     f"{r.get('gap_naive', float('nan')):.2e} | {r['process']} |")
    return "\n".join(lines)


def theorem1_double(out: Path, fast: bool = False, ladders=None, jobs: int = 1,
                    progress=None) -> tuple[list[Path], str]:
    """Solve (or take ``ladders``) and write ``fig5_phase_double``, ``theorem1_double.csv``
    and ``.json``; returns the paths and the ``index.md`` section. ``jobs`` processes solve
    the start states (:func:`amplifier.paper.optimal2.theorem1_double_grid`; the files are
    the same whatever ``jobs``, but for the ``wall_time`` column), ``progress(finished,
    total)`` is called after each."""
    if ladders is None:
        pair, ladders = optimal2.theorem1_double_grid(fast=fast, jobs=jobs, progress=progress)
    else:
        pair = ladders[0].result.pair
    rows = [L.row() for L in ladders]
    paths = _save(phase_figure_double(pair, ladders), out, "fig5_phase_double")
    with (out / "theorem1_double.csv").open("w", newline="", encoding="utf-8") as f:
        wr = csv.DictWriter(f, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    settings = dict(optimal2.FAST if fast else optimal2.FULL)
    settings["thermal_numbers"] = list(settings["thermal_numbers"])
    settings["inits"] = list(settings["inits"])
    worst_replay = max(abs(r["replay_vs_opt"]) for r in rows)
    (out / "theorem1_double.json").write_text(json.dumps({
        "pair": {"m1": pair.m1, "m2": pair.m2, "R": pair.R, "gamma": pair.gamma,
                 "T0": pair.T0, "patm": pair.patm, "A1": pair.A1, "Ar": pair.Ar,
                 "L1": pair.L1, "L2": pair.L2, "stroke": pair.stroke, "xbar": pair.x_dead},
        "settings": settings, "reported_thermal_number": optimal2.DEFAULT_THERMAL_NUMBER,
        "rows": rows, "worst_replay_vs_opt": worst_replay,
        "max_gap_reversible": max((r["gap"] for r in rows if not r["structural"]), default=None),
        }, indent=2) + "\n", encoding="utf-8")
    paths += [out / "theorem1_double.csv", out / "theorem1_double.json"]
    n_struct = sum(r["structural"] for r in rows)
    text = "\n".join([
        "## Theorem 1 for two chambers (beyond the paper)", "",
        "![fig5_phase_double](fig5_phase_double.png)", "",
        f"Maximal work of a closed double-acting actuator (bore {2 * math.sqrt(pair.A1 / math.pi):.3g} m, "
        f"rod {2 * math.sqrt(pair.Ar / math.pi):.3g} m, stroke {pair.stroke:g} m, "
        f"{pair.m1 * 1e3:.4g} g and {pair.m2 * 1e3:.4g} g of air, dead state xbar = "
        f"{pair.x_dead:.4f} m) by direct transcription and SLSQP (amplifier.paper.optimal2, "
        f"N = {settings['N']}, a continuation over Lambda = Kh_max t_max/((m1+m2) R) in "
        f"{settings['thermal_numbers']}, from the guesses {settings['inits']}; the reported "
        f"solution is at Lambda = {optimal2.DEFAULT_THERMAL_NUMBER:g}), against the joint "
        f"exergy W_ex2 (docs/physics.md §10). Left: chamber 1, right: chamber 2, position "
        f"against temperature; dashed: the {n_struct} start states whose adiabat cannot "
        f"reach T0 inside the stroke. 'gap' = (W_ex2 - W)/W_ex2 (never negative: the "
        f"transcription obeys the two-chamber Gouy-Stodola identity exactly); 'analytic gap': "
        f"the semi-analytic maximum as Kh_max -> inf (isochoric heat at the end stop for a "
        f"chamber whose x* lies beyond it, optimal2.available_work); 'gap Lambda->inf': "
        f"g_inf of g_inf + c/Lambda through the two highest Lambda. 'replay gap': the optimal "
        f"schedule re-integrated with the chamber ODEs (largest |replay - optimum|/W_ex2: "
        f"{worst_replay:.2e}). 'process': the legs (which chamber exchanges heat, * = away "
        f"from T0) with the positions in m. "
        f"Files: [theorem1_double.csv](theorem1_double.csv), "
        f"[theorem1_double.json](theorem1_double.json), [fig5_phase_double.png]"
        f"(fig5_phase_double.png), [fig5_phase_double.svg](fig5_phase_double.svg).", "",
        _table_double_md(rows), ""])
    return paths, text


# ------------------------------------------------------------------------ make_all


def make_all(out_dir, fast: bool = False, scenario_path: Path | None = None,
             stage=None, jobs: int = 1) -> list[Path]:
    """Regenerate the paper's figures and the Theorem-1 table into ``out_dir``.

    Parameters
    ----------
    out_dir : path
        Created if missing.
    fast : bool
        Fewer start states, N = 12 and a 2 s task (for tests): a few seconds.
    scenario_path : Path, optional
        The task of Figures 6-7 and the actuator of Figures 3-5 (default: the paper's).
    stage : callable, optional
        Called with a short text as each step starts (progress, :mod:`amplifier.progress`).
    jobs : int
        Processes for the independent start states of the two-chamber table (0: one per
        core, 1: this process alone); the files do not depend on it (but for timings).

    Returns
    -------
    list of Path
        Every file written, ``index.md`` last.
    """
    from amplifier import scenario

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    s = scenario.load(scenario_path or SCENARIO)
    ch = paper_chamber(s)
    paths: list[Path] = []
    captions: list[tuple[str, str]] = []

    stage = stage or (lambda text: None)
    # Figures 3, 4: one chamber state above, one below ambient
    stage("figures 3-4 (p-V diagrams)")
    T0 = ch.T0
    hot = optimal.ClosedChamber.at(3.0e5, 1.2 * T0, 0.03, A1=ch.A1, L0=ch.L0, patm=ch.F0 / ch.A1,
                                   T0=T0, R=ch.R, gamma=ch.gamma)
    cold = optimal.ClosedChamber.at(1.3e5, 0.82 * T0, 0.08, A1=ch.A1, L0=ch.L0, patm=ch.F0 / ch.A1,
                                    T0=T0, R=ch.R, gamma=ch.gamma)
    for stem, c, T, x, what in (("fig3_pv_hot", hot, 1.2 * T0, 0.03, "above"),
                                ("fig4_pv_cold", cold, 0.82 * T0, 0.08, "below")):
        fig, w = pv_figure(c, T, x, f"Figure {3 if what == 'above' else 4}: chamber {what} "
                                    f"ambient ({T:.1f} K, T0 = {T0:g} K, m = {c.m * 1e3:.4g} g)")
        paths += _save(fig, out, stem)
        direction = "expands" if what == "above" else "is compressed"
        captions.append((stem, (
            f"Pressure-volume diagram of a closed chamber {what} ambient temperature "
            f"(T = {T:.1f} K, x = {x} m, bore {2 * math.sqrt(c.A1 / math.pi):.3g} m, L0 = {c.L0} m). "
            f"Optimal process (Theorem 1): the gas {direction} adiabatically from V0 until it "
            f"reaches T0 at V1 (red), then follows the T0 isotherm to the dead state Vbar (blue). "
            f"The signed area between that path and the atmosphere line F0/A1 is the work "
            f"delivered net of the atmosphere: {w['optimal'][0]:.6g} J walked numerically, "
            f"W_ex = {w['optimal'][1]:.6g} J in closed form. Alternatives: adiabatic only, past "
            f"T0 to force equilibrium (purple, the paper's purple line) {w['adiabatic'][0]:.6g} J "
            f"(W_adb {w['adiabatic'][1]:.6g} J); isothermal only at the current temperature "
            f"(green) {w['isothermal'][0]:.6g} J (W_iso {w['isothermal'][1]:.6g} J). The "
            f"isothermal-only path ends at force but not thermal equilibrium (T != T0), so it "
            f"is not a candidate for the maximum over processes that end at the dead state (and "
            f"above ambient it would need heat from a source hotter than the ambient).")))

    # Theorem 1 table and Figure 5
    stage("Theorem 1 check and figure 5 (optimal control)")
    results, rows = theorem1_rows(ch, fast)
    fig = phase_figure(ch, results)
    paths += _save(fig, out, "fig5_phase")
    worst = max(max(abs(r["rel_error"]), abs(r["replay_rel_error"])) for r in rows)
    captions.append(("fig5_phase", (
        f"Phase plot of the optimal process (the paper's Figure 5): position against temperature "
        f"relative to the dead state, for {len(results)} start states of {ch.m * 1e3:.4g} g of air "
        f"(the solutions of the numerical optimal-control problem, N = {rows[0]['N']} intervals, "
        f"replayed with the chamber ODE, dots at the nodes; grey: the closed-form adiabat of "
        f"each start state). Above ambient the gas first expands along its "
        f"adiabat, below ambient it is first compressed, until T = T0; then it moves along "
        f"T = T0 to the dead state. Largest relative error of the optimal work against W_ex: "
        f"{worst:.2e}.")))
    with (out / "theorem1.csv").open("w", newline="", encoding="utf-8") as f:
        wr = csv.DictWriter(f, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    (out / "theorem1.json").write_text(json.dumps({
        "chamber": {"m": ch.m, "R": ch.R, "gamma": ch.gamma, "T0": ch.T0, "F0": ch.F0,
                    "L0": ch.L0, "A1": ch.A1, "dead_length": ch.dead_length},
        "thermal_number": optimal.DEFAULT_THERMAL_NUMBER, "rows": rows,
        "worst_rel_error": worst}, indent=2) + "\n", encoding="utf-8")
    paths += [out / "theorem1.csv", out / "theorem1.json"]

    # Theorem 1 for two chambers (beyond the paper)
    what = "Theorem 1 for two chambers (optimal control)"
    stage(what)
    p2, double_text = theorem1_double(
        out, fast, jobs=jobs,
        progress=lambda k, n: stage(f"{what}: {k}/{n} start states"))
    paths += p2

    # Figures 6, 7
    stage("figures 6-7 (simulating the task)")
    s_task, tr = simulate_task(scenario_path, duration=2.0 if fast else None)
    fig = temperature_figure(s_task, tr)
    paths += _save(fig, out, "fig6_temperature")
    c = tr.columns
    captions.append(("fig6_temperature", (
        f"Temperature of the chamber air along the paper's sinusoidal task ({s_task.name}: "
        f"{s_task.description.strip() if s_task.description else ''} simulated for "
        f"{c['t'][-1]:g} s, status {tr.status}). T swings between {float(np.min(c['T'])):.2f} "
        f"and {float(np.max(c['T'])):.2f} K around T0 = {s_task.ambient.T:g} K: compression "
        f"heats the gas, expansion cools it, the wall pulls it back to T0.")))
    fig = storage_figure(s_task, tr)
    paths += _save(fig, out, "fig7_storage")
    captions.append(("fig7_storage", (
        f"Exergy W_ex (the storage function of Theorem 1) against the adiabatic storage W_adb "
        f"along the same task. Both stay positive (min W_ex = {float(np.min(c['W_ex'])):.4g} J, "
        f"min W_adb = {float(np.min(c['W_adb'])):.4g} J) and W_ex >= W_adb throughout "
        f"(min difference {float(np.min(c['W_ex'] - c['W_adb'])):.3g} J), as in the paper's "
        f"Figure 7: a controller shown passive with W_ex is passive for the adiabatic model too.")))

    # index
    lines = ["# Durbha & Li (2012), regenerated", "",
             "Made by `hpa paper`" + (" --fast" if fast else "") + " (amplifier.paper.figures). "
             "Equations: docs/physics.md §4 (chamber), §7 (storage functions).", ""]
    for stem, cap in captions:
        lines += [f"## {stem}", "", f"![{stem}]({stem}.png)", "", cap, "",
                  f"Files: [{stem}.png]({stem}.png), [{stem}.svg]({stem}.svg)", ""]
    lines += ["## Theorem 1 check", "",
              f"Maximal work of a closed chamber ({ch.m * 1e3:.4g} g of air, dead state "
              f"xbar = {ch.x_dead:.4f} m) by direct transcription and SLSQP "
              f"(amplifier.paper.optimal, thermal number Kh_max t_max/(m R) = "
              f"{optimal.DEFAULT_THERMAL_NUMBER:g}), against the closed-form exergy W_ex "
              f"(docs/physics.md §7). 'replay': the optimal schedule re-integrated with the chamber "
              f"ODE (Radau). Largest relative error: {worst:.2e} (tolerance 1e-3). "
              f"Files: [theorem1.csv](theorem1.csv), [theorem1.json](theorem1.json).", "",
              _table_md(rows), "", double_text]
    idx = out / "index.md"
    idx.write_text("\n".join(lines), encoding="utf-8")
    paths.append(idx)
    return paths
