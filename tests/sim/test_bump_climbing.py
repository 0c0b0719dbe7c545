"""Rug edges and thresholds (bumps): the robot drives over them, at the duties it uses and
from several approach angles, and still cannot climb an obstacle it should not.

The world is built by the project's own Simulator and world builder; the robot is
driven open loop with equal duties on both wheels (the motor gain mismatch still
turns it slowly, as on the real robot).
"""
import math

import pybullet as pb
import pytest
from robovac_sim.motor import MotorConfig
from robovac_sim.robot_geometry import ROBOT
from robovac_sim.simulator import SimConfig, Simulator
from robovac_sim.world_spec import parse_world

EDGE_X = 1.0            # the bump's (or the box's) near edge, across the robot's path
START_BEFORE_M = 0.3    # the robot's centre starts this far before the edge
R = ROBOT.radius_m
WEIGHT_N = ROBOT.mass_kg * 9.81
CONTROL_S = 0.05


def _world(start, bump_height=None, box_height=None):
    """A 5 x 4 m room, a 2 x 3.4 m rug (or a box) from x = 1 to 3, the robot before it."""
    footprint = [[EDGE_X, 0.3], [EDGE_X + 2.0, 0.3], [EDGE_X + 2.0, 3.7], [EDGE_X, 3.7]]
    data = {'version': 1, 'name': 'bump_edge',
            'room': {'outline': [[0, 0], [5, 0], [5, 4], [0, 4]]},
            'dock': {'pose': [0.3, 2.0, 0.0]}, 'start': {'pose': list(start)}}
    if bump_height is not None:
        data['bumps'] = [{'polygon': footprint, 'height': bump_height}]
    if box_height is not None:
        data['obstacles'] = [{'shape': 'box', 'center': [EDGE_X + 1.0, 2.0],
                              'size': [2.0, 3.4, box_height]}]
    return parse_world(data)


def _start(angle_deg):
    """Centre START_BEFORE_M before the edge, heading ``angle_deg`` off the edge's normal,
    aimed at the middle of the edge."""
    a = math.radians(angle_deg)
    return (EDGE_X - START_BEFORE_M, 2.0 - START_BEFORE_M * math.tan(a), a)


def _rim_speed(duty):
    m = MotorConfig()
    return (ROBOT.wheel_radius_m * m.free_speed_rad_s
            * (duty - m.deadband_duty) / (1.0 - m.deadband_duty))


def _tyre_load(sim):
    """Sum of the tyres' contact normal forces, N."""
    return sum(cp[9] for wheel in sim.robot.wheels for cp in pb.getContactPoints(
        bodyA=sim.robot.body, linkIndexA=wheel, physicsClientId=sim.client))


@pytest.fixture
def client():
    c = pb.connect(pb.DIRECT)
    yield c
    pb.disconnect(c)


@pytest.mark.parametrize('duty', [0.3, 0.5])
@pytest.mark.parametrize('angle_deg', [0, 30, 60])
@pytest.mark.parametrize('height', [0.008, 0.015])
def test_robot_drives_over_a_bump_edge(client, height, angle_deg, duty):
    sim = Simulator(_world(_start(angle_deg), bump_height=height), SimConfig(), 0, client)
    # Free driving time until the whole footprint is past the edge line.
    free_s = (START_BEFORE_M + R) / math.cos(math.radians(angle_deg)) / _rim_speed(duty)
    min_load, crossed_at = math.inf, None
    while sim.t < 1.5 * free_s + 1.0:
        sim.step(CONTROL_S, duty, duty, False)
        min_load = min(min_load, _tyre_load(sim))
        if sim.ground_truth().x - R > EDGE_X:
            crossed_at = sim.t
            break
    assert crossed_at is not None, (
        f'stuck at the {height * 1000:.0f} mm edge: x = {sim.ground_truth().x:.3f} after '
        f'{sim.t:.1f} s (free driving needs {free_s:.1f} s)')
    # Over within 1.5x the free driving time (no long spell of spinning tyres); it then
    # stands on the rug, its heading kept.
    for _ in range(10):
        sim.step(CONTROL_S, duty, duty, False)
    truth = sim.ground_truth()
    assert truth.z == pytest.approx(height, abs=0.003)
    assert abs(math.degrees(truth.yaw) - angle_deg) < 20.0
    assert sim.counters.collisions == 0 and sim.counters.falls == 0
    # The cause of the old trap: a caster riding up the edge bridged the body between
    # the two casters and took the weight off the rigidly mounted wheels (down to 0 N).
    # The sprung wheels keep their grip all the way over.
    assert min_load > 0.35 * WEIGHT_N, f'tyres unloaded to {min_load:.1f} N'


@pytest.mark.parametrize('duty', [0.5, 1.0])
@pytest.mark.parametrize('angle_deg', [0, 30, 60])
def test_robot_cannot_climb_a_4cm_step(client, angle_deg, duty):
    """A 4 cm step (a solid box obstacle) is above the wheel axle and the chassis' 3 cm
    clearance: the robot runs into it and stays on the floor in front of it."""
    height = 0.04
    sim = Simulator(_world(_start(angle_deg), box_height=height), SimConfig(), 0, client)
    z_max = x_max = -math.inf
    while sim.t < 12.0:
        sim.step(CONTROL_S, duty, duty, False)
        truth = sim.ground_truth()
        z_max, x_max = max(z_max, truth.z), max(x_max, truth.x)
    assert sim.counters.collisions >= 1
    assert x_max < EDGE_X, f'centre got {x_max - EDGE_X:.3f} m onto the step'
    assert z_max < 0.5 * height, f'body lifted {z_max * 1000:.0f} mm'
    assert sim.counters.falls == 0


def test_wheels_rest_on_their_stops_and_carry_the_weight(client):
    """At rest on a flat floor the suspension is invisible: the wheels rest on their
    stops (no drop), the tyres carry the weight, the body is level to within the rear
    caster's 6 mm gap (3 degrees), and a lifted body gets its wheels pushed down."""
    sim = Simulator(_world((0.7, 2.0, 0.0)), SimConfig(), 0, client)
    sim.step(0.5, 0.0, 0.0, False)
    body, sliders = sim.robot.body, list(sim.robot.sliders)
    drops = [s[0] for s in pb.getJointStates(body, sliders, physicsClientId=client)]
    assert max(abs(d) for d in drops) < 1e-3
    assert _tyre_load(sim) == pytest.approx(WEIGHT_N, rel=0.05)
    _, orn = pb.getBasePositionAndOrientation(body, physicsClientId=client)
    assert abs(math.degrees(pb.getEulerFromQuaternion(orn)[1])) < 3.2
    # Lift the body 1 cm: the springs push the wheels down onto the floor, still loaded.
    pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=client)
    pb.resetBasePositionAndOrientation(body, [pos[0], pos[1], pos[2] + 0.01], orn,
                                       physicsClientId=client)
    pb.createConstraint(body, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
                        [pos[0], pos[1], pos[2] + 0.01], childFrameOrientation=orn,
                        physicsClientId=client)
    sim.step(0.5, 0.0, 0.0, False)
    drops = [s[0] for s in pb.getJointStates(body, sliders, physicsClientId=client)]
    assert all(d == pytest.approx(0.01, abs=0.002) for d in drops)
    spring = ROBOT.wheel_spring_n - ROBOT.suspension_rate_n_m * 0.01
    unsprung = sim.robot.unsprung_mass_kg * 9.81
    assert _tyre_load(sim) == pytest.approx(2 * (spring + unsprung), rel=0.05)
