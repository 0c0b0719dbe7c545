"""The pid_controller node in-process, in its own ROS domain: a test node plays the world
(the /clock, the sensors, the tick) on one SingleThreadedExecutor with it, and every
step waits for a condition with a wall-clock timeout. Checked: one /wheel_duty per
/joint_states, zeros until the pose and the sensors are there, following a /plan to
GOAL_REACHED with /cmd_vel and the latched status, its own /cmd_vel told from an
external one, the override and its timeout, a stall reported on /controller/collision
with the back-off, the /map's orientation in the predictive check, bad input, the
parameters (YAML = declared defaults, bad values stop the node with their name) and
/diagnostics."""
from __future__ import annotations

import math
import os
import random
import time
from pathlib import Path

import pytest
import yaml

rclpy = pytest.importorskip('rclpy')
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from robovac_planning.pid_controller_node import MAP_QOS, PARAMS, PidControllerNode
from robovac_sim.nodes.conversions import time_msg
from robovac_sim.nodes.qos import LATCHED, RELIABLE
from robovac_sim.ros_params import ParameterError
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, Range
from std_msgs.msg import Float64MultiArray, String

YAML = Path(__file__).resolve().parents[2] / 'src/robovac_bringup/robovac_bringup/config/robovac.yaml'
DT = 0.05
WHEEL_R = 0.035


def spin_until(executor, condition, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        executor.spin_once(timeout_sec=0.02)
    raise AssertionError(f'timed out waiting for {what}')


class World:
    """The test node: publishes what the drivers and the UKF would, collects the
    controller's output."""

    def __init__(self, ctx, node, executor):
        self.ctrl, self.executor = node, executor
        t = self.node = rclpy.create_node('world_stub', context=ctx)
        executor.add_node(t)
        self.clock_pub = t.create_publisher(Clock, '/clock', 10)
        self.joint_pub = t.create_publisher(JointState, '/joint_states', qos_profile_sensor_data)
        self.odom_pub = t.create_publisher(Odometry, '/odometry/filtered', 10)
        self.imu_pub = t.create_publisher(Imu, '/imu/data', qos_profile_sensor_data)
        self.plan_pub = t.create_publisher(PathMsg, '/plan', 10)
        self.map_pub = t.create_publisher(OccupancyGrid, '/map', MAP_QOS)
        self.cmd_pub = t.create_publisher(Twist, '/cmd_vel', 10)
        self.range_pubs = {f'{kind}_{n}': t.create_publisher(Range, f'/{kind}/{n}',
                                                            qos_profile_sensor_data)
                           for kind, names in (('sonar', ('left', 'center', 'right')),
                                               ('cliff', ('left', 'right'))) for n in names}
        self.duties, self.statuses, self.cmds, self.collisions, self.diags = [], [], [], [], []
        t.create_subscription(Float64MultiArray, '/wheel_duty',
                              lambda m: self.duties.append(tuple(m.data)), RELIABLE)
        t.create_subscription(String, '/controller/status',
                              lambda m: self.statuses.append(m.data), LATCHED)
        t.create_subscription(Twist, '/cmd_vel',
                              lambda m: self.cmds.append((m.linear.x, m.angular.z)), 10)
        t.create_subscription(PointStamped, '/controller/collision', self.collisions.append, 10)
        t.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append, 10)
        self.t = 1.0
        self.pose = (0.0, 0.0, 0.0)
        self.wheels = (0.0, 0.0)            # rim speeds the encoders report
        self.sensors = True
        self.sent = 0
        spin_until(executor, lambda: self.joint_pub.get_subscription_count() > 0
                   and node.count_subscribers('/wheel_duty') > 0 and self.statuses,
                   20, 'the controller and the test node to discover each other')

    def spin_until(self, condition, what, timeout_s=10.0):
        spin_until(self.executor, condition, timeout_s, what)

    def set_clock(self, t):
        self.clock_pub.publish(Clock(clock=time_msg(t)))
        self.spin_until(lambda: abs(self.ctrl.get_clock().now().nanoseconds * 1e-9 - t) < 1e-6,
                        f'the clock at {t}')

    def tick(self, accel=0.0, gyro=0.0):
        """One lockstep tick: clock, sensors and pose stamped t, then /joint_states;
        waits until the sensors are in and the tick is answered."""
        self.t = round(self.t + DT, 9)
        t, stamp = self.t, time_msg(self.t)
        self.set_clock(t)
        expect = {'imu'}
        imu = Imu()
        imu.header.stamp = stamp
        imu.linear_acceleration.x, imu.angular_velocity.z = accel, gyro
        self.imu_pub.publish(imu)
        if self.pose is not None:
            odom = Odometry()
            odom.header.stamp, odom.header.frame_id = stamp, 'odom'
            x, y, th = self.pose
            p = odom.pose.pose
            p.position.x, p.position.y = x, y
            p.orientation.z, p.orientation.w = math.sin(th / 2), math.cos(th / 2)
            self.odom_pub.publish(odom)
            expect.add('odometry')
        if self.sensors:
            for name, pub in self.range_pubs.items():
                msg = Range()
                msg.header.stamp, msg.header.frame_id = stamp, name
                msg.range = math.inf if name.startswith('sonar') else 0.03
                pub.publish(msg)
                expect.add(name)
        self.spin_until(lambda: all(self.ctrl.stamps.get(s) == t for s in expect),
                        f'the inputs of tick {t}')
        self.send_joints(t)
        return self.duties[-1]

    def send_joints(self, t, names=('left_wheel_joint', 'right_wheel_joint'), velocity=None):
        js = JointState()
        js.header.stamp = time_msg(t)
        js.name = list(names)
        js.position = [0.0, 0.0]
        js.velocity = velocity if velocity is not None else [w / WHEEL_R for w in self.wheels]
        self.joint_pub.publish(js)
        self.sent += 1
        self.spin_until(lambda: len(self.duties) >= self.sent, f'the /wheel_duty of tick {t}')
        # exactly one answer: nothing more arrives for this tick
        assert len(self.duties) == self.sent

    def plan(self, points, frame='odom'):
        msg = PathMsg()
        msg.header.frame_id = frame
        for x, y in points:
            ps = PoseStamped()
            ps.header.frame_id = frame
            ps.pose.position.x, ps.pose.position.y = float(x), float(y)
            ps.pose.orientation.w = 1.0
            msg.poses.append(ps)
        self.plan_pub.publish(msg)

    def status(self, expected, what=None):
        self.spin_until(lambda: self.statuses and self.statuses[-1] == expected,
                        what or f'status {expected!r}')


