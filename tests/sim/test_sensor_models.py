"""Sensor model cores against their parameters: sonar, IMU (+ calibration), encoders, cliff."""
import math

import numpy as np
import pytest

from robovac_sim.sensors.cliff import CliffConfig, CliffConfigError, CliffSensor
from robovac_sim.sensors.encoders import (EncoderConfig, EncoderConfigError, WheelEncoder,
                                          angular_speed_from_ticks, speed_from_ticks)
from robovac_sim.sensors.imu import (GRAVITY_M_S2, ImuCalibrationError, ImuCalibrator, ImuConfig,
                                     ImuConfigError, ImuModel)
from robovac_sim.sensors.sonar import SonarChain, SonarConfig, SonarConfigError, SonarModel

G = GRAVITY_M_S2
EXACT_SONAR = dict(noise_std_base_m=0.0, noise_std_per_m=0.0, outlier_prob=0.0,
                   quantization_m=0.0, late_echo_prob=0.0)


def rng(seed=0):
    return np.random.default_rng(seed)


# ----------------------------------------------------------------------------- sonar

def test_sonar_rays_fill_a_3d_cone():
    model = SonarModel(SonarConfig(), rng())
    dirs = model.ray_directions()
    assert dirs.shape == (25, 3) and model.n_rays == 25
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0)
    np.testing.assert_allclose(dirs[0], [1.0, 0.0, 0.0])
    polar = np.arccos(np.clip(dirs[:, 0], -1, 1))
    assert polar.max() == pytest.approx(0.5236 / 2, abs=1e-6)
    assert np.any(dirs[:, 2] > 0.1) and np.any(dirs[:, 2] < -0.1)     # up and down, not a fan
    assert np.any(dirs[:, 1] > 0.1) and np.any(dirs[:, 1] < -0.1)


def test_sonar_reports_nearest_return():
    model = SonarModel(SonarConfig(**EXACT_SONAR), rng())
    d = np.full(model.n_rays, np.inf)
    d[[0, 5, 17]] = [2.0, 1.234, 3.0]
    assert model.measure(d, np.ones(model.n_rays)) == pytest.approx(1.234)
    assert model.measure(np.full(model.n_rays, np.inf), np.ones(model.n_rays)) == math.inf
    d[5] = 0.01                                            # closer than min_range
    assert model.measure(d, np.ones(model.n_rays)) == pytest.approx(0.02)
    neg = SonarModel(SonarConfig(too_close_as_neg_inf=True, **EXACT_SONAR), rng())
    assert neg.measure(d, np.ones(model.n_rays)) == -math.inf
    d[:] = np.inf
    d[3] = 4.5                                             # beyond max range: nothing detected
    assert model.measure(d, np.ones(model.n_rays)) == math.inf
    with pytest.raises(SonarConfigError):
        model.measure(np.ones(3), np.ones(3))


def _cast_leg(dirs, leg_xy, radius, z_lo, z_hi):
    """Distances and |cos incidence| of rays from the origin against a vertical cylinder."""
    dist, cos = np.full(len(dirs), np.inf), np.zeros(len(dirs))
    c = np.asarray(leg_xy, float)
    for i, u in enumerate(dirs):
        h = u[:2]
        a = h @ h
        b = -2 * h @ c
        cc = c @ c - radius ** 2
        disc = b * b - 4 * a * cc
        if disc < 0:
            continue
        t = (-b - math.sqrt(disc)) / (2 * a)
        p = t * u
        if t > 0 and z_lo <= p[2] <= z_hi:
            n = np.append(p[:2] - c, 0.0) / radius
            dist[i], cos[i] = t, abs(u @ n)
    return dist, cos


def test_sonar_sees_thin_table_leg_off_axis_within_cone():
    model = SonarModel(SonarConfig(), rng(1))
    dirs = model.ray_directions()
    yaw = math.radians(10.0)
    leg = (math.cos(yaw), math.sin(yaw))                    # 1 m away, 10 deg off axis
    dist, cos = _cast_leg(dirs, leg, 0.02, -0.065, 0.7)
    assert dist[0] == math.inf                             # the axis ray alone would miss it
    readings = np.array([model.measure(dist, cos) for _ in range(500)])
    seen = np.isfinite(readings) & (np.abs(readings - 0.98) < 0.1)
    assert seen.mean() > 0.95
    # Outside the 15 deg half-cone it is not seen.
    yaw = math.radians(25.0)
    dist, cos = _cast_leg(dirs, (math.cos(yaw), math.sin(yaw)), 0.02, -0.065, 0.7)
    assert np.all(np.isinf(dist))
    assert model.measure(dist, cos) == math.inf or model.config.outlier_prob > 0


