"""How far the robot rolls over a drop's edge once a cliff sensor sees it: the motor
controller's brake against letting the wheels coast, side by side.

    .venv/bin/python benchmarks/drop_stop.py [--seeds N]

The simulator alone (pybullet, no ROS): a 3 x 2 m room whose east half is a 0.3 m
stairwell, the robot driving east at a commanded speed through ``MotorController`` on
its true wheel rates; when the cliff sensors' line (0.11 m ahead of the axle) passes the
edge, the command becomes a stop one control period (50 ms) later, as the safety layer's
would. Prints per speed and setting the centre's and the front caster's (0.115 m ahead)
farthest reach past the edge, the body's largest pitch and the falls the simulator
counted (a wheel over the hole), over seeds of the simulator's motor mismatch and wheel
radii. Reads ground truth: a tool for the bench, not for the stack.
"""
from __future__ import annotations

import argparse
import math
import sys

import pybullet as pb
from robovac_planning.motor_control import MotorControlConfig, MotorController
from robovac_sim.robot_geometry import ROBOT
from robovac_sim.simulator import SimConfig, Simulator
from robovac_sim.world_spec import parse_world

EDGE_X = 1.5
WORLD = {
    'version': 1, 'name': 'drop_stop',
    'room': {'outline': [[0, 0], [3, 0], [3, 2], [0, 2]]},
    'holes': [{'polygon': [[EDGE_X, 0.2], [2.8, 0.2], [2.8, 1.8], [EDGE_X, 1.8]],
               'depth': 0.3}],
    'dock': {'pose': [0.3, 1.0, 0.0]},
}
PERIOD_S = 0.05
CLIFF_AHEAD_M = 0.11


def stop_at_edge(speed: float, brake: bool, seed: int) -> tuple[float, float, int]:
    """(centre's farthest x past the edge, largest |pitch| rad, falls)."""
    client = pb.connect(pb.DIRECT)
    try:
        sim = Simulator(parse_world(WORLD), SimConfig(), seed, client)
        motor = MotorController(MotorControlConfig(brake=brake))
        seen, reach, pitch = None, -math.inf, 0.0
        for k in range(round(20.0 / PERIOD_S)):
            truth = sim.ground_truth()
            if seen is None and truth.x + CLIFF_AHEAD_M * math.cos(truth.yaw) > EDGE_X:
                seen = k
            elif seen is not None and k > seen + round(2.0 / PERIOD_S):
                break
            _, (rate_l, rate_r) = sim.wheel_state()
            command = speed if seen is None or k <= seen else 0.0
            duty = motor.update(command, 0.0, rate_l * ROBOT.wheel_radius_m,
                                rate_r * ROBOT.wheel_radius_m, PERIOD_S)
            sim.step(PERIOD_S, duty[0], duty[1], False)
            truth = sim.ground_truth()
            reach = max(reach, truth.x - EDGE_X)
            pitch = max(pitch, abs(pb.getEulerFromQuaternion(truth.quaternion)[1]))
        return reach, pitch, sim.counters.falls
    finally:
        pb.disconnect(client)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', type=int, default=3)
    args = parser.parse_args(argv)
    caster = ROBOT.caster_offset_m
    print(f'{"speed":>6} {"stop":>6}  {"centre past edge (m)":>22} {"caster past edge (m)":>22}'
          f' {"max pitch (deg)":>16} {"falls":>6}')
    for speed in (0.3, 0.2, 0.1):
        for brake in (False, True):
            runs = [stop_at_edge(speed, brake, seed) for seed in range(args.seeds)]
            reach = [r for r, _, _ in runs]
            print(f'{speed:6.2f} {"brake" if brake else "coast":>6}  '
                  f'{min(reach):+10.3f} .. {max(reach):+7.3f} '
                  f'{min(reach) + caster:+10.3f} .. {max(reach) + caster:+7.3f} '
                  f'{math.degrees(max(p for _, p, _ in runs)):16.1f} '
                  f'{sum(f for _, _, f in runs):6d}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
