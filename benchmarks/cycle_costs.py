"""Cost benchmark: the per-call cost of the stack's hot paths, each next to a baseline
measured in the same run.

    .venv/bin/python benchmarks/cycle_costs.py [--repeat 200] [--out out/bench/costs]

* ``controller``: one MotionController.step (the lockstep tick's whole cycle: PID,
  the predictive footprint check on the map, the safety layer, the motor loop) while
  following a 24 m path across a 14 x 14 m map at 5 cm, against the same cycle with
  the predictive check off (what the map check costs). The budget is the tick: 50 ms.
* ``controller_memory``: the same step with every sonar echoing at 0.45 m, so that the
  safety layer's echo memory holds its steady load (some 500 points, each reading
  carving and confirming against them), against the same with the memory off.
* ``planner_plan``: GoalPlanner's whole plan across that map (padding, inflation,
  labels, coarse-to-fine A*, smoothing), against astar.plan alone on its cost grid.
* ``planner_no_path``: GoalPlanner's answer to a goal enclosed by walls on a 14 x 14 m
  map (connectivity labels say no_path before any search), against A* on the same
  cost grid searching the robot's whole region to exhaustion (what the labels save).
* ``evaluator_swept``: the evaluator's brush sweep over 100 000 poses (5000 s of a run
  at 20 Hz), against the sim time those poses span.

Median, 90th percentile and worst wall time per call; the cost of the sonar's map update
per reading is in benchmarks/mapping.py, A* against pyastar2d in benchmarks/astar.py.
Writes <out>/results.json and prints a table. These numbers replace the timed asserts
the unit tests once carried: a test asserts what the code does, a benchmark what it
costs.
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from robovac_planning.astar import Unreachable, astar
from robovac_planning.astar import plan as astar_plan
from robovac_planning.config_space import OCCUPIED, GridGeometry, inflate
from robovac_planning.controller import (
    MotionController,
    MotionControllerConfig,
    PredictConfig,
)
from robovac_planning.planner import GoalPlanner, PlannerConfig
from robovac_planning.safety import SafetyConfig

DT = 0.05


def _stats(times_s) -> dict:
    ms = sorted(1e3 * t for t in times_s)
    return {'calls': len(ms), 'median_ms': statistics.median(ms),
            'p90_ms': ms[int(0.9 * (len(ms) - 1))], 'max_ms': ms[-1]}


def _office_map():
    occ = np.zeros((280, 280), np.int8)
    occ[:, :2] = occ[:2, :] = occ[:, -2:] = occ[-2:, :] = OCCUPIED
    occ[100:104, 40:240] = OCCUPIED
    occ[np.random.default_rng(0).random(occ.shape) < 0.2] = -1
    return occ, GridGeometry(0.05, -7.0, -7.0)


def controller_cycle(repeat: int, predict: bool, sonar_m: float = math.inf,
                     memory_s: float = SafetyConfig().echo_memory_s) -> dict:
    """Steps of a controller driving a unicycle along the path (the commanded speeds
    are what the wheels do: the cost is the controller's, not a plant's). The sonars
    read sonar_m every cycle (inf: no echo, so the echo memory stays empty)."""
    occ, geo = _office_map()
    config = MotionControllerConfig(predict=replace(PredictConfig(), enabled=predict),
                                    safety=replace(SafetyConfig(), echo_memory_s=memory_s))
    ctrl = MotionController(config)
    ctrl.set_map(inflate(occ, geo))
    ctrl.set_path([(-6.0, -6.0), (6.0, -6.0), (6.0, 6.0)])
    x, y, th, t, v, w = -6.0, -6.0, 0.0, 10.0, 0.0, 0.0
    times = []
    for k in range(repeat + 20):
        t = round(t + DT, 9)
        for name in ('left', 'center', 'right'):
            ctrl.update_sonar(name, sonar_m, t)
        for name in ('left', 'right'):
            ctrl.update_cliff(name, 0.03, t)
        ctrl.update_imu(t, 0.0)
        half = 0.235 / 2.0
        start = time.perf_counter()
        out = ctrl.step(t, (x, y, th), (v - w * half, v + w * half), w)
        if k >= 20:                             # the first second starts from rest
            times.append(time.perf_counter() - start)
        v, w = out.cmd
        th += w * DT
        x += v * DT * math.cos(th)
        y += v * DT * math.sin(th)
    return _stats(times)


def _time_calls(call, repeat: int) -> dict:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
    return _stats(times)


def _planner_answer(repeat: int, world, start, goal, config: PlannerConfig,
                    expect: str) -> dict:
    """GoalPlanner from a new goal to its answer (the map and the pose given before the
    clock starts); the answer's status must contain ``expect``."""
    occ, geo = world
    times = []
    for _ in range(repeat):
        p = GoalPlanner(config)
        p.update_map(occ, geo, 0.0)
        p.update_pose(*start, 0.0, 0.0)
        t0 = time.perf_counter()
        p.set_goal(*goal, 0.0)
        update = p.step(0.0)
        times.append(time.perf_counter() - t0)
        assert expect in update.status, update.status
    return _stats(times)


def _search_alone(repeat: int, world, start, goal, search, unreachable_ok=False) -> dict:
    """``search(cost, start_cell, goal_cell)`` on the map's default cost grid."""
    occ, geo = world
    cost = inflate(occ, geo).cost
    s, g = geo.world_to_cell(*start), geo.world_to_cell(*goal)

    def call():
        try:
            search(cost, s, g)
        except Unreachable:
            if not unreachable_ok:
                raise

    return _time_calls(call, repeat)


