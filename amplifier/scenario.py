"""The scenario: strict typed schema, loading, ``--set`` overrides and the resolved dump.

A scenario is one YAML document (docs/reference.md, "Scenario YAML") validated into a frozen
tree of pydantic models, one class per section, every field with its unit, default and
bounds in one place. Nothing downstream reads a raw dict.

- :func:`load` reads a file (safe YAML only, :mod:`amplifier.scenario_yaml`), applies
  ``--set PATH=VALUE`` overrides and validates; :func:`loads` does the same for text and
  :func:`from_dict` for an already-parsed mapping.
- Every problem is reported at once in a :class:`ScenarioError`, one line each:
  ``scenario.yaml:12: actuator.bore: must be > 0 m, got -0.04``.
- :func:`dump` writes the scenario with every default filled in; loading that text gives
  an equal :class:`Scenario`.

Numbers follow the YAML 1.2 core schema here (:mod:`amplifier.scenario_yaml`): ``1e6`` is
a float, ``010`` is ten, ``1:30`` and ``yes`` are strings. What a scenario may ask for is
bounded (:mod:`amplifier.limits`: file sizes, nesting, list lengths, samples), and table
files stay inside the scenario's folder.
"""

from __future__ import annotations

import copy
import json
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Iterator, Literal, Optional, Union

import numpy as np
import yaml
from pydantic import (AfterValidator, BaseModel, Field, PrivateAttr, SerializationInfo,
                      ValidationError, ValidationInfo, field_serializer, field_validator,
                      model_validator)

from amplifier.limits import (BYTES_PER_OUTPUT_SAMPLE, CONTINUOUS_CONTROL_RATE,
                              MAX_CONTROL_STEPS, MAX_CONTROLLER_DEPTH, MAX_DELAY_SAMPLES,
                              MAX_ENVIRONMENTS, MAX_NAME_LENGTH, MAX_OUTPUT_SAMPLES,
                              MAX_SCENARIO_BYTES, MAX_SET_PARTS, MIN_SPOOL_LAG, InputTooLarge,
                              read_limited, size_words)
from amplifier.scenario_errors import converted, converted_one, dotted, fmt, show, suggest
from amplifier.scenario_yaml import Dumper, parse_value, parse_yaml, yaml_problem
from amplifier.schema import (Profile, Strict, Table, number_or_equilibrium, read_table,
                              table_path, unit)

__all__ = [
    "ScenarioError", "Scenario", "load", "loads", "from_dict", "dump", "to_dict",
    "apply_overrides", "table_files", "controller_configs", "with_controller", "controller_by_name",
    "with_named_controller", "load_with_controller", "validated", "override_lines",
    "Ambient", "Supply", "Gas", "ConductiveHeat", "AdiabaticHeat", "IsothermalHeat",
    "WallHeat", "Friction", "EndStop", "Initial", "Actuator", "OrificeValve",
    "Iso6358Valve", "Load", "ImpedanceHuman", "ForceHuman", "FreeEnvironment",
    "WallEnvironment", "SpringEnvironment", "MassEnvironment", "Simulation", "Monitor",
    "SensorNoise", "Sensors",
]

_SKIP_CROSS = "_amplifier_skip_cross_checks"
"""Validation-context flag: :func:`from_dict` runs the cross-field checks itself."""


class ScenarioError(Exception):
    """A scenario that cannot be used, with every problem found.

    Parameters
    ----------
    problems : sequence of str
        One line per problem: ``file[:line]: dotted.path: what was expected, what was found``.

    Attributes
    ----------
    problems : list of str
        The problems, in the order found.
    """

    def __init__(self, problems: Sequence[str]):
        self.problems: list[str] = list(problems)
        super().__init__("\n".join(self.problems))


def _equilibrium():
    """:mod:`amplifier.equilibrium` (imported lazily: it reads the assembled environment)."""
    from amplifier import equilibrium

    return equilibrium


def _registry():
    """The controller registry (imported lazily: controllers import the schema)."""
    from amplifier.controllers import registry

    return registry


def _num(u: str, description: str, default: Any = ..., **bounds: Any):
    """A finite float field with unit ``u``; ints are accepted, strings and booleans are not."""
    return unit(u, description, default=default, strict=True, allow_inf_nan=False, **bounds)


def _default_tag(value: Any, key: str, tag: str) -> Any:
    """Give a mapping without its discriminator ``key`` the default model ``tag``."""
    if isinstance(value, Mapping) and key not in value:
        return {key: tag, **value}
    return value


# --------------------------------------------------------------------------- sections


class Ambient(Strict):
    """The atmosphere around the machine: ``Patm`` and ``T0`` (docs/physics.md §1)."""

    p: float = _num("Pa", "ambient absolute pressure Patm", 101325.0, gt=0.0)
    T: float = _num("K", "ambient temperature T0", 293.15, gt=0.0)


class Supply(Strict):
    """The compressed-air supply: ``Ps`` (above ambient) and ``Ts`` (docs/physics.md §3)."""

    p: float = _num("Pa", "supply absolute pressure Ps (must exceed ambient.p)", 6.0e5, gt=0.0)
    T: float = _num("K", "supply temperature Ts", 293.15, gt=0.0)


class Gas(Strict):
    """Ideal-gas properties (docs/physics.md §2); the defaults are air."""

    R: float = _num("J/(kg K)", "specific gas constant", 287.05, gt=0.0)
    gamma: float = _num("1", "heat-capacity ratio cp/cv, 1 < gamma <= 2 (an ideal gas has "
                        "at most 5/3; docs/physics.md §2, §7 need gamma > 1)", 1.4,
                        gt=1.0, le=2.0)


class ConductiveHeat(Strict):
    """Heat transfer ``Q = K (T0 - T)`` with a constant conductance (docs/physics.md §4, P4)."""

    model: Literal["conductive"] = "conductive"
    K: float = _num("W/K", "effective area times conductance Kh", 0.5, ge=0.0)


class AdiabaticHeat(Strict):
    """No heat transfer: ``Q = 0`` (``Kh = 0``)."""

    model: Literal["adiabatic"] = "adiabatic"


class IsothermalHeat(Strict):
    """The gas stays at the ambient temperature (``Kh -> inf``)."""

    model: Literal["isothermal"] = "isothermal"


class WallHeat(Strict):
    """Heat through the chamber walls: ``Kh = h (2 A1 + pi D (L0 + x))`` (docs/physics.md §4)."""

    model: Literal["wall"] = "wall"
    h: float = _num("W/(m^2 K)", "wall heat-transfer coefficient", 10.0, ge=0.0)


HeatTransfer = Annotated[Union[ConductiveHeat, AdiabaticHeat, IsothermalHeat, WallHeat],
                         Field(discriminator="model")]
"""A heat-transfer model, chosen by ``model``."""


class Friction(Strict):
    """Piston friction: viscous plus a smoothed Coulomb term (docs/physics.md §5)."""

    viscous: float = _num("N s/m", "viscous friction coefficient", 5.0, ge=0.0)
    coulomb: float = _num("N", "Coulomb friction force", 0.0, ge=0.0)
    coulomb_velocity: float = _num("m/s", "velocity over which the Coulomb term is smoothed",
                                   1.0e-3, gt=0.0)


class EndStop(Strict):
    """Spring-damper end stops at ``x = 0`` and ``x = stroke``."""

    stiffness: float = _num("N/m", "end-stop stiffness", 1.0e6, gt=0.0)
    damping: float = _num("N s/m", "end-stop damping", 2000.0, ge=0.0)


PressureOrEquilibrium = number_or_equilibrium("Pa", gt=0.0)
"""``actuator.initial.p``: a pressure Pa ``> 0``, or ``equilibrium``. The plain validator
checks the bound itself; the field's ``gt`` only records it (docs, sweep axes) and is not
applied to the union (``tests/test_equilibrium.py`` holds both)."""


class Initial(Strict):
    """The state at ``t = 0``: position within the stroke, velocity, chamber gas."""

    x: float = _num("m", "initial piston position, 0 <= x <= stroke", 0.05)
    v: float = _num("m/s", "initial piston velocity", 0.0)
    p: PressureOrEquilibrium = Field(
        1.5e5, gt=0.0, description="initial absolute chamber pressure; 'equilibrium': the "
        "pressure at which the actuator carries rho/(rho+1) of the static load at x "
        "(amplifier.equilibrium, docs/physics.md §5, §6)", json_schema_extra={"unit": "Pa"})
    T: Optional[float] = _num("K", "initial gas temperature; null means ambient.T", None, gt=0.0)
    p_rod: Optional[float] = _num(
        "Pa", "initial absolute rod-side pressure (double_acting only); null means ambient.p",
        None, gt=0.0)
    T_rod: Optional[float] = _num(
        "K", "initial rod-side gas temperature (double_acting only); null means ambient.T",
        None, gt=0.0)


