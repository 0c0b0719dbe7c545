"""The double UKF (seed section 3.2.1, eqs 3.14-3.27) against references that must agree.

On a linear model every unscented transform is exact, so the double UKF -- sigma points
drawn once per slow step and carried through the fast steps -- must equal a plain linear
Kalman filter and filterpy's own UKF step for step. On the real (nonlinear) model it must
stay close to filterpy without being identical (the carried points keep the shape the
motion gave them). Then: heading wrap across +-pi, NaN/Inf and gate handling, covariance
health and the reset to the last good state.
"""
import math

import numpy as np
import pytest
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from robovac_localization.double_ukf import DoubleUkf, is_spd, sigma_points
from robovac_localization.models import (TH, V, W, X, Y, LocalizationConfig, fast_process_noise,
                                         motion, residual_x, state_add, state_mean,
                                         velocity_measurement, wheel_noise, wrap,
                                         yaw_rate_measurement)

CFG = LocalizationConfig()
FAST_DT = 1.0 / CFG.fast_rate_hz
SLOW_DT = 1.0 / CFG.slow_rate_hz
K = CFG.fast_steps_per_slow


# ----------------------------------------------------------------------------- linear model

def _f(dt):
    """x += v dt, y += w dt, theta += w dt / 10: linear, and theta stays far from +-pi."""
    f = np.eye(5)
    f[X, V] = dt
    f[Y, W] = dt
    f[TH, W] = 0.1 * dt
    return f


def lin_fx(x, dt, accel_x=0.0):
    out = _f(dt) @ x
    out[V] += accel_x * dt
    return out


H_FAST = np.array([[0.0, 0.0, 0.0, 0.2, 1.0]])
H_SLOW = np.array([[1.0, 0.0, 0.0, 1.0, 0.0],
                   [0.0, 1.0, 0.3, 0.0, 1.0]])


def lin_fast_hx(x):
    return H_FAST @ x


def lin_slow_hx(x):
    return H_SLOW @ x


def _spd(rng, scale, n=5):
    a = rng.normal(size=(n, n))
    return scale * (a @ a.T / n + 0.5 * np.eye(n))


class LinearProblem:
    """Seeded Q, R, P0 and a measurement sequence for the linear model."""

    def __init__(self, seed=1, n_slow=30):
        rng = np.random.default_rng(seed)
        self.q = _spd(rng, 1e-3)
        self.q[TH, :] *= 0.1
        self.q[:, TH] *= 0.1
        self.r_fast = np.array([[0.02 ** 2]])
        self.r_slow = np.array([[0.05 ** 2, 0.2e-3], [0.2e-3, 0.03 ** 2]])
        self.p0 = _spd(rng, 1e-2)
        self.p0[TH, :] *= 0.3
        self.p0[:, TH] *= 0.3
        self.x0 = np.array([0.1, -0.2, 0.05, 0.3, 0.02])
        truth = self.x0 + rng.multivariate_normal(np.zeros(5), self.p0)
        self.steps = []             # [(accel, z_fast) * K, z_slow] per slow step
        for _ in range(n_slow):
            fast = []
            for _ in range(K):
                a = rng.normal(0.0, 0.3)
                truth = lin_fx(truth, FAST_DT, a) + rng.multivariate_normal(np.zeros(5), self.q)
                fast.append((a, float((H_FAST @ truth)[0] + rng.normal(0.0, 0.02))))
            z_slow = H_SLOW @ truth + rng.multivariate_normal(np.zeros(2), self.r_slow)
            self.steps.append((fast, z_slow))

    def double_ukf(self):
        return DoubleUkf(CFG, x0=self.x0, p0=self.p0, fx=lin_fx, fast_hx=lin_fast_hx,
                         slow_hx=lin_slow_hx, fast_q=lambda cfg, dt: self.q,
                         fast_r=self.r_fast, slow_r=lambda cfg, dt: self.r_slow)


def _close(a, b, rel=1e-6):
    a, b = np.asarray(a), np.asarray(b)
    return np.allclose(a, b, rtol=rel, atol=rel * max(1e-12, np.max(np.abs(b))))


