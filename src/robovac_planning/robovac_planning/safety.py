"""The last stage before the wheels: what the sensors say now overrides the plan.

``SafetyLayer`` takes the latest sonar and cliff readings with their times and the
(v, omega) the position controller asks for, and passes on what is safe:

* obstacles (seed requirement: "stop at least 1 cm before the object"): each sonar
  reports the nearest echo in its cone, so the object may lie anywhere on the arc of
  that range across the cone's width; for every point of the arc the robot's rim
  closes in at v cos(bearing) (a round robot turning on the spot brings its rim no
  nearer to anything, so only the forward speed matters). The forward speed is cut
  to what stops within the gap left beyond ``stop_distance_m``, given the time to
  react (the reading's age plus one control cycle) and to brake:
  v <= (gap - stop) / ((age + cycle + approach) cos(bearing)), zero when the gap is
  already inside the stop distance (the approach time is four times the motors' lag
  so that the limit, applied anew every cycle, brings the robot to rest without
  overshooting). Backing away and turning stay allowed;
* drops: a cliff sensor reading much longer than the floor distance (or no floor at
  all) marks a drop ahead of that wheel. The sensor point moves forward at
  v - omega y_s; that must not be positive, so the forward speed goes first and
  then any turn that would still swing the sensor forward; backing away and turning
  away remain;
* silence: if any sonar or cliff stream has not reported within
  ``sensor_timeout_s`` (or never did), everything stops: blind, the robot must not
  move;
* a NaN or infinite command is treated as a stop;
* memory (``echo_memory_s``): a sonar sees only its cone, so an object seen a moment
  ago leaves every cone as the robot turns past it, into the blind wedges between
  them and beside the robot: a box's corner met while rounding it, a jamb when
  entering a passage. The map is no help there: cones grazing a face clear it (a face
  met at more than 74.5 degrees from its normal never echoes). So echoes nearer than
  ``echo_memory_range_m`` are kept as points in odom, at the pose of their stamp,
  across the central ``echo_memory_cone_fraction`` of the cone, and limit the forward
  speed by the rule above for ``echo_memory_s``, wherever they now lie around the
  robot. A later echo from beyond a remembered point (by more than
  ``echo_memory_carve_m``), with the point in the same central part of that sonar's
  cone, shows the point was not there and drops it; the cone's edges are left out
  because a small face there can fall between the rays (the simulator casts three
  rings of them; the HC-SR04's lobe thins out too). A missing echo drops nothing (a
  grazing face returns none).
  Relative motion over a few seconds is what the estimate gets right (gyro and
  wheels), so the points stay where the sensors saw them, whatever the drift.

Reverse motion is blind (no sensor looks backward), so it is limited to
``max_reverse_m_s``; ``predict_footprint_collision`` checks it, and every other
motion, against the map.

``predict_footprint_collision`` is the seed's predictive check: the motion model of
eqs 3.15-3.17 run forward at 20 Hz for 1 s; at each step the robot's disc is tested
against the obstacles of the map (the clearance grid of the configuration space,
interpolated at the predicted centre, an occupied cell filling its whole square).
The earlier the first contact, the lower the allowed speed scale.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .config_space import ConfigurationSpace, PlanningConfigError


@dataclass(frozen=True)
class SonarMount:
    """A sonar in base_link: position (m), yaw (rad), cone and range limits."""

    x: float
    y: float
    yaw: float
    field_of_view: float = 0.5236       # 30 degrees, /sonar/* field_of_view
    min_range: float = 0.02
    max_range: float = 4.0


@dataclass(frozen=True)
class CliffMount:
    """A downward cliff sensor in base_link: its footprint on the floor (m)."""

    x: float
    y: float


def _default_sonars() -> dict:
    r, a = 0.15, math.radians(40.0)
    return {'left': SonarMount(r * math.cos(a), r * math.sin(a), a),
            'center': SonarMount(r, 0.0, 0.0),
            'right': SonarMount(r * math.cos(-a), r * math.sin(-a), -a)}


def _default_cliffs() -> dict:
    return {'left': CliffMount(0.11, 0.1175), 'right': CliffMount(0.11, -0.1175)}


@dataclass(frozen=True)
class SafetyConfig:
    """Geometry, distances and times of the safety layer."""

    robot_radius_m: float = 0.165
    sonars: dict = field(default_factory=_default_sonars)
    cliffs: dict = field(default_factory=_default_cliffs)
    stop_distance_m: float = 0.02       # seed: >= 1 cm before an object, + 1 cm for the
                                        # sonar's noise and 3 mm quantization
    control_period_s: float = 0.05      # one cycle at 20 Hz until the command acts
    approach_time_s: float = 0.40       # the allowed speed is the room left over this time:
                                        # a stop from v through the motors' 0.1 s lag
                                        # travels v * 0.1, but the limit is re-applied every
                                        # cycle, a feedback loop with that lag and a cycle
                                        # of delay, which overshoots the stop distance
                                        # below ~4 lags (tested in closed loop)
    cone_samples: int = 7               # points across a sonar's cone
    drop_threshold_m: float = 0.06      # floor at ~0.03 m; beyond this: a drop
    sensor_timeout_s: float = 0.5       # 10 cycles: the drivers publish at 20 Hz
    max_reverse_m_s: float = 0.10       # backing is blind
    echo_memory_s: float = 2.0          # near echoes limit the speed this long (0: off)
    echo_memory_range_m: float = 0.5    # echoes nearer than this are remembered
    echo_memory_cone_fraction: float = 0.5  # the central part of the arc remembered
    echo_memory_carve_m: float = 0.03   # a farther echo past a point by this drops it
    echo_memory_confirm_m: float = 0.05  # a point counts once a later echo lands this near
    echo_memory_confirm_s: float = 0.5  # ... within this time; else it was an outlier
    echo_memory_max_points: int = 600   # the oldest go first

    def __post_init__(self):
        for name in ('robot_radius_m', 'control_period_s', 'approach_time_s',
                     'drop_threshold_m', 'sensor_timeout_s', 'max_reverse_m_s'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise PlanningConfigError(f'{name} must be finite and > 0, got {v!r}')
        if not (isinstance(self.stop_distance_m, (int, float))
                and math.isfinite(self.stop_distance_m) and self.stop_distance_m >= 0.01):
            raise PlanningConfigError('stop_distance_m must be >= 0.01 (the seed stops at least '
                                      f'1 cm before an object), got {self.stop_distance_m!r}')
        if isinstance(self.cone_samples, bool) or not isinstance(self.cone_samples, int) \
                or self.cone_samples < 2:
            raise PlanningConfigError(f'cone_samples must be an int >= 2, got {self.cone_samples!r}')
        for name, low, low_ok in (('echo_memory_s', 0.0, True),
                                  ('echo_memory_range_m', 0.0, False),
                                  ('echo_memory_carve_m', 0.0, True),
                                  ('echo_memory_confirm_m', 0.0, False),
                                  ('echo_memory_confirm_s', 0.0, False)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < low or (v == low and not low_ok):
                raise PlanningConfigError(f'{name} must be finite and {">=" if low_ok else ">"} '
                                          f'{low}, got {v!r}')
        f = self.echo_memory_cone_fraction
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not 0.0 <= f <= 1.0:
            raise PlanningConfigError(f'echo_memory_cone_fraction must be in [0, 1], got {f!r}')
        n = self.echo_memory_max_points
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise PlanningConfigError(f'echo_memory_max_points must be an int >= 1, got {n!r}')
        for kind, mounts, cls in (('sonars', self.sonars, SonarMount),
                                  ('cliffs', self.cliffs, CliffMount)):
            if not isinstance(mounts, dict) or not mounts:
                raise PlanningConfigError(f'{kind} must be a non-empty dict of {cls.__name__}')
            for name, m in mounts.items():
                if not isinstance(m, cls):
                    raise PlanningConfigError(f'{kind}[{name!r}] must be a {cls.__name__}')
                if not all(math.isfinite(v) for v in vars(m).values()):
                    raise PlanningConfigError(f'{kind}[{name!r}] holds a non-finite value')
        for name, m in self.sonars.items():
            if not (0 < m.field_of_view < math.pi and 0 <= m.min_range < m.max_range):
                raise PlanningConfigError(f'sonars[{name!r}]: need 0 < fov < pi and '
                                          '0 <= min_range < max_range')


@dataclass(frozen=True)
class SafetyDecision:
    """The command to send, and why it differs from the request (empty: unchanged).
    Reasons: 'invalid_command', 'stale:<stream>', 'obstacle:<sonar>', 'obstacle:memory',
    'drop:<cliff>', 'reverse_limit'."""

    v: float
    omega: float
    reasons: tuple = ()

    @property
    def stopped(self) -> bool:
        return self.v == 0.0 and self.omega == 0.0


def _sonar_arc(mount: SonarMount, reading: float, samples: int) -> np.ndarray:
    """Points (n, 2) in base_link where the echo may have come from."""
    half = mount.field_of_view / 2.0
    phi = mount.yaw + np.linspace(-half, half, samples)
    return np.column_stack([mount.x + reading * np.cos(phi), mount.y + reading * np.sin(phi)])


def echo_arc(mount: SonarMount, reading: float, samples: int) -> np.ndarray | None:
    """Where one reading's echo may lie (base_link, (samples, 2)), None for no echo.
    +inf or beyond max_range: no echo; -inf (REP-117: closer than min range), anything
    below min_range and NaN (a broken reading) count as an object at min_range."""
    try:
        r = float(reading)
    except (TypeError, ValueError):
        r = math.nan
    if math.isnan(r) or r < mount.min_range:
        r = mount.min_range
    if r > mount.max_range:
        return None
    return _sonar_arc(mount, r, samples)


def sonar_speed_limit(mount: SonarMount, reading: float, age_s: float,
                      config: SafetyConfig) -> float:
    """Highest forward speed (m/s) that still stops ``stop_distance_m`` short of what this
    sonar reports (inf: nothing ahead). Readings: +inf no echo; -inf (REP-117: closer
    than min range), anything below min_range and NaN (a broken reading) count as an
    object at min_range; beyond max_range as no echo."""
    pts = echo_arc(mount, reading, config.cone_samples)
    if pts is None:
        return math.inf
    time_to_stop = max(age_s, 0.0) + config.control_period_s + config.approach_time_s
    return points_speed_limit(pts, time_to_stop, config)


def points_speed_limit(pts: np.ndarray, time_to_stop: float, config: SafetyConfig) -> float:
    """Highest forward speed (m/s) that stops ``stop_distance_m`` short of every point
    (n, 2) in base_link within ``time_to_stop``: the rim closes in on a point at
    v cos(bearing), so only points ahead of the axle count (inf: none)."""
    if len(pts) == 0:
        return math.inf
    dist = np.maximum(np.hypot(pts[:, 0], pts[:, 1]), 1e-9)
    closing = pts[:, 0] / dist                          # cos(bearing from the centre)
    room = dist - config.robot_radius_m - config.stop_distance_m
    ahead = closing > 1e-9
    if not ahead.any():
        return math.inf
    if (room[ahead] <= 0).any():
        return 0.0
    return float(np.min(room[ahead] / (time_to_stop * closing[ahead])))


def is_drop(reading: float, config: SafetyConfig) -> bool:
    """A cliff reading that means no floor where the wheel is heading: longer than the
    threshold, +inf (no floor within range) or NaN (unusable, assume the worst)."""
    r = float(reading)
    return math.isnan(r) or r > config.drop_threshold_m


def limit_command(v: float, omega: float, sonar_ranges: dict, sonar_ages: dict,
                  cliff_ranges: dict, cliff_ages: dict,
                  config: SafetyConfig = SafetyConfig(),
                  remembered: np.ndarray | None = None) -> SafetyDecision:
    """The safe version of (v, omega) for these readings (m) and their ages (s); a stream
    of the config missing from the dicts, or older than the timeout, stops the robot.
    remembered: echo points (n, 2) in base_link that also limit the forward speed."""
    try:
        v = float(v)
        omega = float(omega)
    except (TypeError, ValueError):
        return SafetyDecision(0.0, 0.0, ('invalid_command',))
    if not (math.isfinite(v) and math.isfinite(omega)):
        return SafetyDecision(0.0, 0.0, ('invalid_command',))
    stale = []
    for kind, mounts, ages, ranges in (('sonar', config.sonars, sonar_ages, sonar_ranges),
                                       ('cliff', config.cliffs, cliff_ages, cliff_ranges)):
        for name in mounts:
            age = ages.get(name)
            if age is None or name not in ranges or not (
                    isinstance(age, (int, float)) and abs(age) <= config.sensor_timeout_s):
                stale.append(f'stale:{kind}/{name}')
    if stale:
        return SafetyDecision(0.0, 0.0, tuple(stale))
    reasons = []
    # blind reverse: capped first, so the drop rule below sees the final speed
    if v < -config.max_reverse_m_s:
        v = -config.max_reverse_m_s
        reasons.append('reverse_limit')
    # obstacles: cap the forward speed
    if v > 0.0:
        for name, mount in config.sonars.items():
            limit = sonar_speed_limit(mount, ranges_get(sonar_ranges, name), sonar_ages[name],
                                      config)
            if limit < v:
                v = max(0.0, limit)
                reasons.append(f'obstacle:{name}')
        if remembered is not None and len(remembered):
            limit = points_speed_limit(
                remembered, config.control_period_s + config.approach_time_s, config)
            if limit < v:
                v = max(0.0, limit)
                reasons.append('obstacle:memory')
    # drops: no sensor point may move forward
    drops = [(name, m) for name, m in config.cliffs.items()
             if is_drop(ranges_get(cliff_ranges, name), config)]
    if drops:
        v = min(v, 0.0)
        for name, m in drops:
            if v - omega * m.y > 0.0:
                if abs(m.y) < 1e-9:
                    pass                    # a sensor on the axis: v <= 0 already suffices
                else:
                    omega = v / m.y         # the turn that just keeps the point still
            reasons.append(f'drop:{name}')
        # several drops: a turn allowed for one may be refused by another; stop turning
        if any(v - omega * m.y > 1e-12 for _, m in drops):
            omega = 0.0
    return SafetyDecision(v, omega, tuple(reasons))


def ranges_get(ranges: dict, name: str) -> float:
    value = ranges.get(name, math.nan)
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


class EchoMemory:
    """Near sonar echoes as points in odom, for the safety layer's memory (module
    docstring): each at the pose of its reading's stamp. A point counts once a later
    echo lands within ``echo_memory_confirm_m`` of it (the simulator's sonars, like
    real ones, give rare random readings, and one of them must not hold the robot for
    seconds); it is dropped unconfirmed after ``echo_memory_confirm_s``, and in any case
    when older than ``echo_memory_s``, when a later echo comes from beyond it, or when
    the store is full (oldest first)."""

    def __init__(self, config: SafetyConfig):
        self.config = config
        self._points = np.empty((0, 2))
        self._stamps = np.empty(0)
        self._confirmed = np.empty(0, dtype=bool)
        self._poses: list = []              # (stamp, x, y, theta), oldest first
        self._pending: list = []            # readings newer than the latest pose

    def __len__(self) -> int:
        return len(self._stamps)

    def update_pose(self, x: float, y: float, theta: float, stamp_s: float) -> None:
        pose = (float(stamp_s), float(x), float(y), float(theta))
        if not all(math.isfinite(v) for v in pose):
            return
        if self._poses and pose[0] < self._poses[-1][0]:
            self._poses.clear()             # the clock went back (a restarted sim)
        if self._poses and pose[0] == self._poses[-1][0]:
            self._poses[-1] = pose          # the same estimate again, each control cycle
        else:
            self._poses.append(pose)
        keep = pose[0] - 1.0                # readings are looked up within ~0.1 s
        while len(self._poses) > 2 and self._poses[1][0] <= keep:
            self._poses.pop(0)
        self._place(lambda stamp: stamp <= pose[0])

    def _place(self, due) -> None:
        """Add the pending readings ``due(stamp)`` accepts, in stamp order."""
        now, later = [], []
        for item in self._pending:
            (now if due(item[2]) else later).append(item)
        self._pending = later
        for mount, r, stamp in sorted(now, key=lambda item: item[2]):
            self._add_at(mount, r, stamp)

    def pose_at(self, stamp_s: float):
        """(x, y, theta) at the stamp, interpolated between the poses either side; the
        nearest end outside them; None without poses or farther than 0.5 s from them."""
        if not self._poses:
            return None
        t = float(stamp_s)
        first, last = self._poses[0], self._poses[-1]
        if t <= first[0] or t >= last[0]:
            near = first if t <= first[0] else last
            return near[1:] if abs(t - near[0]) <= 0.5 else None
        for a, b in zip(self._poses, self._poses[1:]):
            if a[0] <= t <= b[0]:
                k = (t - a[0]) / (b[0] - a[0]) if b[0] > a[0] else 1.0
                dth = math.atan2(math.sin(b[3] - a[3]), math.cos(b[3] - a[3]))
                return (a[1] + k * (b[1] - a[1]), a[2] + k * (b[2] - a[2]), a[3] + k * dth)
        return last[1:]

    def add(self, mount: SonarMount, range_m: float, stamp_s: float) -> None:
        """One reading: carve the points it sees past, then keep its own if near. A
        reading newer than the latest pose waits for the pose of its stamp (a robot
        turning at 2 rad/s moves a point 0.25 m out by 2.5 cm in one 50 ms cycle)."""
        t = float(stamp_s)
        if not math.isfinite(t):
            return
        if self._poses and t > self._poses[-1][0]:
            self._pending = self._pending[-20:] + [(mount, float(range_m), t)]
            return
        self._add_at(mount, float(range_m), t)

    def _add_at(self, mount: SonarMount, range_m: float, stamp_s: float) -> None:
        c = self.config
        r = float(range_m)
        pose = self.pose_at(stamp_s)
        if pose is None or math.isnan(r) or r == math.inf or r > mount.max_range:
            return                          # no echo: it proves nothing free
        r = max(r, mount.min_range)
        t = float(stamp_s)
        self._expire(t)
        x, y, th = pose
        sx = x + mount.x * math.cos(th) - mount.y * math.sin(th)
        sy = y + mount.x * math.sin(th) + mount.y * math.cos(th)
        axis = th + mount.yaw
        if len(self._stamps):
            d = self._points - (sx, sy)
            rng = np.hypot(d[:, 0], d[:, 1])
            off = np.abs(np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - axis))))
            seen_past = (off <= mount.field_of_view / 2.0 * c.echo_memory_cone_fraction + 1e-9) \
                & (rng < r - c.echo_memory_carve_m)
            self._keep(~seen_past)
        if r > c.echo_memory_range_m:
            return
        half = mount.field_of_view / 2.0 * c.echo_memory_cone_fraction
        n = max(2, round(c.cone_samples * c.echo_memory_cone_fraction)) if half > 0 else 1
        phi = axis + np.linspace(-half, half, n)
        pts = np.column_stack([sx + r * np.cos(phi), sy + r * np.sin(phi)])
        # a point this echo lands near, from an earlier reading, is no outlier; nor is the
        # new one (the sonar's random readings do not repeat in one place)
        earlier = self._stamps < t
        d = np.hypot(self._points[earlier, None, 0] - pts[None, :, 0],
                     self._points[earlier, None, 1] - pts[None, :, 1])
        near = d <= c.echo_memory_confirm_m
        self._confirmed[earlier] |= near.any(axis=1)
        new_ok = near.any(axis=0)
        m = c.echo_memory_max_points
        self._points = np.vstack([self._points, pts])[-m:]
        self._stamps = np.concatenate([self._stamps, np.full(n, t)])[-m:]
        self._confirmed = np.concatenate([self._confirmed, new_ok])[-m:]

    def _expire(self, now_s: float) -> None:
        """Drop points older than echo_memory_s, and outliers: points no later echo
        confirmed within echo_memory_confirm_s."""
        c = self.config
        age = now_s - self._stamps
        self._keep((age <= c.echo_memory_s) & (age >= -0.5)
                   & (self._confirmed | (age <= c.echo_memory_confirm_s)))

    def _keep(self, keep: np.ndarray) -> None:
        if not keep.all():
            self._points, self._stamps = self._points[keep], self._stamps[keep]
            self._confirmed = self._confirmed[keep]

    def points_in_base(self, now_s: float) -> np.ndarray:
        """The points younger than ``echo_memory_s`` in base_link at the latest pose
        ((0, 2) without a pose)."""
        self._place(lambda stamp: stamp < now_s - 0.1)  # no pose came: the latest will do
        self._expire(float(now_s))
        if not self._poses or not self._confirmed.any():
            return np.empty((0, 2))
        _, x, y, th = self._poses[-1]
        return _in_frame(self._points[self._confirmed] - (x, y), th)


def _in_frame(d: np.ndarray, theta: float) -> np.ndarray:
    """Vectors (n, 2) expressed in a frame turned by theta."""
    c, s = math.cos(theta), math.sin(theta)
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


class SafetyLayer:
    """Keeps the latest reading and stamp of every stream (and the echo memory);
    ``filter`` applies ``limit_command`` at time ``now_s`` (the same clock as the stamps,
    sim time in simulation)."""

    def __init__(self, config: SafetyConfig = SafetyConfig()):
        if not isinstance(config, SafetyConfig):
            raise PlanningConfigError(f'config must be a SafetyConfig, got {type(config).__name__}')
        self.config = config
        self._sonar: dict = {}
        self._cliff: dict = {}
        self.memory = EchoMemory(config)

    def update_pose(self, x: float, y: float, theta: float, stamp_s: float) -> None:
        """The robot's pose in odom at the stamp, for placing and reading the memory."""
        self.memory.update_pose(x, y, theta, stamp_s)

    def memory_speed_limits(self, now_s: float, turns_rad) -> list[float]:
        """The forward speed (m/s) the echo memory alone would allow with the robot
        turned on the spot by each of turns_rad (inf: nothing remembered ahead)."""
        if self.config.echo_memory_s <= 0.0:
            return [math.inf for _ in turns_rad]
        pts = self.memory.points_in_base(float(now_s))
        react = self.config.control_period_s + self.config.approach_time_s
        return [points_speed_limit(_in_frame(pts, turn), react, self.config)
                for turn in turns_rad]

    def update_sonar(self, name: str, range_m: float, stamp_s: float) -> None:
        if name not in self.config.sonars:
            raise PlanningConfigError(f'unknown sonar {name!r}; known: {sorted(self.config.sonars)}')
        self._sonar[name] = (range_m, float(stamp_s))
        if self.config.echo_memory_s > 0.0:
            try:
                self.memory.add(self.config.sonars[name], float(range_m), float(stamp_s))
            except (TypeError, ValueError):
                pass                        # a broken reading: limit_command stops on it

    def update_cliff(self, name: str, range_m: float, stamp_s: float) -> None:
        if name not in self.config.cliffs:
            raise PlanningConfigError(f'unknown cliff sensor {name!r}; known: '
                                      f'{sorted(self.config.cliffs)}')
        self._cliff[name] = (range_m, float(stamp_s))

    def nearest_echo_m(self, now_s: float) -> float:
        """How near the rim the nearest echo may lie: of the fresh sonar readings, the
        nearest point of each one's arc (``echo_arc``, as the speed limit reads them:
        the echo may have come from anywhere across the cone), and the echo memory's
        points, their distance from the centre less robot_radius_m. inf when nothing
        is heard."""
        now = float(now_s)
        c = self.config
        nearest = math.inf
        for name, (r, stamp) in self._sonar.items():
            arc = echo_arc(c.sonars[name], r, c.cone_samples) \
                if now - stamp <= c.sensor_timeout_s else None
            if arc is not None:
                nearest = min(nearest, float(np.hypot(arc[:, 0], arc[:, 1]).min()))
        if c.echo_memory_s > 0.0:
            pts = self.memory.points_in_base(now)
            if len(pts):
                nearest = min(nearest, float(np.hypot(pts[:, 0], pts[:, 1]).min()))
        return nearest - c.robot_radius_m

    def filter(self, v: float, omega: float, now_s: float) -> SafetyDecision:
        now = float(now_s)
        if not math.isfinite(now):
            return SafetyDecision(0.0, 0.0, ('invalid_clock',))
        sonar_r = {k: r for k, (r, _) in self._sonar.items()}
        sonar_a = {k: now - t for k, (_, t) in self._sonar.items()}
        cliff_r = {k: r for k, (r, _) in self._cliff.items()}
        cliff_a = {k: now - t for k, (_, t) in self._cliff.items()}
        remembered = self.memory.points_in_base(now) if self.config.echo_memory_s > 0 else None
        return limit_command(v, omega, sonar_r, sonar_a, cliff_r, cliff_a, self.config,
                             remembered)


