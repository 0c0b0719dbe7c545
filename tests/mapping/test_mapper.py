"""OccupancyMapper (the node's and the benchmark's pipeline) and the message
conversions, without rclpy.init."""
import math

import numpy as np
import pytest

from robovac_mapping.errors import MappingError
from robovac_mapping.inverse_sonar_model import SonarModelConfig
from robovac_mapping.log_odds_grid import OCCUPIED, UNKNOWN
from robovac_mapping.mapper import MapperConfig, OccupancyMapper, compose


def _at(m, occupancy, x, y):
    ix, iy = m.grid.world_to_cell(x, y)
    return occupancy[iy, ix]


def test_compose_places_a_mount_at_a_pose():
    x, y, yaw = compose((1.0, 2.0, math.pi / 2), (0.15, 0.0, math.radians(40)))
    assert (x, y) == pytest.approx((1.0, 2.15)) and yaw == pytest.approx(math.pi / 2 + 0.6981, 1e-3)


def test_a_drop_needs_two_readings_in_a_row_and_stays():
    m = OccupancyMapper()
    pose = (0.0, 0.0, 0.0)
    assert not m.on_cliff('left', math.inf, pose)        # one dropout is not a drop
    assert not m.on_cliff('left', 0.03, pose)            # the floor again: run restarts
    assert not m.on_cliff('left', math.inf, pose)
    assert m.on_cliff('left', math.inf, pose)
    assert _at(m, m.occupancy(), 0.11, 0.1175) == OCCUPIED
    for _ in range(50):                                  # sonar free evidence cannot clear it
        m.on_sonar('center', 2.0, (-0.3, 0.1175, 0.0))
    assert _at(m, m.occupancy(), 0.11, 0.1175) == OCCUPIED


def test_both_sensors_over_a_drop_mark_the_edge_between_them():
    m = OccupancyMapper()
    pose = (0.0, 0.0, 0.0)
    for _ in range(2):
        m.on_cliff('left', math.inf, pose)
    occ = m.occupancy()
    assert _at(m, occ, 0.11, 0.1175) == OCCUPIED and _at(m, occ, 0.11, 0.0) != OCCUPIED
    for _ in range(2):                                   # the right one too: the front rim
        m.on_cliff('right', math.inf, pose)              # between them is over the drop
    occ = m.occupancy()
    for y in np.linspace(-0.1175, 0.1175, 11):
        assert _at(m, occ, 0.11, y) == OCCUPIED, y
    assert _at(m, occ, -0.05, 0.0) != OCCUPIED           # not the floor under the robot


def test_one_sensor_over_a_drop_marks_its_corner_only():
    m = OccupancyMapper()
    m.on_cliff('right', math.inf, (0.0, 0.0, 0.0))
    m.on_cliff('right', 0.03, (0.0, 0.0, 0.0))           # a dropout, then the floor
    for _ in range(2):
        m.on_cliff('left', math.inf, (0.0, 0.0, 0.0))
    occ = m.occupancy()
    assert _at(m, occ, 0.11, 0.1175) == OCCUPIED
    assert _at(m, occ, 0.11, 0.0) != OCCUPIED and _at(m, occ, 0.11, -0.1175) != OCCUPIED


def test_unknown_sensors_and_bad_values_are_ignored_and_counted():
    m = OccupancyMapper()
    before = m.occupancy().copy()
    assert not m.on_sonar('rear', 1.0, (0.0, 0.0, 0.0))
    assert not m.on_sonar('center', math.nan, (0.0, 0.0, 0.0))
    assert not m.on_sonar('center', 1.0, (math.nan, 0.0, 0.0))
    m.on_pose((math.inf, 0.0, 0.0), True)
    assert np.array_equal(m.occupancy(), before)
    assert m.counts['sonar_ignored'] == 3 and m.counts['bad_pose'] == 1


def test_a_wall_ahead_is_mapped_and_the_brush_sweeps_only_with_the_vacuum_on():
    m = OccupancyMapper()
    for k in range(40):                   # from 1.5 m to 0.72 m: a near echo confirms it
        m.on_pose((0.02 * k, 0.0, 0.0), vacuum_on=k >= 15)
        m.on_sonar('center', 1.5 - 0.02 * k, (0.02 * k, 0.0, 0.0))
    occ = m.occupancy()
    assert _at(m, occ, 1.66, 0.0) == OCCUPIED              # sonar at x + 0.15 sees 1.5 m
    assert 0 <= _at(m, occ, 0.9, 0.0) <= 25               # free in front of the wall
    cov = m.coverage_occupancy()
    assert _at(m, cov, 0.45, 0.0) == 100 and _at(m, cov, 0.1, 0.0) != 100


def test_save_and_load_keep_the_map(tmp_path):
    m = OccupancyMapper()
    for k in range(20):
        m.on_sonar('center', 1.0, (0.0, 0.01 * k, 0.0))
    m.save(tmp_path / 'map')
    assert (tmp_path / 'map.yaml').exists() and (tmp_path / 'map_coverage.pgm').exists()
    again = OccupancyMapper()
    again.load(tmp_path / 'map.yaml')
    a, b = m.occupancy(), again.occupancy()
    assert a.shape == b.shape and np.array_equal(a == UNKNOWN, b == UNKNOWN)
    # a 0..100 file keeps p to 1 %: only a cell rounded onto a threshold changes class
    assert np.count_nonzero(a != b) <= 0.01 * np.count_nonzero(a != UNKNOWN)


