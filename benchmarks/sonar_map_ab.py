"""Would the sonars against the map bound the UKF's drift? An offline experiment on
recorded bench-motion runs, not part of the stack.

    .venv/bin/python benchmarks/sonar_map_ab.py [--oracle] [NAME=VALUE ...] RUN_DIR [...]

Each run's /imu/data, /imu/mag and /joint_states go through the double UKF twice, as
``localization_ab.py`` does: once as they are, once with a range update per sonar
reading against the occupancy grid. The grid is built during the replay by the
mapping package's ``OccupancyMapper`` from the same readings at the filter's own
estimate (closed loop, as a live node would), snapshotted once a second of sim time;
with ``--oracle`` it is built at the ground-truth poses instead, a map no sonar robot
has, to tell a weak update from a weak map.

The update: the expected range is the nearest occupied cell in the 30 degree cone
(7 rays, sphere-traced on the grid's distance transform, ``RangeMap``), its Jacobian
in x, y, theta by central differences (2 cm, 2 degrees); readings are skipped beyond
``max_r``, where the cone straddles corners (``smooth``), and beyond ``gate`` sigma
or ``abs_gate`` metres of innovation. NAME=VALUE sets ``map_std`` (m, the map's part of
the range noise), ``gate``, ``abs_gate``, ``max_r``, ``smooth`` or ``bias`` (m taken off
the expected range: at true poses the mapped walls read 1.7 cm long).

Prints per run the ATE (cm), the mean and largest |heading error| (rad) and the final
position error (m), without and with the update, and the update's counts.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from localization import read_samples, score
from lockstep_runs import read_ground_truth, to_odom
from mapping import read_events
from robovac_localization.localizer import Localizer
from robovac_localization.models import DIM_X, TH, X, Y, LocalizationConfig
from robovac_mapping.mapper import MapperConfig, OccupancyMapper
from scipy import ndimage

MOUNTS = MapperConfig().sonar_mounts        # base_link x, y, yaw, as the mapper has them
FOV = 0.5236
OPTIONS = {'map_std': 0.08, 'gate': 3.0, 'abs_gate': 0.08, 'max_r': 3.0, 'smooth': 0.08,
           'bias': 0.017}


class RangeMap:
    """Occupied cells of an occupancy grid and their distance transform (metres)."""

    def __init__(self, occupancy: np.ndarray, resolution: float, origin_xy, threshold=65):
        occupied = np.asarray(occupancy) >= threshold
        self.res = float(resolution)
        self.ox, self.oy = map(float, origin_xy)
        self.edt = (ndimage.distance_transform_edt(~occupied) * self.res if occupied.any()
                    else np.full(occupied.shape, np.inf))

    def distance(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """Bilinear distance to the nearest occupied cell centre (10 m off the grid)."""
        fx = (px - self.ox) / self.res - 0.5
        fy = (py - self.oy) / self.res - 0.5
        ix, iy = np.floor(fx).astype(int), np.floor(fy).astype(int)
        a, b = fx - ix, fy - iy
        h, w = self.edt.shape
        out = np.full(np.shape(px), 10.0)
        ok = (ix >= 0) & (iy >= 0) & (ix < w - 1) & (iy < h - 1)
        i, j, a, b, e = iy[ok], ix[ok], a[ok], b[ok], self.edt
        out[ok] = ((1 - a) * (1 - b) * e[i, j] + a * (1 - b) * e[i, j + 1]
                   + (1 - a) * b * e[i + 1, j] + a * b * e[i + 1, j + 1])
        return out

    def expected_range(self, poses: np.ndarray, mount, max_range=4.0, n_rays=7) -> np.ndarray:
        """Nearest hit in the cone of a sonar at ``mount`` for each (x, y, theta); inf
        where none is within max_range."""
        poses = np.atleast_2d(poses)
        mx, my, myaw = mount
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        sx = (poses[:, 0] + c * mx - s * my)[:, None]
        sy = (poses[:, 1] + s * mx + c * my)[:, None]
        phi = poses[:, 2:3] + myaw + np.linspace(-FOV / 2, FOV / 2, n_rays)[None, :]
        dx, dy = np.cos(phi), np.sin(phi)
        hit = 0.5 * self.res
        t, done = np.zeros(phi.shape), np.zeros(phi.shape, bool)
        for _ in range(80):
            d = self.distance(sx + t * dx, sy + t * dy)
            done |= d <= hit
            t = np.where(done, t, t + np.maximum(d - 0.8 * hit, 0.1 * self.res))
            if np.all(done | (t > max_range)):
                break
        return np.where(done & (t <= max_range), t + hit, np.inf).min(axis=1)


def sonar_update(ukf, rmap: RangeMap, mount, reading: float, o: dict, counts: dict) -> None:
    """One range update of the UKF's x, y, theta (a linear update, Joseph form)."""
    if not (math.isfinite(reading) and 0.03 < reading <= o['max_r']):
        counts['skipped'] += 1
        return
    x0 = ukf.x[[X, Y, TH]]
    step = np.array([0.02, 0.02, math.radians(2.0)])
    poses = np.vstack([x0] + [x0 + sign * step * np.eye(3)[k]
                              for k in range(3) for sign in (1, -1)])
    r = rmap.expected_range(poses, mount) - o['bias']
    if not np.all(np.isfinite(r)) or np.max(np.abs(r[1:] - r[0])) > o['smooth']:
        counts['skipped'] += 1
        return
    h = np.zeros((1, DIM_X))
    for k, i in enumerate((X, Y, TH)):
        h[0, i] = (r[1 + 2 * k] - r[2 + 2 * k]) / (2 * step[k])
    noise = np.array([[(0.003 + 0.01 * reading) ** 2 + o['map_std'] ** 2]])
    s = h @ ukf.P @ h.T + noise
    y = np.array([reading - r[0]])
    if y[0] ** 2 > o['gate'] ** 2 * s[0, 0] or abs(y[0]) > o['abs_gate']:
        counts['gated'] += 1
        return
    counts['used'] += 1
    ukf._linear_update(h, y, noise, np.linalg.inv(s), 'sonar range')


