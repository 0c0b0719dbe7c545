"""Wheel encoder driver: slotted optical encoders on both wheels, quantized to whole
ticks, published as /joint_states (position from the tick count, velocity from the
ticks of the last period, seed eq 3.59)."""
from __future__ import annotations


from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState

from ..robot_geometry import ROBOT
from ..ros_params import Param, positive
from ..sensors.encoders import EncoderConfig, WheelEncoder, speed_from_ticks
from .conversions import joint_state_msg
from .lockstep_driver import LockstepDriver, run_driver

JOINTS = ('left_wheel_joint', 'right_wheel_joint')
PARAMS = [Param('rate_hz', 20.0, '/joint_states rate', positive, '> 0')]


class WheelEncoderDriver(LockstepDriver):
    def __init__(self, world_view=None, **kwargs):
        super().__init__('wheel_encoder_driver', PARAMS, world_view, trigger='wheel_angles',
                         **kwargs)
        self.config = EncoderConfig(wheel_radius_m=ROBOT.wheel_radius_m)
        self.encoders = [WheelEncoder(self.config) for _ in JOINTS]
        self.pub = self.create_publisher(JointState, '/joint_states', qos_profile_sensor_data)
        self.last = None

    def on_tick(self, t: float) -> None:
        if not self.due(t, self.p['rate_hz']):
            return
        ticks = [enc.update(angle) for enc, angle in zip(self.encoders, self.view.wheel_angles())]
        positions = [enc.position_rad for enc in self.encoders]
        if self.last is None:
            velocities = [0.0, 0.0]
        else:
            t0, ticks0 = self.last
            dt = t - t0
            velocities = [speed_from_ticks(n - n0, dt, self.config) / self.config.wheel_radius_m
                          if dt > 0 else 0.0 for n, n0 in zip(ticks, ticks0)]
        self.last = (t, ticks)
        self.pub.publish(joint_state_msg(t, JOINTS, positions, velocities))


NODE_CLASS = WheelEncoderDriver


def main(args=None):
    run_driver(WheelEncoderDriver, args)


if __name__ == '__main__':
    main()
