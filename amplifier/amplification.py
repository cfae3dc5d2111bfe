"""The dynamic gain of the amplification: ``Fa`` against ``rho Fh`` at the task's frequency.

The amplification law (docs/physics.md §6) asks the actuator for ``Fa = rho Fh`` (plus the
virtual-mass terms); how much of it a controller delivers at the frequency the human works
at is one complex number, ``G = Fa / (rho Fh)`` at that frequency. :func:`measure` estimates
it by a least-squares fit of an offset, a cosine and a sine at the frequency to each signal
over the whole number of periods after the first one (the first is left out as the start
transient), so the static bias (gravity) and other frequencies do not enter. ``hpa compare``
reports ``|G|`` and ``arg G`` (docs/reference.md, the comparison folder).

The frequency is the task's (:func:`task_frequency`): that of the human's motion or force
profile when it is a sine, else the dominant frequency of ``Fh`` from a windowed FFT
(:func:`dominant_frequency`). numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

FFT_SOURCE = "dominant frequency of Fh (Hann-windowed FFT)"
"""``frequency_source`` when the frequency was read from ``Fh``'s spectrum."""

FH_NEGLIGIBLE_N = 1.0e-6
"""Amplitude of ``Fh`` at the frequency, N, at or below which the gain is undefined (null)."""

MAX_FFT_POINTS = 1 << 20
"""Longest zero-padded FFT :func:`dominant_frequency` takes (a long run is padded less)."""


@dataclass(frozen=True)
class Amplification:
    """The amplification's gain at one frequency.

    Attributes
    ----------
    gain : float or None
        ``|Fa| / |rho Fh|`` at the frequency, dimensionless (1 is the law exactly); None
        when it is undefined (rho 0, ``Fh`` ~0 at the frequency, fewer than two periods).
    phase_deg : float or None
        Phase of ``Fa`` against ``rho Fh`` at the frequency, degrees in (-180, 180];
        negative when ``Fa`` lags.
    frequency : float or None
        The frequency, Hz.
    frequency_source : str or None
        Where the frequency came from (the scenario's sine, or :data:`FFT_SOURCE`).
    """

    gain: float | None
    phase_deg: float | None
    frequency: float | None
    frequency_source: str | None

    def row(self) -> dict:
        """The ``amplification_*`` keys of a comparison row (docs/reference.md)."""
        return {"amplification_gain": self.gain, "amplification_phase_deg": self.phase_deg,
                "amplification_frequency": self.frequency,
                "amplification_frequency_source": self.frequency_source}


NONE = Amplification(None, None, None, None)
"""No measurement (a controller that did not run)."""


def fit_phasor(t: np.ndarray, y: np.ndarray, frequency: float) -> complex:
    """Complex amplitude ``Y`` of ``y(t) ~ c + Re(Y exp(i 2 pi f t))`` by least squares.

    Parameters
    ----------
    t : ndarray
        Sample times, s.
    y : ndarray
        The signal at those times (any unit; ``Y`` has the same).
    frequency : float
        ``f``, Hz, > 0.

    Returns
    -------
    complex
        ``Y = a - i b`` for the fit ``c + a cos(2 pi f t) + b sin(2 pi f t)``: ``|Y|`` the
        amplitude, ``arg Y`` the phase.
    """
    w = 2.0 * math.pi * frequency
    basis = np.column_stack([np.ones_like(t), np.cos(w * t), np.sin(w * t)])
    (_, a, b), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return complex(a, -b)


