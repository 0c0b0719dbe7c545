"""The double UKF (seed section 3.2.1, eqs 3.14-3.27) against references that must agree.

On a linear model every unscented transform is exact, so the double UKF -- sigma points
drawn once per slow step and carried through the fast steps -- must equal a plain linear
Kalman filter and filterpy's own UKF step for step. On the real (nonlinear) model it must
stay close to filterpy without being identical (the carried points keep the shape the
motion gave them). Then: heading wrap across +-pi, NaN/Inf and gate handling, covariance
health and the reset to the last good state; the consider (Schmidt) update that keeps the
gyro from calibrating its own scale and the wheels' curvature; and what the two sensors
calibrate in each other: gyro bias, gyro scale and wheel curvature on a stop-and-go
drive, the bias alone at standstill.

The wheels' second measurement is their cumulative heading (eq 3.27 integrated), so the
helpers integrate the true w dt themselves and hand slow_step that heading, never a rate.
"""
import copy
import dataclasses
import math

import numpy as np
import pytest
from filterpy.kalman import (
    MerweScaledSigmaPoints,
    UnscentedKalmanFilter,
    unscented_transform,
)
from robovac_localization.double_ukf import HELD_BY_GYRO, DoubleUkf, is_spd, sigma_points
from robovac_localization.models import (
    BA,
    BG,
    D_W,
    DIM_X,
    FX,
    FY,
    HX,
    KW,
    S_WIN,
    SG,
    SW,
    TH,
    LocalizationConfig,
    V,
    W,
    X,
    Y,
    fast_process_noise,
    motion,
    residual_x,
    restart_window,
    state_add,
    state_mean,
    wheel_measurement,
    wheel_measurement_mean,
    wheel_noise,
    wheel_residual,
    wrap,
    yaw_rate_measurement,
)

CFG = LocalizationConfig()
NO_MAG = LocalizationConfig(use_magnetometer=False)
FAST_DT = 1.0 / CFG.fast_rate_hz
SLOW_DT = 1.0 / CFG.slow_rate_hz
K = CFG.fast_steps_per_slow
LEAD_S = 0.5 * FAST_DT          # the lead slow_step hands the wheel model
HELD = list(HELD_BY_GYRO)       # the states the gyro's update must not move
FREE = [W, BG]                  # what a rate gyro reads
CALIBRATION = [SG, KW, SW]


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


def lin_slow_hx(x, **_):
    """The slow filter calls its model with dt= and lead_s=; the linear one ignores them."""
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
        """The double UKF on the linear model: no window to restart, nothing held, a plain
        mean and residual of the slow measurement."""
        return DoubleUkf(CFG, x0=self.x0, p0=self.p0, fx=lin_fx, fast_hx=lin_fast_hx,
                         slow_hx=lin_slow_hx, fast_q=lambda cfg, dt, x=None: self.q,
                         fast_r=self.r_fast, slow_r=lambda cfg, dt: self.r_slow,
                         restart=None, consider=(), slow_z_mean=None, slow_residual=None)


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


def _filterpy_slow_update(ukf, z, hx, r, z_mean=None, residual_z=None, **hx_args):
    """The slow update as a second, sequential update after the fifth fast one. filterpy
    leaves sigmas_f at the fifth *prior*; a correct sequential update needs points of the
    current (fast posterior) estimate, which is what the double UKF's carried points are.
    The wheels' measurement has its own mean and residual (a heading): set for this update
    only, the gyro's stay plain."""
    ukf.sigmas_f = ukf.points_fn.sigma_points(ukf.x, ukf.P)
    fast = ukf.z_mean, ukf.residual_z
    ukf.z_mean, ukf.residual_z = z_mean, residual_z or np.subtract
    try:
        ukf.update(np.asarray(z), R=r, hx=hx, **hx_args)
    finally:
        ukf.z_mean, ukf.residual_z = fast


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
        _filterpy_slow_update(ref, z_slow, lin_slow_hx, prob.r_slow, dt=SLOW_DT, lead_s=LEAD_S)
        assert _close(ukf.x, ref.x), (ukf.x, ref.x)
        assert _close(ukf.P, ref.P), np.max(np.abs(ukf.P - ref.P))


def _turn(seed, th0=0.3, duration_s=5.0, v=0.2, w=0.6):
    """Noisy IMU and wheel samples of a steady turn (plus a little speed change): per
    window the wheels' mean speed and their heading th0 + w t (the integral of the true
    rate, with noise of about the tick quantization's)."""
    rng = np.random.default_rng(seed)
    out = []
    heading = th0
    for k in range(round(duration_s * CFG.slow_rate_hz)):
        fast = [(0.05 * math.sin(0.3 * k) + rng.normal(0.0, CFG.accel_noise_std),
                 w + rng.normal(0.0, CFG.gyro_noise_std)) for _ in range(K)]
        heading += w * SLOW_DT
        out.append((fast, (v + rng.normal(0.0, 0.02),
                           float(wrap(heading + rng.normal(0.0, 0.01))))))
    return out


def test_double_ukf_is_close_to_but_not_the_same_as_filterpy_on_the_nonlinear_model():
    """On the real motion model the carried points are not a fresh Cholesky draw, so the
    double UKF differs from filterpy's redraw-every-step UKF -- but only slightly. Both do
    the plain update here (nothing held) and both restart the wheels' window."""
    x0 = np.zeros(DIM_X)
    x0[TH], x0[V], x0[W] = 0.3, 0.2, 0.6
    p0 = np.diag([1e-4, 1e-4, 1e-3, 1e-2, 1e-2, 2.5e-5, 4e-4, 2.5e-3, 1e-12, 1e-8, 1e-4, 2.5e-5,
                  225.0, 225.0, 100.0, 100.0])
    # no magnetometer in filterpy's reference: its four states stay inert on both
    ukf = DoubleUkf(NO_MAG, x0=x0, p0=p0, consider=())
    ref = _filterpy_ukf(motion, yaw_rate_measurement, x0, p0, None,
                        np.array([[CFG.gyro_noise_std ** 2]]))
    max_pos, max_th, max_cal, max_any, max_p = 0.0, 0.0, 0.0, 0.0, 0.0
    for fast, (v_w, h_w) in _turn(seed=3):
        for a, g in fast:
            ukf.fast_step(FAST_DT, a, g)
            # the double UKF's Q sees its predicted mean; filterpy's predicted mean has
            # the v and omega of motion(x) exactly (both are linear in the points)
            ref.Q = fast_process_noise(CFG, FAST_DT, motion(ref.x, FAST_DT, a))
            ref.predict(FAST_DT, accel_x=a)
            ref.update(np.array([g]))
        ukf.slow_step(v_w, h_w)
        _filterpy_slow_update(ref, [v_w, h_w], wheel_measurement, wheel_noise(CFG, SLOW_DT),
                              wheel_measurement_mean, wheel_residual, dt=SLOW_DT, lead_s=LEAD_S)
        ref.x, ref.P = restart_window(ref.x, ref.P)
        assert ukf.x[S_WIN] == 0.0 and ukf.P[S_WIN, S_WIN] == 1e-12
        d = residual_x(ukf.x, ref.x)
        max_pos = max(max_pos, float(np.hypot(d[X], d[Y])))
        max_th = max(max_th, abs(float(d[TH])))
        max_cal = max(max_cal, float(np.max(np.abs(d[[BG, SG, KW, D_W, SW]]))))
        max_any = max(max_any, float(np.max(np.abs(d))))
        rel = np.abs(ukf.P - ref.P) / np.sqrt(np.outer(np.diag(ref.P), np.diag(ref.P)))
        max_p = max(max_p, float(np.max(rel)))
    assert abs(wrap(ukf.x[TH] - (0.3 + 0.6 * 5.0))) < 0.1      # it did turn 3 rad
    assert abs(wrap(ref.x[TH] - (0.3 + 0.6 * 5.0))) < 0.1
    # measured: 6.4e-6 m, 6.6e-7 rad, 2.1e-6 on the calibration states (6.8e-7 with the
    # wheels' turn slip at 0.02), and on P 0.6 % at most (the shape the points keep)
    assert max_pos < 2e-5 and max_th < 2e-6, (max_pos, max_th)
    assert max_cal < 5e-6, max_cal                 # bias, scales, curvature, wheel heading
    assert max_p < 0.02, max_p                     # P, relative to its standard deviations
    # The accelerometer bias included. Its variance once came out 3x smaller than
    # filterpy's (0.0043 vs 0.0131 after 5 s; an EKF on this model, exact for b_a, v and
    # s_win, which enter linearly, says 0.0131 too): _remap factored the carried spread
    # with a jitter of 1e-12, as large as the spread's smallest eigenvalue -- the window
    # restarted exactly, s_win - v dt - b_a dt^2 keeps the 1e-12 of s_win -- so the map
    # lost half of the first fast step's Q on b_a in every window.
    assert ukf.P[BA, BA] == pytest.approx(ref.P[BA, BA], rel=1e-6)
    assert ukf.P[BA, BA] == pytest.approx(0.0131, abs=1e-4)
    assert max_any > 1e-12          # not identical: the remap is not a redraw on this model


