"""The world node: owns the pybullet world, publishes /clock, the battery, the dirt
sensor and ground truth under /sim/, and drives the wheels from /wheel_duty.

Two clocks. ``realtime`` steps one control period per wall period. ``lockstep``
publishes /clock for tick k, waits until every lockstep participant (the drivers)
has acknowledged tick k on /sim/lockstep_ack and, if asked, the controller has
answered on /wheel_duty, then steps: runs go as fast as the graph can and repeat
for a fixed seed. A participant that stays silent (a driver being restarted) costs
one timeout and is then not waited for until it acknowledges again.
"""
from __future__ import annotations

import json
import os
import time

import pybullet as pb
from diagnostic_msgs.msg import KeyValue
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import BatteryState, JointState
from std_msgs.msg import Bool, Float32, Float64MultiArray, String

from ..dirt import DirtConfig, DirtDetector
from ..ros_params import Param, declare_parameters, non_negative, one_of, positive, unit_interval
from ..simulator import SimConfig, Simulator
from ..world_spec import WorldError, load_world
from ..world_view import quiet_stdout
from .lockstep_driver import run_driver
from .conversions import battery_msg, ground_truth_msg, time_msg, wheel_angles_msg
from .qos import ACK, EVENTS, RELIABLE

PARAMS = [
    Param('world_file', '', 'world file (robovac world format v1)', lambda v: bool(v),
          'a path is required'),
    Param('seed', 0, 'seed of every random draw in the world', lambda v: v >= 0, '>= 0'),
    Param('clock_mode', 'lockstep', 'lockstep or realtime', one_of('lockstep', 'realtime'),
          'lockstep or realtime'),
    Param('control_period_s', 0.05, 'sim time advanced per tick', positive, '> 0'),
    Param('physics_rate_hz', 240.0, 'physics steps per second', positive, '> 0'),
    Param('lockstep_participants', ['sonar_driver', 'imu_driver', 'wheel_encoder_driver',
                                    'cliff_driver'],
          'nodes that acknowledge every tick on /sim/lockstep_ack', kind=list),
    Param('wait_for_nodes', [], 'nodes whose subscriptions must be up before time starts '
          '(the stack: a filter that misses the start never recovers it)', kind=list),
    Param('wait_for_controller', True, 'lockstep waits for a /wheel_duty answer each tick'),
    Param('lockstep_timeout_s', 1.0, 'wall seconds to wait for a tick before going on',
          positive, '> 0'),
    Param('startup_timeout_s', 60.0, 'wall seconds to wait for every participant at start',
          positive, '> 0'),
    Param('gui', False, 'open the pybullet GUI (needs a display)'),
    Param('initial_battery_soc', 1.0, 'state of charge at start', unit_interval, 'in [0, 1]'),
    Param('battery_rate_hz', 2.0, '/battery_state rate', positive, '> 0'),
    Param('dirt_rate_hz', 10.0, '/dirt_detect rate', positive, '> 0'),
    Param('max_sim_time_s', 0.0, 'stop ticking after this much sim time (0: never)',
          non_negative, '>= 0'),
]


