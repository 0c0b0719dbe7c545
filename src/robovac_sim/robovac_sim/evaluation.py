"""Ground-truth evaluator: world + recorded run -> metrics.json.

Everything here is recomputable from the world file and ground_truth.csv, so
an outside check can reproduce a score without the simulator. Rasters are
sampled at cell centres (no partial cells), which makes area estimates
unbiased; erosion and dilation use exact Euclidean distance transforms with a
half-cell correction so that metric radii mean what they say.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np
import shapely
from scipy import ndimage

from robovac_sim.world_spec import (
    BoxObstacle,
    Obstacle,
    WorldError,
    WorldSpec,
    doorway_outside_polygon,
    floor_polygon,
    load_world,
    obstacle_footprint,
    outline_polygon,
    outward_normal,
    walls_geometry,
)

MAX_RESOLUTION_M = 0.02
GROUND_TRUTH_COLUMNS = ("t", "x", "y", "yaw", "vacuum")
ESTIMATE_COLUMNS = ("t", "x", "y")
# Brush quads are split so that one quad never turns more than this, keeping
# the straight-chord approximation of a turning brush within a millimetre.
MAX_QUAD_YAW_RAD = 0.25
# ... and never translates more than this many cells, bounding the per-quad window.
MAX_QUAD_TRANSLATION_CELLS = 4
# Candidate cells tested per chunk in swept_mask (memory bound, ~100 MB peak).
SWEEP_CHUNK_CELLS = 2_000_000

METRIC_KEYS = (
    "world",
    "seed",
    "completed",
    "final_state",
    "sim_time_s",
    "wall_time_s",
    "rtf",
    "robot_radius_m",
    "brush_width_m",
    "cleanable_area_m2",
    "cleaned_area_m2",
    "coverage",
    "collisions",
    "min_clearance_m",
    "falls",
    "room_exits",
    "ate_rmse_m",
    "dirt_grains_total",
    "dirt_grains_removed",
    "battery_min_pct",
    "battery_depleted",
    "docked_at_end",
)


class EvaluationError(ValueError):
    """Run data that cannot be evaluated (bad CSV, inconsistent arrays)."""


@dataclass(frozen=True)
class RobotGeometry:
    """The robot as the evaluator sees it; wheels at (0, +-wheel_base/2), x forward."""

    radius_m: float = 0.165
    brush_width_m: float = 0.24
    wheel_base_m: float = 0.235
    wheel_radius_m: float = 0.035
    height_m: float = 0.09


def obstacle_blocks_robot(obstacle: Obstacle, robot_height_m: float) -> bool:
    """An obstacle blocks the robot unless it is lifted above the robot's top."""
    if isinstance(obstacle, BoxObstacle):
        return obstacle.z_min < robot_height_m
    return True


def blocking_footprints(spec: WorldSpec, robot_height_m: float):
    """Union of the footprints the robot cannot drive under (None if there are none)."""
    shapes = [obstacle_footprint(o) for o in spec.obstacles if obstacle_blocks_robot(o, robot_height_m)]
    return shapely.union_all(shapes) if shapes else None


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


