"""Position controller of the seed (section 3.2.3, "Position control").

The error to the target is put in polar form (eq 3.64): distance e_r and bearing
e_theta relative to the heading. Each goes through its own PID (eqs 3.65-3.68): the
integral is the recursive sum of e dt (eq 3.65), the derivative the backward
difference (eq 3.66). The distance PID's output is tapered (eq 3.69),
u' = K_c u / (K_a + u), so the speed falls off smoothly near the goal and never
exceeds K_c, the speed limit the hardware can follow.

Wind-up: the seed's remedy, integrating "only over fixed periods of time", is a moving
window: the integral is the sum of e dt over the last ``integral_window_s`` seconds,
so a robot held in place (stuck in a hole, blocked wheel) accumulates at most
|e| * window, whatever the time it was held.

Additions the seed leaves implicit, each for a reason:
* the forward speed is scaled by (cos e_theta - cos e_max) / (1 - cos e_max), and is
  zero beyond e_max = ``rotate_in_place_rad`` (45 degrees, as Nav2's rotate-to-heading
  threshold): e_r cannot tell a target ahead from one behind, driving forward toward a
  target at 90 degrees only circles it, and a robot driving while far off the bearing
  of its path leaves the corridor the planner checked. The robot turns on the spot
  first and speeds up as it lines up. (max(0, cos e_theta), e_max = 90 degrees, was the
  rule before: bench-motion's passage world, seed 1, had the robot 1.8 cm from a wall
  the map had cleared, turning away from it at 2 rad/s with the forward speed rising
  to 0.065 m/s while still 70 degrees off; the rim met the wall);
* the speed and turn rate share the wheels' budget: |v| + |omega| l / 2 <= K_c, the
  turn keeps priority (it is what keeps the robot on its path);
* along a path, e_r for the speed is the remaining path length (distance to the
  current waypoint plus the rest of the path), so the robot does not slow down at
  every waypoint, only before the last; e_theta is the bearing of the current
  waypoint, which advances once the robot is within ``waypoint_tolerance_m``;
* the goal is reached within ``goal_tolerance_m``: the bearing of a target closer
  than the tracking error is noise, and chasing it would spin the robot on the spot;
* a waypoint of the path may be *precise* (``set_path(..., precise=...)``): the robot
  slows into it as into the goal, moves on only within ``goal_tolerance_m`` of it, and
  then turns on the spot until it faces the next waypoint within ``line_up_rad``
  before it drives on. The controller makes the start of a passage's straight
  approach one (crossing.py): the robot enters lined up, not cutting onto the axis.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from .config_space import PlanningConfigError


def wrap_angle(angle: float) -> float:
    """Angle in (-pi, pi]."""
    return math.pi - (math.pi - angle) % (2.0 * math.pi)


def _finite(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise PlanningConfigError(f'{name} must be a number, got {value!r}')
    value = float(value)
    if not math.isfinite(value):
        raise PlanningConfigError(f'{name} must be finite, got {value!r}')
    return value


def polar_error(pose, target) -> tuple[float, float]:
    """Eq 3.64: (e_r, e_theta), the distance to the target and its bearing relative to
    the heading, wrapped to (-pi, pi] (atan2 keeps the sign). pose = (x, y, theta),
    target = (x', y')."""
    x, y, theta = (_finite('pose', v) for v in pose)
    tx, ty = (_finite('target', v) for v in target)
    return math.hypot(tx - x, ty - y), wrap_angle(math.atan2(ty - y, tx - x) - theta)


def taper(u: float, k_c: float, k_a: float) -> float:
    """Eq 3.69, u' = K_c u / (K_a + u), for u >= 0 (0 for u <= 0: the controller never
    reverses toward a target). u' < K_c always; u' = K_c / 2 at u = K_a."""
    if u <= 0.0:
        return 0.0
    return k_c * u / (k_a + u)


@dataclass(frozen=True)
class PidGains:
    """Gains of one PID (eq 3.67) and its integral window (s; math.inf: unbounded, the
    textbook integral, kept for comparison)."""

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    integral_window_s: float = 1.0

    def __post_init__(self):
        for name in ('kp', 'ki', 'kd'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0:
                raise PlanningConfigError(f'{name} must be finite and >= 0, got {v!r}')
        w = self.integral_window_s
        if isinstance(w, bool) or not isinstance(w, (int, float)) or math.isnan(w) or w <= 0:
            raise PlanningConfigError(f'integral_window_s must be > 0 (inf: unbounded), got {w!r}')


class Pid:
    """u = Kp e + Ki sum_{window}(e dt) + Kd (e - e_prev) / dt  (eqs 3.65-3.67).

    ``angular``: e is an angle, so its change between steps is wrapped (a bearing
    crossing +-pi is a small change, not 2 pi)."""

    def __init__(self, gains: PidGains, angular: bool = False):
        if not isinstance(gains, PidGains):
            raise PlanningConfigError(f'gains must be PidGains, got {type(gains).__name__}')
        self.gains = gains
        self.angular = angular
        self.reset()

    def reset(self) -> None:
        self._window: deque = deque()   # (dt, e dt) of the steps inside the window
        self._window_time = 0.0
        self._integral = 0.0
        self._prev = None

    def reset_derivative(self) -> None:
        """Forget the previous error (the target changed: its jump is no rate)."""
        self._prev = None

    @property
    def integral(self) -> float:
        """sum of e dt over the window (eq 3.65)."""
        return self._integral

    def update(self, error: float, dt: float) -> float:
        e = _finite('error', error)
        dt = _finite('dt', dt)
        if dt <= 0:
            raise PlanningConfigError(f'dt must be > 0, got {dt}')
        g = self.gains
        self._integral += e * dt
        if math.isfinite(g.integral_window_s):
            self._window.append((dt, e * dt))
            self._window_time += dt
            # drop the oldest steps while the rest still covers the window
            while len(self._window) > 1 and self._window_time - self._window[0][0] >= \
                    g.integral_window_s - 1e-12:
                old_dt, old = self._window.popleft()
                self._window_time -= old_dt
                self._integral -= old
            if len(self._window) == 1:
                self._integral = self._window[0][1]     # no drift of the running sum
        if self._prev is None:
            derivative = 0.0
        else:
            de = e - self._prev
            derivative = (wrap_angle(de) if self.angular else de) / dt
        self._prev = e
        return g.kp * e + g.ki * self._integral + g.kd * derivative


def alignment(e_theta: float, rotate_in_place_rad: float) -> float:
    """The forward speed's factor at heading error e_theta: 0 beyond rotate_in_place_rad
    (turn on the spot), rising as cos to 1 lined up, (cos e - cos e_max) / (1 - cos e_max)."""
    c_max = math.cos(rotate_in_place_rad)
    return max(0.0, (math.cos(e_theta) - c_max) / (1.0 - c_max))


@dataclass(frozen=True)
class PositionControlConfig:
    """Gains and limits of the position controller; tuned on a unicycle with the
    motors' 0.1 s lag at 20 Hz (tests/planning/test_pid.py states the response)."""

    distance: PidGains = PidGains(kp=3.0, ki=0.1, kd=0.0, integral_window_s=1.0)
    heading: PidGains = PidGains(kp=2.5, ki=0.5, kd=0.1, integral_window_s=1.0)
    speed_limit_m_s: float = 0.30       # K_c of eq 3.69: 0.35 m/s at full duty, less 15%
                                        # of headroom for the wheel loop to correct the
                                        # motors' mismatch
    taper_m_s: float = 0.20             # K_a: K_c / 2 when u = 0.2 m/s (e_r ~ 7 cm); near
                                        # the goal v ~ K_c Kp / K_a e_r = 4.5/s * e_r
    max_turn_rate_rad_s: float = 2.0    # below the 2.98 rad/s of the wheels at full duty
    wheel_base_m: float = 0.235         # l: the wheels share |v| + |omega| l / 2 <= K_c
    goal_tolerance_m: float = 0.03
    waypoint_tolerance_m: float = 0.10
    rotate_in_place_rad: float = 0.785  # |e_theta| beyond this: turn on the spot (v = 0);
                                        # below, v scales from 0 there to 1 lined up
                                        # (pi / 2: max(0, cos e_theta), the rule before)
    line_up_rad: float = 0.05           # past a precise waypoint: turn on the spot until
                                        # facing the next one this closely

    def __post_init__(self):
        r = self.rotate_in_place_rad
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not 0.0 < r <= math.pi / 2:
            raise PlanningConfigError(f'rotate_in_place_rad must be in (0, pi/2], got {r!r}')
        for name in ('distance', 'heading'):
            if not isinstance(getattr(self, name), PidGains):
                raise PlanningConfigError(f'{name} must be PidGains')
        for name in ('speed_limit_m_s', 'taper_m_s', 'max_turn_rate_rad_s', 'wheel_base_m',
                     'goal_tolerance_m', 'waypoint_tolerance_m', 'line_up_rad'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise PlanningConfigError(f'{name} must be finite and > 0, got {v!r}')
        if self.waypoint_tolerance_m < self.goal_tolerance_m:
            raise PlanningConfigError('waypoint_tolerance_m must be >= goal_tolerance_m')


@dataclass(frozen=True)
class ControlCommand:
    """(v, omega) for the motor controller; reached: the last waypoint is reached (the
    command is then zero); waypoint: index of the waypoint being steered to."""

    v: float
    omega: float
    reached: bool
    waypoint: int
    distance_error: float = 0.0
    heading_error: float = 0.0


class PositionController:
    """Follows a path of waypoints (x, y) in the odom frame and reports the goal."""

    def __init__(self, config: PositionControlConfig = PositionControlConfig()):
        if not isinstance(config, PositionControlConfig):
            raise PlanningConfigError(
                f'config must be a PositionControlConfig, got {type(config).__name__}')
        self.config = config
        self.distance_pid = Pid(config.distance)
        self.heading_pid = Pid(config.heading, angular=True)
        self._path = np.zeros((0, 2))
        self._remaining = np.zeros(0)
        self._index = 0
        self._reached = True
        self._precise = frozenset()
        self._lining_up = False

    @property
    def waypoints(self) -> np.ndarray:
        return self._path.copy()

    @property
    def reached(self) -> bool:
        return self._reached

    def set_path(self, waypoints, precise=()) -> None:
        """New path (n, 2); a single point is a goal. ``precise``: indices of
        waypoints to stop on and line up at (module docstring). Resets both PIDs."""
        pts = np.asarray(waypoints, dtype=float)
        if pts.ndim == 1 and pts.shape == (2,):
            pts = pts.reshape(1, 2)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) == 0:
            raise PlanningConfigError(f'waypoints must have shape (n, 2), got {pts.shape}')
        if not np.isfinite(pts).all():
            raise PlanningConfigError('waypoints hold NaN or inf')
        try:
            marks = frozenset(int(i) for i in precise)
        except (TypeError, ValueError):
            raise PlanningConfigError(f'precise must be waypoint indices, got {precise!r}') \
                from None
        if any(not 0 <= i < len(pts) for i in marks):
            raise PlanningConfigError(f'precise indices {sorted(marks)} outside the path of '
                                      f'{len(pts)} waypoints')
        self._path = pts
        self._precise = marks
        self._lining_up = False
        seg = np.hypot(*np.diff(pts, axis=0).T) if len(pts) > 1 else np.zeros(0)
        # path length left after waypoint i
        self._remaining = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])
        self._index = 0
        self._reached = False
        self.distance_pid.reset()
        self.heading_pid.reset()

    def reset_derivatives(self) -> None:
        """After a pause in which update was not called: the error's change over the
        pause is no rate."""
        self.distance_pid.reset_derivative()
        self.heading_pid.reset_derivative()

    def stop(self) -> None:
        """Drop the path (the command becomes zero)."""
        self._path = np.zeros((0, 2))
        self._reached = True
        self._precise = frozenset()
        self._lining_up = False

    def update(self, pose, dt: float) -> ControlCommand:
        """One control step at pose (x, y, theta) after dt seconds. A pose that is not
        finite (a lost estimate) gives a zero command and leaves the state alone."""
        c = self.config
        if self._reached or len(self._path) == 0:
            return ControlCommand(0.0, 0.0, True, max(len(self._path) - 1, 0))
        try:
            finite = all(math.isfinite(float(p)) for p in pose) and len(pose) == 3
        except (TypeError, ValueError):
            finite = False
        if not finite:
            return ControlCommand(0.0, 0.0, False, self._index)
        last = len(self._path) - 1
        e_r, e_th = polar_error(pose, self._path[self._index])
        while self._index < last and e_r < (c.goal_tolerance_m if self._index in self._precise
                                            else c.waypoint_tolerance_m):
            self._lining_up = self._lining_up or self._index in self._precise
            self._index += 1
            e_r, e_th = polar_error(pose, self._path[self._index])
            self.heading_pid.reset_derivative()
        if self._index == last and e_r < c.goal_tolerance_m:
            self._reached = True
            return ControlCommand(0.0, 0.0, True, last, e_r, e_th)
        if self._lining_up and abs(e_th) <= c.line_up_rad:
            self._lining_up = False
        # into a precise waypoint as into the goal: the speed tapers off on the way
        along = e_r + (0.0 if self._index in self._precise else float(self._remaining[self._index]))
        u_v = self.distance_pid.update(along, dt)
        u_w = self.heading_pid.update(e_th, dt)
        omega = max(-c.max_turn_rate_rad_s, min(c.max_turn_rate_rad_s, u_w))
        v = taper(u_v, c.speed_limit_m_s, c.taper_m_s) * alignment(e_th, c.rotate_in_place_rad)
        v = min(v, max(0.0, c.speed_limit_m_s - abs(omega) * c.wheel_base_m / 2.0))
        if self._lining_up:
            v = 0.0
        return ControlCommand(v, omega, False, self._index, along, e_th)
