"""The project's own documents are complete and every citation resolves.

- every ``physics.md §N`` citation in the code resolves to a section heading of
  ``docs/physics.md``, which has every section the model is numbered by;
- no file of the project cites a document that is not in the project;
- every ``hpa`` subcommand and each of its long options is in ``docs/reference.md``, in that
  command's own section;
- every scenario field path, every controller key, every ``timeseries.csv`` column and every
  ``report.json`` key is in ``docs/reference.md``, and its generated tables are current.
"""

from __future__ import annotations

import argparse
import importlib.util
import re
import typing
from pathlib import Path

from hypothesis import given
from hypothesis import strategies as st
from pydantic import BaseModel

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PHYSICS = DOCS / "physics.md"
REFERENCE = DOCS / "reference.md"

CODE_DIRS = ("amplifier", "controllers", "benchmarks")
"""Folders whose ``*.py`` files cite the physics by section."""

THIS_FILE = Path(__file__).resolve()
CITE_SCRIPT = DOCS / "cite.py"
"""Files that name the outside documents on purpose (as patterns to find or rewrite)."""

SECTION = r"§\s*\d+[a-z]?"
CITATION = re.compile(
    rf"physics\.md\s*({SECTION}(?:\s*[-–]\s*§?\s*\d+[a-z]?|\s*(?:,|and|or)\s*{SECTION})*)",
    re.IGNORECASE)
"""``physics.md §4``, ``physics.md §6-7``, ``physics.md §5, §6``, ``physics.md §6 and §6a``."""

OUTSIDE = (
    (re.compile(r"PHYSICS\.md"), "PHYSICS.md (the project's is docs/physics.md)"),
    (re.compile(r"CONTRACT\.md"), "CONTRACT.md (the project's is docs/reference.md)"),
    (re.compile(r"DESIGN\.md"), "DESIGN.md"),
    (re.compile(r"\.\./shared"), "../shared"),
)
"""Documents that live outside the project, with how to name them in a message."""


def _text(path: Path) -> str:
    return path.read_text(encoding="utf-8")


def _code_files() -> list[Path]:
    return sorted(p for d in CODE_DIRS for p in (ROOT / d).rglob("*.py"))


def _headings() -> dict[str, str]:
    """``section id -> heading line`` of docs/physics.md (``'4'``, ``'6a'``)."""
    out = {}
    for line in _text(PHYSICS).splitlines():
        m = re.match(r"^#{1,6}\s+§(\d+[a-z]?)\b", line)
        if m:
            out[m.group(1)] = line
    return out


def _cited_sections(refs: str) -> list[str]:
    """The section ids a citation's tail names; a range ``§6-8`` names 6, 7 and 8."""
    tokens = re.findall(r"\d+[a-z]?|[-–]", refs)
    ids: list[str] = []
    i = 0
    while i < len(tokens):
        if tokens[i] in ("-", "–"):
            i += 1
            continue
        if i + 2 < len(tokens) and tokens[i + 1] in ("-", "–"):
            lo, hi = tokens[i], tokens[i + 2]
            if lo.isdigit() and hi.isdigit() and int(lo) < int(hi):
                ids += [str(n) for n in range(int(lo), int(hi) + 1)]
            else:
                ids += [lo, hi]
            i += 3
            continue
        ids.append(tokens[i])
        i += 1
    return ids


# ------------------------------------------------------------------ physics.md


def test_physics_has_every_section_heading():
    """§1-§10 and the sub-sections §6a, §6b, each a heading that starts with its number."""
    found = _headings()
    wanted = [str(n) for n in range(1, 11)] + ["6a", "6b"]
    missing = [s for s in wanted if s not in found]
    assert not missing, f"docs/physics.md lacks headings for § {', '.join(missing)}"


def test_physics_double_acting_section_names_modules_that_exist():
    """§10 is implemented: its top says how it is switched on and which module does what,
    and every module it names is a file of the project."""
    import re

    text = _text(PHYSICS)
    start = text.index(_headings()["10"])
    top = text[start:start + 3000]
    assert "actuator.type: double_acting" in top and "not implemented" not in top.lower()
    modules = set(re.findall(r"`((?:amplifier|controllers)/[\w/]+\.py)`", top))
    assert len(modules) >= 6
    root = PHYSICS.parent.parent
    assert all((root / m).is_file() for m in modules), modules


