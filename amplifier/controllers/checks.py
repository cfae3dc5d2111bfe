"""What a controller must declare to be registered: the checks of docs/writing-controllers.md.

The registry (:mod:`amplifier.controllers.registry`) runs :func:`class_problems` on every
controller class it loads, bundled, plug-in or registered alike, and
:func:`instance_problems` on every controller it builds. Each problem is one sentence in
the plug-in author's terms; a class with problems is not used (``hpa list`` shows the
first, a scenario that names it is refused with it, exit 2).
"""

from __future__ import annotations

import json
import math
import types
import typing
from typing import Any, Literal, Union

import numpy as np
from pydantic import BaseModel, ValidationError

from amplifier.controllers.base import Controller

UNIT_HINT = ("give it with amplifier.schema.unit(UNIT, description, default=...): an SI unit "
             "such as 'N s/m', '1' for a ratio, '-' for a flag")


def _members(annotation: Any) -> list[Any]:
    """The types an annotation admits, ``Annotated``, ``Optional`` and unions unwrapped."""
    while typing.get_origin(annotation) is typing.Annotated:
        annotation = typing.get_args(annotation)[0]
    if typing.get_origin(annotation) in (Union, types.UnionType):
        return [m for a in typing.get_args(annotation) for m in _members(a)]
    return [annotation]


def _is_section(annotation: Any) -> bool:
    """A field whose values are models (a profile, an inner controller): its own fields
    carry the units."""
    kinds = [m for m in _members(annotation) if m is not type(None)]
    return bool(kinds) and all(isinstance(m, type) and issubclass(m, BaseModel) for m in kinds)


def _unit(field) -> str | None:
    extra = field.json_schema_extra
    u = extra.get("unit") if isinstance(extra, dict) else None
    return u if isinstance(u, str) and u.strip() else None


def config_problems(config: type[BaseModel], name: str) -> list[str]:
    """What is wrong with a controller's ``Config`` model (empty when nothing is).

    It must forbid unknown keys (derive it from :class:`amplifier.schema.Strict`), have a
    ``type`` field ``Literal[name]``, give every other field a unit
    (:func:`amplifier.schema.unit`; a field whose values are models, such as a profile or
    an inner controller, carries its units in its own fields), and its defaults must
    satisfy its own bounds.
    """
    problems = []
    if config.model_config.get("extra") != "forbid":
        problems.append("its Config accepts unknown keys: derive it from "
                        "amplifier.schema.Strict (a scenario's unknown keys are errors)")
    kind = config.model_fields.get("type")
    if kind is None or kind.annotation != Literal[name]:
        problems.append(f"its Config's field 'type' must be Literal[{name!r}]")
    for key, field in config.model_fields.items():
        if key != "type" and _unit(field) is None and not _is_section(field.annotation):
            problems.append(f"its Config field {key!r} declares no unit: {UNIT_HINT}")
    if not problems:
        problems += _default_problems(config, name)
    return problems


def _default_problems(config: type[BaseModel], name: str) -> list[str]:
    """The defaults that break the model's own bounds, or that do not survive the dump a
    run folder's ``scenario.yaml`` holds (a non-finite number is written ``null``); missing
    keys are not a problem here: a key without a default is given by the scenario."""
    from amplifier.scenario_errors import converted_one, dotted

    try:
        made = config.model_validate({"type": name})
        config.model_validate(json.loads(made.model_dump_json()))
    except ValidationError as exc:
        shown = "; ".join(f"{dotted(path)}: {msg}" for err in exc.errors(include_url=False)
                          if err.get("type") != "missing"
                          for path, msg in converted_one(err, config))
        if shown:
            return [f"its Config's defaults do not validate: {shown}"]
    except Exception as exc:  # a validator of the plug-in's own that breaks
        return [f"its Config's defaults do not validate: {type(exc).__name__}: {exc}"]
    return []


def class_problems(cls: Any, name: str) -> list[str]:
    """What is wrong with ``cls`` as the controller registered as ``name`` (empty when
    nothing is): a :class:`~amplifier.controllers.base.Controller` subclass whose ``name``
    is ``name``, with a one-line ``description``, a ``sample`` of its own and a valid
    ``Config`` (:func:`config_problems`)."""
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        return [f"{cls!r} is not a controller class (a subclass of "
                f"amplifier.controllers.base.Controller)"]
    problems = []
    if cls.name != name:
        problems.append(f"its class's name is {cls.name!r}, not {name!r} (the name it is "
                        f"registered under)")
    if not isinstance(cls.description, str) or not cls.description.strip():
        problems.append("it has no description (the one line hpa list shows)")
    if cls.sample is Controller.sample:
        problems.append("it does not implement sample(m) (the valve command at a "
                        "measurement)")
    config = getattr(cls, "Config", None)
    if not (isinstance(config, type) and issubclass(config, BaseModel)):
        problems.append("its Config is not a pydantic model (derive it from "
                        "amplifier.schema.Strict)")
    else:
        problems += config_problems(config, name)
    return problems


def instance_problems(ctl: Controller) -> list[str]:
    """What is wrong with a built controller (empty when nothing is): ``rho`` finite and
    ``>= 0`` and ``virtual_mass`` finite (docs/physics.md §6); a declared flat law with a
    ``sample`` function over one-dimensional float arrays
    (:mod:`amplifier.controllers.protocol`)."""
    from amplifier.controllers import protocol

    problems = []
    for attr, low in (("rho", 0.0), ("virtual_mass", -math.inf)):
        value = getattr(ctl, attr, None)
        if (isinstance(value, bool) or not isinstance(value, (int, float))
                or not math.isfinite(value) or value < low):
            need = "a finite number >= 0" if low == 0.0 else "a finite number"
            problems.append(f"its {attr} is {value!r}: must be {need} (docs/physics.md §6)")
    flat = protocol.find(ctl)
    if flat is not None:
        if not callable(getattr(flat.module, "sample", None)):
            problems.append(f"its flat law module {flat.module.__name__} has no function "
                            f"sample(k, st, m, cmd)")
        for label, a in (("law_numbers", flat.k), ("law_state", flat.st)):
            if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 1
                    and a.size >= 1):
                problems.append(f"its {label} must be a one-dimensional float64 array with "
                                f"at least one entry")
    return problems
