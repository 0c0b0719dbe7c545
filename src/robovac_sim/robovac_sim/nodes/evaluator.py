"""Evaluator node: records ground truth, the stack's estimate and the world's events
into the run folder, and scores the run (metrics.json) with the pure evaluation core.

It writes as it goes (ground_truth.csv, estimate.csv, events.jsonl, flushed every
second) so that even a run that is killed leaves data that `robovac-evaluate`
can score afterwards.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

from diagnostic_msgs.msg import KeyValue
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import BatteryState
from std_msgs.msg import String

from .. import run_record
from ..ros_params import Param, declare_parameters
from ..world_spec import WorldError, load_world
from .conversions import yaw_of
from .lockstep_driver import run_driver
from .qos import ACK, EVENTS, LATCHED, RELIABLE

PARAMS = [
    Param('world_file', '', 'world file the run uses', lambda v: bool(v), 'a path is required'),
    Param('seed', 0, 'seed of the run (reported)', lambda v: v >= 0, '>= 0'),
    Param('output_dir', 'out/run', 'folder for ground_truth.csv, metrics.json, ...',
          lambda v: bool(v), 'a path is required'),
]


class Evaluator(Node):
    def __init__(self, **kwargs):
        super().__init__('evaluator', **kwargs)
        self.p = declare_parameters(self, PARAMS)
        try:
            self.spec = load_world(self.p['world_file'])
        except WorldError as err:
            raise SystemExit(f'evaluator: {err}') from None
        self.out = Path(self.p['output_dir'])
        self.out.mkdir(parents=True, exist_ok=True)
        self.recorder = run_record.RunRecorder(self.out)
        self.state = None
        self.battery_min = None
        self.stats = {}
        self.wall_start = time.monotonic()
        self.last_truth_t = -1.0
        # A lockstep participant: the world waits for each tick to be recorded, so
        # ground_truth.csv has every tick even when this node starts late.
        self.ack_pub = self.create_publisher(KeyValue, '/sim/lockstep_ack', ACK)
        self.create_subscription(Odometry, '/odometry/filtered', self._on_estimate, 50)
        self.create_subscription(String, '/sim/events', self._on_event, EVENTS)
        self.create_subscription(String, '/sim/stats', self._on_tick, RELIABLE)
        self.create_subscription(String, '/robovac/state', self._on_state, LATCHED)
        self.create_subscription(BatteryState, '/battery_state', self._on_battery, 10)

    def _on_tick(self, msg: String) -> None:
        """The world's record of a tick (/sim/stats): pose, applied vacuum, counters."""
        stats = json.loads(msg.data)
        t = stats['t']
        self.ack_pub.publish(KeyValue(key=self.get_name(), value=str(int(round(t * 1e9)))))
        self.stats = stats
        if t <= self.last_truth_t:      # tick 0 is repeated until every node is up
            return
        self.last_truth_t = t
        self.recorder.ground_truth(t, stats['x'], stats['y'], stats['yaw'], stats['vacuum'],
                                   self.state or '')

    def _on_estimate(self, msg: Odometry) -> None:
        p = msg.pose.pose
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if all(math.isfinite(v) for v in (p.position.x, p.position.y)):
            self.recorder.estimate(t, p.position.x, p.position.y, yaw_of(p.orientation))

    def _on_event(self, msg: String) -> None:
        self.recorder.event(json.loads(msg.data))

    def _on_state(self, msg: String) -> None:
        self.state = msg.data

    def _on_battery(self, msg: BatteryState) -> None:
        pct = float(msg.percentage) * 100.0
        if math.isfinite(pct):
            self.battery_min = pct if self.battery_min is None else min(self.battery_min, pct)

    def write_metrics(self) -> dict:
        self.recorder.flush()
        extras = {'seed': self.p['seed'], 'final_state': self.state,
                  'wall_time_s': self.stats.get('wall_time_s', time.monotonic() - self.wall_start),
                  'battery_min_pct': self.battery_min,
                  'stats': self.stats}
        self.recorder.write_extras(extras)
        return run_record.evaluate_dir(self.spec, self.out)

    def destroy_node(self):
        try:
            self.write_metrics()
        finally:
            self.recorder.close()
            super().destroy_node()


NODE_CLASS = Evaluator


def main(args=None):
    run_driver(Evaluator, args)


if __name__ == '__main__':
    main()
