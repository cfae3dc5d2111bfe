"""Safe YAML for scenarios: YAML 1.2 numbers, line numbers, no tags that build objects.

The loader is PyYAML's ``SafeLoader`` with the YAML 1.2 core schema in place of PyYAML's
YAML 1.1 rules: ``1e6`` is a float, ``010`` is ten, ``0o10`` eight, ``0x10`` sixteen;
``1:30``, ``1_000``, ``yes``/``no``/``on``/``off`` and dates are strings; only
``true``/``false`` are booleans. Only the core tags (``!!str``, ``!!int``, ``!!float``,
``!!bool``, ``!!null``, ``!!seq``, ``!!map``) are accepted, and an explicit one must fit its
text. Control characters, nesting deeper than :data:`~amplifier.limits.MAX_YAML_DEPTH` and
lists longer than :data:`~amplifier.limits.MAX_YAML_LIST` are refused while reading, before
any alias is expanded. The node tree is scanned for duplicate keys, unknown tags and alias
bombs, and gives each dotted path its line number for error messages
(docs/troubleshooting.md, "Limits").
"""

from __future__ import annotations

import math
import re
from typing import Any

import yaml

from amplifier.limits import MAX_YAML_DEPTH, MAX_YAML_LIST
from amplifier.scenario_errors import dotted, show


_CORE = "tag:yaml.org,2002:"
_NULL_TAG, _BOOL_TAG, _INT_TAG, _FLOAT_TAG = (_CORE + t for t in ("null", "bool", "int", "float"))
_TIMESTAMP_TAG = _CORE + "timestamp"

# The YAML 1.2 core schema (https://yaml.org/spec/1.2.2/#1032-tag-resolution): no
# sexagesimal (1:30), no underscores (1_000), no yes/no/on/off, a leading zero is decimal.
_NULL_RE = re.compile(r"^(?:~|null|Null|NULL|)$")
_BOOL_RE = re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$")
_INT_RE = re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$")
_FLOAT_RE = re.compile(r"""^(?:
      [-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?
    | [-+]?\.(?:inf|Inf|INF)
    | \.(?:nan|NaN|NAN))$""", re.X)
_RESOLVERS = ((_NULL_TAG, _NULL_RE, ["~", "n", "N", ""]),
              (_BOOL_TAG, _BOOL_RE, list("tTfF")),
              (_INT_TAG, _INT_RE, list("-+0123456789")),
              (_FLOAT_TAG, _FLOAT_RE, list("-+0123456789.")))


