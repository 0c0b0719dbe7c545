"""The motion controller: one control cycle from the pose, the sensors and a plan to the
wheel duties, composing the cores of section 3.2.3-3.2.4 in the order of the motion
contract:

    pose (near a throat: its lateral drift against the jambs taken out, crossing.py)
         -> PositionController (eqs 3.64-3.69; lined up on a throat's axis, slow
            along its approach) -> or a fresh external /cmd_vel
         -> predictive footprint check (eqs 3.15-3.17 run forward on the map)
         -> SafetyLayer (sonar, cliff, silence, NaN, the echo memory; held by
            the memory with the remembered face beside it, a turn away from it)
         -> MotorController (eqs 3.59-3.62) -> duties
    CollisionDetector (the seed's pseudo-code) + ImpactDetector -> back off

``MotionController.step`` is called once per wheel-encoder message (the lockstep
tick) and always returns duties, zeros whenever motion is not allowed: before the
first pose, with a stale pose, when the safety layer is blind, idle.

Why an ImpactDetector next to the seed's CollisionDetector: the seed infers a
collision from wheels that do not turn. In the simulator (and on a smooth floor) a
robot pushing against a wall, or against the edge of a rug, keeps its wheels spinning
at the commanded speed while the body stands still (measured: duty 0.3 into the
living room's west wall, rim speeds 0.090/0.094 m/s, body 0.000 m/s, for seconds),
so the encoder test never fires. The UKF's velocity does not help either: it fuses
the same encoders and follows them back to the wheel speed within ~0.2 s of the
stall (measured with the localization core on that run; tests/planning/
test_controller.py repeats it on a synthetic stall). What does see the stall is the
accelerometer: the body loses its speed within one 50 ms sample, a deceleration of
v / 0.05 s (-1.2 m/s^2 at 0.06 m/s) that the command did not ask for. See
``ImpactDetector``.

The back-off after a collision is a small state machine: reverse at
``backoff_speed_m_s`` until ``backoff_distance_m`` is covered (by the pose) or
``backoff_timeout_s`` has passed, then wait for the planner's new plan (it hears of
the contact on /controller/collision); a plan that arrives during the back-off is
followed once it ends. ``max_collisions`` collisions on the way to one goal, or no
new plan within ``replan_timeout_s``, fail the goal.

A drop is not a collision, but it can leave the robot just as stuck: once a cliff
sensor reads the drop, the safety layer refuses every forward motion and every turn
that swings that sensor forward, and a path that still leads on (the map had the
hole as floor until the sensor saw it) holds the robot at the edge for good. In a
bench-motion run of an experimental branch the robot so stood with its right cliff
sensor over living_room's hole for 20 replans. So when the safety layer has held the
PID's forward request (or its turn) for a drop for ``drop_retreat_after_s``, the
controller reverses ``drop_retreat_m`` (at backoff_speed_m_s, within
backoff_timeout_s; once per plan, and a replan for the same goal does not cut it
short); the status stays
FOLLOWING, and if the path still leads to the edge the robot is held again and
BLOCKED tells the planner, whose map now has the drop.

Pure Python in the cycle on purpose: every quantity is a scalar, and the per-cycle cost
(0.15 ms, the predictive check on a 14 x 14 m map included; 0.55 ms with the echo
memory at its steady load: make bench-costs) is dominated by the safety layer's small
arrays; a new plan is densified once, with
path_smoothing.densify.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .collision_detector import CollisionDetector, CollisionDetectorConfig
from .config_space import ConfigurationSpace, PlanningConfigError
from .crossing import CrossingConfig, JambFix, axis_frame, first_throat, line_up
from .motor_control import MotorControlConfig, MotorController
from .path_smoothing import densify
from .pid import PositionControlConfig, PositionController
from .safety import (SafetyConfig, SafetyLayer, clearance_at, predict_footprint_collision,
                     time_to_collision)

GRAVITY_M_S2 = 9.80665

# Internal modes; the status line (contract) is derived from them.
IDLE = 'idle'
FOLLOWING = 'following'
REACHED = 'reached'
BACKING_OFF = 'backing_off'
WAITING_REPLAN = 'waiting_replan'
FAILED = 'failed'
PATH_SAMPLE_M = 0.05        # the plan's clearance is sampled this often (one cell)
NARROW_SLACK_M = 0.01       # a narrow stretch's margin: its clearance less this


def _check(name: str, value, kind=float, minimum=0.0, strict=True) -> None:
    if kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool) and (
            value > minimum if strict else value >= minimum)
    elif kind is bool:
        ok = isinstance(value, bool)
    else:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and \
            math.isfinite(value) and (value > minimum if strict else value >= minimum)
    if not ok:
        rule = {bool: 'true or false', int: 'an int', float: 'finite'}[kind]
        if kind is not bool:
            rule += f' {">" if strict else ">="} {minimum}'
        raise PlanningConfigError(f'{name} must be {rule}, got {value!r}')


@dataclass(frozen=True)
class PredictConfig:
    """Arguments of safety.predict_footprint_collision (the seed's 1 s at 20 Hz), and
    the margin it keeps: comfort_margin_m, except near a stretch of the plan that
    passes closer than that to the map's obstacles (a passage), where it is the plan's
    own clearance there, down to margin_m (MotionController._margin_at)."""

    enabled: bool = True
    horizon_s: float = 1.0
    rate_hz: float = 20.0
    margin_m: float = 0.02             # the c-space margin: contact this close counts
    min_time_s: float = 0.25           # contact sooner than this: stop
    comfort_margin_m: float = 0.05     # ... this one where the plan leaves room for it
    passage_margin_m: float = 0.005    # ... at least this one in a passage it threads
    narrow_lookahead_m: float = 0.6    # plan points this near the robot decide
    crossing_comfort_m: float = 0.2    # ... but a crossing of the map's obstacles among
    #                                    them only this near (see _margin_at)
    steer_max_rad: float = 0.5         # held in a tight spot: look for a clear heading
    #                                    this far either way (0: off), see _steer_clear
    steer_step_rad: float = 0.05
    steer_speed_m_s: float = 0.08      # ... creep along it at this speed
    steer_turn_rate_rad_s: float = 0.6  # ... after turning to it at this rate
    caution_speed_m_s: float = 0.12    # at most this fast towards cells the map holds above
    caution_margin_m: float = 0.08     # free within this of the rim (0: off), _caution

    def __post_init__(self):
        _check('predict.enabled', self.enabled, bool)
        for name in ('horizon_s', 'rate_hz'):
            _check(f'predict.{name}', getattr(self, name))
        _check('predict.margin_m', self.margin_m, strict=False)
        _check('predict.min_time_s', self.min_time_s, strict=False)
        _check('predict.comfort_margin_m', self.comfort_margin_m, strict=False)
        _check('predict.passage_margin_m', self.passage_margin_m, strict=False)
        _check('predict.narrow_lookahead_m', self.narrow_lookahead_m, strict=False)
        _check('predict.crossing_comfort_m', self.crossing_comfort_m, strict=False)
        if self.crossing_comfort_m > self.narrow_lookahead_m:
            raise PlanningConfigError('predict.crossing_comfort_m must be at most '
                                      'predict.narrow_lookahead_m')
        _check('predict.steer_max_rad', self.steer_max_rad, strict=False)
        for name in ('steer_step_rad', 'steer_speed_m_s', 'steer_turn_rate_rad_s'):
            _check(f'predict.{name}', getattr(self, name))
        _check('predict.caution_speed_m_s', self.caution_speed_m_s)
        _check('predict.caution_margin_m', self.caution_margin_m, strict=False)
        if self.comfort_margin_m < self.margin_m:
            raise PlanningConfigError('predict.comfort_margin_m must be at least '
                                      'predict.margin_m')
        if self.passage_margin_m > self.margin_m:
            raise PlanningConfigError('predict.passage_margin_m must be at most '
                                      'predict.margin_m')
        if self.min_time_s >= self.horizon_s:
            raise PlanningConfigError('predict.min_time_s must be below predict.horizon_s')


@dataclass(frozen=True)
class ImpactConfig:
    """The accelerometer's view of a collision, see ImpactDetector.

    Measured in the simulator (wall and rug edge, 0.03-0.3 m/s, head-on and at 35
    degrees): the forward specific force drops 0.6-5.7 m/s^2 below its running level
    in the sample of the impact; cruising it stays within +-0.02 of it (plus the
    IMU's 0.05 m/s^2 noise): 0.5 is ~9 sigma of the noise and catches 0.03 m/s
    head-on."""

    enabled: bool = True
    threshold_m_s2: float = 0.5        # drop below the running level that is an impact
    steady_accel_m_s2: float = 0.25    # judge only while the commanded acceleration
                                       # (through the motors' lag) stays below this:
                                       # braking on purpose is no impact
    min_speed_m_s: float = 0.05        # commanded speeds below this are not judged (R_v)
    baseline_samples: int = 4          # samples of the running level before judging
    confirm_samples: int = 6           # following samples (0.3 s) in which the body must
                                       # not regain half the drop (a bump would) ...
    lost_speed_fraction: float = 0.5   # ... and must have lost this much of the commanded
                                       # speed by their end: a wall stops the body, a rug
                                       # edge (8 mm, sprung wheels) only slows it
    motor_time_constant_s: float = 0.1  # the motors' nominal lag (motor_control.py)
    pitch_time_constant_s: float = 2.0  # the pitch change (the gyro's y axis integrated)
                                       # forgets at this rate: a residual bias of 0.005
                                       # rad/s then stays a constant 0.1 m/s^2 of level
    rocking_rate_rad_s: float = 0.2    # a sample pitching faster than this is kept out
                                       # of the running level (the body is rocking)

    def __post_init__(self):
        _check('impact.enabled', self.enabled, bool)
        for name in ('threshold_m_s2', 'steady_accel_m_s2', 'min_speed_m_s',
                     'motor_time_constant_s', 'lost_speed_fraction', 'pitch_time_constant_s',
                     'rocking_rate_rad_s'):
            _check(f'impact.{name}', getattr(self, name))
        _check('impact.baseline_samples', self.baseline_samples, int, 1, strict=False)
        _check('impact.confirm_samples', self.confirm_samples, int, 0, strict=False)


@dataclass(frozen=True)
class MotionConfig:
    """The composition's own numbers: timeouts, the blocked rule, the back-off."""

    cmd_vel_timeout_s: float = 0.5     # an external /cmd_vel overrides this long (sim s)
    pose_timeout_s: float = 0.5        # an older pose stops the robot (the UKF: 20 Hz)
    blocked_timeout_s: float = 3.0     # held at ~zero this long while following: BLOCKED
    blocked_speed_m_s: float = 0.01    # "~zero": |v| + |omega| l / 2 below this
    backoff_speed_m_s: float = 0.08    # reverse after a collision (blind: safety caps
                                       # reverse at max_reverse_m_s)
    backoff_distance_m: float = 0.10   # ... this far
    backoff_timeout_s: float = 3.0     # ... or this long, whichever first
    max_collisions: int = 3            # collisions on the way to one goal: FAILED
    replan_timeout_s: float = 5.0      # no new plan this long after backing off: FAILED
    nominal_period_s: float = 0.05     # dt of the first cycle, and of a cycle whose
                                       # stamp is not newer than the last
    max_dt_s: float = 0.25             # longer gaps are clamped (a paused clock)
    standstill_every_s: float = 5.0    # moving this long without standing still: pause
                                       # (0: never), see MotionController
    standstill_pause_s: float = 1.5    # ... for this long with the wheels stopped
    standstill_speed_m_s: float = 0.005  # a wheel slower than this is stopped
    look_after_s: float = 1.0          # forward motion held this long: look left and
                                       # right (0: never), see MotionController
    look_angle_rad: float = 0.45       # ... turning this far each way on the spot
    look_rate_rad_s: float = 0.8       # ... at most this fast
    look_dwell_s: float = 0.5          # ... standing this long at each side
    look_again_m: float = 0.1          # look again only this far from the last look
    look_clearance_m: float = 0.04     # an echo nearer the rim than this when a look
                                       # begins: first back straight off ...
    look_backoff_m: float = 0.05       # ... until it is not, or at most this far (0: off)
    drop_retreat_m: float = 0.10       # held by a drop ahead while following: reverse
                                       # this far, once per plan (0: never), see
                                       # MotionController
    drop_retreat_after_s: float = 0.5  # ... after being held this long

    def __post_init__(self):
        for name in ('cmd_vel_timeout_s', 'pose_timeout_s', 'blocked_timeout_s',
                     'blocked_speed_m_s', 'backoff_speed_m_s', 'backoff_distance_m',
                     'backoff_timeout_s', 'replan_timeout_s', 'nominal_period_s', 'max_dt_s',
                     'standstill_pause_s', 'standstill_speed_m_s', 'look_angle_rad',
                     'look_rate_rad_s', 'look_dwell_s', 'look_again_m'):
            _check(f'motion.{name}', getattr(self, name))
        _check('motion.look_after_s', self.look_after_s, strict=False)
        _check('motion.look_clearance_m', self.look_clearance_m, strict=False)
        _check('motion.look_backoff_m', self.look_backoff_m, strict=False)
        _check('motion.drop_retreat_m', self.drop_retreat_m, strict=False)
        _check('motion.drop_retreat_after_s', self.drop_retreat_after_s, strict=False)
        _check('motion.standstill_every_s', self.standstill_every_s, strict=False)
        _check('motion.max_collisions', self.max_collisions, int, 1, strict=False)
        if self.max_dt_s < self.nominal_period_s:
            raise PlanningConfigError('motion.max_dt_s must be >= motion.nominal_period_s')


@dataclass(frozen=True)
class MotionControllerConfig:
    """Every number of the controller, one sub-config per core."""

    motion: MotionConfig = field(default_factory=MotionConfig)
    position: PositionControlConfig = field(default_factory=PositionControlConfig)
    predict: PredictConfig = field(default_factory=PredictConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    motor: MotorControlConfig = field(default_factory=MotorControlConfig)
    collision: CollisionDetectorConfig = field(default_factory=CollisionDetectorConfig)
    impact: ImpactConfig = field(default_factory=ImpactConfig)
    crossing: CrossingConfig = field(default_factory=CrossingConfig)

    def __post_init__(self):
        for name, cls in (('motion', MotionConfig), ('position', PositionControlConfig),
                          ('predict', PredictConfig), ('safety', SafetyConfig),
                          ('motor', MotorControlConfig), ('collision', CollisionDetectorConfig),
                          ('impact', ImpactConfig), ('crossing', CrossingConfig)):
            if not isinstance(getattr(self, name), cls):
                raise PlanningConfigError(f'{name} must be a {cls.__name__}')
        if self.motion.backoff_speed_m_s > self.safety.max_reverse_m_s:
            raise PlanningConfigError(
                f'motion.backoff_speed_m_s ({self.motion.backoff_speed_m_s}) must not exceed '
                f'safety.max_reverse_m_s ({self.safety.max_reverse_m_s})')


class ImpactDetector:
    """A collision seen by the accelerometer: the body decelerates although the command
    did not ask for it.

    The expected forward acceleration is the commanded speed through the motors'
    nominal first-order lag (the reference MotorController steers the wheels to),
    differenced: a_exp = (ref_{k-1} - ref_{k-2}) / dt for the sample stamped t_k,
    since the IMU differences the body velocity over the tick in which the command of
    step k-1 acted. The residual r = accel_x - a_exp (signed along the commanded
    direction) is not zero while moving: the body pitches on its casters and gravity
    leaks in (+0.5 m/s^2 in the simulator), so it is compared with its own running
    level over ``baseline_samples`` steady samples. An impact is a drop of more than
    ``threshold_m_s2`` below that level, confirmed when in the next
    ``confirm_samples`` samples the body does not regain half of it and, by their end,
    the residual integrated over them says the body lost ``lost_speed_fraction`` of
    the commanded speed (passing a bump decelerates too, but keeps most of its speed
    and then catches up). Only steady commands above ``min_speed_m_s``
    are judged, so starting, braking and the safety layer's slowing never count.

    Pitching is no deceleration: a sill or a rug edge tilts the body as a caster or the
    wheels climb it, and gravity's share along the body's x axis, g sin(pitch), moves
    the accelerometer's reading as a deceleration would (the living room's 8 mm bump:
    the rear caster climbing it tilted the nose 4.6 degrees down in 0.1 s, -0.8 m/s^2,
    and was confirmed as an impact three times in one bench-motion run, each one a
    collision mark that closed the way). So the forward reading is corrected by
    g sin(p), with p the change of pitch, the gyro's y rate integrated (nose down is
    positive about the y axis, which points left) and forgotten over
    ``pitch_time_constant_s``, so a steady tilt stays in the running level. While the
    body rocks (pitching faster than ``rocking_rate_rad_s``) the corrected reading
    overshoots by a sample or two, so such samples stay out of the running level (one
    crossing of the bump's far edge otherwise raised the level by 0.4 m/s^2 and the
    next 0.3 s of ordinary readings looked like a lost 0.19 m/s).

    Samples are judged in stamp order against the command history by stamp, so the
    result does not depend on whether the IMU message of a tick arrives before or
    after the tick's encoder message."""

    def __init__(self, config: ImpactConfig = ImpactConfig(), period_s: float = 0.05):
        if not isinstance(config, ImpactConfig):
            raise PlanningConfigError(f'config must be an ImpactConfig, got {type(config).__name__}')
        self.config = config
        self.period_s = float(period_s)
        self.impacts = 0
        self.last_drop = 0.0
        self._history: deque = deque(maxlen=8)      # (t, ref) after each step's command
        self._samples: list = []                     # (t, accel_x, pitch rate) to judge
        self._ref = 0.0
        self._pitch = 0.0                            # rad, the recent change of pitch
        self._pitch_t = None                         # stamp of the last judged sample
        self.reset()

    def reset(self) -> None:
        """Forget the running level and any pending candidate (the command history and
        the motor reference stay: they describe what the wheels really got)."""
        self._baseline: deque = deque(maxlen=self.config.baseline_samples)
        self._candidate = None          # [level, drop, samples seen]

    def record_command(self, t: float, v: float) -> None:
        """The forward speed sent to the motors at step time t."""
        if self._history:
            dt = t - self._history[-1][0]
            if not (math.isfinite(dt) and dt > 0):
                dt = self.period_s
        else:
            dt = self.period_s
        v = v if math.isfinite(v) else 0.0
        a = 1.0 - math.exp(-dt / self.config.motor_time_constant_s)
        self._ref += (v - self._ref) * a
        self._history.append((t, self._ref))

    def add_sample(self, t: float, accel_x: float, pitch_rate: float = 0.0) -> None:
        """One IMU sample: the forward specific force (m/s^2) and the gyro's y rate
        (rad/s, the pitch rate; NaN counts as 0)."""
        if math.isfinite(t) and math.isfinite(accel_x):
            rate = pitch_rate if math.isfinite(pitch_rate) else 0.0
            self._samples.append((t, accel_x, rate))

    def process(self, now_s: float) -> bool:
        """Judge the samples stamped up to now; True if one confirmed an impact."""
        if not self._samples:
            return False
        if not self.config.enabled:
            self._samples.clear()
            return False
        ready = sorted(s for s in self._samples if s[0] <= now_s + 1e-9)
        self._samples = [s for s in self._samples if s[0] > now_s + 1e-9]
        if len(self._samples) > 100:           # a clock gone backwards: do not hoard
            self._samples = self._samples[-100:]
        hit = False
        for t, accel, rate in ready:
            corrected = accel + GRAVITY_M_S2 * math.sin(self._tilt(t, rate))
            hit = self._judge(t, corrected, abs(rate) > self.config.rocking_rate_rad_s) or hit
        return hit

    def _tilt(self, t: float, pitch_rate: float) -> float:
        """The recent change of pitch at t (rad), the pitch rate integrated and forgotten
        over pitch_time_constant_s."""
        dt = 0.0 if self._pitch_t is None else t - self._pitch_t
        if not (math.isfinite(dt) and 0.0 <= dt <= 1.0):
            dt = 0.0                    # the first sample, a gap or a clock gone back
        self._pitch_t = t
        self._pitch = self._pitch * math.exp(-dt / self.config.pitch_time_constant_s) + \
            pitch_rate * dt
        return self._pitch

    def _judge(self, t: float, accel: float, rocking: bool = False) -> bool:
        c = self.config
        prior = [h for h in self._history if h[0] < t - 1e-9]
        if len(prior) < 2:
            return False
        (tb, rb), (ta, ra) = prior[-2], prior[-1]
        if ta - tb <= 0:
            return False
        a_exp = (ra - rb) / (ta - tb)
        moving = abs(ra) >= c.min_speed_m_s
        sign = 1.0 if ra >= 0 else -1.0
        resid = sign * (accel - a_exp)
        if self._candidate is not None:
            level, drop, seen, lost = self._candidate
            if not moving or resid - level >= 0.5 * abs(drop):
                self._candidate = None
                self._baseline.clear()
                return False
            lost += (resid - level) * self.period_s
            self._candidate[2:] = [seen + 1, lost]
            if seen + 1 >= c.confirm_samples:
                if -lost >= c.lost_speed_fraction * abs(ra):
                    return self._fire(drop)
                self._candidate = None          # slowed, not stopped: a bump
                self._baseline.clear()
            return False
        if not (moving and abs(a_exp) <= c.steady_accel_m_s2):
            self._baseline.clear()
            return False
        if len(self._baseline) >= c.baseline_samples:
            level = sum(self._baseline) / len(self._baseline)
            drop = resid - level
            if drop <= -c.threshold_m_s2:
                if c.confirm_samples == 0:
                    return self._fire(drop)
                self._candidate = [level, drop, 0, drop * self.period_s]
                return False
        if not rocking:                 # the gravity correction lags a rocking body
            self._baseline.append(resid)
        return False

    def _fire(self, drop: float) -> bool:
        self.impacts += 1
        self.last_drop = drop
        self.reset()
        return True


@dataclass
class _Look:
    """A look in progress: the heading it turns about, the side it is at (0, 1, 2:
    +angle, -angle, back), since when it has stood there (None: still turning), and
    when it began; while it backs off first, where that began."""

    base: float
    started: float
    step: int = 0
    dwell_since: float | None = None
    back_from: tuple | None = None


@dataclass(frozen=True)
class CycleOutput:
    """One cycle's result.

    duty: (left, right) in [-1, 1] for /wheel_duty. cmd: the (v, omega) sent to the
    motor controller (after the predictive check and the safety layer). request: the
    controller's own motion request this cycle (the PID's, or the back-off's) for
    /cmd_vel, None when it has none or an external command overrides it. source:
    'pid', 'backoff', 'look', 'retreat', 'external' or 'none'. status: the contract's
    status line.
    collision_point: (x, y) in odom of a collision declared this cycle, else None.
    reasons: why cmd differs from what was asked (safety reasons, 'predict:<scale>',
    'stale:pose', 'no_pose')."""

    duty: tuple
    cmd: tuple
    request: tuple | None
    source: str
    status: str
    state: str
    collision_point: tuple | None = None
    collision_kind: str = ''
    reasons: tuple = ()
    dt: float = 0.0


def _finite_pose(pose) -> tuple | None:
    try:
        x, y, th = (float(p) for p in pose)
    except (TypeError, ValueError):
        return None
    if not all(math.isfinite(v) for v in (x, y, th)):
        return None
    return x, y, th


def _as_float(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


class MotionController:
    """The per-cycle pipeline and the follow / back-off / wait state machine.

    Standstill pauses: the gyro's bias walks (5e-4 rad/s/sqrt(s) on an MPU9250, a few
    mrad/s a minute), and what pins it is standing still, where the UKF's zero
    angular-rate update fuses omega = 0 (localization/double_ukf.py). Driving to a
    goal, the robot may stand still for only a few seconds in minutes: in
    bench-motion's passage run it stood still 12 s of 146, and an unlearned bias of
    -0.004 rad/s turned the heading 27 degrees, half a metre at the goal. So, like a
    pedestrian INS's zero-velocity updates, the controller stops for
    ``standstill_pause_s`` once it has moved ``standstill_every_s`` without standing
    still (any standstill counts: a hold, a goal, a back-off's end), preferably as a
    turn on the spot begins, where the stop costs least.
"""

    def __init__(self, config: MotionControllerConfig = MotionControllerConfig()):
        if not isinstance(config, MotionControllerConfig):
            raise PlanningConfigError(
                f'config must be a MotionControllerConfig, got {type(config).__name__}')
        self.config = config
        self.position = PositionController(config.position)
        self.safety = SafetyLayer(config.safety)
        self.motor = MotorController(config.motor)
        self.detector = CollisionDetector(config.collision)
        self.impact = ImpactDetector(config.impact, config.motion.nominal_period_s)
        self.cspace: ConfigurationSpace | None = None
        self._path_points: list = []        # the followed plan, densified to ~one cell
        self._path_xy = np.zeros((0, 2))
        self._path_clearance: np.ndarray | None = None   # ... its clearance on the map it met
        self._crossing_point = np.zeros(0, dtype=bool)   # ... where the body did not fit then
        self.mode = IDLE
        self.goal: tuple | None = None
        self.goal_collisions = 0
        self.collisions = 0                 # all collisions declared, for diagnostics
        self.collision_kinds = {'stall': 0, 'impact': 0}
        self.fail_reason = ''
        self.blocked = False
        self.dt_anomalies = 0
        self.last_reasons: tuple = ()
        self.last_output: CycleOutput | None = None
        self._last_now = None
        self._pose = None
        self._raw_pose = None               # the estimate as received (self._pose: corrected)
        self._had_pose = False
        self._external = None               # (v, omega, receipt stamp)
        self._sent = (0.0, 0.0)             # last command sent to the motor controller
        self._held_since = None
        self._backoff = None                # (start time, start pose or None)
        self._pending_path = None
        self._waiting_since = None
        self._still_since = None            # wheels measured stopped since
        self._last_still = None             # end of the last standstill of pause_s
        self._pausing = False
        self._pause_started = None
        self._last_request = (0.0, 0.0)
        self.pauses = 0
        self._held_forward_since = None     # the PID's forward request held since
        self._look: _Look | None = None
        self._looked_at = None              # where the last look was, this goal
        self.looks = 0
        self._drop_held_since = None        # the PID's forward request held by a drop
        self._retreat = None                # (start time, start pose or None)
        self._retreated = False             # ... already, on this plan
        self.retreats = 0
        sonars = config.safety.sonars       # the crossing's jamb fix (None: off)
        self.jambs = JambFix(config.crossing, sonars['left'], sonars['right'],
                             config.safety.robot_radius_m) \
            if config.crossing.enabled and {'left', 'right'} <= set(sonars) else None
        self.approaches = 0                 # throat approaches lined up on, for diagnostics

    # --- inputs ---------------------------------------------------------------------------
    def set_path(self, waypoints) -> None:
        """A new /plan: (n, 2) points in odom. Empty (or None): stop, IDLE. During a
        back-off the plan is kept and followed once the back-off ends. Raises
        PlanningConfigError for a malformed or non-finite path (the state is then
        unchanged)."""
        try:
            pts = [] if waypoints is None else [tuple(map(float, p)) for p in waypoints]
        except (TypeError, ValueError):
            raise PlanningConfigError('path must be a sequence of (x, y) points') from None
        if not pts:
            self.position.stop()
            self.mode, self.goal, self.goal_collisions = IDLE, None, 0
            self._pending_path = None
            self._reset_motion_state()
            return
        if any(len(p) != 2 or not all(math.isfinite(v) for v in p) for p in pts):
            raise PlanningConfigError('path points must be finite (x, y) pairs')
        goal = pts[-1]
        same_goal = self.goal is not None and self._goal_text(goal) == self._goal_text(self.goal)
        if not (same_goal and self.mode in (FOLLOWING, BACKING_OFF, WAITING_REPLAN)):
            self.goal_collisions = 0        # a new goal, or a new attempt after the end
            self._looked_at = None
        self.goal = goal
        if self.mode == BACKING_OFF:
            self._pending_path = pts
            return
        keep = same_goal and self.mode == FOLLOWING
        look, retreat = (self._look, self._retreat) if keep else (None, None)
        self._start_following(pts)
        self._look = look                   # a replan does not cut a look short
        self._retreat = retreat             # ... nor a retreat
        self._retreated = retreat is not None

    def set_map(self, cspace: ConfigurationSpace | None) -> None:
        """The configuration space of the latest /map for the predictive check (None:
        no map, no check)."""
        if cspace is not None and not isinstance(cspace, ConfigurationSpace):
            raise PlanningConfigError(f'cspace must be a ConfigurationSpace, got '
                                      f'{type(cspace).__name__}')
        self.cspace = cspace
        self._remeasure_crossings()

    def _remeasure_crossings(self) -> None:
        """The plan's crossings (its points where the body did not fit, _margin_at) are
        measured again on each new map; the rest of the plan keeps the clearance of the
        first map it met. A map that opens a crossing to a body fit makes it a passage,
        with the plan's own margin there. In a bench-motion run (motion_passages seed
        0, dbc0b30) a probe crossed a passage mapped 6 cells wide; looking from the
        mouth cleared one more cell, the body fitted with 6 mm of rim a side, but the
        crossing kept the 5 cm comfort margin measured on the first map and held the
        robot until a probe mark closed the passage (no_path)."""
        if self._path_clearance is None or self.cspace is None:
            return
        crossing = np.flatnonzero(self._crossing_point)
        for k in crossing:
            x, y = self._path_xy[k]
            self._path_clearance[k] = clearance_at(self.cspace, x, y)

    def external_command(self, v: float, omega: float, stamp_s: float) -> bool:
        """A /cmd_vel from outside, received at stamp_s (the node's clock). False (and
        ignored) if any value is not finite."""
        v, omega, stamp = _as_float(v), _as_float(omega), _as_float(stamp_s)
        if not all(math.isfinite(x) for x in (v, omega, stamp)):
            return False
        self._external = (v, omega, stamp)
        return True

    def update_sonar(self, name: str, range_m: float, stamp_s: float) -> None:
        self.safety.update_sonar(name, range_m, stamp_s)
        if self.jambs is not None:
            self.jambs.add_range(name, _as_float(range_m), _as_float(stamp_s), self._raw_pose)

    def update_cliff(self, name: str, range_m: float, stamp_s: float) -> None:
        self.safety.update_cliff(name, range_m, stamp_s)

    def update_imu(self, stamp_s: float, accel_x: float, pitch_rate: float = 0.0) -> None:
        """A sample of /imu/data for the impact check: the forward acceleration and the
        pitch rate (the gyro's y axis)."""
        self.impact.add_sample(_as_float(stamp_s), _as_float(accel_x), _as_float(pitch_rate))

    # --- the cycle ------------------------------------------------------------------------
    def step(self, now_s: float, pose, wheel_speeds, gyro_z: float,
             pose_stamp_s: float | None = None) -> CycleOutput:
        """One control cycle at now_s (the encoder message's stamp, sim time).

        pose: (x, y, theta) in odom, the latest estimate, or None; pose_stamp_s: its
        stamp (None: taken as current). wheel_speeds: (left, right) rim speeds m/s
        (NaN: unknown). gyro_z: the latest yaw rate (rad/s, NaN: unknown). Never
        raises on bad numbers: they stop the robot."""
        m = self.config.motion
        now = _as_float(now_s)
        if not math.isfinite(now):
            self.motor.reset()
            return self._output((0.0, 0.0), (0.0, 0.0), None, 'none', ('invalid_clock',),
                                m.nominal_period_s)
        dt = self._dt(now)
        try:
            left, right = (_as_float(s) for s in tuple(wheel_speeds)[:2])
        except (TypeError, ValueError):
            left = right = math.nan
        gyro = _as_float(gyro_z)
        reasons = []
        pose = _finite_pose(pose) if pose is not None else None
        pose_ok = pose is not None
        if pose_ok and pose_stamp_s is not None:
            age = now - _as_float(pose_stamp_s)
            pose_ok = math.isfinite(age) and age <= m.pose_timeout_s
        if pose_ok:
            self._raw_pose = pose
            self.safety.update_pose(*pose, now if pose_stamp_s is None else _as_float(pose_stamp_s))
            if self.jambs is not None:
                # near a throat, steer and check the map with the estimate's drift
                # relative to the jambs taken out (crossing.py); the safety layer's echo
                # memory keeps the estimate's own frame
                pose = self.jambs.corrected(pose)
            self._pose, self._had_pose = pose, True

        # collision detection on last cycle's command (what the measured speeds answer),
        # before anything else: it decides this cycle's mode
        kind = self._detect(now, left, right, gyro)
        point = self._on_collision(now, kind, pose if pose_ok else None) if kind else None

        # the controller's own request
        request, source = (0.0, 0.0), 'none'
        if self.mode == BACKING_OFF:
            request, source = self._backoff_request(now, pose if pose_ok else None)
        if self.mode == WAITING_REPLAN and now - self._waiting_since > m.replan_timeout_s:
            self._fail('no_replan')
        self._track_standstill(now, left, right)
        look = self._look_request(now, pose) if self.mode == FOLLOWING and pose_ok else None
        if self._retreat is not None and self.mode == FOLLOWING:
            request, source = self._retreat_request(now, pose if pose_ok else None)
            reasons.append('retreat:drop')
        elif look is not None:
            request, source = look, 'look'
            reasons.append('look:back' if look[0] < 0.0 else 'look')
        elif self.mode == FOLLOWING:
            if pose_ok and self._pause_due(now):
                # the PID is not stepped: its integrals must not wind up while held
                source = 'pid'
                reasons.append('pause:standstill')
            elif pose_ok:
                c = self.position.update(pose, dt)
                if c.reached:
                    self.mode = REACHED
                    self._reset_motion_state()
                else:
                    request, source = (self._through_throat(pose, c.v), c.omega), 'pid'
                    self._last_request = request
            else:
                source = 'pid'
        own = request if source in ('pid', 'backoff', 'look', 'retreat') else None

        # a fresh external command overrides
        ext = self._external
        if ext is not None and abs(now - ext[2]) <= m.cmd_vel_timeout_s:
            v, w, source = ext[0], ext[1], 'external'
            own = None
        else:
            v, w = request
        if not pose_ok:
            if source != 'none':
                reasons.append('no_pose' if not self._had_pose else 'stale:pose')
            v = w = 0.0
        # predictive footprint check on the map
        p = self.config.predict
        if p.enabled and self.cspace is not None and pose_ok and (v != 0.0 or w != 0.0):
            margin = self._margin_at(pose)
            scale = self._predict(pose, v, w, margin)
            if scale < 1.0:
                # Slow the forward motion, not the turn: a round robot turning on the
                # spot brings its rim no nearer to anything, and a robot held still
                # beside a wall must be able to turn to the way out.
                reasons.append(f'predict:{scale:.2f}')
                if self._predict(pose, v * scale, w, margin) >= 1.0:
                    v = v * scale
                else:
                    v = 0.0
                steer = self._steer_clear(pose, request, v, margin) \
                    if source == 'pid' else None
                if steer is not None:
                    v, w = steer
                    reasons.append('predict:steer')
            if self._caution(pose, v, w):
                v = p.caution_speed_m_s
                reasons.append('caution')
        # the sensors have the last word
        decision = self.safety.filter(v, w, now)
        if source == 'pid' and pose_ok and 'obstacle:memory' in decision.reasons:
            steer = self._steer_past_memory(pose, request, decision.v, now)
            if steer is not None:
                reasons.extend(decision.reasons)
                reasons.append('memory:steer')
                decision = self.safety.filter(*steer, now)
        reasons.extend(decision.reasons)
        cmd = (decision.v, decision.omega)
        duty = self.motor.update(cmd[0], cmd[1], left, right, dt)
        self.impact.record_command(now, cmd[0])
        self._sent = cmd
        self._track_blocked(now, source, request, cmd)
        self._track_drop(now, source, request, decision, pose if pose_ok else None)
        self._track_look(now, source, request, cmd, pose if pose_ok else None)
        out = self._output(duty, cmd, own, source, tuple(reasons), dt, point, kind)
        return out

    # --- pieces ---------------------------------------------------------------------------
    def _track_standstill(self, now: float, left: float, right: float) -> None:
        """Note when the wheels have stood still for standstill_pause_s."""
        m = self.config.motion
        still = (math.isfinite(left) and math.isfinite(right)
                 and max(abs(left), abs(right)) < m.standstill_speed_m_s)
        if not still:
            self._still_since = None
            return
        if self._still_since is None:
            self._still_since = now
        if now - self._still_since >= m.standstill_pause_s:
            self._last_still = now
            if self._pausing:
                self._pausing = False
                self.position.reset_derivatives()

    def _pause_due(self, now: float) -> bool:
        """Hold still now? Once due, as a turn on the spot begins (the PID's last
        request: |v| small, omega not); half a period later at any time."""
        m = self.config.motion
        if self._pausing:
            if now - self._pause_started < 3.0 * m.standstill_pause_s:
                return True
            self._pausing = False           # wheels that never read stopped (NaN speeds)
            self._last_still = now
            return False
        if m.standstill_every_s <= 0.0:
            return False
        if self._last_still is None:
            self._last_still = now          # the first cycle of following
            return False
        overdue = now - self._last_still - m.standstill_every_s
        v, w = self._last_request
        spot_turn = abs(v) < 0.02 and abs(w) > 0.2
        if overdue >= 0.5 * m.standstill_every_s or (overdue >= 0.0 and spot_turn):
            self._pausing, self._pause_started = True, now
            self.pauses += 1
            return True
        return False

    def _track_look(self, now: float, source: str, request, cmd, pose) -> None:
        """Start a look once the PID's forward request has been held at ~zero (by the
        predictive check or the safety layer) for look_after_s, unless the robot
        already looked within look_again_m of here for this goal."""
        m = self.config.motion
        held = source == 'pid' and request[0] >= m.blocked_speed_m_s and \
            abs(cmd[0]) < m.blocked_speed_m_s
        if not held or pose is None or m.look_after_s <= 0.0 or self._look is not None:
            self._held_forward_since = None
            return
        if self._held_forward_since is None:
            self._held_forward_since = now
        if now - self._held_forward_since < m.look_after_s:
            return
        if self._looked_at is not None and \
                math.dist(self._looked_at, pose[:2]) < m.look_again_m:
            return
        back = m.look_backoff_m > 0.0 and self.safety.nearest_echo_m(now) < m.look_clearance_m
        self._look = _Look(base=pose[2], started=now,
                           back_from=(pose[0], pose[1]) if back else None)
        self._looked_at = (pose[0], pose[1])
        self._held_forward_since = None
        self.looks += 1

    def _look_request(self, now: float, pose) -> tuple | None:
        """The (v, omega) of the look, None when there is none (or it just ended).

        A sonar's cone sees only +-15 degrees about its axis, so a robot held in front
        of a gap the map believes closed sees neither of its edges: from the middle of
        bench-motion's 0.43 m passage, the cells the map had wrongly closed beside the
        jambs lay 27-45 degrees off the centre sonar and 40 off the side ones, and three
        seconds of standing there (a still sonar's readings weigh 1/k, mapper.py) left
        them closed. Turning look_angle_rad each way on the spot sweeps the centre cone
        across them with the long echo from beyond the gap. Turning on the spot is free
        of the predictive check (a round robot's rim comes no nearer to anything).

        But its centre drifts by millimetres as it turns, so a look that begins with
        an echo nearer the rim than look_clearance_m first backs straight off (at
        backoff_speed_m_s) until none is, or look_backoff_m. Why: in a bench-motion run
        (living_room seed 0, 25b47d6) the robot seeking the goal inside the sofa, its
        estimate 12 cm off, stopped with its rim 6 mm from the sofa's corner, which lay
        between the centre and right cones (the centre sonar read the sofa's face
        3.3 cm off); the look's turns touched it, and the turn onto the next plan
        touched it again."""
        look = self._look
        if look is None:
            return None
        m = self.config.motion
        if look.back_from is not None:
            if (self.safety.nearest_echo_m(now) < m.look_clearance_m
                    and math.dist(look.back_from, pose[:2]) < m.look_backoff_m
                    and now - look.started < 2.0 * m.look_backoff_m / m.backoff_speed_m_s):
                return (-m.backoff_speed_m_s, 0.0)
            look.back_from, look.base, look.started = None, pose[2], now
        targets = (m.look_angle_rad, -m.look_angle_rad, 0.0)
        budget = 3.0 * (4.0 * m.look_angle_rad / m.look_rate_rad_s + 3.0 * m.look_dwell_s)
        if now - look.started > budget:     # a turn that never arrives: give up
            look.step = len(targets)
        while look.step < len(targets):
            if look.dwell_since is None:
                err = math.remainder(look.base + targets[look.step] - pose[2], math.tau)
                if abs(err) > 0.05:
                    return (0.0, max(-m.look_rate_rad_s, min(m.look_rate_rad_s, 2.0 * err)))
                look.dwell_since = now
            if now - look.dwell_since < m.look_dwell_s:
                return (0.0, 0.0)
            look.step, look.dwell_since = look.step + 1, None
        self._look = None
        self.position.reset_derivatives()
        return None

    def _predict(self, pose, v: float, w: float, margin: float) -> float:
        p = self.config.predict
        return predict_footprint_collision(pose, v, w, self.cspace, p.horizon_s, p.rate_hz,
                                           margin, p.min_time_s)

    def _caution(self, pose, v: float, w: float) -> bool:
        """Slow to caution_speed_m_s? Yes when faster and, within the predictive check's
        horizon, the rim would close to within caution_margin_m of a cell the map holds
        above the free threshold: an obstacle, or an echo not yet confirmed.

        Why: the cones leave 10 degree blind wedges between them, and a table leg (5 cm
        across) in one is seen by no sonar until it is a few cm off. The map knew of
        it, but only as cells of 30-60 percent, which the configuration space costs as
        unknown and does not inflate. In bench-motion living_room seed 0 (a097764)
        the plan passed the leg by 4.7 cm at 0.28 m/s; the right sonar's first echo
        came with 3 cm left, its next reading was an outlier from 1.6 m, and the rim
        touched. At 0.12 m/s the robot covers 1.2 cm in the ~0.1 s the safety layer
        needs to react, and rolls 0.25 cm once stopped (0.86 cm from 0.3 m/s, the drive
        model of test_motor_control)."""
        p = self.config.predict
        if p.caution_margin_m <= 0.0 or v <= p.caution_speed_m_s:
            return False
        return math.isfinite(time_to_collision(pose, v, w, self.cspace, p.horizon_s, p.rate_hz,
                                               p.caution_margin_m, unsure=True))

    def _steer_clear(self, pose, request, v: float, margin: float):
        """(v, omega) that gets a held robot out of a tight spot, or None.

        The PID's forward request was refused while the robot's rim is already within
        comfort_margin_m of the map's obstacles; its turn, if any, is towards the
        refused heading. The straight line at the nearest heading within steer_max_rad that
        the predictive check lets the robot creep along (at steer_speed_m_s, without
        getting closer to anything) is taken: forward at once if that is the present
        heading, else a turn on the spot towards it (turning brings a round robot's rim
        no nearer to anything). Facing a wall there is no such heading, so the robot
        stays held (and looks, or is BLOCKED) as before.

        Why: bench-motion motion_passages seed 1 (a97030a) held the robot in the
        mouth of the passage for 20 replans. Its path left the passage obliquely
        towards the goal (valid on the planner's configuration space, which decides on
        cell quarter points), the PID faced along it, and every step forward took the
        rim nearer a jamb than the 2 cm margin; the PID asked for no turn, the check
        allowed no motion, and each replan gave the same path."""
        p = self.config.predict
        if p.steer_max_rad <= 0.0 or request[0] <= 0.0 or v != 0.0:
            return None
        x, y, theta = pose[0], pose[1], pose[2]
        if clearance_at(self.cspace, x, y) - self.cspace.config.robot_radius_m \
                >= p.comfort_margin_m:
            return None
        speed = min(request[0], p.steer_speed_m_s)
        prefer = 1.0 if request[1] >= 0.0 else -1.0
        for k in range(int(p.steer_max_rad / p.steer_step_rad + 1e-9) + 1):
            for sign in ((prefer, -prefer) if k else (0.0,)):
                heading = theta + sign * k * p.steer_step_rad
                if self._predict((x, y, heading), speed, 0.0, margin) >= 1.0:
                    return (speed, 0.0) if k == 0 else (0.0, sign * p.steer_turn_rate_rad_s)
        return None

    def _steer_past_memory(self, pose, request, v: float, now: float):
        """A turn on the spot that frees a robot the safety layer's echo memory holds,
        or None: the nearest heading within steer_max_rad along which the remembered
        echoes (and the predictive check on the map) let it creep at steer_speed_m_s,
        preferring the side the PID turns to. A wall ahead leaves no such heading and
        the robot stays held (BLOCKED, then a new plan), as with the live sonars.

        Why: entering a passage off its axis (the estimate a few cm off), the robot
        has one jamb's face remembered ahead beside it; the memory holds the forward
        speed near zero while the PID keeps the heading that brings the rim to the
        jamb's corner (2fa8e85's first bench run: held to 0.015 m/s, it crept on and
        touched). Turning away from the remembered face lets it creep towards the
        passage's middle instead, the map permitting."""
        p = self.config.predict
        speed = min(request[0], p.steer_speed_m_s)
        if p.steer_max_rad <= 0.0 or request[0] <= 0.0 or v >= speed:
            return None
        x, y, theta = pose
        check = p.enabled and self.cspace is not None
        margin = self._margin_at(pose) if check else 0.0
        prefer = 1.0 if request[1] >= 0.0 else -1.0
        turns = [sign * k * p.steer_step_rad
                 for k in range(1, int(p.steer_max_rad / p.steer_step_rad + 1e-9) + 1)
                 for sign in (prefer, -prefer)]
        for turn, limit in zip(turns, self.safety.memory_speed_limits(now, turns)):
            if limit < speed:
                continue
            if check and self._predict((x, y, theta + turn), speed, 0.0, margin) < 1.0:
                continue
            return 0.0, math.copysign(p.steer_turn_rate_rad_s, turn)
        return None

    def _margin_at(self, pose) -> float:
        """The predictive check's margin here: comfort_margin_m, or, within
        narrow_lookahead_m of a stretch of the plan that passes closer to the map's
        obstacles than that, the plan's own rim clearance there less 1 cm (down to
        passage_margin_m). The plan's clearance is taken on the first map the controller holds
        while following it, so a wall that thickens as the robot nears a passage does
        not relax the margin further; only its crossings are measured again on each map
        (``_remeasure_crossings``). A point of the plan where the body does not fit
        (a probe plan's crossing of believed-occupied cells, a wall mapped across the
        path) within crossing_comfort_m of the robot threads no passage and relaxes
        nothing: the robot stops comfort_margin_m in front of the cells, where it looks.
        Its approach, the plan's points within crossing_comfort_m of the crossing, whose
        clearance falls towards the wall, is no passage either and relaxes nothing while
        the robot is farther off. In a bench-motion run of motion_passages (seed 0) the
        robot probing the pen stopped 2 cm from its corner, and the looks' turns on the
        spot, which drift the centre by millimetres, took the rim to 5.5 mm of it.

        A crossing farther off than crossing_comfort_m (but within the lookahead) leaves
        the rest of the plan its own margin: in a bench-motion run (motion_passages seed
        1, 78d8695) a probe's approach to the passage ran north along the inner wall
        past a cell the map held 7 cm out from the jamb, 4 cm from the rim; the
        passage's crossing 0.5 m ahead kept the 5 cm comfort margin, the check held the
        robot there for 27 s (six BLOCKED, the probes used up) and the goal timed out.

        Why: margin_m (2 cm) is what a 0.43 m passage leaves a 0.33 m robot after the
        map has narrowed it, but the map's 5 cm cells and the estimate's few cm of drift
        are more than 2 cm. A quick bench-motion run's contact in open space was exactly
        that: the pen's corner, mapped as the robot rounded it, was passed at 4.3 cm by
        the map and the estimate and touched in truth (motion_passages seed 0, 24.9 s).
        In a passage the plan threads, the margin follows the plan's own clearance down
        to passage_margin_m (5 mm), not to margin_m: the planner's configuration space
        decides on cell quarter points, so it opens a passage whose narrowest cells
        leave the rim 1 cm in the map, and with a 2 cm floor the robot stood in the
        mouth of motion_passages' passage for 150 s (seed 1, at the standstill-pause
        commit), the estimate 2 cm from the truth and 3 cm of true room either side:
        the map's cells fill themselves, so its passage is narrower than the real one."""
        p = self.config.predict
        if p.comfort_margin_m <= p.margin_m or not self._path_points:
            return p.margin_m
        radius = self.cspace.config.robot_radius_m
        if self._path_clearance is None:
            self._path_xy = np.asarray(self._path_points, dtype=float)
            self._path_clearance = np.array([clearance_at(self.cspace, x, y)
                                             for x, y in self._path_points])
            self._crossing_point = self._path_clearance < radius
        away = np.hypot(self._path_xy[:, 0] - pose[0], self._path_xy[:, 1] - pose[1])
        near = away <= p.narrow_lookahead_m
        clear = self._path_clearance[near]
        crossing = clear < radius
        if crossing.any():
            if away[near][crossing].min() <= p.crossing_comfort_m:
                return p.comfort_margin_m   # in front of the crossing: no passage
            pts = self._path_xy[near]
            cross = pts[crossing]
            gap = np.hypot(pts[:, None, 0] - cross[None, :, 0],
                           pts[:, None, 1] - cross[None, :, 1]).min(axis=1)
            clear = clear[gap > p.crossing_comfort_m]   # nor is the approach to it
        tightest = float(clear.min()) if clear.size else math.inf
        return min(p.comfort_margin_m,
                   max(p.passage_margin_m, tightest - radius - NARROW_SLACK_M))

    def _dt(self, now: float) -> float:
        m = self.config.motion
        last, self._last_now = self._last_now, now
        if last is None:
            return m.nominal_period_s
        dt = now - last
        if not dt > 0:
            self.dt_anomalies += 1
            return m.nominal_period_s
        if dt > m.max_dt_s:
            self.dt_anomalies += 1
            return m.max_dt_s
        return dt

    def _detect(self, now: float, left: float, right: float, gyro: float) -> str:
        """'stall' (the seed's detector: wheels or gyro), 'impact' (accelerometer) or ''.

        No impact during a drop retreat: it reverses over the floor the robot has just
        driven, while its front casters come back over the hole's edge and tip the body
        (pitch rates of 0.2 rad/s). In bench-motion living_room seed 0 (e32fb9e) the
        accelerometer read that as an impact 10 cm into a retreat, where the evaluator
        saw no contact; its mark, 7 cm behind the robot, closed the way back between the
        cliff sensors' drop marks, and the robot stood there for two goals. The wheels'
        stall test still runs."""
        impact = self.impact.process(now)
        stall = self.detector.update(self._sent[0], self._sent[1], left, right, gyro)
        if stall:
            return 'stall'
        if impact and self._retreat is not None:
            self.impact.reset()
            return ''
        return 'impact' if impact else ''

    def _on_collision(self, now: float, kind: str, pose) -> tuple | None:
        """Count it, give the contact point, and start the back-off if following."""
        self.collisions += 1
        self.collision_kinds[kind] += 1
        point = None
        if pose is not None:
            x, y, th = pose
            direction = -1.0 if self._sent[0] < 0 else 1.0   # a pure turn: the front rim
            r = self.config.safety.robot_radius_m
            point = (x + direction * r * math.cos(th), y + direction * r * math.sin(th))
        self.detector.reset()
        self.impact.reset()
        if self.mode == FOLLOWING:
            self.goal_collisions += 1
            self.mode, self._look = BACKING_OFF, None
            self._backoff = (now, pose)
            self._pending_path = None
            self.position.stop()
            self.motor.reset()              # its integral wound up pushing the wall
            self.blocked, self._held_since = False, None
        elif self.mode == BACKING_OFF:      # stuck behind as well: stop backing off
            self.goal_collisions += 1
            self._end_backoff(now)
        return point

    def _backoff_request(self, now: float, pose):
        m = self.config.motion
        self._backoff, done = self._reverse_progress(self._backoff, now, pose,
                                                     m.backoff_distance_m)
        if done:
            self._end_backoff(now)
            return (0.0, 0.0), 'none'
        return (-m.backoff_speed_m_s, 0.0), 'backoff'

    def _reverse_progress(self, started, now: float, pose, distance_m: float):
        """A reverse that began at ``started`` = (time, pose or None): the same with the
        start pose filled in from the first pose, and whether it is over (distance_m
        covered by the pose, or backoff_timeout_s passed)."""
        start_t, start_pose = started
        if start_pose is None and pose is not None:
            started, start_pose = (start_t, pose), pose
        moved = 0.0 if (start_pose is None or pose is None) else \
            math.hypot(pose[0] - start_pose[0], pose[1] - start_pose[1])
        return started, (moved >= distance_m
                         or now - start_t >= self.config.motion.backoff_timeout_s)

    def _end_backoff(self, now: float) -> None:
        self._backoff = None
        self.detector.reset()
        self.impact.reset()
        self.motor.reset()
        if self.goal_collisions >= self.config.motion.max_collisions:
            self._fail('collisions')
        elif self._pending_path is not None:
            pts, self._pending_path = self._pending_path, None
            self._start_following(pts)
        else:
            self.mode, self._waiting_since = WAITING_REPLAN, now

    def _track_drop(self, now: float, source: str, request, decision, pose) -> None:
        """Start a retreat when the safety layer has held the PID's forward request, or
        its turn, for a drop for drop_retreat_after_s (once per plan). The turn counts
        too: a path that leads back from the edge asks first for a turn on the spot,
        and with both cliff sensors over the edge every turn swings one of them
        forward (bench-motion, living_room seed 0, 9e1e26f: 20 replans at the hole)."""
        m = self.config.motion
        refused = ((request[0] > 0.0 and decision.v <= 0.0)
                   or (request[1] != 0.0 and decision.omega == 0.0))
        held = (self.mode == FOLLOWING and source == 'pid' and refused
                and any(r.startswith('drop:') for r in decision.reasons))
        if not held:
            self._drop_held_since = None
            return
        if self._drop_held_since is None:
            self._drop_held_since = now
        if (m.drop_retreat_m > 0.0 and not self._retreated
                and now - self._drop_held_since >= m.drop_retreat_after_s):
            self._retreat, self._retreated = (now, pose), True
            self._drop_held_since = None
            self.retreats += 1

    def _retreat_request(self, now: float, pose):
        """Reverse at backoff_speed_m_s until drop_retreat_m is covered (by the pose) or
        backoff_timeout_s has passed."""
        m = self.config.motion
        self._retreat, done = self._reverse_progress(self._retreat, now, pose,
                                                     m.drop_retreat_m)
        if done:
            self._retreat = None
            return (0.0, 0.0), 'none'
        return (-m.backoff_speed_m_s, 0.0), 'retreat'

    def _start_following(self, pts) -> None:
        pts, precise = self._approach(pts)
        self.position.set_path(pts, precise)
        self._path_points = densify(pts, PATH_SAMPLE_M).tolist()   # once per plan
        self._path_clearance = None         # measured on the next map in hand
        self.mode = FOLLOWING
        self.fail_reason = ''
        self._reset_motion_state()

    def _approach(self, pts) -> tuple:
        """(path, precise indices): the plan with the waypoint to stop and line up on
        before the first throat it threads (crossing.line_up), as the position
        controller's precise index; the plan as it is and () if there is none or no
        map. Also tells the jamb fix which throat is next."""
        if self.jambs is None:
            return pts, ()
        if self.cspace is None or len(pts) < 2:
            self.jambs.set_throat(None)
            return pts, ()
        throat = first_throat(pts, self.cspace)
        self.jambs.set_throat(throat)
        if throat is None:
            return pts, ()
        measure = self.jambs.needs_measuring
        lined = line_up(pts, throat, self._raw_pose, self.config.crossing,
                        self.config.position.line_up_rad, measure=measure)
        if lined is None:
            return pts, ()
        self.jambs.sent_back |= measure
        self.approaches += 1
        new, index = lined
        return [tuple(map(float, p)) for p in new], (index,)

    def _through_throat(self, pose, v: float) -> float:
        """The PID's forward speed, capped at crossing.approach_speed_m_s on the way
        from the line-up point to the throat the plan threads, where the side sonars
        range its jambs' corners (crossing.py)."""
        c = self.config.crossing
        t = self.jambs.throat if self.jambs is not None else None
        if t is None or v <= c.approach_speed_m_s:
            return v
        along, across, _ = axis_frame(t, *pose)
        if -c.approach_max_m <= along <= -c.min_depth_m and abs(across) <= c.max_lateral_m:
            return c.approach_speed_m_s
        return v

    def _fail(self, reason: str) -> None:
        self.mode, self.fail_reason = FAILED, reason
        self.position.stop()
        self._pending_path = None
        self._reset_motion_state()

    def _reset_motion_state(self) -> None:
        self.blocked, self._held_since = False, None
        self._held_forward_since, self._look = None, None
        self._backoff = None
        self._drop_held_since = self._retreat = None
        self._retreated = False
        self.detector.reset()
        self.impact.reset()

    def _track_blocked(self, now: float, source: str, request, cmd) -> None:
        """BLOCKED: the PID asks for motion but the predictive check or the safety layer
        has held the command at ~zero for longer than blocked_timeout_s."""
        m = self.config.motion
        if self.mode != FOLLOWING:
            self.blocked, self._held_since = False, None
            return
        if source != 'pid':                 # an override restarts the clock, keeps the flag
            self._held_since = None
            return
        half = self.config.position.wheel_base_m / 2.0
        asked = abs(request[0]) + abs(request[1]) * half
        sent = abs(cmd[0]) + abs(cmd[1]) * half
        if asked >= m.blocked_speed_m_s and sent < m.blocked_speed_m_s:
            if self._held_since is None:
                self._held_since = now
            if now - self._held_since > m.blocked_timeout_s:
                self.blocked = True
        else:
            self.blocked, self._held_since = False, None

    @staticmethod
    def _goal_text(goal) -> str:
        return f'{goal[0]:.3f},{goal[1]:.3f}'

    @property
    def status(self) -> str:
        """The contract's /controller/status line."""
        if self.mode == IDLE or self.goal is None:
            return 'IDLE'
        g = f'goal={self._goal_text(self.goal)}'
        if self.mode == FOLLOWING:
            return f'BLOCKED {g}' if self.blocked else f'FOLLOWING {g}'
        if self.mode == REACHED:
            return f'GOAL_REACHED {g}'
        if self.mode in (BACKING_OFF, WAITING_REPLAN):
            return f'COLLISION {g} count={self.goal_collisions}'
        return f'FAILED {g} reason={self.fail_reason}'

    def _output(self, duty, cmd, request, source, reasons, dt, point=None,
                kind='') -> CycleOutput:
        self.last_reasons = reasons
        out = CycleOutput(tuple(duty), tuple(cmd), request, source, self.status, self.mode,
                          point, kind, reasons, dt)
        self.last_output = out
        return out

    def diagnostics(self) -> dict:
        """Key values for /diagnostics."""
        out = self.last_output
        return {
            'state': self.mode,
            'status': self.status,
            'safety_reasons': ' '.join(self.last_reasons) or 'none',
            'collisions': self.collisions,
            'collisions_stall': self.collision_kinds['stall'],
            'collisions_impact': self.collision_kinds['impact'],
            'goal_collisions': self.goal_collisions,
            'duty_left': round(out.duty[0], 4) if out else 0.0,
            'duty_right': round(out.duty[1], 4) if out else 0.0,
            'cmd_v': round(out.cmd[0], 4) if out else 0.0,
            'cmd_omega': round(out.cmd[1], 4) if out else 0.0,
            'source': out.source if out else 'none',
            'map': self.cspace is not None,
            'dt_anomalies': self.dt_anomalies,
            'standstill_pauses': self.pauses,
            'looks': self.looks,
            'drop_retreats': self.retreats,
            'throat_approaches': self.approaches,
            'jamb_fits': self.jambs.fits if self.jambs is not None else 0,
            'jamb_fix_m': round(self.jambs.fix(self._raw_pose), 4)
            if self.jambs is not None else 0.0,
        }
