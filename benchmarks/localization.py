#!/usr/bin/env python3
"""Localization benchmark: every estimator on recorded lockstep runs, against ground truth.

    .venv/bin/python benchmarks/localization.py [--quick] [--out out/bench/localization]

1. Runs the scripted test driver (process per node, lockstep, bag recorded) on three
   missions (straight lines, a square with on-the-spot turns, a 10-minute waypoint
   loop) in three worlds with three seeds; at most two runs at a time, each in its own
   ROS domain. Waypoints are checked before any run: the planned centre path keeps
   >= 0.3 m from every wall, obstacle and hole (shapely); afterwards the run's own
   metrics.json must report no collision.
2. Replays each run's /imu/data and /joint_states from the bag (rosbags only, no ROS)
   through ``Localizer`` for every estimator in ``ESTIMATORS`` and scores it against
   ground truth moved into the odom frame (the first ground-truth pose): ATE RMSE with
   the estimate interpolated at ground-truth times, and the final heading error.
3. Times one DoubleUkf fast and slow step against filterpy's plain UKF predict+update
   on the same five-state model.

Writes <out>/results.json and prints a table. ``--replay-only`` rescoring existing run
folders without simulating again.
"""
from __future__ import annotations

import json
import math
import sys
import timeit
from dataclasses import replace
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
    gotos,
    read_ground_truth,
    simulate_and_score,
    to_odom,
    write_results,
)
from robovac_localization.conversions import mag_sample
from robovac_localization.double_ukf import DoubleUkf, FastOnlyUkf, SlowOnlyUkf
from robovac_localization.localizer import ESTIMATORS, Localizer, Sample
from robovac_localization.models import LocalizationConfig
from robovac_sim.world_spec import load_world

WORLDS = {
    'living_room': REPO / 'src/robovac_bringup/robovac_bringup/worlds/living_room.yaml',
    'tb3_world': FLOORPLANS / 'tb3_world.yaml',
    'houseexpo_466543a7': FLOORPLANS / 'houseexpo_466543a7.yaml',
}
SEEDS = (0, 1, 2)
LOOP_TIME_S = {False: 600.0, True: 60.0}
ATE_AIM_M = 0.05

# Waypoints per world (world frame, metres); each mission starts from the dock.
# approach: per mission kind, the waypoints reached first (to get around obstacles).
ROUTES = {
    'living_room': {
        'straight': [(0.8, 2.0), (4.0, 2.0)],
        'square': [(2.4, 2.8), (3.9, 2.8), (3.9, 1.3), (2.4, 1.3)],
        'loop': [(0.8, 2.2), (3.8, 2.2), (3.8, 3.0), (0.8, 3.0)],
        'approach': {},
    },
    'tb3_world': {     # corridors between the 3 x 3 pillars, dock at (0, -2.275)
        'straight': [(-1.0, -1.7), (1.1, -1.7)],
        'square': [(0.57, -0.535), (-0.525, -0.535), (-0.525, 0.545), (0.57, 0.545)],
        'loop': [(1.65, -0.535), (1.65, 0.545), (-1.65, 0.545), (-1.65, -0.535)],
        'approach': {'straight': [(0.0, -1.7)], 'turns': [(0.0, -1.7), (0.57, -1.65)],
                     'loop': [(0.0, -1.7), (0.57, -1.65), (0.57, -0.535)]},
    },
    'houseexpo_466543a7': {    # one room, slanted east wall, dock (0.2, 2.09)
        'straight': [(0.6, 2.09), (2.9, 2.09)],
        'square': [(0.8, 2.3), (2.2, 2.3), (2.2, 3.7), (0.8, 3.7)],
        'loop': [(0.6, 0.6), (2.0, 0.6), (2.7, 2.0), (3.3, 3.7), (0.6, 3.7)],
        'approach': {'loop': [(0.6, 2.09)]},
    },
}


# ----------------------------------------------------------------------- missions


def bearing(a, b) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