def _cast_wall(dirs, dist_axis, incidence_rad):
    """A vertical plane the axis hits at ``dist_axis`` with the given incidence angle."""
    n = np.array([-math.cos(incidence_rad), -math.sin(incidence_rad), 0.0])   # faces the sensor
    p0 = np.array([dist_axis, 0.0, 0.0])
    denom = dirs @ n
    with np.errstate(divide='ignore'):
        t = (p0 @ n) / denom
    t = np.where((denom < 0) & (t > 0), t, np.inf)
    return t, np.abs(denom)


def test_sonar_misses_wall_at_grazing_incidence_mostly():
    model = SonarModel(SonarConfig(), rng(2))
    dirs = model.ray_directions()
    dist, cos = _cast_wall(dirs, 1.5, math.radians(80.0))   # every ray > 60 deg incidence
    assert np.all(cos[np.isfinite(dist)] < math.cos(1.05))
    readings = np.array([model.measure(dist, cos) for _ in range(4000)])
    true_nearest = dist[np.isfinite(dist) & (cos >= math.cos(1.30))].min()
    correct = np.abs(readings - true_nearest) < 0.05
    assert correct.mean() < 0.15                            # ~ 1 - grazing_miss_prob
    assert np.isinf(readings).mean() > 0.5
    late = np.isfinite(readings) & (readings > true_nearest * 1.15)
    assert late.mean() > 0.1                                # multipath: longer than truth
    # Head-on the same wall is always seen.
    dist, cos = _cast_wall(dirs, 1.5, 0.0)
    readings = np.array([model.measure(dist, cos) for _ in range(500)])
    assert (np.abs(readings - 1.5) < 0.1).mean() > 0.97


def test_sonar_floor_below_level_sensor_is_silent():
    model = SonarModel(SonarConfig(), rng(3))
    dirs = model.ray_directions()
    h = 0.065                                               # mount height
    down = dirs[:, 2] < 0
    dist = np.where(down, h / np.maximum(-dirs[:, 2], 1e-9), np.inf)
    cos = np.abs(dirs[:, 2])
    readings = [model.measure(dist, cos) for _ in range(500)]
    assert np.mean(np.isinf(readings)) > 0.97


def test_sonar_noise_grows_with_range():
    cfg = SonarConfig(outlier_prob=0.0, quantization_m=0.0)
    model = SonarModel(cfg, rng(4))
    for r in (0.5, 3.0):
        d = np.full(model.n_rays, np.inf)
        d[0] = r
        x = np.array([model.measure(d, np.ones(model.n_rays)) for _ in range(20000)])
        expected = cfg.noise_std_base_m + cfg.noise_std_per_m * r
        assert np.std(x) == pytest.approx(expected, rel=0.05)
        assert np.mean(x) == pytest.approx(r, abs=4 * expected / math.sqrt(len(x)))


def test_sonar_quantization_and_outliers():
    cfg = SonarConfig(outlier_prob=0.05)
    model = SonarModel(cfg, rng(5))
    d = np.full(model.n_rays, np.inf)
    d[0] = 1.0
    x = np.array([model.measure(d, np.ones(model.n_rays)) for _ in range(20000)])
    steps = x / cfg.quantization_m
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    assert np.all((x >= cfg.min_range) & (x <= cfg.max_range))
    far = np.abs(x - 1.0) > 0.2
    assert far.mean() == pytest.approx(0.05 * (1 - 0.4 / 3.98), abs=0.01)


def test_sonar_chain_fires_one_at_a_time_in_order():
    chain = SonarChain(('left', 'center', 'right'), period_s=0.05)
    fired = []
    for k in range(60):                                    # 100 Hz ticks for 0.6 s
        name = chain.fire(k * 0.01)
        if name is not None:
            fired.append((k, name))
    assert [n for _, n in fired[:6]] == ['left', 'center', 'right'] * 2
    assert len(fired) == 12
    assert all(b - a == 5 for (a, _), (b, _) in zip(fired, fired[1:]))
    assert chain.name_for_tick(4) == 'center'
    slow = SonarChain(period_s=0.05)                       # caller slower than the chain
    assert [slow.fire(t) for t in (0.0, 0.2, 0.4)] == ['left', 'center', 'right']
    with pytest.raises(SonarConfigError):
        SonarChain(('a', 'a'), 0.05)


