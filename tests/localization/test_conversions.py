"""Message conversions of the ukf node, without rclpy.init."""
import math

import numpy as np
import pytest

pytest.importorskip('rclpy')
from robovac_localization.conversions import (
    imu_sample,
    odometry_msg,
    stamp_s,
    time_msg,
    wheel_sample,
)
from sensor_msgs.msg import Imu, JointState


def test_odometry_carries_state_and_the_planar_covariance():
    state = np.array([1.0, -2.0, math.pi / 2, 0.3, -0.1])
    cov = np.diag([0.01, 0.02, 0.03, 0.04, 0.05])
    cov[0, 1] = cov[1, 0] = 0.005
    msg = odometry_msg(12.25, state, cov)
    assert (msg.header.frame_id, msg.child_frame_id) == ('odom', 'base_link')
    assert stamp_s(msg.header.stamp) == pytest.approx(12.25)
    assert msg.pose.pose.position.x == 1.0 and msg.pose.pose.position.y == -2.0
    yaw = 2 * math.atan2(msg.pose.pose.orientation.z, msg.pose.pose.orientation.w)
    assert yaw == pytest.approx(math.pi / 2)
    pose_cov = np.array(msg.pose.covariance).reshape(6, 6)
    assert pose_cov[0, 0] == 0.01 and pose_cov[1, 1] == 0.02 and pose_cov[5, 5] == 0.03
    assert pose_cov[0, 1] == pose_cov[1, 0] == 0.005
    assert pose_cov[2, 2] > 1e3                  # z is not estimated: a huge variance
    twist_cov = np.array(msg.twist.covariance).reshape(6, 6)
    assert twist_cov[0, 0] == 0.04 and twist_cov[5, 5] == 0.05
    assert msg.twist.twist.linear.x == 0.3 and msg.twist.twist.angular.z == -0.1


def test_samples_from_messages():
    imu = Imu()
    imu.linear_acceleration.x, imu.angular_velocity.z = 0.2, -0.3
    assert imu_sample(imu) == (0.2, -0.3)
    js = JointState(name=['right_wheel_joint', 'left_wheel_joint'], position=[2.0, 1.0])
    assert wheel_sample(js) == (1.0, 2.0)          # by name, not by order
    assert wheel_sample(JointState(name=['left_wheel_joint'], position=[1.0])) is None
    assert wheel_sample(JointState(name=['left_wheel_joint', 'right_wheel_joint'])) is None
    assert stamp_s(time_msg(3.000000001)) == pytest.approx(3.000000001)
