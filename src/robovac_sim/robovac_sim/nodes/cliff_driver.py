"""Cliff driver: two downward IR range sensors just ahead of the wheels. Over a hole
the floor is far below the sensor's range and the reading is +inf (REP-117)."""
from __future__ import annotations

from dataclasses import replace

from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Range

from ..robot_geometry import ROBOT
from ..ros_params import Param, positive
from ..sensors.cliff import CliffConfig, CliffSensor
from .conversions import range_msg
from .lockstep_driver import LockstepDriver, run_driver

CLIFFS = ('left', 'right')
PARAMS = [Param('rate_hz', 20.0, 'reading rate of each cliff sensor', positive, '> 0')]
FIELD_OF_VIEW_RAD = 0.05


class CliffDriver(LockstepDriver):
    def __init__(self, world_view=None, **kwargs):
        super().__init__('cliff_driver', PARAMS, world_view, **kwargs)
        base = CliffConfig(mount_height_m=ROBOT.cliff_mounts['left'].z)
        self.config = base if self.p['noise'] else replace(base, noise_std_m=0.0,
                                                             dropout_prob=0.0)
        self.sensors = {name: CliffSensor(self.config, self.rng) for name in CLIFFS}
        self.pubs = {name: self.create_publisher(Range, f'/cliff/{name}', qos_profile_sensor_data)
                     for name in CLIFFS}

    def on_tick(self, t: float) -> None:
        if not self.due(t, self.p['rate_hz']):
            return
        pose = self.view.base_pose()
        for name in CLIFFS:
            origin, rot = self.view.mount_pose(ROBOT.cliff_mounts[name], pose)
            axis = rot[:, 0]                    # the mount is pitched to look down
            start = origin + axis * 0.002       # clear of the chassis bottom
            dist, _, _ = self.view.cast(start[None, :], axis[None, :], 2.0)
            reading = self.sensors[name].measure(float(dist[0]) + 0.002)
            self.pubs[name].publish(range_msg(t, f'cliff_{name}', Range.INFRARED,
                                              FIELD_OF_VIEW_RAD, self.config.min_range,
                                              self.config.max_range, reading))


NODE_CLASS = CliffDriver


def main(args=None):
    run_driver(CliffDriver, args)


if __name__ == '__main__':
    main()
