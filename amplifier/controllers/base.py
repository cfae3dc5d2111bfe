"""The controller protocol: what a controller knows, measures and returns.

A controller runs at the scenario's control rate with sample-and-hold: at each sample it
gets a :class:`Measurement` and returns the valve command ``u`` in ``[-1, 1]``. It knows the
nominal hardware through :class:`PlantInfo` (what a designer would put in a controller),
declares its supply-rate gain ``rho`` and virtual mass ``Mv`` (docs/physics.md §6) and may hold
energy of its own (:meth:`Controller.storage`), which the passivity monitor adds to ``S``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from pydantic import BaseModel

# The numbers every flat controller law starts with (amplifier.controllers.force_scaling,
# amplifier.controllers.pi_force): Mp kg, Mv kg, rho, Patm Pa, Ap m^2, A1 m^2, Ps Pa.
K_MP, K_MV, K_RHO, K_PATM, K_AP, K_A1, K_PS = range(7)
N_COMMON = 7


def amplified_force(Mp, Mv, rho, Fh, Fe):
    """``Fa*`` N that realises ``ML dv/dt = (rho+1) Fh + Fe`` (docs/physics.md §6).

        Fa* = (Mp/ML) ((rho+1) Fh + Fe) - Fh - Fe,   ML = Mp + Mv   (masses kg, forces N)
    """
    return Mp / (Mp + Mv) * ((rho + 1.0) * Fh + Fe) - Fh - Fe


def force_range(patm, A1, Ap, ps):
    """Actuator forces N the valve can reach, ``(Patm (A1 - Ap), Ps A1 - Patm Ap)``: venting
    to ``Patm`` Pa up to filling to ``Ps`` Pa, areas m^2 (docs/physics.md §5, §6)."""
    return patm * (A1 - Ap), ps * A1 - patm * Ap


def law_numbers(n, plant, rho, virtual_mass):
    """A flat law's numbers: ``n`` zeros with the common ones (``K_*`` above) filled in."""
    k = np.zeros(n)
    k[K_MP], k[K_MV], k[K_RHO] = plant.Mp, virtual_mass, rho
    k[K_PATM], k[K_AP], k[K_A1], k[K_PS] = plant.patm, plant.Ap, plant.A1, plant.ps
    return k


def force_range_double(patm, A1, A2, ps):
    """Actuator forces N a double-acting actuator reaches (docs/physics.md §10): from the cap
    side vented and the rod side at ``Ps`` Pa to the reverse, ``Ar = A1 - A2`` m^2 in the
    atmosphere: ``(Patm A1 - Ps A2 - Patm Ar, Ps A1 - Patm A2 - Patm Ar)``."""
    Ar = A1 - A2
    return patm * A1 - ps * A2 - patm * Ar, ps * A1 - patm * A2 - patm * Ar


@dataclass(frozen=True)
class Measurement:
    """What the controller's sensors read at one sample (SI units).

    Attributes
    ----------
    t : float
        Time, s.
    x, v : float
        Piston position m and velocity m/s.
    p, T : float
        Chamber pressure Pa (absolute) and temperature K (nan where the scenario's
        ``sensors.temperature_measured`` is false: use :meth:`Controller.temperature`).
    Fh, Fe : float
        Human and environment forces on the machine, N (+x positive).
    p2 : float
        Rod-side chamber pressure Pa of a double-acting actuator (docs/physics.md §10);
        nan on a single chamber.
    """

    t: float
    x: float
    v: float
    p: float
    T: float
    Fh: float
    Fe: float
    p2: float = math.nan


@dataclass(frozen=True)
class PlantInfo:
    """The nominal plant a controller is designed for (SI units).

    Attributes
    ----------
    R, gamma : float
        Gas constant J/(kg K) and heat-capacity ratio.
    T0, patm : float
        Ambient temperature K and pressure Pa.
    ps, Ts : float
        Supply pressure Pa and temperature K.
    A1, Ap : float
        Piston area m^2 and the area the atmosphere pushes on, m^2.
    L0, stroke : float
        Dead length m and stroke m.
    Mp : float
        Moving mass kg.
    valve_model : int
        0 orifice, 1 ISO 6358 (:func:`amplifier.physics.valve.port_flow`).
    valve_c1, valve_c2 : float
        Orifice ``Cf`` and ``area_max`` m^2, or ISO ``C`` m^3/(s Pa) and ``b``.
    pcr : float
        Critical pressure ratio of the orifice.
    period : float
        Control period s (0 for continuous control).
    spool_lag : float
        Time constant s of the valve spool's first-order lag (0: instantaneous).
    double : bool
        Whether the actuator is double-acting (docs/physics.md §10); then ``Ap`` is the rod
        area ``Ar`` m^2 and the force is ``p A1 - p2 A2 - patm Ar``.
    A2, L2 : float
        Rod-side annulus m^2 and dead length m (0 on a single chamber).
    valve_config : int
        0 three_way, 1 five_three, 2 dual_three_way.
    """

    R: float
    gamma: float
    T0: float
    patm: float
    ps: float
    Ts: float
    A1: float
    Ap: float
    L0: float
    stroke: float
    Mp: float
    valve_model: int
    valve_c1: float
    valve_c2: float
    pcr: float
    period: float
    spool_lag: float = 0.0
    double: bool = False
    A2: float = 0.0
    L2: float = 0.0
    valve_config: int = 0


