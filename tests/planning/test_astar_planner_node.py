"""The astar_planner node in-process, in its own ROS domain: goal -> /plan and
/planner/status as the motion contract says, replans on a blocking map, the
controller's reports and collision marks, the bounds, rejected goals, /diagnostics, the
plan time on a 14 x 14 m map, and clear errors on bad parameters."""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from robovac_planning.astar_planner_node import AStarPlannerNode
from robovac_planning.config_space import OCCUPIED
from robovac_sim.nodes.qos import LATCHED
from std_msgs.msg import String

RES = 0.05


class Harness:
    """The planner node and a test node with the contract's other ends, one executor."""

    def __init__(self, ctx, **params):
        overrides = [Parameter(k, value=v) for k, v in
                     dict(min_replan_period_s=0.0, diagnostics_period_s=0.2, **params).items()]
        self.planner = AStarPlannerNode(context=ctx, parameter_overrides=overrides)
        self.node = rclpy.create_node('planner_tester', context=ctx)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.planner)
        self.executor.add_node(self.node)
        n = self.node
        self.map_pub = n.create_publisher(OccupancyGrid, '/map', LATCHED)
        self.goal_pub = n.create_publisher(PoseStamped, '/goal_pose', 10)
        self.odom_pub = n.create_publisher(Odometry, '/odometry/filtered', 10)
        self.controller_pub = n.create_publisher(String, '/controller/status', LATCHED)
        self.collision_pub = n.create_publisher(PointStamped, '/controller/collision', 10)
        self.plans, self.statuses, self.diagnostics = [], [], []
        n.create_subscription(PathMsg, '/plan', self.plans.append, 10)
        n.create_subscription(String, '/planner/status', lambda m: self.statuses.append(m.data),
                              LATCHED)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        pubs = (self.map_pub, self.goal_pub, self.odom_pub, self.controller_pub,
                self.collision_pub)
        self.spin_until(lambda: all(p.get_subscription_count() for p in pubs)
                        and self.statuses == ['IDLE'], 10, 'the planner node')

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name.startswith('astar_planner'):
                self.diagnostics.append({kv.key: kv.value for kv in status.values})

    def spin_until(self, condition, timeout_s, what):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
            if condition():
                return
        raise AssertionError(f'timed out waiting for {what}; statuses: {self.statuses[-5:]}')

    def status_matching(self, prefix, suffix='', timeout_s=10):
        """Spin until the latest status starts with prefix and ends with suffix."""
        self.spin_until(lambda: self.statuses and self.statuses[-1].startswith(prefix)
                        and self.statuses[-1].endswith(suffix), timeout_s,
                        f'status {prefix!r}...{suffix!r}')
        return self.statuses[-1]

    def send_map(self, occ, origin=(0.0, 0.0), frame='odom'):
        msg = OccupancyGrid()
        msg.header.frame_id = frame
        msg.info.resolution = RES
        msg.info.height, msg.info.width = occ.shape
        msg.info.origin.position.x, msg.info.origin.position.y = origin
        msg.info.origin.orientation.w = 1.0
        msg.data = np.ascontiguousarray(occ, dtype=np.int8).ravel().tolist()
        self.map_pub.publish(msg)

    def send_pose(self, x, y, yaw=0.0):
        msg = Odometry()
        msg.header.frame_id = 'odom'
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(x), float(y)
        msg.pose.pose.orientation.z = math.sin(yaw / 2)
        msg.pose.pose.orientation.w = math.cos(yaw / 2)
        self.odom_pub.publish(msg)

    def send_goal(self, x, y, frame='odom'):
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        msg.pose.orientation.w = 1.0
        self.goal_pub.publish(msg)

    def send_controller(self, line):
        self.controller_pub.publish(String(data=line))

    def send_collision(self, x, y):
        msg = PointStamped()
        msg.header.frame_id = 'odom'
        msg.point.x, msg.point.y = float(x), float(y)
        self.collision_pub.publish(msg)

    def wait_inputs(self, maps=1):
        """Map and pose arrive on other topics than the goal: wait until the node has
        them, so that the goal is planned at once (otherwise WAITING comes first)."""
        core = self.planner.core
        self.spin_until(lambda: core.maps >= maps and core.pose is not None, 5, 'map and pose')

    def wait_plans(self, count, timeout_s=10):
        self.spin_until(lambda: len(self.plans) >= count, timeout_s, f'{count} /plan messages')
        return self.plans[count - 1]

    def close(self):
        self.executor.shutdown()
        self.planner.destroy_node()
        self.node.destroy_node()


@pytest.fixture
def harness(context):
    made = []

    def make(**params):
        made.append(Harness(context, **params))
        return made[-1]
    yield make
    for h in made:
        h.close()


