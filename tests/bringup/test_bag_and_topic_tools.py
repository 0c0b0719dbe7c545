"""Tests of bag_recorder, robovac-topic, robovac-bag and their pure helpers.

The cross-process tests run a real publisher, the recorder and the CLI as
child processes on a private ROS domain (random ROS_DOMAIN_ID, localhost
discovery), and wait on observable conditions with timeouts.
"""

import math
import os
import random
import signal
import struct
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
import yaml

PKG_DIR = Path(__file__).resolve().parents[2] / 'src' / 'robovac_bringup'
sys.path.insert(0, str(PKG_DIR))

from robovac_bringup import bag_tools  # noqa: E402
from robovac_bringup.bag_tools import (adapt_qos, compile_patterns,  # noqa: E402
                                       message_to_yaml, normalize_type_name,
                                       select_topics, to_bag_qos)

PUBLISHER = textwrap.dedent('''
    import sys
    import rclpy
    from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                           qos_profile_sensor_data)
    from sensor_msgs.msg import Range
    from std_msgs.msg import String

    rclpy.init()
    node = rclpy.create_node('fake_robot')
    sonar = node.create_publisher(Range, '/sonar/center', qos_profile_sensor_data)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_publisher(String, '/robovac/state', latched).publish(String(data='MAPPING'))
    seq = [0]

    def tick():
        seq[0] += 1
        msg = Range(radiation_type=Range.ULTRASOUND, field_of_view=0.5236,
                    min_range=0.02, max_range=4.0, range=0.5 + 0.01 * (seq[0] % 100))
        msg.header.frame_id = 'sonar_center'
        msg.header.stamp.sec = seq[0]
        sonar.publish(msg)
        print(f'published {seq[0]}', flush=True)

    node.create_timer(0.05, tick)
    try:
        rclpy.spin(node)
    except BaseException:
        pass
''')


def expected_range(seq):
    """The float32 value the publisher sends with header.stamp.sec == seq."""
    return struct.unpack('f', struct.pack('f', 0.5 + 0.01 * (seq % 100)))[0]


# -- child process plumbing ----------------------------------------------


def ros_env(tmp_path):
    env = os.environ.copy()  # keeps the wheels' LD_LIBRARY_PATH + bootstrap flag
    env.update(ROS_DOMAIN_ID=str(random.randint(100, 200)),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_LOG_DIR=str(tmp_path / 'ros_log'),
               PYTHONUNBUFFERED='1',
               PYTHONPATH=os.pathsep.join(
                   [str(PKG_DIR)] + [p for p in [env.get('PYTHONPATH')] if p]))
    return env


class Child:
    """A child process whose stdout+stderr lines are collected by a thread."""

    def __init__(self, argv, env):
        self.proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self.lines = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip('\n'))

    def output(self):
        return '\n'.join(self.lines)

    def wait_for(self, predicate, timeout, what):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate(self):
                return
            assert self.proc.poll() is None, f'child died waiting for {what}:\n{self.output()}'
            time.sleep(0.05)
        raise AssertionError(f'timed out waiting for {what}:\n{self.output()}')

    def stop(self, sig=signal.SIGINT, timeout=20):
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f'child ignored {sig!r}:\n{self.output()}') from None


def published(child):
    return sum(1 for line in child.lines if line.startswith('published '))


def module(name):
    return [sys.executable, '-m', f'robovac_bringup.{name}']


def run_tool(env, *args, timeout=60):
    return subprocess.run(module('topic_tool') + list(args), env=env, text=True,
                          capture_output=True, timeout=timeout)


def read_bag(bag):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    msgs = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, stamp, raw in reader.messages():
            msgs.setdefault(conn.topic, []).append((stamp, reader.deserialize(raw, conn.msgtype)))
    return types, msgs


@pytest.fixture(scope='module')
def robot(tmp_path_factory):
    """A fake robot publishing on its own domain; yields (env, child)."""
    tmp = tmp_path_factory.mktemp('robot')
    env = ros_env(tmp)
    script = tmp / 'fake_robot.py'
    script.write_text(PUBLISHER)
    child = Child([sys.executable, str(script)], env)
    child.wait_for(lambda c: published(c) >= 1, 30, 'publisher to start')
    yield env, child
    child.stop()


# -- pure helpers ---------------------------------------------------------


