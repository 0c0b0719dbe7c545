"""Sonar driver: three HC-SR04 at +40 / 0 / -40 degrees, fired one at a time in a chain
(the seed wires the echo of one sensor to the trigger of the next), each a 3-D cone
of rays into the shared pybullet world, reduced to one noisy reading by SonarModel.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from sensor_msgs.msg import Range
from rclpy.qos import qos_profile_sensor_data

from ..robot_geometry import ROBOT
from ..ros_params import Param, positive
from ..sensors.sonar import SonarChain, SonarConfig, SonarModel
from .conversions import range_msg
from .lockstep_driver import LockstepDriver, run_driver

SONARS = ('left', 'center', 'right')
PARAMS = [Param('fire_period_s', 0.05, 'time between two firings of the chain', positive, '> 0')]


class SonarDriver(LockstepDriver):
    def __init__(self, world_view=None, **kwargs):
        super().__init__('sonar_driver', PARAMS, world_view, **kwargs)
        config = SonarConfig() if self.p['noise'] else replace(
            SonarConfig(), noise_std_base_m=0.0, noise_std_per_m=0.0, grazing_miss_prob=0.0,
            late_echo_prob=0.0, outlier_prob=0.0, quantization_m=0.0)
        self.config = config
        self.model = SonarModel(config, self.rng)
        self.directions = self.model.ray_directions()
        self.pubs = {name: self.create_publisher(Range, f'/sonar/{name}', qos_profile_sensor_data)
                     for name in SONARS}
        self.chain = SonarChain(SONARS, self.p['fire_period_s'])

    def on_tick(self, t: float) -> None:
        name = self.chain.fire(t)
        if name is None:
            return
        origin, rot = self.view.mount_pose(ROBOT.sonar_mounts[name])
        dirs = self.directions @ rot.T
        origins = np.broadcast_to(origin, dirs.shape)
        dist, cos_inc, _ = self.view.cast(origins, dirs, self.config.max_range)
        reading = self.model.measure(dist, cos_inc)
        self.pubs[name].publish(range_msg(t, f'sonar_{name}', Range.ULTRASOUND,
                                          self.config.field_of_view, self.config.min_range,
                                          self.config.max_range, reading))


NODE_CLASS = SonarDriver


def main(args=None):
    run_driver(SonarDriver, args)


if __name__ == '__main__':
    main()
