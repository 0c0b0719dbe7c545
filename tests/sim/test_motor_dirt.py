"""Motor and slip cores; dirt field, brush passes and the dirt detector."""
import math

import numpy as np
import pytest

from robovac_sim.dirt import (DirtConfig, DirtConfigError, DirtDetector, DirtField,
                              points_in_polygon)
from robovac_sim.motor import (DcMotor, MotorConfig, MotorConfigError, WheelSlip,
                               WheelSlipConfig, make_motor_pair)

# ----------------------------------------------------------------------------- motor


def test_motor_first_order_step_reaches_63_percent_at_tau():
    cfg = MotorConfig()
    m = DcMotor(cfg, 1.0)
    dt = 0.001
    for _ in range(round(cfg.time_constant_s / dt)):
        w = m.step(dt, 1.0)
    assert w == pytest.approx(cfg.free_speed_rad_s * (1 - math.exp(-1)), rel=1e-3)
    for _ in range(2000):
        w = m.step(dt, 1.0)
    assert w == pytest.approx(cfg.free_speed_rad_s, rel=1e-6)
    big = DcMotor(cfg, 1.0)
    assert big.step(cfg.time_constant_s, 1.0) == pytest.approx(w * (1 - math.exp(-1)))


def test_motor_gain_mismatch_ratio():
    cfg = MotorConfig(gain_mismatch=0.04)
    left, right = make_motor_pair(cfg)
    for _ in range(100):
        wl, wr = left.step(0.05, 0.6), right.step(0.05, 0.6)
    assert wr / wl == pytest.approx(1.02 / 0.98, rel=1e-6)
    assert right.max_torque_nm > left.max_torque_nm


def test_motor_deadband_clipping_and_nan():
    cfg = MotorConfig()
    m = DcMotor(cfg, 1.0)
    assert m.steady_state_speed(0.04) == 0.0 and m.steady_state_speed(-0.049) == 0.0
    assert m.steady_state_speed(0.06) > 0.0 and m.steady_state_speed(-0.06) < 0.0
    assert m.steady_state_speed(5.0) == pytest.approx(cfg.free_speed_rad_s)
    assert m.steady_state_speed(-1.0) == pytest.approx(-cfg.free_speed_rad_s)
    assert m.steady_state_speed(float('nan')) == 0.0
    for _ in range(100):
        m.step(0.05, 0.03)
    assert m.speed_rad_s == 0.0


def test_motor_bad_config_raises():
    for kwargs in (dict(time_constant_s=0.0), dict(deadband_duty=1.0), dict(gain_mismatch=2.0)):
        with pytest.raises(MotorConfigError):
            MotorConfig(**kwargs)
    with pytest.raises(ValueError):
        DcMotor(MotorConfig(), gain=0.0)


def test_motor_wheel_slip_factor_statistics():
    slip = WheelSlip(WheelSlipConfig(slip_std=0.02), np.random.default_rng(0))
    f = np.array([slip.factor() for _ in range(20000)])
    assert f.std() == pytest.approx(0.02, rel=0.05)
    assert f.mean() == pytest.approx(1.0, abs=0.001)
    assert slip.apply(0.0) == 0.0


# ----------------------------------------------------------------------------- dirt

L_SHAPE = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float)
SQUARE = np.array([[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]], float)
W, D = 0.24, 0.04


def test_dirt_point_in_polygon():
    pts = np.array([[0.5, 0.5], [1.5, 1.5], [1.5, 0.5], [0.5, 1.5], [-0.1, 0.5], [2.1, 0.5]])
    np.testing.assert_array_equal(points_in_polygon(pts, L_SHAPE),
                                  [True, False, True, True, False, False])


def test_dirt_spreads_uniformly_inside_polygons():
    field = DirtField([(L_SHAPE, 30000), (SQUARE + 5, 100)], np.random.default_rng(1))
    assert field.total == 30100 and field.remaining == 30100 and field.removed == 0
    pts = field.positions[field.patch_ids == 0]
    assert np.all(points_in_polygon(pts, L_SHAPE))
    # The three unit squares of the L each hold a third.
    cells = np.floor(pts).astype(int)
    for cell in ((0, 0), (1, 0), (0, 1)):
        frac = np.mean(np.all(cells == cell, axis=1))
        assert frac == pytest.approx(1 / 3, abs=0.015)
    assert np.mean(pts[:, 0] % 1 < 0.5) == pytest.approx(0.5, abs=0.015)
    assert field.remaining_in_patch(1) == 100