def test_double_ukf_equals_a_linear_kalman_filter_on_a_linear_model():
    prob = LinearProblem()
    ukf = prob.double_ukf()
    x, p = prob.x0.copy(), prob.p0.copy()

    def kf_update(x, p, z, h, r):
        s = h @ p @ h.T + r
        k = p @ h.T @ np.linalg.inv(s)
        return x + k @ (z - h @ x), p - k @ s @ k.T

    n_compared = 0
    for fast, z_slow in prob.steps:
        for a, z in fast:
            assert ukf.fast_step(FAST_DT, a, z)
            f = _f(FAST_DT)
            x = f @ x
            x[V] += a * FAST_DT
            p = f @ p @ f.T + prob.q
            x, p = kf_update(x, p, np.array([z]), H_FAST, prob.r_fast)
            assert _close(ukf.x, x), (ukf.x, x)
            assert _close(ukf.P, p), np.max(np.abs(ukf.P - p))
            n_compared += 1
        assert ukf.slow_step(*z_slow, dt=SLOW_DT)
        x, p = kf_update(x, p, z_slow, H_SLOW, prob.r_slow)       # the slow step adds no Q
        assert _close(ukf.x, x), (ukf.x, x)
        assert _close(ukf.P, p), np.max(np.abs(ukf.P - p))
        n_compared += 1
    assert n_compared >= 100
    assert abs(x[TH]) < 1.0          # the linear model never came near a wrap
    assert ukf.health.resets == ukf.health.gated == ukf.health.nan_dropped == 0
    assert ukf.health.fast_steps == len(prob.steps) * K and ukf.health.slow_steps == len(prob.steps)


def _filterpy_ukf(fx, hx, x0, p0, q, r):
    points = MerweScaledSigmaPoints(len(x0), alpha=CFG.alpha, beta=CFG.beta, kappa=CFG.kappa,
                                    subtract=residual_x)
    ukf = UnscentedKalmanFilter(dim_x=len(x0), dim_z=1, dt=FAST_DT, hx=hx, fx=fx, points=points,
                                x_mean_fn=state_mean, residual_x=residual_x,
                                state_add=state_add)
    ukf.x, ukf.P, ukf.Q, ukf.R = np.array(x0, float), np.array(p0, float), q, r
    return ukf


def _filterpy_slow_update(ukf, z, hx, r):
    """The slow update as a second, sequential update after the fifth fast one. filterpy
    leaves sigmas_f at the fifth *prior*; a correct sequential update needs points of the
    current (fast posterior) estimate, which is what the double UKF's carried points are."""
    ukf.sigmas_f = ukf.points_fn.sigma_points(ukf.x, ukf.P)
    ukf.update(np.asarray(z), R=r, hx=hx)


def test_double_ukf_hands_over_exactly_like_filterpy_on_a_linear_model():
    prob = LinearProblem(seed=7, n_slow=25)
    ukf = prob.double_ukf()
    ref = _filterpy_ukf(lin_fx, lin_fast_hx, prob.x0, prob.p0, prob.q, prob.r_fast)
    for fast, z_slow in prob.steps:
        for a, z in fast:
            ukf.fast_step(FAST_DT, a, z)
            ref.predict(FAST_DT, accel_x=a)
            ref.update(np.array([z]))
            assert _close(ukf.x, ref.x) and _close(ukf.P, ref.P)
        ukf.slow_step(*z_slow, dt=SLOW_DT)
        _filterpy_slow_update(ref, z_slow, lin_slow_hx, prob.r_slow)
        assert _close(ukf.x, ref.x), (ukf.x, ref.x)
        assert _close(ukf.P, ref.P), np.max(np.abs(ukf.P - ref.P))