def clearance_at(cspace: ConfigurationSpace, x: float, y: float, unsure: bool = False) -> float:
    """Distance (m) from the point to the nearest occupied cell's face: the clearance
    field (cell centre to occupied centre) interpolated bilinearly at the point, less
    half a cell, since an occupied cell is taken to fill itself. inf off the map
    (nothing known there) and on a map without obstacles. ``unsure``: to the nearest
    cell above the free threshold instead (``unsure_clearance_m``; inf without it)."""
    c = cspace.unsure_clearance_m if unsure else cspace.clearance_m
    if c is None:
        return math.inf
    geo = cspace.geometry
    h, w = cspace.shape
    fx = (x - geo.origin_x) / geo.resolution - 0.5
    fy = (y - geo.origin_y) / geo.resolution - 0.5
    if not (-0.5 <= fx < w - 0.5 and -0.5 <= fy < h - 0.5):
        return math.inf
    x0 = min(max(math.floor(fx), 0), max(w - 2, 0))
    y0 = min(max(math.floor(fy), 0), max(h - 2, 0))
    x1, y1 = min(x0 + 1, w - 1), min(y0 + 1, h - 1)
    tx = min(max(fx - x0, 0.0), 1.0)
    ty = min(max(fy - y0, 0.0), 1.0)
    corners = (c[y0, x0], c[y0, x1], c[y1, x0], c[y1, x1])
    if not all(math.isfinite(v) for v in corners):
        return math.inf
    value = ((1 - ty) * ((1 - tx) * corners[0] + tx * corners[1])
             + ty * ((1 - tx) * corners[2] + tx * corners[3]))
    return float(value) - geo.resolution / 2.0


