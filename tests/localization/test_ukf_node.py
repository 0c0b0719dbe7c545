"""The ukf node in its own ROS domain: fed by hand, including NaN, stale and bad
messages, it keeps publishing finite estimates and says what it dropped."""
from __future__ import annotations

import math
import os
import random
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip('rclpy')
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from robovac_localization.conversions import time_msg
from sensor_msgs.msg import Imu, JointState


@pytest.fixture
def graph():
    domain = random.Random(os.getpid() ^ time.time_ns()).randint(100, 200)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.Popen([sys.executable, '-m', 'robovac_localization.ukf_node', '--ros-args',
                             '-p', 'diagnostics_period_s:=0.2'], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('feeder', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    yield proc, node, executor
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    proc.terminate()
    proc.wait(timeout=10)


def spin_until(executor, condition, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        if condition():
            return
    raise AssertionError(f'timed out waiting for {what}')


def test_node_survives_nan_stale_and_bad_messages(graph):
    proc, node, executor = graph
    imu_pub = node.create_publisher(Imu, '/imu/data', qos_profile_sensor_data)
    joint_pub = node.create_publisher(JointState, '/joint_states', qos_profile_sensor_data)
    estimates, diagnostics = [], []
    node.create_subscription(Odometry, '/odometry/filtered', estimates.append, 50)
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
    spin_until(executor, lambda: imu_pub.get_subscription_count() and
               joint_pub.get_subscription_count() and node.count_publishers('/odometry/filtered'),
               30, 'the ukf node')

    def send(k, accel=0.1, gyro=0.05, left=None, names=('left_wheel_joint', 'right_wheel_joint')):
        t = 0.05 * k
        imu = Imu()
        imu.header.stamp = time_msg(t)
        imu.linear_acceleration.x, imu.angular_velocity.z = accel, gyro
        imu_pub.publish(imu)
        js = JointState(name=list(names))
        js.header.stamp = time_msg(t)
        wheel = 0.1 * t / 0.035
        js.position = [wheel if left is None else left, wheel]
        joint_pub.publish(js)
        # Pace like the 20 Hz drivers: the node's sensor-data queues are 5 deep.
        pace = time.monotonic() + 0.02
        while time.monotonic() < pace:
            executor.spin_once(timeout_sec=0.005)

    for k in range(1, 40):
        send(k)
    send(40, accel=math.nan, gyro=math.inf)      # NaN/Inf values
    send(41, left=math.nan)
    send(10)                                     # older than the last: ignored
    send(42, names=('a', 'b'))                   # not our joints
    for k in range(43, 80):
        send(k)
    spin_until(executor, lambda: estimates and estimates[-1].header.stamp.sec >= 3, 30,
               'estimates after the bad input')
    assert proc.poll() is None, proc.stdout.read().decode()[-2000:]
    last = estimates[-1]
    assert all(math.isfinite(v) for v in (last.pose.pose.position.x, last.pose.pose.position.y,
                                          last.twist.twist.linear.x))
    assert last.pose.pose.position.x > 0.1       # it moved forward at about 0.1 m/s

    def counters():
        if not diagnostics:
            return {}
        return {kv.key: int(kv.value) for kv in diagnostics[-1].status[0].values}
    spin_until(executor, lambda: counters().get('nan_dropped', 0) >= 2 and
               counters().get('out_of_order', 0) >= 1 and counters().get('bad_messages', 0) >= 1,
               30, 'diagnostics naming the dropped input')
    assert diagnostics[-1].status[0].level == DiagnosticStatus.WARN
