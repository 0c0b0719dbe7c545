"""The localization pipeline without ROS: time-ordered IMU and encoder samples in,
estimates out. The ukf node and the benchmark both run this one class.

``MeasurementSync`` puts the two sensor streams in stamp order, so a sample is fused
at the same point of the sequence whatever order DDS delivered the two topics in:
the node then repeats exactly for a fixed seed, as the lockstep world does.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .double_ukf import DoubleUkf, FastOnlyUkf, SlowOnlyUkf
from .models import LocalizationConfig, wheel_heading, wheel_velocities, wrap
from .wheel_odometry import ImuDeadReckoning, WheelOdometry

ESTIMATORS = ('wheel', 'imu', 'fast', 'slow', 'double')


@dataclass(frozen=True)
class Sample:
    t: float
    imu: tuple | None = None        # (accel_x m/s^2, gyro_z rad/s)
    wheels: tuple | None = None     # (left rad, right rad)
    mag: tuple | None = None        # (x uT, y uT): the magnetometer's horizontal axes


class MeasurementSync:
    """Release samples in stamp order once both streams have reached that stamp. The
    magnetometer rides along with the IMU sample of its stamp. It is waited for only
    while it is live (its newest reading within ``mag_wait_s`` of the IMU's): the IMU
    driver publishes it just after /imu/data at the same stamp, and without the wait a
    reading that arrived after its stamp had been released was lost: 28 % of them by
    the ukf node's stale_samples in a bench-motion run, which the offline replay,
    grouping by stamp, never saw (benchmarks/mag_sync_ab.py). A robot without one, or
    a stream that stopped, holds nothing up."""

    def __init__(self, max_lag_s: float = 0.5, mag_wait_s: float = 0.1):
        self.imu: dict[float, tuple] = {}
        self.wheels: dict[float, tuple] = {}
        self.mag: dict[float, tuple] = {}
        self.newest = {'imu': -math.inf, 'wheels': -math.inf}
        self.newest_mag = -math.inf
        self.released = -math.inf
        self.max_lag_s = max_lag_s
        self.mag_wait_s = mag_wait_s
        self.stale = 0                  # samples older than one already released

    def push(self, stream: str, t: float, value: tuple) -> None:
        if t <= self.released:
            self.stale += 1
            return
        getattr(self, stream)[t] = value
        if stream in self.newest:
            self.newest[stream] = max(self.newest[stream], t)
        else:
            self.newest_mag = max(self.newest_mag, t)

    def pop(self) -> list[Sample]:
        """Samples whose stamp both streams (and a live magnetometer) have reached, or
        that are too old to wait for."""
        horizon = min(self.newest.values())
        latest = max(self.newest.values())
        if self.newest_mag >= self.newest['imu'] - self.mag_wait_s:
            horizon = min(horizon, self.newest_mag)
        ready = sorted(t for t in set(self.imu) | set(self.wheels)
                       if t <= horizon or t < latest - self.max_lag_s)
        out = [Sample(t, self.imu.pop(t, None), self.wheels.pop(t, None), self.mag.pop(t, None))
               for t in ready]
        if out:
            self.released = out[-1].t
            for t in [t for t in self.mag if t <= self.released]:
                del self.mag[t]             # no IMU sample of its own: dropped
        return out


class Localizer:
    """One estimator fed with samples in stamp order. ``estimate`` is [x, y, th, v, w]."""

    def __init__(self, config: LocalizationConfig, estimator: str = 'double'):
        if estimator not in ESTIMATORS:
            raise ValueError(f'estimator must be one of {ESTIMATORS}, got {estimator!r}')
        self.config = config
        self.kind = estimator
        self.wheel = WheelOdometry(config)
        self.filter = {'double': lambda: DoubleUkf(config), 'fast': lambda: FastOnlyUkf(config),
                       'slow': lambda: SlowOnlyUkf(config), 'imu': ImuDeadReckoning,
                       'wheel': lambda: None}[estimator]()
        self.t = None
        self.last_imu_t = None
        self.fast_count = 0
        self.slow_anchor = None        # (t, left, right) at the last slow step
        self.latest_wheels = None
        self.first_wheels = None       # (t, left, right): the wheels' heading is 0 here
        self.bad_wheels = 0            # wheel samples with NaN/Inf angles, dropped
        self.last_tick_t = None        # when either wheel's angle last changed

    @property
    def estimate(self) -> np.ndarray:
        if self.kind == 'wheel':
            return self.wheel.state
        return self.filter.state if self.kind == 'imu' else self.filter.x

    @property
    def covariance(self):
        return getattr(self.filter, 'P', None) if self.kind == 'double' else None

    def step(self, sample: Sample) -> bool:
        """Fuse one sample; True when the estimate changed (a fast step ran)."""
        self.t = sample.t
        if sample.wheels is not None and not all(math.isfinite(v) for v in sample.wheels):
            self.bad_wheels += 1            # a NaN angle must not anchor a window or heading
            sample = Sample(sample.t, sample.imu, None)
        if sample.wheels is not None:
            if self.latest_wheels is None or sample.wheels != self.latest_wheels[1:]:
                self.last_tick_t = sample.t
            self.latest_wheels = (sample.t, *sample.wheels)
            if self.first_wheels is None:
                self.first_wheels = self.latest_wheels
            self.wheel.update(sample.t, *sample.wheels)
            if self.slow_anchor is None:
                self.slow_anchor = self.latest_wheels
        if self.kind == 'wheel':
            return sample.wheels is not None
        if self.kind == 'slow':
            return self._slow_only()
        if sample.imu is None:
            return False
        if self.last_imu_t is None:
            self.last_imu_t = sample.t
            if self.latest_wheels is not None:      # the filter's first window starts here
                self.slow_anchor = self.latest_wheels
            return False
        dt = sample.t - self.last_imu_t
        self.last_imu_t = sample.t
        accel_x, gyro_z = sample.imu
        if self.kind == 'imu':
            self.filter.step(dt, accel_x, gyro_z)
            return True
        if self.kind == 'double':
            self.filter.fast_step(dt, accel_x, gyro_z, self._still(sample.t), sample.mag)
        else:
            self.filter.step(dt, accel_x, gyro_z)
        self.fast_count += 1
        # The slow step waits for wheels stamped with this very IMU sample, so that the
        # window the filter integrated is the window the encoders measured: a lost or late
        # wheel message (best effort, under load) stretches the window, never skews it.
        if self.kind == 'double' and self.fast_count >= self.config.fast_steps_per_slow \
                and sample.wheels is not None:
            self.fast_count = 0
            ticked = self._ticked_since_anchor()
            v, _, dt = self._wheel_velocity()
            self.filter.slow_step(v, self._wheel_heading(), dt, ticked)
        return True

    def _still(self, t: float) -> bool:
        """Neither wheel has ticked for standstill_s, and the wheels are up to date
        (stamped this very sample: a lost message must not look like standing still)."""
        return self.latest_wheels is not None and self.latest_wheels[0] == t and \
            t - self.last_tick_t >= self.config.standstill_s - 1e-9

    def _ticked_since_anchor(self) -> bool:
        """Did either wheel tick since the last slow step (else the wheels' heading is the
        same reading again, with the same quantization error)?"""
        if self.latest_wheels is None or self.slow_anchor is None:
            return True
        return self.latest_wheels[1:] != self.slow_anchor[1:]

    def _wheel_velocity(self):
        """[v, omega, dt] from the encoders since the last slow step (eq 3.59)."""
        if self.latest_wheels is None or self.slow_anchor is None or \
                self.latest_wheels[0] <= self.slow_anchor[0]:
            return math.nan, math.nan, 1.0 / self.config.slow_rate_hz
        (t1, l1, r1), (t0, l0, r0) = self.latest_wheels, self.slow_anchor
        self.slow_anchor = self.latest_wheels
        v, w = wheel_velocities(l1 - l0, r1 - r0, t1 - t0, self.config)
        return v, w, t1 - t0

    def _wheel_heading(self) -> float:
        """The wheels' heading since the first sample (eq 3.27 integrated)."""
        if self.latest_wheels is None:
            return math.nan
        (_, l1, r1), (_, l0, r0) = self.latest_wheels, self.first_wheels
        return float(wrap(wheel_heading(l1 - l0, r1 - r0, self.config)))

    def _slow_only(self) -> bool:
        if self.latest_wheels is None or self.slow_anchor is None:
            return False
        if self.latest_wheels[0] - self.slow_anchor[0] + 1e-9 < 1.0 / self.config.slow_rate_hz:
            return False
        v, w, dt = self._wheel_velocity()
        self.filter.step(dt, v, w)
        return True