@pytest.fixture
def graph(monkeypatch):
    domain = random.Random(os.getpid() ^ time.time_ns()).randint(100, 200)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    executor = SingleThreadedExecutor(context=ctx)
    made = []

    def make(**overrides):
        params = [Parameter('use_sim_time', value=True),
                  Parameter('diagnostics_period_s', value=0.2)]
        params += [Parameter(k, value=v) for k, v in overrides.items()]
        node = PidControllerNode(context=ctx, parameter_overrides=params)
        executor.add_node(node)
        made.append(node)
        world = World(ctx, node, executor)
        made.append(world.node)
        return node, world

    yield make, ctx
    executor.shutdown()
    for node in made:
        node.destroy_node()
    rclpy.shutdown(context=ctx)


def test_every_tick_is_answered_once_with_zeros_until_pose_and_sensors(graph):
    make, _ = graph
    node, w = make()
    assert w.statuses == ['IDLE']                                 # latched at start-up
    w.plan([(0.0, 0.0), (1.0, 0.0)])
    w.status('FOLLOWING goal=1.000,0.000')
    w.pose, w.sensors = None, False
    assert all(w.tick() == (0.0, 0.0) for _ in range(3))          # no pose, blind
    w.pose = (0.0, 0.0, 0.0)
    assert all(w.tick() == (0.0, 0.0) for _ in range(3))          # blind: the silence rule
    assert 'stale:sonar/left' in node.core.last_reasons
    w.sensors = True
    duty = w.tick()
    assert duty[0] > 0.1 and duty[1] > 0.1                        # off it goes
    assert len(w.duties) == w.sent == 7


