"""Controllers from other packages (issue 23): entry points, registration, bad plug-ins.

- the bundled controllers are the declaration of the copy imported (the checkout's
  pyproject.toml here), whatever another copy's metadata says, and none (with the reason)
  for a copy with neither;
- an installed plug-in is listed by ``hpa list`` and works by name in every scenario field,
  option and API call that takes a controller, compiled where it declares a flat law;
- ``amplifier.register_controller`` does the same in one process;
- a plug-in that fails to import, breaks the interface or clashes with another name is one
  line in ``hpa list`` and exit 2 with one line where it is used; a law whose command is
  not finite or outside [-1, 1], or whose Python code raises, fails its run with the
  reason; a storage below zero voids the verdict (``trusted: false``).
"""

from __future__ import annotations

import re

import json
import math
import tomllib
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

import amplifier
from amplifier import cli, compiled, skeleton
from amplifier.controllers import declared, registry
from plugin_site import site  # noqa: F401 (the fixture)

ROOT = Path(__file__).resolve().parent.parent
needs_numba = pytest.mark.skipif(not compiled.available(), reason="numba not installed "
                                 "(pip install numba) or AMPLIFIER_COMPILED=0")
SHORT = ["--set", "simulation.duration=0.05", "--no-plots"]

GOOD = skeleton.render("plug_test")["src/amplifier_plug_test/controller.py"]
"""A plug-in: the skeleton of ``hpa init --controller`` (a flat law, run compiled)."""
GOOD_EP = {"plug_test": "plug_test_law:PlugTest"}

PYTHON_ONLY = '''
import math
from typing import Literal
from amplifier.controllers.base import Controller
from amplifier.schema import Strict, unit

class PyConfig(Strict):
    type: Literal["py_test"]
    rho: float = unit("1", "amplification, unbounded here", default=1.0)
    command: float = unit("1", "the valve command it returns", default=0.0)
    raise_at: float = unit("s", "raise in sample from this time on", default=1e9)
    storage_value: float = unit("J", "what storage() returns", default=0.0)

class Py(Controller):
    name = "py_test"
    description = "a controller sampled in Python"
    Config = PyConfig

    def __init__(self, config, plant, base_dir=None):
        super().__init__(config, plant, base_dir)
        self.rho = config.rho

    def sample(self, m):
        if m.t >= self.config.raise_at:
            raise RuntimeError("the plug-in's own bug")
        return self.config.command

    def storage(self, m):
        return self.config.storage_value
'''


def _run(args, capsys):
    """``(exit code, stdout, stderr)`` of ``hpa ARGS``; stderr without the line that says
    which scenario a bare name ran (docs/reference.md), so the problems are what is left."""
    code = cli.main(list(args))
    out = capsys.readouterr()
    assert "Traceback" not in out.err
    err = "".join(line for line in out.err.splitlines(keepends=True)
                  if not re.match(r"hpa \w+: scenario \S+: (the bundled one |\./)", line))
    return code, out.out, err


def _scenario(tmp_path, controller: str, extra: str = "", name: str = "s") -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text("name: s\nhuman: {model: impedance, motion: {type: sine, amplitude: 0.02, "
                    f"frequency: 1.0, offset: 0.1}}}}\ncontroller: {controller}\n{extra}")
    return path


# ------------------------------------------------------------------ the bundled declaration


def test_the_bundled_controllers_are_the_checkout_declaration():
    table = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"]
    declared_here = table[declared.GROUP]
    assert registry.bundled() == sorted(declared_here)
    assert registry.source() == str(ROOT / "pyproject.toml")
    for name, target in declared_here.items():
        module, _, attr = target.partition(":")
        assert registry.get(name).__module__ == module and registry.get(name).__name__ == attr


def test_another_copys_metadata_is_neither_bundled_nor_a_plugin(site):
    """Stale metadata of an earlier install (a distribution named amplifier that does not
    hold the imported package) changes nothing."""
    site.add("amplifier", {"ghost": "amplifier.controllers.ghost:Ghost",
                           "force_scaling": "elsewhere:Other"}, version="0.0.1")
    assert "ghost" not in registry.names()
    assert registry.problem("force_scaling") is None
    assert registry.bundled() == sorted(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"][
            declared.GROUP])


