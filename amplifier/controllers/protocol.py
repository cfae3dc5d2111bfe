"""The law protocol: a controller's law as flat functions that the one loop compiles.

A controller may provide its law as a **law module**: a Python module whose module-level
functions read and write flat float arrays only, so that numba compiles them and the one
simulation loop (:mod:`amplifier.loop`) runs them inside its kernel, on either actuator,
with the scenario's sensor model applied before them. A controller without one is sampled
in Python (its :meth:`~amplifier.controllers.base.Controller.sample`), one compiled call
per control period.

The arrays
----------
``k``
    The law's numbers (gains, the nominal plant of
    :class:`~amplifier.controllers.base.PlantInfo`, SI units), written by the controller's
    constructor; the law only reads them, except for the force offset (``set_offset``).
``st``
    The law's state (filters, integrators, books), updated in place at each sample; the
    controller's ``reset()`` sets it and its ``diagnostics()`` read it.
``m``
    The measurement, the :data:`amplifier.controllers.signals.MEASUREMENT` layout (``t s, x
    m, v m/s, p Pa, T K, Fh N, Fe N, p2 Pa, T2 K``; index constants ``signals.M_*``): what
    the sensors read after the scenario's ``sensors`` model (noise, delay); ``nan`` where
    the quantity is not measured (``T`` without a temperature sensor, ``p2`` on a single
    chamber, ``T2`` always).
``cmd``
    The valve commands, the :data:`amplifier.controllers.signals.COMMAND` layout (``u``,
    ``u2``; ``signals.C_*``), each in ``[-1, 1]``.

The functions
-------------
``sample(k, st, m, cmd)`` (required)
    The control sample: writes ``cmd[C_U]`` and, for the rod-side valve of
    ``dual_three_way`` (docs/physics.md §10), may write ``cmd[C_U2]``. The caller presets
    ``cmd[C_U2]`` to ``nan`` (:func:`preset`); left so, the rod side gets ``-u``, what one
    5/3 spool would do (:func:`rod_side`). The command is held until the next sample.
``storage(k, st, m) -> float``
    Energy J the law holds of its own (a virtual mass's is counted by the monitor itself,
    docs/physics.md §6-8), at the true state ``m`` of an output sample (between control
    samples too); may update ``st`` as ``Controller.storage`` may. Default 0.
``reference(k, st) -> float``
    The actuator force reference N of the last sample (``Fa_ref``); default ``nan`` (none).
``applied(k, st, cmd)``
    The command actually applied after a wrapper gated this law's (a PI law
    back-calculates its integral against windup); default nothing.
``set_offset(k, force)``
    The force N a wrapper adds to this law's reference (a passivity controller's damper);
    default nothing (the law tracks no force).
``command(k, t, cmd)`` with ``CONTINUOUS = True``
    A law that is a function of time ``t`` s alone declares the module constant
    ``CONTINUOUS = True`` and gives its command here: with ``control_rate: null`` the loop
    evaluates it inside the right-hand side (docs/physics.md §9). ``sample`` must give the
    same command.

A missing optional function takes the default of this module. Every other function of the
module is a helper the law may call; what it calls in other modules must be compilable too
(the project's physics and books are: the compiled copies substitute for them).

Wrappers
--------
A law that runs another law (``energy_tank``, ``passivity_observer``) calls it through the
module global ``inner``: ``inner.sample(ki, si, m, cmd)`` and so on. Its arrays are its own
entries followed by the inner law's (``ki = k[N_K:]``, ``si = st[N_S:]``, ``N_K`` and
``N_S`` its own counts). The loop compiles one kernel per composition, a copy of the
wrapper's module whose ``inner`` is the inner law's compiled copy, so a wrapper around a
wrapper compiles as well.

How a controller declares its law
---------------------------------
Its class defines :meth:`flat_law` returning :class:`FlatLaw` (or ``None`` where the law
does not cover the plant, which then runs in Python), and keeps the arrays as
``law_numbers`` and ``law_state``. :func:`find` trusts a declared law only where the class
that declares it also defines, or inherits unchanged, every method the law replaces
(``sample``, ``storage``, ``rod_command``, ``applied``): a subclass that overrides one of
them without a law of its own runs in Python.
"""

