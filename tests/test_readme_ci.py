"""The README says what CI does, and lists what the package bundles.

- ``.ci/run`` runs the README's first two ``bash`` blocks (install and run the paper's
  task; install and run the tests) as literal lines, in the README's order, then the
  wheel test;
- the README's scenario table lists exactly the scenarios ``hpa scenarios`` shows.
"""

from __future__ import annotations

import re
from pathlib import Path

from amplifier import cli

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")
CI = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()


def bash_blocks(markdown: str) -> list[list[str]]:
    """The lines of every fenced ``bash`` block, in order."""
    blocks = re.findall(r"^```bash[ \t]*\n(.*?)^```[ \t]*$", markdown, flags=re.M | re.S)
    return [[line for line in b.splitlines() if line.strip()] for b in blocks]


def table_after(markdown: str, header: str) -> list[list[str]]:
    """The cells of the rows of the Markdown table whose header line is ``header``."""
    lines = markdown.splitlines()
    start = lines.index(header) + 2  # the header, then the |---| line
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows


def test_bash_blocks_are_found():
    blocks = bash_blocks("x\n```bash\na && b\n```\ny\n```bash\nc\n\n```\n```sh\nd\n```\n")
    assert blocks == [["a && b"], ["c"]]


def test_ci_runs_the_readme_blocks_verbatim_and_in_order():
    blocks = bash_blocks(README)
    assert len(blocks) >= 2
    install_and_run, install_and_test = blocks[0], blocks[1]
    assert any("hpa run" in line for line in install_and_run)
    assert any("pytest" in line for line in install_and_test)
    positions = []
    for line in install_and_run + install_and_test:
        assert line in CI, f"README line not in .ci/run verbatim: {line}"
        positions.append(CI.index(line))
    assert positions == sorted(positions)


def test_ci_runs_the_wheel_test_after_the_readme():
    wheel = [i for i, line in enumerate(CI) if "--wheel" in line and "tests/test_wheel.py" in line]
    assert wheel and (ROOT / "tests" / "test_wheel.py").is_file()
    last_readme_line = max(CI.index(line) for b in bash_blocks(README)[:2] for line in b)
    assert wheel[0] > last_readme_line


def test_readme_scenario_table_lists_the_bundle(capsys):
    assert cli.main(["scenarios"]) == 0
    listed = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    rows = table_after(README, "| scenario | what it shows |")
    names = [row[0].strip("`") for row in rows]
    assert sorted(names) == listed
    assert all(len(row) == 2 and row[1] for row in rows)
