"""The command line is one package: each command's wiring in its own module of
:mod:`amplifier.cli`, none elsewhere in the library."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from amplifier import cli

PACKAGE = Path(cli.__file__).resolve().parent
LIBRARY = PACKAGE.parent


def test_every_command_comes_from_its_module_of_the_cli_package():
    cli._load_command_modules()
    assert list(cli.COMMANDS) == ["run", "compare", "validate", "list", "scenarios", "init",
                                  "schema", "sweep", "worst", "linear", "paper"]
    for name, cmd in cli.COMMANDS.items():
        assert cmd.run.__module__.startswith("amplifier.cli."), (name, cmd.run.__module__)
        assert cmd.run.__module__ in cli.COMMAND_MODULES, name


def test_no_argparse_wiring_outside_the_cli_package():
    """``register_commands``, ``add_parser``, ``configure`` and subparsers live in
    amplifier/cli only (amplifier/progress.py's shared ``--progress`` options aside)."""
    wiring = {"register_commands", "add_parser", "configure", "add_subparsers"}
    found = []
    for path in LIBRARY.rglob("*.py"):
        if PACKAGE in path.parents:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            name = (node.name if isinstance(node, ast.FunctionDef) else
                    node.func.attr if isinstance(node, ast.Call)
                    and isinstance(node.func, ast.Attribute) else None)
            if name in wiring:
                found.append(f"{path.relative_to(LIBRARY)}:{node.lineno}: {name}")
    assert not found, found


def test_python_dash_m_amplifier_is_the_same_command_line(monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")  # argparse wraps the help to the terminal's width
    out = subprocess.run([sys.executable, "-m", "amplifier", "--help"], capture_output=True,
                         text=True, check=True).stdout
    cli._load_command_modules()
    assert "sweep" in out and out == cli._parser().format_help()
