"""A sweep's variants built from the validated base scenario, validating only what changed.

Every variant of a sweep is the base scenario with numbers set at the varied paths
(``--vary``). :func:`amplifier.scenario.from_dict` re-validates the whole scenario for each
(a millisecond: a sixth of a paper-task variant). :class:`NumericVariants` validates the
base once and, per variant, re-validates only the top-level sections that hold a varied
path (pydantic's assignment validation of that field: its type, bounds and validators, as
in a full validation) and then the scenario's cross-field checks (the model validator that
runs on assignment). The result equals :func:`amplifier.scenario.from_dict` of the
overridden data (the tests hold the two equal); a variant this finds invalid is rebuilt the
slow way by the caller, so its error row is today's, word for word.
"""

from __future__ import annotations

from typing import Any, Sequence

from pydantic import ValidationError


class NumericVariants:
    """Scenarios of a sweep's variants from one validated base (the scenario's own controller).

    Parameters
    ----------
    data : dict
        The base scenario as plain data (:func:`amplifier.scenario.to_dict`).
    paths : sequence of str
        The varied paths (``--vary``), checked by :func:`amplifier.sweeps.engine.prepare`.
    source, base_dir
        As :func:`amplifier.scenario.from_dict` takes them.
    """

    def __init__(self, data: dict, paths: Sequence[str], source: str, base_dir):
        from amplifier import scenario

        self.data = data
        self.base = scenario.from_dict(data, source=source, base_dir=base_dir)
        self.paths = [p.split(".") for p in paths]
        self.sections = sorted({parts[0] for parts in self.paths})
        fields = type(self.base).model_fields
        self.usable = all(name in fields for name in self.sections)

    def build(self, values: Sequence[Any]):
        """The variant's scenario, or None when it is not valid (or not one this builds)."""
        if not self.usable:
            return None
        raw: dict = {}
        for parts, value in zip(self.paths, values):
            head = parts[0]
            if head not in raw:
                raw[head] = _copy(self.data[head])
            rest = parts[1:]
            if head == "environment" and isinstance(raw[head], dict) and rest and rest[0] == "0":
                raw[head] = [raw[head]]  # one mapping indexed as a list (as --set does)
            if not _set(raw, [head] + rest, value):
                return None
        from amplifier import scenario

        s = self.base.model_copy()
        validator = type(s).__pydantic_validator__
        try:
            for name in self.sections:
                validator.validate_assignment(s, name, raw[name])
        except (ValidationError, ValueError):
            return None
        return scenario.mark_validated(s)


def _copy(node: Any) -> Any:
    """A copy of plain data, deep through mappings and lists."""
    if isinstance(node, dict):
        return {k: _copy(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_copy(v) for v in node]
    return node


def _set(data: dict, parts: Sequence[str], value: Any) -> bool:
    """Set ``value`` at ``parts`` of plain data; False where the path does not exist."""
    node: Any = data
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                return False
            key: Any = int(part)
        elif isinstance(node, dict):
            if part not in node:
                return False
            key = part
        else:
            return False
        if last:
            node[key] = value
            return True
        node = node[key]
    return False
