"""The log-odds grid: eq 3.46 arithmetic, clamping, changing its mind, sticky drops, the
local window, growth that keeps world coordinates, the 0..100 export and its cost."""
import math

import numpy as np
import pytest
from robovac_mapping.errors import MappingError
from robovac_mapping.inverse_sonar_model import SonarInverseModel, SonarModelConfig
from robovac_mapping.log_odds_grid import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    GridConfig,
    LogOddsGrid,
)
from scipy.special import expit, logit

# eq 3.46's arithmetic, checked against hand-computed numbers of this profile
PROFILE = dict(d1_m=0.05, d2_m=0.10, d3_m=0.15, l_free=-0.4, angle_sigma_rad=0.2,
               shadow_prob=0.0)
RAW = SonarInverseModel(SonarModelConfig(**{**PROFILE, 'consensus': False}))
MODEL = SonarInverseModel(SonarModelConfig(**PROFILE))
POSE = (0.0, 0.0, 0.3)
ALIGNED = (0.025, 0.025, 0.0)          # at a cell centre, the axis along a row of centres


def value_at(grid, x, y, array=None):
    ix, iy = grid.world_to_cell(x, y)
    arr = grid.log_odds if array is None else array
    return arr[int(iy), int(ix)]


def point(pose, r, phi=0.0):
    x, y, yaw = pose
    return x + r * math.cos(yaw + phi), y + r * math.sin(yaw + phi)


# ----------------------------------------------------------------------------- config, geometry

@pytest.mark.parametrize('field, value', [
    ('resolution_m', 0.0), ('initial_width_m', -1.0), ('growth_chunk_m', math.inf),
    ('l_min', 0.5), ('l_max', -0.1), ('prior_prob', 0.0), ('free_thresh', 0.7),
    ('max_extent_m', 1.0),
])
def test_config_rejects_bad_values(field, value):
    with pytest.raises(MappingError):
        GridConfig(**{field: value})


@pytest.mark.parametrize('field, value, match', [
    ('confirm_range_m', -0.1, 'confirm_range_m'), ('confirm_range_m', math.nan, 'confirm_range_m'),
    ('unconfirmed_prob', 0.7, 'unconfirmed_prob'), ('unconfirmed_prob', 0.2, 'unconfirmed_prob'),
])
def test_confirmation_parameters_are_checked_by_name(field, value, match):
    with pytest.raises(MappingError, match=match):
        GridConfig(**{field: value})


def test_clamps_must_reach_the_export_thresholds():
    with pytest.raises(MappingError, match='l_min/l_max'):
        GridConfig(l_max=0.3)                        # p 0.57 < occupied_thresh 0.65


def test_geometry_is_occupancy_grid_convention():
    grid = LogOddsGrid(GridConfig(resolution_m=0.05, initial_width_m=2.0,
                                  initial_height_m=1.0), origin_xy=(-1.0, -0.5))
    assert grid.shape == (20, 40)                    # rows = y, cols = x
    assert grid.origin == (-1.0, -0.5)
    assert grid.world_to_cell(-1.0, -0.5) == (0, 0)          # lower-left corner of (0, 0)
    assert grid.world_to_cell(-0.951, -0.451) == (0, 0)
    assert grid.world_to_cell(-0.949, -0.5) == (1, 0)
    np.testing.assert_allclose(grid.cell_to_world(0, 0), (-0.975, -0.475))
    np.testing.assert_allclose(grid.cell_to_world(39, 19), (0.975, 0.475))
    ix, iy = np.arange(40), np.arange(40) % 20
    np.testing.assert_array_equal(grid.world_to_cell(*grid.cell_to_world(ix, iy)), (ix, iy))
    assert LogOddsGrid().origin == (-4.0, -4.0)      # default: 8 m centred on the dock


# ----------------------------------------------------------------------------- eq 3.46