def _turn(seed, duration_s=5.0, v=0.2, w=0.6):
    """Noisy IMU and wheel samples of a steady turn (plus a little speed change)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(int(round(duration_s * CFG.slow_rate_hz))):
        fast = [(0.05 * math.sin(0.3 * k) + rng.normal(0.0, CFG.accel_noise_std),
                 w + rng.normal(0.0, CFG.gyro_noise_std)) for _ in range(K)]
        out.append((fast, (v + rng.normal(0.0, 0.02), w + rng.normal(0.0, 0.05))))
    return out


def test_double_ukf_is_close_to_but_not_the_same_as_filterpy_on_the_nonlinear_model():
    """On the real motion model the carried points are not a fresh Cholesky draw, so the
    double UKF differs from filterpy's redraw-every-step UKF -- but only slightly."""
    x0 = np.array([0.0, 0.0, 0.3, 0.2, 0.6, 0.0])
    p0 = np.diag([1e-4, 1e-4, 1e-3, 1e-2, 1e-2, 2.5e-5])
    ukf = DoubleUkf(CFG, x0=x0, p0=p0)
    ref = _filterpy_ukf(motion, yaw_rate_measurement, x0, p0, None,
                        np.array([[CFG.gyro_noise_std ** 2]]))
    max_pos, max_th, max_any = 0.0, 0.0, 0.0
    for fast, (v_w, w_w) in _turn(seed=3):
        for a, g in fast:
            ukf.fast_step(FAST_DT, a, g)
            ref.Q = fast_process_noise(CFG, FAST_DT)
            ref.predict(FAST_DT, accel_x=a)
            ref.update(np.array([g]))
        ukf.slow_step(v_w, w_w)
        _filterpy_slow_update(ref, [v_w, w_w], velocity_measurement, wheel_noise(CFG, SLOW_DT))
        d = residual_x(ukf.x, ref.x)
        max_pos = max(max_pos, float(np.hypot(d[X], d[Y])))
        max_th = max(max_th, abs(float(d[TH])))
        max_any = max(max_any, float(np.max(np.abs(d))))
    assert abs(wrap(ukf.x[TH] - (0.3 + 0.6 * 5.0))) < 0.1      # it did turn 3 rad
    assert max_pos < 1e-3 and max_th < 1e-3, (max_pos, max_th)
    assert max_any > 1e-12          # not identical: the remap is not a redraw on this model


# ----------------------------------------------------------------------------- angle wrap

def test_heading_mean_and_residual_wrap_across_pi():
    sig = np.zeros((2, 5))
    sig[:, TH] = [math.pi - 0.01, -math.pi + 0.01]
    sig[:, X] = [1.0, 3.0]
    m = state_mean(sig, np.array([0.5, 0.5]))
    assert abs(wrap(m[TH] - math.pi)) < 1e-12 and m[X] == pytest.approx(2.0)
    assert residual_x(sig[0], sig[1])[TH] == pytest.approx(-0.02)
    assert residual_x(sig[1], sig[0])[TH] == pytest.approx(0.02)
    assert state_add(sig[0], np.array([0, 0, 0.02, 0, 0]))[TH] == pytest.approx(-math.pi + 0.01)
    # Merwe points around pi - 0.001 straddle the cut; their mean is still pi - 0.001
    pts = sigma_points(CFG)
    x = np.array([0.0, 0.0, math.pi - 0.001, 0.1, 0.0, 0.0])
    s = pts.sigma_points(x, np.diag([1e-4, 1e-4, 1e-2, 1e-4, 1e-4, 1e-6]))
    assert np.any(s[:, TH] < 0) and np.all(np.abs(s[:, TH]) <= math.pi)
    assert state_mean(s, pts.Wm)[TH] == pytest.approx(math.pi - 0.001, abs=1e-9)
    assert abs(np.dot(pts.Wm, s[:, TH]) - (math.pi - 0.001)) > 0.1   # a plain mean fails


def _run_turn(th0, v=0.2, w=0.5, duration_s=3.0):
    ukf = DoubleUkf(CFG, x0=[0.0, 0.0, th0, v, w, 0.0])
    truth = np.array([0.0, 0.0, th0, v, w, 0.0])
    est, tru = [ukf.x.copy()], [truth.copy()]
    for _ in range(int(round(duration_s * CFG.slow_rate_hz))):
        for _ in range(K):
            ukf.fast_step(FAST_DT, 0.0, w)
            truth = motion(truth, FAST_DT)
            est.append(ukf.x.copy())
            tru.append(truth.copy())
        ukf.slow_step(v, w)
        est[-1] = ukf.x.copy()
    return np.array(est), np.array(tru), ukf