@pytest.mark.parametrize('kwargs', [dict(field_of_view=0.0), dict(min_range=5.0),
                                    dict(grazing_miss_prob=1.5), dict(n_rings=-1),
                                    dict(late_echo_scale_min=0.5)])
def test_sonar_bad_config_raises(kwargs):
    with pytest.raises(ValueError):
        SonarConfig(**kwargs)


# ----------------------------------------------------------------------------- imu

QUIET = dict(gyro_bias_std=0.0, gyro_bias_walk=0.0, gyro_scale_std=0.0, accel_bias_std=0.0,
             accel_bias_walk=0.0, accel_scale_std=0.0, mounting_tilt_std_rad=0.0,
             mag_hard_iron_std_t=0.0, mag_disturbance_std_t=0.0)
REST_A, REST_W = np.array([0.0, 0.0, G]), np.zeros(3)


def test_imu_white_noise_matches_parameters():
    cfg = ImuConfig(**QUIET)
    imu = ImuModel(cfg, rng(10))
    s = [imu.sample(0.01, REST_A, REST_W, 0.3, (1.0, 2.0)) for _ in range(20000)]
    a = np.array([x.accel for x in s])
    w = np.array([x.gyro for x in s])
    m = np.array([x.mag for x in s])
    np.testing.assert_allclose(a.std(axis=0), cfg.accel_noise_std, rtol=0.05)
    np.testing.assert_allclose(w.std(axis=0), cfg.gyro_noise_std, rtol=0.05)
    np.testing.assert_allclose(m.std(axis=0), cfg.mag_noise_std_t, rtol=0.05)
    np.testing.assert_allclose(a.mean(axis=0), [0, 0, G], atol=0.002)   # specific force: +g up
    np.testing.assert_allclose(w.mean(axis=0), 0.0, atol=1e-4)


def test_imu_turn_on_bias_statistics():
    cfg = ImuConfig()
    r = rng(11)
    models = [ImuModel(cfg, r) for _ in range(4000)]
    gb = np.array([m.gyro_bias for m in models])
    ab = np.array([m.accel_bias for m in models])
    assert gb.std() == pytest.approx(cfg.gyro_bias_std, rel=0.05)
    assert ab.std() == pytest.approx(cfg.accel_bias_std, rel=0.05)
    assert abs(gb.mean()) < 3 * cfg.gyro_bias_std / math.sqrt(gb.size)
    # One robot's mean raw reading at rest is off by its bias (+ gravity leak on accel).
    imu = ImuModel(cfg, rng(12))
    w = np.mean([imu.sample(0.01, REST_A, REST_W, 0.0, (0, 0)).gyro for _ in range(2000)], axis=0)
    np.testing.assert_allclose(w, imu.gyro_bias, atol=0.002)


def test_imu_bias_random_walk_variance_grows_linearly():
    cfg = ImuConfig(**{**QUIET, 'gyro_bias_walk': 1e-3, 'accel_bias_walk': 5e-3})
    r = rng(13)
    models = [ImuModel(cfg, r) for _ in range(2000)]
    dt, var_g, var_a = 0.1, {}, {}
    for step in range(1, 101):
        for m in models:
            m.sample(dt, REST_A, REST_W, 0.0, (0, 0))
        if step in (25, 50, 100):
            var_g[step * dt] = np.var([m.gyro_bias for m in models])
            var_a[step * dt] = np.var([m.accel_bias for m in models])
    for t in var_g:
        assert var_g[t] == pytest.approx(cfg.gyro_bias_walk ** 2 * t, rel=0.1)
        assert var_a[t] == pytest.approx(cfg.accel_bias_walk ** 2 * t, rel=0.1)


def test_imu_mounting_tilt_leaks_gravity_into_xy():
    cfg = ImuConfig(**{**QUIET, 'mounting_tilt_std_rad': 0.02})
    r = rng(14)
    leak = np.array([ImuModel(cfg, r).sample(0.01, REST_A, REST_W, 0.0, (0, 0)).accel[:2]
                     for _ in range(3000)])
    assert leak.std() == pytest.approx(G * 0.02, rel=0.1)