def straight_mission(route, legs: int):
    a, b = route['straight']
    legs_out = [b if i % 2 == 0 else a for i in range(legs)]
    points = route['approach'].get('straight', []) + [a] + legs_out
    return gotos(points), points


def turns_mission(route, laps: int):
    """The square with an explicit on-the-spot turn at every corner, then a full spin."""
    corners = route['square']
    points = route['approach'].get('turns', []) + [corners[0]]
    commands = gotos(points)
    for _ in range(laps):
        for i in range(len(corners)):
            here, there = corners[i], corners[(i + 1) % len(corners)]
            commands += [f'turn {bearing(here, there):.4f}', f'goto {there[0]:g} {there[1]:g}']
            points.append(there)
    last = bearing(corners[-1], corners[0])
    spin = [last + k * math.pi / 2 for k in (1, 2, 3, 4)]        # a full turn on the spot
    commands += [f'turn {math.atan2(math.sin(a), math.cos(a)):.4f}' for a in spin]
    return commands, points


def loop_mission(route, duration_s: float):
    """The waypoint loop, repeated more often than ``duration_s`` allows."""
    loop = route['loop']
    perimeter = sum(math.dist(p, q) for p, q in zip(loop, loop[1:] + loop[:1]))
    laps = int(duration_s / (perimeter / 0.3)) + 3
    points = route['approach'].get('loop', []) + loop * laps + [loop[0]]
    return gotos(points), points


def build_missions(quick: bool) -> list[Mission]:
    worlds = ['living_room'] if quick else list(WORLDS)
    seeds = (0,) if quick else SEEDS
    missions = []
    for world in worlds:
        route = ROUTES[world]
        start = load_world(WORLDS[world]).start_pose[:2]
        kinds = {
            'straight': (straight_mission(route, 2 if quick else 6), 120.0 if quick else 400.0),
            'turns': (turns_mission(route, 1 if quick else 2), 120.0 if quick else 400.0),
            'loop': (loop_mission(route, LOOP_TIME_S[quick]), LOOP_TIME_S[quick]),
        }
        for seed in seeds:
            for kind, ((commands, points), limit) in kinds.items():
                missions.append(Mission(world, kind, seed, tuple(commands),
                                        tuple([tuple(start)] + list(points)), limit))
    return missions


# ----------------------------------------------------------------------- replay


def read_samples(bag: Path) -> list[Sample]:
    """The bag's /imu/data, /imu/mag and /joint_states, grouped by header stamp (1 ms),
    in order (a magnetometer reading rides with the IMU sample of its stamp)."""
    imu, wheels, mag = {}, {}, {}
    for topic, _, msg in bag_messages(bag, ('/imu/data', '/imu/mag', '/joint_states')):
        key = round(msg.header.stamp.sec * 1000 + msg.header.stamp.nanosec / 1e6)
        if topic == '/imu/data':
            imu[key] = (float(msg.linear_acceleration.x), float(msg.angular_velocity.z))
        elif topic == '/imu/mag':
            mag[key] = mag_sample(msg)
        else:
            names = list(msg.name)
            try:
                left = msg.position[names.index('left_wheel_joint')]
                right = msg.position[names.index('right_wheel_joint')]
            except (ValueError, IndexError):
                continue
            wheels[key] = (float(left), float(right))
    return [Sample(k / 1000.0, imu.get(k), wheels.get(k), mag.get(k) if k in imu else None)
            for k in sorted(set(imu) | set(wheels))]


