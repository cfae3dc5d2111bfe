"""The law protocol (:mod:`amplifier.controllers.protocol`) and a core that names no controller.

- a controller is found by what its class declares: every bundled controller has a flat
  law on both actuators (but ``passive_force_scaling`` on two chambers); a subclass that
  overrides a method the law stands in for runs in Python, one that does not keeps it;
- a law from outside the package (the source of ``force_scaling`` loaded as a module of
  its own) runs compiled, with the protocol's defaults for what it leaves out, and gives
  the bundled law's run exactly, on both actuators;
- the loop, its compiler and the simulation name no controller and no law number.
"""

from __future__ import annotations

import importlib.util
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from amplifier import api, assemble, compiled
from amplifier.controllers import protocol, registry
from amplifier.controllers.base import PlantInfo
from amplifier.controllers.force_scaling import ForceScaling

ROOT = Path(__file__).resolve().parent.parent
needs_numba = pytest.mark.skipif(not compiled.available(), reason="numba not installed "
                                 "(pip install numba) or AMPLIFIER_COMPILED=0")

SINGLE = PlantInfo(R=287.05, gamma=1.4, T0=293.15, patm=101325.0, ps=6e5, Ts=293.15,
                   A1=1.26e-3, Ap=1.26e-3, L0=0.01, stroke=0.2, Mp=2.0, valve_model=0,
                   valve_c1=0.8, valve_c2=2e-6, pcr=0.528, period=1e-3)
DOUBLE = PlantInfo(**{**SINGLE.__dict__, "Ap": 2.0e-4, "double": True, "A2": 1.06e-3,
                      "L2": 0.012, "valve_config": 2})
CONFIGS = {
    "force_scaling": {"type": "force_scaling"},
    "pi_force": {"type": "pi_force"},
    "passive_force_scaling": {"type": "passive_force_scaling"},
    "open_loop": {"type": "open_loop", "command": {"type": "constant", "value": 0.1}},
    "closed": {"type": "closed"},
    "energy_tank": {"type": "energy_tank", "inner": {"type": "pi_force"}},
    "passivity_observer": {"type": "passivity_observer", "inner": {"type": "force_scaling"}},
}


def _build(name, plant):
    cfg = registry.config_model(name).model_validate(CONFIGS[name])
    return registry.build(cfg, plant)


def test_every_bundled_controller_is_listed():
    assert sorted(CONFIGS) == sorted(registry.bundled())


@pytest.mark.parametrize("name", sorted(CONFIGS))
@pytest.mark.parametrize("plant", [SINGLE, DOUBLE], ids=["single", "double"])
def test_bundled_controllers_declare_their_laws(name, plant):
    """Found by what they declare: a law module with ``sample``, arrays the controller
    keeps (views of the joined arrays for a wrapper)."""
    ctl = _build(name, plant)
    flat = protocol.find(ctl)
    assert flat is not None and callable(flat.module.sample)
    assert np.shares_memory(flat.k, ctl.law_numbers) and np.shares_memory(flat.st, ctl.law_state)
    assert flat.continuous == (name in ("open_loop", "closed"))
    inner = getattr(ctl, "inner", None)
    if inner is not None:
        assert flat.inner is not None and flat.key.endswith(f"({flat.inner.key})")
        assert np.shares_memory(flat.k, inner.law_numbers)


class _Overrides(ForceScaling):
    def sample(self, m):
        return 0.5 * super().sample(m)


class _Stores(ForceScaling):
    def storage(self, m):
        return 1.0


class _Reports(ForceScaling):
    def diagnostics(self):
        return {"n": 1.0}


@pytest.mark.parametrize("kind,found", [(_Overrides, False), (_Stores, False), (_Reports, True)])
def test_a_subclass_keeps_the_law_only_if_it_changes_none_of_its_methods(kind, found):
    ctl = kind(registry.config_model("force_scaling").model_validate({"type": "force_scaling"}),
               SINGLE)
    assert (protocol.find(ctl) is not None) == found
    wrapped = registry.config_model("energy_tank").model_validate(
        {"type": "energy_tank", "inner": {"type": "force_scaling"}})
    tank = registry.build(wrapped, SINGLE)
    tank.inner = ctl  # a wrapper compiles only around a law
    assert (protocol.find(tank) is not None) == found