def test_the_carried_points_are_the_covariance_at_every_fast_step():
    """After every fast step the carried points' spread is P, exactly, also in the first
    step of a window, where the spread of the propagated points is nearly singular (the
    restarted accumulator s_win, known to 1e-12): the affine remap must not regularise
    the factor it inverts."""
    ukf = DoubleUkf(CFG)
    _warm(ukf, v=0.2, w=0.3)
    f = ukf.fast
    for k in range(3 * K):
        ukf.fast_step(FAST_DT, 0.05, 0.3)
        mean, spread = unscented_transform(ukf.points, f.Wm, f.Wc, None, state_mean, residual_x)
        scale = np.sqrt(np.outer(np.diag(ukf.P), np.diag(ukf.P)))
        assert np.max(np.abs(spread - ukf.P) / scale) < 1e-6, k
        assert np.allclose(residual_x(mean, ukf.x), 0.0, atol=1e-9)
        if k % K == K - 1:
            ukf.slow_step(0.2, _wheel_heading(ukf, 0.3))


def test_slow_step_hands_the_wheel_model_its_window_and_the_lead():
    calls = []

    def hx(x, **kwargs):
        calls.append(kwargs)
        return wheel_measurement(x, **kwargs)

    ukf = DoubleUkf(CFG, slow_hx=hx)
    for dt in (0.3, None):
        for _ in range(K):
            ukf.fast_step(FAST_DT, 0.0, 0.0)
        calls.clear()
        assert ukf.slow_step(0.0, 0.0, dt=dt)
        assert len(calls) == 2 * DIM_X + 1             # once per carried point
        assert all(c == {'dt': dt or SLOW_DT, 'lead_s': LEAD_S} for c in calls), calls[0]


# ----------------------------------------------------------------------------- angle wrap

def test_heading_mean_and_residual_wrap_across_pi():
    sig = np.zeros((2, DIM_X))
    sig[:, TH] = [math.pi - 0.01, -math.pi + 0.01]
    sig[:, X] = [1.0, 3.0]
    m = state_mean(sig, np.array([0.5, 0.5]))
    assert abs(wrap(m[TH] - math.pi)) < 1e-12 and m[X] == pytest.approx(2.0)
    assert residual_x(sig[0], sig[1])[TH] == pytest.approx(-0.02)
    assert residual_x(sig[1], sig[0])[TH] == pytest.approx(0.02)
    dx = np.zeros(DIM_X)
    dx[TH] = 0.02
    assert state_add(sig[0], dx)[TH] == pytest.approx(-math.pi + 0.01)
    # Merwe points around pi - 0.001 straddle the cut; their mean is still pi - 0.001
    pts = sigma_points(CFG)
    x = np.zeros(DIM_X)
    x[TH], x[V] = math.pi - 0.001, 0.1
    s = pts.sigma_points(x, np.diag([1e-4, 1e-4, 1e-2, 1e-4, 1e-4, 1e-6, 4e-4, 2.5e-3,
                                     1e-12, 1e-8, 0.01, 2.5e-5, 225.0, 225.0, 100.0, 100.0]))
    assert np.any(s[:, TH] < 0) and np.all(np.abs(s[:, TH]) <= math.pi)
    assert state_mean(s, pts.Wm)[TH] == pytest.approx(math.pi - 0.001, abs=1e-9)
    assert abs(np.dot(pts.Wm, s[:, TH]) - (math.pi - 0.001)) > 0.1   # a plain mean fails


def _run_turn(th0, v=0.2, w=0.5, duration_s=3.0):
    """A steady turn the filter starts in, with perfect sensors. The truth advances by the
    motion model; the wheels give its mean speed per window and the heading integrated from
    th0 + w lead_s: the filter's heading (the rectangle rule on the last omega) trails a
    turn's true heading by half a fast step of it, and slow_step's lead_s says so."""
    x0 = np.zeros(DIM_X)
    x0[TH], x0[V], x0[W] = th0, v, w
    ukf = DoubleUkf(CFG, x0=x0)
    truth = x0.copy()
    heading = th0 + w * LEAD_S
    est, tru = [ukf.x.copy()], [truth.copy()]
    for _ in range(round(duration_s * CFG.slow_rate_hz)):
        for _ in range(K):
            ukf.fast_step(FAST_DT, 0.0, w)
            truth = motion(truth, FAST_DT)
            heading += w * FAST_DT
            est.append(ukf.x.copy())
            tru.append(truth.copy())
        ukf.slow_step(v, float(wrap(heading)))
        est[-1] = ukf.x.copy()
    return np.array(est), np.array(tru), ukf


