"""Inverse sonar model: eq 3.47 (range profile), eqs 3.49-3.51 (angle weight), the
no-echo and too-close readings, the consensus sharing, and the cone's bounding box.
Expected values are computed by hand from the equations, not by the code under test."""
import math

import numpy as np
import pytest
from robovac_mapping.errors import MappingError
from robovac_mapping.inverse_sonar_model import SonarInverseModel, SonarModelConfig

# Round probabilities so the hand computations stay readable:
# p_HIGH = 0.8, p_LOW = 0.3, p0 = 0.5, d1 = 0.1, d2 = 0.2, d3 = 0.4, sigma = 0.1.
HAND = SonarModelConfig(l_occ=math.log(0.8 / 0.2), l_free=math.log(0.3 / 0.7),
                        d1_m=0.1, d2_m=0.2, d3_m=0.4, angle_sigma_rad=0.1,
                        no_echo_range_m=1.0, no_echo_weight=0.5, consensus=False, shadow_prob=0.0,
                        grazing_free_weight=1.0)


def logit(p):
    return math.log(p / (1.0 - p))


def cell_at(pose, r, phi):
    """World point at range r and angle phi off the axis of a sonar at pose."""
    x, y, yaw = pose
    return np.array([x + r * math.cos(yaw + phi), y + r * math.sin(yaw + phi)])


# ----------------------------------------------------------------------------- config

@pytest.mark.parametrize('field, value', [
    ('fov_rad', 0.0), ('fov_rad', math.pi), ('max_range_m', math.inf), ('d1_m', 0.0),
    ('d1_m', 0.3), ('d3_m', 0.05), ('l_occ', -0.1), ('l_free', 0.2), ('l_occ', math.nan),
    ('prior_prob', 1.0), ('angle_sigma_rad', -0.1), ('no_echo_weight', 1.5),
    ('no_echo_range_m', 5.0), ('min_range_m', 4.0), ('consensus', 1),
    ('grazing_angle_rad', 0.0), ('grazing_angle_rad', 1.4), ('mirror_angle_rad', 1.6),
    ('grazing_free_weight', 1.5),
    ('grazing_free_weight', -0.1), ('grazing_window_m', 0.0), ('grazing_window_m', math.nan),
    ('grazing_min_mass', -0.1), ('grazing_min_mass', math.inf),
])
def test_config_rejects_bad_values_naming_them(field, value):
    with pytest.raises(MappingError, match=field.split('_')[0]):
        SonarModelConfig(**{field: value})


def test_defaults_are_the_hc_sr04_of_interfaces_md():
    c = SonarModelConfig()
    assert (c.fov_rad, c.min_range_m, c.max_range_m) == (0.5236, 0.02, 4.0)
    assert c.consensus is True
    assert 0.0 < c.no_echo_weight < 0.5          # a grazing wall returns nothing too


# ----------------------------------------------------------------------------- eq 3.47

@pytest.mark.parametrize('r, p', [
    (0.0, 0.3), (1.0, 0.3), (1.9, 0.3),                  # free up to z - d1
    (1.95, 0.3 + 0.5 * 0.05 / 0.2),                      # rise across z +- d1
    (2.0, 0.55), (2.05, 0.3 + 0.5 * 0.15 / 0.2),
    (2.1, 0.8), (2.15, 0.8), (2.2, 0.8),                 # occupied up to z + d2
    (2.3, 0.8 - 0.3 * 0.1 / 0.2), (2.35, 0.8 - 0.3 * 0.15 / 0.2),   # back to p0 at z + d3
    (2.4, 0.5), (3.0, 0.5),                              # no information beyond
])
def test_range_profile_is_eq_3_47(r, p):
    model = SonarInverseModel(HAND)
    assert model.range_probability(r, 2.0) == pytest.approx(p, abs=1e-12)
    assert model.range_profile(r, 2.0) == pytest.approx(logit(p), abs=1e-9)


def test_range_profile_is_continuous_and_vectorised():
    model = SonarInverseModel(HAND)
    r = np.linspace(0.0, 3.0, 3001)
    prof = model.range_profile(r, 2.0)
    assert prof.shape == r.shape
    assert np.max(np.abs(np.diff(prof))) < 0.02          # no jumps at the breakpoints
    assert prof.max() == pytest.approx(math.log(4.0))    # l_occ at the plateau


