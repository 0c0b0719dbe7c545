"""Process/measurement models (seed eqs 3.15-3.19, 3.26-3.27, 3.59), noise matrices, config
validation, and the dead-reckoning baselines of wheel_odometry.py."""
import math

import numpy as np
import pytest
from robovac_localization.models import (
    BA,
    BG,
    D_W,
    DIM_X,
    FX,
    FY,
    HX,
    HY,
    KW,
    S_WIN,
    SG,
    SW,
    TH,
    LocalizationConfig,
    LocalizationConfigError,
    V,
    W,
    X,
    Y,
    fast_process_noise,
    initial_covariance,
    mag_field_decay,
    mag_field_walk,
    mag_jacobian,
    mag_measurement,
    motion,
    plain_velocity_measurement,
    process_noise,
    restart_window,
    wheel_heading,
    wheel_measurement,
    wheel_measurement_mean,
    wheel_noise,
    wheel_residual,
    wheel_velocities,
    wheel_velocity_noise,
    wrap,
    yaw_rate_measurement,
    zero_rate_measurement,
    zero_rate_noise,
)
from robovac_localization.wheel_odometry import (
    ImuDeadReckoning,
    WheelOdometry,
    integrate_arc,
)

CFG = LocalizationConfig()
HELD = [SG, KW, SW]             # the sensors' constants: no process noise
FREE = [i for i in range(DIM_X) if i not in HELD]


def _state(x=0.0, y=0.0, th=0.0, v=0.0, w=0.0, bg=0.0, sg=0.0, kw=0.0, s_win=0.0, d_w=0.0,
           sw=0.0):
    out = np.zeros(DIM_X)
    out[[X, Y, TH, V, W, BG, SG, KW, S_WIN, D_W, SW]] = [x, y, th, v, w, bg, sg, kw, s_win,
                                                         d_w, sw]
    return out


# ----------------------------------------------------------------------------- motion

def test_state_layout():
    assert DIM_X == 16
    assert (X, Y, TH, V, W, BG, SG, KW, S_WIN, D_W, BA, SW, FX, FY, HX, HY) == tuple(range(16))


def test_motion_matches_eqs_3_15_to_3_19_by_hand():
    x = _state(1.0, 2.0, 0.3, 0.5, 0.2)
    out = motion(x, 0.1)
    # heading used for the position is theta + omega dt = 0.32 (eqs 3.15-3.16)
    assert out[X] == pytest.approx(1.0 + 0.5 * 0.1 * math.cos(0.32), abs=1e-15)
    assert out[Y] == pytest.approx(2.0 + 0.5 * 0.1 * math.sin(0.32), abs=1e-15)
    assert out[TH] == pytest.approx(0.32, abs=1e-15)                 # eq 3.17
    assert out[V] == 0.5 and out[W] == 0.2                          # eqs 3.18-3.19
    assert np.array_equal(x, _state(1.0, 2.0, 0.3, 0.5, 0.2))       # input untouched
    # hand numbers: cos 0.32 = 0.9492354, sin 0.32 = 0.3145666
    assert out[X] == pytest.approx(1.0474618, abs=1e-7)
    assert out[Y] == pytest.approx(2.0157283, abs=1e-7)


def test_motion_accel_input_eq_3_21_advances_v_but_not_this_steps_position():
    x = _state(v=0.2)
    out = motion(x, 0.05, accel_x=1.0)
    assert out[V] == pytest.approx(0.25)
    assert out[X] == pytest.approx(0.2 * 0.05)                     # uses v_{t-1}
    assert out[Y] == 0.0 and out[TH] == 0.0
    assert out[S_WIN] == pytest.approx(0.2 * 0.05)                 # so does the window


def test_motion_wraps_heading():
    out = motion(_state(th=3.1, v=1.0, w=1.0), 0.1)
    assert out[TH] == pytest.approx(3.2 - 2 * math.pi)
    assert out[X] == pytest.approx(0.1 * math.cos(3.2))
    assert out[Y] == pytest.approx(0.1 * math.sin(3.2))
    assert np.all(np.abs(wrap(np.linspace(-20, 20, 401))) <= math.pi)
    assert np.allclose(np.cos(wrap(np.linspace(-20, 20, 401))), np.cos(np.linspace(-20, 20, 401)))