def test_turning_through_pi_keeps_heading_wrapped_and_position_continuous():
    """Perfect data: the estimate follows the truth through the cut. Not to 1e-6 any more:
    the gyro reads (1 + s_g) omega, whose unscented mean carries cov(s_g, omega), so the
    calibration states breathe a little even on perfect data (measured: 2e-4 rad, 9e-5 m,
    2e-4 in v and omega over the 3 s)."""
    th0 = math.pi - 0.3
    est, tru, ukf = _run_turn(th0)
    assert np.any(est[:, TH] > 3.0) and np.any(est[:, TH] < -3.0)     # it crossed the cut
    assert np.all(est[:, TH] > -math.pi) and np.all(est[:, TH] <= math.pi)
    assert np.all(np.abs(wrap(est[:, TH] - tru[:, TH])) < 1e-3)
    assert np.allclose(est[:, :2], tru[:, :2], atol=5e-4)
    step = np.hypot(*np.diff(est[:, :2], axis=0).T)
    assert np.all(step <= 0.2 * FAST_DT * 1.01)                         # no jump
    assert np.allclose(est[:, V:W + 1], [0.2, 0.5], atol=1e-3)
    assert is_spd(ukf.P) and ukf.health.resets == 0
    # the same turn half a turn earlier never crosses: the crossing run is its rotation by pi
    ref, _, _ = _run_turn(th0 - math.pi)
    assert np.all(np.abs(ref[:, TH]) < 3.0)
    assert np.allclose(est[:, :2], -ref[:, :2], atol=1e-7)
    assert np.all(np.abs(wrap(est[:, TH] - ref[:, TH] - math.pi)) < 1e-7)
    assert np.allclose(est[:, [V, W, BG, SG, KW, S_WIN, D_W]],
                       ref[:, [V, W, BG, SG, KW, S_WIN, D_W]], atol=1e-7)


# ----------------------------------------------------------------------------- NaN and gate

def _wheel_heading(ukf, w=0.1):
    """The wheels' heading for the helpers' robot, which turns at w from the start: every
    fast step here lasts FAST_DT (one dropped for a bad dt is no time), so it is w times
    the time the filter has run."""
    return float(wrap(w * FAST_DT * ukf.health.fast_steps))


def _warm(ukf, n_slow=4, v=0.2, w=0.1):
    """Drive the helpers' robot at v. A fresh filter sees it start from rest: the IMU
    says it accelerates over the first window and the wheels give that window's mean
    speed, v / 2 (a jump to v would be a 5-sigma surprise to the wheels' window mean)."""
    for _ in range(n_slow):
        start = ukf.health.fast_steps == 0
        for _ in range(K):
            ukf.fast_step(FAST_DT, v / SLOW_DT if start else 0.0, w)
        ukf.slow_step(0.5 * v if start else v, _wheel_heading(ukf, w))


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
    # wheels: nothing fused, and the window is not restarted (the next one spans both)
    x, p, slow = ukf.x.copy(), ukf.P.copy(), ukf.health.slow_steps
    assert x[S_WIN] == pytest.approx(0.2 * K * FAST_DT, rel=0.1)
    heading = _wheel_heading(ukf)
    assert ukf.slow_step(bad, heading) is False
    assert ukf.slow_step(0.2, bad) is False
    assert ukf.slow_step(0.2, heading, dt=0.0) is False
    assert ukf.slow_step(0.2, heading, dt=-0.25) is False
    assert ukf.slow_step(0.2, heading, dt=math.nan) is False
    assert ukf.health.nan_dropped == 7 and ukf.health.slow_steps == slow
    assert np.allclose(ukf.x, x) and np.allclose(ukf.P, p)
    for _ in range(K):
        ukf.fast_step(FAST_DT, 0.0, 0.1)
    assert ukf.x[S_WIN] == pytest.approx(0.2 * 2 * K * FAST_DT, rel=0.1)
    assert ukf.slow_step(0.2, _wheel_heading(ukf), dt=2 * SLOW_DT) is True
    assert ukf.x[S_WIN] == 0.0
    _warm(ukf)
    assert np.all(np.isfinite(ukf.x)) and is_spd(ukf.P) and ukf.health.resets == 0
    assert abs(ukf.x[V] - 0.2) < 0.02 and abs(ukf.x[W] - 0.1) < 0.02
    assert abs(wrap(ukf.x[TH] - _wheel_heading(ukf))) < 0.02


def test_mahalanobis_gate_rejects_a_100_sigma_gyro_outlier():
    # the heading-slip rule off: it would re-anchor the 1 rad wheel slip below before
    # the gate saw it (test_wheels_that_slip_round_are_re_anchored_not_followed)
    gated = DoubleUkf(LocalizationConfig(mahalanobis_gate=5.0, heading_slip_gate=0.0))
    open_ = DoubleUkf(LocalizationConfig(mahalanobis_gate=0.0, heading_slip_gate=0.0))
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
    assert gated.slow_step(0.2, _wheel_heading(gated)) is True
    assert gated.health.gated == 1 and is_spd(gated.P)
    # a wheel outlier is gated on the slow filter too, in speed and in heading (a 1 rad
    # slip); the window restarts all the same: the next one starts at this sample
    keep = [i for i in range(DIM_X) if i != S_WIN]
    for n, (v, dh) in enumerate([(50.0, 0.0), (0.2, 1.0)]):
        for _ in range(K):
            gated.fast_step(FAST_DT, 0.0, 0.1)
        x = gated.x.copy()
        assert x[S_WIN] > 0.02
        assert gated.slow_step(v, _wheel_heading(gated) + dh) is False
        assert gated.health.gated == 2 + n and np.allclose(gated.x[keep], x[keep])
        assert gated.x[S_WIN] == 0.0


# ----------------------------------------------------------------------------- covariance health

def test_covariance_stays_symmetric_positive_definite_over_10k_random_steps():
    rng = np.random.default_rng(11)
    ukf = DoubleUkf(CFG)
    v, w = 0.0, 0.0
    heading, travelled, span = 0.0, 0.0, 0.0
    min_eig = math.inf
    for k in range(10_000):
        a = rng.normal(0.0, 0.3)
        v = float(np.clip(v + a * FAST_DT, -0.3, 0.3))
        w = float(np.clip(w + rng.normal(0.0, 0.3), -2.0, 2.0))
        dt = FAST_DT * rng.uniform(0.5, 1.5)
        ukf.fast_step(dt, a + rng.normal(0.0, CFG.accel_noise_std),
                      w + rng.normal(0.0, CFG.gyro_noise_std))
        heading += w * dt
        travelled += v * dt
        span += dt
        if k % K == K - 1:
            ukf.slow_step(travelled / span + rng.normal(0.0, 0.03),
                          float(wrap(heading + rng.normal(0.0, 0.02))), dt=span)
            travelled = span = 0.0
        p = ukf.P
        assert np.array_equal(p, p.T)
        min_eig = min(min_eig, float(np.linalg.eigvalsh(p)[0]))
        assert min_eig > 0.0, k
        assert np.all(np.isfinite(ukf.x)) and -math.pi < ukf.x[TH] <= math.pi
    assert ukf.health.resets == 0 and ukf.health.fast_steps == 10_000
    assert ukf.health.slow_steps == 2_000
    assert abs(wrap(ukf.x[TH] + ukf.x[D_W] - heading)) < 0.1     # it kept up with the wheels


def _bad_matrix():
    p = np.diag([1e-4, 1e-4, 1e-4, 1e-2, -1e-2, 1e-6, 4e-4, 2.5e-3, 1e-12, 1e-8, 0.01, 2.5e-5,
                 225.0, 225.0, 100.0, 100.0])
    assert np.linalg.eigvalsh(p)[0] < 0
    return p