def _positive_length(value: Any) -> bool:
    """Whether ``value`` is a valid length to derive a default from (a finite number > 0):
    a default derived from an invalid field would be reported as an error of its own, on a
    field the user never wrote."""
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value) and value > 0.0)


ROD_FRACTION = 0.4
"""``rod_diameter`` of a double-acting actuator where it is not given: this times the bore."""


class Actuator(Strict):
    """The cylinder: single-acting (the paper's one chamber) or double-acting (a rod-side
    chamber too, docs/physics.md §10); geometry, heat transfer, friction, end stops, initial
    state."""

    type: Literal["single_acting", "double_acting"] = Field(
        "single_acting", description="single_acting: one chamber, the atmosphere on the other "
        "side; double_acting: a rod-side chamber of its own (docs/physics.md §10)")
    bore: float = _num("m", "cap-side diameter D (A1 = pi D^2/4)", 0.04, gt=0.0)
    rod_diameter: Optional[float] = _num(
        "m", "rod diameter d (Ar = pi d^2/4, rod side A2 = A1 - Ar; double_acting only; "
        f"null or not given: {ROD_FRACTION} bore)", None, gt=0.0)
    dead_length_rod: Optional[float] = _num(
        "m", "rod-side dead length L2 (dead volume / A2; double_acting only; null or not "
        "given: dead_length)", None, gt=0.0)
    atmosphere_area: Optional[float] = _num(
        "m^2", "area Ap the atmosphere pushes back on; null means A1", None, gt=0.0)
    stroke: float = _num("m", "stroke; 0 <= x <= stroke", 0.2, gt=0.0)
    dead_length: float = _num("m", "dead length L0 (dead volume / A1)", 0.01, gt=0.0)
    heat_transfer: HeatTransfer = Field(ConductiveHeat(), description="heat-transfer model")
    friction: Friction = Field(Friction(), description="piston friction")
    end_stop: EndStop = Field(EndStop(), description="end stops")
    initial: Initial = Field(Initial(), description="initial state")

    @field_validator("heat_transfer", mode="before")
    @classmethod
    def _heat_default_model(cls, v: Any) -> Any:
        return _default_tag(v, "model", "conductive")

    @model_validator(mode="before")
    @classmethod
    def _rod_defaults(cls, data: Any) -> Any:
        """A double-acting actuator's rod side where not given (docs/reference.md):
        ``rod_diameter`` ``ROD_FRACTION`` bore, ``dead_length_rod`` the dead length."""
        if not isinstance(data, Mapping) or data.get("type") != "double_acting":
            return data
        data = dict(data)
        bore = data.get("bore", 0.04)
        if data.get("rod_diameter") is None and _positive_length(bore):
            data["rod_diameter"] = ROD_FRACTION * bore
        if data.get("dead_length_rod") is None:
            dead = data.get("dead_length", 0.01)
            if _positive_length(dead):
                data["dead_length_rod"] = dead
        return data

    @property
    def double(self) -> bool:
        """Whether the actuator is double-acting (docs/physics.md §10)."""
        return self.type == "double_acting"

    @property
    def Ar(self) -> float:
        """Rod area ``pi d^2 / 4`` m^2 (0 single-acting)."""
        return math.pi * self.rod_diameter ** 2 / 4.0 if self.double else 0.0

    @property
    def A2(self) -> float:
        """Rod-side annulus ``A1 - Ar`` m^2 (0 single-acting)."""
        return self.A1 - self.Ar if self.double else 0.0

    @property
    def A1(self) -> float:
        """Piston area ``pi bore^2 / 4``, m^2."""
        return math.pi * self.bore ** 2 / 4.0

    @property
    def Ap(self) -> float:
        """Area the atmosphere pushes back on, m^2 (``atmosphere_area``, or ``A1``)."""
        return self.A1 if self.atmosphere_area is None else self.atmosphere_area


def _spool_lag(tau: float) -> float:
    """``tau`` s if 0 or at least :data:`~amplifier.limits.MIN_SPOOL_LAG` (docs/physics.md §9)."""
    if 0.0 < tau < MIN_SPOOL_LAG:
        raise ValueError(f"must be 0 (an ideal spool) or >= {MIN_SPOOL_LAG:g} s: a shorter lag "
                         f"is too stiff to integrate, got {tau!r}")
    return tau


SpoolLag = Annotated[float, AfterValidator(_spool_lag)]
"""``valve.time_constant``, s: 0 or at least :data:`~amplifier.limits.MIN_SPOOL_LAG`."""


class OrificeValve(Strict):
    """A 3-way proportional valve as an orifice of area ``|u| area_max`` (docs/physics.md §3, P5)."""

    model: Literal["orifice"] = "orifice"
    configuration: Literal["three_way", "five_three", "dual_three_way"] = Field(
        "three_way", description="three_way: one chamber (single_acting); five_three: one "
        "command u, u > 0 opens the cap side to the supply and the rod side to the exhaust, "
        "u < 0 the reverse; dual_three_way: a 3-way valve per chamber, commands u and u2 "
        "(double_acting; the default there is five_three)")
    Cf: float = _num("1", "discharge coefficient", 0.8, gt=0.0, le=1.0)
    area_max: float = _num("m^2", "largest opening area", 2.0e-6, gt=0.0)
    p_critical: Optional[float] = _num(
        "1", "critical pressure ratio; null means (2/(gamma+1))^(gamma/(gamma-1))", None,
        gt=0.0, lt=1.0)
    time_constant: SpoolLag = _num("s", "first-order lag of the spool; 0 is instantaneous, "
                                   "else at least 1e-6 s", 0.0, ge=0.0)

    def critical_ratio(self, gamma: float) -> float:
        """``p_critical``, or the ratio at which the two flow branches meet for ``gamma``."""
        if self.p_critical is not None:
            return self.p_critical
        return (2.0 / (gamma + 1.0)) ** (gamma / (gamma - 1.0))


class Iso6358Valve(Strict):
    """A 3-way proportional valve in the ISO 6358 form: sonic conductance and critical ratio."""

    model: Literal["iso6358"] = "iso6358"
    configuration: Literal["three_way", "five_three", "dual_three_way"] = Field(
        "three_way", description="three_way: one chamber (single_acting); five_three: one "
        "command u, u > 0 opens the cap side to the supply and the rod side to the exhaust, "
        "u < 0 the reverse; dual_three_way: a 3-way valve per chamber, commands u and u2 "
        "(double_acting; the default there is five_three)")
    C: float = _num("m^3/(s Pa)", "sonic conductance at full opening", 1.0e-8, gt=0.0)
    b: float = _num("1", "critical pressure ratio", 0.3, ge=0.0, lt=1.0)
    time_constant: SpoolLag = _num("s", "first-order lag of the spool; 0 is instantaneous, "
                                   "else at least 1e-6 s", 0.0, ge=0.0)


Valve = Annotated[Union[OrificeValve, Iso6358Valve], Field(discriminator="model")]
"""A valve model, chosen by ``model``."""


class Load(Strict):
    """The moving mass ``Mp`` (piston, rod, handle)."""

    mass: float = _num("kg", "moving mass Mp", 2.0, gt=0.0)


class ImpedanceHuman(Strict):
    """A human as a stiffness and damping pulling the handle toward a motion ``x_d(t)``."""

    model: Literal["impedance"] = "impedance"
    stiffness: float = _num("N/m", "arm stiffness", 2000.0, ge=0.0)
    damping: float = _num("N s/m", "arm damping", 50.0, ge=0.0)
    motion: Profile = Field(description="intended motion x_d(t), m")


class ForceHuman(Strict):
    """A human force prescribed as a profile, whatever the motion."""

    model: Literal["force"] = "force"
    force: Profile = Field(description="human force Fh(t), N")


Human = Annotated[Union[ImpedanceHuman, ForceHuman], Field(discriminator="model")]
"""A human model, chosen by ``model``."""


class FreeEnvironment(Strict):
    """No environment: ``Fe = 0``."""

    model: Literal["free"] = "free"


