"""Generate the scenario-schema, controller-key and column tables of ``docs/reference.md``.

The tables are built from the code itself (the pydantic models of
:class:`amplifier.scenario.Scenario` and of every registered controller's ``Config``, and
:data:`amplifier.trajectory.COLUMNS`), so the reference cannot drift from the code:
``tests/test_docs.py`` fails when the committed tables differ from what this script makes.

Usage (from the top of a clone)::

    python docs/gen_schema.py            # print the tables
    python docs/gen_schema.py --write    # rewrite them in docs/reference.md
    python docs/gen_schema.py --check    # exit 1 if docs/reference.md is out of date

The tables sit in ``docs/reference.md`` between the marker comments ``<!-- BEGIN NAME -->``
and ``<!-- END NAME -->`` (NAME ``SCHEMA``, ``CONTROLLERS`` or ``COLUMNS``); nothing else is touched.

Field paths are the dotted paths of ``--set``; a list entry is written ``[i]``
(``environment[i].stiffness`` is ``--set environment.1.stiffness=...`` for entry 1). Fields
of one variant of a section (chosen by its ``model`` or ``type`` key) name the variant.
"""

from __future__ import annotations

import argparse
import re
import sys
import types
import typing
from pathlib import Path
from typing import Any, Iterator, Literal, Union

from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

REFERENCE = Path(__file__).resolve().parent / "reference.md"
"""The file whose marked blocks this script rewrites."""

PROFILE_NOTE = "a profile (see [Profiles](#profiles))"
CONTROLLER_NOTE = "a controller mapping (see [Controllers](#controllers))"

_CONSTRAINTS = (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="),
                ("min_length", "length >="), ("max_length", "length <="))


# ------------------------------------------------------------------ reading the models


def _strip_annotated(tp: Any) -> Any:
    while typing.get_origin(tp) is typing.Annotated:
        tp = typing.get_args(tp)[0]
    return tp


def _union_members(tp: Any) -> list[Any]:
    tp = _strip_annotated(tp)
    if typing.get_origin(tp) in (Union, types.UnionType):
        return [_strip_annotated(a) for a in typing.get_args(tp)]
    return [tp]