def test_default_profile_endpoints_are_l_free_l_occ_and_zero():
    c = SonarModelConfig()
    model = SonarInverseModel(c)
    assert model.range_profile(0.5, 1.0) == pytest.approx(c.l_free)
    assert model.range_profile(1.0 + c.d1_m, 1.0) == pytest.approx(c.l_occ)
    assert model.range_profile(1.0 + c.d2_m, 1.0) == pytest.approx(c.l_occ)
    assert model.range_profile(1.0 + c.d3_m, 1.0) == 0.0
    assert model.range_profile(2.0, 1.0) == 0.0


# ----------------------------------------------------------------------------- eqs 3.49-3.51

@pytest.mark.parametrize('phi, s', [
    (0.0, 1.0), (0.1, math.exp(-0.5)), (-0.1, math.exp(-0.5)), (0.2, math.exp(-2.0)),
    (-0.25, math.exp(-3.125)), (0.2618, math.exp(-0.5 * 2.618 ** 2)),
    (0.27, 0.0), (-0.3, 0.0), (math.pi, 0.0),            # outside the 30 deg cone
])
def test_angle_weight_is_the_gaussian_of_eq_3_50_and_zero_outside_the_cone(phi, s):
    assert SonarInverseModel(HAND).angle_weight(phi) == pytest.approx(s, abs=1e-12)


def test_increments_combine_range_and_angle_as_eq_3_51():
    model = SonarInverseModel(HAND)
    pose = (1.0, -2.0, 0.7)
    cells = np.array([cell_at(pose, 2.15, 0.1),         # plateau, one sigma off the axis
                      cell_at(pose, 1.0, -0.2),          # free part, two sigma off
                      cell_at(pose, 2.15, 0.0),          # on the axis
                      cell_at(pose, 2.15, 0.4),          # outside the cone
                      cell_at(pose, 3.0, 0.0)])          # behind the obstacle
    h = model.increments(cells, pose, 2.0)
    s1, s2 = math.exp(-0.5), math.exp(-2.0)
    expected = [logit(0.5 + s1 * (0.8 - 0.5)), logit(0.5 + s2 * (0.3 - 0.5)),
                logit(0.8), 0.0, 0.0]
    np.testing.assert_allclose(h, expected, atol=1e-9)


def test_raw_mode_ignores_the_map():
    model = SonarInverseModel(HAND)                      # consensus off
    pose = (0.0, 0.0, 0.0)
    cells = np.stack(np.meshgrid(np.arange(0, 3, 0.05), np.arange(-1, 1, 0.05)), axis=-1)
    prob = np.random.default_rng(0).uniform(0.01, 0.99, cells.shape[:-1])
    np.testing.assert_array_equal(model.increments(cells, pose, 2.0),
                                  model.increments(cells, pose, 2.0, prob))


# ----------------------------------------------------------------------------- odd readings

@pytest.mark.parametrize('z', [math.inf, 4.0, 7.5])
def test_no_echo_clears_weakly_out_to_no_echo_range_and_never_occupies(z):
    model = SonarInverseModel(HAND)
    r = np.linspace(0.0, 4.0, 401)
    p = model.range_probability(r, z)
    weak = 0.5 + 0.5 * (0.3 - 0.5)                       # no_echo_weight = 0.5
    np.testing.assert_allclose(p[r <= 1.0], weak)
    np.testing.assert_allclose(p[r > 1.0], 0.5)
    assert model.reach(z) == 1.0


def test_no_echo_weight_zero_disables_no_echo_readings():
    model = SonarInverseModel(SonarModelConfig(no_echo_weight=0.0))
    assert model.footprint_bbox((0.0, 0.0, 0.0), math.inf) is None
    cells = np.array([[0.5, 0.0], [1.0, 0.05]])
    np.testing.assert_array_equal(model.increments(cells, (0.0, 0.0, 0.0), math.inf), 0.0)


@pytest.mark.parametrize('z', [-math.inf, 0.0, 0.01])
def test_too_close_reads_as_an_echo_at_min_range(z):
    model = SonarInverseModel()
    assert model.classify(z) == (True, 0.02)
    cell = cell_at((0.0, 0.0, 0.0), 0.06, 0.0)
    assert model.increments(cell[None], (0.0, 0.0, 0.0), z)[0] > 0.5   # occupied, close


