"""Where the brush has been: the seed's 2-bit coverage map.

Seed section 3.1 (the mapping subsystem): the probabilistic map "is regularly saved
back into the global map as a 2 bit-map, with the four values representing open (00),
unknown (01), cleaned (10) and obstructed (11)", which the navigation uses to plan.
Here the occupancy part of those four states stays in the log-odds grid (it changes
with every reading); this module keeps only what the sonars cannot know, which cells
the brush has swept, and combines both on demand:

* OBSTRUCTED: the occupancy map says occupied (also if swept: the obstacle is there now),
* CLEANED: swept by the brush (floor, whatever the sonars have or have not seen there),
* OPEN: the occupancy map says free, not yet swept,
* UNKNOWN: everything else (never seen, or seen but uncertain).

The coverage map shares the occupancy grid's geometry (resolution, origin, shape) and
follows its growth, so the two arrays always line up cell for cell as two
nav_msgs/OccupancyGrid messages with the same info. The /coverage_map export follows
interfaces.md: 100 cleaned, 0 free but not yet cleaned, -1 unknown or occupied.

The brush is a rectangle across the body through its centre (robot_geometry.py:
0.24 m wide, 0.04 m deep); a move sweeps the union of that rectangle along the
interpolated poses. A cell counts as swept when its centre is under the brush.
"""
from __future__ import annotations

import math
from enum import IntEnum

import numpy as np

from robovac_mapping.errors import MappingError
from robovac_mapping.inverse_sonar_model import as_pose, wrap_angle
from robovac_mapping.log_odds_grid import FREE, OCCUPIED, UNKNOWN, LogOddsGrid


class CoverageState(IntEnum):
    """The seed's 2-bit codes."""

    OPEN = 0b00
    UNKNOWN = 0b01
    CLEANED = 0b10
    OBSTRUCTED = 0b11


_MAX_SEGMENT_M = 0.25      # long moves are swept in pieces, so the work stays local