def test_citation_parser_reads_ranges_and_lists():
    tail = CITATION.search("see PHYSICS.md §6-8, §6a and §9.").group(1)
    assert _cited_sections(tail) == ["6", "7", "8", "6a", "9"]
    assert _cited_sections(CITATION.search("(docs/physics.md §4)").group(1)) == ["4"]


def test_every_physics_citation_in_the_code_resolves():
    """Each ``physics.md §N`` in amplifier/, controllers/, benchmarks/ names a heading."""
    headings = _headings()
    bad, count = [], 0
    for path in _code_files():
        for lineno, line in enumerate(_text(path).splitlines(), 1):
            for m in CITATION.finditer(line):
                for sec in _cited_sections(m.group(1)):
                    count += 1
                    if sec not in headings:
                        bad.append(f"{path.relative_to(ROOT)}:{lineno}: §{sec}")
    assert count > 50, f"only {count} citations found: the pattern no longer matches the code"
    assert not bad, "citations of sections docs/physics.md does not have:\n" + "\n".join(bad)


# ------------------------------------------------------------------ outside documents


def _project_text_files() -> list[Path]:
    files = _code_files() + sorted((ROOT / "tests").rglob("*.py"))
    files += [ROOT / "README.md"] + sorted(DOCS.glob("*.md"))
    files += sorted(p for d in ("scenarios", "amplifier") for p in (ROOT / d).rglob("*.yaml"))
    return [p for p in files if p.resolve() not in (THIS_FILE, CITE_SCRIPT.resolve())]


def test_no_file_cites_a_document_outside_the_project():
    """Code, tests, README, docs and scenarios cite only documents the project has.

    Fails until the citations are rewritten with ``python docs/cite.py``.
    """
    bad = []
    for path in _project_text_files():
        for lineno, line in enumerate(_text(path).splitlines(), 1):
            for pattern, name in OUTSIDE:
                if pattern.search(line):
                    bad.append(f"{path.relative_to(ROOT)}:{lineno}: cites {name}")
            for m in re.finditer(r"(?<![\w./-])docs/([\w-]+\.md)", line):
                if not (DOCS / m.group(1)).is_file():
                    bad.append(f"{path.relative_to(ROOT)}:{lineno}: cites docs/{m.group(1)}, "
                               f"which does not exist")
    assert not bad, (f"{len(bad)} citations of documents outside the project (run python "
                     f"docs/cite.py):\n" + "\n".join(bad[:60]))


# ------------------------------------------------------------------ the command line


def _commands() -> dict[str, argparse.ArgumentParser]:
    from amplifier import cli

    cli._load_command_modules()
    parser = cli._parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices), parser


def _long_options(parser: argparse.ArgumentParser) -> list[str]:
    return sorted({opt for action in parser._actions if action.help != argparse.SUPPRESS
                   for opt in action.option_strings if opt.startswith("--")})


def _section(text: str, heading: str) -> str:
    """The text under ``heading`` (a whole line) up to the next heading of its level or above."""
    lines = text.splitlines()
    try:
        start = lines.index(heading)
    except ValueError:
        return ""
    level = len(heading) - len(heading.lstrip("#"))
    body = []
    for line in lines[start + 1:]:
        m = re.match(r"^(#+)\s", line)
        if m and len(m.group(1)) <= level:
            break
        body.append(line)
    return "\n".join(body)


def _mentions(text: str, option: str) -> bool:
    return re.search(rf"(?<![\w-]){re.escape(option)}(?![\w-])", text) is not None


