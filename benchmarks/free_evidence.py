"""Where the sonar model's free evidence lands: inside true walls or on true floor.

    .venv/bin/python benchmarks/free_evidence.py RUN_FOLDER [...] [--gt]

RUN_FOLDERs are bench-motion or bench-mapping runs (bag/, ground_truth.csv). Each
run's readings are replayed through the mapper (``mapping.replay``: at the UKF's pose
of the reading's stamp, or with ``--gt`` at the true one), and the free (negative)
log-odds each reading gives a cell is summed by where the cell truly is: inside an
obstacle (its centre 3-10 cm deep in it, on a 2 cm raster of the world) or on the free
floor, binned by the cell's distance from the sonar and its angle off the cone's axis.
The ratio of the two says where a reading's "free" is least to be trusted: if it grows
with range on the UKF's poses and not on the true ones, the false clearing is the
pose's error (heading error times range), not the model. Reads ground truth: a tool
for the bench, not for the stack.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from lockstep_runs import read_ground_truth, to_odom
from mapping import gt_poses, read_events, replay
from motion import WORLDS
from robovac_mapping import inverse_sonar_model
from robovac_mapping.inverse_sonar_model import SonarModelConfig
from robovac_sim.evaluation import FloorRaster
from robovac_sim.world_spec import load_world
from scipy import ndimage

RANGE_BINS_M = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.5])
ANGLE_BINS_RAD = np.radians([0.0, 4.0, 8.0, 12.0, 15.01])
RASTER_M = 0.02
DEPTH_M = (0.03, 0.10)          # a true obstacle cell: this deep inside it


class Captured:
    """SonarInverseModel.increments wrapped: every reading's cells, pose, z and h - l0."""

    def __init__(self):
        self.rows = []
        self._orig = inverse_sonar_model.SonarInverseModel.increments

    def __enter__(self):
        orig, rows = self._orig, self.rows

        def increments(model, centres, pose, z, occupancy_prob=None):
            h = orig(model, centres, pose, z, occupancy_prob)
            rows.append((np.asarray(centres), tuple(float(v) for v in pose), h - model.l0))
            return h

        inverse_sonar_model.SonarInverseModel.increments = increments
        return self

    def __exit__(self, *exc):
        inverse_sonar_model.SonarInverseModel.increments = self._orig


def world_of(folder: Path) -> str:
    return next(w for w in sorted(WORLDS, key=len, reverse=True) if folder.name.startswith(w))


def accumulate(folder: Path, use_gt: bool, sums: dict) -> None:
    raster = FloorRaster(load_world(WORLDS[world_of(folder)]), RASTER_M)
    free = np.asarray(raster.free)
    depth = ndimage.distance_transform_edt(~free) * raster.resolution
    inside = ~free & (depth >= DEPTH_M[0]) & (depth <= DEPTH_M[1])
    gt = read_ground_truth(folder)
    ox, oy, oth = gt[0, 1:4]
    events = read_events(folder / 'bag')
    cx, cy = raster.cell_centres()
    x0, y0 = float(cx.min()), float(cy.min())
    with Captured() as cap:
        replay(events, SonarModelConfig(), gt_poses(events, to_odom(gt)) if use_gt else None)
    for centres, (sx, sy, syaw), inc in cap.rows:
        neg = inc < 0.0
        if not neg.any():
            continue
        c, mass = centres[neg], -inc[neg]
        wx = ox + math.cos(oth) * c[:, 0] - math.sin(oth) * c[:, 1]
        wy = oy + math.sin(oth) * c[:, 0] + math.cos(oth) * c[:, 1]
        ix = np.round((wx - x0) / RASTER_M).astype(int)
        iy = np.round((wy - y0) / RASTER_M).astype(int)
        ok = (ix >= 0) & (ix < free.shape[1]) & (iy >= 0) & (iy < free.shape[0])
        dx, dy = c[:, 0] - sx, c[:, 1] - sy
        r_bin = np.clip(np.searchsorted(RANGE_BINS_M, np.hypot(dx, dy)) - 1, 0,
                        len(RANGE_BINS_M) - 2)
        phi = np.abs(np.angle(np.exp(1j * (np.arctan2(dy, dx) - syaw))))
        a_bin = np.clip(np.searchsorted(ANGLE_BINS_RAD, phi) - 1, 0, len(ANGLE_BINS_RAD) - 2)
        for kind, truth in (('wall', inside), ('floor', free)):
            sel = ok.copy()
            sel[ok] = truth[iy[ok], ix[ok]]
            np.add.at(sums[kind], (r_bin[sel], a_bin[sel]), mass[sel])


def main(argv) -> int:
    use_gt = '--gt' in argv
    folders = [Path(a) for a in argv if a != '--gt']
    if not folders:
        print(__doc__, file=sys.stderr)
        return 2
    shape = (len(RANGE_BINS_M) - 1, len(ANGLE_BINS_RAD) - 1)
    sums = {'wall': np.zeros(shape), 'floor': np.zeros(shape)}
    for folder in folders:
        accumulate(folder, use_gt, sums)
    ratio = sums['wall'] / np.maximum(sums['floor'], 1e-9)
    angles = np.degrees(ANGLE_BINS_RAD)
    print(f'free evidence inside walls per free evidence on floor, '
          f'{"true" if use_gt else "UKF"} poses, {len(folders)} runs')
    print(f'{"range m":>11} ' + ' '.join(f'{a:4.0f}-{b:2.0f} deg' for a, b in
                                         zip(angles[:-1], angles[1:])) + '   all')
    for i, (lo, hi) in enumerate(zip(RANGE_BINS_M[:-1], RANGE_BINS_M[1:])):
        total = sums['wall'][i].sum() / max(sums['floor'][i].sum(), 1e-9)
        print(f'{lo:4.1f} - {hi:3.1f} ' + ' '.join(f'{v:11.4f}' for v in ratio[i])
              + f' {total:7.4f}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
