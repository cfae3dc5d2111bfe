"""Hand-built model arrays shared by the tests of the compiled core and the integrator.

A 40 mm bore cylinder with chosen heat, valve, human and environment models, as the flat
arrays of :mod:`amplifier.plant` (SI units). A plain module, not a test file: test files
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


def model_arrays(heat, valve_model, tau, human_model, profile, envs, coulomb):
    """``(P, hp, env)`` of a 40 mm bore cylinder with the given model choices (SI units)."""
    P = np.zeros(plant.N_PARAMS)
    P[plant.P_R], P[plant.P_GAMMA], P[plant.P_T0], P[plant.P_PATM] = 287.05, 1.4, 293.15, 101325.0
    P[plant.P_PS], P[plant.P_TS] = 6e5, 310.0
    P[plant.P_A1], P[plant.P_AP], P[plant.P_BORE] = A1, 0.9 * A1, 0.04
    P[plant.P_L0], P[plant.P_STROKE] = 0.01, 0.2
    P[plant.P_HEAT_MODEL] = heat
    P[plant.P_HEAT_K] = {chamber.CONDUCTIVE: 0.5, chamber.WALL: 20.0}.get(heat, 0.0)
    P[plant.P_VISCOUS], P[plant.P_COULOMB], P[plant.P_VCOUL] = 5.0, coulomb, 1e-3
    P[plant.P_STOP_K], P[plant.P_STOP_C] = 1e6, 2000.0
    P[plant.P_VALVE_MODEL] = valve_model
    if valve_model == 0:
        P[plant.P_VALVE_C1], P[plant.P_VALVE_C2] = 0.8, 2e-6
        P[plant.P_PCR] = valve.critical_ratio(1.4)
    else:
        P[plant.P_VALVE_C1], P[plant.P_VALVE_C2], P[plant.P_PCR] = 3e-9, 0.3, 0.3
    P[plant.P_TAU] = tau
    P[plant.P_MP], P[plant.P_RHO] = 2.0, 4.0
    P[plant.P_HUMAN_MODEL] = human_model
    P[plant.P_HUMAN_K], P[plant.P_HUMAN_B] = 2000.0, 50.0
    hp = PROFILES[profile]()
    env = np.array([ENV_ROWS[e] for e in envs], dtype=float)
    return P, hp, env
