"""Goal sequencer: a TEST FIXTURE, not part of the robot's stack.

It stands in for the mission in go-to-goal runs (``robovac-bringup --goals``, ``make
bench-motion``): after the IMU calibration it sends the planner one goal after another
on /goal_pose and waits, for each, until the stack reports an outcome (the planner's
SUCCEEDED or UNREACHABLE, the controller's FAILED) or the goal's sim-time limit runs
out. Goals are given in the world frame; the robot's odom frame is its start pose, so
they are sent moved into it. Being a simulator-side fixture it may read
/sim/ground_truth: each goal's record (goals.jsonl in the run folder) holds the true
pose at the start and the end, so the benchmark can judge "reached" against ground
truth, not against the estimate (the estimate's own distance to the goal is recorded
next to it: the controller's part of the miss, the rest is localization's). After the last goal it publishes DONE on
/robovac/state, which ends the run.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu
from std_msgs.msg import String

from ..ros_params import Param, declare_parameters, positive
from .conversions import stamp_s, time_msg, yaw_of
from .lockstep_driver import run_driver
from .mission_state import MissionState
from .qos import LATCHED, RELIABLE

PARAMS = [
    Param('goals', [''], "goals in the world frame, one 'x y' per entry", kind=list),
    Param('goal_timeout_s', 180.0, 'sim s allowed per goal before it is recorded as a '
          'timeout and the next one is sent', positive, '> 0'),
    Param('settle_s', 1.0, 'sim s to stand after calibration and between goals',
          lambda v: v >= 0, '>= 0'),
    Param('resend_s', 1.0, 'sim s without a planner status naming the goal before it is '
          'sent again (DDS drops a message sent before both ends have matched)',
          positive, '> 0'),
    Param('output_dir', '', 'folder for goals.jsonl ("" writes nothing)'),
]

OUTCOMES = {'SUCCEEDED', 'UNREACHABLE', 'FAILED'}


def parse_goals(entries: list[str]) -> list[tuple[float, float]]:
    """'x y' strings -> points; raises ValueError naming the bad entry."""
    goals = []
    for i, entry in enumerate(e for e in entries if e.strip()):
        parts = entry.replace(',', ' ').split()
        try:
            x, y = (float(v) for v in parts)
        except ValueError:
            raise ValueError(f"goals[{i}] = {entry!r}: expected 'x y'") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f'goals[{i}] = {entry!r}: not finite')
        goals.append((x, y))
    return goals


def parse_status(text: str) -> tuple[str, dict]:
    """'STATE key=value ...' -> ('STATE', {key: value})."""
    words = text.split()
    if not words:
        return '', {}
    fields = dict(w.split('=', 1) for w in words[1:] if '=' in w)
    return words[0], fields


def to_odom(point, origin) -> tuple[float, float]:
    """A world point in the frame whose world pose is ``origin`` (x, y, yaw)."""
    dx, dy = point[0] - origin[0], point[1] - origin[1]
    c, s = math.cos(origin[2]), math.sin(origin[2])
    return c * dx + s * dy, -s * dx + c * dy


class GoalSequencer(Node):
    def __init__(self, **kwargs):
        super().__init__('goal_sequencer', **kwargs)
        self.p = declare_parameters(self, PARAMS)
        try:
            self.goals = parse_goals(self.p['goals'])
        except ValueError as err:
            raise SystemExit(f'goal_sequencer: parameter {err}') from None
        self.out = Path(self.p['output_dir']) if self.p['output_dir'] else None
        if self.out is not None:
            self.out.mkdir(parents=True, exist_ok=True)
            (self.out / 'goals.jsonl').write_text('')
        self.goal_pub = self.create_publisher(PoseStamped, '/goal_pose', 10)
        self.mission_state = MissionState(self)
        self.create_subscription(Odometry, '/sim/ground_truth', self._on_truth, RELIABLE)
        self.create_subscription(Imu, '/imu/data', self._on_imu, qos_profile_sensor_data)
        self.create_subscription(Odometry, '/odometry/filtered', self._on_estimate, 10)
        self.create_subscription(String, '/planner/status', self._on_planner, LATCHED)
        self.create_subscription(String, '/controller/status', self._on_controller, LATCHED)
        self.calibrated = False
        self.origin = None              # world pose of odom: the start pose
        self.truth = None               # (t, x, y, yaw)
        self.estimate = None            # (x, y) of /odometry/filtered, odom frame
        self.index = -1                 # goal being driven to
        self.sent_t = None
        self.next_t = None              # when to send the next goal
        self.outcome = None             # (state, fields) that ended the current goal
        self.record = None
        self.acknowledged = False       # a planner status named the goal in flight
        self.goal_msg = None            # ... and what was sent, to send again until then
        self.last_send_t = None
        self.mission_state.set('CALIBRATING')

    def _on_imu(self, _msg) -> None:
        self.calibrated = True

    def _on_estimate(self, msg: Odometry) -> None:
        self.estimate = (msg.pose.pose.position.x, msg.pose.pose.position.y)

    def _matches(self, fields: dict) -> bool:
        """The status is about the goal in flight (same coordinates as sent)."""
        if self.record is None or 'goal' not in fields:
            return False
        try:
            gx, gy = (float(v) for v in fields['goal'].split(','))
        except ValueError:
            return False
        sx, sy = self.record['goal_odom']
        return math.hypot(gx - sx, gy - sy) < 2e-3

    def _on_planner(self, msg: String) -> None:
        state, fields = parse_status(msg.data)
        if self._matches(fields):
            self.acknowledged = True
        if state in ('SUCCEEDED', 'UNREACHABLE') and self._matches(fields):
            self.outcome = self.outcome or (state, fields)

    def _on_controller(self, msg: String) -> None:
        state, fields = parse_status(msg.data)
        if state == 'FAILED' and self._matches(fields):
            self.outcome = self.outcome or (state, fields)

    def _on_truth(self, msg: Odometry) -> None:
        t = stamp_s(msg.header.stamp)
        p = msg.pose.pose
        self.truth = (t, p.position.x, p.position.y, yaw_of(p.orientation))
        if self.origin is None:
            self.origin = self.truth[1:]
        if not self.calibrated or self.mission_state.state == 'DONE':
            return
        if self.next_t is None:
            self.next_t = t + self.p['settle_s']
            self.mission_state.set('CLEANING')
        if self.record is not None:
            timed_out = t - self.sent_t > self.p['goal_timeout_s']
            if self.outcome is not None or timed_out:
                self._finish(('TIMEOUT', {}) if self.outcome is None else self.outcome)
                self.next_t = t + self.p['settle_s']
            elif not self.acknowledged and t - self.last_send_t >= self.p['resend_s']:
                # the subscription count said the planner listens, but its reader had not
                # matched this writer yet (a loaded machine: in two bench runs side by side
                # living_room's first goal was lost so in both seeds, the robot standing)
                self.last_send_t = t
                self.goal_pub.publish(self.goal_msg)
                self.get_logger().warn(f'goal {self.index + 1}: no planner status names it '
                                       f'after {t - self.sent_t:.1f} s: sent again')
            return
        if t + 1e-9 >= self.next_t:
            self._send_next(t)

    def _send_next(self, t: float) -> None:
        self.index += 1
        if self.index >= len(self.goals):
            self.mission_state.set('DONE')
            return
        if self.goal_pub.get_subscription_count() == 0:
            self.index -= 1           # the planner is not listening yet: try next tick
            return
        goal = self.goals[self.index]
        gx, gy = to_odom(goal, self.origin)
        gx, gy = round(gx, 3), round(gy, 3)     # what the status lines print back
        msg = PoseStamped()
        msg.header.stamp = time_msg(t)
        msg.header.frame_id = 'odom'
        msg.pose.position.x, msg.pose.position.y = gx, gy
        msg.pose.orientation.w = 1.0
        self.outcome = None
        self.acknowledged = False
        self.goal_msg = msg
        self.sent_t = self.last_send_t = t
        self.record = {'index': self.index, 'goal_world': list(goal), 'goal_odom': [gx, gy],
                       't_start': t, 'start_truth': list(self.truth[1:])}
        self.goal_pub.publish(msg)
        self.get_logger().info(f'goal {self.index + 1}/{len(self.goals)}: world '
                               f'({goal[0]:.2f}, {goal[1]:.2f}), odom ({gx:.3f}, {gy:.3f})')

    def _finish(self, outcome) -> None:
        state, fields = outcome
        t, x, y, yaw = self.truth
        rec = self.record
        gx, gy = rec['goal_world']
        rec.update(t_end=t, end_truth=[x, y, yaw], outcome=state,
                   reason=fields.get('reason', ''),
                   distance_to_goal_m=math.hypot(x - gx, y - gy),
                   estimate_distance_to_goal_m=None if self.estimate is None else
                   math.dist(self.estimate, rec['goal_odom']))
        self.get_logger().info(f"goal {rec['index'] + 1}: {state} {rec['reason']} after "
                               f"{t - rec['t_start']:.1f} s, {rec['distance_to_goal_m']:.3f} m "
                               'from the goal (ground truth)')
        if self.out is not None:
            with open(self.out / 'goals.jsonl', 'a') as f:
                f.write(json.dumps(rec) + '\n')
        self.record = None


NODE_CLASS = GoalSequencer


def main(args=None):
    run_driver(GoalSequencer, args)


if __name__ == '__main__':
    main()
