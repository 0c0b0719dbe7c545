"""The mapping pipeline without ROS: poses, sonar and cliff readings in; the log-odds
map (seed section 3.2.2) and the coverage map out. The occupancy_grid node and the
mapping benchmark both run this one class.

Poses are the localization's estimate in the odom frame (the seed maps with known
poses, no SLAM). A sonar reading is placed with the mount of its sensor; a cliff
reading longer than ``drop_threshold_m`` on ``cliff_confirm_readings`` readings in a
row marks the floor ahead of that wheel as a drop (a single reading may be the IR
sensor's dropout, which the simulator models as the real ones have it). While two
sensors both stand over a drop, the edge between them is marked too: the front rim
between the corners is over it as well (a floor tongue narrower than the sensors'
0.235 m spacing aside), and with only the corners marked, the map showed a lane
between two bars of drops leading straight into the hole, which the planner's start
snap took (bench-motion living_room: the robot backed off the edge, was sent forward
along the lane and fell).

Repeated readings: eq 3.46 adds each reading's log-odds as if its error were
independent of the last one's. From a sonar that has not moved, it is not: a wall met
at a grazing angle mirrors the pulse away on every ping alike, so a robot standing
still 20 s beside a wall (a pause, a hold in front of a passage) used to clear the
wall reading by reading. The k-th reading of a sonar from within ``repeat_distance_m``
and ``repeat_angle_rad`` of the pose of its first one, with a range within
``repeat_range_m`` of it, weighs 1/k: what a still sensor says grows like log k, so a
gap seen from close range still opens (ten readings weigh 2.9 first readings) and a
wall takes minutes instead of seconds to erode.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .coverage_map import CoverageMap
from .errors import MappingError
from .inverse_sonar_model import SonarInverseModel, SonarModelConfig
from .log_odds_grid import GridConfig, LogOddsGrid
from .map_io import load_map, save_map


def _default_sonars() -> dict:
    # HC-SR04 at the front rim, 0.15 m from the centre, at +40 / 0 / -40 degrees
    return {name: (0.15 * math.cos(math.radians(a)), 0.15 * math.sin(math.radians(a)),
                   math.radians(a)) for name, a in (('left', 40.0), ('center', 0.0),
                                                    ('right', -40.0))}


@dataclass(frozen=True)
class MapperConfig:
    """Sensor mounts in base_link (x, y[, yaw]) and the cliff and brush geometry."""

    sonar_mounts: dict = field(default_factory=_default_sonars)
    cliff_mounts: dict = field(default_factory=lambda: {'left': (0.11, 0.1175),
                                                        'right': (0.11, -0.1175)})
    drop_threshold_m: float = 0.06      # floor at 0.03 m; longer (or +inf) is a drop
    cliff_confirm_readings: int = 2     # readings in a row before a drop is marked
    drop_radius_m: float = 0.05         # marked around the sensor's footprint
    brush_width_m: float = 0.24
    brush_depth_m: float = 0.04
    repeat_distance_m: float = 0.01     # a sonar this close to where it was ...
    repeat_angle_rad: float = 0.02      # ... and turned less than this ...
    repeat_range_m: float = 0.08        # ... reading a range this close: a repeat, 1/k
    #                                     (0: every reading weighs 1)
    grid: GridConfig = field(default_factory=GridConfig)
    sonar: SonarModelConfig = field(default_factory=SonarModelConfig)

    def __post_init__(self):
        for name in ('drop_threshold_m', 'drop_radius_m', 'brush_width_m', 'brush_depth_m',
                     'repeat_distance_m', 'repeat_angle_rad', 'repeat_range_m'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise MappingError(f'{name} must be finite and >= 0, got {value!r}')
        if int(self.cliff_confirm_readings) != self.cliff_confirm_readings or \
                self.cliff_confirm_readings < 1:
            raise MappingError('cliff_confirm_readings must be a whole number >= 1, got '
                               f'{self.cliff_confirm_readings!r}')
        for kind, mounts, size in (('sonar', self.sonar_mounts, 3),
                                   ('cliff', self.cliff_mounts, 2)):
            for name, mount in mounts.items():
                if len(mount) != size or not all(math.isfinite(float(v)) for v in mount):
                    raise MappingError(f'{kind} mount {name!r} must be {size} finite numbers, '
                                       f'got {mount!r}')


def compose(pose, mount) -> tuple:
    """A mount (x, y[, yaw]) in base_link placed at a pose (x, y, yaw) in odom."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    mx, my = mount[0], mount[1]
    myaw = mount[2] if len(mount) > 2 else 0.0
    return x + c * mx - s * my, y + s * mx + c * my, yaw + myaw


