"""Dead reckoning, the baselines the double UKF must beat.

WheelOdometry integrates the encoder angles (eqs 3.26-3.27 and 3.59, exact arc
integration); ImuDeadReckoning integrates the calibrated gyro and accelerometer.
"""
from __future__ import annotations

import math

import numpy as np

from .models import DIM_X, TH, V, W, X, Y, LocalizationConfig, wrap


def integrate_arc(x: float, y: float, th: float, ds: float, dth: float):
    """Pose after travelling ds along an arc turning by dth (exact for constant curvature)."""
    if abs(dth) < 1e-9:
        mid = th + 0.5 * dth
        return x + ds * math.cos(mid), y + ds * math.sin(mid), wrap(th + dth)
    r = ds / dth
    return (x + r * (math.sin(th + dth) - math.sin(th)),
            y - r * (math.cos(th + dth) - math.cos(th)), float(wrap(th + dth)))


class WheelOdometry:
    def __init__(self, config: LocalizationConfig):
        self.config = config
        self.state = np.zeros(DIM_X)
        self._last = None              # (t, left_rad, right_rad)

    def update(self, t: float, left_rad: float, right_rad: float) -> np.ndarray:
        if not all(math.isfinite(v) for v in (t, left_rad, right_rad)):
            return self.state
        if self._last is not None and t > self._last[0]:
            t0, l0, r0 = self._last
            dl = (left_rad - l0) * self.config.wheel_radius_m
            dr = (right_rad - r0) * self.config.wheel_radius_m
            ds, dth = (dl + dr) / 2.0, (dr - dl) / self.config.wheel_base_m
            s = self.state
            s[X], s[Y], s[TH] = integrate_arc(s[X], s[Y], s[TH], ds, dth)
            s[V], s[W] = ds / (t - t0), dth / (t - t0)
        if self._last is None or t > self._last[0]:
            self._last = (t, left_rad, right_rad)
        return self.state


class ImuDeadReckoning:
    """v from the integrated forward acceleration, heading from the integrated gyro."""

    def __init__(self):
        self.state = np.zeros(DIM_X)

    def step(self, dt: float, accel_x: float, gyro_z: float) -> np.ndarray:
        if not (dt > 0 and math.isfinite(accel_x) and math.isfinite(gyro_z)):
            return self.state
        s = self.state
        s[V] += accel_x * dt
        s[W] = gyro_z
        s[X], s[Y], s[TH] = integrate_arc(s[X], s[Y], s[TH], s[V] * dt, gyro_z * dt)
        return s
