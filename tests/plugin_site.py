"""Installed plug-ins for the tests, without pip: distributions written into a folder on
``sys.path`` (a ``NAME-VERSION.dist-info`` with ``METADATA`` and ``entry_points.txt``,
beside the modules), exactly what ``importlib.metadata`` reads for an installed wheel.

``from plugin_site import site`` gives the fixture; ``site.add(dist, entry_points,
modules)`` installs one, ``site.env()`` the environment of a subprocess that sees them.
The registry reads the declarations again before and after each test.
"""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path

import pytest

from amplifier.controllers import registry


class Site:
    """A folder of installed distributions, first on ``sys.path``."""

    def __init__(self, root: Path):
        self.root = root
        self.modules: list[str] = []

    def add(self, dist: str, entry_points: dict[str, str], modules: dict[str, str] | None = None,
            version: str = "1.0", name: str | None = None) -> None:
        """Install distribution ``dist`` declaring ``entry_points`` (controller name ->
        ``module:Class``) in the group ``amplifier.controllers``, with ``modules``
        (module name -> source) beside it; ``name`` overrides its metadata's Name."""
        info = self.root / f"{dist.replace('-', '_')}-{version}.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name or dist}\n"
                                       f"Version: {version}\n")
        lines = "".join(f"{n} = {v}\n" for n, v in entry_points.items())
        (info / "entry_points.txt").write_text(f"[amplifier.controllers]\n{lines}")
        for module, source in (modules or {}).items():
            (self.root / f"{module}.py").write_text(source)
            self.modules.append(module)
        importlib.invalidate_caches()
        registry.refresh()

    def edit(self, module: str, source: str) -> None:
        """Rewrite ``module`` (installed before) as ``source`` and forget the imported one:
        the next use imports the edited code, as after a reload."""
        (self.root / f"{module}.py").write_text(source)
        sys.modules.pop(module, None)
        importlib.invalidate_caches()
        registry.refresh()

    def env(self) -> dict[str, str]:
        """The environment of a subprocess that sees this site (and the checkout)."""
        root = str(Path(__file__).resolve().parent.parent)
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(self.root), root])
        return env


@pytest.fixture
def site(tmp_path, monkeypatch):
    """A :class:`Site` on ``sys.path`` for one test; its modules are forgotten after it."""
    root = tmp_path / "site-packages"
    root.mkdir()
    monkeypatch.syspath_prepend(str(root))
    s = Site(root)
    registry.refresh()
    yield s
    for module in s.modules:
        sys.modules.pop(module, None)
    monkeypatch.undo()
    registry.refresh()
