"""The figures: drawn on the caller's axes, returned, legends clear of the data, violations
visible on any scale, sweep maps labelled with units and kept inside the fields' bounds."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from matplotlib.figure import Figure

from amplifier import passivity, plots
from amplifier.fields import FieldFacts
from amplifier.trajectory import Trajectory


def synthetic(n: int = 2001, dip: float = -0.01, peak: float = 150.0) -> Trajectory:
    """A 10 s run whose margin climbs from 1 J to ``peak`` J but dips to ``dip`` J at one
    sample (c2 = 1 J, supplied = margin - 1), with every column a figure reads."""
    t = np.linspace(0.0, 10.0, n)
    margin = 1.0 + (peak - 1.0) * t / 10.0
    margin[np.argmin(np.abs(t - 2.02))] = dip  # one sample: a violation of zero duration
    cols = {"t": t, "x": 0.1 + 0.05 * np.sin(t), "v": 0.05 * np.cos(t), "p": 2e5 + 1e4 * np.sin(t),
            "T": 293.15 + np.sin(3 * t), "m": np.full(n, 1e-4), "u": np.clip(np.sin(2 * t), -1, 1),
            "mdot_in": 1e-3 * np.maximum(np.sin(t), 0), "mdot_out": 1e-3 * np.maximum(-np.sin(t), 0),
            "Fh": 10 * np.sin(t), "Fe": -5 * np.sin(t), "Fa": 50 * np.sin(t),
            "Fa_ref": 52 * np.sin(t), "x_ref": 0.1 + 0.05 * np.sin(t) + 1e-3,
            "S_kinetic": np.zeros(n), "S_controller": np.zeros(n), "W_ex": np.ones(n),
            "W_adb": np.full(n, 0.8), "W_iso": np.full(n, 1.2), "supplied": margin - 1.0,
            "mech": -0.1 * t, "flow": 0.1 * t, "heat": np.zeros(n), "air_in": 1e-5 * t,
            "friction": 0.01 * t}
    return Trajectory("synthetic", "test", cols, rho=5.0, has_force_reference=True,
                      has_position_reference=True)


@pytest.fixture(scope="module")
def judged():
    traj = synthetic()
    return traj, passivity.judge(traj)


PANELS = [plots.plot_position, plots.plot_forces, plots.plot_storages, plots.plot_supplied,
          plots.plot_margin, plots.plot_exergy_books, plots.plot_closure]
COMPOSITES = {plots.plot_tracking: 2, plots.plot_storage: 3, plots.plot_exergy_balance: 2}


@pytest.mark.parametrize("draw", PANELS, ids=lambda f: f.__name__)
def test_panel_draws_on_the_given_axes_and_returns_its_figure(draw, judged):
    traj, verdict = judged
    fig = Figure()
    ax = fig.subplots()
    assert draw(traj, verdict, ax=ax) is fig
    assert ax.lines and len(fig.axes) == 1
    own = draw(traj, verdict)
    assert isinstance(own, Figure) and own is not fig and own.axes[0].lines


@pytest.mark.parametrize("draw", [plots.plot_pressure, plots.plot_temperature, plots.plot_flows],
                         ids=lambda f: f.__name__)
def test_chamber_panels_take_an_axes(draw, judged):
    traj, _ = judged
    fig = Figure()
    ax = fig.subplots()
    assert draw(traj, ax=ax) is fig and ax.lines


@pytest.mark.parametrize("draw,n", list(COMPOSITES.items()), ids=lambda f: getattr(f, "__name__", ""))
def test_composite_fills_the_given_figure(draw, n, judged):
    traj, verdict = judged
    fig = Figure()
    assert draw(traj, verdict, fig=fig) is fig and len(fig.axes) == n
    assert len(plots.plot_chamber(traj, fig=Figure()).axes) == 4  # three panels and u's axis


def test_verdict_is_computed_when_not_given(judged):
    traj, verdict = judged
    fig = plots.plot_margin(traj)
    assert f"min {verdict.min_margin:.4g} J" in fig.axes[0].get_title()


def _overlaps(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_legends_never_cover_the_data(judged):
    traj, verdict = judged
    figures = {**plots.run_figures(traj, verdict, ambient_p=1e5, supply_p=6e5, ambient_T=293.15),
               "comparison.png": plots.plot_comparison([("a", traj, verdict), ("b", traj, verdict)])}
    for name, fig in figures.items():
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        panels = [ax for ax in fig.axes if ax.get_legend() is not None]
        assert panels, name
        data_boxes = [ax.get_window_extent(renderer) for ax in fig.axes]
        for ax in panels:
            legend = ax.get_legend().get_window_extent(renderer)
            assert not any(_overlaps(legend, box) for box in data_boxes), (name, ax.get_title())
            assert legend.x1 <= fig.bbox.x1 + 1, f"{name}: legend cut off at the right"


@pytest.mark.parametrize("dip", [-0.01, -1e-4])
def test_a_tiny_violation_stands_out_next_to_a_large_margin(dip):
    traj = synthetic(dip=dip, peak=150.0)
    verdict = passivity.judge(traj)
    assert len(verdict.violations) == 1 and verdict.min_margin == pytest.approx(dip)
    fig = plots.plot_margin(traj, verdict)
    ax = fig.axes[0]
    fig.canvas.draw()
    (_, y_zero), (_, y_dip), (_, y_top) = ax.transData.transform(
        [(2.02, 0.0), (2.02, dip), (2.02, 150.0)])
    height = ax.get_window_extent().height
    assert y_zero - y_dip > 0.05 * height   # the dip is clearly below zero ...
    assert y_top - y_zero > 0.3 * height    # ... and the peak still far above
    markers = [line for line in ax.lines if line.get_marker() == "v"]
    assert markers and np.allclose(markers[0].get_ydata(), [verdict.min_margin])
    bands = ax.collections
    assert bands, "violation not shaded"
    xs = bands[0].get_paths()[0].vertices[:, 0]
    assert xs.max() - xs.min() >= 0.004 * 10.0 - 1e-12  # at least 0.4 % of the time span
    assert xs.min() <= 2.02 <= xs.max()


def test_margin_on_a_linear_axis_too(judged):
    traj, verdict = judged
    assert plots.plot_margin(traj, verdict, scale="linear").axes[0].get_yscale() == "linear"
    with pytest.raises(ValueError, match="scale"):
        plots.plot_margin(traj, verdict, scale="log")


# ---------------------------------------------------------------- sweep maps


@given(st.lists(st.integers(0, 10**6), min_size=1, max_size=12, unique=True),
       st.sampled_from([1e-3, 1.0, 1e3]), st.sampled_from(["lin", "log"]))
def test_cell_edges_stay_inside_the_bounds(steps, unit, scale):
    values = sorted(unit * k for k in steps)  # a grid of distinct values, the lowest maybe 0
    if scale == "log":
        values = [v for v in values if v > 0] or [1.0]
    edges = plots.cell_edges(values, scale, lower=0.0)
    assert len(edges) == len(values) + 1
    assert edges[0] >= 0.0
    assert np.all(np.diff(edges) > 0)
    assert np.all(edges[:-1] <= values) and np.all(np.asarray(values) <= edges[1:])


class _Axis:
    def __init__(self, path, values, scale="lin"):
        self.path, self.values, self.scale = path, values, scale

    def grid(self):
        return list(self.values)


def test_sweep_map_axes_carry_units_and_respect_bounds():
    ks, stiff = [0.0, 2.5, 5.0], [1e4, 1e5, 1e6]
    rows = [{"actuator.heat_transfer.K": k, "environment.1.stiffness": e, "controller": "c",
             "status": "ok", "passive": k > 1, "min_margin": k - 1.0} for k in ks for e in stiff]
    codes = {"passive": 0, "not passive": 1, "failed": 2, "invalid": 3}
    axes = [_Axis("actuator.heat_transfer.K", ks), _Axis("environment.1.stiffness", stiff, "log")]
    facts = [FieldFacts("W/K", 0.0), FieldFacts("N/m", 0.0)]
    for what in ("verdict", "margin"):
        fig = plots.plot_sweep_map(what, rows, axes, ["c"], None, codes=codes,
                                   colors=["g", "r", "0.5", "k"],
                                   verdict_of=lambda r: "passive" if r["passive"] else "not passive",
                                   facts=facts)
        ax = fig.axes[0]
        assert ax.get_xlabel() == "actuator.heat_transfer.K [W/K]"
        assert ax.get_ylabel() == "environment.1.stiffness [N/m]"
        assert ax.get_xlim()[0] >= 0.0
    one = plots.plot_sweep_map("margin", rows, axes[:1], ["c"], None, codes=codes,
                               colors=["g", "r", "0.5", "k"],
                               verdict_of=lambda r: "passive", facts=facts[:1])
    assert one.axes[0].get_xlim()[0] >= 0.0 and one.axes[0].get_ylabel() == "min margin [J]"


# ---------------------------------------------------------------- comparison and both actuators


def double_acting(traj: Trajectory, dual: bool = True) -> Trajectory:
    """``traj`` with the rod side's columns of a double-acting run (``u2``: dual 3-way)."""
    import dataclasses

    n, t = traj.n, traj.columns["t"]
    cols = dict(traj.columns, p2=1.6e5 + 4e3 * np.cos(t), T2=293.15 + np.cos(2 * t),
                m2=np.full(n, 8e-5), mdot_in2=np.zeros(n), mdot_out2=np.zeros(n), Q2=np.zeros(n),
                W_ex_cap=0.6 * traj.columns["W_ex"], W_ex_rod=0.4 * traj.columns["W_ex"])
    if dual:
        cols["u2"] = -traj.columns["u"]
    return dataclasses.replace(traj, columns=cols)


