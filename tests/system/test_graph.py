"""The whole graph, process per node, in lockstep, in real floor plans, judged from
ground truth and from the recorded bag: topics, collisions, falls, restarts, the
/sim/ rule, clean shutdown and determinism.
"""
from __future__ import annotations

import json
import math
import os
import signal
import threading
from pathlib import Path

import numpy as np
import pytest

from conftest import (BringupRun, csv_rows, floorplan, last_sim_time, wait_for,
                      world_with_hole)

pytestmark = pytest.mark.system

METRIC_KEYS = {
    'world', 'seed', 'completed', 'final_state', 'sim_time_s', 'wall_time_s', 'rtf',
    'robot_radius_m', 'brush_width_m', 'cleanable_area_m2', 'cleaned_area_m2', 'coverage',
    'collisions', 'min_clearance_m', 'falls', 'room_exits', 'ate_rmse_m',
    'dirt_grains_total', 'dirt_grains_removed', 'battery_min_pct', 'battery_depleted',
    'docked_at_end', 'map_iou', 'mapped_free_area_m2', 'true_free_area_m2', 'map_area_error_m2'}
SIM_NODES = {'world', 'sonar_driver', 'imu_driver', 'wheel_encoder_driver', 'cliff_driver',
             'evaluator', 'scripted_driver'}
# In tb3_world the dock is 0.2 m from the south wall, facing north: forward, then back
# into the wall and keep pushing; then wait long enough for a restarted driver to rejoin.
WALL_PROGRAM = 'wait 0.5; duty 0.4 0.4 3; duty -0.4 -0.4 8; wait 60'
KILL_AT_SIM_S = 6.0


def _graph_subscriptions(env: dict, timeout_s: float = 20.0) -> dict:
    """Every node of the running graph and the topics it subscribes to."""
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(env['ROS_DOMAIN_ID']))
    node = rclpy.create_node('graph_inspector', context=ctx)
    try:
        result, previous = {}, {}

        def complete():
            # DDS discovers a node before its endpoints: wait until every node lists
            # subscriptions (each subscribes to /clock at least) and a second look
            # finds the same graph (CI once saw the evaluator's /sim/ topics missing)
            previous.clear()
            previous.update(result)
            names = node.get_node_names_and_namespaces()
            result.clear()
            for name, ns in names:
                if name == 'graph_inspector':
                    continue
                subs = node.get_subscriber_names_and_types_by_node(name, ns)
                result[name] = sorted(topic for topic, _ in subs)
            return (SIM_NODES <= set(result) and 'bag_recorder' in result
                    and all(result.values()) and result == previous)

        wait_for(complete, timeout_s, 'every node in the graph')
        return dict(result)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


@pytest.fixture(scope='module')
def wall_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('wall_run')
    run = BringupRun(out, '--world', str(floorplan('tb3_world')), '--seed', '3',
                     '--program', WALL_PROGRAM).start()
    box = {}
    try:
        gt = out / 'ground_truth.csv'
        wait_for(lambda: csv_rows(gt) > 10, 120, 'ground truth', run.proc)
        box['subscriptions'] = _graph_subscriptions(run.env)
        wait_for(lambda: last_sim_time(gt) >= KILL_AT_SIM_S, 120, 'sim time to pass', run.proc)
        victim = run.child_pids()['sonar_driver']
        os.kill(victim, signal.SIGKILL)
        box['killed_pid'] = victim
        box['killed_at'] = last_sim_time(gt)
        # the mapping node too, once it has saved a map: its restart must resume from it
        from robovac_mapping.map_io import load_map
        def mapped_cells():
            # the node saves every 5 s from its start, so its first file may predate its
            # first pose (IMU calibration): wait for one with something mapped in it
            try:
                return int(np.count_nonzero(load_map(out / 'map.yaml')[0] >= 0))
            except (OSError, ValueError):       # not there yet, or being replaced
                return 0
        wait_for(lambda: mapped_cells() > 100, 120, 'a saved map with cells mapped', run.proc)
        box['map_before_kill'] = load_map(out / 'map.yaml')
        os.kill(run.child_pids()['occupancy_grid_node'], signal.SIGKILL)
        box['code'] = run.wait(300)
    finally:
        run.stop()
    box['run'] = run
    return box


def _bag(out: Path):
    from rosbags.highlevel import AnyReader
    reader = AnyReader([out / 'bag'])
    reader.open()
    return reader


def _messages(reader, topic):
    conns = [c for c in reader.connections if c.topic == topic]
    assert conns, f'{topic} not in the bag; bag has {sorted({c.topic for c in reader.connections})}'
    return conns[0].msgtype, [reader.deserialize(raw, c.msgtype)
                              for c, _, raw in reader.messages(connections=conns)]


