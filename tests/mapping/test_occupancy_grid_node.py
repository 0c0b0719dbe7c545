"""The occupancy_grid node's wiring, its callbacks called in-process: a sonar reading is
placed at the UKF's pose of its own stamp, which comes after it, not at the latest pose
that had come in before it."""
from __future__ import annotations

import math

import pytest

rclpy = pytest.importorskip('rclpy')
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from robovac_mapping.occupancy_grid_node import OccupancyGridNode
from robovac_sim.nodes.conversions import time_msg
from sensor_msgs.msg import Range


def odometry(t: float, yaw: float) -> Odometry:
    msg = Odometry()
    msg.header.stamp = time_msg(t)
    msg.header.frame_id = 'odom'
    msg.pose.pose.orientation.z = math.sin(yaw / 2.0)
    msg.pose.pose.orientation.w = math.cos(yaw / 2.0)
    return msg


def sonar(t: float, range_m: float) -> Range:
    msg = Range()
    msg.header.stamp = time_msg(t)
    msg.header.frame_id = 'sonar_center'
    msg.range = range_m
    return msg


def test_a_sonar_reading_is_placed_at_the_pose_of_its_stamp(context):
    node = OccupancyGridNode(context=context, parameter_overrides=[
        Parameter('publish_period_s', value=100.0)])
    try:
        node._on_odometry(odometry(1.00, 0.0))
        node._on_sonar(sonar(1.05, 1.0))          # turning at 15.7 rad/s, for the test
        assert node.mapper.counts['sonar'] == 0   # its pose is not in yet
        node._on_odometry(odometry(1.10, math.pi / 2))
        assert node.mapper.counts['sonar'] == 1
        grid = node.mapper.grid

        def log_odds(x, y):
            ix, iy = grid.world_to_cell(x, y)
            return grid.log_odds[iy, ix]

        # the centre sonar sits 0.15 m ahead of the centre: at the stamp's heading of
        # pi / 4 its echo lies at 1.15 m along 45 degrees, not along the latest 90
        d = 1.15 / math.sqrt(2.0)
        assert log_odds(d, d) > 0.3
        assert log_odds(0.0, 1.15) <= 0.0
        assert node.sync.counts == {'matched': 1, 'stale': 0, 'unmatched': 0,
                                    'pose_out_of_order': 0}
    finally:
        node.destroy_node()
