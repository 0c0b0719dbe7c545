"""From an A* cell path to waypoints the position controller can follow.

An 8-connected path zig-zags in 45 degree steps; the robot drives straight lines
between waypoints, so the path is first shortened by line of sight ("string pulling"):
a run of cells is replaced by the straight segment between its ends whenever that
segment crosses no impassable cell. The segment is traced as a supercover (every cell
it touches, both neighbours where it passes exactly through a grid corner), so a
shortcut never grazes an obstacle the 8-connected search itself would not have let
the robot cut. A shortcut may also not cross a cell dearer than the dearest cell of
the stretch it replaces: A* went round an unknown patch or along a wall's soft cost
for a reason, and pulling the string must not undo that. ``straight_through_throats``
then takes the path through a passage not much wider than the robot on the passage's
axis, through its middle (the string pulled it across obliquely and off the middle).
Finally ``densify`` places waypoints at most ``spacing_m`` apart for a controller that
advances waypoint by waypoint.
"""
from __future__ import annotations

import itertools
import math

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .config_space import GridGeometry, PlanningConfigError, check_cost_grid

THROAT_SLACK_M = 0.04       # a throat: the path within radius + margin + this of obstacles
                            # on both sides (find_throats; the planner and the controller)
MOUTH_AXIS_TOLERANCE_M = 0.02   # a path from a throat's mouth: this near the axis, straight on;
MOUTH_BESIDE_MAX_M = 0.05       # up to this beside it, back to the lead point; farther, as it is


def segment_cells(a, b) -> list[tuple[int, int]]:
    """Cells (iy, ix) touched by the segment between the centres of cells a and b, in
    order from a to b (a supercover: both side cells where it crosses a grid corner)."""
    y, x = int(a[0]), int(a[1])
    y1, x1 = int(b[0]), int(b[1])
    ny, nx = abs(y1 - y), abs(x1 - x)
    sy = 1 if y1 > y else -1
    sx = 1 if x1 > x else -1
    cells = [(y, x)]
    iy = ix = 0
    while iy < ny or ix < nx:
        # the ix-th vertical grid line is crossed at t = (0.5 + ix) / nx, the iy-th
        # horizontal one at (0.5 + iy) / ny: compare without dividing
        if ix == nx:
            d = 1
        elif iy == ny:
            d = -1
        else:
            d = (1 + 2 * ix) * ny - (1 + 2 * iy) * nx
        if d == 0:                              # exactly through a grid corner
            cells.append((y + sy, x))
            cells.append((y, x + sx))
            y += sy
            x += sx
            iy += 1
            ix += 1
        elif d < 0:
            x += sx
            ix += 1
        else:
            y += sy
            iy += 1
        cells.append((y, x))
    return cells


def line_of_sight(cost_grid, a, b, max_cost: float = math.inf) -> bool:
    """True when the segment between cell centres a and b touches only cells inside the
    grid whose cost is finite and <= max_cost."""
    cost = np.asarray(cost_grid)
    h, w = cost.shape
    for y, x in segment_cells(a, b):
        if not (0 <= y < h and 0 <= x < w):
            return False
        c = cost[y, x]
        if not (c <= max_cost and c < math.inf):
            return False
    return True


def _check_path(path, shape) -> list[tuple[int, int]]:
    cells = [(int(c[0]), int(c[1])) for c in path]
    if not cells:
        raise PlanningConfigError('path is empty')
    for y, x in cells:
        if not (0 <= y < shape[0] and 0 <= x < shape[1]):
            raise PlanningConfigError(f'path cell {(y, x)} lies outside the {shape} grid')
    return cells


