"""The compiled core: numba applied to the project's own physics, plant and integrator.

There is one source of truth. This module does not restate any physics: :func:`kernels`
takes the functions of :mod:`amplifier.physics`, :mod:`amplifier.profiles`,
:mod:`amplifier.environment`, :mod:`amplifier.human`, :mod:`amplifier.plant` and
:mod:`amplifier.integrate` as they are, and compiles copies of them (same code objects,
same defaults) whose module globals point at each other's compiled copies instead of the
Python modules. The Python modules are left untouched, so the pure-Python path is the
same code, run by the interpreter.

numba is a dependency of the project, but the pure path never needs it. Without it, or
with the environment variable ``AMPLIFIER_COMPILED=0``, :func:`kernels` returns ``None``
and :func:`amplifier.simulation.simulate` runs the same loop interpreted.

The one simulation loop is :func:`_batch`, driven by :class:`Batch` from
:func:`amplifier.simulation.simulate`: compiled here with the compiled plant and integrator,
or run as it is by the interpreter on the pure path. It runs the controller in one of two
ways:

- a compiled law (``LAW_*``, dispatched by :func:`_apply_law` through
  :func:`amplifier.controllers.laws.apply_law`): every bundled controller, exactly those classes,
  which keep their laws as functions over flat arrays that their Python classes call too,
  compiled here unchanged (a wrapper around a wrapper is not), with ideal sensors; the
  kernel runs many control periods per call, the controller's own storage
  (:func:`amplifier.controllers.laws.law_storage`) included;
- any other controller (``LAW_PYTHON``: other classes, subclasses, a wrapper around a
  wrapper, sensors other than ideal, a double-acting actuator): the kernel returns ``NEED_COMMAND`` at each control sample, and
  :meth:`Batch.run` builds the measurement, applies the sensor model, samples the
  controller in Python and calls the kernel again from the same point.

With ``control_rate: null`` a law of :data:`CONTINUOUS_LAWS` (a function of time alone) is
evaluated inside the right-hand side (:func:`_law_rhs`) and the integrator steps freely
between output samples (docs/physics.md §9).

Compiled code is cached on disk (``cache=True``) in ``amplifier/__pycache__/numba`` (or
``$NUMBA_CACHE_DIR/amplifier``, or the user's cache folder when the package folder is not
writable). numba keys its cache on one source file per function, which would keep stale
machine code after an edit of a callee in another file; the locator below stamps every
cached function with the hash of *all* the source files compiled here, so any edit
recompiles everything. :func:`warmup` compiles (or loads) every signature used and
returns the seconds it took, so a caller can report compile time separately.
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
import time
import types
from pathlib import Path

import numpy as np

from amplifier import environment, human, integrate, layout, plant, profiles
from amplifier.layout import Layout
from amplifier.physics import chamber, gas, joint_storage, mechanics, storage, valve
from amplifier.controllers import base as controller_base
from amplifier import summary
from amplifier.controllers import books, energy_tank, force_scaling, laws, passive_force_scaling
from amplifier.controllers import passivity_observer, pi_force
from amplifier.controllers.closed import Closed
from amplifier.controllers.open_loop import OpenLoop

ENV_SWITCH = "AMPLIFIER_COMPILED"
"""Set to ``0`` (or ``false``, ``no``, ``off``) to force the pure-Python path, to
``interval`` to sample every controller in Python (one compiled call per control period)."""

PREFIX = "amplifier._compiled."
"""Module-name prefix of the compiled copies (what the cache locator recognises)."""

SOURCE_MODULES = (gas, chamber, mechanics, storage, joint_storage, valve, profiles, environment,
                  human, plant, integrate, controller_base, force_scaling, pi_force, books,
                  passive_force_scaling, energy_tank, passivity_observer, laws, summary)
"""Modules whose functions are compiled, callees first."""

STAMPED = (layout,)
"""Modules not compiled here whose code decides constants that the kernels fold in (the
layout tables number the plant's ``X``, ``P_*``, ``O_*``): part of the cache stamp."""

KERNELS = ("_plant_rhs", "_law_rhs", "_plant_adaptive", "_law_adaptive", "_plant_interval",
           "_law_interval", "_plant_step",
           "_continuous_command", "_apply_law", "_law_storage", "_batch", "_profile_series")
"""The coupling kernels of this module that are compiled alongside."""

INLINE = frozenset({"interval", "dopri_interval", "_plant_rhs", "_law_rhs", "_error_norm",
                    "_plant_interval", "_copy", "evaluate", "_apply_law"})
"""Functions inlined into their compiled callers (numba IR inlining). The integrator takes
the right-hand side as an argument, and a compiled function passed as a value to a
function that is not inlined makes numba embed its address, which disables caching. The
right-hand side (``plant.evaluate``, and ``profiles.evaluate`` in it) is inlined because a
call passes five arrays field by field and counts their references: on the paper task
that was a quarter of the run (10.5 ms against 8.0). Each call site is a copy to compile,
so the integrator and the batch loop call it from one place each. The plant's hold interval
(``_plant_interval``) is inlined into the loop: 5 % of the paper task's kernel for about
10 % more compile time."""

OVERRIDES = {"amplifier.integrate": {"LOOPS": True}, "amplifier.compiled": {"TRACE": False}}
"""Module constants that differ in the compiled copies (numba folds them at compile time)."""

JIT_OPTIONS = {"error_model": "numpy", "nogil": True, "_nrt": False}
"""numba options of every compiled copy (and of the benchmark's floor, which must be compiled
as the kernel is). ``_nrt=False`` compiles without numba's reference-counted runtime: the
kernels allocate nothing (every array comes from Python, which keeps it alive for the call)
and return no array to Python, so they need no reference counts, and each count is an
atomic operation on a function call that the optimiser cannot see through (it must reload
every array element after it). Measured on the paper task: the kernel from 9.7 ms to
4.7 ms. A kernel that allocated an array would not compile ("NRT required")."""

H_MIN, MAX_STEPS = 1e-12, 100000
"""The defaults of :func:`amplifier.integrate.hold_interval`."""

# batch status codes (0 is integrate.OK; 1, 2 are the integrator's)
NONFINITE_COMMAND, UNPHYSICAL, NEED_COMMAND = 10, 11, 12
"""Why :func:`_batch` returned before its last grid point: the law's command is not finite;
the state left the physical region; a control sample of a controller sampled in Python
(``LAW_PYTHON``): Python sets the command in ``st[S_U]`` and ``st[S_GIVEN]`` and calls
again from the same grid index."""
# compiled controller laws (amplifier.controllers.laws numbers them and dispatches on the number;
# ``LAW_PYTHON``: the controller is sampled in Python)
LAW_PYTHON = -1
LAW_CLOSED, LAW_OPEN_LOOP, LAW_FORCE_SCALING, LAW_PI_FORCE = (
    laws.LAW_CLOSED, laws.LAW_OPEN_LOOP, laws.LAW_FORCE_SCALING, laws.LAW_PI_FORCE)
LAW_PASSIVE, LAW_ENERGY_TANK, LAW_OBSERVER = (laws.LAW_PASSIVE, laws.LAW_ENERGY_TANK,
                                              laws.LAW_OBSERVER)
TRACE = True
"""The loop writes the grid time and the row count into its state at every point, for an
exception's message (only the interpreter raises one); the compiled copy sets it False."""
CONTINUOUS_LAWS = (LAW_CLOSED, LAW_OPEN_LOOP)
"""Laws that are functions of time alone (:func:`_continuous_command`): with
``control_rate: null`` they run inside the right-hand side (docs/physics.md §9). The laws
with a state of their own (the derivative filter of ``force_scaling``, the integrator of
``pi_force``) and the Python controllers are sampled every
:data:`amplifier.simulation.CONTINUOUS_PERIOD` s instead."""
# batch state layout (in/out between calls), a table as the plant's (amplifier.layout)
BSTATE = Layout("batch state")
S_U = BSTATE.add("u", "1", "valve command held now")
S_FREF = BSTATE.add("F_ref", "N", "the law's force reference at the last control sample")
S_H = BSTATE.add("h", "s", "next trial step of the integrator")
S_K = BSTATE.add("k", "1", "samples recorded so far")
S_EVALS = BSTATE.add("evals", "1", "right-hand-side evaluations so far")
S_STEPS = BSTATE.add("steps", "1", "integrator steps so far")
S_FAIL_T = BSTATE.add("fail_t", "s", "where the integrator gave up")
S_FRESH = BSTATE.add("fresh", "1", "1: scratch holds the outputs at the current (t, y)")
S_GIVEN = BSTATE.add("given", "1", "1: st[S_U] is the command at the first grid point, "
                     "set by Python (a controller sampled in Python)")
S_CONTINUOUS = BSTATE.add("continuous", "1", "1: the law runs inside the right-hand side "
                          "(a law of CONTINUOUS_LAWS with control_rate null)")
S_T = BSTATE.add("t", "s", "the grid time of the point in progress (a failure's time)")
BSTATE.freeze()
N_BSTATE = BSTATE.count


# ----------------------------------------------------------------------- kernels
# Plain Python over flat arrays: they run as they are without numba (the tests use that)
# and are compiled by :func:`kernels` with the compiled plant and integrator.


def _plant_rhs(t, y, dy, args):
    """``dy/dt`` of the plant in the ``f(t, y, dy, args)`` form of the integrator, ``args``
    being ``(u, P, hp, env, scratch)``: the command ``u`` held."""
    u, P, hp, env, scratch = args
    plant.evaluate(t, y, u, P, hp, env, 0.0, 0.0, dy, scratch)


def _law_rhs(t, y, dy, args):
    """:func:`_plant_rhs` with the command of the law ``law`` (one of
    :data:`CONTINUOUS_LAWS`) at ``t`` (:func:`_continuous_command` over the open-loop
    profile ``cprof``), ``args`` being ``(law, cprof, P, hp, env, scratch)``."""
    law, cprof, P, hp, env, scratch = args
    plant.evaluate(t, y, _continuous_command(law, cprof, t), P, hp, env, 0.0, 0.0, dy,
                   scratch)


def _plant_adaptive(t0, t1, y, h, rtol, atol, h_min, max_steps, args, work):
    """:func:`integrate.dopri_interval` of the plant: the fallback of the RK4 step, compiled
    as a function of its own (see :func:`integrate.interval`)."""
    return integrate.dopri_interval(_plant_rhs, t0, t1, y, h, rtol, atol, h_min, max_steps,
                                    args, work)


def _law_adaptive(t0, t1, y, h, rtol, atol, h_min, max_steps, args, work):
    """:func:`_plant_adaptive` over :func:`_law_rhs`."""
    return integrate.dopri_interval(_law_rhs, t0, t1, y, h, rtol, atol, h_min, max_steps,
                                    args, work)


def _plant_interval(t0, t1, y, h, rtol, atol, u, P, hp, env, scratch, method, work):
    """One hold interval of the plant with command ``u`` (:func:`integrate.interval`;
    ``work[0]`` holds ``f(t0, y)``, ``scratch`` ends with the outputs at ``(t1, y1)``)."""
    return integrate.interval(_plant_rhs, t0, t1, y, h, rtol, atol, H_MIN, MAX_STEPS, method,
                              (u, P, hp, env, scratch), work, _plant_adaptive)


def _law_interval(t0, t1, y, h, rtol, atol, law, cprof, P, hp, env, scratch, method, work):
    """:func:`_plant_interval` with the law ``law`` of :data:`CONTINUOUS_LAWS` inside the
    right-hand side (:func:`_law_rhs`). A copy of the integrator of its own: a branch on
    the law in one shared right-hand side costs the held case 8 % (measured)."""
    return integrate.interval(_law_rhs, t0, t1, y, h, rtol, atol, H_MIN, MAX_STEPS, method,
                              (law, cprof, P, hp, env, scratch), work, _law_adaptive)


def _plant_step(t0, t1, y, h, rtol, atol, u, P, hp, env, scratch, method, work):
    """:func:`_plant_interval` (``y`` becomes ``y(t1)``, left as it is on failure);
    returns ``(h, evals, steps, status, t)``: scalars only, cheap to hand back to Python."""
    return _plant_interval(t0, t1, y, h, rtol, atol, u, P, hp, env, scratch, method, work)


def _continuous_command(law, cprof, t):
    """The command of a law of :data:`CONTINUOUS_LAWS` at ``t`` s: shut (``closed``) or the
    open-loop profile ``cprof`` clamped to -1..1."""
    if law == LAW_OPEN_LOOP:
        c = profiles.evaluate(cprof, t)[0]
        return min(max(c, -1.0), 1.0)
    return 0.0


def _apply_law(law, cp, cst, cprof, t, y, scratch, st):
    """The compiled law ``law`` (``LAW_*``) sampled at ``t`` s: the command.

    The measurement is ``y`` and the outputs at ``(t, y)`` in ``scratch``; ``cp`` holds the
    law's numbers, ``cprof`` the open-loop profile, ``cst`` the state of a law that keeps
    one (updated in place); the force reference N goes to ``st[S_FREF]``. The one place
    where laws are dispatched: a new compiled law is a branch here, its storage (if it keeps
    energy of its own) a branch in :func:`_law_storage`, and a case in :meth:`Batch.build`.
    """
    if law == LAW_FORCE_SCALING:  # the common law without the dispatch's two calls (-8 %)
        u = force_scaling.force_scaling_law(cp, cst, t, y[plant.X], y[plant.V],
                                            scratch[plant.O_P], y[plant.TEMP],
                                            scratch[plant.O_FH], scratch[plant.O_FE])
        st[S_FREF] = cst[force_scaling.S_REF]
        return u
    u = laws.apply_law(law, cp, cst, cprof, t, y[plant.X], y[plant.V], scratch[plant.O_P],
                       y[plant.TEMP], scratch[plant.O_FH], scratch[plant.O_FE])
    st[S_FREF] = laws.law_reference(law, cp, cst)
    return u


def _profile_series(code, t, out):
    """``out[i] = f(t[i])`` of an encoded profile (:func:`amplifier.profiles.evaluate`)."""
    for i in range(t.shape[0]):
        out[i] = profiles.evaluate(code, t[i])[0]


def _law_storage(law, cp, cst, cprof, t, y, out):
    """The storage J of the compiled law ``law`` at an output sample (``t`` s, the state
    ``y`` and the outputs ``out`` there; docs/physics.md §8):
    :func:`amplifier.controllers.laws.law_storage` (0 for a law without energy of its own)."""
    if law <= LAW_PI_FORCE:  # closed, open_loop, force_scaling, pi_force: no storage
        return 0.0
    return laws.law_storage(law, cp, cst, t, y[plant.X], y[plant.V], out[plant.O_P],
                            y[plant.TEMP], out[plant.O_FH], out[plant.O_FE])


def _batch(i0, i1, times, is_out, is_ctl, y, rtol, atol, method, P, hp, env, law, cp, cprof,
           cst, st, rec_t, rec_states, rec_outputs, rec_u, rec_ref, rec_ctrl, work, out,
           scratch):
    """Grid points ``i0 .. i1-1`` of the simulation loop: the one integrator loop.

    Per grid point: at a control sample, measure (the outputs at ``(t, y)`` in ``scratch``,
    left there by the interval before, or by :meth:`Batch.run` before the first sample:
    ``st[S_FRESH]`` says they are there) and sample the controller: the compiled law
    ``law`` (:func:`_apply_law`), or for ``LAW_PYTHON`` return ``NEED_COMMAND`` and let
    Python sample it (it calls again from the same point with the command in ``st[S_U]``
    and ``st[S_GIVEN]`` set); without a spool lag the spool is the clamped command. Then
    evaluate ``f(t, y)`` with the new command into ``work[0]`` and ``out`` (between control
    samples the last stage's, first-same-as-last); at an output sample, record (the
    controller's storage by :func:`_law_storage`; :meth:`Batch.store` overwrites it for a
    controller sampled in Python); integrate the interval to the next grid point and check
    the state is physical.

    With ``st[S_CONTINUOUS]`` set (a law of :data:`CONTINUOUS_LAWS`, ``control_rate:
    null``) the grid holds the output samples only, the law runs inside the right-hand side
    and the integrator steps freely between them; the command is recorded at each sample.

    ``y``, ``st`` (``S_*``), ``cst`` and ``scratch`` are updated in place. Returns
    ``(status, i)``: 0 and ``i1`` when done, else the code and the grid index where the run
    stopped (``y`` is then the last good state).
    """
    n = times.shape[0]
    u = st[S_U]
    h = st[S_H]
    k = int(st[S_K])
    fresh = st[S_FRESH] != 0.0
    continuous = st[S_CONTINUOUS] != 0.0
    given = st[S_GIVEN] != 0.0  # Python sampled the controller at the first point
    st[S_GIVEN] = 0.0
    for i in range(i0, i1):
        t = times[i]
        if TRACE:
            st[S_T] = t
        sample = is_ctl[i] or continuous
        if given:
            given = False
            u = st[S_U]
        elif is_ctl[i] and law == LAW_PYTHON:
            st[S_H] = h
            st[S_K] = k
            st[S_FRESH] = 1.0 if fresh else 0.0
            return NEED_COMMAND, i
        elif sample:
            u = _apply_law(law, cp, cst, cprof, t, y, scratch, st)
        if sample:
            st[S_U] = u
            if not math.isfinite(u):
                st[S_H] = h
                st[S_K] = k
                return NONFINITE_COMMAND, i
            if P[plant.P_TAU] <= 0.0:
                y[plant.SPOOL] = min(max(u, -1.0), 1.0)
        if fresh and not is_ctl[i]:  # same command: f(t, y) is the last stage's
            for j in range(y.shape[0]):
                work[0, j] = work[integrate.FSAL, j]
            for j in range(out.shape[0]):
                out[j] = scratch[j]
        else:
            plant.evaluate(t, y, u, P, hp, env, 0.0, 0.0, work[0], out)
            st[S_EVALS] += 1
        if is_out[i]:
            for j in range(y.shape[0]):  # element loops: no overlap check, no temporary
                rec_states[k, j] = y[j]
            for j in range(out.shape[0]):
                rec_outputs[k, j] = out[j]
            rec_u[k] = u
            rec_ref[k] = st[S_FREF]
            rec_ctrl[k] = _law_storage(law, cp, cst, cprof, t, y, out)
            rec_t[k] = t  # last: a row counts once its time is written
            k += 1
            if TRACE:
                st[S_K] = k
        if i + 1 == n:
            break
        if continuous:
            h, n_eval, n_step, status, t_stop = _law_interval(
                t, times[i + 1], y, h, rtol, atol, law, cprof, P, hp, env, scratch, method, work)
        else:
            h, n_eval, n_step, status, t_stop = _plant_interval(
                t, times[i + 1], y, h, rtol, atol, u, P, hp, env, scratch, method, work)
        if status != 0:
            st[S_H] = h
            st[S_K] = k
            st[S_FAIL_T] = t_stop
            st[S_FRESH] = 0.0
            return status, i
        fresh = True
        st[S_EVALS] += n_eval
        st[S_STEPS] += n_step
        bad = False
        for j in range(y.shape[0]):
            if not math.isfinite(y[j]):
                bad = True
        if y.shape[0] > plant.N_STATES_SINGLE and (  # the rod side (§10)
                y[plant.M2] <= 0.0 or y[plant.TEMP2] <= 0.0
                or P[plant.P_L2] + P[plant.P_STROKE] - y[plant.X] <= 0.0):
            bad = True
        if bad or y[plant.M] <= 0.0 or y[plant.TEMP] <= 0.0 or P[plant.P_L0] + y[plant.X] <= 0.0:
            st[S_H] = h
            st[S_K] = k
            st[S_FRESH] = 0.0
            return UNPHYSICAL, i + 1
    st[S_H] = h
    st[S_K] = k
    st[S_FRESH] = 1.0 if fresh else 0.0
    return 0, i1


# ----------------------------------------------------------------------- building


def available() -> bool:
    """Whether the compiled path can be used: numba importable and not switched off."""
    if os.environ.get(ENV_SWITCH, "1").strip().lower() in ("0", "false", "no", "off"):
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _source_files() -> list[Path]:
    return [Path(m.__file__) for m in SOURCE_MODULES + STAMPED] + [Path(__file__)]


def source_stamp() -> str:
    """Hash of every source file compiled here and the numba, numpy and Python versions."""
    import numba

    digest = hashlib.sha256()
    for path in _source_files():
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    digest.update(f"numba {numba.__version__} numpy {np.__version__} python {sys.version}".encode())
    return digest.hexdigest()


def cache_dir() -> Path:
    """Where the compiled code is cached (see the module docstring)."""
    from numba.core import config

    if config.CACHE_DIR:
        return Path(config.CACHE_DIR) / "amplifier"
    here = Path(__file__).parent / "__pycache__" / "numba"
    try:
        here.mkdir(parents=True, exist_ok=True)
        probe = here / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        return here
    except OSError:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        return base / "amplifier" / "numba"


def _install_locator(stamp: str, folder: Path) -> None:
    """Put a cache locator for the compiled copies first in numba's list."""
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl")

    class Locator(caching._CacheLocator):
        """Cache of the compiled copies: one folder, stamped with all their sources."""

        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno

        def get_cache_path(self):
            return str(folder)

        def get_source_stamp(self):
            return stamp

        def get_disambiguator(self):
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func, py_file):
            if not str(getattr(py_func, "__module__", "")).startswith(PREFIX):
                return None
            self = cls(py_func, py_file)
            try:
                self.ensure_cache_path()
            except OSError:
                return None
            return self

    impl._locator_classes = [c for c in impl._locator_classes
                             if getattr(c, "_amplifier", False) is False]
    Locator._amplifier = True
    impl._locator_classes.insert(0, Locator)