def test_nan_reading_and_bad_pose_raise():
    model = SonarInverseModel()
    with pytest.raises(MappingError, match='NaN'):
        model.increments(np.zeros((1, 2)), (0.0, 0.0, 0.0), math.nan)
    with pytest.raises(MappingError, match='sensor_pose'):
        model.increments(np.zeros((1, 2)), (0.0, math.nan, 0.0), 1.0)
    with pytest.raises(MappingError, match='cell_centres_xy'):
        model.increments(np.zeros((3, 3)), (0.0, 0.0, 0.0), 1.0)


# ----------------------------------------------------------------------------- consensus

def _fan(pose, z, n=41):
    """Cells on a dense fan around the arc at range z (plateau) plus some free cells."""
    phis = np.linspace(-0.25, 0.25, n)
    arc = np.array([cell_at(pose, z + 0.07, p) for p in phis])
    free = np.array([cell_at(pose, z / 2.0, p) for p in phis])
    return np.concatenate([arc, free]), phis


def test_consensus_on_an_unknown_map_is_the_raw_model():
    pose = (0.3, 0.2, -1.0)
    cells, _ = _fan(pose, 1.5)
    raw = SonarInverseModel(SonarModelConfig(consensus=False, shadow_prob=0.0)).increments(cells, pose, 1.5)
    cons = SonarInverseModel(SonarModelConfig(consensus=True))
    np.testing.assert_allclose(cons.increments(cells, pose, 1.5, np.full(len(cells), 0.5)),
                               raw, atol=1e-12)
    np.testing.assert_array_equal(cons.increments(cells, pose, 1.5), raw)   # no map given


def test_consensus_moves_the_echo_off_cells_known_free_and_keeps_the_mass():
    pose = (0.0, 0.0, 0.0)
    cells, phis = _fan(pose, 1.5)
    n = len(phis)
    raw = SonarInverseModel(SonarModelConfig(consensus=False, shadow_prob=0.0)).increments(cells, pose, 1.5)
    # The left half of the arc was seen through by earlier readings (p = 0.03), the
    # right half is unknown; the free cells are unknown.
    prob = np.full(len(cells), 0.5)
    seen_free = np.zeros(len(cells), dtype=bool)
    seen_free[:n][phis > 0.0] = True
    prob[seen_free] = 0.03
    h = SonarInverseModel().increments(cells, pose, 1.5, prob)
    arc = raw > 0.0
    assert h[arc].sum() == pytest.approx(raw[arc].sum(), rel=1e-12)      # mass kept
    # Odds 0.03 / 0.97 against 1, times about 2 (half the arc left to share): ~6 %.
    assert np.all(h[seen_free] < 0.1 * raw[seen_free] + 1e-12)           # known free: ~0
    unknown_arc = arc & ~seen_free & (raw > 0.01)
    assert np.all(h[unknown_arc] > 1.5 * raw[unknown_arc])               # took the echo
    np.testing.assert_array_equal(h[~arc], raw[~arc])                    # free part as raw


def test_consensus_gives_a_known_wall_on_the_rim_the_echo():
    """An oblique wall echoes from the cone's rim: a wall cell already believed occupied
    there takes most of the arc's evidence; phantom cells on the axis that earlier
    readings saw as free get little."""
    pose = (0.0, 0.0, 0.0)
    cells, phis = _fan(pose, 1.5)
    n = len(phis)
    prob = np.full(len(cells), 0.03)                     # the arc and floor seen free ...
    rim = np.zeros(len(cells), dtype=bool)
    rim[:n][phis < -0.22] = True
    prob[rim] = 0.97                                     # ... but for the wall at the rim
    raw = SonarInverseModel(SonarModelConfig(consensus=False, shadow_prob=0.0)).increments(cells, pose, 1.5)
    h = SonarInverseModel().increments(cells, pose, 1.5, prob)
    axis = np.zeros(len(cells), dtype=bool)
    axis[:n][np.abs(phis) < 0.05] = True
    assert h[rim].sum() > 0.8 * raw[raw > 0].sum()
    assert np.all(h[axis] < 0.15 * raw[axis])


