"""Process and measurement models of the seed's double UKF (section 3.2.1).

State x = [x, y, theta, v, omega, b_g, s_g, k_w, s_win, d_w, b_a, s_w] in the odom
frame (REP-103): the seed's five states, five errors of the sensors that the two filters
can calibrate against each other, because each one is measured better by the other
sensor (one of them, s_w, only relative to s_g), and two states of the wheels'
measurement:

* b_g, the gyro's bias. The start-up calibration removes the turn-on bias, but the
  bias keeps walking (a bias-blind filter's heading drifted by tens of degrees in
  minutes); the wheels' yaw rate makes it observable, exactly so at standstill.
* s_g, the gyro's scale error (about 1 % on an MPU9250): the gyro reads
  (1 + s_g) omega + b_g. On-the-spot turns, where the wheels turn-rate is good to
  about 0.5 %, make it observable.
* k_w, the wheels' curvature error (rad/m): unequal wheel radii make straight wheel
  odometry curve, by 0.01-0.05 rad per metre in the benchmark's runs. The wheels
  read omega + k_w v; driving straight with a calibrated gyro makes it observable.
* s_w, the wheels' turn-scale error: the wheels read omega (1 + s_w) + k_w v. Both
  come from the radii: unequal ones curve (k_w = (r_l - r_r) / (r l)), a mean radius
  off by e turns short by e (s_w = -e, 0.35 % rms for radii good to 0.5 %). In the
  benchmark's runs the wheels' heading error is k_w s + s_w * (signed turn) to within
  the tick quantization (1.1 deg rms; no slip at all), and over a 10-minute loop
  (120 rad of turning, one way) s_w alone is 30 deg. Turns only compare it with the
  gyro's scale: s_g - s_w is observable, the split between them comes from the two
  priors, so the absolute heading over many turns one way is only as good as those.
* b_a, the accelerometer's forward offset. Once the robot has moved, its body rocks
  onto a caster and gravity leaks into the forward axis by about 0.5 m/s^2 (the
  start-up calibration saw it level); the wheels' speed makes it observable. It walks
  fast (0.1 m/s^2/sqrt(s)) because the tilt changes with every start and stop.
* s_win, the distance since the last slow step. The encoders measure the mean speed
  over the 0.25 s window, not the speed at its end (a lag of 0.125 s that a turn's
  sharp start turns into a false scale error); the accumulator lets the slow filter
  compare like with like, and restarts at zero, exactly known, after each slow step.
* d_w, the wheels' heading error: the heading of wheel odometry is
  r (phi_r - phi_l) / l (eq 3.27 integrated), so its tick quantization does not
  accumulate, it stays within a tick (about 1 degree). Its error grows only with the
  curvature error k_w and with slip, so the slow filter measures theta + d_w with the
  quantization's small noise instead of a yaw rate with 0.16 rad/s of it; standing
  still, d_w does not change, so the wheels pin the gyro's bias -- slowly, to a tick;
  standing still also means omega = 0, which the zero angular-rate update fuses
  (double_ukf.py) so that the gyro reads its bias itself.

* F = (f_x, f_y), the horizontal magnetic field where the robot stands, in the odom
  frame (microtesla), and h = (h_x, h_y), the magnetometer's hard-iron offset in the
  body frame (with the vertical field a mounting tilt leaks in). The AK8963 reads
  R(theta)^T F + h: indoors F is the earth's ~13 uT plus a disturbance of ~5 uT that
  changes over a metre or two, so the magnetometer's heading is wrong by tens of
  degrees in places and no absolute compass. But F depends on the place only: turning
  on the spot it stands still while the reading turns by exactly the body's rotation.
  So each turn on the spot measures the turn absolutely, which is what gives the
  gyro's scale s_g (and then the wheels' s_w) instead of the priors' split of s_g -
  s_w; F walks with the distance driven (``mag_field_walk``), h is a constant that
  the turns themselves calibrate. With the true s_g given, bench-motion's passage run
  replayed at 4 cm ATE instead of 29 cm.

Everything here is pure numpy: the filters in double_ukf.py hand these functions to
filterpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

X, Y, TH, V, W, BG, SG, KW, S_WIN, D_W, BA, SW, FX, FY, HX, HY = range(16)
DIM_X = 16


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
    gyro_scale_std: float = 0.01        # fraction: prior of the gyro's scale error (~1 %)
    wheel_curvature_std: float = 0.03   # rad/m: prior of the wheels' curvature error (radii
                                        # good to 0.5 % each: sqrt(2) 0.005 / l)
    wheel_slip_per_sqrt_m: float = 0.005        # rad/sqrt(m): wheel heading error per travel
    wheel_turn_slip_per_sqrt_rad: float = 0.005  # rad/sqrt(rad): ... per turn (the sprung
                                        # wheels keep their grip turning on the spot: 0.02
                                        # trusted them 4x too little, the motion runs showed)
    wheel_turn_scale_std: float = 0.005  # fraction: prior of the wheels' turn-scale error
                                        # (mean radius 0.35 %, the track's contact width)
    accel_bias_init_std: float = 0.3    # m/s^2: the forward axis's offset once moving
    accel_bias_walk: float = 0.1        # m/s^2/sqrt(s): how fast it changes (the body rocks)
    standstill_s: float = 0.25          # s without a tick on either wheel: standing still ...
    standstill_gyro_gate: float = 0.008  # rad/s: ... if the gyro's mean over those standstill_s
                                        # reads this close to its bias (0: no zero angular-
                                        # rate update). 5 samples of 0.005 rad/s noise: 0.0022
    standstill_yaw_rate_std: float = 0.001  # rad/s: how still the body is standing still
    heading_repeat_band: float = 2.0    # a wheels' heading that repeats (no tick since the
                                        # last slow step) is fused only beyond this many
                                        # sigmas of its quantization from the estimate
                                        # (DoubleUkf._repeated_heading; 0: fused as new)
    mahalanobis_gate: float = 0.0       # reject innovations beyond this (0: off)
    use_magnetometer: bool = True       # fuse /imu/mag (F and h above)
    mag_noise_std_ut: float = 1.0       # uT per axis per sample: AK8963 noise 0.6 plus the
                                        # vertical field a rocking body tilts in
    mag_field_init_std_ut: float = 15.0  # uT per axis: F unknown at the start (earth ~13)
    mag_hard_iron_init_std_ut: float = 10.0  # uT per axis: h unknown at the start
    mag_field_walk_ut: float = 6.0      # uT/sqrt(m): how fast F changes as the robot drives
                                        # (a 5 uT rms disturbance with 1.5 m correlation)
    mag_field_correlation_m: float = 1.5  # m: F's ties to the other states fade over this
                                        # distance driven (mag_field_decay; 0: never)
    mag_max_speed_m_s: float = 0.05     # fuse it only this slow (on the spot): F stands
                                        # still there, while driving it would lend the
                                        # heading the disturbance's shape (0: always)
    mag_gate: float = 5.0               # mag innovations beyond this many sigma: a local
                                        # disturbance (a radiator, a cable), skipped (0: off)
    heading_slip_gate: float = 4.0      # wheel heading innovation beyond this many sigma:
                                        # the wheels slipped, re-anchor d_w (0: off)
    alpha: float = 1.0                  # Merwe scaled sigma points (lambda = 0: no
                                        # negative centre weight, which broke P at 0.1)
    beta: float = 2.0
    kappa: float = 0.0

    def __post_init__(self):
        positives = ('fast_rate_hz', 'slow_rate_hz', 'wheel_base_m', 'wheel_radius_m',
                     'accel_noise_std', 'gyro_noise_std', 'process_accel_std',
                     'process_yaw_accel_std', 'process_pose_std', 'wheel_speed_noise_std',
                     'gyro_bias_walk', 'gyro_bias_init_std', 'gyro_scale_std',
                     'wheel_curvature_std', 'wheel_slip_per_sqrt_m',
                     'wheel_turn_slip_per_sqrt_rad', 'wheel_turn_scale_std', 'accel_bias_init_std',
                     'accel_bias_walk', 'standstill_s', 'standstill_yaw_rate_std', 'alpha',
                     'mag_noise_std_ut', 'mag_field_init_std_ut', 'mag_hard_iron_init_std_ut',
                     'mag_field_walk_ut')
        for name in positives:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise LocalizationConfigError(f'{name} must be finite and > 0, got {value!r}')
        if not (isinstance(self.mag_field_correlation_m, (int, float))
                and math.isfinite(self.mag_field_correlation_m)
                and self.mag_field_correlation_m >= 0):
            raise LocalizationConfigError('mag_field_correlation_m must be finite and >= 0, '
                                          f'got {self.mag_field_correlation_m!r}')
        if not (isinstance(self.heading_repeat_band, (int, float))
                and math.isfinite(self.heading_repeat_band) and self.heading_repeat_band >= 0):
            raise LocalizationConfigError('heading_repeat_band must be finite and >= 0 (0: '
                                          f'off), got {self.heading_repeat_band!r}')
        if self.standstill_gyro_gate < 0 or not math.isfinite(self.standstill_gyro_gate):
            raise LocalizationConfigError('standstill_gyro_gate must be >= 0 (0 disables '
                                          f'it), got {self.standstill_gyro_gate}')
        if not isinstance(self.use_magnetometer, bool):
            raise LocalizationConfigError(
                f'use_magnetometer must be true or false, got {self.use_magnetometer!r}')
        if self.mag_max_speed_m_s < 0 or not math.isfinite(self.mag_max_speed_m_s):
            raise LocalizationConfigError('mag_max_speed_m_s must be >= 0 (0: no limit), '
                                          f'got {self.mag_max_speed_m_s}')
        if self.mag_gate < 0 or not math.isfinite(self.mag_gate):
            raise LocalizationConfigError(f'mag_gate must be >= 0 (0 disables it), '
                                          f'got {self.mag_gate}')
        if self.heading_slip_gate < 0 or not math.isfinite(self.heading_slip_gate):
            raise LocalizationConfigError('heading_slip_gate must be >= 0 (0 disables it), '
                                          f'got {self.heading_slip_gate}')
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
    measured forward acceleration (eq 3.21's v + a_x dt, moved into the process). The
    window accumulators integrate the same v and omega: s_win the travel, d_w the
    wheels' heading error (k_w per metre, s_w per radian)."""
    heading = x[TH] + x[W] * dt
    out = np.array(x, dtype=float, copy=True)
    out[V] = x[V] + (accel_x - x[BA]) * dt
    out[X] = x[X] + x[V] * dt * math.cos(heading)
    out[Y] = x[Y] + x[V] * dt * math.sin(heading)
    out[TH] = wrap(heading)
    out[S_WIN] = x[S_WIN] + x[V] * dt
    out[D_W] = x[D_W] + (x[KW] * x[V] + x[SW] * x[W]) * dt
    return out


