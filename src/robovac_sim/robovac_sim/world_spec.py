"""World file (version 1, ../shared/world-format.md) -> frozen dataclasses.

The loader is strict on purpose: the simulator and the evaluator both trust a
WorldSpec, so every fault is caught here once, with an error that names the
file, the key path and what is wrong. Unknown keys are errors, so a typo never
silently drops an obstacle.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Union

import shapely
import yaml
from shapely.geometry import LineString, LinearRing, MultiLineString, Point, Polygon
from shapely.validation import explain_validity

FORMAT_VERSION = 1
DEFAULT_WALL_HEIGHT_M = 0.5
DEFAULT_WALL_THICKNESS_M = 0.1
DEFAULT_OUTSIDE_DEPTH_M = 1.5
DEFAULT_HOLE_DEPTH_M = 0.3
MIN_HOLE_DEPTH_M = 0.05
MAX_BUMP_HEIGHT_M = 0.02
MIN_DOORWAY_WIDTH_M = 0.3
MAX_DOCK_WALL_DISTANCE_M = 0.5
# How far a doorway point may sit off its outline edge: the floor plans are
# traced at 1 cm, so 1 mm is tight but not brittle.
ON_EDGE_TOLERANCE_M = 1e-3
# "Touching the outline is allowed": containment is tested against the
# outline grown by this much so that shared edges survive rounding.
CONTAINMENT_TOLERANCE_M = 1e-6
# Circle footprints are polygons with 4 * this many segments.
CIRCLE_QUAD_SEGMENTS = 16

_NAME_PATTERN = re.compile(r"[a-z0-9_]+")

Point2 = tuple[float, float]
Pose2 = tuple[float, float, float]
PolygonCoords = tuple[Point2, ...]


class WorldError(ValueError):
    """A world file that cannot be used, with the file, key path and fault."""

    def __init__(self, path: str, key: str, reason: str):
        self.path = str(path)
        self.key = key
        self.reason = reason
        prefix = f"{self.path}: {key}: " if key else f"{self.path}: "
        super().__init__(prefix + reason)


@dataclass(frozen=True)
class Doorway:
    """An opening in the wall along outline edge `edge_index` (points snapped onto it)."""

    p_from: Point2
    p_to: Point2
    outside_depth: float
    edge_index: int


@dataclass(frozen=True)
class Hole:
    """A region with no floor (stairwell, drop-off) the robot must not drive into."""

    polygon: PolygonCoords
    depth: float


@dataclass(frozen=True)
class BoxObstacle:
    """A box standing (or, with z_min > 0, floating) over a rotated rectangle."""

    shape: ClassVar[str] = "box"
    center: Point2
    size: tuple[float, float, float]
    yaw: float = 0.0
    z_min: float = 0.0

    @property
    def z_max(self) -> float:
        return self.z_min + self.size[2]


@dataclass(frozen=True)
class CylinderObstacle:
    """An upright cylinder on the floor; z_min is always 0 (the format has no such key)."""

    shape: ClassVar[str] = "cylinder"
    center: Point2
    radius: float
    height: float
    z_min: float = 0.0

    @property
    def z_max(self) -> float:
        return self.z_min + self.height


Obstacle = Union[BoxObstacle, CylinderObstacle]


@dataclass(frozen=True)
class Bump:
    """Raised floor (rug edge, threshold) the robot drives over."""

    polygon: PolygonCoords
    height: float


@dataclass(frozen=True)
class DirtPatch:
    """A polygon over which `grains` dirt grains are spread uniformly."""

    polygon: PolygonCoords
    grains: int


@dataclass(frozen=True)
class WorldSpec:
    """One validated room; `source` is the file it came from (for messages)."""

    version: int
    name: str
    outline: PolygonCoords
    wall_height: float
    wall_thickness: float
    doorways: tuple[Doorway, ...]
    holes: tuple[Hole, ...]
    obstacles: tuple[Obstacle, ...]
    bumps: tuple[Bump, ...]
    dirt: tuple[DirtPatch, ...]
    dock_pose: Pose2
    start_pose: Pose2
    source: str = "<memory>"


# ---------------------------------------------------------------- geometry helpers


def outline_polygon(spec: WorldSpec) -> Polygon:
    """The room outline as a shapely polygon (walls stand along its edges)."""
    return Polygon(spec.outline)


def floor_polygon(spec: WorldSpec):
    """Floor of the room: outline minus holes (what the robot can stand on)."""
    floor = outline_polygon(spec)
    if spec.holes:
        floor = floor.difference(shapely.union_all([Polygon(h.polygon) for h in spec.holes]))
    return floor


def obstacle_footprint(obstacle: Obstacle) -> Polygon:
    """The obstacle's ground footprint: a rotated rectangle or a circle polygon."""
    cx, cy = obstacle.center
    if isinstance(obstacle, CylinderObstacle):
        return Point(cx, cy).buffer(obstacle.radius, quad_segs=CIRCLE_QUAD_SEGMENTS)
    half_x, half_y = obstacle.size[0] / 2.0, obstacle.size[1] / 2.0
    cos_yaw, sin_yaw = math.cos(obstacle.yaw), math.sin(obstacle.yaw)
    corners = [(-half_x, -half_y), (half_x, -half_y), (half_x, half_y), (-half_x, half_y)]
    return Polygon(
        [(cx + cos_yaw * u - sin_yaw * v, cy + sin_yaw * u + cos_yaw * v) for u, v in corners]
    )


