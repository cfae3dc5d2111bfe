"""The README says what CI does, and lists what the package bundles.

- ``.ci/run`` runs the README's first two ``bash`` blocks (install and run the paper's
  task; install and run the tests) as literal lines, in the README's order, then the
  example plug-in and the wheel test;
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


def test_ci_installs_and_exercises_the_example_plugin_after_the_readme():
    """``.ci/run`` installs ``examples/admittance``, checks ``hpa list`` shows it, runs its
    tests and compares it beside bundled controllers, after the README's test command."""
    last_readme_line = max(CI.index(line) for b in bash_blocks(README)[:2] for line in b)
    steps = ["pip install ./examples/admittance", "hpa list | grep",
             "pytest -q examples/admittance/tests", "hpa compare paper-sinusoid --controllers"]
    at = [next(i for i, line in enumerate(CI) if line.startswith(step)) for step in steps]
    assert at == sorted(at) and at[0] > last_readme_line
    assert "admittance" in CI[at[3]]
    assert (ROOT / "examples" / "admittance" / "pyproject.toml").is_file()


def test_readme_scenario_table_lists_the_bundle(capsys):
    assert cli.main(["scenarios"]) == 0
    listed = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    rows = table_after(README, "| scenario | what it shows |")
    names = [row[0].strip("`") for row in rows]
    assert sorted(names) == listed
    assert all(len(row) == 2 and row[1] for row in rows)


def _lower_bounds() -> dict[str, str]:
    """``{distribution: lowest version}`` of every dependency and test dependency in
    pyproject.toml (``name[extra]>=X``; an extra's own distributions are listed in
    :data:`EXTRA_DISTRIBUTIONS`)."""
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    out = {}
    for req in project["dependencies"] + project["optional-dependencies"]["test"]:
        m = re.fullmatch(r"([A-Za-z0-9_.-]+)(?:\[([a-z,]+)\])?>=([0-9][0-9a-z.]*)", req)
        assert m, f"pyproject.toml: {req!r}: every dependency needs a lower bound name>=X"
        name, extras, version = m.groups()
        out[name.lower()] = version
        for extra in (extras or "").split(","):
            for dist in EXTRA_DISTRIBUTIONS.get((name.lower(), extra), ()):
                out[dist] = version
    return out


EXTRA_DISTRIBUTIONS = {("dask", "distributed"): ("distributed",)}
"""Distributions an extra brings that are released in step with their package."""


def test_ci_tests_the_lower_bounds():
    """``.ci/oldest.txt`` pins every dependency at the lower bound pyproject.toml claims,
    and ``.ci/run`` installs exactly that into a venv of its own and runs the suite there."""
    pins = {}
    for line in (ROOT / ".ci" / "oldest.txt").read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            pins[name.strip().lower()] = version.strip()
    bounds = _lower_bounds()
    assert {k: pins.get(k) for k in bounds} == bounds
    text = "\n".join(CI)
    assert "-c .ci/oldest.txt" in text and ".venv-oldest" in text
    assert re.search(r"\.venv-oldest/bin/python -m pytest", text)


def test_ci_runs_the_suite_in_a_random_order_and_prints_the_seed():
    text = "\n".join(CI)
    assert re.search(r"pytest .*-p randomly .*--randomly-seed=\"?\$seed\"? "
                     r".*--hypothesis-seed=\"?\$seed", text)
    assert re.search(r"echo .*\$seed", text)
