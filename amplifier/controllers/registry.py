"""The one place that lists the controllers: name -> class."""

from __future__ import annotations

from pydantic import BaseModel

from amplifier.controllers.base import Controller, PlantInfo
from amplifier.controllers.closed import Closed
from amplifier.controllers.energy_tank import EnergyTank
from amplifier.controllers.force_scaling import ForceScaling
from amplifier.controllers.open_loop import OpenLoop
from amplifier.controllers.passive_force_scaling import PassiveForceScaling
from amplifier.controllers.passivity_observer import PassivityObserver
from amplifier.controllers.pi_force import PIForce

CONTROLLERS: dict[str, type[Controller]] = {
    cls.name: cls for cls in (ForceScaling, PassiveForceScaling, PIForce, PassivityObserver,
                              EnergyTank, OpenLoop, Closed)
}


def names() -> list[str]:
    """Registered controller names."""
    return list(CONTROLLERS)


def get(name: str) -> type[Controller]:
    """The controller class registered as ``name``; ``KeyError`` if there is none."""
    return CONTROLLERS[name]


def config_model(name: str) -> type[BaseModel]:
    """The pydantic model of the scenario keys of controller ``name``."""
    return CONTROLLERS[name].Config


def build(config: BaseModel, plant: PlantInfo, base_dir=None) -> Controller:
    """Instantiate the controller that ``config`` (a validated ``Config``) describes."""
    return CONTROLLERS[config.type](config, plant, base_dir)