def wheel_measurement(x: np.ndarray, dt: float, lead_s: float = 0.0) -> np.ndarray:
    """What the wheels measure at a slow step (eqs 3.26-3.27): the mean speed over the
    window of dt, and their heading theta + d_w. The position rows of eqs 3.23-3.25
    are functions of these and the prior state, so they add no information."""
    return np.array([x[S_WIN] / dt, wrap(x[TH] + x[W] * lead_s + x[D_W])])


def wheel_measurement_mean(sigmas: np.ndarray, weights: np.ndarray) -> np.ndarray:
    return np.array([np.dot(weights, sigmas[:, 0]),
                     math.atan2(np.dot(weights, np.sin(sigmas[:, 1])),
                                np.dot(weights, np.cos(sigmas[:, 1])))])


def wheel_residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.asarray(a, dtype=float) - b
    d[1] = wrap(d[1])
    return d


def wheel_heading(d_left_rad: float, d_right_rad: float, config) -> float:
    """Eq 3.27 integrated: the wheels' heading change from their angle changes."""
    return (d_right_rad - d_left_rad) * config.wheel_radius_m / config.wheel_base_m


def restart_window(x: np.ndarray, p: np.ndarray) -> tuple:
    """The accumulators after a slow step: zero, exactly, and uncorrelated with the rest
    (a variance of 1e-12 keeps P positive definite)."""
    x, p = np.array(x, dtype=float), np.array(p, dtype=float)
    x[S_WIN] = 0.0
    p[S_WIN, :] = 0.0
    p[:, S_WIN] = 0.0
    p[S_WIN, S_WIN] = 1e-12
    return x, p