def test_follows_a_plan_to_the_goal_and_tells_its_own_cmd_vel_from_outside(graph):
    make, _ = graph
    node, w = make()
    w.plan([(0.0, 0.0), (1.0, 0.0)])
    w.status('FOLLOWING goal=1.000,0.000')
    for _ in range(5):
        duty = w.tick()
    assert duty[0] > 0.2 and duty[1] > 0.2
    w.spin_until(lambda: len(w.cmds) >= 5 and node.counts['own_echoes'] >= 5,
                 'its own /cmd_vel back')
    assert all(v > 0.0 for v, _ in w.cmds)
    assert node.counts['external_commands'] == 0     # its own messages did not override
    assert node.core.last_output.source == 'pid'
    w.pose = (1.0, 0.0, 0.0)                          # the robot got there
    w.tick()
    w.status('GOAL_REACHED goal=1.000,0.000')
    assert w.tick() == (0.0, 0.0)
    w.plan([])                                        # an empty plan: stop, IDLE
    w.status('IDLE')
    assert w.tick() == (0.0, 0.0)


def test_external_cmd_vel_overrides_while_fresh_and_nan_is_dropped(graph):
    make, _ = graph
    node, w = make(**{'motion.cmd_vel_timeout_s': 0.5})
    w.tick()
    cmd = Twist()
    cmd.linear.x, cmd.angular.z = 0.15, 0.0
    w.cmd_pub.publish(cmd)
    w.spin_until(lambda: node.counts['external_commands'] == 1, 'the external /cmd_vel')
    duty = w.tick()
    assert duty[0] > 0.05 and node.core.last_output.source == 'external'
    assert w.statuses[-1] == 'IDLE'
    for _ in range(10):                               # 0.5 s of sim time later: expired
        duty = w.tick()
    assert duty == (0.0, 0.0) and node.core.last_output.source == 'none'
    cmd.linear.x = math.nan
    w.cmd_pub.publish(cmd)
    w.spin_until(lambda: node.counts['external_dropped'] == 1, 'the NaN /cmd_vel dropped')
    assert w.tick() == (0.0, 0.0)


def test_a_stall_is_reported_on_controller_collision_and_the_robot_backs_off(graph):
    make, _ = graph
    node, w = make()
    w.pose = (0.5, 0.2, math.pi / 2)
    w.plan([(0.5, 0.2), (0.5, 2.0)])
    w.status('FOLLOWING goal=0.500,2.000')
    for _ in range(40):                                # wheels held still: a stall
        w.tick()
        if w.collisions:
            break
    w.spin_until(lambda: w.collisions, '/controller/collision')
    point = w.collisions[0]
    assert point.header.frame_id == 'odom'
    assert (point.point.x, point.point.y) == (pytest.approx(0.5, abs=1e-9),
                                              pytest.approx(0.2 + 0.165, abs=1e-9))
    w.status('COLLISION goal=0.500,2.000 count=1')
    duty = w.tick()
    assert duty[0] < 0.0 and duty[1] < 0.0              # backing off
    assert node.core.last_output.cmd[0] == pytest.approx(-0.08)


def test_the_map_is_read_in_its_own_orientation_for_the_predictive_check(graph):
    make, _ = graph
    node, w = make()
    w.tick()                                              # the clock is running
    grid = OccupancyGrid()
    grid.header.frame_id = 'odom'
    grid.info.resolution, grid.info.width, grid.info.height = 0.05, 40, 20   # 2 m x 1 m
    grid.info.origin.position.x, grid.info.origin.position.y = -1.0, -0.5
    grid.info.origin.orientation.w = 1.0
    # row-major [iy, ix]: a wall at x >= 0.3 (columns 26..39), over every row
    grid.data = [100 if ix >= 26 else 0 for iy in range(20) for ix in range(40)]
    w.map_pub.publish(grid)
    w.spin_until(lambda: node.counts['map_updates'] == 1, 'the map')
    cmd = Twist()
    for heading, blocked in ((0.0, True), (math.pi, False)):
        w.pose = (0.0, 0.0, heading)
        cmd.linear.x = 0.2 + 0.01 * heading               # distinct from any own echo
        w.cmd_pub.publish(cmd)
        n = node.counts['external_commands']
        w.spin_until(lambda n=n: node.counts['external_commands'] == n + 1, 'the command')
        w.tick()
        predicted = any(r.startswith('predict:') for r in node.core.last_reasons)
        assert predicted == blocked, (heading, node.core.last_output)


