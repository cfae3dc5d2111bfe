"""From a validated scenario to the flat arrays of the plant and the controller's view.

The only place that reads scenario fields into the plant's parameter layout
(:mod:`amplifier.plant`), so the right-hand side never touches a Python object.
"""

from __future__ import annotations

import math

import numpy as np

from amplifier import environment, equilibrium, human, plant
from amplifier.physics import chamber, valve
from amplifier.schema import encode_profile
from amplifier.controllers.base import PlantInfo
from amplifier.environment import encode as environment_rows  # noqa: F401 (re-exported)

VALVE_MODELS = {"orifice": 0, "iso6358": 1}
VALVE_CONFIGURATIONS = {"three_way": 0, "five_three": 1, "dual_three_way": 2}
"""Codes of ``valve.configuration`` in the plant's ``valve_config`` row (docs/physics.md §10)."""


def piston_area(bore: float) -> float:
    """Cap-side piston area ``pi bore^2 / 4`` m^2 from the bore m."""
    return math.pi * bore * bore / 4.0


def plant_model(s, rho: float = 0.0) -> plant.PlantModel:
    """The :class:`~amplifier.plant.PlantModel` of scenario ``s`` for supply-rate gain ``rho``
    (``equilibrium`` keys resolved, :func:`amplifier.equilibrium.resolve`)."""
    s = equilibrium.resolve(s)
    act, vm, h, ht = s.actuator, s.valve, s.human, s.actuator.heat_transfer
    A1 = piston_area(act.bore)
    if vm.model == "orifice":
        c1, c2 = vm.Cf, vm.area_max
        pcr = valve.critical_ratio(s.gas.gamma) if vm.p_critical is None else vm.p_critical
    else:
        c1, c2, pcr = vm.C, vm.b, vm.b
    rod = {}
    if act.type == "double_acting":  # the rod side (docs/physics.md §10): Ap is the rod's area
        Ar = piston_area(act.rod_diameter)
        rod = dict(actuator=1.0, A2=A1 - Ar, L2=act.dead_length_rod, rod=act.rod_diameter,
                   valve_config=VALVE_CONFIGURATIONS[vm.configuration])
    P = plant.make_params(
        R=s.gas.R, gamma=s.gas.gamma, T0=s.ambient.T, patm=s.ambient.p,
        ps=s.supply.p, Ts=s.supply.T,
        A1=A1, Ap=(A1 - rod["A2"] if rod else
                   A1 if act.atmosphere_area is None else act.atmosphere_area),
        bore=act.bore, L0=act.dead_length, stroke=act.stroke,
        heat_model=chamber.HEAT_MODELS[ht.model], heat_K=getattr(ht, "K", getattr(ht, "h", 0.0)),
        viscous=act.friction.viscous, coulomb=act.friction.coulomb,
        coulomb_velocity=act.friction.coulomb_velocity,
        stop_k=act.end_stop.stiffness, stop_c=act.end_stop.damping,
        valve_model=VALVE_MODELS[vm.model], valve_c1=c1, valve_c2=c2, pcr=pcr,
        psi=valve.choked_flow_function(s.gas.gamma), tau=vm.time_constant,
        Mp=s.load.mass, rho=rho, human_model=human.MODELS[h.model],
        **({"human_K": h.stiffness, "human_B": h.damping} if h.model == "impedance" else {}),
        **rod)
    hp = encode_profile(h.motion if h.model == "impedance" else h.force, s.base_dir)
    return plant.PlantModel(params=P, human_profile=hp, environment=environment_rows(s.environment))


def plant_info(model: plant.PlantModel, control_period: float) -> PlantInfo:
    """The nominal plant as a controller sees it (:class:`amplifier.controllers.base.PlantInfo`)."""
    p = model.p
    return PlantInfo(R=p(plant.P_R), gamma=p(plant.P_GAMMA), T0=p(plant.P_T0),
                     patm=p(plant.P_PATM), ps=p(plant.P_PS), Ts=p(plant.P_TS), A1=p(plant.P_A1),
                     Ap=p(plant.P_AP), L0=p(plant.P_L0), stroke=p(plant.P_STROKE), Mp=p(plant.P_MP),
                     valve_model=int(p(plant.P_VALVE_MODEL)), valve_c1=p(plant.P_VALVE_C1),
                     valve_c2=p(plant.P_VALVE_C2), pcr=p(plant.P_PCR), period=control_period,
                     spool_lag=p(plant.P_TAU), double=p(plant.P_ACTUATOR) != 0.0,
                     A2=p(plant.P_A2), L2=p(plant.P_L2), valve_config=int(p(plant.P_VALVE_CONFIG)))


def initial_state(s, model: plant.PlantModel) -> np.ndarray:
    """Initial state vector of scenario ``s`` (initial.T, T_rod null mean ambient, p_rod
    null ambient pressure; the rod side only double-acting, docs/physics.md §10;
    ``initial.p: equilibrium`` resolved, :func:`amplifier.equilibrium.resolve`)."""
    s = equilibrium.resolve(s)
    ini = s.actuator.initial
    T = s.ambient.T if ini.T is None else ini.T
    if s.actuator.type != "double_acting":
        return plant.initial_state(ini.x, ini.v, ini.p, T, 0.0, model.params)
    p2 = s.ambient.p if ini.p_rod is None else ini.p_rod
    T2 = s.ambient.T if ini.T_rod is None else ini.T_rod
    return plant.initial_state(ini.x, ini.v, ini.p, T, 0.0, model.params, p2, T2)
