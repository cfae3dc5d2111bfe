"""The controller plug-in package ``hpa init --controller NAME DIR`` writes to start from.

A package of its own (docs/writing-controllers.md): ``pyproject.toml`` with the entry point
that registers the controller, ``src/<package>/controller.py`` with a working controller
(proportional force control, its law as flat functions that run compiled, on either
actuator), a test, a README. ``pip install DIR`` installs it; ``pytest DIR/tests`` passes.
The files are :data:`FILES`, templates over ``$name`` (the controller's name), ``$Class``
(its class) and ``$package`` (the import name, ``amplifier_<name>``).
"""

from __future__ import annotations

import keyword
import re
from pathlib import Path
from string import Template

NAME = re.compile(r"^[a-z][a-z0-9_]{0,62}$")
"""A controller name of a skeleton: a lower-case Python identifier (it names the module)."""

PYPROJECT = '''\
[build-system]
requires = ["setuptools>=61"]
build-backend = "setuptools.build_meta"

[project]
name = "amplifier-$dist"
version = "0.1.0"
description = "The $name controller for the amplifier simulator"
readme = "README.md"
requires-python = ">=3.11"
dependencies = ["amplifier"]

[project.optional-dependencies]
test = ["pytest>=7"]

# the line that makes the controller exist for amplifier: name = "module:Class"
[project.entry-points."amplifier.controllers"]
$name = "$package.controller:$Class"

[tool.setuptools.packages.find]
where = ["src"]
'''

CONTROLLER = '''\
"""``$name``: proportional force control, u = gain (Fa* - Fa), saturated to [-1, 1].

Fa* is the amplification law of the project's docs/physics.md §6; Fa the measured actuator
force (§5, §10). The law is a flat function over arrays (amplifier.controllers.protocol), so
the simulator compiles it into its loop; Controller.sample runs the same function.
"""

from __future__ import annotations

import sys
from typing import Literal

import numpy as np

from amplifier.controllers import base, protocol
from amplifier.controllers.base import Controller, PlantInfo
from amplifier.controllers.signals import C_U, M_FE, M_FH, M_P, M_P2
from amplifier.schema import Strict, unit

# the law's numbers k: the common ones (base.K_*), then its own; its state st
K_GAIN, K_A2, K_DOUBLE = range(base.N_COMMON, base.N_COMMON + 3)
N_K = base.N_COMMON + 3
S_REF = 0
N_S = 1


def sample(k, st, m, cmd) -> None:
    """The control sample: the command ``cmd[C_U]`` from the measurement ``m``."""
    ref = base.amplified_force(k[base.K_MP], k[base.K_MV], k[base.K_RHO], m[M_FH], m[M_FE])
    force = m[M_P] * k[base.K_A1] - k[base.K_PATM] * k[base.K_AP]  # N, §5
    if k[K_DOUBLE] != 0.0:
        force -= m[M_P2] * k[K_A2]  # the rod side, §10
    st[S_REF] = ref
    cmd[C_U] = protocol.clip(k[K_GAIN] * (ref - force))


def reference(k, st) -> float:
    """The force reference Fa* N of the last sample (the run's Fa_ref column)."""
    return st[S_REF]


class ${Class}Config(Strict):
    """The scenario keys of ``$name``."""

    type: Literal["$name"]
    rho: float = unit("1", "force amplification: the machine adds rho times the human force",
                      default=4.0, ge=0.0, allow_inf_nan=False)
    gain: float = unit("1/N", "valve command per N of force error", default=0.01, gt=0.0,
                       allow_inf_nan=False)


class $Class(protocol.FlatController, Controller):
    """Proportional force control."""

    name = "$name"
    description = "proportional force control u = gain (Fa* - Fa), no model"
    Config = ${Class}Config
    law = sys.modules[__name__]

    def __init__(self, config: ${Class}Config, plant: PlantInfo, base_dir=None):
        super().__init__(config, plant, base_dir)
        self.rho = config.rho
        k = base.law_numbers(N_K, plant, config.rho, 0.0)
        k[K_GAIN], k[K_A2], k[K_DOUBLE] = config.gain, plant.A2, float(plant.double)
        self.law_numbers = k
        self.law_state = np.zeros(N_S)

    def flat_law(self) -> protocol.FlatLaw:
        """This module's law over law_numbers and law_state: run compiled."""
        return protocol.FlatLaw.of(self, self.law)

    def sample(self, m) -> float:
        u = self.run_law(m)
        self.force_reference = float(self.law_state[S_REF])
        return u
'''

