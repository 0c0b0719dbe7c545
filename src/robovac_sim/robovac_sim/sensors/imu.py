"""MPU9250 9-DOF IMU model and the seed's start-up standstill calibration.

The seed calls its gyroscope "infamous for large amounts of bias and bias
instability" and notes that gravity leaks into the horizontal accelerometer axes
unless the board is exactly level. Both are modelled, so that the calibration
(three seconds, at least 30 samples, standing still; mean deviation = bias) has
something real to remove:

* gyro / accel: per-robot scale error, turn-on bias, bias random walk, white noise,
  a small random mounting tilt, saturation at the MPU9250's default full scale;
* magnetometer (AK8963): the earth field, a smooth indoor disturbance field
  (steel, wiring: random Fourier features, seeded), a hard-iron offset of the
  robot's own motors and battery, white noise. Indoors the heading from the
  magnetometer is therefore wrong by tens of degrees in places.

Frames: the body is on a flat floor, so its attitude is yaw only (REP-103, z up).
The accelerometer measures specific force: at rest it reads +g on z.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GRAVITY_M_S2 = 9.80665


class ImuConfigError(ValueError):
    """An IMU or calibrator configuration that cannot describe a real sensor."""


class ImuCalibrationError(RuntimeError):
    """Bias asked for (or applied) before the standstill calibration is done."""


@dataclass(frozen=True)
class ImuConfig:
    """Per-axis error parameters (same for x, y, z). SI units unless the name says.

    White noise stds are per sample at the driver's sample rate (they are not
    rescaled with dt). Random walks: bias += walk * sqrt(dt) * N(0, 1) per sample.
    Defaults are at least as bad as a cheap MPU9250 breakout (datasheet: gyro
    zero-rate offset +-5 deg/s, accel zero-g offset +-60 mg, sensitivity +-3 %).
    """

    gyro_noise_std: float = 0.005          # rad/s per sample (~0.3 deg/s)
    gyro_bias_std: float = 0.02            # rad/s, turn-on bias (~1.1 deg/s)
    gyro_bias_walk: float = 5e-4           # rad/s/sqrt(s), bias instability
    gyro_scale_std: float = 0.01           # fraction, per-axis sensitivity error
    gyro_range_rad_s: float = 4.3633       # rad/s, saturation (+-250 deg/s full scale)
    accel_noise_std: float = 0.05          # m/s^2 per sample
    accel_bias_std: float = 0.2            # m/s^2, turn-on bias (~20 mg)
    accel_bias_walk: float = 2e-3          # m/s^2/sqrt(s)
    accel_scale_std: float = 0.01          # fraction, per-axis sensitivity error
    accel_range_m_s2: float = 2.0 * GRAVITY_M_S2   # m/s^2, saturation (+-2 g full scale)
    mounting_tilt_std_rad: float = 0.02    # rad, roll and pitch of the board on the chassis
    gravity_m_s2: float = GRAVITY_M_S2
    # Earth field in the world frame, tesla. Default ~ Pretoria (28.5 uT, inclination
    # -62 deg so it points up, declination -18 deg) with world x = east, y = north.
    mag_field_world_t: tuple = (-4.1e-6, 1.27e-5, 2.52e-5)
    mag_noise_std_t: float = 6e-7          # T per sample per axis
    mag_hard_iron_std_t: float = 5e-6      # T per axis, robot's own constant offset (body frame)
    mag_disturbance_std_t: float = 5e-6    # T rms per axis of the indoor field (0 disables)
    mag_disturbance_length_m: float = 1.5  # m, correlation length of the indoor field
    mag_disturbance_n_waves: int = 24      # number of random Fourier components

    def __post_init__(self):
        nonneg = ('gyro_noise_std', 'gyro_bias_std', 'gyro_bias_walk', 'gyro_scale_std',
                  'accel_noise_std', 'accel_bias_std', 'accel_bias_walk', 'accel_scale_std',
                  'mounting_tilt_std_rad', 'mag_noise_std_t', 'mag_hard_iron_std_t',
                  'mag_disturbance_std_t')
        for name in nonneg:
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ImuConfigError(f'ImuConfig.{name} must be finite and >= 0, got {v}')
        for name in ('gyro_range_rad_s', 'accel_range_m_s2', 'gravity_m_s2',
                     'mag_disturbance_length_m'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ImuConfigError(f'ImuConfig.{name} must be finite and > 0, got {v}')
        if self.accel_range_m_s2 <= self.gravity_m_s2:
            raise ImuConfigError('accel_range_m_s2 must exceed gravity, or the sensor '
                                 'saturates at rest')
        if int(self.mag_disturbance_n_waves) != self.mag_disturbance_n_waves or \
                self.mag_disturbance_n_waves < 1:
            raise ImuConfigError('mag_disturbance_n_waves must be a positive integer, got '
                                 f'{self.mag_disturbance_n_waves}')
        f = np.asarray(self.mag_field_world_t, dtype=float)
        if f.shape != (3,) or not np.all(np.isfinite(f)) or np.linalg.norm(f) > 1e-3:
            raise ImuConfigError('mag_field_world_t must be 3 finite components in tesla '
                                 f'(earth ~5e-5 T), got {self.mag_field_world_t}')


@dataclass(frozen=True)
class ImuSample:
    """One IMU reading in the sensor frame: specific force (m/s^2), rate (rad/s), field (T)."""

    accel: np.ndarray
    gyro: np.ndarray
    mag: np.ndarray


def _rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_rp(roll: float, pitch: float) -> np.ndarray:
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return ry @ rx


class MagneticDisturbance:
    """Smooth, seeded indoor magnetic disturbance over the floor (world frame, tesla).

    A Gaussian random field approximated by random Fourier features: stationary
    everywhere (no floor-plan bounds needed), rms ``std_t`` per axis, correlation
    length ``length_m``.
    """

    def __init__(self, std_t: float, length_m: float, n_waves: int, rng: np.random.Generator):
        self._k = rng.normal(0.0, 1.0 / length_m, size=(n_waves, 2))
        self._phase = rng.uniform(0.0, 2.0 * math.pi, size=(n_waves, 3))
        self._amp = rng.normal(0.0, std_t, size=(n_waves, 3)) * math.sqrt(2.0 / n_waves)
        self._zero = std_t == 0.0

    def field_at(self, position_xy) -> np.ndarray:
        if self._zero:
            return np.zeros(3)
        xy = np.asarray(position_xy, dtype=float).reshape(2)
        arg = (self._k @ xy)[:, None] + self._phase          # (n_waves, 3)
        return np.sum(self._amp * np.cos(arg), axis=0)


class ImuModel:
    """Simulated MPU9250: true body motion in, biased and noisy readings out."""

    def __init__(self, config: ImuConfig, rng: np.random.Generator):
        if not isinstance(config, ImuConfig):
            raise ImuConfigError(f'config must be an ImuConfig, got {type(config).__name__}')
        c = config
        self.config = c
        self._rng = rng
        self.gyro_bias = rng.normal(0.0, c.gyro_bias_std, 3)
        self.accel_bias = rng.normal(0.0, c.accel_bias_std, 3)
        self.gyro_scale = 1.0 + rng.normal(0.0, c.gyro_scale_std, 3)
        self.accel_scale = 1.0 + rng.normal(0.0, c.accel_scale_std, 3)
        roll, pitch = rng.normal(0.0, c.mounting_tilt_std_rad, 2)
        self.mount_rotation = _rot_rp(roll, pitch)      # sensor frame -> body frame
        self.hard_iron = rng.normal(0.0, c.mag_hard_iron_std_t, 3)
        self.disturbance = MagneticDisturbance(c.mag_disturbance_std_t,
                                               c.mag_disturbance_length_m,
                                               int(c.mag_disturbance_n_waves), rng)
        self._earth = np.asarray(c.mag_field_world_t, dtype=float)

    def sample(self, dt: float, true_accel_body, true_gyro_body, yaw: float,
               position_xy) -> ImuSample:
        """Advance the bias random walks by ``dt`` (s) and return one reading.

        ``true_accel_body`` is the specific force in base_link (at rest [0, 0, +g]),
        ``true_gyro_body`` the body rate (rad/s), ``yaw`` (rad) and ``position_xy``
        (m) place the robot in the world for the magnetometer.
        """
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise ImuConfigError(f'dt must be finite and >= 0, got {dt}')
        c, rng = self.config, self._rng
        sq = math.sqrt(dt)
        self.gyro_bias = self.gyro_bias + c.gyro_bias_walk * sq * rng.standard_normal(3)
        self.accel_bias = self.accel_bias + c.accel_bias_walk * sq * rng.standard_normal(3)
        to_sensor = self.mount_rotation.T
        a = to_sensor @ np.asarray(true_accel_body, dtype=float).reshape(3)
        w = to_sensor @ np.asarray(true_gyro_body, dtype=float).reshape(3)
        accel = self.accel_scale * a + self.accel_bias + c.accel_noise_std * rng.standard_normal(3)
        gyro = self.gyro_scale * w + self.gyro_bias + c.gyro_noise_std * rng.standard_normal(3)
        accel = np.clip(accel, -c.accel_range_m_s2, c.accel_range_m_s2)
        gyro = np.clip(gyro, -c.gyro_range_rad_s, c.gyro_range_rad_s)
        b_world = self._earth + self.disturbance.field_at(position_xy)
        b_body = _rot_z(yaw).T @ b_world
        mag = to_sensor @ b_body + self.hard_iron + c.mag_noise_std_t * rng.standard_normal(3)
        return ImuSample(accel=accel, gyro=gyro, mag=mag)


@dataclass(frozen=True)
class ImuBias:
    """Estimated offsets: subtract from raw readings (rad/s, m/s^2)."""

    gyro: np.ndarray
    accel: np.ndarray


class ImuCalibrator:
    """The seed's start-up calibration: average the standstill readings, call it bias.

    Done once both ``min_duration_s`` (first to last accepted sample) and
    ``min_samples`` are reached. Motion restarts it: a gyro norm above
    ``gyro_norm_max_rad_s``, an accel norm farther than ``accel_norm_tol_m_s2``
    from g, or an accel per-axis std above ``accel_std_max_m_s2`` (checked once
    10 samples are in). Time going backwards or a non-finite sample also restarts
    it. Once done it is frozen until :meth:`reset`.
    """

    def __init__(self, min_duration_s: float = 3.0, min_samples: int = 30,
                 gyro_norm_max_rad_s: float = 0.2, accel_std_max_m_s2: float = 0.3,
                 accel_norm_tol_m_s2: float = 1.5, gravity_m_s2: float = GRAVITY_M_S2):
        if not (min_duration_s >= 0.0 and math.isfinite(min_duration_s)):
            raise ImuConfigError(f'min_duration_s must be finite and >= 0, got {min_duration_s}')
        if int(min_samples) != min_samples or min_samples < 2:
            raise ImuConfigError(f'min_samples must be an integer >= 2, got {min_samples}')
        for name, v in (('gyro_norm_max_rad_s', gyro_norm_max_rad_s),
                        ('accel_std_max_m_s2', accel_std_max_m_s2),
                        ('accel_norm_tol_m_s2', accel_norm_tol_m_s2),
                        ('gravity_m_s2', gravity_m_s2)):
            if not (v > 0.0 and math.isfinite(v)):
                raise ImuConfigError(f'{name} must be finite and > 0, got {v}')
        self.min_duration_s = float(min_duration_s)
        self.min_samples = int(min_samples)
        self.gyro_norm_max_rad_s = float(gyro_norm_max_rad_s)
        self.accel_std_max_m_s2 = float(accel_std_max_m_s2)
        self.accel_norm_tol_m_s2 = float(accel_norm_tol_m_s2)
        self.gravity_m_s2 = float(gravity_m_s2)
        self.restarts = 0
        self.reset()

    def reset(self) -> None:
        """Forget everything (e.g. on the /imu/calibrate service)."""
        self._n = 0
        self._t_first = None
        self._t_last = None
        self._gyro_sum = np.zeros(3)
        self._accel_sum = np.zeros(3)
        self._accel_sq = np.zeros(3)
        self._done = False

    @property
    def n_samples(self) -> int:
        return self._n

    @property
    def elapsed_s(self) -> float:
        return 0.0 if self._t_first is None else self._t_last - self._t_first

    @property
    def done(self) -> bool:
        return self._done

    def _restart(self) -> None:
        self.restarts += 1
        self.reset()

    def add(self, t: float, sample: ImuSample) -> bool:
        """Feed one raw sample taken at time ``t`` (s); returns ``done``."""
        if self._done:
            return True
        a = np.asarray(sample.accel, dtype=float)
        g = np.asarray(sample.gyro, dtype=float)
        if not (math.isfinite(t) and np.all(np.isfinite(a)) and np.all(np.isfinite(g))):
            self._restart()
            return False
        if self._t_last is not None and t < self._t_last:
            self._restart()
        if (np.linalg.norm(g) > self.gyro_norm_max_rad_s
                or abs(np.linalg.norm(a) - self.gravity_m_s2) > self.accel_norm_tol_m_s2):
            self._restart()
            return False
        if self._t_first is None:
            self._t_first = t
        self._t_last = t
        self._n += 1
        self._gyro_sum += g
        self._accel_sum += a
        self._accel_sq += a * a
        if self._n >= 10:
            mean = self._accel_sum / self._n
            var = np.maximum(self._accel_sq / self._n - mean * mean, 0.0)
            if np.any(np.sqrt(var) > self.accel_std_max_m_s2):
                self._restart()
                return False
        self._done = self._n >= self.min_samples and self.elapsed_s >= self.min_duration_s - 1e-9
        return self._done

    def bias(self) -> ImuBias:
        """Mean gyro (expected 0) and mean accel minus [0, 0, g] over the standstill."""
        if not self._done:
            raise ImuCalibrationError(
                f'IMU calibration not done: {self._n}/{self.min_samples} samples, '
                f'{self.elapsed_s:.2f}/{self.min_duration_s:.2f} s of standstill')
        return ImuBias(gyro=self._gyro_sum / self._n,
                       accel=self._accel_sum / self._n - np.array([0.0, 0.0, self.gravity_m_s2]))

    def apply(self, sample: ImuSample) -> ImuSample:
        """The sample with the bias removed (magnetometer untouched: hard iron needs a turn)."""
        b = self.bias()
        return ImuSample(accel=np.asarray(sample.accel, dtype=float) - b.accel,
                         gyro=np.asarray(sample.gyro, dtype=float) - b.gyro,
                         mag=np.asarray(sample.mag, dtype=float))
