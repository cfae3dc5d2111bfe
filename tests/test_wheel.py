"""The built wheel works outside a clone (issue 13; docs/reference.md: bundled scenarios are
package data, ``hpa paper`` runs from any folder).

The wheel is built from a copy of this source tree, installed with its dependencies into
a fresh virtual environment, and every command runs there from an empty folder, so
nothing can come from the checkout: ``amplifier`` is imported from the venv, the
scenarios are the wheel's own. Short durations keep it to a minute or two after the
install. Marked ``wheel``: plain ``pytest`` skips it, ``pytest --wheel tests/test_wheel.py``
(``.ci/run``) runs it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.wheel

ROOT = Path(__file__).resolve().parent.parent
TIMEOUT = 600  # s, per subprocess: generous for a cold pip cache on a slow machine
JUNK = (".git", ".venv", "build", "dist", "*.egg-info", "runs", "__pycache__", ".hypothesis",
        ".pytest_cache")
BUNDLED = sorted(p.stem for p in (ROOT / "amplifier" / "scenarios").glob("*.yaml"))
"""The checkout's bundled scenarios: the wheel must carry every one of them."""


class Venv:
    """A virtual environment with the wheel installed; runs its ``hpa`` and ``python``."""

    def __init__(self, root: Path):
        self.root = root
        self.bin = root / ("Scripts" if os.name == "nt" else "bin")
        self.env = {k: v for k, v in os.environ.items()
                    if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP")}
        self.env["VIRTUAL_ENV"] = str(root)
        self.env["PATH"] = f"{self.bin}{os.pathsep}{self.env.get('PATH', '')}"

    def __call__(self, program: str, *args: str, cwd: Path, **env: str
                 ) -> subprocess.CompletedProcess:
        exe = shutil.which(program, path=str(self.bin))
        assert exe is not None and Path(exe).parent == self.bin, f"no {program} in {self.bin}"
        return subprocess.run([exe, *args], cwd=cwd, env={**self.env, **env},
                              capture_output=True, text=True, timeout=TIMEOUT)


def _check(proc: subprocess.CompletedProcess, *codes: int) -> subprocess.CompletedProcess:
    assert proc.returncode in (codes or (0,)), (
        f"{proc.args} exited {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}")
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc


@pytest.fixture(scope="module")
def venv(tmp_path_factory) -> Venv:
    """Build the wheel from a copy of the tree and install it into a new venv."""
    work = tmp_path_factory.mktemp("wheel")
    src = work / "src"
    shutil.copytree(ROOT, src, symlinks=True, ignore=shutil.ignore_patterns(*JUNK))
    dist = work / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist),
                    str(src)], check=True, timeout=TIMEOUT, cwd=work)
    (wheel,) = dist.glob("amplifier-*.whl")
    subprocess.run([sys.executable, "-m", "venv", str(work / "venv")], check=True, timeout=TIMEOUT)
    v = Venv(work / "venv")
    v.wheel = wheel
    _check(v("python", "-m", "pip", "install", "-q", "--upgrade", "pip", cwd=work))
    _check(v("python", "-m", "pip", "install", "-q", str(wheel), cwd=work))
    return v


@pytest.fixture
def empty(tmp_path) -> Path:
    """An empty folder outside the checkout to run in."""
    folder = tmp_path / "empty"
    folder.mkdir()
    return folder


def test_the_package_comes_from_the_venv(venv, empty):
    out = _check(venv("python", "-c", "import amplifier, amplifier.bundled as b; "
                      "print(amplifier.__file__); print(b.folder())", cwd=empty)).stdout
    module, folder = (Path(line) for line in out.splitlines())
    assert module.is_relative_to(venv.root) and folder.is_relative_to(venv.root)
    assert not module.is_relative_to(ROOT)
    assert sorted(p.stem for p in folder.glob("*.yaml")) == BUNDLED


def test_the_bundled_controllers_come_from_the_wheels_metadata(venv, empty):
    """Outside a source tree the bundled controllers are the installed distribution's entry
    points: the checkout's pyproject.toml declaration, name for name."""
    import tomllib

    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"][
        "amplifier.controllers"]
    out = _check(venv("python", "-c", "from amplifier.controllers import registry as r; "
                      "print(r.source()); print(' '.join(r.bundled()))", cwd=empty)).stdout
    source, names = out.splitlines()
    assert source.startswith("the installed distribution amplifier ")
    assert names.split() == sorted(declared)
    listed = _check(venv("hpa", "list", cwd=empty)).stdout
    assert all(f"  {name} " in listed for name in declared) and "not usable" not in listed


