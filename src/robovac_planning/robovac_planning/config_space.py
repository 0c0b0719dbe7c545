"""Configuration space of the seed's planner (section 3.2.4, "Configuration space").

The occupancy grid alone ignores the robot's size (the seed's figure 8: a gap wider
than a cell but narrower than the robot looks passable). Here every occupied cell is
grown by the robot's radius plus a safety margin R = robot_radius_m + margin_m, so
the planner may treat the robot as a point (Euclidean distance transform,
``scipy.ndimage.distance_transform_edt``).

Where the robot's centre may go is decided on the quarter points of each cell (the
centres of a grid twice as fine, obstacles likewise split): a cell is passable when
at least one of its four quarter points lies R or more from every quarter point of
every occupied cell. Why not simply the cell centres: at 5 cm a gap rasterizes to
whole cells, and a gap of 7 free cells (the true gap anywhere between 0.30 and
0.40 m, so possibly narrower than the 0.33 m robot) and one of 8 free cells (0.35 to
0.45 m, so a passage 10 cm wider than the robot may look like this) both offer a
best centre 4 cells, 0.20 m, from the walls: no R opens the one and closes the
other. On quarter points the 8-cell gap offers 0.20 m and the 7-cell gap 0.175 m,
so R = 0.185 m (margin 2 cm) opens every rasterization of a passage 10 cm wider than
the robot and closes every one of a gap narrower than the robot. Any cell whose
centre lies within R of an occupied cell's centre stays impassable (each quarter
point has the same offset to its twin in the occupied cell).

Occupancy follows nav_msgs/OccupancyGrid: -1 unknown, 0 free, 100 occupied, values in
between are probabilities in percent (the mapper publishes its log-odds that way);
row-major ``grid[iy, ix]``, cell (0, 0)'s lower-left corner at the origin, x along
columns. The cost grid A* searches holds, per cell, the cost of entering it per cell
length: ``free_cost`` (1) on known free floor, ``unknown_cost`` on unexplored cells
(passable, since exploration must plan into them, but dearer, so known floor wins
when the detour is short), an optional soft cost that falls off with the distance to
the nearest obstacle (keeps paths off the walls the controller cannot follow to the
centimetre), and ``inf`` for impassable cells.

An occupied cell means an obstacle somewhere inside it, so at the map's 5 cm the
true clearance differs from the grid's by up to a few cm either way; the margin
absorbs that together with the controller's tracking error.

``coarsen`` reduces the grid to the search spacing, see its docstring for how the
default was chosen.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

UNKNOWN = -1
FREE = 0
OCCUPIED = 100
IMPASSABLE = math.inf


class PlanningConfigError(ValueError):
    """A planning parameter or input that cannot describe the robot, its map or its
    sensors."""


def _positive(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value <= 0:
        raise PlanningConfigError(f'{name} must be finite and > 0, got {value!r}')


def _non_negative(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value < 0:
        raise PlanningConfigError(f'{name} must be finite and >= 0, got {value!r}')


@dataclass(frozen=True)
class GridGeometry:
    """Where a grid lies in the odom frame: nav_msgs/MapMetaData's resolution and
    origin (the lower-left corner of cell (0, 0); the map is not rotated)."""

    resolution: float = 0.05        # m per cell (the mapper's 5 cm)
    origin_x: float = 0.0
    origin_y: float = 0.0

    def __post_init__(self):
        _positive('resolution', self.resolution)
        for name in ('origin_x', 'origin_y'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise PlanningConfigError(f'{name} must be finite, got {v!r}')

    def world_to_cell(self, x: float, y: float) -> tuple[int, int]:
        """(iy, ix) of the cell containing the point (which may lie outside the grid)."""
        return (math.floor((y - self.origin_y) / self.resolution),
                math.floor((x - self.origin_x) / self.resolution))

    def cell_to_world(self, iy: int, ix: int) -> tuple[float, float]:
        """(x, y) of the cell's centre."""
        return (self.origin_x + (ix + 0.5) * self.resolution,
                self.origin_y + (iy + 0.5) * self.resolution)

    def coarsened(self, factor: int) -> GridGeometry:
        """Geometry of the grid made of factor x factor blocks (same origin)."""
        return GridGeometry(self.resolution * factor, self.origin_x, self.origin_y)