def test_one_reading_adds_h_minus_l0_and_repeats_add():
    grid = LogOddsGrid()
    rows, cols = grid.integrate_sonar(ALIGNED, 1.0, RAW)
    centres = np.stack(np.meshgrid(*grid.cell_to_world(np.arange(cols.start, cols.stop),
                                                       np.arange(rows.start, rows.stop))),
                       axis=-1)
    h = RAW.increments(centres, ALIGNED, 1.0)
    np.testing.assert_allclose(grid.log_odds[rows, cols], h - grid.l0)
    grid.integrate_sonar(ALIGNED, 1.0, RAW)
    np.testing.assert_allclose(grid.log_odds[rows, cols], 2.0 * (h - grid.l0))
    assert grid.log_odds[rows, cols].max() == pytest.approx(2 * 0.85)   # on-axis plateau
    assert grid.log_odds[rows, cols].min() == pytest.approx(2 * -0.4)   # on-axis free


def test_non_half_prior_subtracts_l0():
    cfg = GridConfig(prior_prob=0.3)
    model = SonarInverseModel(SonarModelConfig(**{**PROFILE, 'prior_prob': 0.3, 'l_occ': 0.5,
                                                  'l_free': -1.5, 'consensus': False}))
    grid = LogOddsGrid(cfg)
    assert np.all(grid.log_odds == pytest.approx(logit(0.3)))
    grid.integrate_sonar(ALIGNED, 1.0, model)
    x, y = point(ALIGNED, 0.5)                       # free part on the axis: h = l_free
    assert value_at(grid, x, y) == pytest.approx(logit(0.3) + (-1.5 - logit(0.3)))
    x, y = point(ALIGNED, 1.1)                       # plateau: l_occ, the update adds h - l0
    assert value_at(grid, x, y) == pytest.approx(logit(0.3) + (0.5 - logit(0.3)))
    x, y = point(ALIGNED, 3.0)                       # beyond the reading: still the prior
    assert value_at(grid, x, y) == pytest.approx(logit(0.3))
    with pytest.raises(MappingError, match='prior_prob'):
        grid.integrate_sonar(POSE, 1.0, RAW)         # a model with another prior


def test_clamping_at_l_min_and_l_max():
    grid = LogOddsGrid()
    for _ in range(30):
        grid.integrate_sonar(POSE, 1.0, RAW)
    assert grid.log_odds.max() == grid.config.l_max
    assert grid.log_odds.min() == grid.config.l_min
    assert value_at(grid, *point(POSE, 1.1)) == grid.config.l_max
    assert value_at(grid, *point(POSE, 0.5)) == grid.config.l_min


def test_map_changes_its_mind_when_the_obstacle_goes():
    """A wall at 1 m seen 30 times (clamped at l_max), then gone: readings now reach
    2 m. The old wall cell flips to free after (l_max - logit(0.25)) / 0.4 = 11.5 on-axis
    readings, the bound the clamp guarantees; without the clamp it would need 64. (The
    export's confirmation by a near echo is off: this is the log-odds' arithmetic.)"""
    grid = LogOddsGrid(GridConfig(confirm_range_m=0.0))
    wall = point(POSE, 1.1)
    for _ in range(30):
        grid.integrate_sonar(POSE, 1.0, MODEL)
    assert grid.to_occupancy()[grid.world_to_cell(*wall)[::-1]] == OCCUPIED
    flipped_after = None
    for k in range(1, 30):
        grid.integrate_sonar(POSE, 2.0, MODEL)
        if grid.to_occupancy()[grid.world_to_cell(*wall)[::-1]] == FREE:
            flipped_after = k
            break
    assert flipped_after == math.ceil((3.5 - logit(0.25)) / 0.4)     # 12


