"""The Python API's argument checks: a wrong type is a ``TypeError``, a wrong value a
``ValueError``, each naming the argument in the API's words (docs/reference.md, "The
Python API").

``amplifier.simulate({...})`` says ``scenario: expected a Scenario ...`` instead of an
``AttributeError`` from deep inside; ``compare(..., jobs="2")`` says ``jobs: expected an
integer ...``. Numbers are what :class:`numbers.Real` says they are, so numpy scalars
(``np.int64(3)``, a value from ``np.linspace``) are numbers everywhere; ``bool`` is not a
number here (``jobs=True`` is a mistake).

:func:`override_lines` turns the ``overrides`` of :func:`amplifier.load` into the
``PATH=VALUE`` lines ``--set`` takes, each value written as the YAML 1.2 scalar it is:
``nan`` as ``.nan``, so that validation reports ``got nan``, not a string ``'NaN'``.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Callable


def kind(value: Any) -> str:
    """What ``value`` is, for a message: ``a dict``, ``None``, ``an int (42)``."""
    if value is None:
        return "None"
    name = type(value).__name__
    article = "an" if name[:1].lower() in "aeiou" else "a"
    if isinstance(value, (bool, numbers.Number)) or (isinstance(value, (str, bytes))
                                                     and len(value) <= 40):
        return f"{article} {name} ({value!r})"
    return f"{article} {name}"


def is_number(value: Any) -> bool:
    """A real number, numpy's included, not a bool."""
    import numpy as np

    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def is_integer(value: Any) -> bool:
    """An integer, numpy's included, not a bool."""
    import numpy as np

    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def is_path(value: Any) -> bool:
    """A path given as ``str`` or ``os.PathLike`` (``pathlib.Path``); not bytes."""
    return isinstance(value, str) or (isinstance(value, os.PathLike)
                                      and isinstance(os.fspath(value), str))


def scenario_source(value: Any, name: str = "scenario") -> None:
    """Check an argument that takes a scenario: a :class:`~amplifier.scenario.Scenario`,
    a scenario file's path or a bundled scenario's name.

    Raises
    ------
    TypeError
        Naming ``name`` and what it got.
    """
    from amplifier.scenario import Scenario

    if isinstance(value, Scenario) or is_path(value):
        return
    hint = ""
    if isinstance(value, Mapping):
        hint = ("; a scenario mapping is validated with "
                "amplifier.scenario.from_dict(mapping) first")
    raise TypeError(f"{name}: expected a Scenario (from amplifier.load), a scenario file path "
                    f"or the name of a bundled scenario, got {kind(value)}{hint}")


def trajectory(value: Any, name: str = "trajectory") -> None:
    """Check an argument that takes a :class:`~amplifier.trajectory.Trajectory`."""
    from amplifier.trajectory import Trajectory

    if isinstance(value, Trajectory):
        return
    hint = ""
    from amplifier.scenario import Scenario

    if isinstance(value, Scenario) or is_path(value):
        hint = "; simulate it first: amplifier.judge(amplifier.simulate(scenario))"
    raise TypeError(f"{name}: expected a Trajectory (from amplifier.simulate), got "
                    f"{kind(value)}{hint}")


def controller(value: Any, name: str = "controller", *, built: bool = True) -> None:
    """Check an argument that takes a controller: None, a registered name, a mapping with
    a ``type``, a controller config or (``built``) a built Controller."""
    from pydantic import BaseModel

    if value is None or isinstance(value, (str, Mapping, BaseModel)):
        return
    if built:
        from amplifier.controllers.base import Controller

        if isinstance(value, Controller):
            return
    what = ("a registered name (hpa list), a mapping with a 'type', a controller config"
            + (" or a Controller object" if built else ""))
    raise TypeError(f"{name}: expected {what}, got {kind(value)}")


def controllers(value: Any, name: str = "controllers") -> list:
    """The entries of a ``controllers`` argument (None: the scenario's), each checked by
    :func:`controller` (no built Controller objects)."""
    if value is None:
        return None
    if isinstance(value, (str, Mapping)):
        value = [value]
    if not isinstance(value, Sequence) or isinstance(value, (bytes, bytearray)):
        raise TypeError(f"{name}: expected a list of controllers (names, mappings or "
                        f"configs), got {kind(value)}")
    for i, item in enumerate(value):
        if item is None:
            raise TypeError(f"{name}[{i}]: expected a controller (a name, a mapping or a "
                            f"config), got None")
        controller(item, f"{name}[{i}]", built=False)
    return list(value)


