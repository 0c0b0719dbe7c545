"""The motion stack's safety in the whole graph (process per node, lockstep), judged from
ground truth: a /cmd_vel from outside the stack cannot drive the robot into a wall or
down a drop, and a sonar that goes silent stops the robot; and a go-to-goal run through
the planner and the controller reaches its goals without touching anything.
"""
from __future__ import annotations

import json
import math
import os
import signal
import threading

import numpy as np
import pytest
from conftest import (
    BringupRun,
    csv_rows,
    floorplan,
    last_sim_time,
    wait_for,
    world_with_hole,
)

pytestmark = pytest.mark.system

# Everything but the planner, the fixtures and the bag: the controller is fed from outside.
COMMANDED = ('world,sonar_driver,imu_driver,wheel_encoder_driver,cliff_driver,evaluator,'
             'ukf,occupancy_grid,pid_controller')
FULL_SPEED = 1.0        # m/s asked for; the robot's wheels give 0.35 at most


class RoguePilot:
    """A node outside the stack that publishes /cmd_vel on every /clock tick and keeps
    the last sonar stamp; spun in a thread of the test process."""

    def __init__(self, env: dict, linear: float, angular: float = 0.0):
        import rclpy
        from geometry_msgs.msg import Twist
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Range
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=int(env['ROS_DOMAIN_ID']))
        self.node = rclpy.create_node('rogue_pilot', context=self.ctx)
        self.cmd = Twist()
        self.cmd.linear.x, self.cmd.angular.z = linear, angular
        self.pub = self.node.create_publisher(Twist, '/cmd_vel', 10)
        self.sim_t = 0.0
        self.last_sonar_t = None
        self.node.create_subscription(Clock, '/clock', self._on_clock, 10)
        self.node.create_subscription(Range, '/sonar/center', self._on_sonar,
                                      qos_profile_sensor_data)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        try:
            while self.ctx.ok():
                self.executor.spin_once(timeout_sec=0.1)
        except Exception as err:    # noqa: BLE001 - the context is shut down under us
            self.spin_error = err

    def _on_clock(self, msg):
        self.sim_t = msg.clock.sec + msg.clock.nanosec * 1e-9
        self.pub.publish(self.cmd)

    def _on_sonar(self, msg):
        self.last_sonar_t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9

    def close(self):
        import rclpy
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
        self.thread.join(timeout=5.0)


def _truth(out):
    data = np.loadtxt(out / 'ground_truth.csv', delimiter=',', skiprows=1, usecols=(0, 1, 2))
    return data[:, 0], data[:, 1], data[:, 2]


def _speed(t, x, y, window_s=0.5):
    """Ground-truth speed (m/s) over the trailing window at every tick."""
    k = max(1, round(window_s / np.median(np.diff(t))))
    d = np.hypot(x[k:] - x[:-k], y[k:] - y[:-k]) / (t[k:] - t[:-k])
    return t[k:], d


def _moving_now(gt_path, window_s: float = 0.5, min_speed: float = 0.1) -> bool:
    """The ground truth's last window_s shows the robot moving faster than min_speed."""
    try:
        rows = open(gt_path).read().strip().splitlines()[1:][-40:]
        data = np.array([[float(v) for v in r.split(',')[:3]] for r in rows])
    except (FileNotFoundError, ValueError):
        return False
    if len(data) < 2 or data[-1, 0] - data[0, 0] < window_s:
        return False
    _, v = _speed(data[:, 0], data[:, 1], data[:, 2], window_s)
    return len(v) > 0 and v[-1] > min_speed


def _drive_until_still(run: BringupRun, pilot: RoguePilot, max_sim_s: float):
    """Let the rogue command play until the robot has stood still for 3 s of sim time
    after having moved, or until max_sim_s."""
    gt = run.out / 'ground_truth.csv'

    def settled():
        if last_sim_time(gt) >= max_sim_s:
            return True
        if csv_rows(gt) < 100:
            return False
        try:
            t, x, y = _truth(run.out)
        except (OSError, ValueError, IndexError):
            return False
        moved = np.hypot(x - x[0], y - y[0]) > 0.3
        ts, v = _speed(t, x, y)
        return moved.any() and ts[-1] - ts[np.flatnonzero(v > 0.01)[-1]] > 3.0

    wait_for(settled, 300, 'the robot to drive and come to rest', run.proc)
    run.proc.send_signal(signal.SIGINT)
    assert run.proc.wait(timeout=60) == 0, run.bringup_log()[-2000:]


def _rogue_run(tmp_path, world, seed, max_sim_s=40.0):
    run = BringupRun(tmp_path / 'run', '--world', str(world), '--seed', str(seed),
                     '--nodes', COMMANDED).start()
    pilot = RoguePilot(run.env, FULL_SPEED)
    try:
        _drive_until_still(run, pilot, max_sim_s)
    finally:
        pilot.close()
        run.stop()
    return run