def test_a_free_cell_becomes_occupied_when_an_obstacle_appears():
    grid = LogOddsGrid(GridConfig(confirm_range_m=0.0))   # the arithmetic, not the export
    for _ in range(20):
        grid.integrate_sonar(POSE, 2.0, MODEL)       # floor seen free out to 2 m
    chair = point(POSE, 1.05)
    assert value_at(grid, *chair) == grid.config.l_min
    for k in range(1, 20):
        grid.integrate_sonar(POSE, 1.0, MODEL)       # a chair at 1 m
        if grid.to_occupancy()[grid.world_to_cell(*chair)[::-1]] == OCCUPIED:
            break
    assert k <= 6                                    # (3.5 + 0.62) / 0.85 = 4.8


def test_drop_cells_stay_occupied_whatever_the_sonars_say():
    grid = LogOddsGrid()
    drop = point(POSE, 0.6)
    n = grid.mark_drop(*drop, radius_m=0.05)
    assert n >= 3
    before = grid.log_odds.copy()
    for _ in range(40):
        grid.integrate_sonar(POSE, 3.0, MODEL)       # sonars look over the stair edge
    assert value_at(grid, *drop) == grid.config.l_max
    assert np.all(grid.log_odds[grid.drops] == grid.config.l_max)
    assert np.all(grid.to_occupancy()[grid.drops] == OCCUPIED)
    assert np.all(before[grid.drops] == grid.config.l_max)
    assert grid.mark_drop(0.0, 0.0) == 1             # radius 0: the cell of the point


# ----------------------------------------------------------------------------- the window

@pytest.mark.parametrize('pose, z', [((0.3, 0.1, 0.0), 1.2), ((-1.0, 0.5, 2.4), 3.9),
                                     ((0.0, 0.0, -1.57), math.inf), ((1.0, 1.0, 0.8), 0.05)])
def test_a_reading_only_touches_cells_in_its_cone(pose, z):
    grid = LogOddsGrid()
    rng = np.random.default_rng(1)
    for _ in range(20):                              # some history so nothing is trivial
        grid.integrate_sonar((rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-3, 3)),
                             rng.uniform(0.2, 3.0), MODEL)
    grid.ensure_contains(*MODEL.footprint_bbox(pose, z))     # compare like with like
    shape = grid.shape
    before = grid.log_odds.copy()
    rows, cols = grid.integrate_sonar(pose, z, MODEL)
    assert grid.shape == shape
    changed = grid.log_odds != before
    assert changed.any()
    outside = np.ones(shape, dtype=bool)
    outside[rows, cols] = False
    assert not changed[outside].any()                # nothing outside the window
    iy, ix = np.nonzero(changed)
    x, y = grid.cell_to_world(ix, iy)
    r = np.hypot(x - pose[0], y - pose[1])
    phi = np.angle(np.exp(1j * (np.arctan2(y - pose[1], x - pose[0]) - pose[2])))
    assert np.all(np.abs(phi) <= 0.2618 + 1e-9)      # ... and nothing outside the cone
    assert np.all(r <= MODEL.reach(z) + 1e-9)
    x0, y0, x1, y1 = MODEL.footprint_bbox(pose, z)
    assert (rows.stop - rows.start) * (cols.stop - cols.start) <= (
        (x1 - x0) / 0.05 + 2) * ((y1 - y0) / 0.05 + 2)