def _positional(func) -> types.CodeType:
    """``func``'s code with keyword-only parameters made positional-or-keyword.

    numba cannot bind a call from compiled code to keyword-only parameters (the storage
    functions take ``R, gamma, T0, F0, L0`` that way); the copy accepts the same keyword
    calls. Functions with keyword-only defaults are left as they are.
    """
    code = func.__code__
    if not code.co_kwonlyargcount or func.__kwdefaults__:
        return code
    return code.replace(co_argcount=code.co_argcount + code.co_kwonlyargcount,
                        co_kwonlyargcount=0)


def _compile_module(source, names, copies: dict, njit) -> types.ModuleType:
    """A module whose functions are compiled copies of ``source``'s (``names``: which)."""
    mod = types.ModuleType(PREFIX + source.__name__.removeprefix("amplifier."))
    sys.modules[mod.__name__] = mod  # numba's disk cache re-imports a function's module
    ns = mod.__dict__
    for key, value in vars(source).items():
        if key.startswith("__") and key not in ("__file__",):
            continue
        if isinstance(value, types.ModuleType) and value.__name__ in copies:
            ns[key] = copies[value.__name__]
        elif (isinstance(value, types.FunctionType) and value.__module__ == source.__name__
              and (names is None or key in names)):
            clone = types.FunctionType(_positional(value), ns, value.__name__,
                                       value.__defaults__, value.__closure__)
            clone.__qualname__ = value.__qualname__
            clone.__module__ = mod.__name__
            clone.__doc__ = value.__doc__
            ns[key] = njit(clone, inline="always") if key in INLINE else njit(clone)
        else:
            ns[key] = value
    ns.update(OVERRIDES.get(source.__name__, {}))
    copies[source.__name__] = mod
    return mod


