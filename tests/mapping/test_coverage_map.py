"""Coverage map: the brush's swept strip, growth with the occupancy grid, the 2-bit
states and the /coverage_map export of interfaces.md."""
import math

import numpy as np
import pytest
from robovac_mapping.coverage_map import CoverageMap, CoverageState
from robovac_mapping.errors import MappingError
from robovac_mapping.inverse_sonar_model import SonarInverseModel
from robovac_mapping.log_odds_grid import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    GridConfig,
    LogOddsGrid,
)

WIDTH, DEPTH = 0.24, 0.04          # robot_geometry.py's brush
RES = 0.05


def cleaned_centres(cov):
    iy, ix = np.nonzero(cov.cleaned)
    return np.stack(cov.grid.cell_to_world(ix, iy), axis=-1)


def test_straight_move_sweeps_a_strip_of_brush_width():
    cov = CoverageMap(LogOddsGrid())
    newly = cov.sweep((0.0, 0.013, 0.0), (1.0, 0.013, 0.0), WIDTH, DEPTH)
    pts = cleaned_centres(cov)
    assert newly == len(pts)
    # Every swept cell centre lies under the brush's path ...
    assert np.all(np.abs(pts[:, 1] - 0.013) <= WIDTH / 2 + 1e-9)
    assert np.all((pts[:, 0] >= -DEPTH / 2 - 1e-9) & (pts[:, 0] <= 1.0 + DEPTH / 2 + 1e-9))
    # ... and the strip is the brush's width: 0.24 m = 4.8 cells -> 5 cells here, in every
    # column the path crosses fully (x centres 0.025 .. 0.975).
    cov_cols = cov.cleaned.sum(axis=0)
    ix0, _ = cov.grid.world_to_cell(0.0, 0.0)
    ix1, _ = cov.grid.world_to_cell(0.99, 0.0)
    assert np.all(cov_cols[ix0:ix1 + 1] == 5)
    # Swept area = (length + depth) x width, within the cell quantization.
    area = len(pts) * RES ** 2
    assert area == pytest.approx((1.0 + DEPTH) * WIDTH, rel=0.1)
    # Sweeping the same path again cleans nothing new.
    assert cov.sweep((0.0, 0.013, 0.0), (1.0, 0.013, 0.0), WIDTH, DEPTH) == 0


def test_strip_width_follows_the_brush_width():
    for width, cells in ((0.14, 3), (0.34, 7)):
        cov = CoverageMap(LogOddsGrid())
        # Along a column of cell centres (x = 0.025): 0.14 m covers the centres at
        # 0, +-0.05; 0.34 m those at 0, +-0.05, +-0.10, +-0.15.
        cov.sweep((0.025, 0.0, math.pi / 2), (0.025, 1.0, math.pi / 2), width, DEPTH)
        rows = cov.cleaned.sum(axis=1)
        assert np.max(rows) == cells and np.median(rows[rows > 0]) == cells


def test_diagonal_move_and_turn_in_place():
    cov = CoverageMap(LogOddsGrid())
    cov.sweep((0.0, 0.0, math.pi / 4), (1.0, 1.0, math.pi / 4), WIDTH, DEPTH)
    pts = cleaned_centres(cov)
    across = (-pts[:, 0] + pts[:, 1]) / math.sqrt(2.0)     # distance from the path line
    assert np.all(np.abs(across) <= WIDTH / 2 + 1e-9)
    assert len(pts) * RES ** 2 == pytest.approx((math.sqrt(2) + DEPTH) * WIDTH, rel=0.15)
    # A full turn in place sweeps the brush's disc (radius 0.12 m, a little more at the
    # corners of the 0.24 x 0.04 rectangle).
    spin = CoverageMap(LogOddsGrid())
    spin.sweep((2.0, 2.0, 0.0), (2.0, 2.0, math.pi), WIDTH, DEPTH)
    spin.sweep((2.0, 2.0, math.pi), (2.0, 2.0, 2 * math.pi - 1e-6), WIDTH, DEPTH)
    pts = cleaned_centres(spin)
    r = np.hypot(pts[:, 0] - 2.0, pts[:, 1] - 2.0)
    assert np.all(r <= math.hypot(WIDTH, DEPTH) / 2 + 1e-9)
    assert len(pts) * RES ** 2 == pytest.approx(math.pi * 0.12 ** 2, rel=0.2)