def plain_velocity_measurement(x: np.ndarray) -> np.ndarray:
    """[v, omega] without the curvature error: the wheels-only baseline, which has no
    second sensor to calibrate them against."""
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
    """Docked at the odom origin, standing still, with the calibration's residual bias
    and the datasheet spread of the scale errors and the wheels' curvature."""
    f, h = config.mag_field_init_std_ut ** 2, config.mag_hard_iron_init_std_ut ** 2
    return np.diag([1e-6, 1e-6, 1e-6, 1e-4, 1e-4, config.gyro_bias_init_std ** 2,
                    config.gyro_scale_std ** 2, config.wheel_curvature_std ** 2, 1e-12, 1e-12,
                    config.accel_bias_init_std ** 2, config.wheel_turn_scale_std ** 2,
                    f, f, h, h])


def process_noise(config: LocalizationConfig, dt: float, x=None) -> np.ndarray:
    """Q for one step of dt: white acceleration on v and omega (random walk), a small
    floor on the pose for slip, the gyro bias's random walk. The scale errors and the
    curvature are constants (no process noise: their variance only shrinks)."""
    q = np.zeros((DIM_X, DIM_X))
    q[BG, BG] = config.gyro_bias_walk ** 2 * dt
    q[X, X] = q[Y, Y] = q[S_WIN, S_WIN] = config.process_pose_std ** 2
    q[TH, TH] = (config.process_pose_std / 2.0) ** 2
    if x is not None:                 # wheel slip: the wheels' heading error grows with motion
        q[D_W, D_W] = (config.wheel_slip_per_sqrt_m ** 2 * abs(x[V]) +
                       config.wheel_turn_slip_per_sqrt_rad ** 2 * abs(x[W])) * dt
    q[D_W, D_W] += 1e-12
    q[BA, BA] = config.accel_bias_walk ** 2 * dt
    q[FX, FX] = q[FY, FY] = 1e-6 * dt  # the field changes with the distance the wheels
    q[HX, HX] = q[HY, HY] = 1e-8 * dt  # measure (mag_field_walk), not with v's noise

    q[V, V] = (config.process_accel_std * dt) ** 2
    q[W, W] = (config.process_yaw_accel_std * dt) ** 2
    return q


