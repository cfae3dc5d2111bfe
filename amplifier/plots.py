"""Figures of a run, a comparison and a sweep (docs/reference.md, "The run folder").

Every function draws and returns a :class:`matplotlib.figure.Figure`; none writes a file
(the report and the command line save them, :func:`amplifier.report.save_figure`). A
one-panel function takes ``ax=None``: it draws on a matplotlib ``Axes`` of yours (from
``plt.subplots()`` in a notebook), or on a new figure of its own when none is given. A
figure of several panels takes ``fig=None``: an empty figure (or sub-figure) of yours to
fill, or a new one.

Importing this module never changes matplotlib's backend or ``rcParams``: new figures are
bare :class:`~matplotlib.figure.Figure` objects on the Agg canvas, outside pyplot's figure
manager, so they render headless and leave no figure open; your own axes keep your
backend. Lines are decimated for drawing only (a min/max envelope of about
:data:`MAX_POINTS` points per line, so peaks survive); the data keep every sample.

Legends sit outside the axes, right of them, so they never cover a curve. The margin panel
uses a symmetric-log axis, linear within the tolerance, and marks every violation with a
shaded band and a marker at its worst point, so a violation of -0.01 J stays visible next
to a margin of 150 J.

Units on the figures: time in s, position in m, forces in N, pressure in bar (absolute),
temperature in K, mass flow in g/s, energies in J.
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure, FigureBase
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from amplifier.trajectory import Trajectory

MAX_POINTS = 4000
"""Points drawn per line at most (min/max envelope decimation)."""

DPI = 120
"""Resolution of the PNGs, dots per inch."""

WIDTH = 12.5
"""Width of a new multi-panel figure, inches."""

LEGEND_ROOM = 3.3
"""Room right of the panels for their legends, inches."""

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


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _given_axes(ax) -> None:
    """Refuse an ``ax`` argument that is not a matplotlib ``Axes`` (or None), naming it."""
    from matplotlib.axes import Axes

    if ax is None or isinstance(ax, Axes):
        return
    from amplifier.arguments import kind

    hint = ("; a multi-panel function takes it as fig=, a one-panel one wants one of its "
            "axes (fig.add_subplot())" if isinstance(ax, FigureBase) else "")
    raise TypeError(f"ax: expected a matplotlib Axes (from fig.add_subplot() or "
                    f"plt.subplots()) or None, got {kind(ax)}{hint}")


def _given_figure(fig) -> None:
    """Refuse a ``fig`` argument that is not a matplotlib figure or sub-figure (or None)."""
    if fig is None or isinstance(fig, FigureBase):
        return
    from amplifier.arguments import kind

    raise TypeError(f"fig: expected an empty matplotlib Figure or SubFigure (or None), got "
                    f"{kind(fig)}")


def _axes(ax, width: float = 8.0, height: float = 3.2):
    """``(ax, fig)``: the caller's axes, or one new panel with room for its legend."""
    _given_axes(ax)
    if ax is not None:
        return ax, ax.figure
    fig = _new_figure(width + LEGEND_ROOM, height)
    fig.subplots_adjust(left=0.85 / fig.get_figwidth(),
                        right=1.0 - LEGEND_ROOM / fig.get_figwidth(),
                        bottom=0.6 / height, top=1.0 - 0.45 / height)
    ax = fig.add_subplot()
    ax.grid(True, alpha=0.3)
    return ax, fig


def _panels(fig, rows: int, title: str, height_per_row: float = 2.6,
            right_axis: bool = False) -> tuple[Figure, list]:
    """``rows`` panels sharing the time axis, with room for legends right of them.

    Fixed margins in inches: a layout engine would cost about 0.2 s per figure.
    """
    _given_figure(fig)
    height = 1.0 + height_per_row * rows
    if fig is None:
        fig = _new_figure(WIDTH, height)
        gap = 0.5                               # room for each panel's title, inches
        width = fig.get_figwidth()
        right = LEGEND_ROOM + (0.75 if right_axis else 0.0)
        fig.subplots_adjust(left=0.85 / width, right=1.0 - right / width,
                            bottom=0.55 / height, top=1.0 - 0.75 / height,
                            hspace=gap / (height_per_row - gap))
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    fig.suptitle(title, fontsize=12, fontweight="bold")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time t [s]")
    return fig, list(axes)


def _sample_period(t: np.ndarray) -> float:
    if len(t) < 2:
        return 0.0
    return float(np.median(np.diff(t)))


def _legend(ax, extra: Iterable = (), offset: float = 0.0) -> None:
    """The legend of ``ax`` outside it, upper left of the space right of the axes.

    ``offset`` is the extra room (in axes widths) taken by a right-hand axis.
    """
    handles, labels = ax.get_legend_handles_labels()
    for h in extra:
        handles.append(h)
        labels.append(h.get_label())
    if handles:
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01 + offset, 1.0),
                  borderaxespad=0.0, fontsize=8, framealpha=0.9)


def fit_to_data(ax, arrays: Sequence[np.ndarray], pad: float = 0.08) -> None:
    """Set the y-axis of ``ax`` to the range of ``arrays`` (finite values), padded by
    ``pad`` of it, so that reference lines far outside (an ambient and a supply level)
    do not squash the data; nothing changes without finite data."""
    finite = [np.asarray(a, dtype=float)[np.isfinite(a)] for a in arrays if a is not None]
    finite = [a for a in finite if a.size]
    if not finite:
        return
    lo = min(float(a.min()) for a in finite)
    hi = max(float(a.max()) for a in finite)
    span = hi - lo
    margin = pad * span if span > 0 else max(abs(hi), 1e-12) * 1e-3
    ax.set_ylim(lo - margin, hi + margin)


def robust_scale(ax, arrays: Sequence[np.ndarray], ratio: float = 8.0) -> bool:
    """A symmetric-log y-axis for curves of very different sizes, else nothing.

    When the largest curve's peak ``|y|`` is more than ``ratio`` times the smallest's, the
    axis is linear up to the smallest peak and logarithmic beyond, so a curve of ±5 N stays
    readable beside one of ±75 N. Returns whether it did so.
    """
    peaks = [float(np.max(np.abs(a[np.isfinite(a)]))) for a in arrays
             if a is not None and np.any(np.isfinite(a))]
    peaks = [v for v in peaks if v > 0]
    if len(peaks) < 2 or max(peaks) <= ratio * min(peaks):
        return False
    ax.set_yscale("symlog", linthresh=min(peaks))
    return True


def _shown(value: float, verdict) -> float:
    """An energy J as shown: 0 below the run's energy resolution
    (:func:`amplifier.passivity.resolved`)."""
    from amplifier.passivity import resolved

    return resolved(value, getattr(verdict, "energy_resolution", None))


