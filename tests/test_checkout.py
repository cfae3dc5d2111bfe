"""The tests exercise this checkout, not an installed copy (issue 22, item 2).

An edit is what the tests see: in this process (pytest's ``pythonpath``), and in the
subprocesses that tests start (``python -m amplifier``, the ``hpa`` script), which rely on
the README's editable install (``pip install -e ".[test]"``). A plain ``pip install .``
into the test venv fails here, saying what to do, instead of testing a stale copy.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import amplifier

ROOT = Path(__file__).resolve().parent.parent
HINT = 'the tests need the checkout installed editable: pip install -e ".[test]"'
PROBE = "import amplifier; print(amplifier.__file__)"


def _env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


def test_this_process_imports_the_checkout():
    assert Path(amplifier.__file__).resolve().is_relative_to(ROOT), amplifier.__file__


def test_a_subprocess_imports_the_checkout(tmp_path):
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=tmp_path, env=_env(),
                         capture_output=True, text=True, timeout=120, check=True).stdout
    assert Path(out.strip()).resolve().is_relative_to(ROOT), f"{out.strip()}: {HINT}"


def test_the_hpa_script_imports_the_checkout(tmp_path):
    script = shutil.which("hpa", path=str(Path(sys.executable).parent))
    assert script is not None, f"no hpa beside {sys.executable}: {HINT}"
    shebang = Path(script).read_text(encoding="utf-8", errors="replace").splitlines()[0]
    python = shebang.removeprefix("#!").strip().split()[0]
    out = subprocess.run([python, "-c", PROBE], cwd=tmp_path, env=_env(),
                         capture_output=True, text=True, timeout=120, check=True).stdout
    assert Path(out.strip()).resolve().is_relative_to(ROOT), f"{out.strip()}: {HINT}"
