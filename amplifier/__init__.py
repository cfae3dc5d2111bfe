"""amplifier: a simulator for passivity-controlled pneumatic human power amplifiers.

The equations live in ``amplifier.physics`` (``docs/physics.md``), the pipeline is
``scenario -> simulate -> passivity -> report``; ``hpa`` is the command line. The Python
API (``docs/reference.md``, "The Python API")::

    import amplifier

    s = amplifier.load("paper-sinusoid")             # a file, or a bundled scenario's name
    traj = amplifier.simulate(s, controller="closed")
    verdict = amplifier.judge(traj)                  # .passive, .c2, .min_margin, .violations
    traj.columns["p"], traj.units["p"]               # numpy array, "Pa"
    result = amplifier.run(s, out="runs/mine")       # all three, and the run folder
    comparison = amplifier.compare(s, ["force_scaling", "closed"])
    table = amplifier.sweep(s, {"load.mass": "5:15:lin:3"}).to_frame()   # results.csv
    found = amplifier.worst(s, {"load.mass": "5:15"}, budget=20)         # worst.json

Functions: :func:`load`, :func:`simulate`, :func:`judge`, :func:`run`, :func:`compare`,
:func:`plant_model`, :func:`register_controller` (in :mod:`amplifier.api`), :func:`sweep`,
:func:`worst` (in :mod:`amplifier.campaign_api`); bad input raises :class:`ScenarioError`.
Importing the package loads neither numba nor matplotlib; the figures are in
:mod:`amplifier.plots`.
"""

from __future__ import annotations

import importlib

from amplifier.api import compare, judge, load, plant_model, register_controller, run, simulate
from amplifier.campaign_api import sweep, worst

__version__ = "0.1.0"

__all__ = ["load", "simulate", "judge", "run", "compare", "sweep", "worst", "plant_model",
           "register_controller",
           "ScenarioError", "Trajectory", "Verdict", "RunResult", "Comparison",
           "SweepResults", "WorstResult", "__version__"]

_LAZY = {
    # name -> (module, attribute or None for the module itself): imported on first use
    "ScenarioError": ("amplifier.scenario", "ScenarioError"),
    "Trajectory": ("amplifier.trajectory", "Trajectory"),
    "Verdict": ("amplifier.passivity", "Verdict"),
    "RunResult": ("amplifier.runner", "RunResult"),
    "Comparison": ("amplifier.api", "Comparison"),
    "SweepResults": ("amplifier.campaign_api", "SweepResults"),
    "WorstResult": ("amplifier.campaign_api", "WorstResult"),
}


def __getattr__(name: str):
    try:
        module_name, attribute = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'amplifier' has no attribute {name!r}") from None
    module = importlib.import_module(module_name)
    return module if attribute is None else getattr(module, attribute)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