def _name(traj: Trajectory) -> str:
    return f"{traj.scenario} / {traj.controller}"


def _verdict(traj: Trajectory, verdict):
    if verdict is not None:
        return verdict
    from amplifier import passivity  # not amplifier.api, which imports the report and this

    return passivity.judge(traj, **({} if traj.tolerance is None else
                                    {"tolerance": traj.tolerance}))


def _violation_spans(violations: Sequence[dict], dt: float, span: float
                     ) -> list[tuple[float, float]]:
    """``(start, width)`` s of each violation, at least 0.4 % of the time span wide."""
    least = max(dt, 0.004 * span)
    out = []
    for v in violations:
        width = max(v["t_end"] - v["t_start"] + dt, least)
        mid = 0.5 * (v["t_start"] + v["t_end"])
        out.append((mid - width / 2, width))
    return out


def _shade_violations(ax, violations: Sequence[dict], t: np.ndarray) -> Patch | None:
    """Shade each violation interval red over the whole height of ``ax``.

    Returns
    -------
    Patch or None
        A legend handle for the bands, None when there are none.
    """
    if not violations or len(t) == 0:
        return None
    spans = _violation_spans(violations, _sample_period(t), float(t[-1] - t[0]))
    ax.broken_barh(spans, (0.0, 1.0), transform=ax.get_xaxis_transform(),
                   facecolors=_VIOLATION_COLOR, alpha=0.18, edgecolor="none", zorder=0)
    return Patch(facecolor=_VIOLATION_COLOR, alpha=0.18, label="violation interval")


