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
``controller:``). Its scenario is the validated base with the varied sections re-validated
(:mod:`amplifier.sweeps.numeric`; the same scenario as :func:`amplifier.scenario.apply_overrides`
and :func:`amplifier.scenario.from_dict` give, which build an invalid variant or one with
another controller, for their error lines). On the compiled path it is simulated without
time series and judged from the raw record in compiled code (:mod:`amplifier.summary`: the
numbers of the row, equal to the passivity monitor's on the full trajectory); on the pure
path by :func:`amplifier.runner.run` without a run folder (simulate and judge, no plots).

The sweep folder (docs/reference.md):

- ``results.csv``: one row per (variant, controller), written and flushed as each
  finishes, then sorted into variant order when the sweep is done (an interrupted one
  keeps its rows in completion order until ``--resume`` finishes it). Columns: the
  variant's index ``variant`` (its place in the grid, last axis fastest, or the sample's
  ``i``), the varied paths, then ``controller``, ``status`` (``ok``; ``failed`` when the
  simulation failed, judged on the part simulated; ``invalid`` when the values make an
  invalid scenario; ``error`` for anything else), ``passive``, ``c2``, ``min_margin``,
  ``max_generation`` J, ``force_rms_error`` N, ``position_rms_error`` m,
  ``air_mass_used`` kg, ``exergy_residual`` (the numbers of a ``comparison.json`` row),
  ``passive_exergy``, ``passive_adiabatic``, ``passive_isothermal``, ``inside_envelope``
  (the variant inside its controller's declared operating envelope, empty where it
  declares none: :mod:`amplifier.envelope`) and ``reason``. Floats
  are written with ``repr`` (round-trip exact); an empty cell is a missing value.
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
Modules, one job each: :mod:`~amplifier.sweeps.axes` (``--vary``, the variants),
:mod:`~amplifier.sweeps.variant` (one variant in a worker), :mod:`~amplifier.sweeps.results`
(``results.csv``/``.parquet``), :mod:`~amplifier.sweeps.executors` (local pool, inline, Dask),
:mod:`~amplifier.sweeps.engine`
(:func:`run_sweep`) and :mod:`~amplifier.sweeps.report` (``sweep.md`` and its maps); the
command line is :mod:`amplifier.cli.sweep`. Their public names are re-exported here:
``from amplifier import sweeps; sweeps.run_sweep(...)``. :func:`run_variant` is looked up
here by the workers, so replacing it (``monkeypatch.setattr(sweeps, "run_variant", f)``)
reaches forked workers too.
"""

from __future__ import annotations

from amplifier.sweeps.axes import (Axis, _fmt, _number, count_variants, grid_variants,
                                  integer_axis, parse_vary, sample_variant, variants)
from amplifier.sweeps.engine import (Interrupted, SweepResult, _check_path, _error_row,
                                     _field_value, _is_int_field, _record, _tkey, check_plan,
                                     check_samples, claim, prepare, run_sweep)
from amplifier.sweeps.executors import (BATCH_MAX, DaskExecutor, InlineExecutor,
                                       LocalExecutor, batch_size)
from amplifier.sweeps.report import (VERDICT_CODES, VERDICT_COLORS, _plots, verdict_of,
                                    write_report)
from amplifier.sweeps.results import (BOOL_COLUMNS, FLOAT_COLUMNS, INDEX_COLUMN, RESULT_COLUMNS,
                                      STATUSES, ResultWriter, _cell, format_row, header, key_of,
                                      parse_row, read_results, sort_results, varied_paths,
                                      write_parquet)
from amplifier.sweeps.variant import (Context, _check_controllers, _dask_task, _init_worker, _task, _warm,
                                     build_scenario, check_controller_keys, run_batch,
                                     run_variant, verdict_numbers)

__all__ = ["Axis", "count_variants", "grid_variants", "integer_axis", "parse_vary",
           "sample_variant", "variants", "Interrupted", "SweepResult", "check_plan",
           "check_samples", "claim", "prepare", "run_sweep",
           "BATCH_MAX", "DaskExecutor", "InlineExecutor", "LocalExecutor", "batch_size",
           "VERDICT_CODES", "VERDICT_COLORS", "verdict_of", "write_report",
           "BOOL_COLUMNS", "FLOAT_COLUMNS", "INDEX_COLUMN", "RESULT_COLUMNS", "STATUSES", "ResultWriter",
           "format_row", "header", "key_of", "parse_row", "read_results", "sort_results",
           "varied_paths", "write_parquet",
           "Context", "build_scenario", "check_controller_keys", "run_batch", "run_variant",
           "verdict_numbers"]