class FloorRaster:
    """Boolean grids of a world's floor, free floor, reachable centres and cleanable floor.

    Rows are y, columns x; cell (r, c) has its centre at
    origin + ((c + 0.5) * res, (r + 0.5) * res). The grid spans the outline and
    the doorways' outside areas with a margin, so distance transforms see walls
    everywhere. The outside areas count as traversable when eroding (a robot
    may straddle a doorway), but reachable centres are kept inside the room.

    The dock pose is the charging contacts at a wall, where the robot's centre
    cannot be; the reachable set is therefore the connected component of
    centre-feasible cells holding the feasible cell nearest the dock, searched
    within `dock_search_radius_m` (default 0.5 m + one robot diameter). If none
    is that close, nothing is reachable.
    """

    def __init__(
        self,
        spec: WorldSpec,
        resolution: float = MAX_RESOLUTION_M,
        geometry: RobotGeometry = RobotGeometry(),
        dock_search_radius_m: Optional[float] = None,
    ):
        if not 0 < resolution <= MAX_RESOLUTION_M:
            raise EvaluationError(f"raster resolution must be in (0, {MAX_RESOLUTION_M}] m, got {resolution}")
        self.spec = spec
        self.resolution = float(resolution)
        self.geometry = geometry
        outside_areas = [doorway_outside_polygon(spec, d) for d in spec.doorways]
        room = outline_polygon(spec)
        extent = shapely.union_all([room] + outside_areas)
        margin = 2 * self.resolution
        min_x, min_y, max_x, max_y = extent.bounds
        self.origin = (min_x - margin, min_y - margin)
        self.shape = (
            int(math.ceil((max_y - min_y + 2 * margin) / self.resolution)),
            int(math.ceil((max_x - min_x + 2 * margin) / self.resolution)),
        )
        centre_x, centre_y = self.cell_centres()

        in_room = shapely.contains_xy(room, centre_x, centre_y)
        floor = shapely.contains_xy(floor_polygon(spec), centre_x, centre_y)
        blocking = blocking_footprints(spec, geometry.height_m)
        blocked = (
            shapely.contains_xy(blocking, centre_x, centre_y) if blocking is not None else np.zeros(self.shape, bool)
        )
        free = floor & ~blocked
        traversable = free.copy()
        for area in outside_areas:
            traversable |= shapely.contains_xy(area, centre_x, centre_y) & ~in_room

        # distance from a cell centre to the nearest non-traversable centre is
        # about half a cell more than the distance to the obstacle's edge
        clearance_m = ndimage.distance_transform_edt(traversable) * self.resolution - self.resolution / 2
        centre_feasible = traversable & in_room & (clearance_m >= geometry.radius_m)

        if dock_search_radius_m is None:
            dock_search_radius_m = 0.5 + 2 * geometry.radius_m
        reachable = self._component_near_dock(centre_feasible, dock_search_radius_m)

        if reachable.any():
            distance_to_centres_m = (
                ndimage.distance_transform_edt(~reachable) * self.resolution - self.resolution / 2
            )
            cleanable = free & (reachable | (distance_to_centres_m <= geometry.brush_width_m / 2))
        else:
            cleanable = np.zeros(self.shape, bool)

        self.floor = _read_only(floor)
        self.free = _read_only(free)
        self.centre_feasible = _read_only(centre_feasible)
        self.reachable = _read_only(reachable)
        self.cleanable = _read_only(cleanable)

    def _component_near_dock(self, centre_feasible: np.ndarray, search_radius_m: float) -> np.ndarray:
        if not centre_feasible.any():
            return np.zeros(self.shape, bool)
        dock_row, dock_col = self.world_to_cell(self.spec.dock_pose[0], self.spec.dock_pose[1])
        distance, (rows, cols) = ndimage.distance_transform_edt(~centre_feasible, return_indices=True)
        if distance[dock_row, dock_col] * self.resolution > search_radius_m:
            return np.zeros(self.shape, bool)
        labels, _ = ndimage.label(centre_feasible, structure=np.ones((3, 3), bool))
        dock_label = labels[rows[dock_row, dock_col], cols[dock_row, dock_col]]
        return labels == dock_label

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """World x and y of every cell centre, each shaped like the grid."""
        rows, cols = self.shape
        xs = self.origin[0] + (np.arange(cols) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(rows) + 0.5) * self.resolution
        return np.meshgrid(xs, ys)

    def world_to_cell(self, x, y):
        """(row, col) integer indices of the cells holding world points (may be out of the grid)."""
        col = np.floor((np.asarray(x, float) - self.origin[0]) / self.resolution).astype(int)
        row = np.floor((np.asarray(y, float) - self.origin[1]) / self.resolution).astype(int)
        return row, col

    def in_grid(self, row, col) -> np.ndarray:
        return (row >= 0) & (row < self.shape[0]) & (col >= 0) & (col < self.shape[1])

    def area_m2(self, mask: np.ndarray) -> float:
        """Area of the cells set in a mask of this grid's shape."""
        if mask.shape != self.shape:
            raise EvaluationError(f"mask shape {mask.shape} does not match the raster {self.shape}")
        return float(np.count_nonzero(mask)) * self.resolution**2


