"""The ROS-free pipeline: MeasurementSync's stamp ordering and the Localizer on synthetic
IMU/encoder samples generated from a known trajectory."""
import math

import numpy as np
import pytest
from robovac_localization.localizer import (
    ESTIMATORS,
    Localizer,
    MeasurementSync,
    Sample,
)
from robovac_localization.models import (
    BG,
    DIM_X,
    SG,
    TH,
    LocalizationConfig,
    V,
    X,
    Y,
    wheel_heading,
    wrap,
)

CFG = LocalizationConfig()


# ----------------------------------------------------------------------------- sync

def _streams(duration_s=2.0):
    imu = [(round(0.05 * k, 6), (0.01 * k, -0.001 * k)) for k in range(int(duration_s / 0.05) + 1)]
    wheels = [(round(0.02 * k + 0.01, 6), (0.1 * k, 0.2 * k))
              for k in range(int(duration_s / 0.02))]
    return imu, wheels


def test_sync_releases_in_stamp_order_whatever_the_interleaving():
    imu, wheels = _streams()
    released_runs = []
    for seed in range(5):
        rng = np.random.default_rng(seed)
        # each topic arrives in its own order (DDS keeps that), interleaved at random
        order = rng.permutation(['imu'] * len(imu) + ['wheels'] * len(wheels))
        queues = {'imu': list(imu), 'wheels': list(wheels)}
        sync = MeasurementSync(max_lag_s=100.0)
        out = []
        for stream in order:
            t, value = queues[stream].pop(0)
            sync.push(stream, t, value)
            out += sync.pop()
        stamps = [s.t for s in out]
        assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
        # everything up to the last stamp both streams reached is out, once
        horizon = min(imu[-1][0], wheels[-1][0])
        expect = sorted({t for t, _ in imu + wheels if t <= horizon})
        assert stamps == expect
        assert sync.stale == 0
        for s in out:
            assert s.imu == dict(imu).get(s.t) and s.wheels == dict(wheels).get(s.t)
        released_runs.append(out)
    assert all(run == released_runs[0] for run in released_runs)      # same fused sequence


def test_sync_fully_shuffled_pushes_then_one_pop_are_sorted_and_merged():
    imu, wheels = _streams()
    shared = [(1.0, 'wheels', (5.0, 6.0))]                  # a stamp both streams carry
    items = [('imu', t, v) for t, v in imu] + [('wheels', t, v) for t, v in wheels]
    items += [(s, t, v) for t, s, v in shared]
    rng = np.random.default_rng(3)
    sync = MeasurementSync(max_lag_s=100.0)
    for i in rng.permutation(len(items)):
        sync.push(*items[i])
    out = sync.pop()
    stamps = [s.t for s in out]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    both = [s for s in out if s.t == 1.0]
    assert len(both) == 1 and both[0].imu == dict(imu)[1.0] and both[0].wheels == (5.0, 6.0)
    assert sync.pop() == []


def test_sync_holds_a_stamp_until_both_streams_reach_it_and_releases_late_ones():
    sync = MeasurementSync(max_lag_s=0.5)
    sync.push('imu', 1.0, (0.0, 0.0))
    assert sync.pop() == []                        # no wheel sample yet: hold
    sync.push('imu', 1.1, (0.0, 0.1))
    sync.push('wheels', 1.0, (1.0, 1.0))
    out = sync.pop()
    assert [s.t for s in out] == [1.0]
    assert out[0] == Sample(1.0, (0.0, 0.0), (1.0, 1.0))
    sync.push('imu', 1.4, (0.0, 0.4))
    assert sync.pop() == []                        # 1.1 is only 0.3 s behind: still waits
    sync.push('imu', 1.7, (0.0, 0.7))              # now 0.6 s behind: give up waiting
    out = sync.pop()
    assert [s.t for s in out] == [1.1] and out[0].wheels is None and out[0].imu == (0.0, 0.1)
    # a wheel sample at an already released stamp is stale and dropped
    sync.push('wheels', 1.05, (2.0, 2.0))
    sync.push('wheels', 1.1, (2.0, 2.0))
    assert sync.stale == 2
    sync.push('wheels', 1.7, (3.0, 3.0))
    out = sync.pop()
    assert [s.t for s in out] == [1.4, 1.7]
    assert out[0].wheels is None and out[1] == Sample(1.7, (0.0, 0.7), (3.0, 3.0))
    assert sync.stale == 2


