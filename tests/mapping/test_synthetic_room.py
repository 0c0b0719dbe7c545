"""A known room mapped end to end: a 4 m x 4 m room with 10 cm walls, resolution 5 cm,
the three sonars of robot_geometry.py (+40, 0, -40 deg at the front rim, 15 cm from
the centre) fired from exact poses along a lawn-mower path (lanes 0.3 m apart, 3 cm
between readings, turns in place at the lane ends), ranges from a 2-D ray cast: the
nearest wall hit of 7 rays across the 30 deg cone, no echo beyond 4 m.

Measured with the defaults (consensus on, exact ranges): no occupied cell (>= 65)
further than 1.5 cells from the wall solid, 98.4 % of the wall cells facing the room
occupied, 99.98 % of the floor more than two cells from the walls exported free and
none occupied; with 1 % range noise 99.1 % / 99.97 %. Raw eqs 3.47-3.51 (consensus
off) find the walls too (99.7 %) but leave ~1150 phantom obstacle cells on the floor:
the arcs of walls seen obliquely, whose echo comes from the cone's rim.
"""
import math

import numpy as np
import pytest
from robovac_mapping.inverse_sonar_model import SonarInverseModel, SonarModelConfig
from robovac_mapping.log_odds_grid import GridConfig, LogOddsGrid

ROOM = 4.0          # interior [0, 4] x [0, 4]
WALL = 0.10         # wall thickness
RES = 0.05
FOV = 0.5236
MAX_RANGE = 4.0
MOUNTS = [(0.15 * math.cos(a), 0.15 * math.sin(a), a)
          for a in (math.radians(40), 0.0, math.radians(-40))]


def cast(x, y, yaw, n_rays=7):
    """Nearest wall hit within the cone from (x, y) inside the room, or inf."""
    best = math.inf
    for a in yaw + np.linspace(-FOV / 2, FOV / 2, n_rays):
        c, s = math.cos(a), math.sin(a)
        hits = []
        if c > 1e-12:
            hits.append((ROOM - x) / c)
        if c < -1e-12:
            hits.append(-x / c)
        if s > 1e-12:
            hits.append((ROOM - y) / s)
        if s < -1e-12:
            hits.append(-y / s)
        best = min(best, min(hits))
    return best if best < MAX_RANGE else math.inf


def lawn_mower(lane=0.3, step=0.03, margin=0.35, turn_steps=7):
    """Robot poses (x, y, yaw): east and west along lanes, turning at the ends."""
    poses = []
    lanes = np.arange(margin, ROOM - margin + 1e-9, lane)
    for k, y in enumerate(lanes):
        xs = np.arange(margin, ROOM - margin + 1e-9, step)
        yaw = 0.0 if k % 2 == 0 else math.pi
        xs = xs if k % 2 == 0 else xs[::-1]
        poses += [(x, y, yaw) for x in xs]
        if k + 1 == len(lanes):
            break
        turn = math.pi / 2 if k % 2 == 0 else -math.pi / 2
        x = xs[-1]
        poses += [(x, y, yaw + t * turn) for t in np.linspace(0, 1, turn_steps + 1)[1:]]
        poses += [(x, yy, yaw + turn) for yy in np.arange(y, lanes[k + 1], step)[1:]]
        poses += [(x, lanes[k + 1], yaw + turn + t * turn)
                  for t in np.linspace(0, 1, turn_steps + 1)[1:]]
    return poses


def map_room(config, noise=0.0, seed=0, grid_config=GridConfig()):
    rng = np.random.default_rng(seed)
    model = SonarInverseModel(config)
    grid = LogOddsGrid(grid_config)
    for x, y, th in lawn_mower():
        for mx, my, ma in MOUNTS:
            sx = x + mx * math.cos(th) - my * math.sin(th)
            sy = y + mx * math.sin(th) + my * math.cos(th)
            z = cast(sx, sy, th + ma)
            if noise and math.isfinite(z):
                z += rng.normal(0.0, 0.003 + noise * z)   # the simulator's sonar noise
            grid.integrate_sonar((sx, sy, th + ma), z, model)
    return grid


