"""The robot's dimensions and sensor mounts: one place, read by the simulator, the
drivers and the evaluator, so that a sensor frame in a message always means the same
point on the body.

A Roomba-class round differential-drive robot. The base_link frame is the body's
centre on the floor, x forward, y left (REP-103). All lengths in metres.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class SensorMount:
    """Pose of a sensor in base_link: position and yaw (and pitch, radians, down positive)."""

    x: float
    y: float
    z: float
    yaw: float = 0.0
    pitch: float = 0.0


@dataclass(frozen=True)
class RobotDimensions:
    radius_m: float = 0.165            # body radius (0.33 m diameter)
    height_m: float = 0.09             # top of the body above the floor
    chassis_bottom_m: float = 0.03     # ground clearance of the chassis
    wheel_radius_m: float = 0.035
    wheel_base_m: float = 0.235        # distance between wheel contact points (seed's l)
    wheel_width_m: float = 0.02
    caster_radius_m: float = 0.025     # front and rear ball casters, climb 2 cm bumps
    caster_offset_m: float = 0.115     # casters at x = +-this
    rear_caster_gap_m: float = 0.006   # rear caster clears the floor: a three-point stance
    brush_width_m: float = 0.24        # main brush across the body, through the centre
    brush_depth_m: float = 0.04        # along x
    max_speed_m_s: float = 0.35        # wheel free speed at full duty
    mass_kg: float = 2.5
    # Wheel suspension (robot.py): each drive wheel is sprung, as a Roomba-class wheel
    # module is: retracted against its stop in the normal stance (as rigid as a bolted
    # wheel), pushed down by its spring when the body is lifted, e.g. by a caster riding up
    # a bump, so that it keeps its grip. The centre of mass is on the wheel axle.
    wheel_drop_m: float = 0.015        # wheel travel below the normal stance (wheel drop)
    wheel_spring_n: float = 5.0        # spring force per wheel, retracted (normal stance)
    suspension_rate_n_m: float = 100.0     # it falls by this per metre of drop
    suspension_damping_n_s_m: float = 30.0
    tyre_friction: float = 1.7         # treaded rubber tyre, see robot.py
    sonar_mounts: dict = field(default_factory=lambda: {
        # HC-SR04 at the front rim, +40 / 0 / -40 degrees (left is +y, positive yaw).
        'left': SensorMount(0.15 * math.cos(math.radians(40)), 0.15 * math.sin(math.radians(40)),
                            0.065, math.radians(40)),
        'center': SensorMount(0.15, 0.0, 0.065, 0.0),
        'right': SensorMount(0.15 * math.cos(math.radians(-40)), 0.15 * math.sin(math.radians(-40)),
                             0.065, math.radians(-40)),
    })
    cliff_mounts: dict = field(default_factory=lambda: {
        # Downward IR sensors just ahead of each wheel.
        'left': SensorMount(0.11, 0.1175, 0.03, 0.0, math.pi / 2),
        'right': SensorMount(0.11, -0.1175, 0.03, 0.0, math.pi / 2),
    })
    imu_mount: SensorMount = SensorMount(0.0, 0.0, 0.05)

    @property
    def wheel_positions(self) -> dict:
        """Wheel contact points in base_link: the points the fall check tests against holes."""
        half = self.wheel_base_m / 2.0
        return {'left': (0.0, half), 'right': (0.0, -half)}


ROBOT = RobotDimensions()
