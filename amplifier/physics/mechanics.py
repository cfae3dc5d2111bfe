"""Actuator force, friction and end stops (docs/physics.md §5, P6-P8)."""

from __future__ import annotations

import math

V_COULOMB = 1.0e-3
"""Velocity scale m/s of the tanh regularisation of Coulomb friction."""


def actuator_force(p: float, A1: float, patm: float, Ap: float) -> float:
    """Actuator force ``Fa = P A1 - Patm Ap`` in N, pressure Pa, areas m^2 (P7, P8)."""
    return p * A1 - patm * Ap


def friction(v: float, viscous: float, coulomb: float, v_scale: float = V_COULOMB) -> float:
    """Friction force N on the piston: ``-(c v + Fc tanh(v / v_scale))``, never adds power.

    ``viscous`` N s/m, ``coulomb`` N, ``v`` m/s. ``Ff v <= 0`` for every v (docs/physics.md §5).
    """
    if coulomb == 0.0:
        return -viscous * v
    return -(viscous * v + coulomb * math.tanh(v / v_scale))


def end_stop(x: float, v: float, stroke: float, k: float, c: float) -> float:
    """End-stop force N at ``0`` and ``stroke`` m: a spring-damper that pushes, never pulls.

    ``k`` N/m, ``c`` N s/m. Below 0 the force is ``max(0, -k x - c v)``, above the stroke
    ``-max(0, k (x - stroke) + c v)`` (docs/physics.md §5).
    """
    if x < 0.0:
        return max(0.0, -k * x - c * v)
    if x > stroke:
        return -max(0.0, k * (x - stroke) + c * v)
    return 0.0
