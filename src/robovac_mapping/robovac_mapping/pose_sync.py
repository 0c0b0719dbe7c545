"""Each reading at the pose of its own stamp, not at the latest pose that came in.

The mapper places a sonar cone or a cliff reading at the robot's pose. The UKF's pose
of a tick reaches the occupancy_grid node after that tick's sensor readings (it is
computed from them), typically one 50 ms tick later and in one reading of ten three
ticks or more (bench-motion's bags: 0.15 s at the 90th percentile, 0.5 s at most). So
"the latest pose" is an older one; turning on the spot at 2 rad/s, a cone placed 0.15 s
late points 0.3 rad off, and its long reading clears the wall it grazed in truth, or
its arc lands on floor. tf2's answer is to look the transform up at the message's
stamp; this is that for one moving frame: poses are kept for ``history_s``, a reading
waits until a pose at or after its stamp has come, and then gets the pose
interpolated at its stamp (position linearly, heading along the shorter arc).

A reading older than every kept pose is dropped (``stale``), and so is one stamped more
than ``max_wait_s`` after the newest pose (``unmatched``): the UKF has stopped or
fallen that far behind, or the stamp is wrong; so the queue holds at most max_wait_s
of readings, and one reading stamped far in the future cannot hold up the rest.
Before the first pose nothing is kept. Poses whose stamp is not after the newest kept
one are ignored (``pose_out_of_order``). Pure Python, no ROS.
"""
from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

from .errors import MappingError


@dataclass(frozen=True)
class PoseSyncConfig:
    history_s: float = 2.0          # poses kept (stamp span) for readings to look up
    max_wait_s: float = 1.0         # readings this far ahead of the newest pose wait for it

    def __post_init__(self):
        for name in ('history_s', 'max_wait_s'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value <= 0:
                raise MappingError(f'{name} must be finite and > 0, got {value!r}')


def interpolate(t: float, t0: float, pose0, t1: float, pose1) -> tuple:
    """The pose at t between (t0, pose0) and (t1, pose1), t0 <= t <= t1."""
    if t1 <= t0:
        return tuple(pose1)
    f = (t - t0) / (t1 - t0)
    turn = math.remainder(pose1[2] - pose0[2], math.tau)
    return (pose0[0] + f * (pose1[0] - pose0[0]), pose0[1] + f * (pose1[1] - pose0[1]),
            math.remainder(pose0[2] + f * turn, math.tau))


class PoseSync:
    """Pairs readings (any object, with a stamp) with the pose at their stamp.

    ``add_pose`` and ``add_reading`` both return the (reading, pose) pairs that have
    become ready, in the order of the readings' arrival."""

    def __init__(self, config: PoseSyncConfig | None = None):
        self.config = PoseSyncConfig() if config is None else config
        self._stamps: deque = deque()
        self._poses: deque = deque()
        self._waiting: deque = deque()          # (stamp, reading), in arrival order
        self.counts = {'matched': 0, 'stale': 0, 'unmatched': 0, 'pose_out_of_order': 0}

    @property
    def waiting(self) -> int:
        return len(self._waiting)

    def add_pose(self, t: float, pose) -> list:
        if self._stamps and t <= self._stamps[-1]:
            self.counts['pose_out_of_order'] += 1
            return []
        self._stamps.append(float(t))
        self._poses.append(tuple(float(v) for v in pose))
        while len(self._stamps) > 2 and self._stamps[1] <= t - self.config.history_s:
            self._stamps.popleft()
            self._poses.popleft()
        return self._release()

    def add_reading(self, t: float, reading) -> list:
        ready = []
        if self._place(float(t), reading, ready):   # the poses have not changed: only
            self._waiting.append((float(t), reading))  # this reading can be ready
        return ready

    def _release(self) -> list:
        ready = []
        self._waiting = deque((t, r) for t, r in self._waiting if self._place(t, r, ready))
        return ready

    def _place(self, t: float, reading, ready: list) -> bool:
        """Pair the reading with the pose of its stamp into ``ready``, or drop it
        (counted); True if it has to wait for a newer pose."""
        newest_pose = self._stamps[-1] if self._stamps else -math.inf
        if t <= newest_pose:
            pose = self._pose_at(t)
            if pose is None:
                self.counts['stale'] += 1
            else:
                self.counts['matched'] += 1
                ready.append((reading, pose))
            return False
        if not t - newest_pose <= self.config.max_wait_s:
            self.counts['unmatched'] += 1           # (also every reading before a pose)
            return False
        return True

    def _pose_at(self, t: float):
        """The kept poses interpolated at t (<= the newest stamp); None before them all."""
        stamps = self._stamps
        i = bisect.bisect_left(stamps, t)
        if i == 0:
            return self._poses[0] if stamps[0] == t else None
        if stamps[i] == t:
            return self._poses[i]
        return interpolate(t, stamps[i - 1], self._poses[i - 1], stamps[i], self._poses[i])