def outline_edges(spec: WorldSpec) -> list[tuple[Point2, Point2]]:
    """Edge i runs from outline vertex i to vertex i+1 (wrapping)."""
    return _edges(spec.outline)


def outward_normal(spec: WorldSpec, edge_index: int) -> Point2:
    """Unit normal of an outline edge pointing out of the room (either winding)."""
    return _outward_normal(spec.outline, edge_index)


def doorway_outside_polygon(spec: WorldSpec, doorway: Doorway) -> Polygon:
    """The walled free area beyond a doorway: opening width x outside_depth, outside the room."""
    return _doorway_rectangle(spec.outline, doorway)


def wall_segments(spec: WorldSpec) -> list[tuple[Point2, Point2]]:
    """Outline edges with the doorway openings cut out: where walls really stand."""
    segments: list[tuple[Point2, Point2]] = []
    for index, (start, end) in enumerate(outline_edges(spec)):
        length = math.dist(start, end)
        openings = sorted(
            sorted((_edge_param(start, end, d.p_from), _edge_param(start, end, d.p_to)))
            for d in spec.doorways
            if d.edge_index == index
        )
        cursor = 0.0
        for open_from, open_to in openings + [(length, length)]:
            if open_from - cursor > 1e-9:
                segments.append((_point_at(start, end, cursor), _point_at(start, end, open_from)))
            cursor = max(cursor, open_to)
    return segments


def walls_geometry(spec: WorldSpec) -> MultiLineString:
    """Room walls (doorways excluded) plus the walls around each doorway's outside area."""
    lines = [LineString(segment) for segment in wall_segments(spec)]
    for doorway in spec.doorways:
        ring = list(doorway_outside_polygon(spec, doorway).exterior.coords)
        # ring: from, to, to+n, from+n, from; skip the opening itself (from -> to)
        lines.append(LineString(ring[1:5]))
    return MultiLineString(lines)


def _edges(coords: PolygonCoords) -> list[tuple[Point2, Point2]]:
    return [(coords[i], coords[(i + 1) % len(coords)]) for i in range(len(coords))]


def _signed_area(coords) -> float:
    return 0.5 * sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in _edges(tuple(coords)))