def _worst_points(t: np.ndarray, y: np.ndarray, violations: Sequence[dict]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Time s and value of the minimum of ``y`` inside each violation interval."""
    ts, ys = [], []
    for v in violations:
        inside = np.flatnonzero((t >= v["t_start"]) & (t <= v["t_end"]))
        if inside.size:
            i = inside[np.argmin(y[inside])]
            ts.append(t[i])
            ys.append(y[i])
        else:  # thinned away: the interval's middle at its recorded worst
            ts.append(0.5 * (v["t_start"] + v["t_end"]))
            ys.append(v["worst"])
    return np.asarray(ts, dtype=float), np.asarray(ys, dtype=float)


# ---------------------------------------------------------------- run panels


def plot_position(traj: Trajectory, verdict=None, ax=None) -> Figure:
    """Piston position ``x`` m against the human's target ``x_ref`` m.

    Parameters
    ----------
    traj : Trajectory
        From :func:`amplifier.simulate`.
    verdict : Verdict, optional
        Adds the position RMS error (m) to the title when given.
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when None.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on.
    """
    ax, fig = _axes(ax)
    t = _col(traj, "t")
    _line(ax, t, _col(traj, "x"), color="C0", lw=1.4, label="x (piston)")
    if traj.has_position_reference:
        _line(ax, t, _col(traj, "x_ref"), color="k", lw=1.0, ls="--",
              label="x_ref (human's target)")
    err = (getattr(verdict, "tracking", None) or {}).get("position_rms_error")
    ax.set_title("Position" + (f" (RMS error {err:.3g} m)" if err is not None else ""),
                 fontsize=10)
    ax.set_ylabel("position [m]")
    ax.set_xlabel("time t [s]")
    _legend(ax)
    return fig


def plot_forces(traj: Trajectory, verdict=None, ax=None) -> Figure:
    """Actuator force ``Fa`` against the controller's target ``Fa_ref``, with ``Fh``, ``Fe`` (N).

    Parameters
    ----------
    traj : Trajectory
    verdict : Verdict, optional
        Adds the force RMS error (N) to the title when given.
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ax, fig = _axes(ax)
    t = _col(traj, "t")
    _line(ax, t, _col(traj, "Fa"), color="C0", lw=1.4, label="Fa (actuator)")
    if traj.has_force_reference:
        _line(ax, t, _col(traj, "Fa_ref"), color="k", lw=1.0, ls="--",
              label="Fa_ref (controller's target)")
    _line(ax, t, _col(traj, "Fh"), color="C2", lw=1.0, label="Fh (human)")
    _line(ax, t, _col(traj, "Fe"), color="C3", lw=1.0, label="Fe (environment)")
    err = (getattr(verdict, "tracking", None) or {}).get("force_rms_error")
    ax.set_title(f"Forces on the machine (rho = {traj.rho:g})"
                 + (f", Fa RMS error {err:.3g} N" if err is not None else ""), fontsize=10)
    ax.set_ylabel("force [N]")
    ax.set_xlabel("time t [s]")
    _legend(ax)
    return fig


def plot_pressure(traj: Trajectory, ax=None, *, ambient_p: float | None = None,
                  supply_p: float | None = None) -> Figure:
    """Chamber pressure (bar absolute), with the ambient and supply levels.

    Parameters
    ----------
    traj : Trajectory
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when None.
    ambient_p, supply_p : float, optional
        Reference pressures drawn as lines, Pa absolute.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ax, fig = _axes(ax)
    t = _col(traj, "t")
    p = _col(traj, "p")
    p2 = _col(traj, "p2")  # the rod side of a double-acting actuator (docs/physics.md §10)
    _line(ax, t, None if p is None else p / 1e5, color="C0", lw=1.4,
          label="p (chamber)" if p2 is None else "p (cap side, chamber 1)")
    if p2 is not None:
        _line(ax, t, p2 / 1e5, color="C2", lw=1.4, label="p2 (rod side, chamber 2)")
    data = [y / 1e5 for y in (p, p2) if y is not None]
    if ambient_p is not None:
        ax.axhline(ambient_p / 1e5, color="0.4", ls=":", lw=1.2,
                   label=f"ambient {ambient_p / 1e5:.3g} bar")
    if supply_p is not None:
        ax.axhline(supply_p / 1e5, color="C3", ls="--", lw=1.2,
                   label=f"supply {supply_p / 1e5:.3g} bar")
    fit_to_data(ax, data)  # the levels are in the legend; a swing of 0.08 bar stays visible
    ax.set_title("Pressure (absolute)", fontsize=10)
    ax.set_ylabel("pressure [bar abs]")
    ax.set_xlabel("time t [s]")
    _legend(ax)
    return fig


def plot_temperature(traj: Trajectory, ax=None, *, ambient_T: float | None = None) -> Figure:
    """Chamber air temperature (K), with the ambient level.

    Parameters
    ----------
    traj : Trajectory
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when None.
    ambient_T : float, optional
        Ambient temperature drawn as a line, K.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ax, fig = _axes(ax)
    t = _col(traj, "t")
    T2 = _col(traj, "T2")  # the rod side of a double-acting actuator (docs/physics.md §10)
    _line(ax, t, _col(traj, "T"), color="C1", lw=1.4,
          label="T (chamber air)" if T2 is None else "T (cap side, chamber 1)")
    if T2 is not None:
        _line(ax, t, T2, color="C4", lw=1.4, label="T2 (rod side, chamber 2)")
    if ambient_T is not None:
        ax.axhline(ambient_T, color="0.4", ls=":", lw=1.2, label=f"ambient {ambient_T:.5g} K")
    ax.set_title("Temperature", fontsize=10)
    ax.set_ylabel("temperature [K]")
    ax.set_xlabel("time t [s]")
    _legend(ax)
    return fig


def plot_flows(traj: Trajectory, ax=None) -> Figure:
    """Valve mass flows in and out (g/s), with the valve command ``u`` on a right-hand axis.

    Parameters
    ----------
    traj : Trajectory
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ax, fig = _axes(ax)
    t = _col(traj, "t")
    double = _col(traj, "p2") is not None
    for name, color in (("mdot_in", "C0"), ("mdot_out", "C3")):
        y = _col(traj, name)
        _line(ax, t, None if y is None else 1e3 * y, color=color, lw=1.2,
              label=name + (" (cap side)" if double else ""))
    for name, color in (("mdot_in2", "C2"), ("mdot_out2", "C1")):  # the rod side (§10)
        y = _col(traj, name)
        if y is not None:
            _line(ax, t, 1e3 * y, color=color, lw=1.0, ls="--", label=name + " (rod side)")
    ax.set_ylabel("mass flow [g/s]")
    ax.set_xlabel("time t [s]")
    ax.set_title("Valve mass flows (and command)", fontsize=10)
    u, u2 = _col(traj, "u"), _col(traj, "u2")
    extra = []
    offset = 0.0
    if u is not None:
        ax_u = ax.twinx()
        td, ud = decimate(t, u)
        (h,) = ax_u.plot(td, ud, color="0.5", lw=0.8, alpha=0.7,
                         label="u (valve command)" if u2 is None
                         else "u (cap-side valve command)")
        extra.append(h)
        if u2 is not None:  # dual_three_way: the rod side's own valve (docs/physics.md §10)
            td, ud = decimate(t, u2)
            (h,) = ax_u.plot(td, ud, color="C4", lw=0.8, ls="--", alpha=0.8,
                             label="u2 (rod-side valve command)")
            extra.append(h)
        ax_u.set_ylim(-1.1, 1.1)
        ax_u.set_ylabel("valve command [-1..1]")
        width = ax.get_position().width * fig.get_figwidth()
        offset = 0.75 / width if width > 0 else 0.1
    _legend(ax, extra, offset=offset)
    return fig


def plot_storages(traj: Trajectory, verdict=None, ax=None) -> Figure:
    """The chamber's storage functions ``W_ex``, ``W_adb``, ``W_iso`` and the monitor's ``S`` (J).

    Parameters
    ----------
    traj : Trajectory
    verdict : Verdict, optional
        Its verdict (:func:`amplifier.judge`; computed when None): ``S`` is its storage.
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    verdict = _verdict(traj, verdict)
    ax, fig = _axes(ax)
    t = _col(traj, "t")
    joint = _col(traj, "p2") is not None  # double-acting: the joint storages of §10
    both = " of both chambers" if joint else ""
    _line(ax, t, _col(traj, "W_ex"), color="C0", lw=1.2,
          label="W_ex (joint exergy" + both + ")" if joint else "W_ex (exergy)")
    if joint:
        _line(ax, t, _col(traj, "W_ex_cap"), color="C0", lw=0.9, ls="--",
              label="cap side's part of W_ex")
        _line(ax, t, _col(traj, "W_ex_rod"), color="C0", lw=0.9, ls=":",
              label="rod side's part of W_ex")
    _line(ax, t, _col(traj, "W_adb"), color="C1", lw=1.2,
          label="W_adb (joint adiabatic)" if joint else "W_adb (adiabatic)")
    _line(ax, t, _col(traj, "W_iso"), color="C2", lw=1.2,
          label="W_iso (joint isothermal)" if joint else "W_iso (isothermal)")
    _line(ax, t, np.asarray(verdict.main.S, dtype=float), color="k", lw=1.6,
          label=f"S (monitor: kinetic + controller\n+ {verdict.storage})")
    ax.set_title("Storage functions" + (" (double-acting: joint storages of both chambers, "
                                        "docs/physics.md §10)" if joint else ""), fontsize=10)
    ax.set_ylabel("energy [J]")
    ax.set_xlabel("time t [s]")
    _legend(ax)
    return fig


def plot_supplied(traj: Trajectory, verdict=None, ax=None) -> Figure:
    """The supply-rate integral ``supplied`` (J) against ``-c2``, violation intervals shaded.

    Parameters
    ----------
    traj : Trajectory
    verdict : Verdict, optional
        Its verdict (:func:`amplifier.judge`; computed when None).
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    verdict = _verdict(traj, verdict)
    main = verdict.main
    ax, fig = _axes(ax)
    t = _col(traj, "t")
    band = _shade_violations(ax, main.violations, t)
    _line(ax, t, _col(traj, "supplied"), color="C0", lw=1.4, label="supplied = integral of s")
    ax.axhline(-main.c2, color=_VIOLATION_COLOR, ls="--", lw=1.2,
               label=f"-c2 = -S(0) = {-_shown(main.c2, verdict):.4g} J")
    ax.set_title("Supply-rate integral must stay above -c2 "
                 f"(min supplied {_shown(verdict.min_supplied, verdict):.4g} J)", fontsize=10)
    ax.set_ylabel("energy [J]")
    ax.set_xlabel("time t [s]")
    _legend(ax, [band] if band is not None else [])
    return fig


def margin_linthresh(margin: np.ndarray, tolerance: float,
                     violations: Sequence[dict] = ()) -> float:
    """Half-width J of the linear region of the margin's symmetric-log axis.

    A tenth of the smallest violation's depth where there are violations (so the shallowest
    one lies a decade out, clear of 0), else a thousandth of the largest ``|margin|``; never
    below the tolerance (the verdict's resolution). A violation of -0.01 J then shows as
    clearly as a margin of 150 J.
    """
    finite = np.asarray(margin, dtype=float)
    finite = finite[np.isfinite(finite)]
    scale = float(np.max(np.abs(finite))) if finite.size else 0.0
    depths = [abs(v["worst"]) for v in violations if np.isfinite(v["worst"]) and v["worst"] < 0]
    wanted = 0.1 * min(depths) if depths else 1e-3 * scale
    out = max(float(tolerance), wanted)
    return out if out > 0 else 1.0


def _symlog_ticks(ax, linthresh: float, margin: np.ndarray) -> None:
    """At most about four labelled decades a side on a symmetric-log axis, and 0."""
    finite = np.asarray(margin, dtype=float)
    finite = finite[np.isfinite(finite)]
    if not finite.size:
        return
    ticks = [0.0]
    for sign, extreme in ((1.0, float(np.max(finite))), (-1.0, float(-np.min(finite)))):
        if extreme <= linthresh:
            continue
        lo, hi = int(np.ceil(np.log10(linthresh))), int(np.ceil(np.log10(extreme)))
        step = max(1, -(-(hi - lo) // 4))
        ticks += [sign * 10.0 ** k for k in range(hi, lo - 1, -step)]
    ax.set_yticks(sorted(ticks))


PORT_LINES = (("human port (rho+1) integral Fh v", ("human_scaled", "human"), "C1", "-"),
              ("environment integral Fe v", ("environment",), "C2", "-"),
              ("valve's flow exergy integral Pi_flow", ("flow",), "C0", "--"))
"""The cumulative contributions :func:`plot_margin` draws from a budget's series:
``(label, terms summed, colour, line style)``."""


def plot_margin(traj: Trajectory, verdict=None, ax=None, *, scale: str = "symlog",
                ports: dict | None = None) -> Figure:
    """The passivity margin ``supplied + c2`` (J), every violation shaded and marked.

    Parameters
    ----------
    traj : Trajectory
    verdict : Verdict, optional
        Its verdict (:func:`amplifier.judge`; computed when None).
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when None.
    scale : {"symlog", "linear"}
        ``symlog``: a symmetric-log axis, linear within the tolerance
        (:func:`margin_linthresh`), so a violation of -0.01 J is as visible as a margin of
        150 J; ``linear``: a plain axis.
    ports : dict of str to ndarray, optional
        A budget's series from ``t = 0`` (:attr:`amplifier.budget.RunBudget.series`, at the
        samples of ``traj``): the ports' cumulative contributions are drawn with the
        margin (:data:`PORT_LINES`; the margin is ``c2`` plus the human's and the
        environment's), so the moment a port turns is visible.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if scale not in ("symlog", "linear"):
        raise ValueError(f"scale: expected 'symlog' or 'linear', got {scale!r}")
    verdict = _verdict(traj, verdict)
    main = verdict.main
    ax, fig = _axes(ax)
    t = _col(traj, "t")
    margin = np.asarray(main.margin, dtype=float)
    extra = []
    band = _shade_violations(ax, main.violations, t)
    if band is not None:
        extra.append(band)
    _line(ax, t, margin, color="C4", lw=1.8, label="margin = supplied + c2", zorder=3)
    drawn = [margin]
    if ports is not None and len(ports.get("t", ())) == len(t):
        for label, terms, color, style in PORT_LINES:
            y = np.sum([np.asarray(ports[k], dtype=float) for k in terms], axis=0)
            _line(ax, t, y, color=color, ls=style, lw=1.0, label=label)
            drawn.append(y)
    ax.axhline(0.0, color="0.3", lw=0.8)
    ax.axhline(-verdict.tolerance, color=_VIOLATION_COLOR, ls="--", lw=1.0,
               label=f"-tolerance = {-verdict.tolerance:g} J")
    if main.violations and len(t):
        tw, yw = _worst_points(t, margin, main.violations)
        ax.plot(tw, yw, ls="none", marker="v", ms=7, color=_VIOLATION_COLOR, zorder=5)
        extra.append(Line2D([], [], ls="none", marker="v", ms=7, color=_VIOLATION_COLOR,
                            label="worst point of a violation"))
    if scale == "symlog":
        linthresh = margin_linthresh(margin, verdict.tolerance, main.violations)
        ax.set_yscale("symlog", linthresh=linthresh)
        _symlog_ticks(ax, linthresh, np.concatenate(drawn))
        finite = np.concatenate(drawn)
        finite = finite[np.isfinite(finite)]
        if finite.size and finite.min() >= 0:  # nothing below 0: just the band to -tolerance
            ax.set_ylim(bottom=-max(linthresh, verdict.tolerance))
        ax.set_ylabel("margin [J] (symmetric log)")
    else:
        ax.set_ylabel("margin [J]")
    n = len(main.violations)
    ax.set_title(f"Margin (min {_shown(main.min_margin, verdict):.4g} J, {n} violation "
                 f"interval{'s' if n != 1 else ''}, max generation "
                 f"{main.max_generation:.4g} J)", fontsize=10)
    ax.set_xlabel("time t [s]")
    _legend(ax, extra)
    return fig


def plot_exergy_books(traj: Trajectory, verdict=None, ax=None) -> Figure:
    """``W_ex - W_ex(0)`` against its three integrated ports (J) (docs/physics.md §8).

    Parameters
    ----------
    traj : Trajectory
    verdict : Verdict, optional
        Unused (accepted for a uniform signature).
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ax, fig = _axes(ax)
    t = _col(traj, "t")
    w = _col(traj, "W_ex")
    mech, flow, heat = _col(traj, "mech"), _col(traj, "flow"), _col(traj, "heat")
    if w is not None and len(w):
        _line(ax, t, w - w[0], color="k", lw=2.2, label="W_ex - W_ex(0)")
        if mech is not None and flow is not None and heat is not None:
            _line(ax, t, mech + flow + heat, color="C1", lw=1.2, ls="--",
                  label="mech + flow + heat")
    _line(ax, t, mech, color="C0", lw=1.0, label="mech = integral of -Fa v")
    _line(ax, t, flow, color="C2", lw=1.0, label="flow = integral of Pi_flow")
    _line(ax, t, heat, color="C3", lw=1.0, label="heat = integral of Q (1 - T0/T)\n(<= 0)")
    ax.set_title("Exergy change and its three ports", fontsize=10)
    ax.set_ylabel("energy [J]")
    ax.set_xlabel("time t [s]")
    _legend(ax)
    return fig


def plot_closure(traj: Trajectory, verdict=None, ax=None) -> Figure:
    """The closure error ``W_ex - W_ex(0) - (mech + flow + heat)`` J of the exergy books.

    Parameters
    ----------
    traj : Trajectory
    verdict : Verdict, optional
        Adds the relative residual to the title when given.
    ax : matplotlib.axes.Axes, optional
        Where to draw; a new figure when None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ax, fig = _axes(ax)
    t = _col(traj, "t")
    w = _col(traj, "W_ex")
    mech, flow, heat = _col(traj, "mech"), _col(traj, "flow"), _col(traj, "heat")
    if w is not None and len(w) and mech is not None and flow is not None and heat is not None:
        _line(ax, t, (w - w[0]) - (mech + flow + heat), color="C3", lw=1.0,
              label="W_ex - W_ex(0)\n- (mech + flow + heat)")
    res = (getattr(verdict, "energy_balance", None) or {}).get("exergy_residual")
    ax.axhline(0.0, color="0.3", lw=0.8)
    ax.set_title("Closure error" + (f" (relative residual {res:.3g})" if res is not None else ""),
                 fontsize=10)
    ax.set_ylabel("closure error [J]")
    ax.set_xlabel("time t [s]")
    _legend(ax)
    return fig


BUDGET_PANELS = 6
"""Violations drawn in ``budget.png`` at most (the worst ones, in time order), besides the
whole run."""

_PAID = (("kinetic", -1.0, "kinetic\nreleased"), ("exergy", -1.0, "exergy\nreleased"),
         ("flow", 1.0, "valve\nflow"), ("heat", 1.0, "heat"), ("friction", -1.0, "friction"),
         ("end_stop", 1.0, "end\nstops"), ("residual", -1.0, "residual"))
"""The second waterfall of :func:`plot_waterfall`: ``(term, sign, label)`` whose signed
terms add up to ``-(human + environment)``, the work the human and the environment took
out of the machine (docs/physics.md §8a)."""


def _waterfall(ax, items: Sequence[tuple[str, float]], total: str, title: str) -> None:
    """Bars that each start where the last ended (blue adds, red takes away), then a grey
    bar of their sum labelled ``total``."""
    labels, bottoms, heights, colors = [], [], [], []
    level = 0.0
    for label, value in items:
        labels.append(label)
        bottoms.append(level)
        heights.append(value)
        colors.append("tab:blue" if value >= 0 else _VIOLATION_COLOR)
        level += value
    labels.append(total)
    bottoms.append(0.0)
    heights.append(level)
    colors.append("0.55")
    x = np.arange(len(labels), dtype=float)
    ax.bar(x, heights, bottom=bottoms, color=colors, width=0.7, edgecolor="0.2", lw=0.5)
    size = max((abs(b) + abs(h) for b, h in zip(bottoms, heights)), default=0.0)
    for xi, b, h in zip(x, bottoms, heights):
        if abs(h) > 1e-4 * size:
            ax.annotate(f"{h:.3g}", (xi, b + h), xytext=(0, 2 if h > 0 else -2),
                        textcoords="offset points", ha="center",
                        va="bottom" if h > 0 else "top", fontsize=7)
    ax.axhline(0.0, color="0.3", lw=0.8)
    ends = np.concatenate([[0.0], bottoms, np.add(bottoms, heights)])
    ends = ends[np.isfinite(ends)]
    lo, hi = float(np.min(ends)), float(np.max(ends))
    pad = 0.2 * (hi - lo) if hi > lo else 1.0
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_xticks(x)
    ax.set_xticklabels(labels, fontsize=7)
    ax.set_title(title, fontsize=8.5)
    ax.grid(True, axis="y", alpha=0.3)


def _waterfalls(ax_margin, ax_paid, budget: dict, rho: float | None) -> None:
    """The two waterfalls of :func:`plot_waterfall` on two axes."""
    scaled = "human\nscaled" + (f"\n(rho {rho:g})" if rho is not None else "")
    _waterfall(ax_margin, [(scaled, budget["human_scaled"]), ("human", budget["human"]),
                           ("environ-\nment", budget["environment"])],
               "= margin\nchange", "the margin's change")
    _waterfall(ax_paid, [(label, sign * budget[key]) for key, sign, label in _PAID],
               "= work out to\nhuman and\nenvironment",
               "what paid for the work the human and the environment took out")
    ax_margin.set_ylabel("energy [J]")


def plot_waterfall(budget: dict, fig=None, *, title: str = "", rho: float | None = None
                   ) -> Figure:
    """A budget as two waterfalls (J): the margin's change, and what paid for it.

    Left: ``human_scaled``, ``human``, ``environment`` stacked into the margin's change.
    Right: the machine's side of the real work the human and the environment took out,
    ``-(human + environment)``: the kinetic energy and exergy given up, the valve's flow
    exergy, heat, friction, the end stops and the residual (:data:`_PAID`). A blue bar
    adds energy, a red one takes it away; grey bars are the totals.

    Parameters
    ----------
    budget : dict
        One budget (:func:`amplifier.budget.between`).
    fig : matplotlib.figure.Figure or SubFigure, optional
        An empty figure to fill; a new one when None.
    title : str
        The figure's title.
    rho : float, optional
        The supply rate's gain, for the label of the scaled bar.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if fig is None:
        fig = _new_figure(11.0, 3.8)
        fig.subplots_adjust(left=0.07, right=0.98, bottom=0.25, top=0.82, wspace=0.15)
    ax_m, ax_p = fig.subplots(1, 2, gridspec_kw={"width_ratios": [4, 8]})
    _waterfalls(ax_m, ax_p, budget, rho)
    fig.suptitle(title, fontsize=10)
    return fig


def plot_budget(budget, fig=None, *, title: str = "") -> Figure:
    """``budget.png``: :func:`plot_waterfall` of each violation's budget and the whole run's.

    Parameters
    ----------
    budget : RunBudget
        The run's budgets (:func:`amplifier.budget.of_trajectory`): its worst
        :data:`BUDGET_PANELS` violations in time order, then the whole run.
    fig : matplotlib.figure.Figure or SubFigure, optional
        An empty figure to fill; a new one when None.
    title : str
        The figure's title (the run's name).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from amplifier.budget import dominant

    shown = sorted(sorted(budget.violations, key=lambda v: v.worst)[:BUDGET_PANELS],
                   key=lambda v: v.t_start)
    panels = [(f"Violation at t = {v.t_start:.4g} s: from t = {v.t_from:.4g} s to its worst "
               f"point at {v.t_worst:.4g} s (margin {v.worst:.3g} J)", v.budget) for v in shown]
    if budget.whole is not None:
        panels.append(("Whole run", budget.whole))
    rows = max(1, len(panels))
    row_height = 3.6
    height = 0.7 + row_height * rows
    if fig is None:
        fig = _new_figure(11.0, height)
        fig.subplots_adjust(left=0.07, right=0.98, bottom=0.85 / height, top=1.0 - 0.95 / height,
                            wspace=0.15, hspace=1.75 / (row_height - 1.75))
    axes = fig.subplots(rows, 2, squeeze=False, gridspec_kw={"width_ratios": [4, 8]})
    more = len(budget.violations) - len(shown)
    fig.suptitle(f"{title}: energy budget (docs/physics.md §8a)"
                 + (f"; {more} more violation(s) in report.json" if more > 0 else ""),
                 fontsize=11, fontweight="bold")
    for (ax_m, ax_p), (name, b) in zip(axes, panels):
        dom = dominant(b)
        lead = (f"dominant drain {dom['drain']} {dom['drain_J']:.3g} J" if dom["drain"]
                else "no drain")
        lead += (f", dominant source {dom['source']} {dom['source_J']:.3g} J"
                 if dom["source"] else "")
        _waterfalls(ax_m, ax_p, b, budget.rho)
        ax_m.annotate(f"{name}\n{lead}", (0.0, 1.0), xycoords="axes fraction",
                      xytext=(0, 18), textcoords="offset points", fontsize=9,
                      fontweight="bold", va="bottom")
    return fig


