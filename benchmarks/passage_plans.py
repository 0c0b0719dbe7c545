"""Where the planner would take the robot through motion_passages' inner wall, with other
settings, at moments of recorded runs.

    .venv/bin/python benchmarks/passage_plans.py RUN_FOLDER [...] [--set LABEL NAME=VALUE,...]

RUN_FOLDERs are bench-motion's motion_passages runs (bag/, goals.jsonl,
ground_truth.csv). For every goal on the other side of the inner wall (x = 3) from the
robot, every 5 s of sim time until the robot has crossed, a fresh GoalPlanner gets the
/map and /odometry/filtered of that moment and plans with probing allowed, once per
setting: the defaults, and each ``--set`` (PlannerConfig fields, ``cspace.NAME`` for
CSpaceConfig, as plan_at.py). Each plan is classed by where it crosses x = 3:
``passage`` (y 1.20-1.63), ``outside`` (it leaves the room, y < 0 or > 4: a detour
through the unknown beyond a wall not yet mapped from near), ``wall`` (anywhere else:
through a stretch the map has cleared, or a probe of the wall), ``none`` (no plan).
Prints one line per moment (a * marks a probe plan) and the counts per setting.

``--remap LABEL NAME=VALUE,...`` plans on maps rebuilt instead: the run's readings
replayed through the mapper at the UKF's poses (``mapping.replay``) with the grid's
(``grid.NAME``) or the sonar model's (``sonar.NAME``) settings changed (none: the
defaults, a replay of the live map), the planner's defaults. So a mapping change is
judged by the plans it leads to; compare remapped settings with each other.

Offline and deterministic, like plan_at.py, and with its limit: the fresh planner has
none of the run's collision or probe marks. Reads ground truth for the frame and for
which side of the wall the robot is on: a tool for the bench, not for the stack.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
from lockstep_runs import bag_messages, from_odom, read_ground_truth
from mapping import read_events, replay
from plan_at import config_with, field_value, planner_at
from robovac_mapping.inverse_sonar_model import SonarModelConfig
from robovac_mapping.log_odds_grid import GridConfig
from robovac_planning.astar import Unreachable
from robovac_planning.config_space import GridGeometry

WALL_X = 3.0                    # motion_passages: the inner wall, x 2.95 .. 3.05
PASSAGE_Y = (1.20, 1.63)        # ... and its only opening
ROOM_Y = (0.0, 4.0)
STEP_S = 5.0


def crossing_kind(points: np.ndarray) -> str:
    """Where a path (world (n, 2)) crosses x = WALL_X."""
    dense = np.array([a + (b - a) * s for a, b in zip(points[:-1], points[1:])
                      for s in np.linspace(0.0, 1.0, 11)]) if len(points) > 1 else points
    if ((dense[:, 1] < ROOM_Y[0] - 0.05) | (dense[:, 1] > ROOM_Y[1] + 0.05)).any():
        return 'outside'
    near = dense[np.abs(dense[:, 0] - WALL_X) < 0.03]
    if len(near) == 0:
        return 'none'
    return 'passage' if PASSAGE_Y[0] <= near[:, 1].mean() <= PASSAGE_Y[1] else 'wall'


def moments(folder: Path):
    """(t, goal_world, map, odometry) for each STEP_S of each goal across the wall."""
    gt = read_ground_truth(folder)
    goals = [json.loads(line) for line in (folder / 'goals.jsonl').read_text().splitlines()
             if line.strip()]
    msgs = {'/map': [], '/odometry/filtered': []}
    for topic, t_ns, msg in bag_messages(folder / 'bag', tuple(msgs)):
        msgs[topic].append((t_ns * 1e-9, msg))
    stamps = {k: np.array([t for t, _ in v]) for k, v in msgs.items()}

    def at(topic, t):
        i = np.searchsorted(stamps[topic], t, side='right') - 1
        return msgs[topic][i][1] if i >= 0 else None

    for g in goals:
        if g['outcome'] == 'UNREACHABLE' and g['reason'] != 'timeout':
            continue                    # the pen: no side to reach
        for t in np.arange(g['t_start'] + 3.0, g['t_end'], STEP_S):
            x_true = gt[min(np.searchsorted(gt[:, 0], t), len(gt) - 1), 1]
            if (x_true - WALL_X) * (g['goal_world'][0] - WALL_X) > 0:
                break                   # crossed
            grid, odom = at('/map', t), at('/odometry/filtered', t)
            if grid is not None and odom is not None:
                yield g['index'], float(t), g['goal_world'], grid, odom


def plan_kind(config, grid, odom, goal_world, origin, t) -> str:
    try:
        res = planner_at(config, grid, odom, goal_world, origin, t).plan(now=t, allow_probe=True)
    except Unreachable:
        return 'none'
    points = np.array([from_odom(x, y, origin) for x, y in res.poses[:, :2]])
    return crossing_kind(points) + ('*' if res.probe else '')


def mapping_configs(values: list[str]) -> tuple[GridConfig, SonarModelConfig]:
    """``grid.NAME=VALUE`` and ``sonar.NAME=VALUE`` as the two configs."""
    changes = {'grid': {}, 'sonar': {}}
    for item in values:
        name, _, text = item.partition('=')
        part, _, field = name.partition('.')
        if part not in changes:
            raise SystemExit(f'{name!r}: --remap takes grid.NAME or sonar.NAME')
        changes[part][field] = text
    grid, sonar = GridConfig(), SonarModelConfig()
    return (GridConfig(**{k: field_value(grid, k, v) for k, v in changes['grid'].items()}),
            SonarModelConfig(**{k: field_value(sonar, k, v)
                                for k, v in changes['sonar'].items()}))


def remapped(folder: Path, configs, times) -> dict:
    """The replayed mapper's export at each of ``times``: t -> (occupancy, geometry)."""
    grid_config, sonar_config = configs
    want, state, out = sorted(times), {'i': 0}, {}

    def observe(kind, t, name, value, pose, mapper):
        while (t is not None and math.isfinite(t) and state['i'] < len(want)
               and t >= want[state['i']]):
            g = mapper.grid
            out[want[state['i']]] = (mapper.occupancy().astype(np.int16),
                                     GridGeometry(g.resolution, *g.origin))
            state['i'] += 1

    replay(read_events(folder / 'bag'), sonar_config, observe=observe, grid=grid_config)
    return out