def _rate(msgs) -> float:
    t = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in msgs])
    return (len(t) - 1) / (t[-1] - t[0])


def test_run_completes_and_scores_every_key(wall_run):
    run = wall_run['run']
    assert wall_run['code'] == 0, run.bringup_log()[-2000:]
    metrics = run.metrics()
    assert METRIC_KEYS <= set(metrics), METRIC_KEYS - set(metrics)
    assert metrics['world'] == 'tb3_world' and metrics['seed'] == 3
    assert metrics['final_state'] == 'DONE' and metrics['completed'] is True
    assert 0 < metrics['ate_rmse_m'] < 5          # the ukf node's estimate was scored
    assert metrics['sim_time_s'] > 60


def test_every_sensor_topic_arrives_with_type_frame_units_and_rate(wall_run):
    reader = _bag(wall_run['run'].out)
    try:
        for side in ('left', 'center', 'right'):
            kind, msgs = _messages(reader, f'/sonar/{side}')
            assert kind == 'sensor_msgs/msg/Range'
            assert {m.header.frame_id for m in msgs} == {f'sonar_{side}'}
            assert all(m.radiation_type == 0 and abs(m.field_of_view - 0.5236) < 1e-4
                       and m.min_range == pytest.approx(0.02) and m.max_range == pytest.approx(4.0)
                       for m in msgs)
            assert all(m.min_range <= m.range <= m.max_range or math.isinf(m.range) for m in msgs)
            assert 5.5 < _rate(msgs) < 7.5           # one chain firing per 50 ms tick
        for side in ('left', 'right'):
            kind, msgs = _messages(reader, f'/cliff/{side}')
            assert kind == 'sensor_msgs/msg/Range'
            assert {m.header.frame_id for m in msgs} == {f'cliff_{side}'}
            assert all(m.radiation_type == 1 for m in msgs)
            floor = [m.range for m in msgs if math.isfinite(m.range)]
            assert abs(np.median(floor) - 0.03) < 0.005   # the floor, 3 cm below the sensor
            assert 18 < _rate(msgs) < 22
        kind, raw = _messages(reader, '/imu/data_raw')
        assert kind == 'sensor_msgs/msg/Imu' and {m.header.frame_id for m in raw} == {'imu_link'}
        assert 18 < _rate(raw) < 22
        az = np.median([m.linear_acceleration.z for m in raw])
        assert 9.0 < az < 10.6                         # m/s^2, gravity included
        _, data = _messages(reader, '/imu/data')
        t_first = data[0].header.stamp.sec + data[0].header.stamp.nanosec * 1e-9
        assert t_first >= 2.9                          # only after the 3 s calibration
        _, mag = _messages(reader, '/imu/mag')
        norm = np.median([np.linalg.norm([m.magnetic_field.x, m.magnetic_field.y,
                                          m.magnetic_field.z]) for m in mag])
        assert 1e-5 < norm < 1e-4                      # tesla, earth-field size
        kind, joints = _messages(reader, '/joint_states')
        assert kind == 'sensor_msgs/msg/JointState'
        assert list(joints[-1].name) == ['left_wheel_joint', 'right_wheel_joint']
        assert 18 < _rate(joints) < 22
        kind, battery = _messages(reader, '/battery_state')
        assert kind == 'sensor_msgs/msg/BatteryState'
        assert all(9.6 <= b.voltage <= 12.7 and 0 <= b.percentage <= 1 for b in battery)
        kind, clock = _messages(reader, '/clock')
        assert kind == 'rosgraph_msgs/msg/Clock'
        ticks = np.diff([c.clock.sec + c.clock.nanosec * 1e-9 for c in clock])
        assert np.median(ticks) == pytest.approx(0.05)
        for topic, kind_expected in (('/dirt_detect', 'std_msgs/msg/Float32'),
                                     ('/wheel_duty', 'std_msgs/msg/Float64MultiArray'),
                                     ('/robovac/state', 'std_msgs/msg/String')):
            assert _messages(reader, topic)[0] == kind_expected
        for topic in ('/odometry/filtered', '/odometry/wheel'):    # the ukf node, at 20 Hz
            kind, odom = _messages(reader, topic)
            assert kind == 'nav_msgs/msg/Odometry'
            assert {(m.header.frame_id, m.child_frame_id) for m in odom} == {('odom', 'base_link')}
            assert 18 < _rate(odom) < 22
        _, filtered = _messages(reader, '/odometry/filtered')
        cov = np.array(filtered[-1].pose.covariance).reshape(6, 6)[np.ix_([0, 1, 5], [0, 1, 5])]
        assert np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0)
        assert not [c.topic for c in reader.connections if c.topic.startswith('/sim/')]
    finally:
        reader.close()


