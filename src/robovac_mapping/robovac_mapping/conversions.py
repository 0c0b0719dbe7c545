"""ROS messages <-> the mapping core's numbers (no node logic here)."""
from __future__ import annotations

from array import array

import numpy as np
from nav_msgs.msg import OccupancyGrid
from robovac_sim.nodes.conversions import stamp_s, time_msg, yaw_of  # noqa: F401 (the node's)


def pose_of(odometry) -> tuple[float, float, float]:
    """(x, y, yaw) of a nav_msgs/Odometry in its frame (planar: yaw from the quaternion)."""
    p = odometry.pose.pose.position
    return float(p.x), float(p.y), yaw_of(odometry.pose.pose.orientation)


def sensor_name(frame_id: str, prefix: str) -> str:
    """'sonar_left' -> 'left' (frames as in interfaces.md); '' if the frame is foreign."""
    return frame_id[len(prefix):] if frame_id.startswith(prefix) else ''


def occupancy_grid_msg(values: np.ndarray, resolution: float, origin_xy, t: float,
                       frame_id: str = 'odom') -> OccupancyGrid:
    """int8 [row = y, col = x] -> nav_msgs/OccupancyGrid (row-major, origin lower left)."""
    msg = OccupancyGrid()
    msg.header.stamp = time_msg(t)
    msg.header.frame_id = frame_id
    msg.info.map_load_time = msg.header.stamp
    msg.info.resolution = float(resolution)
    msg.info.height, msg.info.width = (int(n) for n in values.shape)
    msg.info.origin.position.x = float(origin_xy[0])
    msg.info.origin.position.y = float(origin_xy[1])
    msg.info.origin.orientation.w = 1.0
    msg.data = array('b', np.ascontiguousarray(values, dtype=np.int8).tobytes())
    return msg


def occupancy_grid_values(msg: OccupancyGrid) -> np.ndarray:
    return np.asarray(msg.data, dtype=np.int8).reshape(msg.info.height, msg.info.width)
