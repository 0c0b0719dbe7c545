"""A* benchmark: robovac_planning's numba-compiled A* next to pyastar2d (C++) on the same grids.

    .venv/bin/python benchmarks/astar.py [--quick] [--runs 5] [--out out/bench/astar]

Rooms of 20, 80 and 200 m^2 (outer walls, partition walls with doorways, furniture
blocks, chair legs, an unexplored patch) are drawn at 5 cm, inflated into the
configuration space (config_space.inflate, default parameters: radius 0.165 + margin
0.02 m, soft cost near walls, unknown cost 3), and planned across between a few
far-apart free cells. Every time is the median CPU time (time.process_time) of
``--runs`` calls and includes all per-call preparation (our SearchGrid, pyastar2d's
flatten and checks), not the one-off compilation of our loop by numba, which is done
first and printed.

pyastar2d 1.1.4's convention (its astar.cpp): moving into cell v costs weights[v] for
an edge *and* for a diagonal move (no sqrt 2), diagonals may cut corners, the
heuristic is the Chebyshev distance, and it returns only the path. So the compared
runs are:

* ``same_graph``: ours with diagonal_cost=1, corner_cutting=True, octile heuristic
  (= Chebyshev), on the 5 cm grid and on the coarse search grid (factor 3, 15 cm).
  Both are optimal on the same graph, so their path costs (the entered cells'
  weights summed in float64) must match; pyastar2d sums in float32, so "match"
  allows 1e-5 relative.
* ``ours_default``: our planner as the robot uses it (sqrt 2 diagonals, no corner
  cutting, Euclidean heuristic): astar on the 5 cm grid, and plan() (coarse 15 cm
  search, then 5 cm inside its corridor). Its cost is on our graph; pyastar2d's time
  on the 5 cm grid is the reference for the ratio.

``--sweep`` also times plan() over factors 2-4 and corridors of 0-2 blocks on the same
pairs, with how often each misses the 5 cm optimum (the tuning behind plan's defaults).

Writes <out>/results.json and prints a table.
"""
from __future__ import annotations

import argparse
import itertools
import json
import math
import statistics
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np
from robovac_planning.astar import astar, plan, warm_up
from robovac_planning.config_space import (
    OCCUPIED,
    UNKNOWN,
    CSpaceConfig,
    GridGeometry,
    coarsen,
    inflate,
)

try:
    import pyastar2d
except ImportError:     # pragma: no cover - the benchmark needs it, the robot does not
    sys.exit('pyastar2d is missing: .venv/bin/pip install pyastar2d==1.1.4')

REPO = Path(__file__).resolve().parents[1]
RES = 0.05
ROOMS = {20: (5.0, 4.0), 80: (10.0, 8.0), 200: (16.0, 12.5)}   # m^2: width x height (m)
FACTOR = 3
AIM_RATIO = 3.0
MATCH_RTOL = 1e-5
SWEEP_FACTORS = (2, 3, 4)        # planner.py refuses > 4 (blocks could jump a wall)
SWEEP_CORRIDORS = (0, 1, 2)


