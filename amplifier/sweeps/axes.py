"""Sweep axes (``--vary``) and their variants: the grid or a seeded random sample.

A variant is a tuple of floats, one per axis; sample ``i`` of ``--samples`` comes from
``numpy.random.default_rng([seed, i])``, so any point can be regenerated alone.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Iterator, Sequence



@dataclass(frozen=True)
class Axis:
    """One varied field: its dotted path and its values (SI units of the field).

    ``scale`` is ``lin``, ``log`` or ``list``; ``n`` the number of grid values (0: a range
    for ``--samples`` only); ``values`` the list of a ``list`` axis. ``integer``: the field
    is an integer (``sensors.seed``): its values are ints (:func:`integer_axis`).
    """

    path: str
    lo: float
    hi: float
    scale: str = "lin"
    n: int = 0
    values: tuple[float, ...] = ()
    integer: bool = False

    def grid(self) -> list[float]:
        """The grid values, in order."""
        if self.scale == "list":
            return list(self.values)
        if self.integer:
            return [int(round(v)) for v in self._float_grid()]
        return self._float_grid()

    def _float_grid(self) -> list[float]:
        import numpy as np

        if self.n <= 0:
            raise ValueError(f"--vary {self.path}: a grid needs a count, e.g. "
                             f"{self.path}={_fmt(self.lo)}:{_fmt(self.hi)}:{self.scale}:10")
        if self.n == 1:
            return [self.lo]
        if self.scale == "log":
            return [float(v) for v in np.geomspace(self.lo, self.hi, self.n)]
        return [float(v) for v in np.linspace(self.lo, self.hi, self.n)]

    def at(self, u: float) -> float:
        """The value at ``u`` in [0, 1): uniform, log-uniform, or a list entry (the nearest
        integer on an integer axis)."""
        if self.integer and self.scale != "list":
            return int(round(self._at(u)))
        return self._at(u)

    def _at(self, u: float) -> float:
        if self.scale == "list":
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        if self.scale == "log":
            a, b = math.log(self.lo), math.log(self.hi)
            return min(max(math.exp(a + u * (b - a)), min(self.lo, self.hi)), max(self.lo, self.hi))
        return self.lo + u * (self.hi - self.lo)

    def unit_of(self, value: float) -> float:
        """Inverse of :meth:`at` for ``lin`` and ``log`` axes."""
        if self.hi == self.lo:
            return 0.0
        if self.scale == "log":
            return (math.log(value) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (value - self.lo) / (self.hi - self.lo)


def _fmt(v: float) -> str:
    return str(v) if isinstance(v, int) and not isinstance(v, bool) else repr(float(v))


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"{what}: expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{what}: expected a finite number, got {text!r}")
    return v


def parse_vary(text: str) -> Axis:
    """An :class:`Axis` from ``PATH=LO:HI[:lin|log[:N]]`` or ``PATH=V1,V2,...``.

    Raises ``ValueError`` with a one-line explanation.
    """
    if "=" not in text:
        raise ValueError(f"--vary {text!r}: expected PATH=LO:HI:lin|log:N or PATH=V1,V2,...")
    path, _, spec = text.partition("=")
    path, spec = path.strip(), spec.strip()
    if not path or any(not p for p in path.split(".")):
        raise ValueError(f"--vary {text}: the path {path!r} has an empty part")
    what = f"--vary {text}"
    if ":" not in spec:
        values = tuple(_number(v.strip(), what) for v in spec.split(",") if v.strip())
        if not values:
            raise ValueError(f"{what}: no values")
        return Axis(path, min(values), max(values), "list", len(values), values)
    parts = [p.strip() for p in spec.split(":")]
    if len(parts) > 4:
        raise ValueError(f"{what}: expected LO:HI:lin|log:N")
    lo, hi = _number(parts[0], what), _number(parts[1], what)
    scale = parts[2].lower() if len(parts) > 2 and parts[2] else "lin"
    if scale not in ("lin", "log"):
        raise ValueError(f"{what}: the scale must be lin or log, got {parts[2]!r}")
    n = 0
    if len(parts) == 4:
        try:
            n = int(parts[3])
        except ValueError:
            raise ValueError(f"{what}: the count must be an integer, got {parts[3]!r}") from None
        if n < 1:
            raise ValueError(f"{what}: the count must be >= 1, got {n}")
        from amplifier.limits import MAX_VARIANTS

        if n > MAX_VARIANTS:
            raise ValueError(f"{what}: the count {n} is more than the limit of {MAX_VARIANTS} "
                             f"variants of a sweep")
    if scale == "log" and (lo <= 0.0 or hi <= 0.0):
        raise ValueError(f"{what}: a log axis needs LO, HI > 0")
    return Axis(path, lo, hi, scale, n)


def integer_axis(a: Axis, what: str) -> Axis:
    """``a`` for an integer field: its grid (or list) must give integers.

    Raises ``ValueError`` naming ``what`` (the ``--vary``) when a value is not whole.
    """
    import dataclasses

    def whole(v: float) -> bool:
        return float(v).is_integer()

    if a.scale == "list":
        bad = [v for v in a.values if not whole(v)]
        if bad:
            raise ValueError(f"{what}: {a.path} is an integer field, got {_fmt(bad[0])}")
        return dataclasses.replace(a, integer=True, values=tuple(int(v) for v in a.values),
                                   lo=int(a.lo), hi=int(a.hi))
    if not (whole(a.lo) and whole(a.hi)):
        raise ValueError(f"{what}: {a.path} is an integer field: LO and HI must be integers")
    if a.n > 0:
        bad = [v for v in a._float_grid() if abs(v - round(v)) > 1e-9 * max(1.0, abs(v))]
        if bad:
            raise ValueError(f"{what}: {a.path} is an integer field, but this grid gives "
                             f"{bad[0]:.6g}; choose LO, HI and N so that every value is "
                             f"whole, or list the values (V1,V2,...)")
        if len(set(int(round(v)) for v in a._float_grid())) != a.n:
            raise ValueError(f"{what}: {a.path} is an integer field, but this grid repeats "
                             f"values")
    return dataclasses.replace(a, integer=True, lo=int(a.lo), hi=int(a.hi))


def grid_variants(axes: Sequence[Axis]) -> Iterator[tuple[float, ...]]:
    """The Cartesian product of the axes' grids, lazily (last axis fastest)."""
    return itertools.product(*[a.grid() for a in axes])


def sample_variant(axes: Sequence[Axis], seed: int, i: int) -> tuple[float, ...]:
    """Random point ``i`` of the box, from ``numpy.random.default_rng([seed, i])``."""
    import numpy as np

    u = np.random.default_rng([seed, i]).random(len(axes))
    return tuple(float(a.at(float(x))) for a, x in zip(axes, u))


def count_variants(axes: Sequence[Axis], samples: int | None) -> int:
    """How many variants the sweep has (per controller)."""
    if samples is not None:
        return samples
    return math.prod(len(a.values) if a.scale == "list" else len(a.grid()) if a.n <= 0
                     else a.n for a in axes)


def variants(axes: Sequence[Axis], samples: int | None, seed: int) -> Iterator[tuple[float, ...]]:
    """The variants, lazily: the grid, or ``samples`` random points."""
    if samples is None:
        return grid_variants(axes)
    return (sample_variant(axes, seed, i) for i in range(samples))