def test_coverage_follows_the_grid_growth():
    grid = LogOddsGrid(GridConfig(initial_width_m=2.0, initial_height_m=2.0))
    cov = CoverageMap(grid)
    cov.sweep((-0.5, 0.0, 0.0), (0.5, 0.0, 0.0), WIDTH, DEPTH)
    before = cleaned_centres(cov)
    grid.integrate_sonar((-0.5, -0.5, -2.3), 3.0, SonarInverseModel())   # grows -x, -y
    assert cov.shape == grid.shape and cov.origin == grid.origin
    np.testing.assert_allclose(cleaned_centres(cov), before)
    # A sweep off the grid grows it too, keeping the old strip in place.
    cov.sweep((3.0, 3.0, 0.0), (3.5, 3.0, 0.0), WIDTH, DEPTH)
    assert cov.shape == grid.shape
    pts = cleaned_centres(cov)
    assert len(pts) > len(before)
    old = pts[pts[:, 0] < 1.0]
    np.testing.assert_allclose(old[np.lexsort(old.T)], before[np.lexsort(before.T)])


def test_states_and_export_per_interfaces_md():
    grid = LogOddsGrid()
    cov = CoverageMap(grid)
    # Two rows of eight cells at x 0 .. 0.4: clean the upper one (y 0.05 .. 0.1) with a
    # brush 4 cm wide, leave the lower one (y 0 .. 0.05).
    cov.sweep((0.0, 0.075, 0.0), (0.4, 0.075, 0.0), 0.04, 0.04)
    ix0, iy0 = grid.world_to_cell(0.01, 0.01)
    rows, cols = slice(iy0, iy0 + 2), slice(ix0, ix0 + 8)
    assert cov.cleaned[iy0 + 1, cols].all() and not cov.cleaned[iy0, cols].any()
    assert cov.cleaned.sum() == 8                 # x -0.02 .. 0.42: no centre beyond
    occ_rows = np.array([[FREE, 20, OCCUPIED, 70, UNKNOWN, 50, FREE, FREE],   # not swept
                         [FREE, 20, OCCUPIED, 70, UNKNOWN, 50, FREE, FREE]],  # swept
                        dtype=np.int8)
    occ = np.full(grid.shape, UNKNOWN, dtype=np.int8)
    occ[rows, cols] = occ_rows
    S = CoverageState
    np.testing.assert_array_equal(cov.states(occ)[rows, cols], [
        [S.OPEN, S.OPEN, S.OBSTRUCTED, S.OBSTRUCTED, S.UNKNOWN, S.UNKNOWN, S.OPEN, S.OPEN],
        [S.CLEANED, S.CLEANED, S.OBSTRUCTED, S.OBSTRUCTED, S.CLEANED, S.CLEANED,
         S.CLEANED, S.CLEANED]])
    out = cov.to_occupancy(occ)
    assert out.dtype == np.int8 and out.shape == grid.shape
    np.testing.assert_array_equal(out[rows, cols], [[0, 0, -1, -1, -1, -1, 0, 0],
                                        [100, 100, -1, -1, 100, 100, 100, 100]])
    assert [int(s) for s in S] == [0b00, 0b01, 0b10, 0b11]   # the seed's 2-bit codes


def test_cleaned_fraction():
    grid = LogOddsGrid()
    cov = CoverageMap(grid)
    free = np.zeros(grid.shape, dtype=bool)
    assert cov.cleaned_fraction(free) == 0.0
    ix0, iy0 = grid.world_to_cell(0.01, 0.01)
    free[iy0:iy0 + 10, ix0:ix0 + 20] = True        # x 0 .. 1, y 0 .. 0.5: 200 free cells
    # Rows y 0 .. 0.25 (5 cells: 0.24 m brush centred on 0.125), x 0 .. 1 and a little
    # beyond, outside the mask.
    cov.sweep((0.0, 0.125, 0.0), (1.0, 0.125, 0.0), 0.24, 0.04)
    assert cov.cleaned_fraction(free) == pytest.approx(100 / 200)
    with pytest.raises(MappingError, match='free_mask'):
        cov.cleaned_fraction(free[:5])


def test_bad_inputs_raise():
    cov = CoverageMap(LogOddsGrid())
    with pytest.raises(MappingError, match='brush_width_m'):
        cov.sweep((0, 0, 0), (1, 0, 0), 0.0, DEPTH)
    with pytest.raises(MappingError, match='pose_to'):
        cov.sweep((0, 0, 0), (math.nan, 0, 0), WIDTH, DEPTH)
    with pytest.raises(MappingError, match='shape'):
        cov.to_occupancy(np.zeros((3, 3), dtype=np.int8))
    with pytest.raises(MappingError, match='LogOddsGrid'):
        CoverageMap(np.zeros((3, 3)))