def shortcut(path, cost_grid, respect_cost: bool = True) -> list[tuple[int, int]]:
    """The path's cells reduced to the corners of a line-of-sight-shortened path.

    From each kept cell the next kept cell is the farthest one (found by doubling the
    look-ahead, then bisecting) whose straight segment passes the line-of-sight test;
    with ``respect_cost`` the test also bounds the cost of the crossed cells by the
    dearest cell of the replaced stretch. Start and goal are always kept.
    """
    cost = check_cost_grid(cost_grid)
    cells = _check_path(path, cost.shape)
    n = len(cells)
    if n <= 2:
        return cells
    along = np.array([cost[c] for c in cells])
    if not np.isfinite(along).all():
        raise PlanningConfigError('path crosses an impassable cell: nothing to smooth safely')
    out = [cells[0]]
    i = 0

    def visible(j):
        limit = along[i:j + 1].max() if respect_cost else math.inf
        return line_of_sight(cost, cells[i], cells[j], limit)

    while i < n - 1:
        good = i + 1                    # the next cell is always reachable
        step = 1
        bad = None
        while True:
            j = min(good + step, n - 1)
            if j == good:
                break
            if visible(j):
                good = j
                step *= 2
                if good == n - 1:
                    break
            else:
                bad = j
                break
        if bad is not None:             # bisect between the last visible and the first not
            lo, hi = good, bad
            while hi - lo > 1:
                mid = (lo + hi) // 2
                if visible(mid):
                    lo = mid
                else:
                    hi = mid
            good = lo
        out.append(cells[good])
        i = good
    return out


def cells_to_points(path, geometry: GridGeometry) -> np.ndarray:
    """Cell centres in the odom frame, shape (n, 2) as (x, y)."""
    if not isinstance(geometry, GridGeometry):
        raise PlanningConfigError(f'geometry must be a GridGeometry, got {type(geometry).__name__}')
    return np.array([geometry.cell_to_world(int(c[0]), int(c[1])) for c in path],
                    dtype=float).reshape(-1, 2)


def densify(points, spacing_m: float) -> np.ndarray:
    """Waypoints along the polyline at most ``spacing_m`` apart: every segment split into
    equal pieces, so corners are kept exactly. Shape (m, 2)."""
    if isinstance(spacing_m, bool) or not isinstance(spacing_m, (int, float)) \
            or not math.isfinite(spacing_m) or spacing_m <= 0:
        raise PlanningConfigError(f'spacing_m must be finite and > 0, got {spacing_m!r}')
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) == 0:
        raise PlanningConfigError(f'points must have shape (n, 2), got {pts.shape}')
    if not np.isfinite(pts).all():
        raise PlanningConfigError('points hold NaN or inf')
    out = [pts[0]]
    for a, b in itertools.pairwise(pts):
        length = float(np.hypot(*(b - a)))
        if length == 0.0:
            continue
        pieces = max(1, math.ceil(length / spacing_m - 1e-9))
        for k in range(1, pieces + 1):
            out.append(a + (b - a) * (k / pieces))
    return np.array(out)


def smooth_path(path, cost_grid, geometry: GridGeometry, spacing_m: float | None = 0.25,
                respect_cost: bool = True) -> np.ndarray:
    """shortcut + cells_to_points + (optionally) densify: the waypoints (n, 2) in metres.
    Default spacing 0.25 m, under the robot's diameter, so consecutive waypoints never
    skip round a corner the shortened path does not."""
    corners = shortcut(path, cost_grid, respect_cost)
    points = cells_to_points(corners, geometry)
    return points if spacing_m is None else densify(points, spacing_m)


@dataclass(frozen=True)
class Throat:
    """A passage not much wider than the robot that a path threads: ``centre`` halfway
    between its two jambs, ``axis`` the unit vector across it (perpendicular to the
    line of the jambs, ``_wall_line``, pointing the way the path goes), ``half_width_m``
    half the gap between the jambs' faces on the map; ``span`` the first and last index
    of the densified path's points in it (``find_throats``); ``thickness_m`` the jambs' depth
    along the axis on the map (their cells within a cell of the nearest)."""

    centre: tuple
    axis: tuple
    half_width_m: float
    span: tuple
    thickness_m: float = 0.1


def axis_frame(throat: Throat, x: float, y: float, theta: float) -> tuple:
    """(along, across, psi): a pose in the throat's frame, x along the axis from the
    middle, y to the left of it, psi the heading relative to the axis."""
    cx, cy = throat.centre
    ux, uy = throat.axis
    dx, dy = x - cx, y - cy
    return (dx * ux + dy * uy, -dx * uy + dy * ux,
            math.remainder(theta - math.atan2(uy, ux), math.tau))


