"""occupancy_grid node: the seed's log-odds map (eqs 3.46-3.51) from the three sonars
placed at the UKF's pose, drops from the cliff sensors, and the coverage map of the
brush -> /map and /coverage_map (reliable, transient local, as interfaces.md says).
Each reading is placed at the UKF's pose interpolated at the reading's stamp
(pose_sync.py says why), so it waits for the pose of its tick.

Maps are saved in map_server format (``map_path``: <stem>.yaml/.pgm and
<stem>_coverage.yaml/.pgm) every ``save_period_s`` and on shutdown; a saved map is
loaded at start-up with ``load_map``, or with ``resume`` from ``map_path`` itself, so
the map survives a restart of the node (the bringup restarts it with resume on).
"""
from __future__ import annotations

import math
from dataclasses import fields, replace
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from robovac_sim.ros_params import Param, declare_parameters, finite, positive, run_node
from sensor_msgs.msg import Range
from std_msgs.msg import Bool

from .conversions import occupancy_grid_msg, pose_of, sensor_name, stamp_s, time_msg
from .errors import MappingError
from .inverse_sonar_model import SonarModelConfig
from .log_odds_grid import GridConfig
from .mapper import MapperConfig, OccupancyMapper
from .pose_sync import PoseSync, PoseSyncConfig

SENSOR_QOS = QoSProfile(history=qos_profile_sensor_data.history, depth=50,   # see ukf_node
                        reliability=qos_profile_sensor_data.reliability,
                        durability=qos_profile_sensor_data.durability)
MAP_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
_MAPPER, _GRID, _SONAR, _SYNC = MapperConfig(), GridConfig(), SonarModelConfig(), PoseSyncConfig()


def _table(prefix: str, config) -> list[Param]:
    out = []
    for f in fields(config):
        value = getattr(config, f.name)
        if isinstance(value, bool):
            out.append(Param(f'{prefix}.{f.name}', value, f'{type(config).__name__}.{f.name}',
                             lambda v: isinstance(v, bool), 'true or false'))
        elif isinstance(value, (int, float)):
            out.append(Param(f'{prefix}.{f.name}', value, f'{type(config).__name__}.{f.name}',
                             finite, 'a finite number'))
    return out


PARAMS = (_table('grid', _GRID) + _table('sonar_model', _SONAR) + _table('mapper', _MAPPER)
          + _table('pose_sync', _SYNC))
for _name, (_x, _y, _yaw) in _MAPPER.sonar_mounts.items():
    PARAMS += [Param(f'mounts.sonar_{_name}.{k}', v, f'sonar_{_name} in base_link (m, rad)',
                     finite, 'a finite number') for k, v in (('x', _x), ('y', _y), ('yaw', _yaw))]
for _name, (_x, _y) in _MAPPER.cliff_mounts.items():
    PARAMS += [Param(f'mounts.cliff_{_name}.{k}', v, f'cliff_{_name} in base_link (m)',
                     finite, 'a finite number') for k, v in (('x', _x), ('y', _y))]
PARAMS += [
    Param('map_path', '', 'stem of the saved map files ("" saves nothing)'),
    Param('load_map', '', 'map_server YAML to start from ("" starts empty)'),
    Param('resume', False, 'start from <map_path>.yaml if it exists (a restarted node)',
          lambda v: isinstance(v, bool), 'true or false'),
    Param('publish_period_s', 1.0, 's of the node clock (sim time in simulation) between '
          '/map and /coverage_map', positive, '> 0'),
    Param('save_period_s', 5.0, 'wall s between saves of map_path', positive, '> 0'),
    Param('diagnostics_period_s', 1.0, 'wall s between /diagnostics', positive, '> 0'),
]