from __future__ import annotations

import math
import types
from dataclasses import dataclass, field

import numpy as np

from amplifier.controllers import signals
from amplifier.controllers.base import Measurement

FUNCTIONS = ("sample", "storage", "reference", "applied", "set_offset", "command")
"""The protocol's functions; all but ``sample`` have the defaults below."""

REPLACED = ("sample", "storage", "rod_command", "applied")
"""The controller methods a flat law stands in for (:func:`find`)."""

CONTINUOUS = False
"""The default: a law with a state of its own, sampled at the control rate."""


# ------------------------------------------------------------------ the defaults (compiled)


def sample(k, st, m, cmd) -> None:
    """No law: the valve shut (the placeholder of a controller sampled in Python)."""
    cmd[signals.C_U] = 0.0


def storage(k, st, m) -> float:
    """No energy of its own, J."""
    return 0.0


def reference(k, st) -> float:
    """No force reference."""
    return math.nan


def applied(k, st, cmd) -> None:
    """Nothing to learn from the applied command."""


def set_offset(k, force) -> None:
    """No force reference to offset."""


def command(k, t, cmd) -> None:
    """Shut: the continuous command of a law that declares none."""
    cmd[signals.C_U] = 0.0


def preset(cmd) -> None:
    """Before a ``sample``: the rod-side command not given (``nan``)."""
    cmd[signals.C_U2] = math.nan


def rod_side(cmd) -> float:
    """The rod-side command after a ``sample``: the law's ``u2``, or ``-u`` where it gave
    none (one 5/3 spool: the rod side vents while the cap side fills)."""
    u2 = cmd[signals.C_U2]
    return u2 if math.isfinite(u2) else -cmd[signals.C_U]


def clip(u) -> float:
    """``u`` within the valve's ``[-1, 1]``."""
    return min(max(u, -1.0), 1.0)


# ------------------------------------------------------------------ finding a law (Python)


@dataclass
class FlatLaw:
    """A controller's law as the loop runs it.

    Attributes
    ----------
    module : module
        The law module (the functions above).
    k, st : ndarray
        Its numbers and state; for a wrapper its own entries then the inner law's.
    owner : Controller
        The controller whose ``law_numbers`` and ``law_state`` are (views of) them, so
        what the loop does shows in its ``diagnostics()``.
    inner : FlatLaw or None
        The law a wrapper runs (its module is the wrapper's ``inner``).
    """

    module: types.ModuleType
    k: np.ndarray
    st: np.ndarray
    owner: object = None
    inner: FlatLaw | None = field(default=None)

    @classmethod
    def of(cls, controller, module: types.ModuleType) -> FlatLaw:
        """The law ``module`` over ``controller.law_numbers`` and ``law_state``."""
        return cls(module, controller.law_numbers, controller.law_state, controller)

    @classmethod
    def wrapping(cls, controller, module: types.ModuleType, inner: FlatLaw) -> FlatLaw:
        """The wrapper law ``module`` of ``controller`` around ``inner``: the arrays joined
        (the wrapper's first), both controllers keeping views into them."""
        k = np.concatenate([controller.law_numbers, inner.k])
        st = np.concatenate([controller.law_state, inner.st])
        law = cls(module, k, st, controller, inner)
        law._bind(k, st)
        return law

    def _bind(self, k: np.ndarray, st: np.ndarray) -> None:
        n, m = len(self.owner.law_numbers), len(self.owner.law_state)
        self.k, self.st = k, st
        self.owner.law_numbers, self.owner.law_state = k[:n], st[:m]
        if self.inner is not None:
            self.inner._bind(k[n:], st[m:])

    @property
    def key(self) -> str:
        """The composition by module names, e.g. ``amplifier.controllers.energy_tank(
        amplifier.controllers.force_scaling)``: one compiled kernel per key."""
        name = self.module.__name__
        return name if self.inner is None else f"{name}({self.inner.key})"

    @property
    def modules(self) -> list[types.ModuleType]:
        """The law modules of the composition, outermost first."""
        return [self.module] + ([] if self.inner is None else self.inner.modules)

    @property
    def continuous(self) -> bool:
        """A function of time alone (``CONTINUOUS``), wrapping nothing."""
        return self.inner is None and bool(getattr(self.module, "CONTINUOUS", False))


