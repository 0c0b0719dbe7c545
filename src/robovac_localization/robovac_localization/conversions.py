"""ROS messages <-> the localization core's numbers (no node logic here)."""
from __future__ import annotations

import math

import numpy as np
from nav_msgs.msg import Odometry
from robovac_sim.nodes.conversions import stamp_s, time_msg  # noqa: F401 (the node's)

from .models import TH, V, W, X, Y

UNKNOWN_VARIANCE = 1e6      # z, roll, pitch: not estimated (planar robot)
JOINTS = ('left_wheel_joint', 'right_wheel_joint')


def imu_sample(msg) -> tuple[float, float]:
    """Forward acceleration and yaw rate of a sensor_msgs/Imu (imu_link = base_link axes)."""
    return float(msg.linear_acceleration.x), float(msg.angular_velocity.z)


def mag_sample(msg) -> tuple[float, float]:
    """The horizontal axes of a sensor_msgs/MagneticField (tesla) in microtesla, the
    unit of the filter's field states."""
    return float(msg.magnetic_field.x) * 1e6, float(msg.magnetic_field.y) * 1e6


def wheel_sample(msg) -> tuple[float, float] | None:
    """Left and right wheel angles (rad) of a sensor_msgs/JointState, or None if absent."""
    try:
        i, j = (list(msg.name).index(n) for n in JOINTS)
        return float(msg.position[i]), float(msg.position[j])
    except (ValueError, IndexError):
        return None


def odometry_msg(t: float, state: np.ndarray, cov: np.ndarray | None, frame: str = 'odom',
                 child: str = 'base_link') -> Odometry:
    """nav_msgs/Odometry from [x, y, theta, v, omega] and its 5x5 covariance."""
    msg = Odometry()
    msg.header.stamp = time_msg(t)
    msg.header.frame_id = frame
    msg.child_frame_id = child
    pose = msg.pose.pose
    pose.position.x, pose.position.y = float(state[X]), float(state[Y])
    pose.orientation.z = math.sin(state[TH] / 2.0)
    pose.orientation.w = math.cos(state[TH] / 2.0)
    msg.twist.twist.linear.x = float(state[V])
    msg.twist.twist.angular.z = float(state[W])
    pc = np.diag([0.0, 0.0, UNKNOWN_VARIANCE, UNKNOWN_VARIANCE, UNKNOWN_VARIANCE, 0.0])
    tc = np.diag([0.0, UNKNOWN_VARIANCE, UNKNOWN_VARIANCE, UNKNOWN_VARIANCE,
                  UNKNOWN_VARIANCE, 0.0])
    if cov is not None:
        idx = [0, 1, 5]                  # x, y, yaw in the 6x6 pose covariance
        for a, sa in zip(idx, (X, Y, TH)):
            for b, sb in zip(idx, (X, Y, TH)):
                pc[a, b] = cov[sa, sb]
        tc[0, 0], tc[0, 5], tc[5, 0], tc[5, 5] = cov[V, V], cov[V, W], cov[W, V], cov[W, W]
    msg.pose.covariance = [float(v) for v in pc.ravel()]
    msg.twist.covariance = [float(v) for v in tc.ravel()]
    return msg