class OccupancyGridNode(Node):
    def __init__(self, **kwargs):
        super().__init__('occupancy_grid', **kwargs)
        self.p = p = declare_parameters(self, PARAMS)
        try:
            grid = GridConfig(**{f.name: p[f'grid.{f.name}'] for f in fields(GridConfig)})
            sonar = SonarModelConfig(**{f.name: p[f'sonar_model.{f.name}']
                                        for f in fields(SonarModelConfig)})
            scalars = {f.name: p[f'mapper.{f.name}'] for f in fields(MapperConfig)
                       if f'mapper.{f.name}' in p}
            config = replace(MapperConfig(**scalars), grid=grid, sonar=sonar,
                             sonar_mounts={n: tuple(p[f'mounts.sonar_{n}.{k}']
                                                    for k in ('x', 'y', 'yaw'))
                                           for n in _MAPPER.sonar_mounts},
                             cliff_mounts={n: tuple(p[f'mounts.cliff_{n}.{k}'] for k in 'xy')
                                           for n in _MAPPER.cliff_mounts})
            self.mapper = OccupancyMapper(config)
            self.sync = PoseSync(PoseSyncConfig(**{f.name: p[f'pose_sync.{f.name}']
                                                   for f in fields(PoseSyncConfig)}))
            start = p['load_map']
            if not start and p['resume'] and Path(f"{p['map_path']}.yaml").exists():
                start = f"{p['map_path']}.yaml"
            if start:
                self.mapper.load(start)
                self.get_logger().info(f'started from the map {start}')
        except (MappingError, TypeError) as err:
            raise SystemExit(f'occupancy_grid: {err}') from None
        self.t = 0.0                    # stamp of the latest pose: the maps' stamp
        self.vacuum = False
        self.bad_messages = 0
        self.map_pub = self.create_publisher(OccupancyGrid, '/map', MAP_QOS)
        self.coverage_pub = self.create_publisher(OccupancyGrid, '/coverage_map', MAP_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(Odometry, '/odometry/filtered', self._on_odometry, 10)
        self.create_subscription(Bool, '/vacuum', self._on_vacuum, 10)
        for name in config.sonar_mounts:
            self.create_subscription(Range, f'/sonar/{name}', self._on_sonar, SENSOR_QOS)
        for name in config.cliff_mounts:
            self.create_subscription(Range, f'/cliff/{name}', self._on_cliff, SENSOR_QOS)
        # the maps go out on the node's clock: in a lockstep run that is sim time, so the
        # planner and the controller see a map as old in sim seconds however fast the
        # machine runs the graph (on wall time it was 3-5 sim s at a real-time factor
        # of 3-5, and longer on a slower machine)
        self.create_timer(p['publish_period_s'], self._publish_maps)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(p['diagnostics_period_s'], self._publish_diagnostics, clock=steady)
        if p['map_path']:
            self.create_timer(p['save_period_s'], self.save, clock=steady)

    def _on_odometry(self, msg: Odometry) -> None:
        pose = pose_of(msg)
        if not all(math.isfinite(v) for v in pose):
            self.bad_messages += 1
            return
        self.t = stamp_s(msg.header.stamp)
        self.mapper.on_pose(pose, self.vacuum)
        self._fuse(self.sync.add_pose(self.t, pose))

    def _on_vacuum(self, msg: Bool) -> None:
        self.vacuum = bool(msg.data)

    def _on_sonar(self, msg: Range) -> None:
        name = sensor_name(msg.header.frame_id, 'sonar_')
        self._fuse(self.sync.add_reading(stamp_s(msg.header.stamp),
                                         ('sonar', name, float(msg.range))))

    def _on_cliff(self, msg: Range) -> None:
        name = sensor_name(msg.header.frame_id, 'cliff_')
        self._fuse(self.sync.add_reading(stamp_s(msg.header.stamp),
                                         ('cliff', name, float(msg.range))))

    def _fuse(self, ready: list) -> None:
        """Readings paired with the pose of their stamp, into the map."""
        for (kind, name, range_m), pose in ready:
            if kind == 'sonar':
                self.bad_messages += not self.mapper.on_sonar(name, range_m, pose)
            elif self.mapper.on_cliff(name, range_m, pose):
                self.get_logger().warn(f'drop seen by cliff_{name}: marked on the map',
                                       throttle_duration_sec=2.0)

    def _publish_maps(self) -> None:
        grid, occupancy = self.mapper.grid, self.mapper.occupancy()
        self.map_pub.publish(occupancy_grid_msg(occupancy, grid.resolution, grid.origin, self.t))
        self.coverage_pub.publish(occupancy_grid_msg(self.mapper.coverage_occupancy(occupancy),
                                                     grid.resolution, grid.origin, self.t))

    def save(self) -> None:
        if self.p['map_path']:
            Path(self.p['map_path']).parent.mkdir(parents=True, exist_ok=True)
            self.mapper.save(self.p['map_path'])

    def _publish_diagnostics(self) -> None:
        status = DiagnosticStatus(name='occupancy_grid: log-odds map', hardware_id='robovac')
        status.level = DiagnosticStatus.WARN if self.bad_messages else DiagnosticStatus.OK
        status.message = 'ignored bad input' if self.bad_messages else 'ok'
        occupancy = self.mapper.occupancy()
        cell_m2 = self.mapper.grid.resolution ** 2
        values = dict(self.mapper.counts, **{f'pose_sync_{k}': v
                                             for k, v in self.sync.counts.items()},
                      bad_messages=self.bad_messages,
                      mapped_free_area_m2=round(float(((occupancy >= 0) & (occupancy <= 25))
                                                      .sum()) * cell_m2, 3),
                      grid_cells=int(occupancy.size))
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = time_msg(self.t)
        self.diag_pub.publish(msg)

    def destroy_node(self):
        try:
            self.save()
        except (OSError, MappingError) as err:
            self.get_logger().error(f'could not save the map: {err}')
        return super().destroy_node()


NODE_CLASS = OccupancyGridNode


def main(args=None):
    run_node(OccupancyGridNode, args)


if __name__ == '__main__':
    main()