class Kernels:
    """The compiled functions (numba dispatchers) and thin Python wrappers around them.

    Attributes
    ----------
    evaluate : dispatcher
        :func:`amplifier.plant.evaluate`, compiled; same signature.
    plant_step : dispatcher
        :func:`_plant_step`: one hold interval of the plant by :func:`amplifier.integrate.interval`.
    modules : dict
        The compiled copy of each source module, by the source module's name.
    """

    def __init__(self, modules: dict, own: types.ModuleType):
        self.modules = modules
        self.own = own
        self.evaluate = modules[plant.__name__].evaluate
        self.plant_step = own._plant_step
        self.batch_kernel = own._batch
        self.summary = modules[summary.__name__].accumulate
        """:func:`amplifier.summary.accumulate`, compiled; same signature."""
        self._scratch = np.empty(plant.N_OUTPUTS)

    def hold_interval(self, t0, t1, y, h, rtol, atol, u, P, hp, env,
                      method=integrate.DOPRI5):
        """:func:`amplifier.integrate.hold_interval` of the plant with command ``u``.

        Returns ``(y(t1), next step, evaluations, steps)``; raises
        :class:`amplifier.integrate.IntegrationError` as the Python version does. ``y``
        (C-contiguous float64) is updated in place and returned; it is left as it was
        when the integration fails.
        """
        work = integrate.workspace(y.shape[0])
        self.evaluate(t0, y, u, P, hp, env, 0.0, 0.0, work[0], self._scratch)
        h, evals, steps, status, t = self.plant_step(t0, t1, y, h, rtol, atol, u, P, hp, env,
                                                     self._scratch, method, work)
        evals += 1
        if status != 0:
            raise integrate.IntegrationError(integrate.failure_message(status, t, H_MIN,
                                                                       MAX_STEPS))
        return y, h, evals, steps

    def profile_series(self, code, t) -> np.ndarray:
        """Values of an encoded profile at the times ``t`` s (one compiled call)."""
        t = np.ascontiguousarray(t, dtype=float)
        out = np.empty(t.shape[0])
        self.own._profile_series(np.ascontiguousarray(code, dtype=float), t, out)
        return out

    def batch(self, s, controller, model, sense=None):
        """The compiled :class:`Batch` for this run (:func:`batch_for`)."""
        return batch_for(self, s, controller, model, sense)


