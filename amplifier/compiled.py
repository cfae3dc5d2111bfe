"""The compiled core: numba applied to the project's own physics, plant, loop and laws.

There is one source of truth. This module does not restate any physics: :func:`kernels`
takes the functions of :mod:`amplifier.physics`, :mod:`amplifier.profiles`,
:mod:`amplifier.environment`, :mod:`amplifier.human`, :mod:`amplifier.plant`,
:mod:`amplifier.integrate` and :mod:`amplifier.loop` as they are, and compiles copies of
them (same code objects, same defaults) whose module globals point at each other's
compiled copies instead of the Python modules. The Python modules are left untouched, so
the pure-Python path is the same code, run by the interpreter.

numba is a dependency of the project, but the pure path never needs it. Without it, or
with the environment variable ``AMPLIFIER_COMPILED=0``, :func:`kernels` returns ``None``
and :func:`amplifier.simulation.simulate` runs the same loop interpreted.

The one simulation loop is :func:`amplifier.loop._batch`, driven by :class:`Batch`. It is
written against a controller law module (:mod:`amplifier.controllers.protocol`) through
its module global ``law``: :func:`loop_for` makes a copy of the loop module for each law it
is handed (the law module's own copy bound to ``law``; a wrapper's copy has the inner
law's copy bound to its ``inner``, so compositions nest), compiled on first use, or run
as it is by the interpreter on the pure path. A controller whose class declares no flat
law (:func:`amplifier.controllers.protocol.find`) runs in the copy with ``PYTHON`` set:
the kernel returns ``NEED_COMMAND`` at each control sample and :meth:`Batch.run` samples
the controller in Python. Nothing here names a controller.

Compiled code is cached on disk (``cache=True``) in the user's cache folder
(:func:`cache_dir`; ``$NUMBA_CACHE_DIR/amplifier`` when that is set). numba keys its cache
on one source file per function, which would keep stale machine code after an edit of a callee in another file; the locator below stamps every
cached function with the hash of *all* the source files its copy was compiled from (the
core's and its law's modules), so any edit recompiles what depends on it, and tells each
copy's functions apart by the copy's name. :func:`warmup` compiles (or loads) the core and
the loop of the commonest law and returns the seconds it took, so a caller can report
compile time separately; each other law's loop is compiled (or loaded) when first used,
and :attr:`Batch.compile_seconds` says how long that took.
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
import tempfile
import time
import types
from pathlib import Path
from typing import Callable

import numpy as np

from amplifier import (environment, human, integrate, kernel_cache, layout, loop, plant, profiles,
                       summary)
from amplifier.physics import chamber, gas, joint_storage, mechanics, storage, valve
from amplifier.controllers import base as controller_base
from amplifier.controllers import protocol, signals
from amplifier.sensors import SensorModel, measurement

ENV_SWITCH = "AMPLIFIER_COMPILED"
"""Set to ``0`` (or ``false``, ``no``, ``off``) to force the pure-Python path, to
``interval`` to sample every controller in Python (one compiled call per control period)."""

PREFIX = "amplifier._compiled."
"""Module-name prefix of the compiled copies (what the cache locator recognises)."""

SOURCE_MODULES = (gas, chamber, mechanics, storage, joint_storage, valve, profiles, environment,
                  human, plant, integrate, controller_base, protocol, summary)
"""Modules whose functions are compiled, callees first (a law's modules are copied with
it, :func:`law_copy`)."""

STAMPED = (layout, signals)
"""Modules not compiled here whose code decides constants that the kernels fold in (the
layout tables number the plant's ``X``, ``P_*``, ``O_*`` and the law's measurement and
command): part of the cache stamp."""

INLINE = frozenset({"interval", "dopri_interval", "_plant_rhs", "_law_rhs", "_error_norm",
                    "_plant_interval", "_copy", "evaluate"})
"""Functions inlined into their compiled callers (numba IR inlining). The integrator takes
the right-hand side as an argument, and a compiled function passed as a value to a
function that is not inlined makes numba embed its address, which disables caching. The
right-hand side (``plant.evaluate``, and ``profiles.evaluate`` in it) is inlined because a
call passes five arrays field by field and counts their references: on the paper task
that was a quarter of the run (10.5 ms against 8.0). Each call site is a copy to compile,
so the integrator and the batch loop call it from one place each. The plant's hold interval
(``_plant_interval``) is inlined into the loop: 5 % of the paper task's kernel for about
10 % more compile time."""

OVERRIDES = {"amplifier.integrate": {"LOOPS": True}, "amplifier.loop": {"TRACE": False}}
"""Module constants that differ in the compiled copies (numba folds them at compile time)."""

JIT_OPTIONS = {"error_model": "numpy", "nogil": True, "_nrt": False}
"""numba options of every compiled copy (and of the benchmark's floor, which must be compiled
as the kernel is). ``_nrt=False`` compiles without numba's reference-counted runtime: the
kernels allocate nothing (every array comes from Python, which keeps it alive for the call)
and return no array to Python, so they need no reference counts, and each count is an
atomic operation on a function call that the optimiser cannot see through (it must reload
every array element after it). Measured on the paper task: the kernel from 9.7 ms to
4.7 ms. A kernel that allocated an array would not compile ("NRT required")."""

H_MIN, MAX_STEPS = loop.H_MIN, loop.MAX_STEPS
NONFINITE_COMMAND, UNPHYSICAL, NEED_COMMAND, COMMAND_RANGE = (
    loop.NONFINITE_COMMAND, loop.UNPHYSICAL, loop.NEED_COMMAND, loop.COMMAND_RANGE)
BSTATE, N_BSTATE = loop.BSTATE, loop.N_BSTATE
S_U, S_FREF, S_H, S_K, S_EVALS, S_STEPS = (loop.S_U, loop.S_FREF, loop.S_H, loop.S_K,
                                           loop.S_EVALS, loop.S_STEPS)
S_FAIL_T, S_FRESH, S_GIVEN, S_CONTINUOUS, S_T = (loop.S_FAIL_T, loop.S_FRESH, loop.S_GIVEN,
                                                loop.S_CONTINUOUS, loop.S_T)
S_RING, S_NOISE = loop.S_RING, loop.S_NOISE


# ----------------------------------------------------------------------- building


def available() -> bool:
    """Whether the compiled path can be used: numba importable and not switched off."""
    if os.environ.get(ENV_SWITCH, "1").strip().lower() in ("0", "false", "no", "off"):
        return False
    try:
        _import_numba()
    except ImportError:
        return False
    return True


def _import_numba():
    """``import numba``, whole or not at all: SIGINT and SIGTERM wait until it is done
    (:class:`amplifier.output.deferred_signals`). An import cut short by Ctrl-C leaves
    numba's submodules half-registered, and every later compile in the process (the next
    ``amplifier.simulate`` of a notebook) would fail."""
    if "numba" in sys.modules:
        import numba
        return numba
    from amplifier.output import deferred_signals

    with deferred_signals():
        import numba
        import numba.core.caching  # noqa: F401  (what the cache locator uses)
    return numba


def _source_files() -> list[Path]:
    return ([Path(m.__file__) for m in SOURCE_MODULES + STAMPED]
            + [Path(loop.__file__), Path(__file__)])


def _stamp(paths) -> str:
    import numba

    digest = hashlib.sha256()
    for path in paths:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    digest.update(f"numba {numba.__version__} numpy {np.__version__} python {sys.version}".encode())
    return digest.hexdigest()


def source_stamp() -> str:
    """Hash of every source file of the core compiled here and the numba, numpy and Python
    versions (a law's copies add their modules' files, :func:`law_copy`)."""
    return _stamp(_source_files())


_STAMPS: dict[str, str] = {}
"""The stamp of each compiled copy, by its module name (the core's: :func:`source_stamp`)."""


def _user_cache_bases() -> list[Path]:
    """The user's cache folders of this platform, most preferred first, then a private
    folder of the temporary directory (a home folder that cannot be written)."""
    home = Path.home()
    if sys.platform == "win32":
        bases = [Path(os.environ["LOCALAPPDATA"])] if os.environ.get("LOCALAPPDATA") else []
        bases.append(home / "AppData" / "Local")
    elif sys.platform == "darwin":
        bases = [home / "Library" / "Caches"]
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        bases = ([Path(xdg)] if xdg and Path(xdg).is_absolute() else []) + [home / ".cache"]
    user = getattr(os, "getuid", lambda: "user")()
    return bases + [Path(tempfile.gettempdir()) / f"amplifier-cache-{user}"]


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        return True
    except OSError:
        return False


def cache_dir() -> Path:
    """Where the compiled code is cached: ``$NUMBA_CACHE_DIR/amplifier`` when that is set,
    else ``amplifier/numba`` in the user's cache folder (``$XDG_CACHE_HOME`` or
    ``~/.cache`` on Linux, ``~/Library/Caches`` on macOS, ``%LOCALAPPDATA%`` on Windows).

    Never inside the installed package: a folder left there outlives ``pip uninstall``
    (pip removes the files it installed, not the ones a run wrote), and a package folder
    holding nothing but a cache is a namespace package that shadows a later editable
    install of the same project (``import amplifier`` then finds no ``__init__``).
    """
    from numba.core import config

    if config.CACHE_DIR:
        return Path(config.CACHE_DIR) / "amplifier"
    candidates = [base / "amplifier" / "numba" for base in _user_cache_bases()]
    return next((c for c in candidates if _writable(c)), candidates[0])


def _install_locator(stamp: str, folder: Path) -> None:
    """Put a cache locator for the compiled copies first in numba's list."""
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl")

    class Locator(caching._CacheLocator):
        """Cache of the compiled copies: one folder, each copy stamped with its sources."""

        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._module = py_func.__module__

        def get_cache_path(self):
            return str(folder)

        def get_source_stamp(self):
            return _STAMPS.get(self._module, stamp)

        def get_disambiguator(self):
            # copies of one module (a wrapper around two laws) share its line numbers
            copy = hashlib.sha1(self._module.encode()).hexdigest()[:12]
            return f"{self._lineno}-{copy}"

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


def _copy_module(source, names, copies: dict, wrap, name: str | None = None,
                 bind: dict | None = None, follow: bool = False,
                 stamp: str | None = None) -> types.ModuleType:
    """A module whose functions are copies of ``source``'s (``names``: which; all when
    None), each passed through ``wrap`` (numba's ``njit``, or unchanged for the
    interpreter), with globals that point at the copies in ``copies`` (modules by their
    name; a function imported by name from a copied module becomes that copy's) and at
    ``bind``. ``follow``: the project's modules it imports are copied too (a law's
    helpers, each stamped with its own sources). The copy is registered in ``copies`` under
    ``source``'s name unless ``name`` (another copy of it, e.g. a wrapper around another
    law) is given. ``stamp`` is the cache stamp of its functions (:func:`source_stamp`
    when None), set before they are made: numba reads it when a function is wrapped."""
    mod = types.ModuleType(PREFIX + (name or source.__name__.removeprefix("amplifier.")))
    sys.modules[mod.__name__] = mod  # numba's disk cache re-imports a function's module
    if stamp is None:
        _STAMPS.pop(mod.__name__, None)
    else:
        _STAMPS[mod.__name__] = stamp
    if name is None:
        copies[source.__name__] = mod
    ns = mod.__dict__
    for key, value in vars(source).items():
        if key.startswith("__") and key not in ("__file__",):
            continue
        if isinstance(value, types.ModuleType):
            if not _current(copies, value) and follow and _followed(source, value):
                _copy_module(value, None, copies, wrap, follow=True,
                             stamp=law_stamp([value]) if stamp is not None else None)
            ns[key] = copies.get(value.__name__, value)
        elif isinstance(value, types.FunctionType) and value.__module__ == source.__name__:
            if names is not None and key not in names:
                ns[key] = value
                continue
            clone = types.FunctionType(_positional(value), ns, value.__name__,
                                       value.__defaults__, value.__closure__)
            clone.__qualname__ = value.__qualname__
            clone.__module__ = mod.__name__
            clone.__doc__ = value.__doc__
            ns[key] = wrap(clone, key in INLINE)
        elif (isinstance(value, types.FunctionType) and value.__module__ in copies
              and value.__name__ in vars(copies[value.__module__])):
            ns[key] = vars(copies[value.__module__])[value.__name__]
        else:
            ns[key] = value
    ns.update(OVERRIDES.get(source.__name__, {}))
    ns.update(bind or {})
    mod.__source__ = source
    return mod


def _current(copies: dict, source) -> bool:
    """Whether ``copies`` holds a copy of the module object ``source`` itself (not of an
    earlier module of its name: a law edited and reloaded in a notebook)."""
    copy = copies.get(source.__name__)
    return copy is not None and getattr(copy, "__source__", source) is source


def _followed(source, module) -> bool:
    """Whether a law module's import ``module`` is copied with it: the project's modules and
    those of the law's own top-level package (never a third-party library)."""
    top = source.__name__.split(".")[0]
    return module.__name__.startswith(("amplifier.", top + ".")) and hasattr(module, "__file__")


def _module_files(mod, seen: set) -> None:
    """The source files of ``mod`` and of the project modules it imports (a law's stamp)."""
    if mod.__name__ in seen or not getattr(mod, "__file__", None):
        return
    seen.add(mod.__name__)
    for value in vars(mod).values():
        if isinstance(value, types.ModuleType) and _followed(mod, value):
            _module_files(value, seen)


def _paths(names) -> list[Path]:
    return sorted(Path(sys.modules[n].__file__) for n in names if n in sys.modules)


def law_stamp(modules) -> str:
    """The cache stamp of a law's copies: the core's sources and those of ``modules`` and
    the project and package modules they import (:func:`_module_files`)."""
    files: set = set()
    for m in modules:
        _module_files(m, files)
    return _stamp(_source_files() + _paths(files))


class Copies:
    """The copies of one path (compiled, or interpreted): the core's modules, the shared
    loop, each law's module and each law's loop, made on first use and kept.

    Parameters
    ----------
    wrap : callable
        ``wrap(func, inline)`` makes the copy of a function: numba's ``njit`` (with
        ``inline="always"`` where ``inline``), or the function itself for the interpreter.
    compiled : bool
        Whether ``wrap`` compiles (the copies are then numba dispatchers, cached on disk).
    """

    def __init__(self, wrap, compiled: bool):
        self.wrap = wrap
        self.compiled = compiled
        self.modules: dict = {}
        if compiled:
            for mod in SOURCE_MODULES:
                _copy_module(mod, None, self.modules, wrap)
            core = source_stamp()
            for mod in self.modules.values():
                _STAMPS[mod.__name__] = core
            self.protocol = self.modules[protocol.__name__]
        else:
            self.protocol = protocol
        self.shared = self._copy(loop, loop.SHARED, "loop")
        self.laws: dict = {}
        self.loops: dict = {}

    def _copy(self, source, names, name, bind=None, follow=False, stamp=None):
        if not self.compiled:  # the interpreter: the Python modules themselves, rebound
            mod = types.ModuleType(source.__name__ + f"[{name}]")
            ns = mod.__dict__
            ns.update({k: v for k, v in vars(source).items() if not k.startswith("__")})
            ns["__file__"] = getattr(source, "__file__", None)
            for key in names or [k for k, v in vars(source).items()
                                 if isinstance(v, types.FunctionType)]:
                f = vars(source)[key]
                if f.__module__ != source.__name__:  # imported, or replaced (a test's)
                    continue
                ns[key] = types.FunctionType(f.__code__, ns, f.__name__, f.__defaults__,
                                             f.__closure__)
            ns.update(bind or {})
            return mod
        return _copy_module(source, names, self.modules, self.wrap, name=name, bind=bind,
                            follow=follow, stamp=stamp)

    def law(self, flat: protocol.FlatLaw | None) -> types.ModuleType:
        """The copy of ``flat``'s law module (the protocol's placeholder for ``None``):
        protocol defaults for the functions it leaves out, a wrapper's ``inner`` bound to
        the inner law's copy."""
        if flat is None:
            return self.protocol
        key, ident = flat.key, tuple(id(m) for m in flat.modules)
        held = self.laws.get(key)
        if held is not None and held[0] == ident:
            return held[1]
        source = flat.module
        defaults = {name: getattr(self.protocol, name) for name in protocol.FUNCTIONS
                    if not callable(vars(source).get(name))}
        # each compiled copy stamped with its own and its imports' sources (an edit of a
        # law recompiles it), a composition's with all of its laws'
        if flat.inner is None and self.compiled:  # one copy, shared with the laws that import it
            mod = (self.modules[source.__name__] if _current(self.modules, source)
                   else self._copy(source, None, None, follow=True,
                                   stamp=law_stamp([source])))
            vars(mod).update(defaults)
        elif flat.inner is None:
            mod = self._copy(source, None, f"law[{key}]", bind=defaults)
        else:  # a copy per composition: its inner bound to the inner law's copy
            inner = self.law(flat.inner)
            mod = self._copy(source, None, f"law[{key}]", bind={**defaults, "inner": inner},
                             follow=True, stamp=law_stamp(flat.modules) if self.compiled
                             else None)
        self.laws[key] = (ident, mod)
        return mod

    def loop(self, flat: protocol.FlatLaw | None):
        """The ``_batch`` kernel of the loop's copy for ``flat`` (``None``: a controller
        sampled in Python)."""
        key = "python" if flat is None else flat.key
        law = self.law(flat)
        held = self.loops.get(key)
        if held is not None and held[0] is law:
            return held[1]
        bind = {name: getattr(self.shared, name) for name in loop.SHARED}
        bind.update(law=law, PYTHON=flat is None,
                    CONTINUOUS=flat is not None and flat.continuous)
        mod = self._copy(loop, loop.SPECIALISED, f"loop[{key}]", bind=bind,
                         stamp=_STAMPS.get(law.__name__, source_stamp()) if self.compiled
                         else None)
        self.loops[key] = (law, mod._batch)
        return mod._batch


class Kernels:
    """The compiled functions (numba dispatchers) and thin Python wrappers around them.

    Attributes
    ----------
    evaluate : dispatcher
        :func:`amplifier.plant.evaluate`, compiled; same signature.
    plant_step : dispatcher
        :func:`amplifier.loop._plant_step`: one hold interval of the plant by
        :func:`amplifier.integrate.interval`.
    modules : dict
        The compiled copy of each source module, by the source module's name.
    """

    def __init__(self, copies: Copies):
        self.copies = copies
        self.modules = copies.modules
        self.own = copies.shared
        self.evaluate = self.modules[plant.__name__].evaluate
        self.plant_step = copies.shared._plant_step
        self.summary = self.modules[summary.__name__].accumulate
        """:func:`amplifier.summary.accumulate`, compiled; same signature."""
        self._scratch = np.empty(plant.N_OUTPUTS)

    def loop_for(self, flat: protocol.FlatLaw | None):
        """The compiled ``_batch`` for the law ``flat`` (``None``: sampled in Python)."""
        return self.copies.loop(flat)

    def hold_interval(self, t0, t1, y, h, rtol, atol, u, P, hp, env,
                      method=integrate.DOPRI5):
        """:func:`amplifier.integrate.hold_interval` of the plant with the valve command
        ``u`` (the inputs of :func:`amplifier.plant.inputs`).

        Returns ``(y(t1), next step, evaluations, steps)``; raises
        :class:`amplifier.integrate.IntegrationError` as the Python version does. ``y``
        (C-contiguous float64) is updated in place and returned; it is left as it was
        when the integration fails.
        """
        work = integrate.workspace(y.shape[0])
        w = plant.inputs(u, -u)
        self.evaluate(t0, y, w, P, hp, env, work[0], self._scratch)
        h, evals, steps, status, t = self.plant_step(t0, t1, y, h, rtol, atol, w, P, hp, env,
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
_INTERPRETED: Copies | None = None
_BUILD_SECONDS = 0.0
_STAMP = ""
"""The :func:`source_stamp` the kernels were built with."""
_WARMED: Kernels | None = None
"""The kernels :func:`warmup` has called every signature of, in this process."""

COMPILE_NOTICE = ("compiling the simulator's core (first run, about 20-40 s; cached "
                  "afterwards in {folder})")
"""What :func:`announce` says before a compile that the disk cache will not spare."""


def _njit(func, inline):
    import numba

    if func is None:
        return None
    extra = {"inline": "always"} if inline else {}  # a damaged cache file: a miss, not an error
    return kernel_cache.tolerant(numba.njit(func, cache=True, **JIT_OPTIONS, **extra))


def kernels(use: bool | None = None) -> Kernels | None:
    """The compiled kernels, built on first use; ``None`` for the pure-Python path.

    ``use``: ``None`` means compiled when :func:`available`, ``False`` never, ``True``
    always (``ImportError`` without numba).
    """
    global _KERNELS, _BUILD_SECONDS, _STAMP
    if use is False:
        return None
    if not available():
        if use:
            raise ImportError("the compiled path needs numba: pip install numba"
                              f" (and {ENV_SWITCH} not 0)")
        return None
    if _KERNELS is None:
        from amplifier.output import deferred_signals

        _import_numba()
        t0 = time.perf_counter()
        with deferred_signals():  # the dispatchers are made whole (compiled later, on use)
            _STAMP = source_stamp()
            _install_locator(_STAMP, cache_dir())
            _KERNELS = Kernels(Copies(_njit, compiled=True))
        _BUILD_SECONDS = time.perf_counter() - t0
    return _KERNELS


def interpreted() -> Copies:
    """The interpreter's copies of the loop and the laws (no numba)."""
    global _INTERPRETED
    if _INTERPRETED is None:
        _INTERPRETED = Copies(lambda func, inline: func, compiled=False)
    return _INTERPRETED


def loop_for(fast: Kernels | None, flat: protocol.FlatLaw | None):
    """The loop's ``_batch`` for the law ``flat`` (``None``: a controller sampled in
    Python): compiled with the kernels ``fast``, interpreted when ``fast`` is ``None``."""
    return interpreted().loop(flat) if fast is None else fast.loop_for(flat)


def law_module(fast: Kernels | None, flat: protocol.FlatLaw):
    """The copy of ``flat``'s law module the loop runs: compiled with the kernels ``fast``,
    interpreted when ``fast`` is ``None`` (protocol defaults filled in, a wrapper's
    ``inner`` bound)."""
    return (interpreted() if fast is None else fast.copies).law(flat)


def _ready_marker() -> Path:
    """The file that says the disk cache holds every signature of these sources for this
    CPU: named by the source stamp and numba's machine key (the target triple, CPU name
    and features its cache index is keyed on), so another CPU or an edit makes a new one."""
    try:
        from numba.core.registry import cpu_target

        machine = repr(cpu_target.target_context.codegen().magic_tuple())
    except Exception:  # another numba's internals: the stamp alone
        machine = ""
    key = hashlib.sha256(f"{_STAMP} {machine}".encode()).hexdigest()[:16]
    return cache_dir() / f"ready-{key}"


def announce(line: str) -> None:
    """Say ``line`` on standard error (the terminal), before a long compile starts."""
    print(f"hpa: {line}", file=sys.stderr, flush=True)


def prepared(use: bool | None = None) -> Kernels | None:
    """The kernels (:func:`kernels`) compiled or loaded in this process now, a cold compile
    announced on standard error first (:func:`warmup`, :func:`announce`); ``None`` for the
    pure-Python path. Called before a run's clock starts, or before workers start so that
    they inherit (or load) one compile."""
    k = kernels(use)
    if k is not None:
        warmup(notify=announce)
    return k


def warmup(notify: Callable[[str], None] | None = None) -> float:
    """Compile (or load from the disk cache) the core and the loop of the first bundled
    controller's law (:func:`amplifier.controllers.registry.bundled`, in name order); each
    other law's loop is compiled when first used (:attr:`Batch.compile_seconds`).

    Parameters
    ----------
    notify : callable, optional
        Called with :data:`COMPILE_NOTICE` before a compile, when the disk cache does not
        hold these kernels for this CPU yet (:func:`announce` prints it), so that 20-40 s
        of silence is explained.

    Returns
    -------
    float
        The seconds it took: the compile time on a cold cache, the load time on a warm
        one, 0 once done in this process.
    """
    global _WARMED
    k = kernels()
    if k is None or _WARMED is k:
        return 0.0
    marker = _ready_marker()
    if notify is not None and not marker.exists():
        notify(COMPILE_NOTICE.format(folder=cache_dir()))
    t0 = time.perf_counter()
    from amplifier.controllers import registry
    from amplifier.controllers.base import PlantInfo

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
    k.evaluate(0.0, y, plant.inputs(), P, hp, env, dy, out)
    atol = np.full(n, 1e-8)
    k.hold_interval(0.0, 1e-3, y, 1e-4, 1e-8, atol, 0.0, P, hp, env)
    k.hold_interval(0.0, 1e-3, y, 1e-4, 1e-8, atol, 0.0, P, hp, env, integrate.RK4)
    times = np.array([0.0, 1e-3])
    k.profile_series(hp, times)
    info = PlantInfo(R=287.05, gamma=1.4, T0=293.15, patm=1e5, ps=6e5, Ts=293.15, A1=1e-3,
                     Ap=1e-3, L0=0.01, stroke=0.2, Mp=1.0, valve_model=0, valve_c1=0.8,
                     valve_c2=1e-6, pcr=0.5, period=1e-3)
    bundled = registry.bundled()
    ctl = None
    if bundled:
        first = bundled[0]
        ctl = registry.build(registry.config_model(first).model_validate({"type": first}), info)
    Batch(k, ctl, None if ctl is None else protocol.find(ctl), k.evaluate).prepare(
        plant.PlantModel(P, hp, env), y, times, np.ones(2, dtype=bool))
    rec = np.empty((2, n)), np.empty((2, plant.N_OUTPUTS))
    k.summary(summary.new(), rec[0], rec[1], np.zeros(2), np.zeros(2), np.zeros(2), 1.0,
              287.05, 1.4, 293.15, 100.0, 0.01)
    seconds = time.perf_counter() - t0
    _WARMED = k
    try:
        marker.touch()
    except OSError:  # a read-only cache folder: the notice may repeat, nothing else
        pass
    return seconds


# ----------------------------------------------------------------------- the batch path


def batch_for(fast: Kernels | None, s, controller, model, sense=None) -> Batch:
    """The :class:`Batch` that runs ``controller`` on scenario ``s``: compiled with the
    kernels ``fast``, or the loop interpreted when ``fast`` is ``None``.

    ``sense`` (:class:`amplifier.sensors.SensorModel`) is the controller's sensor model
    (``None``: ideal); ``AMPLIFIER_COMPILED=interval`` samples every controller in Python."""
    python = os.environ.get(ENV_SWITCH, "").strip().lower() == "interval"
    flat = None if python else protocol.find(controller)
    evaluate = plant.evaluate if fast is None else fast.evaluate
    sim = getattr(s, "simulation", None)
    continuous = (flat is not None and flat.continuous and sim is not None
                  and getattr(sim, "control_rate", 0.0) is None)
    return Batch(fast, controller, flat, evaluate, sense, continuous)


class Batch:
    """The simulation loop of one run: the loop's ``_batch`` for the controller's law
    called chunk by chunk, and the controller sampled in Python at each control sample
    when it has no flat law.

    Attributes
    ----------
    law : FlatLaw or None
        The controller's flat law (:func:`amplifier.controllers.protocol.find`); ``None``
        for a controller sampled in Python.
    continuous : bool
        The law runs inside the right-hand side (``control_rate: null`` and a
        ``CONTINUOUS`` law): the grid is the output samples only.
    compile_seconds : float
        Seconds spent compiling (or loading) this law's loop (:meth:`prepare`).
    """

    CHUNK = 20000
    """Grid points per compiled call (progress is reported between calls): a 10 s task at
    1 kHz is one call (the arguments' unboxing is paid once)."""
    RELEASE_CHUNK = 2000
    """Grid points per compiled call when the record gives its pages back after each call
    (``release``, a spilled record): its resident set stays about this many rows."""

    def __init__(self, fast: Kernels | None, controller, law: protocol.FlatLaw | None,
                 evaluate=plant.evaluate, sense: SensorModel | None = None,
                 continuous: bool = False):
        t0 = time.perf_counter()
        self.kernel = loop_for(fast, law)
        self.compile_seconds = time.perf_counter() - t0
        self.compiled = fast is not None
        self.evaluate = evaluate
        self.controller = controller
        self.law = law
        self.sense = sense
        self.continuous = continuous
        self._stored = 0  # rows whose controller storage is recorded
        self._meas = None  # the measurement of the last control sample (Python controllers)
        self.error: str | None = None
        """Why the run failed in the controller's own Python code (it raised), or None."""
        self.st = np.zeros(N_BSTATE)  # the kernel's state of the last run (S_*)

    @property
    def python(self) -> bool:
        """The controller is sampled in Python."""
        return self.law is None

    def counts(self) -> tuple[int, int]:
        """Right-hand-side evaluations and integrator steps of the run so far."""
        return int(self.st[S_EVALS]), int(self.st[S_STEPS])

    def _arrays(self, y):
        law = self.law
        k = np.zeros(1) if law is None else law.k
        lst = np.zeros(1) if law is None else law.st
        sense = self.sense
        if sense is None:
            sense = SensorModel(None, 0.0)
        return k, lst, sense

    def prepare(self, model, y, times, flags) -> float:
        """Compile (or load) this law's loop now, by a call over no grid point; returns the
        seconds it took (added to :attr:`compile_seconds`)."""
        t0 = time.perf_counter()
        y = np.ascontiguousarray(y, dtype=float).copy()
        n = y.shape[0]
        k, lst, sense = self._arrays(y)
        st = np.zeros(N_BSTATE)
        try:
            self.kernel(0, 0, np.ascontiguousarray(times, dtype=float), flags, flags, y, 1e-8,
                        np.ones(n), integrate.RK4, model.params, model.human_profile,
                        model.environment, k, lst, st, np.zeros(signals.N_COMMAND),
                        np.zeros(plant.N_INPUTS), np.zeros(signals.N_MEASUREMENT),
                        np.zeros(signals.N_MEASUREMENT), sense.numbers, sense.ring,
                        sense.draw(1), np.empty(1), np.empty((1, n)),
                        np.empty((1, plant.N_OUTPUTS)), np.empty(1), np.empty(1), np.empty(1),
                        integrate.workspace(n), np.empty(plant.N_OUTPUTS),
                        np.empty(plant.N_OUTPUTS))
        except Exception as exc:
            if self.law is None or not _numba_error(exc):
                raise
            raise _uncompiled(self.controller, self.law, exc) from None
        seconds = time.perf_counter() - t0
        self.compile_seconds += seconds
        return seconds

    def store(self, k: int, rec_t, rec_states, rec_outputs, rec_ctrl) -> None:
        """Record the controller's storage J of rows ``.. k-1`` not recorded yet.

        A controller changes only when sampled, so the rows since its last sample are
        recorded before the next one (or at the end): with the measurement of that sample
        on a row at the sample, else the measurement of the row's state and outputs, as
        at the row's own time (docs/physics.md §8). Zero for the base class's storage; a
        flat law's rows are the kernel's (``law.storage``)."""
        ctl = self.controller
        if not self.python:  # the kernel recorded them
            pass
        elif type(ctl).storage is _base_storage():
            rec_ctrl[self._stored:k] = 0.0
        else:
            meas = self._meas
            for r in range(self._stored, k):
                t = float(rec_t[r])
                m = (meas if meas is not None and t == meas.t
                     else measurement(t, rec_states[r], rec_outputs[r]))
                try:
                    rec_ctrl[r] = float(ctl.storage(m))
                except Exception as exc:  # the controller's own code: the run fails with it
                    rec_ctrl[r:k] = math.nan
                    self.error = self.error or _raised(ctl, "storage", t, exc)
                    break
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
        P, hp, env = model.params, model.human_profile, model.environment
        y = np.ascontiguousarray(y, dtype=float).copy()
        ctl = self.controller
        python = self.python
        dual = P[plant.P_VALVE_CONFIG] == 2.0  # dual_three_way: a second command
        k_law, lst, sense = self._arrays(y)
        sense.reset()
        self.st = st = np.zeros(N_BSTATE)
        st[S_U], st[S_H] = 0.0, h
        st[S_FREF] = float(ctl.force_reference) if python else math.nan
        st[S_CONTINUOUS] = 1.0 if self.continuous else 0.0
        self._stored, self._meas, self.error = 0, None, None
        cmd = np.zeros(signals.N_COMMAND)
        w = plant.inputs()
        m = np.full(signals.N_MEASUREMENT, math.nan)
        mo = np.full(signals.N_MEASUREMENT, math.nan)
        work = integrate.workspace(y.shape[0])
        out, scratch = np.empty(plant.N_OUTPUTS), np.empty(plant.N_OUTPUTS)
        n = len(times)
        is_out = np.ascontiguousarray(is_out, dtype=bool)
        is_ctl = np.ascontiguousarray(is_ctl, dtype=bool)
        times = np.ascontiguousarray(times, dtype=float)
        status, reason = "ok", None
        if n and is_ctl[0]:  # the first measurement (later ones are the last stages')
            self.evaluate(float(times[0]), y, w, P, hp, env, work[0], scratch)
            st[S_EVALS], st[S_FRESH] = 1.0, 1.0
        last = time.perf_counter()
        i = 0
        chunk = self.CHUNK if release is None else self.RELEASE_CHUNK

        def noise_for(i0, i1):  # one row per sample the chunk takes
            st[S_NOISE] = 0.0
            count = i1 - i0 if self.continuous else int(np.count_nonzero(is_ctl[i0:i1]))
            return sense.draw(count)

        end = min(n, chunk)
        noise = noise_for(0, end)
        while i < n:
            try:
                code, i_stop = self.kernel(i, end, times, is_out, is_ctl, y, rtol, atol, method,
                                           P, hp, env, k_law, lst, st, cmd, w, m, mo,
                                           sense.numbers, sense.ring, noise, rec_t, rec_states,
                                           rec_outputs, rec_u, rec_ref, rec_ctrl, work, out,
                                           scratch)
            except (ArithmeticError, ValueError) as exc:  # interpreted: a math domain error
                status, reason = "failed", (
                    f"solver: {type(exc).__name__}: {exc} in the step from t = {st[S_T]:.6g} s;"
                    f" state {loop.state_text(y)}")
                break
            if code == NEED_COMMAND:  # a control sample of a controller in Python
                t = float(times[i_stop])
                self.store(int(st[S_K]), rec_t, rec_states, rec_outputs, rec_ctrl)
                self._meas = measurement(t, y, scratch)
                try:
                    u = float(ctl.sample(self._meas if sense.ideal else protocol.measurement(m)))
                    # the rod-side valve's own command, held as u is (§10)
                    u2 = float(ctl.rod_command(u)) if dual else -u
                    ref = float(ctl.force_reference)
                except Exception as exc:  # the controller's own code: the run fails with it
                    self.error = self.error or _raised(ctl, "sample", t, exc)
                if self.error:
                    status, reason = "failed", self.error
                    break
                cmd[signals.C_U], cmd[signals.C_U2] = u, u2
                st[S_FREF] = ref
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
                elif code == COMMAND_RANGE:
                    reason = (f"controller returned the valve command(s) u = {w[plant.I_U]:.6g}"
                              + (f", u2 = {w[plant.I_U2]:.6g}" if dual else "")
                              + f" at t = {times[i_stop]:.6g} s, outside the valve's [-1, 1]: "
                              f"a controller saturates its own command (the loop clamps none)")
                elif code == UNPHYSICAL:
                    bad = loop.unphysical(y, P)
                    reason = (f"non-physical state at t = {times[i_stop]:.6g} s: {bad}; "
                              f"state {loop.state_text(y)}")
                else:
                    msg = integrate.failure_message(int(code), st[S_FAIL_T], H_MIN, MAX_STEPS)
                    reason = f"solver: {msg}; state {loop.state_text(y)}"
                break
            i = end
            end = min(n, i + chunk)
            noise = noise_for(i, end)
            if release is not None:
                release()
            if progress is not None and i < n and time.perf_counter() - last > 0.5:
                progress(float(times[i - 1]))
                last = time.perf_counter()
        k = int(st[S_K])
        self.store(k, rec_t, rec_states, rec_outputs, rec_ctrl)
        if self.error and status == "ok":
            status, reason = "failed", self.error
        if not python:
            ctl.force_reference = float(st[S_FREF])
        return (k, status, reason, int(st[S_EVALS]), int(st[S_STEPS]),
                bool(np.any(np.isfinite(rec_ref[:k]))), y)


def _numba_error(exc: Exception) -> bool:
    """Whether ``exc`` is numba's refusal to compile (its typing or lowering errors)."""
    try:
        from numba.core.errors import NumbaError
    except ImportError:
        return False
    return isinstance(exc, NumbaError)


def _uncompiled(ctl, law: protocol.FlatLaw, exc: Exception):
    """The :class:`~amplifier.controllers.registry.PluginError` of a law numba refused:
    the controller, its law module and numba's first lines that say why."""
    import re

    from amplifier.controllers import registry

    text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))
    lines = [line.strip() for line in text.splitlines() if line.strip()
             and not line.startswith(("Failed in ", "During: ", "- Resolution failure"))]
    why = " ".join(lines[:2]) or type(exc).__name__
    return registry.PluginError(
        f"controller {registry.label(ctl.name)}: its flat law ({law.key}) does not compile "
        f"with numba: {why}; fix the law, or sample it in Python (AMPLIFIER_COMPILED=interval)")


def _raised(ctl, method: str, t: float, exc: Exception) -> str:
    """The failed run's reason when controller ``ctl``'s ``method`` raised ``exc`` at ``t`` s."""
    text = str(exc).strip().splitlines()
    return (f"controller {getattr(ctl, 'name', '?')!r} raised {type(exc).__name__} in its "
            f"{method} at t = {t:.6g} s: {text[0] if text else '(no message)'}")


def _base_storage():
    from amplifier.controllers.base import Controller

    return Controller.storage