# ----------------------------------------------------------------------------- localizer

def _trapezoid(t, v_max=0.25, t_acc=1.0, t_dec=18.0):
    """Straight drive: accelerate over 1 s, cruise, brake over 1 s from t_dec."""
    a = v_max / t_acc
    if t <= t_acc:
        return a * t, 0.5 * a * t * t
    s_acc = 0.5 * v_max * t_acc
    if t <= t_dec:
        return v_max, s_acc + v_max * (t - t_acc)
    s_cruise = s_acc + v_max * (t_dec - t_acc)
    u = min(t - t_dec, t_acc)
    return v_max - a * u, s_cruise + v_max * u - 0.5 * a * u * u


def synthetic_drive(duration_s=20.0, rate_hz=20.0):
    """Noiseless IMU (accel = mean acceleration over the preceding interval, gyro 0) and
    encoder angles quantized to 2 pi / 20 at the same stamps; returns samples and truth."""
    tick = 2 * math.pi / CFG.encoder_counts_per_rev
    dt = 1.0 / rate_hz
    samples, v_prev = [], 0.0
    for k in range(round(duration_s * rate_hz) + 1):
        t = round(k * dt, 9)
        v, s = _trapezoid(t)
        accel = 0.0 if k == 0 else (v - v_prev) / dt
        v_prev = v
        angle = math.floor(s / CFG.wheel_radius_m / tick) * tick
        samples.append(Sample(t, (accel, 0.0), (angle, angle)))
    return samples, _trapezoid(duration_s)[1]


def test_double_localizer_ends_within_2_cm_on_a_straight_drive():
    samples, truth_x = synthetic_drive()
    assert truth_x == pytest.approx(4.5)
    loc = Localizer(CFG, 'double')
    changed = [loc.step(s) for s in samples]
    assert sum(changed) == len(samples) - 1          # every IMU sample but the first
    est = loc.estimate
    assert abs(est[X] - truth_x) < 0.02, est
    assert abs(est[Y]) < 1e-6 and abs(est[TH]) < 1e-6
    assert abs(est[V]) < 0.02
    assert loc.filter.health.slow_steps == (len(samples) - 1) // CFG.fast_steps_per_slow
    assert loc.filter.health.resets == loc.filter.health.nan_dropped == 0
    p = loc.covariance
    assert p.shape == (DIM_X, DIM_X) and np.all(np.linalg.eigvalsh(p) > 0)


def _standing_then_driving(bias=0.005, still_s=1.5, rate_hz=20.0):
    """A gyro reading a bias of 0.005 rad/s (the calibration's residual after a minute of
    its walk) plus the MPU9250's 0.005 rad/s of noise on a robot standing for 1.5 s,
    then driving off straight at 0.2 m/s (wheels quantized to their 20 slots)."""
    tick = 2 * math.pi / CFG.encoder_counts_per_rev
    rng = np.random.default_rng(0)
    out = []
    for k in range(round(3.0 * rate_hz) + 1):
        t = round(k / rate_hz, 9)
        s = max(0.0, t - still_s) * 0.2
        angle = math.floor(s / CFG.wheel_radius_m / tick) * tick
        out.append(Sample(t, (0.0, bias + rng.normal(0.0, 0.005)), (angle, angle)))
    return out


