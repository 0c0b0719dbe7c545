"""What the planner would plan at one moment of a recorded run, with other settings.

    .venv/bin/python benchmarks/plan_at.py RUN_FOLDER T GOAL_X GOAL_Y [NAME=VALUE ...]

RUN_FOLDER is a bench-motion run or a ``robovac-bringup --out`` folder (bag/ and
ground_truth.csv). A fresh GoalPlanner gets the last /map and /odometry/filtered the
bag holds at or before sim time T and the goal (world frame, moved into odom by the
run's first ground-truth pose, as the stack's frames are), and plans with probing
allowed, as the node does. NAME=VALUE overrides a PlannerConfig field, or a
CSpaceConfig field as ``cspace.NAME`` (``probe_detour_factor=1.25``,
``cspace.unknown_cost=4``). Prints whether it probed, the cost, the length, the
strict plan's cost it turned down for a probe (``detour``) and the path in world
coordinates. The fresh planner has none of the run's collision or probe marks: the
answer is the run's only where the goal had made none yet.

Offline and deterministic: where two live runs of one commit differ, this asks one
question of one map. Reads ground truth for the frame only: a tool for the bench.
"""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from lockstep_runs import bag_messages, from_odom, grid_of, read_ground_truth
from robovac_planning.astar import Unreachable
from robovac_planning.config_space import CSpaceConfig
from robovac_planning.planner import GoalPlanner, PlannerConfig
from robovac_sim.evaluation import to_frame
from robovac_sim.nodes.conversions import stamp_s, yaw_of


def field_value(config, name: str, text: str):
    """``text`` as the type of ``config``'s field ``name`` (SystemExit naming what is
    wrong otherwise)."""
    fields = {f.name for f in dataclasses.fields(config)}
    if name not in fields:
        raise SystemExit(f'{name!r} is not a field of {type(config).__name__}')
    kind = type(getattr(config, name))
    if kind is bool:
        if text.lower() not in ('true', 'false'):
            raise SystemExit(f'{name} takes true or false, got {text!r}')
        return text.lower() == 'true'
    try:
        return kind(float(text)) if kind is int else kind(text)
    except ValueError:
        raise SystemExit(f'{name} takes a {kind.__name__}, got {text!r}') from None


def config_with(settings: list[str]) -> PlannerConfig:
    """PlannerConfig() with NAME=VALUE settings (cspace.NAME for CSpaceConfig)."""
    planner, cspace = {}, {}
    for text in settings:
        name, sep, value = text.partition('=')
        if not sep:
            raise SystemExit(f'expected NAME=VALUE, got {text!r}')
        if name.startswith('cspace.'):
            cspace[name[7:]] = field_value(CSpaceConfig(), name[7:], value)
        else:
            planner[name] = field_value(PlannerConfig(), name, value)
    return PlannerConfig(cspace=CSpaceConfig(**cspace), **planner)


def inputs_at(bag: Path, t: float):
    """The last /map and /odometry/filtered with bag time <= t."""
    found = {}
    for topic, t_ns, msg in bag_messages(bag, ('/map', '/odometry/filtered')):
        if t_ns * 1e-9 > t:
            break
        found[topic] = msg
    missing = {'/map', '/odometry/filtered'} - set(found)
    if missing:
        raise SystemExit(f'no {", ".join(sorted(missing))} in {bag} before {t} s')
    return found['/map'], found['/odometry/filtered']


def planner_at(config: PlannerConfig, grid, odom, goal_world, origin, t: float) -> GoalPlanner:
    """A fresh GoalPlanner holding the /map ``grid`` (a message, or an (occupancy,
    GridGeometry) pair), the /odometry/filtered ``odom``'s pose and the goal (world
    frame, moved into odom by ``origin``) at sim time t."""
    occupancy, geometry = grid if isinstance(grid, tuple) else grid_of(grid)
    pose = odom.pose.pose
    planner = GoalPlanner(config)
    planner.update_map(occupancy, geometry, t)
    planner.update_pose(pose.position.x, pose.position.y, yaw_of(pose.orientation), t)
    gx, gy = (float(v) for v in to_frame(*goal_world, origin))
    planner.set_goal(gx, gy, t)
    return planner


def main(argv) -> int:
    if len(argv) < 4:
        print(__doc__, file=sys.stderr)
        return 2
    folder, t = Path(argv[0]), float(argv[1])
    goal_world = (float(argv[2]), float(argv[3]))
    config = config_with(argv[4:])
    origin = tuple(read_ground_truth(folder)[0, 1:4])

    def world(x, y):
        return from_odom(x, y, origin)

    grid, odom = inputs_at(folder / 'bag', t)
    planner = planner_at(config, grid, odom, goal_world, origin, t)
    pose = odom.pose.pose
    start = world(pose.position.x, pose.position.y)
    print(f'map of {stamp_s(grid.header.stamp):.2f} s, estimate at ({start[0]:.2f}, '
          f'{start[1]:.2f}) (world), goal ({goal_world[0]:.2f}, {goal_world[1]:.2f})')
    try:
        res = planner.plan(now=t, allow_probe=True)
    except Unreachable as err:
        print(f'UNREACHABLE {err}')
        return 0
    print(f'probe={int(res.probe)} cost={res.cost:.2f} length={res.length_m:.2f} m '
          f'detour={res.detour_cost:.2f}')
    points = res.poses[:, :2]
    step = max(1, len(points) // 16)
    print(' '.join('({:.2f},{:.2f})'.format(*world(x, y))
                   for x, y in [*points[:-1:step], points[-1]]))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