@dataclass(frozen=True)
class CSpaceConfig:
    """Robot size, occupancy thresholds and the cost model of the planner's grid."""

    robot_radius_m: float = 0.165       # round body, 0.33 m diameter
    margin_m: float = 0.02              # controller tracking error + map quantization; a
                                        # 10 cm wider-than-the-robot passage keeps a 6 cm
                                        # band of passable centres
    occupied_threshold: int = 65        # >= this percent: obstacle (nav2 map_server's 0.65)
    free_threshold: int = 25            # <= this: free floor (nav2's 0.25); in between and
                                        # -1 cost as unknown
    free_cost: float = 1.0              # per cell length on known free floor
    unknown_cost: float = 3.0           # per cell length on unknown / uncertain cells: a
                                        # known detour up to 3x longer is preferred
    soft_cost: float = 2.0              # extra cost at the inflation boundary, falling
                                        # linearly to 0 over soft_range_m (0: off)
    soft_range_m: float = 0.15

    def __post_init__(self):
        _positive('robot_radius_m', self.robot_radius_m)
        _non_negative('margin_m', self.margin_m)
        _positive('free_cost', self.free_cost)
        _non_negative('soft_cost', self.soft_cost)
        _non_negative('soft_range_m', self.soft_range_m)
        if not (isinstance(self.unknown_cost, (int, float)) and self.unknown_cost > 0
                and not math.isnan(self.unknown_cost)):
            raise PlanningConfigError(
                f'unknown_cost must be > 0 (inf: unknown is impassable), got {self.unknown_cost!r}')
        if self.unknown_cost < self.free_cost:
            raise PlanningConfigError('unknown_cost must be >= free_cost: unexplored floor '
                                      f'cannot be cheaper than known floor, got {self.unknown_cost}')
        for name in ('occupied_threshold', 'free_threshold'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 100:
                raise PlanningConfigError(f'{name} must be an int in [0, 100], got {v!r}')
        if self.free_threshold >= self.occupied_threshold:
            raise PlanningConfigError('free_threshold must be < occupied_threshold, got '
                                      f'{self.free_threshold} >= {self.occupied_threshold}')

    @property
    def inflation_radius_m(self) -> float:
        return self.robot_radius_m + self.margin_m


@dataclass(frozen=True)
class ConfigurationSpace:
    """The planner's view of a map.

    cost: float64 [iy, ix], the cost of entering a cell per cell length, inf where the
    robot's centre may not go. clearance_m: distance from each cell centre to the
    nearest occupied cell centre (inf on a map without obstacles), for the predictive
    collision check. best_clearance_m: the largest clearance among the cell's quarter
    points, which decides passability (>= R) and the soft cost. unsure: the cells the
    map holds neither free nor unknown (above free_threshold: occupied, or echoed but
    not yet confirmed); None where not given.
    """

    cost: np.ndarray
    clearance_m: np.ndarray
    best_clearance_m: np.ndarray
    geometry: GridGeometry
    config: CSpaceConfig
    unsure: np.ndarray | None = None

    @functools.cached_property
    def unsure_clearance_m(self) -> np.ndarray | None:
        """As clearance_m, to the nearest ``unsure`` cell (the controller's caution
        speed): computed on first use, so the planner, which never asks, pays nothing."""
        if self.unsure is None:
            return None
        if not self.unsure.any():
            return np.full(self.unsure.shape, np.inf)
        return ndimage.distance_transform_edt(~self.unsure, sampling=self.geometry.resolution)

    @property
    def passable(self) -> np.ndarray:
        return np.isfinite(self.cost)

    @property
    def shape(self) -> tuple[int, int]:
        return self.cost.shape


def _check_occupancy(occupancy) -> np.ndarray:
    occ = np.asarray(occupancy)
    if occ.ndim != 2 or occ.shape[0] < 1 or occ.shape[1] < 1:
        raise PlanningConfigError(f'occupancy must be a non-empty 2-D grid, got shape {occ.shape}')
    if not np.issubdtype(occ.dtype, np.number) or np.issubdtype(occ.dtype, np.complexfloating):
        raise PlanningConfigError(f'occupancy must be numeric, got {occ.dtype}')
    if np.issubdtype(occ.dtype, np.floating) and not np.all(np.isfinite(occ)):
        raise PlanningConfigError('occupancy holds NaN or inf')
    if occ.size and (occ.min() < -1 or occ.max() > 100):
        raise PlanningConfigError('occupancy values must be -1 (unknown) or 0..100, got '
                                  f'{occ.min()}..{occ.max()}')
    return occ


def uncertain(occupancy, config: CSpaceConfig = CSpaceConfig()):
    """Cells (a mask, or a bool for one value) costed as unknown: -1, or a probability
    between free_threshold and occupied_threshold."""
    occ = np.asarray(occupancy)
    return (occ < 0) | ((occ > config.free_threshold) & (occ < config.occupied_threshold))


def inflate(occupancy, geometry: GridGeometry = GridGeometry(),
            config: CSpaceConfig = CSpaceConfig()) -> ConfigurationSpace:
    """Occupancy grid -> configuration space (cost grid for A*, clearance)."""
    if not isinstance(geometry, GridGeometry):
        raise PlanningConfigError(f'geometry must be a GridGeometry, got {type(geometry).__name__}')
    if not isinstance(config, CSpaceConfig):
        raise PlanningConfigError(f'config must be a CSpaceConfig, got {type(config).__name__}')
    occ = _check_occupancy(occupancy)
    occupied = occ >= config.occupied_threshold
    res = geometry.resolution
    h, w = occ.shape
    if occupied.any():
        # distance (m) from every cell centre to the nearest occupied cell centre
        clearance = ndimage.distance_transform_edt(~occupied, sampling=res)
        # the same on quarter points: the grid twice as fine, occupied cells split too
        quarter = np.repeat(np.repeat(occupied, 2, axis=0), 2, axis=1)
        sub = ndimage.distance_transform_edt(~quarter, sampling=res / 2.0)
        best = sub.reshape(h, 2, w, 2).max(axis=(1, 3))
    else:
        clearance = np.full(occ.shape, np.inf)
        best = clearance.copy()
    cost = np.full(occ.shape, float(config.free_cost))
    cost[uncertain(occ, config)] = config.unknown_cost
    radius = config.inflation_radius_m
    if config.soft_cost > 0 and config.soft_range_m > 0:
        ramp = 1.0 - (best - radius) / config.soft_range_m
        cost += config.soft_cost * np.clip(ramp, 0.0, 1.0)
    # the small tolerance keeps a distance of exactly R (whole cells) out of the sqrt's
    # rounding noise
    cost[best < radius - 1e-9] = IMPASSABLE
    return ConfigurationSpace(cost, clearance, best, geometry, config,
                              occ > config.free_threshold)


def crossing_clearance(best_clearance) -> float:
    """The largest clearance a path across a box of the configuration space can keep:
    the largest c for which the cells whose best clearance is at least c join the box's
    first column to its last (4-connected, as the planner labels its regions); 0 if
    even c = 0 does not, inf if no obstacle is in reach. ``best_clearance`` is a box
    cut from ``ConfigurationSpace.best_clearance_m``. A passage is open to the planner
    where this is at least the inflation radius (a tool for tests and benchmarks)."""
    best = np.asarray(best_clearance, dtype=float)
    values = np.unique(best[np.isfinite(best)])
    if np.isinf(best).any():
        values = np.append(values, np.inf)

    def crosses(c: float) -> bool:
        labels, _ = ndimage.label(best >= c)
        first = set(labels[:, 0][labels[:, 0] > 0])
        return bool(first & set(labels[:, -1][labels[:, -1] > 0]))

    lo, hi = 0, len(values) - 1                 # bisect on the clearances present
    if hi < 0 or not crosses(values[0]):
        return 0.0
    while lo < hi:
        mid = (lo + hi + 1) // 2
        lo, hi = (mid, hi) if crosses(values[mid]) else (lo, mid - 1)
    return float(values[lo])


def check_cost_grid(cost_grid) -> np.ndarray:
    """A valid cost grid as float64: 2-D, every entry > 0 or +inf (impassable)."""
    cost = np.asarray(cost_grid, dtype=np.float64)
    if cost.ndim != 2 or cost.shape[0] < 1 or cost.shape[1] < 1:
        raise PlanningConfigError(f'cost grid must be a non-empty 2-D array, got shape {cost.shape}')
    if np.isnan(cost).any():
        raise PlanningConfigError('cost grid holds NaN')
    if (cost <= 0).any():
        raise PlanningConfigError('cost grid entries must be > 0 (inf: impassable); a zero-cost '
                                  'cell would make the A* heuristic inadmissible')
    return cost


@dataclass(frozen=True)
class CoarseGrid:
    """A cost grid of factor x factor blocks of a fine one.

    cost[jy, jx]: the cheapest fine cell of the block (inf if none is passable).
    representative[jy, jx]: flat index into the fine grid of that cell (the most
    central of the cheapest), -1 for an impassable block.
    """

    cost: np.ndarray
    representative: np.ndarray
    factor: int
    fine_shape: tuple[int, int]

    def to_coarse(self, cell) -> tuple[int, int]:
        return (int(cell[0]) // self.factor, int(cell[1]) // self.factor)

    def to_fine(self, cell) -> tuple[int, int]:
        """Representative fine cell of a coarse cell (a passable one if the block has any)."""
        rep = int(self.representative[cell[0], cell[1]])
        if rep < 0:
            f = self.factor
            return (min(cell[0] * f + f // 2, self.fine_shape[0] - 1),
                    min(cell[1] * f + f // 2, self.fine_shape[1] - 1))
        return divmod(rep, self.fine_shape[1])

    def fine_mask(self, coarse_cells, dilate: int = 1) -> np.ndarray:
        """Boolean fine grid: the blocks of ``coarse_cells`` grown by ``dilate`` blocks."""
        mask = np.zeros(self.cost.shape, dtype=bool)
        cells = np.asarray(list(coarse_cells), dtype=np.intp).reshape(-1, 2)
        mask[cells[:, 0], cells[:, 1]] = True
        if dilate > 0:
            mask = ndimage.binary_dilation(mask, np.ones((3, 3), bool), iterations=dilate)
        fine = np.repeat(np.repeat(mask, self.factor, axis=0), self.factor, axis=1)
        return fine[:self.fine_shape[0], :self.fine_shape[1]]


DEFAULT_SEARCH_FACTOR = 3   # 15 cm nodes on the 5 cm map, see coarsen()


def coarsen(cost_grid, factor: int = DEFAULT_SEARCH_FACTOR) -> CoarseGrid:
    """Pool a fine cost grid into factor x factor blocks, the seed's node spacing.

    The seed spaces nodes at about the robot's length and "checks for obstacles around
    a node in an area large enough to overlap with neighbouring nodes". Taken
    literally (a node is free when its whole 33 cm neighbourhood is) that closes every
    passage narrower than about two robot widths; and subsampling the c-space at the
    node positions closes any passage whose band of passable centres (6 cm for a
    passage 10 cm wider than the robot, with the default margin) falls between two
    nodes. So a block costs what its *cheapest* fine cell costs (min-pooling): a block
    is passable when the robot's centre fits anywhere inside it, and no passage of the
    fine c-space is ever lost: every fine path maps onto a coarse path.

    The price of being optimistic is that two neighbouring passable blocks need not be
    connected in the fine grid. At 5 cm a one-cell wall grown by radius + margin
    (18.5 cm) leaves 7 cells of impassable centres, so the passable centres on its two
    sides are 8 cells apart; two blocks side by side span 2 * factor cells, so with
    factor <= 4 (20 cm) no wall can be jumped by a straight move. Near
    obstacle corners a coarse path may still cut a corner the fine grid does not
    allow, which is why ``astar.plan`` searches the fine grid inside the corridor of
    the coarse path (and the whole fine grid should that corridor be closed).

    Default factor 3 (15 cm, about half the robot's diameter): 9x fewer nodes than the
    5 cm map, a margin of two cells below the wall-jumping limit, and still finer than
    the ~0.35 m the seed used.
    """
    cost = check_cost_grid(cost_grid)
    if isinstance(factor, bool) or not isinstance(factor, (int, np.integer)) or factor < 1:
        raise PlanningConfigError(f'factor must be an integer >= 1, got {factor!r}')
    factor = int(factor)
    h, w = cost.shape
    ch, cw = -(-h // factor), -(-w // factor)
    padded = np.full((ch * factor, cw * factor), np.inf)
    padded[:h, :w] = cost
    # blocks as (ch, cw, factor*factor), fine cells of a block in row-major order
    blocks = padded.reshape(ch, factor, cw, factor).transpose(0, 2, 1, 3).reshape(ch, cw, -1)
    # among the cheapest cells of a block prefer the most central one
    oy, ox = np.divmod(np.arange(factor * factor), factor)
    centrality = np.hypot(oy - (factor - 1) / 2.0, ox - (factor - 1) / 2.0)
    block_min = blocks.min(axis=2)
    tie = np.where(blocks == block_min[..., None], centrality, np.inf)
    best = np.argmin(tie, axis=2)
    by, bx = np.divmod(best, factor)
    fy = np.arange(ch)[:, None] * factor + by
    fx = np.arange(cw)[None, :] * factor + bx
    rep = np.where(np.isfinite(block_min), fy * w + fx, -1).astype(np.int64)
    return CoarseGrid(block_min, rep, factor, (h, w))