def test_a_controller_without_a_law_declares_none():
    from amplifier.controllers.base import Controller

    class Plain(Controller):
        name = "plain"

        def sample(self, m):
            return 0.0

    assert protocol.find(Plain(None, SINGLE)) is None


PLUGIN = "amplifier_test_plugin_force_scaling"


def _plugin_class():
    """``force_scaling``'s source loaded as a module outside the package: a law the core
    has never seen, with the same arithmetic."""
    mod = sys.modules.get(PLUGIN)
    if mod is None:
        path = ROOT / "amplifier" / "controllers" / "force_scaling.py"
        spec = importlib.util.spec_from_file_location(PLUGIN, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[PLUGIN] = mod
        spec.loader.exec_module(mod)
    return mod.ForceScaling


@needs_numba
@pytest.mark.parametrize("name,overrides", [
    ("paper-sinusoid", []),
    ("push-pull", ["valve.configuration=dual_three_way"]),
])
def test_a_law_from_outside_the_package_runs_compiled(name, overrides):
    """Its own compiled copy (the module is not the bundled one), the protocol's defaults
    for the functions it leaves out, and the bundled law's numbers exactly."""
    s = api.load(name, overrides + ["simulation.duration=0.3"])
    info = assemble.plant_info(assemble.plant_model(s), 1.0 / s.simulation.control_rate)
    plugin = _plugin_class()(s.controller, info)
    flat = protocol.find(plugin)
    assert flat.module.__name__ == PLUGIN and flat.key != protocol.find(
        ForceScaling(s.controller, info)).key
    got = api.simulate(s, plugin)
    ref = api.simulate(s)
    assert got.solver["method"].endswith("compiled with the controller law")
    assert got.status == ref.status == "ok"
    for column in ("x", "p", "u", "Fa_ref", "supplied") + (("u2",) if overrides else ()):
        np.testing.assert_array_equal(got[column], ref[column], err_msg=column)
    law = compiled.law_module(compiled.kernels(), flat)
    assert law.storage(flat.k, flat.st, np.zeros(9)) == 0.0  # the protocol's default
    assert law.__name__ != compiled.law_module(compiled.kernels(),
                                               protocol.find(ForceScaling(s.controller,
                                                                          info))).__name__


CORE = ("amplifier/compiled.py", "amplifier/loop.py", "amplifier/simulation.py",
        "amplifier/sensors.py", "amplifier/controllers/protocol.py")


@pytest.mark.parametrize("path", CORE)
def test_the_core_names_no_controller(path):
    """No controller's name, class or law number in the loop, its compiler, the simulation
    or the protocol: they run what a controller declares."""
    text = (ROOT / path).read_text()
    code = re.sub(r'"""[\s\S]*?"""', "", text)  # docstrings may give examples
    code = "\n".join(line.split("#")[0] for line in code.splitlines())
    assert "LAW_" not in code
    for name in registry.bundled():
        cls = registry.get(name)
        assert not re.search(rf"\b{name}\b", code), (path, name)
        assert not re.search(rf"\b{cls.__name__}\b", code), (path, cls.__name__)
    imported = re.findall(r"from amplifier\.controllers(?:\.(\w+))? import ([\w, ]+)", code)
    modules = {m for m, names in imported if m} | {n.strip() for m, names in imported if not m
                                                   for n in names.split(",")}
    modules = {n.split()[0] for n in modules}
    assert modules <= {"base", "protocol", "signals", "registry"}, (path, modules)


def test_protocol_defaults_and_rod_side():
    cmd = np.zeros(2)
    protocol.preset(cmd)
    cmd[0] = 0.25
    assert protocol.rod_side(cmd) == -0.25
    cmd[1] = 0.5
    assert protocol.rod_side(cmd) == 0.5
    assert protocol.storage(None, None, None) == 0.0 and math.isnan(protocol.reference(None, None))
    assert protocol.clip(3.0) == 1.0 and protocol.clip(-3.0) == -1.0
