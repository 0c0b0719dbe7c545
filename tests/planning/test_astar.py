"""A* (seed eqs 3.70-3.71): optimal against a reference Dijkstra on the same graph, legal
moves only, clear Unreachable results, the coarse-to-fine planner, and the options."""
import itertools
import math

import numpy as np
import pytest
from robovac_planning.astar import (
    SQRT2,
    AStarResult,
    SearchGrid,
    Unreachable,
    astar,
    plan,
)
from robovac_planning.config_space import PlanningConfigError
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

MOVES = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx]


def reference_costs(cost, source, diagonal_cost=SQRT2, corner_cutting=False):
    """scipy Dijkstra from ``source`` on the graph A* searches, built independently:
    entering v costs step * cost[v]; a diagonal needs both cells beside it passable."""
    h, w = cost.shape
    ok = np.isfinite(cost)
    rows, cols, weights = [], [], []
    for y in range(h):
        for x in range(w):
            if not ok[y, x]:
                continue
            for dy, dx in MOVES:
                ny, nx = y + dy, x + dx
                if not (0 <= ny < h and 0 <= nx < w) or not ok[ny, nx]:
                    continue
                if dy and dx and not corner_cutting and not (ok[y + dy, x] and ok[y, x + dx]):
                    continue
                rows.append(y * w + x)
                cols.append(ny * w + nx)
                weights.append((diagonal_cost if dy and dx else 1.0) * cost[ny, nx])
    graph = csr_matrix((weights, (rows, cols)), shape=(h * w, h * w))
    return dijkstra(graph, directed=True, indices=source[0] * w + source[1]).reshape(h, w)


def random_grid(rng, shape=(30, 30)):
    """Free cells (cost 1), unknown-like dearer cells, soft costs, random blocks and
    scattered obstacles."""
    cost = np.ones(shape)
    cost[rng.random(shape) < 0.15] = 3.0
    cost += np.where(rng.random(shape) < 0.2, rng.random(shape), 0.0)
    cost[rng.random(shape) < rng.uniform(0.1, 0.35)] = np.inf
    for _ in range(rng.integers(0, 4)):
        y, x = rng.integers(0, shape[0] - 5), rng.integers(0, shape[1] - 5)
        cost[y:y + rng.integers(2, 12), x:x + rng.integers(1, 4)] = np.inf
    return cost


def check_path_legal(cost, path, corner_cutting=False):
    ok = np.isfinite(cost)
    for (y0, x0), (y1, x1) in itertools.pairwise(path):
        dy, dx = y1 - y0, x1 - x0
        assert max(abs(dy), abs(dx)) == 1, 'moves go to one of the 8 neighbours'
        if dy and dx and not corner_cutting:
            assert ok[y0 + dy, x0] and ok[y0, x0 + dx], 'diagonal cut an impassable corner'
    assert all(ok[c] for c in path), 'path enters an impassable cell'


def path_cost(cost, path, diagonal_cost=SQRT2):
    return sum((diagonal_cost if a[0] != b[0] and a[1] != b[1] else 1.0) * cost[b]
               for a, b in itertools.pairwise(path))


@pytest.mark.parametrize('heuristic', ['euclidean', 'octile'])
def test_astar_cost_equals_reference_dijkstra_on_250_random_grids(heuristic):
    rng = np.random.default_rng(1234)
    reachable = unreachable = 0
    for _ in range(250):
        cost = random_grid(rng)
        free = np.argwhere(np.isfinite(cost))
        start = tuple(int(v) for v in free[rng.integers(len(free))])
        goal = tuple(int(v) for v in free[rng.integers(len(free))])
        ref = reference_costs(cost, start)[goal]
        if np.isfinite(ref):
            result = astar(cost, start, goal, heuristic=heuristic)
            assert result.cost == pytest.approx(ref, abs=1e-6)
            assert result.path[0] == start and result.path[-1] == goal
            check_path_legal(cost, result.path)
            assert path_cost(cost, result.path) == pytest.approx(result.cost, abs=1e-9)
            reachable += 1
        else:
            with pytest.raises(Unreachable) as err:
                astar(cost, start, goal, heuristic=heuristic)
            assert err.value.reason == 'no_path'
            unreachable += 1
    # the random grids must exercise both outcomes
    assert reachable >= 150 and unreachable >= 10