def test_the_example_plugin_installs_beside_the_wheel(venv, empty):
    """``pip install ./examples/admittance`` into the wheel's venv: listed by ``hpa list``,
    compiled in ``hpa compare`` beside a bundled controller."""
    _check(venv("python", "-m", "pip", "install", "-q", str(ROOT / "examples" / "admittance"),
                cwd=empty))
    listed = _check(venv("hpa", "list", cwd=empty)).stdout
    assert "[plug-in amplifier-admittance 0.1.0]" in listed
    _check(venv("hpa", "compare", "paper-sinusoid", "--controllers", "force_scaling,admittance",
                "--set", "simulation.duration=0.3", "--no-progress", "--out", "c", cwd=empty))
    report = json.loads((empty / "c" / "admittance" / "report.json").read_text())
    assert report["status"] == "ok"
    assert report["solver"]["method"].endswith("compiled with the controller law")


def test_pip_show_names_the_license(venv, empty):
    out = _check(venv("python", "-m", "pip", "show", "amplifier", cwd=empty)).stdout
    assert any(line.startswith("License") and "BSD-3-Clause" in line for line in out.splitlines())
    files = _check(venv("python", "-m", "pip", "show", "-f", "amplifier", cwd=empty)).stdout
    assert "LICENSE" in files


def test_scenarios_and_init(venv, empty):
    lines = _check(venv("hpa", "scenarios", cwd=empty)).stdout.splitlines()
    assert [line.split()[0] for line in lines] == BUNDLED
    assert all(len(line.split()) > 2 for line in lines)
    _check(venv("hpa", "init", "paper-sinusoid", cwd=empty))
    assert (empty / "paper-sinusoid.yaml").read_text().count("name: paper-sinusoid") == 1
    again = _check(venv("hpa", "init", "paper-sinusoid", cwd=empty), 2)
    assert "exists" in again.stderr
    unknown = _check(venv("hpa", "init", "nope", cwd=empty), 2)
    assert all(n in unknown.stderr for n in BUNDLED)
    ran = _check(venv("hpa", "run", "paper-sinusoid.yaml", "--set", "simulation.duration=0.3",
                      "--no-plots", cwd=empty))
    folder = _run_folder(ran.stdout, empty)
    assert folder == empty / "runs" / "paper-sinusoid" / "force_scaling"  # runs/<name>/<controller>
    assert json.loads((folder / "report.json").read_text())["passive"]


def _run_folder(stdout: str, cwd: Path) -> Path:
    """The folder ``hpa run`` says it wrote (its ``run folder: DIR`` line)."""
    lines = [line for line in stdout.splitlines() if line.startswith("run folder: ")]
    assert len(lines) == 1, stdout
    return cwd / lines[0].removeprefix("run folder: ")


def test_run_a_bundled_name(venv, empty):
    proc = _check(venv("hpa", "run", "wall-contact", "--set", "simulation.duration=0.3",
                       cwd=empty), 0, 1)
    folder = _run_folder(proc.stdout, empty)
    assert folder.parent == empty / "runs" / "wall-contact"
    report = json.loads((folder / "report.json").read_text())
    assert report["scenario"] == "wall-contact" and report["status"] == "ok"
    assert folder.name == report["controller"]
    assert proc.returncode == (0 if report["passive"] else 1)
    assert list(folder.glob("*.png"))


def test_paper_fast(venv, empty):
    _check(venv("hpa", "paper", "--fast", cwd=empty))
    assert (empty / "runs" / "paper" / "index.md").is_file()
    assert list((empty / "runs" / "paper").glob("*.png"))


def test_worst_with_the_default_jobs(venv, empty):
    proc = _check(venv("hpa", "worst", "wall-contact", "--vary", "human.damping=0:200",
                       "--budget", "6", "--duration", "0.2", "--no-progress", "--out", "w",
                       cwd=empty), 0, 1)
    doc = json.loads((empty / "w" / "worst.json").read_text())
    assert 0 < doc["evaluations"] <= 6
    assert proc.returncode == 0  # ran, whatever the verdict
    assert (empty / "w" / "worst.yaml").is_file()