class WallEnvironment(Strict):
    """A unilateral spring-damper at ``position`` that pushes back and never pulls."""

    model: Literal["wall"] = "wall"
    position: float = _num("m", "wall position")
    stiffness: float = _num("N/m", "wall stiffness", gt=0.0)
    damping: float = _num("N s/m", "wall damping", 0.0, ge=0.0)


class SpringEnvironment(Strict):
    """A linear spring-damper about ``rest``: ``Fe = -k (x - rest) - c v``."""

    model: Literal["spring"] = "spring"
    stiffness: float = _num("N/m", "spring stiffness", ge=0.0)
    damping: float = _num("N s/m", "spring damping", 0.0, ge=0.0)
    rest: float = _num("m", "rest position")


class MassEnvironment(Strict):
    """A rigidly carried mass, optionally under gravity along ``-x``: ``Fe = -M (dv/dt + g)``."""

    model: Literal["mass"] = "mass"
    mass: float = _num("kg", "carried mass", gt=0.0)
    gravity: float = _num("m/s^2", "gravitational acceleration along -x", 0.0)


EnvironmentModel = Annotated[
    Union[FreeEnvironment, WallEnvironment, SpringEnvironment, MassEnvironment],
    Field(discriminator="model")]
"""One environment model, chosen by ``model``."""


class Simulation(Strict):
    """Run length, sampling and solver tolerance."""

    duration: float = _num("s", "simulated time", 10.0, gt=0.0)
    output_rate: float = _num("Hz", "rate of the output samples", 1000.0, gt=0.0)
    control_rate: Optional[float] = _num(
        "Hz", "controller sample rate (sample-and-hold); null means continuous: closed and "
        "open_loop inside the right-hand side, other controllers held every 1e-4 s "
        "(docs/physics.md §9)", 1000.0, gt=0.0)
    rtol: float = _num("1", "relative tolerance of the integrator", 1.0e-8, gt=0.0, le=1.0e-2)
    method: Literal["rk4", "dopri5"] = Field(
        "rk4", description="integrator of each hold interval: rk4 (one RK4 step, checked by "
        "its embedded third-order estimate against rtol, Dormand-Prince where it fails) or "
        "dopri5 (adaptive Dormand-Prince 5(4) throughout); docs/physics.md §9")


class SensorNoise(Strict):
    """Standard deviation of the Gaussian noise added to each measured channel (0: exact)."""

    x: float = _num("m", "noise on the measured position", 0.0, ge=0.0)
    v: float = _num("m/s", "noise on the measured velocity", 0.0, ge=0.0)
    p: float = _num("Pa", "noise on the measured chamber pressure", 0.0, ge=0.0)
    T: float = _num("K", "noise on the measured chamber temperature", 0.0, ge=0.0)
    Fh: float = _num("N", "noise on the measured human force", 0.0, ge=0.0)
    Fe: float = _num("N", "noise on the measured environment force", 0.0, ge=0.0)


class Sensors(Strict):
    """What the controller measures: noise, delay, and whether it has a temperature sensor.

    Applied to the controller's measurements only; the monitor always uses the true
    signals. The defaults are ideal sensors.
    """

    noise: SensorNoise = Field(SensorNoise(), description="Gaussian noise per channel")
    delay: float = _num("s", "measurement delay, rounded to a whole number of control periods",
                        0.0, ge=0.0)
    seed: int = Field(0, ge=0, strict=True, description="seed of the noise generator: the same "
                                                        "seed gives the same run")
    temperature_measured: bool = Field(True, strict=True, description="false: the controller "
                                       "gets no temperature (nan) and assumes ambient")


class Monitor(Strict):
    """The passivity monitor: which storage function decides the verdict, and its tolerance."""

    storage: Literal["exergy", "adiabatic", "isothermal"] = Field(
        "exergy", description="storage function of the chamber (docs/physics.md §7)")
    tolerance: float = _num("J", "margin below -tolerance is a violation", 1.0e-6, ge=0.0)
    residual_tolerance: float = _num(
        "1", "largest relative exergy residual (docs/physics.md §8) of a trusted verdict; "
        "above it report.json says \"trusted\": false", 1.0e-6, gt=0.0)


def _as_controller_config(value: Any) -> BaseModel:
    """Check (or validate) one controller config; ``ValueError`` with the reasons if bad."""
    if isinstance(value, BaseModel):
        name = getattr(value, "type", None)
        reg = _registry()
        if name in reg.names() and reg.problem(name) is None and isinstance(
                value, reg.config_model(name)):
            return value
        raise ValueError(f"not the config of a registered controller: {type(value).__name__}")
    config, issues = _validate_controller(value, ())
    if config is None:
        raise ValueError("; ".join(f"{dotted(p) or 'controller'}: {m}" for p, m in issues))
    return config


class Scenario(Strict):
    """A validated scenario (docs/reference.md, "Scenario YAML"): one field per YAML section.

    Attributes
    ----------
    base_dir : Path
        Folder of the scenario file; table profiles are relative to it. Not a field: it
        does not appear in :func:`dump` and does not take part in equality.
    source : str
        The file name used in messages.
    """

    name: str = Field(pattern=r"^[a-z0-9_-]+$", strict=True, max_length=MAX_NAME_LENGTH,
                      description="scenario name: lower-case letters, digits, '_' and '-', "
                                  f"at most {MAX_NAME_LENGTH} characters (it names the run "
                                  "folder)")
    description: str = Field("", strict=True, description="free text")
    ambient: Ambient = Field(Ambient(), description="the atmosphere")
    supply: Supply = Field(Supply(), description="the compressed-air supply")
    gas: Gas = Field(Gas(), description="gas properties")
    actuator: Actuator = Field(Actuator(), description="the cylinder")
    valve: Valve = Field(OrificeValve(), description="the valve")
    load: Load = Field(Load(), description="the moving mass")
    human: Human = Field(description="the human model")
    environment: tuple[EnvironmentModel, ...] = Field(
        (FreeEnvironment(),), min_length=1,
        description="environment models whose forces add (one mapping or a list)")
    controller: BaseModel = Field(
        description="the controller: a mapping with a registered 'type'")
    controllers: Optional[tuple[BaseModel, ...]] = Field(
        None, description="controllers for 'hpa compare'; null means [controller]")
    simulation: Simulation = Field(Simulation(), description="run length and sampling")
    sensors: Sensors = Field(Sensors(), description="the controller's sensors: noise, delay")
    monitor: Monitor = Field(Monitor(), description="the passivity monitor")

    _base_dir: Optional[Path] = PrivateAttr(None)
    _source: str = PrivateAttr("<scenario>")
    _bundled: Optional[str] = PrivateAttr(None)
    _validated: Optional[dict] = PrivateAttr(None)
    """The field values as validation left them (:func:`validated`): a copy made around
    validation (``model_copy(update=...)``, ``model_construct``) no longer holds them."""

    @property
    def base_dir(self) -> Path:
        """Folder of the scenario file, for table profiles (the current folder for a
        scenario not read from a file, looked up when asked: validating one never needs
        the current folder to exist)."""
        return self._base_dir if self._base_dir is not None else Path(".").absolute()

    @property
    def source(self) -> str:
        """The file name used in messages."""
        return self._source

    @property
    def bundled(self) -> str | None:
        """The bundled scenario's name when this one was loaded by it (``hpa run
        paper-sinusoid``), else None."""
        return self._bundled

    @property
    def initial_temperature(self) -> float:
        """``actuator.initial.T``, or ``ambient.T`` where it is null, K."""
        T = self.actuator.initial.T
        return self.ambient.T if T is None else T

    @field_validator("valve", mode="before")
    @classmethod
    def _valve_default_model(cls, v: Any, info: ValidationInfo) -> Any:
        act = info.data.get("actuator")
        if (isinstance(v, Mapping) and "configuration" not in v
                and isinstance(act, Actuator) and act.double):
            v = {**v, "configuration": "five_three"}  # the double-acting default
        elif (isinstance(v, BaseModel) and isinstance(act, Actuator) and act.double
              and "configuration" not in v.model_fields_set):
            v = v.model_copy(update={"configuration": "five_three"})
        return _default_tag(v, "model", "orifice")

    @field_validator("environment", mode="before")
    @classmethod
    def _environment_list(cls, v: Any) -> Any:
        if isinstance(v, (Mapping, BaseModel)):
            return (v,)
        if isinstance(v, (list, tuple)):
            return tuple(v)
        raise ValueError(f"expected an environment mapping or a list of them, got {show(v)}")

    @field_validator("controller", mode="plain")
    @classmethod
    def _controller(cls, v: Any) -> BaseModel:
        return _as_controller_config(v)

    @field_validator("controllers", mode="plain")
    @classmethod
    def _controllers(cls, v: Any) -> Optional[tuple[BaseModel, ...]]:
        if v is None:
            return None
        if not isinstance(v, (list, tuple)) or not v:
            raise ValueError(f"expected a non-empty list of controller mappings, got {show(v)}")
        return tuple(_as_controller_config(c) for c in v)

    @field_serializer("controller", "controllers")
    def _dump_controllers(self, v: Any, info: SerializationInfo) -> Any:
        if v is None:
            return None
        if isinstance(v, BaseModel):
            return v.model_dump(mode=info.mode)
        return [c.model_dump(mode=info.mode) for c in v]

    @model_validator(mode="after")
    def _cross(self, info: ValidationInfo) -> "Scenario":
        if (info.context or {}).get(_SKIP_CROSS):
            return self
        issues = _cross_checks(self, None)
        if issues:
            raise ValueError("; ".join(f"{dotted(p)}: {m}" for p, m in issues))
        return self

    def with_overrides(self, overrides: Mapping[str, Any] | Sequence[str] | str,
                       origin: str = "--set") -> "Scenario":
        """A validated copy with fields overridden by dotted path, as ``--set`` does.

        Parameters
        ----------
        overrides : mapping or sequence of str
            ``{"actuator.heat_transfer.K": 2.0}``, or ``--set`` lines
            ``["actuator.heat_transfer.K=2.0"]`` (the value parsed as YAML); list entries by
            integer index (``environment.0.stiffness``).
        origin : str
            What the messages call the overrides: ``--set``, or ``overrides`` for the Python
            API (:func:`amplifier.load`).

        Returns
        -------
        Scenario
            Same ``source`` and ``base_dir``; every field and cross-field check run again.

        Raises
        ------
        ScenarioError
            With every problem, in the words ``--set`` uses (``source: actuator.bore: must
            be > 0 m, got -0.04 (from --set actuator.bore=-0.04)``).
        """
        new = from_dict(to_dict(self), source=self.source, base_dir=self.base_dir,
                        overrides=override_lines(overrides), origin=origin)
        new._bundled = self._bundled
        return new

    def __eq__(self, other: object) -> bool:
        """Equal fields (``base_dir`` and ``source`` are not compared)."""
        if not isinstance(other, Scenario):
            return NotImplemented
        return self.__dict__ == other.__dict__

    def __hash__(self) -> int:
        return hash(tuple(self.__dict__.values()))


