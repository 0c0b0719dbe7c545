"""How much of motion_passages' inner wall the mapper holds free, with and without the
sonar model's grazing-wall rule, on recorded runs.

    .venv/bin/python benchmarks/wall_holes.py RUN_FOLDER [...] [--set LABEL NAME=VALUE,...]

RUN_FOLDERs are bench-motion's motion_passages runs (bag/, ground_truth.csv). Each
run's readings are replayed through the mapper at the UKF's poses (``mapping.replay``,
as the occupancy_grid node fuses them) with the defaults, with
``grazing_free_weight=1`` (the rule off), and with each ``--set``'s SonarModelConfig
fields changed. Every 5 s of sim time from 10 s on, the cells
under points of the inner wall (x = 2.975 and 3.025, every 5 cm of y outside the
passage and 3 cm clear of its jambs) are read: a cell the map holds free (log-odds below
-0.4, p < 0.4) is a hole the planner may route through. So are the cells of the
passage itself (y 1.25-1.55), which should be free. At the passage's mouth, the cells
under points 2 cm inside each jamb's end (wall: held free, the mapped passage is wider
than the real one) and 2 cm inside the passage from each jamb (free: held occupied, the
mapped passage is narrower, as the probes of bench-motion's mouth timeouts found it)
are counted too. Prints per run and in total the mean count per snapshot of each.

The points are true positions moved into the odom frame by the first ground-truth
pose, so a map shifted by the estimate's drift shows some wall cells free in both
settings: compare the two columns, not either with zero. Reads ground truth: a tool
for the bench, not for the stack.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from lockstep_runs import read_ground_truth
from mapping import read_events, replay
from passage_plans import mapping_configs
from robovac_mapping.inverse_sonar_model import SonarModelConfig
from robovac_sim.evaluation import to_frame

SETTINGS = {'defaults': SonarModelConfig(),
            'rule off': SonarModelConfig(grazing_free_weight=1.0)}
FREE_BELOW = -0.4               # log-odds: p < 0.4
PERIOD_S, FIRST_S = 5.0, 10.0
WALL_XS = (2.975, 3.025)
PASSAGE_Y = (1.20, 1.63)
WALL = [(x, y) for x in WALL_XS for y in np.arange(0.05, 3.96, 0.05)
        if not PASSAGE_Y[0] - 0.03 < y < PASSAGE_Y[1] + 0.03]
PASSAGE = [(x, y) for x in WALL_XS for y in np.arange(1.25, 1.56, 0.05)]
JAMBS = [(x, y) for x in WALL_XS for y in (PASSAGE_Y[0] - 0.02, PASSAGE_Y[1] + 0.02)]
MOUTH = [(x, y) for x in WALL_XS for y in (PASSAGE_Y[0] + 0.02, PASSAGE_Y[1] - 0.02)]
KINDS = {'wall': WALL, 'passage': PASSAGE, 'jamb': JAMBS, 'mouth': MOUTH}


def free_counts(folder: Path, config: SonarModelConfig) -> tuple[dict, int]:
    """Mean cells of each of KINDS held free per snapshot, and the snapshots."""
    origin = tuple(read_ground_truth(folder)[0, 1:4])
    points = {name: np.array([to_frame(x, y, origin) for x, y in pts])
              for name, pts in KINDS.items()}
    totals = dict.fromkeys(KINDS, 0)
    state = {'next': FIRST_S, 'snapshots': 0}

    def observe(kind, t, name, value, pose, mapper):
        if t is None or not math.isfinite(t) or t < state['next']:
            return
        state['next'] += PERIOD_S
        state['snapshots'] += 1
        grid = mapper.grid
        log_odds, observed = grid.log_odds, grid.observed
        for key, xy in points.items():
            ix, iy = grid.world_to_cell(xy[:, 0], xy[:, 1])
            ix, iy = np.asarray(ix, dtype=int), np.asarray(iy, dtype=int)
            inside = (iy >= 0) & (iy < log_odds.shape[0]) & (ix >= 0) & (ix < log_odds.shape[1])
            cells = (iy[inside], ix[inside])
            totals[key] += int(np.sum(observed[cells] & (log_odds[cells] < FREE_BELOW)))

    replay(read_events(folder / 'bag'), config, observe=observe)
    n = max(1, state['snapshots'])
    return {key: total / n for key, total in totals.items()}, state['snapshots']


def parse(argv) -> tuple[list[Path], dict]:
    """Run folders and the settings: SETTINGS plus each ``--set LABEL NAME=VALUE,...``."""
    folders, settings, args = [], dict(SETTINGS), list(argv)
    while args:
        item = args.pop(0)
        if item != '--set':
            folders.append(Path(item))
            continue
        if len(args) < 2:
            raise SystemExit('--set takes a label and NAME=VALUE,...')
        label, changes = args.pop(0), args.pop(0)
        _, settings[label] = mapping_configs(
            [f'sonar.{change}' for change in changes.split(',') if change])
    return folders, settings


def main(argv) -> int:
    folders, settings = parse(argv)
    if not folders:
        print(__doc__, file=sys.stderr)
        return 2
    sums = {label: np.zeros(len(KINDS) + 1) for label in settings}
    print(f'{"run":44} ' + ' | '.join(f'{label + ": " + ", ".join(KINDS) + " free":>42}'
                                      for label in settings))
    for folder in folders:
        cols = []
        for label, config in settings.items():
            free, n = free_counts(folder, config)
            sums[label] += [free[key] * n for key in KINDS] + [n]
            cols.append(' '.join(f'{free[key]:8.1f}' for key in KINDS))
        name = (f'{folder.parents[4].name}/{folder.name}' if len(folder.parents) > 4
                else str(folder))
        print(f'{name:44} ' + ' | '.join(f'{c:>42}' for c in cols), flush=True)
    for label, sums_ in sums.items():
        wall, passage, jamb, mouth, n = *sums_[:-1] / max(1.0, sums_[-1]), int(sums_[-1])
        print(f'{label}: {wall:.1f} wall cells, {passage:.1f} of the passage\'s '
              f'{len(PASSAGE)}, {jamb:.2f} of the jambs\' {len(JAMBS)} end cells and '
              f'{mouth:.2f} of the mouth\'s {len(MOUTH)} edge cells held free per snapshot, '
              f'{n} snapshots')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
