"""Process and measurement models of the seed's double UKF (section 3.2.1).

State x = [x, y, theta, v, omega, b_g] in the odom frame (REP-103): the seed's five
states plus the gyro's bias. The start-up calibration removes the turn-on bias, but
the bias keeps walking (the benchmark measured the heading of a bias-blind filter
drifting by tens of degrees in minutes); with b_g in the state the wheels' yaw rate
makes it observable, exactly so whenever the robot stands still. Everything here is
pure numpy: the filters in double_ukf.py hand these functions to filterpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

X, Y, TH, V, W, BG = range(6)
DIM_X = 6


class LocalizationConfigError(ValueError):
    """A localization parameter that cannot describe the robot or its sensors."""


@dataclass(frozen=True)
class LocalizationConfig:
    """Rates, robot geometry and noise of the filters. SI units, standard deviations.

    Measurement noise follows the simulated sensors' datasheet-like noise (README);
    process noise is the unmodelled acceleration the constant-velocity model of
    eqs 3.18-3.19 ignores.
    """

    fast_rate_hz: float = 20.0          # IMU filter (seed: 20 Hz)
    slow_rate_hz: float = 4.0           # wheel filter (seed: 4 Hz)
    wheel_base_m: float = 0.235         # seed's chassis length l in eq 3.27
    wheel_radius_m: float = 0.035
    encoder_counts_per_rev: int = 20    # seed's N in eq 3.59
    accel_noise_std: float = 0.05       # m/s^2 per IMU sample
    gyro_noise_std: float = 0.01        # rad/s per sample (noise + residual bias)
    process_accel_std: float = 0.5      # m/s^2: how fast v may change unannounced
    process_yaw_accel_std: float = 2.0  # rad/s^2: how fast omega may change
    process_pose_std: float = 0.002     # m and rad per fast step: slip, unmodelled motion
    wheel_speed_noise_std: float = 0.02  # m/s per wheel, beyond the tick quantization
    gyro_bias_walk: float = 5e-4        # rad/s/sqrt(s): how fast the gyro bias wanders
    gyro_bias_init_std: float = 0.005   # rad/s: bias left after the start-up calibration
    mahalanobis_gate: float = 0.0       # reject innovations beyond this (0: off)
    alpha: float = 1.0                  # Merwe scaled sigma points (lambda = 0: no
                                        # negative centre weight, which broke P at 0.1)
    beta: float = 2.0
    kappa: float = 0.0

    def __post_init__(self):
        positives = ('fast_rate_hz', 'slow_rate_hz', 'wheel_base_m', 'wheel_radius_m',
                     'accel_noise_std', 'gyro_noise_std', 'process_accel_std',
                     'process_yaw_accel_std', 'process_pose_std', 'wheel_speed_noise_std',
                     'gyro_bias_walk', 'gyro_bias_init_std', 'alpha')
        for name in positives:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise LocalizationConfigError(f'{name} must be finite and > 0, got {value!r}')
        if self.mahalanobis_gate < 0 or not math.isfinite(self.mahalanobis_gate):
            raise LocalizationConfigError(
                f'mahalanobis_gate must be >= 0 (0 disables it), got {self.mahalanobis_gate}')
        if self.encoder_counts_per_rev < 1:
            raise LocalizationConfigError('encoder_counts_per_rev must be >= 1')
        ratio = self.fast_rate_hz / self.slow_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or ratio < 1:
            raise LocalizationConfigError(
                f'fast_rate_hz / slow_rate_hz must be a whole number >= 1, got {ratio:g}')

    @property
    def fast_steps_per_slow(self) -> int:
        return int(round(self.fast_rate_hz / self.slow_rate_hz))

    @property
    def tick_m(self) -> float:
        """Wheel travel per encoder count (eq 3.59 with n = 1)."""
        return 2.0 * math.pi * self.wheel_radius_m / self.encoder_counts_per_rev


def wrap(angle):
    """Angle in (-pi, pi], the range atan2 (and so state_mean) returns."""
    return np.pi - (np.pi - np.asarray(angle)) % (2.0 * np.pi)


def motion(x: np.ndarray, dt: float, accel_x: float = 0.0) -> np.ndarray:
    """Eqs 3.14-3.19: constant v and omega over dt; the fast filter advances v by the
    measured forward acceleration (eq 3.21's v + a_x dt, moved into the process)."""
    heading = x[TH] + x[W] * dt
    out = np.array(x, dtype=float, copy=True)
    out[V] = x[V] + accel_x * dt
    out[X] = x[X] + x[V] * dt * math.cos(heading)
    out[Y] = x[Y] + x[V] * dt * math.sin(heading)
    out[TH] = wrap(heading)
    return out


def velocity_measurement(x: np.ndarray) -> np.ndarray:
    """What both filters measure: [v, omega]. The position rows of eqs 3.23-3.25 are
    functions of these same velocities and the prior state, so they add no
    information and are left out (their noise would be fully correlated)."""
    return np.array([x[V], x[W]])


def residual_x(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.asarray(a, dtype=float) - b
    d[TH] = wrap(d[TH])
    return d


def state_mean(sigmas: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted mean with the heading averaged on the circle."""
    mean = np.dot(weights, sigmas)
    mean[TH] = math.atan2(np.dot(weights, np.sin(sigmas[:, TH])),
                          np.dot(weights, np.cos(sigmas[:, TH])))
    return mean


def state_add(x: np.ndarray, dx: np.ndarray) -> np.ndarray:
    out = np.asarray(x, dtype=float) + dx
    out[TH] = wrap(out[TH])
    return out


def initial_covariance(config: LocalizationConfig) -> np.ndarray:
    """Docked at the odom origin, standing still, with the calibration's residual bias."""
    return np.diag([1e-6, 1e-6, 1e-6, 1e-4, 1e-4, config.gyro_bias_init_std ** 2])


def process_noise(config: LocalizationConfig, dt: float) -> np.ndarray:
    """Q for one step of dt: white acceleration on v and omega (random walk), a small
    floor on the pose for slip, the gyro bias's random walk."""
    q = np.zeros((DIM_X, DIM_X))
    q[BG, BG] = config.gyro_bias_walk ** 2 * dt
    q[X, X] = q[Y, Y] = config.process_pose_std ** 2
    q[TH, TH] = (config.process_pose_std / 2.0) ** 2
    q[V, V] = (config.process_accel_std * dt) ** 2
    q[W, W] = (config.process_yaw_accel_std * dt) ** 2
    return q


def yaw_rate_measurement(x: np.ndarray) -> np.ndarray:
    """Eq 3.22: the gyro measures omega, offset by its bias."""
    return np.array([x[W] + x[BG]])


def fast_process_noise(config: LocalizationConfig, dt: float) -> np.ndarray:
    """Q of the fast step: the accelerometer's noise enters v through eq 3.21."""
    q = process_noise(config, dt)
    q[V, V] += (config.accel_noise_std * dt) ** 2
    return q


def wheel_velocities(d_left_rad: float, d_right_rad: float, dt: float,
                     config: LocalizationConfig) -> np.ndarray:
    """Eqs 3.59 and 3.26-3.27: wheel travel over dt -> [v, omega]."""
    v_l = d_left_rad * config.wheel_radius_m / dt
    v_r = d_right_rad * config.wheel_radius_m / dt
    return np.array([(v_r + v_l) / 2.0, (v_r - v_l) / config.wheel_base_m])


def wheel_noise(config: LocalizationConfig, dt: float) -> np.ndarray:
    """R of [v, omega] from two wheels: quantization (both ends of dt, uniform) and
    noise per wheel, propagated through eqs 3.26-3.27."""
    per_wheel = (config.tick_m / dt) ** 2 / 6.0 + config.wheel_speed_noise_std ** 2
    return np.diag([per_wheel / 2.0, 2.0 * per_wheel / config.wheel_base_m ** 2])