def _wrap_angle(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _as_arrays(*arrays, names: Sequence[str]) -> list[np.ndarray]:
    converted = [np.asarray(a, dtype=float).ravel() for a in arrays]
    lengths = {len(a) for a in converted}
    if len(lengths) > 1:
        raise EvaluationError(f"arrays {', '.join(names)} differ in length: {[len(a) for a in converted]}")
    return converted


def swept_mask(raster: FloorRaster, xs, ys, yaws, vacuum_on, brush_width: float) -> np.ndarray:
    """Cells whose centre the brush passed over while the vacuum was on.

    The brush is a segment of `brush_width` through the robot centre,
    perpendicular to the heading. Between consecutive samples (both with the
    vacuum on) the pose is interpolated linearly and the swept area is the
    quadrilateral between the two brush segments; turning intervals are split
    so each quad turns at most MAX_QUAD_YAW_RAD. A quad that crosses itself
    (turning on the spot) is filled by the even-odd rule, giving the two
    wedges the brush really sweeps.
    """
    xs, ys, yaws, vacuum = _as_arrays(xs, ys, yaws, vacuum_on, names=("xs", "ys", "yaws", "vacuum_on"))
    mask = np.zeros(raster.shape, bool)
    if len(xs) < 2:
        return mask
    active = (vacuum[:-1] > 0.5) & (vacuum[1:] > 0.5)
    x0, y0, yaw0 = xs[:-1][active], ys[:-1][active], yaws[:-1][active]
    x1, y1, yaw1 = xs[1:][active], ys[1:][active], yaws[1:][active]
    if len(x0) == 0:
        return mask
    turn = _wrap_angle(yaw1 - yaw0)
    travel = np.hypot(x1 - x0, y1 - y0)
    pieces = np.maximum(
        1,
        np.ceil(
            np.maximum(
                travel / (MAX_QUAD_TRANSLATION_CELLS * raster.resolution), np.abs(turn) / MAX_QUAD_YAW_RAD
            )
        ).astype(int),
    )
    interval = np.repeat(np.arange(len(x0)), pieces)
    first_piece = np.cumsum(pieces) - pieces
    piece = np.arange(len(interval)) - np.repeat(first_piece, pieces)
    f0 = piece / pieces[interval]
    f1 = (piece + 1) / pieces[interval]

    def pose_at(fraction):
        return (
            x0[interval] + fraction * (x1 - x0)[interval],
            y0[interval] + fraction * (y1 - y0)[interval],
            yaw0[interval] + fraction * turn[interval],
        )

    half = brush_width / 2.0
    corners = []
    for fraction, side in ((f0, 1.0), (f0, -1.0), (f1, -1.0), (f1, 1.0)):
        cx, cy, cyaw = pose_at(fraction)
        corners.append((cx - side * half * np.sin(cyaw), cy + side * half * np.cos(cyaw)))
    quad_x = np.stack([c[0] for c in corners], axis=1)  # (n, 4): left0, right0, right1, left1
    quad_y = np.stack([c[1] for c in corners], axis=1)

    res = raster.resolution
    col_min = np.floor((quad_x.min(axis=1) - raster.origin[0]) / res).astype(int)
    row_min = np.floor((quad_y.min(axis=1) - raster.origin[1]) / res).astype(int)
    col_max = np.floor((quad_x.max(axis=1) - raster.origin[0]) / res).astype(int)
    row_max = np.floor((quad_y.max(axis=1) - raster.origin[1]) / res).astype(int)
    window = int(max((col_max - col_min).max(), (row_max - row_min).max())) + 1
    offsets = np.arange(window)
    chunk = max(1, SWEEP_CHUNK_CELLS // (window * window))
    for start in range(0, len(quad_x), chunk):
        part = slice(start, start + chunk)
        rows = (row_min[part, None, None] + offsets[None, :, None]).repeat(window, axis=2)
        cols = (col_min[part, None, None] + offsets[None, None, :]).repeat(window, axis=1)
        px = (raster.origin[0] + (cols + 0.5) * res).reshape(len(rows), -1)
        py = (raster.origin[1] + (rows + 0.5) * res).reshape(len(rows), -1)
        inside = _inside_quads(px, py, quad_x[part], quad_y[part])
        hit_rows, hit_cols = rows.reshape(len(rows), -1)[inside], cols.reshape(len(rows), -1)[inside]
        keep = raster.in_grid(hit_rows, hit_cols)
        mask[hit_rows[keep], hit_cols[keep]] = True
    return mask


def _inside_quads(px: np.ndarray, py: np.ndarray, quad_x: np.ndarray, quad_y: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon for each row of points against its own 4-vertex polygon."""
    inside = np.zeros(px.shape, bool)
    for edge in range(4):
        ax, ay = quad_x[:, edge, None], quad_y[:, edge, None]
        bx, by = quad_x[:, (edge + 1) % 4, None], quad_y[:, (edge + 1) % 4, None]
        straddles = (ay > py) != (by > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            crossing_x = ax + (py - ay) * (bx - ax) / (by - ay)
        inside ^= straddles & (px < crossing_x)
    return inside


def min_clearance(spec: WorldSpec, xs, ys, radius: float, robot_height_m: float = RobotGeometry.height_m):
    """Smallest gap between the robot's edge and a wall or blocking obstacle (negative: overlap).

    Walls are the outline edges without the doorway openings, plus the walls
    around each doorway's outside area; a centre outside all of these, or
    inside an obstacle footprint, counts as negative distance. None if there
    are no samples.
    """
    xs, ys = _as_arrays(xs, ys, names=("xs", "ys"))
    if len(xs) == 0:
        return None
    points = shapely.points(xs, ys)
    allowed = shapely.union_all(
        [outline_polygon(spec)] + [doorway_outside_polygon(spec, d) for d in spec.doorways]
    )
    wall_distance = shapely.distance(walls_geometry(spec), points)
    wall_distance = np.where(shapely.contains_xy(allowed, xs, ys), wall_distance, -wall_distance)
    nearest = float(wall_distance.min())
    blocking = blocking_footprints(spec, robot_height_m)
    if blocking is not None:
        obstacle_distance = shapely.distance(blocking.boundary, points)
        obstacle_distance = np.where(shapely.contains_xy(blocking, xs, ys), -obstacle_distance, obstacle_distance)
        nearest = min(nearest, float(obstacle_distance.min()))
    return nearest - radius


def wheel_contact_points(xs, ys, yaws, geometry: RobotGeometry = RobotGeometry()):
    """World (x, y) of the left and right wheel contacts, at (0, +-wheel_base/2) in the base frame."""
    xs, ys, yaws = _as_arrays(xs, ys, yaws, names=("xs", "ys", "yaws"))
    half = geometry.wheel_base_m / 2
    left = (xs - half * np.sin(yaws), ys + half * np.cos(yaws))
    right = (xs + half * np.sin(yaws), ys - half * np.cos(yaws))
    return left, right


def _onsets(flags: np.ndarray) -> int:
    """Number of False -> True transitions, a True first sample counting as one."""
    if len(flags) == 0:
        return 0
    return int(flags[0]) + int(np.count_nonzero(flags[1:] & ~flags[:-1]))


def count_falls(spec: WorldSpec, xs, ys, yaws, geometry: RobotGeometry = RobotGeometry()) -> int:
    """Distinct fall events: onsets of any wheel contact point being over a hole."""
    if not spec.holes:
        return 0
    holes = shapely.union_all([shapely.Polygon(h.polygon) for h in spec.holes])
    (left_x, left_y), (right_x, right_y) = wheel_contact_points(xs, ys, yaws, geometry)
    over_hole = shapely.contains_xy(holes, left_x, left_y) | shapely.contains_xy(holes, right_x, right_y)
    return _onsets(over_hole)


def count_room_exits(spec: WorldSpec, xs, ys) -> int:
    """Times the robot's centre crosses a doorway segment from the room side to the outside."""
    xs, ys = _as_arrays(xs, ys, names=("xs", "ys"))
    if len(xs) < 2 or not spec.doorways:
        return 0
    exits = 0
    for doorway in spec.doorways:
        nx, ny = outward_normal(spec, doorway.edge_index)
        ax, ay = doorway.p_from
        dx, dy = doorway.p_to[0] - ax, doorway.p_to[1] - ay
        side = (xs - ax) * nx + (ys - ay) * ny  # > 0: outside
        s0, s1 = side[:-1], side[1:]
        crossing = (s0 <= 0) & (s1 > 0)
        fraction = np.where(crossing, s0 / np.where(crossing, s0 - s1, 1.0), 0.0)
        cross_x = xs[:-1] + fraction * (xs[1:] - xs[:-1])
        cross_y = ys[:-1] + fraction * (ys[1:] - ys[:-1])
        along = ((cross_x - ax) * dx + (cross_y - ay) * dy) / (dx * dx + dy * dy)
        exits += int(np.count_nonzero(crossing & (along >= 0) & (along <= 1)))
    return exits


def ate_rmse(gt_t, gt_xy, est_t, est_xy) -> Optional[float]:
    """Position RMSE of the estimate against ground truth interpolated at the estimate's times.

    No alignment is done: both must be in the same frame. Estimates outside
    the ground truth's time span are ignored. None without an overlapping estimate.
    """
    if est_t is None or est_xy is None:
        return None
    gt_t = np.asarray(gt_t, float).ravel()
    est_t = np.asarray(est_t, float).ravel()
    gt_xy = np.asarray(gt_xy, float).reshape(-1, 2)
    est_xy = np.asarray(est_xy, float).reshape(-1, 2)
    if len(gt_t) == 0 or len(est_t) == 0:
        return None
    if len(gt_t) != len(gt_xy) or len(est_t) != len(est_xy):
        raise EvaluationError("ate_rmse: times and positions differ in length")
    within = (est_t >= gt_t[0]) & (est_t <= gt_t[-1])
    if not within.any():
        return None
    t = est_t[within]
    gt_x = np.interp(t, gt_t, gt_xy[:, 0])
    gt_y = np.interp(t, gt_t, gt_xy[:, 1])
    error_sq = (est_xy[within, 0] - gt_x) ** 2 + (est_xy[within, 1] - gt_y) ** 2
    return float(np.sqrt(error_sq.mean()))


def to_frame(xs, ys, origin_pose) -> tuple[np.ndarray, np.ndarray]:
    """Express world points in a frame whose origin sits at world pose (x, y, yaw)."""
    ox, oy, oyaw = origin_pose
    dx, dy = np.asarray(xs, float) - ox, np.asarray(ys, float) - oy
    c, s = math.cos(oyaw), math.sin(oyaw)
    return c * dx + s * dy, -s * dx + c * dy


MAP_FREE_MAX = 25          # map_server's free_thresh 0.25: a cell this low is free
MAP_OCCUPIED_MIN = 65      # occupied_thresh 0.65
MAP_BAND_M = 0.10          # true occupied cells: within this of the free floor (a sonar
#                            sees the faces of walls and furniture, not their insides)


def map_metrics(raster: FloorRaster, occupancy, resolution: float, origin_xy,
                odom_origin: Sequence[float]) -> dict:
    """A robot's map (odom frame, nav_msgs layout, -1 / 0..100) against the world.

    The map is sampled at the raster's cell centres moved into the odom frame, whose
    world pose is ``odom_origin``. map_iou is the IoU of both classes together:
    (|free agreed| + |occupied agreed|) / (|free in either| + |occupied in either|),
    with true free = the free floor and true occupied = non-free cells within
    MAP_BAND_M of it. The mapped free area counts every free cell of the map, so free
    cells beyond the walls count against it.
    """
    occ = np.asarray(occupancy)
    if occ.ndim != 2 or not np.issubdtype(occ.dtype, np.integer):
        raise EvaluationError(f"the map must be a 2-D integer grid, got {occ.dtype} {occ.shape}")
    cx, cy = raster.cell_centres()
    ox, oy = to_frame(cx.ravel(), cy.ravel(), odom_origin)
    col = np.floor((ox - origin_xy[0]) / resolution).astype(int)
    row = np.floor((oy - origin_xy[1]) / resolution).astype(int)
    inside = (row >= 0) & (row < occ.shape[0]) & (col >= 0) & (col < occ.shape[1])
    sampled = np.full(ox.shape, -1, dtype=np.int16)
    sampled[inside] = occ[row[inside], col[inside]]
    sampled = sampled.reshape(raster.shape)
    mapped_free = (sampled >= 0) & (sampled <= MAP_FREE_MAX)
    mapped_occupied = sampled >= MAP_OCCUPIED_MIN
    true_free = np.asarray(raster.free)
    near_free = ndimage.distance_transform_edt(~true_free) * raster.resolution <= MAP_BAND_M
    true_occupied = ~true_free & near_free
    agreed = np.count_nonzero(mapped_free & true_free) + \
        np.count_nonzero(mapped_occupied & true_occupied)
    either = np.count_nonzero(mapped_free | true_free) + \
        np.count_nonzero(mapped_occupied | true_occupied)
    mapped_area = float(np.count_nonzero((occ >= 0) & (occ <= MAP_FREE_MAX))) * resolution ** 2
    true_area = raster.area_m2(true_free)
    return {
        "map_iou": agreed / either if either else None,
        "map_free_iou": (np.count_nonzero(mapped_free & true_free)
                         / max(1, np.count_nonzero(mapped_free | true_free))),
        "mapped_free_area_m2": mapped_area,
        "true_free_area_m2": true_area,
        "map_area_error_m2": mapped_area - true_area,
    }


def _plain(value: Any) -> Any:
    """Python scalars for JSON; non-finite floats become None."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def evaluate_run(
    spec: WorldSpec,
    gt: Mapping[str, Any],
    est: Optional[Mapping[str, Any]] = None,
    events: Optional[Mapping[str, Any]] = None,
    extras: Optional[Mapping[str, Any]] = None,
    geometry: RobotGeometry = RobotGeometry(),
    resolution: float = MAX_RESOLUTION_M,
    odom_origin: Optional[Sequence[float]] = None,
    robot_map: Optional[tuple] = None,
) -> dict:
    """All metrics of one run; anything the inputs do not tell is None, never guessed.

    gt: arrays t, x, y, yaw, vacuum (optionally battery_pct) in the world frame.
    est: arrays t, x, y; in the world frame, or in a frame whose world pose is
    `odom_origin` (then ground truth is moved into it for the ATE).
    events/extras: what only the simulator knows, looked up by metric name
    (collisions, completed, final_state, docked_at_end, dirt_grains_removed,
    battery_min_pct, battery_depleted, seed, wall_time_s, sim_time_s); events win.
    """
    events = dict(events or {})
    extras = dict(extras or {})

    def reported(name):
        if name in events and events[name] is not None:
            return events[name]
        return extras.get(name)

    missing = [c for c in ("t", "x", "y", "yaw", "vacuum") if c not in gt]
    if missing:
        raise EvaluationError(f"ground truth lacks columns {missing}")
    t, x, y, yaw, vacuum = _as_arrays(
        gt["t"], gt["x"], gt["y"], gt["yaw"], gt["vacuum"], names=GROUND_TRUTH_COLUMNS
    )
    has_samples = len(t) > 0

    raster = FloorRaster(spec, resolution, geometry)
    cleanable_area = raster.area_m2(raster.cleanable)
    if has_samples:
        swept = swept_mask(raster, x, y, yaw, vacuum, geometry.brush_width_m)
        cleaned_area = raster.area_m2(swept & raster.cleanable)
    else:
        cleaned_area = None
    coverage = cleaned_area / cleanable_area if cleaned_area is not None and cleanable_area > 0 else None

    sim_time = reported("sim_time_s")
    if sim_time is None and has_samples:
        sim_time = float(t[-1] - t[0])
    wall_time = reported("wall_time_s")
    rtf = sim_time / wall_time if sim_time is not None and wall_time else None

    ate = None
    if est is not None and has_samples and all(k in est for k in ESTIMATE_COLUMNS):
        gt_x, gt_y = (x, y) if odom_origin is None else to_frame(x, y, odom_origin)
        est_xy = np.column_stack([np.asarray(est["x"], float), np.asarray(est["y"], float)])
        ate = ate_rmse(t, np.column_stack([gt_x, gt_y]), est["t"], est_xy)

    mapping = {"map_iou": None, "map_free_iou": None, "mapped_free_area_m2": None,
               "true_free_area_m2": raster.area_m2(raster.free), "map_area_error_m2": None}
    if robot_map is not None and (odom_origin is not None or has_samples):
        origin = odom_origin if odom_origin is not None else (x[0], y[0], yaw[0])
        mapping = map_metrics(raster, robot_map[0], robot_map[1], robot_map[2], origin)

    battery_min = reported("battery_min_pct")
    if battery_min is None and "battery_pct" in gt and len(gt["battery_pct"]) > 0:
        battery_min = float(np.min(gt["battery_pct"]))
    battery_depleted = reported("battery_depleted")
    if battery_depleted is None and battery_min is not None:
        battery_depleted = bool(battery_min <= 0.0)

    grains_total = sum(patch.grains for patch in spec.dirt)
    grains_removed = reported("dirt_grains_removed")
    if grains_removed is None and grains_total == 0:
        grains_removed = 0

    metrics = {
        "world": spec.name,
        "seed": reported("seed"),
        "completed": reported("completed"),
        "final_state": reported("final_state"),
        "sim_time_s": sim_time,
        "wall_time_s": wall_time,
        "rtf": rtf,
        "robot_radius_m": geometry.radius_m,
        "brush_width_m": geometry.brush_width_m,
        "cleanable_area_m2": cleanable_area,
        "cleaned_area_m2": cleaned_area,
        "coverage": coverage,
        "collisions": reported("collisions"),
        "min_clearance_m": min_clearance(spec, x, y, geometry.radius_m, geometry.height_m) if has_samples else None,
        "falls": count_falls(spec, x, y, yaw, geometry) if has_samples else None,
        "room_exits": count_room_exits(spec, x, y) if has_samples else None,
        "ate_rmse_m": ate,
        **mapping,
        "dirt_grains_total": grains_total,
        "dirt_grains_removed": grains_removed,
        "battery_min_pct": battery_min,
        "battery_depleted": battery_depleted,
        "docked_at_end": reported("docked_at_end"),
        "ground_truth_samples": int(len(t)),
        "raster_resolution_m": raster.resolution,
    }
    return {key: _plain(value) for key, value in metrics.items()}


# ---------------------------------------------------------------- files


def read_trajectory_csv(path, required: Sequence[str]) -> dict[str, np.ndarray]:
    """A numeric CSV with a header naming at least `required`; column name -> float array."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            reader = csv.reader(handle)
            header = next(reader, None)
            if header is None:
                raise EvaluationError(f"{path}: empty file, expected a header {','.join(required)}")
            header = [name.strip() for name in header]
            missing = [name for name in required if name not in header]
            if missing:
                raise EvaluationError(f"{path}: header lacks columns {missing} (got {header})")
            rows = []
            for line_number, row in enumerate(reader, start=2):
                if not row:
                    continue
                if len(row) != len(header):
                    raise EvaluationError(f"{path}: line {line_number}: {len(row)} fields, header has {len(header)}")
                try:
                    rows.append([float(field) for field in row])
                except ValueError as error:
                    raise EvaluationError(f"{path}: line {line_number}: {error}") from error
    except OSError as error:
        raise EvaluationError(f"{path}: cannot read: {error}") from error
    table = np.array(rows, float).reshape(-1, len(header))
    columns = {name: table[:, i] for i, name in enumerate(header)}
    if np.any(np.diff(columns["t"]) < 0):
        raise EvaluationError(f"{path}: column t is not non-decreasing")
    return columns


def read_ground_truth_csv(path) -> dict[str, np.ndarray]:
    """ground_truth.csv: t,x,y,yaw,vacuum (world frame, vacuum 0/1) plus any extra columns."""
    return read_trajectory_csv(path, GROUND_TRUTH_COLUMNS)


def write_ground_truth_csv(path, t, x, y, yaw, vacuum, extra_columns: Optional[Mapping[str, Any]] = None) -> None:
    """Write ground truth in the format read_ground_truth_csv reads back."""
    extra_columns = dict(extra_columns or {})
    for name in extra_columns:
        if name in GROUND_TRUTH_COLUMNS or "," in name:
            raise EvaluationError(f"extra column name {name!r} clashes with the format")
    names = list(GROUND_TRUTH_COLUMNS) + list(extra_columns)
    arrays = _as_arrays(t, x, y, yaw, vacuum, *extra_columns.values(), names=names)
    arrays[4] = (arrays[4] > 0.5).astype(float)
    table = np.column_stack(arrays) if arrays[0].size else np.zeros((0, len(names)))
    formats = ["%.6f", "%.6f", "%.6f", "%.6f", "%d"] + ["%.9g"] * len(extra_columns)
    with Path(path).open("w", encoding="utf-8", newline="") as handle:
        handle.write(",".join(names) + "\n")
        if len(table):
            np.savetxt(handle, table, fmt=formats, delimiter=",")


def main(argv: Optional[Sequence[str]] = None) -> int:
    """CLI: recompute metrics.json of a run folder (as the evaluator node records it)."""
    from .run_record import evaluate_dir   # the run folder's layout lives there
    parser = argparse.ArgumentParser(prog="robovac-evaluate", description=main.__doc__)
    parser.add_argument("--world", required=True, help="world file (YAML, version 1)")
    parser.add_argument("--run-dir", required=True, type=Path,
                        help="holds ground_truth.csv and optionally estimate.csv, events.jsonl, run.json")
    parser.add_argument("--resolution", type=float, default=MAX_RESOLUTION_M, help="raster cell size, m")
    args = parser.parse_args(argv)
    try:
        evaluate_dir(load_world(args.world), args.run_dir, resolution=args.resolution)
    except (WorldError, EvaluationError, OSError, ValueError) as error:
        sys.stderr.write(f"robovac-evaluate: {error}\n")
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