class CoverageMap:
    """Swept cells on the grid of a LogOddsGrid."""

    def __init__(self, grid: LogOddsGrid):
        if not isinstance(grid, LogOddsGrid):
            raise MappingError(f'grid must be a LogOddsGrid, got {type(grid).__name__}')
        self.grid = grid
        self._cleaned = np.zeros(grid.shape, dtype=bool)
        self._shift = grid.cell_shift

    # ------------------------------------------------------------------ geometry

    @property
    def resolution(self) -> float:
        return self.grid.resolution

    @property
    def origin(self) -> tuple[float, float]:
        return self.grid.origin

    @property
    def shape(self) -> tuple[int, int]:
        return self.grid.shape

    @property
    def cleaned(self) -> np.ndarray:
        """Boolean [row = iy, col = ix]: swept by the brush (a copy)."""
        self._sync()
        return self._cleaned.copy()

    def _sync(self) -> None:
        """Follow the occupancy grid's growth: pad so old cells keep their place."""
        shift = self.grid.cell_shift
        if shift == self._shift and self._cleaned.shape == self.grid.shape:
            return
        dx, dy = shift[0] - self._shift[0], shift[1] - self._shift[1]
        grown = np.zeros(self.grid.shape, dtype=bool)
        h, w = self._cleaned.shape
        grown[dy:dy + h, dx:dx + w] = self._cleaned
        self._cleaned = grown
        self._shift = shift

    # ------------------------------------------------------------------ sweeping

    def sweep(self, pose_from, pose_to, brush_width_m: float, brush_depth_m: float) -> int:
        """Mark the cells under the brush moving from pose_from to pose_to ((x, y, yaw) of
        base_link, odom frame; the caller calls this only while the vacuum is on).
        Returns the number of cells newly cleaned."""
        a, b = as_pose(pose_from, 'pose_from'), as_pose(pose_to, 'pose_to')
        for name, v in (('brush_width_m', brush_width_m), ('brush_depth_m', brush_depth_m)):
            if not (math.isfinite(v) and v > 0.0):
                raise MappingError(f'{name} must be finite and > 0, got {v!r}')
        dist = math.hypot(b[0] - a[0], b[1] - a[1])
        dyaw = float(wrap_angle(b[2] - a[2]))
        pieces = max(1, math.ceil(dist / _MAX_SEGMENT_M))
        newly = 0
        for k in range(pieces):
            t0, t1 = k / pieces, (k + 1) / pieces
            newly += self._sweep_piece(_lerp(a, b, dyaw, t0), _lerp(a, b, dyaw, t1),
                                       brush_width_m, brush_depth_m)
        return newly

    def _sweep_piece(self, a, b, width, depth) -> int:
        dist = math.hypot(b[0] - a[0], b[1] - a[1])
        dyaw = float(wrap_angle(b[2] - a[2]))
        # Step so that no point of the brush moves more than half a cell (or half its
        # depth) between samples: the union of the rectangles has no gaps.
        step = 0.5 * min(self.resolution, depth)
        travel = dist + abs(dyaw) * 0.5 * math.hypot(width, depth)
        n = max(1, math.ceil(travel / step))
        t = np.linspace(0.0, 1.0, n + 1)
        xs = a[0] + t * (b[0] - a[0])
        ys = a[1] + t * (b[1] - a[1])
        yaws = a[2] + t * dyaw
        margin = 0.5 * math.hypot(width, depth)
        box = (xs.min() - margin, ys.min() - margin, xs.max() + margin, ys.max() + margin)
        self.grid.ensure_contains(*box)
        self._sync()
        (ix0, ix1), (iy0, iy1) = self.grid.world_to_cell([box[0], box[2]], [box[1], box[3]])
        cx, _ = self.grid.cell_to_world(np.arange(ix0, ix1 + 1), 0)
        _, cy = self.grid.cell_to_world(0, np.arange(iy0, iy1 + 1))
        # Cell centres relative to each sample: (samples, rows, cols).
        rx = cx[None, None, :] - xs[:, None, None]
        ry = cy[None, :, None] - ys[:, None, None]
        c, s = np.cos(yaws)[:, None, None], np.sin(yaws)[:, None, None]
        along = rx * c + ry * s
        across = -rx * s + ry * c
        under = (np.abs(along) <= depth / 2.0) & (np.abs(across) <= width / 2.0)
        swept = under.any(axis=0)
        region = self._cleaned[iy0:iy1 + 1, ix0:ix1 + 1]
        newly = int(np.count_nonzero(swept & ~region))
        region |= swept
        return newly

    # ------------------------------------------------------------------ states and export

    def states(self, occupancy, occupied_value: int = 65, free_value: int = 25) -> np.ndarray:
        """uint8 2-bit state per cell from the occupancy export (LogOddsGrid.to_occupancy,
        same shape): OBSTRUCTED where >= occupied_value, CLEANED where swept, OPEN where
        0..free_value, UNKNOWN elsewhere."""
        occ = self._check(occupancy)
        out = np.full(occ.shape, CoverageState.UNKNOWN, dtype=np.uint8)
        out[(occ >= FREE) & (occ <= free_value)] = CoverageState.OPEN
        out[self._cleaned] = CoverageState.CLEANED
        out[occ >= occupied_value] = CoverageState.OBSTRUCTED
        return out

    def to_occupancy(self, occupancy, occupied_value: int = 65,
                     free_value: int = 25) -> np.ndarray:
        """int8 for /coverage_map: 100 cleaned, 0 free but not yet cleaned, -1 unknown or
        occupied (interfaces.md)."""
        st = self.states(occupancy, occupied_value, free_value)
        out = np.full(st.shape, UNKNOWN, dtype=np.int8)
        out[st == CoverageState.CLEANED] = OCCUPIED
        out[st == CoverageState.OPEN] = FREE
        return out

    def cleaned_fraction(self, free_mask) -> float:
        """Fraction of the cells of free_mask (boolean, grid shape) that are swept; 0.0
        when the mask is empty (nothing known to clean is not "done")."""
        mask = np.asarray(free_mask)
        self._sync()
        if mask.shape != self._cleaned.shape or mask.dtype != bool:
            raise MappingError(f'free_mask must be a bool array of shape {self._cleaned.shape}, '
                               f'got {mask.dtype} {mask.shape}')
        total = int(np.count_nonzero(mask))
        if total == 0:
            return 0.0
        return np.count_nonzero(mask & self._cleaned) / total

    def _check(self, occupancy) -> np.ndarray:
        occ = np.asarray(occupancy)
        self._sync()
        if occ.shape != self._cleaned.shape:
            raise MappingError(f'occupancy has shape {occ.shape}, the coverage map '
                               f'{self._cleaned.shape} (export both after the same update)')
        return occ.astype(np.int16)


def _lerp(a, b, dyaw, t):
    return (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * dyaw)