def test_compare(venv, empty):
    _check(venv("hpa", "compare", "human-lets-go", "--set", "simulation.duration=0.3",
                "--out", "c", cwd=empty))
    doc = json.loads((empty / "c" / "comparison.json").read_text())
    assert doc["scenario"] == "human-lets-go" and len(doc["controllers"]) >= 2


def test_sweep(venv, empty):
    _check(venv("hpa", "sweep", "paper-sinusoid", "--vary", "environment.0.mass=5:15:lin:3",
                "--duration", "0.2", "--no-progress", "--out", "s", cwd=empty))
    rows = (empty / "s" / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 3


def test_linear(venv, empty):
    _check(venv("hpa", "linear", "paper-sinusoid", "--frequencies", "1",
                "--set", "simulation.duration=0.5", "--out", "l", cwd=empty))
    assert any((empty / "l").iterdir())


def test_the_wheel_installs_one_top_level_package(venv):
    import zipfile

    names = zipfile.ZipFile(venv.wheel).namelist()
    tops = {n.split("/", 1)[0] for n in names if not n.split("/", 1)[0].endswith(".dist-info")}
    assert tops == {"amplifier"}, tops
    assert any(n.startswith("amplifier/controllers/") for n in names)


NOTEBOOK = """
import amplifier
s = amplifier.load("paper-sinusoid", {"simulation.duration": 0.05})
traj = amplifier.simulate(s)
verdict = amplifier.judge(traj)
print(traj.status, verdict.passive, traj.solver["wall_time"])
"""


@pytest.fixture(scope="module")
def cold_runs(venv, tmp_path_factory):
    """The notebook run twice from a folder with a ``controllers`` package of its own (a
    distribution of that name exists on the package index), on an empty user cache folder
    (``$XDG_CACHE_HOME``, no ``$NUMBA_CACHE_DIR``): the first run compiles, about a minute
    and a half, so the two tests below share it."""
    empty = tmp_path_factory.mktemp("notebook")
    own = empty / "controllers"
    own.mkdir()
    (own / "__init__.py").write_text("raise ImportError('the folder\'s own controllers package')\n")
    (own / "base.py").write_text("raise ImportError('the folder\'s own controllers.base')\n")
    (empty / "notebook.py").write_text(NOTEBOOK)
    cache = tmp_path_factory.mktemp("xdg-cache")
    env = {"XDG_CACHE_HOME": str(cache), "NUMBA_CACHE_DIR": ""}
    first = _check(venv("python", "notebook.py", cwd=empty, **env))
    again = _check(venv("python", "notebook.py", cwd=empty, **env))
    return first, again, cache


def test_simulate_beside_a_foreign_controllers_package(cold_runs):
    """The folder's own ``controllers`` package does not shadow the amplifier's; the first
    run on an empty compile cache says it compiles, the next does not."""
    first, again, _ = cold_runs
    assert first.stdout.split()[:2] == ["ok", "True"]
    assert "compiling the simulator's core" in first.stderr
    assert again.stdout.split()[:2] == ["ok", "True"] and "compiling" not in again.stderr


def test_a_run_leaves_nothing_in_the_installed_package(venv, empty, cold_runs):
    """The compile cache goes to the user's cache folder: after the runs, the installed
    package folder holds exactly the files pip recorded, so ``pip uninstall`` leaves no
    folder behind (one holding only a cache would be a namespace package shadowing a later
    editable install: ``import amplifier`` without its ``__init__``)."""
    *_, cache = cold_runs
    assert any((cache / "amplifier" / "numba").iterdir())
    out = _check(venv("python", "-c", "import amplifier, pathlib; "
                      "print(pathlib.Path(amplifier.__file__).parent)", cwd=empty)).stdout
    package = Path(out.strip())
    (record,) = package.parent.glob("amplifier-*.dist-info/RECORD")
    recorded = {(package.parent / line.split(",")[0]).resolve()
                for line in record.read_text().splitlines() if line}
    present = {p.resolve() for p in package.rglob("*") if p.is_file()}
    assert present <= recorded, sorted(str(p) for p in present - recorded)[:5]