def flag(value: Any, name: str) -> bool:
    """A ``True``/``False`` argument (numpy's bool too)."""
    import numpy as np

    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise TypeError(f"{name}: expected True or False, got {kind(value)}")


def jobs(value: Any, name: str = "jobs") -> int:
    """A process count: an integer >= 0 (0: one per core)."""
    if not is_integer(value):
        raise TypeError(f"{name}: expected an integer >= 0 (0: one per core), got {kind(value)}")
    if value < 0:
        raise ValueError(f"{name}: must be >= 0 (0: one per core), got {int(value)}")
    return int(value)


def folder(value: Any, name: str = "out") -> Path | None:
    """An output folder argument: None, or a path (``str`` or ``os.PathLike``)."""
    if value is None:
        return None
    if not is_path(value):
        raise TypeError(f"{name}: expected a folder path (str or pathlib.Path) or None, got "
                        f"{kind(value)}")
    return Path(value)


def callback(value: Any, name: str = "progress") -> Callable | None:
    """None or a callable."""
    if value is None or callable(value):
        return value
    raise TypeError(f"{name}: expected a function (called with the simulated time, s) or "
                    f"None, got {kind(value)}")


def text(value: Any, name: str) -> str:
    if isinstance(value, str):
        return value
    raise TypeError(f"{name}: expected a string, got {kind(value)}")


def tolerance(value: Any, name: str = "tolerance") -> float | None:
    """None, or a number >= 0 J."""
    if value is None:
        return None
    if not is_number(value):
        raise TypeError(f"{name}: expected a number >= 0 J or None, got {kind(value)}")
    v = float(value)
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"{name}: must be a finite number >= 0 J, got {v!r}")
    return v


# ---------------------------------------------------------------- overrides


def yaml_value(value: Any, where: str) -> str:
    """``value`` as the YAML 1.2 text ``--set`` parses back to it.

    Numbers (numpy's too) as Python writes them, non-finite ones as ``.nan``, ``.inf``,
    ``-.inf``; ``True``/``False``, ``None`` as ``true``/``false``/``null``; strings quoted;
    lists, tuples, numpy arrays and mappings as flow collections of the same.

    Raises
    ------
    TypeError
        A value with no YAML form (an object, bytes, a set), naming ``where``.
    """
    import json

    import numpy as np

    if value is None:
        return "null"
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if is_integer(value):
        return str(int(value))
    if is_number(value):
        v = float(value)
        if math.isnan(v):
            return ".nan"
        if math.isinf(v):
            return ".inf" if v > 0 else "-.inf"
        return repr(v)
    if isinstance(value, str):
        return json.dumps(value)  # JSON strings are YAML 1.2 strings
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, Mapping):
        items = []
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"{where}: mapping keys must be strings, got {kind(k)}")
            items.append(f"{json.dumps(k)}: {yaml_value(v, f'{where}.{k}')}")
        return "{" + ", ".join(items) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(yaml_value(v, f"{where}[{i}]") for i, v in enumerate(value)) + "]"
    raise TypeError(f"{where}: expected a number, a string, true/false, None, a list or a "
                    f"mapping, got {kind(value)}")


def override_lines(overrides: Any, name: str = "overrides") -> list[str]:
    """``PATH=VALUE`` lines from the ``overrides`` argument of :func:`amplifier.load`: a
    mapping ``{dotted path: value}`` (values as :func:`yaml_value` writes them) or a list
    of ``"PATH=VALUE"`` strings (the value YAML text, as for ``--set``); None for none.

    Raises
    ------
    TypeError
        Anything else (a number, bytes, a set, a key or line that is not a string),
        naming the argument.
    """
    if overrides is None:
        return []
    if isinstance(overrides, str):
        return [overrides]
    if isinstance(overrides, Mapping):
        lines = []
        for path, value in overrides.items():
            if not isinstance(path, str):
                raise TypeError(f"{name}: keys must be dotted field paths (str, e.g. "
                                f"'actuator.bore'), got {kind(path)}")
            lines.append(f"{path}={yaml_value(value, f'{name}[{path!r}]')}")
        return lines
    if isinstance(overrides, Sequence) and not isinstance(overrides, (bytes, bytearray)):
        for i, line in enumerate(overrides):
            if not isinstance(line, str):
                raise TypeError(f"{name}[{i}]: expected a 'PATH=VALUE' string, got "
                                f"{kind(line)}")
        return list(overrides)
    raise TypeError(f"{name}: expected a mapping {{'dotted.path': value}}, a list of "
                    f"'PATH=VALUE' strings or None, got {kind(overrides)}")
