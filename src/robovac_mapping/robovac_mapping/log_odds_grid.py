"""The occupancy grid in log-odds, updated one sonar reading at a time (seed eq 3.46).

Seed section 3.2.2: with the occupancy, static-world and independence assumptions the
posterior of each cell is a static binary Bayes filter (eqs 3.28-3.37), and in
log-odds (eqs 3.44-3.45) one update is an addition per cell,

    l_t,i = h(m_i, x_t, z_t) + l_t-1,i - l0            (eq 3.46)

with h from inverse_sonar_model.py and l0 the prior's log-odds. Why this shape:

* Local window. The seed updates "only the cells that are currently in the field of
  view" (a local map around the robot, saved back into the global one): here a reading
  touches only the bounding box of its cone, so its cost does not grow with the room.
* Clamping to [l_min, l_max]. Without it a wall seen a thousand times needs a thousand
  contrary readings to disappear; clamped, a moved chair or a wrong early reading is
  undone by a bounded amount of contrary evidence (the map can change its mind).
* Growth on demand. The robot does not know the room's size; when a window leaves the
  grid the grid is padded by a whole chunk on that side (amortized), by whole cells,
  so every earlier cell keeps its world coordinates.
* Drops seen by the cliff sensors are occupied and sticky: sonars look over a stair
  edge and would otherwise clear it.
* Confirmation by a near echo. A sonar places its echo only on an arc z * fov wide
  (30 degrees: 1.05 m at 2 m), so from afar a doorway and the wall around it give the
  same reading and eq 3.47 paints the opening shut; no later reading from afar can
  tell them apart. A cell is exported as occupied only once an echo from nearer than
  ``confirm_range_m`` put occupied evidence on it (or a cliff sensor marked it);
  until then it is exported at most as ``unconfirmed_prob``, between the free and the
  occupied thresholds: the planner costs it as unknown, so a path may still try the
  opening, and the wall is confirmed once the robot comes that near. The default
  0.8 m is where the arc (0.42 m) becomes narrower than a passage 10 cm wider than
  the robot (0.43 m), so an echo that confirms a cell can no longer span such a
  passage from jamb to jamb. The log-odds themselves are kept whole (consensus and
  the shadow test read them); only the export waits for the confirmation.

Geometry as nav_msgs/OccupancyGrid: arrays are row-major [row = iy, col = ix], cell
(0, 0) has its lower-left corner at ``origin`` (odom frame), ``resolution`` metres per
cell. The 0..100 export keeps -1 for cells no reading has ever touched.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.special import expit, logit

from robovac_mapping.errors import MappingError
from robovac_mapping.inverse_sonar_model import SonarInverseModel

UNKNOWN = -1
FREE = 0
OCCUPIED = 100


def as_occupancy(occupancy) -> np.ndarray:
    """A 2-D integer grid of -1 / 0..100 as int16, or a MappingError saying what is off."""
    occ = np.asarray(occupancy)
    if occ.ndim != 2 or occ.size == 0:
        raise MappingError(f'occupancy must be a non-empty 2-D array, got shape {occ.shape}')
    if not np.issubdtype(occ.dtype, np.integer):
        raise MappingError(f'occupancy must be integer (int8), got {occ.dtype}')
    occ = occ.astype(np.int16)
    if np.any((occ < UNKNOWN) | (occ > OCCUPIED)):
        raise MappingError('occupancy values must be -1 or 0..100')
    return occ


@dataclass(frozen=True)
class GridConfig:
    """Size, clamps and export thresholds of the grid. Metres and log-odds."""

    resolution_m: float = 0.05        # 5 cm: the brush is 24 cm, the body 33 cm
    initial_width_m: float = 8.0      # a living room; the grid grows beyond it on demand
    initial_height_m: float = 8.0
    growth_chunk_m: float = 2.0       # pad by at least this when a window leaves the grid
    max_extent_m: float = 200.0       # refuse to grow past this (a diverged pose, not a house)
    l_min: float = -3.5               # p = 0.03: five on-axis echoes re-occupy a free cell;
    #                                   a confident free floor is what consensus relies on
    l_max: float = 3.5                # p = 0.97: a dozen on-axis free readings clear a wall
    prior_prob: float = 0.5           # p(m_i) of eq 3.37: nothing known
    occupied_thresh: float = 0.65     # export p >= this as 100 (map_server's default)
    free_thresh: float = 0.25         # export p <= this as 0; between: round(100 p)
    confirm_range_m: float = 0.8      # occupied is exported only where an echo from nearer
    #                                   than this gave evidence (0: off, every echo confirms)
    unconfirmed_prob: float = 0.6     # ... elsewhere at most this (between the thresholds)

    def __post_init__(self):
        for name in ('resolution_m', 'initial_width_m', 'initial_height_m', 'growth_chunk_m',
                     'max_extent_m'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise MappingError(f'{name} must be finite and > 0, got {value!r}')
        if max(self.initial_width_m, self.initial_height_m) > self.max_extent_m:
            raise MappingError(f'the initial size must not exceed max_extent_m '
                               f'{self.max_extent_m}')
        if not 0.0 < self.prior_prob < 1.0:
            raise MappingError(f'prior_prob must be in (0, 1), got {self.prior_prob}')
        if not 0.0 < self.free_thresh < self.occupied_thresh < 1.0:
            raise MappingError(f'need 0 < free_thresh < occupied_thresh < 1, got '
                               f'{self.free_thresh}, {self.occupied_thresh}')
        if not (math.isfinite(self.confirm_range_m) and self.confirm_range_m >= 0.0):
            raise MappingError(f'confirm_range_m must be finite and >= 0 (0: off), got '
                               f'{self.confirm_range_m!r}')
        if not self.free_thresh < self.unconfirmed_prob < self.occupied_thresh:
            raise MappingError(f'unconfirmed_prob must lie between free_thresh and '
                               f'occupied_thresh ({self.free_thresh}, {self.occupied_thresh}), '
                               f'got {self.unconfirmed_prob!r}')
        l0 = float(logit(self.prior_prob))
        if not (math.isfinite(self.l_min) and math.isfinite(self.l_max)
                and self.l_min < l0 < self.l_max):
            raise MappingError(f'need l_min < prior log-odds {l0:g} < l_max, got '
                               f'{self.l_min}, {self.l_max}')
        if expit(self.l_max) < self.occupied_thresh or expit(self.l_min) > self.free_thresh:
            raise MappingError('l_min/l_max must reach free_thresh/occupied_thresh, or no '
                               'cell could ever be exported as free/occupied')


class LogOddsGrid:
    """A growable log-odds occupancy grid fed by sonar readings and cliff drops."""

    def __init__(self, config: GridConfig | None = None, origin_xy=None):
        config = GridConfig() if config is None else config
        if not isinstance(config, GridConfig):
            raise MappingError(f'config must be a GridConfig, got {type(config).__name__}')
        self.config = config
        self.resolution = float(config.resolution_m)
        self.l0 = float(logit(config.prior_prob))
        nx = max(1, math.ceil(config.initial_width_m / self.resolution - 1e-9))
        ny = max(1, math.ceil(config.initial_height_m / self.resolution - 1e-9))
        if origin_xy is None:                  # centred on the odom origin (the dock)
            origin_xy = (-nx * self.resolution / 2.0, -ny * self.resolution / 2.0)
        self._base_origin = _xy(origin_xy, 'origin_xy')
        self._shift = np.zeros(2, dtype=np.int64)   # cells prepended on the -x, -y sides
        self._l = np.full((ny, nx), self.l0)
        self._observed = np.zeros((ny, nx), dtype=bool)
        self._drop = np.zeros((ny, nx), dtype=bool)
        self._confirmed = np.zeros((ny, nx), dtype=bool)   # a near echo or a drop

    # ------------------------------------------------------------------ geometry

    @property
    def origin(self) -> tuple[float, float]:
        """World (x, y) of the lower-left corner of cell (0, 0)."""
        return (self._base_origin[0] - self._shift[0] * self.resolution,
                self._base_origin[1] - self._shift[1] * self.resolution)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) = (height, width) in cells."""
        return self._l.shape

    @property
    def cell_shift(self) -> tuple[int, int]:
        """Cells added on the -x and -y sides since creation: (0, 0) of the first grid is
        cell (shift_x, shift_y) now. CoverageMap follows the growth through it."""
        return int(self._shift[0]), int(self._shift[1])

    def world_to_cell(self, x, y):
        """Indices (ix, iy) of the cell(s) containing world point(s) (may lie outside)."""
        ox, oy = self.origin
        ix = np.floor((np.asarray(x, dtype=float) - ox) / self.resolution).astype(np.int64)
        iy = np.floor((np.asarray(y, dtype=float) - oy) / self.resolution).astype(np.int64)
        return ix, iy

    def cell_to_world(self, ix, iy):
        """World (x, y) of the centre(s) of cell(s) (ix, iy)."""
        ox, oy = self.origin
        return (ox + (np.asarray(ix, dtype=float) + 0.5) * self.resolution,
                oy + (np.asarray(iy, dtype=float) + 0.5) * self.resolution)

    def contains(self, ix, iy):
        ny, nx = self.shape
        ix, iy = np.asarray(ix), np.asarray(iy)
        return (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)

    def ensure_contains(self, xmin: float, ymin: float, xmax: float, ymax: float) -> None:
        """Grow the grid so the box lies inside; pads by at least a chunk per side."""
        box = (xmin, ymin, xmax, ymax)
        if not all(math.isfinite(float(v)) for v in box) or xmin > xmax or ymin > ymax:
            raise MappingError(f'window must be finite with min <= max, got {box}')
        ny, nx = self.shape
        (ix0, ix1), (iy0, iy1) = self.world_to_cell([xmin, xmax], [ymin, ymax])
        need = [max(0, -int(ix0)), max(0, int(ix1) - (nx - 1)),
                max(0, -int(iy0)), max(0, int(iy1) - (ny - 1))]
        if not any(need):
            return
        chunk = max(1, round(self.config.growth_chunk_m / self.resolution))
        left, right, bottom, top = (max(n, chunk) if n else 0 for n in need)
        limit = self.config.max_extent_m / self.resolution + 1e-9
        if nx + left + right > limit or ny + bottom + top > limit:
            raise MappingError(f'window {box} would grow the grid past max_extent_m '
                               f'{self.config.max_extent_m} (a diverged pose?)')
        pad = ((bottom, top), (left, right))
        self._l = np.pad(self._l, pad, constant_values=self.l0)
        self._observed = np.pad(self._observed, pad, constant_values=False)
        self._drop = np.pad(self._drop, pad, constant_values=False)
        self._confirmed = np.pad(self._confirmed, pad, constant_values=False)
        self._shift += (left, bottom)

    def _window(self, box):
        """Row and column slices of the cells overlapping box (after ensure_contains)."""
        (ix0, ix1), (iy0, iy1) = self.world_to_cell([box[0], box[2]], [box[1], box[3]])
        return slice(int(iy0), int(iy1) + 1), slice(int(ix0), int(ix1) + 1)

    def _centres(self, rows: slice, cols: slice) -> np.ndarray:
        xs, _ = self.cell_to_world(np.arange(cols.start, cols.stop), 0)
        _, ys = self.cell_to_world(0, np.arange(rows.start, rows.stop))
        out = np.empty((ys.size, xs.size, 2))
        out[..., 0] = xs[None, :]
        out[..., 1] = ys[:, None]
        return out

    # ------------------------------------------------------------------ updates

    def integrate_sonar(self, sensor_pose, z: float, model: SonarInverseModel,
                        weight: float = 1.0):
        """Eq 3.46 for one reading over the cone's bounding box only, its log-odds
        scaled by ``weight`` in (0, 1] (a repeated reading, see mapper.py).

        Returns the (row, col) slices of the window updated (indices of the grid as it
        is after the call), or None if the reading carried no information.
        """
        if not isinstance(model, SonarInverseModel):
            raise MappingError(f'model must be a SonarInverseModel, got {type(model).__name__}')
        if not (isinstance(weight, (int, float)) and 0.0 < weight <= 1.0):
            raise MappingError(f'weight must be in (0, 1], got {weight!r}')
        if model.config.prior_prob != self.config.prior_prob:
            raise MappingError(f'the sonar model prior_prob {model.config.prior_prob} differs '
                               f'from the grid prior_prob {self.config.prior_prob}')
        box = model.footprint_bbox(sensor_pose, z)
        if box is None:
            return None
        self.ensure_contains(*box)
        rows, cols = self._window(box)
        window = self._l[rows, cols]                       # a view: updated in place
        prob = expit(window) if model.reads_map else None
        inc = model.increments(self._centres(rows, cols), sensor_pose, z, prob,
                               heard=self._confirmed[rows, cols]) - self.l0
        if weight != 1.0:
            inc *= weight
        inc[self._drop[rows, cols]] = 0.0                  # drops are sticky
        touched = inc != 0.0
        window += inc
        np.clip(window, self.config.l_min, self.config.l_max, out=window)
        self._observed[rows, cols] |= touched
        echo, z_used = model.classify(z)
        confirm = self.config.confirm_range_m
        if echo and (confirm <= 0.0 or z_used <= confirm):
            self._confirmed[rows, cols] |= inc > 0.0
        return rows, cols

    def mark_drop(self, x: float, y: float, radius_m: float = 0.0) -> int:
        """A drop (stair, step down) seen by a cliff sensor at (x, y): the cells within
        radius_m (at least the one containing the point) become occupied, and stay so
        whatever the sonars say later. Returns the number of cells marked."""
        x, y = _xy((x, y), 'drop position')
        if not (math.isfinite(radius_m) and radius_m >= 0.0):
            raise MappingError(f'radius_m must be finite and >= 0, got {radius_m}')
        self.ensure_contains(x - radius_m, y - radius_m, x + radius_m, y + radius_m)
        rows, cols = self._window((x - radius_m, y - radius_m, x + radius_m, y + radius_m))
        centres = self._centres(rows, cols)
        mask = np.hypot(centres[..., 0] - x, centres[..., 1] - y) <= radius_m
        ix, iy = self.world_to_cell(x, y)
        mask[int(iy) - rows.start, int(ix) - cols.start] = True
        self._l[rows, cols][mask] = self.config.l_max
        self._drop[rows, cols] |= mask
        self._observed[rows, cols] |= mask
        self._confirmed[rows, cols] |= mask
        return int(mask.sum())

    # ------------------------------------------------------------------ views and export

    @property
    def log_odds(self) -> np.ndarray:
        """The log-odds array (read-only view)."""
        view = self._l.view()
        view.flags.writeable = False
        return view

    @property
    def observed(self) -> np.ndarray:
        """Cells some reading (or drop) has touched (read-only view)."""
        view = self._observed.view()
        view.flags.writeable = False
        return view

    @property
    def drops(self) -> np.ndarray:
        view = self._drop.view()
        view.flags.writeable = False
        return view

    @property
    def confirmed(self) -> np.ndarray:
        """Cells a near echo (or a drop) gave occupied evidence (read-only view)."""
        view = self._confirmed.view()
        view.flags.writeable = False
        return view

    def probabilities(self) -> np.ndarray:
        """p(m_i) per cell, eq 3.44's inverse; never-observed cells at the prior."""
        return expit(self._l)

    def to_occupancy(self) -> np.ndarray:
        """int8 [row = iy, col = ix] as nav_msgs/OccupancyGrid: 100 where p >=
        occupied_thresh, 0 where p <= free_thresh, round(100 p) between, -1 never seen;
        a cell no near echo has confirmed is exported at most as unconfirmed_prob (module
        docstring)."""
        c = self.config
        p = expit(self._l)
        if c.confirm_range_m > 0.0:
            p = np.where(self._confirmed, p, np.minimum(p, c.unconfirmed_prob))
        out = np.rint(p * 100.0).astype(np.int8)
        out[p >= c.occupied_thresh] = OCCUPIED
        out[p <= c.free_thresh] = FREE
        out[~self._observed] = UNKNOWN
        return out

    @classmethod
    def from_occupancy(cls, occupancy, resolution: float, origin_xy,
                       config: GridConfig | None = None) -> LogOddsGrid:
        """A grid from an int8 0..100 / -1 array (e.g. map_io.load_map's), as if observed:
        -1 stays unknown, v becomes logit(v / 100) clamped to [l_min, l_max].
        ``origin_xy`` may be map_io's (x, y, yaw) if yaw is 0 (the grid is axis-aligned)."""
        origin_xy = tuple(origin_xy)
        if len(origin_xy) == 3:
            if not (math.isfinite(float(origin_xy[2])) and abs(float(origin_xy[2])) < 1e-9):
                raise MappingError(f'the grid is axis-aligned in odom: origin yaw must be 0, '
                                   f'got {origin_xy[2]}')
            origin_xy = origin_xy[:2]
        occ = as_occupancy(occupancy)
        config = GridConfig() if config is None else config
        ny, nx = occ.shape
        resolution = float(resolution)
        if not (math.isfinite(resolution) and resolution > 0):
            raise MappingError(f'resolution must be finite and > 0, got {resolution}')
        config = replace(config, resolution_m=resolution,
                         initial_width_m=nx * resolution, initial_height_m=ny * resolution,
                         max_extent_m=max(config.max_extent_m, nx * resolution,
                                          ny * resolution))
        grid = cls(config, origin_xy=origin_xy)
        known = occ >= 0
        p = np.clip(occ / 100.0, expit(config.l_min), expit(config.l_max))
        grid._l = np.where(known, np.clip(logit(p), config.l_min, config.l_max), grid.l0)
        grid._observed = known
        grid._drop = np.zeros_like(known)
        grid._confirmed = known.copy()       # the saved export already made the call
        return grid


def _xy(value, name):
    try:
        x, y = (float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise MappingError(f'{name} must be (x, y), got {value!r}') from exc
    if not (math.isfinite(x) and math.isfinite(y)):
        raise MappingError(f'{name} must be finite, got {value!r}')
    return x, y