def _drive(field, x0, x1, y=0.0, steps=100, vacuum=True, yaw=0.0):
    picked = 0
    for x in np.linspace(x0, x1, steps):
        picked += field.update((x, y), yaw, W, D, vacuum)
    return picked


def test_dirt_one_pass_picks_efficiency_fraction():
    field = DirtField([(SQUARE, 5000)], np.random.default_rng(2),
                      DirtConfig(pickup_efficiency=0.6))
    picked = _drive(field, -0.5, 0.5)
    assert picked / 5000 == pytest.approx(0.6, abs=0.03)
    assert field.removed == picked and field.remaining == 5000 - picked


def test_dirt_repeated_passes_pick_more():
    field = DirtField([(SQUARE, 5000)], np.random.default_rng(3))
    fracs = []
    for k in range(3):
        _drive(field, -0.5, 0.5) if k % 2 == 0 else _drive(field, 0.5, -0.5)
        fracs.append(field.removed / 5000)
    for k, f in enumerate(fracs, start=1):
        assert f == pytest.approx(1 - 0.4 ** k, abs=0.03)


def test_dirt_staying_still_does_not_keep_picking():
    field = DirtField([(SQUARE, 5000)], np.random.default_rng(4))
    first = field.update((0.0, 0.0), 0.0, W, D, True)
    under = np.mean(np.abs(field.positions[:, 0]) <= D / 2)
    assert first / 5000 == pytest.approx(0.6 * under, abs=0.02)
    later = sum(field.update((0.0, 0.0), 0.0, W, D, True) for _ in range(200))
    assert later == 0


def test_dirt_vacuum_off_picks_nothing_and_fast_motion_is_swept():
    field = DirtField([(SQUARE, 5000)], np.random.default_rng(5))
    assert _drive(field, -0.5, 0.5, vacuum=False) == 0
    fast = DirtField([(SQUARE, 5000)], np.random.default_rng(6))
    fast.update((-0.5, 0.0), 0.0, W, D, True)
    picked = fast.update((0.5, 0.0), 0.0, W, D, True)        # 1 m in one update
    assert picked / 5000 == pytest.approx(0.6, abs=0.03)
    # The brush is across the heading: driving along y with yaw 0 cleans a 4 cm strip only.
    side = DirtField([(SQUARE, 5000)], np.random.default_rng(7))
    for y in np.linspace(-0.5, 0.5, 100):
        side.update((0.0, y), 0.0, W, D, True)
    assert side.removed / 5000 == pytest.approx(0.6 * D / 0.2, abs=0.03)


def test_dirt_detector_is_noisy_and_never_negative():
    cfg = DirtConfig(detect_noise_std=2.0, detect_rate_hz=10.0)
    det = DirtDetector(cfg, np.random.default_rng(8))
    assert det.window_s == pytest.approx(0.1)
    busy = np.array([det.rate(5, 0.1) for _ in range(20000)])
    assert busy.mean() == pytest.approx(50.0, abs=0.1)
    assert busy.std() == pytest.approx(2.0, rel=0.05)
    idle = np.array([det.rate(0, 0.1) for _ in range(2000)])
    assert np.all(idle >= 0.0) and idle.max() > 0.0


def test_dirt_bad_config_raises():
    with pytest.raises(DirtConfigError):
        DirtConfig(pickup_efficiency=1.5)
    with pytest.raises(ValueError):
        DirtField([(np.array([[0, 0], [1, 0]]), 10)], np.random.default_rng(0))
    with pytest.raises(ValueError):
        DirtField([(np.array([[0, 0], [1, 0], [2, 0]]), 10)], np.random.default_rng(0))
    with pytest.raises(ValueError):
        DirtField([(SQUARE, -1)], np.random.default_rng(0))
