"""The astar_planner node's logic without ROS: one goal at a time, from the latest map and
pose to a smoothed path, and when to plan again (seed section 3.2.4).

``GoalPlanner`` holds the goal, the latest occupancy grid and its geometry, the robot's
pose, the collision marks of the controller and the current path. The node feeds it
messages (``set_goal``, ``update_map``, ``update_pose``, ``add_obstacle_mark``,
``on_controller_status``) and calls ``step(now)`` after each; ``step`` returns an
``Update`` (the status line, and the path to publish, possibly empty) when something is
to be said, else None. ``plan`` and ``needs_replan`` are the two decisions, public so
they can be tested one by one.

Planning (``plan``):

1. The planning grid is the map padded with unknown cells (-1) so that the start and
   the goal lie inside with ``pad_margin_m`` to spare: the mapper's grid grows on
   demand, so a goal just beyond the explored area, or a robot at the edge of it, is
   normal. The padding keeps the map's cell lattice (whole cells). The grid is capped
   at ``max_grid_m`` a side (cropped round start and goal); start and goal farther
   apart than that are ``goal_outside``.
2. Collision marks (contact points from the controller: obstacles the sonars did not
   see, such as a chair leg under the front rim) are drawn as occupied discs of
   ``mark_radius_m`` before inflating, so the robot keeps its radius + margin from
   them like from any wall.
3. ``config_space.inflate`` turns it into the cost grid (unknown passable at
   ``unknown_cost``, soft cost near walls). Connectivity is labelled once
   (4-connected, which is exactly the connectivity of 8-connected moves that may not
   cut an impassable corner), so a goal in another region is ``no_path`` at once
   instead of after exhausting the robot's region.
4. A start cell inside the inflated zone (the robot ended up close to a wall in the
   map) is moved to the nearest passable cell within ``start_snap_m`` that a straight
   line from the robot reaches without crossing an occupied cell; the path then begins
   at the robot and goes there first. None: ``start_blocked``. A goal cell that is
   impassable (occupied or inflated) moves to the nearest passable cell within
   ``goal_snap_m``, preferring cells the robot can reach and never through an occupied
   cell (a goal inside a pillar is not moved out through its rim); none:
   ``goal_blocked``. A passable goal cell: the path ends at the goal point itself.
5. ``astar.plan`` (coarse-to-fine, seed eqs 3.70-3.71), then
   ``path_smoothing.smooth_path`` (line of sight, never across a dearer cell),
   ``straight_through_throats`` (a passage within THROAT_SLACK_M of the robot's
   radius + margin crossed on its axis through its middle, THROAT_LEADS_M either side;
   a probe path's too)
   and ``densify`` to waypoints at most ``waypoint_spacing_m`` apart, each oriented
   along the path (the last along the last segment).

Planning again (``needs_replan``), while a plan is being followed: a new map makes a
cell along the rest of the path impassable ('path_blocked'; the cells the robot is
still escaping from after a start snap are excused); the pose is farther than
``deviation_m`` from the path ('deviation'); a collision mark arrives
('collision_mark'); the controller reports BLOCKED, COLLISION or FAILED for this plan
('controller_blocked', ...). Replans are at least ``min_replan_period_s`` (sim s)
apart, a trigger inside that period waits for its end; at most ``max_replans`` per
goal ('retries' after that) and at most ``max_collisions`` contacts per goal
('collisions'). A path planned through unknown cells is a guess: a 'path_blocked' by
a wall the map has found in cells costed unknown when the path was planned (unknown,
or a wall not yet confirmed from near) is exploration, not a failed retry, and is not
counted in max_replans (each such replan needs an occupied cell that has not excused
one before, so the map bounds them). A goal not reached in its time budget is given
up ('timeout'): a goal inside furniture stays reachable in belief through the unseen
cells behind it (the wall behind a sofa, the unconfirmed stretches of the room's walls
and the unknown beyond them) until the whole room is mapped from near, which no retry
count bounds. The budget is ``goal_time_base_s`` plus ``goal_time_per_m_s`` per metre
from the robot to the goal when it was set, at most ``max_goal_time_s``: a near goal
not reached in a minute is most likely inside something, and the robot's heading
drifts with every minute it spends looking (bench-motion's misses after the sofa's
goal, 1.4 m away, came after its 120 s). Any failure publishes an empty path and the
planner stays UNREACHABLE until the next goal: it never spins on an unreachable goal.

Probing (``max_probes``): the sonar map, built from afar, closes a passage narrower than
the sonar's cone at that range (a 30 degree cone is wider than a 0.43 m gap beyond
~0.8 m), and the mapper reopens it only once the robot looks at it from close range. So
a strict ``no_path`` (goal passable but in another region; never goal_blocked,
start_blocked, invalid_goal or goal_outside) does not end the goal at once, and a
strict plan that goes a long way round (through unknown cells beyond the wall's mapped
end, costing more than ``probe_detour_factor`` times the probe plan) is not taken
first: exploring a room's walls for a way round can take minutes, looking at the wall
ahead some seconds.

1. The planner plans a *probe* path on a relaxed cost grid in which the map's occupied
   cells and their inflation are passable instead of inf, at ``probe_cost`` per cell
   length on an occupied cell, falling with the clearance (as its square,
   ``probe_depth_power``) to the dearest floor cost at the inflation boundary (collision
   marks, their inflation and probe marks stay impassable). So A* crosses the fewest
   believed-occupied cells, perpendicular to a wall, where the crossing lies on the
   shortest way, and prefers a gap the mapper has begun to reopen (only the jambs'
   inflation still closing it) to solid wall. The smoothing keeps the crossing as A*
   found it (the floor stretches before and after are shortened separately, so no
   shortcut turns the crossing oblique). Where the crossing threads a throat of the
   map (a gap the sonars' arcs narrowed below what the strict plan needs, not solid
   wall), ``straight_through_throats`` then takes it onto the throat's axis through its
   middle, as for a strict path, so the controller lines up before it looks: as A*
   found it, the crossing ran along a grid row off the gap's middle, or obliquely (a
   bench-motion probe came in at 25 degrees and the predictive check stopped it at the
   jamb; its probe mark, and the next one at the other jamb, then closed the passage
   for that goal). It is published as a normal /plan, status
   ``PLANNED ... probe=1``; the controller's predictive check stops the robot in front
   of the believed-occupied cells, where its sonars look through a real gap from close
   range.
2. While probing, every new map is tried with the strict plan first; when it succeeds
   that plan is published at once (``PLANNED ... probe=0``). Not so once the robot is
   within ``probe_commit_m`` of the crossing's middle and the strict plan goes
   elsewhere: through cells that were impassable when the probe was planned and lie
   farther than that from the robot, or longer than the rest of the probe path by more
   than that. The robot is looking at the crossing from close range, and the look ends
   in a few seconds (the map opens the crossing, or the controller stops the robot:
   step 3), while the stretches elsewhere were cleared from afar by cones moving along
   the wall. In
   bench-motion runs such a switch took the robot from the passage's mouth back to
   walls it had been stopped at, twice in one goal. A new map blocks a probe path only
   where it closes cells away from the planned crossing ('path_blocked'); that replan,
   with the robot within ``probe_commit_m`` of the crossing, takes a strict plan only
   where it costs less than the probe plan (``detour_factor`` 1), as a new map would.
   So does the replan of a strict path that a new map closed within ``probe_commit_m``
   of the robot: it stands where its sonars look at the closed cells from close range,
   and a strict plan elsewhere must cost less than looking there.
3. When the controller reports BLOCKED or COLLISION for a probe plan, the robot has
   stood in front of the cells long enough to look (the mapper had ~3 s of sonar at
   close range, the side sonars some 0.15 m along the wall either way): a probe mark
   goes on the first believed-occupied cell along the probe path ahead of the robot,
   and the planner plans again (strict, then probe); none where that cell lies
   farther than ``probe_mark_reach_m`` from the robot (it stopped short, for something
   else, and did not look at the crossing from close range), and none on a jamb of a
   gap whose line is open when a mark was made at that gap before (the map narrowed
   the gap at its edges, where the front cone does not look from the mouth: the two
   marks closed the passage for the goal). A probe mark confirms the cells
   within ``probe_mark_radius_m`` of it that the map still holds occupied: they are
   grown by radius + margin like any obstacle and not relaxed, so the next probe keeps
   the robot's centre that far from them while crossing (0.335 m along a solid wall
   with the defaults: its body begins where the confirmed stretch ends), looks at a
   new stretch of wall and is never stopped by the same cell again; cells the looking
   reopened (a gap beside the mark) confirm nothing and stay open to the next probe.
4. At most ``max_probes`` probe plans per goal, then ``UNREACHABLE reason=no_path`` and
   an empty path. Replans that end in a probe plan count against max_probes, not
   max_replans: probing is bounded on its own, and a goal that needed many replans
   while the map grew still gets its probes. A probe plan through the crossing of the
   probe before it, which a new map or a deviation interrupted before its look (the
   middles of their crossings within 2 (radius + margin + THROAT_SLACK_M)), is that
   probe again: a retry, counted in max_replans. Probe marks belong to their goal. Once a
   goal has probed, its PLANNED lines end with ``probe=0|1``; goals that never probe
   print the contract's line unchanged (the goal sequencer matches only the first word
   and goal=).

Collision marks outlive their goal: they are dropped ``mark_lifetime_s`` after they
were made, but never while the goal they were made for is still active (0: kept for
their goal's life only); at most ``max_marks``, the oldest go first.
"""
from __future__ import annotations