def test_the_wheels_standing_still_start_the_zero_rate_updates():
    """Still once neither wheel has ticked for standstill_s (0.25 s), on samples whose
    wheels are up to date; the first tick ends it. The bias then comes from the gyro
    itself: by the last still sample (1.55 s) it is at 0.0036 +- 0.0018 of the 0.005;
    the wheels' heading alone, quantized to a tick, has it at 0.0010 +- 0.0044."""
    samples = _standing_then_driving()

    def run(config, drop=None):
        loc, bias = Localizer(config, 'double'), None
        for i, s in enumerate(samples):
            loc.step(Sample(s.t, s.imu, None) if i == drop else s)
            if s.t == 1.55:
                bias = loc.filter.x[BG], math.sqrt(loc.filter.P[BG, BG])
        return loc.filter.health.standstill_updates, bias

    first_tick = next(s.t for s in samples if s.wheels != samples[0].wheels)
    assert first_tick == pytest.approx(1.6)
    n, (bias, sd) = run(CFG)
    assert n == 27                      # the IMU samples at 0.25 .. 1.55 s
    assert abs(bias - 0.005) < 0.0025 and sd < 0.0025, (bias, sd)
    n, (bias, sd) = run(LocalizationConfig(standstill_gyro_gate=0.0))
    assert n == 0 and bias < 0.002 and sd > 0.004, (bias, sd)
    # a lost wheel message is no standstill: that sample is not updated, the next is
    assert run(CFG, drop=10)[0] == 26
    # nor is a robot that only just stopped ticking: standstill_s must pass first
    assert run(LocalizationConfig(standstill_s=1.0))[0] == 12      # 1.0 .. 1.55 s


def test_sync_carries_the_magnetometer_with_its_imu_sample_and_waits_for_it_while_live():
    sync = MeasurementSync(mag_wait_s=0.1)
    sync.push('mag', 1.0, (13.0, 2.0))
    sync.push('imu', 1.0, (0.0, 0.0))
    sync.push('wheels', 1.0, (1.0, 1.0))
    assert sync.pop() == [Sample(1.0, (0.0, 0.0), (1.0, 1.0), (13.0, 2.0))]
    # the IMU driver publishes /imu/mag just after /imu/data: a live magnetometer is
    # waited for, so its reading is fused, not dropped as stale
    sync.push('imu', 1.05, (0.0, 0.0))
    sync.push('wheels', 1.05, (1.0, 1.0))
    assert sync.pop() == []
    sync.push('mag', 1.05, (13.5, 2.0))
    assert sync.pop() == [Sample(1.05, (0.0, 0.0), (1.0, 1.0), (13.5, 2.0))]
    assert sync.stale == 0
    # a magnetometer that falls silent holds nothing up for longer than mag_wait_s:
    # 1.10 waits while the newest reading (1.05) is within 0.1 s of the IMU's ...
    for t in (1.10, 1.15):
        sync.push('imu', t, (0.0, 0.0))
        sync.push('wheels', t, (1.0, 1.0))
    assert sync.pop() == []
    sync.push('imu', 1.20, (0.0, 0.0))
    sync.push('wheels', 1.20, (1.0, 1.0))
    assert [(s.t, s.mag) for s in sync.pop()] == [(1.10, None), (1.15, None), (1.20, None)]
    # ... and a reading that comes after its stamp was released is stale
    sync.push('mag', 1.10, (13.0, 2.0))
    assert sync.stale == 1 and not sync.mag
    # a robot without a magnetometer never waits
    bare = MeasurementSync()
    bare.push('imu', 1.0, (0.0, 0.0))
    bare.push('wheels', 1.0, (1.0, 1.0))
    assert bare.pop() == [Sample(1.0, (0.0, 0.0), (1.0, 1.0), None)]


def test_double_localizer_through_the_sync_equals_feeding_in_order():
    samples, _ = synthetic_drive(duration_s=5.0)
    direct = Localizer(CFG, 'double')
    for s in samples:
        direct.step(s)
    rng = np.random.default_rng(0)
    order = rng.permutation(['imu'] * len(samples) + ['wheels'] * len(samples))
    queues = {'imu': [(s.t, s.imu) for s in samples], 'wheels': [(s.t, s.wheels) for s in samples]}
    sync, synced = MeasurementSync(max_lag_s=100.0), Localizer(CFG, 'double')
    for stream in order:
        sync.push(stream, *queues[stream].pop(0))
        for s in sync.pop():
            synced.step(s)
    assert np.array_equal(synced.estimate, direct.estimate)


