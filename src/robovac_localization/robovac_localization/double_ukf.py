"""The seed's double UKF (section 3.2.1, figures 1-2) on filterpy.

A fast filter at 20 Hz takes the IMU, a slow one at 4 Hz the wheels. Sigma points are
drawn once per slow step and carried through the five fast steps; the slow filter's
process estimate is those same points after the fast filter's five steps, never a
fresh 0.25 s extrapolation of the state.

filterpy does the unscented transform and the Kalman update; what it cannot express
is carrying points across its own update, which is the few lines of ``_remap``: after
each fast update the carried points are moved by the affine map that takes their
spread to the posterior covariance, so they keep the shape the nonlinear motion gave
them while matching the posterior mean and covariance exactly. On a linear model
that is the same as redrawing, so the result equals filterpy's own filter (tested).

Standing still -- no encoder tick for standstill_s, and the gyro's mean over those
standstill_s within standstill_gyro_gate of its bias -- the fast step adds a third, linear
update: omega = 0 (a zero angular-rate update), so the gyro's samples are samples of its
bias.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import (
    MerweScaledSigmaPoints,
    UnscentedKalmanFilter,
    unscented_transform,
)

from .models import (
    BG,
    D_W,
    DIM_X,
    FX,
    FY,
    KW,
    SG,
    SW,
    TH,
    V,
    LocalizationConfig,
    W,
    fast_process_noise,
    initial_covariance,
    mag_field_decay,
    mag_field_walk,
    mag_jacobian,
    mag_measurement,
    mag_noise,
    motion,
    plain_velocity_measurement,
    process_noise,
    residual_x,
    restart_window,
    state_add,
    state_mean,
    wheel_measurement,
    wheel_measurement_mean,
    wheel_noise,
    wheel_residual,
    wheel_velocity_noise,
    wrap,
    yaw_rate_measurement,
    zero_rate_measurement,
    zero_rate_noise,
)


@dataclass
class FilterHealth:
    """Counters the node reports on /diagnostics."""

    fast_steps: int = 0
    slow_steps: int = 0
    nan_dropped: int = 0          # measurements with NaN/Inf, not fused
    gated: int = 0                # innovations beyond the Mahalanobis gate
    resets: int = 0               # covariance lost positive definiteness
    standstill_updates: int = 0   # zero angular-rate updates (standing still)
    mag_updates: int = 0          # magnetometer readings fused
    mag_gated: int = 0            # ... and skipped beyond mag_gate (a local disturbance)
    heading_slips: int = 0        # wheel headings re-anchored after a slip
    last_reset: str = ''
    counts: dict = field(default_factory=dict)


def sigma_points(config: LocalizationConfig, dim_x: int = DIM_X) -> MerweScaledSigmaPoints:
    return MerweScaledSigmaPoints(dim_x, alpha=config.alpha, beta=config.beta,
                                  kappa=config.kappa, subtract=residual_x)


def make_ukf(config: LocalizationConfig, dim_z: int, hx, dt: float, fx=motion,
             dim_x: int = DIM_X, z_mean_fn=None, residual_z=None) -> UnscentedKalmanFilter:
    """A filterpy UKF over the robot state with angle-safe mean, residual and add."""
    return UnscentedKalmanFilter(dim_x=dim_x, dim_z=dim_z, dt=dt, hx=hx, fx=fx,
                                 points=sigma_points(config, dim_x), x_mean_fn=state_mean,
                                 residual_x=residual_x, state_add=state_add,
                                 z_mean_fn=z_mean_fn, residual_z=residual_z)


UNUSED_R = 1e6                  # rad^2: a measurement row that carries nothing

# What a rate gyro's reading may move: the rate and the bias it reads with the rate.
# Every other state is held in its update (a consider update, ``DoubleUkf._schmidt``).
GYRO_MOVES = (W, BG)
HELD_BY_GYRO = tuple(i for i in range(DIM_X) if i not in GYRO_MOVES)


def is_spd(p: np.ndarray) -> bool:
    if not np.all(np.isfinite(p)) or not np.allclose(p, p.T, atol=1e-9):
        return False
    try:
        np.linalg.cholesky(p)
        return True
    except np.linalg.LinAlgError:
        return False


def _sqrt(p: np.ndarray) -> np.ndarray:
    """Cholesky factor of p, with a jitter of 1e-12 only if p needs one to factor."""
    p = 0.5 * (p + p.T)
    try:
        return np.linalg.cholesky(p)
    except np.linalg.LinAlgError:
        return np.linalg.cholesky(p + 1e-12 * np.eye(len(p)))


class DoubleUkf:
    def __init__(self, config: LocalizationConfig, x0=None, p0=None, fx=motion,
                 fast_hx=yaw_rate_measurement, slow_hx=wheel_measurement,
                 fast_q=fast_process_noise, fast_r=None, slow_r=wheel_noise,
                 restart=restart_window, consider=HELD_BY_GYRO,
                 slow_z_mean=wheel_measurement_mean, slow_residual=wheel_residual):
        self.config = config
        self.fast_dt = 1.0 / config.fast_rate_hz
        self.slow_dt = 1.0 / config.slow_rate_hz
        dim = DIM_X if x0 is None else len(x0)     # tests may run smaller linear models
        self.fast = make_ukf(config, 1, fast_hx, self.fast_dt, fx, dim)
        self.slow = make_ukf(config, 2, slow_hx, self.slow_dt, fx, dim, slow_z_mean,
                             slow_residual)
        self.fast_r = fast_r if fast_r is not None else np.array([[config.gyro_noise_std ** 2]])
        self.fast_q, self.slow_r = fast_q, slow_r
        self.fx = fx
        self.restart = restart        # (x, P) -> (x, P) at the start of a slow window
        self.consider = tuple(i for i in (consider or ()) if i < dim)   # held by the gyro
        self.x = np.zeros(DIM_X) if x0 is None else np.array(x0, dtype=float)
        self.P = initial_covariance(config) if p0 is None else np.array(p0, float)
        self.health = FilterHealth()
        # the gyro's last standstill_s of samples: the window the wheels saw no tick in
        self._gyro_window = deque(maxlen=max(1, round(config.standstill_s * config.fast_rate_hz)))
        self._good = (self.x.copy(), self.P.copy())
        self._draw()

    # --- the shared sigma points -----------------------------------------------------------
    def _draw(self) -> None:
        """Sigma points of the current estimate: done once per slow step (figure 2)."""
        self.points = self.fast.points_fn.sigma_points(self.x, self.P)

    def _remap(self, prior_mean, prior_cov) -> None:
        """Move the carried points from (prior_mean, prior_cov) onto (x, P). The map is
        exact only if the factor of prior_cov is: in a window's first fast step its
        smallest eigenvalue is the restarted accumulator's 1e-12 (s_win - v dt - b_a dt^2
        is still known that well), so a jitter of 1e-12 there once lost half of that
        step's Q on b_a from the points (its variance came out 3x too small)."""
        m = _sqrt(self.P) @ np.linalg.inv(_sqrt(prior_cov))
        dev = self.points - prior_mean                   # residual_x, all points at once
        dev[:, TH] = wrap(dev[:, TH])
        moved = self.x + dev @ m.T                       # state_add, all points at once
        moved[:, TH] = wrap(moved[:, TH])
        self.points = moved

    def _schmidt(self, prior, f: UnscentedKalmanFilter) -> tuple:
        """The fast update again with every state but omega and b_g held (a Schmidt,
        or consider, update): their gain rows are zeroed and P follows the Joseph form
        for that gain, so their cross-covariances stay right.

        Why: the prior omega is the last sample's, so the innovation is the rate's change
        since, and omega's prior correlations (with s_g, and through s_g with the
        heading turned so far) are proportional to omega. A plain update moves a held
        state by about c omega_prior (omega - omega_prior): summed over a turn that is
        -c/2 sum (delta omega)^2, never zero, and of one sign for every turn. Through
        s_g that pumped s_g at each turn's start (the benchmark saw +9 %); through the
        heading (and d_w and the position) it turned the heading by 2-3 degrees per 5 s
        of turning on the spot: bench-motion's passage run drifted 14 degrees in 55 s
        where the gyro, integrated with the filter's own s_g and b_g, drifted 0.1. The
        gyro measures a rate; its scale, the heading and the rest are the wheels' and the
        magnetometer's to correct."""
        k, s = f.K, f.S
        kc = k.copy()
        kc[list(self.consider)] = 0.0
        x = state_add(prior[0], kc @ f.y)
        p = prior[1] - kc @ s @ k.T - k @ s @ kc.T + kc @ s @ kc.T
        return x, p

    def _repeated_heading(self, z: np.ndarray, r: np.ndarray) -> tuple:
        """The wheel measurement (z, R) of a slow step in which neither wheel ticked. Its
        heading is the reading before again, with the same quantization error, not a new
        draw of it: fused as new, N of them were believed N times over (after 150 s on a
        bench-motion dock the filter held theta + d_w to 0.05 deg, 1.1 / sqrt(600), had
        pulled theta onto the quantized reading, and that run's ATE was 18 cm). What it
        does tell is a bound: the wheels' heading lies within the quantization of the
        reading. So inside heading_repeat_band sigmas of it the row carries nothing (R
        huge), and beyond that it is fused with its R as a reading at the band's edge:
        a drift that outgrows the quantization (a gyro bias the zero-rate update's gate
        locks out) is still pulled back, a constant quantization error is not pulled in."""
        band = self.config.heading_repeat_band * math.sqrt(float(r[1, 1]))
        predicted = float(wheel_measurement(self.x, self.slow_dt, 0.5 * self.fast_dt)[1])
        y = float(wrap(z[1] - predicted))
        z, r = z.copy(), r.copy()
        if abs(y) <= band:
            z[1], r[1, 1] = predicted, UNUSED_R
        else:
            z[1] = float(wrap(z[1] - math.copysign(band, y)))
        return z, r

    def _heading_slip(self, ukf: UnscentedKalmanFilter) -> float:
        """The wheel heading's innovation if it lies beyond heading_slip_gate standard
        deviations of its own (the gyro's heading, carried by theta, disagrees with the
        wheels': Borenstein's "gyrodometry" rule), else 0."""
        gate = self.config.heading_slip_gate
        y = float(ukf.y[1])
        if gate <= 0 or not math.isfinite(y):
            return 0.0
        return y if abs(y) > gate * math.sqrt(float(ukf.S[1, 1])) else 0.0

    def _gate(self, ukf: UnscentedKalmanFilter) -> bool:
        gate = self.config.mahalanobis_gate
        return gate > 0 and float(np.sqrt(ukf.y @ ukf.SI @ ukf.y)) > gate

    def _commit(self, where: str) -> None:
        if is_spd(self.P) and np.all(np.isfinite(self.x)):
            self._good = (self.x.copy(), self.P.copy())
            return
        self.health.resets += 1
        self.health.last_reset = f'{where}: covariance lost positive definiteness; reset to ' \
                                 'the last good state'
        self.x, self.P = self._good[0].copy(), self._good[1].copy()
        self._draw()

    # --- the two filters -------------------------------------------------------------------
    def _quiet(self) -> bool:
        """The gyro's mean over the standstill window reads its bias, to within the gate:
        no turn the encoders missed. The body creeps for seconds after a look or a back-off
        at a few mm/s (a tick per wheel every second or two) while it yaws by +-0.04 rad/s:
        a gate on each sample (0.03 rad/s, before) let those samples in as the bias, and on
        bench-motion's living-room run (seed 0) put b_g 0.003-0.006 rad/s off the truth
        right after its standstills, 10 degrees of heading in 70 s. The mean of the window's
        5 samples has 0.0022 rad/s of noise, and a creep shows in it. A bias the estimate
        is farther off than the gate is left to the wheels' heading, which brings it back
        to within the gate in seconds of standing (test_double_ukf)."""
        gate = self.config.standstill_gyro_gate
        window = self._gyro_window
        return gate > 0 and len(self.x) == DIM_X and len(window) == window.maxlen and \
            abs(sum(window) / len(window) - self.x[BG]) <= gate

    def _zero_rate(self) -> None:
        """The zero angular-rate update (the yaw half of a zero-velocity update): standing
        still, omega is zero, so the gyro reads its bias alone. The wheels' heading says
        so only to a tick (2.7 deg), far too coarse to see a bias of 0.003 rad/s in the
        half second before a run starts -- and that bias is what tells the wheels'
        curvature from the bias once driving straight, where both turn the heading at a
        constant rate. Linear, so the plain Kalman update (Joseph form) is exact; the
        carried points follow it as they follow the gyro's."""
        r = zero_rate_noise(self.config)
        h = np.zeros((1, len(self.x)))
        h[0, W] = 1.0                                   # zero_rate_measurement's Jacobian
        si = np.linalg.inv(h @ self.P @ h.T + r)
        self.health.standstill_updates += 1
        self._linear_update(h, 0.0 - zero_rate_measurement(self.x), r, si,
                            'zero angular-rate update', self.consider)

    def _linear_update(self, h, y, r, si, where: str, hold=()) -> None:
        """A Kalman update with Jacobian h, innovation y, noise r and innovation
        inverse si, in Joseph form (right for any gain, so also with the rows of the
        states in ``hold`` zeroed: a consider update); the carried points are moved onto
        the posterior as after the gyro's update."""
        prior = (self.x.copy(), self.P.copy())
        k = self.P @ h.T @ si
        if hold:
            k[list(hold)] = 0.0
        a = np.eye(len(self.x)) - k @ h
        self.x = state_add(self.x, k @ y)
        p = a @ self.P @ a.T + k @ r @ k.T
        self.P = 0.5 * (p + p.T)
        try:
            self._remap(*prior)
        except np.linalg.LinAlgError:
            if is_spd(self.P):
                self._draw()
        self._commit(where)

    def _mag_update(self, mag_xy) -> None:
        """The magnetometer's horizontal axes (uT, body frame): R(theta)^T F + h
        (models.py). Linear in F and h and smooth in theta, whose spread is a few
        degrees, so the extended (first-order) update is as good as an unscented one
        here, at a fraction of its cost; Joseph form, the carried points follow it as
        they follow the gyro's. Not a consider update: turning on the spot, this is
        what measures the turn absolutely, so it is what calibrates s_g."""
        z = np.asarray(mag_xy, dtype=float)
        r = mag_noise(self.config)
        lead = 0.5 * self.fast_dt
        h = mag_jacobian(self.x, lead)
        y = z - mag_measurement(self.x, lead)
        s = h @ self.P @ h.T + r
        si = np.linalg.inv(s)
        gate = self.config.mag_gate
        if gate > 0 and float(np.sqrt(y @ si @ y)) > gate:
            self.health.mag_gated += 1
            return
        self.health.mag_updates += 1
        self._linear_update(h, y, r, si, 'magnetometer update')

    def fast_step(self, dt: float, accel_x: float, gyro_z: float, still: bool = False,
                  mag_xy=None) -> bool:
        """One fast step: carry the points dt forward with the accelerometer (eq 3.21),
        correct with the gyro (eq 3.22), with the magnetometer's horizontal axes
        ``mag_xy`` (uT, body frame; None: none this step) and, if the wheels say the
        robot stands ``still`` and the gyro agrees, with omega = 0. Returns True if the
        gyro was fused."""
        if not (math.isfinite(dt) and dt > 0):
            self.health.nan_dropped += 1
            return False
        if not math.isfinite(accel_x):
            self.health.nan_dropped += 1
            accel_x = 0.0
        self.health.fast_steps += 1
        if math.isfinite(gyro_z):
            self._gyro_window.append(gyro_z)
        standstill = still and self._quiet()         # the bias before this update
        self.points = np.array([self.fx(p, dt, accel_x) for p in self.points])
        f = self.fast
        mean, spread = unscented_transform(self.points, f.Wm, f.Wc, None, state_mean,
                                           residual_x)
        f.x, f.P = mean, spread + self.fast_q(self.config, dt, mean)
        # the points must carry the process noise too, as filterpy's redraw after predict
        # does: else the gain and the gate see the spread without Q (K too small)
        self.x, self.P = f.x.copy(), f.P.copy()
        try:
            self._remap(mean, spread)
        except np.linalg.LinAlgError:
            pass                      # a lost P is caught by _commit below
        f.sigmas_f = self.points
        fused = False
        prior = (f.x.copy(), f.P.copy())
        if math.isfinite(gyro_z):
            f.update(np.array([gyro_z]), R=self.fast_r)
            if self._gate(f):
                self.health.gated += 1
                f.x, f.P = prior
            else:
                fused = True
                if self.consider:
                    f.x, f.P = self._schmidt(prior, f)
        else:
            self.health.nan_dropped += 1
        self.x, self.P = f.x.copy(), 0.5 * (f.P + f.P.T)
        try:
            self._remap(*prior)
        except np.linalg.LinAlgError:
            if is_spd(self.P):
                self._draw()          # else _commit resets and redraws
        self._commit('fast filter')
        limit = self.config.mag_max_speed_m_s
        if mag_xy is not None and self.config.use_magnetometer and len(self.x) == DIM_X \
                and (limit <= 0 or abs(self.x[V]) <= limit):
            if all(math.isfinite(float(v)) for v in mag_xy):
                self._mag_update(mag_xy)
            else:
                self.health.nan_dropped += 1
        if standstill and fused:
            self._zero_rate()
        return fused

    def slow_step(self, v_wheel: float, heading_wheel: float, dt: float | None = None,
                  ticked: bool = True) -> bool:
        """One slow step: the carried points are the process estimate; correct with the
        wheel velocities (eqs 3.26-3.27), then draw the next set of points. ``ticked``:
        did either wheel tick in the window (else its heading is the reading before
        again: ``_repeated_heading``)?"""
        dt = self.slow_dt if dt is None else dt
        fused = False
        measured = math.isfinite(v_wheel) and math.isfinite(heading_wheel) and dt > 0
        if measured:
            self.health.slow_steps += 1
            s = self.slow
            z, r = np.array([v_wheel, heading_wheel]), self.slow_r(self.config, dt)
            if not ticked and self.config.heading_repeat_band > 0:
                z, r = self._repeated_heading(z, r)
            s.sigmas_f = self.points
            s.x, s.P = self.x.copy(), self.P.copy()
            s.update(z, R=r, dt=dt, lead_s=0.5 * self.fast_dt)
            slip = self._heading_slip(s)
            if slip:
                # The wheels turned by more than the body could have (pushed round at a
                # wall, spinning on the spot): re-anchor their heading error d_w by the
                # innovation and fuse again, instead of dragging theta and b_g after it.
                self.health.heading_slips += 1
                points = self.points.copy()
                points[:, D_W] += slip
                s.sigmas_f = points
                s.x, s.P = self.x.copy(), self.P.copy()
                s.x[D_W] += slip
                s.P[D_W, D_W] += slip ** 2
                s.update(z, R=r, dt=dt, lead_s=0.5 * self.fast_dt)
            if self._gate(s):
                self.health.gated += 1
            else:
                self.x, self.P = s.x.copy(), 0.5 * (s.P + s.P.T)
                fused = True
            if self.restart is not None:        # the wheels' window restarts here too
                self.x, self.P = self.restart(self.x, self.P)
            if len(self.x) == DIM_X and self.config.use_magnetometer:   # the field of where
                # the robot now stands
                q = mag_field_walk(self.config, v_wheel * dt)
                a = mag_field_decay(self.config, v_wheel * dt)
                if a < 1.0:
                    self.P[FX:FY + 1, :FX] *= a
                    self.P[FX:FY + 1, FY + 1:] *= a
                    self.P[:FX, FX:FY + 1] *= a
                    self.P[FY + 1:, FX:FY + 1] *= a
                self.P[FX, FX] += q
                self.P[FY, FY] += q
        else:
            self.health.nan_dropped += 1        # the next window spans this one too
        resets = self.health.resets
        self._commit('slow filter')
        if self.health.resets > resets and measured and self.restart is not None:
            self.x, self.P = self.restart(self.x, self.P)   # the caller's window restarted
            self._good = (self.x.copy(), self.P.copy())
        self._draw()
        return fused


