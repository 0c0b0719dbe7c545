"""astar_planner node: /goal_pose on the latest /map from /odometry/filtered -> /plan
(nav_msgs/Path in odom) and /planner/status, replanning when the map, the pose or the
controller say the plan no longer holds (seed section 3.2.4; the logic, the bounds and
the choices are in planner.py, this module converts messages and keeps time). A goal
the map walls off is probed first (a path across the believed-occupied cells, status
``PLANNED ... probe=1``, see planner.py) before it is reported unreachable.

Time: the rate limit and the collision marks' lifetime run on the node's clock (sim
time under the bringup). Planning runs in the callback that asks for it: a 14 x 14 m
map at 5 cm takes well under 0.2 s (tests/planning/test_astar_planner_node.py
measures it), so the executor is never held for seconds. A timer on the steady clock
(``check_period_s``) picks up replans the rate limit deferred.
"""
from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from robovac_sim.nodes.conversions import time_msg, yaw_of
from robovac_sim.nodes.qos import LATCHED
from robovac_sim.ros_params import Param, declare_parameters, positive, run_node
from std_msgs.msg import String

from .astar import warm_up as warm_up_astar
from .config_space import CSpaceConfig, GridGeometry, PlanningConfigError
from .planner import (
    IDLE,
    ODOM_FRAMES,
    PLANNED,
    UNREACHABLE,
    GoalPlanner,
    PlannerConfig,
    Update,
)

NAME = 'astar_planner'
DESCRIPTIONS = {
    'search_factor': 'cells per coarse search block of astar.plan (1..4)',
    'waypoint_spacing_m': 'largest distance between two waypoints of /plan',
    'start_snap_m': 'a start inside the inflated zone moves at most this far',
    'goal_snap_m': 'an impassable goal moves at most this far, else goal_blocked',
    'pad_margin_m': 'unknown cells round start and goal where the map does not reach',
    'max_grid_m': 'largest side of the planning grid',
    'mark_radius_m': 'collision mark drawn as an occupied disc of this radius',
    'mark_lifetime_s': 'sim s a mark outlives its goal (0: its goal only)',
    'max_marks': 'collision marks kept, oldest dropped first',
    'deviation_m': 'pose farther than this from the path: replan',
    'path_hysteresis_m': 'a path is blocked where the clearance drops this far below radius + '
                         'margin',
    'min_replan_period_s': 'sim s between two replans at least',
    'max_replans': 'replans per goal, then UNREACHABLE reason=retries',
    'max_collisions': 'contacts per goal, then UNREACHABLE reason=collisions',
    'max_goal_time_s': 'sim s per goal at most, then UNREACHABLE reason=timeout (0: no limit)',
    'goal_time_base_s': 'sim s of a goal\'s time budget, plus goal_time_per_m_s per metre '
                        'from the robot when it was set, at most max_goal_time_s',
    'goal_time_per_m_s': 'sim s per metre of a goal\'s straight-line distance added to '
                         'goal_time_base_s',
    'max_probes': 'probe plans per goal after a strict no_path, then UNREACHABLE (0: off); '
                  'replans ending in a probe plan do not count against max_replans',
    'probe_cost': 'cost per cell length of believed-occupied cells in a probe plan',
    'probe_depth_power': 'in their inflation probe_cost * depth^this (depth: 1 at the cell, '
                         '0 at radius + margin)',
    'probe_detour_factor': 'probe, too, where the strict plan costs this many times the '
                           'probe plan (a detour through unknown cells; .inf: only after a '
                           'strict no_path)',
    'goal_confirm_m': 'a blocked goal farther than this from the robot is probed, not '
                      'given up (a sonar arc seen from afar smears legs over it)',
    'probe_mark_radius_m': 'occupied cells this near a probe mark are confirmed, not probed again',
    'probe_mark_reach_m': 'a probe mark goes only on believed-occupied cells this near the '
                          'robot when the controller stopped it (nearer: it looked at them)',
    'probe_commit_m': 'a robot this near a probe crossing finishes looking before it takes '
                      'a strict plan longer than the probe path\'s rest by more than this '
                      '(0: off), and a strict path a new map closed this near is looked at '
                      'before a detour',
    'robot_radius_m': 'robot radius',
    'margin_m': 'clearance added to the radius when inflating',
    'occupied_threshold': 'map value (percent) from which a cell is an obstacle',
    'free_threshold': 'map value up to which a cell is known free floor',
    'free_cost': 'cost per cell length on free floor',
    'unknown_cost': 'cost per cell length on unknown cells (.inf: impassable)',
    'soft_cost': 'extra cost at the inflation boundary',
    'soft_range_m': 'distance over which the soft cost falls to 0',
}


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isnan(v)