# ---------------------------------------------------------------- run figures


def plot_tracking(traj: Trajectory, verdict=None, fig=None) -> Figure:
    """``tracking.png``: :func:`plot_position` above :func:`plot_forces`.

    Parameters
    ----------
    traj : Trajectory
    verdict : Verdict, optional
        Adds the RMS tracking errors to the titles.
    fig : matplotlib.figure.Figure or SubFigure, optional
        An empty figure to fill; a new one when None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, (ax_x, ax_f) = _panels(fig, 2, f"{_name(traj)}: tracking")
    plot_position(traj, verdict, ax=ax_x)
    plot_forces(traj, verdict, ax=ax_f)
    ax_x.set_xlabel("")
    return fig


def plot_chamber(traj: Trajectory, fig=None, *, ambient_p: float | None = None,
                 supply_p: float | None = None, ambient_T: float | None = None) -> Figure:
    """``chamber.png``: pressure (bar abs.), temperature (K), mass flows (g/s) and command.

    Parameters
    ----------
    traj : Trajectory
    fig : matplotlib.figure.Figure or SubFigure, optional
        An empty figure to fill; a new one when None.
    ambient_p, supply_p : float, optional
        Reference pressures drawn as lines, Pa absolute.
    ambient_T : float, optional
        Ambient temperature drawn as a line, K.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, (ax_p, ax_T, ax_m) = _panels(fig, 3, f"{_name(traj)}: chamber air",
                                      height_per_row=2.3, right_axis=True)
    plot_pressure(traj, ax=ax_p, ambient_p=ambient_p, supply_p=supply_p)
    plot_temperature(traj, ax=ax_T, ambient_T=ambient_T)
    plot_flows(traj, ax=ax_m)
    ax_p.set_xlabel("")
    ax_T.set_xlabel("")
    return fig