def test_motion_accumulates_the_window_and_the_wheels_heading_error():
    """s_win integrates v dt; d_w integrates k_w v dt (signed: reversing undoes it) and
    s_w omega dt (the wheels' turn-scale error: a spin back undoes it too); the sensors'
    constants and the bias stay as they are."""
    x = _state(th=0.3, v=0.5, w=0.4, bg=0.01, sg=0.02, kw=0.03, s_win=0.1, d_w=0.01)
    out = motion(x, 0.1)
    assert out[S_WIN] == pytest.approx(0.1 + 0.5 * 0.1)
    assert out[D_W] == pytest.approx(0.01 + 0.03 * 0.5 * 0.1)
    assert np.array_equal(out[[BG, SG, KW, SW]], x[[BG, SG, KW, SW]])
    back = motion(_state(v=-0.5, kw=0.03, s_win=0.1, d_w=0.01), 0.1)
    assert back[S_WIN] == pytest.approx(0.05) and back[D_W] == pytest.approx(0.01 - 0.0015)
    spin = motion(_state(w=2.0, kw=0.03, d_w=0.01), 0.1)          # on the spot: no travel
    assert spin[S_WIN] == 0.0 and spin[D_W] == 0.01
    # wheels that read 0.5 % short on turns: d_w gains s_w of every radian turned
    spin = motion(_state(w=2.0, kw=0.03, sw=-0.005, d_w=0.01), 0.1)
    assert spin[S_WIN] == 0.0 and spin[D_W] == pytest.approx(0.01 - 0.005 * 0.2)
    back = motion(_state(w=-2.0, sw=-0.005, d_w=spin[D_W]), 0.1)
    assert back[D_W] == pytest.approx(0.01)
    both = motion(_state(v=0.5, w=0.4, kw=0.03, sw=0.01), 0.1)      # an arc: both add up
    assert both[D_W] == pytest.approx((0.03 * 0.5 + 0.01 * 0.4) * 0.1)
    # over many steps: d_w = k_w * distance, s_win = distance
    x = _state(v=0.25, kw=0.02)
    for _ in range(80):
        x = motion(x, 0.05)
    assert x[S_WIN] == pytest.approx(1.0) and x[D_W] == pytest.approx(0.02)


# ----------------------------------------------------------------------------- measurements

def test_yaw_rate_measurement_is_scaled_omega_plus_bias_eq_3_22():
    assert np.allclose(yaw_rate_measurement(_state(w=0.2, bg=0.01)), [0.21])
    assert np.allclose(yaw_rate_measurement(_state(w=0.2, bg=0.01, sg=0.02)), [1.02 * 0.2 + 0.01])
    assert np.allclose(yaw_rate_measurement(_state(w=-1.5, bg=0.01, sg=0.02)),
                       [-1.02 * 1.5 + 0.01])
    # standing still the scale is invisible: only the bias is read
    assert np.allclose(yaw_rate_measurement(_state(bg=-0.003, sg=0.5)), [-0.003])
    assert yaw_rate_measurement(_state(w=0.2)).shape == (1,)


def test_plain_velocity_measurement_is_v_and_omega():
    x = _state(1.0, 2.0, 0.3, 0.5, 0.2, bg=0.01, sg=0.02, kw=0.03, s_win=0.4, d_w=0.1)
    assert np.array_equal(plain_velocity_measurement(x), [0.5, 0.2])


def test_wheel_measurement_is_the_windows_mean_speed_and_the_wheels_heading():
    x = _state(th=0.3, v=0.5, w=0.4, s_win=0.1, d_w=0.02, kw=0.03, sg=0.02, bg=0.01)
    assert np.allclose(wheel_measurement(x, 0.25), [0.4, 0.32])
    # the speed is the window's mean, not v (the encoders do not see v at the end)
    fast = x.copy()
    fast[V] = 9.0
    assert np.allclose(wheel_measurement(fast, 0.25), [0.4, 0.32])
    assert wheel_measurement(x, 0.5)[0] == pytest.approx(0.2)
    # lead_s: the heading omega lead_s ahead, the speed untouched
    z = wheel_measurement(x, 0.25, lead_s=0.025)
    assert z[0] == pytest.approx(0.4) and z[1] == pytest.approx(0.3 + 0.4 * 0.025 + 0.02)
    # it wraps across pi like the heading does, with d_w and with the lead
    assert wheel_measurement(_state(th=math.pi - 0.01, d_w=0.02), 0.25)[1] == \
        pytest.approx(-math.pi + 0.01)
    assert wheel_measurement(_state(th=math.pi - 0.01, w=1.0), 0.25, lead_s=0.025)[1] == \
        pytest.approx(-math.pi + 0.015)
    assert wheel_measurement(_state(th=-math.pi + 0.01, d_w=-0.03), 0.25)[1] == \
        pytest.approx(math.pi - 0.02)
    assert -math.pi < wheel_measurement(_state(th=math.pi, d_w=2 * math.pi), 0.25)[1] <= math.pi