def test_normalize_type_name():
    assert normalize_type_name('sensor_msgs/msg/Range') == 'sensor_msgs/msg/Range'
    assert normalize_type_name('sensor_msgs/Range') == 'sensor_msgs/msg/Range'
    assert normalize_type_name('std_srvs/srv/Trigger') == 'std_srvs/srv/Trigger'
    with pytest.raises(ValueError, match='pkg/msg/Name'):
        normalize_type_name('Range')


def test_import_message_class():
    from sensor_msgs.msg import Range
    assert bag_tools.import_message_class('sensor_msgs/msg/Range') is Range
    with pytest.raises(ImportError):
        bag_tools.import_message_class('sensor_msgs/msg/NoSuchThing')


def test_select_topics_filters_requested_hidden_and_excluded():
    graph = [('/sonar/center', ['sensor_msgs/msg/Range']),
             ('/sim/ground_truth', ['nav_msgs/msg/Odometry']),
             ('/_hidden/x', ['std_msgs/msg/String']),
             ('/rosout', ['rcl_interfaces/msg/Log'])]
    all_topics = [t for t, _ in select_topics(graph)]
    assert all_topics == ['/rosout', '/sim/ground_truth', '/sonar/center']
    excluded = select_topics(graph, exclude=compile_patterns(['^/sim/', 'rosout']))
    assert excluded == [('/sonar/center', ['sensor_msgs/msg/Range'])]
    requested = select_topics(graph, requested=['/_hidden/x', '/absent'])
    assert requested == [('/_hidden/x', ['std_msgs/msg/String'])]


def test_compile_patterns_names_the_bad_regex():
    with pytest.raises(ValueError, match=r"invalid regex '\('"):
        compile_patterns(['ok', '('])


def test_adapt_qos_matches_every_publisher():
    from rclpy.qos import DurabilityPolicy as D, ReliabilityPolicy as R
    assert adapt_qos([(R.RELIABLE, D.TRANSIENT_LOCAL)]) == ('reliable', 'transient_local')
    assert adapt_qos([(R.BEST_EFFORT, D.VOLATILE)]) == ('best_effort', 'volatile')
    mixed = [(R.RELIABLE, D.TRANSIENT_LOCAL), (R.BEST_EFFORT, D.VOLATILE)]
    assert adapt_qos(mixed) == ('best_effort', 'volatile')
    assert adapt_qos([('reliable', 'volatile')]) == ('reliable', 'volatile')
    assert adapt_qos([]) == ('best_effort', 'volatile')


def test_to_bag_qos_converts_an_rclpy_profile():
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, qos_profile_sensor_data
    from rosbags.interfaces import QosDurability, QosReliability, QosTime
    qos = to_bag_qos(qos_profile_sensor_data)
    assert qos.reliability is QosReliability.BEST_EFFORT
    assert qos.durability is QosDurability.VOLATILE
    assert qos.depth == qos_profile_sensor_data.depth
    profile = QoSProfile(depth=1, deadline=Duration(seconds=2, nanoseconds=5))
    assert to_bag_qos(profile).deadline == QosTime(2, 5)


def test_message_to_yaml_nested_arrays_and_truncation():
    from sensor_msgs.msg import Imu, Range
    msg = Range(range=1.5, radiation_type=Range.ULTRASOUND)
    msg.header.frame_id = 'sonar_center'
    msg.header.stamp.sec = 7
    text = message_to_yaml(msg)
    assert text.startswith(
        'header:\n  stamp:\n    sec: 7\n    nanosec: 0\n  frame_id: sonar_center\n')
    assert 'radiation_type: 0\n' in text and 'range: 1.5\n' in text
    assert list(yaml.safe_load(text)) == list(Range.get_fields_and_field_types())
    imu = message_to_yaml(Imu())
    assert 'orientation_covariance:\n- 0.0\n' in imu
    assert len(yaml.safe_load(imu)['orientation_covariance']) == 9
    assert yaml.safe_load(message_to_yaml(Imu(), truncate=3))['orientation_covariance'] == \
        [0.0, 0.0, 0.0, '...']


def test_message_to_yaml_of_a_rosbags_message_matches_rclpy():
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import Range
    store = get_typestore(Stores.ROS2_JAZZY)
    RosbagsRange = store.types['sensor_msgs/msg/Range']
    Header, Time = store.types['std_msgs/msg/Header'], store.types['builtin_interfaces/msg/Time']
    theirs = RosbagsRange(Header(Time(3, 4), 'f'), 1, 0.5, 0.25, 4.0, 2.0, 0.0)
    ours = Range(radiation_type=1, field_of_view=0.5, min_range=0.25, max_range=4.0, range=2.0)
    ours.header.stamp.sec, ours.header.stamp.nanosec, ours.header.frame_id = 3, 4, 'f'
    assert message_to_yaml(theirs) == message_to_yaml(ours)