def make_room(area_m2: int, rng: np.random.Generator) -> np.ndarray:
    """Occupancy grid (nav_msgs values) of a furnished room of about ``area_m2``."""
    w_m, h_m = ROOMS[area_m2]
    h, w = round(h_m / RES), round(w_m / RES)
    occ = np.zeros((h, w), dtype=np.int8)
    occ[:2, :] = occ[-2:, :] = occ[:, :2] = occ[:, -2:] = OCCUPIED      # 10 cm walls
    door = int(0.8 / RES)
    # partition walls with a doorway: one per ~40 m^2, alternating direction
    for k in range(area_m2 // 40):
        if k % 2 == 0:
            x = int(w * (k + 1) / (area_m2 // 40 + 1))
            gap = int(rng.integers(4, h - door - 4))
            occ[:, x:x + 2] = OCCUPIED
            occ[gap:gap + door, x:x + 2] = 0
        else:
            y = int(h * rng.uniform(0.35, 0.65))
            gap = int(rng.integers(4, w - door - 4))
            occ[y:y + 2, :] = OCCUPIED
            occ[y:y + 2, gap:gap + door] = 0
    # furniture: sofas, beds, tables, cupboards against and off the walls
    for _ in range(max(3, area_m2 // 8)):
        fh, fw = (int(v) for v in rng.integers(8, 40, 2))
        y, x = int(rng.integers(2, h - fh - 2)), int(rng.integers(2, w - fw - 2))
        occ[y:y + fh, x:x + fw] = OCCUPIED
    # chair legs: single cells in groups of four
    for _ in range(max(2, area_m2 // 10)):
        y, x = int(rng.integers(4, h - 12)), int(rng.integers(4, w - 12))
        for dy in (0, 8):
            for dx in (0, 8):
                occ[y + dy, x + dx] = OCCUPIED
    # an unexplored patch
    uy, ux = int(rng.integers(2, h // 2)), int(rng.integers(2, w // 2))
    patch = occ[uy:uy + h // 4, ux:ux + w // 4]
    patch[patch == 0] = UNKNOWN
    return occ


def far_pairs(cost: np.ndarray, rng: np.random.Generator, n: int):
    """n (start, goal) pairs of passable cells in the largest connected region, at least
    half that region's extent (bounding-box diagonal) apart."""
    from scipy import ndimage
    passable = np.isfinite(cost)
    labels, _ = ndimage.label(passable, structure=np.ones((3, 3)))
    biggest = np.argmax(np.bincount(labels.ravel())[1:]) + 1
    cells = np.argwhere(labels == biggest)
    extent = math.hypot(*(cells.max(axis=0) - cells.min(axis=0)))
    pairs = []
    while len(pairs) < n:
        a, b = cells[rng.integers(len(cells), size=2)]
        if math.hypot(*(a - b)) >= 0.5 * extent:
            pairs.append((tuple(int(v) for v in a), tuple(int(v) for v in b)))
    return pairs


def median_time(fn, runs: int):
    """Median CPU time of ``runs`` calls (process time: the 2-core machine is shared, and
    wall time would count other processes' turns) and the last result."""
    times, out = [], None
    for _ in range(runs):
        t0 = time.process_time()
        out = fn()
        times.append(time.process_time() - t0)
    return statistics.median(times), out


def path_cost(cost: np.ndarray, path, diagonal_cost: float) -> float:
    total = 0.0
    for (y0, x0), (y1, x1) in itertools.pairwise(path):
        total += (diagonal_cost if (y0 != y1 and x0 != x1) else 1.0) * float(cost[y1, x1])
    return total


def bench_room(area: int, rng, runs: int, pairs_per_room: int, sweep: bool = False) -> dict:
    occ = make_room(area, rng)
    t0 = time.perf_counter()
    cspace = inflate(occ, GridGeometry(RES), CSpaceConfig())
    inflate_s = time.perf_counter() - t0
    fine = cspace.cost
    coarse = coarsen(fine, FACTOR).cost
    queries = []
    for start, goal in far_pairs(fine, rng, pairs_per_room):
        q = {'start': start, 'goal': goal}
        for grid_name, grid, s, g in (('fine_5cm', fine, start, goal),
                                      (f'coarse_{int(RES * FACTOR * 100)}cm', coarse,
                                       (start[0] // FACTOR, start[1] // FACTOR),
                                       (goal[0] // FACTOR, goal[1] // FACTOR))):
            if not (np.isfinite(grid[s]) and np.isfinite(grid[g])):
                continue
            weights = grid.astype(np.float32)
            t_py, py_path = median_time(
                partial(pyastar2d.astar_path, weights, s, g, allow_diagonal=True), runs)
            t_ours, ours = median_time(
                partial(astar, grid, s, g, heuristic='octile', diagonal_cost=1.0,
                        corner_cutting=True), runs)
            py_cost = path_cost(grid, [tuple(p) for p in py_path], 1.0)
            q[f'same_graph_{grid_name}'] = {
                'cells': int(grid.size), 'pyastar2d_s': t_py, 'ours_s': t_ours,
                'ratio': t_ours / t_py, 'pyastar2d_cost': py_cost, 'ours_cost': ours.cost,
                'costs_match': bool(math.isclose(py_cost, ours.cost, rel_tol=MATCH_RTOL)),
                'ours_expanded': ours.expanded}
        # our planner as the robot runs it, against pyastar2d's time on the 5 cm grid
        weights = fine.astype(np.float32)
        t_py, _ = median_time(
            partial(pyastar2d.astar_path, weights, start, goal, allow_diagonal=True), runs)
        t_a, res_a = median_time(partial(astar, fine, start, goal), runs)
        t_p, res_p = median_time(partial(plan, fine, start, goal, FACTOR), runs)
        q['ours_default'] = {
            'pyastar2d_fine_s': t_py,
            'astar_fine_s': t_a, 'astar_fine_ratio': t_a / t_py, 'astar_fine_cost': res_a.cost,
            'astar_fine_expanded': res_a.expanded,
            'plan_s': t_p, 'plan_ratio': t_p / t_py, 'plan_cost': res_p.cost,
            'plan_cost_excess': res_p.cost / res_a.cost - 1.0, 'plan_expanded': res_p.expanded}
        if sweep:
            q['plan_sweep'] = {}
            for factor, blocks in itertools.product(SWEEP_FACTORS, SWEEP_CORRIDORS):
                t, res = median_time(partial(plan, fine, start, goal, factor,
                                             corridor_blocks=blocks), runs)
                q['plan_sweep'][f'{factor},{blocks}'] = {
                    'factor': factor, 'corridor_blocks': blocks, 's': t,
                    'pyastar2d_fine_s': t_py, 'cost_excess': res.cost / res_a.cost - 1.0,
                    'expanded': res.expanded}
        queries.append(q)

    def stats(key, ours_field, ref_field):
        rows = [q[key] for q in queries if key in q]
        ours = [r[ours_field] for r in rows]
        ref = [r[ref_field] for r in rows]
        return {'queries': len(rows),
                'pyastar2d_median_s': statistics.median(ref),
                'ours_median_s': statistics.median(ours),
                'ratio_of_totals': sum(ours) / sum(ref),
                'worst_ratio': max(o / r for o, r in zip(ours, ref, strict=True))}

    coarse_key = f'same_graph_coarse_{int(RES * FACTOR * 100)}cm'
    matches = [q[k]['costs_match'] for q in queries for k in q if k.startswith('same_graph')]
    summary = {
        'area_m2': area, 'shape_5cm': list(fine.shape), 'inflate_s': inflate_s,
        'passable_fraction': float(np.isfinite(fine).mean()),
        'same_graph_fine': stats('same_graph_fine_5cm', 'ours_s', 'pyastar2d_s'),
        'same_graph_coarse': stats(coarse_key, 'ours_s', 'pyastar2d_s'),
        'costs_matched': f'{sum(matches)}/{len(matches)}',
        'all_costs_match': all(matches),
        'astar_default_fine': stats('ours_default', 'astar_fine_s', 'pyastar2d_fine_s'),
        'plan_default': stats('ours_default', 'plan_s', 'pyastar2d_fine_s'),
        'plan_cost_excess_max': max(q['ours_default']['plan_cost_excess'] for q in queries),
        'astar_expanded_median': statistics.median(
            q['ours_default']['astar_fine_expanded'] for q in queries),
        'plan_expanded_median': statistics.median(
            q['ours_default']['plan_expanded'] for q in queries),
        # CPU time per expansion, preparation included (totals over the pairs)
        'astar_us_per_expansion': 1e6 * sum(q['ours_default']['astar_fine_s'] for q in queries)
        / sum(q['ours_default']['astar_fine_expanded'] for q in queries),
        'plan_us_per_expansion': 1e6 * sum(q['ours_default']['plan_s'] for q in queries)
        / sum(q['ours_default']['plan_expanded'] for q in queries),
    }
    if sweep:
        summary['plan_sweep'] = {}
        for key in queries[0]['plan_sweep']:
            rows = [q['plan_sweep'][key] for q in queries]
            summary['plan_sweep'][key] = {
                'factor': rows[0]['factor'], 'corridor_blocks': rows[0]['corridor_blocks'],
                'ratio_of_totals': sum(r['s'] for r in rows)
                / sum(r['pyastar2d_fine_s'] for r in rows),
                'expanded_median': statistics.median(r['expanded'] for r in rows),
                'suboptimal': sum(r['cost_excess'] > 1e-9 for r in rows),
                'cost_excess_max': max(r['cost_excess'] for r in rows), 'queries': len(rows)}
    return {'summary': summary, 'queries': queries}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--runs', type=int, default=5, help='calls per timing (median)')
    ap.add_argument('--pairs', type=int, default=8, help='start/goal pairs per room')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--quick', action='store_true', help='1 run, 1 pair per room')
    ap.add_argument('--out', type=Path, default=REPO / 'out/bench/astar')
    ap.add_argument('--sweep', action='store_true',
                    help='also time plan() over factors and corridor widths')
    args = ap.parse_args(argv)
    runs, pairs = (1, 1) if args.quick else (args.runs, args.pairs)
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    warm_up()                   # numba compiles the loop (or loads it from its cache) once
    compile_s = time.perf_counter() - t0
    rooms = {}
    for area in ROOMS:
        rooms[area] = bench_room(area, rng, runs, pairs, args.sweep)

    ms = 1e3
    print(f'A* on the configuration space: {pairs} start/goal pairs per room, each timed as '
          f'the median of {runs} calls; times are medians over the pairs, ratio = total '
          f'ours / total pyastar2d (aim <= {AIM_RATIO:g}), worst = worst single pair; '
          f'compiling our loop took {compile_s:.2f} s before (not timed below)')
    head = (f'{"room":>6} {"grid":>6} {"cells":>6} | {"pyastar2d":>9} {"ours":>8} '
            f'{"ratio":>6} {"worst":>6}')
    print('\nsame graph as pyastar2d (diagonal = 1 x weight, corners cut, Chebyshev h)')
    print(head + ' | costs match')

    def line(area, label, cells, v, extra=''):
        print(f'{area:>4}m2 {label:>6} {cells:>6} | {v["pyastar2d_median_s"] * ms:7.2f}ms '
              f'{v["ours_median_s"] * ms:6.2f}ms {v["ratio_of_totals"]:6.1f} '
              f'{v["worst_ratio"]:6.1f}{extra}')

    for area, r in rooms.items():
        s = r['summary']
        h, w = s['shape_5cm']
        line(area, '5 cm', h * w, s['same_graph_fine'], f' | {s["costs_matched"]}')
        line(area, f'{int(RES * FACTOR * 100)} cm', math.ceil(h / FACTOR) * math.ceil(w / FACTOR),
             s['same_graph_coarse'])
    print('\nours as the robot runs it (sqrt 2 diagonals, no corner cutting, Euclidean h), '
          'against pyastar2d on the 5 cm grid')
    print(head + ' | cost above astar 5 cm')
    for area, r in rooms.items():
        s = r['summary']
        h, w = s['shape_5cm']
        line(area, 'astar', h * w, s['astar_default_fine'])
        line(area, 'plan', h * w, s['plan_default'],
             f' | max {s["plan_cost_excess_max"] * 100:.2f}%')
    print('\nexpansions (median over the pairs) and CPU time per expansion, preparation included')
    for area, r in rooms.items():
        s = r['summary']
        print(f'{area:>4}m2 astar {s["astar_expanded_median"]:6.0f} exp '
              f'{s["astar_us_per_expansion"]:5.2f} us/exp | plan {s["plan_expanded_median"]:6.0f} '
              f'exp {s["plan_us_per_expansion"]:5.2f} us/exp')
    if args.sweep:
        print('\nplan() tuning: factor, corridor blocks -> ratio of totals to pyastar2d (5 cm), '
              'median expansions, pairs above the astar optimum, worst excess')
        for area, r in rooms.items():
            for v in r['summary']['plan_sweep'].values():
                print(f'{area:>4}m2 factor {v["factor"]} corridor {v["corridor_blocks"]} | '
                      f'{v["ratio_of_totals"]:5.1f} {v["expanded_median"]:6.0f} exp | '
                      f'{v["suboptimal"]}/{v["queries"]} above, max '
                      f'{v["cost_excess_max"] * 100:.2f}%')
    args.out.mkdir(parents=True, exist_ok=True)
    result = {'resolution_m': RES, 'search_factor': FACTOR, 'runs': runs, 'pairs': pairs,
              'seed': args.seed, 'aim_ratio': AIM_RATIO, 'match_rtol': MATCH_RTOL,
              'compile_s': compile_s,
              'pyastar2d_version': getattr(pyastar2d, '__version__', '1.1.4'),
              'rooms': {str(k): v for k, v in rooms.items()}}
    (args.out / 'results.json').write_text(json.dumps(result, indent=1, default=float))
    print(f'\nresults in {args.out / "results.json"}')
    return 0 if all(r['summary']['all_costs_match'] for r in rooms.values()) else 1


if __name__ == '__main__':
    sys.exit(main())

