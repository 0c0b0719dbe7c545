"""Pure helpers for recording and inspecting rosbag2 bags, and `robovac-bag`.

Nothing here imports rclpy, so `robovac-bag info|echo` works on a machine
with only `rosbags` installed. The recorder and `robovac-topic` use the
topic filtering, QoS adaptation and YAML helpers from here.
"""

import argparse
import dataclasses
import importlib
import re
import sys
from datetime import datetime, timezone
from pathlib import Path

import yaml

BAG_VERSION = 9  # the rosbag2 metadata version ROS 2 Jazzy writes and reads
RECORD_DEPTH = 100

# -- type names -----------------------------------------------------------


def normalize_type_name(name):
    """'sensor_msgs/Range', 'sensor_msgs/msg/Range' -> 'sensor_msgs/msg/Range'."""
    parts = name.strip().replace('.', '/').split('/')
    if len(parts) == 2:
        parts.insert(1, 'msg')
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"invalid message type name '{name}' (want pkg/msg/Name)")
    return '/'.join(parts)


def import_message_class(type_name):
    """Import the rclpy message class for 'pkg/msg/Name'."""
    pkg, iface, cls = normalize_type_name(type_name).split('/')
    module = importlib.import_module(f'{pkg}.{iface}')
    try:
        return getattr(module, cls)
    except AttributeError:
        raise ImportError(f"module '{pkg}.{iface}' has no message '{cls}'") from None


# -- topic selection ------------------------------------------------------


def compile_patterns(patterns):
    """Compile regexes, raising ValueError naming the bad one."""
    compiled = []
    for pattern in patterns:
        try:
            compiled.append(re.compile(pattern))
        except re.error as err:
            raise ValueError(f"invalid regex '{pattern}': {err}") from None
    return compiled


def is_hidden(topic):
    return any(part.startswith('_') for part in topic.split('/'))


def select_topics(names_and_types, requested=(), exclude=()):
    """Filter the graph's [(topic, [types])] for recording.

    requested: exact topic names (empty: every non-hidden topic).
    exclude: compiled regexes; a topic matching any (re.search) is dropped.
    """
    wanted = set(requested)
    selected = []
    for topic, types in names_and_types:
        if wanted and topic not in wanted:
            continue
        if not wanted and is_hidden(topic):
            continue
        if any(p.search(topic) for p in exclude):
            continue
        selected.append((topic, list(types)))
    return sorted(selected)


# -- QoS ------------------------------------------------------------------


def _policy_name(value):
    """Enum member, int-enum or string -> lower-case policy name."""
    return str(getattr(value, 'name', value)).lower()


def adapt_qos(offers):
    """Pick (reliability, durability) a subscriber needs to hear every offer.

    offers: [(reliability, durability)] of the publishers, as enums or names.
    Like rosbag2: reliable / transient_local only if every publisher offers
    it, else best_effort / volatile (which match any publisher).
    """
    offers = [(_policy_name(r), _policy_name(d)) for r, d in offers]
    reliable = bool(offers) and all(r == 'reliable' for r, _ in offers)
    latched = bool(offers) and all(d == 'transient_local' for _, d in offers)
    return ('reliable' if reliable else 'best_effort',
            'transient_local' if latched else 'volatile')


