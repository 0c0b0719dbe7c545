"""Scripted test driver: a TEST FIXTURE, not part of the robot's stack.

It stands in for the mission and controller until those exist: it waits for the IMU
calibration (the first /imu/data), then plays a program of commands, answering every
lockstep tick on /wheel_duty. ``goto`` steers on /sim/ground_truth, which only a
simulator-side fixture may read; the robot's own stack never does.

Program lines: ``wait S`` | ``duty L R S`` | ``goto X Y`` | ``turn YAW`` |
``vacuum on|off`` | ``lawnmower X0 Y0 X1 Y1 SPACING``.
"""
from __future__ import annotations

from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool, Float64MultiArray

from ..ros_params import Param, declare_parameters
from ..scripted_program import ProgramError, ScriptedProgram, parse_program
from .conversions import yaw_of
from .lockstep_driver import run_driver
from .mission_state import MissionState
from .qos import RELIABLE

PARAMS = [
    Param('program', ['wait 1.0'], 'the commands to play, one per line', kind=list),
    Param('wait_for_calibration', True, 'stand still until /imu/data is published'),
    Param('start_time_s', 3.5, 'and until this sim time: a tick boundary that does not '
          'depend on when /imu/data arrives, so runs repeat exactly', lambda v: v >= 0, '>= 0'),
]


class ScriptedDriver(Node):
    def __init__(self, **kwargs):
        super().__init__('scripted_driver', **kwargs)
        self.p = declare_parameters(self, PARAMS)
        try:
            self.program = ScriptedProgram(parse_program(self.p['program']))
        except ProgramError as err:
            raise SystemExit(f'scripted_driver: parameter program: {err}') from None
        self.duty_pub = self.create_publisher(Float64MultiArray, '/wheel_duty', RELIABLE)
        self.vacuum_pub = self.create_publisher(Bool, '/vacuum', RELIABLE)
        self.mission_state = MissionState(self)
        # Answer each tick on its ground truth (published just before /clock), so the
        # command always uses the pose of the same tick: runs repeat exactly.
        self.create_subscription(Odometry, '/sim/ground_truth', self._on_truth, RELIABLE)
        self.create_subscription(Imu, '/imu/data', self._on_imu, qos_profile_sensor_data)
        self.calibrated = not self.p['wait_for_calibration']
        self.mission_state.set('CALIBRATING')

    def _on_imu(self, _msg) -> None:
        self.calibrated = True

    def _on_truth(self, msg: Odometry) -> None:
        pose = (msg.pose.pose.position.x, msg.pose.pose.position.y,
                yaw_of(msg.pose.pose.orientation))
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        left = right = 0.0
        if self.calibrated and t + 1e-9 >= self.p['start_time_s']:
            cmd = self.program.command(t, pose)
            left, right = cmd.duty
            self.vacuum_pub.publish(Bool(data=cmd.vacuum))
            self.mission_state.set('DONE' if cmd.done else 'CLEANING')
        self.duty_pub.publish(Float64MultiArray(data=[float(left), float(right)]))


NODE_CLASS = ScriptedDriver


def main(args=None):
    run_driver(ScriptedDriver, args)


if __name__ == '__main__':
    main()