class _Dist(metadata.Distribution):
    """A distribution whose files are in ``root`` (an installed wheel's layout)."""

    def __init__(self, root: Path, eps: str):
        self.root, self.eps = root, eps

    def read_text(self, filename):
        return {"entry_points.txt": self.eps,
                "METADATA": "Metadata-Version: 2.1\nName: amplifier\nVersion: 9\n"}.get(filename)

    def locate_file(self, path):
        return self.root / path


def test_an_installed_copy_reads_its_own_metadata(tmp_path):
    package = tmp_path / "site" / "amplifier"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("")
    mine = _Dist(tmp_path / "site",
                 "[amplifier.controllers]\nb = amplifier.b:B\na = amplifier.a:A\n")
    other = _Dist(tmp_path / "elsewhere", "[amplifier.controllers]\nz = amplifier.z:Z\n")
    found, where = declared.bundled(package, [other, mine])
    assert sorted(d.name for d in found) == ["a", "b"] and where.endswith("amplifier 9")
    assert all(d.origin == "bundled" for d in found)
    none, why = declared.bundled(package, [other])
    assert none == [] and "pip install" in why and str(package) in why


def test_a_source_tree_of_another_project_is_not_read(tmp_path):
    package = tmp_path / "amplifier"
    package.mkdir()
    (tmp_path / "pyproject.toml").write_text('[project]\nname = "other"\n[project.entry-points.'
                                             '"amplifier.controllers"]\nx = "m:X"\n')
    assert declared.source_tree_table(package) is None
    (tmp_path / "pyproject.toml").write_text("not toml [")
    assert declared.source_tree_table(package) is None


# ------------------------------------------------------------------ a plug-in, everywhere


def test_a_plugin_is_listed_with_its_package(site, capsys):
    site.add("amplifier-plug-test", GOOD_EP, {"plug_test_law": GOOD}, version="2.5")
    code, out, _ = _run(["list"], capsys)
    line = next(x for x in out.splitlines() if x.strip().startswith("plug_test "))
    assert code == 0 and "[plug-in amplifier-plug-test 2.5]" in line and "proportional" in line
    assert registry.names()[:len(registry.bundled())] == registry.bundled()
    assert registry.origin("plug_test") == "plug-in amplifier-plug-test 2.5"