def room(w=80, h=60):
    occ = np.zeros((h, w), dtype=np.int8)
    occ[:2, :] = occ[-2:, :] = occ[:, :2] = occ[:, -2:] = OCCUPIED
    return occ


def xy(path):
    return np.array([(p.pose.position.x, p.pose.position.y) for p in path.poses])


def yaw(q):
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def test_goal_to_plan_replan_on_blocked_and_success(harness):
    h = harness()
    h.send_map(room())
    h.send_pose(0.5, 1.5)
    h.wait_inputs()
    h.send_goal(3.5, 1.5)
    status = h.status_matching('PLANNED')
    assert status.startswith('PLANNED goal=3.500,1.500 length=3.00 cost=')
    assert status.endswith(' replans=0')
    path = h.wait_plans(1)
    assert path.header.frame_id == 'odom' and all(p.header.frame_id == 'odom'
                                                  for p in path.poses)
    pts = xy(path)
    assert pts[0] == pytest.approx([0.5, 1.5]) and pts[-1] == pytest.approx([3.5, 1.5])
    assert np.hypot(*np.diff(pts, axis=0).T).max() <= 0.25 + 1e-9
    assert all(yaw(p.pose.orientation) == pytest.approx(0.0, abs=1e-9) for p in path.poses)
    # the controller cannot go on: a new plan, counted
    h.send_controller('BLOCKED goal=3.500,1.500')
    assert h.status_matching('PLANNED goal=3.500,1.500', 'replans=1')
    h.wait_plans(2)
    h.send_controller('GOAL_REACHED goal=3.500,1.500')
    assert h.status_matching('SUCCEEDED') == 'SUCCEEDED goal=3.500,1.500'
    # idle: a pose far off the path plans nothing
    h.send_pose(0.5, 0.5)
    h.spin_until(lambda: h.diagnostics and h.diagnostics[-1]['state'] == 'SUCCEEDED', 5,
                 'diagnostics')
    assert len(h.plans) == 2
    d = h.diagnostics[-1]
    assert d['goal'] == '3.500,1.500' and d['replans'] == '1'
    assert float(d['last_plan_ms']) > 0


def test_map_change_and_collision_marks_replan_until_the_collision_bound(harness):
    h = harness(max_collisions=2)
    occ = room()
    h.send_map(occ)
    h.send_pose(0.5, 1.5)
    h.wait_inputs()
    h.send_goal(3.5, 1.5)
    h.status_matching('PLANNED')
    h.wait_plans(1)
    occ[28:32, 50:54] = OCCUPIED            # the map closes the straight path
    h.send_map(occ)
    assert h.status_matching('PLANNED', 'replans=1')
    pts = xy(h.wait_plans(2))
    assert np.abs(pts[:, 1] - 1.5).max() > 0.2                 # goes round it
    h.send_pose(*pts[2])
    h.send_collision(*(pts[3] + [0.1, 0.0]))
    assert h.status_matching('PLANNED', 'replans=2')
    h.wait_plans(3)
    h.send_collision(*pts[4])
    assert h.status_matching('UNREACHABLE') == 'UNREACHABLE goal=3.500,1.500 reason=collisions'
    assert len(h.wait_plans(4).poses) == 0   # stop
    h.spin_until(lambda: h.diagnostics and h.diagnostics[-1]['state'] == 'UNREACHABLE', 5,
                 'diagnostics')
    assert h.diagnostics[-1]['collisions'] == '2'
    assert h.diagnostics[-1]['collision_marks'] == '2'


def test_waiting_invalid_and_blocked_goals(harness):
    h = harness(max_probes=0)               # a walled-off goal: no_path at once
    h.send_goal(3.5, 1.5)                   # no map, no pose yet
    assert h.status_matching('WAITING') == 'WAITING goal=3.500,1.500'
    assert len(h.wait_plans(1).poses) == 0
    h.send_goal(math.nan, 1.0)
    assert h.status_matching('UNREACHABLE') == 'UNREACHABLE goal=nan,1.000 reason=invalid_goal'
    h.wait_plans(2)
    h.send_goal(1.0, 1.0, frame='map')
    h.spin_until(lambda: h.statuses[-1] == 'UNREACHABLE goal=1.000,1.000 reason=invalid_goal',
                 5, 'the goal in the map frame rejected')
    h.send_map(room())
    h.send_pose(0.5, 1.5)
    h.wait_inputs()
    h.send_goal(3.95, 1.5, frame='')        # '' is odom; the goal lies in the wall
    h.spin_until(lambda: h.statuses[-1] == 'UNREACHABLE goal=3.950,1.500 reason=goal_blocked',
                 5, 'goal_blocked')
    h.send_goal(4.8, 1.5)                   # beyond the map and its wall: no way there
    h.spin_until(lambda: h.statuses[-1] == 'UNREACHABLE goal=4.800,1.500 reason=no_path',
                 5, 'no_path')
    h.send_map(room(), frame='map')         # a foreign map is ignored and counted
    h.spin_until(lambda: h.diagnostics and h.diagnostics[-1]['bad_messages'] == '1', 5,
                 'the bad map counted')


