"""Configuration space (seed 3.2.4): inflation by radius + margin, the cost model, narrow
passages on the 5 cm grid and on the coarse search grid, coarsening's guarantees."""
import math

import numpy as np
import pytest
from robovac_planning.astar import Unreachable, astar, plan
from robovac_planning.config_space import (
    DEFAULT_SEARCH_FACTOR,
    FREE,
    OCCUPIED,
    UNKNOWN,
    CSpaceConfig,
    GridGeometry,
    PlanningConfigError,
    check_cost_grid,
    coarsen,
    inflate,
)

RES = 0.05
ROBOT_DIAMETER = 0.33


def test_every_cell_within_radius_plus_margin_of_an_obstacle_is_impassable():
    rng = np.random.default_rng(3)
    occ = np.zeros((60, 70), dtype=np.int8)
    occ[rng.random(occ.shape) < 0.01] = OCCUPIED
    occ[20:24, 30:45] = OCCUPIED
    config = CSpaceConfig()
    cs = inflate(occ, GridGeometry(RES), config)
    radius = config.robot_radius_m + config.margin_m
    # brute force: distance from each cell centre to every occupied cell centre
    oy, ox = np.nonzero(occ == OCCUPIED)
    yy, xx = np.mgrid[0:occ.shape[0], 0:occ.shape[1]]
    nearest = np.min(np.hypot(yy[..., None] - oy, xx[..., None] - ox), axis=-1) * RES
    assert np.all(np.isinf(cs.cost[nearest < radius]))
    assert np.allclose(cs.clearance_m, nearest)
    # and it is not grossly more: cells half a cell beyond R on quarter points are open
    assert np.all(np.isfinite(cs.cost[nearest >= radius + RES]))
    # a lone obstacle: the impassable disc has radius R within the grid's resolution
    occ = np.zeros((41, 41), dtype=np.int8)
    occ[20, 20] = OCCUPIED
    blocked = np.isinf(inflate(occ, GridGeometry(RES), config).cost)
    area = blocked.sum() * RES ** 2
    assert math.pi * radius ** 2 <= area <= math.pi * (radius + RES) ** 2


def test_cost_model_free_unknown_soft_and_thresholds():
    occ = np.full((40, 40), FREE, dtype=np.int8)
    occ[:, :3] = OCCUPIED                    # a wall on the left
    occ[30:, 30:] = UNKNOWN
    occ[5, 20] = 40                          # uncertain: between free and occupied thresholds
    occ[12, 20] = 20                         # nearly free
    occ[20, 36] = 70                         # an obstacle by the 65 % threshold
    config = CSpaceConfig(soft_cost=2.0, soft_range_m=0.15, unknown_cost=3.0)
    cs = inflate(occ, GridGeometry(RES), config)
    c = cs.cost
    assert c[35, 35] == pytest.approx(3.0)   # unknown, far from walls
    assert c[5, 25] == pytest.approx(1.0)    # free, far from walls
    assert c[12, 20] == pytest.approx(1.0)
    assert c[5, 20] == pytest.approx(3.0)
    assert np.isinf(c[20, 36]) and np.isinf(c[20, 33])
    # the soft cost falls with the distance from the wall and vanishes beyond its range
    row = c[15, :]
    first = int(np.argmax(np.isfinite(row)))
    ramp = row[first:first + 6]
    assert np.all(np.diff(ramp) <= 1e-12) and ramp[0] > 2.5
    assert row[first + 6] == pytest.approx(1.0)
    # unknown cells are dearer but passable, and are not inflated like obstacles
    assert np.isfinite(c[30:, 30:]).all()
    # soft cost off: two levels only
    flat = inflate(occ, GridGeometry(RES), CSpaceConfig(soft_cost=0.0)).cost
    assert set(np.unique(flat[np.isfinite(flat)])) == {1.0, 3.0}


def passage_grid(width_m, offset_m, rows=44, cols=34, wall=(14, 18)):
    """A wall across the room with one gap of the given width; a cell is occupied when
    its centre lies in the wall (how a map rasterizes it)."""
    occ = np.zeros((rows, cols), dtype=np.int8)
    yc = (np.arange(rows) + 0.5) * RES
    lo = rows * RES / 2 + offset_m - width_m / 2
    in_wall = (yc < lo) | (yc > lo + width_m)
    occ[np.ix_(in_wall, np.arange(*wall))] = OCCUPIED
    return occ


OFFSETS = np.linspace(0.0, RES, 11)     # every alignment of the gap with the grid


