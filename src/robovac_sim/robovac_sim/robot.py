"""The robot's pybullet body: a round chassis on two sprung driven wheels and two ball casters.

Wheels are revolute joints driven in velocity mode towards the speed the DC motor
model (motor.py) settles to, with the motor's stall torque as the force limit: the
motor's first-order lag and gain mismatch come from the model, friction and slip
from the contact with the floor.

Suspension. Each wheel hangs from the chassis on a vertical slider (a pybullet prismatic
joint). In the normal stance it is retracted against its stop, so the stance is as rigid
as a bolted wheel; when the body is lifted, its spring (``wheel_spring_n``, falling with
the drop, applied every physics step by ``apply_suspension``) pushes it down by up to
``wheel_drop_m``. A Roomba-class robot is built this way for a reason the simulator must
reproduce: with the wheels bolted rigid to the chassis, a caster riding up a rug edge
while the other caster is on the floor bridges the body between the two casters and
takes the weight off the tyres, which then spin on the spot. (The centre of mass is on
the axle, so driving forward the body tips back onto the rear caster and the front one
meets the edge 6 mm up: any further rise of it has to lift the wheels.) Sprung wheels
stay pressed on the floor, keep their grip and push the caster up and over. The spring
is weaker than a wheel's share of the weight: a robot pushing its chassis into an
obstacle cannot lever itself up onto it, since as soon as the body lifts off the stops
the tyres' grip falls to the spring force.

Tyre grip. A rigid wheel of radius r climbs a sharp step of height h by itself only if
the friction coefficient at the edge reaches tan(acos(1 - h / r)): 0.82 for 8 mm, 1.43
for 15 mm, 2.3 for 20 mm with r = 35 mm (the casters are free rollers: no other part
pushes a wheel up). A real tyre's soft tread envelopes the edge and its lugs hook into a
rug's pile, which a rigid pybullet cylinder cannot do; ``tyre_friction`` 1.7 stands in
for both. Bullet multiplies the two coefficients: 1.5 on a rug or threshold (0.9), 0.9
on the bare floor (world_builder.FLOOR_FRICTION), so the robot climbs the edges
Roomba-class robots are rated for (~1.5 cm) and its grip on the floor is rubber's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import pybullet as pb

from .robot_geometry import ROBOT, RobotDimensions

WHEEL_MASS_KG = 0.1
SLIDER_MASS_KG = 0.05      # the wheel module's moving part (gearbox, motor), unsprung

# Link indices, in pybullet's depth-first order.
LEFT_SLIDER, LEFT_WHEEL, RIGHT_SLIDER, RIGHT_WHEEL = range(4)


@dataclass
class RobotHandles:
    """What a process needs to address the robot: body id and joint indices, and the
    suspension's spring (``apply_suspension`` reads it every physics step)."""

    body: int
    left_wheel: int
    right_wheel: int
    sliders: tuple = ()               # suspension joints (left, right); coordinate = drop
    spring_force_n: float = 0.0       # spring force retracted (drop 0, on the stop)
    spring_rate_n_m: float = 0.0
    spring_damping_n_s_m: float = 0.0
    unsprung_mass_kg: float = WHEEL_MASS_KG + SLIDER_MASS_KG

    @property
    def wheels(self) -> tuple[int, int]:
        return (self.left_wheel, self.right_wheel)


