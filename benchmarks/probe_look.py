"""What the planner does while a recorded run's robot follows a probe plan, with other
settings: does a new map end the probe (``probe_opened``), and where does the plan
then cross?

    .venv/bin/python benchmarks/probe_look.py RUN_FOLDER T0 T1 GOAL_X GOAL_Y [NAME=VALUE ...]

RUN_FOLDER is a bench-motion run or a ``robovac-bringup --out`` folder (bag/ and
ground_truth.csv). A fresh GoalPlanner plans from the /map and /odometry/filtered of
sim time T0 (``plan_at.planner_at``: the goal in the world frame, probing allowed);
then the bag's maps and poses up to T1 are fed to it in order, and every update it
publishes is printed, with the robot's estimated position (world frame); at the end,
where the last plan crosses x = WALL_X (motion_passages' inner wall). NAME=VALUE
overrides a PlannerConfig field, as in plan_at.py (``probe_commit_m=0``: the rule
of 1f49a3c off).

Open loop: the recorded robot moved as the live planner sent it, so once this
planner's plan differs the later poses are not the ones it would have led to (a
``deviation`` replan then says so). What it answers is the first decision. Reads
ground truth for the frame only: a tool for the bench.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from lockstep_runs import bag_messages, from_odom, grid_of, read_ground_truth
from plan_at import config_with, inputs_at, planner_at
from robovac_sim.nodes.conversions import stamp_s, yaw_of

WALL_X = 3.0


def crossings(points: np.ndarray, x: float = WALL_X) -> list[float]:
    """The y at which a polyline (world (n, 2)) crosses the line at x."""
    out = []
    for a, b in zip(points[:-1], points[1:]):
        if (a[0] - x) * (b[0] - x) <= 0 and a[0] != b[0]:
            out.append(float(a[1] + (b[1] - a[1]) * (x - a[0]) / (b[0] - a[0])))
    return out


def main(argv) -> int:
    if len(argv) < 5:
        print(__doc__, file=sys.stderr)
        return 2
    folder = Path(argv[0])
    t0, t1, gx, gy = (float(v) for v in argv[1:5])
    config = config_with(argv[5:])
    origin = tuple(read_ground_truth(folder)[0, 1:4])
    grid, odom = inputs_at(folder / 'bag', t0)
    planner = planner_at(config, grid, odom, (gx, gy), origin, t0)
    update = planner.step(t0)
    print(f'{t0:7.2f} {update.status}')
    for topic, t_ns, msg in bag_messages(folder / 'bag', ('/map', '/odometry/filtered')):
        t = t_ns * 1e-9
        if t <= t0:
            continue
        if t > t1:
            break
        if topic == '/map':
            planner.update_map(*grid_of(msg), t)
        else:
            pose = msg.pose.pose
            planner.update_pose(pose.position.x, pose.position.y, yaw_of(pose.orientation),
                                stamp_s(msg.header.stamp))
        update = planner.step(t)
        if update is not None:
            x, y = from_odom(*planner.pose[:2], origin)
            print(f'{t:7.2f} robot ({x:.2f}, {y:.2f}) {update.status}: {update.message}')
    if planner.path is not None:
        world = np.array([from_odom(x, y, origin) for x, y in planner.path[:, :2]])
        ys = ', '.join(f'{y:.2f}' for y in crossings(world))
        print(f'the last plan (probe={int(planner.probing)}) crosses x = {WALL_X} at y = {ys}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