def yaw_rate_measurement(x: np.ndarray) -> np.ndarray:
    """Eq 3.22: the gyro measures omega, scaled by 1 + s_g and offset by its bias."""
    return np.array([(1.0 + x[SG]) * x[W] + x[BG]])


def zero_rate_measurement(x: np.ndarray) -> np.ndarray:
    """What standing still measures: omega (zero). Only the yaw rate, not v: the gyro's
    bias is what a standstill can teach, and a zero speed would teach the accelerometer
    the offset of a body standing level, not the one it has once rocked onto a caster
    (b_a), and stay claimed for the first few cm of a start that ticks no encoder yet."""
    return np.array([x[W]])


def mag_measurement(x: np.ndarray, lead_s: float = 0.0) -> np.ndarray:
    """The magnetometer's horizontal axes (uT): R(theta)^T F + h (the module docstring),
    at the heading theta + omega lead_s (the filter's heading trails a turn by half a
    fast step, as for the wheels' heading)."""
    th = x[TH] + x[W] * lead_s
    c, s = math.cos(th), math.sin(th)
    return np.array([c * x[FX] + s * x[FY] + x[HX], -s * x[FX] + c * x[FY] + x[HY]])


def mag_jacobian(x: np.ndarray, lead_s: float = 0.0) -> np.ndarray:
    """d mag_measurement / dx: linear in F and h, the heading only through R(theta)."""
    th = x[TH] + x[W] * lead_s
    c, s = math.cos(th), math.sin(th)
    h = np.zeros((2, len(x)))
    h[0, TH], h[1, TH] = -s * x[FX] + c * x[FY], -c * x[FX] - s * x[FY]
    h[:, W] = h[:, TH] * lead_s
    h[0, FX], h[0, FY], h[1, FX], h[1, FY] = c, s, -s, c
    h[0, HX] = h[1, HY] = 1.0
    return h