def test_turning_through_pi_keeps_heading_wrapped_and_position_continuous():
    th0 = math.pi - 0.3
    est, tru, ukf = _run_turn(th0)
    assert np.any(est[:, TH] > 3.0) and np.any(est[:, TH] < -3.0)     # it crossed the cut
    assert np.all(est[:, TH] > -math.pi) and np.all(est[:, TH] <= math.pi)
    assert np.all(np.abs(wrap(est[:, TH] - tru[:, TH])) < 1e-6)
    assert np.allclose(est[:, :2], tru[:, :2], atol=3e-5)
    step = np.hypot(*np.diff(est[:, :2], axis=0).T)
    assert np.all(step <= 0.2 * FAST_DT * 1.01)                         # no jump
    assert np.allclose(est[:, V:W + 1], [0.2, 0.5], atol=1e-6)
    assert is_spd(ukf.P) and ukf.health.resets == 0
    # the same turn half a turn earlier never crosses: the crossing run is its rotation by pi
    ref, _, _ = _run_turn(th0 - math.pi)
    assert np.all(np.abs(ref[:, TH]) < 3.0)
    assert np.allclose(est[:, :2], -ref[:, :2], atol=1e-7)
    assert np.all(np.abs(wrap(est[:, TH] - ref[:, TH] - math.pi)) < 1e-7)


# ----------------------------------------------------------------------------- NaN and gate

def _warm(ukf, n_slow=4, v=0.2, w=0.1):
    for _ in range(n_slow):
        for _ in range(K):
            ukf.fast_step(FAST_DT, 0.0, w)
        ukf.slow_step(v, w)


@pytest.mark.parametrize('dt', [0.0, -0.05, math.nan, math.inf])
def test_bad_fast_dt_is_dropped(dt):
    ukf = DoubleUkf(CFG)
    _warm(ukf)
    x, p, steps = ukf.x.copy(), ukf.P.copy(), ukf.health.fast_steps
    assert ukf.fast_step(dt, 0.0, 0.1) is False
    assert ukf.health.nan_dropped == 1 and ukf.health.fast_steps == steps
    assert np.array_equal(ukf.x, x) and np.array_equal(ukf.P, p)


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_measurements_are_not_fused(bad):
    ukf = DoubleUkf(CFG)
    _warm(ukf)
    ref = DoubleUkf(CFG)
    _warm(ref)
    # accel: the step runs without it (accel 0), the gyro is still fused
    assert ukf.fast_step(FAST_DT, bad, 0.1) is True
    ref.fast_step(FAST_DT, 0.0, 0.1)
    assert ukf.health.nan_dropped == 1
    assert np.allclose(ukf.x, ref.x) and np.allclose(ukf.P, ref.P)
    # gyro: the prediction runs, nothing is fused, uncertainty on omega grows
    p_w = ukf.P[W, W]
    assert ukf.fast_step(FAST_DT, 0.0, bad) is False
    assert ukf.health.nan_dropped == 2 and ukf.P[W, W] > p_w
    for _ in range(K - 2):
        ukf.fast_step(FAST_DT, 0.0, 0.1)
    # wheels
    x, p, slow = ukf.x.copy(), ukf.P.copy(), ukf.health.slow_steps
    assert ukf.slow_step(bad, 0.1) is False
    assert ukf.slow_step(0.2, bad) is False
    assert ukf.slow_step(0.2, 0.1, dt=0.0) is False
    assert ukf.slow_step(0.2, 0.1, dt=-0.25) is False
    assert ukf.slow_step(0.2, 0.1, dt=math.nan) is False
    assert ukf.health.nan_dropped == 7 and ukf.health.slow_steps == slow
    assert np.allclose(ukf.x, x) and np.allclose(ukf.P, p)
    _warm(ukf)
    assert np.all(np.isfinite(ukf.x)) and is_spd(ukf.P) and ukf.health.resets == 0
    assert abs(ukf.x[V] - 0.2) < 0.02 and abs(ukf.x[W] - 0.1) < 0.02


def test_mahalanobis_gate_rejects_a_100_sigma_gyro_outlier():
    gated = DoubleUkf(LocalizationConfig(mahalanobis_gate=5.0))
    open_ = DoubleUkf(LocalizationConfig(mahalanobis_gate=0.0))
    for ukf in (gated, open_):
        _warm(ukf)
        ukf.fast_step(FAST_DT, 0.0, 0.1)
    assert np.allclose(gated.x, open_.x) and gated.health.gated == 0
    s = open_.P[W, W] + CFG.gyro_noise_std ** 2           # innovation variance, roughly
    outlier = 0.1 + 100.0 * math.sqrt(s)
    assert gated.fast_step(FAST_DT, 0.0, outlier) is False
    assert open_.fast_step(FAST_DT, 0.0, outlier) is True
    assert gated.health.gated == 1 and open_.health.gated == 0
    assert abs(gated.x[W] - 0.1) < 0.01                    # the prior, untouched
    assert open_.x[W] - 0.1 > 10.0 * math.sqrt(s)          # fused: pulled far towards it
    # the gated filter goes on normally
    for _ in range(K - 2):
        gated.fast_step(FAST_DT, 0.0, 0.1)
    assert gated.slow_step(0.2, 0.1) is True
    assert gated.health.gated == 1 and is_spd(gated.P)
    # a wheel outlier is gated on the slow filter too
    for _ in range(K):
        gated.fast_step(FAST_DT, 0.0, 0.1)
    x = gated.x.copy()
    assert gated.slow_step(50.0, 0.1) is False
    assert gated.health.gated == 2 and np.allclose(gated.x, x)


