"""Figures of a run folder and of a comparison folder (CONTRACT.md, "The run folder").

Everything is drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas, never
through pyplot's global figure manager, so the module is headless, leaves no figure open
and touches no ``rcParams``. Lines are decimated for drawing only (a min/max envelope of
about :data:`MAX_POINTS` points per line, so peaks survive); the CSV keeps every sample.

Units on the figures: time in s, position in m, forces in N, pressure in bar (absolute),
temperature in K, mass flow in g/s, energies in J.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Iterable, Sequence

import matplotlib

if "matplotlib.pyplot" not in sys.modules:  # headless unless the user already chose pyplot
    matplotlib.use("Agg")

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from amplifier.trajectory import Trajectory

MAX_POINTS = 4000
"""Points drawn per line at most (min/max envelope decimation)."""

DPI = 120
"""Resolution of the PNGs, dots per inch."""

_VIOLATION_COLOR = "tab:red"


# ---------------------------------------------------------------- helpers


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS
             ) -> tuple[np.ndarray, np.ndarray]:
    """Thin a line to at most about ``max_points`` points for drawing, keeping its envelope.

    The samples are cut into ``max_points // 2`` consecutive buckets; each bucket keeps its
    minimum and its maximum, in time order, so spikes and extremes stay visible.

    Parameters
    ----------
    t, y : ndarray
        Abscissa (any unit, usually s) and ordinate, same length.
    max_points : int
        Upper bound on the points kept (roughly; at least 4).

    Returns
    -------
    t, y : ndarray
        The kept samples (views or copies); unchanged when already short enough.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    n = len(t)
    if n <= max_points:
        return t, y
    buckets = max(2, max_points // 2)
    size = -(-n // buckets)                      # ceil
    pad = buckets * size - n
    yp = np.concatenate([y, np.full(pad, y[-1])]) if pad else y
    blocks = yp.reshape(buckets, size)
    base = np.arange(buckets) * size
    with np.errstate(invalid="ignore"):
        i_min = base + np.argmin(blocks, axis=1)
        i_max = base + np.argmax(blocks, axis=1)
    idx = np.empty(2 * buckets, dtype=np.intp)
    idx[0::2] = np.minimum(i_min, i_max)
    idx[1::2] = np.maximum(i_min, i_max)
    idx = np.minimum(idx, n - 1)
    idx = np.unique(np.concatenate([[0], idx, [n - 1]]))
    return t[idx], y[idx]


def _col(traj: Trajectory, name: str) -> np.ndarray | None:
    value = traj.columns.get(name)
    return None if value is None else np.asarray(value, dtype=float)


def _line(ax, t: np.ndarray, y: np.ndarray | None, *args, **kwargs) -> None:
    if y is None:
        return
    ax.plot(*decimate(t, y), *args, **kwargs)


def _figure(rows: int, title: str, height_per_row: float = 2.6, width: float = 10.0,
            right_axis: bool = False) -> tuple[Figure, list]:
    # fixed margins in inches: a layout engine would cost about 0.2 s per figure
    height = 1.0 + height_per_row * rows
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
    gap = 0.5                                   # room for each panel's title, inches
    fig.subplots_adjust(left=0.85 / width, right=1.0 - (0.8 if right_axis else 0.25) / width,
                        bottom=0.55 / height, top=1.0 - 0.75 / height,
                        hspace=gap / (height_per_row - gap))
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    fig.suptitle(title, fontsize=12, fontweight="bold", y=1.0 - 0.12 / height, va="top")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time t [s]")
    return fig, list(axes)


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    fig.clear()
    return path


def _sample_period(t: np.ndarray) -> float:
    if len(t) < 2:
        return 0.0
    return float(np.median(np.diff(t)))


def _shade_violations(ax, violations: Sequence[dict], dt: float) -> bool:
    """Shade each violation interval red over the whole height of ``ax``; True if any."""
    if not violations:
        return False
    spans = [(v["t_start"] - dt / 2, max(v["t_end"] - v["t_start"], 0.0) + dt)
             for v in violations]
    ax.broken_barh(spans, (0.0, 1.0), transform=ax.get_xaxis_transform(),
                   facecolors=_VIOLATION_COLOR, alpha=0.18, edgecolor="none", zorder=0)
    return True


def _legend(ax, extra: Iterable = (), **kwargs) -> None:
    handles, labels = ax.get_legend_handles_labels()
    for h in extra:
        handles.append(h)
        labels.append(h.get_label())
    if handles:
        ax.legend(handles, labels, loc=kwargs.pop("loc", "best"), fontsize=8,
                  framealpha=0.85, **kwargs)


def _name(traj: Trajectory) -> str:
    return f"{traj.scenario} / {traj.controller}"


# ---------------------------------------------------------------- run figures


def plot_tracking(traj: Trajectory, verdict, path: Path) -> Path:
    """``tracking.png``: position x vs the human's target x_ref (m); Fa vs Fa_ref, Fh, Fe (N)."""
    t = _col(traj, "t")
    fig, (ax_x, ax_f) = _figure(2, f"{_name(traj)}: tracking")
    tracking = getattr(verdict, "tracking", {}) or {}

    _line(ax_x, t, _col(traj, "x"), color="C0", lw=1.4, label="x (piston)")
    if traj.has_position_reference:
        _line(ax_x, t, _col(traj, "x_ref"), color="k", lw=1.0, ls="--", label="x_ref (human's target)")
    err = tracking.get("position_rms_error")
    ax_x.set_title("Position" + (f" (RMS error {err:.3g} m)" if err is not None else ""), fontsize=10)
    ax_x.set_ylabel("position [m]")
    _legend(ax_x)

    _line(ax_f, t, _col(traj, "Fa"), color="C0", lw=1.4, label="Fa (actuator)")
    if traj.has_force_reference:
        _line(ax_f, t, _col(traj, "Fa_ref"), color="k", lw=1.0, ls="--", label="Fa_ref (controller's target)")
    _line(ax_f, t, _col(traj, "Fh"), color="C2", lw=1.0, label="Fh (human)")
    _line(ax_f, t, _col(traj, "Fe"), color="C3", lw=1.0, label="Fe (environment)")
    err = tracking.get("force_rms_error")
    ax_f.set_title(f"Forces on the machine (rho = {traj.rho:g})"
                   + (f", Fa RMS error {err:.3g} N" if err is not None else ""), fontsize=10)
    ax_f.set_ylabel("force [N]")
    _legend(ax_f)
    return _save(fig, path)


def plot_chamber(traj: Trajectory, path: Path, *, ambient_p: float | None = None,
                 supply_p: float | None = None, ambient_T: float | None = None) -> Path:
    """``chamber.png``: pressure (bar abs.), temperature (K), mass flows (g/s) and valve command.

    Parameters
    ----------
    ambient_p, supply_p : float, optional
        Reference pressures drawn as lines, Pa absolute.
    ambient_T : float, optional
        Ambient temperature drawn as a line, K.
    """
    t = _col(traj, "t")
    fig, (ax_p, ax_T, ax_m) = _figure(3, f"{_name(traj)}: chamber air", height_per_row=2.3,
                                      right_axis=True)

    p = _col(traj, "p")
    _line(ax_p, t, None if p is None else p / 1e5, color="C0", lw=1.4, label="p (chamber)")
    if ambient_p is not None:
        ax_p.axhline(ambient_p / 1e5, color="0.4", ls=":", lw=1.2, label=f"ambient {ambient_p / 1e5:.3g} bar")
    if supply_p is not None:
        ax_p.axhline(supply_p / 1e5, color="C3", ls="--", lw=1.2, label=f"supply {supply_p / 1e5:.3g} bar")
    ax_p.set_title("Pressure (absolute)", fontsize=10)
    ax_p.set_ylabel("pressure [bar abs]")
    _legend(ax_p)

    _line(ax_T, t, _col(traj, "T"), color="C1", lw=1.4, label="T (chamber air)")
    if ambient_T is not None:
        ax_T.axhline(ambient_T, color="0.4", ls=":", lw=1.2, label=f"ambient {ambient_T:.5g} K")
    ax_T.set_title("Temperature", fontsize=10)
    ax_T.set_ylabel("temperature [K]")
    _legend(ax_T)

    for name, color in (("mdot_in", "C0"), ("mdot_out", "C3")):
        y = _col(traj, name)
        _line(ax_m, t, None if y is None else 1e3 * y, color=color, lw=1.2, label=name)
    ax_m.set_ylabel("mass flow [g/s]")
    ax_m.set_title("Valve mass flows (and command)", fontsize=10)
    u = _col(traj, "u")
    extra = []
    if u is not None:
        ax_u = ax_m.twinx()
        td, ud = decimate(t, u)
        (h,) = ax_u.plot(td, ud, color="0.5", lw=0.8, alpha=0.7, label="u (valve command)")
        ax_u.set_ylim(-1.1, 1.1)
        ax_u.set_ylabel("valve command u [-1..1]")
        extra.append(h)
    _legend(ax_m, extra)
    return _save(fig, path)


def plot_storage(traj: Trajectory, verdict, path: Path) -> Path:
    """``storage.png``: storage functions, supplied vs ``-c2`` and the margin (J), violations red."""
    t = _col(traj, "t")
    main = verdict.main
    dt = _sample_period(t)
    status = "PASSIVE" if main.passive else "NOT PASSIVE"
    fig, (ax_s, ax_w, ax_m) = _figure(3, f"{_name(traj)}: passivity under the {verdict.storage} "
                                          f"storage: {status}", height_per_row=2.4)

    _line(ax_s, t, _col(traj, "W_ex"), color="C0", lw=1.2, label="W_ex (exergy)")
    _line(ax_s, t, _col(traj, "W_adb"), color="C1", lw=1.2, label="W_adb (adiabatic)")
    _line(ax_s, t, _col(traj, "W_iso"), color="C2", lw=1.2, label="W_iso (isothermal)")
    _line(ax_s, t, np.asarray(main.S, dtype=float), color="k", lw=1.6,
          label=f"S (monitor: kinetic + controller + {verdict.storage})")
    ax_s.set_title("Storage functions", fontsize=10)
    ax_s.set_ylabel("energy [J]")
    _legend(ax_s)

    violation = Patch(facecolor=_VIOLATION_COLOR, alpha=0.18,
                      label=f"violation (margin < -{verdict.tolerance:g} J)")
    shaded = _shade_violations(ax_w, main.violations, dt)
    _line(ax_w, t, _col(traj, "supplied"), color="C0", lw=1.4, label="supplied = integral of s")
    ax_w.axhline(-main.c2, color=_VIOLATION_COLOR, ls="--", lw=1.2, label=f"-c2 = -S(0) = {-main.c2:.4g} J")
    ax_w.set_title(f"Supply-rate integral must stay above -c2 (min supplied {verdict.min_supplied:.4g} J)",
                   fontsize=10)
    ax_w.set_ylabel("energy [J]")
    _legend(ax_w, [violation] if shaded else [])

    _shade_violations(ax_m, main.violations, dt)
    _line(ax_m, t, np.asarray(main.margin, dtype=float), color="C4", lw=1.4, label="margin = supplied + c2")
    ax_m.axhline(0.0, color="0.3", lw=0.8)
    ax_m.axhline(-verdict.tolerance, color=_VIOLATION_COLOR, ls="--", lw=1.0,
                 label=f"-tolerance = {-verdict.tolerance:g} J")
    n = len(main.violations)
    ax_m.set_title(f"Margin (min {main.min_margin:.4g} J, {n} violation interval{'s' if n != 1 else ''}, "
                   f"max generation {main.max_generation:.4g} J)", fontsize=10)
    ax_m.set_ylabel("margin [J]")
    _legend(ax_m, [violation] if shaded else [])
    return _save(fig, path)


def plot_exergy_balance(traj: Trajectory, verdict, path: Path) -> Path:
    """``exergy_balance.png``: ``W_ex - W_ex(0)`` against the integrated ports (J), and closure."""
    t = _col(traj, "t")
    w = _col(traj, "W_ex")
    mech, flow, heat = _col(traj, "mech"), _col(traj, "flow"), _col(traj, "heat")
    fig, (ax_b, ax_r) = _figure(2, f"{_name(traj)}: exergy books (PHYSICS.md §8)")
    if w is not None and len(w):
        dw = w - w[0]
        _line(ax_b, t, dw, color="k", lw=2.2, label="W_ex - W_ex(0)")
        if mech is not None and flow is not None and heat is not None:
            ports = mech + flow + heat
            _line(ax_b, t, ports, color="C1", lw=1.2, ls="--", label="mech + flow + heat")
            _line(ax_r, t, dw - ports, color="C3", lw=1.0, label="W_ex - W_ex(0) - (mech + flow + heat)")
    _line(ax_b, t, mech, color="C0", lw=1.0, label="mech = integral of -Fa v")
    _line(ax_b, t, flow, color="C2", lw=1.0, label="flow = integral of Pi_flow")
    _line(ax_b, t, heat, color="C3", lw=1.0, label="heat = integral of Q (1 - T0/T) (<= 0)")
    ax_b.set_title("Exergy change and its three ports", fontsize=10)
    ax_b.set_ylabel("energy [J]")
    _legend(ax_b)
    res = (getattr(verdict, "energy_balance", {}) or {}).get("exergy_residual")
    ax_r.axhline(0.0, color="0.3", lw=0.8)
    ax_r.set_title("Closure error" + (f" (relative residual {res:.3g})" if res is not None else ""),
                   fontsize=10)
    ax_r.set_ylabel("closure error [J]")
    _legend(ax_r)
    return _save(fig, path)


def plot_run(traj: Trajectory, verdict, folder: Path, *, ambient_p: float | None = None,
             supply_p: float | None = None, ambient_T: float | None = None) -> list[Path]:
    """Write the figures of one run into ``folder``.

    Parameters
    ----------
    traj : Trajectory
        The run (columns as in :data:`amplifier.trajectory.COLUMNS`).
    verdict : amplifier.passivity.Verdict
        Its verdict (``S``, ``margin`` and the violations come from ``verdict.main``).
    folder : Path
        An existing directory.
    ambient_p, supply_p : float, optional
        Reference pressures for the chamber figure, Pa absolute.
    ambient_T : float, optional
        Ambient temperature for the chamber figure, K.

    Returns
    -------
    list of Path
        ``tracking.png``, ``chamber.png``, ``storage.png``, ``exergy_balance.png``.
    """
    folder = Path(folder)
    return [
        plot_tracking(traj, verdict, folder / "tracking.png"),
        plot_chamber(traj, folder / "chamber.png", ambient_p=ambient_p, supply_p=supply_p,
                     ambient_T=ambient_T),
        plot_storage(traj, verdict, folder / "storage.png"),
        plot_exergy_balance(traj, verdict, folder / "exergy_balance.png"),
    ]


# ---------------------------------------------------------------- comparison


def plot_comparison(runs: list[tuple[str, Trajectory, object]], folder: Path) -> list[Path]:
    """Overlay several controllers on one scenario: position (m), force Fa (N), margin (J).

    Parameters
    ----------
    runs : list of (label, Trajectory, Verdict)
        One entry per controller, drawn in this order (colours C0, C1, ...).
    folder : Path
        An existing directory.

    Returns
    -------
    list of Path
        ``[folder / "comparison.png"]``.
    """
    folder = Path(folder)
    scenario = runs[0][1].scenario if runs else ""
    fig, (ax_x, ax_f, ax_m) = _figure(3, f"{scenario}: controllers compared", height_per_row=2.6)
    reference_drawn = False
    for i, (label, traj, verdict) in enumerate(runs):
        color = f"C{i % 10}"
        t = _col(traj, "t")
        if traj.has_position_reference and not reference_drawn:
            _line(ax_x, t, _col(traj, "x_ref"), color="k", lw=1.0, ls="--", label="x_ref (human's target)")
            reference_drawn = True
        _line(ax_x, t, _col(traj, "x"), color=color, lw=1.2, label=label)
        _line(ax_f, t, _col(traj, "Fa"), color=color, lw=1.2, label=f"{label}: Fa")
        if traj.has_force_reference:
            _line(ax_f, t, _col(traj, "Fa_ref"), color=color, lw=0.8, ls="--", alpha=0.7,
                  label=f"{label}: Fa_ref")
        status = "passive" if verdict.passive else "NOT passive"
        if getattr(traj, "status", "ok") != "ok":
            status += ", failed"
        _line(ax_m, t, np.asarray(verdict.main.margin, dtype=float), color=color, lw=1.2,
              label=f"{label} ({status}, min {verdict.main.min_margin:.3g} J)")
    ax_x.set_title("Position", fontsize=10)
    ax_x.set_ylabel("position x [m]")
    ax_f.set_title("Actuator force", fontsize=10)
    ax_f.set_ylabel("force [N]")
    ax_m.axhline(0.0, color=_VIOLATION_COLOR, ls="--", lw=1.0, label="margin = 0 (P11 bound)")
    ax_m.set_title("Passivity margin = supplied + c2 (must stay >= -tolerance)", fontsize=10)
    ax_m.set_ylabel("margin [J]")
    for ax in (ax_x, ax_f, ax_m):
        _legend(ax)
    return [_save(fig, folder / "comparison.png")]
