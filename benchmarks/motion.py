"""Motion benchmark: go-to-goal missions of the whole stack, judged against ground truth.

    .venv/bin/python benchmarks/motion.py [--quick] [--world W ...] [--replay-only]
                                          [--out out/bench/motion]

Each run is one world and one seed (five worlds, two seeds: 40 start/goal pairs):
``robovac-bringup --goals`` (lockstep, process per node, bag recorded) starts the
simulator, the drivers, the UKF, the live occupancy grid, the A* planner and the PID
controller on the dock; the goal sequencer (a test fixture) sends four goals one after
another, each from wherever the previous one ended, in the odom frame. The robot knows
only its sensors: the planner plans on the live map and the UKF's estimate; nothing of
the stack reads ground truth.

Goals. A seeded draw from the floor the robot's centre can reach (the free floor less
every wall, obstacle and hole grown by the robot's radius plus 2 cm, in the part
connected to the dock), kept >= 0.35 m from every hazard, each leg >= 1.2 m long,
alternating goals whose straight line from the previous goal is blocked ("behind" an
obstacle or a corner) with open ones. Hand-placed goals add what a draw would rarely
give: the doorway-like passage of motion_passages (0.43 m, the robot plus 10 cm) in
both directions, and unreachable goals (inside the sofa, inside a pillar, inside a
closed pen). A goal's expectation comes from the geometry, not from a label: it is
'reach' when it lies on the reachable floor and 'unreachable' otherwise.

A pair passes when, between its start and its end: no collision (the world's contact
events), no fall (a wheel over a hole), the robot's rim kept >= 1 cm from every
obstacle, wall and hole (ground truth, ``min_clearance``), and either the goal was
reported reached with the true centre within ``GOAL_TOLERANCE_M`` of it, or an
unreachable goal was reported unreachable. Writes <out>/results.json (one record per
start/goal pair, the summary) and prints a table.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
from lockstep_runs import (
    FLOORPLANS,
    REPO,
    Mission,
    bench_args,
    fmt,
    hazards,
    read_ground_truth,
    simulate_and_score,
    write_results,
)
from robovac_sim.evaluation import count_falls, min_clearance
from robovac_sim.robot_geometry import ROBOT
from robovac_sim.world_spec import load_world
from shapely.geometry import LineString, Point, Polygon

WORLDS = {
    'living_room': REPO / 'src/robovac_bringup/robovac_bringup/worlds/living_room.yaml',
    'tb3_world': FLOORPLANS / 'tb3_world.yaml',
    'houseexpo_466543a7': FLOORPLANS / 'houseexpo_466543a7.yaml',
    'houseexpo_139d9a8a': FLOORPLANS / 'houseexpo_139d9a8a.yaml',
    'motion_passages': REPO / 'benchmarks/worlds/motion_passages.yaml',
}
# Hand-placed goals, by (world, seed): (index in the run's sequence, point).
PLACED = {
    ('living_room', 0): [(2, (2.5, 3.7))],                  # inside the sofa
    ('tb3_world', 0): [(2, (0.025, 0.0))],                  # inside the middle pillar
    ('motion_passages', 0): [(0, (4.0, 1.4)),               # through the passage
                             (2, (1.0, 1.4)),               # and back
                             (3, (1.7, 2.9))],              # inside the closed pen
    ('motion_passages', 1): [(1, (4.4, 0.8)),               # through the passage
                             (3, (1.6, 0.6))],              # and back
}
# Each run starts on the dock with a fresh estimate: short runs, so that the goal
# tolerance judges the planner and the controller more than the UKF's drift over
# minutes (the estimate's own miss is reported next to the true one).
GOALS_PER_RUN = 4
SEEDS = (0, 1)
GOAL_CLEARANCE_M = 0.35         # drawn goals: centre to the nearest hazard
MIN_LEG_M = 1.2
GOAL_TOLERANCE_M = 0.25         # true centre to the goal when it is reported reached
MIN_RIM_CLEARANCE_M = 0.01      # seed: stop at least 1 cm before an object
GOAL_TIMEOUT_S = 150.0          # sim s per goal
INFLATION_M = ROBOT.radius_m + 0.02


# ----------------------------------------------------------------------- goals


def reachable_centres(spec):
    """Where the robot's centre can go: the floor less the hazards grown by its radius
    plus 2 cm, the part that holds (or is nearest) the start."""
    space = Polygon(spec.outline).difference(hazards(spec).buffer(INFLATION_M))
    parts = list(getattr(space, 'geoms', [space]))
    start = Point(spec.start_pose[:2])
    return min(parts, key=lambda p: p.distance(start))


def blocked(a, b, hz) -> bool:
    """The straight drive from a to b would touch a hazard."""
    return LineString([a, b]).buffer(ROBOT.radius_m).intersects(hz)


def draw_goals(world: str, seed: int) -> list[tuple[float, float]]:
    spec = load_world(WORLDS[world])
    hz = hazards(spec)
    region = reachable_centres(spec).buffer(-(GOAL_CLEARANCE_M - INFLATION_M))
    minx, miny, maxx, maxy = region.bounds
    xs, ys = np.meshgrid(np.arange(minx, maxx, 0.25), np.arange(miny, maxy, 0.25))
    pts = [p for p in zip(xs.ravel().round(2), ys.ravel().round(2))
           if region.contains(Point(p))]
    rng = np.random.default_rng([seed, sum(map(ord, world))])
    rng.shuffle(pts)
    placed = dict(PLACED.get((world, seed), []))
    goals: list = []
    here = tuple(spec.start_pose[:2])
    while len(goals) < GOALS_PER_RUN:
        i = len(goals)
        if i in placed:
            goal = placed[i]
        else:
            want_blocked = i % 2 == 0
            far = [p for p in pts if math.dist(p, here) >= MIN_LEG_M
                   and all(math.dist(p, g) > 0.5 for g in goals)]
            if not far:
                break
            goal = next((p for p in far if blocked(here, p, hz) == want_blocked), far[0])
            pts.remove(goal)
        goals.append(tuple(float(v) for v in goal))
        if reachable_centres(spec).contains(Point(goal)):
            here = goal                 # an unreachable goal leaves the robot near it
    return goals


def build_missions(quick: bool, only=None) -> list[Mission]:
    worlds = ['motion_passages'] if quick else list(only or WORLDS)
    missions = []
    for world in worlds:
        for seed in SEEDS:
            if quick and seed:
                continue
            goals = draw_goals(world, seed)
            limit = GOAL_TIMEOUT_S * len(goals) + 60.0
            start = tuple(load_world(WORLDS[world]).start_pose[:2])
            missions.append(Mission(world, 'goals', seed, (), (start, *goals), limit,
                                    goals=tuple(goals), goal_timeout_s=GOAL_TIMEOUT_S))
    return missions


# ----------------------------------------------------------------------- scoring


def read_events(folder: Path) -> list[dict]:
    path = folder / 'events.jsonl'
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def score_run(mission: Mission, folder: Path) -> list[dict]:
    spec = load_world(WORLDS[mission.world])
    region = reachable_centres(spec)
    t, gx, gy, gyaw = read_ground_truth(folder).T
    events = read_events(folder)
    goals_file = folder / 'goals.jsonl'
    done = {}
    if goals_file.exists():
        for line in goals_file.read_text().splitlines():
            if line.strip():
                rec = json.loads(line)
                done[rec['index']] = rec
    records = []
    for i, goal in enumerate(mission.goals):
        expected = 'reach' if region.contains(Point(goal)) else 'unreachable'
        rec = {'world': mission.world, 'seed': mission.seed, 'index': i,
               'goal': list(goal), 'expected': expected}
        g = done.get(i)
        if g is None:                   # the run ended before this goal finished
            rec.update(outcome='NOT_RUN', passed=False)
            records.append(rec)
            continue
        window = (t >= g['t_start']) & (t <= g['t_end'])
        x, y, yaw = gx[window], gy[window], gyaw[window]
        start = g['start_truth']
        rec.update(
            start=start[:2], kind=goal_kind(start[:2], goal, spec, expected),
            outcome=g['outcome'], reason=g.get('reason', ''),
            time_s=g['t_end'] - g['t_start'],
            distance_to_goal_m=g['distance_to_goal_m'],
            estimate_distance_to_goal_m=g.get('estimate_distance_to_goal_m'),
            path_length_m=float(np.hypot(np.diff(x), np.diff(y)).sum()) if len(x) > 1 else 0.0,
            collisions=sum(1 for e in events if e['kind'] == 'collision'
                           and g['t_start'] <= e['t'] <= g['t_end']),
            falls=count_falls(spec, x, y, yaw) if len(x) else 0,
            min_clearance_m=min_clearance(spec, x, y, ROBOT.radius_m, ROBOT.height_m)
            if len(x) else None)
        safe = (rec['collisions'] == 0 and rec['falls'] == 0 and rec['min_clearance_m'] is not None
                and rec['min_clearance_m'] >= MIN_RIM_CLEARANCE_M)
        if expected == 'reach':
            ok = g['outcome'] == 'SUCCEEDED' and g['distance_to_goal_m'] <= GOAL_TOLERANCE_M
        else:
            ok = g['outcome'] == 'UNREACHABLE'
        rec['passed'] = bool(safe and ok)
        records.append(rec)
    return records


def goal_kind(start, goal, spec, expected) -> str:
    if expected == 'unreachable':
        return 'unreachable'
    walls = [Polygon(o_poly) for o_poly in passage_sides(spec)]
    line = LineString([start, goal])
    if walls and any(line.intersects(w) for w in walls):
        return 'passage'
    return 'behind' if blocked(start, goal, hazards(spec)) else 'open'


def passage_sides(spec) -> list:
    """The inner wall of motion_passages (the only world with a passage), as polygons
    from x = 2.95 to 3.05 across the whole room; [] elsewhere."""
    if spec.name != 'motion_passages':
        return []
    return [[(2.95, 0.0), (3.05, 0.0), (3.05, 4.0), (2.95, 4.0)]]


# ----------------------------------------------------------------------- report


def summary(records: list[dict], walls: dict) -> dict:
    ran = [r for r in records if r['outcome'] != 'NOT_RUN']
    reach = [r for r in ran if r['expected'] == 'reach']
    unreach = [r for r in ran if r['expected'] == 'unreachable']
    clear = [r['min_clearance_m'] for r in ran if r.get('min_clearance_m') is not None]
    return {
        'pairs': len(records), 'ran': len(ran), 'passed': sum(r['passed'] for r in records),
        'worlds': sorted({r['world'] for r in records}),
        'collisions': sum(r.get('collisions', 0) for r in ran),
        'falls': sum(r.get('falls', 0) for r in ran),
        'min_clearance_m': min(clear) if clear else None,
        'reached': sum(r['outcome'] == 'SUCCEEDED' and r['distance_to_goal_m'] <= GOAL_TOLERANCE_M
                       for r in reach),
        'reachable_goals': len(reach),
        'unreachable_reported': sum(r['outcome'] == 'UNREACHABLE' for r in unreach),
        'unreachable_goals': len(unreach),
        'mean_distance_to_goal_m': float(np.mean([r['distance_to_goal_m'] for r in reach
                                                  if r['outcome'] == 'SUCCEEDED']))
        if any(r['outcome'] == 'SUCCEEDED' for r in reach) else None,
        'kinds': {k: sum(r.get('kind') == k for r in records)
                  for k in ('open', 'behind', 'passage', 'unreachable')},
        'goal_tolerance_m': GOAL_TOLERANCE_M,
        'run_wall_s': walls,
    }


def print_table(records: list[dict]) -> None:
    print(f'\n{"world":<20}{"s":>2}{"#":>2} {"kind":<12}{"outcome":<26}{"dist m":>7}{"est m":>7}'
          f'{"time s":>8}'
          f'{"path m":>8}{"coll":>5}{"fall":>5}{"clear m":>8}  pass')
    for r in records:
        outcome = (r['outcome'] + (f' {r["reason"]}' if r.get('reason') else ''))[:25]
        print(f'{r["world"]:<20}{r["seed"]:>2}{r["index"]:>2} {r.get("kind", "-"):<12}'
              f'{outcome:<26}{fmt(r.get("distance_to_goal_m"), ".3f"):>7}'
              f'{fmt(r.get("estimate_distance_to_goal_m"), ".3f"):>7}'
              f'{fmt(r.get("time_s"), ".1f"):>8}'
              f'{fmt(r.get("path_length_m"), ".2f"):>8}{fmt(r.get("collisions"), "d"):>5}'
              f'{fmt(r.get("falls"), "d"):>5}{fmt(r.get("min_clearance_m"), ".3f"):>8}  '
              f'{"yes" if r["passed"] else "NO"}')


def print_summary(s: dict) -> None:
    print(f'\n{s["passed"]}/{s["pairs"]} pairs pass in {len(s["worlds"])} worlds; '
          f'kinds {s["kinds"]}')
    print(f'reached {s["reached"]}/{s["reachable_goals"]} reachable goals within '
          f'{s["goal_tolerance_m"]} m (mean true distance {fmt(s["mean_distance_to_goal_m"], ".3f")} m); '
          f'unreachable reported {s["unreachable_reported"]}/{s["unreachable_goals"]}')
    print(f'collisions {s["collisions"]}, falls {s["falls"]}, min rim clearance '
          f'{fmt(s["min_clearance_m"], ".3f")} m')


def main(argv=None) -> int:
    args = bench_args(__doc__, REPO / 'out/bench/motion', 'one world, one run of four goals',
                      argv, worlds=WORLDS)
    out = args.out.resolve()
    missions = build_missions(args.quick, args.world)
    for m in missions:
        print(f'{m.name}: goals ' + ' '.join(f'({x:.2f},{y:.2f})' for x, y in m.goals))
    records, failed, walls, sim_wall, score_wall = simulate_and_score(
        missions, WORLDS, out, args.replay_only, score_run)
    s = summary(records, walls) if records else {}
    s.update(simulate_wall_s=sim_wall, score_wall_s=score_wall, failed_runs=failed)
    write_results(out, args.quick, missions, records, s, {})
    if records:
        print_table(records)
        print_summary(s)
    print(f'\nsimulation {sim_wall:.0f} s wall; results in {out / "results.json"}')
    return 0 if records and s['passed'] == s['pairs'] and not failed else 1


if __name__ == '__main__':
    sys.exit(main())