INIT = '''\
"""The $name controller for the amplifier simulator (entry point: pyproject.toml)."""

from $package.controller import $Class, ${Class}Config

__all__ = ["$Class", "${Class}Config"]
'''

TEST = '''\
"""$name as installed: found by its entry point, valid in a scenario, run compiled."""

import math

import numpy as np
import pytest

import amplifier
from amplifier import compiled
from amplifier.controllers import registry


def test_the_entry_point_registers_it():
    assert "$name" in registry.names()
    assert registry.problem("$name") is None


@pytest.mark.parametrize("overrides", [[], ["actuator.type=double_acting",
                                            "actuator.rod_diameter=0.016",
                                            "valve.configuration=five_three"]])
def test_a_short_run(overrides):
    s = amplifier.load("paper-sinusoid", overrides + ["simulation.duration=0.2"])
    traj = amplifier.simulate(s, {"type": "$name"})
    assert traj.status == "ok", traj.reason
    assert np.all(np.abs(traj.columns["u"]) <= 1.0)
    if compiled.available():  # the flat law ran inside the compiled loop
        assert traj.solver["method"].endswith("compiled with the controller law")
    verdict = amplifier.judge(traj)
    assert math.isfinite(verdict.min_margin)


def test_bad_keys_are_refused_with_the_field_path():
    with pytest.raises(amplifier.ScenarioError, match=r"controller\\.gain: must be > 0"):
        amplifier.load("paper-sinusoid", {"controller": {"type": "$name", "gain": -1}})
'''

README = '''\
# amplifier-$dist

The `$name` controller for the amplifier simulator, as a plug-in package.

```bash
pip install .            # amplifier installed first
hpa list                 # $name ... [plug-in amplifier-$dist 0.1.0]
pytest tests
```

Edit `src/$package/controller.py`: the law (`sample`), its keys (`${Class}Config`, every
field with its unit) and the class. The project's docs/writing-controllers.md is the
interface.
'''

FILES = {
    "pyproject.toml": PYPROJECT,
    "README.md": README,
    "src/$package/__init__.py": INIT,
    "src/$package/controller.py": CONTROLLER,
    "tests/test_$name.py": TEST,
}
"""The skeleton's files: path -> text, both templates (:func:`render`)."""


def name_problem(name: str) -> str | None:
    """Why ``name`` cannot name a skeleton's controller, or None."""
    if not NAME.match(name) or keyword.iskeyword(name):
        return (f"controller name {name!r}: expected a lower-case Python identifier "
                f"(letters, digits, '_'; it names the package amplifier_{name})")
    return None


def render(name: str) -> dict[str, str]:
    """The skeleton of controller ``name``: relative path -> file text."""
    values = {"name": name, "Class": "".join(p.capitalize() for p in name.split("_") if p),
              "package": f"amplifier_{name}", "dist": name.replace("_", "-")}
    return {Template(path).substitute(values): Template(text).substitute(values)
            for path, text in FILES.items()}


def write(folder: Path, name: str) -> list[Path]:
    """Write the skeleton of ``name`` into the existing empty folder ``folder``; the paths
    written."""
    paths = []
    for rel, text in render(name).items():
        path = folder / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        paths.append(path)
    return paths