def test_pyastar2d_convention_matches_reference_with_corner_cutting():
    """diagonal_cost 1 + corner cutting + octile (Chebyshev) heuristic: the graph the
    benchmark compares with pyastar2d."""
    rng = np.random.default_rng(99)
    for _ in range(60):
        cost = random_grid(rng, (25, 25))
        free = np.argwhere(np.isfinite(cost))
        start = tuple(int(v) for v in free[0])
        goal = tuple(int(v) for v in free[-1])
        ref = reference_costs(cost, start, diagonal_cost=1.0, corner_cutting=True)[goal]
        if not np.isfinite(ref):
            continue
        result = astar(cost, start, goal, heuristic='octile', diagonal_cost=1.0,
                       corner_cutting=True)
        assert result.cost == pytest.approx(ref, abs=1e-6)
        check_path_legal(cost, result.path, corner_cutting=True)


def test_diagonal_between_two_blocked_cells_is_refused_without_corner_cutting():
    cost = np.ones((2, 2))
    cost[0, 1] = cost[1, 0] = np.inf
    with pytest.raises(Unreachable) as err:
        astar(cost, (0, 0), (1, 1))
    assert err.value.reason == 'no_path'
    # one blocked side is enough to refuse the diagonal: the path goes round
    cost = np.ones((3, 3))
    cost[0, 1] = np.inf
    result = astar(cost, (0, 0), (0, 2))
    check_path_legal(cost, result.path)
    assert result.cost == pytest.approx(4.0)      # down, right, right, up
    assert astar(cost, (0, 0), (0, 2), corner_cutting=True).cost == pytest.approx(2 * SQRT2)


def test_unreachable_reasons_are_clear():
    cost = np.ones((10, 10))
    cost[4, 4] = np.inf
    with pytest.raises(Unreachable) as err:
        astar(cost, (0, 0), (4, 4))                 # goal inside an obstacle
    assert err.value.reason == 'goal_blocked'
    with pytest.raises(Unreachable) as err:
        astar(cost, (4, 4), (0, 0))
    assert err.value.reason == 'start_blocked'
    with pytest.raises(Unreachable) as err:
        astar(cost, (0, 0), (10, 3))
    assert err.value.reason == 'goal_outside'
    with pytest.raises(Unreachable) as err:
        astar(cost, (-1, 0), (3, 3))
    assert err.value.reason == 'start_outside'
    with pytest.raises(Unreachable) as err:
        astar(cost, (0, 0), (9, 9), max_expansions=5)
    assert err.value.reason == 'budget'
    assert astar(cost, (2, 2), (2, 2)) == AStarResult([(2, 2)], 0.0, 0)


def test_enclosed_goal_fails_after_exhausting_only_the_reachable_region():
    """No spinning: the open queue empties once the start's region is closed."""
    cost = np.ones((200, 200))
    cost[100:110, 100] = cost[100:110, 109] = np.inf
    cost[100, 100:110] = cost[109, 100:110] = np.inf          # a closed box
    with pytest.raises(Unreachable) as err:
        astar(cost, (105, 105), (0, 0))
    assert err.value.reason == 'no_path'
    assert '64 expansions' in str(err.value)                   # the 8 x 8 inside


