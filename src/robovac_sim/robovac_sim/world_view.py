"""Read-only access to the pybullet world, for the sensor drivers.

In single-process mode a driver is handed the world node's own client
(``WorldView``). In its own process a driver holds a replica (``ReplicaWorldView``):
the same world file built by the same builder in a private DIRECT client, with the
robot posed each tick from the world node's ground truth. pybullet's shared-memory
server was the first choice, but it serves two clients at most (its two memory
blocks, key and key+1; a third client fails to connect) and spins a core polling
them, so four drivers cannot attach to it.
"""
from __future__ import annotations

import contextlib
import math
import os
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from .robot import RobotHandles
from .robot_geometry import ROBOT, SensorMount


@contextlib.contextmanager
def quiet_stdout():
    """pybullet prints thread chatter on fd 1 when connecting: keep driver output clean."""
    try:
        fd = os.dup(1)
    except OSError:  # pragma: no cover
        yield
        return
    with open(os.devnull, 'w') as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(fd, 1)
            os.close(fd)


@dataclass(frozen=True)
class BasePose:
    x: float
    y: float
    z: float
    quaternion: tuple        # x, y, z, w (pybullet order)

    @property
    def yaw(self) -> float:
        qx, qy, qz, qw = self.quaternion
        return math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))

    def rotation(self) -> np.ndarray:
        return np.asarray(pb.getMatrixFromQuaternion(self.quaternion)).reshape(3, 3)


class WorldView:
    def __init__(self, client: int, robot: RobotHandles):
        self.client = client
        self.robot = robot

    def update_truth(self, odom=None, wheels=None) -> None:
        """The live world needs no update: pybullet already holds the truth."""

    def detach(self) -> None:
        """The world node owns the live client."""

    # --- state ---------------------------------------------------------------------------
    def base_pose(self) -> BasePose:
        pos, orn = pb.getBasePositionAndOrientation(self.robot.body, physicsClientId=self.client)
        return BasePose(pos[0], pos[1], pos[2] - ROBOT.wheel_radius_m, tuple(orn))

    def base_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """Linear (m/s) and angular (rad/s) velocity in the world frame."""
        lin, ang = pb.getBaseVelocity(self.robot.body, physicsClientId=self.client)
        return np.asarray(lin), np.asarray(ang)

    def wheel_angles(self) -> tuple[float, float]:
        states = pb.getJointStates(self.robot.body, list(self.robot.wheels),
                                   physicsClientId=self.client)
        return states[0][0], states[1][0]

    def mount_pose(self, mount: SensorMount, pose: BasePose | None = None):
        """World position and rotation matrix (x along the sensor axis) of a sensor mount."""
        pose = pose or self.base_pose()
        rot = pose.rotation()
        pos = np.array([pose.x, pose.y, pose.z]) + rot @ np.array([mount.x, mount.y, mount.z])
        cy, sy = math.cos(mount.yaw), math.sin(mount.yaw)
        cp, sp = math.cos(mount.pitch), math.sin(mount.pitch)
        r_mount = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ \
            np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        return pos, rot @ r_mount

    def cast(self, origins: np.ndarray, directions: np.ndarray, max_range: float):
        """Cast rays; returns distances (inf on no hit), |cos incidence| and hit body ids."""
        ends = origins + directions * max_range
        hits = pb.rayTestBatch(origins.tolist(), ends.tolist(), physicsClientId=self.client)
        n = len(hits)
        dist = np.full(n, np.inf)
        cos_inc = np.zeros(n)
        bodies = np.full(n, -1, dtype=int)
        for i, hit in enumerate(hits):
            body, _link, frac, _pos, normal = hit
            if body < 0 or body == self.robot.body:
                continue
            dist[i] = frac * max_range
            cos_inc[i] = abs(float(np.dot(directions[i], normal)))
            bodies[i] = body
        return dist, cos_inc, bodies


class ReplicaWorldView(WorldView):
    """A private copy of the static world, with the robot posed from ground truth."""

    def __init__(self, world_file: str):
        from .robot import create_robot
        from .world_builder import build_world
        from .world_spec import load_world
        spec = load_world(world_file)
        with quiet_stdout():
            client = pb.connect(pb.DIRECT)
        build_world(spec, client)
        super().__init__(client, create_robot(client, spec.start_pose))
        self._pose = None
        self._lin = np.zeros(3)
        self._ang = np.zeros(3)
        self._wheels = (0.0, 0.0)

    def update_truth(self, odom=None, wheels=None) -> None:
        """Take the world node's truth of this tick (nav_msgs/Odometry, JointState)."""
        if odom is not None:
            p, q = odom.pose.pose.position, odom.pose.pose.orientation
            self._pose = BasePose(p.x, p.y, p.z, (q.x, q.y, q.z, q.w))
            rot = self._pose.rotation()
            t = odom.twist.twist
            self._lin = rot @ np.array([t.linear.x, t.linear.y, t.linear.z])
            self._ang = rot @ np.array([t.angular.x, t.angular.y, t.angular.z])
            pb.resetBasePositionAndOrientation(
                self.robot.body, [p.x, p.y, p.z + ROBOT.wheel_radius_m], self._pose.quaternion,
                physicsClientId=self.client)
        if wheels is not None:
            self._wheels = (wheels.position[0], wheels.position[1])

    def base_pose(self) -> BasePose:
        return self._pose if self._pose is not None else super().base_pose()

    def base_velocity(self):
        return self._lin.copy(), self._ang.copy()

    def wheel_angles(self):
        return self._wheels

    def detach(self) -> None:
        if pb.isConnected(self.client):
            pb.disconnect(self.client)