def find_throats(points, occupied, geometry: GridGeometry, reach_m: float,
                 clearance_m=None) -> tuple:
    """(dense, throats): the polyline densified to half a cell and the
    throats it threads, in path order. A throat is a stretch where the path passes
    closer than ``reach_m`` to occupied cells with occupied cells on both sides no
    farther apart than twice that; its jambs are each the mean of the cells within a
    cell of the nearest (a wall two cells thick would tilt the axis if the nearest
    cell alone stood for it). ``clearance_m``, the configuration space's grid of that
    name (cell centre to the nearest occupied centre), if given, skips the search
    where no point of the path can be in a throat: most paths have none."""
    pts = np.asarray(points, dtype=float)
    occ = np.asarray(occupied, dtype=bool)
    res = geometry.resolution
    dense = densify(pts, res / 2.0) if len(pts) >= 2 else pts
    if len(pts) < 2 or not occ.any():
        return dense, ()
    if clearance_m is not None:
        # a point lies within res / sqrt(2) of its cell's centre, and clearance is taken
        # to the occupied cell's face (half a cell nearer than its centre)
        near = values_at(clearance_m, geometry, dense) - res * (math.sqrt(0.5) + 0.5)
        if not (near < reach_m).any():
            return dense, ()
    iy, ix = np.nonzero(occ)
    cells = np.column_stack([geometry.origin_x + (ix + 0.5) * res,
                             geometry.origin_y + (iy + 0.5) * res])
    tree = cKDTree(cells)
    clear = tree.query(dense)[0] - res / 2.0
    narrow = np.flatnonzero(clear < reach_m)
    throats = []
    for group in np.split(narrow, np.flatnonzero(np.diff(narrow) > 1) + 1):
        if len(group):
            throat = _throat(dense, group, tree, cells, res, reach_m)
            if throat is not None:
                throats.append(throat)
    return dense, tuple(throats)