def synthetic_spin(gyro_scale=0.03, start=(3.0, -1.0), rate_hz=20.0):
    """A spin on the spot: 0.5 s still, up to 1 rad/s over 0.5 s, 9 s at it, down over 0.5 s,
    2 s still: 9.5 rad, through the +-pi cut and on. The gyro (sampled at the stamps) reads
    (1 + gyro_scale) w; the encoders start at `start` (not zero) and are quantized to
    2 pi / 20 like the straight drive's. Returns the samples and the true heading at each."""
    tick = 2 * math.pi / CFG.encoder_counts_per_rev
    dt = 1.0 / rate_hz

    def rate(t):
        return float(np.interp(t, [0.5, 1.0, 10.0, 10.5], [0.0, 1.0, 1.0, 0.0]))

    samples, headings, heading = [], [], 0.0
    fine = np.linspace(0.0, dt, 51)
    for k in range(round(12.5 * rate_hz) + 1):
        t = round(k * dt, 9)
        if k:                                   # the true heading, finely integrated
            heading += np.trapezoid([rate(t - dt + u) for u in fine], fine)
        phi = heading * CFG.wheel_base_m / (2.0 * CFG.wheel_radius_m)      # eq 3.27
        left = math.floor((start[0] - phi) / tick) * tick
        right = math.floor((start[1] + phi) / tick) * tick
        samples.append(Sample(t, (0.0, (1.0 + gyro_scale) * rate(t)), (left, right)))
        headings.append(heading)
    return samples, np.array(headings)


# A gyro 3 % off is three sigma of the default prior (1 %, the MPU9250's and the
# simulator's): a spin of 9 s would not teach it that; these tests tell the filter so.
SPIN_CFG = LocalizationConfig(gyro_scale_std=0.03)


def test_double_localizer_feeds_the_wheels_cumulative_heading_and_follows_it():
    """The slow step gets wrap(the wheels' heading since the first sample), not a yaw
    rate; with a gyro 3 % too fast the double estimate follows the wheels through 1.5
    turns (measured: 0.014 rad at the end, 0.02 at worst, s_g 0.028; the wheels' own
    turn scale, which a spin one way cannot tell from the gyro's, stays near its prior's
    zero at -0.0007) where the gyro alone ends 0.29 rad off. (With the default 1 % prior
    on the gyro: 0.11 rad, s_g 0.017.)"""
    samples, truth = synthetic_spin()
    assert truth[-1] == pytest.approx(9.5, abs=1e-6)
    loc, imu = Localizer(SPIN_CFG, 'double'), Localizer(SPIN_CFG, 'imu')
    fed = []
    slow_step = loc.filter.slow_step

    def spy(v, heading, dt=None, ticked=True):
        fed.append((loc.t, v, heading, dt))
        return slow_step(v, heading, dt, ticked)

    loc.filter.slow_step = spy
    errors = []
    for sample, heading in zip(samples, truth):
        loc.step(sample)
        imu.step(sample)
        errors.append(abs(float(wrap(loc.estimate[TH] - heading))))
    assert len(fed) == loc.filter.health.slow_steps == (len(samples) - 1) // CFG.fast_steps_per_slow
    assert loc.filter.health.resets == loc.filter.health.gated == 0
    # what slow_step received: the wheels' heading since the first sample, wrapped
    index = {s.t: i for i, s in enumerate(samples)}
    left0, right0 = samples[0].wheels
    quantization = 2 * math.pi / CFG.encoder_counts_per_rev * CFG.wheel_radius_m / CFG.wheel_base_m
    for t, v, heading, dt in fed:
        left, right = samples[index[t]].wheels
        expect = float(wrap(wheel_heading(left - left0, right - right0, CFG)))
        assert heading == pytest.approx(expect, abs=1e-12)
        assert -math.pi < heading <= math.pi
        assert dt == pytest.approx(1.0 / CFG.slow_rate_hz)
        assert abs(v) <= CFG.tick_m * CFG.slow_rate_hz + 1e-9     # on the spot, but for ticks
    headings = np.array([f[2] for f in fed])
    assert np.sum(np.abs(np.diff(headings)) > math.pi) == 2          # it went through the cut
    true_at = truth[[index[f[0]] for f in fed]]
    assert np.all(np.abs(np.unwrap(headings) - true_at) < quantization)   # within a tick
    # and the estimate follows the wheels, not the gyro
    gyro_error = abs(float(wrap(imu.estimate[TH] - truth[-1])))
    assert gyro_error > 0.25
    assert errors[-1] < 0.03 and max(errors) < 0.05, (errors[-1], max(errors))
    assert errors[-1] < 0.1 * gyro_error
    assert loc.filter.x[SG] == pytest.approx(0.03, abs=0.01)          # it found the gyro's scale


