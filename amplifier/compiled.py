"""The compiled core: numba applied to the project's own physics, plant and integrator.

There is one source of truth. This module does not restate any physics: :func:`kernels`
takes the functions of :mod:`amplifier.physics`, :mod:`amplifier.profiles`,
:mod:`amplifier.environment`, :mod:`amplifier.human`, :mod:`amplifier.plant` and
:mod:`amplifier.integrate` as they are, and compiles copies of them (same code objects,
same defaults) whose module globals point at each other's compiled copies instead of the
Python modules. The Python modules are left untouched, so the pure-Python path is the
same code, run by the interpreter.

numba is a dependency of the project, but the pure path never needs it. Without it, or with the environment variable
``AMPLIFIER_COMPILED=0``, :func:`kernels` returns ``None`` and :func:`amplifier.simulate.simulate`
runs the pure-Python path unchanged.

Two compiled paths serve :func:`amplifier.simulate.simulate`:

- any controller (Python, sampled once per control period): the compiled
  :func:`amplifier.plant.evaluate` for the first stage and the output samples, and
  :func:`_plant_step`, one call into compiled code per hold interval (the integrator of
  :func:`amplifier.integrate.interval` with the compiled right-hand side);
- controllers whose law is a compiled function (``closed``, ``open_loop``, and
  ``force_scaling`` and ``pi_force``, exactly those classes, which keep their laws as
  functions over flat arrays, :func:`controllers.force_scaling.force_scaling_law` and
  :func:`controllers.pi_force.pi_law`, compiled here unchanged): :class:`Batch` runs many
  control periods per call, the law included. It is bypassed when the scenario's measurements are not ideal (a ``sensors`` section
  other than its default) or the controller is a subclass.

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
from amplifier.physics import chamber, gas, mechanics, storage, valve
from controllers import base as controller_base
from amplifier import summary
from controllers import force_scaling, pi_force

ENV_SWITCH = "AMPLIFIER_COMPILED"
"""Set to ``0`` (or ``false``, ``no``, ``off``) to force the pure-Python path, to
``interval`` to keep every controller in Python (one compiled call per hold interval)."""

PREFIX = "amplifier._compiled."
"""Module-name prefix of the compiled copies (what the cache locator recognises)."""

SOURCE_MODULES = (gas, chamber, mechanics, storage, valve, profiles, environment, human,
                  plant, integrate, controller_base, force_scaling, pi_force, summary)
"""Modules whose functions are compiled, callees first."""

STAMPED = (layout,)
"""Modules not compiled here whose code decides constants that the kernels fold in (the
layout tables number the plant's ``X``, ``P_*``, ``O_*``): part of the cache stamp."""

KERNELS = ("_plant_rhs", "_plant_adaptive", "_plant_interval", "_plant_step", "_batch",
           "_profile_series")
"""The coupling kernels of this module that are compiled alongside."""

INLINE = frozenset({"interval", "dopri_interval", "_plant_rhs", "_error_norm", "_copy",
                    "evaluate"})
"""Functions inlined into their compiled callers (numba IR inlining). The integrator takes
the right-hand side as an argument, and a compiled function passed as a value to a
function that is not inlined makes numba embed its address, which disables caching. The
right-hand side (``plant.evaluate``, and ``profiles.evaluate`` in it) is inlined because a
call passes five arrays field by field and counts their references: on the paper task
that was a quarter of the run (10.5 ms against 8.0). Each call site is a copy to compile,
so the integrator and the batch loop call it from one place each."""

OVERRIDES = {"amplifier.integrate": {"LOOPS": True}}
"""Module constants that differ in the compiled copies (numba folds them at compile time)."""

H_MIN, MAX_STEPS = 1e-12, 100000
"""The defaults of :func:`amplifier.integrate.hold_interval`."""

# batch status codes (0 is integrate.OK; 1, 2 are the integrator's)
NONFINITE_COMMAND, UNPHYSICAL = 10, 11
# compiled controller laws
LAW_CLOSED, LAW_OPEN_LOOP, LAW_FORCE_SCALING, LAW_PI_FORCE = 0, 1, 2, 3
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
BSTATE.freeze()
N_BSTATE = BSTATE.count


# ----------------------------------------------------------------------- kernels
# Plain Python over flat arrays: they run as they are without numba (the tests use that)
# and are compiled by :func:`kernels` with the compiled plant and integrator.


def _plant_rhs(t, y, dy, args):
    """``dy/dt`` of the plant in the ``f(t, y, dy, args)`` form of the integrator, ``args``
    being ``(u, P, hp, env, scratch)``."""
    u, P, hp, env, scratch = args
    plant.evaluate(t, y, u, P, hp, env, 0.0, 0.0, dy, scratch)


def _plant_adaptive(t0, t1, y, h, rtol, atol, h_min, max_steps, args, work):
    """:func:`integrate.dopri_interval` of the plant: the fallback of the RK4 step, compiled
    as a function of its own (see :func:`integrate.interval`)."""
    return integrate.dopri_interval(_plant_rhs, t0, t1, y, h, rtol, atol, h_min, max_steps,
                                    args, work)


def _plant_interval(t0, t1, y, h, rtol, atol, u, P, hp, env, scratch, method, work):
    """One hold interval of the plant with command ``u`` (:func:`integrate.interval`;
    ``work[0]`` holds ``f(t0, y)``, ``scratch`` ends with the outputs at ``(t1, y1)``)."""
    return integrate.interval(_plant_rhs, t0, t1, y, h, rtol, atol, H_MIN, MAX_STEPS, method,
                              (u, P, hp, env, scratch), work, _plant_adaptive)


def _plant_step(t0, t1, y, h, rtol, atol, u, P, hp, env, scratch, method, work):
    """:func:`_plant_interval` (``y`` becomes ``y(t1)``, left as it is on failure);
    returns ``(h, evals, steps, status, t)``: scalars only, cheap to hand back to Python."""
    return _plant_interval(t0, t1, y, h, rtol, atol, u, P, hp, env, scratch, method, work)


def _profile_series(code, t, out):
    """``out[i] = f(t[i])`` of an encoded profile (:func:`amplifier.profiles.evaluate`)."""
    for i in range(t.shape[0]):
        out[i] = profiles.evaluate(code, t[i])[0]


def _batch(i0, i1, times, is_out, is_ctl, y, rtol, atol, method, P, hp, env, law, cp, cprof,
           cst, st, rec_t, rec_states, rec_outputs, rec_u, rec_ref, work, out, scratch):
    """Grid points ``i0 .. i1-1`` of the loop of :func:`amplifier.simulate.simulate`.

    Same order of operations as the Python loop: at a control sample, measure (the outputs
    at ``(t, y)`` in ``scratch``, left there by the interval before, or by :meth:`Batch.run`
    before the first sample: ``st[S_FRESH]`` says they are there) and apply the law;
    evaluate ``f(t, y)`` with the new command into ``work[0]`` and ``out``; at an output
    sample, record; then integrate the hold interval to the next grid point. ``y``, ``st``
    (``S_*``) and ``scratch`` are updated in place. Returns ``(status, i)``: 0 and ``i1``
    when done, else the code and the grid index where the run stopped (``y`` is then the
    last good state). ``law`` picks the controller law (``LAW_*``); ``cp`` holds its
    numbers, ``cprof`` the open-loop profile, ``cst`` the state of a law that keeps its own
    (:func:`controllers.pi_force.pi_law`, :func:`controllers.force_scaling.force_scaling_law`;
    updated in place).
    """
    n = times.shape[0]
    u = st[S_U]
    h = st[S_H]
    k = int(st[S_K])
    fresh = st[S_FRESH] != 0.0
    for i in range(i0, i1):
        t = times[i]
        if is_ctl[i]:
            # the measurement is in scratch (fresh): the kernel evaluates the plant at one
            # place only, the one copy of the right-hand side inlined here
            if law == LAW_CLOSED:
                u = 0.0
            elif law == LAW_OPEN_LOOP:
                c = profiles.evaluate(cprof, t)[0]
                u = min(max(c, -1.0), 1.0)
            elif law == LAW_PI_FORCE:
                u = pi_force.pi_law(cp, cst, t, y[plant.X], y[plant.V], scratch[plant.O_P],
                                    y[plant.TEMP], scratch[plant.O_FH], scratch[plant.O_FE])
                st[S_FREF] = cst[pi_force.S_REF]
            else:
                u = force_scaling.force_scaling_law(
                    cp, cst, t, y[plant.X], y[plant.V], scratch[plant.O_P], y[plant.TEMP],
                    scratch[plant.O_FH], scratch[plant.O_FE])
                st[S_FREF] = cst[force_scaling.S_REF]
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
            rec_t[k] = t  # last, as in the Python loop: a row counts once its time is written
            k += 1
        if i + 1 == n:
            break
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
        work = integrate.workspace(plant.N_STATES)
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

    def batch(self, s, controller, model):
        """A :class:`Batch` for this run, or ``None`` where the law is not compiled."""
        if os.environ.get(ENV_SWITCH, "").strip().lower() == "interval":
            return None
        return Batch.build(self.batch_kernel, s, controller, model, self.evaluate)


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
            return numba.njit(func, cache=True, error_model="numpy", nogil=True, **extra)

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
    dy, out = np.empty(plant.N_STATES), np.empty(plant.N_OUTPUTS)
    k.evaluate(0.0, y, 0.0, P, hp, env, 0.0, 0.0, dy, out)
    atol = np.full(plant.N_STATES, 1e-8)
    k.hold_interval(0.0, 1e-3, y, 1e-4, 1e-8, atol, 0.0, P, hp, env)
    k.hold_interval(0.0, 1e-3, y, 1e-4, 1e-8, atol, 0.0, P, hp, env, integrate.RK4)
    times = np.array([0.0, 1e-3])
    flags = np.ones(2, dtype=bool)
    st = np.zeros(N_BSTATE)
    st[S_H] = 1e-4
    rec = np.empty((2, plant.N_STATES)), np.empty((2, plant.N_OUTPUTS))
    k.profile_series(hp, times)
    k.batch_kernel(0, 2, times, flags, flags, y.copy(), 1e-8, atol, integrate.RK4, P, hp, env,
                   LAW_FORCE_SCALING, np.ones(force_scaling.N_K), hp, np.zeros(force_scaling.N_S), st,
                   np.empty(2), rec[0], rec[1],
                   np.empty(2), np.empty(2), integrate.workspace(plant.N_STATES), out,
                   np.empty(plant.N_OUTPUTS))
    k.summary(summary.new(), rec[0], rec[1], np.zeros(2), np.zeros(2), 1.0, 287.05, 1.4,
              293.15, 100.0, 0.01)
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


class Batch:
    """Many control periods per compiled call for a controller law known to :func:`_batch`."""

    CHUNK = 2000
    """Grid points per compiled call (progress is reported between calls)."""

    def __init__(self, kernel, controller, law: int, cp: np.ndarray, cprof: np.ndarray,
                 evaluate=plant.evaluate, cst: np.ndarray | None = None):
        self.kernel = kernel
        self.evaluate = evaluate
        self.cst = np.zeros(1) if cst is None else cst
        self.controller = controller
        self.law = law
        self.cp = cp
        self.cprof = cprof

    @classmethod
    def build(cls, kernel, s, controller, model, evaluate=plant.evaluate) -> Batch | None:
        """The batch for ``controller`` on scenario ``s``; ``None`` when not supported.

        ``evaluate`` is the plant's right-hand side for the first measurement (the compiled
        one with the compiled kernel, :func:`amplifier.plant.evaluate` interpreted)."""
        from controllers.closed import Closed
        from controllers.open_loop import OpenLoop

        if not _ideal_measurement(s):
            return None
        kind = type(controller)
        cp = np.zeros(1)
        cprof = profiles.encode("constant", {"value": 0.0})
        cst = None
        if kind is Closed:
            law = LAW_CLOSED
        elif kind is OpenLoop:
            law, cprof = LAW_OPEN_LOOP, np.ascontiguousarray(controller._code, dtype=float)
        elif kind is force_scaling.ForceScaling or kind is pi_force.PIForce:
            # the law's own numbers and state: the kernel runs it on them in place
            law = LAW_FORCE_SCALING if kind is force_scaling.ForceScaling else LAW_PI_FORCE
            cp, cst = controller.law_numbers, controller.law_state
            cp[force_scaling.K_OFFSET if law == LAW_FORCE_SCALING else pi_force.K_OFFSET] = (
                controller.force_offset)
        else:
            return None
        if type(controller).storage is not _base_storage():
            return None
        return cls(kernel, controller, law, cp, cprof, evaluate, cst)

    def run(self, model, y, h, atol, rtol, method, times, is_out, is_ctl, rec_t, rec_states,
            rec_outputs, rec_u, rec_ref, rec_ctrl, progress=None, release=None):
        """Run the whole grid; fills the ``rec_*`` arrays as the Python loop does.

        ``progress(t)`` is called about every 0.5 s, ``release()`` (if given) after every
        chunk of :data:`CHUNK` grid points (a spilled record gives its pages back there).

        Returns ``(k, status, reason, evals, steps, has_ref, y)``: samples recorded, ``ok``
        or ``failed`` with the reason worded as :func:`amplifier.simulate.simulate` words
        it, the integrator's counts, whether a force reference was recorded, the last state.
        """
        from amplifier import simulate as sim_mod

        P, hp, env = model.params, model.human_profile, model.environment
        y = np.ascontiguousarray(y, dtype=float).copy()
        st = np.zeros(N_BSTATE)
        st[S_U], st[S_FREF], st[S_H] = 0.0, math.nan, h
        work = integrate.workspace(plant.N_STATES)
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
        while i < n:
            i1 = min(n, i + self.CHUNK)
            code, i_stop = self.kernel(i, i1, times, is_out, is_ctl, y, rtol, atol, method, P, hp,
                                       env, self.law, self.cp, self.cprof, self.cst, st, rec_t,
                                       rec_states, rec_outputs, rec_u, rec_ref, work, out,
                                       scratch)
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
            i = i1
            if release is not None:
                release()
            if progress is not None and i < n and time.perf_counter() - last > 0.5:
                progress(float(times[i - 1]))
                last = time.perf_counter()
        k = int(st[S_K])
        rec_ctrl[:k] = 0.0
        ref = rec_ref[:k]
        self.controller.force_reference = float(st[S_FREF])
        return (k, status, reason, int(st[S_EVALS]), int(st[S_STEPS]),
                bool(np.any(np.isfinite(ref))), y)


def _base_storage():
    from controllers.base import Controller

    return Controller.storage