def test_imu_magnetometer_heading_and_indoor_distortion():
    cfg = ImuConfig(**QUIET)
    imu = ImuModel(cfg, rng(15))
    earth = np.array(cfg.mag_field_world_t)
    north = math.atan2(earth[1], earth[0])
    for yaw in (0.0, 1.0, -2.5):
        m = np.mean([imu.sample(0.01, REST_A, REST_W, yaw, (0, 0)).mag for _ in range(200)],
                    axis=0)
        heading_err = math.atan2(m[1], m[0]) - (north - yaw)
        assert abs(math.remainder(heading_err, 2 * math.pi)) < math.radians(1.0)
    # Indoors the field is distorted, smoothly, by ~mag_disturbance_std_t per axis.
    cfg = ImuConfig(**{**QUIET, 'mag_disturbance_std_t': 5e-6, 'mag_noise_std_t': 0.0})
    r = rng(16)
    dev, jump, errs = [], [], []
    for _ in range(50):
        imu = ImuModel(cfg, r)
        for xy in r.uniform(-10, 10, size=(20, 2)):
            m0 = imu.sample(0.01, REST_A, REST_W, 0.0, xy).mag
            m1 = imu.sample(0.01, REST_A, REST_W, 0.0, xy + [0.01, 0.0]).mag
            dev.append(m0 - earth)
            jump.append(np.linalg.norm(m1 - m0))
            errs.append(math.remainder(math.atan2(m0[1], m0[0]) - north, 2 * math.pi))
    assert np.std(dev) == pytest.approx(5e-6, rel=0.15)
    assert np.median(jump) < 2e-7                           # smooth over a centimetre
    assert np.degrees(np.std(errs)) > 5.0                   # a magnetometer heading is unreliable


def test_imu_calibration_recovers_bias_after_3s_and_30_samples():
    cfg = ImuConfig()
    imu = ImuModel(cfg, rng(20))
    cal = ImuCalibrator()
    t = 0.0
    while not cal.add(t, imu.sample(0.1, REST_A, REST_W, 0.0, (0, 0))):
        t += 0.1
        assert t < 10.0
    assert cal.n_samples >= 30 and cal.elapsed_s >= 3.0 - 1e-9
    b = cal.bias()
    np.testing.assert_allclose(b.gyro, imu.gyro_bias, atol=0.004)
    raw = [imu.sample(0.01, REST_A, REST_W, 0.0, (0, 0)) for _ in range(500)]
    fixed = np.array([cal.apply(s).accel for s in raw])
    raw_a = np.array([s.accel for s in raw])
    np.testing.assert_allclose(fixed.mean(axis=0), [0, 0, G], atol=0.05)
    np.testing.assert_allclose(np.mean([cal.apply(s).gyro for s in raw], axis=0), 0, atol=0.004)
    assert np.abs(raw_a.mean(axis=0) - [0, 0, G]).max() > 0.05   # there was something to remove


def test_imu_calibration_refuses_too_few_samples_or_too_short():
    imu = ImuModel(ImuConfig(), rng(21))
    few = ImuCalibrator()
    for k in range(20):                                    # 20 samples over 3.8 s
        few.add(k * 0.2, imu.sample(0.2, REST_A, REST_W, 0.0, (0, 0)))
    assert few.elapsed_s > 3.0 and not few.done
    short = ImuCalibrator()
    for k in range(200):                                   # 200 samples over 1.99 s
        short.add(k * 0.01, imu.sample(0.01, REST_A, REST_W, 0.0, (0, 0)))
    assert short.n_samples == 200 and not short.done
    with pytest.raises(ImuCalibrationError):
        short.bias()
    with pytest.raises(ImuCalibrationError):
        short.apply(imu.sample(0.01, REST_A, REST_W, 0.0, (0, 0)))


def test_imu_calibration_restarts_when_moving():
    imu = ImuModel(ImuConfig(), rng(22))
    cal = ImuCalibrator()
    turning = np.array([0.0, 0.0, 0.8])
    for k in range(50):                                    # 5 s, turning after 2 s
        w = turning if k >= 20 else REST_W
        cal.add(k * 0.1, imu.sample(0.1, REST_A, w, 0.0, (0, 0)))
    assert not cal.done and cal.restarts > 0
    shaken = ImuCalibrator()
    r = rng(23)
    for k in range(50):                                    # rolling: accel varies by 0.8 m/s^2
        a = REST_A + np.array([0.8 * r.standard_normal(), 0.0, 0.0])
        shaken.add(k * 0.1, imu.sample(0.1, a, REST_W, 0.0, (0, 0)))
    assert not shaken.done
    # After the motion stops it completes 3 s later.
    for k in range(50, 90):
        cal.add(k * 0.1, imu.sample(0.1, REST_A, REST_W, 0.0, (0, 0)))
    assert cal.done