def test_rate_stats():
    from robovac_bringup.topic_tool import rate_stats
    assert rate_stats([1.0]) is None
    rate, low, high, std = rate_stats([0.0, 0.1, 0.2, 0.3])
    assert rate == pytest.approx(10.0) and low == pytest.approx(0.1)
    assert high == pytest.approx(0.1) and std == pytest.approx(0.0, abs=1e-9)


def test_robovac_bag_on_a_bag_written_with_rosbags(tmp_path, capsys):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    String = store.types['std_msgs/msg/String']
    bag = tmp_path / 'b'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/robovac/state', 'std_msgs/msg/String', typestore=store)
        for i, state in enumerate(['MAPPING', 'CLEANING']):
            writer.write(conn, 10**9 * (i + 1), store.serialize_cdr(String(state), conn.msgtype))
    assert bag_tools.main(['info', str(bag)]) == 0
    info = capsys.readouterr().out
    assert 'Storage id:        mcap' in info and 'Messages:          2' in info
    assert 'Topic: /robovac/state | Type: std_msgs/msg/String | Count: 2' in info
    assert bag_tools.main(['echo', str(bag), '/robovac/state', '--count', '1']) == 0
    assert capsys.readouterr().out == 'data: MAPPING\n---\n'
    assert bag_tools.main(['echo', str(bag), '/nope']) == 1
    assert '/robovac/state' in capsys.readouterr().err