def test_wheel_measurement_mean_and_residual_wrap_the_heading_only():
    sigmas = np.array([[1.0, math.pi - 0.01], [3.0, -math.pi + 0.01]])
    m = wheel_measurement_mean(sigmas, np.array([0.5, 0.5]))
    assert m[0] == pytest.approx(2.0) and abs(wrap(m[1] - math.pi)) < 1e-12
    m = wheel_measurement_mean(sigmas, np.array([0.75, 0.25]))
    assert m[0] == pytest.approx(1.5) and m[1] == pytest.approx(math.pi - 0.005, abs=1e-6)
    assert abs(np.dot([0.75, 0.25], sigmas[:, 1]) - m[1]) > 1.0      # a plain mean fails
    a, b = np.array([7.0, math.pi - 0.01]), np.array([0.5, -math.pi + 0.01])
    assert np.allclose(wheel_residual(a, b), [6.5, -0.02])
    assert np.allclose(wheel_residual(b, a), [-6.5, 0.02])
    assert np.array_equal(a, [7.0, math.pi - 0.01])                  # inputs untouched
    speeds = np.array([[40.0, 0.0], [0.0, 0.0]])                     # speeds never wrap
    assert wheel_residual(speeds[0], speeds[1])[0] == 40.0


def test_restart_window_zeroes_the_accumulator_exactly_and_uncorrelated():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(DIM_X, DIM_X))
    p = a @ a.T / DIM_X + 0.1 * np.eye(DIM_X)
    p[S_WIN, :] *= 3.0                                           # strongly correlated
    p[:, S_WIN] *= 3.0
    x = rng.normal(size=DIM_X)
    x0, p0 = x.copy(), p.copy()
    x1, p1 = restart_window(x, p)
    rest = [i for i in range(DIM_X) if i != S_WIN]
    assert x1[S_WIN] == 0.0 and np.array_equal(x1[rest], x[rest])
    assert p1[S_WIN, S_WIN] == 1e-12
    assert np.all(p1[S_WIN, rest] == 0.0) and np.all(p1[rest, S_WIN] == 0.0)
    assert np.array_equal(p1[np.ix_(rest, rest)], p[np.ix_(rest, rest)])
    _assert_spd(p1)
    assert np.array_equal(x, x0) and np.array_equal(p, p0)       # inputs untouched
    # a window already restarted restarts to the same
    x2, p2 = restart_window(x1, p1)
    assert np.array_equal(x2, x1) and np.array_equal(p2, p1)


def test_initial_covariance_is_the_dock_and_the_priors_of_the_constants():
    p = initial_covariance(CFG)
    _assert_spd(p)
    assert np.array_equal(p, np.diag(np.diag(p)))
    assert p[BG, BG] == CFG.gyro_bias_init_std ** 2
    assert p[SG, SG] == CFG.gyro_scale_std ** 2 and p[KW, KW] == CFG.wheel_curvature_std ** 2
    assert p[SW, SW] == CFG.wheel_turn_scale_std ** 2
    assert p[S_WIN, S_WIN] <= 1e-12 and p[D_W, D_W] <= 1e-12      # known at the dock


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
    # the heading of one tick on one wheel: tick_m / l = 0.0468 rad
    assert wheel_heading(tick, 0.0, CFG) == pytest.approx(-CFG.tick_m / CFG.wheel_base_m)
    assert wheel_heading(0.0, tick, CFG) == pytest.approx(0.0467897, abs=1e-7)


def test_wheel_velocities_of_a_spin_in_place():
    v, w = wheel_velocities(-1.0, 1.0, 0.5, CFG)
    assert v == 0.0
    assert w == pytest.approx(2 * 1.0 * CFG.wheel_radius_m / 0.5 / CFG.wheel_base_m)


