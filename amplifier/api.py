"""The Python API: what ``hpa run`` and ``hpa compare`` do, for notebooks and scripts.

``import amplifier`` exposes these functions (docs/reference.md, "The Python API";
``docs/reference.md``)::

    s = amplifier.load("paper-sinusoid")                 # a file or a bundled scenario
    traj = amplifier.simulate(s, controller="pi_force")  # columns, units, to_frame()
    verdict = amplifier.judge(traj)                      # passive, c2, min_margin, violations
    result = amplifier.run(s, out="runs/mine")           # all three, and the run folder
    comparison = amplifier.compare(s, ["force_scaling", "closed"])

Bad input raises :class:`amplifier.scenario.ScenarioError`, whose message is the lines the
command line prints. Everything heavy is imported when first called, so ``import
amplifier`` stays light: it neither compiles the numba kernels nor touches matplotlib.

The simulation loop itself is :mod:`amplifier.simulation` and the comparison's rows and
folder :mod:`amplifier.comparison`; these functions are the API over them.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, Mapping, Sequence

if TYPE_CHECKING:  # the real imports are in the functions (import amplifier stays light)
    from amplifier.passivity import Verdict
    from amplifier.runner import RunResult
    from amplifier.scenario import Scenario
    from amplifier.trajectory import Trajectory

__all__ = ["load", "simulate", "judge", "run", "compare", "Comparison", "plant_model",
           "register_controller"]


# ---------------------------------------------------------------- scenarios


def load(path_or_name: str | Path | Scenario,
         overrides: Mapping[str, Any] | Sequence[str] | None = None) -> Scenario:
    """Read and validate a scenario, like ``hpa run SCENARIO --set ...`` does.

    Parameters
    ----------
    path_or_name : str, Path or Scenario
        A scenario YAML file, or the name of a bundled scenario (``hpa scenarios``) where no
        such file exists; or a scenario already in memory, to vary it with ``overrides``
        (the same as :meth:`amplifier.scenario.Scenario.with_overrides`).
    overrides : mapping or sequence of str, optional
        Fields to override by dotted path: ``{"actuator.heat_transfer.K": 2.0}`` (numbers,
        numpy's too, strings, booleans, None, lists and mappings of them), or ``--set``
        lines ``["actuator.heat_transfer.K=2.0"]`` (the value parsed as YAML).

    Returns
    -------
    amplifier.scenario.Scenario
        The validated scenario, every default filled in.

    Raises
    ------
    amplifier.scenario.ScenarioError
        With every problem found; ``str(error)`` is the lines ``hpa`` prints (file, line,
        field path, what was expected) and ``error.problems`` the list of them; a problem an
        override caused ends with ``(from overrides PATH=VALUE)``.
    TypeError
        An argument of the wrong type, naming it (:mod:`amplifier.arguments`).
    """
    from amplifier import arguments, scenario

    if isinstance(path_or_name, scenario.Scenario):
        return path_or_name.with_overrides(arguments.override_lines(overrides),
                                           origin="overrides")
    if not arguments.is_path(path_or_name):
        raise TypeError(f"path_or_name: expected a scenario file path (str or pathlib.Path), "
                        f"the name of a bundled scenario or a Scenario, got "
                        f"{arguments.kind(path_or_name)}")
    return scenario.load(path_or_name, arguments.override_lines(overrides), origin="overrides")


def _scenario(s: Scenario | str | Path) -> Scenario:
    """The validated scenario: ``s`` itself (validated again if it was copied around
    validation), or the scenario loaded from a path or bundled name (a ``TypeError`` naming
    the ``scenario`` argument for anything else)."""
    from amplifier import arguments, scenario

    arguments.scenario_source(s)
    if arguments.is_path(s):
        return load(s)
    return scenario.validated(s)


def _with_controller(s: Scenario, controller: Any) -> Scenario:
    """``s`` run by ``controller``: None (its own), a registered name, a mapping or a config."""
    from amplifier import scenario

    if controller is None:
        return s
    if isinstance(controller, str):
        return scenario.with_controller(s, scenario.controller_by_name(s, controller,
                                                                       option="controller"))
    return scenario.with_controller(s, controller)


def _is_controller_object(controller: Any) -> bool:
    if controller is None or isinstance(controller, (str, Mapping)):
        return False
    from amplifier.controllers.base import Controller

    return isinstance(controller, Controller)


# ---------------------------------------------------------------- one run


def simulate(scenario: Scenario | str | Path, controller: Any = None, *,
             progress: Callable[[float], None] | None = None) -> Trajectory:
    """Simulate a scenario once; the columns are those ``hpa run`` writes to ``timeseries.csv``.

    Parameters
    ----------
    scenario : Scenario, str or Path
        A scenario from :func:`load`, or a path or bundled name to load.
    controller : str, mapping, controller config or Controller, optional
        The scenario's own controller when None; a registered name (``hpa list``) with the
        scenario's settings for it or its defaults, like ``hpa run --controller``; a mapping
        ``{"type": "force_scaling", "rho": 5.0}``; or a built
        :class:`amplifier.controllers.base.Controller` object.
    progress : callable, optional
        Called with the simulated time (s) now and then.

    Returns
    -------
    amplifier.trajectory.Trajectory
        ``.columns`` (name -> numpy array, including ``S`` and ``margin`` J under the
        scenario's ``monitor.storage``), ``.units`` (name -> unit), ``.to_frame()``, and
        ``.status`` (``ok``, or ``failed`` with ``.reason``: the part simulated is kept).

    Raises
    ------
    amplifier.scenario.ScenarioError
        If the scenario or the controller is not valid.
    TypeError
        An argument of the wrong type, naming it (:mod:`amplifier.arguments`).
    KeyboardInterrupt
        Ctrl-C (or SIGTERM) during the simulation, once its recording is freed: a loop over
        runs stops.
    """
    from amplifier import arguments, passivity, report
    from amplifier import simulation as _simulate

    arguments.controller(controller)
    arguments.callback(progress)
    s = _scenario(scenario)
    if _is_controller_object(controller):
        traj = _simulate.simulate(s, controller, progress=progress)
    else:
        s = _with_controller(s, controller)
        traj = _simulate.simulate(s, progress=progress)
    traj.tolerance = s.monitor.tolerance
    verdict = passivity.judge(traj, s.monitor.storage, s.monitor.tolerance,
                              s.monitor.residual_tolerance)
    traj.columns = report.timeseries_columns(traj, verdict)
    return traj


def judge(trajectory: Trajectory, storage: str = "exergy", tolerance: float | None = None
          ) -> Verdict:
    """The passivity verdict on a trajectory, as in ``report.json`` (docs/physics.md §7).

    Parameters
    ----------
    trajectory : Trajectory
        From :func:`simulate`.
    storage : str
        The storage function judged by: ``exergy``, ``adiabatic`` or ``isothermal``
        (the other two are judged alongside, in ``.storages``).
    tolerance : float, optional
        Margin J below 0 still counted passive; the scenario's ``monitor.tolerance``
        when None.

    Returns
    -------
    amplifier.passivity.Verdict
        ``.passive``, ``.c2`` J, ``.min_margin`` J, ``.violations`` (``t_start`` s,
        ``t_end`` s, ``worst`` J), ``.max_generation`` J, ``.min_supplied`` J,
        ``.storages``, ``.energy_balance``, ``.tracking``, ``.air``.

    Raises
    ------
    ValueError
        For an unknown storage function or a negative or non-finite tolerance.
    TypeError
        An argument of the wrong type, naming it (:mod:`amplifier.arguments`).
    """
    from amplifier import arguments, passivity

    arguments.trajectory(trajectory)
    arguments.text(storage, "storage")
    tolerance = arguments.tolerance(tolerance)
    if storage not in passivity.STORAGES:
        raise ValueError(f"storage: unknown storage function {storage!r}; expected one of "
                         + ", ".join(repr(k) for k in passivity.STORAGES))
    if tolerance is None:
        tolerance = trajectory.tolerance
    if tolerance is None:
        from amplifier.scenario import Monitor

        tolerance = Monitor().tolerance
    return passivity.judge(trajectory, storage, float(tolerance))


def _check_out(out: Path, overwrite: bool, s, what: str) -> None:
    """Refuse ``out`` before anything runs, by the command line's rules
    (:func:`amplifier.output.check`; docs/reference.md, "Output folders")."""
    from amplifier import output

    output.check(out, overwrite=overwrite, what=what, option="out",
                 protect=[output.scenario_file(getattr(s, "source", None))],
                 hint="pass overwrite=True to replace it")


@contextmanager
def _claimed(out: str | Path | None, overwrite: bool, s, what: str) -> Iterator[None]:
    """Hold the lock of ``out`` for the block and check it (:func:`_check_out`) before
    and after taking it (:func:`amplifier.folder_lock.holding`): a thread or process
    already writing ``out`` makes this one raise
    :class:`amplifier.folder_lock.FolderInUse`; nothing to hold when ``out`` is None."""
    if out is None:
        yield
        return
    from amplifier import folder_lock

    _check_out(Path(out), overwrite, s, what)
    with folder_lock.holding(Path(out), "out", what):
        _check_out(Path(out), overwrite, s, what)
        yield


def run(scenario: Scenario | str | Path, controller: Any = None, *,
        out: str | Path | None = None, overwrite: bool = False, plots: bool = True,
        progress: Callable[[float], None] | None = None,
        timeseries_format: str = "csv") -> RunResult:
    """Simulate, judge and (with ``out``) write the run folder, as ``hpa run`` does.

    Parameters
    ----------
    scenario : Scenario, str or Path
        A scenario from :func:`load`, or a path or bundled name to load.
    controller : str, mapping or controller config, optional
        As in :func:`simulate` (not a built Controller: the run folder's ``scenario.yaml``
        must name it).
    out : str or Path, optional
        The run folder to write (docs/reference.md, "The run folder"); nothing is written when
        None.
    overwrite : bool
        Replace an existing run folder at ``out``.
    plots : bool
        Draw the PNG figures into the run folder.
    progress : callable, optional
        Called with the simulated time (s) now and then.
    timeseries_format : {"csv", "parquet"}
        The run folder's ``timeseries.csv``, or ``timeseries.parquet`` (needs pyarrow), as
        ``hpa run --format``.

    Returns
    -------
    amplifier.runner.RunResult
        ``.trajectory`` (as from :func:`simulate`), ``.verdict`` (under the scenario's
        ``monitor.storage``), ``.budget`` (its energy budgets,
        :class:`amplifier.budget.RunBudget`), ``.folder`` (or None) and ``.exit_code``
        (what ``hpa run`` would return: 0 passive, 1 violated, 3 failed).

    Raises
    ------
    amplifier.scenario.ScenarioError
        If the scenario or the controller is not valid.
    ValueError, ImportError
        For an unknown ``timeseries_format``, or ``parquet`` without pyarrow.
    amplifier.output.OutputError
        If ``out`` may not be written (a ``ValueError``; :class:`~amplifier.output.OutputExists`,
        also a ``FileExistsError``, when it exists and ``overwrite`` is False or it holds files
        ``hpa`` did not write; :class:`~amplifier.folder_lock.FolderInUse` while another
        thread or process writes it).
    TypeError
        An argument of the wrong type, naming it (:mod:`amplifier.arguments`).
    KeyboardInterrupt
        Ctrl-C (or SIGTERM) during the simulation, once the part simulated is written to
        ``out`` (``"status": "incomplete"``): ``.result`` is that run, ``.written`` its
        folder (None without ``out``).
    """
    from amplifier import arguments, report, runner

    arguments.controller(controller, built=False)
    out = arguments.folder(out)
    overwrite, plots = arguments.flag(overwrite, "overwrite"), arguments.flag(plots, "plots")
    arguments.callback(progress)
    report.check_timeseries_format(timeseries_format)
    s = _with_controller(_scenario(scenario), controller)
    with _claimed(out, overwrite, s, "run folder"):
        result = runner.run(s, out, overwrite=overwrite, plots=plots, progress=progress,
                            timeseries_format=timeseries_format)
    _raise_if_interrupted(result)
    traj = result.trajectory
    traj.tolerance = s.monitor.tolerance
    traj.columns = report.timeseries_columns(traj, result.verdict)
    return result


def _raise_if_interrupted(result: RunResult) -> None:
    """Ctrl-C (or SIGTERM) during :func:`run`: raise ``KeyboardInterrupt`` once the part
    simulated is written (``out``), so that a loop over runs stops; the exception's
    ``result`` is the incomplete run and ``written`` its folder (or None)."""
    tr = result.trajectory
    if tr.status != "incomplete":
        return
    by = (tr.solver or {}).get("interrupted_by", "SIGINT")
    where = (f"; the part simulated was written to {result.folder} (status: incomplete)"
             if result.folder is not None else "")
    exc = KeyboardInterrupt(f"interrupted by {by} at t = "
                            f"{tr.columns['t'][-1] if tr.n else 0.0:.6g} s{where}")
    exc.signal_name, exc.result, exc.written = by, result, result.folder
    raise exc


# ---------------------------------------------------------------- several controllers


@dataclass
class Comparison:
    """One scenario run by several controllers (``hpa compare``).

    Attributes
    ----------
    scenario : str
        The scenario's name.
    rows : list of dict
        One row per controller, the rows of ``comparison.json`` (docs/reference.md, "The
        comparison folder"): ``controller``, ``status``, ``passive``, ``storages``,
        ``min_margin`` J, ``first_violation`` s, ``energy_extracted`` J,
        ``force_rms_error`` N, ``position_rms_error`` m, ``air_mass_used`` kg,
        ``heat_destroyed`` J, ...
    runs : dict of str to RunResult
        ``row label -> run`` (trajectory, verdict and, with a folder, its run folder) of
        every controller that ran.
    folder : Path or None
        The comparison folder written, if any.
    """

    scenario: str
    rows: list[dict]
    runs: dict = field(default_factory=dict)
    folder: Path | None = None

    def __repr__(self) -> str:
        verdicts = ", ".join(
            f"{r['controller']}: " + (r["status"] if r["status"] != "ok" else
                                      "passive" if r["passive"] else "NOT passive")
            for r in self.rows)
        where = f", folder={str(self.folder)!r}" if self.folder is not None else ""
        return f"Comparison(scenario={self.scenario!r}, {{{verdicts}}}{where})"

    def plot(self, fig=None):
        """The overlay of the controllers (``comparison.png``:
        :func:`amplifier.plots.plot_comparison`).

        Parameters
        ----------
        fig : matplotlib.figure.Figure or SubFigure, optional
            An empty figure to fill; a new one when None.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from amplifier import plots

        return plots.plot_comparison(self, fig=fig)

    def to_frame(self):
        """The rows as a :class:`pandas.DataFrame` indexed by controller (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Comparison.to_frame needs pandas, which is not installed: "
                              "pip install pandas (or use Comparison.rows)") from None
        flat = [{k: v for k, v in row.items() if not isinstance(v, dict)} for row in self.rows]
        return pd.DataFrame(flat).set_index("controller")


def compare(scenario: Scenario | str | Path, controllers: Sequence[Any] | None = None, *,
            out: str | Path | None = None, overwrite: bool = False, jobs: int = 1,
            timeseries_format: str = "csv") -> Comparison:
    """Run one scenario once per controller and compare them, as ``hpa compare`` does.

    Parameters
    ----------
    scenario : Scenario, str or Path
        A scenario from :func:`load`, or a path or bundled name to load.
    controllers : sequence, optional
        Registered names, mappings or controller configs; the scenario's ``controllers:``
        list (or its one ``controller``) when None.
    out : str or Path, optional
        Write the comparison folder there (``comparison.json``, ``comparison.md``, the
        overlay plot, a run folder per controller); in memory when None. A missing or
        empty folder is written; an existing one only with ``overwrite``.
    overwrite : bool
        Replace an existing comparison folder at ``out``.
    jobs : int
        Parallel processes when writing a folder (0: one per core).
    timeseries_format : {"csv", "parquet"}
        Each run folder's time series with ``out``, as ``hpa compare --format``.

    Returns
    -------
    Comparison
        ``.rows`` (as in ``comparison.json``), ``.runs`` (label -> RunResult), ``.folder``;
        ``.plot()`` draws ``comparison.png``, ``.to_frame()`` the rows as a DataFrame.

    Raises
    ------
    amplifier.scenario.ScenarioError
        If the scenario or a controller is not valid, or the list is empty.
    amplifier.output.OutputError
        If ``out`` may not be written, as for :func:`run` (nothing is run).
    TypeError
        An argument of the wrong type, naming it (:mod:`amplifier.arguments`).
    KeyboardInterrupt
        Ctrl-C (or SIGTERM): in memory, at once; with ``out``, once the comparison of what
        ran is written (:class:`amplifier.workers.Stopped`).
    """
    from amplifier import arguments, runner
    from amplifier import comparison as _compare
    from amplifier import scenario as _scenario_module

    controllers = arguments.controllers(controllers)
    out = arguments.folder(out)
    overwrite = arguments.flag(overwrite, "overwrite")
    jobs = arguments.jobs(jobs)
    s = _scenario(scenario)
    if controllers is None:
        configs = _scenario_module.controller_configs(s)
    else:
        configs = [_with_controller(s, c).controller for c in controllers]
    if not configs:
        raise _scenario_module.ScenarioError([f"{s.source}: controllers: expected at least "
                                              f"one controller, got none"])
    if out is not None:
        from amplifier import report

        report.check_timeseries_format(timeseries_format)
        runs: dict = {}
        with _claimed(out, overwrite, s, "comparison folder"):
            rows, folder = _compare.compare(s, configs, out, jobs=jobs, overwrite=overwrite,
                                            timeseries_format=timeseries_format, runs=runs)
        return Comparison(s.name, rows, runs, folder)
    names = _compare.folder_names(configs)
    runs = {}
    rows = []
    for name, cfg in zip(names, configs):
        result = runner.run(_scenario_module.with_controller(s, cfg), None, plots=False,
                            keep_interrupted=False)  # Ctrl-C: KeyboardInterrupt, no rows
        row = _compare.comparison_row(name, result, s)
        row["inner"] = getattr(getattr(cfg, "inner", None), "type", None)
        runs[name] = result
        rows.append(row)
    return Comparison(s.name, rows, runs, None)


# ---------------------------------------------------------------- the plant as a system


def plant_model(scenario: Scenario | str | Path, controller: Any = None):
    """The plant of a scenario as the simulator builds it, for
    :func:`amplifier.plant.to_nlsys` and the plant's own functions (docs/physics.md §1-§5,
    §10).

    Parameters
    ----------
    scenario : Scenario, str or Path
        A scenario from :func:`load`, or a path or bundled name to load.
    controller : str, mapping or controller config, optional
        As in :func:`simulate`; its supply-rate gain ``rho`` enters the plant's supply-rate
        output ``s`` W (the scenario's own controller when None).

    Returns
    -------
    amplifier.plant.PlantModel
        Its parameters (``.named``, SI units), human profile and environment;
        ``amplifier.plant.to_nlsys(model)`` is a python-control ``nlsys`` with inputs
        ``u``, ``Fh`` N, ``Fe`` N and outputs ``x`` m, ``v`` m/s, ``p`` Pa, ``T`` K,
        ``Fa`` N (and ``p2`` Pa where double-acting).

    Raises
    ------
    amplifier.scenario.ScenarioError
        If the scenario or the controller is not valid.
    """
    from amplifier import assemble
    from amplifier.controllers import registry

    s = _with_controller(_scenario(scenario), controller)
    period = 0.0 if s.simulation.control_rate is None else 1.0 / s.simulation.control_rate
    probe = assemble.plant_model(s)
    built = registry.build(s.controller, assemble.plant_info(probe, period), s.base_dir)
    return assemble.plant_model(s, rho=built.rho)


# ---------------------------------------------------------------- controllers


def register_controller(cls: type) -> type:
    """Make controller class ``cls`` available by its ``name`` in this process, as an
    installed plug-in is everywhere (docs/writing-controllers.md): in scenarios
    (``controller: {type: NAME}``, a wrapper's ``inner:``), :func:`simulate`,
    :func:`compare`, :func:`amplifier.sweep` and :func:`amplifier.worst`.

    Worker processes see it where they are forked from this one (Linux); elsewhere pass
    ``jobs=1`` or install the controller as a plug-in. Registering a class again under
    the name it registered before replaces it (a notebook cell run again).

    Parameters
    ----------
    cls : type
        A subclass of :class:`amplifier.controllers.base.Controller` with a ``name``, a
        ``description``, a ``sample`` and a ``Config`` (every field with its unit).

    Returns
    -------
    type
        ``cls`` itself, so that the function also serves as a class decorator.

    Raises
    ------
    TypeError
        If ``cls`` is not a controller class.
    ValueError
        If it breaks the interface (one sentence per problem), or its name is already a
        bundled controller's or an installed plug-in's.
    """
    from amplifier.controllers import registry

    return registry.register(cls)