def _throat(dense, group, tree, cells, res, reach) -> Throat | None:
    k = int(group[len(group) // 2])
    mid = dense[k]
    tangent = dense[min(k + 1, len(dense) - 1)] - dense[max(k - 1, 0)]
    if not np.hypot(*tangent):
        return None
    tangent = tangent / np.hypot(*tangent)
    near = cells[tree.query_ball_point(mid, 2.0 * reach + res)]
    if not len(near):
        return None
    side = (near - mid) @ np.array([-tangent[1], tangent[0]])
    if not ((side > 0).any() and (side < 0).any()):
        return None                         # one wall only: not a throat
    dist = np.hypot(*(near - mid).T)
    faces = []
    for mask in (side > 0, side < 0):
        d = dist[mask]
        faces.append(near[mask][d <= d.min() + 1.01 * res].mean(axis=0))
    left, right = faces
    across = left - right
    if np.hypot(*across) > 2.0 * (reach + res):
        return None                         # wider than a throat (the faces' cells)
    centre = (left + right) / 2.0
    line = _wall_line(near, across)
    axis = np.array([line[1], -line[0]])
    if axis @ tangent < 0:
        axis = -axis
    # the gap between the faces: the nearest cell on each side, across the path, less
    # the half cell by which each fills itself
    half = float((side[side > 0].min() - side[side < 0].max() - res) / 2.0)
    if half <= res:
        return None                         # no gap: a path across a wall (a probe's)
    pinch = _pinch(near, centre, axis, reach, res)
    if pinch is not None:
        centre, half, side = pinch
    jamb = near[np.abs(np.abs(side) - half - res / 2.0) <= 0.51 * res]
    deep = (jamb - centre) @ axis
    thickness = float(deep.max() - deep.min() + res) if len(jamb) else res
    return Throat(tuple(centre), tuple(axis), half, (int(group[0]), int(group[-1])),
                  thickness)


def _pinch(near, centre, axis, reach, res):
    """(centre, half, side) of a throat moved across its axis to the middle of its
    pinch: the nearest cells on either side of the axis among those within ``reach``
    of the middle along it, which a disc going along the axis passes. Where the
    jambs' faces are uneven (a cell mapped in front of one face) the mean of the
    faces' cells is not that middle, and a line along the axis through it leaves the
    disc less room at the pinch than the gap has: bench-motion, motion_passages seed
    0, a 0.35 m mapped gap (1 cm a side) whose faces' mean lay 1.2 cm south of its
    middle; the controller's check held the robot there five times and the goal timed
    out. ``side``: the cells' offsets across the axis from the new centre. None where
    either side has no such cell or the pinch leaves less than a cell."""
    left = np.array([-axis[1], axis[0]])
    rel = near - centre
    along, across = rel @ axis, rel @ left
    beside = np.abs(along) <= reach
    pos, neg = across[beside & (across > 0)], across[beside & (across < 0)]
    if not (len(pos) and len(neg)):
        return None
    gap_half = float((pos.min() - neg.max() - res) / 2.0)
    if gap_half <= res:
        return None
    shift = float((pos.min() + neg.max()) / 2.0)
    return centre + shift * left, gap_half, across - shift


def straight_through_throats(points, cost_grid, occupied, geometry: GridGeometry,
                             radius_m: float, throat_m: float = THROAT_SLACK_M,
                             lead_m=0.2, clearance_m=None) -> np.ndarray:
    """The polyline with every throat it threads (``find_throats``, within
    ``radius_m + throat_m``) crossed straight through its middle.

    There the path is replaced by three points: ``lead_m`` before the throat's middle
    on its axis, the middle, and ``lead_m`` beyond; the path is left and rejoined
    ``2 lead_m`` from the middle, so it turns onto the axis gently. ``lead_m`` may be a
    sequence of leads, tried in turn until one fits (the longest first: a longer
    straight approach is what lets the controller line up and its side sonars see
    both jambs, see crossing.py). Why: a disc
    crossing a wall's gap at an angle phi keeps from the jambs' corners only
    b cos(phi) - a sin(phi) (b the gap's half width, a the wall's half thickness): for
    the 0.43 m passage of bench-motion 5 cm a side straight, 2 cm at 20 degrees, which
    is where the string-pulled paths went; and a path the shortcut left off the middle
    gives away the rest. The new stretch is kept only if every cell it touches (sampled
    every quarter cell) is passable and no dearer than the dearest cell of the stretch it
    replaces, as for the shortcut; an end of the path nearer than ``2 lead_m`` to the
    middle (a replan near the throat) is joined straight to the axis if it lies beyond
    the lead; a start nearer than that but a cell or more before the middle (the robot
    held in the mouth) is joined straight to the middle if it is within
    ``MOUTH_AXIS_TOLERANCE_M`` of the axis, else, up to ``MOUTH_BESIDE_MAX_M`` beside it,
    to the lead point first (backing out to line up); any other throat with an end of
    the path in or at it (the goal there, the robot between the jambs) is left as it
    is. Points (n, 2) in, points out. ``clearance_m`` as for ``find_throats``."""
    pts = np.asarray(points, dtype=float)
    cost = check_cost_grid(cost_grid)
    leads = tuple(lead_m) if isinstance(lead_m, (tuple, list)) else (lead_m,)
    dense, throats = find_throats(pts, occupied, geometry, radius_m + throat_m, clearance_m)
    splices, last = [], -1
    for throat in throats:
        for lead in leads:
            splice = _splice(dense, throat, cost, geometry, lead)
            if splice is not None:
                break
        if splice is not None and splice[0] > last:
            splices.append(splice)
            last = splice[1]
    if not splices:
        return pts
    out, pos = [], 0
    for i, j, stretch in splices:
        out.extend(dense[pos:i])
        out.extend(stretch)
        pos = j + 1
    out.extend(dense[pos:])
    return _drop_collinear(np.array(out))


def _splice(dense, throat: Throat, cost, geometry, lead_m):
    """The stretch of straight_through_throats for one throat: (i, j, the points
    replacing dense[i..j]), or None where it does not fit."""
    res = geometry.resolution
    centre, axis = np.array(throat.centre), np.array(throat.axis)
    first, last = throat.span
    a, b = centre - lead_m * axis, centre + lead_m * axis
    to_centre = np.hypot(*(dense - centre).T)
    index = np.arange(len(dense))
    # join the path again twice the lead away: a gentle turn onto the axis, not a jog
    before = np.flatnonzero((to_centre >= 2.0 * lead_m) & (index < first))
    after = np.flatnonzero((to_centre >= 2.0 * lead_m) & (index > last))
    # nearer than that, the path's own end, if it lies beyond the lead (a replan
    # close to the throat still gets the straight approach from its start)
    approach = [a]
    along, across, _ = axis_frame(throat, *dense[0], 0.0)
    if not len(before) and first > 0 and to_centre[0] >= lead_m + res:
        before = np.array([0])
    elif not len(before) and along <= -res:
        # the path starts in the mouth, before the middle (a replan with the robot held
        # there). Left as it was, the shortcut's line stays wherever the robot stands,
        # off the middle by the estimate's and the map's few cm, and the controller's
        # footprint check holds it at the jamb (bench-motion: for 20 replans). On the
        # axis it goes straight on through the middle; beside it, back to the lead point
        # on the axis first, where the controller lines up (crossing.py); straight
        # from beside the axis to the middle, it entered at 10 degrees and touched
        if abs(across) <= MOUTH_BESIDE_MAX_M:
            # farther beside, the line-up's sideways step in the mouth (crossing.py: 3 cm
            # ahead of the robot) overshot, turning, and touched the jamb's corner in
            # the flank's blind spot (bench-motion, 9.4 cm beside the mapped axis)
            before = np.array([0])
        if abs(across) <= MOUTH_AXIS_TOLERANCE_M:
            approach = []
    if not len(after) and last < len(dense) - 1 and to_centre[-1] >= lead_m + res:
        after = np.array([len(dense) - 1])
    if not len(before) or not len(after):
        return None                         # the robot or the goal is in the throat
    i, j = int(before[-1]), int(after[0])
    replaced = values_at(cost, geometry, dense[i:j + 1])
    finite = replaced[np.isfinite(replaced)]
    limit = finite.max() if len(finite) else math.inf
    stretch = np.array([dense[i], *approach, centre, b, dense[j]])
    crossed = values_at(cost, geometry, densify(stretch, res / 4.0))
    if not (np.isfinite(crossed) & (crossed <= limit)).all():
        return None
    return i, j, stretch


WALL_ELONGATION = 3.0        # a throat's cells lie along one line (a doorway's wall) when
WALL_ALIGN_RAD = math.radians(25.0)  # their spread along it is this many times that across
#                              it, and that line is this near the line between the jambs


def _wall_line(near, across) -> np.ndarray:
    """The unit vector along the line of a throat's jambs: the principal direction of
    the occupied cells round it where they lie along one line with both jambs on it
    (a gap in a wall), else the direction between the two jambs' faces (two posts, a
    corridor's walls). Why: the faces are the few cells nearest the path, and a jamb's
    corner mapped a cell too far along the axis tilted the throat's axis. On 122 plans
    through bench-motion's passage, replayed from recorded maps, the faces gave an axis
    2.9 degrees off on average (12 % beyond 6), the wall's cells 1.5 (none beyond 6)."""
    u = across / np.hypot(*across)
    spread = near - near.mean(axis=0)
    w, v = np.linalg.eigh(spread.T @ spread)
    line = v[:, 1]
    along_one_line = w[1] >= WALL_ELONGATION ** 2 * max(w[0], 1e-12)
    if not along_one_line or abs(line @ u) < math.cos(WALL_ALIGN_RAD):
        return u
    return line if line @ u > 0 else -line


def values_at(grid, geometry: GridGeometry, points, outside: float = math.inf) -> np.ndarray:
    """The grid's value at the cell holding each point ((n, 2), metres); ``outside``
    for a point outside the grid."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    ix = np.floor((pts[:, 0] - geometry.origin_x) / geometry.resolution).astype(int)
    iy = np.floor((pts[:, 1] - geometry.origin_y) / geometry.resolution).astype(int)
    h, w = grid.shape
    inside = (iy >= 0) & (iy < h) & (ix >= 0) & (ix < w)
    out = np.full(len(pts), float(outside))
    out[inside] = grid[iy[inside], ix[inside]]
    return out


def _drop_collinear(pts: np.ndarray, tol_m: float = 1e-4) -> np.ndarray:
    """The polyline without the points that lie on the segment of their neighbours."""
    keep = [pts[0]]
    for p, q in itertools.pairwise(pts[1:]):
        a = keep[-1]
        ab, ap = q - a, p - a
        n = np.hypot(*ab)
        if n == 0.0 or abs(ab[0] * ap[1] - ab[1] * ap[0]) / n > tol_m or \
                not 0.0 <= (ap @ ab) / (n * n) <= 1.0:
            keep.append(p)
    keep.append(pts[-1])
    return np.array(keep)