def crosses(cost, factor=1):
    rows, cols = cost.shape
    start, goal = (rows // 2, 2), (rows // 2, cols - 3)
    try:
        if factor == 1:
            astar(cost, start, goal)
        else:
            plan(cost, start, goal, factor)
        return True
    except Unreachable:
        return False


@pytest.mark.parametrize('offset', OFFSETS)
def test_passage_10_cm_wider_than_the_robot_stays_open(offset):
    cs = inflate(passage_grid(ROBOT_DIAMETER + 0.10, offset), GridGeometry(RES))
    assert crosses(cs.cost), 'closed on the 5 cm grid'
    # the coarse search grid on its own, and the coarse-to-fine planner
    coarse = coarsen(cs.cost, DEFAULT_SEARCH_FACTOR)
    rows, cols = cs.cost.shape
    astar(coarse.cost, coarse.to_coarse((rows // 2, 2)), coarse.to_coarse((rows // 2, cols - 3)))
    assert crosses(cs.cost, DEFAULT_SEARCH_FACTOR)
    for factor in (2, 4):
        assert crosses(cs.cost, factor)


@pytest.mark.parametrize('offset', OFFSETS)
def test_gap_narrower_than_the_robot_is_closed(offset):
    for width in (0.25, ROBOT_DIAMETER - 0.01):
        cs = inflate(passage_grid(width, offset), GridGeometry(RES))
        assert not crosses(cs.cost)
        assert not crosses(cs.cost, DEFAULT_SEARCH_FACTOR)


def test_coarsen_min_pools_and_picks_a_central_cheapest_representative():
    cost = np.array([[1.0, 2.0, np.inf, np.inf],
                     [3.0, 1.0, np.inf, np.inf],
                     [5.0, 5.0, 2.0, np.inf]])
    cg = coarsen(cost, 2)
    assert cg.cost.shape == (2, 2)
    assert cg.cost[0, 0] == 1.0 and np.isinf(cg.cost[0, 1])
    assert cg.cost[1, 0] == 5.0 and cg.cost[1, 1] == 2.0       # partial blocks at the edge
    assert cost[cg.to_fine((0, 0))] == 1.0
    assert cg.to_fine((1, 1)) == (2, 2)
    assert cg.representative[0, 1] == -1
    assert cg.to_coarse((2, 3)) == (1, 1)
    mask = cg.fine_mask([(0, 0)], dilate=0)
    assert mask.shape == cost.shape and mask[:2, :2].all() and mask.sum() == 4


@pytest.mark.parametrize('factor', [2, 3, 4])
@pytest.mark.parametrize('shift', [0, 1, 2, 3])
def test_coarse_grid_never_jumps_a_thin_wall(factor, shift):
    """Min-pooling is optimistic; up to factor 4 a one-cell wall still separates."""
    occ = np.zeros((40, 40), dtype=np.int8)
    occ[:, 17 + shift] = OCCUPIED
    cs = inflate(occ, GridGeometry(RES))
    cg = coarsen(cs.cost, factor)
    with pytest.raises(Unreachable):
        astar(cg.cost, (0, 0), (cg.cost.shape[0] - 1, cg.cost.shape[1] - 1))


def test_factor_1_is_the_identity():
    rng = np.random.default_rng(0)
    cost = rng.uniform(1, 3, (7, 9))
    cost[2, 3] = np.inf
    cg = coarsen(cost, 1)
    assert np.array_equal(cg.cost, cost)


def test_geometry_round_trip_and_origin_convention():
    geo = GridGeometry(0.05, origin_x=-1.0, origin_y=2.0)
    assert geo.world_to_cell(-1.0, 2.0) == (0, 0)              # lower-left corner of (0, 0)
    assert geo.world_to_cell(-0.951, 2.049) == (0, 0)
    assert geo.world_to_cell(-0.9499, 2.0501) == (1, 1)
    assert geo.cell_to_world(0, 0) == pytest.approx((-0.975, 2.025))
    for iy, ix in [(0, 0), (3, 17), (120, 4)]:
        assert geo.world_to_cell(*geo.cell_to_world(iy, ix)) == (iy, ix)
    assert geo.coarsened(3).resolution == pytest.approx(0.15)


def test_bad_inputs_raise_the_package_error():
    with pytest.raises(PlanningConfigError):
        inflate(np.full((3, 3), 101))
    with pytest.raises(PlanningConfigError):
        inflate(np.full((3, 3), -2))
    with pytest.raises(PlanningConfigError):
        inflate(np.array([[0.0, np.nan]]))
    with pytest.raises(PlanningConfigError):
        inflate(np.zeros(5))
    for bad in ({'robot_radius_m': 0}, {'margin_m': -0.01}, {'unknown_cost': 0.5},
                {'free_threshold': 70}, {'occupied_threshold': 101},
                {'soft_range_m': math.nan}):
        with pytest.raises(PlanningConfigError):
            CSpaceConfig(**bad)
    with pytest.raises(PlanningConfigError):
        GridGeometry(0.0)
    with pytest.raises(PlanningConfigError):
        check_cost_grid(np.zeros((2, 2)))
    with pytest.raises(PlanningConfigError):
        coarsen(np.ones((4, 4)), 0)
    # unknown may be made impassable
    cs = inflate(np.full((4, 4), UNKNOWN), config=CSpaceConfig(unknown_cost=math.inf))
    assert np.isinf(cs.cost).all()