def plot_storage(traj: Trajectory, verdict=None, fig=None, budget=None) -> Figure:
    """``storage.png``: :func:`plot_storages`, :func:`plot_supplied`, :func:`plot_margin`.

    Parameters
    ----------
    traj : Trajectory
    verdict : Verdict, optional
        Its verdict (:func:`amplifier.judge`; computed when None).
    fig : matplotlib.figure.Figure or SubFigure, optional
        An empty figure to fill; a new one when None.
    budget : RunBudget, optional
        Its budgets (:func:`amplifier.budget.of_trajectory`): the margin panel shows the
        ports' cumulative contributions from its series.

    Returns
    -------
    matplotlib.figure.Figure
    """
    verdict = _verdict(traj, verdict)
    status = "PASSIVE" if verdict.main.passive else "NOT PASSIVE"
    fig, (ax_s, ax_w, ax_m) = _panels(fig, 3, f"{_name(traj)}: passivity under the "
                                              f"{verdict.storage} storage: {status}",
                                      height_per_row=2.4)
    plot_storages(traj, verdict, ax=ax_s)
    plot_supplied(traj, verdict, ax=ax_w)
    plot_margin(traj, verdict, ax=ax_m, ports=None if budget is None else budget.series)
    ax_s.set_xlabel("")
    ax_w.set_xlabel("")
    return fig