_KERNELS: Kernels | None = None
_BUILD_SECONDS = 0.0


def kernels(use: bool | None = None) -> Kernels | None:
    """The compiled kernels, built on first use; ``None`` for the pure-Python path.

    ``use``: ``None`` means compiled when :func:`available`, ``False`` never, ``True``
    always (``ImportError`` without numba).
    """
    global _KERNELS, _BUILD_SECONDS
    if use is False:
        return None
    if not available():
        if use:
            raise ImportError("the compiled path needs numba: pip install numba"
                              f" (and {ENV_SWITCH} not 0)")
        return None
    if _KERNELS is None:
        import numba

        t0 = time.perf_counter()
        _install_locator(source_stamp(), cache_dir())
        def njit(func, **extra):
            return numba.njit(func, cache=True, **JIT_OPTIONS, **extra)

        copies: dict = {}
        for mod in SOURCE_MODULES:
            _compile_module(mod, None, copies, njit)
        own = _compile_module(sys.modules[__name__], KERNELS, copies, njit)
        _KERNELS = Kernels(copies, own)
        _BUILD_SECONDS = time.perf_counter() - t0
    return _KERNELS


def warmup() -> float:
    """Compile (or load from the disk cache) every signature the simulation uses.

    Returns the seconds it took: the compile time on a cold cache, the load time on a warm
    one. Idempotent and cheap once done in a process.
    """
    k = kernels()
    if k is None:
        return 0.0
    t0 = time.perf_counter()
    # a small cylinder (1e-3 m^2 piston), any numbers: only the signatures matter here
    P = plant.make_params(R=287.05, gamma=1.4, T0=293.15, patm=1e5, ps=6e5, Ts=293.15,
                          A1=1e-3, Ap=1e-3, bore=0.0357, L0=0.01, stroke=0.2,
                          heat_model=chamber.CONDUCTIVE, valve_model=0, valve_c1=0.8,
                          valve_c2=1e-6, pcr=0.5, Mp=1.0, human_model=human.IMPEDANCE)
    hp = profiles.encode("constant", {"value": 0.0})
    env = np.zeros((1, 4))
    y = plant.initial_state(0.05, 0.0, 2e5, 293.15, 0.0, P)
    n = y.shape[0]  # the single chamber's states: every array below as long as y
    dy, out = np.empty(n), np.empty(plant.N_OUTPUTS)
    k.evaluate(0.0, y, 0.0, P, hp, env, 0.0, 0.0, dy, out)
    atol = np.full(n, 1e-8)
    k.hold_interval(0.0, 1e-3, y, 1e-4, 1e-8, atol, 0.0, P, hp, env)
    k.hold_interval(0.0, 1e-3, y, 1e-4, 1e-8, atol, 0.0, P, hp, env, integrate.RK4)
    times = np.array([0.0, 1e-3])
    flags = np.ones(2, dtype=bool)
    st = np.zeros(N_BSTATE)
    st[S_H] = 1e-4
    rec = np.empty((2, n)), np.empty((2, plant.N_OUTPUTS))
    k.profile_series(hp, times)
    k.batch_kernel(0, 2, times, flags, flags, y.copy(), 1e-8, atol, integrate.RK4, P, hp, env,
                   LAW_FORCE_SCALING, np.ones(force_scaling.N_K), hp, np.zeros(force_scaling.N_S), st,
                   np.empty(2), rec[0], rec[1],
                   np.empty(2), np.empty(2), np.empty(2), integrate.workspace(n), out,
                   np.empty(plant.N_OUTPUTS))
    k.summary(summary.new(), rec[0], rec[1], np.zeros(2), np.zeros(2), np.zeros(2), 1.0,
              287.05, 1.4, 293.15, 100.0, 0.01)
    return time.perf_counter() - t0