def test_bad_input_is_counted_and_every_tick_still_answered(graph):
    make, _ = graph
    node, w = make()
    w.tick()
    odom = Odometry()
    odom.pose.pose.position.x = math.nan
    w.odom_pub.publish(odom)
    imu = Imu()
    imu.linear_acceleration.x = math.inf
    w.imu_pub.publish(imu)
    w.plan([(0.0, 0.0), (1.0, 0.0)], frame='map')       # not odom
    w.spin_until(lambda: node.counts['bad_messages'] >= 3, 'the bad messages counted')
    assert w.statuses[-1] == 'IDLE'
    w.plan([(0.0, 0.0), (math.nan, 1.0)])               # refused: stop
    w.spin_until(lambda: node.counts['bad_messages'] >= 4, 'the NaN plan refused')
    grid = OccupancyGrid()
    grid.info.resolution, grid.info.width, grid.info.height = 0.05, 2, 2
    grid.info.origin.orientation.z, grid.info.origin.orientation.w = 0.7071, 0.7071
    grid.data = [0, 0, 0, 0]
    w.map_pub.publish(grid)                             # rotated: refused
    w.spin_until(lambda: node.counts['bad_messages'] >= 5, 'the rotated map refused')
    w.send_joints(w.t + DT, names=('a', 'b'))           # not our joints: still answered
    w.send_joints(w.t + DT, velocity=[])                # no velocities
    w.t += DT
    assert w.tick() == (0.0, 0.0) and node.core.cspace is None
    assert node.counts['cycle_errors'] == 0 and w.statuses[-1] == 'IDLE'


def test_diagnostics_report_state_reasons_collisions_and_duty(graph):
    make, _ = graph
    _, w = make()
    w.sensors = False
    w.tick()
    w.spin_until(lambda: w.diags and w.diags[-1].header.stamp.sec >= 1, '/diagnostics')
    values = {kv.key: kv.value for kv in w.diags[-1].status[0].values}
    for key in ('state', 'status', 'safety_reasons', 'collisions', 'duty_left', 'duty_right',
                'step_ms_mean', 'age_sonar_center_s', 'own_echoes'):
        assert key in values, key
    assert values['state'] == 'idle' and values['collisions'] == '0'
    assert values['age_sonar_center_s'] == 'never'
    assert w.diags[-1].status[0].name == 'pid_controller: motion controller'


def test_bad_parameters_stop_the_node_with_their_name(graph):
    _, ctx = graph
    with pytest.raises(SystemExit, match='motion.cmd_vel_timeout_s'):
        PidControllerNode(context=ctx, parameter_overrides=[
            Parameter('motion.cmd_vel_timeout_s', value=0.0)])
    with pytest.raises(SystemExit, match='wheel_base_m'):
        PidControllerNode(context=ctx, parameter_overrides=[
            Parameter('motor.wheel_base_m', value=0.3)])
    with pytest.raises(ParameterError, match="'safety.sensor_timeout_s' = inf"):
        PidControllerNode(context=ctx, parameter_overrides=[
            Parameter('safety.sensor_timeout_s', value=math.inf)])


def _flatten(tree, prefix=''):
    out = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(_flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def test_the_yaml_section_holds_every_parameter_at_its_default():
    section = yaml.safe_load(YAML.read_text())['pid_controller']['ros__parameters']
    given = _flatten(section)
    declared = {p.name: p.default for p in PARAMS}
    assert sorted(given) == sorted(declared)
    for name, default in declared.items():
        value = given[name]
        assert type(value) is type(default), name        # 1 for 1.0 would not load
        if isinstance(default, float):
            assert value == pytest.approx(default, abs=1e-6), name
        else:
            assert value == default, name