def replay(samples: list[Sample], estimator: str,
           config: LocalizationConfig | None = None) -> tuple[np.ndarray, str | None, dict]:
    """Rows t, x, y, theta of the estimate after every sample; why it stopped early (a
    filter whose covariance broke down) or None; the double UKF's health counters.
    ``config``: the filters' settings (default: LocalizationConfig())."""
    loc = Localizer(config if config is not None else LocalizationConfig(), estimator)
    rows = np.empty((len(samples), 4))
    failure = None
    for i, sample in enumerate(samples):
        try:
            loc.step(sample)
        except (np.linalg.LinAlgError, ValueError) as err:
            rows, failure = rows[:i], f'{type(err).__name__} at t={sample.t:.2f} s: {err}'
            break
        x, y, th = loc.estimate[:3]
        rows[i] = (sample.t, x, y, th)
    health = getattr(loc.filter, 'health', None)
    counters = {} if health is None else {'resets': health.resets, 'gated': health.gated,
                                          'nan_dropped': health.nan_dropped}
    return rows, failure, counters


def wrap_deg(angle_rad: float) -> float:
    return math.degrees(math.atan2(math.sin(angle_rad), math.cos(angle_rad)))


def score(estimate: np.ndarray, gt: np.ndarray) -> dict:
    """ATE RMSE (estimate interpolated at ground-truth times) and final heading error."""
    inside = (gt[:, 0] >= estimate[0, 0]) & (gt[:, 0] <= estimate[-1, 0])
    t = gt[inside, 0]
    ex = np.interp(t, estimate[:, 0], estimate[:, 1])
    ey = np.interp(t, estimate[:, 0], estimate[:, 2])
    ate = float(np.sqrt(np.mean((ex - gt[inside, 1]) ** 2 + (ey - gt[inside, 2]) ** 2)))
    last_gt = gt[inside][-1]
    last_est = estimate[np.searchsorted(estimate[:, 0], last_gt[0], side='right') - 1]
    return {'ate_rmse_m': ate, 'final_heading_error_deg': wrap_deg(last_est[3] - last_gt[3])}


def score_run(mission: Mission, folder: Path) -> list[dict]:
    metrics = json.loads((folder / 'metrics.json').read_text())
    world_gt = read_ground_truth(folder)
    gt = to_odom(world_gt)
    samples = read_samples(folder / 'bag')
    start = load_world(WORLDS[mission.world]).start_pose
    # the odom origin is only right if ground truth begins before the robot moves
    gt_start_offset = math.dist(world_gt[0, 1:3], start[:2])
    common = {'world': mission.world, 'seed': mission.seed, 'mission': mission.kind,
              'run': mission.name, 'sim_time_s': metrics.get('sim_time_s'),
              'wall_time_s': metrics.get('wall_time_s'),
              'collisions': metrics.get('collisions'),
              'min_clearance_m': metrics.get('min_clearance_m'),      # body, dock included
              'driven_centre_clearance_m': driven_clearance(world_gt, WORLDS[mission.world]),
              'final_state': metrics.get('final_state'),
              'online_ate_rmse_m': metrics.get('ate_rmse_m'),
              'gt_first_pose_from_start_m': gt_start_offset,
              'samples': len(samples)}
    records = []
    for estimator in ESTIMATORS:
        estimate, failure, health = replay(samples, estimator)
        scored = {'ate_rmse_m': None, 'final_heading_error_deg': None} if failure else \
            score(estimate, gt)
        records.append({**common, 'estimator': estimator, **scored, 'failure': failure,
                        'filter_health': health})
    return records


# ----------------------------------------------------------------------- per-step cost


def cost_inputs(n: int) -> list[tuple]:
    """Plausible IMU samples: forward acceleration and a yaw rate, gently varying."""
    rng = np.random.default_rng(0)
    return [(0.2 * math.sin(0.05 * i) + rng.normal(0, 0.05),
             0.5 * math.sin(0.01 * i) + rng.normal(0, 0.005)) for i in range(n)]


def per_call_us(make_filter, step, inputs, chunk: int = 200) -> float:
    """Mean time of ``step(filter, *input)`` with timeit, a fresh filter every ``chunk``
    calls (the wheel-only filter cannot observe its pose, and 2000 unanchored steps
    would drive its covariance to numerical trouble)."""
    total = 0.0
    for start in range(0, len(inputs), chunk):
        part = inputs[start:start + chunk]
        f, it = make_filter(), iter(part)
        total += timeit.timeit(lambda f=f, it=it: step(f, *next(it)), number=len(part))
    return total / len(inputs) * 1e6


