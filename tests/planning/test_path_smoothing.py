"""Path smoothing: line-of-sight shortcuts never cross an impassable (or, by default, a
dearer) cell, keep start and goal, and densify places waypoints at most N m apart."""
import itertools
import math

import numpy as np
import pytest
from robovac_planning.astar import astar
from robovac_planning.config_space import (
    OCCUPIED,
    UNKNOWN,
    GridGeometry,
    PlanningConfigError,
    inflate,
)
from robovac_planning.path_smoothing import (
    cells_to_points,
    densify,
    find_throats,
    line_of_sight,
    segment_cells,
    shortcut,
    smooth_path,
    straight_through_throats,
)
from robovac_planning.safety import clearance_at


def brute_force_touched(a, b, samples=20000):
    """Cells whose closed square the centre-to-centre segment meets, by dense sampling
    plus the corners it passes exactly through."""
    t = np.linspace(0.0, 1.0, samples)
    y = a[0] + 0.5 + t * (b[0] - a[0])
    x = a[1] + 0.5 + t * (b[1] - a[1])
    cells = set(zip(np.floor(y).astype(int), np.floor(x).astype(int)))
    return cells


def test_segment_cells_cover_every_cell_the_segment_crosses():
    rng = np.random.default_rng(0)
    for _ in range(300):
        a = tuple(int(v) for v in rng.integers(0, 15, 2))
        b = tuple(int(v) for v in rng.integers(0, 15, 2))
        cells = segment_cells(a, b)
        assert cells[0] == a and cells[-1] == b
        assert brute_force_touched(a, b) <= set(cells)
        for (y0, x0), (y1, x1) in itertools.pairwise(cells):
            assert max(abs(y1 - y0), abs(x1 - x0)) <= 1
    # exactly through a corner: both side cells are included
    assert set(segment_cells((0, 0), (1, 1))) == {(0, 0), (0, 1), (1, 0), (1, 1)}
    assert segment_cells((2, 2), (2, 5)) == [(2, 2), (2, 3), (2, 4), (2, 5)]


def room_with_pillar():
    occ = np.zeros((60, 80), dtype=np.int8)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = OCCUPIED
    occ[20:40, 35:45] = OCCUPIED
    return inflate(occ, GridGeometry(0.05))


def test_shortcut_never_crosses_an_impassable_cell_and_shortens():
    cs = room_with_pillar()
    rng = np.random.default_rng(1)
    free = np.argwhere(np.isfinite(cs.cost))
    for _ in range(40):
        s = tuple(int(v) for v in free[rng.integers(len(free))])
        g = tuple(int(v) for v in free[rng.integers(len(free))])
        path = astar(cs.cost, s, g).path
        corners = shortcut(path, cs.cost)
        assert corners[0] == s and corners[-1] == g
        for a, b in itertools.pairwise(corners):
            assert all(np.isfinite(cs.cost[c]) for c in segment_cells(a, b))
        length = sum(math.dist(a, b) for a, b in itertools.pairwise(corners))
        original = sum(math.dist(a, b) for a, b in itertools.pairwise(path))
        assert length <= original + 1e-9
    # across the open room the result is the straight line
    s, g = (10, 10), (50, 70)
    corners = shortcut(astar(cs.cost, (10, 10), (10, 70)).path, cs.cost)
    assert corners == [(10, 10), (10, 70)]
    # round the pillar: a few corners (the inflated corner is an arc), not the zig-zag
    path = astar(cs.cost, (30, 10), (30, 70)).path
    corners = shortcut(path, cs.cost)
    assert 3 <= len(corners) <= 10 < len(path) / 5
    assert line_of_sight(cs.cost, s, g) is False


def test_shortcut_respects_the_cost_the_search_avoided():
    occ = np.zeros((40, 60), dtype=np.int8)
    occ[12:28, 20:40] = UNKNOWN                     # an unexplored patch in the way
    cs = inflate(occ, GridGeometry(0.05))
    path = astar(cs.cost, (20, 5), (20, 55)).path
    assert all(cs.cost[c] < 3.0 for c in path)      # A* went round it
    corners = shortcut(path, cs.cost)
    assert len(corners) < 8
    for a, b in itertools.pairwise(corners):
        if max(abs(a[0] - b[0]), abs(a[1] - b[1])) > 1:  # a shortcut, not one of A*'s moves
            assert all(cs.cost[c] < 3.0 for c in segment_cells(a, b))
    # told to ignore cost, the string is pulled straight through
    assert shortcut(path, cs.cost, respect_cost=False) == [(20, 5), (20, 55)]


