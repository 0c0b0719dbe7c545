"""How open a passage is in each /map of recorded runs: the narrowest clearance a path
across it must accept, next to where the robot truly was.

    .venv/bin/python benchmarks/passage_clearance.py RUN_FOLDER [RUN_FOLDER ...]
        [--box X0 X1 Y0 Y1] [--every-map]

RUN_FOLDER is a run of bench-motion or a ``robovac-bringup --out`` folder (bag/ and
ground_truth.csv). Each /map is inflated as the planner inflates it
(``config_space.inflate`` with CSpaceConfig's defaults) and the passage's *bottleneck
clearance* is computed: the largest clearance c such that the cells whose best
clearance is at least c connect the box's west edge to its east edge (4-connected,
as the planner labels its regions). The planner passes where this is at least radius
+ margin (0.185 m): OPEN. The box is in world coordinates (default: the passage of
benchmarks/worlds/motion_passages.yaml, x 2.85..3.15, y 1.05..1.80) and moved into the
odom frame by the run's first ground-truth pose, as the maps are in odom. Prints a
line whenever the bottleneck changes (every map with --every-map) and a summary per
run over the maps that hold an obstacle in the box. Reads ground truth: a tool for the bench, not for the stack.

This is what the README's claim about driving along the passage's axis rests on.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from lockstep_runs import bag_messages, grid_of, read_ground_truth, to_odom
from robovac_planning.config_space import (
    CSpaceConfig,
    GridGeometry,
    crossing_clearance,
    inflate,
)
from robovac_sim.evaluation import to_frame

PASSAGE_BOX = (2.85, 3.15, 1.05, 1.80)      # motion_passages, world frame


def box_cells(geo: GridGeometry, shape, box_odom) -> tuple[slice, slice]:
    x0, x1, y0, y1 = box_odom
    iy0, ix0 = geo.world_to_cell(x0, y0)
    iy1, ix1 = geo.world_to_cell(x1, y1)
    h, w = shape
    return slice(max(iy0, 0), min(iy1 + 1, h)), slice(max(ix0, 0), min(ix1 + 1, w))


def scan(folder: Path, box_world, every_map: bool, cspace=CSpaceConfig()) -> dict:
    gt_world = read_ground_truth(folder)
    gt = to_odom(gt_world)
    xs, ys = to_frame([box_world[0], box_world[1]], [box_world[2], box_world[3]],
                      tuple(gt_world[0, 1:4]))
    box = (min(xs), max(xs), min(ys), max(ys))
    centre = ((box[0] + box[1]) / 2.0, (box[2] + box[3]) / 2.0)
    radius = cspace.inflation_radius_m
    rows, last = [], None
    for _, _, m in bag_messages(folder / 'bag', ['/map']):
        t = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
        occ, geo = grid_of(m)
        best = inflate(occ, geo, cspace).best_clearance_m
        sy, sx = box_cells(geo, occ.shape, box)
        value = crossing_clearance(best[sy, sx]) if sy.stop > sy.start and \
            sx.stop > sx.start else 0.0
        k = min(int(np.searchsorted(gt[:, 0], t)), len(gt) - 1)
        away = math.dist(gt[k, 1:3], centre)
        rows.append((t, value))
        if every_map or last is None or value != last:
            shown = ('no obstacle mapped in the box yet' if math.isinf(value) else
                     f'bottleneck {value:.3f} m{"  OPEN" if value >= radius - 1e-9 else ""}')
            print(f'  {t:8.2f} s  robot {away:4.2f} m from the passage  {shown}')
        last = value
    seen = [(t, v) for t, v in rows if math.isfinite(v)]    # the box mapped at all
    opened = [t for t, v in seen if v >= radius - 1e-9]
    return {'maps': len(seen), 'open_share': len(opened) / len(seen) if seen else 0.0,
            'first_open_s': opened[0] if opened else None}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('runs', nargs='+', type=Path, help='run folders (bag/, ground_truth.csv)')
    ap.add_argument('--box', nargs=4, type=float, default=PASSAGE_BOX,
                    metavar=('X0', 'X1', 'Y0', 'Y1'), help='the passage, world frame (m)')
    ap.add_argument('--every-map', action='store_true', help='a line for every /map')
    args = ap.parse_args(argv)
    for folder in args.runs:
        print(folder)
        s = scan(folder, args.box, args.every_map)
        first = '-' if s['first_open_s'] is None else f"{s['first_open_s']:.2f} s"
        print(f"  {s['maps']} maps with the passage mapped, open in "
              f"{100 * s['open_share']:.0f} %, first open at {first}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