def test_bad_configuration_names_the_fault():
    with pytest.raises(MappingError, match='cliff_confirm_readings'):
        MapperConfig(cliff_confirm_readings=0)
    with pytest.raises(MappingError, match="sonar mount 'left'"):
        MapperConfig(sonar_mounts={'left': (0.1, math.nan, 0.0)})


def test_occupancy_grid_message_round_trip():
    conversions = pytest.importorskip('robovac_mapping.conversions')
    values = np.arange(-1, 101, dtype=np.int8)[:96].reshape(8, 12)
    msg = conversions.occupancy_grid_msg(values, 0.05, (-1.0, 2.0), 12.5)
    assert (msg.info.width, msg.info.height) == (12, 8) and msg.header.frame_id == 'odom'
    assert msg.info.origin.position.x == -1.0 and msg.header.stamp.sec == 12
    assert np.array_equal(conversions.occupancy_grid_values(msg), values)
    assert conversions.sensor_name('sonar_left', 'sonar_') == 'left'
    assert conversions.sensor_name('base_link', 'sonar_') == ''


def _wall_along_x(m, y_wall=0.0, x0=0.6, x1=2.6, readings=4):
    """Map a wall along y = y_wall by looking at it head-on from 0.45 m, at every 5 cm."""
    for x in np.arange(x0, x1, 0.05):
        for _ in range(readings):
            m.on_sonar('center', 0.45 - 0.15, (float(x), y_wall - 0.45, math.pi / 2))


def _still_beside_the_wall(m, readings):
    """A sonar 0.2 m beside the wall, looking along it: the grazing pulse is mirrored
    away and only the far wall answers, at 3 m, every time."""
    for _ in range(readings):
        m.on_sonar('center', 3.0, (0.0, -0.2, 0.0))


def test_a_still_sonar_looking_along_a_wall_does_not_erase_it():
    """Readings of a sonar that has not moved repeat the same error (a grazing wall
    mirrors every ping alike): the k-th weighs 1/k, so standing 20 s beside a wall
    keeps it, where independent readings cleared it."""
    wall = [(x, 0.0) for x in np.arange(1.2, 2.55, 0.1)]
    kept = OccupancyMapper()
    _wall_along_x(kept)
    assert all(_at(kept, kept.occupancy(), x, y) == OCCUPIED for x, y in wall)
    repeats = kept.counts['sonar_repeats']
    _still_beside_the_wall(kept, 200)                      # 20 s at 10 Hz
    occ = kept.occupancy()
    assert all(_at(kept, occ, x, y) == OCCUPIED for x, y in wall)
    assert kept.counts['sonar_repeats'] - repeats == 199
    # each reading counted in full (the plain eq 3.46) and the grazing rule off: the
    # wall is gone
    plain = OccupancyMapper(MapperConfig(repeat_range_m=0.0,
                                         sonar=SonarModelConfig(grazing_free_weight=1.0)))
    _wall_along_x(plain)
    _still_beside_the_wall(plain, 200)
    occ = plain.occupancy()
    assert sum(_at(plain, occ, x, y) == OCCUPIED for x, y in wall) <= len(wall) // 2


def test_a_sonar_driving_past_a_wall_does_not_open_holes_in_it():
    """Driving 0.2 m beside a wall heard once from near (below the shadow test's 0.9),
    a sonar looking along it gets the far wall's echo at every 2 cm (each a new
    reading): the cone meets the wall beyond 75 degrees of its normal, where it
    mirrors the pulse, so the grazing rule keeps it; without the rule the pass clears
    every cell the cone slides over."""
    wall = [(x, 0.0) for x in np.arange(1.2, 2.55, 0.1)]

    def drive_past(m):
        _wall_along_x(m, readings=1)
        for x in np.arange(0.0, 1.0, 0.02):
            m.on_sonar('center', 3.0 - x, (float(x), -0.2, 0.0))
        occ = m.occupancy()
        return sum(_at(m, occ, x, y) == OCCUPIED for x, y in wall)

    assert drive_past(OccupancyMapper()) == len(wall)
    assert drive_past(OccupancyMapper(MapperConfig(
        sonar=SonarModelConfig(grazing_free_weight=1.0)))) == 0


def test_a_still_sonar_still_opens_a_gap_and_a_moving_one_is_no_repeat():
    m = OccupancyMapper()
    # a "gap" filled by phantom arcs: occupied on the axis at 1.0 m (near enough to be
    # confirmed)
    for _ in range(6):
        m.on_sonar('center', 1.0 - 0.25, (0.1, 0.0, 0.0))
    assert _at(m, m.occupancy(), 1.0, 0.0) == OCCUPIED
    # then, standing 0.5 m before it, the sonar reads through it (2.5 m): it opens
    for _ in range(30):
        m.on_sonar('center', 2.5, (0.35, 0.0, 0.0))
    assert 0 <= _at(m, m.occupancy(), 1.0, 0.0) <= 25
    # a new range, a new place or a turn is a new reading: full weight again
    m = OccupancyMapper()
    m.on_sonar('center', 1.0, (0.0, 0.0, 0.0))
    m.on_sonar('center', 1.0, (0.0, 0.0, 0.0))
    m.on_sonar('center', 1.5, (0.0, 0.0, 0.0))             # the range changed
    m.on_sonar('center', 1.5, (0.05, 0.0, 0.0))            # moved 5 cm
    m.on_sonar('center', 1.5, (0.05, 0.0, 0.1))            # turned
    assert m.counts['sonar_repeats'] == 1