def create_robot(client: int, pose, dims: RobotDimensions = ROBOT,
                 wheel_radii: tuple[float, float] | None = None,
                 gravity: float = 9.81) -> RobotHandles:
    """The robot at ``pose``; ``wheel_radii`` (left, right) are the true radii, which
    differ from the nominal one the way cheap tyres do (the odometry's systematic error)."""
    x, y, yaw = pose
    chassis_h = dims.height_m - dims.chassis_bottom_m
    # Base frame at wheel-axle height (wheels retracted); collision shapes are offset from it.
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
    unsprung = WHEEL_MASS_KG + SLIDER_MASS_KG
    sprung = dims.mass_kg - 2 * unsprung
    body = pb.createMultiBody(
        baseMass=sprung,
        baseCollisionShapeIndex=shapes, baseVisualShapeIndex=vis,
        basePosition=[x, y, axle + 0.001],
        baseOrientation=pb.getQuaternionFromEuler([0, 0, yaw]),
        # Links in depth-first order (pybullet's own numbering): 0 the left suspension
        # slider (coordinate = wheel drop below the stop, down positive), 1 the left
        # wheel on it, 2 and 3 the same on the right.
        linkMasses=[SLIDER_MASS_KG, WHEEL_MASS_KG, SLIDER_MASS_KG, WHEEL_MASS_KG],
        linkCollisionShapeIndices=[-1, wheels[0], -1, wheels[1]],
        linkVisualShapeIndices=[-1, wheel_vis, -1, wheel_vis],
        linkPositions=[[0, half, 0], [0, 0, 0], [0, -half, 0], [0, 0, 0]],
        linkOrientations=[[0, 0, 0, 1]] * 4,
        linkInertialFramePositions=[[0, 0, 0]] * 4,
        linkInertialFrameOrientations=[[0, 0, 0, 1]] * 4,
        linkParentIndices=[0, LEFT_SLIDER + 1, 0, RIGHT_SLIDER + 1],
        linkJointTypes=[pb.JOINT_PRISMATIC, pb.JOINT_REVOLUTE,
                        pb.JOINT_PRISMATIC, pb.JOINT_REVOLUTE],
        # sliders: +coordinate moves the wheel down; wheels: +rotation about +y drives
        # the robot forward
        linkJointAxis=[[0, 0, -1], [0, 1, 0], [0, 0, -1], [0, 1, 0]],
        physicsClientId=client)
    pb.changeDynamics(body, -1, lateralFriction=0.05, rollingFriction=0.0005,
                      physicsClientId=client)
    for link in (LEFT_SLIDER, RIGHT_SLIDER):
        pb.changeDynamics(body, link, jointLowerLimit=0.0, jointUpperLimit=dims.wheel_drop_m,
                          physicsClientId=client)
        pb.setJointMotorControl2(body, link, pb.VELOCITY_CONTROL, targetVelocity=0, force=0,
                                 physicsClientId=client)
    for link in (LEFT_WHEEL, RIGHT_WHEEL):
        pb.changeDynamics(body, link, lateralFriction=dims.tyre_friction,
                          spinningFriction=0.001, rollingFriction=0.0001,
                          physicsClientId=client)
        pb.setJointMotorControl2(body, link, pb.VELOCITY_CONTROL, targetVelocity=0, force=0,
                                 physicsClientId=client)
    # Each tyre carries half the sprung weight (10.8 N): the spring must stay below that,
    # or the wheels would lift the body off its stops.
    share = sprung * gravity / 2.0
    if not 0.0 < dims.wheel_spring_n < share:
        raise ValueError(f'wheel_spring_n must be in (0, {share:.1f}) N, '
                         f'got {dims.wheel_spring_n}')
    return RobotHandles(body, LEFT_WHEEL, RIGHT_WHEEL, (LEFT_SLIDER, RIGHT_SLIDER),
                        dims.wheel_spring_n, dims.suspension_rate_n_m,
                        dims.suspension_damping_n_s_m, unsprung)


def apply_suspension(client: int, robot: RobotHandles, dt: float) -> None:
    """Spring and damper force on each wheel slider for the next physics step (pybullet
    clears joint forces after every step). The damping is taken implicit in the unsprung
    mass, so a wheel in the air stays stable at any physics rate."""
    if not robot.sliders:
        return
    states = pb.getJointStates(robot.body, list(robot.sliders), physicsClientId=client)
    c = robot.spring_damping_n_s_m
    c_eff = c / (1.0 + c * dt / robot.unsprung_mass_kg)
    for joint, state in zip(robot.sliders, states):
        drop, rate = state[0], state[1]
        spring = max(0.0, robot.spring_force_n - robot.spring_rate_n_m * drop)
        pb.setJointMotorControl2(robot.body, joint, pb.TORQUE_CONTROL,
                                 force=spring - c_eff * rate, physicsClientId=client)
