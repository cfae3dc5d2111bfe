"""What the controller's sensors read: the ideal measurement and the scenario's sensor model.

The one simulation loop (:mod:`amplifier.loop`) measures at each control sample: the ideal
reading of the state (:func:`measurement`, the same numbers as
:func:`amplifier.loop._true_measurement`) through the scenario's ``sensors`` section
(:class:`SensorModel`, applied by :func:`amplifier.loop._measure` on the compiled and the
interpreted path alike). The monitor never sees it.
"""

from __future__ import annotations

import math

import numpy as np

from amplifier import loop, plant
from amplifier.controllers import protocol, signals
from amplifier.controllers.base import Measurement


def measurement(t: float, y: np.ndarray, out: np.ndarray) -> Measurement:
    """What ideal sensors read at ``t`` s from the state ``y`` and the plant outputs ``out``.

    These outputs (``p``, ``Fh``, ``Fe``) do not depend on the valve command (the tests hold
    :func:`amplifier.plant.evaluate` to that), so any evaluation at ``(t, y)`` serves.
    Called at every control sample: the plant's index constants, not named views.
    """
    return Measurement(t=t, x=y[plant.X], v=y[plant.V], p=out[plant.O_P], T=y[plant.TEMP],
                       Fh=out[plant.O_FH], Fe=out[plant.O_FE],
                       p2=out[plant.O_P2] if y.shape[0] > plant.N_STATES_SINGLE else math.nan)


class SensorModel:
    """The controller's view of the true measurements (the scenario's ``sensors`` section).

    Delay: the controller gets the measurement taken ``round(delay / period)`` control
    periods earlier (the first one until there is such a sample). Noise: seeded Gaussian,
    one draw per channel per sample (:data:`amplifier.loop.NOISE_COLUMNS`: the six channels,
    and the rod side's pressure with the pressure channel's deviation on a double-acting
    actuator), whatever the standard deviations, so the same seed gives the same run,
    compiled or interpreted. Without a temperature sensor the controller gets ``T = nan``.
    Ideal sensors (the default) return the measurement itself.

    Attributes
    ----------
    numbers : ndarray
        The model as the loop reads it (:data:`amplifier.loop.SENSORS`).
    ring : ndarray, shape (n_delay + 1, N_MEASUREMENT)
        The delay's ring of true measurements (:func:`amplifier.loop._measure`).
    """

    CHANNELS = ("x", "v", "p", "T", "Fh", "Fe")

    def __init__(self, cfg, period: float, rod: bool = False):
        self.ideal = cfg is None or cfg == type(cfg)()
        z = np.zeros(loop.N_SENSORS)
        z[loop.Z_IDEAL], z[loop.Z_ROD] = float(self.ideal), float(rod)
        self.numbers = z
        self.columns = len(self.CHANNELS) + (1 if rod else 0)
        self.n_delay = 0
        if not self.ideal:
            self.n_delay = max(0, int(round(cfg.delay / period))) if period > 0.0 else 0
            self.std = np.array([getattr(cfg.noise, c) for c in self.CHANNELS], dtype=float)
            z[[loop.Z_X, loop.Z_V, loop.Z_P, loop.Z_TEMP, loop.Z_FH, loop.Z_FE]] = self.std
            z[loop.Z_TEMPERATURE] = float(cfg.temperature_measured)
            self.temperature = cfg.temperature_measured
            self._seed = cfg.seed
        self.ring = np.zeros((self.n_delay + 1, signals.N_MEASUREMENT))
        self._state = np.zeros(loop.N_BSTATE)
        self.reset()

    def reset(self) -> None:
        """Start again: an empty delay ring, the generator at its seed."""
        self.ring[:] = 0.0
        self._state[loop.S_RING] = 0.0
        self.rng = None if self.ideal else np.random.default_rng(self._seed)

    def draw(self, count: int) -> np.ndarray:
        """The noise of the next ``count`` samples: standard normal rows of
        :data:`amplifier.loop.NOISE_COLUMNS` (one zero row for ideal sensors)."""
        if self.ideal or count <= 0:
            return np.zeros((1, len(loop.NOISE_COLUMNS)))
        rows = np.zeros((count, len(loop.NOISE_COLUMNS)))
        rows[:, :self.columns] = self.rng.standard_normal((count, self.columns))
        return rows

    def __call__(self, m: Measurement) -> Measurement:
        """The reading of one sample ``m`` (the next draw of the generator)."""
        if self.ideal:
            return m
        self._state[loop.S_NOISE] = 0.0
        out = np.empty(signals.N_MEASUREMENT)
        loop._measure(protocol.measured(m), out, self.numbers, self.ring, self.draw(1),
                      self._state)
        return protocol.measurement(out)