def parse(argv) -> tuple[list[Path], dict, dict]:
    settings, remaps = {'default': config_with([])}, {}
    folders, i = [], 0
    while i < len(argv):
        if argv[i] in ('--set', '--remap') and i + 2 < len(argv):
            label, values = argv[i + 1], [v for v in argv[i + 2].split(',') if v]
            if argv[i] == '--set':
                settings[label] = config_with(values)
            else:
                remaps[label] = mapping_configs(values)
            i += 3
        else:
            folders.append(Path(argv[i]))
            i += 1
    return folders, settings, remaps


def main(argv) -> int:
    folders, settings, remaps = parse(argv)
    if not folders:
        print(__doc__, file=sys.stderr)
        return 2
    counts = {label: {'passage': 0, 'wall': 0, 'outside': 0, 'none': 0}
              for label in [*settings, *remaps]}
    for folder in folders:
        origin = tuple(read_ground_truth(folder)[0, 1:4])
        found = list(moments(folder))
        maps = {label: remapped(folder, configs, [m[1] for m in found])
                for label, configs in remaps.items()}
        for index, t, goal, grid, odom in found:
            kinds = {label: plan_kind(cfg, grid, odom, goal, origin, t)
                     for label, cfg in settings.items()}
            kinds.update({label: plan_kind(settings['default'], maps[label][t], odom, goal,
                                           origin, t) if t in maps[label] else 'none'
                          for label in remaps})
            for label, kind in kinds.items():
                counts[label][kind.rstrip('*')] += 1
            print(f'{folder} goal {index} t={t:6.1f} '
                  + ' '.join(f'{k}:{v:9s}' for k, v in kinds.items()), flush=True)
    for label, c in counts.items():
        n = max(1, sum(c.values()))
        print(f'{label:12s} ' + ' '.join(f'{k} {v}' for k, v in c.items())
              + f'  (passage {c["passage"] / n:.2f}, outside {c["outside"] / n:.2f})')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