class WorldNode(Node):
    def __init__(self, **kwargs):
        super().__init__('world', **kwargs)
        self.p = declare_parameters(self, PARAMS)
        try:
            spec = load_world(self.p['world_file'])
        except WorldError as err:
            raise SystemExit(f'world: {err}') from None
        self.client = self._connect()
        sim_cfg = SimConfig(physics_rate_hz=self.p['physics_rate_hz'])
        self.sim = Simulator(spec, sim_cfg, self.p['seed'], self.client,
                             initial_soc=self.p['initial_battery_soc'])
        self.dirt_detector = DirtDetector(DirtConfig(), self.sim.rng)
        self.clock_pub = self.create_publisher(ClockMsg, '/clock', 10)
        self.gt_pub = self.create_publisher(Odometry, '/sim/ground_truth', RELIABLE)
        self.wheels_pub = self.create_publisher(JointState, '/sim/wheel_angles', RELIABLE)
        self.event_pub = self.create_publisher(String, '/sim/events', EVENTS)
        self.stats_pub = self.create_publisher(String, '/sim/stats', RELIABLE)
        self.battery_pub = self.create_publisher(BatteryState, '/battery_state', 10)
        self.dirt_pub = self.create_publisher(Float32, '/dirt_detect', qos_profile_sensor_data)
        self.create_subscription(Float64MultiArray, '/wheel_duty', self._on_duty, RELIABLE)
        self.create_subscription(Bool, '/vacuum', self._on_vacuum, RELIABLE)
        self.create_subscription(KeyValue, '/sim/lockstep_ack', self._on_ack, ACK)
        self.duty = (0.0, 0.0)
        self.vacuum = False
        self.participants = {n for n in self.p['lockstep_participants'] if n}
        self.absent: set[str] = set()
        self.seen: set[str] = set()
        self.pending: set[str] = set()
        self.answered = True
        self.started = False
        self.tick_wall = time.monotonic()
        self.start_wall = time.monotonic()
        self.next_battery_t = 0.0
        self.next_dirt_t = 0.0
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        period = self.p['control_period_s'] if self.p['clock_mode'] == 'realtime' else 0.02
        self.timer = self.create_timer(period, self._on_timer, clock=steady)
        self.get_logger().info(
            f"world '{spec.name}' ready: {self.p['clock_mode']} clock, "
            f"{self.p['control_period_s'] * 1e3:.0f} ms ticks, seed {self.p['seed']}, "
            f"waiting for {sorted(self.participants) or 'nobody'}; true wheel radii "
            f"{self.sim.wheel_radii[0] * 1e3:.2f} / {self.sim.wheel_radii[1] * 1e3:.2f} mm")
        self._publish_tick()

    def _connect(self) -> int:
        gui = self.p['gui'] and os.environ.get('DISPLAY')
        with quiet_stdout():
            client = pb.connect(pb.GUI if gui else pb.DIRECT)
        if client < 0:
            raise SystemExit('world: cannot start pybullet')
        return client

    # --- inputs --------------------------------------------------------------------------
    def _on_duty(self, msg: Float64MultiArray) -> None:
        if len(msg.data) != 2:
            self.get_logger().warn(f'/wheel_duty needs [left, right], got {len(msg.data)} values',
                                   throttle_duration_sec=5.0)
            return
        self.duty = (msg.data[0], msg.data[1])   # NaN/Inf become 0 in the simulator
        self.answered = True
        self._maybe_advance()

    def _on_vacuum(self, msg: Bool) -> None:
        self.vacuum = bool(msg.data)

    def _on_ack(self, msg: KeyValue) -> None:
        self.seen.add(msg.key)
        self.absent.discard(msg.key)
        if msg.value == str(self._tick_ns()):
            self.pending.discard(msg.key)
        self._maybe_advance()

    # --- ticking -------------------------------------------------------------------------
    def _tick_ns(self) -> int:
        return int(round(self.sim.t * 1e9))

    def _publish_truth(self) -> None:
        """The tick's truth goes out before its clock: the drivers sample on it."""
        self.wheels_pub.publish(wheel_angles_msg(self.sim.t, self.sim.wheel_state()))
        truth = self.sim.ground_truth()
        self.gt_pub.publish(ground_truth_msg(truth))
        self.stats_pub.publish(String(data=json.dumps(self._stats(truth))))

    def _publish_tick(self) -> None:
        self.pending = self.participants - self.absent
        self.answered = not self.p['wait_for_controller']
        self.tick_wall = time.monotonic()
        self._publish_truth()
        self.clock_pub.publish(ClockMsg(clock=time_msg(self.sim.t)))

    def _maybe_advance(self) -> None:
        if self.p['clock_mode'] != 'lockstep':
            return
        if not self.started:
            if not (self.participants <= self.seen and self.answered and self._listening()):
                return
            self.started = True
        if not self.pending and self.answered:
            self._advance()

    def _listening(self) -> bool:
        """Every node of wait_for_nodes is in the graph with its subscriptions discovered."""
        present = dict(self.get_node_names_and_namespaces())
        for name in self.p['wait_for_nodes']:
            if name and (name not in present or not
                         self.get_subscriber_names_and_types_by_node(name, present[name])):
                return False
        return True

    def _on_timer(self) -> None:
        now = time.monotonic()
        if self.p['clock_mode'] == 'realtime':
            self._advance()
            return
        if not self.started:
            if now - self.start_wall > self.p['startup_timeout_s']:
                missing = sorted(self.participants - self.seen)
                if not self._listening():
                    missing.append(f"one of {[n for n in self.p['wait_for_nodes'] if n]}")
                self.get_logger().warn(f'starting without {missing}: no answer in '
                                       f"{self.p['startup_timeout_s']:.0f} s")
                self.absent |= set(missing)
                self.started = True
            elif now - self.tick_wall > 0.1:
                self._publish_tick()     # late joiners need a first clock to answer
            return
        if now - self.tick_wall > self.p['lockstep_timeout_s']:
            late = sorted(self.pending) + ([] if self.answered else ['/wheel_duty'])
            self.absent |= self.pending
            self.get_logger().warn(f'tick t={self.sim.t:.2f}: no answer from {late} in '
                                   f"{self.p['lockstep_timeout_s']:.1f} s, going on",
                                   throttle_duration_sec=2.0)
            self._advance()

    def _advance(self) -> None:
        limit = self.p['max_sim_time_s']
        if limit and self.sim.t >= limit:
            return
        events = self.sim.step(self.p['control_period_s'], self.duty[0], self.duty[1],
                               self.vacuum)
        t = self.sim.t
        for ev in events:
            self.event_pub.publish(String(data=json.dumps(ev.__dict__)))
            if ev.kind in ('collision', 'fall', 'room_exit', 'battery_depleted'):
                self.get_logger().warn(f'{ev.kind} at t={ev.t:.2f} ({ev.x:.2f}, {ev.y:.2f})')
        if t + 1e-9 >= self.next_battery_t:
            self.battery_pub.publish(battery_msg(self.sim.battery, t, self.sim.is_docked()))
            self.next_battery_t = t + 1.0 / self.p['battery_rate_hz']
        if t + 1e-9 >= self.next_dirt_t:
            window = 1.0 / self.p['dirt_rate_hz']
            rate = self.dirt_detector.rate(self.sim.take_picked(), window)
            self.dirt_pub.publish(Float32(data=float(rate)))
            self.next_dirt_t = t + window
        self._publish_tick()

    def _stats(self, truth) -> dict:
        """The tick's record for the evaluator: pose, the vacuum the last step applied,
        counters. One message, so no two topics can race in the record."""
        c = self.sim.counters
        return {'t': truth.t, 'x': truth.x, 'y': truth.y, 'yaw': truth.yaw,
                'vacuum': self.sim.vacuum_on, 'collisions': c.collisions, 'falls': c.falls,
                'room_exits': c.room_exits, 'dirt_total': self.sim.dirt.total,
                'dirt_removed': self.sim.dirt.removed, 'battery_soc': self.sim.battery.soc,
                'battery_depleted': bool(self.sim.battery.depleted),
                'docked': self.sim.is_docked(), 'wall_time_s': time.monotonic() - self.start_wall}

    def destroy_node(self):
        if pb.isConnected(self.client):
            pb.disconnect(self.client)
        super().destroy_node()


NODE_CLASS = WorldNode


def main(args=None):
    run_driver(WorldNode, args)


if __name__ == '__main__':
    main()
