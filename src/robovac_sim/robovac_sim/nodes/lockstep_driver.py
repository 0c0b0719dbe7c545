"""What every sensor driver shares: a view of the world, a tick per lockstep step, and
an acknowledgement of each tick so the lockstep world knows the reading of tick k was
taken before it steps to k+1.

A driver ticks on the world node's ground truth of that tick (``/sim/ground_truth``,
or ``/sim/wheel_angles`` for the encoders), published just before ``/clock``: in its
own process the driver poses its replica of the world from it, in the world's process
it reads the live world. Drivers are simulator nodes; the robot's stack never reads
``/sim/``.
"""
from __future__ import annotations

import zlib

import numpy as np
from diagnostic_msgs.msg import KeyValue
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ..ros_params import Param, declare_parameters, run_node
from ..world_spec import WorldError
from ..world_view import ReplicaWorldView, WorldView
from .qos import ACK, RELIABLE

COMMON_PARAMS = [
    Param('seed', 0, "seed of this driver's noise", lambda v: v >= 0, '>= 0'),
    Param('world_file', '', 'world file (the driver builds its own replica of it)',
          lambda v: bool(v), 'a path is required unless the node runs in the world process'),
    Param('noise', True, 'realistic noise; tests switch it off only to check an algorithm'),
]


class LockstepDriver(Node):
    """Base of the sensor drivers. Subclasses implement ``on_tick(t)``."""

    def __init__(self, name: str, params: list[Param], world_view: WorldView | None = None,
                 trigger: str = 'ground_truth', **kwargs):
        super().__init__(name, **kwargs)
        table = COMMON_PARAMS if world_view is None else \
            [p for p in COMMON_PARAMS if p.name != 'world_file']
        self.p = declare_parameters(self, table + params)
        self.view = world_view or ReplicaWorldView(self.p['world_file'])
        self._owns_view = world_view is None
        # One stream per driver, fixed by the run's seed and the driver's name.
        self.rng = np.random.default_rng([self.p['seed'], zlib.crc32(name.encode())])
        self.ack_pub = self.create_publisher(KeyValue, '/sim/lockstep_ack', ACK)
        self.create_subscription(Odometry, '/sim/ground_truth', self._on_truth, RELIABLE)
        self.create_subscription(JointState, '/sim/wheel_angles', self._on_wheels, RELIABLE)
        self.trigger = trigger
        self.last_t = -1.0
        self.next_due = 0.0

    def due(self, t: float, rate_hz: float) -> bool:
        """True once per period of ``rate_hz`` in sim time."""
        if t + 1e-9 < self.next_due:
            return False
        self.next_due = max(self.next_due + 1.0 / rate_hz, t + 0.5 / rate_hz)
        return True

    def _on_truth(self, msg: Odometry) -> None:
        self.view.update_truth(odom=msg)
        if self.trigger == 'ground_truth':
            self._tick(msg.header.stamp)

    def _on_wheels(self, msg: JointState) -> None:
        self.view.update_truth(wheels=msg)
        if self.trigger == 'wheel_angles':
            self._tick(msg.header.stamp)

    def _tick(self, stamp) -> None:
        t = stamp.sec + stamp.nanosec * 1e-9
        if t > self.last_t:
            self.last_t = t
            self.on_tick(t)
        ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        self.ack_pub.publish(KeyValue(key=self.get_name(), value=str(ns)))

    def on_tick(self, t: float) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def destroy_node(self):
        if self._owns_view:
            self.view.detach()
        super().destroy_node()


def run_driver(factory, args=None) -> None:
    """run_node for the simulator's nodes: a bad world file is a clean error too."""
    run_node(factory, args, (WorldError,))
