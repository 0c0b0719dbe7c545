"""The run folder: what the evaluator node records and how a finished run is scored.

Files (all plain text, so an outside check can recompute every number):
- ground_truth.csv  t,x,y,yaw,vacuum,state   world frame, every tick (20 Hz)
- estimate.csv      t,x,y,yaw                the stack's /odometry/filtered, odom frame
- events.jsonl      one JSON object per world event (collision, fall, room_exit, ...)
- run.json          seed, final state, wall time, battery minimum, the world's last stats
- metrics.json      the score, written by ``evaluate_dir``
"""
from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np

from . import evaluation
from .robot_geometry import ROBOT
from .world_spec import WorldSpec

FLUSH_PERIOD_S = 1.0
GT_COLUMNS = ('t', 'x', 'y', 'yaw', 'vacuum', 'state')
EST_COLUMNS = ('t', 'x', 'y', 'yaw')


class RunRecorder:
    def __init__(self, out: Path):
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        # Append: a restarted evaluator continues the same run's files.
        self._gt, self._gt_csv = self._open_csv('ground_truth.csv', GT_COLUMNS)
        self._est, self._est_csv = self._open_csv('estimate.csv', EST_COLUMNS)
        self._events = open(self.out / 'events.jsonl', 'a')
        self._last_flush = time.monotonic()

    def _open_csv(self, name, header):
        path = self.out / name
        fresh = not path.exists() or path.stat().st_size == 0
        f = open(path, 'a', newline='')
        writer = csv.writer(f)
        if fresh:
            writer.writerow(header)
        return f, writer

    def ground_truth(self, t, x, y, yaw, vacuum: bool, state: str) -> None:
        self._gt_csv.writerow([f'{t:.3f}', f'{x:.4f}', f'{y:.4f}', f'{yaw:.4f}', int(vacuum),
                               state])
        self._maybe_flush()

    def estimate(self, t, x, y, yaw) -> None:
        self._est_csv.writerow([f'{t:.3f}', f'{x:.4f}', f'{y:.4f}', f'{yaw:.4f}'])
        self._maybe_flush()

    def event(self, event: dict) -> None:
        self._events.write(json.dumps(event) + '\n')
        self._events.flush()

    def write_extras(self, extras: dict) -> None:
        (self.out / 'run.json').write_text(json.dumps(extras, indent=2))

    def _maybe_flush(self) -> None:
        if time.monotonic() - self._last_flush > FLUSH_PERIOD_S:
            self.flush()

    def flush(self) -> None:
        for f in (self._gt, self._est, self._events):
            if not f.closed:
                f.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        for f in (self._gt, self._est, self._events):
            f.close()


def _read_csv(path: Path, columns: tuple) -> dict | None:
    if not path.exists() or path.stat().st_size == 0:
        return None
    with open(path, newline='') as f:
        rows = list(csv.DictReader(f))
    missing = [c for c in columns if rows and c not in rows[0]]
    if missing:
        raise ValueError(f'{path}: missing columns {missing}')
    try:
        return {c: np.array([float(r[c]) for r in rows]) for c in columns}
    except ValueError as err:
        raise ValueError(f'{path}: {err}') from None


def robot_geometry() -> evaluation.RobotGeometry:
    return evaluation.RobotGeometry(
        radius_m=ROBOT.radius_m, brush_width_m=ROBOT.brush_width_m,
        wheel_base_m=ROBOT.wheel_base_m, wheel_radius_m=ROBOT.wheel_radius_m,
        height_m=ROBOT.height_m)


def read_robot_map(yaml_path: Path):
    """(occupancy, resolution, origin_xy) of the map the occupancy_grid node saved, or
    None. map_server files are read with robovac_mapping's reader, imported here only:
    the mapping package depends on this one, not the other way round."""
    if not Path(yaml_path).exists():
        return None
    from robovac_mapping.map_io import load_map
    occupancy, resolution, origin = load_map(yaml_path)
    return occupancy, resolution, origin[:2]


def evaluate_dir(spec: WorldSpec, out: Path, resolution: float = 0.02) -> dict:
    """Score the run recorded in ``out`` and write ``out/metrics.json``.

    The stack's odom frame starts where the robot started, so the first ground-truth
    pose is the odom origin for the ATE.
    """
    out = Path(out)
    gt = _read_csv(out / 'ground_truth.csv', ('t', 'x', 'y', 'yaw', 'vacuum'))
    est = _read_csv(out / 'estimate.csv', ('t', 'x', 'y', 'yaw'))
    if est is not None and len(est['t']) == 0:
        est = None
    extras = json.loads((out / 'run.json').read_text()) if (out / 'run.json').exists() else {}
    events = []
    if (out / 'events.jsonl').exists():
        events = [json.loads(line) for line in (out / 'events.jsonl').read_text().splitlines()
                  if line.strip()]
    stats = extras.get('stats') or {}
    final_state = extras.get('final_state')
    reported = {
        'seed': extras.get('seed'),
        'final_state': final_state,
        'completed': None if final_state is None else final_state == 'DONE',
        'collisions': sum(1 for e in events if e.get('kind') == 'collision'),
        'wall_time_s': extras.get('wall_time_s'),
        'battery_min_pct': extras.get('battery_min_pct'),
        'battery_depleted': stats.get('battery_depleted'),
        'docked_at_end': stats.get('docked'),
        'dirt_grains_removed': stats.get('dirt_removed'),
    }
    if gt is None:
        gt = {c: np.zeros(0) for c in ('t', 'x', 'y', 'yaw', 'vacuum')}
    origin = (gt['x'][0], gt['y'][0], gt['yaw'][0]) if len(gt['t']) else None
    metrics = evaluation.evaluate_run(spec, gt, est, reported, geometry=robot_geometry(),
                                      resolution=resolution, odom_origin=origin,
                                      robot_map=read_robot_map(out / 'map.yaml'))
    (out / 'metrics.json').write_text(json.dumps(metrics, indent=2, sort_keys=True))
    return metrics