def replay(folder: Path, with_sonar: bool, oracle: bool, o: dict) -> tuple:
    gt = to_odom(read_ground_truth(folder))
    events = sorted((t, name, reading) for kind, t, name, reading in read_events(folder / 'bag')
                    if kind == 'sonar' and name in MOUNTS)
    loc, mapper = Localizer(LocalizationConfig(), 'double'), OccupancyMapper()
    rmap, snapped, k, rows = None, -math.inf, 0, []
    counts = {'used': 0, 'gated': 0, 'skipped': 0}
    for sample in read_samples(folder / 'bag'):
        while k < len(events) and events[k][0] <= sample.t:
            t, name, reading = events[k]
            k += 1
            if loc.t is None:
                continue
            if t - snapped >= 1.0:
                snapped = t
                rmap = RangeMap(mapper.occupancy(), mapper.grid.resolution, mapper.grid.origin)
            if with_sonar:
                sonar_update(loc.filter, rmap, MOUNTS[name], reading, o, counts)
            pose = (tuple(np.interp(t, gt[:, 0], gt[:, i]) for i in (1, 2, 3)) if oracle
                    else tuple(loc.estimate[:3]))
            mapper.on_sonar(name, reading, pose)
        loc.step(sample)
        rows.append((sample.t, *loc.estimate[:3]))
    est = np.array(rows)
    inside = (gt[:, 0] >= est[0, 0]) & (gt[:, 0] <= est[-1, 0])
    th = np.interp(gt[inside, 0], est[:, 0], np.unwrap(est[:, 3]))
    dth = np.abs(np.angle(np.exp(1j * (th - gt[inside, 3]))))
    end = math.hypot(est[-1, 1] - gt[inside][-1, 1], est[-1, 2] - gt[inside][-1, 2])
    return score(est, gt)['ate_rmse_m'], float(dth.mean()), float(dth.max()), end, counts


def main(argv) -> int:
    oracle = '--oracle' in argv
    o = dict(OPTIONS)
    folders = []
    for a in (a for a in argv if a != '--oracle'):
        name, sep, value = a.partition('=')
        if sep:
            if name not in o:
                raise SystemExit(f'unknown option {name!r}; one of {sorted(o)}')
            o[name] = float(value)
        else:
            folders.append(Path(a))
    if not folders:
        print(__doc__, file=sys.stderr)
        return 2
    print(f'{"run":30} {"UKF: ATE cm, |dth| mean, max, end m":>38} | '
          f'{"with sonar" + (" (oracle map)" if oracle else ""):>38}')
    totals = []
    for folder in folders:
        a = replay(folder, False, oracle, o)
        b = replay(folder, True, oracle, o)
        totals.append((a[0], b[0]))
        cols = [f'{r[0] * 100:8.1f} {r[1]:8.3f} {r[2]:8.3f} {r[3]:8.3f}' for r in (a, b)]
        print(f'{folder.name:30} {cols[0]:>38} | {cols[1]:>38}  {b[4]}', flush=True)
    t = np.array(totals) * 100
    print(f'mean ATE {t[:, 0].mean():.2f} cm without, {t[:, 1].mean():.2f} cm with the '
          f'sonar update, over {len(t)} runs')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