APPROACH_TOLERANCE_M = 0.005


def time_to_collision(pose, v: float, omega: float, cspace: ConfigurationSpace,
                      horizon_s: float = 1.0, rate_hz: float = 20.0,
                      margin_m: float = 0.02, unsure: bool = False) -> float:
    """First time (s) within the horizon at which the robot's disc, moved by eqs
    3.15-3.17 at constant (v, omega), comes within ``margin_m`` of an obstacle of the map
    while getting closer to it than it is now; inf if none. Being closer than the
    margin already is not a collision as long as the motion leads away or runs along
    the obstacle (closer by less than ``APPROACH_TOLERANCE_M``: the interpolated
    clearance wobbles by millimetres along a wall of cells). ``unsure``: any cell above
    the free threshold counts as an obstacle (``clearance_at``)."""
    if not isinstance(cspace, ConfigurationSpace):
        raise PlanningConfigError(f'cspace must be a ConfigurationSpace, got {type(cspace).__name__}')
    for name, value in (('horizon_s', horizon_s), ('rate_hz', rate_hz)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise PlanningConfigError(f'{name} must be finite and > 0, got {value!r}')
    x, y, theta = (float(p) for p in pose)
    if not all(math.isfinite(p) for p in (x, y, theta, v, omega)):
        return 0.0
    dt = 1.0 / rate_hz
    steps = max(1, round(horizon_s * rate_hz))
    limit = cspace.config.robot_radius_m + margin_m
    now = clearance_at(cspace, x, y, unsure)
    for k in range(1, steps + 1):
        theta += omega * dt                 # eq 3.17, then 3.15-3.16 with the new heading
        x += v * dt * math.cos(theta)
        y += v * dt * math.sin(theta)
        c = clearance_at(cspace, x, y, unsure)
        if c < min(limit, now - APPROACH_TOLERANCE_M):
            return k * dt
    return math.inf


def predict_footprint_collision(pose, v: float, omega: float, cspace: ConfigurationSpace,
                                horizon_s: float = 1.0, rate_hz: float = 20.0,
                                margin_m: float = 0.02, min_time_s: float = 0.25) -> float:
    """Allowed speed scale in [0, 1] for (v, omega) from ``pose``: 1 when the predicted
    disc stays clear for the whole horizon, 0 when contact comes within
    ``min_time_s`` (reaction plus braking: too late to do anything but stop), linear in
    between. Scaling v and omega together keeps the predicted arc, so the scale rises
    again as the robot slows and falls to 0 at the obstacle: it creeps, then stops."""
    if not (isinstance(min_time_s, (int, float)) and 0 <= min_time_s < horizon_s):
        raise PlanningConfigError(f'min_time_s must be in [0, horizon_s), got {min_time_s!r}')
    t = time_to_collision(pose, v, omega, cspace, horizon_s, rate_hz, margin_m)
    if math.isinf(t):
        return 1.0
    if t <= min_time_s:
        return 0.0
    return float(min(1.0, (t - min_time_s) / (horizon_s - min_time_s)))