def test_a_lost_covariance_in_the_slow_filter_resets_to_the_last_good_state():
    ukf = DoubleUkf(CFG)
    _warm(ukf)
    for _ in range(K):
        ukf.fast_step(FAST_DT, 0.0, 0.1)
    good_x, good_p = ukf.x.copy(), ukf.P.copy()
    ukf.P = _bad_matrix()
    ukf.slow_step(0.2, _wheel_heading(ukf))
    assert ukf.health.resets == 1
    assert ukf.health.last_reset.startswith('slow filter')
    # the wheels' window (s_win) is left out: that it restarts is the test below
    keep = [i for i in range(DIM_X) if i != S_WIN]
    assert np.array_equal(ukf.x[keep], good_x[keep])
    assert np.array_equal(ukf.P[np.ix_(keep, keep)], good_p[np.ix_(keep, keep)])
    _warm(ukf)                                  # and it runs on from there
    assert ukf.health.resets == 1 and is_spd(ukf.P) and np.all(np.isfinite(ukf.x))


def test_a_reset_in_the_slow_filter_still_restarts_the_wheels_window():
    ukf = DoubleUkf(CFG)
    _warm(ukf)
    for _ in range(K):
        ukf.fast_step(FAST_DT, 0.0, 0.1)
    ukf.P = _bad_matrix()
    ukf.slow_step(0.2, _wheel_heading(ukf))
    assert ukf.health.resets == 1
    for _ in range(K):
        ukf.fast_step(FAST_DT, 0.0, 0.1)
    # measured: s_win is 0.1 m here (two windows) and the next step pulls v to 0.08 m/s
    assert ukf.x[S_WIN] == pytest.approx(0.2 * SLOW_DT, rel=0.1)
    ukf.slow_step(0.2, _wheel_heading(ukf))
    assert abs(ukf.x[V] - 0.2) < 0.02


def test_a_lost_covariance_in_the_fast_filter_resets_to_the_last_good_state():
    broken = {'on': False}

    def q(cfg, dt, x=None):
        return _bad_matrix() if broken['on'] else fast_process_noise(cfg, dt, x)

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


# ----------------------------------------------------------------------------- consider update

def test_the_gyro_update_moves_only_the_rate_and_the_bias():
    """The gyro cannot tell its scale from an unmodelled yaw acceleration, so its update
    is a consider (Schmidt) update on every state but omega and b_g: their gain rows are
    zero, P follows the Joseph form for that gain. omega, b_g and their covariance are
    then exactly the plain update's, the held block keeps its prior, and
    P = P_plain + D S D^T stays SPD. The wheels' update is not held: it moves s_g, k_w
    and s_w through the cross-covariances with omega (and the wheel heading) that the
    steps built.

    The moment: the second gyro sample of a turn from a straight drive. omega's prior is
    the first sample's, not yet correlated with s_g, so a plain update reads the yaw
    acceleration as scale (it moves s_g by 0.0005 here, a twentieth of its prior sigma)."""
    held = DoubleUkf(CFG)
    _warm(held, v=0.2, w=0.0)                   # straight: the wheels' heading stays 0
    rates = [0.5, 0.6, 0.6, 0.6, 0.6]           # then a turn, one window of it
    held.fast_step(FAST_DT, 0.0, rates[0])
    plain = copy.deepcopy(held)
    plain.consider = ()
    predicted = copy.deepcopy(held)             # the same step without a gyro reading
    assert not predicted.fast_step(FAST_DT, 0.0, math.nan)
    prior = predicted.x, predicted.P
    assert held.fast_step(FAST_DT, 0.0, rates[1]) and plain.fast_step(FAST_DT, 0.0, rates[1])
    assert np.allclose(held.x[HELD], prior[0][HELD], rtol=0, atol=1e-12)
    assert abs(plain.x[SG] - prior[0][SG]) > 2.5e-4         # the plain update moves it
    assert np.allclose(held.x[FREE], plain.x[FREE], rtol=0, atol=1e-12)
    assert np.allclose(held.P[FREE], plain.P[FREE], rtol=0, atol=1e-15)
    assert np.allclose(held.P[np.ix_(HELD, HELD)], prior[1][np.ix_(HELD, HELD)],
                       rtol=1e-9, atol=1e-13)
    assert plain.P[SG, SG] < 0.999 * prior[1][SG, SG]
    assert is_spd(held.P)
    assert np.linalg.eigvalsh(held.P - plain.P)[0] > -1e-15
    # the rest of the window: still held; then the wheels move both
    for rate in rates[2:]:
        held.fast_step(FAST_DT, 0.0, rate)
    assert held.x[CALIBRATION] == pytest.approx(prior[0][CALIBRATION], abs=1e-12)
    before = held.x.copy()
    assert held.slow_step(0.2, sum(rates) * FAST_DT)
    assert np.all(np.abs(held.x[CALIBRATION] - before[CALIBRATION]) > 5e-5), \
        held.x[CALIBRATION] - before[CALIBRATION]
    corr = held.P / np.sqrt(np.outer(np.diag(held.P), np.diag(held.P)))
    # measured: -0.48 and -0.066
    assert abs(corr[SG, W]) > 0.1 and abs(corr[KW, W]) > 0.01, (corr[SG, W], corr[KW, W])
    assert is_spd(held.P)