def score(grid):
    occ = grid.to_occupancy()
    ny, nx = occ.shape
    xs, _ = grid.cell_to_world(np.arange(nx), 0)
    _, ys = grid.cell_to_world(0, np.arange(ny))
    X, Y = np.meshgrid(xs, ys)
    inside = (X > 0) & (X < ROOM) & (Y > 0) & (Y < ROOM)
    # Distance from each cell centre to the wall solid (the 10 cm band around the room).
    out_x = np.maximum(np.maximum(-X, X - ROOM), 0.0)
    out_y = np.maximum(np.maximum(-Y, Y - ROOM), 0.0)
    beyond = np.hypot(out_x, out_y)
    to_surface = np.minimum(np.minimum(X, ROOM - X), np.minimum(Y, ROOM - Y))
    dist_to_wall = np.where(inside, to_surface, np.maximum(beyond - WALL, 0.0))
    occupied = occ >= 65
    # Wall cells facing the path: the first layer of wall, corners excluded.
    face = ~inside & (beyond < RES) & ((out_x == 0) | (out_y == 0))
    floor = inside & (to_surface > 2 * RES)
    return {
        'worst_occupied_m': float(dist_to_wall[occupied].max()),
        'phantoms': int(np.count_nonzero(occupied & (dist_to_wall > 1.5 * RES + 1e-9))),
        'wall_found': np.count_nonzero(face & occupied) / np.count_nonzero(face),
        'floor_free': float(np.mean(occ[floor] == 0)),
        'floor_occupied': int(np.count_nonzero(occupied & floor)),
        'face_cells': int(np.count_nonzero(face)),
    }


@pytest.fixture(scope='module')
def consensus_run():
    return map_room(SonarModelConfig())


def test_every_obstacle_is_a_wall_and_the_walls_are_found(consensus_run):
    grid = consensus_run
    s = score(grid)
    assert s['face_cells'] == 4 * 80
    # Every occupied cell lies within one cell of a wall cell: its centre at most 1.5
    # cells from the wall solid (the first interior cell touches the wall).
    assert s['worst_occupied_m'] <= 1.5 * RES + 1e-9, s
    assert s['wall_found'] >= 0.95, s                # measured 0.984
    assert s['floor_free'] >= 0.99, s                # measured 0.9998
    assert s['floor_occupied'] == 0, s


def test_nothing_outside_the_walls_is_called_free(consensus_run):
    grid = consensus_run
    occ = grid.to_occupancy()
    ny, nx = occ.shape
    xs, _ = grid.cell_to_world(np.arange(nx), 0)
    _, ys = grid.cell_to_world(0, np.arange(ny))
    X, Y = np.meshgrid(xs, ys)
    behind = ~((X > -WALL) & (X < ROOM + WALL) & (Y > -WALL) & (Y < ROOM + WALL))
    assert not np.any(occ[behind] == 0)              # the sonars never saw through a wall
    assert np.all(occ[(X < -0.5) | (Y > ROOM + 0.5)] == -1)


def test_with_the_simulators_range_noise():
    grid = map_room(SonarModelConfig(), noise=0.01, seed=1)
    s = score(grid)
    assert s['worst_occupied_m'] <= 1.5 * RES + 1e-9, s
    assert s['wall_found'] >= 0.95, s                # measured 0.991
    assert s['floor_free'] >= 0.99, s                # measured 0.9997


def test_raw_model_paints_phantom_arcs_consensus_removes_them(consensus_run):
    """The sonar model's own doing: the export's confirmation by a near echo is off."""
    unconfirmed = GridConfig(confirm_range_m=0.0)
    raw_grid = map_room(SonarModelConfig(consensus=False, shadow_prob=0.0),
                        grid_config=unconfirmed)
    raw, cons = score(raw_grid), score(map_room(SonarModelConfig(), grid_config=unconfirmed))
    assert raw['wall_found'] >= 0.95                 # the walls are there too ...
    assert raw['phantoms'] > 500, raw                # ... and ~1150 phantom cells (measured)
    assert cons['phantoms'] == 0
    assert raw['floor_free'] < cons['floor_free'] - 0.1
    # Confirmation alone, on the raw model, exports most phantoms as uncertain: they
    # are arcs of echoes from afar (measured 246 left).
    confirmed_raw = score(map_room(SonarModelConfig(consensus=False, shadow_prob=0.0)))
    assert confirmed_raw['phantoms'] < raw['phantoms'] / 2, (confirmed_raw, raw)
    assert confirmed_raw['wall_found'] >= 0.95