def test_every_command_and_option_is_in_the_reference():
    """Each subcommand has its own ``### `hpa NAME``` section naming every long option."""
    commands, parser = _commands()
    text = _text(REFERENCE)
    assert {"run", "compare", "validate", "list"} <= set(commands)
    problems = []
    top = _section(text, "## Command line").split("\n### ")[0]
    for opt in _long_options(parser):
        if not _mentions(top, opt):
            problems.append(f"hpa {opt}: not in the 'Command line' section")
    for name, sub in commands.items():
        body = _section(text, f"### `hpa {name}`")
        if not body:
            problems.append(f"hpa {name}: no '### `hpa {name}`' section")
            continue
        if not _mentions(top, f"hpa {name}"):
            problems.append(f"hpa {name}: not in the table of commands")
        for opt in _long_options(sub):
            if opt == "--help":
                continue
            if not _mentions(body, opt):
                problems.append(f"hpa {name} {opt}: not in its section")
    assert not problems, "undocumented in docs/reference.md:\n" + "\n".join(problems)


def test_option_check_catches_an_undocumented_option():
    """The check above is real: an option that is not written down is found."""
    commands, _ = _commands()
    body = _section(_text(REFERENCE), "### `hpa run`")
    assert _mentions(body, "--overwrite")
    assert not _mentions(body, "--no-such-option")
    assert not _mentions("--overwrite-all", "--overwrite")


# ------------------------------------------------------------------ the scenario schema


def _strip(tp):
    while typing.get_origin(tp) is typing.Annotated:
        tp = typing.get_args(tp)[0]
    return tp


def _members(tp) -> list:
    tp = _strip(tp)
    if typing.get_origin(tp) in (typing.Union, __import__("types").UnionType):
        return [_strip(a) for a in typing.get_args(tp)]
    return [tp]


def _models(tp) -> list[type[BaseModel]]:
    return [m for m in _members(tp) if isinstance(m, type) and issubclass(m, BaseModel)
            and m is not BaseModel]


def schema_paths(model: type[BaseModel], prefix: str = "") -> list[str]:
    """Every field path of ``model``: sections and the variants of each section expanded;
    list entries as ``[i]``; profiles and controller mappings are leaves."""
    from amplifier.schema import Constant

    out = []
    for name, info in model.model_fields.items():
        path = prefix + name
        out.append(path)
        tp = _strip(info.annotation)
        if typing.get_origin(tp) in (tuple, list):
            for m in _models(typing.get_args(tp)[0]):
                out += schema_paths(m, f"{path}[i].")
            continue
        models = _models(tp)
        if Constant in models:
            continue  # a profile: the Profiles table
        for m in models:
            out += schema_paths(m, f"{path}.")
    return sorted(set(out))


def test_every_scenario_field_is_in_the_reference():
    from amplifier.scenario import Scenario

    text = _text(REFERENCE)
    paths = schema_paths(Scenario)
    assert {"actuator.heat_transfer.K", "environment[i].stiffness", "valve.area_max",
            "human.motion", "simulation.method", "sensors.noise.Fh"} <= set(paths)
    missing = [p for p in paths if f"`{p}`" not in text]
    assert not missing, "scenario fields not in docs/reference.md: " + ", ".join(missing)


def test_every_controller_key_is_in_its_section():
    from amplifier.controllers import registry

    text = _text(REFERENCE)
    missing = []
    for name in registry.bundled():
        body = _section(text, f"#### `{name}`")
        if not body:
            missing.append(f"{name} (no section)")
            continue
        missing += [f"{name}.{key}" for key in registry.config_model(name).model_fields
                    if f"`{key}`" not in body]
    assert not missing, "controller keys not in docs/reference.md: " + ", ".join(missing)


def test_every_profile_type_and_model_is_in_the_reference():
    from amplifier import environment, human, passivity, profiles

    text = _text(REFERENCE)
    names = (list(profiles.KINDS) + list(human.MODELS) + list(environment.MODELS)
             + list(passivity.STORAGES))
    missing = [n for n in names if f"`{n}`" not in text]
    assert not missing, "not in docs/reference.md: " + ", ".join(missing)


def test_every_output_column_and_report_key_is_in_the_reference():
    from amplifier import report
    from amplifier.trajectory import COLUMNS

    text = _text(REFERENCE)
    series = _section(text, "### `timeseries.csv`")
    keys = _section(text, "### `report.json`")
    missing = [f"column {c}" for c in COLUMNS if f"`{c}`" not in series]
    missing += [f"report key {k}" for k in report.REPORT_KEYS if f"`{k}`" not in keys]
    assert not missing, "not in docs/reference.md: " + ", ".join(missing)