def dominant_frequency(t: np.ndarray, y: np.ndarray) -> float | None:
    """The frequency of the largest peak of ``y``'s Hann-windowed spectrum, Hz.

    The signal is resampled on a uniform grid, its mean removed, windowed, zero-padded
    eightfold (to at most :data:`MAX_FFT_POINTS`) and transformed; the peak (the
    zero-frequency bin excluded) is refined by a parabola through the log-magnitudes of
    it and its neighbours.

    Parameters
    ----------
    t : ndarray
        Sample times, s, increasing.
    y : ndarray
        The signal.

    Returns
    -------
    float or None
        The frequency, Hz; None for fewer than 8 samples or a constant signal.
    """
    n = len(t)
    if n < 8 or not t[-1] > t[0]:
        return None
    grid = np.linspace(t[0], t[-1], n)
    dt = grid[1] - grid[0]
    z = np.interp(grid, t, y)
    z = (z - z.mean()) * np.hanning(n)
    pad = max(n, min(8 * n, MAX_FFT_POINTS))
    mag = np.abs(np.fft.rfft(z, pad))
    mag[0] = 0.0
    k = int(np.argmax(mag))
    if mag[k] <= 1e-12 * (np.abs(z).max() * n + 1e-300):
        return None
    shift = 0.0
    if 0 < k < len(mag) - 1 and mag[k - 1] > 0.0 and mag[k + 1] > 0.0:
        lm, l0, lp = np.log(mag[k - 1]), np.log(mag[k]), np.log(mag[k + 1])
        den = lm - 2.0 * l0 + lp
        if den < 0.0:
            shift = 0.5 * (lm - lp) / den
    return float((k + shift) / (pad * dt))


def task_frequency(s) -> tuple[float | None, str | None]:
    """The frequency of the scenario's human profile when it is a sine.

    Parameters
    ----------
    s : amplifier.scenario.Scenario or None

    Returns
    -------
    (float or None, str or None)
        ``(frequency Hz, source)``, e.g. ``(0.5, "human.motion sine")``; ``(None, None)``
        when the human's profile is not a sine (or there is no scenario).
    """
    human = getattr(s, "human", None)
    for field in ("motion", "force"):
        profile = getattr(human, field, None)
        if getattr(profile, "type", None) == "sine" and profile.frequency > 0.0:
            return float(profile.frequency), f"human.{field} sine"
    return None, None


def measure(t: np.ndarray, Fa: np.ndarray, Fh: np.ndarray, rho: float,
            frequency: float | None = None, source: str | None = None) -> Amplification:
    """Gain and phase of ``Fa`` against ``rho Fh`` at ``frequency``.

    Parameters
    ----------
    t : ndarray
        Sample times, s.
    Fa, Fh : ndarray
        Actuator and human forces, N.
    rho : float
        The amplification gain of the law, dimensionless.
    frequency : float, optional
        The task's frequency, Hz (:func:`task_frequency`); None: the dominant frequency of
        ``Fh`` (:func:`dominant_frequency`, ``frequency_source`` :data:`FFT_SOURCE`).
    source : str, optional
        What ``frequency`` is, reported as ``frequency_source``.

    Returns
    -------
    Amplification
        Over ``[t0 + P, t0 + (k + 1) P]``, ``P = 1/f``, ``k >= 1`` the most whole periods
        the record holds after the first. ``gain``/``phase_deg`` None when ``rho`` is 0,
        the record holds fewer than two periods, or ``|rho Fh|`` at ``f`` is at most
        :data:`FH_NEGLIGIBLE_N` ``rho``.
    """
    t, Fa, Fh = (np.asarray(a, dtype=float) for a in (t, Fa, Fh))
    if frequency is None:
        frequency, source = dominant_frequency(t, Fh), FFT_SOURCE
    if frequency is None or not frequency > 0.0 or len(t) < 2:
        return Amplification(None, None, frequency, source if frequency else None)
    period = 1.0 / frequency
    k = math.floor((t[-1] - t[0]) / period + 1e-9) - 1
    if rho == 0.0 or k < 1:
        return Amplification(None, None, frequency, source)
    start = t[0] + period
    keep = (t >= start - 1e-12 * period) & (t <= start + k * period + 1e-9 * period)
    human = rho * fit_phasor(t[keep], Fh[keep], frequency)
    if not abs(human) > FH_NEGLIGIBLE_N * abs(rho):
        return Amplification(None, None, frequency, source)
    ratio = fit_phasor(t[keep], Fa[keep], frequency) / human
    phase = math.degrees(math.atan2(ratio.imag, ratio.real))
    return Amplification(abs(ratio), 180.0 if phase == -180.0 else phase, frequency, source)