def step_cost(iterations: int = 2000) -> dict:
    """DoubleUkf's two steps against filterpy's own predict+update on the same model
    (FastOnlyUkf / SlowOnlyUkf: make_ukf with the same fx, hx, Q and R)."""
    config = LocalizationConfig()
    dt_fast, dt_slow = 1.0 / config.fast_rate_hz, 1.0 / config.slow_rate_hz
    imu = cost_inputs(iterations)
    wheels = [(0.2 + 0.02 * a, g) for a, g in imu]
    times = {
        'double_fast_step_us': per_call_us(
            lambda: DoubleUkf(config), lambda f, a, g: f.fast_step(dt_fast, a, g), imu),
        # the worst case: a magnetometer reading fused at every fast step (the filter
        # fuses it only turning on the spot)
        'double_fast_step_mag_us': per_call_us(
            lambda: DoubleUkf(replace(config, mag_max_speed_m_s=0.0)),
            lambda f, a, g: f.fast_step(dt_fast, a, g, False, (13.0 + a, 2.0 - a)), imu),
        'double_slow_step_us': per_call_us(
            lambda: DoubleUkf(config), lambda f, v, w: f.slow_step(v, w, dt_slow), wheels),
        'filterpy_fast_predict_update_us': per_call_us(
            lambda: FastOnlyUkf(config), lambda f, a, g: f.step(dt_fast, a, g), imu),
        'filterpy_slow_predict_update_us': per_call_us(
            lambda: SlowOnlyUkf(config), lambda f, v, w: f.step(dt_slow, v, w), wheels),
    }
    per_second = (config.fast_rate_hz * times['double_fast_step_us']
                  + config.slow_rate_hz * times['double_slow_step_us'])
    return {'iterations': iterations, **times,
            'fast_ratio': times['double_fast_step_us'] / times['filterpy_fast_predict_update_us'],
            'slow_ratio': times['double_slow_step_us'] / times['filterpy_slow_predict_update_us'],
            'double_cpu_fraction_at_rate': per_second * 1e-6}


# ----------------------------------------------------------------------- report


def print_table(records: list[dict]) -> None:
    runs = sorted({r['run'] for r in records},
                  key=lambda n: (n.rsplit('_', 2)[0], n.rsplit('_', 2)[1], n))
    by = {(r['run'], r['estimator']): r for r in records}
    head = f'{"run":<34}{"sim s":>6}{"coll":>5}{"online":>7}'
    head += ''.join(f'{e:>17}' for e in ESTIMATORS)
    print('\nATE RMSE cm / final heading error deg (odom frame)')
    print(head)
    print('-' * len(head))
    for run in runs:
        first = by[(run, ESTIMATORS[0])]
        online = first['online_ate_rmse_m']
        line = (f'{run:<34}{fmt(first["sim_time_s"], ".0f"):>6}{fmt(first["collisions"], "d"):>5}'
                f'{fmt(None if online is None else online * 100, ".1f"):>7}')
        for e in ESTIMATORS:
            r = by[(run, e)]
            cell = 'diverged' if r['ate_rmse_m'] is None else \
                f'{r["ate_rmse_m"] * 100:.1f}/{r["final_heading_error_deg"]:+.1f}'
            line += f'{cell:>17}'
        print(line)