def test_search_grid_reuse_gives_the_same_answers():
    rng = np.random.default_rng(5)
    cost = random_grid(rng, (40, 40))
    grid = SearchGrid(cost)
    free = [tuple(int(v) for v in c) for c in np.argwhere(np.isfinite(cost))]
    for _ in range(20):
        s, g = free[rng.integers(len(free))], free[rng.integers(len(free))]
        try:
            a = grid.search(s, g)
        except Unreachable as e:
            with pytest.raises(Unreachable) as again:
                astar(cost, s, g)
            assert again.value.reason == e.reason
            continue
        assert a.cost == pytest.approx(astar(cost, s, g).cost, abs=1e-9)


def test_plan_coarse_to_fine_is_a_legal_near_optimal_fine_path():
    rng = np.random.default_rng(11)
    worse = 0
    for _ in range(40):
        cost = np.ones((60, 60))
        cost[rng.random(cost.shape) < 0.04] = np.inf
        for _ in range(6):                      # walls
            y, x = rng.integers(0, 50, 2)
            if rng.random() < 0.5:
                cost[y, x:x + rng.integers(5, 30)] = np.inf
            else:
                cost[y:y + rng.integers(5, 30), x] = np.inf
        free = np.argwhere(np.isfinite(cost))
        s = tuple(int(v) for v in free[rng.integers(len(free))])
        g = tuple(int(v) for v in free[rng.integers(len(free))])
        try:
            best = astar(cost, s, g)
        except Unreachable:
            with pytest.raises(Unreachable):
                plan(cost, s, g, 3)
            continue
        result = plan(cost, s, g, 3)
        assert result.path[0] == s and result.path[-1] == g
        check_path_legal(cost, result.path)
        assert result.cost == pytest.approx(path_cost(cost, result.path), abs=1e-9)
        assert result.cost >= best.cost - 1e-9
        assert result.cost <= best.cost * 1.10
        worse += result.cost > best.cost + 1e-9
    assert worse <= 10          # the corridor nearly always holds the optimum


def test_bad_options_raise_the_package_error():
    cost = np.ones((5, 5))
    with pytest.raises(PlanningConfigError):
        astar(cost, (0, 0), (4, 4), heuristic='manhattan')
    with pytest.raises(PlanningConfigError):      # Euclidean overestimates unit diagonals
        astar(cost, (0, 0), (4, 4), diagonal_cost=1.0)
    with pytest.raises(PlanningConfigError):
        astar(cost, (0, 0), (4, 4), diagonal_cost=2.5, heuristic='octile')
    with pytest.raises(PlanningConfigError):
        astar(np.array([[1.0, np.nan]]), (0, 0), (0, 1))
    with pytest.raises(PlanningConfigError):
        astar(np.array([[1.0, 0.0]]), (0, 0), (0, 1))
    with pytest.raises(PlanningConfigError):
        astar(cost, (0, 0), (4, 4), max_expansions=0)
    with pytest.raises(PlanningConfigError):
        astar(cost, 'start', (4, 4))
    with pytest.raises(PlanningConfigError):
        plan(cost, (0, 0), (4, 4), factor=0)


def test_zero_heuristic_is_dijkstra_and_expands_more():
    cost = np.ones((40, 40))
    a = astar(cost, (0, 0), (39, 39))
    d = astar(cost, (0, 0), (39, 39), heuristic='zero')
    assert a.cost == pytest.approx(d.cost) == pytest.approx(39 * SQRT2)
    assert a.expanded < d.expanded / 10
    assert math.isclose(astar(cost, (0, 0), (0, 39)).cost, 39.0)


def test_the_open_queue_grows_past_its_first_allocation():
    """The compiled loop's heap starts with room for 1024 entries and doubles: a
    Dijkstra search (h = 0) from the middle of a 200 x 200 grid of random costs holds
    some 1700 entries at once (counted with the CPython loop it replaced) and must
    still find the reference's cost to the corner."""
    rng = np.random.default_rng(7)
    cost = 1.0 + 9.0 * rng.random((200, 200))
    result = astar(cost, (100, 100), (0, 0), heuristic='zero')
    assert result.cost == pytest.approx(reference_costs(cost, (100, 100))[0, 0], abs=1e-6)
    assert result.expanded > 30000
    check_path_legal(cost, result.path)