def of_trajectory(traj, s=None) -> Amplification:
    """:func:`measure` on a :class:`amplifier.trajectory.Trajectory` at the task's frequency.

    Parameters
    ----------
    traj : amplifier.trajectory.Trajectory
        Needs columns ``t``, ``Fa``, ``Fh`` and ``rho``.
    s : amplifier.scenario.Scenario, optional
        The scenario it ran, for :func:`task_frequency`; without it (or without a sine
        profile) the frequency comes from ``Fh``'s spectrum.
    """
    cols = traj.columns
    if any(c not in cols for c in ("t", "Fa", "Fh")) or len(cols["t"]) < 2:
        return NONE
    frequency, source = task_frequency(s)
    return measure(cols["t"], cols["Fa"], cols["Fh"], float(traj.rho or 0.0), frequency, source)


# ------------------------------------------------------------------ where the user feels it

SETTLED = 1.0
"""s: the amplification after the start-up (:func:`felt`) is measured from this time on."""
STARTUP = 0.5
"""s: the start-up's peak human force (:func:`felt`) is taken over the first this many s."""
SLOPE_BAND = 5.0
"""Hz: ``Fa`` and ``Fh`` are low-passed below this before :func:`felt` fits their slope: the
tasks move at a few Hz at most, and above this are the sensors' noise and the servo's
ripple, which the human resists, so they enter the two forces with opposite signs."""


def low_pass(t: np.ndarray, y: np.ndarray, band: float) -> np.ndarray:
    """``y`` without its content above ``band`` Hz: zero-phase (its FFT cut at ``band``,
    the mean and the linear trend kept out of the cut, so the ends do not ring)."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    n = len(y)
    if n < 4 or not t[-1] > t[0]:
        return y.copy()
    trend = y[0] + (y[-1] - y[0]) * (t - t[0]) / (t[-1] - t[0])
    spec = np.fft.rfft(y - trend)
    freq = np.fft.rfftfreq(n, d=(t[-1] - t[0]) / (n - 1))
    spec[freq > band] = 0.0
    return np.fft.irfft(spec, n) + trend


def felt(t: np.ndarray, Fh: np.ndarray, Fa: np.ndarray, rho: float) -> dict:
    """The amplification where the user feels it, from one run's forces (SI units).

    Returns ``fh_std_settled`` N (std of ``Fh`` after :data:`SETTLED` s), ``slope`` (the
    least-squares slope of ``Fa`` on ``Fh`` over the same samples, both low-passed below
    :data:`SLOPE_BAND` Hz, divided by ``rho``: 1 is ``Fa = rho Fh``; None where ``rho`` is 0
    or ``Fh`` does not vary) and ``startup_peak_Fh`` N (the largest ``|Fh|`` over the first
    :data:`STARTUP` s), each None where the record is too short.
    """
    t, Fh, Fa = (np.asarray(a, dtype=float) for a in (t, Fh, Fa))
    out = {"fh_std_settled": None, "slope": None, "startup_peak_Fh": None}
    if len(t) < 2:
        return out
    early = t < t[0] + STARTUP
    if np.any(early):
        out["startup_peak_Fh"] = float(np.max(np.abs(Fh[early])))
    late = t >= t[0] + SETTLED
    if np.count_nonzero(late) > 2:
        out["fh_std_settled"] = float(np.std(Fh[late]))
        f = low_pass(t[late], Fh[late], SLOPE_BAND)
        a = low_pass(t[late], Fa[late], SLOPE_BAND)
        var = float(np.var(f))
        if rho > 0.0 and var > (1e-3 * float(np.max(np.abs(Fh)))) ** 2:
            out["slope"] = float(np.mean((f - f.mean()) * (a - a.mean())) / var / rho)
    return out
