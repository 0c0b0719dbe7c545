"""Crossing a passage not much wider than the robot: the controller's part.

The planner takes a path (strict, or a probe through a gap the map has narrowed)
through a throat on the throat's axis, 0.35 m either side of its middle where that fits
(``path_smoothing.straight_through_throats``). The
controller then does two things there:

1. **It lines up before it enters.** The vertex where the straight approach begins
   (``line_up``) becomes a precise waypoint of the position controller: the
   robot stops on it and turns on the spot to face along the axis before it drives on.
   A disc entering a gap at an angle phi keeps only b cos(phi) - a sin(phi) from the
   jambs' corners (b the gap's half width, a the wall's half thickness), and the PID,
   which moves on to the next waypoint 10 cm before it reaches one, cut onto the axis
   at 13-55 degrees in bench-motion's crossings (the 14 motion_passages runs of the
   last stop, ground truth over the last 0.2-0.37 m before the middle).

2. **It measures the jambs on the way in.** From there to 0.12 m before the middle
   it drives at most approach_speed_m_s, and each side sonar (+-40 degrees, a 30
   degree cone) ranges the jamb on its side: its near corner over part of the
   approach, the jamb's front face or its face along the passage over the rest
   (a sonar's echo is its nearest). ``corner_fix`` fits where the jambs are to those
   ranges, which says where the robot is across the passage whatever the estimate
   thinks. The estimate's drift against the map is what put the rim on the jambs in
   the bench's contacts: 5-6 cm after two minutes, in a passage that leaves 5 cm a
   side, on a map that still had the passage where it was (it had been mapped early,
   with little drift). ``JambFix`` takes the jambs' sideways shift, the estimate's
   lateral error relative to the passage, out of the pose the controller steers and
   checks the map with while near the throat.

   Replayed on the 24 recorded bench-motion runs of motion_passages with the true
   passage (``benchmarks/jamb_fix.py``): 33 of their 50 crossings had a fit by
   0.12-0.2 m before the middle, and where one applied it was within 2 cm of the
   estimate's true lateral error for 92 % of the readings (1 cm: 73 %; mean 0.73 cm,
   against 1.65 cm uncorrected). Given the gap's true half width (0.215 m; the map's
   5 cm cells make it 0.20) the fit is within 2 cm for 98 %, 0.49 cm on average: the
   half width is fitted too, held near the map's. Open loop: 14 of those runs came
   in at an angle, before the line-up existed; replayed, the first bench run of this
   code had a fit within 2 cm for 99 % of the readings (mean 0.43 cm against
   2.01 cm), and live three of its four crossings were fitted.

   But the fix is given the map's throat, not the true one, and two things made it
   worse than none there (``jamb_fix.py --mapped``, 2026-12-14, on the 16 motion_passages
   runs of the two stops before: within 2 cm of the right fix for 69 % of the readings,
   28 % more than 3 cm off, where steering the raw estimate left 4.4 % that far): a
   robot stopped to look (a probe) filled the window with ranges from one place, where
   the half width alone decides the shift, and the map's gap was often narrower than
   the robot (half width 0.15 m for a real 0.215), beyond what its prior lets the fit
   reach. So a sonar's range from within SAME_PLACE_M of its last one is skipped, a fit
   needs ranges MIN_SPAN_M apart along the axis, and a throat the map makes narrower
   than the robot gets no fix: 90 % within 2 cm, 0.9 % more than 3 cm off (3.8 %
   without the fix on those readings), on fewer readings (1316 against 4350).

   The same weakness came back on a moving robot: the first ranges of an approach,
   0.37-0.27 m out, see mostly the wall's front face, and with four or five of them
   the shift again rests on the map's half width. In a bench-motion probe (2026-12-25)
   the map had the 0.43 m passage at 0.35 m; two such fits 6-7 cm off agreed, were
   taken, and the fits after started from them and kept the shift (-5.4 cm on entering),
   which took the rim to 4 mm from the jamb. So a fit is taken only where its shift is
   determined: its standard error (the Gauss-Newton's normal matrix with the half
   width's prior, RANGE_STD_M a range) at most max_shift_std_m. The wrong fits had
   2.1 cm, the right ones nearer 0.25 cm; replayed on that bag's ranges with the
   throat the controller had, the first fix taken is then -0.2 cm (the right one
   +0.1 cm).

Pure numpy: no rclpy. The sonar mounts are ``safety.SonarMount``.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from .config_space import PlanningConfigError
from .path_smoothing import THROAT_SLACK_M, Throat, axis_frame, find_throats


@dataclass(frozen=True)
class CrossingConfig:
    """Where the controller lines up on a throat's axis and how it takes the jambs'
    ranges (module docstring)."""

    enabled: bool = True
    approach_min_m: float = 0.15        # the line-up point: at least this far before the middle
    approach_max_m: float = 0.45        # ... and at most this far (line_up)
    axis_tolerance_m: float = 0.02      # ... on the axis, as the path up to the middle
    approach_speed_m_s: float = 0.12    # from there into the throat at most this fast: the
                                        # side sonars (each ~3 ranges/s) get the corners
                                        # several times over the 0.1-0.2 m they see them
    max_heading_rad: float = 0.25       # ranges taken only facing along the axis this closely
    min_depth_m: float = 0.12           # ... and this far before the middle at least
    window_readings: int = 24           # the fit is over the last this many ranges ...
    min_readings: int = 5               # ... of which this many must count
    max_rms_m: float = 0.01             # ... fitting this well (the HC-SR04: ~3 mm)
    max_shift_std_m: float = 0.01       # ... with the shift this well determined
    max_fix_m: float = 0.08             # a larger lateral fix is no drift: ignored
    before_m: float = 0.6               # the fix applies from this far before the middle
    after_m: float = 0.35               # ... to this far beyond it
    max_lateral_m: float = 0.15         # ... within this of the axis

    def __post_init__(self):
        if not isinstance(self.enabled, bool):
            raise PlanningConfigError(f'crossing.enabled must be true or false, got '
                                      f'{self.enabled!r}')
        for name in ('approach_min_m', 'approach_max_m', 'axis_tolerance_m', 'approach_speed_m_s',
                     'max_heading_rad', 'min_depth_m', 'max_rms_m', 'max_shift_std_m',
                     'max_fix_m',
                     'before_m', 'after_m', 'max_lateral_m'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise PlanningConfigError(f'crossing.{name} must be finite and > 0, got {v!r}')
        for name in ('window_readings', 'min_readings'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise PlanningConfigError(f'crossing.{name} must be an int >= 1, got {v!r}')
        if self.approach_min_m >= self.approach_max_m:
            raise PlanningConfigError('crossing.approach_min_m must be below approach_max_m')
        if self.min_readings > self.window_readings:
            raise PlanningConfigError('crossing.min_readings must not exceed window_readings')


AXIS_STEP_M = 0.1           # waypoints along a throat's axis from the line-up point


BESIDE_M = 0.1             # a robot past the line-up point this near the axis lines up
BACK_MAX_M = 0.2           # where it is; up to this beside it, back at the line-up point;
#                            farther, it is not at the mouth: it comes to the approach
#                            along the path, and lines up at the run's start


def first_throat(points, cspace) -> Throat | None:
    """The first throat the path ``points`` threads on the configuration space
    ``cspace`` (config_space.ConfigurationSpace): a passage within THROAT_SLACK_M of
    the robot's radius + margin, the one the controller lines up for and the jamb fix
    ranges; None if there is none."""
    reach = cspace.config.inflation_radius_m + THROAT_SLACK_M
    _, throats = find_throats(points, cspace.clearance_m <= 0.0, cspace.geometry, reach,
                              cspace.clearance_m)
    return throats[0] if throats else None


def line_up(points, throat: Throat, pose, config: CrossingConfig, line_up_rad: float,
            measure: bool = False):
    """(points, index): the path with the waypoint to stop and line up on before the
    throat it threads, and that waypoint's index (the position controller's precise
    waypoint); None where there is nothing to line up on.

    The path must run on the throat's axis (within axis_tolerance_m) from at least
    approach_min_m before its middle to the middle: the planner's straight approach
    (path_smoothing.straight_through_throats). The line-up point is where that run
    starts, approach_min_m..approach_max_m before the middle (0.45 m out on a longer
    run). A robot already past it but still approach_min_m out lines up 3 cm ahead of
    where it is instead if it is within BESIDE_M of the axis (a replan near the
    throat: the path is cut to go there first), and goes back to the run's start if
    it is up to BACK_MAX_M beside it: left there, the position controller cut from
    the robot to the axis at its look-ahead and entered obliquely (a bench-motion
    contact, 0.11 m beside the axis 0.28 m out). A robot farther beside the axis is
    not at the mouth, however far out it is along the axis: it comes to the approach
    along the path, as a robot before the line-up point does, and lines up at the
    run's start. (Driven straight back to the line-up point from there, one
    bench-motion robot 0.77 m beside the axis drove at a wall; given no line-up, one
    that came down beside the wall, 1.8 m beside the axis but as far out along it as
    the run's start, cut onto the axis at 0.3 rad 8 cm beside it, too oblique for
    the jamb fix's ranges, and crossed with 9 mm of rim to spare.) The path's
    points before the run are kept in their order, not by how far out they lie:
    a path along the wall lies as far out as the line-up point. From the line-up
    point to the middle the path has a waypoint every AXIS_STEP_M on the axis. None
    also when the robot is closer than approach_min_m, or on the axis and facing
    along it already.

    ``measure``: the jambs are not yet measured (``JambFix.needs_measuring``), so a
    robot past the line-up point goes back along the axis to approach_max_m before the
    middle whatever its place (and wherever the path's run starts), and the side
    sonars range the jambs on the way in. A robot held in a passage's
    mouth by a probe stands 0.2 m before the middle; when the map opened the way it
    entered from there with no range taken, and in a bench-motion run (motion_passages
    seed 1, dbc0b30) the estimate, 9 cm off by then, took the rim onto the north jamb."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) < 2 or pose is None:
        return None
    c, u = np.asarray(throat.centre), np.asarray(throat.axis)
    along = (pts - c) @ u
    across = (pts - c) @ np.array([-u[1], u[0]])
    tol = config.axis_tolerance_m
    ahead = np.flatnonzero(along >= 0.0)
    if not len(ahead) or ahead[0] == 0 or abs(across[ahead[0] - 1]) > tol:
        return None
    a = int(ahead[0]) - 1
    while a > 0 and abs(across[a - 1]) <= tol and along[a - 1] < along[a]:
        a -= 1                              # back along the axis run
    if -along[a] < config.approach_min_m:
        return None                         # no straight approach to line up on
    r_along, r_across, psi = axis_frame(throat, *pose)
    if r_along > -config.approach_min_m:
        return None
    target = max(float(along[a]), -config.approach_max_m)
    if r_along < target - 0.02 or abs(r_across) > BACK_MAX_M:
        # before it, or not at the mouth: along the path to the run's start, or to a
        # point of the run
        keep = list(pts[:a]) + ([pts[a]] if along[a] < target - 1e-9 else [])
    elif measure:                           # past it, nothing measured: back out
        target = -config.approach_max_m
        keep = [pts[0]]
    else:                                   # past it
        if abs(r_across) <= tol and abs(psi) <= line_up_rad:
            return None                     # lined up already
        if abs(r_across) <= BESIDE_M:       # near the axis: 3 cm ahead of the robot
            target = r_along + 0.03
            if target > -config.approach_min_m:
                return None
        # else beside the mouth (left there by a look): back to the run's start, to stop
        # and turn there, not cut the corner
        keep = [pts[0]]
    if not keep:
        return None                         # the run starts at the robot: no room
    # on the axis from there to the middle every AXIS_STEP_M: the position controller
    # steers for a waypoint this near, so a fix of the pose on the way in is taken out
    # before the jambs (with the next waypoint the far end of the axis, 0.7 m on, it
    # closed a 5 cm offset by less than a centimetre before the wall)
    steps = np.arange(target, 0.0, AXIS_STEP_M)
    axis_points = [c + t * u for t in steps] + [c]
    rest = [pts[k] for k in range(a, len(pts)) if along[k] > 1e-9]
    return np.array(keep + axis_points + rest), len(keep)


FACE_REACH_M = 0.5         # how far a jamb's front face is taken to run out sideways


def _nearest_in_cone(px, py, axis, half, a, b) -> float:
    """Distance from (px, py) to the nearest point of segment a-b whose bearing lies
    within half of axis (inf: none of it does). Bearings along a segment not through
    the point change monotonically, so the part inside the cone is one piece: its ends
    are where the cone's edge rays cross the segment."""
    ax, ay = a[0] - px, a[1] - py
    dx, dy = b[0] - a[0], b[1] - a[1]
    lo_t, hi_t = 0.0, 1.0
    for edge, keep_left in ((axis - half, True), (axis + half, False)):
        ex, ey = math.cos(edge), math.sin(edge)
        # side of the edge ray at parameter t: cross(e, a + t d) (> 0: to its left)
        c0 = ex * ay - ey * ax
        c1 = ex * dy - ey * dx
        if abs(c1) < 1e-12:
            if (c0 > 0) != keep_left and abs(c0) > 1e-12:
                return math.inf
            continue
        t = -c0 / c1
        if (c1 > 0) == keep_left:
            lo_t = max(lo_t, t)
        else:
            hi_t = min(hi_t, t)
    if lo_t > hi_t:
        return math.inf
    # in front of the sensor only: the cone is less than a half plane
    n2 = dx * dx + dy * dy
    t = min(max(-(ax * dx + ay * dy) / n2 if n2 > 0 else 0.0, lo_t), hi_t)
    qx, qy = ax + t * dx, ay + t * dy
    if qx * math.cos(axis) + qy * math.sin(axis) <= 0.0:
        return math.inf
    return math.hypot(qx, qy)


MAX_INCIDENCE_RAD = math.radians(60.0)   # a face met further off its normal reflects
                                         # the pulse away: no echo (specular)


def _facing(axis: float, half: float, into: float):
    """(axis, half) of the part of a cone whose rays meet a face, whose normal points
    along ``into`` (the way rays travel into it), within MAX_INCIDENCE_RAD; None if
    no ray of the cone does."""
    lo = max(-half, math.remainder(into - axis, math.tau) - MAX_INCIDENCE_RAD)
    hi = min(half, math.remainder(into - axis, math.tau) + MAX_INCIDENCE_RAD)
    if lo > hi:
        return None
    return axis + 0.5 * (lo + hi), 0.5 * (hi - lo)


def _jamb_range(row, face: float, shift: float, half_width: float, thickness: float) -> float:
    """The range a sonar (one row of corner_fix) would read off its side's jamb, the
    wall's near face at ``face``, the passage's middle ``shift`` to the left and its
    half width ``half_width``: the nearest point of the jamb's front face or of its
    face along the passage that a ray of the cone meets within MAX_INCIDENCE_RAD of
    the face's normal (the row holds those two parts of its cone)."""
    sx, sy, side = row[0], row[1], row[4]
    cy = side * half_width + shift
    corner = (face, cy)
    best = math.inf
    for end, cone in (((face, cy + side * FACE_REACH_M), row[7]),
                      ((face + thickness, cy), row[8])):
        if cone is not None:
            best = min(best, _nearest_in_cone(sx, sy, cone[0], cone[1], corner, end))
    return best


def corner_fix(readings, throat: Throat, mounts: dict, max_shift_m: float = 0.15,
               start=None):
    """(face, across, used, rms, across_std): where the throat's jambs are in the
    estimate's frame, from side-sonar ranges to them, and the standard error of the
    shift; or None.

    ``readings``: (sonar name, range m, (x, y, theta) of the estimate at the reading),
    the names 'left' and 'right' of ``mounts`` (safety.SonarMount, base_link). In the
    throat's frame (``axis_frame``: along the axis from the middle, across to its
    left) each jamb is its near corner at (face, +-half_width_m + across) with two
    faces from it: the wall's front face running out sideways and the passage's own
    face running back ``thickness_m``; the left sonar sees the left jamb, the right
    sonar the right one, and its range is the distance to the nearest point of the
    jamb inside its cone, the corner itself over part of the approach (a sonar's echo
    is its nearest). The two unknowns, ``face`` (the wall's near face, before the
    middle) and ``across`` (the jambs' common sideways shift), are fitted to the
    ranges by Gauss-Newton with a numerical Jacobian, over the readings whose jamb
    lies in their cone, those more than 2 cm off dropped after the first fit.
    The gap's half width is fitted too, held near the map's (``_fit``). ``across`` is
    the estimate's lateral error against the jambs: the passage's true middle lies
    that far to the left of where the map and the estimate put it. A
    single range fixes only a combination of the two; the left sonar looks 40 degrees
    one way and the right the other, so two of each fix both. None: fewer than two of
    either side count, the fit does not settle, or it moves more than max_shift_m.
    ``start``: a shift to start from (the last fit's: one start instead of three)."""
    rows = []
    for name, r, pose in readings:
        m = mounts.get(name)
        r = float(r)
        if m is None or name not in ('left', 'right') or not (math.isfinite(r) and r > 0):
            continue
        a, c, psi = axis_frame(throat, *pose)
        cs, sn = math.cos(psi), math.sin(psi)
        side = 1.0 if name == 'left' else -1.0
        axis, half = psi + m.yaw, m.field_of_view / 2.0
        rows.append((a + cs * m.x - sn * m.y, c + sn * m.x + cs * m.y, axis, half, side, r,
                     name, _facing(axis, half, 0.0), _facing(axis, half, side * math.pi / 2)))
    if len(rows) < 4:
        return None
    best = None
    # the cones in play depend on the shift: from the last fit's, else from three
    for across0 in ((start,) if start is not None else (0.0, -0.04, 0.04)):
        fit = _fit(rows, across0, max_shift_m, float(throat.half_width_m),
                   float(throat.thickness_m))
        if fit is not None and (best is None or (fit[2], -fit[3]) > (best[2], -best[3])):
            best = fit
    return best


HALF_WIDTH_STD_M = 0.02     # the map's half width of a gap, good to its cells
RANGE_STD_M = 0.005         # a range's residual against the jamb model (HC-SR04 ~3 mm)


def _fit(rows, across0: float, max_shift_m: float, half_width: float, thickness: float):
    """corner_fix's Gauss-Newton from a shift of across0. Three unknowns: the face, the
    shift and the half width, the last tied to the map's by a prior of
    HALF_WIDTH_STD_M (the 5 cm cells had a 0.43 m passage 0.40 m wide, and each side's
    jamb face, seen from its side, fixes that side alone)."""
    x = np.array([-0.5 * thickness, across0, half_width])
    keep = [True] * len(rows)
    h = 1e-5
    prior_w = RANGE_STD_M / HALF_WIDTH_STD_M    # a range residual is good to ~5 mm

    def active(x):
        """Residuals, Jacobian rows and sides of the kept readings that see their jamb."""
        res, jac, sides = [], [], []
        for k, row in enumerate(rows):
            if not keep[k]:
                continue
            d = _jamb_range(row, x[0], x[1], x[2], thickness)
            if not math.isfinite(d):
                continue
            d_face = _jamb_range(row, x[0] + h, x[1], x[2], thickness)
            d_shift = _jamb_range(row, x[0], x[1] + h, x[2], thickness)
            if not (math.isfinite(d_face) and math.isfinite(d_shift)):
                continue
            res.append(d - row[5])
            # the half width moves this side's jamb as the shift does, times its side
            g = (d_shift - d) / h
            jac.append(((d_face - d) / h, g, row[4] * g))
            sides.append(row[6])
        return np.array(res), np.array(jac).reshape(-1, 3), sides

    for rnd in range(2):
        for _ in range(6):
            res, jac, sides = active(x)
            if min(sides.count('left'), sides.count('right')) < 2:
                return None
            a = np.vstack([jac, [0.0, 0.0, prior_w]])
            b = np.concatenate([-res, [-prior_w * (x[2] - half_width)]])
            step = np.linalg.lstsq(a, b, rcond=None)[0]
            x = x + step
            if not np.isfinite(x).all() or abs(x[1]) > max_shift_m or \
                    abs(x[0] + 0.5 * thickness) > max_shift_m or \
                    abs(x[2] - half_width) > 3.0 * HALF_WIDTH_STD_M:
                return None
            if abs(step).max() < 1e-5:
                break
        if rnd == 0:                            # drop the readings that are not the jamb
            for k, row in enumerate(rows):
                d = _jamb_range(row, x[0], x[1], x[2], thickness)
                keep[k] = math.isfinite(d) and abs(d - row[5]) <= 0.02
    res, jac, sides = active(x)
    if min(sides.count('left'), sides.count('right')) < 2:
        return None
    rms = float(np.sqrt(np.mean(res ** 2)))
    a = np.vstack([jac, [0.0, 0.0, prior_w]])
    info = a.T @ a
    try:
        cov = np.linalg.inv(info) * RANGE_STD_M ** 2
    except np.linalg.LinAlgError:
        return None
    return float(x[0]), float(x[1]), len(res), rms, float(math.sqrt(max(cov[1, 1], 0.0)))


STABLE_FIT_M = 0.01         # a fit is taken when the one before agrees this closely
SAME_PLACE_M = 0.02         # a sonar's range this near its last one's place is skipped
MIN_SPAN_M = 0.06           # a fit needs ranges from places this far apart along the axis


class JambFix:
    """The estimate's lateral error relative to a throat, from the side sonars' ranges
    to its jambs' corners (module docstring, ``corner_fix``): feed it the throat, the
    ranges and the pose; ``fix(pose)`` is the error to take out (m, to the left of the
    axis), 0 when there is no measurement or the robot is not near the throat."""

    def __init__(self, config: CrossingConfig, left, right, min_half_width_m: float = 0.0):
        self.config = config
        self.mounts = {'left': left, 'right': right}
        # a throat the map makes narrower than the robot is no model of the real jambs
        self.min_half_width_m = float(min_half_width_m)
        self.throat: Throat | None = None
        self._readings: deque = deque(maxlen=config.window_readings)
        self._fix = None
        self._last_fit = None           # the last fit's shift, taken or not
        self.fits = 0                   # fits that located the jambs, for diagnostics
        self.sent_back = False          # a line-up has sent the robot to range the jambs
        #                                 (back out, or on its way in from before it)

    def set_throat(self, throat: Throat | None) -> None:
        """The throat the plan threads next (None: none). The same throat again (a
        replan: middle within 5 cm, axis within 0.2 rad) keeps what was measured."""
        old = self.throat
        same = old is not None and throat is not None and \
            math.dist(old.centre, throat.centre) < 0.05 and \
            float(np.dot(old.axis, throat.axis)) > math.cos(0.2)
        self.throat = throat
        if not same:
            self.sent_back = False
        if not same or not self._measurable():
            self._readings.clear()
            self._fix = self._last_fit = None

    @property
    def needs_measuring(self) -> bool:
        """A throat wide enough on the map to fit its jambs, no range of them taken,
        and no line-up has sent the robot to range them yet (once per throat: where the
        sonars see no jamb, going back again would not help)."""
        return self._measurable() and not self._readings and not self.sent_back

    def _measurable(self) -> bool:
        """Is the throat at least as wide on the map as the robot? Where the map has
        narrowed the gap below that, its jambs' faces are not where the real ones are,
        and a fit of ranges to them came out 4-8 cm off (bench-motion replays with the
        map's throat, ``benchmarks/jamb_fix.py --mapped``): no fix there."""
        return self.throat is not None and self.throat.half_width_m >= self.min_half_width_m

    def _near(self, along: float, across: float) -> bool:
        c = self.config
        return -c.before_m <= along <= c.after_m and abs(across) <= c.max_lateral_m

    def add_range(self, name: str, range_m: float, stamp_s: float, pose) -> None:
        """A reading of the 'left' or 'right' sonar at stamp_s, the pose (x, y, theta)
        of the estimate then. Taken on the approach only: facing along the axis within
        max_heading_rad, from before_m out to min_depth_m before the middle."""
        t = self.throat
        if t is None or name not in self.mounts or pose is None or not self._measurable():
            return
        along, across, psi = axis_frame(t, *pose)
        c = self.config
        if not (-c.before_m <= along <= -c.min_depth_m and abs(across) <= c.max_lateral_m
                and abs(psi) <= c.max_heading_rad):
            return
        r = float(range_m)
        if not (math.isfinite(r) and 0.0 < r <= c.before_m):
            return                          # no echo, or from farther than a jamb can be
        # one range per sonar and place: a robot standing to look (a probe) would fill
        # the window from one pose, where the half width the map gives decides the shift
        last = next((p for n, _, p in reversed(self._readings) if n == name), None)
        if last is not None and math.dist(last[:2], pose[:2]) < SAME_PLACE_M:
            return
        self._readings.append((name, r, tuple(pose)))
        alongs = [axis_frame(t, *p)[0] for _, _, p in self._readings]
        if max(alongs) - min(alongs) < MIN_SPAN_M:
            return                          # from about one place: the half width decides
        fit = corner_fix(self._readings, t, self.mounts, c.max_fix_m,
                         self._fix if self._fix is not None else self._last_fit)
        if fit is None or fit[2] < c.min_readings or fit[3] > c.max_rms_m \
                or fit[4] > c.max_shift_std_m:
            return
        # taken once two fits in a row agree: one more range must not move it much
        if self._last_fit is not None and abs(fit[1] - self._last_fit) <= STABLE_FIT_M:
            self._fix = fit[1]
            self.fits += 1
        self._last_fit = fit[1]

    def fix(self, pose) -> float:
        """The lateral error (m, left of the axis) to subtract from the pose here."""
        t = self.throat
        if t is None or pose is None or self._fix is None:
            return 0.0
        return float(self._fix) if self._near(*axis_frame(t, *pose)[:2]) else 0.0

    def corrected(self, pose):
        """The pose with the fix taken out (the same pose when there is none). A robot
        that has left the throat's surroundings forgets the ranges and the fix: the
        estimate drifts on, and the next approach measures afresh."""
        t = self.throat
        if t is None or pose is None:
            return pose
        if not self._near(*axis_frame(t, *pose)[:2]):
            self._readings.clear()
            self._fix = self._last_fit = None
            return pose
        e = 0.0 if self._fix is None else self._fix
        if e == 0.0:
            return pose
        ux, uy = self.throat.axis
        return (pose[0] + e * uy, pose[1] - e * ux, pose[2])
