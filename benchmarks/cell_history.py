"""Which readings made one map cell what it is: a recorded run's mapping replayed.

    .venv/bin/python benchmarks/cell_history.py RUN_FOLDER X Y [--until T]

RUN_FOLDER is a bench-motion run or a ``robovac-bringup --out`` folder (bag/ and
ground_truth.csv). The bag's sonar and cliff readings are fed through the mapper at
the UKF's poses, as the occupancy_grid node fuses them (``mapping.replay``),
and every reading that moves the log-odds of the cell holding the world point (X, Y)
by more than 0.05 is printed: its stamp, sensor, range, the estimated pose it was
placed at and the true one at its stamp (world frame). So a wall mapped as floor can be traced to the cones that
cleared it, and their heading error read off. Reads ground truth: a tool for the
bench, not for the stack.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from lockstep_runs import from_odom, read_ground_truth
from mapping import read_events, replay
from robovac_mapping.inverse_sonar_model import SonarModelConfig
from robovac_sim.evaluation import to_frame

MOVED = 0.05        # log-odds change worth a line


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('run', type=Path)
    ap.add_argument('x', type=float, help='world frame, m')
    ap.add_argument('y', type=float, help='world frame, m')
    ap.add_argument('--until', type=float, default=math.inf, help='sim s to stop at')
    args = ap.parse_args(argv)
    gt = read_ground_truth(args.run)
    origin = tuple(gt[0, 1:4])
    cx, cy = (float(v) for v in to_frame(args.x, args.y, origin))
    last = {'log_odds': 0.0}         # the cell's value after the previous reading

    def log_odds(mapper) -> float:
        grid = mapper.grid
        ix, iy = grid.world_to_cell(cx, cy)
        return float(grid.log_odds[iy, ix]) if grid.contains(ix, iy) else 0.0

    def observe(kind, t, name, value, pose, mapper):
        after = log_odds(mapper)
        before, last['log_odds'] = last['log_odds'], after
        if abs(after - before) <= MOVED:
            return
        ex, ey = from_odom(pose[0], pose[1], origin)
        i = min(int(np.searchsorted(gt[:, 0], t)), len(gt) - 1)
        tx, ty, tyaw = gt[i, 1:4]
        heading_error = math.remainder(pose[2] + origin[2] - tyaw, math.tau)
        print(f'{t:8.2f} {kind} {name:<6} z={value:6.3f}  estimate ({ex:.2f}, {ey:.2f}) '
              f'true ({tx:.2f}, {ty:.2f}) heading error {heading_error:+.3f}  '
              f'log-odds {before:+.2f} -> {after:+.2f}')

    print(f'cell at world ({args.x:.2f}, {args.y:.2f}) = odom ({cx:.2f}, {cy:.2f})')
    events = [e for e in read_events(args.run / 'bag') if not e[1] > args.until]
    mapper = replay(events, SonarModelConfig(), observe=observe)
    print(f'final log-odds {log_odds(mapper):+.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
