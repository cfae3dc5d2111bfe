"""Hand-built model arrays shared by the tests of the compiled core and the integrator.

A 40 mm bore cylinder with chosen heat, valve, human and environment models, as the flat
arrays of :mod:`amplifier.plant` (SI units), the parameters by
:func:`amplifier.plant.make_params`. A plain module, not a test file: test files
import it as ``from model_arrays import model_arrays``.
"""

from __future__ import annotations

import math

import numpy as np

from amplifier import environment, plant, profiles
from amplifier.physics import chamber, valve

A1 = math.pi * 0.04 ** 2 / 4.0

PROFILES = {
    "constant": lambda: profiles.encode("constant", {"value": 0.1}),
    "sine": lambda: profiles.encode("sine", {"amplitude": 0.05, "frequency": 0.5,
                                             "offset": 0.1, "phase": 0.3}),
    "step": lambda: profiles.encode("step", {"before": 0.05, "after": 0.12, "time": 1.0}),
    "ramp": lambda: profiles.encode("ramp", {"start": 0.02, "end": 0.15, "t_start": 0.5,
                                             "t_end": 4.0}),
    "chirp": lambda: profiles.encode("chirp", {"amplitude": 0.04, "f0": 0.2, "f1": 2.0,
                                               "duration": 5.0, "offset": 0.1}),
    "table": lambda: profiles.encode("table", {}, (np.array([0.0, 1.0, 2.5, 6.0]),
                                                   np.array([0.05, 0.1, 0.02, 0.15]))),
}

ENV_ROWS = {
    "free": [environment.FREE, 0.0, 0.0, 0.0],
    "wall": [environment.WALL, 0.13, 1e6, 200.0],
    "spring": [environment.SPRING, 500.0, 10.0, 0.1],
    "mass": [environment.MASS, 10.0, 9.81, 0.0],
}


ROD = 0.016
"""Rod diameter m of the double-acting variant (docs/physics.md §10)."""


def double_acting(P, config=1):
    """``P`` made double-acting in place: a 16 mm rod, rod-side dead length 12 mm, the
    ``config`` valve (1 five_three, 2 dual_three_way: the rod side's command is the input
    ``u2``); ``Ap = Ar``."""
    named = plant.PARAMS.view(P)
    Ar = math.pi * ROD ** 2 / 4.0
    named.actuator, named.A2, named.L2, named.rod = 1.0, A1 - Ar, 0.012, ROD
    named.Ap, named.valve_config = Ar, float(config)
    return P


def model_arrays(heat, valve_model, tau, human_model, profile, envs, coulomb):
    """``(P, hp, env)`` of a 40 mm bore cylinder with the given model choices (SI units);
    :func:`double_acting` turns ``P`` into the double-acting actuator."""
    if valve_model == 0:
        c1, c2, pcr = 0.8, 2e-6, valve.critical_ratio(1.4)
    else:
        c1, c2, pcr = 3e-9, 0.3, 0.3
    P = plant.make_params(
        R=287.05, gamma=1.4, T0=293.15, patm=101325.0, ps=6e5, Ts=310.0,
        A1=A1, Ap=0.9 * A1, bore=0.04, L0=0.01, stroke=0.2,
        heat_model=heat, heat_K={chamber.CONDUCTIVE: 0.5, chamber.WALL: 20.0}.get(heat, 0.0),
        viscous=5.0, coulomb=coulomb, coulomb_velocity=1e-3, stop_k=1e6, stop_c=2000.0,
        valve_model=valve_model, valve_c1=c1, valve_c2=c2, pcr=pcr, tau=tau, Mp=2.0, rho=4.0,
        human_model=human_model, human_K=2000.0, human_B=50.0)
    hp = PROFILES[profile]()
    env = np.array([ENV_ROWS[e] for e in envs], dtype=float)
    return P, hp, env