# ------------------------------------------------------------------ cross-field checks


def _walk_tables(value: Any, path: tuple) -> Iterator[tuple[tuple, Table]]:
    """Every table profile inside ``value`` with its dotted path (tuple)."""
    if isinstance(value, Table):
        yield path, value
    elif isinstance(value, BaseModel):
        for name in type(value).model_fields:
            yield from _walk_tables(getattr(value, name), path + (name,))
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            yield from _walk_tables(item, path + (i,))


def _cross_checks(s: Scenario, base_dir: Path | None, tables: bool = False
                  ) -> list[tuple[tuple, str]]:
    """Checks that involve more than one field, as ``(path, message)`` pairs."""
    return [(path, msg) for path, msg, _ in _cross_checks_with_fields(s, base_dir, tables)]


def _cross_checks_with_fields(s: Scenario, base_dir: Path | None, tables: bool = False
                              ) -> list[tuple[tuple, str, tuple[tuple, ...]]]:
    """:func:`_cross_checks` with, for each problem, the field paths it depends on."""
    issues: list[tuple[tuple, str, tuple[tuple, ...]]] = []
    if not s.supply.p > s.ambient.p:
        issues.append((("supply", "p"),
                       f"must be > ambient.p ({fmt(s.ambient.p)} Pa), got {show(s.supply.p)}",
                       (("supply", "p"), ("ambient", "p"))))
    act = s.actuator
    if isinstance(act.initial.p, float) and act.initial.p > s.supply.p:
        issues.append((("actuator", "initial", "p"),
                       f"must be <= supply.p ({fmt(s.supply.p)} Pa): the valve cannot fill "
                       f"the chamber above the supply, got {show(act.initial.p)}",
                       (("actuator", "initial", "p"), ("supply", "p"))))
    if not 0.0 <= act.initial.x <= act.stroke:
        issues.append((("actuator", "initial", "x"),
                       f"must be within the stroke, 0 <= x <= actuator.stroke "
                       f"({fmt(act.stroke)} m), got {show(act.initial.x)}",
                       (("actuator", "initial", "x"), ("actuator", "stroke"))))
    issues += _actuator_checks(s)
    issues += _equilibrium().problems(s)
    if (isinstance(act.heat_transfer, IsothermalHeat) and act.initial.T is not None
            and not math.isclose(act.initial.T, s.ambient.T, rel_tol=1e-12, abs_tol=0.0)):
        issues.append((("actuator", "initial", "T"),
                       f"with heat_transfer isothermal must equal ambient.T "
                       f"({fmt(s.ambient.T)} K) or be null, got {show(act.initial.T)}",
                       (("actuator", "initial", "T"), ("actuator", "heat_transfer"),
                        ("ambient", "T"))))
    entries: list[tuple[tuple, BaseModel]] = [(("controller",), s.controller)]
    entries += [(("controllers", i), c) for i, c in enumerate(s.controllers or ())]
    for prefix, cfg in entries:
        issues += _rho_checks(cfg, prefix)
        mv = getattr(cfg, "virtual_mass", None)
        if isinstance(mv, (int, float)) and not s.load.mass + mv > 0.0:
            issues.append((prefix + ("virtual_mass",),
                           f"load.mass + {dotted(prefix)}.virtual_mass (ML = Mp + Mv) must be "
                           f"> 0 kg, got {show(s.load.mass)} + {show(mv)} = "
                           f"{show(s.load.mass + mv)}",
                           (prefix + ("virtual_mass",), ("load", "mass"))))
    if s.controllers:
        first: dict[str, int] = {}
        for i, cfg in enumerate(s.controllers):
            if cfg.type in first:
                issues.append((("controllers", i, "type"),
                               f"controller {cfg.type!r} is listed twice (also at controllers."
                               f"{first[cfg.type]}); 'hpa compare' names run folders after it",
                               (("controllers",),)))
            first.setdefault(cfg.type, i)
    issues += _size_checks(s)
    if tables:
        for path, table in _walk_tables(s, ()):
            try:
                read_table(table_path(base_dir, table.file))
            except ValueError as exc:
                issues.append((path + ("file",), str(exc), (path,)))
    return issues


DOUBLE_KEYS = (("actuator", "rod_diameter"), ("actuator", "dead_length_rod"),
               ("actuator", "initial", "p_rod"), ("actuator", "initial", "T_rod"))
"""The keys that only a double-acting actuator takes (docs/physics.md §10)."""


