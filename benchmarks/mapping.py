"""Mapping benchmark: the raw eq 3.47 sonar model against the improved one, on the UKF's poses.

    .venv/bin/python benchmarks/mapping.py [--quick] [--replay-only] [--out out/bench/mapping]

1. Runs the scripted test driver (lockstep_runs: process per node, lockstep, bag
   recorded, at most two runs at a time, each in its own ROS domain) over a lawn-mower
   path in four worlds (the living room, the TurtleBot3 arena and two HouseExpo rooms)
   with three seeds. The planned centre path keeps >= 0.3 m from every wall, obstacle
   and hole (shapely); the run's metrics.json reports its collisions.
2. Replays each run's /odometry/filtered, /sonar/* and /cliff/* (and /vacuum) from the
   bag in bag-time order through ``OccupancyMapper``, each reading placed at the UKF's
   pose interpolated at its stamp (as the node does, ``PoseSync``), for every model in
   ``MODELS``: 'raw' is eqs 3.47-3.51 as the seed writes
   them (no consensus, a missing echo clears out to max range), 'no_grazing' the
   defaults without the grazing-wall rule, 'grazing_no_mass' the defaults with any
   line of cells counted as a wall, 'improved' the defaults. 'improved_gt_pose' is the improved model on ground-truth poses
   (interpolated at each reading's stamp), to see how much of the error is the pose's.
   Each map is scored against the world with ``map_metrics`` (2 cm raster): IoU of
   free and occupied, free IoU, mapped vs true free area. The live occupancy_grid
   node's own scores (metrics.json) are listed next to the offline improved replay.
3. Times LogOddsGrid.integrate_sonar per reading at 2 cm and 5 cm cells in a 20 m^2 and
   a 200 m^2 square room (median over random readings): the update touches only the
   cone's bounding box, so its cost must not grow with the room.

Writes <out>/results.json ('records': one per run and model, 'summary', 'cost') and
prints a table; ``--replay-only`` rescoring existing run folders without simulating.
"""
from __future__ import annotations

import itertools
import json
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from lockstep_runs import (
    FLOORPLANS,
    REPO,
    Mission,
    bag_messages,
    bench_args,
    check_planned,
    driven_clearance,
    fmt,
    read_ground_truth,
    simulate_and_score,
    to_odom,
    write_results,
)
from robovac_mapping.inverse_sonar_model import SonarInverseModel, SonarModelConfig
from robovac_mapping.log_odds_grid import GridConfig, LogOddsGrid
from robovac_mapping.mapper import MapperConfig, OccupancyMapper
from robovac_mapping.pose_sync import PoseSync
from robovac_sim.evaluation import (
    MAP_FREE_MAX,
    MAP_OCCUPIED_MIN,
    FloorRaster,
    map_metrics,
)
from robovac_sim.nodes.conversions import stamp_s, yaw_of
from robovac_sim.run_record import read_robot_map
from robovac_sim.scripted_program import parse_program
from robovac_sim.world_spec import load_world
from shapely.geometry import LineString, Polygon

WORLDS = {
    'living_room': REPO / 'src/robovac_bringup/robovac_bringup/worlds/living_room.yaml',
    'tb3_world': FLOORPLANS / 'tb3_world.yaml',
    'houseexpo_466543a7': FLOORPLANS / 'houseexpo_466543a7.yaml',
    'houseexpo_139d9a8a': FLOORPLANS / 'houseexpo_139d9a8a.yaml',
}
SEEDS = (0, 1, 2)
MODELS = {
    'raw': SonarModelConfig(consensus=False, shadow_prob=0.0, no_echo_weight=1.0,
                            no_echo_range_m=4.0, grazing_free_weight=1.0),
    'no_grazing': SonarModelConfig(grazing_free_weight=1.0),    # the defaults before 2026-12
    'grazing_no_mass': SonarModelConfig(grazing_min_mass=0.0),  # ... before dbc0b30
    'improved': SonarModelConfig(),
}
GT_MODEL = 'improved'                    # the model also replayed on ground-truth poses
RECORD_MODELS = (*MODELS, f'{GT_MODEL}_gt_pose')
RASTER_M = 0.02
IOU_AIM = 0.9
AREA_AIM = 0.03                          # |mapped - true free area| / true free area
SIM_CAP_S = {False: 420.0, True: 150.0}
BUMP_CLEARANCE_M = 0.2                   # planned centre path to a bump: the body (0.165 m)
#                                          stays off rugs and thresholds
SPEED_M_S = 0.18                         # the scripted driver's ~0.2 m/s, for the estimate
TURN_S = 5.0                             # per leg: turning on the spot to the next goal