def _is_model(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _model_variants(tp: Any) -> list[type[BaseModel]]:
    """The pydantic models of a (possibly optional, possibly union) annotation."""
    return [m for m in _union_members(tp) if _is_model(m)]


def _is_profile(tp: Any) -> bool:
    from amplifier.schema import Constant

    return Constant in _model_variants(tp)


def _tag(model: type[BaseModel], key: str) -> str | None:
    """The literal value of the discriminator ``key`` of ``model``."""
    info = model.model_fields.get(key)
    if info is None:
        return None
    args = typing.get_args(_strip_annotated(info.annotation))
    return str(args[0]) if args else None


def _type_name(tp: Any) -> str:
    """A short, readable type: ``float``, ``float or null``, ``exergy | adiabatic``."""
    tp = _strip_annotated(tp)
    origin = typing.get_origin(tp)
    if origin is Literal:
        return " \\| ".join(f"`{a}`" for a in typing.get_args(tp))
    if origin in (Union, types.UnionType):
        members = typing.get_args(tp)
        names = [_type_name(m) for m in members if m is not type(None)]
        text = " or ".join(names)
        return f"{text} or null" if type(None) in members else text
    if origin in (tuple, list):
        return "list"
    if tp is BaseModel:
        return "mapping"
    if _is_model(tp):
        return "mapping"
    return getattr(tp, "__name__", str(tp))


def _default(info: FieldInfo) -> str:
    if info.is_required():
        return "required"
    value = info.default
    if value is PydanticUndefined and info.default_factory is not None:
        value = info.default_factory()
    if value is None:
        return "`null`"
    if isinstance(value, BaseModel):
        return "(section defaults)"
    if isinstance(value, tuple) and all(isinstance(v, BaseModel) for v in value):
        items = ", ".join("{" + ", ".join(f"{k}: {x}" for k, x in v.model_dump().items()) + "}"
                          for v in value)
        return f"`{items}`" if len(value) == 1 else f"`[{items}]`"
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if value == "":
        return '`""`'
    if isinstance(value, float):
        return f"`{value:g}`" if abs(value) < 1e5 or value == 0 else f"`{value:.6g}`"
    return f"`{value}`"


def _constraint(info: FieldInfo) -> str:
    parts = []
    for meta in info.metadata:
        for attr, sym in _CONSTRAINTS:
            value = getattr(meta, attr, None)
            if value is not None:
                parts.append(f"{sym} {value:g}" if isinstance(value, float) else f"{sym} {value}")
        pattern = getattr(meta, "pattern", None)
        if pattern:
            parts.append(f"matches `{pattern}`")
    return ", ".join(parts)


def _unit(info: FieldInfo) -> str:
    extra = info.json_schema_extra
    if isinstance(extra, dict) and extra.get("unit") not in (None, "-"):
        return str(extra["unit"])
    return ""


def _cell(text: str) -> str:
    """A table cell: pipes escaped, one line, citations of the physics pointed at this folder."""
    if not text:
        return ""
    text = re.sub(r"(?:docs/)?(?:PHYSICS|physics)\.md", "physics.md", text)
    return text.replace("|", "\\|").replace("\n", " ")


def rows(model: type[BaseModel], prefix: str = "", variant: str = ""
         ) -> Iterator[tuple[str, str, str, str, str, str]]:
    """``(path, type, default, unit, constraint, description)`` for every field of ``model``.

    Sections are expanded; a section with variants (discriminated union) gets a row for its
    discriminator, then the rows of each variant, marked ``(model: NAME)``. Profiles and
    controller mappings are leaves (documented in their own tables).
    """
    for name, info in model.model_fields.items():
        path = f"{prefix}{name}"
        ann = info.annotation
        desc = info.description or ""
        if variant:
            desc = f"({variant}) {desc}".strip()
        base = _strip_annotated(ann)
        origin = typing.get_origin(base)
        if origin in (tuple, list):  # a list of sections (environment)
            item = typing.get_args(base)[0]
            variants = _model_variants(item)
            yield (path, "mapping or list of mappings", _default(info), "", _constraint(info), desc)
            yield from _variant_rows(variants, f"{path}[i].")
            continue
        if _is_profile(ann):
            yield (path, "profile", _default(info), "", _constraint(info),
                   f"{desc}; {PROFILE_NOTE}" if desc else PROFILE_NOTE)
            continue
        if base is BaseModel or (typing.get_origin(base) in (Union, types.UnionType)
                                 and BaseModel in typing.get_args(base)):
            yield (path, "mapping" if base is BaseModel else "list of mappings or null",
                   _default(info), "", _constraint(info), f"{desc}; {CONTROLLER_NOTE}")
            continue
        variants = _model_variants(ann)
        if len(variants) > 1:
            yield (path, "mapping", _default(info), "", _constraint(info), desc)
            yield from _variant_rows(variants, f"{path}.")
            continue
        if len(variants) == 1:
            yield (path, "mapping", _default(info), "", _constraint(info), desc)
            yield from rows(variants[0], f"{path}.", variant)
            continue
        yield (path, _type_name(ann), _default(info), _unit(info), _constraint(info), desc)


def _variant_rows(variants: list[type[BaseModel]], prefix: str
                  ) -> Iterator[tuple[str, str, str, str, str, str]]:
    key = next((k for k in ("model", "type") if all(k in v.model_fields for v in variants)), None)
    if key is None:
        for v in variants:
            yield from rows(v, prefix)
        return
    tags = [_tag(v, key) for v in variants]
    default = variants[0].model_fields[key]
    yield (f"{prefix}{key}", " \\| ".join(f"`{t}`" for t in tags), _default(default), "", "",
           "which model; the keys below belong to the model named in brackets")
    for v, tag in zip(variants, tags):
        for row in rows(v, prefix, f"{key}: {tag}"):
            if row[0] == f"{prefix}{key}":
                continue
            yield row


def table(row_iter) -> list[str]:
    lines = ["| path | type | default | unit | constraint | meaning |",
             "|---|---|---|---|---|---|"]
    for path, typ, default, unit, cons, desc in row_iter:
        lines.append(f"| `{path}` | {typ} | {default} | {_cell(unit)} | {_cell(cons)} | "
                     f"{_cell(desc)} |")
    return lines


def schema_block() -> str:
    """The scenario schema table (markdown)."""
    from amplifier.scenario import Scenario

    return "\n".join(table(rows(Scenario))) + "\n"


def controllers_block() -> str:
    """One key table per registered controller (markdown)."""
    from amplifier.controllers import registry

    out: list[str] = []
    for name in registry.bundled():
        cls = registry.get(name)
        out += [f"#### `{name}`", "", _cell(cls.description.strip()), ""]
        out += table(rows(cls.Config))
        out.append("")
    return "\n".join(out)


def columns_block() -> str:
    """The ``timeseries.csv`` columns with units and meanings (markdown)."""
    from amplifier.trajectory import COLUMNS

    lines = ["| column | unit | meaning |", "|---|---|---|"]
    for name, (unit, meaning) in COLUMNS.items():
        lines.append(f"| `{name}` | {_cell(unit)} | {_cell(meaning)} |")
    return "\n".join(lines) + "\n"


BLOCKS = {"SCHEMA": schema_block, "CONTROLLERS": controllers_block, "COLUMNS": columns_block}


# ------------------------------------------------------------------ writing the reference


def _pattern(name: str) -> re.Pattern:
    return re.compile(rf"(<!-- BEGIN {name}[^>]*-->\n)(.*?)(<!-- END {name} -->)", re.S)


def render(text: str) -> str:
    """``text`` (the reference) with every marked block regenerated."""
    for name, make in BLOCKS.items():
        pat = _pattern(name)
        if not pat.search(text):
            raise ValueError(f"{REFERENCE.name}: no '<!-- BEGIN {name} -->' block")
        body = make()
        text = pat.sub(lambda m: m.group(1) + body + m.group(3), text)
    return text


def is_current(path: Path = REFERENCE) -> bool:
    """True when the generated blocks of ``path`` are what the code gives now."""
    text = path.read_text(encoding="utf-8")
    return render(text) == text


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = p.add_mutually_exclusive_group()
    g.add_argument("--write", action="store_true", help="rewrite the blocks in docs/reference.md")
    g.add_argument("--check", action="store_true", help="exit 1 if docs/reference.md is out of date")
    args = p.parse_args(argv)
    if args.write:
        REFERENCE.write_text(render(REFERENCE.read_text(encoding="utf-8")), encoding="utf-8")
        return 0
    if args.check:
        if is_current():
            return 0
        print(f"{REFERENCE}: the generated tables are out of date; run python docs/gen_schema.py "
              f"--write", file=sys.stderr)
        return 1
    sys.stdout.write(schema_block() + "\n" + controllers_block())
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