def _actuator_checks(s: Scenario) -> list[tuple[tuple, str, tuple[tuple, ...]]]:
    """The single/double-acting consistency of actuator, valve and open-loop commands."""
    issues: list[tuple[tuple, str, tuple[tuple, ...]]] = []
    act = s.actuator
    kind = ("actuator", "type")
    config = ("valve", "configuration")
    if not act.double:
        for path in DOUBLE_KEYS:
            owner = act.initial if len(path) == 3 else act
            if getattr(owner, path[-1]) is not None:
                issues.append((path, "applies to actuator.type double_acting only (this "
                               "actuator is single_acting); remove it or set actuator.type: "
                               "double_acting", (path, kind)))
        if s.valve.configuration != "three_way":
            issues.append((config, f"{s.valve.configuration} needs actuator.type "
                           "double_acting; a single chamber takes three_way",
                           (config, kind)))
    else:
        if act.atmosphere_area is not None:
            issues.append((("actuator", "atmosphere_area"), "does not apply to a double-acting "
                           "actuator (the rod in the atmosphere is pi rod_diameter^2/4); "
                           "remove it", (("actuator", "atmosphere_area"), kind)))
        if act.rod_diameter is not None and act.rod_diameter >= act.bore:
            issues.append((("actuator", "rod_diameter"), f"must be < actuator.bore "
                           f"({fmt(act.bore)} m): the rod side needs an annulus, got "
                           f"{show(act.rod_diameter)}",
                           (("actuator", "rod_diameter"), ("actuator", "bore"))))
        if act.initial.p_rod is not None and act.initial.p_rod > s.supply.p:
            issues.append((("actuator", "initial", "p_rod"), f"must be <= supply.p "
                           f"({fmt(s.supply.p)} Pa): the valve cannot fill the rod side above "
                           f"the supply, got {show(act.initial.p_rod)}",
                           (("actuator", "initial", "p_rod"), ("supply", "p"))))
        T_rod = act.initial.T_rod
        if (isinstance(act.heat_transfer, IsothermalHeat) and T_rod is not None
                and not math.isclose(T_rod, s.ambient.T, rel_tol=1e-12, abs_tol=0.0)):
            issues.append((("actuator", "initial", "T_rod"),
                           f"with heat_transfer isothermal must equal ambient.T "
                           f"({fmt(s.ambient.T)} K) or be null, got {show(T_rod)}",
                           (("actuator", "initial", "T_rod"), ("actuator", "heat_transfer"),
                            ("ambient", "T"))))
        if s.valve.configuration == "three_way":
            issues.append((config, "three_way serves one chamber; a double_acting actuator "
                           "takes five_three (the default) or dual_three_way",
                           (config, kind)))
    for prefix, cfg in _controller_entries(s):  # wrapped ones too (an energy_tank's inner)
        if (getattr(cfg, "command_rod", None) is not None
                and s.valve.configuration != "dual_three_way"):
            issues.append((prefix + ("command_rod",), "needs valve.configuration "
                           "dual_three_way (a rod-side valve of its own), got "
                           f"{s.valve.configuration}", (prefix + ("command_rod",), config)))
    return issues


def _controller_entries(s: Scenario) -> Iterator[tuple[tuple, BaseModel]]:
    """``(path, config)`` of every controller config of ``s``: ``controller``, each entry of
    ``controllers`` and, inside each, the controllers it wraps (``inner``, ``inner.inner``)."""
    entries: list[tuple[tuple, BaseModel]] = [(("controller",), s.controller)]
    entries += [(("controllers", i), c) for i, c in enumerate(s.controllers or ())]
    for prefix, cfg in entries:
        while isinstance(cfg, BaseModel):
            yield prefix, cfg
            prefix, cfg = prefix + ("inner",), getattr(cfg, "inner", None)


def _size_checks(s: Scenario) -> list[tuple[tuple, str, tuple[tuple, ...]]]:
    """What a run would ask for, against :mod:`amplifier.limits` (samples, memory, disk).

    Estimated before anything is allocated, so that ``duration: 1e9`` is refused at
    validation, naming the field, rather than failing for memory during the run.
    """
    sim, issues = s.simulation, []
    n_out = sim.duration * sim.output_rate
    if not n_out <= MAX_OUTPUT_SAMPLES:
        need = size_words(n_out * BYTES_PER_OUTPUT_SAMPLE)
        issues.append((("simulation", "duration"),
                       f"duration * output_rate = {n_out:.3g} output samples, more than the "
                       f"limit of {MAX_OUTPUT_SAMPLES:.3g} (the record would need about {need} "
                       f"of memory or disk); shorten the run or lower simulation.output_rate",
                       (("simulation", "duration"), ("simulation", "output_rate"))))
    rate = CONTINUOUS_CONTROL_RATE if sim.control_rate is None else sim.control_rate
    n_ctl = sim.duration * rate
    if not n_ctl <= MAX_CONTROL_STEPS:
        issues.append((("simulation", "duration"),
                       f"duration * control_rate = {n_ctl:.3g} control intervals, more than "
                       f"the limit of {MAX_CONTROL_STEPS:.3g}; shorten the run or lower "
                       f"simulation.control_rate",
                       (("simulation", "duration"), ("simulation", "control_rate"))))
    n_delay = s.sensors.delay * rate
    if not n_delay <= MAX_DELAY_SAMPLES:
        issues.append((("sensors", "delay"),
                       f"a delay of {n_delay:.3g} control periods (delay * control_rate), more "
                       f"than the limit of {MAX_DELAY_SAMPLES:.3g} buffered measurements, got "
                       f"{show(s.sensors.delay)}",
                       (("sensors", "delay"), ("simulation", "control_rate"))))
    return issues


def _rho_checks(cfg: BaseModel, prefix: tuple) -> list[tuple[tuple, str, tuple[tuple, ...]]]:
    """A controller's ``rho`` field (and its ``inner``'s) is a supply-rate gain, ``>= 0``
    (docs/physics.md §6), whether or not its ``Config`` bounds it: a plug-in's is held to
    the bundled controllers' message."""
    issues = []
    rho = getattr(cfg, "rho", None) if "rho" in type(cfg).model_fields else None
    if isinstance(rho, (int, float)) and not rho >= 0.0:
        issues.append((prefix + ("rho",), f"must be >= 0, got {fmt(rho)}", (prefix + ("rho",),)))
    inner = getattr(cfg, "inner", None)
    if isinstance(inner, BaseModel):
        issues += _rho_checks(inner, prefix + ("inner",))
    return issues


def _controller_depth(raw: Any) -> int:
    """How many controllers are nested in ``raw`` through ``inner`` (1 for a plain one)."""
    depth = 0
    while isinstance(raw, Mapping) and depth <= MAX_CONTROLLER_DEPTH:
        depth += 1
        raw = raw.get("inner")
    return depth


def _validate_controller(raw: Any, prefix: tuple) -> tuple[BaseModel | None, list[tuple[tuple, str]]]:
    """Validate one controller mapping with its registered config model."""
    reg = _registry()
    names = reg.names()
    listed = ", ".join(repr(n) for n in names)
    if not isinstance(raw, Mapping):
        return None, [(prefix, f"expected a controller mapping with a 'type' ({listed}), "
                               f"got {show(raw)}")]
    if "type" not in raw:
        hint = suggest("type", [k for k in raw if isinstance(k, str)])
        extra = f" (found {hint.split(chr(39))[1]!r}: a typo for 'type'?)" if hint else ""
        return None, [(prefix + ("type",), f"required field missing; must be one of {listed}{extra}")]
    name = raw["type"]
    if not isinstance(name, str):
        return None, [(prefix + ("type",), f"expected a controller name, got {show(name)} "
                                           f"(registered: {listed})")]
    if name not in names:
        hint = suggest(name, names)
        return None, [(prefix + ("type",),
                       f"unknown controller {show(name)}{hint + '?' if hint else ''} "
                       f"(registered: {listed})")]
    if _controller_depth(raw) > MAX_CONTROLLER_DEPTH:
        return None, [(prefix, f"controllers wrapped more than {MAX_CONTROLLER_DEPTH} deep "
                               f"through 'inner' (at most {MAX_CONTROLLER_DEPTH})")]
    try:
        model = reg.config_model(name)
    except reg.PluginError as exc:  # a plug-in that fails to load or clashes: its one line
        return None, [(prefix + ("type",), str(exc))]
    try:
        return model.model_validate(dict(raw)), []
    except ValidationError as exc:
        return None, converted(exc, model, prefix)


def _plain(value: Any) -> Any:
    """A deep copy with numpy scalars turned into Python numbers."""
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return copy.deepcopy(value)


def _without(data: Any, path: tuple) -> bool:
    """Delete the value at ``path`` from nested dicts/lists in place; False if not there."""
    for key in path[:-1]:
        if isinstance(data, Mapping) and key in data:
            data = data[key]
        elif isinstance(data, list) and isinstance(key, int) and 0 <= key < len(data):
            data = data[key]
        else:
            return False
    if isinstance(data, dict) and path and path[-1] in data:
        del data[path[-1]]
        return True
    return False


