"""Named layouts of flat arrays: one table of rows from which indices, counts and names derive.

The plant's states, parameters and outputs (:mod:`amplifier.plant`) are flat float arrays,
so the compiled right-hand side reads them by integer index. Each array is described once,
as a :class:`Layout`: a table of :class:`Row` (name, unit, meaning, and for a parameter its
default). A row's index is its position in the table, so adding a row is the whole change:

>>> L = Layout("state")
>>> X = L.add("x", "m", "piston position")
>>> V = L.add("v", "m/s", "piston velocity")
>>> (X, V, L.count, L.names, L.units)
(0, 1, 2, ('x', 'v'), ('m', 'm/s'))

:meth:`Layout.add` returns the index as a plain ``int``, which the module keeps as a
module-level constant (numba folds those into compiled code as literals, so a named index
costs nothing in a hot loop). :meth:`Layout.make` builds an array from keyword arguments
(one per row, missing required rows and unknown names are errors that name them), and
:meth:`Layout.view` reads an array by row name (``view.x`` is ``array[..., X]``), for code
that is not a hot loop. :meth:`Layout.extended` gives a new table with more rows, the way a
second actuator chamber would be added (docs/physics.md §10; amplifier/plant.py).
"""

from __future__ import annotations

import inspect
import keyword
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["Row", "Layout", "Named"]


@dataclass(frozen=True)
class Row:
    """One entry of a layout.

    Attributes
    ----------
    name : str
        The row's name: a Python identifier, the keyword of :meth:`Layout.make` and the
        attribute of :meth:`Layout.view`.
    unit : str
        SI unit (``"1"`` for a dimensionless number or a model code).
    meaning : str
        One line on what the entry is.
    default : float or None
        For :meth:`Layout.make`: the value when the keyword is not given; ``None`` means
        the keyword is required.
    """

    name: str
    unit: str
    meaning: str
    default: float | None = None

    @property
    def required(self) -> bool:
        """Whether :meth:`Layout.make` needs this row's keyword."""
        return self.default is None