import itertools
import math
import time
from collections import deque
from dataclasses import dataclass, field, fields

import numpy as np
from scipy import ndimage

from .astar import Unreachable
from .astar import plan as astar_plan
from .config_space import (
    DEFAULT_SEARCH_FACTOR,
    OCCUPIED,
    UNKNOWN,
    ConfigurationSpace,
    CSpaceConfig,
    GridGeometry,
    PlanningConfigError,
    inflate,
    uncertain,
)
from .path_smoothing import (
    THROAT_SLACK_M,
    cells_to_points,
    densify,
    line_of_sight,
    segment_cells,
    shortcut,
    smooth_path,
    straight_through_throats,
    values_at,
)

IDLE, WAITING, PLANNED, UNREACHABLE, SUCCEEDED = (
    'IDLE', 'WAITING', 'PLANNED', 'UNREACHABLE', 'SUCCEEDED')
ODOM_FRAMES = ('', 'odom')          # an empty frame means odom (RViz leaves it empty)
# controller states that ask for a new plan, and the replan reason each gives
CONTROLLER_TRIGGERS = {'BLOCKED': 'controller_blocked', 'COLLISION': 'controller_collision',
                       'FAILED': 'controller_failed'}
# replan reasons after which a probe plan has been looked at: mark it and probe elsewhere
PROBE_LOOKED = ('controller_blocked', 'controller_collision')
GOAL_MATCH_M = 1.5e-3               # statuses print %.3f: equal within rounding
EMPTY_PATH = np.zeros((0, 3))
WINDOW_STEP = 16                    # cells: the planning grid's bounds move in these steps
PROBE_CROSSING_TOL_M = 0.15         # a probe path's crossing may grow this much, see
                                    # GoalPlanner._path_blocked
TRACK_STEP_M = 0.025                # the robot's own track: a point each this far ...
TRACK_POINTS = 200                  # ... the last 5 m of it, see GoalPlanner._snap_start
PROBE_LEAD_M = 0.2                  # a probe path meets its crossing straight for this
                                    # long, see GoalPlanner._smooth_probe
THROAT_LEADS_M = (0.35, PROBE_LEAD_M)   # a path goes straight through a throat this
                                    # long either side, the first that fits: 0.35 m lets
                                    # the controller stop on the axis and line up where
                                    # its side sonars see both jambs (crossing.py)