def _labels(fig) -> set[str]:
    return {line.get_label() for ax in fig.axes for line in ax.get_lines()}


@pytest.mark.parametrize("double", [False, True], ids=["single", "double"])
def test_comparison_draws_every_quantity_in_its_own_panel(double):
    """``comparison.png``: position, Fh, Fa, the pressure(s) and the margin, one panel each,
    every panel with a curve of every controller; the rod side's pressure where
    double-acting."""
    base = synthetic()
    runs = []
    for k, scale in enumerate((1.0, 15.0, 0.5, 3.0, 1.0, 8.0)):  # 6 controllers
        tr = double_acting(base) if double else base
        tr = Trajectory(tr.scenario, f"c{k}", dict(tr.columns, Fa=scale * tr.columns["Fa"]),
                        rho=tr.rho, has_force_reference=True, has_position_reference=True)
        runs.append((f"c{k}", tr, passivity.judge(tr)))
    fig = plots.plot_comparison(runs)
    titles = [ax.get_title() for ax in fig.axes]
    assert len(fig.axes) == (6 if double else 5)
    assert any("Human force Fh" in x for x in titles) and any("Actuator force" in x for x in titles)
    assert any("rod side" in x for x in titles) == double
    for ax in fig.axes:
        assert len([ln for ln in ax.get_lines() if ln.get_label().startswith("c")]) >= 6
    fa = next(ax for ax in fig.axes if ax.get_title().startswith("Actuator force"))
    assert fa.get_yscale() == "symlog"  # 0.5x next to 15x: the small curves stay readable


