"""Pydantic validation errors in the scenario's own words (docs/reference.md, error rules).

Turns each pydantic error into ``(path, message)``: ``must be > 0 m, got -0.04``,
``unknown key; did you mean 'bore'?``, ``expected a number, got 'abc'``, with the unit
taken from the field's ``json_schema_extra`` and never a pydantic URL.
"""

from __future__ import annotations

import difflib
import types
from collections.abc import Mapping, Sequence
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import BaseModel, ValidationError


def dotted(path: Sequence) -> str:
    """A location as a dotted field path: ``("environment", 1, "stiffness")`` -> ``environment.1.stiffness``."""
    return ".".join(str(p) for p in path)


def fmt(x: Any) -> str:
    """A bound or a reference value, short: ``0``, ``0.01``, ``101325``."""
    if isinstance(x, float) and x.is_integer() and abs(x) < 1e16:
        return str(int(x))
    return repr(x) if isinstance(x, (int, float)) else str(x)


def show(v: Any) -> str:
    """What the user gave, in YAML-ish words."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        r = repr(v)
        return r if len(r) <= 60 else r[:57] + "...'"
    if isinstance(v, Mapping):
        return "a mapping"
    if isinstance(v, (list, tuple)):
        return "a list"
    if isinstance(v, BaseModel):
        return type(v).__name__
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."


def _unwrap(tp: Any) -> tuple[Any, Any]:
    """Strip ``Annotated`` and ``Optional`` from an annotation; return it and its discriminator."""
    disc = None
    while True:
        if get_origin(tp) is Annotated:
            args = get_args(tp)
            for meta in args[1:]:
                d = getattr(meta, "discriminator", None)
                if d is not None:
                    disc = d
            tp = args[0]
            continue
        if get_origin(tp) in (Union, types.UnionType):
            args = [a for a in get_args(tp) if a is not type(None)]
            if len(args) == 1:
                tp = args[0]
                continue
        return tp, disc


def _union_members(tp: Any) -> list[type[BaseModel]] | None:
    if get_origin(tp) in (Union, types.UnionType):
        members = [_unwrap(a)[0] for a in get_args(tp)]
        if all(isinstance(m, type) and issubclass(m, BaseModel) for m in members):
            return members
    return None


def _tags(members: Sequence[type[BaseModel]], disc: str) -> list[str]:
    out = []
    for m in members:
        f = m.model_fields.get(disc)
        if f is not None:
            out += [t for t in get_args(f.annotation) if isinstance(t, str)]
    return out


def _resolve(root: type[BaseModel], loc: Sequence) -> tuple[list, Any, Any, Any, Any]:
    """Follow a pydantic error location through the schema.

    Returns the path without the discriminator tags pydantic inserts, the model owning the
    last element, that element's ``FieldInfo`` and the annotation (with its discriminator)
    at the end of the location.
    """
    path: list = []
    cur, disc = root, None
    owner = field = None
    for elem in loc:
        members = _union_members(cur)
        if members is not None and isinstance(disc, str) and isinstance(elem, str):
            hit = [m for m in members if elem in _tags([m], disc)]
            if hit:
                cur, disc = hit[0], None
                continue
        path.append(elem)
        if isinstance(cur, type) and issubclass(cur, BaseModel):
            owner = cur
            field = cur.model_fields.get(elem) if isinstance(elem, str) else None
            if field is None:
                cur = disc = None
            else:
                cur, disc = _unwrap(field.annotation)
                disc = field.discriminator if isinstance(field.discriminator, str) else disc
        elif get_origin(cur) in (tuple, list) and isinstance(elem, int) and get_args(cur):
            owner = field = None
            cur, disc = _unwrap(get_args(cur)[0])
        else:
            owner = field = None
            cur = disc = None
    return path, owner, field, cur, disc


def _unit_of(field: Any) -> str:
    extra = getattr(field, "json_schema_extra", None)
    u = extra.get("unit", "") if isinstance(extra, dict) else ""
    return "" if u in ("", "1", "-") else f" {u}"


def suggest(word: str, choices: Sequence[str]) -> str:
    close = difflib.get_close_matches(str(word), list(choices), n=1, cutoff=0.5)
    return f"; did you mean {close[0]!r}" if close else ""


_BOUNDS = {"greater_than": (">", "gt"), "greater_than_equal": (">=", "ge"),
           "less_than": ("<", "lt"), "less_than_equal": ("<=", "le")}


def _convert(err: Mapping[str, Any], root: type[BaseModel], prefix: tuple = ()
             ) -> tuple[tuple, str] | None:
    """One pydantic error as ``(clean path, message in our words)``; None to drop it."""
    path, owner, field, cur, disc = _resolve(root, tuple(err.get("loc", ())))
    typ = err.get("type", "")
    ctx = err.get("ctx") or {}
    given = err.get("input")
    if typ == "too_short" and isinstance(given, (list, tuple)) and \
            len(given) >= ctx.get("min_length", 1):
        return None  # pydantic's echo of an entry that failed: already reported
    got = show(given)
    if typ == "missing":
        msg = "required field missing"
        members = _union_members(cur)
        if members and isinstance(disc, str):
            msg += f" (a mapping with {disc}: " + " | ".join(_tags(members, disc)) + ")"
    elif typ == "extra_forbidden":
        valid = list(owner.model_fields) if owner is not None else []
        hint = suggest(path[-1], valid) if path else ""
        msg = "unknown key" + (hint + "?" if hint else "")
        if valid and not hint:
            msg += "; valid keys are " + ", ".join(repr(k) for k in valid)
    elif typ in _BOUNDS:
        op, key = _BOUNDS[typ]
        msg = f"must be {op} {fmt(ctx.get(key))}{_unit_of(field)}, got {got}"
    elif typ == "finite_number":
        msg = f"must be a finite number, got {got}"
    elif typ in ("int_type", "int_parsing", "int_from_float") and field is not None and \
            _unwrap(field.annotation)[0] is int:
        msg = f"expected an integer, got {got}"
    elif typ in ("float_type", "float_parsing", "int_type", "int_parsing", "int_from_float"):
        msg = f"expected a number, got {got}"
    elif typ in ("string_type", "string_sub_type", "string_unicode"):
        msg = f"expected a string, got {got}"
    elif typ in ("bool_type", "bool_parsing"):
        msg = f"expected true or false, got {got}"
    elif typ == "string_pattern_mismatch":
        pattern = str(ctx.get("pattern", "")).strip("^$")
        msg = f"must match {pattern}, got {got}"
    elif typ == "string_too_short":
        msg = f"must not be empty, got {got}"
    elif typ == "string_too_long":
        n = len(given) if isinstance(given, str) else "?"
        msg = f"must be at most {ctx.get('max_length')} characters long, got {n}"
    elif typ == "too_long":
        msg = f"must have at most {ctx.get('max_length')} entries, got {len(given or ())}"
    elif typ == "too_short":
        msg = f"must have at least {ctx.get('min_length', 1)} entry, got {len(given or ())}"
    elif typ == "literal_error":
        choices = get_args(_unwrap(field.annotation)[0]) if field is not None else ()
        expected = ", ".join(repr(c) for c in choices) if choices else ctx.get("expected", "")
        msg = f"must be one of {expected}, got {got}"
    elif typ == "union_tag_invalid":
        key = str(ctx.get("discriminator", disc or "type")).strip("'")
        path = path + [key]
        msg = f"must be one of {ctx.get('expected_tags', '')}, got {show(ctx.get('tag'))}"
    elif typ == "union_tag_not_found":
        key = str(ctx.get("discriminator", disc or "type")).strip("'")
        members = _union_members(cur) or []
        path = path + [key]
        msg = "required field missing; must be one of " + ", ".join(
            repr(t) for t in _tags(members, key))
        if isinstance(given, Mapping):
            hint = suggest(key, [k for k in given if isinstance(k, str)])
            if hint:
                close = hint.split("'")[1]
                msg += f" (found {close!r}: a typo for {key!r}?)"
    elif typ in ("model_type", "model_attributes_type", "dict_type", "mapping_type"):
        msg = f"expected a mapping, got {got}"
    elif typ in ("tuple_type", "list_type", "iterable_type"):
        msg = f"expected a list, got {got}"
    elif typ in ("value_error", "assertion_error"):
        msg = str(ctx.get("error", "")) or str(err.get("msg", "")).removeprefix("Value error, ")
    elif typ == "invalid_key":
        msg = f"unknown key (keys are field names), got {got}"
    elif typ == "recursion_loop":
        msg = "recursive structure (an alias that contains itself)"
    else:
        text = str(err.get("msg", typ)) or typ
        msg = f"{text[0].lower()}{text[1:]}, got {got}"
    return tuple(prefix) + tuple(path), msg


def converted_one(err: Mapping[str, Any], root: type[BaseModel], prefix: tuple = ()
                   ) -> list[tuple[tuple, str]]:
    one = _convert(err, root, prefix)
    return [] if one is None else [one]


def converted(exc: ValidationError, root: type[BaseModel], prefix: tuple = ()
               ) -> list[tuple[tuple, str]]:
    """Every error of ``exc`` in our words."""
    return [c for e in exc.errors(include_url=False) for c in converted_one(e, root, prefix)]