def test_driving_into_a_wall_is_a_collision_and_stops_the_robot(wall_run):
    out = wall_run['run'].out
    metrics = wall_run['run'].metrics()
    assert metrics['collisions'] >= 1
    events = [json.loads(line) for line in (out / 'events.jsonl').read_text().splitlines()]
    hit = next(e for e in events if e['kind'] == 'collision')
    gt = np.genfromtxt(out / 'ground_truth.csv', delimiter=',', names=True, dtype=None,
                       encoding=None)
    pushing = (gt['t'] > hit['t'] + 0.5) & (gt['t'] < 14.5)   # still commanding -0.4 (to 15 s)
    assert pushing.sum() > 20
    travel = np.hypot(np.ptp(gt['x'][pushing]), np.ptp(gt['y'][pushing]))
    assert travel < 0.02, f'robot moved {travel:.3f} m while pushing the wall'
    assert metrics['min_clearance_m'] < 0.01


def test_killed_driver_is_restarted_and_the_run_goes_on(wall_run):
    run = wall_run['run']
    assert 'restarted sonar_driver' in run.bringup_log()
    reader = _bag(run.out)
    try:
        _, msgs = _messages(reader, '/sonar/center')
    finally:
        reader.close()
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in msgs]
    assert max(stamps) > wall_run['killed_at'] + 10, 'no sonar readings after the restart'