def test_probe_round_trip_across_a_wall_the_map_holds_closed(harness):
    h = harness()
    occ = room()
    occ[:, 39:41] = OCCUPIED                # x 1.95..2.05, its 0.45 m gap mapped closed
    h.send_map(occ)
    h.send_pose(0.5, 1.5)
    h.wait_inputs()
    h.send_goal(3.5, 1.5)
    status = h.status_matching('PLANNED', 'replans=0 probe=1')
    assert status.startswith('PLANNED goal=3.500,1.500 length=')
    pts = xy(h.wait_plans(1))
    assert pts[0] == pytest.approx([0.5, 1.5]) and pts[-1] == pytest.approx([3.5, 1.5])
    # the controller held the robot in front of the wall: a probe mark, the next probe
    h.send_pose(1.75, 1.525)
    h.send_controller('BLOCKED goal=3.500,1.500')
    h.status_matching('PLANNED', 'replans=1 probe=1')
    second = xy(h.wait_plans(2))
    assert np.abs(second[:, 1] - 1.525).max() > 0.1       # crosses elsewhere
    # the robot looked: the map opens the gap, the strict plan follows at once
    occ[26:35, 39:41] = 0
    h.send_map(occ)
    h.status_matching('PLANNED', 'replans=2 probe=0')
    h.wait_plans(3)
    h.spin_until(lambda: h.diagnostics and h.diagnostics[-1]['probing'] == '0', 5,
                 'diagnostics')
    d = h.diagnostics[-1]
    assert d['probes'] == '2' and d['probe_marks'] == '1'


def test_a_plan_across_a_14_by_14_m_map_reaches_the_goal_and_reports_its_time(harness):
    # the time itself is a benchmark's (benchmarks/astar.py, benchmarks/cycle_costs.py)
    h = harness()
    rng = np.random.default_rng(2)
    n = 280
    occ = np.zeros((n, n), dtype=np.int8)
    occ[:2, :] = occ[-2:, :] = occ[:, :2] = occ[:, -2:] = OCCUPIED
    for x in (90, 190):
        occ[:, x:x + 2] = OCCUPIED
        gap = int(rng.integers(10, 250))
        occ[gap:gap + 18, x:x + 2] = 0
    for _ in range(25):
        fh, fw = rng.integers(8, 40, 2)
        y, x = rng.integers(2, n - fh - 2), rng.integers(2, n - fw - 2)
        occ[y:y + fh, x:x + fw] = OCCUPIED
    occ[8:22, 8:22] = occ[258:272, 258:272] = 0
    h.send_map(occ, origin=(-7.0, -7.0))
    h.send_pose(-6.3, -6.3)
    h.wait_inputs()
    h.send_goal(6.3, 6.3)
    h.status_matching('PLANNED')
    path = xy(h.wait_plans(1))
    assert np.hypot(*(path[-1] - (6.3, 6.3))) < 0.05
    assert np.hypot(*(path[0] - (-6.3, -6.3))) < 0.3
    h.spin_until(lambda: h.diagnostics and h.diagnostics[-1]['state'] == 'PLANNED', 5,
                 'diagnostics')
    assert float(h.diagnostics[-1]['last_plan_ms']) > 0.0


@pytest.mark.parametrize('name, value, words', [
    ('deviation_m', -1.0, 'deviation_m'),
    ('cspace.margin_m', -0.1, 'cspace.margin_m'),
    ('max_replans', -2, 'max_replans'),
    ('goal_snap_m', math.nan, "'goal_snap_m'"),
])
def test_bad_parameters_stop_the_node_with_a_clear_message(context, name, value, words):
    with pytest.raises((SystemExit, ValueError)) as err:
        node = AStarPlannerNode(context=context,
                                parameter_overrides=[Parameter(name, value=value)])
        node.destroy_node()
    assert words in str(err.value) and 'astar_planner' in str(err.value)


def test_bringup_yaml_lists_every_parameter_with_its_default(context):
    import yaml
    from robovac_planning.astar_planner_node import PARAMS
    config = Path(__file__).resolve().parents[2] / \
        'src/robovac_bringup/robovac_bringup/config/robovac.yaml'
    section = yaml.safe_load(config.read_text())['astar_planner']['ros__parameters']

    def flat(d, prefix=''):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from flat(v, f'{prefix}{k}.')
            else:
                yield f'{prefix}{k}', v
    values = dict(flat(section))
    assert values == {p.name: p.default for p in PARAMS}
    node = AStarPlannerNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in values.items()])
    assert node.core.config.cspace.unknown_cost == values['cspace.unknown_cost']
    node.destroy_node()