def _table(config, prefix: str = '') -> list[Param]:
    """One parameter per scalar field; the dataclass checks the ranges."""
    out = []
    for f in fields(config):
        value = getattr(config, f.name)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            rule = 'an integer' if isinstance(value, int) else 'a number'
            out.append(Param(prefix + f.name, value, DESCRIPTIONS.get(f.name, f.name),
                             _number, rule))
    return out


PARAMS = _table(PlannerConfig()) + _table(CSpaceConfig(), 'cspace.') + [
    Param('check_period_s', 0.1, 'wall s between checks for a deferred replan', positive,
          '> 0'),
    Param('diagnostics_period_s', 1.0, 'wall s between /diagnostics', positive, '> 0'),
]


def config_from(p: dict) -> PlannerConfig:
    """PlannerConfig from the declared parameters; PlanningConfigError names the field."""
    try:
        cspace = CSpaceConfig(**{f.name: p[f'cspace.{f.name}'] for f in fields(CSpaceConfig)})
    except PlanningConfigError as err:
        raise PlanningConfigError(f'cspace.{err}') from None
    return PlannerConfig(cspace=cspace, **{f.name: p[f.name] for f in fields(PlannerConfig)
                                           if f.name != 'cspace'})


def path_msg(poses: np.ndarray, stamp) -> Path:
    msg = Path()
    msg.header.stamp = stamp
    msg.header.frame_id = 'odom'
    for x, y, yaw in poses:
        pose = PoseStamped()
        pose.header = msg.header
        pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        pose.pose.orientation.z = math.sin(yaw / 2.0)
        pose.pose.orientation.w = math.cos(yaw / 2.0)
        msg.poses.append(pose)
    return msg


class AStarPlannerNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NAME, **kwargs)
        try:
            self.p = declare_parameters(self, PARAMS)
            self.core = GoalPlanner(config_from(self.p))
            warm_up_astar()             # before the subscriptions: the sim waits for those
        except PlanningConfigError as err:
            self.destroy_node()
            raise SystemExit(f'{NAME}: invalid parameters: {err}') from None
        except Exception:               # ParameterError, a wrongly typed override
            self.destroy_node()
            raise
        self.bad_messages = 0
        self.plan_pub = self.create_publisher(Path, '/plan', 10)
        self.status_pub = self.create_publisher(String, '/planner/status', LATCHED)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(OccupancyGrid, '/map', self._on_map, LATCHED)
        self.create_subscription(PoseStamped, '/goal_pose', self._on_goal, 10)
        self.create_subscription(Odometry, '/odometry/filtered', self._on_odometry, 10)
        self.create_subscription(String, '/controller/status', self._on_controller, LATCHED)
        self.create_subscription(PointStamped, '/controller/collision', self._on_collision, 10)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.p['check_period_s'], self._step, clock=steady)
        self.create_timer(self.p['diagnostics_period_s'], self._publish_diagnostics,
                          clock=steady)
        self.status_pub.publish(String(data=IDLE))

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _bad(self, what: str) -> None:
        self.bad_messages += 1
        self.get_logger().warn(f'{what}: ignored', throttle_duration_sec=5.0)

    def _on_map(self, msg: OccupancyGrid) -> None:
        info = msg.info
        q = info.origin.orientation
        if msg.header.frame_id not in ODOM_FRAMES:
            return self._bad(f'/map in frame {msg.header.frame_id!r}, not odom')
        if abs(yaw_of(q)) > 1e-6 or not all(math.isfinite(v) for v in (q.x, q.y, q.z, q.w)):
            return self._bad('/map origin is rotated')
        if len(msg.data) != info.width * info.height:
            return self._bad(f'/map holds {len(msg.data)} values for {info.width} x '
                             f'{info.height} cells')
        try:
            geometry = GridGeometry(float(info.resolution), float(info.origin.position.x),
                                    float(info.origin.position.y))
            values = np.asarray(msg.data, dtype=np.int8).reshape(info.height, info.width)
            self.core.update_map(values, geometry, self._now())
        except PlanningConfigError as err:
            return self._bad(f'/map: {err}')
        self._step()

    def _on_goal(self, msg: PoseStamped) -> None:
        p, q = msg.pose.position, msg.pose.orientation
        problem = self.core.set_goal(p.x, p.y, self._now(), msg.header.frame_id,
                                     extra=(p.z, q.x, q.y, q.z, q.w))
        if problem:
            self.get_logger().warn(f'goal rejected: {problem}')
        else:
            self.get_logger().info(f'new goal ({p.x:.3f}, {p.y:.3f})')
        self._step()

    def _on_odometry(self, msg: Odometry) -> None:
        if msg.header.frame_id not in ODOM_FRAMES:
            return self._bad(f'/odometry/filtered in frame {msg.header.frame_id!r}, not odom')
        p = msg.pose.pose.position
        yaw = yaw_of(msg.pose.pose.orientation)
        if not all(math.isfinite(v) for v in (p.x, p.y, yaw)):
            return self._bad('/odometry/filtered holds NaN or Inf')
        self.core.update_pose(p.x, p.y, yaw, self._now())
        self._step()

    def _on_controller(self, msg: String) -> None:
        self.core.on_controller_status(msg.data, self._now())
        self._step()

    def _on_collision(self, msg: PointStamped) -> None:
        if msg.header.frame_id not in ODOM_FRAMES:
            return self._bad(f'/controller/collision in frame {msg.header.frame_id!r}, '
                             'not odom')
        if not self.core.add_obstacle_mark(msg.point.x, msg.point.y, self._now()):
            return self._bad('/controller/collision holds NaN or Inf')
        self.get_logger().info(f'collision mark at ({msg.point.x:.2f}, {msg.point.y:.2f})')
        self._step()

    def _step(self) -> None:
        update = self.core.step(self._now())
        if update is not None:
            self._publish(update)

    def _publish(self, update: Update) -> None:
        if update.path is not None:
            self.plan_pub.publish(path_msg(update.path, self.get_clock().now().to_msg()))
        self.status_pub.publish(String(data=update.status))
        # one call site per severity: rclpy's logger refuses a site that changes it
        if update.message and update.warning:
            self.get_logger().warn(update.message)
        elif update.message:
            self.get_logger().info(update.message)

    def _publish_diagnostics(self) -> None:
        core = self.core
        status = DiagnosticStatus(name=f'{NAME}: A* planner', hardware_id='robovac')
        if core.state == UNREACHABLE or self.bad_messages:
            status.level = DiagnosticStatus.WARN
        else:
            status.level = DiagnosticStatus.OK
        status.message = (f'unreachable: {core.reason}' if core.state == UNREACHABLE
                          else core.state.lower() if core.state != PLANNED else 'following')
        values = dict(core.diagnostics(), bad_messages=self.bad_messages)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = time_msg(self._now())
        self.diag_pub.publish(msg)


NODE_CLASS = AStarPlannerNode


def main(args=None):
    run_node(AStarPlannerNode, args)


if __name__ == '__main__':
    main()