def test_densify_spacing_and_corners():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.55]])
    out = densify(pts, 0.25)
    steps = np.hypot(*np.diff(out, axis=0).T)
    assert steps.max() <= 0.25 + 1e-12
    assert any(np.allclose(p, [1.0, 0.0]) for p in out)        # the corner is kept
    assert np.allclose(out[0], pts[0]) and np.allclose(out[-1], pts[-1])
    assert len(out) == 1 + 4 + 3
    assert np.allclose(densify([[2.0, 3.0]], 0.1), [[2.0, 3.0]])
    with pytest.raises(PlanningConfigError):
        densify(pts, 0.0)
    with pytest.raises(PlanningConfigError):
        densify([[0.0, math.nan]], 0.1)


def test_smooth_path_gives_metric_waypoints_on_the_cell_centres():
    cs = room_with_pillar()
    path = astar(cs.cost, (30, 10), (30, 70)).path
    wps = smooth_path(path, cs.cost, cs.geometry, spacing_m=0.2)
    assert np.allclose(wps[0], cs.geometry.cell_to_world(30, 10))
    assert np.allclose(wps[-1], cs.geometry.cell_to_world(30, 70))
    assert np.hypot(*np.diff(wps, axis=0).T).max() <= 0.2 + 1e-9
    for x, y in wps:
        assert np.isfinite(cs.cost[cs.geometry.world_to_cell(x, y)])
    corners = smooth_path(path, cs.cost, cs.geometry, spacing_m=None)
    assert np.allclose(corners, cells_to_points(shortcut(path, cs.cost), cs.geometry))


def test_bad_paths_are_refused():
    cost = np.ones((5, 5))
    cost[2, 2] = np.inf
    with pytest.raises(PlanningConfigError):
        shortcut([], cost)
    with pytest.raises(PlanningConfigError):
        shortcut([(0, 0), (9, 9)], cost)
    with pytest.raises(PlanningConfigError):
        shortcut([(1, 1), (2, 2), (3, 3)], cost)
    assert shortcut([(0, 0)], cost) == [(0, 0)]


def _gap_world(gap_cells=8, wall_only=False):
    """A 4 x 3 m grid at 5 cm: a wall at x 1.95 .. 2.05 with a gap of ``gap_cells`` from
    y 1.30 up (or, wall_only, the wall's south half alone, no north jamb)."""
    occ = np.zeros((60, 80), dtype=np.int8)
    occ[:, 39:41] = OCCUPIED
    occ[26:26 + gap_cells, 39:41] = 0
    if wall_only:
        occ[26:, 39:41] = 0
    geo = GridGeometry(0.05, 0.0, 0.0)
    return occ, geo, inflate(occ, geo)


def test_straight_through_throats_crosses_on_the_axis_through_the_middle():
    occ, geo, cs = _gap_world()
    r = cs.config.inflation_radius_m
    oblique = np.array([[1.0, 0.9], [3.0, 2.1]])        # through (2.0, 1.5) at 31 degrees
    out = straight_through_throats(oblique, cs.cost, occ >= OCCUPIED, geo, r, 0.04, 0.2)
    assert out[0] == pytest.approx([1.0, 0.9]) and out[-1] == pytest.approx([3.0, 2.1])
    dense = densify(out, 0.005)
    inside = dense[np.abs(dense[:, 0] - 2.0) <= 0.17]
    assert np.abs(inside[:, 1] - 1.50).max() < 1e-9       # on the axis, in the middle
    for p in densify(out, 0.0125):                         # never an impassable cell
        assert np.isfinite(cs.cost[geo.world_to_cell(*p)])
    # a path ending inside the throat (the goal there) is left as it is
    short = np.array([[1.0, 0.9], [2.0, 1.45]])
    assert np.array_equal(straight_through_throats(short, cs.cost, occ >= OCCUPIED, geo, r),
                          short)