def _cross_checks_around(data: Mapping[str, Any], issues: Sequence[tuple[tuple, str]],
                         base_dir: Path | None) -> list[tuple[tuple, str]]:
    """Cross-field problems among the fields that are valid, while others are not.

    The invalid fields are dropped (their defaults stand in), the rest is validated again,
    and a cross-field problem is kept only if none of the fields it depends on was dropped,
    so that every problem is reported at once and none is made up by a default.
    """
    repaired = copy.deepcopy(_plain(dict(data)))
    if isinstance(repaired.get("environment"), Mapping):
        repaired["environment"] = [repaired["environment"]]
    dropped = []
    for path, _ in issues:
        if _without(repaired, path):
            dropped.append(path)
    if len(dropped) != len(issues):
        return []  # a problem that is not a droppable field (a missing section, a type error)
    try:
        s = Scenario.model_validate(repaired, context={_SKIP_CROSS: True})
    except ValidationError:
        return []

    def related(a: tuple, b: tuple) -> bool:
        n = min(len(a), len(b))
        return a[:n] == b[:n]

    return _attributed([(path, msg, fields) for path, msg, fields
                        in _cross_checks_with_fields(s, base_dir, tables=True)
                        if not any(related(f, d) for f in fields for d in dropped)], data)


_ABSENT = object()


def _given(data: Any, path: Sequence) -> bool:
    """Whether the user's raw scenario ``data`` (overrides applied) gives ``path`` itself,
    rather than leaving it to its default; a controller already validated counts the keys
    it was given (``model_fields_set``)."""
    node = data
    for i, key in enumerate(path):
        if isinstance(node, BaseModel):
            if key not in node.model_fields_set:
                return False
            node = getattr(node, key)
        elif isinstance(node, Mapping):
            if key == 0 and i == 1 and path[0] == "environment":
                continue  # one environment mapping, indexed as a list of one
            node = node.get(key, _ABSENT)
        elif isinstance(node, (list, tuple)) and isinstance(key, int) and 0 <= key < len(node):
            node = node[key]
        else:
            return False
        if node is _ABSENT:
            return False
    return True


def _attributed(issues: Sequence[tuple[tuple, str, tuple[tuple, ...]]], data: Any
                ) -> list[tuple[tuple, str]]:
    """Cross-field problems, each on a field the user wrote.

    A problem found on a field left to its default (``actuator.initial.x`` against a
    ``stroke`` the user shortened) is reported on the field it depends on that the user
    did write, saying which default it conflicts with: no message names only a field the
    user never set.
    """
    out = []
    for path, msg, fields in issues:
        written = None
        if not _given(data, path):
            written = next((f for f in fields if tuple(f) != tuple(path) and _given(data, f)),
                           None)
        if written is None:
            out.append((path, msg))
        else:
            out.append((tuple(written), f"{dotted(path)} (left at its default): {msg}"))
    return out


def _validate(data: Mapping[str, Any], base_dir: Path | None
              ) -> tuple[Scenario | None, list[tuple[tuple, str]]]:
    """Validate a plain mapping; return the scenario or every ``(path, message)`` problem."""
    data = dict(data)
    issues: list[tuple[tuple, str]] = []
    failed: set[str] = set()
    for key in ("environment", "controllers"):  # cheap, before any entry is validated
        value = data.get(key)
        if isinstance(value, (list, tuple)) and len(value) > MAX_ENVIRONMENTS:
            issues.append(((key,), f"a list of {len(value)} entries, more than the limit of "
                                   f"{MAX_ENVIRONMENTS}"))
            failed.add(key)
            del data[key]
    if "controller" in data:
        cfg, found = _validate_controller(data["controller"], ("controller",))
        if cfg is None:
            failed.add("controller")
            del data["controller"]
            issues += found
        else:
            data["controller"] = cfg
    raw_list = data.get("controllers")
    if raw_list is not None:
        if not isinstance(raw_list, (list, tuple)) or not raw_list:
            issues.append((("controllers",), f"expected a non-empty list of controller "
                                             f"mappings, got {show(raw_list)}"))
            failed.add("controllers")
            del data["controllers"]
        else:
            configs = []
            for i, item in enumerate(raw_list):
                cfg, found = _validate_controller(item, ("controllers", i))
                issues += found
                configs.append(cfg)
            if any(c is None for c in configs):
                failed.add("controllers")
                del data["controllers"]
            else:
                data["controllers"] = tuple(configs)
    scenario = None
    try:
        scenario = Scenario.model_validate(data, context={_SKIP_CROSS: True})
    except ValidationError as exc:
        for e in exc.errors(include_url=False):
            loc = e.get("loc", ())
            if loc and loc[0] in failed:
                continue
            issues += converted_one(e, Scenario)
    if scenario is not None and not issues:
        issues += _attributed(_cross_checks_with_fields(scenario, base_dir, tables=True), data)
    elif issues and not failed:
        issues += _cross_checks_around(data, issues, base_dir)
    if isinstance(data.get("environment"), Mapping):  # written as one mapping: no index
        issues = [(p[:1] + p[2:], m) if p[:2] == ("environment", 0) else (p, m)
                  for p, m in issues]
    return (scenario if not issues else None), issues


# ------------------------------------------------------------------ overrides


def _set_path(data: dict, parts: Sequence[str], value: Any) -> str | None:
    """Set ``value`` at ``parts`` inside ``data`` (creating mappings); the reason if it cannot."""
    node: Any = data
    trail: list[str] = []
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            if not re.fullmatch(r"[0-9]+", part):
                return f"{dotted(trail)} is a list: expected an integer index, got {part!r}"
            idx = int(part)
            if idx >= len(node):
                return (f"{dotted(trail + [part])}: index {idx} out of range "
                        f"({dotted(trail)} has {len(node)} entries)")
            key: Any = idx
        elif isinstance(node, dict):
            key = part
        else:
            return (f"{dotted(trail)} is {show(node)}, not a mapping: cannot set "
                    f"{part!r} inside it")
        if last:
            node[key] = value
            return None
        if isinstance(node, dict) and node.get(key) is None:
            # a missing section; a list if indexed (environment.0.model=wall)
            nxt = parts[i + 1]
            if re.fullmatch(r"[1-9][0-9]*", nxt):
                return (f"{dotted(trail + [part, nxt])}: index {nxt} out of range "
                        f"({dotted(trail + [part])} is not given; start a list at index 0)")
            node[key] = [{}] if nxt == "0" else {}
        node = node[key]
        trail.append(part)
    return None


class Override(str):
    """A ``PATH=VALUE`` override that an option other than ``--set`` made (``hpa sweep
    --duration 2`` is ``simulation.duration=2.0``): a message it causes names that option,
    ``(from --duration 2.0)``, not a ``--set`` the user never gave.

    Parameters
    ----------
    text : str
        ``PATH=VALUE``.
    origin : str
        The option as the user gave it: ``--duration 2.0``.
    """

    origin: str

    def __new__(cls, text: str, origin: str) -> "Override":
        obj = super().__new__(cls, text)
        obj.origin = origin
        return obj


def _from(text: str, origin: str) -> str:
    """What made override ``text``, for a message: ``--set PATH=VALUE`` or the option of
    an :class:`Override`."""
    return text.origin if isinstance(text, Override) else f"{origin} {text}"


def _apply(data: dict, overrides: Sequence[str], source: str, origin: str = "--set"
           ) -> tuple[dict, list[tuple[tuple[str, ...], str]], list[str]]:
    """Apply ``PATH=VALUE`` overrides in place: ``(data, [(path, text)], problems)``;
    ``origin`` names where they came from in the messages (``--set``; ``overrides`` for
    the Python API)."""
    applied: list[tuple[tuple[str, ...], str]] = []
    problems: list[str] = []
    for text in overrides:
        if not isinstance(text, str) or "=" not in text:
            problems.append(f"{source}: {origin} {text!r}: expected PATH=VALUE, "
                            f"e.g. actuator.heat_transfer.K=2.0")
            continue
        key, _, raw = text.partition("=")
        if key.count(".") >= MAX_SET_PARTS:
            problems.append(f"{source}: {origin} {show(key.strip())}=...: the path has "
                            f"{key.count('.') + 1} parts, more than the limit of "
                            f"{MAX_SET_PARTS}")
            continue
        parts = key.strip().split(".")
        if not key.strip() or any(not p for p in parts):
            problems.append(f"{source}: {origin} {text}: the path {key.strip()!r} has an "
                            f"empty part")
            continue
        try:
            value = parse_value(raw)
        except (yaml.YAMLError, ValueError) as exc:
            reason = (yaml_problem(exc, raw, "value").split(": ", 1)[-1]
                      if isinstance(exc, yaml.YAMLError) else str(exc))
            problems.append(f"{source}: {origin} {text}: {key.strip()}: cannot parse the value: "
                            f"{reason}")
            continue
        if (len(parts) > 1 and parts[0] == "environment" and parts[1].isdigit()
                and isinstance(data.get("environment"), Mapping)):
            data["environment"] = [data["environment"]]
        reason = _set_path(data, parts, value)
        if reason:
            problems.append(f"{source}: {_from(text, origin)}: {reason}")
        else:
            applied.append((tuple(parts), text))
    return data, applied, problems


