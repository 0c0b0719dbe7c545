"""PoseSync: every reading gets the pose of its own stamp, however late the pose comes."""
import math

import pytest
from robovac_mapping.errors import MappingError
from robovac_mapping.pose_sync import PoseSync, PoseSyncConfig, interpolate


def test_a_reading_waits_for_the_pose_of_its_tick_and_gets_it_interpolated():
    sync = PoseSync()
    assert sync.add_pose(1.00, (0.0, 0.0, 0.0)) == []
    # the UKF's pose of 1.10 comes after the sonar reading of 1.05 (it is computed from it)
    assert sync.add_reading(1.05, 'sonar') == []
    assert sync.waiting == 1
    ready = sync.add_pose(1.10, (0.10, 0.02, 0.20))
    assert len(ready) == 1
    reading, pose = ready[0]
    assert reading == 'sonar'
    assert pose == pytest.approx((0.05, 0.01, 0.10))
    assert sync.waiting == 0
    assert sync.counts['matched'] == 1


def test_the_latest_pose_would_be_a_turn_late():
    """Turning on the spot at 2 rad/s with the pose 0.15 s late: the latest pose points
    0.3 rad off, the pose at the stamp does not."""
    sync = PoseSync()
    for k in range(4):
        sync.add_pose(0.05 * k, (0.0, 0.0, 2.0 * 0.05 * k))
    latest = (0.0, 0.0, 0.3)
    assert sync.add_reading(0.30, 'cone') == []          # its own pose is not in yet
    ready = []
    for k in range(4, 8):
        ready += sync.add_pose(0.05 * k, (0.0, 0.0, 2.0 * 0.05 * k))
    (_, pose), = ready
    assert pose[2] == pytest.approx(0.6)
    assert abs(pose[2] - latest[2]) == pytest.approx(0.3)


def test_a_reading_whose_pose_is_already_in_is_released_at_once():
    sync = PoseSync()
    sync.add_pose(0.0, (0.0, 0.0, 0.0))
    sync.add_pose(0.2, (0.2, 0.0, 0.0))
    (reading, pose), = sync.add_reading(0.05, 'cliff')
    assert reading == 'cliff' and pose == pytest.approx((0.05, 0.0, 0.0))
    (_, pose), = sync.add_reading(0.2, 'exact')
    assert pose == (0.2, 0.0, 0.0)


def test_heading_is_interpolated_along_the_shorter_arc():
    pose = interpolate(0.5, 0.0, (0.0, 0.0, math.pi - 0.1), 1.0, (0.0, 0.0, -math.pi + 0.1))
    assert abs(math.remainder(pose[2] - math.pi, math.tau)) == pytest.approx(0.0, abs=1e-12)


def test_readings_are_released_in_arrival_order():
    sync = PoseSync()
    sync.add_pose(0.0, (0.0, 0.0, 0.0))
    for name, t in (('centre', 0.10), ('right', 0.05), ('left', 0.10)):
        assert sync.add_reading(t, name) == []
    assert [r for r, _ in sync.add_pose(0.1, (1.0, 0.0, 0.0))] == ['centre', 'right', 'left']


def test_a_reading_older_than_every_kept_pose_is_dropped_as_stale():
    sync = PoseSync(PoseSyncConfig(history_s=0.5))
    for k in range(30):
        sync.add_pose(0.05 * k, (0.0, 0.0, 0.0))
    assert sync.add_reading(0.1, 'old') == []
    assert sync.counts['stale'] == 1 and sync.waiting == 0


def test_readings_too_far_ahead_of_the_newest_pose_are_dropped():
    sync = PoseSync(PoseSyncConfig(max_wait_s=0.45))
    sync.add_pose(0.0, (0.0, 0.0, 0.0))
    for k in range(1, 8):                   # readings go on, the UKF has stopped
        sync.add_reading(0.1 * k, f'r{k}')
    assert sync.counts['unmatched'] == 3    # 0.5, 0.6 and 0.7: more than 0.45 s ahead
    assert sync.waiting == 4
    ready = sync.add_pose(0.75, (0.75, 0.0, 0.0))
    assert [r for r, _ in ready] == ['r1', 'r2', 'r3', 'r4']


def test_a_reading_stamped_far_in_the_future_holds_up_nothing():
    sync = PoseSync()
    sync.add_pose(1.0, (0.0, 0.0, 0.0))
    assert sync.add_reading(1e9, 'wrong clock') == []
    assert sync.counts['unmatched'] == 1 and sync.waiting == 0
    assert sync.add_reading(1.05, 'next') == []
    (reading, _), = sync.add_pose(1.1, (0.1, 0.0, 0.0))
    assert reading == 'next'


def test_nothing_is_kept_before_the_first_pose():
    sync = PoseSync()
    assert sync.add_reading(0.0, 'early') == []
    assert sync.waiting == 0 and sync.counts['unmatched'] == 1


def test_a_pose_out_of_order_is_ignored():
    sync = PoseSync()
    sync.add_pose(1.0, (1.0, 0.0, 0.0))
    assert sync.add_pose(0.9, (9.0, 9.0, 9.0)) == []
    assert sync.counts['pose_out_of_order'] == 1
    (_, pose), = sync.add_reading(1.0, 'r')
    assert pose == (1.0, 0.0, 0.0)


@pytest.mark.parametrize('bad', [{'history_s': 0}, {'max_wait_s': -1.0},
                                 {'history_s': math.nan}, {'max_wait_s': True}])
def test_bad_config_names_the_field(bad):
    with pytest.raises(MappingError, match=next(iter(bad))):
        PoseSyncConfig(**bad)
