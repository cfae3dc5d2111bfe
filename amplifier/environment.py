"""Environment models: free, wall, spring, mass (docs/reference.md, docs/physics.md §5).

An environment is a list of models whose forces add, encoded as rows
``[kind, a, b, c]`` of a float array:

- ``free``   ``[0, 0, 0, 0]``: no force;
- ``wall``   ``[1, position m, stiffness N/m, damping N s/m]``:
  ``-max(0, k (x - position) + c v)`` while ``x > position``: pushes back, never pulls;
- ``spring`` ``[2, stiffness N/m, damping N s/m, rest m]``: ``-k (x - rest) - c v``;
- ``mass``   ``[3, mass kg, gravity m/s^2, 0]``: a rigidly carried load ``-M (dv/dt + g)``.

The mass term depends on the acceleration, so :func:`forces` returns the part that does
not and the carried mass; the plant solves the momentum balance for ``dv/dt``.
"""

from __future__ import annotations

import numpy as np

FREE, WALL, SPRING, MASS = 0, 1, 2, 3
MODELS = {"free": FREE, "wall": WALL, "spring": SPRING, "mass": MASS}
DESCRIPTIONS = {
    "free": "no environment: Fe = 0",
    "wall": "a unilateral spring-damper at a position that pushes back and never pulls",
    "spring": "a linear spring-damper about a rest position",
    "mass": "a rigidly carried mass, optionally under gravity along -x",
}


def encode(models) -> np.ndarray:
    """The rows ``[kind, a, b, c]`` of a list of validated environment models (the scenario's
    ``environment``; at least one row, ``free`` for an empty list)."""
    rows = []
    for e in models:
        if e.model == "wall":
            rows.append([WALL, e.position, e.stiffness, e.damping])
        elif e.model == "spring":
            rows.append([SPRING, e.stiffness, e.damping, e.rest])
        elif e.model == "mass":
            rows.append([MASS, e.mass, e.gravity, 0.0])
        else:
            rows.append([FREE, 0.0, 0.0, 0.0])
    return np.array(rows or [[FREE, 0.0, 0.0, 0.0]], dtype=float)


def forces(rows: np.ndarray, x: float, v: float):
    """``(F N, M kg, M g N)``: the acceleration-free force, the carried mass and its weight.

    The full environment force is ``Fe = F - M dv/dt - M g``.
    """
    f = 0.0
    mass = 0.0
    weight = 0.0
    for i in range(rows.shape[0]):
        kind = int(rows[i, 0])
        if kind == WALL:
            if x > rows[i, 1]:
                f -= max(0.0, rows[i, 2] * (x - rows[i, 1]) + rows[i, 3] * v)
        elif kind == SPRING:
            f -= rows[i, 1] * (x - rows[i, 3]) + rows[i, 2] * v
        elif kind == MASS:
            mass += rows[i, 1]
            weight += rows[i, 1] * rows[i, 2]
    return f, mass, weight
