"""robovac-topic: a small stand-in for `ros2 topic` (list, echo, hz, info).

    robovac-topic list [-t]
    robovac-topic echo /sonar/center [--once | --count N] [--timeout S]
    robovac-topic hz /sonar/center [--window N] [--timeout S]
    robovac-topic info /robovac/state [-v]

There is no ros2 daemon: every call discovers the graph itself, so `list`
spins --spin-time seconds (default 2) to let discovery settle, and `info`
waits up to --spin-time seconds (default 5) for the topic to appear.
"""

import argparse
import os
import statistics
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from robovac_bringup.bag_tools import adapt_qos, import_message_class, message_to_yaml


def rate_stats(stamps):
    """(rate_hz, min_s, max_s, std_s) of receive times in seconds, or None."""
    if len(stamps) < 2:
        return None
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    mean = sum(gaps) / len(gaps)
    return (1.0 / mean if mean > 0 else float('inf'), min(gaps), max(gaps),
            statistics.pstdev(gaps))


def _spin_until(node, done, timeout):
    """Spin until done() is true; False if `timeout` (None: never) ran out."""
    end = None if timeout is None else time.monotonic() + timeout
    while not done():
        if end is not None and time.monotonic() >= end:
            return False
        rclpy.spin_once(node, timeout_sec=0.05)
    return True


def _topic_type(node, topic, timeout):
    """Wait for `topic` to have a publisher; return its type (or exit 1)."""
    found = {}

    def published():
        types = dict(node.get_topic_names_and_types()).get(topic)
        if types and node.count_publishers(topic):
            found['types'] = types
        return 'types' in found

    first = 2.0 if timeout is None else min(2.0, timeout)
    if not _spin_until(node, published, first):
        print(f'waiting for {topic} to be published...', file=sys.stderr)
        if not _spin_until(node, published, None if timeout is None else timeout - first):
            sys.exit(f'robovac-topic: error: no publisher on {topic}')
    if len(found['types']) > 1:
        sys.exit(f'robovac-topic: error: {topic} has several types {found["types"]}')
    return found['types'][0]


def _qos(node, topic, reliability, durability):
    offers = [(p.qos_profile.reliability, p.qos_profile.durability)
              for p in node.get_publishers_info_by_topic(topic)]
    auto_rel, auto_dur = adapt_qos(offers)
    rel = auto_rel if reliability == 'auto' else reliability
    dur = auto_dur if durability == 'auto' else durability
    return QoSProfile(depth=10, reliability=ReliabilityPolicy[rel.upper()],
                      durability=DurabilityPolicy[dur.upper()])


def cmd_list(node, args):
    _spin_until(node, lambda: False, args.spin_time)
    for topic, types in sorted(node.get_topic_names_and_types()):
        print(f"{topic} [{', '.join(types)}]" if args.show_types else topic)
    return 0


def cmd_info(node, args):
    def known():
        return args.topic in dict(node.get_topic_names_and_types())

    if _spin_until(node, known, args.spin_time):
        _spin_until(node, lambda: False, 0.5)  # let the endpoint counts settle
    types = dict(node.get_topic_names_and_types()).get(args.topic)
    if not types:
        print(f"Unknown topic '{args.topic}'", file=sys.stderr)
        return 1
    pubs = node.get_publishers_info_by_topic(args.topic)
    subs = node.get_subscriptions_info_by_topic(args.topic)
    print(f"Type: {', '.join(types)}")
    for label, endpoints in (('Publisher', pubs), ('Subscription', subs)):
        print(f'{label} count: {len(endpoints)}')
        for e in endpoints if args.verbose else ():
            q = e.qos_profile
            print(f'  {e.node_namespace.rstrip("/")}/{e.node_name}: '
                  f'{q.reliability.name.lower()}, {q.durability.name.lower()}')
    return 0


def cmd_echo(node, args):
    start = time.monotonic()
    topic_type = _topic_type(node, args.topic, args.timeout)
    qos = _qos(node, args.topic, args.qos_reliability, args.qos_durability)
    count = 1 if args.once else args.count
    received = [0]
    truncate = None if args.full_length else args.truncate_length

    def on_message(msg):
        if count and received[0] >= count:
            return
        received[0] += 1
        print(message_to_yaml(msg, truncate), end='---\n', flush=True)

    node.create_subscription(import_message_class(topic_type), args.topic, on_message, qos)
    left = None if args.timeout is None else max(0.0, args.timeout - (time.monotonic() - start))
    finished = _spin_until(node, lambda: count and received[0] >= count, left)
    return 0 if finished or not count else 1


def cmd_hz(node, args):
    msg_class = import_message_class(_topic_type(node, args.topic, args.timeout))
    qos = _qos(node, args.topic, 'auto', 'volatile')
    stamps = []

    def on_message(_raw):
        stamps.append(time.monotonic())
        del stamps[:-args.window]

    node.create_subscription(msg_class, args.topic, on_message, qos, raw=True)
    end = None if args.timeout is None else time.monotonic() + args.timeout
    while end is None or time.monotonic() < end:
        _spin_until(node, lambda: False, 1.0)
        stats = rate_stats(stamps)
        if stats is None:
            print('no new messages', flush=True)
            continue
        rate, low, high, std = stats
        print(f'average rate: {rate:.3f}\n\tmin: {low:.3f}s max: {high:.3f}s '
              f'std dev: {std:.5f}s window: {len(stamps)}', flush=True)
    return 0


def _parser():
    parser = argparse.ArgumentParser(prog='robovac-topic', description=__doc__.split('\n')[0])
    sub = parser.add_subparsers(dest='verb', required=True)
    p = sub.add_parser('list', help='list topics')
    p.add_argument('-t', '--show-types', action='store_true')
    p.add_argument('--spin-time', type=float, default=2.0, help='discovery time (s)')
    p.set_defaults(func=cmd_list)
    p = sub.add_parser('info', help="a topic's type and endpoint counts")
    p.add_argument('topic')
    p.add_argument('-v', '--verbose', action='store_true', help='list endpoints and QoS')
    p.add_argument('--spin-time', type=float, default=5.0,
                   help='how long to wait for the topic to appear (s)')
    p.set_defaults(func=cmd_info)
    p = sub.add_parser('echo', help='print messages as YAML')
    p.add_argument('topic')
    p.add_argument('--once', action='store_true', help='print one message and exit')
    p.add_argument('--count', type=int, default=0, help='exit after N messages')
    p.add_argument('--timeout', type=float, help='give up after S seconds (exit 1)')
    p.add_argument('--qos-reliability', default='auto',
                   choices=['auto', 'reliable', 'best_effort'])
    p.add_argument('--qos-durability', default='auto',
                   choices=['auto', 'volatile', 'transient_local'])
    p.add_argument('--truncate-length', type=int, default=128,
                   help='shorten arrays and strings longer than this')
    p.add_argument('--full-length', action='store_true', help='never truncate')
    p.set_defaults(func=cmd_echo)
    p = sub.add_parser('hz', help='print the receive rate every second')
    p.add_argument('topic')
    p.add_argument('--window', type=int, default=10000, help='messages in the statistics')
    p.add_argument('--timeout', type=float, help='stop after S seconds')
    p.set_defaults(func=cmd_hz)
    return parser


def main(argv=None):
    parser = _parser()
    args = parser.parse_args(argv)
    if getattr(args, 'window', 2) < 2:
        parser.error('--window must be at least 2')
    rclpy.init()
    node = rclpy.create_node(f'_robovac_topic_{os.getpid()}')
    try:
        return args.func(node, args)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except BrokenPipeError:
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
