"""Dirt on the floor as discrete grains, the brush that picks them, the dirt sensor.

A grain is tested once each time it ENTERS the brush footprint (a pass) and is
picked with probability ``pickup_efficiency``; a missed grain stays until the
brush leaves it and comes back. So a dirty patch needs several passes, and a
robot that sits still does not keep cleaning. The footprint is a rectangle
``brush_width_m`` across (perpendicular to the heading) by ``brush_depth_m``
along the heading, centred at the robot centre.

Fast motion is swept, not sampled: between two updates the pose is interpolated
in sub-steps of at most half the brush depth, so no grain is jumped over. A jump
needing more than ``max_substeps`` sub-steps is treated as a teleport (reset,
respawn): only the final pose is tested. Grains the brush covers while the vacuum
is off are not tested; they need a new pass with it on.

The dirt detector (a piezo plate behind the brush in real robots) reports grains
per second over a window, with Gaussian noise, clipped at zero.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class DirtConfigError(ValueError):
    """A dirt configuration or patch that cannot be built."""


@dataclass(frozen=True)
class DirtConfig:
    """Brush and detector parameters."""

    pickup_efficiency: float = 0.6   # probability a grain is picked in one pass
    detect_noise_std: float = 2.0    # grains/s, std of the detector's rate reading
    detect_rate_hz: float = 10.0     # Hz, detector output rate (window = 1 / rate)
    max_substeps: int = 64           # sweep sub-steps per update before it counts as a teleport

    def __post_init__(self):
        if not (0.0 <= self.pickup_efficiency <= 1.0):
            raise DirtConfigError(f'pickup_efficiency must be in [0, 1], got '
                                  f'{self.pickup_efficiency}')
        if not (self.detect_noise_std >= 0.0 and math.isfinite(self.detect_noise_std)):
            raise DirtConfigError(f'detect_noise_std must be finite and >= 0, got '
                                  f'{self.detect_noise_std}')
        if not (self.detect_rate_hz > 0.0 and math.isfinite(self.detect_rate_hz)):
            raise DirtConfigError(f'detect_rate_hz must be positive, got {self.detect_rate_hz}')
        if int(self.max_substeps) != self.max_substeps or self.max_substeps < 1:
            raise DirtConfigError(f'max_substeps must be a positive integer, got '
                                  f'{self.max_substeps}')


def points_in_polygon(points, polygon) -> np.ndarray:
    """Even-odd rule: (M,) bool, True where points (M, 2) lie inside polygon (N, 2)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    poly = np.asarray(polygon, dtype=float).reshape(-1, 2)
    x, y = pts[:, 0], pts[:, 1]
    inside = np.zeros(pts.shape[0], dtype=bool)
    xj, yj = poly[-1]
    for xi, yi in poly:
        crosses = (yi > y) != (yj > y)
        if yj != yi:
            x_cross = xi + (xj - xi) * (y - yi) / (yj - yi)
            inside ^= crosses & (x < x_cross)
        xj, yj = xi, yi
    return inside


