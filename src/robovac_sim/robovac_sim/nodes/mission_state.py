"""/robovac/state for the test fixtures that stand in for the mission: latched, and
published only when the state changes."""
from __future__ import annotations

from std_msgs.msg import String

from .qos import LATCHED


class MissionState:
    def __init__(self, node):
        self._pub = node.create_publisher(String, '/robovac/state', LATCHED)
        self.state = None

    def set(self, state: str) -> None:
        if state != self.state:
            self.state = state
            self._pub.publish(String(data=state))
