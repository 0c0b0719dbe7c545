"""Downward IR cliff sensor: distance to the floor ahead of a wheel.

Reports REP-117 style: ``math.inf`` when no floor is seen within ``max_range`` (a
cliff, a hole, or a dropout), ``min_range`` when closer than it. A dropout models
a dark carpet or a shiny tile that returns too little IR: the sensor then reads
"no floor", a false cliff, as the real ones do.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class CliffConfigError(ValueError):
    """A cliff sensor configuration that cannot describe a real sensor."""


@dataclass(frozen=True)
class CliffConfig:
    """Ranges in metres; noise is additive Gaussian on the distance."""

    min_range: float = 0.005         # m
    max_range: float = 0.15          # m, no floor within this -> +inf
    noise_std_m: float = 0.002       # m, std of the reading on a normal floor
    mount_height_m: float = 0.03     # m, sensor above the floor (robot_geometry: z = 0.03)
    dropout_prob: float = 0.001      # prob per reading of a false "no floor" (+inf)

    def __post_init__(self):
        if not (0.0 <= self.min_range < self.max_range and math.isfinite(self.max_range)):
            raise CliffConfigError('need 0 <= min_range < max_range < inf, got '
                                   f'{self.min_range}, {self.max_range}')
        if not (self.noise_std_m >= 0.0 and math.isfinite(self.noise_std_m)):
            raise CliffConfigError(f'noise_std_m must be finite and >= 0, got {self.noise_std_m}')
        if not (self.min_range <= self.mount_height_m <= self.max_range):
            raise CliffConfigError('mount_height_m must lie within [min_range, max_range], got '
                                   f'{self.mount_height_m}')
        if not (0.0 <= self.dropout_prob <= 1.0):
            raise CliffConfigError(f'dropout_prob must be in [0, 1], got {self.dropout_prob}')


class CliffSensor:
    """One noisy reading from the true distance to the floor along the sensor's axis."""

    def __init__(self, config: CliffConfig, rng: np.random.Generator):
        if not isinstance(config, CliffConfig):
            raise CliffConfigError(f'config must be a CliffConfig, got {type(config).__name__}')
        self.config = config
        self._rng = rng

    def measure(self, true_distance_to_floor: float) -> float:
        """Reading in metres; inf (or NaN) truth, beyond max_range or a dropout -> +inf."""
        c = self.config
        d = float(true_distance_to_floor)
        if not math.isfinite(d) or d > c.max_range or self._rng.random() < c.dropout_prob:
            return math.inf
        r = d + c.noise_std_m * self._rng.standard_normal()
        if r > c.max_range:
            return math.inf
        return float(max(r, c.min_range))