def _polygon_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class DirtField:
    """All grains of a world, spread uniformly inside their patch polygons."""

    def __init__(self, patches, rng: np.random.Generator, config: DirtConfig = DirtConfig()):
        if not isinstance(config, DirtConfig):
            raise DirtConfigError(f'config must be a DirtConfig, got {type(config).__name__}')
        self.config = config
        self._rng = rng
        chunks, ids = [], []
        for k, patch in enumerate(patches):
            try:
                polygon, grains = patch
            except (TypeError, ValueError):
                raise DirtConfigError(f'patch {k} must be (polygon (N, 2), grains), got {patch!r}')
            poly = np.asarray(polygon, dtype=float)
            if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3 \
                    or not np.all(np.isfinite(poly)):
                raise DirtConfigError(f'patch {k}: polygon must be (N >= 3, 2) finite vertices')
            if isinstance(grains, bool) or int(grains) != grains or grains < 0:
                raise DirtConfigError(f'patch {k}: grains must be a non-negative integer, '
                                      f'got {grains}')
            if _polygon_area(poly) <= 1e-9:
                raise DirtConfigError(f'patch {k}: polygon has no area')
            pts = self._spread(poly, int(grains), k)
            chunks.append(pts)
            ids.append(np.full(len(pts), k, dtype=int))
        self.positions = np.vstack(chunks) if chunks else np.zeros((0, 2))
        self.patch_ids = np.concatenate(ids) if ids else np.zeros(0, dtype=int)
        self.alive = np.ones(len(self.positions), dtype=bool)
        self._inside = np.zeros(len(self.positions), dtype=bool)
        self._pose = None

    def _spread(self, poly: np.ndarray, n: int, k: int) -> np.ndarray:
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        frac = _polygon_area(poly) / float(np.prod(hi - lo))
        out, have = [], 0
        for _ in range(1000):
            if have >= n:
                break
            batch = int((n - have) / max(frac, 1e-3) * 1.2) + 16
            cand = self._rng.uniform(lo, hi, size=(batch, 2))
            cand = cand[points_in_polygon(cand, poly)]
            out.append(cand)
            have += len(cand)
        if have < n:
            raise DirtConfigError(f'patch {k}: could not place {n} grains in its polygon')
        return np.vstack(out)[:n] if out else np.zeros((0, 2))

    @property
    def total(self) -> int:
        return int(len(self.positions))

    @property
    def remaining(self) -> int:
        return int(np.count_nonzero(self.alive))

    @property
    def removed(self) -> int:
        return self.total - self.remaining

    def remaining_in_patch(self, k: int) -> int:
        return int(np.count_nonzero(self.alive & (self.patch_ids == k)))

    def remaining_positions(self) -> np.ndarray:
        """(R, 2) world positions of the grains still on the floor (for evaluation/plots)."""
        return self.positions[self.alive].copy()

    def update(self, robot_xy, yaw: float, brush_width_m: float, brush_depth_m: float,
               vacuum_on: bool) -> int:
        """Move the brush to the new pose; returns the number of grains picked."""
        if not (brush_width_m > 0.0 and brush_depth_m > 0.0):
            raise DirtConfigError('brush_width_m and brush_depth_m must be positive, got '
                                  f'{brush_width_m}, {brush_depth_m}')
        xy = np.asarray(robot_xy, dtype=float).reshape(2)
        yaw = float(yaw)
        if not (np.all(np.isfinite(xy)) and math.isfinite(yaw)):
            raise DirtConfigError(f'robot pose must be finite, got {robot_xy}, {yaw}')
        if self._pose is None:
            poses = [(xy, yaw)]
        else:
            p0, y0 = self._pose
            dyaw = _wrap(yaw - y0)
            travel = float(np.linalg.norm(xy - p0)) + abs(dyaw) * math.hypot(
                brush_width_m, brush_depth_m) / 2.0
            n = max(1, math.ceil(travel / (0.5 * brush_depth_m)))
            if n > self.config.max_substeps:
                poses = [(xy, yaw)]
            else:
                poses = [(p0 + (xy - p0) * (i / n), y0 + dyaw * (i / n)) for i in range(1, n + 1)]
        self._pose = (xy, yaw)
        if self.total == 0:
            return 0
        half_w, half_d = brush_width_m / 2.0, brush_depth_m / 2.0
        reach = math.hypot(half_w, half_d)
        # Only grains near the swept path can be (or have been) under the brush.
        # A grain outside this box is not under the brush now, so its flag resets.
        centres = np.array([p for p, _ in poses])
        lo, hi = centres.min(axis=0) - reach, centres.max(axis=0) + reach
        near = np.all((self.positions >= lo) & (self.positions <= hi), axis=1) & self.alive
        self._inside &= near
        idx = np.nonzero(near)[0]
        picked = 0
        if len(idx):
            pts = self.positions[idx]
            inside = self._inside[idx]
            alive = np.ones(len(idx), dtype=bool)
            for p, th in poses:
                d = pts - p
                c, s = math.cos(th), math.sin(th)
                along = c * d[:, 0] + s * d[:, 1]
                across = -s * d[:, 0] + c * d[:, 1]
                now = (np.abs(along) <= half_d) & (np.abs(across) <= half_w) & alive
                entering = now & ~inside
                if vacuum_on and np.any(entering):
                    hit = entering & (self._rng.random(len(idx)) < self.config.pickup_efficiency)
                    alive &= ~hit
                    now &= ~hit
                    picked += int(np.count_nonzero(hit))
                inside = now
            self.alive[idx] = alive
            self._inside[idx] = inside & alive
        return picked


class DirtDetector:
    """Noisy grains-per-second reading of what the brush just picked up."""

    def __init__(self, config: DirtConfig, rng: np.random.Generator):
        if not isinstance(config, DirtConfig):
            raise DirtConfigError(f'config must be a DirtConfig, got {type(config).__name__}')
        self.config = config
        self._rng = rng

    @property
    def window_s(self) -> float:
        """The detector's integration window, 1 / detect_rate_hz."""
        return 1.0 / self.config.detect_rate_hz

    def rate(self, picked_in_window: int, window_s: float) -> float:
        """Grains/s picked over the last ``window_s`` seconds, noisy, never negative."""
        if not (window_s > 0.0 and math.isfinite(window_s)):
            raise DirtConfigError(f'window_s must be positive and finite, got {window_s}')
        noise = self.config.detect_noise_std * self._rng.standard_normal()
        r = picked_in_window / window_s + noise
        return float(max(r, 0.0))
