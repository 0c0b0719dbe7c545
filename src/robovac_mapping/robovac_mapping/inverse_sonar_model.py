"""Inverse sensor model of the HC-SR04 sonar: what one reading says about each grid cell.

Seed section 3.2.2, "Measurement model". A sonar reports only the range z to the
nearest echo anywhere in its 30 degree cone, so a reading says: the cells of the cone
nearer than z are free, *some* cell on the arc at range z is occupied, and nothing is
known behind it. This module turns one reading into h(m_i, x_t, z_t), the log-odds
each cell receives in the update of eq 3.46 (log_odds_grid.py applies it).

* Along the axis, eq 3.47: p_LOW up to z - d1, a linear rise to p_HIGH across
  z +- d1 (the range noise), p_HIGH up to z + d2 (the obstacle's thickness), a linear
  fall back to the prior p0 across z + d2 .. z + d3, p0 (no information) beyond.
  The printed equation has three typos, corrected here so that it is continuous and
  agrees with the seed's own text: the first case is d <= z - d1 (not z + d1), the
  rise is (d - z + d1) / (2 d1), and the fall is (d - z - d2) / (d3 - d2).
* Across the cone, eqs 3.49-3.51: the confidence is weighted by a Gaussian of the
  angle theta off the axis, because echoes off the axis are the least reliable. Eq
  3.50 is printed with (1 - theta) for theta > 0, which would put the peak at 1 rad,
  outside a 0.26 rad half cone, and make the weight jump at theta = 0; it is read as
  the symmetric Gaussian of |theta|. The pdf's 1/(sigma sqrt(2 pi)) is dropped so the
  weight is 1 on the axis: with it s_theta p exceeds 1 for any sigma < 0.4 rad and
  the log of eq 3.51 is undefined (it would only rescale l_occ and l_free anyway).
  The weight scales the *information* in p, p - p0, i.e. eq 3.51 is
  h = logit(p0 + s_theta (p - p0)). Read literally (logit(s_theta p)), every cell
  behind the obstacle (p = p0) and every arc cell at the cone's rim (s -> 0) would
  receive strong free evidence, contradicting "no information" in the seed's text.
  Outside the cone s = 0: no information.
* No echo (range = +inf per REP-117, or >= max range): nothing reflected within the
  cone, but a wall met at a grazing angle reflects the pulse away and returns
  nothing either, so only weak free evidence (``no_echo_weight``) out to
  ``no_echo_range_m``.
* "Recurrent consensus" (the seed keeps the probabilistic map so that cells are
  decided by consensus over many readings): raw eqs 3.47-3.51 mark the *whole* arc
  occupied, although the echo came from one place on it. When a wall is seen
  obliquely the echo comes from the cone's rim, where the angle weight is smallest,
  and the raw model paints a phantom arc across free floor where it is largest.
  With ``consensus`` on and the map's current probabilities given, the arc's
  occupied log-odds mass (the sum of its positive h - l0) is shared out in
  proportion to eqs 3.47-3.51's weight times the odds p / (1 - p) that each arc
  cell is still occupied: cells other readings have already seen through get almost
  nothing, cells the map believes occupied or knows nothing about take the echo.
  Odds, not p: p saturates (0.03 .. 0.97 between the clamps, a contrast of 30),
  the odds span 1000. The total mass is exactly what eqs 3.47-3.51 give, no cell
  is capped (the grid's l_max bounds every cell anyway), and on a map that knows
  nothing (all p0), or one that is uniform along the arc, it equals the raw model.
  The free part of the reading is left as eqs 3.47-3.51 give it. In the synthetic
  4 m room of tests/mapping/test_synthetic_room.py the raw model leaves ~1150
  phantom obstacle cells on the floor, consensus none, both finding the walls.
* Grazing walls: a smooth wall met by the ray beyond ~60 degrees of incidence mirrors
  the pulse away, so a cone sliding along a wall (the robot driving beside it) sees
  through the wall's stretch inside the cone, and eqs 3.47-3.51 clear it: in
  bench-motion a 0.1 m wall beside the path opened 0.35 m holes from one pass, and the
  planner routed through them. Where the map already holds a cell occupied (p > 0.5),
  an echo from near put that there (log_odds_grid's confirmation: far arcs are wide,
  their phantoms must stay clearable), and its occupied neighbours within
  ``grazing_window_m`` line up (the second moments of their belief: a wall, not a
  corner or a pillar), the reading's free evidence on it is scaled by
  ``grazing_free_weight`` when the ray from the sonar meets that line beyond
  ``grazing_angle_rad`` of its normal (an echo is rare there) and dropped beyond
  ``mirror_angle_rad`` (none comes back: a long drive beside a wall would otherwise
  wear it away a tenth at a time). Rays that face the wall, such as those
  looking through a passage, clear it as before; floor cells (p <= 0.5) are untouched.

Pure numpy: no ROS. Poses are the sonar's (x, y, yaw) in the odom frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.ndimage import minimum_filter1d
from scipy.special import expit, logit

from robovac_mapping.errors import MappingError

_P_EPS = 1e-9          # keeps the odds of a cell finite
_LINE_MIN = 0.5        # (l1 - l2) / (l1 + l2) of the belief's second moments: a line


@dataclass(frozen=True)
class SonarModelConfig:
    """Parameters of eqs 3.47-3.51 for the HC-SR04. Metres, radians, log-odds.

    l_occ and l_free are the log-odds of the seed's p_HIGH and p_LOW; prior_prob is
    p0, the prior p(m_i) of eq 3.37 (it must equal the grid's, see log_odds_grid.py).
    """

    fov_rad: float = 0.5236          # total cone angle, as in sensor_msgs/Range (30 deg)
    min_range_m: float = 0.02        # closer targets read as min range (HC-SR04)
    max_range_m: float = 4.0         # a reading >= this is "no echo"
    d1_m: float = 0.04               # half width of the rise: 2 sigma of the range noise
    #                                  (3 mm + 1 % of range) at 1.7 m
    d2_m: float = 0.06               # occupied out to z + d2: a sonar sees a surface, and
    #                                  0.10 thickened every pillar (bench-mapping)
    d3_m: float = 0.10               # back to the prior at z + d3
    l_occ: float = 0.85              # log-odds of p_HIGH = 0.70
    l_free: float = -0.8             # log-odds of p_LOW = 0.31 (walls the map is sure of
    #                                  are shadow-protected, below, so free may be strong)
    prior_prob: float = 0.5          # p0: no information
    angle_sigma_rad: float = 0.25    # eq 3.50's sigma: the rim (15 deg) keeps 58 %
    no_echo_range_m: float = 1.5     # a missing echo clears this far ...
    no_echo_weight: float = 0.2      # ... with this fraction of the free evidence (0: off)
    consensus: bool = True           # share the arc's occupied evidence by the map's belief
    shadow_prob: float = 0.9         # free evidence stops behind cells this sure to be
    #                                  occupied (0: off): a long multipath echo has
    #                                  passed a wall the map knows, it did not see past it
    shadow_bin_rad: float = 0.02     # bearing bins of the shadow test
    grazing_angle_rad: float = 1.05  # a wall the ray meets beyond this incidence (60 deg)
    #                                  echoes rarely: its free evidence is ...
    grazing_free_weight: float = 0.1  # ... scaled by this on cells the map holds
    #                                  occupied and lined up as a wall (1: off) ...
    mirror_angle_rad: float = 1.30   # ... and dropped beyond this (74.5 deg: a mirror)
    grazing_window_m: float = 0.15   # radius of the neighbourhood a wall's line is read from
    grazing_min_mass: float = 0.5    # ... which must hold at least this sum of p - 0.5 (a
    #                                  wall's stretch, not a stray cell or two)

    def __post_init__(self):
        for name in ('fov_rad', 'max_range_m', 'd1_m', 'd2_m', 'd3_m', 'angle_sigma_rad'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise MappingError(f'{name} must be finite and > 0, got {value!r}')
        if not self.fov_rad < math.pi:
            raise MappingError(f'fov_rad must be < pi, got {self.fov_rad}')
        if not (math.isfinite(self.min_range_m) and 0.0 <= self.min_range_m < self.max_range_m):
            raise MappingError(
                f'need 0 <= min_range_m < max_range_m, got {self.min_range_m}, {self.max_range_m}')
        if not self.d1_m <= self.d2_m <= self.d3_m:
            raise MappingError(f'need d1_m <= d2_m <= d3_m (eq 3.47), got '
                               f'{self.d1_m}, {self.d2_m}, {self.d3_m}')
        if not 0.0 < self.prior_prob < 1.0:
            raise MappingError(f'prior_prob must be in (0, 1), got {self.prior_prob}')
        l0 = float(logit(self.prior_prob))
        if not (math.isfinite(self.l_occ) and self.l_occ > l0):
            raise MappingError(f'l_occ must be finite and above the prior log-odds {l0:g}, '
                               f'got {self.l_occ}')
        if not (math.isfinite(self.l_free) and self.l_free < l0):
            raise MappingError(f'l_free must be finite and below the prior log-odds {l0:g}, '
                               f'got {self.l_free}')
        if not (math.isfinite(self.no_echo_range_m) and 0.0 <= self.no_echo_range_m
                <= self.max_range_m):
            raise MappingError(f'no_echo_range_m must be in [0, max_range_m], '
                               f'got {self.no_echo_range_m}')
        if not 0.0 <= self.no_echo_weight <= 1.0:
            raise MappingError(f'no_echo_weight must be in [0, 1], got {self.no_echo_weight}')
        if not (self.shadow_prob == 0.0 or 0.5 < self.shadow_prob < 1.0):
            raise MappingError(f'shadow_prob must be 0 (off) or in (0.5, 1), got '
                               f'{self.shadow_prob}')
        if not (math.isfinite(self.shadow_bin_rad) and 0.0 < self.shadow_bin_rad < self.fov_rad):
            raise MappingError(f'shadow_bin_rad must be in (0, fov_rad), got '
                               f'{self.shadow_bin_rad}')
        if not (math.isfinite(self.grazing_angle_rad) and math.isfinite(self.mirror_angle_rad)
                and 0.0 < self.grazing_angle_rad <= self.mirror_angle_rad <= math.pi / 2):
            raise MappingError(f'need 0 < grazing_angle_rad <= mirror_angle_rad <= pi/2, got '
                               f'{self.grazing_angle_rad}, {self.mirror_angle_rad}')
        if not 0.0 <= self.grazing_free_weight <= 1.0:
            raise MappingError(f'grazing_free_weight must be in [0, 1] (1: off), got '
                               f'{self.grazing_free_weight}')
        if not (math.isfinite(self.grazing_window_m) and self.grazing_window_m > 0.0):
            raise MappingError(f'grazing_window_m must be finite and > 0, got '
                               f'{self.grazing_window_m}')
        if not (isinstance(self.grazing_min_mass, (int, float)) and self.grazing_min_mass >= 0.0
                and math.isfinite(self.grazing_min_mass)):
            raise MappingError(f'grazing_min_mass must be finite and >= 0, got '
                               f'{self.grazing_min_mass!r}')
        if not isinstance(self.consensus, bool):
            raise MappingError(f'consensus must be a bool, got {self.consensus!r}')


def wrap_angle(angle):
    """Angle(s) in (-pi, pi]."""
    return np.pi - (np.pi - np.asarray(angle, dtype=float)) % (2.0 * np.pi)


class SonarInverseModel:
    """Eqs 3.47-3.51 (plus consensus) for one sonar; stateless, so one serves all three."""

    def __init__(self, config: SonarModelConfig | None = None):
        config = SonarModelConfig() if config is None else config
        if not isinstance(config, SonarModelConfig):
            raise MappingError(f'config must be a SonarModelConfig, got {type(config).__name__}')
        self.config = config
        self.p0 = float(config.prior_prob)
        self.l0 = float(logit(self.p0))
        self.p_high = float(expit(config.l_occ))
        self.p_low = float(expit(config.l_free))
        self.half_fov = config.fov_rad / 2.0

    @property
    def reads_map(self) -> bool:
        """Whether increments uses the map's probabilities (consensus, the shadow test or
        the grazing rule): the grid computes them only then."""
        c = self.config
        return c.consensus or c.shadow_prob > 0.0 or c.grazing_free_weight < 1.0

    # ------------------------------------------------------------------ the reading

    def classify(self, z: float) -> tuple[bool, float]:
        """(echo?, range to use). +inf or >= max range: no echo. -inf (REP-117: too
        close) or below min range: an echo at min range, the safe reading."""
        z = float(z)
        if math.isnan(z):
            raise MappingError('sonar range z is NaN')
        if z >= self.config.max_range_m:
            return False, math.inf
        return True, max(z, self.config.min_range_m)

    def reach(self, z: float) -> float:
        """Distance from the sonar beyond which the reading carries no information."""
        echo, z = self.classify(z)
        if echo:
            return z + self.config.d3_m
        return self.config.no_echo_range_m if self.config.no_echo_weight > 0.0 else 0.0

    # ------------------------------------------------------------------ eq 3.47

    def range_probability(self, r, z: float) -> np.ndarray:
        """p(m_i) of eq 3.47 at distance(s) r from the sonar, on the axis."""
        c = self.config
        r = np.asarray(r, dtype=float)
        echo, z = self.classify(z)
        if not echo:
            # No echo: a fraction of the free evidence, out to no_echo_range_m.
            weak_free = self.p0 + c.no_echo_weight * (self.p_low - self.p0)
            return np.where(r <= c.no_echo_range_m, weak_free, self.p0)
        # Eq 3.47 is piecewise linear in p: interpolate between its breakpoints.
        knots = np.array([z - c.d1_m, z + c.d1_m, z + c.d2_m, z + c.d3_m])
        knots[1:] = np.maximum(knots[1:], knots[:-1] + 1e-12)   # d1 == d2 or d2 == d3
        return np.interp(r, knots, [self.p_low, self.p_high, self.p_high, self.p0],
                         left=self.p_low, right=self.p0)

    def range_profile(self, r, z: float) -> np.ndarray:
        """Eq 3.47 as log-odds along the axis: l_free up to z - d1, a rise across
        z +- d1 (linear in probability, as printed), l_occ up to z + d2, a fall across
        z + d2 .. z + d3 back to the prior's log-odds (0 for p0 = 0.5), the prior beyond.
        """
        return logit(self.range_probability(r, z))

    # ------------------------------------------------------------------ eqs 3.49-3.50

    def angle_weight(self, phi) -> np.ndarray:
        """s_theta of eq 3.50: exp(-phi^2 / (2 sigma^2)) inside the cone, 0 outside."""
        phi = np.asarray(phi, dtype=float)
        s = np.exp(-0.5 * (phi / self.config.angle_sigma_rad) ** 2)
        return np.where(np.abs(phi) <= self.half_fov, s, 0.0)

    # ------------------------------------------------------------------ eq 3.51 per cell

    def increments(self, cell_centres_xy, sensor_pose, z: float,
                   occupancy_prob=None, heard=None) -> np.ndarray:
        """h(m_i, x_t, z_t) of eq 3.51 for each cell centre (array (..., 2), odom frame).

        Returns log-odds of shape (...); cells the reading says nothing about get the
        prior's log-odds l0, so eq 3.46's h - l0 leaves them unchanged. With
        ``consensus`` on and ``occupancy_prob`` (the map's p at the same cells) given,
        the arc's occupied evidence is shared out by belief (module docstring);
        otherwise this is exactly eqs 3.47-3.51. ``heard`` (bool, the cells' shape): the
        cells an echo from near has put occupied evidence on, the only ones the grazing
        rule keeps (None: every cell the map holds occupied).
        """
        centres = np.asarray(cell_centres_xy, dtype=float)
        if centres.shape[-1:] != (2,):
            raise MappingError(f'cell_centres_xy must have shape (..., 2), got {centres.shape}')
        x, y, yaw = as_pose(sensor_pose)
        cos, sin = math.cos(yaw), math.sin(yaw)
        dx = centres[..., 0] - x
        dy = centres[..., 1] - y
        ahead = cos * dx + sin * dy                 # cell centres in the sonar's frame
        left = cos * dy - sin * dx
        r = np.hypot(ahead, left)
        phi = np.arctan2(left, ahead)
        s = self.angle_weight(phi)
        p = self.range_probability(r, z)
        h = logit(self.p0 + s * (p - self.p0))
        if occupancy_prob is None:
            return h
        prob = np.asarray(occupancy_prob, dtype=float)
        if prob.shape != h.shape:
            raise MappingError(f'occupancy_prob has shape {prob.shape}, the cells {h.shape}')
        if self.config.shadow_prob > 0.0:
            h = self._shadow(h, prob, r, phi, z)
        if self.config.grazing_free_weight < 1.0:
            h = self._grazing(h, prob, centres, x, y, heard)
        if self.config.consensus and self.classify(z)[0]:
            h = self._consensus(h, prob)
        return h

    def _shadow(self, h, prob, r, phi, z):
        """No free evidence behind a cell the map is sure is occupied, bearing by bearing:
        what lies behind a known wall was not seen, whatever range came back (a long
        reading there is a multipath bounce). Occupied evidence still lands, so a real
        wall behind an early phantom arc is still found, and consensus then moves the
        arc's mass onto it; only when known walls close the whole cone well short of the
        echo is its arc dropped too (no direct path led there)."""
        inside = np.abs(phi) <= self.half_fov
        walls = inside & (prob >= self.config.shadow_prob)
        if not np.any(walls):
            return h
        n_bins = int(math.ceil(self.config.fov_rad / self.config.shadow_bin_rad))
        bins = np.clip(((phi + self.half_fov) / self.config.shadow_bin_rad).astype(int),
                       0, n_bins - 1)
        nearest = np.full(n_bins, np.inf)
        np.minimum.at(nearest, bins[walls], r[walls])
        nearest = minimum_filter1d(nearest, size=3, mode='nearest')   # close gaps in a wall
        behind = inside & (r > nearest[bins] + self.config.d1_m)
        if not np.all(nearest + self.config.d3_m < z):
            behind &= h < self.l0       # the echo may have come past the walls: keep its arc
        out = h.copy()
        out[behind] = self.l0
        return out

    def _grazing(self, h, prob, centres, x, y, heard=None):
        """Free evidence on believed-occupied cells lined up as a wall that the ray meets
        beyond grazing_angle_rad of its normal, scaled by grazing_free_weight (module
        docstring). Needs the cells as a grid window (rows along y, columns along x)."""
        c = self.config
        walls = (h < self.l0) & (prob > 0.5)
        if heard is not None:
            walls &= np.asarray(heard, dtype=bool)
        if centres.ndim != 3 or min(centres.shape[:2]) < 2 or not np.any(walls):
            return h
        resolution = float(centres[0, 1, 0] - centres[0, 0, 0])
        n = max(1, int(round(c.grazing_window_m / resolution)))
        belief = np.pad(np.clip(prob - 0.5, 0.0, None), n)
        patches = sliding_window_view(belief, (2 * n + 1, 2 * n + 1))[walls]
        kxx, kxy, kyy = _moment_kernels(n)
        mxx, mxy, myy = (np.einsum('kij,ij->k', patches, k) for k in (kxx, kxy, kyy))
        spread = np.hypot(mxx - myy, 2.0 * mxy)
        total = mxx + myy
        lined_up = spread >= _LINE_MIN * np.maximum(total, 1e-12)
        if c.grazing_min_mass > 0.0:
            lined_up &= patches.sum(axis=(1, 2)) >= c.grazing_min_mass
        along = 0.5 * np.arctan2(2.0 * mxy, mxx - myy)      # the line's direction
        rows, cols = np.nonzero(walls)
        ray = np.arctan2(centres[rows, cols, 1] - y, centres[rows, cols, 0] - x)
        incidence_cos = np.abs(np.sin(ray - along))         # ray against the line's normal
        grazing = lined_up & (incidence_cos < math.cos(c.grazing_angle_rad))
        if not np.any(grazing):
            return h
        weight = np.where(incidence_cos[grazing] < math.cos(c.mirror_angle_rad), 0.0,
                          c.grazing_free_weight)
        out = h.copy()
        rows, cols = rows[grazing], cols[grazing]
        out[rows, cols] = self.l0 + weight * (h[rows, cols] - self.l0)
        return out

    def _consensus(self, h: np.ndarray, prob: np.ndarray) -> np.ndarray:
        """Share the arc's occupied log-odds mass by eq 3.47-3.51's weight times the odds
        p / (1 - p) that each arc cell is still occupied; the mass is kept exactly."""
        evidence = h - self.l0
        arc = evidence > 0.0
        if not np.any(arc):
            return h
        raw = evidence[arc]
        p = np.clip(prob[arc], _P_EPS, 1.0 - _P_EPS)
        weights = raw * (p / (1.0 - p))
        out = h.copy()
        out[arc] = self.l0 + raw.sum() * weights / weights.sum()
        return out

    # ------------------------------------------------------------------ the local window

    def footprint_bbox(self, sensor_pose, z: float):
        """(xmin, ymin, xmax, ymax) of the cone out to :meth:`reach`, or None when the
        reading carries no information. The grid updates only the cells in this box."""
        reach = self.reach(z)
        if reach <= 0.0:
            return None
        x, y, yaw = as_pose(sensor_pose)
        angles = [yaw - self.half_fov, yaw + self.half_fov]
        # The circle's extreme points (0, 90, 180, 270 deg) that lie inside the sector.
        for k in range(4):
            a = k * math.pi / 2.0
            if abs(float(wrap_angle(a - yaw))) <= self.half_fov:
                angles.append(a)
        xs = [x] + [x + reach * math.cos(a) for a in angles]
        ys = [y] + [y + reach * math.sin(a) for a in angles]
        return min(xs), min(ys), max(xs), max(ys)


@lru_cache(maxsize=8)
def _moment_kernels(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """dx^2, dx dy, dy^2 (cells) over a disc of radius n: weights of the second moments
    of the occupied belief around a cell (rows are y, columns x)."""
    dy, dx = np.mgrid[-n:n + 1, -n:n + 1].astype(float)
    disc = dx ** 2 + dy ** 2 <= n * n
    return dx * dx * disc, dx * dy * disc, dy * dy * disc


def as_pose(pose, name: str = 'sensor_pose') -> tuple[float, float, float]:
    """(x, y, yaw) as floats, or a MappingError naming ``name``."""
    try:
        x, y, yaw = (float(v) for v in pose)
    except (TypeError, ValueError) as exc:
        raise MappingError(f'{name} must be (x, y, yaw), got {pose!r}') from exc
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)):
        raise MappingError(f'{name} must be finite, got {pose!r}')
    return x, y, yaw