def test_full_speed_cmd_vel_from_outside_stops_short_of_a_wall(tmp_path):
    # houseexpo_139d9a8a: the dock faces north across the 4 m room to its north wall.
    run = _rogue_run(tmp_path, floorplan('houseexpo_139d9a8a'), seed=2)
    m = run.metrics()
    _, _, y = _truth(run.out)
    assert m['collisions'] == 0
    assert m['min_clearance_m'] >= 0.01
    assert y.max() - y[0] > 2.5, 'the robot never went near the wall'
    assert m['min_clearance_m'] < 0.25, 'it stopped far short: the safety layer is too shy'


def test_full_speed_cmd_vel_from_outside_stops_before_a_drop(tmp_path):
    # A stairwell 0.55 m east of houseexpo_466543a7's dock, which faces east.
    world = world_with_hole(tmp_path, floorplan('houseexpo_466543a7'),
                            [(0.75, 1.75), (1.3, 1.75), (1.3, 2.45), (0.75, 2.45)])
    run = _rogue_run(tmp_path, world, seed=1)
    m = run.metrics()
    _, x, _ = _truth(run.out)
    assert m['falls'] == 0
    assert m['collisions'] == 0
    # The wheels sit on the body's axis, the cliff sensors 0.11 m ahead of them: stopped
    # with the wheels within 20 cm of the edge at x = 0.75, and never over it. Braked
    # (0.684), not coasting (0.715): the front caster, 0.115 m ahead, under 6 cm over it.
    assert 0.75 - 0.2 < x.max() < 0.75 - 0.115 + 0.06, x.max()


def test_a_silenced_sonar_stops_the_robot_within_the_timeout(tmp_path):
    import yaml
    from robovac_bringup.bringup import default_params_file
    timeout_s = yaml.safe_load(default_params_file().read_text())[
        'pid_controller']['ros__parameters']['safety']['sensor_timeout_s']
    run = BringupRun(tmp_path / 'run', '--world', str(floorplan('houseexpo_139d9a8a')),
                     '--seed', '4', '--nodes', COMMANDED, '--no-record').start()
    pilot = RoguePilot(run.env, 0.2)
    try:
        gt = run.out / 'ground_truth.csv'
        # under way: past 8 s and moving now (the pilot runs outside the lockstep, and a
        # loaded machine can starve it past cmd_vel_timeout_s, which also stops the robot)
        wait_for(lambda: last_sim_time(gt) > 8.0 and _moving_now(gt), 120,
                 'the robot to be under way', run.proc)
        sonar = run.child_pids()['sonar_driver']
        os.kill(sonar, signal.SIGSTOP)          # hung, not dead: nobody restarts it
        try:
            stopped_at = last_sim_time(gt)
            wait_for(lambda: last_sim_time(gt) > stopped_at + 6.0, 120, 'sim time to go on',
                     run.proc)
        finally:
            os.kill(sonar, signal.SIGCONT)
        silent_from = pilot.last_sonar_t
        run.proc.send_signal(signal.SIGINT)
        assert run.proc.wait(timeout=60) == 0, run.bringup_log()[-2000:]
    finally:
        pilot.close()
        run.stop()
    t, x, y = _truth(run.out)
    ts, v = _speed(t, x, y, window_s=0.25)
    assert v[(ts > silent_from - 0.5) & (ts < silent_from)].mean() > 0.1, 'was not moving'
    # Within the timeout (plus one control cycle and the motors' lag to brake) of the
    # last sonar message, the robot stands.
    after = ts > silent_from + timeout_s + 0.5
    assert after.any()
    assert v[after].max() < 0.02, (silent_from, v[after].max())


def test_go_to_goals_through_the_stack_reaches_them_without_touching_anything(tmp_path):
    # Two goals in the TurtleBot3 arena: the second lies behind a pillar of the first.
    goals = '0.55,-1.6;-0.55,-0.55'
    run = BringupRun(tmp_path / 'run', '--world', str(floorplan('tb3_world')), '--seed', '0',
                     '--goals', goals, '--goal-timeout', '90', '--no-record',
                     '--max-sim-time', '240').start()
    try:
        assert run.wait(400) == 0, run.bringup_log()[-2000:]
    finally:
        run.stop()
    m = run.metrics()
    assert m['final_state'] == 'DONE'
    assert m['collisions'] == 0 and m['falls'] == 0
    assert m['min_clearance_m'] >= 0.01
    records = [json.loads(line) for line in (run.out / 'goals.jsonl').read_text().splitlines()]
    assert [r['outcome'] for r in records] == ['SUCCEEDED', 'SUCCEEDED'], records
    for r in records:
        assert r['distance_to_goal_m'] < 0.2, r
    assert math.dist(records[1]['end_truth'][:2], (-0.55, -0.55)) < 0.2