class Controller:
    """Base class of all controllers.

    Subclasses set ``name``, ``description`` and ``Config`` (a pydantic model of their
    scenario keys, with a ``type`` literal equal to ``name``) and implement :meth:`sample`.
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    Config: ClassVar[type[BaseModel]]

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls._as_defined = {k: v for k, v in vars(cls).items() if callable(v)}
        """The class's methods as its body defined them: a method replaced since (a patch)
        is not the one a declared flat law stands for
        (:func:`amplifier.controllers.protocol.find`)."""

    rho: float = 0.0
    """Supply-rate gain: ``s = ((rho+1) Fh + Fe) v`` (docs/physics.md §6)."""
    virtual_mass: float = 0.0
    """Virtual inertia ``Mv`` kg; the monitor counts ``(Mp + Mv) v^2/2`` as kinetic storage."""
    tracks_force: ClassVar[bool] = False
    """True for controllers that track a force reference and add :attr:`force_offset` to it."""

    def __init__(self, config: BaseModel, plant: PlantInfo, base_dir=None):
        self.config = config
        self.base_dir = base_dir
        """Folder of the scenario file, for profiles given as tables."""
        self.plant = plant
        self.force_reference: float = math.nan
        """The actuator force N the controller wants at its last sample (nan: no target)."""
        self.force_offset: float = 0.0
        """N added to the force reference by controllers that track one (:attr:`tracks_force`);
        set by wrappers (a passivity controller's damping force), 0 otherwise."""

    def reset(self) -> None:
        """Forget all internal state (called before a run)."""
        self.force_reference = math.nan
        self.force_offset = 0.0

    def temperature(self, m: Measurement) -> float:
        """The measured chamber temperature K, or ambient ``T0`` where it is not measured (nan)."""
        return m.T if math.isfinite(m.T) else self.plant.T0

    def amplified_force(self, m: Measurement) -> float:
        """``Fa*`` N that realises ``ML dv/dt = (rho+1) Fh + Fe`` (docs/physics.md §6).

            Fa* = (Mp/ML) ((rho+1) Fh + Fe) - Fh - Fe,   ML = Mp + Mv
        """
        return amplified_force(self.plant.Mp, self.virtual_mass, self.rho, m.Fh, m.Fe)

    def force_range(self) -> tuple[float, float]:
        """Actuator forces N the valve can reach: venting to ``Patm`` up to filling to ``Ps``.

        ``[Patm (A1 - Ap), Ps A1 - Patm Ap]`` (docs/physics.md §5, §6); on a double-acting
        actuator :func:`force_range_double` (§10).
        """
        pl = self.plant
        if pl.double:  # both directions (docs/physics.md §10)
            return force_range_double(pl.patm, pl.A1, pl.A2, pl.ps)
        return force_range(pl.patm, pl.A1, pl.Ap, pl.ps)

    def sample(self, m: Measurement) -> float:
        """Return the valve command in ``[-1, 1]`` for measurement ``m``."""
        raise NotImplementedError

    def actuator_force(self, m: Measurement) -> float:
        """The measured actuator force N: ``p A1 - Patm Ap``, or ``p A1 - p2 A2 - Patm Ar``
        on a double-acting actuator (docs/physics.md §5, §10)."""
        pl = self.plant
        f = m.p * pl.A1 - pl.patm * pl.Ap
        return f - m.p2 * pl.A2 if pl.double else f

    def rod_command(self, u: float) -> float:
        """The rod-side valve's command in ``[-1, 1]`` after :meth:`sample` returned ``u``,
        for a double-acting actuator with ``dual_three_way`` valves (docs/physics.md §10).

        By default ``-u``: the rod side vents while the cap side fills and the reverse, as
        one 5/3 valve would. Controllers that use the second degree of freedom override it.
        """
        return -u

    def applied(self, u: float) -> None:
        """The command actually applied after this controller's last :meth:`sample` (a
        wrapper may have overridden it); controllers with integrators use it against windup.
        Called by wrappers only; nothing by default."""

    def storage(self, m: Measurement) -> float:
        """Energy J the controller holds of its own (beyond ``Mv v^2/2``); 0 by default."""
        return 0.0

    def diagnostics(self) -> dict[str, float]:
        """Numbers for the report (e.g. energy a wrapper spent), J or SI; empty by default."""
        return {}