def test_the_map_is_published_saved_scored_and_survives_a_restart(wall_run):
    from robovac_mapping.map_io import load_map
    run = wall_run['run']
    assert 'restarted occupancy_grid' in run.bringup_log()
    reader = _bag(run.out)
    try:
        for topic in ('/map', '/coverage_map'):
            kind, grids = _messages(reader, topic)
            assert kind == 'nav_msgs/msg/OccupancyGrid'
            assert {g.header.frame_id for g in grids} == {'odom'}
            last = np.asarray(grids[-1].data, dtype=np.int8)
            assert last.size == grids[-1].info.width * grids[-1].info.height
            assert set(np.unique(last)) <= set(range(-1, 101))
            # published every publish_period_s (1 s) of sim time, whatever the run's
            # real-time factor (the restart leaves one longer gap)
            stamps = [g.header.stamp.sec + g.header.stamp.nanosec * 1e-9 for g in grids]
            assert np.median(np.diff(stamps)) == pytest.approx(1.0, abs=0.1), stamps
    finally:
        reader.close()
    # what the killed node had mapped is still in the final map (it resumed from its file)
    before, res, origin = wall_run['map_before_kill']
    after, res_after, origin_after = load_map(run.out / 'map.yaml')
    assert res_after == res
    shift = [round((o0 - o1) / res) for o0, o1 in zip(origin[:2], origin_after[:2])]
    rows, cols = np.nonzero(before >= 0)
    assert len(rows) > 100
    kept = after[rows + shift[1], cols + shift[0]] >= 0
    assert kept.mean() > 0.99, f'only {kept.mean():.1%} of the mapped cells survived the restart'
    assert np.count_nonzero(after >= 0) > len(rows)      # and it went on mapping
    metrics = run.metrics()
    assert metrics['mapped_free_area_m2'] > 0.3 and metrics['true_free_area_m2'] > 5
    assert (run.out / 'map.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'   # the picture
    assert metrics['map_iou'] is not None and 0.0 < metrics['map_iou'] <= 1.0


def test_no_node_outside_the_simulator_reads_ground_truth(wall_run):
    subs = wall_run['subscriptions']
    leaks = {node: [t for t in topics if t.startswith('/sim/')]
             for node, topics in subs.items() if node not in SIM_NODES}
    assert not {n: t for n, t in leaks.items() if t}, leaks
    assert any(t.startswith('/sim/') for t in subs['evaluator'])   # the check can see them


def test_driving_over_a_hole_is_a_fall(tmp_path):
    world = world_with_hole(tmp_path, floorplan('houseexpo_466543a7'),
                            [(0.75, 1.75), (1.3, 1.75), (1.3, 2.45), (0.75, 2.45)])
    run = BringupRun(tmp_path / 'run', '--world', str(world), '--seed', '1', '--no-record',
                     '--program', 'duty 0.4 0.4 6; wait 1').start()
    try:
        assert run.wait(240) == 0, run.bringup_log()[-2000:]
    finally:
        run.stop()
    metrics = run.metrics()
    assert metrics['falls'] >= 1
    events = [json.loads(line) for line in (run.out / 'events.jsonl').read_text().splitlines()]
    fall = next(e for e in events if e['kind'] == 'fall')
    assert 0.5 < fall['x'] < 1.4


def _held_by_a_live_process(name: str) -> bool:
    """Whether a live process has /dev/shm/<name> open or mapped (Fast DDS holds its
    shared-memory segments and port locks while its participant lives)."""
    path = f'/dev/shm/{name}'
    for proc in Path('/proc').iterdir():
        if not proc.name.isdigit():
            continue
        try:
            if any(os.readlink(fd) == path for fd in (proc / 'fd').iterdir()):
                return True
            if path in (proc / 'maps').read_text():
                return True
        except OSError:
            continue                # gone meanwhile, or not ours to read
    return False


def test_ctrl_c_leaves_nothing_running(tmp_path):
    shm_before = set(os.listdir('/dev/shm'))
    run = BringupRun(tmp_path / 'run', '--program', 'vacuum on; duty 0.3 0.3 600').start()
    try:
        wait_for(lambda: csv_rows(run.out / 'ground_truth.csv') > 40, 120, 'the run to go',
                 run.proc)
        pids = run.child_pids()
        assert {'world_node', 'sonar_driver', 'evaluator'} <= set(pids), pids
        run.proc.send_signal(signal.SIGINT)
        assert run.proc.wait(timeout=60) == 0
    finally:
        run.stop()
    alive = [n for n, pid in pids.items() if Path(f'/proc/{pid}').exists()
             and 'Z' not in Path(f'/proc/{pid}/stat').read_text().split()[2]]
    assert not alive, f'still running after Ctrl-C: {alive}'
    assert not run.child_pids()
    # nothing the graph made is left in shared memory: a new file some live process
    # holds (another Fast DDS participant on the machine: one appeared as
    # fastrtps_port7001 during a CI run, although the graph runs on UDPv4 only) is not
    # the graph's leftover
    left = {f for f in set(os.listdir('/dev/shm')) - shm_before
            if not _held_by_a_live_process(f)}
    assert left == set()
    assert METRIC_KEYS <= set(run.metrics())


@pytest.mark.parametrize('mode', [['--single-process'], []], ids=['single', 'per-node'])
def test_runs_with_one_seed_repeat_exactly(tmp_path, mode):
    outs = []

    def one(i):
        run = BringupRun(tmp_path / f'run{i}', *mode, '--seed', '7',
                         '--no-record', '--max-sim-time', '12').start()
        try:
            assert run.wait(240) == 0, run.bringup_log()[-2000:]
        finally:
            run.stop()
        outs.append(run.out)

    threads = [threading.Thread(target=one, args=(i,)) for i in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    # Poses and vacuum of every tick; the state column records when a latched message
    # arrived, which is not part of the physics.
    a, b = ([line.rsplit(',', 1)[0] for line in open(o / 'ground_truth.csv')] for o in outs)
    n = min(len(a), len(b))
    assert n > 200
    assert a[:n] == b[:n]


def test_realtime_clock_and_imu_recalibration_while_standing_still(tmp_path):
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock as ClockMsg
    from std_srvs.srv import Trigger
    run = BringupRun(tmp_path / 'run', '--clock', 'realtime', '--no-record',
                     '--program', 'wait 600').start()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(run.env['ROS_DOMAIN_ID']))
    node = rclpy.create_node('calibration_client', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        gt = run.out / 'ground_truth.csv'
        wait_for(lambda: last_sim_time(gt) > 1.0, 120, 'the run to go', run.proc)
        wait_for(lambda: 'IMU calibrated' in run.node_log('imu_driver'), 60,
                 'the start-up calibration', run.proc)
        client = node.create_client(Trigger, '/imu/calibrate')
        assert client.wait_for_service(timeout_sec=20)
        future = client.call_async(Trigger.Request())
        executor.spin_until_future_complete(future, timeout_sec=20)
        assert future.result() is not None and future.result().success, future.result()
        wait_for(lambda: run.node_log('imu_driver').count('IMU calibrated') >= 2, 30,
                 'the second calibration', run.proc)
        # The clock itself, over 4 s of wall time (the CSV is flushed once a second).
        ticks = []
        node.create_subscription(ClockMsg, '/clock', lambda m: ticks.append(
            (time.monotonic(), m.clock.sec + m.clock.nanosec * 1e-9)), 10)
        end = time.monotonic() + 4.0
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
        (w0, s0), (w1, s1) = ticks[0], ticks[-1]
        rtf = (s1 - s0) / (w1 - w0)
        assert 0.6 < rtf < 1.1, f'realtime clock ran at {rtf:.2f}x'
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        run.stop()