def test_growth_keeps_earlier_cells_at_the_same_world_coordinates():
    grid = LogOddsGrid(GridConfig(initial_width_m=2.0, initial_height_m=2.0,
                                  growth_chunk_m=1.0))
    assert grid.shape == (40, 40)
    grid.integrate_sonar((0.0, 0.0, 0.5), 0.6, MODEL)
    iy, ix = np.nonzero(grid.observed)
    xs, ys = grid.cell_to_world(ix, iy)
    values = grid.log_odds[iy, ix].copy()
    origin = grid.origin
    grid.integrate_sonar((0.5, -0.5, -2.5), 3.0, MODEL)   # leaves at -x and -y
    grid.integrate_sonar((0.8, 0.8, 0.0), 0.5, MODEL)     # leaves at +x by a little
    ny, nx = grid.shape
    assert nx >= 40 + 20 + 20 and ny >= 40 + 20          # at least a chunk per side
    # The origin moved by whole cells to the lower left ...
    shift = np.subtract(origin, grid.origin) / 0.05
    np.testing.assert_allclose(shift, np.round(shift), atol=1e-9)
    assert np.all(shift > 0)
    # ... and the cells seen before the growth are where they were.
    ix2, iy2 = grid.world_to_cell(xs, ys)
    np.testing.assert_allclose(grid.cell_to_world(ix2, iy2), (xs, ys), atol=1e-9)
    untouched = ~((xs > -3) & (ys < 0.3)) & (xs < 0.7)    # away from the later cones
    np.testing.assert_array_equal(grid.log_odds[iy2, ix2][untouched], values[untouched])
    assert grid.cell_shift == tuple(int(v) for v in np.round(shift))


def test_growth_refuses_a_diverged_pose():
    grid = LogOddsGrid()
    with pytest.raises(MappingError, match='max_extent_m'):
        grid.integrate_sonar((1e4, 0.0, 0.0), 1.0, MODEL)
    with pytest.raises(MappingError, match='sensor_pose'):
        grid.integrate_sonar((math.inf, 0.0, 0.0), 1.0, MODEL)
    assert grid.shape == (160, 160)


# ----------------------------------------------------------------------------- export

def test_to_occupancy_values():
    grid = LogOddsGrid(GridConfig(initial_width_m=0.25, initial_height_m=0.05),
                       origin_xy=(0.0, 0.0))
    grid._l[0, :] = [logit(0.9), logit(0.65), logit(0.5), logit(0.25), logit(0.1)]
    grid._observed[0, :4] = True
    grid._confirmed[0, :4] = True
    out = grid.to_occupancy()
    assert out.dtype == np.int8
    np.testing.assert_array_equal(out, [[OCCUPIED, OCCUPIED, 50, FREE, UNKNOWN]])
    np.testing.assert_allclose(grid.probabilities(), [[0.9, 0.65, 0.5, 0.25, 0.1]])


def test_fresh_grid_is_all_unknown_and_observed_cells_are_not():
    grid = LogOddsGrid()
    assert np.all(grid.to_occupancy() == UNKNOWN)
    grid.integrate_sonar(POSE, 1.0, MODEL)
    occ = grid.to_occupancy()
    assert occ[grid.world_to_cell(*point(POSE, 0.5))[::-1]] in range(50)
    assert np.count_nonzero(occ != UNKNOWN) == np.count_nonzero(grid.observed)


def test_from_occupancy_round_trips_the_export():
    rng = np.random.default_rng(3)
    occ = rng.choice(np.array([-1, 0, 100, 26, 40, 50, 64], dtype=np.int8), size=(30, 50))
    grid = LogOddsGrid.from_occupancy(occ, 0.1, (2.0, -1.0))
    assert grid.shape == (30, 50) and grid.origin == (2.0, -1.0) and grid.resolution == 0.1
    np.testing.assert_array_equal(grid.to_occupancy(), occ)
    snapped = LogOddsGrid.from_occupancy(np.array([[10, 70, 99]], dtype=np.int8), 0.05,
                                         (0.0, 0.0)).to_occupancy()
    np.testing.assert_array_equal(snapped, [[FREE, OCCUPIED, OCCUPIED]])   # thresholds
    with pytest.raises(MappingError, match='-1 or 0..100'):
        LogOddsGrid.from_occupancy(np.array([[101]]), 0.05, (0.0, 0.0))
    with pytest.raises(MappingError, match='integer'):
        LogOddsGrid.from_occupancy(np.array([[0.5]]), 0.05, (0.0, 0.0))
    assert np.all(expit(grid.log_odds[occ == 100]) >= 0.65)