def test_pressure_axis_fits_the_swing_not_the_supply():
    """A 1.60-1.68 bar swing fills the pressure axis; the ambient and supply levels far
    outside it stay in the legend."""
    traj = synthetic()
    t = traj.columns["t"]
    traj.columns["p"] = 1.64e5 + 4e3 * np.sin(t)
    fig = plots.plot_pressure(traj, ambient_p=101325.0, supply_p=6e5)
    lo, hi = fig.axes[0].get_ylim()
    assert 1.55 < lo < 1.60 and 1.68 < hi < 1.73
    assert {"ambient 1.01 bar", "supply 6 bar"} <= _labels(fig)


def test_double_acting_figures_name_the_joint_exergy_its_parts_and_u2():
    traj = double_acting(synthetic())
    verdict = passivity.judge(traj)
    storage = plots.plot_storages(traj, verdict)
    names = _labels(storage)
    assert "W_ex (joint exergy of both chambers)" in names
    assert {"cap side's part of W_ex", "rod side's part of W_ex"} <= names
    flows = plots.plot_flows(traj)
    assert {"u2 (rod-side valve command)", "mdot_in (cap side)"} <= _labels(flows)
    single = plots.plot_storages(synthetic(), verdict)
    assert "W_ex (exergy)" in _labels(single) and not any("part" in x for x in _labels(single))
