"""The compiled controller laws: one dispatch over every bundled controller's flat law.

Not a controller. Each bundled controller keeps its law as functions over two flat float
arrays, its numbers ``k`` and its state ``st`` (:mod:`amplifier.controllers.force_scaling`,
:mod:`amplifier.controllers.pi_force`, :mod:`amplifier.controllers.passive_force_scaling`,
:mod:`amplifier.controllers.energy_tank`, :mod:`amplifier.controllers.passivity_observer`; ``closed`` and
``open_loop`` need none); its Python class calls them. This module numbers the laws
(``LAW_*``), dispatches on that number (:func:`apply_law`, :func:`law_storage`,
:func:`law_reference`: plain Python over floats and arrays, which
:mod:`amplifier.compiled` compiles unchanged for its batch loop) and finds a controller's
law with its arrays (:func:`flat_law`).

A wrapper's arrays (``energy_tank``, ``passivity_observer``) are its own entries followed
by the inner law's: ``k[wrapper.N_K:]`` and ``st[wrapper.N_S:]`` are the inner law's
numbers and state, ``k[wrapper.K_INNER]`` its ``LAW_*``. The inner law is one of the
laws that wrap nothing (a wrapper around a wrapper runs in Python).
"""

from __future__ import annotations

import math

import numpy as np

from amplifier import profiles
from amplifier.controllers import energy_tank, force_scaling, passive_force_scaling, passivity_observer
from amplifier.controllers import pi_force

LAW_CLOSED, LAW_OPEN_LOOP, LAW_FORCE_SCALING, LAW_PI_FORCE, LAW_PASSIVE, LAW_ENERGY_TANK, \
    LAW_OBSERVER = range(7)
"""The laws: valve shut, a command profile, ``force_scaling``, ``pi_force``,
``passive_force_scaling``, ``energy_tank`` and ``passivity_observer`` (around any of the
first five)."""
NAMES = ("closed", "open_loop", "force_scaling", "pi_force", "passive_force_scaling",
         "energy_tank", "passivity_observer")
"""The controller name of each law, by ``LAW_*``."""


# ------------------------------------------------------------------ dispatch (compiled)


def _clip(u):
    return min(max(u, -1.0), 1.0)


def base_law(law, k, st, prof, t, x, v, p, T, Fh, Fe) -> float:
    """The command of a law that wraps nothing at the sample ``(t s, x m, v m/s, p Pa, T K,
    Fh N, Fe N)``; ``prof`` is the open-loop command profile (:mod:`amplifier.profiles`)."""
    if law == LAW_CLOSED:
        return 0.0
    if law == LAW_OPEN_LOOP:
        return _clip(profiles.evaluate(prof, t)[0])
    if law == LAW_FORCE_SCALING:
        return force_scaling.force_scaling_law(k, st, t, x, v, p, T, Fh, Fe)
    if law == LAW_PI_FORCE:
        return pi_force.pi_law(k, st, t, x, v, p, T, Fh, Fe)
    return passive_force_scaling.passive_law(k, st, t, x, v, p, T, Fh, Fe)


def set_offset(law, k, offset) -> None:
    """Set the force offset N a wrapper adds to a tracking law's reference."""
    if law == LAW_FORCE_SCALING:
        k[force_scaling.K_OFFSET] = offset
    elif law == LAW_PI_FORCE:
        k[pi_force.K_OFFSET] = offset
    elif law == LAW_PASSIVE:
        k[passive_force_scaling.K_OFFSET] = offset


def base_applied(law, k, st, u) -> None:
    """Tell a law that wraps nothing the command ``u`` actually applied (``pi_force``
    back-calculates its integral; the others ignore it)."""
    if law == LAW_PI_FORCE:
        pi_force.pi_applied(k, st, u)


def base_storage(law, k, st, t, x, v, p, T, Fh, Fe) -> float:
    """Energy J a law that wraps nothing holds of its own at the state ``(t, x, v, p, T,
    Fh, Fe)``."""
    if law == LAW_PASSIVE:
        return passive_force_scaling.passive_storage(k, st, t, x, v, p, T, Fh, Fe)
    return 0.0


def base_reference(law, k, st) -> float:
    """The force reference N of a law that wraps nothing at its last sample (nan: none)."""
    if law == LAW_FORCE_SCALING:
        return st[force_scaling.S_REF]
    if law == LAW_PI_FORCE:
        return st[pi_force.S_REF]
    if law == LAW_PASSIVE:
        return st[passive_force_scaling.S_REF]
    return math.nan