def _enclosed():
    occ = np.zeros((280, 280), np.int8)
    occ[:2, :] = occ[-2:, :] = occ[:, :2] = occ[:, -2:] = OCCUPIED
    occ[100:180, 100:102] = occ[100:180, 178:180] = OCCUPIED
    occ[100:102, 100:180] = occ[178:180, 100:180] = OCCUPIED
    return occ, GridGeometry(0.05, 0.0, 0.0)


def planner_plan(repeat: int) -> dict:
    """The whole plan across the office map: padding, inflation, labels, coarse-to-fine
    A*, smoothing."""
    return _planner_answer(repeat, _office_map(), (-6.0, -6.0), (6.0, 6.0), PlannerConfig(),
                           'PLANNED')


def _throat_map():
    """14 x 14 m, a wall across the middle whose one gap is mapped 8 cells (0.40 m)
    wide, as bench-motion's 0.43 m passage is, crossed obliquely from (-6, -6)."""
    occ = np.zeros((280, 280), np.int8)
    occ[:2, :] = occ[-2:, :] = occ[:, :2] = occ[:, -2:] = OCCUPIED
    occ[:, 139:141] = OCCUPIED
    occ[150:158, 139:141] = 0
    return occ, GridGeometry(0.05, -7.0, -7.0)


def planner_throat(repeat: int, straighten: bool) -> dict:
    """The whole plan through that gap, with the throat straightened or not."""
    from robovac_planning import planner as planner_module
    keep = planner_module.THROAT_SLACK_M
    planner_module.THROAT_SLACK_M = keep if straighten else -1.0    # -1: never a throat
    try:
        return _planner_answer(repeat, _throat_map(), (-6.0, -6.0), (6.0, 6.0),
                               PlannerConfig(), 'PLANNED')
    finally:
        planner_module.THROAT_SLACK_M = keep


def astar_plan_alone(repeat: int) -> dict:
    return _search_alone(repeat, _office_map(), (-6.0, -6.0), (6.0, 6.0), astar_plan)


def planner_no_path(repeat: int) -> dict:
    return _planner_answer(repeat, _enclosed(), (1.0, 1.0), (7.0, 7.0),
                           PlannerConfig(max_probes=0), 'reason=no_path')


def astar_exhaustive(repeat: int) -> dict:
    return _search_alone(repeat, _enclosed(), (1.0, 1.0), (7.0, 7.0), astar,
                         unreachable_ok=True)


def evaluator_swept(repeat: int) -> dict:
    from robovac_sim.evaluation import FloorRaster, swept_mask
    from robovac_sim.world_spec import load_world
    world = load_world(Path(__file__).parent / 'worlds' / 'motion_passages.yaml')
    raster = FloorRaster(world)
    t = np.arange(100_000) * DT
    xs = 3.0 + 2.5 * np.cos(0.2 * t)
    ys = 2.0 + 1.5 * np.sin(0.23 * t)
    yaws = np.arctan2(np.gradient(ys), np.gradient(xs))
    return _time_calls(lambda: swept_mask(raster, xs, ys, yaws, np.ones_like(xs), 0.24),
                       repeat)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--repeat', type=int, default=200, help='controller cycles timed')
    ap.add_argument('--out', default='out/bench/costs')
    args = ap.parse_args(argv)
    few = max(3, args.repeat // 40)
    rows = [
        ('controller', 'step, predictive check on', controller_cycle(args.repeat, True),
         'step, predictive check off', controller_cycle(args.repeat, False)),
        ('controller_memory', 'step, echoes at 0.45 m, memory', controller_cycle(
            args.repeat, True, 0.45), 'step, echoes at 0.45 m, no memory',
         controller_cycle(args.repeat, True, 0.45, 0.0)),
        ('planner_plan', 'GoalPlanner, the whole plan', planner_plan(few),
         'astar.plan alone, same grid', astar_plan_alone(few)),
        ('planner_throat', 'GoalPlanner, through a 0.40 m gap', planner_throat(few, True),
         'the same, throat not straightened', planner_throat(few, False)),
        ('planner_no_path', 'GoalPlanner, connectivity labels', planner_no_path(few),
         'A* to exhaustion, same grid', astar_exhaustive(few)),
    ]
    try:
        rows.append(('evaluator_swept', 'swept_mask, 100k poses', evaluator_swept(3), None,
                     {'median_ms': 100_000 * DT * 1e3}))
    except ImportError as err:     # pragma: no cover - the simulator package is optional
        print(f'evaluator_swept skipped: {err}')
    results = {}
    print(f"{'case':16} {'measured':34} {'median ms':>10} {'p90 ms':>9} {'max ms':>9}   "
          f"{'baseline':30} {'median ms':>10}")
    for case, what, stats, base_what, base in rows:
        base_what = base_what or 'the sim time those poses span'
        print(f"{case:16} {what:34} {stats['median_ms']:10.3f} {stats['p90_ms']:9.3f} "
              f"{stats['max_ms']:9.3f}   {base_what:30} {base['median_ms']:10.3f}")
        results[case] = {'measured': what, **stats, 'baseline': base_what,
                         'baseline_stats': base,
                         'ratio_to_baseline': stats['median_ms'] / base['median_ms']}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'results.json').write_text(json.dumps(results, indent=1))
    print(f'results in {out / "results.json"}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
