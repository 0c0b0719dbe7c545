"""Process/measurement models (seed eqs 3.15-3.19, 3.26-3.27, 3.59), noise matrices, config
validation, and the dead-reckoning baselines of wheel_odometry.py."""
import math

import numpy as np
import pytest

from robovac_localization.models import (DIM_X, TH, V, W, X, Y, LocalizationConfig,
                                         LocalizationConfigError, fast_process_noise, motion,
                                         process_noise, velocity_measurement, wheel_noise,
                                         wheel_velocities, wrap, yaw_rate_measurement)
from robovac_localization.wheel_odometry import ImuDeadReckoning, WheelOdometry, integrate_arc

CFG = LocalizationConfig()


# ----------------------------------------------------------------------------- motion

def test_motion_matches_eqs_3_15_to_3_19_by_hand():
    x = np.array([1.0, 2.0, 0.3, 0.5, 0.2])
    out = motion(x, 0.1)
    # heading used for the position is theta + omega dt = 0.32 (eqs 3.15-3.16)
    assert out[X] == pytest.approx(1.0 + 0.5 * 0.1 * math.cos(0.32), abs=1e-15)
    assert out[Y] == pytest.approx(2.0 + 0.5 * 0.1 * math.sin(0.32), abs=1e-15)
    assert out[TH] == pytest.approx(0.32, abs=1e-15)                 # eq 3.17
    assert out[V] == 0.5 and out[W] == 0.2                          # eqs 3.18-3.19
    assert np.array_equal(x, [1.0, 2.0, 0.3, 0.5, 0.2])             # input untouched
    # hand numbers: cos 0.32 = 0.9492354, sin 0.32 = 0.3145666
    assert out[X] == pytest.approx(1.0474618, abs=1e-7)
    assert out[Y] == pytest.approx(2.0157283, abs=1e-7)


def test_motion_accel_input_eq_3_21_advances_v_but_not_this_steps_position():
    x = np.array([0.0, 0.0, 0.0, 0.2, 0.0])
    out = motion(x, 0.05, accel_x=1.0)
    assert out[V] == pytest.approx(0.25)
    assert out[X] == pytest.approx(0.2 * 0.05)                     # uses v_{t-1}
    assert out[Y] == 0.0 and out[TH] == 0.0


def test_motion_wraps_heading():
    out = motion(np.array([0.0, 0.0, 3.1, 1.0, 1.0]), 0.1)
    assert out[TH] == pytest.approx(3.2 - 2 * math.pi)
    assert out[X] == pytest.approx(0.1 * math.cos(3.2))
    assert out[Y] == pytest.approx(0.1 * math.sin(3.2))
    assert np.all(np.abs(wrap(np.linspace(-20, 20, 401))) <= math.pi)
    assert np.allclose(np.cos(wrap(np.linspace(-20, 20, 401))), np.cos(np.linspace(-20, 20, 401)))


def test_measurement_functions():
    x = np.array([1.0, 2.0, 0.3, 0.5, 0.2, 0.01])
    assert np.array_equal(velocity_measurement(x), [0.5, 0.2])
    assert np.allclose(yaw_rate_measurement(x), [0.21])     # omega plus the gyro bias


# ----------------------------------------------------------------------------- wheels

def test_one_encoder_tick_on_one_wheel_eq_3_59():
    dt = 0.25
    tick = 2 * math.pi / CFG.encoder_counts_per_rev
    v_wheel = 2 * math.pi * CFG.wheel_radius_m * 1 / (CFG.encoder_counts_per_rev * dt)  # eq 3.59
    assert v_wheel == pytest.approx(CFG.tick_m / dt)
    v, w = wheel_velocities(tick, 0.0, dt, CFG)                     # left wheel only
    assert v == pytest.approx(v_wheel / 2.0)                        # eq 3.26
    assert w == pytest.approx(-v_wheel / CFG.wheel_base_m)          # eq 3.27: turns right
    v, w = wheel_velocities(0.0, tick, dt, CFG)
    assert v == pytest.approx(v_wheel / 2.0) and w == pytest.approx(v_wheel / CFG.wheel_base_m)
    v, w = wheel_velocities(tick, tick, dt, CFG)
    assert v == pytest.approx(v_wheel) and w == 0.0
    # hand numbers: r = 0.035, N = 20, dt = 0.25 -> 0.04398 m/s for the wheel
    assert v_wheel == pytest.approx(0.0439823, abs=1e-7)