def to_bag_qos(profile):
    """An rclpy QoSProfile (duck-typed) -> rosbags Qos for the bag metadata."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory,
                                    QosLiveliness, QosReliability, QosTime)

    def enum(cls, value):
        return cls[_policy_name(value).upper()]

    def time(duration):
        return QosTime(*divmod(int(duration.nanoseconds), 1_000_000_000))

    return Qos(enum(QosHistory, profile.history), int(profile.depth),
               enum(QosReliability, profile.reliability),
               enum(QosDurability, profile.durability),
               time(profile.deadline), time(profile.lifespan),
               enum(QosLiveliness, profile.liveliness),
               time(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


# -- messages as YAML (what `ros2 topic echo` prints) ---------------------


def _truncate(seq, limit):
    return list(seq[:limit]) + ['...'] if limit and len(seq) > limit else list(seq)


def to_plain(value, truncate=None):
    """rclpy or rosbags message -> dicts/lists/scalars in field order."""
    if hasattr(value, 'get_fields_and_field_types'):  # rclpy message
        return {f: to_plain(getattr(value, f), truncate)
                for f in value.get_fields_and_field_types()}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_plain(getattr(value, f.name), truncate)
                for f in dataclasses.fields(value) if 'ClassVar' not in str(f.type)}
    if isinstance(value, (bytes, bytearray)):
        value = list(value)
    if hasattr(value, 'tolist'):  # numpy array or scalar, array.array
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [to_plain(v, truncate) for v in _truncate(value, truncate)]
    if isinstance(value, str) and truncate and len(value) > truncate:
        return value[:truncate] + '...'
    return value


def message_to_yaml(msg, truncate=None):
    return yaml.safe_dump(to_plain(msg, truncate), sort_keys=False,
                          allow_unicode=True, default_flow_style=False,
                          width=sys.maxsize)


# -- robovac-bag ----------------------------------------------------------


def _stamp(ns):
    when = datetime.fromtimestamp(ns / 1e9, tz=timezone.utc)
    return f"{when.strftime('%b %d %Y %H:%M:%S.%f')[:-3]} UTC ({ns / 1e9:.9f})"


def _open_reader(bag):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    return AnyReader([Path(bag)],
                     default_typestore=get_typestore(Stores.ROS2_JAZZY))


def bag_info(bag):
    """A `ros2 bag info`-like summary of a bag directory."""
    bag = Path(bag)
    meta_file = bag / 'metadata.yaml'
    meta = {}
    if meta_file.exists():
        meta = yaml.safe_load(meta_file.read_text())['rosbag2_bagfile_information']
    files = [p for p in sorted(bag.iterdir()) if p.name != 'metadata.yaml']
    size = sum(p.stat().st_size for p in files)
    with _open_reader(bag) as reader:
        lines = [
            f"Files:             {', '.join(p.name for p in files)}",
            f'Bag size:          {size / 1024:.1f} KiB',
            f"Storage id:        {meta.get('storage_identifier', '?')}",
            f"Version:           {meta.get('version', '?')}",
            f'Duration:          {reader.duration / 1e9:.3f}s',
        ]
        if reader.message_count:
            lines += [f'Start:             {_stamp(reader.start_time)}',
                      f'End:               {_stamp(reader.end_time)}']
        lines.append(f'Messages:          {reader.message_count}')
        label = 'Topic information: '
        for topic, info in sorted(reader.topics.items()):
            lines.append(f'{label}Topic: {topic} | Type: {info.msgtype} | '
                         f'Count: {info.msgcount} | Serialization Format: cdr')
            label = ' ' * len(label)
    return '\n'.join(lines)


def bag_messages(bag, topic):
    """Yield (timestamp_ns, message) of one topic, deserialized."""
    with _open_reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            raise KeyError(f"topic '{topic}' not in bag; it has: "
                           f"{', '.join(sorted(reader.topics)) or 'nothing'}")
        for conn, stamp, raw in reader.messages(connections=conns):
            yield stamp, reader.deserialize(raw, conn.msgtype)


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog='robovac-bag', description='Inspect rosbag2 bags (no ROS needed).')
    sub = parser.add_subparsers(dest='verb', required=True)
    sub.add_parser('info', help='summarize a bag').add_argument('bag')
    echo = sub.add_parser('echo', help="print a topic's messages as YAML")
    echo.add_argument('bag')
    echo.add_argument('topic')
    echo.add_argument('--count', type=int, default=0,
                      help='stop after N messages (0: all)')
    echo.add_argument('--truncate-length', type=int, default=128,
                      help='shorten arrays and strings longer than this (0: never)')
    args = parser.parse_args(argv)
    if not Path(args.bag).is_dir():
        parser.error(f"'{args.bag}' is not a bag directory")
    try:
        if args.verb == 'info':
            print(bag_info(args.bag))
            return 0
        for n, (_, msg) in enumerate(bag_messages(args.bag, args.topic), 1):
            print(message_to_yaml(msg, args.truncate_length), end='---\n', flush=True)
            if n == args.count:
                break
    except KeyError as err:
        print(f'robovac-bag: error: {err.args[0]}', file=sys.stderr)
        return 1
    except BrokenPipeError:
        pass
    return 0


if __name__ == '__main__':
    sys.exit(main())