# Lawn-mower programs per world (world frame, metres), after `wait 0.5; vacuum on`.
# `lawnmower x0 y0 x1 y1 spacing` drives rows y0, y0 + spacing, ... up to y1 between
# x0 and x1; each rectangle keeps the centre >= 0.3 m from walls, obstacles and holes.
ROUTES = {
    'living_room': [            # around the rug (a bump: the simulated robot stalls at
        'lawnmower 0.5 2.95 4 2.25 0.35',       # its edge): north of it, east of it,
        'lawnmower 4 1.9 2.3 1.2 0.35',         # then west of it and the strip west
        'goto 2.3 2.05', 'goto 0.6 2.05',       # of the table legs
        'lawnmower 0.6 0.78 1.45 0.48 0.3',
    ],
    'tb3_world': [              # off the dock; the two rows and then two columns of
        'goto 0 -2', 'goto -0.525 -2',          # the corridors between the 3 x 3 pillars
        'goto -0.525 -0.535',                   # (1.1 m apart: no closer spacing fits)
        'lawnmower -2 -0.535 2 0.545 1.08',
        'goto -0.525 0.545', 'goto -0.525 2', 'goto 0.57 2', 'goto 0.57 -2',
    ],
    'houseexpo_466543a7': [     # off the dock; the rectangle west of the slanted east
        'goto 0.6 2.09',                        # wall, then the wider north part
        'lawnmower 0.5 0.5 2.1 3.65 0.35',      # along it
        'lawnmower 2.4 3.65 3.1 2.6 0.35',
    ],
    'houseexpo_139d9a8a': [     # off the dock; the rectangular room, then under its
        'goto 1.5 0.55',                        # gable
        'lawnmower 0.5 0.5 2.5 2.2 0.34',
        'lawnmower 1 2.55 2 3.19 0.32',
    ],
}
QUICK_ROUTE = ('living_room', ['lawnmower 0.5 2.95 4 2.25 0.35'])


# ----------------------------------------------------------------------- missions


def estimated_sim_s(path) -> float:
    """Start-up and IMU calibration, driving at SPEED_M_S and a turn per leg."""
    length = sum(math.dist(a, b) for a, b in itertools.pairwise(path))
    return 5.0 + length / SPEED_M_S + TURN_S * (len(path) - 1)


def lawnmower_mission(world: str, seed: int, route: list[str], cap_s: float) -> Mission:
    commands = ['wait 0.5', 'vacuum on', *route]
    start = tuple(load_world(WORLDS[world]).start_pose[:2])
    path = [start] + [s.args for s in parse_program(commands) if s.op == 'goto']
    limit = min(cap_s, math.ceil(1.5 * estimated_sim_s(path) / 10.0) * 10.0)
    return Mission(world, 'lawnmower', seed, tuple(commands), tuple(path), limit)


def bump_clearance(mission: Mission) -> float:
    """Smallest distance of the planned path to a bump (rug, threshold); inf if none."""
    bumps = [Polygon(b.polygon) for b in load_world(WORLDS[mission.world]).bumps]
    if not bumps:
        return math.inf
    path = LineString(mission.path)
    return min(path.distance(b) for b in bumps)


