"""A controller's declared operating envelope, and whether a run stays inside it.

A passivity controller rests on what it cannot measure: the largest mass the machine
carries, how noisy and late its sensors are, how slowly its spool follows, how slowly it is
sampled, how far it amplifies. A controller that declares those bounds has a config key
``envelope`` (:class:`Envelope`, each bound with its unit); :func:`check` reads the
scenario's own fields against it (``sensors``, ``valve.time_constant``, the carried masses
of ``environment``, ``simulation.control_rate``, the controller's ``rho``) and says which
bounds a run exceeds. ``report.json`` records it (``envelope``), ``report.md`` and
``hpa compare`` flag a run outside it, and a sweep's ``results.csv`` has it per variant
(``inside_envelope``).

The envelope says where the law's passivity has support. One bound also enters the law:
``carried_mass_max`` is the inertia the double-acting braking reserve prices the kinetic
energy with (:mod:`amplifier.controllers.passive_double`), since the on-line fit of the
carried inertia is no bound.
For ``passive_force_scaling`` the defaults are the ranges of the measured campaign
(``benchmarks/campaign.py``; docs/controllers.md, "The declared envelope"); outside them
nothing was measured, and a bound of 0 (position and temperature noise) means "not
measured at all".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from amplifier.schema import Strict, unit


def _largest(u: str, what: str, default: float):
    """An upper bound's field: ``default`` in ``u``, never negative."""
    return unit(u, f"largest {what}", default=default, ge=0.0, allow_inf_nan=False)


class Envelope(Strict):
    """The operating envelope a controller declares (every bound inclusive)."""

    rho_max: float = _largest("1", "amplification rho", 20.0)
    control_rate_min: float = unit("Hz", "lowest control rate (a continuous controller, "
                                   "control_rate null, is sampled every 1e-4 s)",
                                   default=100.0, gt=0.0, allow_inf_nan=False)
    spool_lag_max: float = _largest("s", "spool lag, valve.time_constant", 0.010)
    carried_mass_max: float = _largest("kg", "mass carried rigidly besides the load: the sum "
                                       "of the environment's mass models", 30.0)
    sensor_delay_max: float = _largest("s", "measurement delay, sensors.delay", 0.004)
    velocity_noise_max: float = _largest("m/s", "velocity noise, sensors.noise.v", 0.002)
    force_noise_max: float = _largest("N", "force noise, sensors.noise.Fh and Fe", 2.0)
    pressure_noise_max: float = _largest("Pa", "pressure noise, sensors.noise.p", 500.0)
    position_noise_max: float = _largest("m", "position noise, sensors.noise.x", 0.0)
    temperature_noise_max: float = _largest("K", "temperature noise, sensors.noise.T", 0.0)


@dataclass(frozen=True)
class Bound:
    """One bound of :class:`Envelope`: its key, the scenario field it reads (``read(s,
    config)``: the scenario and the declaring controller's config), its unit, and whether
    it is an upper (``max``) or a lower (``min``) bound."""

    key: str
    field: str
    unit: str
    read: Callable[[Any, Any], float]
    upper: bool = True


def _carried_mass(s, config) -> float:
    return float(sum(e.mass for e in s.environment if getattr(e, "model", "") == "mass"))


def _control_rate(s, config) -> float:
    """The control rate Hz; ``control_rate: null`` is held every
    :data:`amplifier.simulation.CONTINUOUS_PERIOD` s (docs/physics.md §9)."""
    from amplifier.simulation import CONTINUOUS_PERIOD  # simulation imports this module

    rate = s.simulation.control_rate
    return 1.0 / CONTINUOUS_PERIOD if rate is None else float(rate)


def _noise(channel: str) -> Callable[[Any, Any], float]:
    return lambda s, config: float(getattr(s.sensors.noise, channel))


BOUNDS: tuple[Bound, ...] = (
    Bound("rho_max", "controller rho", "", lambda s, config: float(config.rho)),
    Bound("control_rate_min", "simulation.control_rate", "Hz", _control_rate, upper=False),
    Bound("spool_lag_max", "valve.time_constant", "s",
          lambda s, config: float(s.valve.time_constant)),
    Bound("carried_mass_max", "the environment's carried mass", "kg", _carried_mass),
    Bound("sensor_delay_max", "sensors.delay", "s", lambda s, config: float(s.sensors.delay)),
    Bound("velocity_noise_max", "sensors.noise.v", "m/s", _noise("v")),
    Bound("force_noise_max", "sensors.noise.Fh/Fe", "N",
          lambda s, config: float(max(s.sensors.noise.Fh, s.sensors.noise.Fe))),
    Bound("pressure_noise_max", "sensors.noise.p", "Pa", _noise("p")),
    Bound("position_noise_max", "sensors.noise.x", "m", _noise("x")),
    Bound("temperature_noise_max", "sensors.noise.T", "K", _noise("T")),
)
"""Every bound of :class:`Envelope`, with the scenario field it is read from."""


def declaring(config):
    """``(config, envelope)`` of the controller that declares an envelope: ``config``
    itself, or for a wrapper the controller it wraps (``(None, None)``: none does)."""
    while config is not None:
        env = getattr(config, "envelope", None)
        if isinstance(env, Envelope):
            return config, env
        config = getattr(config, "inner", None)
    return None, None


def check(s, config=None) -> dict | None:
    """Whether scenario ``s`` stays inside the envelope its controller declares.

    Parameters
    ----------
    s : Scenario
        The validated scenario.
    config : controller config, optional
        The controller's config (``s.controller`` when None); a wrapper's is read through
        to the controller it wraps.

    Returns
    -------
    dict or None
        ``{"declared": {key: bound}, "inside": bool, "outside": [line, ...]}``, each line
        naming the scenario field, its value and the bound it exceeds; None where the
        controller declares no envelope.
    """
    owner, env = declaring(s.controller if config is None else config)
    if env is None:
        return None
    outside = []
    for b in BOUNDS:
        bound, value = float(getattr(env, b.key)), b.read(s, owner)
        if (value > bound) if b.upper else (value < bound):
            u = f" {b.unit}" if b.unit else ""
            outside.append(f"{b.field} = {value:.6g}{u} is {'above' if b.upper else 'below'} "
                           f"the declared {b.key} {bound:.6g}{u}")
    return {"declared": env.model_dump(), "inside": not outside, "outside": outside}