@dataclass(frozen=True)
class PlannerConfig:
    """What the planner does around the A* search. Lengths in m, times in sim s."""

    search_factor: int = DEFAULT_SEARCH_FACTOR  # astar.plan's coarse grid (15 cm on 5 cm)
    waypoint_spacing_m: float = 0.25    # smooth_path's default: under the robot's diameter
    start_snap_m: float = 0.5           # a start in the inflated zone moves this far at most
                                        # (drop marks of a creeping robot reach 0.35 m)
    goal_snap_m: float = 0.2            # an impassable goal moves this far at most
    pad_margin_m: float = 1.0           # unknown cells round start and goal beyond the map
    max_grid_m: float = 40.0            # planning grid side limit (a 5 cm grid of 800^2)
    mark_radius_m: float = 0.08         # collision mark: occupied disc before inflation
    mark_lifetime_s: float = 300.0      # after which a mark of a finished goal is dropped
    max_marks: int = 200
    deviation_m: float = 0.35           # pose farther than this from the path: replan
    path_hysteresis_m: float = 0.02     # a path is blocked where the clearance drops this
                                        # far below radius + margin (the margin: the body
                                        # still fits), see _path_blocked
    min_replan_period_s: float = 1.0    # replans at least this far apart
    max_replans: int = 20               # per goal; then UNREACHABLE reason=retries
    max_collisions: int = 5             # per goal; then UNREACHABLE reason=collisions
    max_goal_time_s: float = 140.0      # sim s per goal at most; then UNREACHABLE
                                        # reason=timeout (0: no limit): a far goal's
                                        # way may need the passage found (bench-motion's
                                        # 5.9 m goal took 65-117 s and was given up on
                                        # its way in at a 120 s cap); under the bench's
                                        # 150 s, so the planner reports first ...
    goal_time_base_s: float = 30.0      # ... and at most this plus goal_time_per_m_s per
    goal_time_per_m_s: float = 30.0     # metre from the robot to the goal when it was set
                                        # (a goal inside a sofa 1.4 m away: 72 s; the
                                        # 1353 goals bench-motion reached: 24 s or more
                                        # inside it; base = max and per_m 0: a fixed
                                        # budget, as before)
    max_probes: int = 6                 # probe plans per goal after a strict no_path (0: off)
    probe_detour_factor: float = 1.3    # probe, too, where the strict plan costs this many
                                        # times the probe plan (inf: after no_path only)
    probe_cost: float = 40.0            # per cell length on a believed-occupied cell in a
                                        # probe plan (its inflation: less, see _probe_grid):
                                        # crossing a 10 cm wall weighs ~8 m of floor
    probe_depth_power: float = 2.0      # ... and in the inflation, probe_cost * depth^this,
                                        # depth = 1 - clearance / (radius + margin): the
                                        # -log of a Gaussian error of the map's walls (1:
                                        # linear, the rule before, which with probe_cost 30
                                        # priced a wall the same)
    goal_confirm_m: float = 1.0         # a blocked goal farther than this is probed too
    probe_mark_radius_m: float = 0.15   # looked-at wall: its occupied cells this near a
                                        # probe mark are confirmed (no later probe crosses)
    probe_mark_reach_m: float = 0.5     # a probe mark only this near the robot: a stop
                                        # farther from the cells was no look at them (95
                                        # marks in bench-motion runs: 94 at 0.24-0.42 m,
                                        # one at 0.71 m, held beside the approach)
    probe_commit_m: float = 0.6         # a robot this near a probe's crossing finishes
                                        # looking before it takes a strict plan longer
                                        # than the probe's rest by more than this (the
                                        # 30 deg cone is 0.32 m wide at 0.6 m: it sees
                                        # through a 0.43 m passage; 0: off)
    cspace: CSpaceConfig = field(default_factory=CSpaceConfig)

    def __post_init__(self):
        for name in ('waypoint_spacing_m', 'pad_margin_m', 'max_grid_m', 'deviation_m'):
            _check(name, getattr(self, name), 'finite and > 0', lambda v: v > 0)
        for name in ('start_snap_m', 'goal_snap_m', 'mark_radius_m', 'mark_lifetime_s',
                     'min_replan_period_s', 'probe_mark_radius_m', 'probe_commit_m',
                     'probe_mark_reach_m', 'goal_confirm_m',
                     'path_hysteresis_m', 'max_goal_time_s', 'goal_time_base_s',
                     'goal_time_per_m_s'):
            _check(name, getattr(self, name), 'finite and >= 0', lambda v: v >= 0)
        v = self.probe_detour_factor
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 1.0:
            raise PlanningConfigError(f'probe_detour_factor must be >= 1 (inf: off), got {v!r}')
        for name, low in (('search_factor', 1), ('max_marks', 0), ('max_replans', 0),
                          ('max_collisions', 1), ('max_probes', 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise PlanningConfigError(f'{name} must be an integer >= {low}, got {v!r}')
        if self.search_factor > 4:
            raise PlanningConfigError('search_factor must be <= 4: coarser blocks can jump a '
                                      f'one-cell wall (config_space.coarsen), got '
                                      f'{self.search_factor}')
        if not isinstance(self.cspace, CSpaceConfig):
            raise PlanningConfigError('cspace must be a CSpaceConfig, got '
                                      f'{type(self.cspace).__name__}')
        _check('probe_cost', self.probe_cost, 'finite and > 0', lambda v: v > 0)
        _check('probe_depth_power', self.probe_depth_power, 'finite and >= 1', lambda v: v >= 1)
        dearest = _dearest_floor(self.cspace)
        if self.probe_cost <= dearest:
            raise PlanningConfigError(
                'probe_cost must exceed the dearest passable floor (cspace free or unknown '
                f'cost + soft_cost = {dearest}): a believed-occupied cell is never cheaper, '
                f'got {self.probe_cost}')
        if 2 * self.pad_margin_m >= self.max_grid_m:
            raise PlanningConfigError('max_grid_m must exceed twice pad_margin_m, got '
                                      f'{self.max_grid_m} <= 2 * {self.pad_margin_m}')


def _dearest_floor(c: CSpaceConfig) -> float:
    """The highest cost per cell length of a passable cell: unknown (or free) floor at
    the inflation boundary, where the soft cost peaks."""
    return max(c.free_cost, c.unknown_cost if math.isfinite(c.unknown_cost) else 0.0) \
        + c.soft_cost


def _check(name, value, rule, ok) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or not ok(value):
        raise PlanningConfigError(f'{name} must be {rule}, got {value!r}')


@dataclass(frozen=True)
class PlanResult:
    """poses: (n, 3) x, y, yaw in odom; length_m along them; cost: the A* cost in metres
    of free floor (a metre of unknown floor costs unknown_cost); start_snap_m /
    goal_snap_m: how far start and goal were moved (0: not); plan_time_ms: wall time
    of the whole plan (grid, inflation, search, smoothing); probe: planned on the
    relaxed grid (cost then includes probe_cost per believed-occupied cell length)."""

    poses: np.ndarray
    length_m: float
    cost: float
    start_snap_m: float
    goal_snap_m: float
    expanded: int
    plan_time_ms: float
    grid_shape: tuple
    probe: bool = False     # a probe plan: crosses believed-occupied cells
    detour_cost: float = 0.0    # a probe instead of this strict plan's cost (0: no_path)


@dataclass(frozen=True)
class Update:
    """What the node publishes: the status line, and ``path`` on /plan: (n, 3) poses,
    EMPTY_PATH (zero poses: stop) or None (leave /plan alone). ``message``: for the log
    (``warning``: at warn level)."""

    status: str
    path: np.ndarray | None = None
    message: str = ''
    warning: bool = False


@dataclass(frozen=True)
class _Mark:
    x: float
    y: float
    t: float
    goal: int           # the goal sequence number it was made under


def parse_status(line: str) -> tuple[str, dict]:
    """'STATE key=value ...' -> ('STATE', {key: value}); tokens without '=' are ignored."""
    words = str(line).split()
    if not words:
        return '', {}
    values = dict(w.split('=', 1) for w in words[1:] if '=' in w)
    return words[0], values


def _goal_of(values: dict) -> tuple[float, float] | None:
    try:
        x, y = (float(v) for v in values['goal'].split(','))
    except (KeyError, ValueError):
        return None
    return (x, y) if math.isfinite(x) and math.isfinite(y) else None


def _distance_to_polyline(points: np.ndarray, p) -> tuple[float, int]:
    """Distance from p to the polyline and the index of the nearest segment."""
    p = np.asarray(p, dtype=float)
    if len(points) == 1:
        return float(np.hypot(*(points[0] - p))), 0
    a, b = points[:-1], points[1:]
    ab = b - a
    length2 = (ab ** 2).sum(axis=1)
    t = np.clip(((p - a) * ab).sum(axis=1) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    d = np.hypot(*(a + t[:, None] * ab - p).T)
    i = int(np.argmin(d))
    return float(d[i]), i


def _poses(points: np.ndarray, yaw0: float) -> np.ndarray:
    """(n, 2) -> (n, 3): each waypoint faces the next, the last keeps the last heading."""
    n = len(points)
    yaw = np.full(n, float(yaw0))
    if n > 1:
        d = np.diff(points, axis=0)
        yaw[:-1] = np.arctan2(d[:, 1], d[:, 0])
        yaw[-1] = yaw[-2]
    return np.column_stack([points, yaw])


class GoalPlanner:
    """The planner's state machine: IDLE -> WAITING (no map or pose yet) -> PLANNED ->
    SUCCEEDED (the controller reached the goal) or UNREACHABLE; a new goal restarts it
    at once from any state."""

    def __init__(self, config: PlannerConfig | None = None):
        self.config = config if config is not None else PlannerConfig()
        if not isinstance(self.config, PlannerConfig):
            raise PlanningConfigError('config must be a PlannerConfig, got '
                                      f'{type(self.config).__name__}')
        self.state = IDLE
        self.goal: tuple[float, float] | None = None
        self.reason = ''
        self.replans = 0
        self.collisions = 0
        self.path: np.ndarray | None = None     # (n, 3) the plan being followed
        self.last_result: PlanResult | None = None
        self.last_plan_ms: float | None = None
        self.last_replan_reason = ''
        self.pose: tuple[float, float, float] | None = None
        self.maps = 0
        self._occupancy: np.ndarray | None = None
        self._geometry: GridGeometry | None = None
        self._marks: list[_Mark] = []
        self._marks_version = 0
        self._goal_seq = 0
        self._pending: str | None = None        # replan reason waiting for the rate limit
        self._announce = False                  # a status change not yet returned by step
        self._last_plan_t = -math.inf
        self._goal_t = 0.0                      # sim s the goal came
        self._goal_distance: float | None = None  # m from the robot then (time budget)
        self._controller_line = ''              # last controller status seen
        self._line_at_plan = ''                 # ... when the current path was made
        self._cache_key = None
        self._cache: tuple | None = None        # (cspace, labels)
        self._cache_occ: np.ndarray | None = None   # ... and the padded, marked map
        self.probes = 0                         # probe plans made for this goal
        self._probe_replans = 0                 # ... of them replans (not in max_replans)
        self.exploring_replans = 0              # replans on walls found in unknown cells
        self._pending_exploring = False         # the pending replan is one of them
        self._pending_blocked_at = None         # (x, y) where its new map closed the path
        self._revealed: set[tuple[int, int]] = set()    # cells that excused one, this goal
        self._plan_map: tuple | None = None     # (occupancy, geometry) the path was planned on
        self._track: deque = deque(maxlen=TRACK_POINTS)    # where the robot's centre went
        self.probing = False                    # the current path is a probe plan
        self._probe_marks: list[tuple[float, float]] = []    # of this goal
        self._probe_recheck = False             # a new map: try the strict plan again
        self._probe_crossing: np.ndarray | None = None  # (k, 2) its believed-occupied cells
        self._probe_strict = None       # (cost, geometry) of the strict grid then
        self._probe_cache_key = None
        self._probe_cache: tuple | None = None  # (relaxed cost, labels)

    # ----------------------------------------------------------------- inputs

    def set_goal(self, x: float, y: float, now: float, frame_id: str = 'odom',
                 extra=()) -> str | None:
        """A new goal replaces the old one at once. ``extra``: the message's other
        numbers (z, the quaternion: unused, but a goal holding NaN is a sender's bug).
        Returns why it is invalid (NaN/Inf, a frame other than odom or ''), else None;
        an invalid goal ends UNREACHABLE reason=invalid_goal."""
        self._goal_seq += 1
        self._goal_t = float(now)
        self.goal = (float(x), float(y))
        self._goal_distance = None          # set by goal_time_budget once a pose is known
        self.replans = self.collisions = 0
        self.probes = self._probe_replans = self.exploring_replans = 0
        self._pending_exploring = False
        self._revealed = set()
        self.probing = self._probe_recheck = False
        if self._probe_marks:
            self._probe_marks = []
            self._probe_cache_key = self._probe_cache = None
        self.last_replan_reason = ''
        self.path = None
        self.last_result = None
        self._pending = None
        self._announce = True
        self._last_plan_t = -math.inf
        self._prune_marks(now)
        problem = None
        values = (x, y, *tuple(extra))
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
            problem = f'goal ({x}, {y}) holds NaN or Inf'
        elif frame_id not in ODOM_FRAMES:
            problem = f'goal is in frame {frame_id!r}, the planner works in odom'
        if problem:
            self.state, self.reason = UNREACHABLE, 'invalid_goal'
            return problem
        self.state, self.reason = WAITING, ''
        return None

    def update_map(self, occupancy, geometry: GridGeometry, now: float) -> None:
        """The latest /map as [iy, ix] values -1..100. Raises PlanningConfigError on a
        malformed grid (the old map stays). While following a plan, a map that closes a
        cell along the rest of the path asks for a replan; while following a probe plan,
        every map asks step to try the strict plan again."""
        occ = np.asarray(occupancy)
        if occ.ndim != 2 or occ.shape[0] < 1 or occ.shape[1] < 1:
            raise PlanningConfigError(f'map must be a non-empty 2-D grid, got shape {occ.shape}')
        if not np.issubdtype(occ.dtype, np.integer):
            raise PlanningConfigError(f'map values must be integers, got {occ.dtype}')
        if occ.min() < UNKNOWN or occ.max() > OCCUPIED:
            raise PlanningConfigError(f'map values must be -1..100, got {occ.min()}..{occ.max()}')
        if not isinstance(geometry, GridGeometry):
            raise PlanningConfigError(f'geometry must be a GridGeometry, got '
                                      f'{type(geometry).__name__}')
        self._occupancy = occ.astype(np.int8, copy=True)
        self._geometry = geometry
        self.maps += 1
        self._cache_key = self._cache = None
        self._probe_cache_key = self._probe_cache = None
        if self.state == PLANNED and self.probing:
            self._probe_recheck = True  # step tries the strict plan again
        if self.state == PLANNED and self.path is not None and self.pose is not None:
            try:
                cspace, _ = self._cspace((self.pose[:2], self.goal), now)
            except Unreachable:         # the replan will say why
                self._trigger('path_blocked')
                return
            # a probe path crosses believed-occupied cells on purpose: only cells closed
            # elsewhere (on its floor stretches) block it
            blocked = self._path_blocked(cspace, self._probe_crossing if self.probing else None)
            if blocked is not None:
                self._trigger('path_blocked', exploring=self._reveals_wall(blocked),
                              at=blocked)

    def update_pose(self, x: float, y: float, yaw: float, now: float) -> None:
        """The robot's pose (odom). Non-finite values are ignored."""
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            return
        self.pose = (float(x), float(y), float(yaw))
        if not self._track or math.dist(self._track[-1], self.pose[:2]) >= TRACK_STEP_M:
            self._track.append(self.pose[:2])
        if self.state == PLANNED and self.path is not None:
            d, _ = _distance_to_polyline(self.path[:, :2], self.pose[:2])
            if d > self.config.deviation_m:
                self._trigger('deviation')

    def add_obstacle_mark(self, x: float, y: float, now: float) -> bool:
        """A contact point from the controller: an obstacle from now on, and, while a
        plan is followed, a collision of this goal and a reason to replan. Returns
        False for a non-finite point (ignored)."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return False
        self._marks.append(_Mark(float(x), float(y), float(now), self._goal_seq))
        self._marks_version += 1
        self._prune_marks(now)
        if self.state == PLANNED:
            self.collisions += 1
            self._trigger('collision_mark')
        return True

    def on_controller_status(self, line: str, now: float) -> None:
        """The controller's status line. GOAL_REACHED for the current path's end ends the
        goal; BLOCKED, COLLISION or FAILED for it asks for a replan, unless it repeats,
        within min_replan_period_s of the plan, the line the controller had sent before
        that plan (a report on the previous plan still in flight)."""
        line = str(line).strip()
        previous, self._controller_line = self._controller_line, line
        state, values = parse_status(line)
        if self.state != PLANNED or self.path is None:
            return
        goal = _goal_of(values)
        end = self.path[-1, :2]
        if goal is None or max(abs(goal[0] - end[0]), abs(goal[1] - end[1])) > GOAL_MATCH_M:
            return                      # about another plan
        if state == 'GOAL_REACHED':
            self.state = SUCCEEDED
            self._pending = None
            self._announce = True
        elif state in CONTROLLER_TRIGGERS:
            stale = (line == self._line_at_plan
                     and 0.0 <= now - self._last_plan_t < self.config.min_replan_period_s)
            if not stale or line != previous:
                self._trigger(CONTROLLER_TRIGGERS[state])

    # -------------------------------------------------------------- decisions

    def needs_replan(self, now: float) -> str | None:
        """The reason to plan again now, or None (nothing to do, or rate-limited: the
        reason waits). A clock that went back (a restarted simulation) lifts the limit."""
        if self.state != PLANNED or self._pending is None:
            return None
        elapsed = now - self._last_plan_t
        if 0.0 <= elapsed < self.config.min_replan_period_s:
            return None
        return self._pending

    def step(self, now: float) -> Update | None:
        """Act on what came in: the first plan once map and pose are there, a due replan,
        the retry and collision bounds, the strict plan tried again on a new map while
        probing, status changes. Returns what to publish."""
        cfg = self.config
        if self.state == WAITING and self._occupancy is not None and self.pose is not None:
            return self._attempt(now, '')
        if self.state in (WAITING, PLANNED) and cfg.max_goal_time_s:
            budget = self.goal_time_budget()
            if now < self._goal_t:
                self._goal_t = now      # the clock went back: a restarted simulation
            elif budget is not None and now - self._goal_t > budget:
                return self._give_up('timeout', f'goal {self._goal_text()} not reached in '
                                     f'{budget:.0f} s ({self._goal_distance:.2f} m away '
                                     'when it was set)')
        if self.state == PLANNED:
            if self.collisions >= cfg.max_collisions:
                return self._give_up('collisions', f'{self.collisions} collisions on the way '
                                     f'to goal {self._goal_text()}')
            reason = self.needs_replan(now)
            if reason is not None:
                exploring = self._pending_exploring
                charged = self.replans - self._probe_replans - self.exploring_replans
                if not exploring and charged >= cfg.max_replans:
                    return self._give_up('retries', f'{reason}, but the {cfg.max_replans} '
                                         f'replans allowed per goal are used up')
                self.replans += 1
                self.exploring_replans += exploring
                return self._attempt(now, reason)
            if self.probing and self._probe_recheck:
                self._probe_recheck = False
                update = self._strict_while_probing(now)
                if update is not None:
                    return update
        if self._announce:
            self._announce = False
            stop = self.state in (WAITING, UNREACHABLE)
            return Update(self.status_line(), EMPTY_PATH if stop else None)
        return None

    def plan(self, start=None, now: float = 0.0, allow_probe: bool = False,
             detour_factor: float | None = None) -> PlanResult:
        """Plan from ``start`` (x, y), default the latest pose, to the goal on the latest
        map; the result becomes the current path. Raises astar.Unreachable (reason
        start_blocked, goal_blocked, no_path or goal_outside), PlanningConfigError when
        there is no goal, map or start. With ``allow_probe`` a strict no_path is
        followed by a probe plan on the relaxed grid (``result.probe``); no_path then
        means that even the relaxed grid does not connect start and goal. With
        ``allow_probe``, a goal the strict grid connects is searched on the relaxed grid
        too (whose floor costs the same), and the probe plan wins when the strict plan
        costs more than ``probe_detour_factor`` (or ``detour_factor``) times as much: a
        long detour through unknown cells round a wall that may hide a passage the
        sonars closed."""
        res, crossing = self._search(start, now, allow_probe, detour_factor)
        self._commit(res, crossing)
        return res

    def _commit(self, res: PlanResult, crossing) -> None:
        """A search's result becomes the current path."""
        self.path = res.poses
        self.last_result = res
        self.last_plan_ms = res.plan_time_ms
        self._plan_map = (self._occupancy, self._geometry)  # update_map copies, never edits
        self._probe_crossing = np.array(crossing).reshape(-1, 2) if res.probe else None
        if res.probe:                   # the strict grid the probe was planned beside
            cspace = self._cache[0]
            self._probe_strict = (cspace.cost, cspace.geometry)

    def _search(self, start, now: float, allow_probe: bool,
                detour_factor: float | None = None) -> tuple[PlanResult, list]:
        """plan's search, leaving the current path alone: the result and the probe
        crossing's points."""
        t0 = time.perf_counter()
        cfg = self.config
        factor = cfg.probe_detour_factor if detour_factor is None else detour_factor
        if not (isinstance(factor, (int, float)) and factor >= 1.0):
            raise PlanningConfigError(f'detour_factor must be >= 1 (inf: off), got {factor!r}')
        if self.goal is None or self._occupancy is None:
            raise PlanningConfigError('plan needs a goal and a map')
        if start is None:
            if self.pose is None:
                raise PlanningConfigError('plan needs a start or a pose')
            start = self.pose[:2]
        start = (float(start[0]), float(start[1]))
        if not all(math.isfinite(v) for v in start):
            raise PlanningConfigError(f'start {start} is not finite')
        goal = self.goal
        cspace, labels = self._cspace((start, goal), now)
        geo = cspace.geometry
        cost = cspace.cost
        s_cell = geo.world_to_cell(*start)
        g_cell = geo.world_to_cell(*goal)
        start_snap = 0.0
        if not np.isfinite(cost[s_cell]):
            s_cell = self._snap_start(cspace, start, s_cell)
            if s_cell is None:
                raise Unreachable('start_blocked', f'no passable cell within '
                                  f'{cfg.start_snap_m} m of the start {_xy(start)} that a '
                                  'straight line reaches without crossing an occupied cell')
            start_snap = math.dist(start, geo.cell_to_world(*s_cell))
        goal_snap = 0.0
        blocked_from_afar = False
        if not np.isfinite(cost[g_cell]):
            snapped = self._snap_goal(cspace, labels, goal, g_cell, labels[s_cell])
            if snapped is None:
                # Seen only from afar, a sonar's arc smears a leg or a table top's edge
                # over the goal: go and look before calling it blocked.
                if not (allow_probe and math.dist(start, goal) > cfg.goal_confirm_m):
                    raise Unreachable('goal_blocked', f'no passable cell within '
                                      f'{cfg.goal_snap_m} m of the goal {_xy(goal)}')
                blocked_from_afar = True
            else:
                g_cell = snapped
                goal_snap = math.dist(goal, geo.cell_to_world(*g_cell))
        probe = False
        detour = 0.0
        if blocked_from_afar or labels[s_cell] != labels[g_cell]:
            message = (f'goal {_xy(goal)} is blocked on a map seen from farther than '
                       f'{cfg.goal_confirm_m} m' if blocked_from_afar else
                       f'goal {_xy(goal)} lies in a region the start {_xy(start)} does not '
                       'connect to')
            if not allow_probe:
                raise Unreachable('no_path', message)
            relaxed, relaxed_labels = self._probe_grid((start, goal), now)
            if not (np.isfinite(relaxed[s_cell]) and np.isfinite(relaxed[g_cell])
                    and relaxed_labels[s_cell] == relaxed_labels[g_cell]):
                raise Unreachable('no_path', f'{message}, and no probe path crosses the '
                                  'believed-occupied cells (collision and probe marks close '
                                  'the way)')
            cost, probe = relaxed, True
            result = astar_plan(cost, s_cell, g_cell, cfg.search_factor)
        else:
            result = astar_plan(cost, s_cell, g_cell, cfg.search_factor)
            # no probe plan costs less than the straight line on the cheapest floor:
            # a strict plan within the factor of that is kept without the second search
            cheapest = min(cfg.cspace.free_cost, cfg.cspace.unknown_cost)
            if allow_probe and result.cost > factor * cheapest * math.dist(s_cell, g_cell):
                relaxed, _ = self._probe_grid((start, goal), now)
                looked = astar_plan(relaxed, s_cell, g_cell, cfg.search_factor)
                if result.cost > factor * looked.cost:
                    detour = float(result.cost) * geo.resolution
                    result, cost, probe = looked, relaxed, True
        if probe:
            corners = self._smooth_probe(result.path, cost, cspace)
            crossing = [geo.cell_to_world(*c) for c in result.path
                        if not math.isfinite(cspace.cost[c])]
        else:
            corners = smooth_path(result.path, cost, geo, spacing_m=None)
        points = [tuple(p) for p in corners]
        if start_snap:
            points.insert(0, start)
        else:
            points[0] = start
        if not goal_snap:
            if len(points) == 1:
                points.append(goal)
            else:
                points[-1] = goal
        points = np.array(points, dtype=float)
        points = straight_through_throats(points, cost, cspace.clearance_m <= 0.0,
                                          geo, cfg.cspace.inflation_radius_m,
                                          THROAT_SLACK_M, THROAT_LEADS_M,
                                          cspace.clearance_m)
        dense = densify(points, cfg.waypoint_spacing_m)
        yaw0 = self.pose[2] if self.pose is not None else 0.0
        poses = _poses(dense, yaw0)
        length = float(np.hypot(*np.diff(dense, axis=0).T).sum()) if len(dense) > 1 else 0.0
        ms = (time.perf_counter() - t0) * 1e3
        res = PlanResult(poses, length, float(result.cost) * geo.resolution, start_snap,
                         goal_snap, result.expanded, ms, cost.shape, probe, detour)
        return res, (crossing if probe else [])

    # ------------------------------------------------------------------ views

    def status_line(self) -> str:
        """The /planner/status line of the contract (goal as received, %.3f)."""
        if self.state == IDLE or self.goal is None:
            return IDLE
        g = self._goal_text()
        if self.state == PLANNED and self.last_result is not None:
            r = self.last_result
            line = (f'PLANNED goal={g} length={r.length_m:.2f} cost={r.cost:.2f} '
                    f'replans={self.replans}')
            # only once this goal has probed: the contract's line is unchanged otherwise
            return f'{line} probe={int(self.probing)}' if self.probes else line
        if self.state == UNREACHABLE:
            return f'UNREACHABLE goal={g} reason={self.reason}'
        return f'{self.state} goal={g}'

    def diagnostics(self) -> dict:
        r = self.last_result
        return {
            'state': self.state,
            'goal': self._goal_text() if self.goal else '',
            'reason': self.reason,
            'last_plan_ms': '' if self.last_plan_ms is None else f'{self.last_plan_ms:.1f}',
            'replans': self.replans,
            'exploring_replans': self.exploring_replans,
            'last_replan_reason': self.last_replan_reason,
            'collisions': self.collisions,
            'collision_marks': len(self._marks),
            'probes': self.probes,
            'probing': int(self.probing),
            'probe_marks': len(self._probe_marks),
            'path_poses': 0 if self.path is None else len(self.path),
            'path_length_m': '' if r is None else f'{r.length_m:.2f}',
            'start_snap_m': '' if r is None else f'{r.start_snap_m:.3f}',
            'goal_snap_m': '' if r is None else f'{r.goal_snap_m:.3f}',
            'grid_cells': '' if r is None else f'{r.grid_shape[0]}x{r.grid_shape[1]}',
            'maps': self.maps,
        }

    @property
    def marks(self) -> list[tuple[float, float]]:
        return [(m.x, m.y) for m in self._marks]

    @property
    def probe_marks(self) -> list[tuple[float, float]]:
        return list(self._probe_marks)

    def probe_grid(self, points, now: float = 0.0) -> np.ndarray:
        """The relaxed cost grid a probe plan between ``points`` would search (on the
        geometry of ``planning_grid``): for tests and tools."""
        return self._probe_grid(points, now)[0]

    def planning_grid(self, points, now: float = 0.0) -> ConfigurationSpace:
        """The configuration space a plan between ``points`` would search (padded map,
        marks drawn, inflated): for tests and tools."""
        return self._cspace(points, now)[0]

    # -------------------------------------------------------------- internals

    def _goal_text(self) -> str:
        return f'{self.goal[0]:.3f},{self.goal[1]:.3f}'

    def _trigger(self, reason: str, exploring: bool = False, at=None) -> None:
        if self._pending is None:
            self._pending = reason
            self._pending_exploring = exploring
            self._pending_blocked_at = at

    def _reveals_wall(self, point) -> bool:
        """Did the path get blocked at ``point`` (x, y) by a wall found where the map the
        path was planned on knew nothing? True when an occupied cell of the latest map
        within the inflation radius (and a cell) of the point was costed unknown then
        (-1, or uncertain: a wall the mapper has not confirmed from near), and no
        such cell has excused a replan of this goal before (all found are remembered):
        such a replan is exploration, which max_replans does not bound; each needs a cell
        that has not excused one before, so the map's size does."""
        if self._plan_map is None or self._occupancy is None:
            return False
        occ, geo = self._occupancy, self._geometry
        old, old_geo = self._plan_map
        c = self.config.cspace
        region = _disc(occ.shape, geo, point[0], point[1],
                       c.inflation_radius_m + geo.resolution)
        if region is None:
            return False
        sl, disc = region
        res = geo.resolution
        found = []
        for iy, ix in np.argwhere(disc & (occ[sl] >= c.occupied_threshold)):
            x, y = geo.cell_to_world(iy + sl[0].start, ix + sl[1].start)
            key = (math.floor(y / res), math.floor(x / res))
            if key in self._revealed:
                continue
            oy, ox = old_geo.world_to_cell(x, y)
            if not (0 <= oy < old.shape[0] and 0 <= ox < old.shape[1]) \
                    or uncertain(old[oy, ox], c):
                found.append(key)
        self._revealed.update(found)
        return bool(found)

    def goal_time_budget(self) -> float | None:
        """Sim s this goal may take: goal_time_base_s plus goal_time_per_m_s per metre of
        straight line from the robot when the goal was set (or when its pose first came),
        at most max_goal_time_s. None until both goal and pose are known; inf with no
        limit. A goal inside furniture stays reachable in belief until the room is mapped
        from near (module docstring), so only time ends it, and a near one that is not
        reached in a minute or so is most likely inside something."""
        cfg = self.config
        if not cfg.max_goal_time_s:
            return math.inf
        if self._goal_distance is None:
            if self.goal is None or self.pose is None:
                return None
            self._goal_distance = math.dist(self.goal, self.pose[:2])
        return min(cfg.max_goal_time_s,
                   cfg.goal_time_base_s + cfg.goal_time_per_m_s * self._goal_distance)

    def _give_up(self, reason: str, message: str) -> Update:
        self.state, self.reason = UNREACHABLE, reason
        self.path = None
        self._pending = None
        self._announce = False
        return Update(self.status_line(), EMPTY_PATH, f'giving up: {message}', True)

    def _attempt(self, now: float, reason: str) -> Update:
        self._last_plan_t = now
        self._pending = None
        exploring, self._pending_exploring = self._pending_exploring, False
        self._announce = False
        self._line_at_plan = self._controller_line
        if reason:
            self.last_replan_reason = reason
        what = f'replan ({reason}{", exploring" if exploring else ""})' if reason else 'plan'
        notes = []
        if self.probing and reason in PROBE_LOOKED and self.path is not None:
            notes.append(self._mark_probe(now))
        allow_probe = self.probes < self.config.max_probes
        # A probe the map interrupted before its look (path_blocked, deviation) while
        # the robot is at its crossing gives way only to a cheaper strict plan, as on a
        # new map (_strict_while_probing): no flapping. In a bench-motion run
        # (motion_passages seed 1, 5fa0121) a new map blocked the probe's floor stretch
        # with the robot 0.45 m from the passage's middle; the fresh decision took the
        # strict plan round the inner wall and out through the unknown beyond the
        # room's north wall, which cost 1.26 times the probe (under
        # probe_detour_factor), and the goal timed out exploring up there.
        keep = (self.probing and reason not in PROBE_LOOKED and self.path is not None
                and self._looking_at_crossing())
        # So too a strict path the new map closed within probe_commit_m of the robot:
        # the robot stands where the sonars look at those cells from close range, the
        # cheapest place to look, and a strict plan elsewhere must cost less than
        # looking there. In a bench-motion run (motion_passages seed 1, 3c0c8a9) the map
        # closed the passage as the robot came down the inner wall to its mouth; the
        # fresh decision took a strict plan through a stretch of the wall cleared from
        # afar (costing 1.04 times the probe through the passage, under
        # probe_detour_factor), found wall there, then went round outside the room, and
        # the goal timed out.
        blocked_at, self._pending_blocked_at = self._pending_blocked_at, None
        keep = keep or (not self.probing and reason == 'path_blocked'
                        and blocked_at is not None and self.pose is not None
                        and math.dist(blocked_at, self.pose[:2]) <= self.config.probe_commit_m)
        # the crossing of a probe the map or a deviation interrupted before its look:
        # a new probe plan through it again is the same probe, not one more
        unlooked = (self._probe_crossing if self.probing and reason not in PROBE_LOOKED
                    else None)
        try:
            r = self.plan(now=now, allow_probe=allow_probe, detour_factor=1.0 if keep else None)
        except Unreachable as err:
            self.state, self.reason = UNREACHABLE, err.reason
            self.path = None
            self.probing = False
            if err.reason == 'no_path' and self.probes and not allow_probe:
                notes.append(f'the {self.config.max_probes} probes allowed per goal are '
                             'used up')
            return Update(self.status_line(), EMPTY_PATH, f'{what} failed: {err}'
                          + ''.join(f'; {n}' for n in notes), True)
        self.state, self.reason = PLANNED, ''
        self.probing = r.probe
        if r.probe:
            strict = (f'a detour costing {r.detour_cost:.1f}' if r.detour_cost
                      else 'no_path')
            if self._same_crossing(unlooked):
                # max_replans bounds these, as any retry: the map moving under a probe
                # path as the robot drives along a wall used up all six probes of a
                # bench-motion goal on two crossings, four plans through one of them
                notes.append(f'strict plan: {strict}; probe {self.probes}/'
                             f'{self.config.max_probes} again, through the crossing not '
                             'yet looked at')
            else:
                self.probes += 1
                self._probe_replans += bool(reason) and not exploring  # max_probes bounds it
                notes.append(f'strict plan: {strict}; probe {self.probes}/'
                             f'{self.config.max_probes} across believed-occupied cells')
        if r.start_snap_m:
            notes.append(f'start in the inflated zone: searching from a passable cell '
                         f'{r.start_snap_m:.2f} m away')
        if r.goal_snap_m:
            notes.append(f'goal cell impassable: moved {r.goal_snap_m:.2f} m to '
                         f'{_xy(r.poses[-1, :2])}')
        message = (f'{what}: {len(r.poses)} poses, {r.length_m:.2f} m, '
                   f'{r.plan_time_ms:.0f} ms' + ''.join(f'; {n}' for n in notes))
        return Update(self.status_line(), r.poses, message, bool(notes))

    def _strict_while_probing(self, now: float) -> Update | None:
        """A new map while probing: the strict plan, published if it works now (the
        robot looked and the map opened) and costs less than the probe plan (a detour
        dearer than probe_detour_factor times the probe plan made the probe; one between
        the two keeps it: no flapping), unless the robot is within probe_commit_m of the
        middle of the probe's crossing and the strict plan goes elsewhere (``_elsewhere``:
        the look at the crossing is not done); else None and the probe path stays."""
        try:
            r, _ = self._search(None, now, allow_probe=False)
        except Unreachable:
            return None
        if r.cost >= self.last_result.cost:
            return None                 # a detour dearer than looking at the wall
        if self._looking_at_crossing() and self._elsewhere(r):
            return None                 # looking from close range: let the look end
        self._commit(r, [])
        self.probing = False
        self.replans += 1
        self.last_replan_reason = 'probe_opened'
        self._last_plan_t = now
        self._pending = None            # whatever the probe path was waiting for
        self._announce = False
        self._line_at_plan = self._controller_line
        return Update(self.status_line(), r.poses,
                      f'replan (probe_opened): the map opened the way, strict plan of '
                      f'{len(r.poses)} poses, {r.length_m:.2f} m, {r.plan_time_ms:.0f} ms')

    def _same_crossing(self, before) -> bool:
        """Does the new probe plan cross where ``before`` (an earlier probe's crossing
        cells, or None) did: their middles within a throat's width (2 (radius + margin
        + THROAT_SLACK_M)) of each other?"""
        now = self._probe_crossing
        if before is None or now is None or not len(before) or not len(now):
            return False
        return math.dist(before.mean(axis=0), now.mean(axis=0)) <= self._gap_width_m()

    def _gap_width_m(self) -> float:
        """The widest gap find_throats calls a throat: points this near belong to one."""
        return 2.0 * (self.config.cspace.inflation_radius_m + THROAT_SLACK_M)

    def _looking_at_crossing(self) -> bool:
        """Is the robot within probe_commit_m of the middle of the probe's crossing?"""
        crossing = self._probe_crossing
        if crossing is None or not len(crossing) or self.pose is None:
            return False
        return math.dist(crossing.mean(axis=0), self.pose[:2]) <= self.config.probe_commit_m

    def _elsewhere(self, r: PlanResult) -> bool:
        """Does the strict plan ``r`` go elsewhere than through the crossing the robot
        looks at (or one beside it): through cells that were impassable when the probe
        was planned and lie farther than probe_commit_m from the robot (a stretch of
        wall the map has cleared since), or as a detour (``_is_detour``)?"""
        cost, geo = self._probe_strict
        dense = densify(r.poses[:, :2], geo.resolution)
        opened = ~np.isfinite(values_at(cost, geo, dense, outside=0.0))   # off it: no
        far = np.hypot(*(dense - self.pose[:2]).T) > self.config.probe_commit_m
        return bool((opened & far).any()) or self._is_detour(r)

    def _is_detour(self, r: PlanResult) -> bool:
        """Is the strict plan ``r`` longer than the rest of the probe path (from the
        robot on) by more than probe_commit_m: a way round through a stretch elsewhere,
        not through the crossing the robot looks at (or one beside it)?"""
        pts = self.path[:, :2]
        _, i = _distance_to_polyline(pts, self.pose[:2])
        rest = np.vstack([self.pose[:2], pts[i + 1:]])
        remaining = float(np.hypot(*np.diff(rest, axis=0).T).sum()) if len(rest) > 1 else 0.0
        return r.length_m > remaining + self.config.probe_commit_m

    def _mark_probe(self, now: float) -> str:
        """The controller held the robot in front of the probe path's believed-occupied
        cells: mark the first of them ahead of the robot (a probe mark) so that the next
        probe crosses elsewhere; not where they lie beyond probe_mark_reach_m, nor on a
        jamb beside an earlier mark of the goal with the line between open (module
        docstring, step 3). Returns a note for the log."""
        point, on_line = self._probe_target(now)
        if point is None:               # (also when there is no pose)
            return 'probe looked at, but no believed-occupied cell lies ahead: no probe mark'
        reach = math.dist(point, self.pose[:2])
        if reach > self.config.probe_mark_reach_m:
            # stopped short of the crossing (by a wall the map found on the way, or a
            # contact): its sonars looked at something else. A bench-motion mark 2.05 m
            # ahead sat in the passage's middle and closed it for the goal (timeout)
            return (f'the robot stopped {reach:.2f} m before the probe\'s believed-occupied '
                    f'cells, farther than probe_mark_reach_m: no probe mark')
        # marks sit on cell centres: the two jambs of bench-motion's passage, nine cells
        # apart, came out 0.45000000000000007 m against a pair of 0.45 (dbc0b30)
        pair = self._gap_width_m() + 1e-6
        if not on_line and any(math.dist(point, m) <= pair for m in self._probe_marks):
            # the line through a gap is open and a jamb holds the robot, beside a mark
            # made at this gap before: the map narrowed the gap at its edges, which the
            # front cone cannot see from the mouth. A mark on the second jamb closed
            # the passage for the goal (five bench-motion timeouts); looking on, from
            # where the last mark moved the next probe, is what opened it in the runs
            # that crossed
            return ('a jamb beside an earlier probe mark holds the robot, the line through '
                    'the gap open: no second mark there, looking on')
        self._probe_marks.append(point)
        self._probe_cache_key = self._probe_cache = None
        return (f'probe mark {len(self._probe_marks)} at {_xy(point)}, {reach:.2f} m ahead '
                'of the robot (still believed occupied after looking)')

    def _probe_target(self, now: float) -> tuple:
        """(point, on_line): the first cell along the rest of the probe path (from the
        robot on) that the map holds occupied (on_line True); failing that (the cells on
        the line reopened, but a jamb beside it still stops the robot) the occupied cell
        nearest to the first path cell the map's inflation closes (False). (None, False)
        when the path ahead crosses neither."""
        if self.path is None or self.pose is None or self._occupancy is None:
            return None, False
        robot = self.pose[:2]
        cspace, _ = self._cspace((robot, self.goal), now)
        occ = self._cache_occ
        geo = cspace.geometry
        h, w = cspace.shape
        occupied = occ >= self.config.cspace.occupied_threshold
        cells = [(cy, cx) for cy, cx in self._cells_ahead(geo, robot)
                 if 0 <= cy < h and 0 <= cx < w]
        for x, y in self._probe_marks:         # looked at already
            region = _disc(occupied.shape, geo, x, y, self.config.probe_mark_radius_m)
            if region is not None:
                sl, disc = region
                occupied[sl][disc] = False
        for c in cells:
            if occupied[c]:
                return geo.cell_to_world(*c), True
        radius = self.config.cspace.inflation_radius_m
        for c in cells:
            if cspace.best_clearance_m[c] >= radius - 1e-9:
                continue
            n = math.ceil(radius / geo.resolution) + 1
            y0, y1 = max(c[0] - n, 0), min(c[0] + n + 1, h)
            x0, x1 = max(c[1] - n, 0), min(c[1] + n + 1, w)
            yy, xx = np.nonzero(occupied[y0:y1, x0:x1])
            if len(yy):
                k = int(np.argmin(np.hypot(yy + y0 - c[0], xx + x0 - c[1])))
                return geo.cell_to_world(int(yy[k] + y0), int(xx[k] + x0)), False
        return None, False

    def _probe_grid(self, points, now: float) -> tuple[np.ndarray, np.ndarray]:
        """The relaxed cost grid of a probe plan on the planning grid of ``points``, and
        its 4-connected labels: the strict cost grid in which the cells that only the
        map's occupied cells and their inflation close are passable, at probe_cost per
        cell length on an occupied cell falling with the clearance (the best of
        the cell's quarter points, as inflate decides passability) to the dearest
        passable floor at the inflation boundary.
        Not relaxed: the zones of collision marks and of probe marks (the cells within
        probe_mark_radius_m of a mark that the map still holds occupied, grown by radius
        + margin like any obstacle, so that no later probe is stopped by a cell already
        looked at, while a gap that reopened beside a mark stays open to probes) and,
        with unknown_cost inf, unknown cells. Passable floor stays as it is. Cached like
        the strict grid."""
        cspace, _ = self._cspace(points, now)
        key = (self._cache_key, len(self._probe_marks))
        if key == self._probe_cache_key and self._probe_cache is not None:
            return self._probe_cache
        cfg = self.config
        c = cfg.cspace
        geo = cspace.geometry
        occ = self._cache_occ
        cost = cspace.cost.copy()
        zone = ~np.isfinite(cost) & (cspace.best_clearance_m < c.inflation_radius_m - 1e-9)
        if not math.isfinite(c.unknown_cost):
            zone &= ~uncertain(occ, c)
        hard = np.zeros(occ.shape, dtype=np.int8)
        self._draw_marks(hard, geo)
        occupied = occ >= c.occupied_threshold
        for x, y in self._probe_marks:
            region = _disc(hard.shape, geo, x, y, cfg.probe_mark_radius_m)
            if region is not None:
                sl, disc = region
                hard[sl][disc & occupied[sl]] = OCCUPIED   # confirmed while still occupied
        if hard.any():
            zone &= inflate(hard, geo, c).passable
        # probe_cost on the believed-occupied cells, falling with the clearance to the
        # dearest floor at the inflation boundary: a wall costs the same along its length
        # (crossed perpendicular), a gap the mapper has partly reopened (its middle no
        # longer occupied, only the jambs' inflation closing it) is cheaper. Falling as
        # depth^probe_depth_power: a crossing at depth d asks the map's walls to stand
        # d (radius + margin) nearer than it puts them, and for an error of the wall's
        # place that is about Gaussian, -log P grows as d^2. A passage whose arcs the
        # sonar cone grew by 3 cm a side (d ~ 0.2) then costs little more than floor,
        # a 3 cm slot in a wall (d ~ 0.8) most of probe_cost (linear: 0.2 and 0.8 of it;
        # in a bench-motion run the passage's probe then cost enough that an 8.5 m strict
        # detour through the unknown outside the room stayed under probe_detour_factor)
        edge = _dearest_floor(c)
        depth = np.clip(1.0 - cspace.best_clearance_m[zone] / c.inflation_radius_m, 0.0, 1.0)
        cost[zone] = edge + (cfg.probe_cost - edge) * depth ** cfg.probe_depth_power
        labels, _ = ndimage.label(np.isfinite(cost))
        self._probe_cache_key, self._probe_cache = key, (cost, labels)
        return self._probe_cache

    def _smooth_probe(self, path, cost: np.ndarray, cspace: ConfigurationSpace) -> np.ndarray:
        """smooth_path for a probe path, stretch by stretch: the runs on passable floor
        and the runs across believed-occupied cells (impassable in the strict grid) are
        shortened separately, so the crossing stays where and as A* made it (a shortcut
        from the floor before the wall to the floor beyond would be allowed to cross the
        wall obliquely, elsewhere). The floor stretches meet the crossing along its own
        line for PROBE_LEAD_M where the floor allows (``_lead``): the robot enters and
        leaves straight. Why: a floor stretch shortened to the crossing's first cell
        turned onto it there, at the inflation's edge, and the position controller,
        turning while it drives, entered motion_passages' passage at 33 degrees; 0.43 m
        crossed at that angle leaves 1.5 cm a side, and its rim passed the jamb's corner
        at 8 mm (bench-motion, seed 1's first goal, at 1f49a3c). Corner points (n, 2)."""
        strict = cspace.cost
        cells = [(int(c[0]), int(c[1])) for c in path]
        runs = []
        for c in cells:
            crossing = not math.isfinite(strict[c])
            if runs and runs[-1][0] == crossing:
                runs[-1][1].append(c)
            else:
                runs.append((crossing, [c]))
        n = max(1, round(PROBE_LEAD_M / cspace.geometry.resolution))
        corners = []
        for k, (crossing, run) in enumerate(runs):
            if not crossing:
                run = list(run)
                if k + 1 < len(runs):       # the floor before a crossing: end on its line
                    ahead = runs[k + 1][1]
                    lead = _lead(ahead[0], ahead[-1], n, run[-1], strict, cost)
                    if lead is not None:
                        run.append(lead)
                if k > 0:                   # ... and after one: start on its line
                    behind = runs[k - 1][1]
                    lead = _lead(behind[-1], behind[0], n, run[0], strict, cost)
                    if lead is not None:
                        run.insert(0, lead)
            corners.extend(shortcut(run, cost))
        return cells_to_points(corners, cspace.geometry)

    def _prune_marks(self, now: float) -> None:
        cfg = self.config
        keep = [m for m in self._marks
                if m.goal == self._goal_seq or 0.0 <= now - m.t <= cfg.mark_lifetime_s]
        if cfg.mark_lifetime_s == 0.0:
            keep = [m for m in keep if m.goal == self._goal_seq]
        keep = keep[-cfg.max_marks:] if cfg.max_marks else []
        if len(keep) != len(self._marks):
            self._marks = keep
            self._marks_version += 1

    def _window(self, points) -> tuple[GridGeometry, tuple[int, int, int, int]]:
        """The planning grid: the map's lattice over the map and the points with the
        margin, capped at max_grid_m. Returns its geometry and (y0, y1, x0, x1) in map
        cells (may extend beyond the map)."""
        cfg = self.config
        geo = self._geometry
        res = geo.resolution
        h, w = self._occupancy.shape
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        pad = cfg.pad_margin_m
        need_x = (math.floor((pts[:, 0].min() - pad - geo.origin_x) / res),
                  math.floor((pts[:, 0].max() + pad - geo.origin_x) / res) + 1)
        need_y = (math.floor((pts[:, 1].min() - pad - geo.origin_y) / res),
                  math.floor((pts[:, 1].max() + pad - geo.origin_y) / res) + 1)
        n_max = max(1, math.floor(cfg.max_grid_m / res + 1e-9))
        spans = []
        for (lo_need, hi_need), size in ((need_y, h), (need_x, w)):
            if hi_need - lo_need > n_max:
                raise Unreachable('goal_outside', f'start and goal lie more than '
                                  f'{cfg.max_grid_m - 2 * pad:.1f} m apart (max_grid_m)')
            # whole blocks of cells: a robot that moved a little keeps the same window,
            # so the cached configuration space serves the next check or plan too
            q_lo = lo_need // WINDOW_STEP * WINDOW_STEP
            q_hi = -(-hi_need // WINDOW_STEP) * WINDOW_STEP
            if q_hi - q_lo <= n_max:
                lo_need, hi_need = q_lo, q_hi
            lo, hi = min(lo_need, 0), max(hi_need, size)
            if hi - lo > n_max:         # crop the map to n_max cells round start and goal
                lo = (lo_need + hi_need) // 2 - n_max // 2
                lo = max(min(lo, hi - n_max), min(lo_need, 0))
                lo = max(min(lo, lo_need), hi_need - n_max)
                hi = lo + n_max
            spans.append((lo, hi))
        (y0, y1), (x0, x1) = spans
        window = GridGeometry(res, geo.origin_x + x0 * res, geo.origin_y + y0 * res)
        return window, (y0, y1, x0, x1)

    def _cspace(self, points, now: float) -> tuple[ConfigurationSpace, np.ndarray]:
        """Padded, marked, inflated planning grid and its 4-connected labels (cached
        until the map, the marks or the window change)."""
        self._prune_marks(now)
        geometry, (y0, y1, x0, x1) = self._window(points)
        key = (self.maps, self._marks_version, y0, y1, x0, x1)
        if key == self._cache_key and self._cache is not None:
            return self._cache
        h, w = self._occupancy.shape
        occ = np.full((y1 - y0, x1 - x0), UNKNOWN, dtype=np.int8)
        sy0, sy1, sx0, sx1 = max(y0, 0), min(y1, h), max(x0, 0), min(x1, w)
        if sy1 > sy0 and sx1 > sx0:
            occ[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = self._occupancy[sy0:sy1, sx0:sx1]
        self._draw_marks(occ, geometry)
        cspace = inflate(occ, geometry, self.config.cspace)
        labels, _ = ndimage.label(cspace.passable)      # 4-connected by default
        self._cache_key, self._cache, self._cache_occ = key, (cspace, labels), occ
        return self._cache

    def _draw_marks(self, occ: np.ndarray, geo: GridGeometry) -> None:
        for m in self._marks:
            region = _disc(occ.shape, geo, m.x, m.y, self.config.mark_radius_m)
            if region is not None:
                sl, disc = region
                occ[sl][disc] = OCCUPIED

    def _snap_start(self, cspace, start, cell):
        """Nearest passable cell to the start within start_snap_m that a straight line
        from the start reaches without crossing an occupied cell (other than those under
        the inner half of the robot's body), and that, once out of the inflated zone,
        stays out (a line through a grid corner touches both side cells, and one of
        them back in the zone would block the path on the next map); None if there is
        none. The nearest
        passable cell alone may lie across a line of drop marks: the cliff sensors of a
        robot creeping at a hole mark a bar on each side of it, and the way out is back
        between them, not over one. Cells within half the radius of the robot's centre
        hold nothing the robot is not standing on: a mark there is the estimate's error
        (bench-motion living_room: drop marks made while the robot backed off the hole's
        edge lay 2-5 cm behind its estimated centre, and every line out crossed one).
        Nor do the cells of the robot's own track (its last TRACK_POINTS poses, a point
        every TRACK_STEP_M): its centre went there, so they are floor, and the way it
        came is a way out. In a bench-motion run (1f49a3c, living_room) the robot tipped
        onto its front caster at the hole's edge, the fast filter took the tilt for a
        deceleration and the estimate swung 0.25 m back and forth for a second; the drop
        marks of that second ringed the robot 0.25 m wide, and the next goal ended
        start_blocked at once."""
        occupied = cspace.clearance_m <= 0.0
        geo = cspace.geometry
        body = 0.5 * cspace.config.robot_radius_m
        trodden = {geo.world_to_cell(x, y) for x, y in self._track}
        passable = cspace.passable
        for snapped in _passable_near(cspace, start, cell, self.config.start_snap_m):
            line = segment_cells(cell, snapped)[1:]
            if any(occupied[c] and c not in trodden
                   and math.dist(geo.cell_to_world(*c), start) > body for c in line):
                continue
            out = [bool(passable[c]) for c in line]
            if False in out[out.index(True):]:
                continue                # out of the zone and back in (a grid corner's
            return snapped              # side cell): path_blocked on the next map
        return None

    def _snap_goal(self, cspace, labels, goal, cell, component):
        """Nearest passable cell to the goal point within goal_snap_m that a straight
        line from the goal reaches without crossing an occupied cell, preferring the
        start's region; None if there is none.

        The line test is what tells "too close to a wall" (the goal moves off it) from
        "inside an obstacle": a goal in a pillar, a sofa or a wall's own cells is
        blocked, not moved through the obstacle's rim to the floor beside it."""
        occupied = cspace.clearance_m <= 0.0
        if occupied[cell]:
            return None
        nearby = _passable_near(cspace, goal, cell, self.config.goal_snap_m)
        for candidates in ([c for c in nearby if labels[c] == component], nearby):
            for snapped in candidates:
                if not any(occupied[c] for c in segment_cells(cell, snapped)):
                    return snapped
        return None

    def _cells_ahead(self, geo: GridGeometry, robot) -> list[tuple[int, int]]:
        """The cells the rest of the path crosses, from the robot's position on."""
        pts = self.path[:, :2]
        _, i = _distance_to_polyline(pts, robot)
        rest = [tuple(robot)] + [tuple(p) for p in pts[i + 1:]]
        if len(rest) == 1:
            rest.append(tuple(pts[-1]))
        cells = [geo.world_to_cell(*rest[0])]
        for a, b in itertools.pairwise(rest):
            cells.extend(segment_cells(geo.world_to_cell(*a), geo.world_to_cell(*b))[1:])
        return cells

    def _path_blocked(self, cspace: ConfigurationSpace,
                      crossing=None) -> tuple[float, float] | None:
        """Where (x, y) the rest of the path, from the robot on, first crosses an
        impassable cell, or None. The
        leading impassable cells within start_snap_m of the robot are excused when the
        robot itself stands in one (it is backing out of the inflated zone), and so are,
        for a probe path, the cells within PROBE_CROSSING_TOL_M of the believed-occupied
        cells it was planned across (``crossing``, (k, 2) points: the mapper may thicken
        the wall a cell or two while the robot looks at it). Cells closed only by the
        last ``path_hysteresis_m`` of the margin (the robot's body still fits) do not
        block a path planned through them: a passage the map has just opened flickers
        by a cell from map to map, and replanning on each flicker sends the robot away
        from it."""
        geo = cspace.geometry
        cost = cspace.cost
        h, w = cost.shape
        still_fits = cspace.config.inflation_radius_m - self.config.path_hysteresis_m - 1e-9
        robot = self.pose[:2]
        cells = self._cells_ahead(geo, robot)
        escaping = True
        for cy, cx in cells:
            if not (0 <= cy < h and 0 <= cx < w):
                escaping = False
                continue                # beyond the map: unknown, nothing new there
            if math.isfinite(cost[cy, cx]) or (cspace.best_clearance_m[cy, cx] >= still_fits
                                               and self._closed_by_margin_only(cy, cx)):
                escaping = False
                continue
            centre = geo.cell_to_world(cy, cx)
            if escaping and math.dist(centre, robot) <= self.config.start_snap_m:
                continue
            if crossing is not None and len(crossing) and \
                    np.hypot(*(crossing - centre).T).min() <= PROBE_CROSSING_TOL_M:
                continue
            return centre
        return None

    def _closed_by_margin_only(self, cy: int, cx: int) -> bool:
        """Is a cell of the cached planning grid that its clearance leaves passable
        closed by nothing else (an unknown cell with unknown_cost inf is)?"""
        c = self.config.cspace
        return math.isfinite(c.unknown_cost) or not uncertain(self._cache_occ[cy, cx], c)


def _lead(edge, far, n: int, floor_end, strict: np.ndarray, cost: np.ndarray):
    """The cell up to n cells from a crossing's edge cell ``edge``, on the line from its
    other end ``far`` through ``edge`` (away from the wall), from which the straight
    segment to ``edge`` crosses only passable floor (``strict`` finite) and which the
    floor stretch's end ``floor_end`` sees (line of sight on the probe grid ``cost``);
    None when no such cell, or the crossing is a single cell (no line)."""
    dy, dx = edge[0] - far[0], edge[1] - far[1]
    norm = math.hypot(dy, dx)
    if norm == 0.0:
        return None
    h, w = strict.shape
    for k in range(n, 0, -1):
        cell = (round(edge[0] + dy / norm * k), round(edge[1] + dx / norm * k))
        if cell == tuple(edge) or not (0 <= cell[0] < h and 0 <= cell[1] < w):
            continue
        floor = all(0 <= c[0] < h and 0 <= c[1] < w and math.isfinite(strict[c])
                    for c in segment_cells(cell, edge)[:-1])
        if floor and line_of_sight(cost, floor_end, cell):
            return cell
    return None


def _disc(shape, geo: GridGeometry, x: float, y: float, r: float):
    """The cells whose centres lie within r of (x, y), and the cell holding the point
    itself always, as (slices, boolean mask over them); None outside the grid."""
    res = geo.resolution
    h, w = shape
    n = math.ceil(r / res) + 1
    cy, cx = geo.world_to_cell(x, y)
    y0, y1, x0, x1 = max(cy - n, 0), min(cy + n + 1, h), max(cx - n, 0), min(cx + n + 1, w)
    if y1 <= y0 or x1 <= x0:
        return None
    yy, xx = np.mgrid[y0:y1, x0:x1]
    disc = np.hypot(geo.origin_x + (xx + 0.5) * res - x,
                    geo.origin_y + (yy + 0.5) * res - y) <= r
    if y0 <= cy < y1 and x0 <= cx < x1:
        disc[cy - y0, cx - x0] = True
    return (slice(y0, y1), slice(x0, x1)), disc


def _passable_near(cspace: ConfigurationSpace, point, cell, radius: float):
    """The passable cells whose centres lie within ``radius`` of ``point`` (searched in
    a window round ``cell``), nearest first."""
    geo = cspace.geometry
    res = geo.resolution
    h, w = cspace.shape
    n = math.ceil(radius / res) + 1
    y0, y1 = max(cell[0] - n, 0), min(cell[0] + n + 1, h)
    x0, x1 = max(cell[1] - n, 0), min(cell[1] + n + 1, w)
    yy, xx = np.mgrid[y0:y1, x0:x1]
    d = np.hypot(geo.origin_x + (xx + 0.5) * res - point[0],
                 geo.origin_y + (yy + 0.5) * res - point[1])
    ok = cspace.passable[y0:y1, x0:x1] & (d <= radius + 1e-9)
    out = []
    # stable: equally near cells in raster order on every CPU (the default kind does
    # not fix the order of ties, and numpy runs it on the CPU's own SIMD kernels)
    for k in np.argsort(np.where(ok, d, np.inf), axis=None, kind='stable'):
        iy, ix = np.unravel_index(k, d.shape)
        if not ok[iy, ix]:
            break
        out.append((int(iy + y0), int(ix + x0)))
    return out


def _xy(p) -> str:
    return f'({p[0]:.3f}, {p[1]:.3f})'


CONFIG_FIELDS = tuple(f.name for f in fields(PlannerConfig) if f.name != 'cspace')