@pytest.mark.parametrize('param, message', [
    ('discovery_period_s:=0.0', "'discovery_period_s' must be > 0"),
    ('discovery_period_s:=abc', "'discovery_period_s' must be double"),
    ("exclude:=['(']", "invalid regex '('"),
    ("topics:=['bad name']", "invalid topic name 'bad name'"),
])
def test_recorder_rejects_bad_parameters(tmp_path, param, message):
    args = ['--ros-args', '-p', f'output:={tmp_path / "bag"}', '-p', param]
    done = subprocess.run(module('bag_recorder') + args, env=ros_env(tmp_path),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr
    assert not (tmp_path / 'bag').exists()


def test_recorder_refuses_an_existing_output(tmp_path):
    args = ['--ros-args', '-p', f'output:={tmp_path}']
    done = subprocess.run(module('bag_recorder') + args, env=ros_env(tmp_path),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert 'already exists' in done.stderr


# -- cross-process --------------------------------------------------------


def _record(robot, tmp_path, params, stop_signal):
    env, publisher = robot
    bag = tmp_path / 'bag'
    args = ['--ros-args', '-p', f'output:={bag}', '-p', 'discovery_period_s:=0.2']
    for p in params:
        args += ['-p', p]
    recorder = Child(module('bag_recorder') + args, env)
    try:
        recorder.wait_for(lambda c: 'Subscribed to /robovac/state' in c.output(),
                          30, 'recorder to subscribe')
        start = published(publisher)
        publisher.wait_for(lambda c: published(c) >= start + 30, 30, '30 more messages')
    finally:
        rc = recorder.stop(stop_signal)
    assert rc == 0, recorder.output()
    assert 'Closed bag' in recorder.output()
    return bag


def test_record_all_topics_and_read_back(robot, tmp_path):
    bag = _record(robot, tmp_path, ["exclude:=['^/rosout$', 'parameter_events']"],
                  signal.SIGINT)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['storage_identifier'] == 'mcap' and meta['version'] == 9
    mcap = bag / meta['relative_file_paths'][0]
    assert mcap.suffix == '.mcap' and mcap.read_bytes()[:8] == b'\x89MCAP0\r\n'
    offered = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles'][0]
               for t in meta['topics_with_message_count']}
    assert offered['/robovac/state']['durability'] == 'transient_local'
    assert offered['/sonar/center']['reliability'] == 'best_effort'

    types, msgs = read_bag(bag)
    assert types == {'/sonar/center': 'sensor_msgs/msg/Range',
                     '/robovac/state': 'std_msgs/msg/String'}
    assert [m.data for _, m in msgs['/robovac/state']] == ['MAPPING']  # latched
    sonar = msgs['/sonar/center']
    assert len(sonar) >= 20
    for _, msg in sonar:
        assert msg.header.frame_id == 'sonar_center'
        assert msg.radiation_type == 0 and math.isclose(msg.max_range, 4.0, rel_tol=1e-6)
        assert msg.range == expected_range(msg.header.stamp.sec)
    stamps = [t for t, _ in sonar]
    assert stamps == sorted(stamps)
    assert abs(stamps[-1] / 1e9 - time.time()) < 120  # receive time, wall clock

    assert bag_tools.main(['info', str(bag)]) == 0


def test_record_requested_topic_stopped_by_sigterm(robot, tmp_path):
    bag = _record(robot, tmp_path, ["topics:=['/robovac/state']"], signal.SIGTERM)
    types, msgs = read_bag(bag)
    assert types == {'/robovac/state': 'std_msgs/msg/String'}
    assert [m.data for _, m in msgs['/robovac/state']] == ['MAPPING']


def poll_tool(env, args, predicate, timeout=30):
    """Run robovac-topic until its stdout satisfies predicate (discovery is async)."""
    end = time.monotonic() + timeout
    while True:
        done = run_tool(env, *args)
        if predicate(done.stdout):
            return done.stdout
        assert time.monotonic() < end, f'{args}: {done.stdout}{done.stderr}'


def test_topic_list_shows_topics_and_types(robot):
    env, _ = robot
    poll_tool(env, ['list', '-t'], lambda out: '/sonar/center [sensor_msgs/msg/Range]' in out
              and '/robovac/state [std_msgs/msg/String]' in out)
    poll_tool(env, ['list'], lambda out: '/sonar/center' in out.split())


def test_topic_echo_once_prints_yaml(robot):
    env, _ = robot
    done = run_tool(env, 'echo', '/sonar/center', '--once', '--timeout', '30')
    assert done.returncode == 0, done.stderr
    assert done.stdout.endswith('---\n') and done.stdout.count('---') == 1
    assert 'range: ' in done.stdout and 'frame_id: sonar_center' in done.stdout
    msg = yaml.safe_load(done.stdout.split('---')[0])
    assert msg['range'] == expected_range(msg['header']['stamp']['sec'])
    assert f"range: {msg['range']}" in done.stdout


def test_topic_echo_latched_and_count(robot):
    env, _ = robot
    done = run_tool(env, 'echo', '/robovac/state', '--once', '--timeout', '30')
    assert done.returncode == 0, done.stderr
    assert done.stdout == 'data: MAPPING\n---\n'
    done = run_tool(env, 'echo', '/sonar/center', '--count', '3', '--timeout', '30')
    assert done.returncode == 0 and done.stdout.count('---\n') == 3


def test_topic_echo_times_out_on_a_silent_topic(robot):
    env, _ = robot
    done = run_tool(env, 'echo', '/nobody/here', '--once', '--timeout', '1')
    assert done.returncode != 0
    assert 'no publisher on /nobody/here' in done.stderr


def test_topic_info_and_hz(robot):
    env, _ = robot
    info = poll_tool(env, ['info', '/robovac/state', '-v'],
                     lambda out: 'Publisher count: 1' in out)
    assert 'Type: std_msgs/msg/String' in info
    assert 'fake_robot: reliable, transient_local' in info
    hz = run_tool(env, 'hz', '/sonar/center', '--timeout', '3').stdout
    rates = [float(line.split()[-1]) for line in hz.splitlines() if 'average rate' in line]
    assert rates and 10.0 < rates[-1] < 30.0, hz


def test_a_sigterm_while_spin_builds_its_wait_set_still_closes_the_bag(tmp_path, monkeypatch):
    # the race of a SIGTERM: rclpy's handler shuts the context down between spin's
    # wait sets, and the next one raises RCLError ("the given context is not valid")
    # rather than ExternalShutdownException; that is a normal stop, exit status 0
    import rclpy
    from rclpy.impl.implementation_singleton import rclpy_implementation
    from robovac_bringup import bag_recorder

    def spin_cut_by_sigterm(node):
        rclpy.shutdown()
        raise rclpy_implementation.RCLError('failed to initialize wait set: the given '
                                            'context is not valid')

    monkeypatch.setattr(bag_recorder.rclpy, 'spin', spin_cut_by_sigterm)
    bag = tmp_path / 'bag'
    assert bag_recorder.main(['--ros-args', '-p', f'output:={bag}',
                              '-p', "topics:=['/robovac/state']"]) == 0
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['storage_identifier'] == 'mcap'