# ----------------------------------------------------------------------------- the window

@pytest.mark.parametrize('yaw', np.linspace(-math.pi, math.pi, 13))
@pytest.mark.parametrize('z', [0.3, 2.0, math.inf])
def test_footprint_bbox_holds_every_cell_the_reading_informs(yaw, z):
    model = SonarInverseModel()
    pose = (0.4, -0.3, yaw)
    xs = np.arange(-4.5, 5.0, 0.02)
    cells = np.stack(np.meshgrid(xs, xs), axis=-1)
    h = model.increments(cells, pose, z)
    informed = cells[h != 0.0]
    x0, y0, x1, y1 = model.footprint_bbox(pose, z)
    assert len(informed) > 0
    assert np.all((informed[:, 0] >= x0 - 1e-9) & (informed[:, 0] <= x1 + 1e-9))
    assert np.all((informed[:, 1] >= y0 - 1e-9) & (informed[:, 1] <= y1 + 1e-9))
    # ... and is tight: the informed cells reach within 3 cm of every side.
    assert informed[:, 0].min() - x0 < 0.03 and x1 - informed[:, 0].max() < 0.03
    assert informed[:, 1].min() - y0 < 0.03 and y1 - informed[:, 1].max() < 0.03


def test_a_long_multipath_reading_clears_nothing_behind_a_known_wall():
    """shadow_prob: what lies behind a cell the map is sure of was not seen; a reading
    that comes back longer than that wall (a multipath bounce) clears only up to it."""
    xs = np.arange(0.05, 3.0, 0.05)
    cells = np.stack([xs, np.zeros_like(xs)], axis=-1)       # along the cone's axis
    prob = np.full(xs.shape, 0.5)
    wall = np.abs(xs - 1.0) < 0.03
    prob[wall] = 0.97                                        # a wall the map knows at 1 m
    pose = (0.0, 0.0, 0.0)
    shadowed = SonarInverseModel(SonarModelConfig()).increments(cells, pose, 2.5, prob)
    plain = SonarInverseModel(SonarModelConfig(shadow_prob=0.0)).increments(cells, pose, 2.5,
                                                                           prob)
    l0 = 0.0
    behind = (xs > 1.1) & (xs < 2.4)
    assert np.all(plain[behind] < l0)                      # without it: cleared past the wall
    assert np.all(shadowed[behind] == l0)                  # with it: nothing behind the wall
    assert np.allclose(shadowed[xs < 0.95], plain[xs < 0.95])   # in front: unchanged
    echo = np.abs(xs - 2.5) < 0.03                         # occupied evidence still lands
    assert np.all(shadowed[echo] > l0)


# ----------------------------------------------------------------------------- grazing walls

def _window(x0, x1, y0, y1, res=0.05):
    """Cell centres of a grid window as log_odds_grid passes them: rows along y."""
    xs = np.arange(x0, x1 + 1e-9, res)
    ys = np.arange(y0, y1 + 1e-9, res)
    out = np.empty((ys.size, xs.size, 2))
    out[..., 0], out[..., 1] = xs[None, :], ys[:, None]
    return out


def _increments(config, cells, pose, z, prob):
    return SonarInverseModel(config).increments(cells, pose, z, prob)


ON, OFF = SonarModelConfig(shadow_prob=0.0), SonarModelConfig(shadow_prob=0.0,
                                                               grazing_free_weight=1.0)