@pytest.mark.parametrize('shape', [(1, 1), (1, 12), (12, 1), (2, 9), (9, 2), (3, 3)])
def test_thin_grids_match_the_reference(shape):
    """The padded, flattened grid has no bounds checks: one-row and one-column grids
    must neither wrap around a row end nor leave the array."""
    rng = np.random.default_rng(sum(shape))
    for _ in range(30):
        cost = 1.0 + rng.random(shape)
        cost[rng.random(shape) < 0.2] = np.inf
        free = [tuple(int(v) for v in c) for c in np.argwhere(np.isfinite(cost))]
        if not free:
            continue
        start, goal = free[0], free[-1]
        for corner_cutting in (False, True):
            ref = reference_costs(cost, start, corner_cutting=corner_cutting)[goal]
            if np.isfinite(ref):
                result = astar(cost, start, goal, corner_cutting=corner_cutting)
                assert result.cost == pytest.approx(ref, abs=1e-9)
                check_path_legal(cost, result.path, corner_cutting=corner_cutting)
            else:
                with pytest.raises(Unreachable):
                    astar(cost, start, goal, corner_cutting=corner_cutting)


def test_min_pool_equals_coarsen():
    """plan's own pooling is config_space.coarsen's cost grid, on shapes that are not
    multiples of the factor too."""
    from robovac_planning.astar import _min_pool
    from robovac_planning.config_space import coarsen
    rng = np.random.default_rng(21)
    for shape in [(30, 30), (31, 29), (7, 40), (1, 5), (5, 1)]:
        cost = random_grid(rng, shape) if min(shape) > 5 else 1.0 + rng.random(shape)
        for factor in (1, 2, 3, 4, 5):
            np.testing.assert_array_equal(_min_pool(cost, factor), coarsen(cost, factor).cost)


@pytest.mark.parametrize('corridor_blocks', [0, 1, 2])
def test_plan_searches_exactly_the_coarse_grid_corridor(corridor_blocks):
    """plan builds its corridor without CoarseGrid.fine_mask (on the cropped window only):
    the same corridor, so the same cost as A* inside fine_mask's corridor."""
    from robovac_planning.config_space import coarsen
    rng = np.random.default_rng(8 + corridor_blocks)
    checked = 0
    for _ in range(40):
        cost = random_grid(rng, (47, 52))
        free = [tuple(int(v) for v in c) for c in np.argwhere(np.isfinite(cost))]
        s, g = free[rng.integers(len(free))], free[rng.integers(len(free))]
        coarse = coarsen(cost, 3)
        try:
            rough = astar(coarse.cost, coarse.to_coarse(s), coarse.to_coarse(g))
        except Unreachable:
            continue
        corridor = np.where(coarse.fine_mask(rough.path, dilate=corridor_blocks), cost, np.inf)
        try:
            expected = astar(corridor, s, g).cost
        except Unreachable:
            try:
                expected = astar(cost, s, g).cost      # plan's fallback: the whole grid
            except Unreachable:                        # coarse blocks touch, fine cells don't
                with pytest.raises(Unreachable):
                    plan(cost, s, g, 3, corridor_blocks=corridor_blocks)
                continue
        result = plan(cost, s, g, 3, corridor_blocks=corridor_blocks)
        assert result.cost == pytest.approx(expected, abs=1e-9)
        check_path_legal(cost, result.path)
        checked += 1
    assert checked >= 20


def test_plan_rejects_a_bad_corridor():
    cost = np.ones((9, 9))
    for bad in (-1, 1.5, True, '1'):
        with pytest.raises(PlanningConfigError):
            plan(cost, (0, 0), (8, 8), 3, corridor_blocks=bad)
    assert plan(cost, (0, 0), (8, 8), 3, corridor_blocks=0).cost == pytest.approx(8 * SQRT2)
