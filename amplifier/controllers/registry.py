"""The one place that lists the controllers: name -> class.

Each bundled controller is named by where its class lives (``module:Class``, the form of an
entry point), imported on first use: the registry imports no controller module itself, so a
wrapper's module can ask it for its inner controller without an import circle.
"""

from __future__ import annotations

import importlib

from pydantic import BaseModel

from amplifier.controllers.base import Controller, PlantInfo

BUNDLED: dict[str, str] = {
    "force_scaling": "amplifier.controllers.force_scaling:ForceScaling",
    "passive_force_scaling": "amplifier.controllers.passive_force_scaling:PassiveForceScaling",
    "pi_force": "amplifier.controllers.pi_force:PIForce",
    "passivity_observer": "amplifier.controllers.passivity_observer:PassivityObserver",
    "energy_tank": "amplifier.controllers.energy_tank:EnergyTank",
    "open_loop": "amplifier.controllers.open_loop:OpenLoop",
    "closed": "amplifier.controllers.closed:Closed",
}
"""The bundled controllers, in the order ``hpa list`` shows them: name -> ``module:Class``."""

_LOADED: dict[str, type[Controller]] = {}


def names() -> list[str]:
    """Registered controller names."""
    return list(BUNDLED)


def get(name: str) -> type[Controller]:
    """The controller class registered as ``name``; ``KeyError`` if there is none."""
    cls = _LOADED.get(name)
    if cls is None:
        module, _, attr = BUNDLED[name].partition(":")
        cls = _LOADED[name] = getattr(importlib.import_module(module), attr)
    return cls


def config_model(name: str) -> type[BaseModel]:
    """The pydantic model of the scenario keys of controller ``name``."""
    return get(name).Config


def build(config: BaseModel, plant: PlantInfo, base_dir=None) -> Controller:
    """Instantiate the controller that ``config`` (a validated ``Config``) describes."""
    return get(config.type)(config, plant, base_dir)
