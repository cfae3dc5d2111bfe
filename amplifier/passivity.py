"""The passivity monitor: any :class:`~amplifier.trajectory.Trajectory` in, a verdict out.

Against each storage function ``S`` (docs/physics.md §6-7; docs/reference.md, run folder):

- ``c2 = S(0)``, the bound on what the human and the environment may extract;
- ``margin(t) = supplied(t) + c2``, with ``supplied`` the integral of the supply rate
  ``s = ((rho+1) Fh + Fe) v``; passive when ``min margin >= -tolerance`` (P11);
- violations: the intervals where ``margin < -tolerance``, with their worst margin;
- ``max_generation``: the largest rise of ``S(t) - supplied(t)`` over any interval, the
  energy the amplifier created in its worst episode.

``S`` is the locked-system kinetic energy plus the controller's own storage plus the
chamber's available work (``W_ex``, ``W_adb`` or ``W_iso``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from amplifier.trajectory import Trajectory

STORAGES = {
    "exergy": ("W_ex", "exergy of the chamber air: the maximal work (docs/physics.md §7, Theorem 1)"),
    "adiabatic": ("W_adb", "work of an adiabatic expansion to force equilibrium (docs/physics.md §7)"),
    "isothermal": ("W_iso", "work of an isothermal expansion at the current temperature (docs/physics.md §7)"),
}


@dataclass
class StorageVerdict:
    """The verdict under one storage function (energies in J, times in s)."""

    storage: str
    c2: float
    min_margin: float
    passive: bool
    max_generation: float
    violations: list[dict]
    S: np.ndarray = field(repr=False)
    margin: np.ndarray = field(repr=False)

    def summary(self) -> dict:
        """``{"c2", "min_margin", "passive", "max_generation", "first_violation"}``."""
        return {"c2": self.c2, "min_margin": self.min_margin, "passive": self.passive,
                "max_generation": self.max_generation,
                "first_violation": self.violations[0]["t_start"] if self.violations else None}


@dataclass
class Verdict:
    """Everything the monitor concludes about one run (energies J, masses kg, forces N)."""

    storage: str
    tolerance: float
    main: StorageVerdict
    storages: dict[str, StorageVerdict]
    min_supplied: float
    energy_balance: dict
    tracking: dict
    air: dict
    residual_tolerance: float = 1.0e-6
    """Largest relative exergy residual (``monitor.residual_tolerance``) a trusted verdict
    may have (docs/physics.md §8)."""

    @property
    def trust_reason(self) -> str | None:
        """Why the verdict cannot be trusted, or None when it can.

        The verdict is only as good as the exergy books it rests on: when their relative
        residual (docs/physics.md §8) is above :attr:`residual_tolerance`, the integration
        was not accurate enough to tell a small violation from round-off.
        """
        r = (self.energy_balance or {}).get("exergy_residual")
        if r is None or not np.isfinite(r):
            return "the exergy residual is not a finite number: the books did not close"
        if r > self.residual_tolerance:
            return (f"the exergy residual {r:.2e} is above monitor.residual_tolerance "
                    f"{self.residual_tolerance:.2e}: the integration is not accurate enough "
                    f"for the verdict (lower simulation.rtol, or use method dopri5)")
        return None

    @property
    def trusted(self) -> bool:
        """True when the exergy residual is within :attr:`residual_tolerance`."""
        return self.trust_reason is None

    @property
    def passive(self) -> bool:
        """The verdict under the monitor's storage function."""
        return self.main.passive

    @property
    def c2(self) -> float:
        """``S(0)`` J under the monitor's storage function: the bound on what can be extracted."""
        return self.main.c2

    @property
    def min_margin(self) -> float:
        """The minimum over t of ``supplied(t) + c2``, J, under the monitor's storage function."""
        return self.main.min_margin

    @property
    def violations(self) -> list[dict]:
        """Intervals where ``margin < -tolerance``: ``[{"t_start", "t_end", "worst"}]`` (s, s, J)."""
        return self.main.violations

    @property
    def max_generation(self) -> float:
        """The largest rise of ``S - supplied`` over any interval, J (monitor's storage)."""
        return self.main.max_generation