@needs_numba
def test_a_plugin_law_runs_compiled_and_as_in_python(site, monkeypatch):
    """Declared flat functions run inside the compiled loop (``solver.method`` says so)
    and give the commands the same functions give sampled from Python, on both actuators."""
    site.add("amplifier-plug-test", GOOD_EP, {"plug_test_law": GOOD})
    for overrides in ([], ["actuator.type=double_acting", "actuator.rod_diameter=0.016",
                           "valve.configuration=dual_three_way"]):
        s = amplifier.load("paper-sinusoid", overrides + ["simulation.duration=0.2"])
        got = amplifier.simulate(s, "plug_test")
        assert got.solver["method"].endswith("compiled with the controller law"), got.solver
        monkeypatch.setenv("AMPLIFIER_COMPILED", "interval")  # sampled in Python
        ref = amplifier.simulate(s, "plug_test")
        monkeypatch.delenv("AMPLIFIER_COMPILED")
        assert "controller law" not in ref.solver["method"]
        assert got.status == ref.status == "ok"
        # the same arithmetic on the same samples: equal to the last bits the compiler keeps
        np.testing.assert_allclose(got["u"], ref["u"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(got["x"], ref["x"], rtol=1e-9, atol=1e-12)


def test_a_plugin_works_in_every_field_and_option(site, tmp_path, capsys, monkeypatch):
    """``controller:``, ``controllers:``, ``--controller``, ``--controllers``, ``--set
    controller.*``, a sweep's ``--vary controller.*``, a wrapper's ``inner:``, the API."""
    monkeypatch.setenv("AMPLIFIER_COMPILED", "0")  # the same loop, interpreted: no compile
    site.add("amplifier-plug-test", GOOD_EP, {"plug_test_law": GOOD})
    path = _scenario(tmp_path, "{type: plug_test, gain: 0.02}",
                     "controllers: [{type: closed}, {type: plug_test},"
                     " {type: energy_tank, inner: {type: plug_test}}]\n")
    code, out, err = _run(["run", str(path), "--out", str(tmp_path / "r1"), *SHORT], capsys)
    assert code in (0, 1), err
    report = json.loads((tmp_path / "r1" / "report.json").read_text())
    assert report["controller"] == "plug_test" and report["status"] == "ok"
    assert json.loads((tmp_path / "r1" / "report.json").read_text())["storages"]
    scenario_as_run = (tmp_path / "r1" / "scenario.yaml").read_text()
    assert "plug_test" in scenario_as_run and "gain: 0.02" in scenario_as_run
    code, _, err = _run(["run", "paper-sinusoid", "--controller", "plug_test", "--out",
                         str(tmp_path / "r2"), "--set", "controller.gain=0.03", *SHORT], capsys)
    assert code in (0, 1), err
    doc = (tmp_path / "r2" / "scenario.yaml").read_text()
    assert "type: plug_test" in doc and "gain: 0.03" in doc
    code, _, err = _run(["compare", str(path), "--out", str(tmp_path / "c"), "--set",
                         "simulation.duration=0.05", "--no-progress", "--jobs", "1"], capsys)
    assert code == 0, err
    rows = json.loads((tmp_path / "c" / "comparison.json").read_text())["controllers"]
    assert [r["type"] for r in rows] == ["closed", "plug_test", "energy_tank"]
    assert all(r["status"] == "ok" for r in rows) and rows[2]["inner"] == "plug_test"
    code, _, err = _run(["compare", "paper-sinusoid", "--controllers", "force_scaling,plug_test",
                         "--out", str(tmp_path / "c2"), "--set", "simulation.duration=0.05",
                         "--no-progress", "--jobs", "1"], capsys)
    assert code == 0, err
    code, _, err = _run(["sweep", str(path), "--vary", "controller.gain=0.01,0.02",
                         "--duration", "0.05", "--no-progress", "--jobs", "1", "--out",
                         str(tmp_path / "sw")], capsys)
    assert code == 0, err
    lines = (tmp_path / "sw" / "results.csv").read_text().splitlines()
    assert len(lines) == 3 and all(",plug_test,ok," in line for line in lines[1:])
    code, _, err = _run(["worst", str(path), "--vary", "controller.gain=0.01:0.03",
                         "--budget", "3", "--duration", "0.05", "--no-progress", "--jobs", "1",
                         "--out", str(tmp_path / "w")], capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / "w" / "worst.json").read_text())
    assert doc["evaluations"] >= 1 and "plug_test" in (tmp_path / "w" / "worst.yaml").read_text()
    traj = amplifier.simulate(amplifier.load(path), {"type": "passivity_observer",
                                                     "inner": {"type": "plug_test"}})
    assert traj.status == "ok"


def test_plugin_configs_get_the_bundled_messages(site, tmp_path):
    """The scenario validates a plug-in's keys with the bundled controllers' messages, the
    bound on rho included for a plug-in that leaves it unbounded."""
    site.add("amplifier-plug-test", {**GOOD_EP, "py_test": "py_test_mod:Py"},
             {"plug_test_law": GOOD, "py_test_mod": PYTHON_ONLY})
    cases = {"{type: plug_test, gain: -1}": "controller.gain: must be > 0 1/N, got -1",
             "{type: plug_test, rho: -1}": "controller.rho: must be >= 0, got -1",
             "{type: py_test, rho: -1}": "controller.rho: must be >= 0, got -1",
             "{type: force_scaling, rho: -1}": "controller.rho: must be >= 0, got -1",
             "{type: plug_test, gian: 1}": "controller.gian: unknown key; did you mean 'gain'?",
             "{type: energy_tank, inner: {type: plug_test, gain: 0}}":
                 "controller.inner.gain: must be > 0, got 0",
             "{type: energy_tank, inner: {type: force_scaling, pressure_gain: 0}}":
                 "controller.inner.pressure_gain: must be > 0, got 0"}
    for text, message in cases.items():
        with pytest.raises(amplifier.ScenarioError) as info:
            amplifier.load(_scenario(tmp_path, text))
        assert any(line.endswith(message) for line in info.value.problems), (text, info.value)


def test_register_controller_in_a_notebook(tmp_path, monkeypatch):
    monkeypatch.setenv("AMPLIFIER_COMPILED", "0")
    namespace: dict = {}
    exec(compile(PYTHON_ONLY.replace('"py_test"', '"nb_test"'), "<cell>", "exec",
                 dont_inherit=True), namespace)  # a cell: no __future__ of this module
    cls = namespace["Py"]
    try:
        assert amplifier.register_controller(cls) is cls
        assert registry.origin("nb_test") == "registered"
        traj = amplifier.simulate(amplifier.load(_scenario(tmp_path, "{type: closed}"),
                                                 ["simulation.duration=0.05"]),
                                  {"type": "nb_test", "command": 0.1})
        assert traj.status == "ok" and np.all(traj["u"][1:] == 0.1)
        again = type("Py", (cls,), {})
        amplifier.register_controller(again)  # a cell run again: replaced
        assert registry.get("nb_test") is again
    finally:
        registry.unregister("nb_test")
    assert "nb_test" not in registry.names()
    bundled = type("Clash", (cls,), {"name": "closed"})
    with pytest.raises(ValueError, match="'closed'"):
        amplifier.register_controller(bundled)
    with pytest.raises(TypeError):
        amplifier.register_controller(object)


# ------------------------------------------------------------------ bad plug-ins

def _replaced(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new)


def _at_t(source: str, command: str) -> str:
    """The law of ``source`` with its command replaced by ``command`` (``m[M_T]`` the time)."""
    source = _replaced(source, "import C_U,", "import M_T, C_U,")
    return _replaced(source, "cmd[C_U] = protocol.clip(k[K_GAIN] * (ref - force))",
                     f"cmd[C_U] = {command}")


NO_UNIT = _replaced(GOOD, 'gain: float = unit("1/N", "valve command per N of force error", '
                       'default=0.01, gt=0.0,\n                       allow_inf_nan=False)',
                    "gain: float = 0.01")
BAD_DEFAULT = _replaced(GOOD, "default=0.01, gt=0.0", "default=-0.01, gt=0.0")
FOREVER = _replaced(GOOD, 'default=0.01, gt=0.0,\n                       allow_inf_nan=False)',
                   'default=float("inf"), gt=0.0, allow_inf_nan=True)')
"""A default that validates but not after the run folder's dump (inf is written null)."""
LOOSE = _replaced(_replaced(GOOD, "(Strict)", "(BaseModel)"),
                  "from amplifier.schema import Strict, unit",
                  "from amplifier.schema import unit\nfrom pydantic import BaseModel")


@pytest.mark.parametrize("source,problem", [
    ("raise ImportError('needs a missing package')", "fails to import: ImportError: needs a "
                                                     "missing package"),
    (NO_UNIT, "its Config field 'gain' declares no unit"),
    (BAD_DEFAULT, "its Config's defaults do not validate: gain: must be > 0 1/N, got -0.01"),
    (LOOSE, "its Config accepts unknown keys"),
    (FOREVER, "its Config's defaults do not validate: gain: expected a number, got null"),
    (_replaced(GOOD, 'name = "plug_test"', 'name = "other"'), "its class's name is 'other'"),
], ids=["import", "unit", "default", "extra-keys", "infinite-default", "name"])
def test_a_broken_plugin_is_one_line_and_exit_2(site, tmp_path, capsys, source, problem):
    site.add("amplifier-plug-test", GOOD_EP, {"plug_test_law": source})
    code, out, _ = _run(["list"], capsys)
    lines = [x for x in out.splitlines() if x.strip().startswith("plug_test ")]
    assert code == 0 and len(lines) == 1 and "not usable" in lines[0] and problem in lines[0]
    assert "amplifier-plug-test 1.0" in lines[0] and "plug_test_law:PlugTest" in lines[0]
    path = _scenario(tmp_path, "{type: plug_test}")
    for args in (["run", str(path)], ["validate", str(path)],
                 ["run", "paper-sinusoid", "--controller", "plug_test"],
                 ["compare", "paper-sinusoid", "--controllers", "closed,plug_test"]):
        code, _, err = _run(args + ["--out", str(tmp_path / "never")] if args[0] != "validate"
                            else args, capsys)
        assert code == 2 and len(err.strip().splitlines()) == 1, (args, err)
        assert problem in err and "plug_test" in err
    assert not (tmp_path / "never").exists()
    with pytest.raises(amplifier.ScenarioError, match="plug_test"):
        amplifier.load(path)
    assert registry.problem("closed") is None  # the others are unaffected


def test_a_clash_with_a_bundled_name_shadows_neither(site, tmp_path, capsys):
    site.add("amplifier-clash", {"force_scaling": "plug_test_law:PlugTest"},
             {"plug_test_law": GOOD})
    code, out, _ = _run(["list"], capsys)
    line = next(x for x in out.splitlines() if x.strip().startswith("force_scaling "))
    assert code == 0 and "not usable" in line and "amplifier-clash 1.0" in line
    code, _, err = _run(["run", "paper-sinusoid", "--out", str(tmp_path / "r")], capsys)
    lines = err.strip().splitlines()  # one per field that names it (controller, controllers)
    assert code == 2 and lines and all("amplifier-clash" in x and "force_scaling" in x
                                       for x in lines)
    assert registry.problem("pi_force") is None


def test_two_plugins_with_one_name(site, capsys):
    site.add("amplifier-one", GOOD_EP, {"plug_test_law": GOOD})
    site.add("amplifier-two", GOOD_EP)
    problem = registry.problem("plug_test")
    assert "amplifier-one 1.0" in problem and "amplifier-two 1.0" in problem


@pytest.mark.parametrize("value,reason", [("math.nan", "non-finite command"),
                                          ("1.5", "u = 1.5 at t =")])
def test_a_law_returning_nan_or_out_of_range_fails_its_run(site, tmp_path, capsys, monkeypatch,
                                                           value, reason):
    """Never clamped, never a crash: the run fails (exit 3) with the reason."""
    monkeypatch.setenv("AMPLIFIER_COMPILED", "0")
    bad = _at_t(GOOD, f"{value} if m[M_T] > 0.02 else 0.0").replace(
        "import sys", "import math\nimport sys")
    site.add("amplifier-plug-test", GOOD_EP, {"plug_test_law": bad})
    code, _, err = _run(["run", "paper-sinusoid", "--controller", "plug_test", "--out",
                         str(tmp_path / "r"), *SHORT], capsys)
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    assert code == 3 and report["status"] == "failed" and reason in report["reason"]
    assert 0.02 <= float(report["reason"].split("t = ")[1].split()[0]) <= 0.03


@needs_numba
def test_an_edited_law_compiles_again_and_its_bad_command_is_refused(site):
    """The same module edited (a reload in a notebook) is compiled anew, never loaded from
    the disk cache of its earlier source; the compiled loop refuses a command out of range."""
    s = amplifier.load("paper-sinusoid", ["simulation.duration=0.05"])
    site.add("amplifier-plug-test", GOOD_EP, {"plug_test_law": GOOD})
    assert amplifier.simulate(s, "plug_test").status == "ok"
    site.edit("plug_test_law", _at_t(GOOD, "-2.0 if m[M_T] > 0.02 else 0.0"))
    traj = amplifier.simulate(s, "plug_test")
    assert traj.solver["method"].endswith("compiled with the controller law")
    assert traj.status == "failed" and "u = -2 at t = 0.021 s" in traj.reason
    assert np.all(np.abs(traj["u"]) <= 1.0)


@needs_numba
def test_a_law_that_does_not_compile_is_one_line(site, tmp_path, capsys):
    bad = _replaced(GOOD, "st[S_REF] = ref\n", "st[S_REF] = ref\n    print_it = undefined_name\n")
    site.add("amplifier-plug-test", GOOD_EP, {"plug_test_law": bad})
    code, _, err = _run(["run", "paper-sinusoid", "--controller", "plug_test", "--out",
                         str(tmp_path / "r"), *SHORT], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "does not compile with numba" in err and "undefined_name" in err
    assert "amplifier-plug-test" in err and not (tmp_path / "r").exists()


def test_python_code_that_raises_fails_the_run(site, tmp_path, capsys):
    site.add("amplifier-py", {"py_test": "py_test_mod:Py"}, {"py_test_mod": PYTHON_ONLY})
    path = _scenario(tmp_path, "{type: py_test, raise_at: 0.03}")
    code, _, err = _run(["run", str(path), "--out", str(tmp_path / "r"), *SHORT], capsys)
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    assert code == 3 and report["status"] == "failed"
    assert report["reason"] == ("controller 'py_test' raised RuntimeError in its sample at "
                                "t = 0.03 s: the plug-in's own bug")


def test_a_negative_storage_voids_the_verdict(site, tmp_path, capsys):
    site.add("amplifier-py", {"py_test": "py_test_mod:Py"}, {"py_test_mod": PYTHON_ONLY})
    path = _scenario(tmp_path, "{type: py_test, storage_value: -5.0}")
    code, _, err = _run(["run", str(path), "--out", str(tmp_path / "r"), *SHORT], capsys)
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    assert report["status"] == "ok" and report["trusted"] is False
    assert "S_controller went negative (-5 J)" in report["trust_reason"]
    assert "not trusted" in (tmp_path / "r" / "report.md").read_text()
    ok = _scenario(tmp_path, "{type: py_test, storage_value: 3.0}", name="ok")
    _run(["run", str(ok), "--out", str(tmp_path / "r2"), *SHORT], capsys)
    assert json.loads((tmp_path / "r2" / "report.json").read_text())["trust_reason"] is None
    table = amplifier.sweep(path, {"controller.command": [0.0, 0.1]}, duration=0.05)
    assert [r["status"] for r in table.rows] == ["ok", "ok"]
    assert all("S_controller went negative (-5 J)" in r["reason"] for r in table.rows)


def test_a_built_controller_with_a_bad_rho_is_refused(site, tmp_path, capsys):
    bad = _replaced(PYTHON_ONLY, "self.rho = config.rho", "self.rho = math.nan")
    site.add("amplifier-py", {"py_test": "py_test_mod:Py"}, {"py_test_mod": bad})
    path = _scenario(tmp_path, "{type: py_test}",
                     "controllers: [{type: closed}, {type: py_test}]\n")
    code, _, err = _run(["run", str(path), "--out", str(tmp_path / "r"), *SHORT], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "its rho is nan: must be a finite number >= 0" in err
    code, _, err = _run(["compare", str(path), "--out", str(tmp_path / "c"), "--jobs", "2",
                         "--set", "simulation.duration=0.05", "--no-progress"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1, err  # raised in a worker
    assert "its rho is nan" in err and not (tmp_path / "c").exists()


def test_a_controller_refused_at_build_waits_for_no_compile(site, tmp_path, capsys,
                                                            monkeypatch):
    """The controller is built before the kernels are compiled or loaded: on a cold cache
    its refusal comes at once, without the compile notice or 20-40 s of compiling."""
    bad = _replaced(PYTHON_ONLY, "self.rho = config.rho", "self.rho = math.nan")
    site.add("amplifier-py", {"py_test": "py_test_mod:Py"}, {"py_test_mod": bad})
    path = _scenario(tmp_path, "{type: py_test}")

    def no_compile(*args, **kwargs):
        raise AssertionError("compiled before the controller was built")

    monkeypatch.setattr(compiled, "warmup", no_compile)
    code, _, err = _run(["run", str(path), "--out", str(tmp_path / "r"), *SHORT], capsys)
    assert code == 2 and "its rho is nan" in err and len(err.strip().splitlines()) == 1, err


def test_a_plugin_is_imported_only_once_its_name_is_used(site, tmp_path):
    """A scenario never names a module: a plug-in's code runs once its name is used (or
    listed), and a plug-in that exits on import is a problem, not the end of the process."""
    marker = tmp_path / "imported"
    site.add("amplifier-plug-test", GOOD_EP,
             {"plug_test_law": f"open({str(marker)!r}, 'w').close()\nraise SystemExit(99)"})
    assert "plug_test" in registry.names()
    amplifier.load("paper-sinusoid")
    assert not marker.exists()
    assert "fails to import: SystemExit: 99" in registry.problem("plug_test")
    assert marker.exists()