def test_a_path_from_the_mouth_of_a_throat_goes_back_to_line_up_or_straight_on():
    """A replan with the robot held in the mouth, 0.2 m before the middle and 4 cm beside
    the axis: too near for the straight approach. The path goes back to the lead point
    on the axis (where the controller lines up) and on along the axis; the shortcut's
    line, left where the robot stands, passed the planner's cells but not the disc
    (bench-motion: held there for 20 replans). Within 2 cm of the axis it goes straight
    on through the middle; past the middle, or more than 5 cm beside the axis, it is left
    as it is."""
    occ, geo, cs = _gap_world()
    radius = cs.config.robot_radius_m

    def through(path):
        return straight_through_throats(path, cs.cost, occ >= OCCUPIED, geo,
                                        cs.config.inflation_radius_m, 0.04, 0.2)

    beside = np.array([[1.80, 1.46], [3.0, 1.46]])      # on passable cells
    out = through(beside)
    assert out[0] == pytest.approx([1.80, 1.46]) and out[-1] == pytest.approx([3.0, 1.46])
    assert out[1] == pytest.approx([1.80, 1.50])           # the lead point, on the axis
    dense = densify(out[1:], 0.005)
    inside = dense[dense[:, 0] <= 2.17]
    assert np.abs(inside[:, 1] - 1.50).max() < 1e-9        # then along the axis
    rim = [clearance_at(cs, *p) - radius for p in dense if 1.8 <= p[0] <= 2.2]
    line = [clearance_at(cs, x, 1.46) - radius for x in np.arange(1.8, 2.2, 0.005)]
    assert min(rim) > 0.0 > min(line)                      # the disc fits; not beside it
    near_axis = np.array([[1.80, 1.485], [3.0, 1.485]])
    out = through(near_axis)
    assert out[0] == pytest.approx([1.80, 1.485]) and out[1] == pytest.approx([2.0, 1.5])
    beyond = np.array([[2.02, 1.5], [3.0, 1.46]])
    assert np.array_equal(through(beyond), beyond)
    # farther than 5 cm beside, the line-up's sideways step in the mouth is not asked for
    # (a bench-motion contact from 9.4 cm): left as it is, 4 cm beside it is taken
    for y, moved in ((1.44, False), (1.46, True)):
        path = np.array([[1.80, y], [1.85, 1.50], [3.0, 1.50]])
        assert (not np.array_equal(through(path), path)) is moved


def test_one_wall_or_a_wide_gap_is_no_throat():
    for occ, geo, cs in (_gap_world(wall_only=True), _gap_world(gap_cells=14)):
        r = cs.config.inflation_radius_m
        path = np.array([[1.0, 1.5], [3.0, 1.6]])
        assert np.array_equal(
            straight_through_throats(path, cs.cost, occ >= OCCUPIED, geo, r), path)


def test_a_throat_in_a_wall_takes_its_axis_from_the_wall_not_a_ragged_jamb():
    """A jamb's corner mapped a cell too far out (the sonar's smear) moves that jamb's
    face, and with it the line between the faces, by a cell along the axis: the axis
    stays the wall's normal, read from all the wall's cells round the gap."""
    occ, geo, _ = _gap_world()
    occ[34, 38] = OCCUPIED                  # the north jamb's west corner, smeared a cell
    occ[33, 37] = OCCUPIED
    r = inflate(occ, geo).config.inflation_radius_m
    path = np.array([[1.0, 1.5], [3.0, 1.5]])
    _, throats = find_throats(path, occ >= OCCUPIED, geo, r + 0.04)
    assert len(throats) == 1
    axis = np.array(throats[0].axis)
    assert abs(math.degrees(math.atan2(axis[1], axis[0]))) < 1.0
    # the faces alone would tilt it by several degrees: the gap is 8 cells, the shift 1-2
    assert throats[0].centre[1] == pytest.approx(1.5, abs=0.03)


def test_a_corridors_throat_runs_along_the_corridor():
    """Two long walls either side of the path: their cells lie along the path, not
    along the line between the faces, so the faces decide the axis (along the path)."""
    occ = np.zeros((60, 80), dtype=np.int8)
    occ[25, 10:70] = OCCUPIED               # y 1.25 .. 1.30
    occ[33, 10:70] = OCCUPIED               # y 1.65 .. 1.70
    geo = GridGeometry(0.05, 0.0, 0.0)
    r = inflate(occ, geo).config.inflation_radius_m
    path = np.array([[0.2, 1.475], [3.8, 1.475]])
    _, throats = find_throats(path, occ >= OCCUPIED, geo, r + 0.04)
    assert throats
    for t in throats:
        assert abs(t.axis[1]) < 0.02 and t.axis[0] > 0