def test_wheel_heading_is_eq_3_27_integrated():
    assert wheel_heading(-1.0, 1.0, CFG) == pytest.approx(2 * CFG.wheel_radius_m / CFG.wheel_base_m)
    assert wheel_heading(3.0, 3.0, CFG) == 0.0                      # straight: no heading
    rng = np.random.default_rng(4)
    for dl, dr, dt in rng.uniform([-5, -5, 0.01], [5, 5, 2.0], size=(20, 3)):
        w = wheel_velocities(dl, dr, dt, CFG)[1]
        assert wheel_heading(dl, dr, CFG) == pytest.approx(w * dt)
    # additive: the heading since the start is the sum of the windows'
    assert wheel_heading(1.0 + 2.0, 0.5 - 1.0, CFG) == \
        pytest.approx(wheel_heading(1.0, 0.5, CFG) + wheel_heading(2.0, -1.0, CFG))


def _assert_spd(m, shapes=((DIM_X, DIM_X), (2, 2))):
    assert m.shape in shapes
    assert np.array_equal(m, m.T)
    np.linalg.cholesky(m)
    assert np.all(np.linalg.eigvalsh(m) > 0)


@pytest.mark.parametrize('dt', [1e-3, 0.05, 0.25, 1.0])
def test_noise_matrices_are_spd(dt):
    """Q is positive definite on every state but the two constants of the sensors (gyro
    scale, wheel curvature), which have no process noise at all."""
    moving = _state(v=0.3, w=-1.0)
    for q in (process_noise(CFG, dt), fast_process_noise(CFG, dt),
              process_noise(CFG, dt, moving), fast_process_noise(CFG, dt, moving)):
        assert q.shape == (DIM_X, DIM_X) and np.array_equal(q, q.T)
        assert np.all(q[HELD] == 0.0) and np.all(q[:, HELD] == 0.0)
        _assert_spd(q[np.ix_(FREE, FREE)], shapes=[(len(FREE), len(FREE))])
    for r in (wheel_noise(CFG, dt), wheel_velocity_noise(CFG, dt)):
        _assert_spd(r)
    assert fast_process_noise(CFG, dt)[V, V] > process_noise(CFG, dt)[V, V]
    assert wheel_noise(CFG, dt)[0, 0] > wheel_noise(CFG, 2 * dt)[0, 0]   # quantization / dt
    assert wheel_velocity_noise(CFG, dt)[1, 1] > wheel_velocity_noise(CFG, 2 * dt)[1, 1]
    assert wheel_noise(CFG, dt)[1, 1] == wheel_noise(CFG, 2 * dt)[1, 1]  # a heading, not a rate


def test_wheel_heading_error_grows_with_travel_and_turning_not_standing_still():
    dt = 0.05
    base = process_noise(CFG, dt)
    still = process_noise(CFG, dt, _state())
    assert 0.0 < still[D_W, D_W] <= 1e-12 and np.array_equal(still, base)
    slip_m, slip_rad = CFG.wheel_slip_per_sqrt_m ** 2, CFG.wheel_turn_slip_per_sqrt_rad ** 2

    def q_dw(**kw):
        return process_noise(CFG, dt, _state(**kw))[D_W, D_W] - still[D_W, D_W]

    assert q_dw(v=0.2) == pytest.approx(slip_m * 0.2 * dt)
    assert q_dw(v=0.4) == pytest.approx(2 * q_dw(v=0.2)) and q_dw(v=-0.2) == q_dw(v=0.2)
    assert q_dw(w=1.0) == pytest.approx(slip_rad * 1.0 * dt)
    assert q_dw(w=-2.0) == pytest.approx(2 * q_dw(w=1.0))
    assert q_dw(v=0.2, w=1.0) == pytest.approx(q_dw(v=0.2) + q_dw(w=1.0))
    assert q_dw(v=0.2) > 1e4 * still[D_W, D_W]
    # per metre and per radian whatever the speed: 1 m at 0.2 m/s adds slip_m, 1 rad slip_rad
    assert 100 * q_dw(v=0.2) == pytest.approx(slip_m)
    assert 20 * q_dw(w=1.0) == pytest.approx(slip_rad)
    # only d_w's variance depends on the motion (bias, scale, the rest do not)
    moving = process_noise(CFG, dt, _state(v=0.3, w=-1.0, bg=0.1, sg=0.1, kw=0.1))
    diff = moving - base
    diff[D_W, D_W] = 0.0
    assert np.all(diff == 0.0)
    fast = fast_process_noise(CFG, dt, _state(v=0.3, w=-1.0)) - fast_process_noise(CFG, dt)
    assert fast[D_W, D_W] == pytest.approx(slip_m * 0.3 * dt + slip_rad * 1.0 * dt)


