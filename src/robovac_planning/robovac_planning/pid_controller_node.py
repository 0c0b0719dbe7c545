"""pid_controller node: follows the planner's /plan with the seed's position and motor
controllers behind the predictive map check and the safety layer, and answers every
/joint_states message (the lockstep tick) with exactly one /wheel_duty.

All the logic is in controller.MotionController (pure, unit-tested without ROS); this
module declares the parameters (every number of the cores' config dataclasses, under
`motion.`, `position.`, `predict.`, `safety.`, `motor.`, `collision.`, `impact.`, the
sensor mounts under `mounts.`), converts messages and publishes:

  /wheel_duty            [left, right], one per /joint_states, zeros when not moving
  /cmd_vel               the controller's own (v, omega) request while it has one
  /controller/status     latched, on change: IDLE | FOLLOWING goal=X,Y | ... (contract)
  /controller/collision  the estimated contact point (odom) of each collision
  /diagnostics           state, last safety reasons, collisions, duty, step cost

QoS: the tick and the sensors best effort (sensor data), /wheel_duty reliable as the
world subscribes, /map reliable + transient local (interfaces.md; the statuses are
README's "Motion" section).
"""
from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import fields, is_dataclass, replace

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from robovac_sim.nodes.conversions import stamp_s, time_msg, yaw_of
from robovac_sim.nodes.qos import LATCHED, RELIABLE
from robovac_sim.ros_params import Param, declare_parameters, finite, positive, run_node
from sensor_msgs.msg import Imu, JointState, Range
from std_msgs.msg import Float64MultiArray, String

from .config_space import CSpaceConfig, GridGeometry, PlanningConfigError, inflate
from .controller import MotionController, MotionControllerConfig
from .safety import CliffMount, SonarMount

# Best effort like the drivers, with a deeper queue (see ukf_node): a cycle that runs
# late must not lose ticks, each of which the world waits for.
SENSOR_QOS = QoSProfile(history=qos_profile_sensor_data.history, depth=50,
                        reliability=qos_profile_sensor_data.reliability,
                        durability=qos_profile_sensor_data.durability)
MAP_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
_DEFAULTS = MotionControllerConfig()


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _config_params(prefix: str, config) -> list[Param]:
    """One parameter per scalar field of a config dataclass, nested ones as
    `prefix.field.sub`; the dataclass's own __post_init__ checks the ranges."""
    out = []
    for f in fields(config):
        value = getattr(config, f.name)
        name = f'{prefix}.{f.name}'
        doc = f'{type(config).__name__}.{f.name}'
        if is_dataclass(value):
            out += _config_params(name, value)
        elif isinstance(value, bool):
            out.append(Param(name, value, doc, lambda v: isinstance(v, bool), 'true or false'))
        elif _is_int(value):
            out.append(Param(name, value, doc, _is_int, 'an integer'))
        elif isinstance(value, float):
            out.append(Param(name, value, doc, finite, 'a finite number'))
    return out


def _config_from(prefix: str, default, p: dict):
    """The inverse of _config_params: the dataclass with the parameters' values."""
    values = {}
    for f in fields(default):
        value = getattr(default, f.name)
        name = f'{prefix}.{f.name}'
        if is_dataclass(value):
            values[f.name] = _config_from(name, value, p)
        elif name in p:
            values[f.name] = p[name]
    return replace(default, **values)


PARAMS = []
for _f in fields(MotionControllerConfig):
    PARAMS += _config_params(_f.name, getattr(_DEFAULTS, _f.name))
for _name, _m in _DEFAULTS.safety.sonars.items():
    PARAMS += [Param(f'mounts.sonar_{_name}.{k}', float(v), f'sonar_{_name}: {k} in base_link '
                     '(m, rad), robovac_sim.robot_geometry', finite, 'a finite number')
               for k, v in vars(_m).items()]
for _name, _m in _DEFAULTS.safety.cliffs.items():
    PARAMS += [Param(f'mounts.cliff_{_name}.{k}', float(v), f'cliff_{_name}: {k} in base_link '
                     '(m)', finite, 'a finite number') for k, v in vars(_m).items()]