def build_missions(quick: bool) -> list[Mission]:
    if quick:
        world, route = QUICK_ROUTE
        return [lawnmower_mission(world, 0, route, SIM_CAP_S[True])]
    return [lawnmower_mission(world, seed, ROUTES[world], SIM_CAP_S[False])
            for world in WORLDS for seed in SEEDS]


# ----------------------------------------------------------------------- replay


def read_events(bag: Path) -> list[tuple]:
    """The bag's mapping inputs in bag-time order: (kind, stamp s, name, value) with kind
    pose (value x, y, yaw of the UKF), sonar or cliff (value the range) or vacuum."""
    config = MapperConfig()
    topics = ['/odometry/filtered', '/vacuum', *(f'/sonar/{n}' for n in config.sonar_mounts),
              *(f'/cliff/{n}' for n in config.cliff_mounts)]
    events = []
    for topic, _, msg in bag_messages(bag, topics):
        if topic == '/odometry/filtered':
            p = msg.pose.pose
            events.append(('pose', stamp_s(msg.header.stamp), '',
                           (float(p.position.x), float(p.position.y), yaw_of(p.orientation))))
        elif topic == '/vacuum':
            events.append(('vacuum', math.nan, '', bool(msg.data)))
        else:
            kind = topic.split('/')[1]
            name = msg.header.frame_id.removeprefix(f'{kind}_')
            events.append((kind, stamp_s(msg.header.stamp), name, float(msg.range)))
    return events


def gt_poses(events: list[tuple], gt_odom: np.ndarray) -> list:
    """Ground truth (odom frame) interpolated at each event's stamp (None: no stamp)."""
    t = np.array([e[1] for e in events])
    known = np.isfinite(t)
    xs, ys, yaws = (np.interp(t, gt_odom[:, 0], gt_odom[:, k]) for k in (1, 2, 3))
    return [(float(x), float(y), float(a)) if ok else None
            for x, y, a, ok in zip(xs, ys, yaws, known)]


def replay(events: list[tuple], sonar: SonarModelConfig, poses=None,
           observe=None, grid: GridConfig | None = None) -> OccupancyMapper:
    """Feed the events through a mapper as the occupancy_grid node does: each reading at
    the UKF's pose interpolated at its stamp (``PoseSync``), or, with ``poses`` (one per
    event), at its own. ``observe(kind, t, name, value, pose, mapper)``, if given, is
    called after each reading is fused. ``grid``: the grid's settings (the defaults)."""
    mapper = OccupancyMapper(MapperConfig(sonar=sonar, grid=grid or GridConfig()))
    sync = PoseSync()
    vacuum, seen_pose = False, False

    def fuse(kind, t, name, value, at):
        if kind == 'sonar':
            mapper.on_sonar(name, value, at)
        else:
            mapper.on_cliff(name, value, at)
        if observe is not None:
            observe(kind, t, name, value, at, mapper)

    for i, (kind, t, name, value) in enumerate(events):
        if kind == 'vacuum':
            vacuum = value
        elif kind == 'pose':
            pose = value if poses is None else poses[i]
            mapper.on_pose(pose, vacuum)
            seen_pose = True
            if poses is None:
                for (k, tr, n, v), at in sync.add_pose(t, pose):
                    fuse(k, tr, n, v, at)
        elif poses is not None:
            if seen_pose:                # as the node: nothing is mapped before a pose
                fuse(kind, t, name, value, poses[i])
        else:
            for (k, tr, n, v), at in sync.add_reading(t, (kind, t, name, value)):
                fuse(k, tr, n, v, at)
    return mapper


def map_classes(occ: np.ndarray) -> np.ndarray:
    """-1 unknown, 0 free, 1 occupied, 2 undecided, as map_metrics reads a map."""
    out = np.full(occ.shape, 2, dtype=np.int8)
    out[occ < 0] = -1
    out[(occ >= 0) & (occ <= MAP_FREE_MAX)] = 0
    out[occ >= MAP_OCCUPIED_MIN] = 1
    return out


