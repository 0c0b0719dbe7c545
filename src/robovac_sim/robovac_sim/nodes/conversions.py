"""Simulator values -> ROS messages, in one place (no node logic here)."""
from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from sensor_msgs.msg import BatteryState, Imu, JointState, MagneticField, Range

# Covariances published with the drivers' messages: the noise the models add, squared.
UNKNOWN_COVARIANCE = -1.0


def yaw_of(q) -> float:
    """Yaw of a geometry_msgs/Quaternion (REP-103, z up)."""
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def stamp_s(stamp) -> float:
    """A builtin_interfaces/Time in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def time_msg(t: float) -> Time:
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def ground_truth_msg(gt) -> Odometry:
    msg = Odometry()
    msg.header.stamp = time_msg(gt.t)
    msg.header.frame_id = 'world'
    msg.child_frame_id = 'base_link'
    p = msg.pose.pose
    p.position.x, p.position.y, p.position.z = gt.x, gt.y, gt.z
    (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w) = gt.quaternion
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    lin.x, lin.y, lin.z = gt.linear_body
    ang.x, ang.y, ang.z = gt.angular_body
    return msg


def wheel_angles_msg(t: float, wheels) -> JointState:
    """True wheel angles and rates: what the encoder driver quantizes."""
    return joint_state_msg(t, ('left_wheel_joint', 'right_wheel_joint'), wheels[0], wheels[1])


def battery_msg(battery, t: float, docked: bool) -> BatteryState:
    msg = BatteryState()
    msg.header.stamp = time_msg(t)
    msg.header.frame_id = 'base_link'
    msg.voltage = float(battery.voltage)
    msg.current = float(battery.current)
    msg.temperature = math.nan
    cfg = battery.config
    msg.capacity = float(cfg.capacity_ah)
    msg.design_capacity = float(cfg.capacity_ah)
    msg.charge = float(cfg.capacity_ah * battery.soc)
    msg.percentage = float(battery.soc)
    if docked and battery.soc >= 0.999:
        msg.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_FULL
    elif docked:
        msg.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_CHARGING
    else:
        msg.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_DISCHARGING
    msg.power_supply_health = (BatteryState.POWER_SUPPLY_HEALTH_DEAD if battery.depleted
                               else BatteryState.POWER_SUPPLY_HEALTH_GOOD)
    msg.power_supply_technology = BatteryState.POWER_SUPPLY_TECHNOLOGY_LION
    msg.present = True
    msg.cell_voltage = [float(battery.voltage) / cfg.cells_series] * cfg.cells_series
    msg.cell_temperature = [math.nan] * cfg.cells_series
    msg.location = 'base'
    msg.serial_number = 'sim-3s-18650'
    return msg


def range_msg(t: float, frame: str, kind: int, fov: float, min_r: float, max_r: float,
              value: float) -> Range:
    msg = Range()
    msg.header.stamp = time_msg(t)
    msg.header.frame_id = frame
    msg.radiation_type = kind
    msg.field_of_view = float(fov)
    msg.min_range = float(min_r)
    msg.max_range = float(max_r)
    msg.range = float(value)
    return msg


def imu_msg(t: float, accel, gyro, accel_var: float, gyro_var: float) -> Imu:
    msg = Imu()
    msg.header.stamp = time_msg(t)
    msg.header.frame_id = 'imu_link'
    msg.orientation_covariance[0] = -1.0      # no orientation estimate (REP-145)
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = map(float, gyro)
    msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = \
        map(float, accel)
    for i in (0, 4, 8):
        msg.angular_velocity_covariance[i] = gyro_var
        msg.linear_acceleration_covariance[i] = accel_var
    return msg


def mag_msg(t: float, field, var: float) -> MagneticField:
    msg = MagneticField()
    msg.header.stamp = time_msg(t)
    msg.header.frame_id = 'imu_link'
    msg.magnetic_field.x, msg.magnetic_field.y, msg.magnetic_field.z = map(float, field)
    for i in (0, 4, 8):
        msg.magnetic_field_covariance[i] = var
    return msg


def joint_state_msg(t: float, names, positions, velocities) -> JointState:
    msg = JointState()
    msg.header.stamp = time_msg(t)
    msg.header.frame_id = 'base_link'
    msg.name = list(names)
    msg.position = [float(p) for p in positions]
    msg.velocity = [float(v) for v in velocities]
    return msg
