"""Safe YAML for scenarios: YAML 1.2 numbers, line numbers, no tags that build objects.

The loader is PyYAML's ``SafeLoader`` with YAML 1.2 float rules (``1e6`` is a float); the
node tree is scanned for duplicate keys, unknown tags and alias bombs, and gives each
dotted path its line number for error messages.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

import yaml

from amplifier.scenario_errors import dotted


_FLOAT_TAG = "tag:yaml.org,2002:float"
_FLOAT_RE = re.compile(r"""^(?:
      [-+]?[0-9][0-9_]*(?:\.[0-9_]*(?:[eE][-+]?[0-9]+)?|[eE][-+]?[0-9]+)
    | [-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
    | [-+]?\.(?:inf|Inf|INF)
    | \.(?:nan|NaN|NAN))$""", re.X)


_TIMESTAMP_TAG = "tag:yaml.org,2002:timestamp"


def _yaml12_floats(cls: type, drop: Sequence[str]) -> None:
    """Drop PyYAML's implicit resolvers ``drop``; read ``1e6`` and ``1.5e5`` as floats."""
    cls.yaml_implicit_resolvers = {
        k: [(tag, rx) for tag, rx in v if tag not in drop]
        for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
    cls.add_implicit_resolver(_FLOAT_TAG, _FLOAT_RE, list("-+0123456789."))


class _Loader(yaml.SafeLoader):
    """Safe loading (no python tags) with YAML 1.2 floats and no timestamps."""


class Dumper(yaml.SafeDumper):
    """Safe dumping that quotes every string a YAML 1.1 or 1.2 loader would not read back."""


_yaml12_floats(_Loader, (_FLOAT_TAG, _TIMESTAMP_TAG))
_yaml12_floats(Dumper, ())
_ODD_CHARS = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u2028\u2029\ufeff]")


def _represent_str(dumper: yaml.SafeDumper, value: str) -> yaml.ScalarNode:
    """Double-quote strings with control or line-separator characters (PyYAML mangles NEL)."""
    style = '"' if _ODD_CHARS.search(value) else None
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


Dumper.add_representer(str, _represent_str)
_KNOWN_TAGS = {t for t in _Loader.yaml_constructors if t} | {"tag:yaml.org,2002:merge"}


def _short_tag(tag: str) -> str:
    return "!!" + tag[len("tag:yaml.org,2002:"):] if tag.startswith("tag:yaml.org,2002:") else tag


_MAX_VALUES = 100_000
"""Largest number of values a document may expand to through aliases."""


def _scan(node: yaml.Node, path: tuple, lines: dict, problems: list, where, seen: dict,
          active: set | None = None) -> int:
    """Record the line of every key, refuse unknown tags, duplicate keys and alias loops.

    Returns the number of values ``node`` expands to (aliases counted in full).
    """
    active = set() if active is None else active
    line = node.start_mark.line + 1
    if id(node) in active:
        problems.append(f"{where(line)}{dotted(path) + ': ' if path else ''}an alias "
                        f"refers to the mapping or list that contains it")
        return 1
    if id(node) in seen:
        return seen[id(node)]
    seen[id(node)] = 1
    active.add(id(node))
    try:
        size = 1 + _scan_children(node, path, lines, problems, where, seen, active)
    finally:
        active.discard(id(node))
    seen[id(node)] = size
    if not path and size > _MAX_VALUES:
        problems.append(f"{where(line)}the document expands to {size} values through aliases "
                        f"(at most {_MAX_VALUES})")
    return size


def _scan_children(node: yaml.Node, path: tuple, lines: dict, problems: list, where,
                   seen: dict, active: set) -> int:
    """The checks of :func:`_scan` on ``node`` itself and its children; their size."""
    line = node.start_mark.line + 1
    size = 0
    if node.tag not in _KNOWN_TAGS:
        if "python/" in node.tag:
            why = "refused: a scenario is data and is never evaluated as code"
        else:
            why = "not a plain YAML type (numbers, strings, lists and mappings only)"
        head = f"{dotted(path)}: " if path else ""
        problems.append(f"{where(line)}{head}the tag {_short_tag(node.tag)} is {why}")
        return size
    args = (lines, problems, where, seen, active)
    if isinstance(node, yaml.MappingNode):
        first: dict[str, int] = {}
        for key, value in node.value:
            size += _scan(key, path, *args)
            if not isinstance(key, yaml.ScalarNode):
                size += _scan(value, path + ("?",), *args)
                continue
            if key.tag == "tag:yaml.org,2002:merge":
                size += _scan(value, path, *args)
                continue
            kline = key.start_mark.line + 1
            sub = path + (key.value,)
            if key.value in first:
                problems.append(f"{where(kline)}{dotted(sub)}: duplicate key (first given at "
                                f"line {first[key.value]})")
            first.setdefault(key.value, kline)
            lines.setdefault(sub, kline)
            size += _scan(value, sub, *args)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            lines.setdefault(path + (i,), item.start_mark.line + 1)
            size += _scan(item, path + (i,), *args)
    return size


def yaml_problem(exc: yaml.YAMLError, text: str, source: str) -> str:
    """A YAML error as one line with its line number."""
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    problem = getattr(exc, "problem", None) or getattr(exc, "context", None) or str(exc)
    problem = " ".join(str(problem).split())
    if mark is None:
        return f"{source}: invalid YAML: {problem}"
    line = mark.line + 1
    rows = text.splitlines()
    hint = ""
    if "\t" in problem or "\\t" in problem or (0 < line <= len(rows) and "\t" in rows[line - 1]):
        hint = " (tabs are not allowed in YAML indentation: use spaces)"
    context = getattr(exc, "context", None)
    context = " ".join(str(context).split()) if context else ""
    lead = f"{context}: " if context and context != problem else ""
    return f"{source}:{line}: invalid YAML: {lead}{problem}{hint}"


def parse_yaml(text: str, source: str) -> tuple[Any, dict, list[str]]:
    """Parse one YAML document: ``(data, {path: line}, problems)``."""
    lines: dict[tuple, int] = {}
    problems: list[str] = []
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None, lines, problems
        _scan(node, (), lines, problems, lambda ln: f"{source}:{ln}: ", {})
        if problems:
            return None, lines, problems
        return loader.construct_document(node), lines, problems
    except yaml.YAMLError as exc:
        return None, lines, [yaml_problem(exc, text, source)]
    except RecursionError:
        return None, lines, [f"{source}: invalid YAML: nested too deeply"]
    finally:
        loader.dispose()


def parse_value(raw: str) -> Any:
    """A ``--set`` value: one YAML value, safe loading, YAML 1.2 floats."""
    loader = _Loader(raw)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        problems: list[str] = []
        _scan(node, (), {}, problems, lambda ln: "", {})
        if problems:
            raise ValueError(problems[0])
        return loader.construct_document(node)
    finally:
        loader.dispose()
