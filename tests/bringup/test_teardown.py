"""The bringup's rclpy teardown gives up on a destroy that never returns.

Fast DDS once blocked a bench-motion run's bringup in destroy_publisher after its
children had stopped; the teardown must return (False) instead of hanging the run.
Fake nodes and executor stand in for rclpy's; rclpy.try_shutdown is real (a no-op
without an init).
"""

import threading
import time

from robovac_bringup.monitor import teardown


class FakeExecutor:
    def __init__(self):
        self.removed = []

    def remove_node(self, node):
        self.removed.append(node)


class FakeNode:
    def __init__(self, release: threading.Event | None = None):
        self.release = release
        self.destroyed = False

    def destroy_node(self):
        if self.release is not None:
            self.release.wait()         # blocks like the hung DDS writer
        self.destroyed = True


def test_teardown_destroys_every_node():
    executor, nodes = FakeExecutor(), [FakeNode(), FakeNode()]
    assert teardown(executor, nodes, timeout_s=5.0) is True
    assert executor.removed == nodes
    assert all(n.destroyed for n in nodes)


def test_teardown_returns_when_a_destroy_hangs():
    release = threading.Event()
    executor, stuck = FakeExecutor(), FakeNode(release)
    t0 = time.monotonic()
    try:
        assert teardown(executor, [stuck], timeout_s=0.2) is False
        assert time.monotonic() - t0 < 2.0
        assert not stuck.destroyed
    finally:
        release.set()                   # let the daemon thread finish
