"""The bringup's own node and its two ways to run a graph.

The monitor reads only what a user would watch (/clock, /robovac/state,
/battery_state) for the status line and to know when a run is over; it never reads
ground truth.
"""
from __future__ import annotations

import importlib
import inspect
import signal
import sys
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from robovac_sim.nodes.qos import LATCHED
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import BatteryState
from std_msgs.msg import String

from .bringup import FINAL_STATES, NODES, StatusLine
from .supervisor import ChildSpec, Supervisor

LINGER_S = 1.0          # after DONE/ERROR, let the last messages reach the evaluator
TEARDOWN_TIMEOUT_S = 5.0


def teardown(executor, nodes, timeout_s: float = TEARDOWN_TIMEOUT_S) -> bool:
    """Destroy ``nodes`` and shut rclpy down, giving up after ``timeout_s``.

    Fast DDS can block deleting a writer once its peers are gone (seen once in a
    bench-motion run: the bringup hung in the monitor's destroy_publisher after its
    children had stopped, until the benchmark's wall limit killed it, so it never
    rendered map.png). The run's results do not depend on it, so the teardown runs in
    a daemon thread; False means it hung and the caller should leave with os._exit
    rather than wait for it again at interpreter exit."""
    def work():
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        rclpy.try_shutdown()

    worker = threading.Thread(target=work, name='rclpy-teardown', daemon=True)
    worker.start()
    worker.join(timeout_s)
    if worker.is_alive():
        print(f'[bringup] rclpy teardown still blocked after {timeout_s:.0f} s; '
              'leaving it to process exit', file=sys.stderr)
        return False
    return True


class Monitor(Node):
    def __init__(self):
        super().__init__('bringup_monitor')
        self.sim_time = 0.0
        self.state = None
        self.battery = None
        self.wall_start = time.monotonic()
        self.first_clock_wall = None
        self.create_subscription(ClockMsg, '/clock', self._on_clock, 10)
        self.create_subscription(String, '/robovac/state', self._on_state, LATCHED)
        self.create_subscription(BatteryState, '/battery_state', self._on_battery, 10)

    def _on_clock(self, msg):
        self.sim_time = msg.clock.sec + msg.clock.nanosec * 1e-9
        if self.first_clock_wall is None:
            self.first_clock_wall = time.monotonic()

    def _on_state(self, msg):
        self.state = msg.data

    def _on_battery(self, msg):
        self.battery = msg.percentage

    def rtf(self) -> float:
        if self.first_clock_wall is None:
            return 0.0
        return self.sim_time / max(time.monotonic() - self.first_clock_wall, 1e-3)


class _Stop:
    """SIGINT/SIGTERM ask the run to end; the loop then shuts everything down in order."""

    def __init__(self):
        self.requested = False
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handle)

    def _handle(self, signum, _frame):
        if self.requested:          # second Ctrl-C: the user means it
            raise KeyboardInterrupt
        self.requested = True


def _run_loop(args, executor, monitor, status, stop, poll=lambda: None, fatal=lambda: None):
    """Spin until the mission ends, the sim-time or wall limit passes, or a stop."""
    ended_at = None
    deadline = time.monotonic() + args.timeout if args.timeout else None
    reason = 'stopped'
    while not stop.requested:
        executor.spin_once(timeout_sec=0.02)
        poll()
        status.show(monitor)
        if fatal():
            reason = fatal()
            break
        if monitor.state in FINAL_STATES and ended_at is None:
            ended_at = time.monotonic()
        if ended_at is not None and time.monotonic() - ended_at > LINGER_S:
            reason = f'mission ended: {monitor.state}'
            break
        if args.max_sim_time and monitor.sim_time >= args.max_sim_time - 1e-6:
            reason = f'sim time limit {args.max_sim_time:.0f} s'
            break
        if deadline and time.monotonic() > deadline:
            reason = f'wall time limit {args.timeout:.0f} s'
            break
    status.show(monitor, force=True)
    print(f'[bringup] {reason}; shutting down', file=sys.stderr)
    return 1 if fatal() else 0


def run_processes(args, nodes, params_file, env) -> int:
    supervisor = Supervisor(env, args.out / 'logs', say=lambda s: print(s, file=sys.stderr))
    stop = _Stop()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    monitor = Monitor()
    executor = SingleThreadedExecutor()
    executor.add_node(monitor)
    try:
        for name in nodes:
            module, restart = NODES[name]
            supervisor.start(ChildSpec(name, [sys.executable, '-m', module, '--ros-args',
                                              '--params-file', str(params_file)], restart))
        code = _run_loop(args, executor, monitor, StatusLine(args.quiet), stop,
                         supervisor.poll, lambda: supervisor.fatal)
    finally:
        supervisor.stop()
        args.teardown_hung = not teardown(executor, [monitor])
    return code


def _single_process_nodes(names):
    """Build every node in this process; the drivers share the world's pybullet client."""
    from robovac_sim.nodes.world_node import WorldNode
    from robovac_sim.world_view import WorldView
    built, view = [], None
    for name in names:
        module = importlib.import_module(NODES[name][0])
        if name == 'world':
            world = WorldNode()
            view = WorldView(world.client, world.sim.robot)
            built.append(world)
        else:
            cls = module.NODE_CLASS
            shares_world = 'world_view' in inspect.signature(cls).parameters
            built.append(cls(world_view=view) if shares_world else cls())
    return built


def run_single_process(args, nodes, params_file, env) -> int:
    import os
    os.environ.update(env)
    stop = _Stop()
    rclpy.init(args=['--ros-args', '--params-file', str(params_file)],
               signal_handler_options=SignalHandlerOptions.NO)
    built = []
    executor = SingleThreadedExecutor()
    monitor = Monitor()
    try:
        built = _single_process_nodes(nodes)
        for node in built + [monitor]:
            executor.add_node(node)
        return _run_loop(args, executor, monitor, StatusLine(args.quiet), stop)
    finally:
        args.teardown_hung = not teardown(executor, list(reversed(built + [monitor])))
