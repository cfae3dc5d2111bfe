"""JSON-safe copies of results: what ``report.json``, ``comparison.json`` and the other
JSON files hold (``json.dumps(..., allow_nan=False)`` takes them as they are)."""

from __future__ import annotations

import math
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np


def to_jsonable(obj: Any) -> Any:
    """A copy of ``obj`` made of JSON types only.

    numpy scalars and arrays become Python numbers and lists, NaN and infinities become
    ``None``, tuples and sets become lists, paths become strings, dataclasses become dicts,
    mapping keys become strings; anything else is written as ``str(obj)``.

    Parameters
    ----------
    obj : Any
        Nested dicts, lists, numbers, arrays, ...

    Returns
    -------
    Any
        Something :func:`json.dumps` accepts with ``allow_nan=False``.
    """
    if obj is None or isinstance(obj, (str, bool)):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        value = float(obj)
        return value if math.isfinite(value) else None
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable(asdict(obj))
    return str(obj)
