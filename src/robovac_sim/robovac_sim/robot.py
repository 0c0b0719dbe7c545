"""The robot's pybullet body: a round chassis on two driven wheels and two ball casters.

Wheels are revolute joints driven in velocity mode towards the speed the DC motor
model (motor.py) settles to, with the motor's stall torque as the force limit: the
motor's first-order lag and gain mismatch come from the model, friction and slip
from the contact with the floor.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import pybullet as pb

from .robot_geometry import ROBOT, RobotDimensions



@dataclass
class RobotHandles:
    """What a process needs to address the robot: body id and wheel joint indices."""

    body: int
    left_wheel: int
    right_wheel: int

    @property
    def wheels(self) -> tuple[int, int]:
        return (self.left_wheel, self.right_wheel)


def create_robot(client: int, pose, dims: RobotDimensions = ROBOT,
                 wheel_radii: tuple[float, float] | None = None) -> RobotHandles:
    """The robot at ``pose``; ``wheel_radii`` (left, right) are the true radii, which
    differ from the nominal one the way cheap tyres do (the odometry's systematic error)."""
    x, y, yaw = pose
    chassis_h = dims.height_m - dims.chassis_bottom_m
    # Base frame at wheel-axle height; collision shapes are offset from it.
    axle = dims.wheel_radius_m
    chassis_z = dims.chassis_bottom_m + chassis_h / 2.0 - axle
    caster_z = dims.caster_radius_m - axle
    # Three-point stance: the rear caster rides a few mm above the floor and only takes
    # load when the body pitches back. Four rigid contacts would lift a drive wheel off
    # the floor on any unevenness (a rug edge), as a four-legged table rocks.
    rear_gap = dims.rear_caster_gap_m
    shapes = pb.createCollisionShapeArray(
        shapeTypes=[pb.GEOM_CYLINDER, pb.GEOM_SPHERE, pb.GEOM_SPHERE],
        radii=[dims.radius_m, dims.caster_radius_m, dims.caster_radius_m - rear_gap],
        lengths=[chassis_h, 0, 0],
        collisionFramePositions=[[0, 0, chassis_z], [dims.caster_offset_m, 0, caster_z],
                                 [-dims.caster_offset_m, 0, caster_z]],
        physicsClientId=client)
    vis = pb.createVisualShape(pb.GEOM_CYLINDER, radius=dims.radius_m, length=chassis_h,
                               visualFramePosition=[0, 0, chassis_z],
                               rgbaColor=(0.15, 0.15, 0.18, 1), physicsClientId=client)
    wheel_orn = pb.getQuaternionFromEuler([math.pi / 2, 0, 0])
    radii = wheel_radii or (dims.wheel_radius_m, dims.wheel_radius_m)
    wheels = [pb.createCollisionShape(pb.GEOM_CYLINDER, radius=r, height=dims.wheel_width_m,
                                      collisionFrameOrientation=wheel_orn,
                                      physicsClientId=client) for r in radii]
    wheel_vis = pb.createVisualShape(pb.GEOM_CYLINDER, radius=dims.wheel_radius_m,
                                     length=dims.wheel_width_m, visualFrameOrientation=wheel_orn,
                                     rgbaColor=(0.05, 0.05, 0.05, 1), physicsClientId=client)
    half = dims.wheel_base_m / 2.0
    wheel_mass = 0.1
    body = pb.createMultiBody(
        baseMass=dims.mass_kg - 2 * wheel_mass,
        baseCollisionShapeIndex=shapes, baseVisualShapeIndex=vis,
        basePosition=[x, y, axle + 0.001],
        baseOrientation=pb.getQuaternionFromEuler([0, 0, yaw]),
        linkMasses=[wheel_mass, wheel_mass],
        linkCollisionShapeIndices=wheels,
        linkVisualShapeIndices=[wheel_vis, wheel_vis],
        linkPositions=[[0, half, 0], [0, -half, 0]],
        linkOrientations=[[0, 0, 0, 1], [0, 0, 0, 1]],
        linkInertialFramePositions=[[0, 0, 0], [0, 0, 0]],
        linkInertialFrameOrientations=[[0, 0, 0, 1], [0, 0, 0, 1]],
        linkParentIndices=[0, 0],
        linkJointTypes=[pb.JOINT_REVOLUTE, pb.JOINT_REVOLUTE],
        linkJointAxis=[[0, 1, 0], [0, 1, 0]],   # +rotation about +y drives the robot forward
        physicsClientId=client)
    pb.changeDynamics(body, -1, lateralFriction=0.05, rollingFriction=0.0005,
                      physicsClientId=client)
    for link in (0, 1):
        pb.changeDynamics(body, link, lateralFriction=1.0, spinningFriction=0.001,
                          rollingFriction=0.0001, physicsClientId=client)
        pb.setJointMotorControl2(body, link, pb.VELOCITY_CONTROL, targetVelocity=0, force=0,
                                 physicsClientId=client)
    return RobotHandles(body, 0, 1)