def violation_intervals(t: np.ndarray, margin: np.ndarray, tolerance: float) -> list[dict]:
    """Intervals where ``margin < -tolerance``: ``[{"t_start", "t_end", "worst"}]`` (s, s, J)."""
    bad = margin < -tolerance
    out = []
    if not np.any(bad):
        return out
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(np.int8), [0]])))
    for start, stop in zip(edges[::2], edges[1::2]):
        out.append({"t_start": float(t[start]), "t_end": float(t[stop - 1]),
                    "worst": float(np.min(margin[start:stop]))})
    return out


def max_generation(S: np.ndarray, supplied: np.ndarray) -> float:
    """Largest rise of ``S - supplied`` over any interval ``[t1, t2]``, ``t1 <= t2`` (J)."""
    gap = S - supplied
    return float(np.max(gap - np.minimum.accumulate(gap)))


def judge_storage(traj: Trajectory, storage: str, tolerance: float) -> StorageVerdict:
    """The verdict of P11 under one storage function."""
    column = STORAGES[storage][0]
    S = traj["S_kinetic"] + traj["S_controller"] + traj[column]
    supplied = traj["supplied"]
    c2 = float(S[0])
    margin = supplied + c2
    min_margin = float(np.min(margin))
    return StorageVerdict(storage=storage, c2=c2, min_margin=min_margin,
                          passive=bool(min_margin >= -tolerance),
                          max_generation=max_generation(S, supplied),
                          violations=violation_intervals(traj["t"], margin, tolerance),
                          S=S, margin=margin)


def exergy_balance(traj: Trajectory) -> dict:
    """Closure of the exergy books of docs/physics.md §8 along the run.

    ``W_ex(t) - W_ex(0)`` against the integrated ports ``mech + flow + heat``; the residual
    is the largest closure error divided by the scale of the books (the largest ``|W_ex|``
    plus the largest magnitude reached by each port's integral). Energies in J.
    """
    w = traj["W_ex"]
    mech, flow, heat = traj["mech"], traj["flow"], traj["heat"]
    closure = (w - w[0]) - (mech + flow + heat)
    scale = float(np.max(np.abs(w)) + np.max(np.abs(mech)) + np.max(np.abs(flow))
                  + np.max(np.abs(heat)))
    return {"exergy_residual": float(np.max(np.abs(closure)) / scale) if scale > 0 else 0.0,
            "exergy_closure_error": float(np.max(np.abs(closure))),
            "heat_destroyed": float(-heat[-1]),
            "flow_exergy_in": float(flow[-1]),
            "mechanical_work_out": float(-mech[-1]),
            "friction_dissipated": float(traj["friction"][-1]),
            "exergy_change": float(w[-1] - w[0])}


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a ** 2)))


def judge(traj: Trajectory, storage: str = "exergy", tolerance: float = 1e-6,
          residual_tolerance: float = 1e-6) -> Verdict:
    """Judge a trajectory under ``storage`` (and report the others alongside).

    ``tolerance`` J is the margin below ``-tolerance`` that counts as a violation;
    ``residual_tolerance`` (relative) the exergy residual above which the verdict is
    reported as not trusted (:attr:`Verdict.trusted`).
    """
    verdicts = {name: judge_storage(traj, name, tolerance) for name in STORAGES}
    tracking = {
        "force_rms_error": _rms(traj["Fa"] - traj["Fa_ref"]) if traj.has_force_reference else None,
        "position_rms_error": _rms(traj["x"] - traj["x_ref"]) if traj.has_position_reference else None,
    }
    air = {"mass_used": float(traj["air_in"][-1] - traj["air_in"][0])}
    return Verdict(storage=storage, tolerance=tolerance, main=verdicts[storage],
                   storages=verdicts, min_supplied=float(np.min(traj["supplied"])),
                   energy_balance=exergy_balance(traj), tracking=tracking, air=air,
                   residual_tolerance=residual_tolerance)
