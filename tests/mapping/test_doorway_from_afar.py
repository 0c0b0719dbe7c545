"""A doorway seen from afar stays open for the planner until a near echo decides it.

A wall across x = 2.0 .. 2.1 with a 0.43 m opening (the 0.33 m robot plus 10 cm) at
|y| < 0.215, a back wall at x = 3.5, the three sonars of robot_geometry.py, ranges
from a 2-D ray cast (nearest hit of 7 rays across the 30 deg cone). From 2.35 m the
cone is 1.2 m wide: every echo comes from the wall beside the opening, and eq 3.47
paints the opening's cells occupied along with the wall (no reading from there can
tell them apart). The grid exports such cells as uncertain until an echo from nearer
than ``confirm_range_m`` confirms them, so the configuration space keeps a way through.
"""
import math

import numpy as np
import pytest
from robovac_mapping.inverse_sonar_model import SonarInverseModel, SonarModelConfig
from robovac_mapping.log_odds_grid import OCCUPIED, GridConfig, LogOddsGrid
from robovac_planning.config_space import (
    CSpaceConfig,
    GridGeometry,
    crossing_clearance,
    inflate,
)

WALL_X, WALL_T, HALF_GAP, BACK_X = 2.0, 0.1, 0.215, 3.5
FOV = 0.5236
MOUNTS = [(0.114907, 0.096418, 0.698132), (0.15, 0.0, 0.0), (0.114907, -0.096418, -0.698132)]
MODEL = SonarInverseModel(SonarModelConfig())


def cast(x, y, yaw, n_rays=7):
    """Nearest hit within the cone: the wall's face (outside the opening), the back wall."""
    best = math.inf
    for a in yaw + np.linspace(-FOV / 2, FOV / 2, n_rays):
        c, s = math.cos(a), math.sin(a)
        if c <= 1e-9:
            continue
        t = (WALL_X - x) / c
        if t > 0 and abs(y + t * s) >= HALF_GAP:
            best = min(best, t)
            continue
        best = min(best, (BACK_X - x) / c)
    return best


def observe(grid, robot_x, repeats=10):
    """The robot on the opening's axis at robot_x, facing it, a few cm of sway."""
    for k in range(repeats):
        y = 0.02 * math.sin(k)
        for mx, my, ma in MOUNTS:
            sx, sy = robot_x + mx, y + my
            grid.integrate_sonar((sx, sy, ma), cast(sx, sy, ma), MODEL)


def opening(grid):
    """Exported values of the cells inside the opening, and the planner's best clearance
    on the way through it (a maximin over paths across the wall's columns)."""
    occ = grid.to_occupancy()
    ix0, iy0 = grid.world_to_cell(WALL_X + 0.01, -HALF_GAP + 0.03)
    ix1, iy1 = grid.world_to_cell(WALL_X + WALL_T - 0.01, HALF_GAP - 0.03)
    cells = occ[int(iy0):int(iy1) + 1, int(ix0):int(ix1) + 1]
    geometry = GridGeometry(grid.resolution, *grid.origin)
    best = inflate(occ, geometry, CSpaceConfig()).best_clearance_m
    (ax, ay), (bx, by) = grid.world_to_cell(WALL_X - 0.3, -0.6), grid.world_to_cell(WALL_X + 0.4, 0.6)
    band = best[int(ay):int(by) + 1, int(ax):int(bx) + 1]
    return cells, crossing_clearance(band)


@pytest.mark.parametrize('confirm_range_m', [0.8, 0.0])
def test_an_opening_painted_shut_from_afar_stays_passable_until_confirmed(confirm_range_m):
    grid = LogOddsGrid(GridConfig(confirm_range_m=confirm_range_m))
    observe(grid, robot_x=-0.5)                      # the sonars 2.35 m from the wall
    cells, crossing = opening(grid)
    radius = CSpaceConfig().inflation_radius_m
    if confirm_range_m == 0.0:
        # every echo confirms: the arcs shut the opening, no way through (the contrast)
        assert np.count_nonzero(cells == OCCUPIED) >= 0.5 * cells.size
        assert crossing < radius
    else:
        assert not np.any(cells == OCCUPIED), cells  # uncertain, costed as unknown
        assert crossing >= radius
    # then on the axis 0.35 m before the wall: the centre sonar sees through the
    # opening, the side sonars confirm the jambs. The cells the far arcs painted at the
    # opening's edges are never seen through (they lie off the centre cone) nor
    # confirmed, so without the confirmation they keep it shut (measured: 0.10 m of
    # clearance, 0.25 m with it)
    observe(grid, robot_x=WALL_X - 0.5, repeats=20)
    cells, crossing = opening(grid)
    if confirm_range_m == 0.0:
        assert crossing < radius
    else:
        assert not np.any(cells == OCCUPIED), cells
        assert crossing >= radius
        occ = grid.to_occupancy()
        jamb = grid.world_to_cell(WALL_X + 0.025, HALF_GAP + 0.1)
        assert occ[int(jamb[1]), int(jamb[0])] == OCCUPIED     # the wall is a wall


def test_a_wall_is_exported_occupied_only_after_a_near_echo():
    grid = LogOddsGrid()
    for _ in range(20):
        grid.integrate_sonar((0.0, 0.0, 0.0), 2.0, MODEL)
    ix, iy = grid.world_to_cell(2.03, 0.0)
    assert grid.to_occupancy()[int(iy), int(ix)] == round(100 * grid.config.unconfirmed_prob)
    assert not grid.confirmed[int(iy), int(ix)]
    grid.integrate_sonar((1.3, 0.0, 0.0), 0.7, MODEL)       # one echo from 0.7 m
    assert grid.confirmed[int(iy), int(ix)]
    assert grid.to_occupancy()[int(iy), int(ix)] == OCCUPIED