def live_agreement(folder: Path, mapper: OccupancyMapper) -> float | None:
    """Share of the cells known to either map where the live node's saved map and the
    offline replay agree on free / occupied / undecided (same grid origin assumed)."""
    live = read_robot_map(folder / 'map.yaml')
    if live is None:
        return None
    occ, resolution, origin = live
    grid = mapper.grid
    if abs(resolution - grid.resolution) > 1e-9:
        return None
    shift = [round((o - g) / resolution) for o, g in zip(origin, grid.origin)]
    ours = mapper.occupancy()
    ny = max(occ.shape[0] + shift[1], ours.shape[0]) - min(shift[1], 0)
    nx = max(occ.shape[1] + shift[0], ours.shape[1]) - min(shift[0], 0)
    a = np.full((ny, nx), -1, dtype=np.int8)
    b = np.full((ny, nx), -1, dtype=np.int8)
    oy, ox = -min(shift[1], 0), -min(shift[0], 0)
    a[oy:oy + ours.shape[0], ox:ox + ours.shape[1]] = map_classes(ours)
    ly, lx = oy + shift[1], ox + shift[0]
    b[ly:ly + occ.shape[0], lx:lx + occ.shape[1]] = map_classes(occ)
    known = (a >= 0) | (b >= 0)
    return float(np.count_nonzero((a == b) & known) / max(1, np.count_nonzero(known)))


_RASTERS: dict = {}


def raster(world: str) -> FloorRaster:
    if world not in _RASTERS:
        _RASTERS[world] = FloorRaster(load_world(WORLDS[world]), RASTER_M)
    return _RASTERS[world]


def scored(mapper: OccupancyMapper, world: str, odom_origin) -> dict:
    m = {k: None if v is None else float(v) for k, v in map_metrics(
        raster(world), mapper.occupancy(), mapper.grid.resolution, mapper.grid.origin,
        odom_origin).items()}
    rel = m['map_area_error_m2'] / m['true_free_area_m2']
    return {**m, 'area_error_rel': rel,
            'meets_iou_aim': m['map_iou'] is not None and m['map_iou'] >= IOU_AIM,
            'meets_area_aim': abs(rel) <= AREA_AIM}


def score_run(mission: Mission, folder: Path) -> list[dict]:
    metrics = json.loads((folder / 'metrics.json').read_text())
    world_gt = read_ground_truth(folder)
    gt = to_odom(world_gt)
    odom_origin = tuple(world_gt[0, 1:4])
    events = read_events(folder / 'bag')
    start = load_world(WORLDS[mission.world]).start_pose
    common = {'world': mission.world, 'seed': mission.seed, 'run': mission.name,
              'sim_time_s': metrics.get('sim_time_s'), 'wall_time_s': metrics.get('wall_time_s'),
              'collisions': metrics.get('collisions'),
              'min_clearance_m': metrics.get('min_clearance_m'),      # body, dock included
              'driven_centre_clearance_m': driven_clearance(world_gt, WORLDS[mission.world]),
              'final_state': metrics.get('final_state'),
              'online_ate_rmse_m': metrics.get('ate_rmse_m'),
              'gt_first_pose_from_start_m': math.dist(world_gt[0, 1:3], start[:2]),
              'sonar_readings': sum(e[0] == 'sonar' for e in events),
              'live': {k: metrics.get(k) for k in ('map_iou', 'map_free_iou',
                                                    'mapped_free_area_m2', 'true_free_area_m2',
                                                    'map_area_error_m2')}}
    runs = [(name, cfg, None) for name, cfg in MODELS.items()]
    runs.append((f'{GT_MODEL}_gt_pose', MODELS[GT_MODEL], gt_poses(events, gt)))
    records = []
    for name, cfg, poses in runs:
        t0 = time.monotonic()
        mapper = replay(events, cfg, poses)
        replay_s = time.monotonic() - t0
        record = {**common, 'model': name, 'poses': 'ukf' if poses is None else 'ground_truth',
                  **scored(mapper, mission.world, odom_origin), 'counts': dict(mapper.counts),
                  'grid_shape': list(mapper.grid.shape), 'replay_s': replay_s}
        if name == GT_MODEL:
            record['live_map_agreement'] = live_agreement(folder, mapper)
        records.append(record)
    return records