def _definer(kind: type, name: str) -> type | None:
    for klass in kind.__mro__:
        if name in klass.__dict__:
            return klass
    return None


def find(controller) -> FlatLaw | None:
    """The flat law ``controller`` declares (:meth:`flat_law`), or ``None``: it declares
    none, or a class below the one that declares it overrides a method the law stands in
    for (:data:`REPLACED`), or one of them was replaced on its class since the class was
    defined (a patch), or its ``flat_law()`` returns ``None`` (the law does not cover this
    plant)."""
    kind = type(controller)
    owner = _definer(kind, "flat_law")
    if owner is None or getattr(controller, "flat_law", None) is None:
        return None
    above = owner.__mro__
    for name in REPLACED + ("flat_law",):
        definer = _definer(kind, name)
        if definer is None:
            continue
        as_defined = definer.__dict__.get("_as_defined")
        if definer not in above or (as_defined is not None
                                    and as_defined.get(name) is not definer.__dict__[name]):
            return None
    return controller.flat_law()


def measured(m: Measurement, out: np.ndarray | None = None) -> np.ndarray:
    """The :data:`~amplifier.controllers.signals.MEASUREMENT` array of ``m`` (``T2`` nan:
    the rod side's temperature is not measured)."""
    a = np.empty(signals.N_MEASUREMENT) if out is None else out
    a[signals.M_T], a[signals.M_X], a[signals.M_V] = m.t, m.x, m.v
    a[signals.M_P], a[signals.M_TEMP], a[signals.M_FH], a[signals.M_FE] = m.p, m.T, m.Fh, m.Fe
    a[signals.M_P2], a[signals.M_TEMP2] = m.p2, math.nan
    return a


def measurement(a: np.ndarray) -> Measurement:
    """The :class:`~amplifier.controllers.base.Measurement` of a measurement array."""
    return Measurement(t=float(a[signals.M_T]), x=float(a[signals.M_X]),
                       v=float(a[signals.M_V]), p=float(a[signals.M_P]),
                       T=float(a[signals.M_TEMP]), Fh=float(a[signals.M_FH]),
                       Fe=float(a[signals.M_FE]), p2=float(a[signals.M_P2]))


class FlatController:
    """Mixin of a controller whose Python ``sample`` is its flat law (one code for the
    interpreter and the compiled loop): :meth:`run_law` calls the law module's ``sample``
    on the measurement array, :meth:`rod_command` reads the ``u2`` it gave."""

    law: types.ModuleType
    """The law module (set by the class)."""

    def _command(self) -> np.ndarray:
        cmd = self.__dict__.get("_cmd")
        if cmd is None:
            cmd = self._cmd = np.full(signals.N_COMMAND, math.nan)
        return cmd

    def run_law(self, m: Measurement) -> float:
        """``u`` of the law's ``sample`` at ``m`` (``u2`` kept for :meth:`rod_command`)."""
        cmd = self._command()
        preset(cmd)
        self.law.sample(self.law_numbers, self.law_state, measured(m), cmd)
        return float(cmd[signals.C_U])

    def rod_command(self, u: float) -> float:
        """The ``u2`` the law gave at its last sample, or ``-u`` (:func:`rod_side`)."""
        u2 = self._command()[signals.C_U2]
        return float(u2) if math.isfinite(u2) else -u