# ----------------------------------------------------------------------- the batch path


def _ideal_measurement(s) -> bool:
    """True unless the scenario configures sensors other than their defaults."""
    sensors = getattr(s, "sensors", None)
    if sensors is None:
        return True
    try:
        return bool(sensors == type(sensors)())
    except Exception:  # no default to compare with: not ideal as far as we know
        return False


def batch_for(fast: Kernels | None, s, controller, model, sense=None) -> Batch:
    """The :class:`Batch` that runs ``controller`` on scenario ``s``: compiled with the
    kernels ``fast``, or :func:`_batch` interpreted when ``fast`` is ``None``.

    ``sense`` (:class:`amplifier.simulation.SensorModel`) is what a controller sampled in
    Python sees; ``AMPLIFIER_COMPILED=interval`` samples every controller in Python."""
    python = os.environ.get(ENV_SWITCH, "").strip().lower() == "interval"
    if fast is None:
        return Batch.build(_batch, s, controller, model, plant.evaluate, sense=sense,
                           python=python)
    return Batch.build(fast.batch_kernel, s, controller, model, fast.evaluate, sense=sense,
                       python=python)


class Batch:
    """The simulation loop of one run: :func:`_batch` called chunk by chunk, and the
    controller sampled in Python at each control sample when its law is not compiled.

    Attributes
    ----------
    law : int
        ``LAW_*``; ``LAW_PYTHON`` for a controller sampled in Python.
    continuous : bool
        The law runs inside the right-hand side (``control_rate: null`` and a law of
        :data:`CONTINUOUS_LAWS`): the grid is the output samples only.
    """

    CHUNK = 20000
    """Grid points per compiled call (progress is reported between calls): a 10 s task at
    1 kHz is one call (the arguments' unboxing is paid once)."""
    RELEASE_CHUNK = 2000
    """Grid points per compiled call when the record gives its pages back after each call
    (``release``, a spilled record): its resident set stays about this many rows."""

    def __init__(self, kernel, controller, law: int, cp: np.ndarray, cprof: np.ndarray,
                 evaluate=plant.evaluate, cst: np.ndarray | None = None, sense=None,
                 continuous: bool = False):
        self.kernel = kernel
        self.evaluate = evaluate
        self.cst = np.zeros(1) if cst is None else cst
        self.controller = controller
        self.law = law
        self.cp = cp
        self.cprof = cprof
        self.sense = sense
        self.continuous = continuous
        self._stored = 0  # rows whose controller storage is recorded
        self._meas = None  # the measurement of the last control sample (Python controllers)
        self.st = np.zeros(N_BSTATE)  # the kernel's state of the last run (S_*)

    def counts(self) -> tuple[int, int]:
        """Right-hand-side evaluations and integrator steps of the run so far."""
        return int(self.st[S_EVALS]), int(self.st[S_STEPS])

    @classmethod
    def build(cls, kernel, s, controller, model, evaluate=plant.evaluate, *, sense=None,
              python: bool = False) -> Batch:
        """The batch for ``controller`` on scenario ``s``.

        The law is compiled (``LAW_*``, :func:`amplifier.controllers.laws.flat_law`) for exactly the
        classes that keep it as a flat function, with ideal sensors on a single-acting
        actuator; any other controller (or ``python``) is sampled in Python
        (``LAW_PYTHON``). ``evaluate`` is
        the plant's right-hand side for the first measurement (the compiled one with the
        compiled kernel, :func:`amplifier.plant.evaluate` interpreted)."""
        kind = type(controller)
        cp, cst = np.zeros(1), None
        cprof = profiles.encode("constant", {"value": 0.0})
        law = LAW_PYTHON
        own = _OWN_SAMPLE.get(kind, kind.sample)
        double = s.actuator.type == "double_acting"  # docs/physics.md §10: sampled in Python
        if not (python or double or not _ideal_measurement(s) or kind.sample is not own):
            found = laws.flat_law(controller)  # exactly the bundled classes (a subclass: None)
            if found is not None:
                law, cp, cst, cprof = found
        sim = getattr(s, "simulation", None)
        continuous = (law in CONTINUOUS_LAWS and sim is not None
                      and getattr(sim, "control_rate", 0.0) is None)
        return cls(kernel, controller, law, cp, cprof, evaluate, cst, sense, continuous)

    def store(self, k: int, rec_t, rec_states, rec_outputs, rec_ctrl) -> None:
        """Record the controller's storage J of rows ``.. k-1`` not recorded yet.

        A controller changes only when sampled, so the rows since its last sample are
        recorded before the next one (or at the end): with the measurement of that sample
        on a row at the sample, else the measurement of the row's state and outputs, as
        at the row's own time (docs/physics.md §8). Zero for the base class's storage; a
        compiled law's rows are the kernel's (:func:`_law_storage`)."""
        ctl = self.controller
        if self.law != LAW_PYTHON:  # the kernel recorded them (_law_storage)
            pass
        elif type(ctl).storage is _base_storage():
            rec_ctrl[self._stored:k] = 0.0
        else:
            from amplifier.simulation import measurement

            meas = self._meas
            for r in range(self._stored, k):
                t = float(rec_t[r])
                m = (meas if meas is not None and t == meas.t
                     else measurement(t, rec_states[r], rec_outputs[r]))
                rec_ctrl[r] = ctl.storage(m)
        self._stored = max(self._stored, k)

    def run(self, model, y, h, atol, rtol, method, times, is_out, is_ctl, rec_t, rec_states,
            rec_outputs, rec_u, rec_ref, rec_ctrl, progress=None, release=None):
        """Run the whole grid, filling the ``rec_*`` arrays (one row per output sample).

        ``progress(t)`` is called about every 0.5 s, ``release()`` (if given) after every
        chunk of :data:`CHUNK` grid points (:data:`RELEASE_CHUNK` with ``release``: a
        spilled record gives its pages back there).
        An interrupt (``KeyboardInterrupt``) propagates; rows are complete once their time
        is written, and :meth:`store` records the storage of those left.

        Returns ``(k, status, reason, evals, steps, has_ref, y)``: samples recorded, ``ok``
        or ``failed`` with the reason, the integrator's counts, whether a force reference
        was recorded, the last state.
        """
        from amplifier import simulation as sim_mod

        P, hp, env = model.params, model.human_profile, model.environment
        y = np.ascontiguousarray(y, dtype=float).copy()
        ctl = self.controller
        python = self.law == LAW_PYTHON
        dual = P[plant.P_VALVE_CONFIG] == 2.0  # dual_three_way: a second command
        sense = self.sense if self.sense is not None else (lambda m: m)
        self.st = st = np.zeros(N_BSTATE)
        st[S_U], st[S_H] = 0.0, h
        st[S_FREF] = float(ctl.force_reference) if python else math.nan
        st[S_CONTINUOUS] = 1.0 if self.continuous else 0.0
        self._stored, self._meas = 0, None
        work = integrate.workspace(y.shape[0])
        out, scratch = np.empty(plant.N_OUTPUTS), np.empty(plant.N_OUTPUTS)
        n = len(times)
        is_out = np.ascontiguousarray(is_out, dtype=bool)
        is_ctl = np.ascontiguousarray(is_ctl, dtype=bool)
        times = np.ascontiguousarray(times, dtype=float)
        status, reason = "ok", None
        if n and is_ctl[0]:  # the first measurement (later ones are the last stages')
            self.evaluate(float(times[0]), y, 0.0, P, hp, env, 0.0, 0.0, work[0], scratch)
            st[S_EVALS], st[S_FRESH] = 1.0, 1.0
        last = time.perf_counter()
        i = 0
        chunk = self.CHUNK if release is None else self.RELEASE_CHUNK
        end = min(n, chunk)
        while i < n:
            try:
                code, i_stop = self.kernel(i, end, times, is_out, is_ctl, y, rtol, atol, method,
                                           P, hp, env, self.law, self.cp, self.cprof, self.cst,
                                           st, rec_t, rec_states, rec_outputs, rec_u, rec_ref,
                                           rec_ctrl, work, out, scratch)
            except (ArithmeticError, ValueError) as exc:  # interpreted: a math domain error
                status, reason = "failed", (
                    f"solver: {type(exc).__name__}: {exc} in the step from t = {st[S_T]:.6g} s;"
                    f" state {sim_mod.state_text(y)}")
                break
            if code == NEED_COMMAND:  # a control sample of a controller in Python
                t = float(times[i_stop])
                self.store(int(st[S_K]), rec_t, rec_states, rec_outputs, rec_ctrl)
                self._meas = meas = sim_mod.measurement(t, y, scratch)
                st[S_U] = float(ctl.sample(sense(meas)))
                if dual:  # the rod-side valve's own command, held as u is (§10)
                    P[plant.P_U2] = float(ctl.rod_command(st[S_U]))
                st[S_FREF] = float(ctl.force_reference)
                st[S_GIVEN] = 1.0
                i = i_stop
                if progress is not None and time.perf_counter() - last > 0.5:
                    progress(t)
                    last = time.perf_counter()
                continue
            if code != 0:
                status = "failed"
                if code == NONFINITE_COMMAND:
                    reason = f"controller returned a non-finite command at t = {times[i_stop]:.6g} s"
                elif code == UNPHYSICAL:
                    bad = sim_mod.unphysical(y, P)
                    reason = (f"non-physical state at t = {times[i_stop]:.6g} s: {bad}; "
                              f"state {sim_mod.state_text(y)}")
                else:
                    msg = integrate.failure_message(int(code), st[S_FAIL_T], H_MIN, MAX_STEPS)
                    reason = f"solver: {msg}; state {sim_mod.state_text(y)}"
                break
            i = end
            end = min(n, i + chunk)
            if release is not None:
                release()
            if progress is not None and i < n and time.perf_counter() - last > 0.5:
                progress(float(times[i - 1]))
                last = time.perf_counter()
        k = int(st[S_K])
        self.store(k, rec_t, rec_states, rec_outputs, rec_ctrl)
        if not python:
            ctl.force_reference = float(st[S_FREF])
        return (k, status, reason, int(st[S_EVALS]), int(st[S_STEPS]),
                bool(np.any(np.isfinite(rec_ref[:k]))), y)


_OWN_SAMPLE = {cls: cls.__dict__["sample"] for cls in (
    Closed, OpenLoop, force_scaling.ForceScaling, pi_force.PIForce,
    passive_force_scaling.PassiveForceScaling, energy_tank.EnergyTank,
    passivity_observer.PassivityObserver)}
"""The ``sample`` of each class with a compiled law, as defined: a class whose ``sample``
was replaced since is sampled in Python."""


def _base_storage():
    from amplifier.controllers.base import Controller

    return Controller.storage