def apply_overrides(data: Mapping[str, Any], overrides: Sequence[str]) -> dict:
    """A copy of a raw scenario mapping with ``PATH=VALUE`` overrides applied.

    Parameters
    ----------
    data : mapping
        A raw (unvalidated) scenario, e.g. from :func:`to_dict`.
    overrides : sequence of str
        ``a.b.c=VALUE`` with the value parsed as YAML; list entries by integer index.

    Returns
    -------
    dict
        The new mapping; validate it with :func:`from_dict`.

    Raises
    ------
    ScenarioError
        If an override is malformed or its path runs through a non-mapping.
    """
    out, _, problems = _apply(_plain(data), overrides, "<overrides>")
    if problems:
        raise ScenarioError(problems)
    return out


# ------------------------------------------------------------------ public API


def _format(issues: Sequence[tuple[tuple, str]], source: str, lines: Mapping[tuple, int],
            applied: Sequence[tuple[tuple[str, ...], str]], origin: str = "--set"
            ) -> list[str]:
    """Issues as message lines: ``source[:line]: dotted.path: message``, ``(from ORIGIN
    PATH=VALUE)`` after one an override caused."""
    out = []
    for path, msg in issues:
        path = tuple(path)
        strs = tuple(p if isinstance(p, str) else str(p) for p in path)  # keys like `1:`
        depth = next((n for n in range(len(path), 0, -1)
                      if path[:n] in lines or strs[:n] in lines), 0)
        line = lines.get(path[:depth], lines.get(strs[:depth])) if depth else None
        spath = tuple(str(p) for p in path)
        # the override that replaced this value, else the one that created its mapping
        found = next((t for o, t in reversed(applied) if spath[:len(o)] == o), None)
        best = depth
        for opath, text in reversed(applied) if found is None else ():
            common = next((n for n in range(min(len(opath), len(spath)), 0, -1)
                           if spath[:n] == opath[:n]), 0)
            if common > best:
                found, best = text, common
        head = dotted(path)
        body = f"{head}: {msg}" if head else msg
        if found is not None:
            out.append(f"{source}: {body} (from {_from(found, origin)})")
        else:
            out.append(f"{source}:{line}: {body}" if line is not None else f"{source}: {body}")
    return out


def _build(data: Any, source: str, base_dir: Path | None, lines: Mapping[tuple, int],
           overrides: Sequence[str], origin: str = "--set") -> Scenario:
    base = Path(base_dir) if base_dir is not None else Path(".").absolute()
    if data is None:
        raise ScenarioError([f"{source}: the scenario is empty; expected a mapping with at "
                             f"least name, human and controller"])
    if not isinstance(data, Mapping):
        raise ScenarioError([f"{source}: expected a mapping at the top level, got {show(data)}"])
    data = _plain(data)
    data, applied, problems = _apply(data, overrides, source, origin)
    scenario, issues = _validate(data, base)
    problems += _format(issues, source, lines, applied, origin)
    if problems or scenario is None:
        raise ScenarioError(problems or [f"{source}: invalid scenario"])
    scenario._source = source
    scenario._base_dir = base
    return mark_validated(scenario)


def mark_validated(s: Scenario) -> Scenario:
    """Record that ``s``'s fields are what validation produced (for :func:`validated`); only
    for a scenario that was just validated, or copied with values known to be valid."""
    s._validated = dict(s.__dict__)
    return s


def validated(s: Scenario) -> Scenario:
    """``s`` where its fields are those validation produced, else ``s`` validated again.

    A :class:`Scenario` is frozen, but pydantic's ``model_copy(update=...)`` and
    ``model_construct`` make one without validating; what simulates calls this first, so no
    such copy runs unchecked. The check of a validated scenario compares the field
    objects by identity, or by equality where a deep copy made new ones (microseconds);
    validating again costs a full :func:`from_dict`.

    Returns
    -------
    Scenario
        ``s``, or its validated equal (same ``source`` and ``base_dir``).

    Raises
    ------
    TypeError
        If ``s`` is not a :class:`Scenario`.
    ScenarioError
        With every problem, in the words of :func:`load`.
    """
    if not isinstance(s, Scenario):
        raise TypeError(f"scenario: expected a Scenario (amplifier.load), got "
                        f"{type(s).__name__}")
    if _unchanged(s._validated, s.__dict__):
        return s
    try:
        data = to_dict(s)
    except Exception as exc:  # a field holding something that is not scenario data at all
        raise ScenarioError([f"{s.source}: cannot be validated: {exc}"]) from None
    data.update({k: _plain(v) for k, v in s.__dict__.items() if k not in type(s).model_fields})
    new = from_dict(data, source=s.source, base_dir=s.base_dir)
    new._bundled = s._bundled
    return new


def _unchanged(seen: dict | None, now: dict) -> bool:
    """Whether the fields ``now`` are those validation left (``seen``): the same objects
    (a copy, a pickle), or equal ones (a deep copy whose record was copied apart)."""
    if seen is None or seen.keys() != now.keys():
        return False
    for key, value in now.items():
        old = seen[key]
        if old is value:
            continue
        try:
            if not (type(old) is type(value) and old == value):
                return False
        except Exception:  # not comparable: not what validation left
            return False
    return True


def override_lines(overrides: Mapping[str, Any] | Sequence[str] | str | None) -> list[str]:
    """``PATH=VALUE`` lines (``--set``) from a mapping ``{path: value}`` or a sequence of
    lines (one line alone may be a string)."""
    if overrides is None:
        return []
    if isinstance(overrides, str):
        return [overrides]
    if isinstance(overrides, Mapping):
        # JSON is YAML 1.2: numbers round-trip exactly and strings stay strings
        return [f"{path}={json.dumps(_plain(value))}" for path, value in overrides.items()]
    return list(overrides)


def from_dict(data: Mapping[str, Any], source: str = "<scenario>",
              base_dir: Path | None = None, overrides: Sequence[str] = (),
              origin: str = "--set") -> Scenario:
    """Validate an already-parsed scenario mapping.

    Parameters
    ----------
    data : mapping
        The scenario as plain Python data (not modified).
    source : str
        Name used in messages.
    base_dir : Path, optional
        Folder that table profiles are relative to; the current folder by default.
    overrides : sequence of str
        ``PATH=VALUE`` overrides applied before validation.
    origin : str
        What the messages call the overrides (``--set``; ``overrides`` for the Python API).

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        With every problem found.
    """
    return _build(data, source, base_dir, {}, overrides, origin)


def loads(text: str, source: str = "<scenario>", base_dir: Path | None = None,
          overrides: Sequence[str] = (), origin: str = "--set") -> Scenario:
    """Parse and validate scenario YAML text (see :func:`load`)."""
    data, lines, problems = parse_yaml(text, source)
    if problems:
        raise ScenarioError(problems)
    return _build(data, source, base_dir, lines, overrides, origin)


def load(path: str | Path, overrides: Sequence[str] = (), origin: str = "--set") -> Scenario:
    """Read, override and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        The YAML file; table profiles are relative to its folder. When no such file
        exists, the name of a bundled scenario (``paper-sinusoid``; :mod:`amplifier.bundled`).
    overrides : sequence of str
        ``a.b.c=VALUE`` overrides (``--set``), the value parsed as a YAML scalar; list
        entries by integer index (``environment.1.stiffness=1e6``).
    origin : str
        What the messages call the overrides: ``--set`` (the command line), ``overrides``
        (the Python API), ``--duration``.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        With every problem found (unreadable file, YAML syntax, python tags, duplicate
        keys, unknown keys, bad values, cross-field checks, missing table files).
    """
    from amplifier import bundled

    p, name = bundled.locate(path)  # a file, else ./NAME.yaml, else a bundled name
    source = str(p) if p != Path(path) else str(path)
    hint = bundled.not_found_hint(path) if not (p.exists() or p.is_symlink()) else ""
    try:
        text = read_limited(p, MAX_SCENARIO_BYTES, "scenario file").decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError([f"{source}: no such file{hint}"]) from None
    except InputTooLarge as exc:
        raise ScenarioError([f"{source}: {exc}"]) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError([f"{source}: not UTF-8 text ({exc.reason} at byte {exc.start})"]) from None
    except OSError as exc:
        raise ScenarioError([f"{source}: cannot read: {exc.strerror or exc}"]) from None
    s = loads(text, source=source, base_dir=p.absolute().parent, overrides=overrides,
              origin=origin)
    s._bundled = name
    return s