def _gen_schema():
    spec = importlib.util.spec_from_file_location("gen_schema", DOCS / "gen_schema.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_generated_tables_are_current():
    """The tables docs/gen_schema.py writes match the code (else run it with --write)."""
    gen = _gen_schema()
    assert gen.is_current(REFERENCE), ("docs/reference.md: the generated tables are out of "
                                       "date; run python docs/gen_schema.py --write")


def test_generated_tables_notice_a_change(tmp_path):
    """The freshness check is real: an edited table is out of date."""
    gen = _gen_schema()
    text = _text(REFERENCE)
    stale = tmp_path / "reference.md"
    stale.write_text(text.replace("| `ambient.p` |", "| `ambient.pressure` |", 1), encoding="utf-8")
    assert "| `ambient.p` |" in text
    assert not gen.is_current(stale)


# ------------------------------------------------------------------ links between the docs


def _slugs(path: Path) -> set[str]:
    """GitHub's anchors of the headings of a markdown file (repeats get ``-1``, ``-2``)."""
    seen: dict[str, int] = {}
    out = set()
    in_code = False
    for line in _text(path).splitlines():
        if line.startswith("```"):
            in_code = not in_code
        m = None if in_code else re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        slug = re.sub(r"[^\w\- ]", "", m.group(1).lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def test_links_between_the_docs_resolve():
    """Every relative link of docs/*.md names a file that exists and, with ``#``, a heading."""
    bad = []
    for doc in sorted(DOCS.glob("*.md")):
        in_code = False
        for lineno, line in enumerate(_text(doc).splitlines(), 1):
            if line.startswith("```"):
                in_code = not in_code
            if in_code or line.startswith("    "):
                continue  # code blocks
            line = re.sub(r"`[^`]*`", "", line)  # and code spans
            for target in re.findall(r"\]\(([^)\s]+)\)", line):
                if re.match(r"^[a-z]+:", target):
                    continue  # a URL
                file_part, _, anchor = target.partition("#")
                dest = (doc.parent / file_part) if file_part else doc
                if not dest.exists():
                    bad.append(f"{doc.name}:{lineno}: {target}: no such file")
                elif anchor and dest.suffix == ".md" and anchor not in _slugs(dest):
                    bad.append(f"{doc.name}:{lineno}: {target}: no such heading")
    assert not bad, "broken links:\n" + "\n".join(bad)


# ------------------------------------------------------------------ docs/cite.py


def _cite():
    spec = importlib.util.spec_from_file_location("cite", DOCS / "cite.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_cite_rewrites_to_the_project_documents():
    cite = _cite()
    text = ("Fa* of PHYSICS.md §6; the run folder (CONTRACT.md, \"The run folder\"); "
            "`PHYSICS.md` (kept beside the project; every formula cites it); "
            "checker=../shared/tools/check_run.py")
    new, n = cite.rewrite(text)
    assert n == 4
    assert new == ("Fa* of docs/physics.md §6; the run folder (docs/reference.md, \"The run "
                   "folder\"); `docs/physics.md` (every formula cites it); "
                   "checker=../shared/tools/check_run.py")


FRAGMENTS = ["PHYSICS.md", " §6", "-7", "CONTRACT.md", "docs/physics.md", "docs/reference.md",
             "(kept beside the project; ", "../shared", " ", "\n", "x", "'s", "`", "/"]


@given(st.lists(st.sampled_from(FRAGMENTS), max_size=12))
def test_cite_is_idempotent_and_leaves_no_outside_citation(parts):
    """A second rewrite changes nothing, and no PHYSICS.md or CONTRACT.md is left (unless it
    is part of another path, e.g. ``x/PHYSICS.md``)."""
    cite = _cite()
    once, _ = cite.rewrite("".join(parts))
    twice, n = cite.rewrite(once)
    assert twice == once and n == 0
    assert not re.search(r"(?<![\w/.-])(PHYSICS|CONTRACT)\.md", once)
    assert once.count("../shared") == "".join(parts).count("../shared")