PARAMS += [
    Param('map.occupied_threshold', CSpaceConfig().occupied_threshold,
          '/map cells >= this percent are obstacles for the predictive check', _is_int,
          'an integer'),
    Param('map.free_threshold', CSpaceConfig().free_threshold,
          'CSpaceConfig.free_threshold (only needs to be below occupied_threshold here)',
          _is_int, 'an integer'),
    Param('wheel_radius_m', 0.035, 'rim speed = /joint_states velocity (rad/s) * this',
          positive, '> 0'),
    Param('left_joint', 'left_wheel_joint', 'joint name of the left wheel',
          lambda v: bool(v), 'non-empty'),
    Param('right_joint', 'right_wheel_joint', 'joint name of the right wheel',
          lambda v: bool(v), 'non-empty'),
    Param('frame_id', 'odom', 'frame of /plan, /map and the contact point',
          lambda v: bool(v), 'non-empty'),
    Param('own_command_memory', 10, 'how many of its own last /cmd_vel (v, omega) pairs '
          'the node recognises when they come back', lambda v: _is_int(v) and v >= 1, '>= 1'),
    Param('diagnostics_period_s', 1.0, 'wall s between /diagnostics', positive, '> 0'),
]
SONARS = tuple(_DEFAULTS.safety.sonars)
CLIFFS = tuple(_DEFAULTS.safety.cliffs)


def controller_config(p: dict) -> MotionControllerConfig:
    """MotionControllerConfig from the validated parameter values (raises
    PlanningConfigError naming the field for a value the cores refuse)."""
    values = {f.name: _config_from(f.name, getattr(_DEFAULTS, f.name), p)
              for f in fields(MotionControllerConfig)}
    sonars = {n: SonarMount(**{k: p[f'mounts.sonar_{n}.{k}'] for k in vars(m)})
              for n, m in _DEFAULTS.safety.sonars.items()}
    cliffs = {n: CliffMount(**{k: p[f'mounts.cliff_{n}.{k}'] for k in vars(m)})
              for n, m in _DEFAULTS.safety.cliffs.items()}
    values['safety'] = replace(values['safety'], sonars=sonars, cliffs=cliffs)
    config = MotionControllerConfig(**values)
    if config.position.wheel_base_m != config.motor.wheel_base_m:
        raise PlanningConfigError(
            f'position.wheel_base_m ({config.position.wheel_base_m}) and motor.wheel_base_m '
            f'({config.motor.wheel_base_m}) describe the same axle and must be equal')
    return config


