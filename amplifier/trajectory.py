"""The simulated record that the monitor, the reports and the plots read."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

COLUMNS: dict[str, tuple[str, str]] = {
    "t": ("s", "time"),
    "x": ("m", "piston position"),
    "v": ("m/s", "piston velocity"),
    "p": ("Pa", "chamber pressure (absolute)"),
    "T": ("K", "chamber air temperature"),
    "m": ("kg", "chamber air mass"),
    "u": ("1", "valve command held over the control period, -1..1"),
    "spool": ("1", "valve opening after the spool lag, -1..1"),
    "mdot_in": ("kg/s", "mass flow into the chamber"),
    "mdot_out": ("kg/s", "mass flow out of the chamber"),
    "Q": ("W", "heat into the gas"),
    "Fh": ("N", "human force on the machine"),
    "Fe": ("N", "environment force on the machine"),
    "Fa": ("N", "actuator force P A1 - Patm Ap (double-acting: P A1 - P2 A2 - Patm Ar)"),
    "Fa_ref": ("N", "controller's desired actuator force (Fa where it has none)"),
    "Ff": ("N", "friction force"),
    "Fstop": ("N", "end-stop force"),
    "x_ref": ("m", "the human's motion target (x where the human has none)"),
    "s": ("W", "supply rate ((rho+1) Fh + Fe) v"),
    "supplied": ("J", "integral of s"),
    "W_ex": ("J", "exergy of the chamber air (double-acting: the joint W_ex2)"),
    "W_adb": ("J", "adiabatic storage of the chamber air (double-acting: W_adb2)"),
    "W_iso": ("J", "isothermal storage of the chamber air (double-acting: W_iso2)"),
    "S_kinetic": ("J", "locked-system kinetic energy (Mp + Mv) v^2 / 2"),
    "S_controller": ("J", "energy held by the controller itself"),
    "S": ("J", "storage function of the monitor"),
    "margin": ("J", "supplied + c2"),
    "mech": ("J", "integral of -Fa v (mechanical exergy port)"),
    "flow": ("J", "integral of Pi_flow (fluid exergy port)"),
    "heat": ("J", "integral of Q (1 - T0/T) (thermal exergy port, <= 0)"),
    "air_in": ("kg", "integral of mdot_in"),
    "friction": ("J", "integral of -Ff v, energy dissipated by friction"),
    "human_work": ("J", "integral of Fh v, the human's work on the machine"),
    "stop_work": ("J", "integral of Fstop v, the end stops' work on the machine"),
    # the rod side of a double-acting actuator (docs/physics.md §10): only on such a run,
    # whose W_ex, W_adb, W_iso are the joint storages and flow, heat, air_in both chambers'
    "p2": ("Pa", "rod-side chamber pressure (absolute)"),
    "T2": ("K", "rod-side chamber air temperature"),
    "m2": ("kg", "rod-side chamber air mass"),
    "mdot_in2": ("kg/s", "mass flow into the rod-side chamber"),
    "mdot_out2": ("kg/s", "mass flow out of the rod-side chamber"),
    "Q2": ("W", "heat into the rod-side gas"),
    "u2": ("1", "rod-side valve command (dual_three_way), -1..1"),
    "W_ex_cap": ("J", "the cap-side chamber's part of the joint exergy W_ex2 (§10)"),
    "W_ex_rod": ("J", "the rod-side chamber's part of the joint exergy W_ex2 (§10)"),
    "mech2": ("J", "integral of p2 A2 v, the rod side's share of mech"),
    "flow2": ("J", "integral of Pi_flow2, the rod side's share of flow"),
    "heat2": ("J", "integral of Q2 (1 - T0/T2), the rod side's share of heat (<= 0)"),
}
"""Every time-series column: ``name -> (unit, meaning)``; CSV order follows this dict.

