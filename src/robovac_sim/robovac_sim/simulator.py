"""The simulated world without ROS: physics, motors, battery, dirt and ground-truth events.

The world node owns one Simulator and calls ``step`` once per control period with the
latest wheel duty cycles; everything the evaluator needs (pose, contacts, falls, room
exits, dirt removed) is measured here, at physics rate, from pybullet's own state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb
from shapely.geometry import Point, Polygon

from .battery import Battery, BatteryConfig
from .dirt import DirtField
from .motor import DcMotor, MotorConfig
from .robot import RobotHandles, apply_suspension, create_robot
from .robot_geometry import ROBOT, RobotDimensions
from .world_builder import BuiltWorld, build_world
from .world_spec import WorldSpec
from .world_view import WorldView


@dataclass(frozen=True)
class SimConfig:
    physics_rate_hz: float = 240.0
    gravity: float = 9.81
    motor: MotorConfig = MotorConfig()
    battery: BatteryConfig = BatteryConfig()
    dock_tolerance_m: float = 0.05        # charging contacts meet within this distance
    dock_yaw_tolerance_rad: float = 0.35  # and this heading error
    collision_gap_s: float = 0.25         # contacts closer in time than this are one collision
    wheel_radius_error_std: float = 0.005  # per-wheel true radius vs nominal, drawn per seed

    def __post_init__(self):
        if not (30.0 <= self.physics_rate_hz <= 2000.0):
            raise ValueError(f'physics_rate_hz must be in [30, 2000], got {self.physics_rate_hz}')


@dataclass
class SimEvent:
    kind: str            # collision | fall | room_exit | battery_depleted | docked | undocked
    t: float
    x: float
    y: float
    detail: str = ''


@dataclass
class GroundTruth:
    t: float
    x: float
    y: float
    z: float
    yaw: float
    vx: float            # body-frame forward speed
    wz: float            # yaw rate
    quaternion: tuple
    linear_body: tuple
    angular_body: tuple


@dataclass
class EventCounters:
    collisions: int = 0
    falls: int = 0
    room_exits: int = 0
    events: list = field(default_factory=list)


class Simulator:
    def __init__(self, spec: WorldSpec, config: SimConfig, seed: int, client: int,
                 dims: RobotDimensions = ROBOT, initial_soc: float | None = None):
        self.spec = spec
        self.config = config
        self.dims = dims
        self.client = client
        self.rng = np.random.default_rng([seed, 1])
        pb.resetSimulation(physicsClientId=client)
        pb.setGravity(0, 0, -config.gravity, physicsClientId=client)
        pb.setTimeStep(1.0 / config.physics_rate_hz, physicsClientId=client)
        pb.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=client)
        self.built: BuiltWorld = build_world(spec, client)
        err = self.rng.normal(0.0, config.wheel_radius_error_std, 2)
        self.wheel_radii = tuple(float(dims.wheel_radius_m * (1.0 + e)) for e in err)
        self.robot: RobotHandles = create_robot(client, spec.start_pose, dims, self.wheel_radii,
                                                config.gravity)
        self.view = WorldView(client, self.robot)
        mismatch = config.motor.gain_mismatch
        self.motors = (DcMotor(config.motor, 1.0 - mismatch / 2.0),
                       DcMotor(config.motor, 1.0 + mismatch / 2.0))
        battery_cfg = config.battery
        if initial_soc is not None:
            from dataclasses import replace
            battery_cfg = replace(battery_cfg, initial_soc=initial_soc)
        self.battery = Battery(battery_cfg)
        self.dirt = DirtField([(np.asarray(p.polygon, float), p.grains) for p in spec.dirt],
                              self.rng)
        self.t = 0.0
        self.duty = (0.0, 0.0)
        self.vacuum_on = False
        self.counters = EventCounters()
        self.picked_since_report = 0
        self._holes = [Polygon(h.polygon) for h in spec.holes]
        self._doors = [(np.asarray(d.p_from, float), np.asarray(d.p_to, float))
                       for d in spec.doorways]
        self._outline = Polygon(spec.outline)
        self._last_contact_t = -math.inf
        self._in_contact = False
        self._fallen = False
        self._inside = True
        self._docked = False
        self._settle()

    def _settle(self) -> None:
        """Let the robot come to rest on its wheels before time starts."""
        dt = 1.0 / self.config.physics_rate_hz
        for _ in range(int(0.5 * self.config.physics_rate_hz)):
            apply_suspension(self.client, self.robot, dt)
            pb.stepSimulation(physicsClientId=self.client)

    # --- stepping ------------------------------------------------------------------------
    def step(self, duration_s: float, duty_left: float, duty_right: float,
             vacuum_on: bool) -> list[SimEvent]:
        """Advance by ``duration_s`` (a whole number of physics steps) with these commands."""
        dt = 1.0 / self.config.physics_rate_hz
        n = max(1, int(round(duration_s / dt)))
        self.duty = (_finite(duty_left), _finite(duty_right))
        self.vacuum_on = bool(vacuum_on)
        events: list[SimEvent] = []
        if self.battery.depleted:
            self.duty = (0.0, 0.0)
            self.vacuum_on = False
        for _ in range(n):
            for motor, joint, duty in zip(self.motors, self.robot.wheels, self.duty):
                target = motor.step(dt, duty)
                pb.setJointMotorControl2(self.robot.body, joint, pb.VELOCITY_CONTROL,
                                         targetVelocity=target, force=motor.max_torque_nm,
                                         physicsClientId=self.client)
            apply_suspension(self.client, self.robot, dt)
            pb.stepSimulation(physicsClientId=self.client)
            self.t += dt
            events += self._check_contacts()
        pose = self.view.base_pose()
        events += self._check_falls_and_exits(pose)
        events += self._update_battery_and_dirt(duration_s, pose)
        self.counters.events += events
        return events

    def _check_contacts(self) -> list[SimEvent]:
        solid = self.built.solid
        touching = any(c[2] in solid for c in pb.getContactPoints(
            bodyA=self.robot.body, physicsClientId=self.client))
        events = []
        if touching and not self._in_contact and \
                self.t - self._last_contact_t > self.config.collision_gap_s:
            pose = self.view.base_pose()
            self.counters.collisions += 1
            events.append(SimEvent('collision', self.t, pose.x, pose.y))
        if touching:
            self._last_contact_t = self.t
        self._in_contact = touching
        return events

    def _check_falls_and_exits(self, pose) -> list[SimEvent]:
        events = []
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        over_hole = False
        for wx, wy in self.dims.wheel_positions.values():
            p = Point(pose.x + c * wx - s * wy, pose.y + s * wx + c * wy)
            over_hole |= any(h.contains(p) for h in self._holes)
        fallen = over_hole or pose.z < -0.02
        if fallen and not self._fallen:
            self.counters.falls += 1
            events.append(SimEvent('fall', self.t, pose.x, pose.y))
        self._fallen = fallen
        inside = self._outline.covers(Point(pose.x, pose.y))
        if self._inside and not inside and self._doors:
            self.counters.room_exits += 1
            events.append(SimEvent('room_exit', self.t, pose.x, pose.y))
        self._inside = inside
        return events

    def _update_battery_and_dirt(self, duration_s: float, pose) -> list[SimEvent]:
        events = []
        docked = self.is_docked(pose)
        if docked != self._docked:
            events.append(SimEvent('docked' if docked else 'undocked', self.t, pose.x, pose.y))
            self._docked = docked
        was_depleted = self.battery.depleted
        self.battery.step(duration_s, self.duty[0], self.duty[1], self.vacuum_on, docked)
        if self.battery.depleted and not was_depleted:
            events.append(SimEvent('battery_depleted', self.t, pose.x, pose.y))
        picked = self.dirt.update((pose.x, pose.y), pose.yaw, self.dims.brush_width_m,
                                  self.dims.brush_depth_m, self.vacuum_on)
        self.picked_since_report += picked
        return events

    def is_docked(self, pose=None) -> bool:
        pose = pose or self.view.base_pose()
        dx, dy, dyaw = self.spec.dock_pose
        err = math.atan2(math.sin(pose.yaw - dyaw), math.cos(pose.yaw - dyaw))
        return (math.hypot(pose.x - dx, pose.y - dy) <= self.config.dock_tolerance_m
                and abs(err) <= self.config.dock_yaw_tolerance_rad)

    # --- ground truth --------------------------------------------------------------------
    def ground_truth(self) -> GroundTruth:
        pose = self.view.base_pose()
        lin, ang = self.view.base_velocity()
        rot_t = pose.rotation().T
        lin_b, ang_b = rot_t @ lin, rot_t @ ang
        return GroundTruth(self.t, pose.x, pose.y, pose.z, pose.yaw, float(lin_b[0]),
                           float(ang_b[2]), pose.quaternion, tuple(map(float, lin_b)),
                           tuple(map(float, ang_b)))

    def wheel_state(self) -> tuple:
        """True wheel angles (rad) and rates (rad/s), left then right."""
        states = pb.getJointStates(self.robot.body, list(self.robot.wheels),
                                   physicsClientId=self.client)
        return (states[0][0], states[1][0]), (states[0][1], states[1][1])

    def take_picked(self) -> int:
        picked, self.picked_since_report = self.picked_since_report, 0
        return picked


def _finite(value: float) -> float:
    """A NaN or Inf duty is a stopped motor, never a crash of the world."""
    value = float(value)
    return max(-1.0, min(1.0, value)) if math.isfinite(value) else 0.0
