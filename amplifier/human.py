"""Human models: an impedance tracking a motion, or a prescribed force (docs/physics.md §5).

A human is encoded as ``(model, stiffness N/m, damping N s/m)`` in the plant parameters and
a profile array (:mod:`amplifier.profiles`): the motion ``x_d(t)`` m for ``impedance``, the
force N for ``force``. ``EXTERNAL`` takes the force from an input (python-control export).
"""

from __future__ import annotations

from amplifier import profiles

IMPEDANCE, FORCE, EXTERNAL = 0, 1, 2
MODELS = {"impedance": IMPEDANCE, "force": FORCE}
DESCRIPTIONS = {
    "impedance": "a stiffness and damping pulling the handle toward a motion profile x_d(t)",
    "force": "a prescribed force profile Fh(t), whatever the motion",
}


def force(model: int, stiffness: float, damping: float, code, t: float, x: float, v: float,
          f_ext: float) -> float:
    """Human force on the machine, N, at time ``t`` s, position ``x`` m, velocity ``v`` m/s.

    impedance: ``Fh = K (x_d(t) - x) + B (dx_d/dt - v)``; force: ``Fh = f(t)``.
    """
    if model == IMPEDANCE:
        xd, vd = profiles.evaluate(code, t)
        return stiffness * (xd - x) + damping * (vd - v)
    if model == FORCE:
        return profiles.evaluate(code, t)[0]
    return f_ext