class OccupancyMapper:
    def __init__(self, config: MapperConfig | None = None):
        self.config = MapperConfig() if config is None else config
        self.model = SonarInverseModel(self.config.sonar)
        self.grid = LogOddsGrid(self.config.grid)
        self.coverage = CoverageMap(self.grid)
        self._cliff_run = {name: 0 for name in self.config.cliff_mounts}
        self._last_pose = None
        self._repeats = {}                  # sonar -> (pose, range, k) of its first reading
        self.counts = {'sonar': 0, 'sonar_ignored': 0, 'drops': 0, 'bad_pose': 0,
                       'sonar_repeats': 0}

    def on_pose(self, pose, vacuum_on: bool) -> None:
        """A new pose estimate; the brush sweeps from the last one while the vacuum runs."""
        if not all(math.isfinite(v) for v in pose):
            self.counts['bad_pose'] += 1
            return
        if vacuum_on and self._last_pose is not None:
            self.coverage.sweep(self._last_pose, pose, self.config.brush_width_m,
                                self.config.brush_depth_m)
        self._last_pose = tuple(pose)

    def on_sonar(self, name: str, range_m: float, pose) -> bool:
        """Fuse one reading of sonar ``name`` taken at ``pose``; False if it was unusable."""
        mount = self.config.sonar_mounts.get(name)
        if mount is None or not all(math.isfinite(v) for v in pose) or math.isnan(range_m):
            self.counts['sonar_ignored'] += 1
            return False
        sensor = compose(pose, mount)
        weight = self._repeat_weight(name, sensor, float(range_m))
        self.grid.integrate_sonar(sensor, float(range_m), self.model, weight)
        self.counts['sonar'] += 1
        return True

    def _repeat_weight(self, name: str, sensor, z: float) -> float:
        """1/k for the k-th reading of a still sonar reading the same range (module
        docstring), 1 for a reading from a new place or of a new range."""
        c = self.config
        if c.repeat_range_m <= 0.0:
            return 1.0
        last = self._repeats.get(name)
        if last is not None:
            (x, y, yaw), z0, k = last
            same_range = (z == z0) or (math.isfinite(z) and math.isfinite(z0)
                                       and abs(z - z0) <= c.repeat_range_m)
            turned = abs(math.remainder(sensor[2] - yaw, math.tau))
            if same_range and math.hypot(sensor[0] - x, sensor[1] - y) <= c.repeat_distance_m \
                    and turned <= c.repeat_angle_rad:
                self._repeats[name] = (last[0], z0, k + 1)
                self.counts['sonar_repeats'] += 1
                return 1.0 / (k + 1)
        self._repeats[name] = (tuple(sensor), z, 1)
        return 1.0

    def on_cliff(self, name: str, range_m: float, pose) -> bool:
        """True when this reading confirmed a drop and marked it."""
        mount = self.config.cliff_mounts.get(name)
        if mount is None or not all(math.isfinite(v) for v in pose) or math.isnan(range_m):
            return False
        if range_m <= self.config.drop_threshold_m:
            self._cliff_run[name] = 0
            return False
        self._cliff_run[name] += 1
        if self._cliff_run[name] < self.config.cliff_confirm_readings:
            return False
        x, y, _ = compose(pose, mount)
        radius = self.config.drop_radius_m
        self.grid.mark_drop(x, y, radius)
        for other, run in self._cliff_run.items():
            if other != name and run >= self.config.cliff_confirm_readings:
                ox, oy, _ = compose(pose, self.config.cliff_mounts[other])
                n = max(1, math.ceil(math.hypot(ox - x, oy - y) / (0.5 * self.grid.resolution)))
                for k in range(1, n):
                    self.grid.mark_drop(x + (ox - x) * k / n, y + (oy - y) * k / n, radius)
        self.counts['drops'] += 1
        return True

    # ------------------------------------------------------------------ output

    def occupancy(self) -> np.ndarray:
        return self.grid.to_occupancy()

    def coverage_occupancy(self, occupancy: np.ndarray | None = None) -> np.ndarray:
        """/coverage_map's values; pass the map's export if it is at hand already."""
        return self.coverage.to_occupancy(self.occupancy() if occupancy is None else occupancy)

    def save(self, stem) -> None:
        """map_server files: <stem>.yaml/.pgm for the map, <stem>_coverage.* for coverage."""
        origin = (*self.grid.origin, 0.0)
        occupancy = self.occupancy()
        save_map(stem, occupancy, self.grid.resolution, origin)
        save_map(f'{stem}_coverage', self.coverage_occupancy(occupancy), self.grid.resolution,
                 origin)

    def load(self, yaml_path) -> None:
        """Start from a saved map (its log-odds from the 0..100 values; coverage restarts)."""
        occupancy, resolution, origin = load_map(yaml_path)
        if abs(resolution - self.config.grid.resolution_m) > 1e-9:
            raise MappingError(f'{yaml_path}: resolution {resolution} differs from the '
                               f'configured {self.config.grid.resolution_m}')
        self.grid = LogOddsGrid.from_occupancy(occupancy, resolution, origin, self.config.grid)
        self.coverage = CoverageMap(self.grid)