def baseline_covariance(config: LocalizationConfig) -> np.ndarray:
    """initial_covariance for the single-sensor baselines, which read no magnetometer:
    its four states known (and inert), not 15 uT unknown beside a 1e-6 heading."""
    p = initial_covariance(config)
    p[FX:, :] = p[:, FX:] = 0.0
    p[FX:, FX:] = np.eye(DIM_X - FX) * 1e-6
    return p


class FastOnlyUkf:
    """The fast filter alone (IMU only), plain filterpy: the benchmark's comparison."""

    def __init__(self, config: LocalizationConfig):
        self.config = config
        self.ukf = make_ukf(config, 1, yaw_rate_measurement, 1.0 / config.fast_rate_hz)
        self.ukf.P = baseline_covariance(config)
        self.ukf.R = np.array([[config.gyro_noise_std ** 2]])

    def step(self, dt: float, accel_x: float, gyro_z: float) -> None:
        self.ukf.Q = fast_process_noise(self.config, dt)
        self.ukf.predict(dt, accel_x=accel_x)
        self.ukf.update(np.array([gyro_z]))
        self.ukf.x, self.ukf.P = restart_window(self.ukf.x, self.ukf.P)   # unused here

    @property
    def x(self):
        return self.ukf.x


class SlowOnlyUkf:
    """The slow filter alone (wheels only, constant-velocity prediction over 0.25 s)."""

    def __init__(self, config: LocalizationConfig):
        self.config = config
        self.ukf = make_ukf(config, 2, plain_velocity_measurement, 1.0 / config.slow_rate_hz)
        self.ukf.P = baseline_covariance(config)
        self._good = self.ukf.P.copy()

    def step(self, dt: float, v_wheel: float, w_wheel: float) -> None:
        """Predict 0.25 s at constant velocity, correct with the wheels. Heading is never
        observed, so its variance only grows; if the covariance breaks down the filter
        restarts from its last good covariance (the baseline must not crash a run)."""
        self.ukf.Q = process_noise(self.config, dt)
        try:
            self.ukf.predict(dt)
            self.ukf.update(np.array([v_wheel, w_wheel]), R=wheel_velocity_noise(self.config, dt))
            self.ukf.P = 0.5 * (self.ukf.P + self.ukf.P.T)
            self.ukf.x, self.ukf.P = restart_window(self.ukf.x, self.ukf.P)
            if is_spd(self.ukf.P):
                self._good = self.ukf.P.copy()
            else:
                self.ukf.P = self._good.copy()
        except np.linalg.LinAlgError:
            self.ukf.P = self._good.copy()

    @property
    def x(self):
        return self.ukf.x