def _yaml12_core(cls: type) -> None:
    """Replace PyYAML's YAML 1.1 implicit resolvers of ``cls`` by the YAML 1.2 core schema."""
    cls.yaml_implicit_resolvers = {
        k: [(tag, rx) for tag, rx in v
            if tag not in (_NULL_TAG, _BOOL_TAG, _INT_TAG, _FLOAT_TAG, _TIMESTAMP_TAG)]
        for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
    for tag, rx, first in _RESOLVERS:
        cls.add_implicit_resolver(tag, rx, first)


def _core_scalar(tag: str, text: str) -> Any:
    """The value of a core-schema scalar; ``ValueError`` if ``text`` is not one."""
    if tag == _NULL_TAG and _NULL_RE.match(text):
        return None
    if tag == _BOOL_TAG and _BOOL_RE.match(text):
        return text.lower() == "true"
    if tag == _INT_TAG and _INT_RE.match(text):
        if text.startswith(("0o", "0x")):
            return int(text[2:], 8 if text[1] == "o" else 16)
        return int(text, 10)
    if tag == _FLOAT_TAG and _FLOAT_RE.match(text):
        low = text.lower()
        if low.endswith("inf"):
            return -math.inf if low.startswith("-") else math.inf
        return math.nan if low.endswith("nan") else float(text)
    if tag == _FLOAT_TAG and _INT_RE.match(text):  # !!float 10
        return float(_core_scalar(_INT_TAG, text))
    raise ValueError(text)


_WORD = {_NULL_TAG: "null", _BOOL_TAG: "true or false",
         _INT_TAG: "an integer (decimal, 0o octal or 0x hexadecimal)", _FLOAT_TAG: "a number"}


class LimitError(yaml.MarkedYAMLError):
    """A document beyond one of the limits of :mod:`amplifier.limits` (not a syntax error)."""


class _TagValueError(yaml.constructor.ConstructorError):
    """A scalar whose explicit tag (``!!int 'abc'``) does not fit its text."""

    def __init__(self, *args: Any, node: yaml.Node):
        super().__init__(*args)
        self.node = node


def _path_of(root: yaml.Node, target: yaml.Node, path: tuple) -> tuple | None:
    """The dotted path (tuple) of ``target`` inside the node tree ``root``, or None."""
    if root is target:
        return path
    if isinstance(root, yaml.MappingNode):
        for key, value in root.value:
            sub = path + (key.value,) if isinstance(key, yaml.ScalarNode) else path
            found = _path_of(key, target, path) or _path_of(value, target, sub)
            if found is not None:
                return found
    elif isinstance(root, yaml.SequenceNode):
        for i, item in enumerate(root.value):
            found = _path_of(item, target, path + (i,))
            if found is not None:
                return found
    return None


class _Loader(yaml.SafeLoader):
    """Safe loading (no python tags) with the YAML 1.2 core schema, no timestamps, and
    limits on nesting depth and list length checked while composing (before any alias is
    expanded)."""

    def __init__(self, stream: str):
        super().__init__(stream)
        self._trail: list = []

    def compose_node(self, parent: Any, index: Any) -> Any:
        """Compose one node, refusing documents nested too deeply or lists too long."""
        key = index.value if isinstance(index, yaml.ScalarNode) else index
        where = dotted(self._trail[1:])
        if isinstance(parent, yaml.SequenceNode) and index >= MAX_YAML_LIST:
            raise LimitError(None, None, f"{where or 'the document'}: a list of "
                             f"more than {MAX_YAML_LIST} entries (at most {MAX_YAML_LIST})",
                             self.peek_event().start_mark)
        if len(self._trail) > MAX_YAML_DEPTH:
            raise LimitError(None, None, f"{dotted(self._trail[1:4])}...: nested more than "
                             f"{MAX_YAML_DEPTH} levels deep (at most {MAX_YAML_DEPTH})",
                             self.peek_event().start_mark)
        self._trail.append(key)
        try:
            return super().compose_node(parent, index)
        finally:
            self._trail.pop()

    def construct_scalar_core(self, node: yaml.ScalarNode) -> Any:
        """An implicit or explicit ``!!null``/``!!bool``/``!!int``/``!!float`` scalar."""
        text = self.construct_scalar(node)
        try:
            return _core_scalar(node.tag, text)
        except ValueError:
            raise _TagValueError(
                None, None, f"the tag {_short_tag(node.tag)} needs {_WORD[node.tag]}, "
                f"got {show(text)}", node.start_mark, node=node) from None


for _tag in _WORD:
    _Loader.add_constructor(_tag, _Loader.construct_scalar_core)
_Loader.yaml_constructors = {t: c for t, c in _Loader.yaml_constructors.items()
                             if t is None or t in (_NULL_TAG, _BOOL_TAG, _INT_TAG, _FLOAT_TAG,
                                                   _CORE + "str", _CORE + "seq", _CORE + "map")}


class Dumper(yaml.SafeDumper):
    """Safe dumping that quotes every string a YAML 1.1 or 1.2 loader would not read back."""


_yaml12_core(_Loader)
# the dumper quotes whatever either rule set would read as a non-string
Dumper.yaml_implicit_resolvers = {k: list(v) for k, v in
                                  yaml.SafeDumper.yaml_implicit_resolvers.items()}
for _tag, _rx, _first in _RESOLVERS:
    Dumper.add_implicit_resolver(_tag, _rx, _first)
_ODD_CHARS = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u2028\u2029\ufeff]")
_FORBIDDEN = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x84\x86-\x9f\ud800-\udfff"
                        "\ufffe\uffff]")
"""Characters YAML 1.2 does not allow in a document (tab, LF, CR and NEL are fine)."""


def control_problem(text: str, where) -> str | None:
    """One line naming the first control character in ``text`` and its line, or None."""
    m = _FORBIDDEN.search(text)
    if m is None:
        return None
    line = text.count("\n", 0, m.start()) + 1
    col = m.start() - (text.rfind("\n", 0, m.start()) + 1) + 1
    code = ord(m.group())
    name = {0: " (NUL)", 0x1b: " (ESC)", 0x7f: " (DEL)"}.get(code, "")
    return (f"{where(line)}invalid YAML: control character U+{code:04X}{name} at column "
            f"{col}; a scenario is plain text (write it as an escape such as \"\\x1b\" "
            f"in a double-quoted string)")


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
    if isinstance(exc, LimitError):
        return f"{source}:{mark.line + 1}: {problem}" if mark else f"{source}: {problem}"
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
    bad = control_problem(text, lambda ln: f"{source}:{ln}: ")
    if bad:
        return None, lines, [bad]
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None, lines, problems
        _scan(node, (), lines, problems, lambda ln: f"{source}:{ln}: ", {})
        if problems:
            return None, lines, problems
        return loader.construct_document(node), lines, problems
    except _TagValueError as exc:
        line = exc.problem_mark.line + 1
        path = _path_of(node, exc.node, ()) or ()
        head = f"{dotted(path)}: " if path else ""
        return None, lines, [f"{source}:{line}: {head}{exc.problem}"]
    except yaml.YAMLError as exc:
        return None, lines, [yaml_problem(exc, text, source)]
    except RecursionError:
        return None, lines, [f"{source}: invalid YAML: nested too deeply"]
    finally:
        loader.dispose()


def parse_value(raw: str) -> Any:
    """A ``--set`` value: one YAML value, safe loading, the YAML 1.2 core schema.

    Raises
    ------
    yaml.YAMLError
        If ``raw`` is not YAML.
    ValueError
        With the reason, if ``raw`` holds a refused tag, an alias loop or a control
        character.
    """
    bad = control_problem(raw, lambda ln: "")
    if bad:
        raise ValueError(bad.replace("invalid YAML: ", "", 1))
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
