"""The goal sequencer fixture: goal parsing, status lines, the odom frame, and a goal
sent again until the planner names it."""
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


class _Publisher:
    """Stands in for the /goal_pose publisher: a listener there, and what was sent."""

    def __init__(self):
        self.sent = []

    def get_subscription_count(self):
        return 1

    def publish(self, msg):
        self.sent.append((msg.pose.position.x, msg.pose.position.y))


def test_a_goal_is_sent_again_until_a_planner_status_names_it(context):
    """The subscription count says the planner listens before its reader has matched the
    sequencer's writer, and DDS drops what is sent in between: in a bench-motion run on a
    loaded machine four first goals were lost so and timed out, the robot standing. The
    goal goes again every resend_s of sim time until a planner status names it."""
    from nav_msgs.msg import Odometry
    from robovac_sim.nodes.conversions import time_msg
    from robovac_sim.nodes.goal_sequencer import GoalSequencer
    from rclpy.parameter import Parameter
    from std_msgs.msg import String

    node = GoalSequencer(context=context, parameter_overrides=[
        Parameter('goals', value=['1 0', '2 0']), Parameter('resend_s', value=1.0)])
    try:
        node.goal_pub = _Publisher()
        node._on_imu(None)

        def tick(t):
            msg = Odometry()
            msg.header.stamp = time_msg(t)
            msg.pose.pose.orientation.w = 1.0
            node._on_truth(msg)

        for k in range(0, 61):                  # 3 s at 20 Hz: settle 1 s, then the goal
            tick(k * 0.05)
        assert node.goal_pub.sent == [(1.0, 0.0)] * 3      # at 1 s, again at 2 s and 3 s
        node._on_planner(String(data='PLANNED goal=1.000,0.000 length=1.00 cost=1.00 '
                                     'replans=0'))
        for k in range(61, 121):
            tick(k * 0.05)
        assert node.goal_pub.sent == [(1.0, 0.0)] * 3      # named: not again
        node._on_planner(String(data='SUCCEEDED goal=1.000,0.000'))
        for k in range(121, 150):
            tick(k * 0.05)
        assert node.goal_pub.sent == [(1.0, 0.0)] * 3 + [(2.0, 0.0)]   # the next, once
        # a status about another goal is no acknowledgement of this one
        node._on_planner(String(data='PLANNED goal=1.000,0.000 length=1.00 cost=1.00 '
                                     'replans=0'))
        for k in range(150, 175):
            tick(k * 0.05)
        assert node.goal_pub.sent[-1] == (2.0, 0.0) and len(node.goal_pub.sent) == 5
    finally:
        node.destroy_node()
