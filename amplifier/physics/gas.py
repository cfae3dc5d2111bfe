"""Ideal-gas air (docs/physics.md §2)."""

from __future__ import annotations

R_AIR = 287.05
"""Specific gas constant of air, J/(kg K)."""
GAMMA_AIR = 1.4
"""Ratio of specific heats of air, dimensionless."""


def cv(R: float, gamma: float) -> float:
    """Specific heat at constant volume ``R/(gamma-1)``, J/(kg K) (docs/physics.md §2)."""
    return R / (gamma - 1.0)


def cp(R: float, gamma: float) -> float:
    """Specific heat at constant pressure ``gamma R/(gamma-1)``, J/(kg K) (docs/physics.md §2)."""
    return gamma * R / (gamma - 1.0)


def pressure(m, T, V, R: float):
    """Pressure ``P = m R T / V`` in Pa from mass kg, temperature K, volume m^3 (P1)."""
    return m * R * T / V


def mass(p, T, V, R: float):
    """Mass ``m = P V / (R T)`` in kg from pressure Pa, temperature K, volume m^3 (P1)."""
    return p * V / (R * T)
