"""docs/writing-controllers.md: every code example on the page runs, and does what it says.

- the notebook examples (Python blocks 1 and 2) run as one notebook would: registered,
  simulated, sampled in Python, their diagnostics and storage reported;
- the flat-law example (block 3) is the controller ``hpa init --controller proportional``
  writes, word for word, and runs compiled on both actuators;
- the ``pyproject.toml`` block is the skeleton's entry point;
- the shell block runs as written (``pip install`` into a folder of its own with
  ``--target``, the simulations shortened): the skeleton installs, ``hpa list`` shows it,
  its own test passes, ``hpa compare`` runs it beside a bundled controller.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import amplifier
from amplifier import compiled, skeleton
from amplifier.controllers import registry

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "writing-controllers.md"
TIMEOUT = 600  # s, per subprocess: a cold pip cache on a slow machine


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", PAGE.read_text(encoding="utf-8"), re.S | re.M)


def test_the_page_is_linked_from_the_reference_and_the_readme():
    for path in (ROOT / "docs" / "reference.md", ROOT / "README.md", ROOT / "docs" / "index.md"):
        assert "writing-controllers.md" in path.read_text(encoding="utf-8"), path


def test_the_notebook_examples_run(capsys, monkeypatch):
    notebook = _blocks("python")[:2]
    namespace: dict = {}
    try:
        for block in notebook:
            exec(compile(block, str(PAGE), "exec", dont_inherit=True), namespace)
    finally:
        for name in ("bang_bang", "centering"):
            if registry.names().count(name) and registry.origin(name) == "registered":
                registry.unregister(name)
    printed = capsys.readouterr().out.splitlines()
    traj = namespace["traj"]  # the second example's run
    assert traj.status == "ok" and traj.controller == "centering"
    spring = traj.columns["S_controller"]
    assert np.all(spring >= 0.0) and spring.max() > 0.0
    assert float(printed[1]) == pytest.approx(spring.max())
    method, switches, passive = printed[0].rsplit(" ", 2)
    assert "controller law" not in method  # sampled in Python
    assert float(switches) > 0 and passive in ("True", "False")


def test_the_flat_law_example_is_the_skeleton_and_runs_compiled(tmp_path, monkeypatch):
    block = _blocks("python")[2]
    files = skeleton.render("proportional")
    assert block == files["src/amplifier_proportional/controller.py"]
    skeleton.write(tmp_path, "proportional")
    monkeypatch.syspath_prepend(str(tmp_path / "src"))
    from amplifier_proportional import Proportional

    amplifier.register_controller(Proportional)
    try:
        for overrides in ([], ["actuator.type=double_acting", "actuator.rod_diameter=0.016",
                               "valve.configuration=five_three"]):
            s = amplifier.load("paper-sinusoid", overrides + ["simulation.duration=0.2"])
            traj = amplifier.simulate(s, "proportional")
            assert traj.status == "ok", traj.reason
            if compiled.available():
                assert traj.solver["method"].endswith("compiled with the controller law")
            assert np.all(np.abs(traj["u"]) <= 1.0) and np.any(traj["u"] != 0.0)
    finally:
        registry.unregister("proportional")
        for name in [m for m in sys.modules if m.startswith("amplifier_proportional")]:
            del sys.modules[name]


def test_the_pyproject_block_is_the_skeletons_entry_point():
    (block,) = _blocks("toml")
    page = tomllib.loads(block)["project"]["entry-points"]
    made = tomllib.loads(skeleton.render("proportional")["pyproject.toml"])
    assert page == made["project"]["entry-points"]


def _env(site: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = os.pathsep.join([str(site), str(ROOT)])
    return env


def test_the_shell_example_installs_lists_tests_and_compares(tmp_path):
    """Each line of the page's shell block, in order, in a fresh folder; ``pip install``
    goes to a folder of its own (``--target``), so nothing is installed into this
    environment, and the comparison is shortened."""
    (block,) = _blocks("bash")
    lines = [line.split("#")[0].strip() for line in block.splitlines()]
    site = tmp_path / "site"
    hpa = [sys.executable, "-m", "amplifier"]
    ran = []
    for line in filter(None, lines):
        words = shlex.split(line)
        if words[:2] == ["hpa", "init"]:
            cmd = hpa + words[1:]
        elif words[:2] == ["pip", "install"]:
            cmd = [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target",
                   str(site)] + words[2:]
        elif words == ["hpa", "list"]:
            cmd = hpa + ["list"]
        elif words[0] == "pytest":
            cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *words[1:]]
        elif words[:2] == ["hpa", "compare"]:
            cmd = hpa + words[1:] + ["--set", "simulation.duration=0.2", "--out", "c",
                                     "--no-progress"]
        else:
            raise AssertionError(f"a shell line this test does not know: {line}")
        proc = subprocess.run(cmd, cwd=tmp_path, env=_env(site), capture_output=True,
                              text=True, timeout=TIMEOUT)
        assert proc.returncode == 0, (line, proc.stdout[-2000:], proc.stderr[-2000:])
        assert "Traceback" not in proc.stderr
        ran.append((" ".join(words[:2]), proc.stdout))
    listed = dict(ran)["hpa list"]
    assert re.search(r"^  proportional +proportional force control .*\[plug-in "
                     r"amplifier-proportional 0\.1\.0\]$", listed, re.M), listed
    rows = json.loads((tmp_path / "c" / "comparison.json").read_text())["controllers"]
    assert [r["controller"] for r in rows] == ["force_scaling", "proportional"]
    assert all(r["status"] == "ok" for r in rows)
    assert len(ran) == 5