def mag_noise(config: LocalizationConfig) -> np.ndarray:
    return np.eye(2) * config.mag_noise_std_ut ** 2


def mag_field_decay(config: LocalizationConfig, distance_m: float) -> float:
    """Factor exp(-d / mag_field_correlation_m) on F's covariance with every other
    state over a distance the wheels measured (1: none, standing or turning on the spot,
    or with the correlation length 0).

    Why: F is the field of the place. As a plain random walk it keeps, wherever the
    robot drives, the covariance with the heading (and h) that the turns at an earlier
    place gave it, so the first reading at a new place, whose field differs by several
    uT, pulls the heading through it: replayed, a bench-motion passage run (seed 0, at
    the commit that added the controller's steer) turned the heading 0.05 rad at
    56.7 s, where the robot had stopped 3 m from its last turn, and its heading error
    averaged 0.154 rad (0.134 with the fade). A field that decorrelates over its length
    (a first-order Gauss-Markov process) keeps the variance and lets the ties go:
    scaling the off-diagonal blocks by a <= 1 keeps P positive semi-definite (it is
    a P + (1 - a) blockdiag(P))."""
    if config.mag_field_correlation_m <= 0.0:
        return 1.0
    return math.exp(-abs(distance_m) / config.mag_field_correlation_m)


def mag_field_walk(config: LocalizationConfig, distance_m: float) -> float:
    """Variance (uT^2 per axis) the field F gains over a distance the wheels measured:
    a random walk in the distance, none standing or turning on the spot."""
    return config.mag_field_walk_ut ** 2 * abs(distance_m)


def zero_rate_noise(config: LocalizationConfig) -> np.ndarray:
    """R of the zero angular-rate update."""
    return np.array([[config.standstill_yaw_rate_std ** 2]])


def fast_process_noise(config: LocalizationConfig, dt: float, x=None) -> np.ndarray:
    """Q of the fast step: the accelerometer's noise enters v through eq 3.21."""
    q = process_noise(config, dt, x)
    q[V, V] += (config.accel_noise_std * dt) ** 2
    return q


def wheel_velocities(d_left_rad: float, d_right_rad: float, dt: float,
                     config: LocalizationConfig) -> np.ndarray:
    """Eqs 3.59 and 3.26-3.27: wheel travel over dt -> [v, omega]."""
    v_l = d_left_rad * config.wheel_radius_m / dt
    v_r = d_right_rad * config.wheel_radius_m / dt
    return np.array([(v_r + v_l) / 2.0, (v_r - v_l) / config.wheel_base_m])


def wheel_velocity_noise(config: LocalizationConfig, dt: float) -> np.ndarray:
    """R of [v, omega] from two wheels over dt (the wheels-only baseline's measurement):
    quantization at both ends of dt, uniform, and noise per wheel, through eqs
    3.26-3.27."""
    per_wheel = (config.tick_m / dt) ** 2 / 6.0 + config.wheel_speed_noise_std ** 2
    return np.diag([per_wheel / 2.0, 2.0 * per_wheel / config.wheel_base_m ** 2])


def wheel_noise(config: LocalizationConfig, dt: float) -> np.ndarray:
    """R of the wheel measurement: the mean speed's quantization (both ends of dt,
    uniform) and noise per wheel through eq 3.26; the heading's quantization (one end:
    the ticks since the start) through eq 3.27."""
    per_wheel = (config.tick_m / dt) ** 2 / 6.0 + config.wheel_speed_noise_std ** 2
    heading = 2.0 * config.tick_m ** 2 / 12.0 / config.wheel_base_m ** 2
    return np.diag([per_wheel / 2.0, heading])