# ----------------------------------------------------------------------- update cost


def random_readings(n: int, seed: int = 0) -> list[tuple]:
    """(u, v, yaw, z): the pose as fractions of the room, a range of 0.1-4 m or, one in
    ten, no echo (+inf)."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.1, 4.0, n)
    z[rng.random(n) < 0.1] = math.inf
    return list(zip(rng.random(n), rng.random(n), rng.uniform(-math.pi, math.pi, n), z))


def room_grid(area_m2: float, resolution: float, model: SonarInverseModel):
    """A grid over a square room of area_m2 (centred on the origin) and out to a
    reading's reach beyond its walls, so no update grows it; the room's side."""
    side = math.sqrt(area_m2)
    reach = model.config.max_range_m + model.config.d3_m
    size = side + 2.0 * reach + 0.5
    return LogOddsGrid(GridConfig(resolution_m=resolution, initial_width_m=size,
                                  initial_height_m=size)), side


def update_cost(n: int = 3000, warmup: int = 200, rooms=(20.0, 200.0),
                resolutions=(0.02, 0.05)) -> dict:
    """Median wall time of one integrate_sonar per resolution, room and model. The two
    rooms take the same readings (poses scaled to the room) turn about, so a busy
    machine slows both alike."""
    readings = random_readings(n + warmup)
    table = []
    for resolution in resolutions:
        for name, cfg in MODELS.items():
            model = SonarInverseModel(cfg)
            grids = [room_grid(area, resolution, model) for area in rooms]
            times = [[] for _ in rooms]
            for i, (u, v, yaw, z) in enumerate(readings):
                for k, (grid, side) in enumerate(grids):
                    pose = ((u - 0.5) * (side - 0.4), (v - 0.5) * (side - 0.4), yaw)
                    t0 = time.perf_counter_ns()
                    grid.integrate_sonar(pose, z, model)
                    dt = time.perf_counter_ns() - t0
                    if i >= warmup:
                        times[k].append(dt / 1000.0)
            row = {'resolution_m': resolution, 'model': name}
            for area, (grid, _), us in zip(rooms, grids, times):
                row[f'median_us_{area:g}m2'] = float(np.median(us))
                row[f'p90_us_{area:g}m2'] = float(np.percentile(us, 90))
                row[f'grid_cells_{area:g}m2'] = int(grid.shape[0] * grid.shape[1])
            row['ratio'] = row[f'median_us_{rooms[1]:g}m2'] / row[f'median_us_{rooms[0]:g}m2']
            table.append(row)
    worst = max(r['ratio'] for r in table)
    return {'readings': n, 'rooms_m2': list(rooms), 'table': table, 'worst_ratio': worst,
            'ratio_limit': 1.5, 'does_not_grow': bool(worst < 1.5)}


# ----------------------------------------------------------------------- report


def pct(value) -> str:
    return fmt(None if value is None else value * 100, '+.1f')


def print_table(records: list[dict]) -> None:
    by = {(r['run'], r['model']): r for r in records}
    runs = sorted({r['run'] for r in records}, key=lambda n: (n.rsplit('_s', 1)[0], n))
    head = (f'{"run":<34}{"model":<18}{"IoU":>7}{"freeIoU":>8}{"mapped":>8}{"true":>7}'
            f'{"err m2":>8}{"err %":>7}{"coll":>5}')
    print('\nmap vs world (2 cm raster, odom frame); aims: IoU >= '
          f'{IOU_AIM}, |area error| <= {AREA_AIM * 100:.0f} % (UKF poses)')
    print(head)
    print('-' * len(head))
    for run in runs:
        rows = [(m, by[(run, m)]) for m in RECORD_MODELS if (run, m) in by]
        first = rows[0][1]
        live = first['live']
        if live.get('map_iou') is not None:
            rel = live['map_area_error_m2'] / live['true_free_area_m2']
            rows.append(('live node', {**live, 'area_error_rel': rel, 'collisions': None}))
        for i, (model, r) in enumerate(rows):
            mark = '' if r.get('poses') != 'ukf' else \
                (' ok' if r['meets_iou_aim'] and r['meets_area_aim'] else ' x')
            print(f'{run if i == 0 else "":<34}{model:<18}{fmt(r["map_iou"], ".3f"):>7}'
                  f'{fmt(r["map_free_iou"], ".3f"):>8}{fmt(r["mapped_free_area_m2"], ".2f"):>8}'
                  f'{fmt(r["true_free_area_m2"], ".2f"):>7}'
                  f'{fmt(r["map_area_error_m2"], "+.2f"):>8}{pct(r["area_error_rel"]):>7}'
                  f'{fmt(r["collisions"] if i == 0 else None, "d"):>5}{mark}')


def means(rows: list[dict]) -> dict:
    def mean(key, f=lambda v: v):
        values = [f(r[key]) for r in rows if r.get(key) is not None]
        return float(np.mean(values)) if values else None
    return {'runs': len(rows), 'map_iou': mean('map_iou'), 'map_free_iou': mean('map_free_iou'),
            'area_error_rel': mean('area_error_rel'),
            'abs_area_error_rel': mean('area_error_rel', abs),
            'meets_aims': sum(bool(r.get('meets_iou_aim') and r.get('meets_area_aim'))
                              for r in rows)}


def summary(records: list[dict], walls: dict) -> dict:
    worlds = sorted({r['world'] for r in records})
    per_model = {m: means([r for r in records if r['model'] == m]) for m in RECORD_MODELS}
    per_world = {w: {m: means([r for r in records if r['model'] == m and r['world'] == w])
                     for m in RECORD_MODELS} for w in worlds}
    first = {r['run']: r for r in records if r['model'] == RECORD_MODELS[0]}
    collisions = {run: r['collisions'] for run, r in first.items()}
    improved = [r for r in records if r['model'] == GT_MODEL]
    live_gap = [abs(r['map_iou'] - r['live']['map_iou']) for r in improved
                if r['live'].get('map_iou') is not None and r['map_iou'] is not None]
    agreement = [r['live_map_agreement'] for r in improved if r.get('live_map_agreement')
                 is not None]
    clearance = [r['driven_centre_clearance_m'] for r in first.values()
                 if r['driven_centre_clearance_m'] is not None]
    return {'per_model': per_model, 'per_world': per_world,
            'iou_aim': IOU_AIM, 'area_aim_rel': AREA_AIM,
            'improved_meets_aims_every_run': all(r['meets_iou_aim'] and r['meets_area_aim']
                                                 for r in improved),
            'improved_beats_raw_iou_every_run': all(
                r['map_iou'] > next(q['map_iou'] for q in records
                                    if q['run'] == r['run'] and q['model'] == 'raw')
                for r in improved),
            'live_vs_offline_iou_max_gap': max(live_gap) if live_gap else None,
            'live_vs_offline_min_cell_agreement': min(agreement) if agreement else None,
            'collisions': collisions,
            'collision_free': all(c == 0 for c in collisions.values()),
            'min_driven_centre_clearance_m': min(clearance) if clearance else None,
            'wall_time_s': walls}


def print_summary(s: dict) -> None:
    print('\nmean per model: IoU / free IoU / area error % (mean |area error| %), runs '
          'meeting both aims')
    for m, v in s['per_model'].items():
        print(f'  {m:<18}{fmt(v["map_iou"], ".3f")} / {fmt(v["map_free_iou"], ".3f")} / '
              f'{pct(v["area_error_rel"])} ({pct(v["abs_area_error_rel"]).lstrip("+")}), '
              f'{v["meets_aims"]}/{v["runs"]}')
    print('\nmean per world: IoU / area error %')
    print(f'  {"world":<22}' + ''.join(f'{m:>22}' for m in RECORD_MODELS))
    for w, row in s['per_world'].items():
        print(f'  {w:<22}' + ''.join(
            f'{fmt(row[m]["map_iou"], ".3f") + " / " + pct(row[m]["area_error_rel"]):>22}'
            for m in RECORD_MODELS))
    print(f'\nimproved model (UKF poses) meets IoU >= {IOU_AIM} and |area error| <= '
          f'{AREA_AIM * 100:.0f} % in every run: '
          f'{"YES" if s["improved_meets_aims_every_run"] else "NO"}; beats raw on IoU in '
          f'every run: {"YES" if s["improved_beats_raw_iou_every_run"] else "NO"}')
    print(f'live node vs offline improved replay: IoU differs by <= '
          f'{fmt(s["live_vs_offline_iou_max_gap"], ".3f")}, cells agree >= '
          f'{pct(s["live_vs_offline_min_cell_agreement"]).lstrip("+")} %')
    print(f'collisions: {"none" if s["collision_free"] else s["collisions"]}; the centre kept '
          f'>= {fmt(s["min_driven_centre_clearance_m"], ".3f")} m from every hazard once off '
          f'the dock')


def print_cost(cost: dict) -> None:
    rooms = cost['rooms_m2']
    print(f'\nupdate cost per sonar reading, median us over {cost["readings"]} random '
          f'readings (p90 in brackets)')
    print(f'  {"cell":<6}{"model":<10}' + ''.join(f'{f"{a:g} m2":>18}' for a in rooms)
          + f'{"ratio":>8}')
    for r in cost['table']:
        print(f'  {r["resolution_m"] * 100:.0f} cm  {r["model"]:<10}' + ''.join(
            f'{r[f"median_us_{a:g}m2"]:>9.0f} ({r[f"p90_us_{a:g}m2"]:>5.0f})' for a in rooms)
            + f'{r["ratio"]:>8.2f}')
    print(f'cost(200 m2) / cost(20 m2) < {cost["ratio_limit"]} everywhere: '
          f'{"YES" if cost["does_not_grow"] else "NO"} (worst x{cost["worst_ratio"]:.2f})')


def main(argv=None) -> int:
    args = bench_args(__doc__, REPO / 'out/bench/mapping',
                      'one world, one seed, a short lawn-mower', argv)
    out = args.out.resolve()
    missions = build_missions(args.quick)
    if not check_planned(missions, WORLDS):
        return 1
    near = [m.name for m in missions if bump_clearance(m) < BUMP_CLEARANCE_M]
    if near:
        print(f'planned path within {BUMP_CLEARANCE_M} m of a bump: {near}', file=sys.stderr)
        return 1
    over = [m.name for m in missions if estimated_sim_s(m.path) > SIM_CAP_S[args.quick]]
    if over:
        print(f'lawn-mower longer than the {SIM_CAP_S[args.quick]:.0f} s cap: {over}',
              file=sys.stderr)
        return 1

    records, failed, walls, sim_wall, replay_wall = simulate_and_score(
        missions, WORLDS, out, args.replay_only, score_run)
    t0 = time.monotonic()
    cost = update_cost(1000 if args.quick else 3000)
    cost['wall_s'] = time.monotonic() - t0
    s = summary(records, walls) if records else {}
    s.update(simulate_wall_s=sim_wall, replay_wall_s=replay_wall, failed_runs=failed)
    write_results(out, args.quick, missions, records, s, cost,
                  models={name: asdict(cfg) for name, cfg in MODELS.items()})
    if records:
        print_table(records)
        print_summary(s)
    print_cost(cost)
    print(f'\nsimulation {sim_wall:.0f} s wall, replay {replay_wall:.0f} s, cost '
          f'{cost["wall_s"]:.0f} s; results in {out / "results.json"}')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