def test_imu_bad_config_raises():
    with pytest.raises(ImuConfigError):
        ImuConfig(gyro_noise_std=-1.0)
    with pytest.raises(ImuConfigError):
        ImuConfig(mag_field_world_t=(1.0, 0.0))
    with pytest.raises(ValueError):
        ImuCalibrator(min_samples=1)


# ----------------------------------------------------------------------------- encoders

def test_encoder_ticks_are_floor_of_angle_in_slots():
    cfg = EncoderConfig()
    assert cfg.counts_per_rev == 20
    enc = WheelEncoder(cfg)
    for angle in np.random.default_rng(30).uniform(-50, 50, 500):
        assert enc.update(angle) == math.floor(angle * 20 / (2 * math.pi))
        assert enc.position_rad == pytest.approx(enc.ticks * 2 * math.pi / 20)
        assert abs(enc.position_rad - angle) < 2 * math.pi / 20 + 1e-9
    assert EncoderConfig(count_both_edges=True).counts_per_rev == 40


def test_encoder_slow_wheel_shows_zero_then_one_tick():
    enc = WheelEncoder(EncoderConfig())
    slot = 2 * math.pi / 20
    deltas, last = [], 0
    for k in range(1, 40):                                 # 0.02 rad per tick: ~16 ticks a slot
        t = enc.update(0.02 * k)
        deltas.append(t - last)
        last = t
    assert set(deltas) == {0, 1}
    assert deltas.index(1) == math.ceil(slot / 0.02) - 1
    assert enc.update(-0.01) == -1                         # backwards counts down


def test_encoder_speed_eq_3_59():
    cfg = EncoderConfig()
    assert speed_from_ticks(5, 0.25, cfg) == pytest.approx(2 * math.pi * 0.035 * 5 / (20 * 0.25))
    assert angular_speed_from_ticks(20, 1.0, cfg) == pytest.approx(2 * math.pi)
    assert speed_from_ticks(-3, 0.1, cfg) < 0
    enc = WheelEncoder(cfg)
    omega, dt = 7.0, 0.25                                   # measured speed averages to truth
    ticks = [enc.update(omega * dt * k) for k in range(41)]
    v = [speed_from_ticks(b - a, dt, cfg) for a, b in zip(ticks, ticks[1:])]
    assert np.mean(v) == pytest.approx(omega * 0.035, rel=0.02)
    assert max(v) - min(v) == pytest.approx(2 * math.pi * 0.035 / (20 * dt), rel=1e-6)
    with pytest.raises(EncoderConfigError):
        speed_from_ticks(1, 0.0, cfg)


def test_encoder_bad_config_raises():
    for kwargs in (dict(holes_per_rev=0), dict(holes_per_rev=2.5), dict(wheel_radius_m=-1)):
        with pytest.raises(ValueError):
            EncoderConfig(**kwargs)


# ----------------------------------------------------------------------------- cliff

def test_cliff_floor_noise_and_ranges():
    cfg = CliffConfig(dropout_prob=0.0)
    s = CliffSensor(cfg, rng(40))
    x = np.array([s.measure(cfg.mount_height_m) for _ in range(20000)])
    assert np.std(x) == pytest.approx(cfg.noise_std_m, rel=0.05)
    assert np.mean(x) == pytest.approx(cfg.mount_height_m, abs=1e-4)
    assert s.measure(0.5) == math.inf                       # a cliff: nothing within range
    assert s.measure(math.inf) == math.inf
    assert s.measure(0.0) == cfg.min_range


def test_cliff_dropout_reads_no_floor():
    cfg = CliffConfig(dropout_prob=0.02)
    s = CliffSensor(cfg, rng(41))
    x = np.array([s.measure(0.03) for _ in range(20000)])
    assert np.isinf(x).mean() == pytest.approx(0.02, abs=0.005)


def test_cliff_bad_config_raises():
    with pytest.raises(CliffConfigError):
        CliffConfig(mount_height_m=0.5)
    with pytest.raises(ValueError):
        CliffConfig(min_range=0.2)