class Layout:
    """A table of :class:`Row`: the one declaration of a flat array's entries.

    Parameters
    ----------
    kind : str
        What the array holds (``"state"``, ``"parameter"``, ``"output"``), used in messages.
    rows : iterable of Row, optional
        The first rows; more are appended with :meth:`add` until :meth:`freeze`.
    """

    def __init__(self, kind: str, rows: Iterable[Row] = ()):
        self.kind = kind
        self._rows: list[Row] = []
        self._index: dict[str, int] = {}
        self._frozen = False
        for row in rows:
            self._append(row)

    # --- building -------------------------------------------------------------------
    def _append(self, row: Row) -> int:
        if self._frozen:
            raise RuntimeError(f"the {self.kind} layout is frozen: use extended() for more rows")
        if not row.name.isidentifier() or keyword.iskeyword(row.name):
            raise ValueError(f"{self.kind} row name {row.name!r} is not a Python identifier")
        if row.name in self._index or hasattr(Named, row.name):
            raise ValueError(f"{self.kind} row {row.name!r} declared twice or reserved")
        if not row.unit:
            raise ValueError(f"{self.kind} row {row.name!r} has no unit (use '1' for none)")
        if row.default is not None and not math.isfinite(row.default):
            raise ValueError(f"{self.kind} row {row.name!r} has a non-finite default")
        self._index[row.name] = len(self._rows)
        self._rows.append(row)
        return len(self._rows) - 1

    def add(self, name: str, unit: str, meaning: str, default: float | None = None) -> int:
        """Append a row; returns its index (the position in the table), a plain ``int``."""
        return self._append(Row(name, unit, meaning, default))

    def freeze(self) -> Layout:
        """No more rows from now on (the module that declares a layout freezes it); returns self."""
        self._frozen = True
        return self

    def extended(self, rows: Iterable[Row], after: str | None = None) -> Layout:
        """A new frozen layout: these rows appended, or inserted right after row ``after``.

        The rows behind an insertion move up by the number inserted; every index, the count
        and the name tuples of the new layout follow from its table as for this one.
        """
        rows = list(rows)
        mine = list(self._rows)
        at = len(mine) if after is None else self.index(after) + 1
        return Layout(self.kind, mine[:at] + rows + mine[at:]).freeze()

    # --- the derived facts ------------------------------------------------------------
    @property
    def rows(self) -> tuple[Row, ...]:
        """The table, in index order."""
        return tuple(self._rows)

    @property
    def count(self) -> int:
        """Number of rows: the array's length."""
        return len(self._rows)

    def __len__(self) -> int:
        return len(self._rows)

    @property
    def names(self) -> tuple[str, ...]:
        """Row names in index order."""
        return tuple(r.name for r in self._rows)

    @property
    def units(self) -> tuple[str, ...]:
        """Row units in index order."""
        return tuple(r.unit for r in self._rows)

    def index(self, name: str) -> int:
        """Index of row ``name``; ``KeyError`` naming the known rows if there is none."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"no {self.kind} named {name!r}; known: {', '.join(self.names)}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def indices(self, prefix: str = "") -> dict[str, int]:
        """``{prefix + NAME.upper(): index}`` for every row (for tables and tests)."""
        return {prefix + r.name.upper(): i for i, r in enumerate(self._rows)}

    # --- arrays -----------------------------------------------------------------------
    def make(self, values: Mapping[str, float] | None = None, /, **named: float) -> np.ndarray:
        """A float64 array of this layout from keyword arguments, one per row (SI units).

        Rows not given take their default. Raises ``TypeError`` naming every missing
        required row and every unknown name (nothing is guessed or dropped), and
        ``ValueError`` naming a value that is not a real number.
        """
        given = dict(values or {}, **named)
        unknown = [k for k in given if k not in self._index]
        missing = [r.name for r in self._rows if r.required and r.name not in given]
        problems = []
        if missing:
            problems.append(f"missing required {self.kind}(s): {', '.join(missing)}")
        if unknown:
            problems.append(f"unknown {self.kind}(s): {', '.join(unknown)} "
                            f"(known: {', '.join(self.names)})")
        if problems:
            raise TypeError("; ".join(problems))
        out = np.empty(len(self._rows))
        for i, row in enumerate(self._rows):
            value = given.get(row.name, row.default)
            try:
                out[i] = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"{self.kind} {row.name} ({row.unit}): expected a number, "
                                 f"got {value!r}") from None
        return out

    def signature(self) -> inspect.Signature:
        """The keyword-only signature of :meth:`make` (for ``help()`` and editors)."""
        empty = inspect.Parameter.empty
        return inspect.Signature([
            inspect.Parameter(r.name, inspect.Parameter.KEYWORD_ONLY,
                              default=empty if r.required else r.default, annotation=float)
            for r in self._rows], return_annotation=np.ndarray)

    def view(self, array: np.ndarray) -> Named:
        """Read (and write) ``array`` by row name along its last axis (:class:`Named`)."""
        return Named(self, array)

    def describe(self) -> list[dict]:
        """The table as plain dicts (``index, name, unit, meaning, default``), e.g. for docs."""
        return [dict(index=i, name=r.name, unit=r.unit, meaning=r.meaning, default=r.default)
                for i, r in enumerate(self._rows)]

    def __repr__(self) -> str:
        return f"Layout({self.kind!r}, {len(self._rows)} rows: {', '.join(self.names)})"


class Named:
    """An array read by row name: ``named.x`` is ``array[..., layout.index("x")]``.

    Works on one vector (a scalar per name) and on a block of rows (a column per name);
    assigning ``named.x = value`` writes into the array. Not for hot loops: there the
    module's index constants are literals to numba and plain ints to the interpreter.
    """

    __slots__ = ("_layout", "_array")

    def __init__(self, layout: Layout, array: np.ndarray):
        array = np.asarray(array)
        if array.shape[-1:] != (layout.count,):
            raise ValueError(f"{layout.kind} array of shape {array.shape}: the last axis "
                             f"must have {layout.count} entries")
        object.__setattr__(self, "_layout", layout)
        object.__setattr__(self, "_array", array)

    def __getattr__(self, name: str):
        if name.startswith("__"):
            raise AttributeError(name)
        try:
            i = self._layout.index(name)
        except KeyError as exc:
            raise AttributeError(exc.args[0]) from None
        return self._get(i)

    def __getitem__(self, name: str):
        return self._get(self._layout.index(name))

    def _get(self, i: int):
        # a vector gives a numpy scalar (``a[..., i]`` would be a 0-d array), a block a column
        return self._array[i] if self._array.ndim == 1 else self._array[..., i]

    def __setattr__(self, name: str, value) -> None:
        try:
            i = self._layout.index(name)
        except KeyError as exc:
            raise AttributeError(exc.args[0]) from None
        self._array[..., i] = value

    def __dir__(self):
        return list(self._layout.names)

    def as_dict(self) -> dict:
        """``{name: value or column}`` for every row."""
        return {n: self._get(i) for i, n in enumerate(self._layout.names)}