def test_wheel_noise_is_the_quantization_of_the_window_speed_and_the_heading():
    dt = 0.25
    per_wheel = (CFG.tick_m / dt) ** 2 / 6.0 + CFG.wheel_speed_noise_std ** 2
    heading = 2.0 * CFG.tick_m ** 2 / 12.0 / CFG.wheel_base_m ** 2
    r = wheel_noise(CFG, dt)
    assert np.allclose(r, np.diag([per_wheel / 2.0, heading]))
    assert r[0, 1] == r[1, 0] == 0.0
    # hand numbers: 3.612e-4 (m/s)^2 and 3.649e-4 rad^2 (0.0191 rad, about a degree)
    assert r[0, 0] == pytest.approx(3.612035e-4, rel=1e-6)
    assert math.sqrt(r[1, 1]) == pytest.approx(0.0191018, abs=1e-7)
    rng = np.random.default_rng(0)
    n = 200_000
    # the speed's quantization: a difference of two independent uniform(-tick/2, tick/2)
    # errors has variance tick^2 / 6
    e = (rng.uniform(-0.5, 0.5, n) - rng.uniform(-0.5, 0.5, n)) * CFG.tick_m / dt
    assert np.var(e) == pytest.approx((CFG.tick_m / dt) ** 2 / 6.0, rel=0.02)
    # the heading's: each wheel's angle since the start is quantized once (floored by the
    # encoder, as the Localizer's samples are): tick^2 / 12 per wheel, through eq 3.27
    tick = 2 * math.pi / CFG.encoder_counts_per_rev
    left, right = rng.uniform(-200.0, 200.0, (2, n))
    q_left, q_right = np.floor(left / tick) * tick, np.floor(right / tick) * tick
    e_wheel = q_left - left
    assert np.var(e_wheel * CFG.wheel_radius_m) == pytest.approx(CFG.tick_m ** 2 / 12.0, rel=0.02)
    e = wheel_heading(q_left, q_right, CFG) - wheel_heading(left, right, CFG)
    assert np.var(e) == pytest.approx(r[1, 1], rel=0.02)
    assert abs(np.mean(e)) < 0.01 * math.sqrt(r[1, 1])     # the floors' offsets cancel


def test_wheel_velocity_noise_propagates_per_wheel_variance_through_eqs_3_26_3_27():
    dt = 0.25
    per_wheel = (CFG.tick_m / dt) ** 2 / 6.0 + CFG.wheel_speed_noise_std ** 2
    j = np.array([[0.5, 0.5], [-1.0 / CFG.wheel_base_m, 1.0 / CFG.wheel_base_m]])
    assert np.allclose(wheel_velocity_noise(CFG, dt), j @ (per_wheel * np.eye(2)) @ j.T)
    # the same speed variance as the wheel measurement's
    assert wheel_velocity_noise(CFG, dt)[0, 0] == pytest.approx(wheel_noise(CFG, dt)[0, 0])


# ----------------------------------------------------------------------------- config

def test_default_config_is_the_seeds():
    assert CFG.fast_rate_hz == 20.0 and CFG.slow_rate_hz == 4.0
    assert CFG.fast_steps_per_slow == 5
    assert CFG.tick_m == pytest.approx(2 * math.pi * 0.035 / 20)


@pytest.mark.parametrize('field, value', [
    ('fast_rate_hz', -20.0), ('slow_rate_hz', 0.0), ('wheel_base_m', -0.1),
    ('wheel_radius_m', math.nan), ('gyro_noise_std', math.inf), ('accel_noise_std', -1.0),
    ('process_accel_std', 0.0), ('wheel_speed_noise_std', -0.02), ('alpha', 0.0),
    ('gyro_scale_std', 0.0), ('wheel_curvature_std', -0.05), ('wheel_slip_per_sqrt_m', math.nan),
    ('wheel_turn_slip_per_sqrt_rad', math.inf), ('wheel_turn_scale_std', 0.0),
    ('standstill_s', 0.0), ('standstill_yaw_rate_std', -0.001),
    ('standstill_gyro_gate', -0.01), ('standstill_gyro_gate', math.inf),
    ('mahalanobis_gate', -1.0), ('mahalanobis_gate', math.nan),
    ('heading_repeat_band', -1.0), ('heading_repeat_band', math.inf),
    ('encoder_counts_per_rev', 0),
])
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(LocalizationConfigError, match=field):
        LocalizationConfig(**{field: value})


