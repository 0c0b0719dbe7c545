"""The goal sequencer fixture's pure parts: goal parsing, status lines, the odom frame."""
import math

import pytest
from robovac_sim.nodes.goal_sequencer import parse_goals, parse_status, to_odom


def test_goals_parse_with_spaces_or_commas_and_skip_blanks():
    assert parse_goals(['1.5 2', '', '-0.5,3.25']) == [(1.5, 2.0), (-0.5, 3.25)]


@pytest.mark.parametrize('entry', ['1.5', '1 2 3', 'a b', 'nan 1', '1 inf'])
def test_a_bad_goal_is_named(entry):
    with pytest.raises(ValueError, match=r'goals\[1\]'):
        parse_goals(['0 0', entry])


def test_status_lines_split_into_state_and_fields():
    assert parse_status('UNREACHABLE goal=1.000,-2.500 reason=no_path') == \
        ('UNREACHABLE', {'goal': '1.000,-2.500', 'reason': 'no_path'})
    assert parse_status('IDLE') == ('IDLE', {})
    assert parse_status('') == ('', {})


def test_world_goals_move_into_the_start_pose_frame():
    # Start at (1, 2) facing north: a goal 1 m north of it is 1 m straight ahead.
    x, y = to_odom((1.0, 3.0), (1.0, 2.0, math.pi / 2))
    assert (x, y) == pytest.approx((1.0, 0.0))
    x, y = to_odom((0.0, 2.0), (1.0, 2.0, math.pi / 2))      # 1 m west: to the left
    assert (x, y) == pytest.approx((0.0, 1.0))
