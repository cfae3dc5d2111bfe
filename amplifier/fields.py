"""The unit and the allowed range of a scenario field, found by its dotted path.

Used to label sweep maps (``actuator.heat_transfer.K [W/K]``) and to keep their axes
inside the values a field can take (no ``K = -1 W/K`` at the edge of a map).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pydantic import BaseModel


@dataclass(frozen=True)
class FieldFacts:
    """What the schema says about one field.

    Attributes
    ----------
    unit : str
        Its unit (``""`` when dimensionless or not recorded).
    lower, upper : float
        The bounds of its values (``-inf``/``inf`` when unbounded); whether a bound itself
        is allowed does not matter for drawing.
    """

    unit: str = ""
    lower: float = -math.inf
    upper: float = math.inf

    def label(self, path: str) -> str:
        """``path [unit]``, or the bare path for a dimensionless field."""
        return f"{path} [{self.unit}]" if self.unit else path


def field_facts(s: BaseModel, path: str) -> FieldFacts:
    """The unit and bounds of field ``path`` (dotted, list entries by index) of scenario ``s``.

    The path is followed through the validated scenario itself, so a field of a model
    chosen by a tag (``actuator.heat_transfer.K`` of the ``conductive`` model) is found.

    Parameters
    ----------
    s : amplifier.scenario.Scenario
        A validated scenario (any pydantic model).
    path : str
        ``a.b.c``, e.g. ``environment.1.stiffness``.

    Returns
    -------
    FieldFacts
        Empty facts (no unit, unbounded) where the path does not lead to a model's field.
    """
    owner, obj, last = None, s, None
    for part in path.split("."):
        if isinstance(obj, (list, tuple)):
            if not part.isdigit() or int(part) >= len(obj):
                return FieldFacts()
            owner, obj, last = None, obj[int(part)], None
        elif isinstance(obj, BaseModel) and part in type(obj).model_fields:
            owner, obj, last = obj, getattr(obj, part), part
        else:
            return FieldFacts()
    if owner is None:
        return FieldFacts()
    info = type(owner).model_fields[last]
    extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
    unit = str(extra.get("unit", ""))
    lower, upper = -math.inf, math.inf
    for item in info.metadata:
        for name in ("gt", "ge"):
            value = getattr(item, name, None)
            if isinstance(value, (int, float)):
                lower = max(lower, float(value))
        for name in ("lt", "le"):
            value = getattr(item, name, None)
            if isinstance(value, (int, float)):
                upper = min(upper, float(value))
    return FieldFacts("" if unit in ("1", "-") else unit, lower, upper)
