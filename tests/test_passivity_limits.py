"""What no controller of a single chamber can do: be passive against a yielding human from
a pressurized start (docs/controllers.md, "What no gate can do").

A chamber at 1.6 bar in free space pushes on a human who yields like a damper (``Fh = -B
v``, no stiffness, no motion of their own). Every amplifying controller vents at once
(``Fa* = rho Fh`` is below the chamber's floor as soon as the human resists), and the vent
takes the small valve about 0.2 s. Meanwhile the human absorbs the chamber's push, ``Fa^2 /
B`` W, and each joule counts ``rho + 1`` times in the supply rate ``s = ((rho+1) Fh + Fe)
v`` (docs/physics.md §6): the margin ``c2 + integral of s`` falls below zero whatever the
valve does, while the valve shut at ``rho = 0`` (``closed``) stays passive. The guarantee of
any gate therefore rests on an assumption about the start (the machine at its equilibrium,
the human holding their share) and about the human; a controller that passes this test
would overturn that claim, and the docs with it.
"""

from __future__ import annotations

import pytest

import amplifier

DAMPER_HUMAN = """\
name: damper-human
actuator:
  heat_transfer: {model: conductive, K: 0.5}
  initial: {x: 0.05, v: 0.0, p: 1.6e5}
valve: {model: orifice, Cf: 0.8, area_max: 2.0e-6}
load: {mass: 2.0}
human:
  model: impedance
  stiffness: 0.0
  damping: 150.0
  motion: {type: constant, value: 0.05}
environment: {model: free}
controller: {type: force_scaling, rho: 4.0}
simulation: {duration: 0.6}
"""

AMPLIFYING = [
    {"type": "force_scaling", "rho": 4.0},
    {"type": "passive_force_scaling", "rho": 4.0},
    {"type": "pi_force", "rho": 4.0},
    {"type": "energy_tank", "inner": {"type": "force_scaling", "rho": 4.0}},
    {"type": "passivity_observer", "inner": {"type": "force_scaling", "rho": 4.0}},
]


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp("limits") / "damper-human.yaml"
    path.write_text(DAMPER_HUMAN, encoding="utf-8")
    return amplifier.load(path)


@pytest.mark.parametrize("controller", AMPLIFYING, ids=lambda c: c["type"])
def test_no_amplifying_controller_is_passive_against_a_yielding_human(scenario, controller):
    traj = amplifier.simulate(scenario, controller=controller)
    verdict = amplifier.judge(traj)
    assert traj.status == "ok", traj.reason
    assert not verdict.passive, (controller["type"], verdict.min_margin)
    # the same c2 for all: the chamber's exergy at the start
    assert verdict.c2 == pytest.approx(amplifier.judge(amplifier.simulate(
        scenario, controller="closed")).c2, rel=1e-9)


def test_the_valve_shut_without_amplification_is_passive(scenario):
    """``closed`` (rho 0): the human absorbs at most the chamber's exergy, which is c2."""
    verdict = amplifier.judge(amplifier.simulate(scenario, controller="closed"))
    assert verdict.passive and verdict.min_margin > 0.0