def apply_law(law, k, st, prof, t, x, v, p, T, Fh, Fe) -> float:
    """The command of law ``law`` (``LAW_*``) with numbers ``k`` and state ``st`` (updated in
    place) at the sample ``(t s, x m, v m/s, p Pa, T K, Fh N, Fe N)``; the same steps as the
    controller classes' ``sample``."""
    if law == LAW_ENERGY_TANK:
        n, m = energy_tank.N_K, energy_tank.N_S
        inner = int(k[energy_tank.K_INNER])
        ki, si = k[n:], st[m:]
        set_offset(inner, ki, 0.0)
        u = _clip(base_law(inner, ki, si, prof, t, x, v, p, T, Fh, Fe))
        u = energy_tank.tank_law(k, st, t, x, v, p, T, Fh, Fe, u)
        base_applied(inner, ki, si, u)
        return u
    if law == LAW_OBSERVER:
        n, m = passivity_observer.N_K, passivity_observer.N_S
        inner = int(k[passivity_observer.K_INNER])
        ki, si = k[n:], st[m:]
        offset = passivity_observer.observer_before(k, st, t, x, v, p, T, Fh, Fe)
        set_offset(inner, ki, offset)
        u = _clip(base_law(inner, ki, si, prof, t, x, v, p, T, Fh, Fe))
        s_inner = 0.0
        if not math.isfinite(st[passivity_observer.S_C2]):
            s_inner = base_storage(inner, ki, si, t, x, v, p, T, Fh, Fe)
        u = passivity_observer.observer_after(k, st, t, x, v, p, T, Fh, Fe, u, s_inner)
        base_applied(inner, ki, si, u)
        return u
    return base_law(law, k, st, prof, t, x, v, p, T, Fh, Fe)


def law_storage(law, k, st, t, x, v, p, T, Fh, Fe) -> float:
    """The controller's own storage J (its ``storage()``) at the state ``(t, x, v, p, T,
    Fh, Fe)``; may update ``st`` as ``storage()`` does (the exergy books' reference)."""
    if law == LAW_ENERGY_TANK:
        n, m = energy_tank.N_K, energy_tank.N_S
        level = energy_tank.tank_storage(k, st, t, x, v, p, T, Fh, Fe)
        return level + base_storage(int(k[energy_tank.K_INNER]), k[n:], st[m:], t, x, v, p,
                                    T, Fh, Fe)
    if law == LAW_OBSERVER:
        n, m = passivity_observer.N_K, passivity_observer.N_S
        return base_storage(int(k[passivity_observer.K_INNER]), k[n:], st[m:], t, x, v, p,
                            T, Fh, Fe)
    return base_storage(law, k, st, t, x, v, p, T, Fh, Fe)


def law_reference(law, k, st) -> float:
    """The controller's force reference N at its last sample (nan: none)."""
    if law == LAW_ENERGY_TANK:
        return base_reference(int(k[energy_tank.K_INNER]), k[energy_tank.N_K:],
                              st[energy_tank.N_S:])
    if law == LAW_OBSERVER:
        return base_reference(int(k[passivity_observer.K_INNER]), k[passivity_observer.N_K:],
                              st[passivity_observer.N_S:])
    return base_reference(law, k, st)


# ------------------------------------------------------------------ finding a law (Python)


def _unwrapped(controller):
    """``(law, numbers, state, profile)`` of a controller whose law wraps nothing, or None.
    Exactly the bundled classes: a subclass may change what the law does."""
    from amplifier.controllers.closed import Closed
    from amplifier.controllers.open_loop import OpenLoop

    kind = type(controller)
    none = profiles.encode("constant", {"value": 0.0})
    if kind is Closed:
        return LAW_CLOSED, np.zeros(1), np.zeros(1), none
    if kind is OpenLoop:
        return LAW_OPEN_LOOP, np.zeros(1), np.zeros(1), np.ascontiguousarray(controller._code,
                                                                              dtype=float)
    law = {force_scaling.ForceScaling: LAW_FORCE_SCALING, pi_force.PIForce: LAW_PI_FORCE,
           passive_force_scaling.PassiveForceScaling: LAW_PASSIVE}.get(kind)
    if law is None:
        return None
    k, st = controller.law_numbers, controller.law_state
    set_offset(law, k, controller.force_offset)
    return law, k, st, none


def flat_law(controller):
    """``(law, numbers, state, profile)`` of ``controller`` for :func:`apply_law`, or
    ``None`` where it has no compiled law (not a bundled class, or a wrapper around one).

    The arrays are the controller's own, so what the compiled loop does to them shows in
    the controller's ``diagnostics()``: for a wrapper the wrapper's and the inner law's
    arrays are joined into one (wrapper first) and both controllers keep views into it.
    """
    kind = type(controller)
    if kind is not energy_tank.EnergyTank and kind is not passivity_observer.PassivityObserver:
        return _unwrapped(controller)
    found = _unwrapped(controller.inner)
    if found is None:
        return None
    inner_law, ik, ist, prof = found
    n, m = len(controller.law_numbers), len(controller.law_state)
    k = np.concatenate([controller.law_numbers, ik])
    st = np.concatenate([controller.law_state, ist])
    tank = kind is energy_tank.EnergyTank
    k[energy_tank.K_INNER if tank else passivity_observer.K_INNER] = inner_law
    controller.law_numbers, controller.law_state = k[:n], st[:m]
    if hasattr(controller.inner, "law_state"):
        controller.inner.law_numbers, controller.inner.law_state = k[n:], st[m:]
    return (LAW_ENERGY_TANK if tank else LAW_OBSERVER), k, st, prof