@pytest.mark.parametrize('fast, slow', [(20.0, 3.0), (10.0, 4.0), (4.0, 20.0)])
def test_config_rejects_a_non_integer_rate_ratio(fast, slow):
    with pytest.raises(LocalizationConfigError, match=r'fast_rate_hz / slow_rate_hz'):
        LocalizationConfig(fast_rate_hz=fast, slow_rate_hz=slow)


def test_zero_rate_measurement_is_omega_alone():
    """Standing still measures omega = 0: not v (the accelerometer's offset standing
    level is not its offset once the body rocks), not the bias (the gyro reads that)."""
    assert np.array_equal(zero_rate_measurement(_state(v=0.3, w=0.02, bg=0.01)), [0.02])
    assert zero_rate_noise(CFG).shape == (1, 1)
    assert zero_rate_noise(CFG)[0, 0] == CFG.standstill_yaw_rate_std ** 2
    assert LocalizationConfig(standstill_gyro_gate=0.0).standstill_gyro_gate == 0.0  # off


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
    expect = np.zeros(DIM_X)
    expect[X] = expect[V] = 10.0 * CFG.wheel_radius_m
    assert np.allclose(odo.state, expect)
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


# ----------------------------------------------------------------------------- magnetometer

def test_mag_measurement_turns_the_field_into_the_body_frame_plus_hard_iron():
    x = np.zeros(DIM_X)
    x[FX], x[FY], x[HX], x[HY] = 13.0, 2.0, 5.0, -4.0
    assert mag_measurement(x) == pytest.approx([18.0, -2.0])
    x[TH] = math.pi / 2                  # facing +y: the field's +x lies to the right
    assert mag_measurement(x) == pytest.approx([2.0 + 5.0, -13.0 - 4.0])
    # turning on the spot the reading turns by minus the body's rotation about h
    a, b = x.copy(), x.copy()
    a[TH], b[TH] = 0.3, 1.1
    da, db = mag_measurement(a) - [5.0, -4.0], mag_measurement(b) - [5.0, -4.0]
    turn = math.atan2(da[1], da[0]) - math.atan2(db[1], db[0])
    assert turn == pytest.approx(0.8)


def test_mag_jacobian_matches_finite_differences():
    rng = np.random.default_rng(4)
    for _ in range(20):
        x = rng.normal(size=DIM_X)
        x[FX:] *= 10.0
        j = mag_jacobian(x)
        for i in range(DIM_X):
            e = np.zeros(DIM_X)
            e[i] = 1e-6
            num = (mag_measurement(x + e) - mag_measurement(x - e)) / 2e-6
            assert j[:, i] == pytest.approx(num, abs=1e-5)


def test_the_field_walks_with_the_distance_driven_not_with_time():
    cfg = LocalizationConfig()
    assert mag_field_walk(cfg, 0.0) == 0.0
    assert mag_field_walk(cfg, -0.5) == mag_field_walk(cfg, 0.5) == \
        pytest.approx(0.5 * cfg.mag_field_walk_ut ** 2)
    assert mag_field_decay(cfg, 0.0) == 1.0
    assert mag_field_decay(cfg, -1.5) == mag_field_decay(cfg, 1.5) == \
        pytest.approx(math.exp(-1.5 / cfg.mag_field_correlation_m))
    assert mag_field_decay(LocalizationConfig(mag_field_correlation_m=0.0), 9.0) == 1.0
    q = process_noise(cfg, 0.05, _state(0.0, 0.0, 0.0, 0.3, 0.0))
    assert q[FX, FX] == q[FY, FY] < 1e-6 and q[HX, HX] == q[HY, HY] < 1e-8
    p = initial_covariance(cfg)
    assert p[FX, FX] == cfg.mag_field_init_std_ut ** 2
    assert p[HX, HX] == cfg.mag_hard_iron_init_std_ut ** 2
    for bad in ({'use_magnetometer': 1}, {'mag_noise_std_ut': 0.0}, {'mag_gate': -1.0},
                {'mag_max_speed_m_s': math.nan}, {'mag_field_walk_ut': -1.0},
                {'mag_field_correlation_m': -1.0}, {'mag_field_correlation_m': math.inf}):
        with pytest.raises(LocalizationConfigError):
            LocalizationConfig(**bad)