def test_turning_on_the_spot_the_heading_follows_the_gyro():
    """Six turns on the spot, all one way (2160 degrees), with a true gyro and no other
    sensor: the heading must be the gyro's integral. It was not while the gyro's update
    moved every state but the calibration: omega's prior correlation with the heading
    (through s_g) is proportional to omega and the innovation is the rate's change, so
    each update moved the heading by about c omega (delta omega), which sums to
    -c/2 sum (delta omega)^2 over a turn, of one sign for every turn. That filter ended
    113-116 degrees off over seeds 0-3 (bench-motion's passage run: 14 degrees in 55 s,
    with the wheels and the magnetometer fused); holding the heading ends 0.5-2.9 off,
    the gyro noise's random walk."""
    rng = np.random.default_rng(0)
    ukf = DoubleUkf(NO_MAG)
    ramp_s, w_max = 0.15, 1.5
    knots = [(0.0, 0.0)]
    for _ in range(12):                         # stand 1 s, then half a turn
        for duration, w in ((1.0, 0.0), (ramp_s, w_max), (math.pi / w_max - ramp_s, w_max),
                            (ramp_s, 0.0)):
            knots.append((knots[-1][0] + duration, w))
    knots = np.array(knots)
    h = 1e-3                                    # the truth, finely integrated
    t = np.arange(0.0, knots[-1, 0], h)
    w = np.interp(t, knots[:, 0], knots[:, 1])
    th = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * h)])
    stride = round(FAST_DT / h)
    worst = 0.0
    for k in range(1, len(t) // stride):
        i = k * stride
        assert ukf.fast_step(FAST_DT, 0.0, w[i] + rng.normal(0.0, NO_MAG.gyro_noise_std))
        if k % K == 0:
            ukf.slow_step(math.nan, math.nan)   # no wheels: the gyro alone
        worst = max(worst, abs(float(wrap(ukf.x[TH] - th[i]))))
    assert th[-1] > 6 * math.pi - 0.01
    assert worst < math.radians(5.0), math.degrees(worst)


# ----------------------------------------------------------------------------- calibration

def _stop_and_go(v_max=0.25, w_max=1.2, ramp_s=0.3):
    """Knots (t, v, w) of a piecewise-linear drive: stand, drive straight, stand, turn on
    the spot (both directions, several angles), repeat, for about 120 s."""
    knots = [(0.0, 0.0, 0.0)]

    def to(duration, v, w):
        knots.append((knots[-1][0] + duration, v, w))

    turns = (math.pi / 2, -math.pi, math.pi / 3, -math.pi / 2, 2 * math.pi / 3, -math.pi / 3)
    i = 0
    while knots[-1][0] < 115.0:
        to(2.0, 0.0, 0.0)                           # stand
        to(0.5, v_max, 0.0)
        to(3.0 + i % 3, v_max, 0.0)                 # drive straight
        to(0.5, 0.0, 0.0)
        to(1.0, 0.0, 0.0)
        angle = turns[i % len(turns)]
        w = math.copysign(w_max, angle)
        to(ramp_s, 0.0, w)
        to(abs(angle) / w_max - ramp_s, 0.0, w)     # turn on the spot
        to(ramp_s, 0.0, 0.0)
        i += 1
    to(2.0, 0.0, 0.0)
    return np.array(knots)


def _calibration_run(bias=0.01, scale=0.02, curvature=0.02, seed=0, config=None,
                     standstill=True):
    """The stop-and-go drive through the double UKF: the gyro reads (1 + scale) w + bias
    (sampled at its stamps, with its noise); the wheels are perfect but curve by
    `curvature` rad per metre: their heading is the true one plus curvature * distance.
    With `standstill`, the filter is told when the wheels have stood still for
    standstill_s, as the Localizer tells it. Returns the filter, the true final heading
    and the truth's trace per slow step."""
    config = config or CFG
    knots = _stop_and_go()
    h = 1e-3                                        # the truth, finely integrated
    t = np.arange(0.0, knots[-1, 0] + h / 2, h)
    v = np.interp(t, knots[:, 0], knots[:, 1])
    w = np.interp(t, knots[:, 0], knots[:, 2])
    th = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * h)])
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * h)])
    moving = (np.abs(v) > 0) | (np.abs(w) > 0)
    last_moved = np.maximum.accumulate(np.where(moving, t, -np.inf))
    rng = np.random.default_rng(seed)
    ukf = DoubleUkf(config)
    stride = round(FAST_DT / h)
    gyro_heading, trace = 0.0, []
    for k in range(1, round(knots[-1, 0] / FAST_DT) + 1):
        i, i0 = k * stride, (k - 1) * stride
        gyro = (1.0 + scale) * w[i] + bias + rng.normal(0.0, config.gyro_noise_std)
        accel = (v[i] - v[i0]) / FAST_DT + rng.normal(0.0, config.accel_noise_std)
        still = standstill and t[i] - last_moved[i] >= config.standstill_s
        ukf.fast_step(FAST_DT, accel, gyro, still)
        gyro_heading += gyro * FAST_DT
        if k % K == 0:
            j = (k - K) * stride
            assert ukf.slow_step((s[i] - s[j]) / SLOW_DT, float(wrap(th[i] + curvature * s[i])))
            trace.append((t[i], th[i], s[i], gyro_heading, *ukf.x))
    return ukf, np.array(trace)


# A gyro 2 % off is two sigma of the default prior (1 %): the calibration tests admit it.
CAL_CFG = LocalizationConfig(gyro_scale_std=0.02)


def test_the_two_sensors_calibrate_gyro_bias_gyro_scale_and_wheel_curvature():
    """Stop-and-go with on-the-spot turns both ways: standing still pins the bias (the
    zero angular-rate update), turns on the spot (wheel heading good, no curvature) the
    gyro's scale against the wheels' (s_g - s_w: which of the two is off, turns cannot
    tell, so the split follows the priors, 2 % and 0.5 %), straight drives (gyro good)
    the wheels' curvature. Over 12 noise seeds the final errors were at most 19 % (bias:
    the last stand's 2 s of gyro samples), 9 % (scale) and 27 % (curvature; 41 % without
    the standstill update, whose bias the 4 s straights need: there the bias's remaining
    0.002 rad/s is 40 % of the curvature's 0.02 rad); the final heading error was at most
    0.12 rad (0.14 during the run) against 1.1-1.2 rad for the gyro alone and 0.27 rad
    for the wheels alone. Seed 0 ends 11 %, 5 % and 12 % off, and 0.033 rad. The
    tolerances (25 %, 15 %, 40 %, 3 sigma) hold for all 12 seeds."""
    bias, scale, curvature = 0.01, 0.02, 0.02
    ukf, trace = _calibration_run(bias, scale, curvature, config=CAL_CFG)
    t, th, s, gyro_heading = trace[-1, :4]
    x = trace[-1, 4:]
    assert t > 115.0 and s > 10.0
    assert np.all(np.abs(np.diff(trace[:, 2])) < 0.1)          # it stood, drove, turned
    assert np.ptp(np.unwrap(trace[:, 1])) > 2 * math.pi / 3
    assert ukf.health.standstill_updates > 500
    p = ukf.P
    relative = x[SG] - x[SW], math.sqrt(p[SG, SG] + p[SW, SW] - 2.0 * p[SG, SW])
    for (value, sd), truth, tol in (((x[BG], math.sqrt(p[BG, BG])), bias, 0.25),
                                    (relative, scale, 0.15),
                                    ((x[KW], math.sqrt(p[KW, KW])), curvature, 0.4)):
        assert abs(value - truth) < tol * truth, (value, truth, sd)
        assert abs(value - truth) < 3.0 * sd, (value, truth, sd)      # and it knows it
    assert relative[1] < 0.3 * CAL_CFG.gyro_scale_std
    assert math.sqrt(p[KW, KW]) < 0.25 * CAL_CFG.wheel_curvature_std
    # the heading: better than either sensor alone
    err = abs(float(wrap(x[TH] - th)))
    gyro_only = abs(float(wrap(gyro_heading - th)))
    wheels_only = curvature * s
    assert gyro_only > 1.0 and wheels_only > 0.2
    assert err < 0.5 * min(gyro_only, wheels_only), (err, gyro_only, wheels_only)
    heading_errors = np.abs(wrap(trace[:, 4 + TH] - trace[:, 1]))
    assert np.max(heading_errors) < 0.2, np.max(heading_errors)
    assert ukf.health.resets == ukf.health.gated == 0 and is_spd(ukf.P)


