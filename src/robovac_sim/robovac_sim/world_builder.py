"""WorldSpec -> pybullet bodies: walls, doorways with their walled outside areas, the
floor with real holes (pits the robot falls into), obstacles, bumps and the dock.

Walls are the ring ``free.buffer(t) - free`` where ``free`` is the outline plus every
doorway's outside area, so thin interior slits of real floor plans become walls
exactly as drawn and a doorway is a gap. Every solid with a polygon footprint is
triangulated (shapely's constrained Delaunay) and each triangle extruded into a
convex prism: convex shapes give Bullet robust contacts, a concave trimesh does not.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb
import shapely
from shapely.geometry import Polygon

from .world_spec import BoxObstacle, CylinderObstacle, WorldSpec, doorway_outside_polygon

FLOOR_THICKNESS_M = 1.0     # the floor slab is thick so a hole is a pit with real sides
PIT_FLOOR_THICKNESS_M = 0.05
# Bullet multiplies the two bodies' friction coefficients. The bare floor is 0.53 so that
# with the robot's treaded tyre (1.7, robot.py) the pair is 0.9, rubber on a hard floor,
# and the ball casters slide at 0.03; a rug or threshold (bumps, 0.9) grips the tyre at
# 1.5, its pile and edge enveloped by the tread.
FLOOR_FRICTION = 0.53
BUMP_FRICTION = 0.9


@dataclass
class BuiltWorld:
    """Body ids by role, so the simulator can tell a wall hit from a wheel on the floor."""

    floor: list = field(default_factory=list)
    walls: list = field(default_factory=list)
    obstacles: list = field(default_factory=list)
    bumps: list = field(default_factory=list)
    pits: list = field(default_factory=list)
    dock: int = -1

    @property
    def solid(self) -> set:
        """Bodies a robot must never touch with its body."""
        return set(self.walls) | set(self.obstacles)


def free_region(spec: WorldSpec) -> shapely.Geometry:
    """Outline plus the walled outside area beyond each doorway."""
    region = Polygon(spec.outline)
    for door in spec.doorways:
        region = region.union(doorway_outside_polygon(spec, door))
    return shapely.make_valid(region)


def wall_region(spec: WorldSpec) -> shapely.Geometry:
    """The wall ring around the free region; a doorway is a gap because its outside
    area is part of the free region."""
    free = free_region(spec)
    ring = free.buffer(spec.wall_thickness, join_style='mitre', mitre_limit=3.0).difference(free)
    return shapely.make_valid(ring)


def _triangles(geom: shapely.Geometry) -> list[np.ndarray]:
    """Constrained Delaunay triangles of a polygonal geometry, as (3, 2) arrays."""
    out = []
    polys = [g for g in shapely.get_parts(geom) if isinstance(g, Polygon) and g.area > 1e-9]
    for poly in polys:
        tris = shapely.constrained_delaunay_triangles(poly)
        for tri in shapely.get_parts(tris):
            coords = np.asarray(tri.exterior.coords)[:3]
            if abs(Polygon(coords).area) > 1e-10:
                out.append(coords)
    return out


def _prism(client: int, tri: np.ndarray, z0: float, z1: float, rgba, friction: float) -> int:
    centre = tri.mean(axis=0)
    local = tri - centre
    verts = [[p[0], p[1], z] for z in (z0, z1) for p in local]
    col = pb.createCollisionShape(pb.GEOM_MESH, vertices=verts, physicsClientId=client)
    vis = pb.createVisualShape(pb.GEOM_MESH, vertices=verts,
                               indices=[0, 1, 2, 3, 5, 4, 0, 3, 4, 0, 4, 1, 1, 4, 5, 1, 5, 2,
                                        2, 5, 3, 2, 3, 0],
                               rgbaColor=rgba, physicsClientId=client)
    body = pb.createMultiBody(0, col, vis, basePosition=[centre[0], centre[1], 0.0],
                              physicsClientId=client)
    pb.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=client)
    return body


def _extrude(client, geom, z0, z1, rgba, friction=0.8) -> list[int]:
    return [_prism(client, tri, z0, z1, rgba, friction) for tri in _triangles(geom)]


def build_world(spec: WorldSpec, client: int) -> BuiltWorld:
    """Create every static body of ``spec`` in the pybullet ``client``."""
    built = BuiltWorld()
    free = free_region(spec)
    holes = shapely.union_all([Polygon(h.polygon) for h in spec.holes]) if spec.holes else None
    floor = free.difference(holes) if holes is not None else free
    built.floor = _extrude(client, floor, -FLOOR_THICKNESS_M, 0.0, (0.85, 0.82, 0.75, 1),
                           FLOOR_FRICTION)
    for hole in spec.holes:
        built.pits += _extrude(client, Polygon(hole.polygon), -hole.depth - PIT_FLOOR_THICKNESS_M,
                               -hole.depth, (0.3, 0.3, 0.3, 1), 0.9)
    built.walls = _extrude(client, wall_region(spec), -FLOOR_THICKNESS_M, spec.wall_height,
                           (0.6, 0.6, 0.65, 1), 0.3)
    for bump in spec.bumps:
        built.bumps += _extrude(client, Polygon(bump.polygon), 0.0, bump.height,
                                (0.55, 0.35, 0.25, 1), BUMP_FRICTION)
    for obs in spec.obstacles:
        built.obstacles.append(_obstacle(client, obs))
    built.dock = _dock(client, spec.dock_pose)
    return built


def _obstacle(client: int, obs) -> int:
    if isinstance(obs, BoxObstacle):
        half = [s / 2.0 for s in obs.size]
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=(0.5, 0.3, 0.2, 1),
                                   physicsClientId=client)
        pos = [obs.center[0], obs.center[1], obs.z_min + half[2]]
        orn = pb.getQuaternionFromEuler([0, 0, obs.yaw])
    elif isinstance(obs, CylinderObstacle):
        col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=obs.radius, height=obs.height,
                                      physicsClientId=client)
        vis = pb.createVisualShape(pb.GEOM_CYLINDER, radius=obs.radius, length=obs.height,
                                   rgbaColor=(0.3, 0.3, 0.5, 1), physicsClientId=client)
        pos = [obs.center[0], obs.center[1], obs.height / 2.0]
        orn = [0, 0, 0, 1]
    else:  # pragma: no cover - the loader admits only these two
        raise TypeError(f'unknown obstacle {obs!r}')
    body = pb.createMultiBody(0, col, vis, basePosition=pos, baseOrientation=orn,
                              physicsClientId=client)
    pb.changeDynamics(body, -1, lateralFriction=0.5, physicsClientId=client)
    return body


def _dock(client: int, pose) -> int:
    """The dock is drawn, not solid: a flat contact plate the robot drives onto.

    A solid dock would make every docking a collision; the charging contacts are
    modelled by position instead (see robot.Battery charging tolerance).
    """
    x, y, yaw = pose
    vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[0.06, 0.12, 0.002],
                               rgbaColor=(0.1, 0.7, 0.2, 1), physicsClientId=client)
    back = (x - 0.2 * math.cos(yaw), y - 0.2 * math.sin(yaw))
    return pb.createMultiBody(0, -1, vis, basePosition=[back[0], back[1], 0.002],
                              baseOrientation=pb.getQuaternionFromEuler([0, 0, yaw]),
                              physicsClientId=client)