class PidControllerNode(Node):
    def __init__(self, **kwargs):
        super().__init__('pid_controller', **kwargs)
        self.p = p = declare_parameters(self, PARAMS)
        try:
            self.config = controller_config(p)
            self.cspace_config = CSpaceConfig(
                robot_radius_m=self.config.safety.robot_radius_m,
                occupied_threshold=p['map.occupied_threshold'],
                free_threshold=p['map.free_threshold'])
            self.core = MotionController(self.config)
        except (PlanningConfigError, TypeError) as err:
            raise SystemExit(f'pid_controller: {err}') from None
        self.pose = None                    # (x, y, theta), stamp
        self.gyro = (math.nan, -math.inf)   # yaw rate, stamp
        # Own /cmd_vel: rclpy tells a subscriber nothing about the publisher, so the
        # node recognises its own messages by value: (linear.x, angular.z) exactly equal
        # to one of the last few pairs it published. The doubles round-trip through CDR
        # bit for bit, so equality is exact; an outside command that happens to repeat
        # one of them to the last bit is ignored once, and changes nothing anyway.
        self.own = deque(maxlen=p['own_command_memory'])
        self.last_status = None
        self.stamps: dict = {}              # input stream -> last stamp (sim s)
        self.counts = {'ticks': 0, 'bad_messages': 0, 'external_commands': 0,
                       'external_dropped': 0, 'own_echoes': 0, 'cycle_errors': 0,
                       'map_updates': 0}
        self.step_times: list = []
        self.step_max_ms = 0.0
        self.map_ms = 0.0
        self.t = 0.0
        self.duty_pub = self.create_publisher(Float64MultiArray, '/wheel_duty', RELIABLE)
        self.cmd_pub = self.create_publisher(Twist, '/cmd_vel', 10)
        self.status_pub = self.create_publisher(String, '/controller/status', LATCHED)
        self.collision_pub = self.create_publisher(PointStamped, '/controller/collision', 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(Odometry, '/odometry/filtered', self._on_odometry, 10)
        self.create_subscription(Imu, '/imu/data', self._on_imu, SENSOR_QOS)
        self.create_subscription(Path, '/plan', self._on_plan, 10)
        self.create_subscription(OccupancyGrid, '/map', self._on_map, MAP_QOS)
        self.create_subscription(Twist, '/cmd_vel', self._on_cmd_vel, 10)
        for name in SONARS:
            self.create_subscription(Range, f'/sonar/{name}',
                                     lambda msg, n=name: self._on_range(msg, 'sonar', n),
                                     SENSOR_QOS)
        for name in CLIFFS:
            self.create_subscription(Range, f'/cliff/{name}',
                                     lambda msg, n=name: self._on_range(msg, 'cliff', n),
                                     SENSOR_QOS)
        # the tick last: the executor serves ready subscriptions in creation order, so
        # the sensor messages already waiting are taken before the cycle that uses them
        self.create_subscription(JointState, '/joint_states', self._on_tick, SENSOR_QOS)
        self.create_timer(p['diagnostics_period_s'], self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._publish_status(self.core.status)

    # --- the tick -------------------------------------------------------------------------
    def _on_tick(self, msg: JointState) -> None:
        """One cycle: exactly one /wheel_duty whatever happens (the world waits for it)."""
        self.counts['ticks'] += 1
        t = stamp_s(msg.header.stamp)
        self.t = self.stamps['joint_states'] = t
        duty, out = (0.0, 0.0), None
        try:
            speeds = self._wheel_speeds(msg)
            pose, pose_t = self.pose if self.pose is not None else (None, None)
            gyro, gyro_t = self.gyro
            if not t - gyro_t <= self.config.safety.sensor_timeout_s:
                gyro = math.nan             # no recent yaw rate: proves no turn
            start = time.perf_counter()
            out = self.core.step(t, pose, speeds, gyro, pose_t)
            elapsed_ms = (time.perf_counter() - start) * 1e3
            self.step_times.append(elapsed_ms)
            self.step_max_ms = max(self.step_max_ms, elapsed_ms)
            duty = out.duty
        except Exception as err:  # noqa: BLE001 - a tick must be answered, whatever broke
            self.counts['cycle_errors'] += 1
            self.get_logger().error(f'control cycle failed, answering zeros: {err!r}',
                                    throttle_duration_sec=5.0)
        self.duty_pub.publish(Float64MultiArray(data=[float(duty[0]), float(duty[1])]))
        if out is None:
            return
        if out.request is not None:
            v, w = float(out.request[0]), float(out.request[1])
            self.own.append((v, w))
            twist = Twist()
            twist.linear.x, twist.angular.z = v, w
            self.cmd_pub.publish(twist)
        if out.collision_point is not None:
            point = PointStamped()
            point.header.stamp = msg.header.stamp
            point.header.frame_id = self.p['frame_id']
            point.point.x, point.point.y = (float(c) for c in out.collision_point)
            self.collision_pub.publish(point)
            self.get_logger().warn(
                f'collision ({out.collision_kind}) at ({point.point.x:.2f}, '
                f'{point.point.y:.2f}): {out.status}')
        self._publish_status(out.status)

    def _wheel_speeds(self, msg: JointState) -> tuple[float, float]:
        """Rim speeds (m/s) from the joint velocities; NaN for a wheel not in the message."""
        names = list(msg.name)
        speeds = []
        for joint in (self.p['left_joint'], self.p['right_joint']):
            try:
                speeds.append(float(msg.velocity[names.index(joint)]) * self.p['wheel_radius_m'])
            except (ValueError, IndexError):
                speeds.append(math.nan)
        if not all(math.isfinite(s) for s in speeds):
            self.counts['bad_messages'] += 1
            self.get_logger().warn(f'/joint_states without finite velocities of '
                                   f"{self.p['left_joint']} and {self.p['right_joint']}",
                                   throttle_duration_sec=5.0)
        return speeds[0], speeds[1]

    # --- inputs ---------------------------------------------------------------------------
    def _on_odometry(self, msg: Odometry) -> None:
        p = msg.pose.pose
        pose = (p.position.x, p.position.y, yaw_of(p.orientation))
        if not all(math.isfinite(v) for v in pose):
            self._bad('/odometry/filtered with a non-finite pose: ignored')
            return
        self.pose = (pose, stamp_s(msg.header.stamp))
        self.stamps['odometry'] = self.pose[1]

    def _on_imu(self, msg: Imu) -> None:
        t = stamp_s(msg.header.stamp)
        accel, gyro = msg.linear_acceleration.x, msg.angular_velocity.z
        if not (math.isfinite(accel) and math.isfinite(gyro)):
            self._bad('/imu/data with non-finite values: ignored')
            return
        self.gyro = (gyro, t)
        self.stamps['imu'] = t
        self.core.update_imu(t, accel, msg.angular_velocity.y)

    def _on_range(self, msg: Range, kind: str, name: str) -> None:
        # NaN and +-inf go through: the safety layer reads them (safety.py: +inf no
        # echo / no floor, NaN the worst case)
        t = stamp_s(msg.header.stamp)
        self.stamps[f'{kind}_{name}'] = t
        if kind == 'sonar':
            self.core.update_sonar(name, float(msg.range), t)
        else:
            self.core.update_cliff(name, float(msg.range), t)

    def _on_plan(self, msg: Path) -> None:
        frame = msg.header.frame_id
        if frame and frame != self.p['frame_id']:
            self._bad(f"/plan in frame {frame!r}, not {self.p['frame_id']!r}: ignored")
            return
        points = [(ps.pose.position.x, ps.pose.position.y) for ps in msg.poses]
        try:
            self.core.set_path(points)
        except PlanningConfigError as err:
            self._bad(f'/plan refused ({err}): stopping')
            self.core.set_path([])
        self._publish_status(self.core.status)

    def _on_map(self, msg: OccupancyGrid) -> None:
        info = msg.info
        q = info.origin.orientation
        if msg.header.frame_id and msg.header.frame_id != self.p['frame_id']:
            self._bad(f"/map in frame {msg.header.frame_id!r}: ignored")
            return
        if abs(yaw_of(q)) > 1e-6:
            self._bad('/map with a rotated origin: ignored (the map shares odom axes)')
            return
        if info.width == 0 or info.height == 0:
            self.core.set_map(None)
            return
        start = time.perf_counter()
        try:
            occ = np.asarray(msg.data, dtype=np.int8).reshape(info.height, info.width)
            geometry = GridGeometry(float(info.resolution), float(info.origin.position.x),
                                    float(info.origin.position.y))
            self.core.set_map(inflate(occ, geometry, self.cspace_config))
        except (PlanningConfigError, ValueError) as err:
            self._bad(f'/map refused: {err}')
            return
        self.map_ms = (time.perf_counter() - start) * 1e3
        self.counts['map_updates'] += 1

    def _on_cmd_vel(self, msg: Twist) -> None:
        v, w = msg.linear.x, msg.angular.z
        if (v, w) in self.own:
            self.counts['own_echoes'] += 1
            return
        now = self.get_clock().now().nanoseconds * 1e-9    # sim time under bringup
        if self.core.external_command(v, w, now):
            self.counts['external_commands'] += 1
        else:
            self.counts['external_dropped'] += 1
            self.get_logger().warn(f'/cmd_vel with non-finite values ({v}, {w}): dropped',
                                   throttle_duration_sec=5.0)

    def _bad(self, what: str) -> None:
        self.counts['bad_messages'] += 1
        self.get_logger().warn(what, throttle_duration_sec=5.0)

    # --- outputs --------------------------------------------------------------------------
    def _publish_status(self, status: str) -> None:
        if status != self.last_status:
            self.last_status = status
            self.status_pub.publish(String(data=status))
            self.get_logger().info(f'status: {status}')

    def _publish_diagnostics(self) -> None:
        core = self.core.diagnostics()
        state = core['state']
        status = DiagnosticStatus(name='pid_controller: motion controller', hardware_id='robovac')
        trouble = state == 'failed' or core['status'].startswith(('BLOCKED', 'COLLISION')) or \
            self.counts['bad_messages'] or self.counts['cycle_errors']
        status.level = DiagnosticStatus.WARN if trouble else DiagnosticStatus.OK
        status.message = core['status']
        times, self.step_times = self.step_times, []
        values = dict(core, **self.counts,
                      step_ms_mean=round(float(np.mean(times)), 4) if times else 0.0,
                      step_ms_max=round(self.step_max_ms, 4),
                      map_inflate_ms=round(self.map_ms, 2))
        for stream in ('odometry', 'imu', *(f'sonar_{n}' for n in SONARS),
                       *(f'cliff_{n}' for n in CLIFFS)):
            stamp = self.stamps.get(stream)
            values[f'age_{stream}_s'] = 'never' if stamp is None else round(self.t - stamp, 3)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = time_msg(self.t)
        self.diag_pub.publish(msg)


NODE_CLASS = PidControllerNode


def main(args=None):
    run_node(PidControllerNode, args)


if __name__ == '__main__':
    main()