def test_standing_still_the_wheels_pin_the_gyro_bias_within_seconds():
    """Still, the wheels' heading does not move (d_w neither: no travel, no turn), so any
    gyro rate is bias; here without the zero-rate update (the filter is not told it
    stands), the wheels alone. Their reading repeats, a bound, not a new measurement
    (_repeated_heading): the heading drifts to the band's edge, 2.2 deg, and is held
    there, and the pull brings the bias estimate to 42-59 % of the truth after 10 s and
    69-95 % after 20 s (8 seeds; seed 0: 56 % and 85 %). Fused as new at every slow step,
    as before, the repeats pulled harder (80-96 % after 10 s, the heading within
    0.8 deg), and they pulled theta onto the reading's quantization error too (the test
    below)."""
    bias = 0.01
    rng = np.random.default_rng(0)
    ukf = DoubleUkf(CFG)
    est, fast = {}, []
    for k in range(1, round(20.0 / FAST_DT) + 1):
        ukf.fast_step(FAST_DT, rng.normal(0.0, CFG.accel_noise_std),
                      bias + rng.normal(0.0, CFG.gyro_noise_std))
        fast.append(ukf.x.copy())
        if k % K == 0:
            assert ukf.slow_step(0.0, 0.0, ticked=k == K)      # then the same reading
            est[round(k * FAST_DT, 6)] = ukf.x.copy()
    fast = np.array(fast)
    # the heading is held at the band's edge (measured at most 2.93 deg over 8 seeds);
    # omega follows the gyro's noise (0.01) but its mean settles near zero
    assert np.max(np.abs(fast[:, TH])) < math.radians(3.5)
    assert np.max(np.abs(fast[:, W])) < 0.06
    assert abs(np.mean(fast[len(fast) // 2:, W])) < 0.004
    assert est[1.0][BG] < 0.3 * bias                # it starts from the calibration's zero
    assert 0.35 * bias < est[10.0][BG] < bias, est[10.0][BG]
    assert abs(est[20.0][BG] - bias) < 0.25 * bias, est[20.0][BG]
    assert abs(est[20.0][BG] - bias) < 3.0 * math.sqrt(ukf.P[BG, BG])
    # standing still says nothing about the scale or the curvature: they stay put
    assert abs(ukf.x[SG]) < 0.1 * CFG.gyro_scale_std
    assert abs(ukf.x[KW]) < 0.1 * CFG.wheel_curvature_std
    assert ukf.P[SG, SG] > 0.9 * CFG.gyro_scale_std ** 2
    assert ukf.P[KW, KW] > 0.9 * CFG.wheel_curvature_std ** 2


# ----------------------------------------------------------------------------- standing still

def _stand(ukf, seconds, bias, seed=0, still=True, rate=0.0, noise=CFG.gyro_noise_std):
    """`seconds` of a gyro reading rate + bias (and its noise) on wheels that do not tick
    -- told `still`, as if the encoders had missed a turn at rate -- and a wheels' heading
    of rate * t; or, with rate a function of the time, a creep within a tick (the
    wheels' heading stays at zero)."""
    rng = np.random.default_rng(seed)
    for k in range(1, round(seconds / FAST_DT) + 1):
        w = rate(k * FAST_DT) if callable(rate) else rate
        ukf.fast_step(FAST_DT, rng.normal(0.0, CFG.accel_noise_std),
                      w + bias + rng.normal(0.0, noise), still)
        if k % K == 0:      # a wheels' heading that stays is the reading before again
            assert ukf.slow_step(0.0, 0.0 if callable(rate) else float(wrap(rate * k * FAST_DT)),
                                 ticked=not callable(rate) and rate != 0.0)


def test_standing_still_the_zero_rate_update_reads_the_bias_in_a_second():
    """Told that the wheels stand still, the filter fuses omega = 0 at every fast step
    once the gyro's window (standstill_s: 5 samples) is full, so every gyro sample is a
    sample of the bias: 1 s of them (16 samples of the MPU9250's 0.005 rad/s) gives a
    residual bias of 0.005 rad/s to 0.0023 (1 sigma), where the wheels' heading alone,
    quantized to a tick, needs 10 s for 80-96 % of it (the test above). Over 8 seeds the
    estimate was at 59-100 % of the bias after 1 s (seed 0: 89 %); the wheels alone at
    7-14 %."""
    bias = 0.005
    plain, still = DoubleUkf(CFG), DoubleUkf(CFG)
    _stand(plain, 1.0, bias, still=False, noise=0.005)
    _stand(still, 1.0, bias, noise=0.005)
    assert plain.health.standstill_updates == 0 and still.health.standstill_updates == 16
    assert plain.x[BG] < 0.3 * bias                             # the wheels: barely started
    assert abs(still.x[BG] - bias) < 0.5 * bias, still.x[BG]
    sd = math.sqrt(still.P[BG, BG])
    assert sd < 0.5 * math.sqrt(plain.P[BG, BG]) and abs(still.x[BG] - bias) < 3.0 * sd
    assert abs(still.x[W]) < 1e-3 and still.P[W, W] < 4e-6      # omega pinned at zero
    # standstill says nothing about the scales or the curvature
    for i, prior in ((SG, CFG.gyro_scale_std), (KW, CFG.wheel_curvature_std),
                     (SW, CFG.wheel_turn_scale_std)):
        assert abs(still.x[i]) < 0.05 * prior and still.P[i, i] > 0.9 * prior ** 2
    assert is_spd(still.P) and still.health.resets == 0
    # nor about v: it stays the wheels' and the accelerometer's business
    assert still.P[V, V] == pytest.approx(plain.P[V, V], rel=0.05)


def test_the_zero_rate_update_moves_only_the_rate_and_the_bias():
    """Standing still says omega = 0, so what the gyro reads is its bias: the zero-rate
    update is a consider update like the gyro's, moving omega and b_g only. It was a
    plain one, and the turns before a standstill leave omega correlated with s_g (and
    the heading), so each standstill that began with the body still creeping (within
    the 0.03 rad/s gate, the encoders not ticking) taught s_g: on bench-motion's passage
    run (seed 1) the standstills moved s_g by +0.0045 in 50 s, from the true 0.013 to
    0.018, and the heading then lost 2 % of every turn (7 degrees in 30 s of looks and
    back-offs). Replaying that run's bags through both: ATE 4.9 -> 2.6 cm."""
    held = DoubleUkf(CFG)
    _warm(held, v=0.0, w=1.0)                   # turning on the spot
    for _ in range(3):                          # the turn ends; the body creeps on
        held.fast_step(FAST_DT, 0.0, 0.02)
    plain = copy.deepcopy(held)
    plain.consider = ()
    prior = held.x.copy(), held.P.copy()
    held._zero_rate()
    plain._zero_rate()
    assert np.allclose(held.x[HELD], prior[0][HELD], rtol=0, atol=1e-12)
    assert abs(plain.x[SG] - prior[0][SG]) > 3e-4           # measured: the plain one, 6.7e-4
    assert np.allclose(held.x[FREE], plain.x[FREE], rtol=0, atol=1e-12)
    assert abs(held.x[W]) < 0.2 * abs(prior[0][W])          # omega pinned towards zero
    assert np.allclose(held.P[np.ix_(HELD, HELD)], prior[1][np.ix_(HELD, HELD)],
                       rtol=1e-9, atol=1e-13)
    assert is_spd(held.P)


def test_no_zero_rate_update_while_the_gyro_sees_a_turn_the_encoders_missed():
    """A turn starts before the first encoder tick: 'still' wheels with a gyro at 0.3
    rad/s are a slow start, not a bias -- the gate (the window's mean within 0.008 rad/s
    of the bias) skips the update, and the bias is left alone."""
    ukf = DoubleUkf(CFG)
    _stand(ukf, 1.0, 0.0, rate=0.3)
    assert ukf.health.standstill_updates == 0
    assert abs(ukf.x[BG]) < 0.003 and abs(ukf.x[W] - 0.3) < 0.05
    off = DoubleUkf(LocalizationConfig(standstill_gyro_gate=0.0))      # 0 switches it off
    _stand(off, 1.0, 0.01)
    assert off.health.standstill_updates == 0


def test_a_body_creeping_within_a_tick_is_not_read_as_the_bias():
    """After a look or a back-off the body creeps on for seconds, yawing at a few
    hundredths of a rad/s while neither wheel ticks (3.4 degrees in 3 s here: 7 mm of
    wheel travel, under a tick). The zero-rate update reads the gyro as its bias only
    where the window's mean is within 0.008 rad/s of it; a gate on each sample at
    0.03 rad/s (before) took the creep in as the bias, 0.012-0.013 rad/s of it over 4
    seeds, where the window's gate leaves 0.0035-0.0046."""
    creep = lambda t: 0.02 + 0.015 * math.sin(2 * math.pi * 0.7 * t)       # noqa: E731
    for seed in range(2):
        window, per_sample = DoubleUkf(CFG), DoubleUkf(
            dataclasses.replace(CFG, standstill_gyro_gate=0.03))
        for ukf in (window, per_sample):
            _stand(ukf, 2.0, 0.0, seed=seed, noise=0.005)        # the bias is known: zero
            assert abs(ukf.x[BG]) < 0.002
            _stand(ukf, 3.0, 0.0, seed=seed + 10, noise=0.005, rate=creep)
        assert per_sample.x[BG] > 0.01, per_sample.x[BG]
        assert window.x[BG] < 0.006, window.x[BG]


def test_a_bias_beyond_the_standstill_gate_comes_back_through_the_wheels():
    """The window's gate locks the zero-rate update out while the estimate is more than
    0.008 rad/s off the bias; standing still, the wheels' unchanging heading pulls the
    estimate in once the heading has drifted beyond heading_repeat_band sigmas of the
    reading's quantization (2.2 deg: a repeated reading tells a bound, not a new
    measurement, _repeated_heading), and once the bias is within the gate the update
    takes over. A bias 0.015 rad/s off: no update for 2-3 s, then within 0.002 of it by
    8-9.5 s, the heading at most 2.8 deg off on the way (4 seeds; fusing each repeat as
    new, 2.5-3 s and 0.8 deg, but see the test below)."""
    bias = 0.015
    ukf = DoubleUkf(CFG)
    _stand(ukf, 1.0, bias, noise=0.005)
    assert ukf.health.standstill_updates == 0                # locked out at first ...
    worst = 0.0
    for k in range(22):
        _stand(ukf, 0.5, bias, seed=k + 1, noise=0.005)
        worst = max(worst, abs(ukf.x[TH]))
    assert ukf.health.standstill_updates > 20                # ... not for long
    assert abs(ukf.x[BG] - bias) < 0.002, ukf.x[BG]
    assert worst < math.radians(3.5), math.degrees(worst)
    assert is_spd(ukf.P) and ukf.health.resets == 0


@pytest.mark.parametrize('band', [CFG.heading_repeat_band, 0.0])
def test_a_wheels_heading_that_repeats_does_not_pull_theta_onto_its_quantization(band):
    """The wheels' heading moves in whole ticks (2.7 deg of heading per tick of one
    wheel). A turn on the spot that ends half a tick past one leaves the reading 1.3 deg
    off the truth; standing still, that reading repeats with the same error at every
    slow step. Fused as new each time (band 0) they pulled theta 1.15-1.19 deg onto it
    in 30 s and believed theta + d_w to 0.38 deg (on a bench-motion dock, 150 s of them:
    0.05 deg); read as a bound (the default) theta stays with the gyro, within 0.15 deg
    of the truth, and the belief at 1.6 deg (4 seeds)."""
    cfg = dataclasses.replace(CFG, heading_repeat_band=band)
    tick = CFG.tick_m / CFG.wheel_base_m
    for seed in range(2):
        ukf, rng = DoubleUkf(cfg), np.random.default_rng(seed)
        turn = 31.5 * tick
        n = round(turn / FAST_DT)                 # 1 rad/s or so
        truth = 0.0
        for k in range(1, n + round(30.0 / FAST_DT) + 1):
            rate = turn / (n * FAST_DT) if k <= n else 0.0
            truth += rate * FAST_DT
            ukf.fast_step(FAST_DT, rng.normal(0.0, CFG.accel_noise_std),
                          rate + rng.normal(0.0, 0.005), k > n)
            if k % K == 0:
                reading = math.floor(truth / tick + 1e-9) * tick
                assert ukf.slow_step(0.0, float(wrap(reading)), ticked=k <= n)
        error = abs(float(wrap(ukf.x[TH] - truth)))
        belief = math.sqrt(ukf.P[TH, TH] + ukf.P[D_W, D_W] + 2 * ukf.P[TH, D_W])
        if band:
            assert error < math.radians(0.3), math.degrees(error)
            assert belief > math.radians(1.0), math.degrees(belief)
        else:
            assert error > math.radians(0.9), math.degrees(error)
            assert belief < math.radians(0.5), math.degrees(belief)


def _pushed_round(ukf, start, wheel_turn_rad, seconds, seed=0):
    """Standing against a wall, the wheels spin round while the body does not turn (the
    gyro reads 0): the wheels' heading sweeps from start by wheel_turn_rad."""
    rng = np.random.default_rng(seed)
    n = round(seconds / FAST_DT)
    for k in range(1, n + 1):
        ukf.fast_step(FAST_DT, rng.normal(0.0, CFG.accel_noise_std),
                      rng.normal(0.0, CFG.gyro_noise_std), False)
        if k % K == 0:
            ukf.slow_step(0.0, float(wrap(start + wheel_turn_rad * k / n)))


def test_wheels_that_slip_round_are_re_anchored_not_followed():
    """Gyrodometry (Borenstein and Feng): when the wheels' heading runs away from the
    gyro's by more than heading_slip_gate sigma in a window, the wheels slipped; their
    heading error d_w takes the innovation, so theta and the gyro bias stay with the
    gyro. In bench-motion's passage run a body pushed round at a jamb (wheels -3 deg,
    body +22 deg in 1.5 s) turned the estimate 6 deg and the bias by +0.005 rad/s.
    A slip slower than a tick's quantization allows (the gate is ~0.1 rad per 0.25 s
    window) is fused like any reading."""
    gated, plain = DoubleUkf(CFG), DoubleUkf(LocalizationConfig(heading_slip_gate=0.0))
    for ukf in (gated, plain):
        _pushed_round(ukf, 0.0, 0.0, 2.0)
    assert gated.health.heading_slips == 0
    th0, bg0 = gated.x[TH], gated.x[BG]
    for ukf in (gated, plain):
        _pushed_round(ukf, 0.0, 0.4, 0.5)
        _pushed_round(ukf, 0.4, 0.0, 2.0)                     # and stands still again
    assert gated.health.heading_slips >= 1 and plain.health.heading_slips == 0
    assert abs(wrap(gated.x[TH] - th0)) < 0.03
    assert abs(gated.x[BG] - bg0) < 0.002
    assert abs(wrap(plain.x[TH] - th0)) > 0.1                  # dragged after the wheels
    assert is_spd(gated.P) and gated.health.resets == 0
    # the wheels' heading holds from its new offset: theta + d_w is the wheels' 0.4
    assert abs(wrap(gated.x[TH] + gated.x[D_W] - 0.4)) < 0.05


# ----------------------------------------------------------------------------- magnetometer

def _spot_turns(ukf, seconds, gyro_scale=0.02, wheel_scale=-0.003, seed=0):
    """Turns on the spot, 1.5 rad at 1 rad/s then 1 s still, with a gyro 2 % and the
    wheels -0.3 % off in scale, and a magnetometer in a field F = (13, 0) uT with a
    hard iron of (5, -4) uT and 0.6 uT of noise. Returns the true heading."""
    rng = np.random.default_rng(seed)
    field, iron = np.array([13.0, 0.0]), np.array([5.0, -4.0])
    th = 0.0
    for k in range(1, round(seconds / FAST_DT) + 1):
        w = 1.0 if (k * FAST_DT) % 2.5 < 1.5 else 0.0
        th += w * FAST_DT
        c, s = math.cos(th), math.sin(th)
        mag = np.array([c * field[0] + s * field[1], -s * field[0] + c * field[1]]) + iron
        ukf.fast_step(FAST_DT, rng.normal(0.0, CFG.accel_noise_std),
                      (1.0 + gyro_scale) * w + rng.normal(0.0, 0.005), w == 0.0,
                      mag + rng.normal(0.0, 0.6, 2))
        if k % K == 0:
            ukf.slow_step(0.0, float(wrap(th * (1.0 + wheel_scale))))
    return th


def test_turns_on_the_spot_with_the_magnetometer_calibrate_the_gyro_scale():
    """The wheels see only s_g - s_w; turning on the spot, where the field F stands
    still, the magnetometer measures the turn itself (models.py), so s_g comes out
    absolutely: over 5 seeds, after a minute of turns 0.0189-0.0198 against the true
    0.02, and without the magnetometer (the wheels and the priors) 0.0185-0.0190, nearer
    on every seed (0.0170-0.0175 while each standstill's first 0.25 s, the turn's
    end, still counted as standing still); the heading ends within 3.1 degrees either
    way. Before the zero-rate update held the
    scales (test_the_zero_rate_update_moves_only_the_rate_and_the_bias), the standstills
    between these turns pumped s_g to 0.027-0.032 without the magnetometer, and the
    heading ended 17-26 degrees off."""
    mag, plain = DoubleUkf(CFG), DoubleUkf(NO_MAG)
    th = _spot_turns(mag, 60.0)
    _spot_turns(plain, 60.0)
    assert mag.health.mag_updates == 1200 and mag.health.mag_gated == 0
    assert plain.health.mag_updates == 0
    assert abs(mag.x[SG] - 0.02) < 0.002, mag.x[SG]
    assert abs(plain.x[SG] - 0.02) > abs(mag.x[SG] - 0.02), (plain.x[SG], mag.x[SG])
    assert abs(wrap(mag.x[TH] - th)) < math.radians(5.0)
    assert abs(wrap(plain.x[TH] - th)) < math.radians(5.0)
    # the field and the hard iron are found on the way
    assert mag.x[FX] == pytest.approx(13.0, abs=0.5) and mag.x[HX] == pytest.approx(5.0, abs=0.5)
    assert is_spd(mag.P) and mag.health.resets == 0


def test_a_magnetic_disturbance_is_gated_and_a_nan_reading_dropped():
    ukf = DoubleUkf(CFG)
    _spot_turns(ukf, 9.0)                                   # ends standing still
    twin = copy.deepcopy(ukf)
    gated, dropped = ukf.health.mag_gated, ukf.health.nan_dropped
    th = ukf.x[TH]
    far = np.array([math.cos(th) * 13.0 + 5.0 + 30.0, -math.sin(th) * 13.0 - 4.0])
    ukf.fast_step(FAST_DT, 0.0, 0.0, True, far)              # a radiator: 30 uT off
    twin.fast_step(FAST_DT, 0.0, 0.0, True, None)
    assert ukf.health.mag_gated == gated + 1
    assert np.allclose(ukf.x, twin.x, atol=1e-12)          # as if there were no reading
    ukf.fast_step(FAST_DT, 0.0, 0.0, True, (math.nan, 1.0))
    assert ukf.health.nan_dropped == dropped + 1 and np.all(np.isfinite(ukf.x))
    # driving, the reading is not fused at all: the field there is another
    moving = DoubleUkf(CFG)
    moving.x[V] = 0.2
    moving._draw()
    moving.fast_step(FAST_DT, 0.0, 0.0, False, (18.0, -4.0))
    assert moving.health.mag_updates == 0



def test_driving_on_fades_the_field_s_ties_to_the_other_states():
    """Turns on the spot tie the field F of that place to the heading, the scales and
    the hard iron (each reading is R(theta)^T F + h). F is the field of the place, so
    driving on, its covariance with every other state fades by exp(-d / L) over the
    distance d the wheels measure, while its own variance grows as before; with L = 0
    (the former random walk) the ties stay whole. In a bench-motion passage run they
    stayed, and the readings 3 m on turned the heading 0.05 rad in one update."""
    result = {}
    for length in (0.0, CFG.mag_field_correlation_m):
        ukf = DoubleUkf(LocalizationConfig(mag_field_correlation_m=length))
        _spot_turns(ukf, 20.0)
        before = ukf.P.copy()
        for _ in range(8):                       # 2 s at 0.25 m/s: 0.5 m
            for _ in range(K):
                ukf.fast_step(FAST_DT, 0.0, 0.0, False, None)
            ukf.slow_step(0.25, float(ukf.x[TH]))
        assert is_spd(ukf.P) and ukf.health.resets == 0
        result[length] = (before, ukf.P.copy())
    fade = math.exp(-0.5 / CFG.mag_field_correlation_m)
    for length, (before, after) in result.items():
        tie_before = abs(before[TH, FY]) + abs(before[TH, FX])
        tie_after = abs(after[TH, FY]) + abs(after[TH, FX])
        grown = after[FX, FX] - before[FX, FX]
        assert grown == pytest.approx(0.5 * CFG.mag_field_walk_ut ** 2, rel=0.1)
        if length == 0.0:
            assert tie_after == pytest.approx(tie_before, rel=0.15)
        else:
            assert tie_after == pytest.approx(fade * tie_before, rel=0.15)
            assert abs(after[HX, FX]) < fade * 1.15 * abs(before[HX, FX]) + 1e-9