The one table of column names and units: ``timeseries.csv``, the ``units`` of
``report.json`` and :attr:`Trajectory.units` all read it (through :func:`unit` and
:func:`units`). ``"1"`` marks a dimensionless column."""


def unit(name: str) -> str | None:
    """The unit of time-series column ``name`` (``"1"``: dimensionless).

    Parameters
    ----------
    name : str
        A column name.

    Returns
    -------
    str or None
        Its SI unit, e.g. ``"Pa"``; None for a column not in :data:`COLUMNS` (an extra
        column a trajectory may carry; every column the simulator writes is in the table,
        and the tests hold it to that).
    """
    entry = COLUMNS.get(name)
    return None if entry is None else entry[0]


def units(names) -> dict[str, str | None]:
    """``name -> unit`` for the given column names, in their order (see :func:`unit`)."""
    return {name: unit(name) for name in names}


@dataclass
class Trajectory:
    """A simulated run: samples plus what is needed to judge and report it.

    Attributes
    ----------
    scenario, controller : str
        Names of the scenario and the controller.
    columns : dict of str to ndarray
        Samples at the output rate, keys and units as in :data:`COLUMNS` (``S`` and
        ``margin`` are added by the monitor).
    rho : float
        The controller's supply-rate gain.
    status : str
        ``ok`` or ``failed``.
    reason : str or None
        Why the run failed, with the time and state.
    has_force_reference, has_position_reference : bool
        Whether ``Fa_ref`` and ``x_ref`` are real targets (tracking errors are then reported).
    solver : dict
        ``method``, ``rhs_evaluations``, ``steps``, ``wall_time`` s, ``rtol``.
    diagnostics : dict
        The controller's own numbers (:meth:`amplifier.controllers.base.Controller.diagnostics`).
    tolerance : float or None
        The scenario's ``monitor.tolerance`` J where known: the default of
        :func:`amplifier.judge`.
    source : dict
        Where the scenario came from and the versions that computed the run
        (:func:`amplifier.provenance.source`; ``report.json``'s ``source``).
    envelope : dict or None
        Whether the run stays inside its controller's declared operating envelope
        (:func:`amplifier.envelope.check`; ``report.json``'s ``envelope``); None where the
        controller declares none.
    """

    scenario: str
    controller: str
    columns: dict[str, np.ndarray]
    rho: float = 0.0
    status: str = "ok"
    reason: str | None = None
    has_force_reference: bool = False
    has_position_reference: bool = False
    solver: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    tolerance: float | None = None
    source: dict = field(default_factory=dict)
    envelope: dict | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __repr__(self) -> str:
        t = self.columns.get("t")
        n = 0 if t is None else len(t)
        span = f"{float(t[-1]):.6g} s" if n else "0 s"
        reason = f", reason={self.reason!r}" if self.status != "ok" and self.reason else ""
        return (f"Trajectory(scenario={self.scenario!r}, controller={self.controller!r}, "
                f"status={self.status!r}, samples={n}, duration={span}{reason})")

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.columns["t"])

    @property
    def t(self) -> np.ndarray:
        """The sample times, s (the ``t`` column)."""
        return self.columns["t"]

    def plot(self, what: str = "tracking", *, verdict=None, fig=None):
        """One of the run folder's figures of this run (docs/reference.md, "The run folder").

        Parameters
        ----------
        what : {"tracking", "chamber", "storage", "exergy_balance"}
            ``tracking``: position and forces; ``chamber``: pressures, temperatures, flows
            and valve commands; ``storage``: the storage functions, the supply-rate integral
            and the passivity margin; ``exergy_balance``: the exergy books (docs/physics.md §8).
        verdict : Verdict, optional
            Its verdict (:func:`amplifier.judge`; computed when needed and None).
        fig : matplotlib.figure.Figure or SubFigure, optional
            An empty figure to fill; a new one when None.

        Returns
        -------
        matplotlib.figure.Figure

        Raises
        ------
        ValueError
            For an unknown ``what``.
        """
        from amplifier import plots

        draw = {"tracking": plots.plot_tracking, "chamber": plots.plot_chamber,
                "storage": plots.plot_storage, "exergy_balance": plots.plot_exergy_balance}
        if what not in draw:
            raise ValueError(f"what: expected one of {', '.join(map(repr, draw))}, got {what!r}")
        if what == "chamber":
            return draw[what](self, fig=fig)
        return draw[what](self, verdict, fig=fig)

    @property
    def units(self) -> dict[str, str | None]:
        """``column name -> unit`` for every column (from :data:`COLUMNS`), e.g. ``"p": "Pa"``
        (None for an extra column outside the table)."""
        return units(self.columns)

    def to_frame(self):
        """The columns as a :class:`pandas.DataFrame`, one row per sample.

        Column names are those of :attr:`columns` (the ``timeseries.csv`` header); their
        units are in :attr:`units` and in the frame's ``attrs["units"]``.

        Returns
        -------
        pandas.DataFrame

        Raises
        ------
        ImportError
            If pandas is not installed (``pip install pandas``; the columns are plain
            numpy arrays in :attr:`columns` without it).
        """
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Trajectory.to_frame needs pandas, which is not installed: "
                              "pip install pandas (or use Trajectory.columns, a dict of "
                              "numpy arrays)") from None
        frame = pd.DataFrame({name: np.asarray(values) for name, values in self.columns.items()})
        frame.attrs["units"] = self.units
        return frame