def _with_bad_wheels(samples, indices):
    return [Sample(s.t, s.imu, (math.nan, math.nan)) if i in indices else s
            for i, s in enumerate(samples)]


def test_a_non_finite_wheel_sample_at_a_slow_step_does_not_break_the_speed():
    samples, truth_x = synthetic_drive()
    bad = 10 * round(CFG.fast_rate_hz)          # the latest wheel sample at the 10 s slow step
    assert bad % CFG.fast_steps_per_slow == 0
    loc = Localizer(CFG, 'double')
    speeds = []
    for s in _with_bad_wheels(samples, {bad}):
        loc.step(s)
        speeds.append(loc.estimate[V])
    # measured: without the NaN 0.006 m short and v >= 0.22 m/s around it; with it
    # v drops to 0.04 m/s and the drive ends 0.13 m short
    assert min(speeds[bad:bad + 60]) > 0.15
    assert abs(loc.estimate[X] - truth_x) < 0.02


def test_a_non_finite_first_wheel_sample_does_not_lose_the_wheels_heading():
    samples, truth = synthetic_spin()
    loc = Localizer(SPIN_CFG, 'double')
    for s in _with_bad_wheels(samples, {0}):
        loc.step(s)
    # measured: 0 slow steps fused and the heading 0.25 rad off (the gyro's scale error)
    assert loc.filter.health.slow_steps >= 0.9 * (len(samples) - 1) // CFG.fast_steps_per_slow
    assert abs(float(wrap(loc.estimate[TH] - truth[-1]))) < 0.03


def test_localizer_rejects_an_unknown_estimator():
    with pytest.raises(ValueError, match='estimator'):
        Localizer(CFG, 'kalman')


# final |x error| bound per estimator on the noiseless drive. 'slow' never observes the
# heading, only omega from the (quantized) wheels, so its heading variance grows to ~0.1
# rad^2 over 20 s and the unscented mean of v dt cos(theta) is correctly shorter
# (E[cos] = exp(-var/2)): it ends ~14 cm short, which is the estimator, not a bug.
FINAL_X_TOL = {'wheel': 0.02, 'imu': 1e-6, 'fast': 0.02, 'slow': 0.25, 'double': 0.02}


def test_estimator_tolerances_cover_every_estimator():
    assert set(FINAL_X_TOL) == set(ESTIMATORS)


@pytest.mark.parametrize('kind', ESTIMATORS)
def test_every_estimator_runs_on_the_same_synthetic_drive(kind):
    samples, truth_x = synthetic_drive()
    loc = Localizer(CFG, kind)
    trace = []
    for s in samples:
        loc.step(s)
        trace.append(np.array(loc.estimate, dtype=float).copy())
    trace = np.array(trace)
    assert trace.shape == (len(samples), DIM_X) and np.all(np.isfinite(trace))
    assert abs(trace[-1, X] - truth_x) < FINAL_X_TOL[kind], (kind, trace[-1])
    assert np.all(np.abs(trace[:, Y]) < 1e-6) and np.all(np.abs(trace[:, TH]) < 1e-6)
    # the estimate moved forward with the robot
    mid = len(samples) // 2
    assert trace[mid, X] == pytest.approx(_trapezoid(samples[mid].t)[1], abs=0.15)