def _outward_normal(coords: PolygonCoords, edge_index: int) -> Point2:
    (x0, y0), (x1, y1) = _edges(coords)[edge_index]
    length = math.hypot(x1 - x0, y1 - y0)
    dx, dy = (x1 - x0) / length, (y1 - y0) / length
    # Counter-clockwise: the room is on the left of each edge, outside on the right.
    if _signed_area(coords) > 0:
        return (dy, -dx)
    return (-dy, dx)


def _edge_param(start: Point2, end: Point2, point: Point2) -> float:
    """Distance along the edge from `start` of the projection of `point`."""
    length = math.dist(start, end)
    return ((point[0] - start[0]) * (end[0] - start[0]) + (point[1] - start[1]) * (end[1] - start[1])) / length


def _point_at(start: Point2, end: Point2, along: float) -> Point2:
    fraction = along / math.dist(start, end)
    return (start[0] + fraction * (end[0] - start[0]), start[1] + fraction * (end[1] - start[1]))


def _segment_distance(start: Point2, end: Point2, point: Point2) -> float:
    length = math.dist(start, end)
    along = min(max(_edge_param(start, end, point), 0.0), length)
    return math.dist(_point_at(start, end, along), point)


# ---------------------------------------------------------------- loading


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate mapping keys instead of keeping the last one."""


def _construct_unique_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False):
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if not isinstance(key, (str, int, float, bool)):
            continue  # unhashable or odd keys are reported as unknown keys later
        if key in seen:
            mark = key_node.start_mark
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (line {mark.line + 1})", mark
            )
        seen.add(key)
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_UniqueKeyLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping
)


def load_world(path) -> WorldSpec:
    """Read and validate a world file; every fault becomes a WorldError."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise WorldError(source, "", f"cannot read file: {error}") from error
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - SafeLoader subclass
    except yaml.YAMLError as error:
        raise WorldError(source, "", f"invalid YAML: {_describe_yaml_error(error)}") from error
    if data is None:
        raise WorldError(source, "", "file is empty (expected a mapping with version, name, room, dock)")
    return parse_world(data, source)


def _describe_yaml_error(error: yaml.YAMLError) -> str:
    mark = getattr(error, "problem_mark", None)
    problem = getattr(error, "problem", None) or str(error)
    if mark is not None:
        return f"{problem} at line {mark.line + 1}, column {mark.column + 1}"
    return problem


def parse_world(data: Any, source: str = "<memory>") -> WorldSpec:
    """Validate an already-parsed YAML document (a dict) into a WorldSpec."""
    return _Parser(str(source)).world(data)


_TOP_KEYS = ("version", "name", "room", "holes", "obstacles", "bumps", "dirt", "dock", "start")
_ROOM_KEYS = ("outline", "wall_height", "wall_thickness", "doorways")
_DOORWAY_KEYS = ("from", "to", "outside_depth")
_HOLE_KEYS = ("polygon", "depth")
_BOX_KEYS = ("shape", "center", "size", "yaw", "z_min")
_CYLINDER_KEYS = ("shape", "center", "radius", "height")
_BUMP_KEYS = ("polygon", "height")
_DIRT_KEYS = ("polygon", "grains")
_POSE_KEYS = ("pose",)


def _join(parent: str, key: str) -> str:
    return f"{parent}.{key}" if parent else key


