"""HC-SR04 ultrasonic range sensor model: a 3-D cone of rays, nearest echo wins.

The seed's sonar "only detects the nearest object in its field of view, regardless
of the view's width" (30 degree cone, 2 cm - 4 m). This module is pure: the
simulator casts the rays returned by :meth:`SonarModel.ray_directions` (sensor
frame, x forward) and hands back the hit distances and incidence cosines; the
model turns them into the reading a cheap HC-SR04 would give, warts included:

* range noise whose standard deviation grows with range,
* specular reflection: a surface hit at a grazing angle reflects the pulse away,
  so the echo is usually lost, and a lost echo sometimes comes back late by a
  multipath bounce (a reading longer than the truth); beyond
  ``specular_angle_rad`` a surface is a pure mirror and never echoes, which is
  why the floor under a level sonar stays silent (the simulator may cast
  against it),
* rare outliers (crosstalk, ringing): a uniformly random reading,
* 3 mm quantization (the echo pulse is timed in ~17.5 us steps on a PIC32 timer).

Out-of-range convention (REP-117): ``math.inf`` means no echo within
``max_range``. A target closer than ``min_range`` is reported as ``min_range``
(what the HC-SR04 actually does: the echo overlaps the trigger burst and the
module reports its minimum), so downstream treats it as "very close", the safe
reading; set ``too_close_as_neg_inf=True`` to get REP-117's ``-inf`` instead.

:class:`SonarChain` reproduces the seed's wiring, where the echo line of one sonar
triggers the next: they fire one at a time in a fixed order, never together, so
they cannot hear each other's pulses.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class SonarConfigError(ValueError):
    """A sonar configuration or input that cannot describe a real sensor."""


@dataclass(frozen=True)
class SonarConfig:
    """HC-SR04 parameters. Lengths in metres, angles in radians, probabilities in [0, 1].

    Noise: reading = truth + N(0, sigma^2), sigma = noise_std_base_m +
    noise_std_per_m * truth (metres), then quantized to quantization_m.
    """

    field_of_view: float = 0.5236        # rad, total cone angle (30 deg), as in sensor_msgs/Range
    min_range: float = 0.02              # m, below this the reading is min_range (see module doc)
    max_range: float = 4.0               # m, no echo beyond this -> +inf
    n_rings: int = 3                     # rings of rays around the axis (cone sampling)
    rays_per_ring: int = 8               # rays per ring; total rays = 1 + n_rings * rays_per_ring
    noise_std_base_m: float = 0.003      # m, range noise std at zero range
    noise_std_per_m: float = 0.01        # m of std per m of range (1 % of range)
    grazing_angle_rad: float = 1.05      # rad (60 deg): incidence beyond this reflects specularly
    grazing_miss_prob: float = 0.9       # prob that an echo seen only by grazing rays is lost
    specular_angle_rad: float = 1.30     # rad (74.5 deg): beyond this a hit never echoes (mirror);
    #                                      keeps the floor silent for rays <= 15 deg below level
    late_echo_prob: float = 0.3          # prob that a lost echo returns late via multipath
    late_echo_scale_min: float = 1.2     # a late echo reads truth * U(min, max): longer
    late_echo_scale_max: float = 2.0
    outlier_prob: float = 0.01           # prob that a reading is U(min_range, max_range) garbage
    quantization_m: float = 0.003        # m, reading resolution (0 disables)
    too_close_as_neg_inf: bool = False   # True: targets closer than min_range read -inf (REP-117)

    def __post_init__(self):
        _require(0.0 < self.field_of_view < math.pi, 'field_of_view must be in (0, pi) rad, '
                 f'got {self.field_of_view}')
        _require(0.0 <= self.min_range < self.max_range and math.isfinite(self.max_range),
                 f'need 0 <= min_range < max_range < inf, got {self.min_range}, {self.max_range}')
        _require(int(self.n_rings) == self.n_rings and self.n_rings >= 0,
                 f'n_rings must be a non-negative integer, got {self.n_rings}')
        _require(int(self.rays_per_ring) == self.rays_per_ring and self.rays_per_ring >= 1,
                 f'rays_per_ring must be a positive integer, got {self.rays_per_ring}')
        _require(self.noise_std_base_m >= 0.0 and self.noise_std_per_m >= 0.0,
                 'noise_std_base_m and noise_std_per_m must be >= 0')
        _require(0.0 < self.grazing_angle_rad <= math.pi / 2,
                 f'grazing_angle_rad must be in (0, pi/2], got {self.grazing_angle_rad}')
        _require(self.grazing_angle_rad < self.specular_angle_rad <= math.pi / 2,
                 'need grazing_angle_rad < specular_angle_rad <= pi/2, got '
                 f'{self.grazing_angle_rad}, {self.specular_angle_rad}')
        for name in ('grazing_miss_prob', 'late_echo_prob', 'outlier_prob'):
            p = getattr(self, name)
            _require(0.0 <= p <= 1.0, f'{name} must be a probability in [0, 1], got {p}')
        _require(1.0 <= self.late_echo_scale_min <= self.late_echo_scale_max,
                 'need 1 <= late_echo_scale_min <= late_echo_scale_max (a late echo is longer)')
        _require(0.0 <= self.quantization_m < self.max_range,
                 f'quantization_m must be in [0, max_range), got {self.quantization_m}')

    @property
    def n_rays(self) -> int:
        """Number of rays the simulator must cast per reading."""
        return 1 + int(self.n_rings) * int(self.rays_per_ring)


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise SonarConfigError(message)


class SonarModel:
    """Turns ray-cast results over the cone into one HC-SR04 reading."""

    def __init__(self, config: SonarConfig, rng: np.random.Generator):
        if not isinstance(config, SonarConfig):
            raise SonarConfigError(f'config must be a SonarConfig, got {type(config).__name__}')
        self.config = config
        self._rng = rng
        self._dirs = self._make_directions()
        self._cos_grazing = math.cos(config.grazing_angle_rad)
        self._cos_specular = math.cos(config.specular_angle_rad)

    def _make_directions(self) -> np.ndarray:
        c = self.config
        half = c.field_of_view / 2.0
        dirs = [np.array([1.0, 0.0, 0.0])]
        for ring in range(1, int(c.n_rings) + 1):
            polar = half * ring / c.n_rings
            # Alternate rings are rotated half a step so the cone is covered evenly;
            # ring n_rings (the rim) starts on the horizontal plane (phi = 0).
            offset = 0.0 if (c.n_rings - ring) % 2 == 0 else math.pi / c.rays_per_ring
            for k in range(int(c.rays_per_ring)):
                phi = offset + 2.0 * math.pi * k / c.rays_per_ring
                dirs.append(np.array([math.cos(polar),
                                      math.sin(polar) * math.cos(phi),
                                      math.sin(polar) * math.sin(phi)]))
        return np.vstack(dirs)

    def ray_directions(self) -> np.ndarray:
        """(K, 3) unit vectors in the sensor frame (x forward, y left, z up); row 0 is the axis.

        A 3-D cone, not a fan: low edges, steps and table legs below or above the
        sensor's plane are seen as the real sensor sees them.
        """
        return self._dirs.copy()

    @property
    def n_rays(self) -> int:
        return self._dirs.shape[0]

    def measure(self, distances, incidence_cos) -> float:
        """One reading from per-ray hit distances (m, inf/NaN = no hit) and |cos incidence|.

        ``incidence_cos`` is |cos| of the angle between each ray and the surface
        normal it hit (1 = head-on, 0 = grazing); ignored for rays without a hit.
        """
        c = self.config
        d = np.asarray(distances, dtype=float).reshape(-1)
        ic = np.abs(np.asarray(incidence_cos, dtype=float).reshape(-1))
        if d.shape[0] != self.n_rays or ic.shape[0] != self.n_rays:
            raise SonarConfigError(f'expected {self.n_rays} distances and incidence cosines, '
                                   f'got {d.shape[0]} and {ic.shape[0]}')
        rng = self._rng
        if rng.random() < c.outlier_prob:
            return self._finish(rng.uniform(c.min_range, c.max_range), noisy=False)

        ic = np.where(np.isfinite(ic), ic, 0.0)
        hit = np.isfinite(d) & (d >= 0.0) & (d <= c.max_range) & (ic >= self._cos_specular)
        grazing = ic < self._cos_grazing
        d_good = float(np.min(d[hit & ~grazing])) if np.any(hit & ~grazing) else math.inf
        d_graze = float(np.min(d[hit & grazing])) if np.any(hit & grazing) else math.inf

        if d_graze < d_good:
            # The nearest surface is seen only at a grazing angle: usually the pulse
            # is reflected away and the nearest echo comes from farther surfaces.
            if rng.random() >= c.grazing_miss_prob:
                truth = d_graze
            elif math.isfinite(d_good):
                truth = d_good
            elif rng.random() < c.late_echo_prob:
                truth = d_graze * rng.uniform(c.late_echo_scale_min, c.late_echo_scale_max)
                if truth > c.max_range:
                    return math.inf
            else:
                return math.inf
        else:
            truth = d_good
        if not math.isfinite(truth):
            return math.inf
        return self._finish(truth, noisy=True)

    def _finish(self, truth: float, noisy: bool) -> float:
        c = self.config
        r = truth
        if noisy:
            sigma = c.noise_std_base_m + c.noise_std_per_m * truth
            r = truth + sigma * self._rng.standard_normal()
        if c.quantization_m > 0.0:
            r = round(r / c.quantization_m) * c.quantization_m
        if r < c.min_range:
            return -math.inf if c.too_close_as_neg_inf else float(c.min_range)
        return float(min(r, c.max_range))


class SonarChain:
    """Which sonar fires when: one at a time, in a fixed order, ``period_s`` apart.

    The seed chains the echo pin of sonar 1 to the trigger of sonar 2 (and so on),
    so a sonar is never triggered while another's pulse can still be heard.
    ``period_s`` is the slot of one sonar; each sonar is revisited every
    ``len(names) * period_s``. It should exceed the echo time of max range
    (2 * 4 m / 343 m/s = 23 ms); HC-SR04 datasheets advise >= 60 ms per cycle.
    """

    def __init__(self, names=('left', 'center', 'right'), period_s: float = 0.05):
        names = tuple(names)
        if not names or len(set(names)) != len(names):
            raise SonarConfigError(f'names must be a non-empty list of unique names, got {names}')
        if not (period_s > 0.0 and math.isfinite(period_s)):
            raise SonarConfigError(f'period_s must be positive and finite, got {period_s}')
        self.names = names
        self.period_s = float(period_s)
        self._t0 = None
        self._last_slot = None
        self._last_call = None
        self._next = 0

    def name_for_tick(self, tick: int) -> str:
        """The sonar that fires at control tick ``tick`` when ticks are ``period_s`` apart."""
        return self.names[int(tick) % len(self.names)]

    def fire(self, now_s: float):
        """Name of the sonar to fire at ``now_s``, or None if its slot has not come yet.

        At most one name per call, so sonars never fire together even if the caller
        ticks slower than ``period_s`` (the chain then simply runs slower).
        """
        if self._t0 is None or (self._last_call is not None and now_s < self._last_call):
            self._t0, self._last_slot = now_s, None       # first call, or sim time reset
        self._last_call = now_s
        slot = math.floor((now_s - self._t0) / self.period_s + 1e-9)
        if self._last_slot is not None and slot <= self._last_slot:
            return None
        self._last_slot = slot
        name = self.names[self._next]
        self._next = (self._next + 1) % len(self.names)
        return name