def plot_exergy_balance(traj: Trajectory, verdict=None, fig=None) -> Figure:
    """``exergy_balance.png``: :func:`plot_exergy_books` above :func:`plot_closure`.

    Parameters
    ----------
    traj : Trajectory
    verdict : Verdict, optional
        Adds the relative residual to the closure panel's title.
    fig : matplotlib.figure.Figure or SubFigure, optional
        An empty figure to fill; a new one when None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, (ax_b, ax_r) = _panels(fig, 2, f"{_name(traj)}: exergy books (docs/physics.md §8)")
    plot_exergy_books(traj, verdict, ax=ax_b)
    plot_closure(traj, verdict, ax=ax_r)
    ax_b.set_xlabel("")
    return fig


def run_figures(traj: Trajectory, verdict=None, *, ambient_p: float | None = None,
                supply_p: float | None = None, ambient_T: float | None = None,
                budget=None) -> dict[str, Figure]:
    """The figures of a run folder, by file name (the report saves them).

    Parameters
    ----------
    traj : Trajectory
        The run (columns as in :data:`amplifier.trajectory.COLUMNS`).
    verdict : Verdict, optional
        Its verdict (``S``, ``margin`` and the violations come from ``verdict.main``).
    ambient_p, supply_p : float, optional
        Reference pressures for the chamber figure, Pa absolute.
    ambient_T : float, optional
        Ambient temperature for the chamber figure, K.
    budget : RunBudget, optional
        Its energy budgets (:func:`amplifier.budget.of_trajectory`, with the series of
        ``traj``'s samples): adds ``budget.png`` and the ports to the margin panel.

    Returns
    -------
    dict of str to Figure
        ``tracking.png``, ``chamber.png``, ``storage.png``, ``exergy_balance.png``, and
        ``budget.png`` with a budget.
    """
    verdict = _verdict(traj, verdict)
    figures = {
        "tracking.png": plot_tracking(traj, verdict),
        "chamber.png": plot_chamber(traj, ambient_p=ambient_p, supply_p=supply_p,
                                    ambient_T=ambient_T),
        "storage.png": plot_storage(traj, verdict, budget=budget),
        "exergy_balance.png": plot_exergy_balance(traj, verdict),
    }
    if budget is not None and budget.whole is not None:
        figures["budget.png"] = plot_budget(budget, title=_name(traj))
    return figures


# ---------------------------------------------------------------- comparison


def comparison_runs(runs) -> list[tuple[str, Trajectory, object]]:
    """``[(label, Trajectory, Verdict)]`` from what :func:`plot_comparison` takes.

    Parameters
    ----------
    runs : Comparison, mapping or sequence
        An :class:`amplifier.api.Comparison` (its ``.runs``), a mapping ``label ->
        RunResult``, or a sequence of ``(label, Trajectory, Verdict)``.

    Raises
    ------
    TypeError
        For anything else.
    """
    if hasattr(runs, "runs") and hasattr(runs, "rows"):  # an amplifier.Comparison
        runs = runs.runs
    if isinstance(runs, dict):
        return [(label, r.trajectory, r.verdict) for label, r in runs.items()]
    try:
        out = [(str(label), traj, verdict) for label, traj, verdict in runs]
    except (TypeError, ValueError):
        raise TypeError(f"runs: expected a Comparison, a mapping label -> RunResult or "
                        f"(label, Trajectory, Verdict) triples, got {type(runs).__name__}"
                        ) from None
    return out


def plot_comparison(runs, fig=None) -> Figure:
    """Overlay several controllers on one scenario: position (m), force Fa (N), margin (J).

    Parameters
    ----------
    runs : Comparison, mapping or sequence of (label, Trajectory, Verdict)
        What :func:`amplifier.compare` returned, a mapping ``label -> RunResult``, or one
        ``(label, Trajectory, Verdict)`` per controller, drawn in this order (colours C0,
        C1, ...).
    fig : matplotlib.figure.Figure or SubFigure, optional
        An empty figure to fill; a new one when None.

    Returns
    -------
    matplotlib.figure.Figure
        ``comparison.png`` of the comparison folder.
    """
    runs = comparison_runs(runs)
    scenario = runs[0][1].scenario if runs else ""
    double = any(_col(traj, "p2") is not None for _, traj, _ in runs)
    names = ["x", "Fh", "Fa", "p"] + (["p2"] if double else []) + ["margin"]
    fig, axes = _panels(fig, len(names), f"{scenario}: controllers compared",
                        height_per_row=2.2)
    ax = dict(zip(names, axes))
    reference_drawn = False
    margins = []
    drawn: dict[str, list] = {name: [] for name in names}
    violations: list[dict] = []
    tolerance = 0.0
    for i, (label, traj, verdict) in enumerate(runs):
        color = f"C{i % 10}"
        t = _col(traj, "t")
        if traj.has_position_reference and not reference_drawn:
            _line(ax["x"], t, _col(traj, "x_ref"), color="k", lw=1.0, ls="--",
                  label="x_ref (human's target)")
            reference_drawn = True
        for name in ("x", "Fh", "Fa", "p", "p2"):
            y = _col(traj, name)
            if name not in ax or y is None:
                continue
            y = y / 1e5 if name in ("p", "p2") else y
            drawn[name].append(y)
            _line(ax[name], t, y, color=color, lw=1.1, label=label)
        status = "passive" if verdict.passive else "NOT passive"
        if getattr(traj, "status", "ok") != "ok":
            status += ", failed"
        margin = np.asarray(verdict.main.margin, dtype=float)
        margins.append(margin)
        tolerance = max(tolerance, float(verdict.tolerance))
        violations += list(verdict.main.violations)
        _line(ax["margin"], t, margin, color=color, lw=1.2,
              label=f"{label} ({status},\nmin {_shown(verdict.main.min_margin, verdict):.3g} J)")
        if verdict.main.violations and len(t):
            tw, yw = _worst_points(t, margin, verdict.main.violations)
            ax["margin"].plot(tw, yw, ls="none", marker="v", ms=6, color=color, zorder=5)
    titles = {"x": ("Position", "position x [m]"),
              "Fh": ("Human force Fh (what is amplified)", "Fh [N]"),
              "Fa": ("Actuator force Fa", "Fa [N]"),
              "p": ("Pressure" + (" of the cap side (chamber 1)" if double else ""),
                    "p [bar abs]"),
              "p2": ("Pressure of the rod side (chamber 2)", "p2 [bar abs]")}
    for name, (title, ylabel) in titles.items():
        if name not in ax:
            continue
        if name in ("Fh", "Fa") and robust_scale(ax[name], drawn[name]):
            title += " (symmetric log: small curves stay readable)"
        if name in ("p", "p2"):
            fit_to_data(ax[name], drawn[name])
        ax[name].set_title(title, fontsize=10)
        ax[name].set_ylabel(ylabel)
    ax_m = ax["margin"]
    ax_m.axhline(0.0, color=_VIOLATION_COLOR, ls="--", lw=1.0, label="margin = 0 (P11 bound)")
    if margins:
        everything = np.concatenate(margins)
        linthresh = margin_linthresh(everything, tolerance, violations)
        ax_m.set_yscale("symlog", linthresh=linthresh)
        _symlog_ticks(ax_m, linthresh, everything)
    ax_m.set_title("Passivity margin = supplied + c2 (must stay >= -tolerance; "
                   "symmetric log; markers: worst point of each violation)", fontsize=10)
    ax_m.set_ylabel("margin [J]")
    for a in axes[:-1]:
        a.set_xlabel("")
    for name, a in ax.items():
        if name in ("x", "margin"):
            _legend(a)
    return fig


# ---------------------------------------------------------------- sweep maps


def plot_sweep_map(what: str, rows: Sequence[dict], axes: Sequence, controllers: Sequence[str],
                   samples: int | None = None, *, codes: dict[str, int],
                   colors: Sequence[str], verdict_of, facts: Sequence = (), fig=None) -> Figure:
    """A sweep's map of the verdict or of the minimum margin over its varied fields.

    Parameters
    ----------
    what : {"verdict", "margin"}
        The quantity mapped: the verdict class, or ``min_margin`` J.
    rows : sequence of dict
        The rows of ``results.csv`` (the varied fields by dotted path, ``controller``,
        ``status``, ``passive``, ``min_margin``).
    axes : sequence of amplifier.sweeps.Axis
        The varied fields (``path``, ``scale``, ``grid()``); the first two are mapped.
    controllers : sequence of str
        One panel per controller, in this order.
    samples : int, optional
        Random samples (a scatter map) instead of a grid (a cell map for two fields).
    codes : dict of str to int
        Verdict class -> code; ``colors`` its colours, ``verdict_of(row)`` its class.
    facts : sequence of amplifier.fields.FieldFacts, optional
        Unit and bounds of each varied field: the axis labels carry the unit, and no axis
        runs past a bound (the outer cells are cut at it).
    fig : matplotlib.figure.Figure, optional
        An empty figure to fill; a new one (constrained layout) when None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.colors import BoundaryNorm, CenteredNorm, ListedColormap

    from amplifier.fields import FieldFacts

    facts = list(facts) + [FieldFacts()] * (len(axes) - len(facts))
    ncol = max(1, len(controllers))
    _given_figure(fig)
    if fig is None:
        fig = Figure(figsize=(4.8 * ncol + 1.2, 4.2), dpi=110, layout="constrained")
        FigureCanvasAgg(fig)
    paths = [a.path for a in axes]
    heat = len(axes) >= 2 and samples is None
    vcmap = ListedColormap(list(colors))
    vnorm = BoundaryNorm(np.arange(-0.5, len(codes) + 0.5), vcmap.N)
    margins = np.array([r["min_margin"] for r in rows if r["status"] == "ok"
                        and r["min_margin"] is not None], dtype=float)
    # centred on 0 whatever the range: red is a violation, blue a margin to spare
    mnorm = CenteredNorm(vcenter=0.0) if margins.size and np.any(margins != 0) else None

    def margin_of(r):
        ok = r["status"] == "ok" and r["min_margin"] is not None
        return r["min_margin"] if ok else np.nan

    axs = fig.subplots(1, ncol, squeeze=False)[0]
    mappable = None
    for ax, c in zip(axs, controllers):
        mine = [r for r in rows if r["controller"] == c]
        ax.set_title(c)
        a, fa = axes[0], facts[0]
        if len(axes) == 1:
            mine.sort(key=lambda r: r[a.path])
            x = np.array([r[a.path] for r in mine], dtype=float)
            if what == "margin":
                m = np.array([margin_of(r) for r in mine], dtype=float)
                ax.plot(x, m, "-", color="0.4", lw=1)
                ax.scatter(x, m, c=[colors[codes[verdict_of(r)]] for r in mine], s=18, zorder=3)
                ax.axhline(0.0, color="k", lw=0.6)
                ax.set_ylabel("min margin [J]")
            else:
                k = [codes[verdict_of(r)] for r in mine]
                ax.scatter(x, k, c=[colors[i] for i in k], s=24)
                ax.set_yticks(range(len(codes)), list(codes))
                ax.set_ylim(-0.5, len(codes) - 0.5)
            ax.set_xlabel(fa.label(a.path))
            if a.scale == "log":
                ax.set_xscale("log")
            _clip_axis(ax, "x", x, fa)
            continue
        b, fb = axes[1], facts[1]
        if heat:
            xs, ys = a.grid(), b.grid()
            Z = np.full((len(ys), len(xs)), np.nan)
            ix = {v: i for i, v in enumerate(xs)}
            iy = {v: i for i, v in enumerate(ys)}
            for r in mine:
                i, j = iy.get(r[b.path]), ix.get(r[a.path])
                if i is None or j is None:
                    continue
                Z[i, j] = codes[verdict_of(r)] if what == "verdict" else margin_of(r)
            X = cell_edges(xs, a.scale, fa.lower, fa.upper)
            Y = cell_edges(ys, b.scale, fb.lower, fb.upper)
            mappable = (ax.pcolormesh(X, Y, Z, cmap=vcmap, norm=vnorm) if what == "verdict"
                        else ax.pcolormesh(X, Y, Z, cmap="RdBu", norm=mnorm))
        else:
            x = np.array([r[a.path] for r in mine], dtype=float)
            y = np.array([r[b.path] for r in mine], dtype=float)
            if what == "verdict":
                mappable = ax.scatter(x, y, c=[codes[verdict_of(r)] for r in mine],
                                      cmap=vcmap, norm=vnorm, s=22)
            else:
                mappable = ax.scatter(x, y, c=[margin_of(r) for r in mine], cmap="RdBu",
                                      norm=mnorm, s=22)
        ax.set_xlabel(fa.label(a.path))
        ax.set_ylabel(fb.label(b.path))
        if a.scale == "log":
            ax.set_xscale("log")
        if b.scale == "log":
            ax.set_yscale("log")
        if not heat:
            _clip_axis(ax, "x", x, fa)
            _clip_axis(ax, "y", y, fb)
    if mappable is not None:
        cb = fig.colorbar(mappable, ax=list(axs))
        if what == "verdict":
            cb.set_ticks(range(len(codes)), labels=list(codes))
        else:
            cb.set_label("min margin [J]")
    if len(axes) > 2:
        fig.suptitle(f"first two of {len(axes)} varied fields: {', '.join(paths)}", fontsize=9)
    return fig


def cell_edges(values: Sequence[float], scale: str, lower: float = -np.inf,
               upper: float = np.inf) -> np.ndarray:
    """Cell edges around grid values, the outer two cut at the field's bounds.

    Midpoints between neighbours (geometric on a log axis); the outer edges extend by half
    a cell, but never past ``lower`` or ``upper`` (a map of ``K = 0 .. 5 W/K`` starts at
    ``K = 0``, not at ``-0.5``).

    Parameters
    ----------
    values : sequence of float
        The grid values, increasing.
    scale : str
        ``log`` for geometric midpoints (all values > 0), else arithmetic.
    lower, upper : float
        The field's bounds.

    Returns
    -------
    ndarray
        ``len(values) + 1`` increasing edges.
    """
    v = np.asarray(values, dtype=float)
    log = scale == "log" and bool(np.all(v > 0))
    if len(v) == 1:
        edges = np.array([v[0] * 0.9, v[0] * 1.1]) if log else np.array([v[0] - 0.5, v[0] + 0.5])
    elif log:
        lv = np.log(v)
        mid = (lv[1:] + lv[:-1]) / 2
        edges = np.exp(np.concatenate([[lv[0] - (mid[0] - lv[0])], mid,
                                       [lv[-1] + (lv[-1] - mid[-1])]]))
    else:
        mid = (v[1:] + v[:-1]) / 2
        edges = np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])
    edges[0] = max(edges[0], lower)
    edges[-1] = min(edges[-1], upper)
    return edges


def _clip_axis(ax, which: str, values: np.ndarray, facts) -> None:
    """Keep an axis of sample positions inside the field's bounds."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if not values.size:
        return
    lo, hi = (ax.get_xlim() if which == "x" else ax.get_ylim())
    lo, hi = max(lo, facts.lower) if facts.lower > -np.inf else lo, min(hi, facts.upper)
    if (which == "x" and ax.get_xscale() == "log") or (which == "y" and ax.get_yscale() == "log"):
        if lo <= 0:
            return
    if lo < hi:
        (ax.set_xlim if which == "x" else ax.set_ylim)(lo, hi)