def test_wheel_velocities_of_a_spin_in_place():
    v, w = wheel_velocities(-1.0, 1.0, 0.5, CFG)
    assert v == 0.0
    assert w == pytest.approx(2 * 1.0 * CFG.wheel_radius_m / 0.5 / CFG.wheel_base_m)


def _assert_spd(m):
    assert m.shape in ((DIM_X, DIM_X), (2, 2))
    assert np.array_equal(m, m.T)
    np.linalg.cholesky(m)
    assert np.all(np.linalg.eigvalsh(m) > 0)


@pytest.mark.parametrize('dt', [1e-3, 0.05, 0.25, 1.0])
def test_noise_matrices_are_spd(dt):
    for m in (process_noise(CFG, dt), fast_process_noise(CFG, dt), wheel_noise(CFG, dt)):
        _assert_spd(m)
    assert fast_process_noise(CFG, dt)[V, V] > process_noise(CFG, dt)[V, V]
    assert wheel_noise(CFG, dt)[0, 0] > wheel_noise(CFG, 2 * dt)[0, 0]   # quantization / dt


def test_wheel_noise_propagates_per_wheel_variance_through_eqs_3_26_3_27():
    dt = 0.25
    per_wheel = (CFG.tick_m / dt) ** 2 / 6.0 + CFG.wheel_speed_noise_std ** 2
    j = np.array([[0.5, 0.5], [-1.0 / CFG.wheel_base_m, 1.0 / CFG.wheel_base_m]])
    assert np.allclose(wheel_noise(CFG, dt), j @ (per_wheel * np.eye(2)) @ j.T)
    # the quantization term: a difference of two independent uniform(-tick/2, tick/2)
    # errors has variance tick^2 / 6
    rng = np.random.default_rng(0)
    e = (rng.uniform(-0.5, 0.5, 200_000) - rng.uniform(-0.5, 0.5, 200_000)) * CFG.tick_m / dt
    assert np.var(e) == pytest.approx((CFG.tick_m / dt) ** 2 / 6.0, rel=0.02)


# ----------------------------------------------------------------------------- config

def test_default_config_is_the_seeds():
    assert CFG.fast_rate_hz == 20.0 and CFG.slow_rate_hz == 4.0
    assert CFG.fast_steps_per_slow == 5
    assert CFG.tick_m == pytest.approx(2 * math.pi * 0.035 / 20)


@pytest.mark.parametrize('field, value', [
    ('fast_rate_hz', -20.0), ('slow_rate_hz', 0.0), ('wheel_base_m', -0.1),
    ('wheel_radius_m', math.nan), ('gyro_noise_std', math.inf), ('accel_noise_std', -1.0),
    ('process_accel_std', 0.0), ('wheel_speed_noise_std', -0.02), ('alpha', 0.0),
    ('mahalanobis_gate', -1.0), ('mahalanobis_gate', math.nan),
    ('encoder_counts_per_rev', 0),
])
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(LocalizationConfigError, match=field):
        LocalizationConfig(**{field: value})


@pytest.mark.parametrize('fast, slow', [(20.0, 3.0), (10.0, 4.0), (4.0, 20.0)])
def test_config_rejects_a_non_integer_rate_ratio(fast, slow):
    with pytest.raises(LocalizationConfigError, match=r'fast_rate_hz / slow_rate_hz'):
        LocalizationConfig(fast_rate_hz=fast, slow_rate_hz=slow)


