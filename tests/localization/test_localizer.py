"""The ROS-free pipeline: MeasurementSync's stamp ordering and the Localizer on synthetic
IMU/encoder samples generated from a known trajectory."""
import math

import numpy as np
import pytest

from robovac_localization.localizer import ESTIMATORS, Localizer, MeasurementSync, Sample
from robovac_localization.models import DIM_X, TH, V, X, Y, LocalizationConfig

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
    for k in range(int(round(duration_s * rate_hz)) + 1):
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