def to_dict(s: Scenario) -> dict:
    """The scenario as plain data with every default filled in (what :func:`dump` writes)."""
    data = s.model_dump(mode="json", warnings=False)
    if len(data["environment"]) == 1:
        data["environment"] = data["environment"][0]
    return data


def table_files(s: Scenario, tables_dir: str = "tables") -> dict[str, Path]:
    """Where a self-contained copy of ``s`` keeps its table files: ``{relative name: source}``.

    A copy of the scenario kept in another folder (a run folder, ``worst.yaml``) cannot
    point back at the original tables (table paths stay inside the scenario's folder), so
    the tables are copied next to it under ``tables_dir``; :func:`dump` with the same
    ``tables_dir`` writes these names.
    """
    names: dict[Path, str] = {}
    for _, table in _walk_tables(s, ()):
        src = table_path(s.base_dir, table.file)
        if src not in names:
            names[src] = f"{tables_dir}/{len(names)}-{src.name}"
    return {rel: src for src, rel in names.items()}


def dump(s: Scenario, *, tables_dir: str | None = None) -> str:
    """YAML text of the scenario with every default filled in.

    ``load`` of the text gives an equal :class:`Scenario`.

    Parameters
    ----------
    s : Scenario
    tables_dir : str, optional
        Write table profile files as the names :func:`table_files` gives them under
        ``tables_dir``, for a copy of the scenario kept in another folder with its tables
        copied next to it.

    Returns
    -------
    str
    """
    data = to_dict(s)
    if tables_dir is not None:
        renamed = {src: rel for rel, src in table_files(s, tables_dir).items()}
        for path, table in _walk_tables(s, ()):
            if path[:1] == ("environment",) and isinstance(data["environment"], dict):
                path = path[:1] + path[2:]
            node: Any = data
            for p in path:
                node = node[p]
            node["file"] = renamed[table_path(s.base_dir, table.file)]
    return yaml.dump(data, Dumper=Dumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True, width=100)


def controller_configs(s: Scenario) -> list[BaseModel]:
    """The controllers for ``hpa compare``: ``s.controllers`` if given, else ``[s.controller]``."""
    return list(s.controllers) if s.controllers else [s.controller]


def with_controller(s: Scenario, config: BaseModel | Mapping[str, Any]) -> Scenario:
    """A copy of ``s`` run by another controller.

    Parameters
    ----------
    s : Scenario
    config : pydantic model or mapping
        A validated controller config, or a mapping with a registered ``type``.

    Returns
    -------
    Scenario
        Same ``base_dir`` and ``source``; the cross-field checks are re-run.

    Raises
    ------
    ScenarioError
        If the config is not valid for a registered controller or fails a cross check.
    """
    if isinstance(config, BaseModel):
        try:
            cfg = _as_controller_config(config)
        except ValueError as exc:
            raise ScenarioError([f"{s.source}: controller: {exc}"]) from None
    else:
        cfg, issues = _validate_controller(config, ("controller",))
        if cfg is None:
            raise ScenarioError(_format(issues, s.source, {}, ()))
    new = validated(s).model_copy(update={"controller": cfg})
    issues = _cross_checks(new, s.base_dir, tables=True)
    if issues:
        raise ScenarioError(_format(issues, s.source, {}, ()))
    return mark_validated(new)


SHARED_CONTROLLER_KEYS = ("rho", "virtual_mass")
"""Keys a controller not listed in a scenario takes from its ``controller:`` (the task's
amplification ``rho`` and virtual mass ``Mv``, docs/physics.md §6)."""


def controller_by_name(s: Scenario, name: str, option: str = "--controller") -> BaseModel:
    """The config of controller ``name`` for ``hpa run --controller NAME``.

    The entry of ``s.controllers`` (or ``s.controller``) of that type, else ``name``'s
    defaults with the task's amplification (:data:`SHARED_CONTROLLER_KEYS`, e.g. ``rho``
    and ``virtual_mass``) taken from ``s.controller`` where both have the key, so that
    controllers compared on one scenario amplify alike. ``option`` is the command-line
    option named in the messages.

    Raises
    ------
    ScenarioError
        If ``name`` is not registered, or needs keys that have no default.
    """
    reg = _registry()
    names = reg.names()
    if name not in names:
        hint = suggest(name, names)
        raise ScenarioError([f"{s.source}: {option}: unknown controller {name!r}"
                             f"{hint + '?' if hint else ''} (registered: "
                             + ", ".join(repr(n) for n in names) + ")"])
    try:
        model = reg.config_model(name)
    except reg.PluginError as exc:
        raise ScenarioError([f"{s.source}: {option}: {exc}"]) from None
    for cfg in controller_configs(s) + [s.controller]:
        if cfg.type == name:
            return cfg
    raw: dict[str, Any] = {"type": name}
    for key in SHARED_CONTROLLER_KEYS:  # the task's amplification, not the defaults'
        if key in model.model_fields and hasattr(s.controller, key):
            raw[key] = getattr(s.controller, key)
    try:
        return model.model_validate(raw)
    except ValidationError as exc:
        missing = [dotted(p) for p, _ in converted(exc, model)]
        raise ScenarioError([f"{s.source}: {option} {name}: controller {name!r} needs "
                             f"{', '.join(missing)}: give it in the scenario's controllers: "
                             f"list"]) from None


def _is_controller_override(text: str) -> bool:
    """Whether a ``--set``/``--vary`` text sets a key of ``controller`` (``controller.rho=2``)."""
    return isinstance(text, str) and text.partition("=")[0].strip().startswith("controller.")


def with_named_controller(s: Scenario, name: str, overrides: Sequence[str] = (),
                          option: str = "--controller") -> Scenario:
    """A copy of ``s`` run by controller ``name``, the ``controller.*`` overrides applied to it.

    What ``hpa run --controller NAME --set controller.rho=2`` and a sweep's ``--vary
    controller.rho`` with ``--controllers`` run: the overrides always reach the
    controller that runs, never only the scenario's own ``controller:``.

    Parameters
    ----------
    s : Scenario
        The scenario, loaded without the ``controller.*`` overrides.
    name : str
        The registered controller to run (:func:`controller_by_name` finds its config).
    overrides : sequence of str
        ``controller.KEY=VALUE`` overrides for that controller.
    option : str
        The option that chose ``name`` (``--controller``, ``--controllers``), for messages.

    Raises
    ------
    ScenarioError
        If ``name`` is unknown, or an override does not fit controller ``name`` (the
        message names both the override and ``option``).
    """
    cfg = controller_by_name(s, name, option=option)
    if not overrides:
        return s if s.controller == cfg else with_controller(s, cfg)
    data = {"controller": cfg.model_dump(mode="json")}
    data, applied, problems = _apply(data, overrides, s.source)
    tail = f" with {option} {name}"
    if problems:
        raise ScenarioError([p + tail for p in problems])
    raw = data["controller"]
    if raw.get("type") != name:
        texts = [t for t in overrides if t.partition("=")[0].strip() == "controller.type"]
        raise ScenarioError([f"{s.source}: --set {texts[-1] if texts else 'controller.type'}: "
                             f"conflicts with {option} {name}"])
    new, issues = _validate_controller(raw, ("controller",))
    if new is None:
        raise ScenarioError([p + tail for p in _format(issues, s.source, {}, applied)])
    return with_controller(s, new)


def load_with_controller(path: str | Path, overrides: Sequence[str], name: str) -> Scenario:
    """:func:`load` for ``hpa run --controller NAME``: ``controller.*`` overrides go to NAME.

    The other overrides apply to the scenario as in :func:`load`; see
    :func:`with_named_controller`.
    """
    whole = [o for o in overrides
             if isinstance(o, str) and o.partition("=")[0].strip() == "controller"]
    if whole:
        raise ScenarioError([f"{path}: --set {whole[0]}: conflicts with --controller {name}; "
                             f"set its keys as controller.KEY=VALUE"])
    own = [o for o in overrides if _is_controller_override(o)]
    s = load(path, [o for o in overrides if not _is_controller_override(o)])
    return with_named_controller(s, name, own, "--controller")