def test_config_error_is_a_value_error_and_good_ratios_pass():
    assert issubclass(LocalizationConfigError, ValueError)
    assert LocalizationConfig(fast_rate_hz=50.0, slow_rate_hz=10.0).fast_steps_per_slow == 5
    assert LocalizationConfig(fast_rate_hz=4.0, slow_rate_hz=4.0).fast_steps_per_slow == 1


# ----------------------------------------------------------------------------- dead reckoning

@pytest.mark.parametrize('w_left, w_right', [(4.0, 6.0), (6.0, 4.0), (-3.0, 5.0)])
def test_wheel_odometry_integrates_a_circle_exactly(w_left, w_right):
    r, l = CFG.wheel_radius_m, CFG.wheel_base_m
    v = r * (w_left + w_right) / 2.0
    w = r * (w_right - w_left) / l
    radius = v / w
    rng = np.random.default_rng(5)
    odo = WheelOdometry(CFG)
    t = 0.0
    t_full = 2 * math.pi / abs(w)
    while t < t_full:
        s = odo.update(t, w_left * t, w_right * t)
        th = w * t
        assert s[X] == pytest.approx(radius * math.sin(th), abs=1e-9)
        assert s[Y] == pytest.approx(radius * (1 - math.cos(th)), abs=1e-9)
        assert abs(wrap(s[TH] - th)) < 1e-9
        if t > 0:
            assert s[V] == pytest.approx(v) and s[W] == pytest.approx(w)
        t += rng.uniform(0.01, 0.3)                     # irregular sampling: still exact
    s = odo.update(t_full, w_left * t_full, w_right * t_full)
    assert np.allclose(s[:2], 0.0, atol=1e-9)              # a full circle closes
    assert abs(wrap(s[TH])) < 1e-9


def test_wheel_odometry_straight_line_and_bad_samples():
    odo = WheelOdometry(CFG)
    odo.update(0.0, 0.0, 0.0)
    odo.update(1.0, 10.0, 10.0)
    assert np.allclose(odo.state, [10.0 * CFG.wheel_radius_m, 0, 0, 10.0 * CFG.wheel_radius_m, 0, 0])
    before = odo.state.copy()
    odo.update(math.nan, 20.0, 20.0)           # non-finite: ignored
    odo.update(2.0, math.inf, 20.0)
    odo.update(0.5, 20.0, 20.0)                # older than the last: ignored
    assert np.array_equal(odo.state, before)
    odo.update(2.0, 20.0, 20.0)
    assert odo.state[X] == pytest.approx(20.0 * CFG.wheel_radius_m)


def test_integrate_arc_matches_the_straight_limit():
    a = integrate_arc(1.0, 2.0, 0.4, 0.3, 1e-7)
    b = integrate_arc(1.0, 2.0, 0.4, 0.3, 0.0)
    assert np.allclose(a, b, atol=1e-8)


def test_imu_dead_reckoning_integrates_constant_gyro_to_the_right_heading():
    imu = ImuDeadReckoning()
    gyro, dt, n = 0.7, 0.05, 400                # 20 s, 14 rad: wraps twice
    for _ in range(n):
        imu.step(dt, 0.0, gyro)
    assert abs(wrap(imu.state[TH] - gyro * dt * n)) < 1e-9
    assert -math.pi <= imu.state[TH] <= math.pi
    assert imu.state[W] == gyro and imu.state[V] == 0.0
    assert np.allclose(imu.state[:2], 0.0)       # never moved


def test_imu_dead_reckoning_integrates_accel_and_drops_bad_samples():
    imu = ImuDeadReckoning()
    for _ in range(20):
        imu.step(0.05, 0.2, 0.0)
    assert imu.state[V] == pytest.approx(0.2)
    assert imu.state[X] == pytest.approx(sum(0.01 * k * 0.05 for k in range(1, 21)))
    before = imu.state.copy()
    for args in ((0.0, 1.0, 0.0), (-0.05, 1.0, 0.0), (0.05, math.nan, 0.0), (0.05, 0.0, math.inf)):
        imu.step(*args)
    assert np.array_equal(imu.state, before)