def summary(records: list[dict], walls: dict) -> dict:
    by = {(r['run'], r['estimator']): r for r in records}
    runs = sorted({r['run'] for r in records})
    def ate(run, e):       # a diverged filter counts as infinitely wrong
        value = by[(run, e)]['ate_rmse_m']
        return math.inf if value is None else value

    beat = {run: ate(run, 'double') < ate(run, 'wheel') for run in runs}
    loop_ate = {run: ate(run, 'double') for run in runs if '_loop_' in run}
    means = {e: float(np.mean([v for v in (ate(run, e) for run in runs) if math.isfinite(v)]
                              or [math.nan])) for e in ESTIMATORS}
    diverged = {e: sum(not math.isfinite(ate(run, e)) for run in runs) for e in ESTIMATORS}
    collisions = {run: by[(run, ESTIMATORS[0])]['collisions'] for run in runs}
    clearance = min(by[(run, ESTIMATORS[0])]['driven_centre_clearance_m'] for run in runs)
    return {'double_beats_wheel': beat, 'double_beats_wheel_every_run': all(beat.values()),
            'double_loop_ate_m': loop_ate, 'ate_aim_m': ATE_AIM_M,
            'mean_ate_m': means, 'diverged_runs': diverged, 'collisions': collisions,
            'collision_free': all(c == 0 for c in collisions.values()),
            'min_driven_centre_clearance_m': clearance,
            'wall_time_s': walls}


def print_summary(s: dict, cost: dict) -> None:
    losers = [run for run, ok in s['double_beats_wheel'].items() if not ok]
    print(f'\ndouble UKF beat wheel-only on ATE in every run: '
          f'{"YES" if s["double_beats_wheel_every_run"] else "NO"}'
          + ('' if not losers else f' (not in {len(losers)}: {", ".join(losers)})'))
    loops = s['double_loop_ate_m']
    if loops:
        worst = max(loops.values())
        print(f'double UKF loop ATE: mean {np.mean(list(loops.values())) * 100:.1f} cm, worst '
              f'{worst * 100:.1f} cm vs the {ATE_AIM_M * 100:.0f} cm aim: '
              f'{"met" if worst <= ATE_AIM_M else "NOT met"} '
              f'({sum(v <= ATE_AIM_M for v in loops.values())}/{len(loops)} loops within)')
    print('mean ATE cm (runs that did not diverge): ' + ', '.join(
        f'{e} {v * 100:.1f}' + (f' ({s["diverged_runs"][e]} diverged)' if s['diverged_runs'][e]
                                else '') for e, v in s['mean_ate_m'].items()))
    print(f'collisions: {"none" if s["collision_free"] else s["collisions"]}; the centre kept '
          f'>= {s["min_driven_centre_clearance_m"]:.3f} m from every hazard once off the dock')
    print(f'\nper-step cost ({cost["iterations"]} iterations): '
          f'DoubleUkf.fast_step {cost["double_fast_step_us"]:.0f} us vs filterpy predict+update '
          f'{cost["filterpy_fast_predict_update_us"]:.0f} us (x{cost["fast_ratio"]:.2f}), '
          f'{cost["double_fast_step_mag_us"]:.0f} us with a magnetometer reading; '
          f'slow_step {cost["double_slow_step_us"]:.0f} us vs '
          f'{cost["filterpy_slow_predict_update_us"]:.0f} us (x{cost["slow_ratio"]:.2f}); '
          f'{cost["double_cpu_fraction_at_rate"] * 100:.2f} % of a core at 20/4 Hz')


def main(argv=None) -> int:
    args = bench_args(__doc__, REPO / 'out/bench/localization',
                      'one world, one seed, short missions (a 60 s loop)', argv)
    out = args.out.resolve()
    missions = build_missions(args.quick)
    if not check_planned(missions, WORLDS):
        return 1

    records, failed, walls, sim_wall, replay_wall = simulate_and_score(
        missions, WORLDS, out, args.replay_only, score_run)
    cost = step_cost()
    s = summary(records, walls) if records else {}
    s.update(simulate_wall_s=sim_wall, replay_wall_s=replay_wall, failed_runs=failed)
    write_results(out, args.quick, missions, records, s, cost)
    if records:
        print_table(records)
        print_summary(s, cost)
    print(f'\nsimulation {sim_wall:.0f} s wall, replay {replay_wall:.0f} s; '
          f'results in {out / "results.json"}')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