def _show(value: Any) -> str:
    """A value as the message shows it (YAML's null, Python's repr otherwise)."""
    return "null" if value is None else repr(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class _Parser:
    """Walks the document keeping the key path; one instance per file."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, reason: str) -> WorldError:
        return WorldError(self.source, key, reason)

    # ---- generic shapes of values

    def mapping(self, value: Any, key: str, allowed: tuple[str, ...], required: tuple[str, ...]) -> dict:
        if not isinstance(value, dict):
            raise self.fail(key or "(top level)", f"expected a mapping, got {_show(value)}")
        for name in value:
            if name not in allowed:
                raise self.fail(
                    _join(key, str(name)), f"unknown key (allowed here: {', '.join(allowed)})"
                )
        for name in required:
            if name not in value:
                raise self.fail(_join(key, name), "required key is missing")
        return value

    def sequence(self, value: Any, key: str) -> list:
        if not isinstance(value, list):
            raise self.fail(key, f"expected a list, got {_show(value)}")
        return value

    def number(self, value: Any, key: str) -> float:
        if not _is_number(value):
            hint = ""
            if isinstance(value, str):
                try:
                    float(value)
                    hint = " (YAML reads it as text: write e.g. 1.0e+3, not 1e3)"
                except ValueError:
                    pass
            raise self.fail(key, f"expected a number, got {_show(value)}{hint}")
        if not math.isfinite(value):
            raise self.fail(key, f"expected a finite number, got {_show(value)}")
        return float(value)

    def number_in(self, value: Any, key: str, low: float, high: float, rule: str) -> float:
        number = self.number(value, key)
        if not low <= number <= high:
            raise self.fail(key, f"expected {rule}, got {_show(value)}")
        return number

    def positive(self, value: Any, key: str) -> float:
        number = self.number(value, key)
        if number <= 0:
            raise self.fail(key, f"expected a number > 0, got {_show(value)}")
        return number

    def vector(self, value: Any, key: str, count: int, what: str) -> tuple[float, ...]:
        ok = (
            isinstance(value, list)
            and len(value) == count
            and all(_is_number(v) and math.isfinite(v) for v in value)
        )
        if not ok:
            raise self.fail(key, f"expected {count} finite numbers {what}, got {_show(value)}")
        return tuple(float(v) for v in value)

    def point(self, value: Any, key: str) -> Point2:
        return self.vector(value, key, 2, "[x, y]")  # type: ignore[return-value]

    def pose(self, value: Any, key: str) -> Pose2:
        return self.vector(value, key, 3, "[x, y, yaw]")  # type: ignore[return-value]

    def polygon(self, value: Any, key: str) -> PolygonCoords:
        """A simple polygon with non-zero area, either winding; a repeated closing vertex is dropped."""
        items = self.sequence(value, key)
        coords = [self.point(item, f"{key}[{i}]") for i, item in enumerate(items)]
        if len(coords) >= 2 and coords[0] == coords[-1]:
            coords = coords[:-1]
        if len(coords) < 3:
            raise self.fail(key, f"expected a polygon of at least 3 vertices, got {len(coords)}")
        for i in range(1, len(coords)):
            if coords[i] == coords[i - 1]:
                raise self.fail(f"{key}[{i}]", f"vertex repeats the previous one {list(coords[i])}")
        if shapely.MultiPoint(coords).convex_hull.area <= 1e-12:
            raise self.fail(key, "polygon has zero area (all vertices on one line)")
        ring = LinearRing(coords)
        polygon = Polygon(coords)
        if not ring.is_simple or not polygon.is_valid:
            raise self.fail(key, f"polygon is not simple: {explain_validity(polygon)}")
        if polygon.area <= 1e-12:
            raise self.fail(key, "polygon has zero area")
        return tuple(coords)

    # ---- the document

    def world(self, data: Any) -> WorldSpec:
        if not isinstance(data, dict):
            raise self.fail("", f"expected a mapping at the top level, got {type(data).__name__} {_show(data)}")
        self.mapping(data, "", _TOP_KEYS, ("version", "name", "room", "dock"))

        version = data["version"]
        if not _is_number(version) or version != FORMAT_VERSION:
            raise self.fail("version", f"expected {FORMAT_VERSION}, got {_show(version)}")
        name = data["name"]
        if not isinstance(name, str) or not _NAME_PATTERN.fullmatch(name):
            raise self.fail("name", f"expected a name of [a-z0-9_]+, got {_show(name)}")

        room = self.mapping(data["room"], "room", _ROOM_KEYS, ("outline",))
        outline = self.polygon(room["outline"], "room.outline")
        wall_height = self.positive(room.get("wall_height", DEFAULT_WALL_HEIGHT_M), "room.wall_height")
        wall_thickness = self.positive(
            room.get("wall_thickness", DEFAULT_WALL_THICKNESS_M), "room.wall_thickness"
        )
        outline_shape = Polygon(outline)
        inside_area = outline_shape.buffer(CONTAINMENT_TOLERANCE_M)
        doorways = self.doorways(room.get("doorways", []), outline, outline_shape)

        holes = tuple(
            self.hole(item, f"holes[{i}]", inside_area)
            for i, item in enumerate(self.sequence(data.get("holes", []), "holes"))
        )
        obstacles = tuple(
            self.obstacle(item, f"obstacles[{i}]", inside_area)
            for i, item in enumerate(self.sequence(data.get("obstacles", []), "obstacles"))
        )
        bumps = tuple(
            self.bump(item, f"bumps[{i}]", inside_area)
            for i, item in enumerate(self.sequence(data.get("bumps", []), "bumps"))
        )
        dirt = tuple(
            self.dirt_patch(item, f"dirt[{i}]", inside_area)
            for i, item in enumerate(self.sequence(data.get("dirt", []), "dirt"))
        )

        dock = self.mapping(data["dock"], "dock", _POSE_KEYS, _POSE_KEYS)
        dock_pose = self.pose(dock["pose"], "dock.pose")
        if "start" in data:
            start = self.mapping(data["start"], "start", _POSE_KEYS, _POSE_KEYS)
            start_pose = self.pose(start["pose"], "start.pose")
        else:
            start_pose = dock_pose

        spec = WorldSpec(
            version=FORMAT_VERSION,
            name=name,
            outline=outline,
            wall_height=wall_height,
            wall_thickness=wall_thickness,
            doorways=doorways,
            holes=holes,
            obstacles=obstacles,
            bumps=bumps,
            dirt=dirt,
            dock_pose=dock_pose,
            start_pose=start_pose,
            source=self.source,
        )
        self.check_dock(spec, inside_area)
        if "start" in data:
            self.check_start(spec, inside_area)
        return spec

    def doorways(self, value: Any, outline: PolygonCoords, outline_shape: Polygon) -> tuple[Doorway, ...]:
        edges = _edges(outline)
        doorways: list[Doorway] = []
        for i, item in enumerate(self.sequence(value, "room.doorways")):
            key = f"room.doorways[{i}]"
            self.mapping(item, key, _DOORWAY_KEYS, ("from", "to"))
            p_from = self.point(item["from"], f"{key}.from")
            p_to = self.point(item["to"], f"{key}.to")
            depth = self.positive(item.get("outside_depth", DEFAULT_OUTSIDE_DEPTH_M), f"{key}.outside_depth")
            edges_from = self.edges_through(edges, p_from, f"{key}.from")
            edges_to = self.edges_through(edges, p_to, f"{key}.to")
            shared = [e for e in edges_from if e in edges_to]
            if not shared:
                raise self.fail(
                    key,
                    f"from lies on outline edge {edges_from[0]} and to on edge {edges_to[0]}: "
                    "both points must lie on one outline edge",
                )
            edge_index = shared[0]
            start, end = edges[edge_index]
            length = math.dist(start, end)
            along_from = min(max(_edge_param(start, end, p_from), 0.0), length)
            along_to = min(max(_edge_param(start, end, p_to), 0.0), length)
            snapped_from = _point_at(start, end, along_from)
            snapped_to = _point_at(start, end, along_to)
            along = sorted((along_from, along_to))
            width = along[1] - along[0]
            if width < MIN_DOORWAY_WIDTH_M - 1e-9:
                raise self.fail(
                    key, f"from and to are {width:.3f} m apart; a doorway must be at least {MIN_DOORWAY_WIDTH_M} m wide"
                )
            for j, other in enumerate(doorways):
                if other.edge_index != edge_index:
                    continue
                other_along = sorted((_edge_param(start, end, other.p_from), _edge_param(start, end, other.p_to)))
                if min(along[1], other_along[1]) - max(along[0], other_along[0]) > ON_EDGE_TOLERANCE_M:
                    raise self.fail(key, f"overlaps room.doorways[{j}] on the same outline edge")
            doorway = Doorway(p_from=snapped_from, p_to=snapped_to, outside_depth=depth, edge_index=edge_index)
            outside = _doorway_rectangle(outline, doorway)
            overlap = outside.intersection(outline_shape).area
            if overlap > 1e-6:
                raise self.fail(
                    f"{key}.outside_depth",
                    f"the {depth} m deep area outside the doorway overlaps the room by {overlap:.3f} m^2",
                )
            doorways.append(doorway)
        return tuple(doorways)

    def edges_through(self, edges, point: Point2, key: str) -> list[int]:
        distances = [_segment_distance(start, end, point) for start, end in edges]
        on_edges = [i for i, d in enumerate(distances) if d <= ON_EDGE_TOLERANCE_M]
        if not on_edges:
            nearest = min(range(len(edges)), key=distances.__getitem__)
            raise self.fail(
                key,
                f"point {list(point)} is not on the outline (nearest edge {nearest} is "
                f"{distances[nearest]:.3f} m away)",
            )
        return on_edges

    def require_inside(self, shape, key: str, inside_area, what: str) -> None:
        if not inside_area.covers(shape):
            outside = shape.difference(inside_area).area
            raise self.fail(key, f"{what} is not inside the room outline ({outside:.4f} m^2 outside)")

    def hole(self, value: Any, key: str, inside_area) -> Hole:
        self.mapping(value, key, _HOLE_KEYS, ("polygon",))
        polygon = self.polygon(value["polygon"], f"{key}.polygon")
        depth = self.number(value.get("depth", DEFAULT_HOLE_DEPTH_M), f"{key}.depth")
        if depth < MIN_HOLE_DEPTH_M:
            raise self.fail(f"{key}.depth", f"expected a depth >= {MIN_HOLE_DEPTH_M}, got {_show(value['depth'])}")
        self.require_inside(Polygon(polygon), f"{key}.polygon", inside_area, "hole")
        return Hole(polygon=polygon, depth=depth)

    def obstacle(self, value: Any, key: str, inside_area) -> Obstacle:
        if not isinstance(value, dict):
            raise self.fail(key, f"expected a mapping, got {_show(value)}")
        if "shape" not in value:
            raise self.fail(f"{key}.shape", "required key is missing (box or cylinder)")
        shape = value["shape"]
        if shape == "box":
            self.mapping(value, key, _BOX_KEYS, ("center", "size"))
            center = self.point(value["center"], f"{key}.center")
            size = value["size"]
            sizes = self.vector(size, f"{key}.size", 3, "> 0 [x, y, z]")
            if any(s <= 0 for s in sizes):
                raise self.fail(f"{key}.size", f"expected 3 numbers > 0, got {_show(size)}")
            yaw = self.number(value.get("yaw", 0.0), f"{key}.yaw")
            z_min = self.number(value.get("z_min", 0.0), f"{key}.z_min")
            if z_min < 0:
                raise self.fail(f"{key}.z_min", f"expected a number >= 0, got {_show(value['z_min'])}")
            obstacle: Obstacle = BoxObstacle(center=center, size=sizes, yaw=yaw, z_min=z_min)  # type: ignore[arg-type]
        elif shape == "cylinder":
            self.mapping(value, key, _CYLINDER_KEYS, ("center", "radius", "height"))
            center = self.point(value["center"], f"{key}.center")
            radius = self.positive(value["radius"], f"{key}.radius")
            height = self.positive(value["height"], f"{key}.height")
            obstacle = CylinderObstacle(center=center, radius=radius, height=height)
        else:
            raise self.fail(f"{key}.shape", f"expected 'box' or 'cylinder', got {_show(shape)}")
        self.require_inside(obstacle_footprint(obstacle), key, inside_area, "obstacle footprint")
        return obstacle

    def bump(self, value: Any, key: str, inside_area) -> Bump:
        self.mapping(value, key, _BUMP_KEYS, _BUMP_KEYS)
        polygon = self.polygon(value["polygon"], f"{key}.polygon")
        height = self.number(value["height"], f"{key}.height")
        if not 0 < height <= MAX_BUMP_HEIGHT_M:
            raise self.fail(f"{key}.height", f"expected 0 < height <= {MAX_BUMP_HEIGHT_M}, got {_show(value['height'])}")
        self.require_inside(Polygon(polygon), f"{key}.polygon", inside_area, "bump")
        return Bump(polygon=polygon, height=height)

    def dirt_patch(self, value: Any, key: str, inside_area) -> DirtPatch:
        self.mapping(value, key, _DIRT_KEYS, _DIRT_KEYS)
        polygon = self.polygon(value["polygon"], f"{key}.polygon")
        grains = value["grains"]
        if not isinstance(grains, int) or isinstance(grains, bool) or grains < 1:
            raise self.fail(f"{key}.grains", f"expected an integer >= 1, got {_show(grains)}")
        self.require_inside(Polygon(polygon), f"{key}.polygon", inside_area, "dirt patch")
        return DirtPatch(polygon=polygon, grains=grains)

    def check_dock(self, spec: WorldSpec, inside_area) -> None:
        x, y, _ = spec.dock_pose
        dock = Point(x, y)
        if not inside_area.covers(dock):
            raise self.fail("dock.pose", f"dock at ({x}, {y}) is outside the room outline")
        walls = [LineString(segment) for segment in wall_segments(spec)]
        wall_distance = min((w.distance(dock) for w in walls), default=math.inf)
        if wall_distance > MAX_DOCK_WALL_DISTANCE_M + 1e-9:
            raise self.fail(
                "dock.pose",
                f"dock is {wall_distance:.3f} m from the nearest wall; it must stand within "
                f"{MAX_DOCK_WALL_DISTANCE_M} m of a wall",
            )
        self.require_uncovered(spec, dock, "dock.pose", "dock", grounded_only=False)

    def check_start(self, spec: WorldSpec, inside_area) -> None:
        x, y, _ = spec.start_pose
        start = Point(x, y)
        if not inside_area.covers(start):
            raise self.fail("start.pose", f"start at ({x}, {y}) is outside the room outline")
        # The robot may start under a raised obstacle (z_min > 0), never inside one on the floor.
        self.require_uncovered(spec, start, "start.pose", "start", grounded_only=True)

    def require_uncovered(self, spec: WorldSpec, point: Point, key: str, what: str, grounded_only: bool) -> None:
        for i, hole in enumerate(spec.holes):
            if Polygon(hole.polygon).intersects(point):
                raise self.fail(key, f"{what} pose is over holes[{i}]")
        for i, obstacle in enumerate(spec.obstacles):
            if grounded_only and obstacle.z_min > 0:
                continue
            if obstacle_footprint(obstacle).intersects(point):
                raise self.fail(key, f"{what} pose is covered by obstacles[{i}] ({obstacle.shape})")


def _doorway_rectangle(outline: PolygonCoords, doorway: Doorway) -> Polygon:
    nx, ny = _outward_normal(outline, doorway.edge_index)
    (ax, ay), (bx, by) = doorway.p_from, doorway.p_to
    d = doorway.outside_depth
    return Polygon([(ax, ay), (bx, by), (bx + nx * d, by + ny * d), (ax + nx * d, ay + ny * d)])
