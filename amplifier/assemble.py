"""From a validated scenario to the flat arrays of the plant and the controller's view.

The only place that reads scenario fields into the plant's parameter layout
(:mod:`amplifier.plant`), so the right-hand side never touches a Python object.
"""

from __future__ import annotations

import math

import numpy as np

from amplifier import environment, human, plant
from amplifier.physics import chamber, valve
from amplifier.schema import encode_profile
from controllers.base import PlantInfo

VALVE_MODELS = {"orifice": 0, "iso6358": 1}


def piston_area(bore: float) -> float:
    """Cap-side piston area ``pi bore^2 / 4`` m^2 from the bore m."""
    return math.pi * bore * bore / 4.0


def plant_model(s, rho: float = 0.0) -> plant.PlantModel:
    """The :class:`~amplifier.plant.PlantModel` of scenario ``s`` for supply-rate gain ``rho``."""
    act, vm, h, ht = s.actuator, s.valve, s.human, s.actuator.heat_transfer
    A1 = piston_area(act.bore)
    if vm.model == "orifice":
        c1, c2 = vm.Cf, vm.area_max
        pcr = valve.critical_ratio(s.gas.gamma) if vm.p_critical is None else vm.p_critical
    else:
        c1, c2, pcr = vm.C, vm.b, vm.b
    P = plant.make_params(
        R=s.gas.R, gamma=s.gas.gamma, T0=s.ambient.T, patm=s.ambient.p,
        ps=s.supply.p, Ts=s.supply.T,
        A1=A1, Ap=A1 if act.atmosphere_area is None else act.atmosphere_area,
        bore=act.bore, L0=act.dead_length, stroke=act.stroke,
        heat_model=chamber.HEAT_MODELS[ht.model], heat_K=getattr(ht, "K", getattr(ht, "h", 0.0)),
        viscous=act.friction.viscous, coulomb=act.friction.coulomb,
        coulomb_velocity=act.friction.coulomb_velocity,
        stop_k=act.end_stop.stiffness, stop_c=act.end_stop.damping,
        valve_model=VALVE_MODELS[vm.model], valve_c1=c1, valve_c2=c2, pcr=pcr,
        psi=valve.choked_flow_function(s.gas.gamma), tau=vm.time_constant,
        Mp=s.load.mass, rho=rho, human_model=human.MODELS[h.model],
        **({"human_K": h.stiffness, "human_B": h.damping} if h.model == "impedance" else {}))
    hp = encode_profile(h.motion if h.model == "impedance" else h.force, s.base_dir)
    return plant.PlantModel(params=P, human_profile=hp, environment=environment_rows(s.environment))


def environment_rows(models) -> np.ndarray:
    """Encode a list of environment models as rows ``[kind, a, b, c]`` (:mod:`amplifier.environment`)."""
    rows = []
    for e in models:
        if e.model == "wall":
            rows.append([environment.WALL, e.position, e.stiffness, e.damping])
        elif e.model == "spring":
            rows.append([environment.SPRING, e.stiffness, e.damping, e.rest])
        elif e.model == "mass":
            rows.append([environment.MASS, e.mass, e.gravity, 0.0])
        else:
            rows.append([environment.FREE, 0.0, 0.0, 0.0])
    return np.array(rows or [[environment.FREE, 0.0, 0.0, 0.0]], dtype=float)


def plant_info(model: plant.PlantModel, control_period: float) -> PlantInfo:
    """The nominal plant as a controller sees it (:class:`controllers.base.PlantInfo`)."""
    p = model.p
    return PlantInfo(R=p(plant.P_R), gamma=p(plant.P_GAMMA), T0=p(plant.P_T0),
                     patm=p(plant.P_PATM), ps=p(plant.P_PS), Ts=p(plant.P_TS), A1=p(plant.P_A1),
                     Ap=p(plant.P_AP), L0=p(plant.P_L0), stroke=p(plant.P_STROKE), Mp=p(plant.P_MP),
                     valve_model=int(p(plant.P_VALVE_MODEL)), valve_c1=p(plant.P_VALVE_C1),
                     valve_c2=p(plant.P_VALVE_C2), pcr=p(plant.P_PCR), period=control_period,
                     spool_lag=p(plant.P_TAU))


def initial_state(s, model: plant.PlantModel) -> np.ndarray:
    """Initial state vector of scenario ``s`` (initial.T null means ambient)."""
    ini = s.actuator.initial
    T = s.ambient.T if ini.T is None else ini.T
    return plant.initial_state(ini.x, ini.v, ini.p, T, 0.0, model.params)
