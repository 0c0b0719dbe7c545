"""bag_recorder: record topics into a rosbag2 bag (MCAP storage).

Raw subscriptions hand over the serialized CDR bytes, which go into the bag
untouched. Each topic's subscription QoS is adapted to its publishers, and
the publishers' offered QoS is stored so `ros2 bag play` can reproduce it.
Timestamps are the receive time on the node's clock (sim time if
use_sim_time). The bag is closed (index and metadata.yaml written) on
Ctrl-C or SIGTERM.

    ros2 run robovac_bringup robovac-record --ros-args \
        -p output:=run1 -p exclude:="['^/sim/']"
"""

import sys
import time
from functools import partial
from pathlib import Path

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import (InvalidParameterTypeException,
                              ParameterUninitializedException)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.validate_full_topic_name import validate_full_topic_name
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys import Stores, get_typestore

from robovac_bringup.bag_tools import (BAG_VERSION, RECORD_DEPTH, adapt_qos,
                                       compile_patterns, import_message_class,
                                       select_topics, to_bag_qos)


class BagRecorder(Node):

    def __init__(self):
        super().__init__('bag_recorder')
        self._topics, self._exclude, output, period = self._read_parameters()
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._writer = Writer(output, version=BAG_VERSION,
                              storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._output = output
        self._recording = {}   # topic -> (subscription, connection)
        self._ignored = set()  # topics we warned about and skip
        self.get_logger().info(
            f"Recording {', '.join(self._topics) or 'all topics'} to {output}")
        self._discover()
        self.create_timer(period, self._discover)

    def _declare(self, name, kind, default, description):
        try:
            self.declare_parameter(name, kind, ParameterDescriptor(description=description))
        except InvalidParameterTypeException as err:
            raise ValueError(f"parameter '{name}' must be {kind.name.lower()}: {err}") from None
        try:
            value = self.get_parameter(name).value
        except ParameterUninitializedException:
            return default
        return default if value is None else value

    def _read_parameters(self):
        topics = self._declare('topics', Parameter.Type.STRING_ARRAY, [],
                               'exact topic names to record; empty: all topics')
        exclude = self._declare('exclude', Parameter.Type.STRING_ARRAY, [],
                                'regexes (re.search) of topics not to record')
        output = self._declare(
            'output', Parameter.Type.STRING,
            time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S'),
            'bag directory to create; must not exist yet')
        period = self._declare('discovery_period_s', Parameter.Type.DOUBLE, 0.5,
                               'seconds between topic discovery passes')
        resolved = []
        for topic in topics:
            try:
                name = self.resolve_topic_name(topic)
                validate_full_topic_name(name)
            except Exception as err:  # rclpy raises several kinds here
                raise ValueError(
                    f"parameter 'topics': invalid topic name '{topic}': {err}") from None
            resolved.append(name)
        try:
            exclude = compile_patterns(exclude)
        except ValueError as err:
            raise ValueError(f"parameter 'exclude': {err}") from None
        if not output.strip():
            raise ValueError("parameter 'output' must not be empty")
        if Path(output).exists():
            raise ValueError(f"parameter 'output': '{output}' already exists; "
                             'choose a new bag directory')
        if not period > 0.0:
            raise ValueError(f"parameter 'discovery_period_s' must be > 0, got {period}")
        return resolved, exclude, output, period

    def _ignore(self, topic, reason):
        self._ignored.add(topic)
        self.get_logger().warning(f'Not recording {topic}: {reason}')

    def _discover(self):
        graph = self.get_topic_names_and_types()
        for topic, types in select_topics(graph, self._topics, self._exclude):
            if topic in self._recording or topic in self._ignored:
                continue
            if len(types) != 1:
                self._ignore(topic, f"it has several types {types}")
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if publishers:  # else wait: we need their QoS
                self._subscribe(topic, types[0], [p.qos_profile for p in publishers])

    def _subscribe(self, topic, type_name, offers):
        if type_name not in self._typestore.fielddefs:
            return self._ignore(topic, f'no message definition for {type_name}')
        try:
            msg_class = import_message_class(type_name)
        except ImportError as err:
            return self._ignore(topic, f'cannot import {type_name}: {err}')
        reliability, durability = adapt_qos((q.reliability, q.durability) for q in offers)
        qos = QoSProfile(depth=RECORD_DEPTH,
                         reliability=ReliabilityPolicy[reliability.upper()],
                         durability=DurabilityPolicy[durability.upper()])
        connection = self._writer.add_connection(
            topic, type_name, typestore=self._typestore,
            offered_qos_profiles=[to_bag_qos(q) for q in offers])
        subscription = self.create_subscription(
            msg_class, topic, partial(self._write, connection), qos, raw=True)
        self._recording[topic] = (subscription, connection)
        self.get_logger().info(
            f'Subscribed to {topic} [{type_name}] ({reliability}, {durability})')

    def _write(self, connection, data):
        self._writer.write(connection, self.get_clock().now().nanoseconds, data)

    def close(self):
        """Finish the bag: write the MCAP summary and metadata.yaml."""
        if self._writer.storage is None:
            return
        self._writer.close()
        counts = ', '.join(f'{c.topic}: {self._writer.counts[c.id]}'
                           for c in self._writer.connections)
        summary = f'Closed bag {self._output} ({counts or "no topics"})'
        if self.context.ok():
            self.get_logger().info(summary)
        else:  # after Ctrl-C/SIGTERM rclpy is shut down: no /rosout any more
            print(f'[bag_recorder] {summary}', file=sys.stderr)


NODE_CLASS = BagRecorder


def main(args=None):
    rclpy.init(args=args)
    try:
        node = BagRecorder()
    except (ValueError, WriterError, OSError) as err:
        print(f'bag_recorder: error: {err}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # a SIGTERM that shuts rclpy down while spin builds its wait set surfaces as
        # RCLError ("the given context is not valid"): a normal stop, the bag is closed
        if rclpy.ok():
            raise
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