def _square_drive(rate_hz=20.0):
    """Samples of a 1 m square driven at 0.2 m/s with on-the-spot turns at 1 rad/s, from
    rest, through motors with a 0.1 s lag; encoder angles floored to the 20 slots, a
    noiseless gyro and accelerometer."""
    r, l, tick = CFG.wheel_radius_m, CFG.wheel_base_m, 2 * math.pi / CFG.encoder_counts_per_rev
    dt = 1.0 / rate_hz
    segments = [(0.0, 0.0, 1.0)] + [(0.2, 0.0, 5.0), (0.0, 1.0, math.pi / 2)] * 4
    t, x, y, th, phi_l, phi_r, v, w, out = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, []
    for v_cmd, w_cmd, duration in segments:
        for _ in range(int(round(duration / dt))):
            t += dt
            a = (v_cmd - v) * dt / 0.1
            v, w = v + a, w + (w_cmd - w) * dt / 0.1
            x, y, th = x + v * dt * math.cos(th), y + v * dt * math.sin(th), th + w * dt
            phi_l += (v - w * l / 2) * dt / r
            phi_r += (v + w * l / 2) * dt / r
            wheels = (math.floor(phi_l / tick) * tick, math.floor(phi_r / tick) * tick)
            out.append((round(t, 6), (a / dt, w), wheels))
    return out, (x, y, th)


def _drive_with_losses(samples, drop, seed):
    rng = np.random.default_rng(seed)
    loc = Localizer(CFG, 'double')
    for t, imu, wheels in samples:
        imu = None if rng.random() < drop else imu
        wheels = None if rng.random() < drop else wheels
        if imu is not None or wheels is not None:
            loc.step(Sample(t, imu, wheels))
    assert loc.filter.health.resets == 0 and loc.filter.health.nan_dropped == 0
    return loc.estimate.copy()


@pytest.mark.parametrize('seed', [1, 3, 6])
def test_lost_messages_stretch_the_slow_window_but_do_not_skew_it(seed):
    """Best-effort topics lose messages under load: the estimate must not care (the slow
    step waits for wheels stamped like its IMU sample, so both cover the same window)."""
    samples, (x, y, th) = _square_drive()
    full = _drive_with_losses(samples, 0.0, 0)
    # measured: 3.2 cm / 0.060 rad off the truth with every message (20-slot wheels)
    assert math.hypot(full[X] - x, full[Y] - y) < 0.05 and abs(wrap(full[TH] - th)) < 0.08
    lossy = _drive_with_losses(samples, 0.1, seed)
    # measured over seeds 1-6 with a tenth of each stream lost: 0.2-3.5 cm, <= 0.013 rad
    assert math.hypot(lossy[X] - full[X], lossy[Y] - full[Y]) < 0.045
    assert abs(wrap(lossy[TH] - full[TH])) < 0.02


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_half_the_wheel_messages_lost_still_fuse_whole_windows(seed):
    """With every other wheel message gone, a slow step on stale wheels would compare
    the filter's window with a shorter encoder window: measured 4.9-8.0 cm off that
    way, 1.1-1.8 cm when the step waits for wheels stamped like its IMU sample."""
    samples, (x, y, _) = _square_drive()
    rng = np.random.default_rng(seed)
    loc = Localizer(CFG, 'double')
    for t, imu, wheels in samples:
        loc.step(Sample(t, imu, None if rng.random() < 0.5 else wheels))
    assert math.hypot(loc.estimate[X] - x, loc.estimate[Y] - y) < 0.035