def test_a_believed_wall_met_at_a_grazing_angle_keeps_its_belief():
    """A wall beside the sonar's axis meets every ray of the cone beyond 75 degrees of
    its normal: a sonar sliding along it hears nothing from it, so a long echo from
    ahead does not show the wall is absent, and its free evidence there is dropped.
    Between 60 and 74.5 degrees it is scaled by grazing_free_weight. The floor between
    the sonar and the wall clears as before."""
    cells = _window(0.0, 3.0, -0.5, 0.5)
    wall = np.abs(cells[..., 1] - 0.3) < 0.03                  # y = 0.3, along the axis
    prob = np.where(wall, 0.6, 0.5)
    pose, z = (0.0, 0.0, 0.0), 2.6
    on, off = (_increments(c, cells, pose, z, prob) for c in (ON, OFF))
    in_cone = wall & (off < 0.0)
    assert in_cone.sum() >= 10                                   # the cone clears the wall
    # ... all of it beyond 75 degrees of incidence (a mirror): nothing is left
    assert np.all(on[in_cone] == 0.0)
    # between 60 and 74.5 degrees, a tenth: a sonar looking 70 degrees off the wall
    pose = (0.0, 0.0, math.radians(20.0))
    on, off = (_increments(c, cells, pose, z, prob) for c in (ON, OFF))
    cos_incidence = np.abs(np.sin(np.arctan2(cells[..., 1], cells[..., 0])))
    band = wall & (off < 0.0) & (cos_incidence < math.cos(ON.grazing_angle_rad)) \
        & (cos_incidence > math.cos(ON.mirror_angle_rad) + 0.01)
    assert band.sum() >= 3
    assert np.allclose(on[band], ON.grazing_free_weight * off[band])
    floor = ~wall
    assert np.array_equal(on[floor], off[floor])


def test_a_believed_wall_facing_the_sonar_clears_as_before():
    """The same wall across the axis (a passage the map closed, looked through head-on):
    the rays meet it within 15 degrees of its normal, so an echo from beyond it shows
    the gap, and its free evidence is eqs 3.47-3.51's."""
    cells = _window(0.0, 3.0, -0.5, 0.5)
    wall = np.abs(cells[..., 0] - 1.0) < 0.03                  # x = 1, across the axis
    prob = np.where(wall, 0.6, 0.5)
    pose, z = (0.0, 0.0, 0.0), 2.6
    on, off = (_increments(c, cells, pose, z, prob) for c in (ON, OFF))
    assert np.any(wall & (off < 0.0))
    assert np.array_equal(on, off)


def test_a_stray_pair_of_weakly_believed_cells_is_no_wall_and_clears_as_before():
    """Two cells 15 cm apart, at 0.67 and 0.55, lie on a line, but hold less belief
    than a wall's stretch (grazing_min_mass): the long echo of a cone looking through
    a passage past them clears them. In a bench-motion run (motion_passages seed 0,
    8fffce4) such a pair in the passage's exit, kept by the grazing rule, held the
    robot in its mouth for 70 s. A line of seven cells at 0.7 is a wall's stretch and
    keeps its belief, its end cells too (four of its cells within the window)."""
    cells = _window(0.0, 3.0, -0.5, 0.5)
    pose, z = (0.0, 0.3, math.radians(-8.0)), 2.6
    row = np.abs(cells[..., 1] - 0.3) < 0.03
    pair = row & ((np.abs(cells[..., 0] - 1.0) < 0.03) | (np.abs(cells[..., 0] - 1.15) < 0.03))
    prob = np.where(pair & (cells[..., 0] < 1.1), 0.67, np.where(pair, 0.55, 0.5))
    no_mass = SonarModelConfig(shadow_prob=0.0, grazing_min_mass=0.0)
    on, off, plain = (_increments(c, cells, pose, z, prob) for c in (ON, OFF, no_mass))
    assert np.all(off[pair] < 0.0)                               # the cone covers both
    assert np.array_equal(on, off)
    assert np.all(plain[pair] > off[pair])                       # without the mass: kept
    wall = row & (np.abs(cells[..., 0] - 1.0) < 0.16)
    prob = np.where(wall, 0.7, 0.5)
    on, off = (_increments(c, cells, pose, z, prob) for c in (ON, OFF))
    assert np.all(on[wall & (off < 0.0)] > off[wall & (off < 0.0)])


def test_a_believed_pillar_is_no_line_and_clears_as_before():
    """A round blob of belief has no direction to be grazed along."""
    cells = _window(0.0, 3.0, -0.5, 0.5)
    blob = np.hypot(cells[..., 0] - 1.5, cells[..., 1] - 0.25) < 0.08
    prob = np.where(blob, 0.6, 0.5)
    pose, z = (0.0, 0.0, 0.0), 2.6
    on, off = (_increments(c, cells, pose, z, prob) for c in (ON, OFF))
    assert np.any(blob & (off < 0.0))
    assert np.array_equal(on, off)