# ----------------------------------------------------------------------------- covariance health

def test_covariance_stays_symmetric_positive_definite_over_10k_random_steps():
    rng = np.random.default_rng(11)
    ukf = DoubleUkf(CFG)
    v, w = 0.0, 0.0
    min_eig = math.inf
    for k in range(10_000):
        a = rng.normal(0.0, 0.3)
        v = float(np.clip(v + a * FAST_DT, -0.3, 0.3))
        w = float(np.clip(w + rng.normal(0.0, 0.3), -2.0, 2.0))
        dt = FAST_DT * rng.uniform(0.5, 1.5)
        ukf.fast_step(dt, a + rng.normal(0.0, CFG.accel_noise_std),
                      w + rng.normal(0.0, CFG.gyro_noise_std))
        if k % K == K - 1:
            ukf.slow_step(v + rng.normal(0.0, 0.03), w + rng.normal(0.0, 0.1))
        p = ukf.P
        assert np.array_equal(p, p.T)
        min_eig = min(min_eig, float(np.linalg.eigvalsh(p)[0]))
        assert min_eig > 0.0, k
        assert np.all(np.isfinite(ukf.x)) and -math.pi < ukf.x[TH] <= math.pi
    assert ukf.health.resets == 0 and ukf.health.fast_steps == 10_000
    assert ukf.health.slow_steps == 2_000


def _bad_matrix():
    p = np.diag([1e-4, 1e-4, 1e-4, 1e-2, -1e-2, 1e-6])
    assert np.linalg.eigvalsh(p)[0] < 0
    return p


def test_a_lost_covariance_in_the_slow_filter_resets_to_the_last_good_state():
    ukf = DoubleUkf(CFG)
    _warm(ukf)
    for _ in range(K):
        ukf.fast_step(FAST_DT, 0.0, 0.1)
    good_x, good_p = ukf.x.copy(), ukf.P.copy()
    ukf.P = _bad_matrix()
    ukf.slow_step(0.2, 0.1)
    assert ukf.health.resets == 1
    assert ukf.health.last_reset.startswith('slow filter')
    assert np.array_equal(ukf.x, good_x) and np.array_equal(ukf.P, good_p)
    _warm(ukf)                                  # and it runs on from there
    assert ukf.health.resets == 1 and is_spd(ukf.P) and np.all(np.isfinite(ukf.x))


def test_a_lost_covariance_in_the_fast_filter_resets_to_the_last_good_state():
    broken = {'on': False}

    def q(cfg, dt):
        return _bad_matrix() if broken['on'] else fast_process_noise(cfg, dt)

    ukf = DoubleUkf(CFG, fast_q=q)
    _warm(ukf)
    ukf.fast_step(FAST_DT, 0.0, 0.1)
    good_x, good_p = ukf.x.copy(), ukf.P.copy()
    broken['on'] = True
    ukf.fast_step(FAST_DT, 0.0, 0.1)
    assert ukf.health.resets == 1
    assert ukf.health.last_reset.startswith('fast filter')
    assert np.array_equal(ukf.x, good_x) and np.array_equal(ukf.P, good_p)
    broken['on'] = False
    _warm(ukf)
    assert ukf.health.resets == 1 and is_spd(ukf.P) and np.all(np.isfinite(ukf.x))
    # corrupted carried points (NaN) are caught the same way
    good_x, good_p = ukf.x.copy(), ukf.P.copy()
    ukf.points = np.full_like(ukf.points, np.nan)
    ukf.fast_step(FAST_DT, 0.0, 0.1)
    assert ukf.health.resets == 2 and ukf.health.last_reset.startswith('fast filter')
    assert np.array_equal(ukf.x, good_x) and np.array_equal(ukf.P, good_p)
    assert np.all(np.isfinite(ukf.points))
