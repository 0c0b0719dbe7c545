"""World file loader: the shared floor plans load, every listed fault is named precisely."""

import copy
import dataclasses
import math
from pathlib import Path

import pytest
import yaml
from shapely.geometry import Point

from robovac_sim.world_spec import (
    BoxObstacle,
    CylinderObstacle,
    WorldError,
    doorway_outside_polygon,
    floor_polygon,
    load_world,
    obstacle_footprint,
    outline_polygon,
    parse_world,
    wall_segments,
)

FLOORPLANS = Path(__file__).resolve().parents[2].parent / "shared" / "floorplans"
FLOORPLAN_FILES = sorted(FLOORPLANS.glob("*.yaml")) if FLOORPLANS.is_dir() else []

MINIMAL = {
    "version": 1,
    "name": "box_room",
    "room": {"outline": [[0, 0], [4, 0], [4, 3], [0, 3]]},
    "dock": {"pose": [0.2, 1.5, 0.0]},
}

FULL = {
    "version": 1,
    "name": "living_room",
    "room": {
        "outline": [[0, 0], [5, 0], [5, 4], [0, 4]],
        "wall_height": 0.6,
        "wall_thickness": 0.12,
        "doorways": [{"from": [5.0, 1.5], "to": [5.0, 2.4], "outside_depth": 1.2}],
    },
    "holes": [{"polygon": [[3, 3], [3.8, 3], [3.8, 3.8], [3, 3.8]], "depth": 0.4}],
    "obstacles": [
        {"shape": "box", "center": [1.0, 1.0], "size": [0.5, 0.4, 0.45], "yaw": 0.3, "z_min": 0.1},
        {"shape": "cylinder", "center": [3.0, 2.0], "radius": 0.03, "height": 0.7},
    ],
    "bumps": [{"polygon": [[0.5, 2.5], [2.0, 2.5], [2.0, 3.5], [0.5, 3.5]], "height": 0.008}],
    "dirt": [{"polygon": [[2, 0.5], [2.3, 0.5], [2.3, 0.8], [2, 0.8]], "grains": 100}],
    "dock": {"pose": [0.3, 2.0, 0.0]},
    "start": {"pose": [1.0, 2.0, 0.0]},
}


def write_world(tmp_path, data, file_name="world.yaml"):
    path = tmp_path / file_name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.skipif(not FLOORPLAN_FILES, reason="shared floor plans not present")
@pytest.mark.parametrize("path", FLOORPLAN_FILES, ids=lambda p: p.stem)
def test_every_shared_floorplan_loads(path):
    spec = load_world(path)
    assert spec.name == path.stem
    assert spec.start_pose == spec.dock_pose
    assert outline_polygon(spec).is_valid
    assert floor_polygon(spec).area > 5.0
    assert spec.source == str(path)


def test_minimal_world_gets_the_documented_defaults(tmp_path):
    spec = load_world(write_world(tmp_path, MINIMAL))
    assert spec.version == 1 and spec.name == "box_room"
    assert spec.outline == ((0.0, 0.0), (4.0, 0.0), (4.0, 3.0), (0.0, 3.0))
    assert spec.wall_height == 0.5 and spec.wall_thickness == 0.1
    assert spec.doorways == () and spec.holes == () and spec.obstacles == ()
    assert spec.bumps == () and spec.dirt == ()
    assert spec.dock_pose == (0.2, 1.5, 0.0)
    assert spec.start_pose == spec.dock_pose  # "docked"


def test_full_world_keeps_every_value(tmp_path):
    spec = load_world(write_world(tmp_path, FULL))
    assert (spec.wall_height, spec.wall_thickness) == (0.6, 0.12)
    (door,) = spec.doorways
    assert door.p_from == (5.0, 1.5) and door.p_to == (5.0, 2.4)
    assert door.outside_depth == 1.2 and door.edge_index == 1
    (hole,) = spec.holes
    assert hole.depth == 0.4 and len(hole.polygon) == 4
    box, cylinder = spec.obstacles
    assert box == BoxObstacle(center=(1.0, 1.0), size=(0.5, 0.4, 0.45), yaw=0.3, z_min=0.1)
    assert math.isclose(box.z_max, 0.55)
    assert cylinder == CylinderObstacle(center=(3.0, 2.0), radius=0.03, height=0.7)
    assert cylinder.z_min == 0.0
    assert spec.bumps[0].height == 0.008
    assert spec.dirt[0].grains == 100
    assert spec.dock_pose == (0.3, 2.0, 0.0) and spec.start_pose == (1.0, 2.0, 0.0)


def test_defaults_of_optional_nested_keys(tmp_path):
    data = copy.deepcopy(FULL)
    del data["room"]["doorways"][0]["outside_depth"]
    del data["holes"][0]["depth"]
    del data["obstacles"][0]["yaw"]
    del data["obstacles"][0]["z_min"]
    spec = load_world(write_world(tmp_path, data))
    assert spec.doorways[0].outside_depth == 1.5
    assert spec.holes[0].depth == 0.3
    assert spec.obstacles[0].yaw == 0.0 and spec.obstacles[0].z_min == 0.0


def test_spec_is_frozen(tmp_path):
    spec = load_world(write_world(tmp_path, MINIMAL))
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.name = "other"  # type: ignore[misc]


def test_error_message_names_file_key_and_fault():
    data = copy.deepcopy(FULL)
    data["obstacles"][0]["size"] = [0.5, -1, 0.4]
    with pytest.raises(WorldError) as caught:
        parse_world(data, "living.yaml")
    error = caught.value
    assert str(error) == "living.yaml: obstacles[0].size: expected 3 numbers > 0, got [0.5, -1, 0.4]"
    assert (error.path, error.key) == ("living.yaml", "obstacles[0].size")
    assert error.reason == "expected 3 numbers > 0, got [0.5, -1, 0.4]"
    assert isinstance(error, ValueError)


def _set(path, value):
    """A mutation of FULL that sets a nested key, path given as a list of keys/indices."""

    def mutate(data):
        node = data
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value

    return mutate


def _delete(path):
    def mutate(data):
        node = data
        for key in path[:-1]:
            node = node[key]
        del node[path[-1]]

    return mutate


MALFORMED = [
    ("wrong_version", _set(["version"], 2), "version"),
    ("version_bool", _set(["version"], True), "version"),
    ("bad_name", _set(["name"], "Living Room"), "name"),
    ("missing_name", _delete(["name"]), "name"),
    ("missing_outline", _delete(["room", "outline"]), "room.outline"),
    ("missing_dock", _delete(["dock"]), "dock"),
    ("bow_tie_outline", _set(["room", "outline"], [[0, 0], [5, 4], [5, 0], [0, 4]]), "room.outline"),
    ("zero_area_outline", _set(["room", "outline"], [[0, 0], [2, 0], [5, 0]]), "room.outline"),
    ("two_vertex_outline", _set(["room", "outline"], [[0, 0], [5, 0]]), "room.outline"),
    ("outline_vertex_text", _set(["room", "outline", 2], [5, "four"]), "room.outline[2]"),
    ("nan_wall_height", _set(["room", "wall_height"], float("nan")), "room.wall_height"),
    ("inf_center", _set(["obstacles", 1, "center"], [float("inf"), 2.0]), "obstacles[1].center"),
    ("string_number", _set(["room", "wall_thickness"], "thick"), "room.wall_thickness"),
    ("bool_number", _set(["holes", 0, "depth"], True), "holes[0].depth"),
    ("unknown_top_key", _set(["lights"], 3), "lights"),
    ("unknown_nested_key", _set(["obstacles", 1, "colour"], "red"), "obstacles[1].colour"),
    ("unknown_room_key", _set(["room", "floor"], "oak"), "room.floor"),
    ("doorway_two_edges", _set(["room", "doorways", 0, "to"], [4.0, 4.0]), "room.doorways[0]"),
    ("doorway_too_narrow", _set(["room", "doorways", 0, "to"], [5.0, 1.7]), "room.doorways[0]"),
    ("doorway_off_outline", _set(["room", "doorways", 0, "from"], [4.5, 1.5]), "room.doorways[0].from"),
    ("doorway_missing_to", _delete(["room", "doorways", 0, "to"]), "room.doorways[0].to"),
    ("doorway_depth_negative", _set(["room", "doorways", 0, "outside_depth"], -1.0), "room.doorways[0].outside_depth"),
    ("hole_outside", _set(["holes", 0, "polygon"], [[4.5, 3], [5.5, 3], [5.5, 3.5], [4.5, 3.5]]), "holes[0].polygon"),
    ("hole_depth_small", _set(["holes", 0, "depth"], 0.01), "holes[0].depth"),
    ("obstacle_outside", _set(["obstacles", 0, "center"], [4.9, 1.0]), "obstacles[0]"),
    ("obstacle_shape_unknown", _set(["obstacles", 0, "shape"], "sphere"), "obstacles[0].shape"),
    ("box_size_negative", _set(["obstacles", 0, "size"], [0.5, -1, 0.4]), "obstacles[0].size"),
    ("box_size_two", _set(["obstacles", 0, "size"], [0.5, 0.4]), "obstacles[0].size"),
    ("box_z_min_negative", _set(["obstacles", 0, "z_min"], -0.1), "obstacles[0].z_min"),
    ("cylinder_with_size", _set(["obstacles", 1, "size"], [0.1, 0.1, 0.7]), "obstacles[1].size"),
    ("cylinder_with_z_min", _set(["obstacles", 1, "z_min"], 0.2), "obstacles[1].z_min"),
    ("cylinder_radius_zero", _set(["obstacles", 1, "radius"], 0), "obstacles[1].radius"),
    ("obstacles_not_list", _set(["obstacles"], {"shape": "box"}), "obstacles"),
    ("bump_too_high", _set(["bumps", 0, "height"], 0.03), "bumps[0].height"),
    ("bump_height_zero", _set(["bumps", 0, "height"], 0), "bumps[0].height"),
    ("bump_outside", _set(["bumps", 0, "polygon"], [[-1, 1], [1, 1], [1, 2], [-1, 2]]), "bumps[0].polygon"),
    ("dirt_grains_zero", _set(["dirt", 0, "grains"], 0), "dirt[0].grains"),
    ("dirt_grains_fraction", _set(["dirt", 0, "grains"], 1.5), "dirt[0].grains"),
    ("dirt_missing_grains", _delete(["dirt", 0, "grains"]), "dirt[0].grains"),
    ("dock_outside", _set(["dock", "pose"], [6.0, 2.0, 0.0]), "dock.pose"),
    ("dock_far_from_wall", _set(["dock", "pose"], [2.5, 2.0, 0.0]), "dock.pose"),
    ("dock_in_doorway_only", _set(["dock", "pose"], [4.45, 1.95, 0.0]), "dock.pose"),
    ("dock_under_obstacle", _set(["obstacles", 0, "center"], [0.4, 2.0]), "dock.pose"),
    ("dock_over_hole", _set(["dock", "pose"], [3.4, 3.7, 0.0]), "dock.pose"),
    ("dock_pose_two_numbers", _set(["dock", "pose"], [0.3, 2.0]), "dock.pose"),
    ("start_in_obstacle", _set(["start", "pose"], [3.0, 2.0, 0.0]), "start.pose"),
]


@pytest.mark.parametrize("case, mutate, key", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_world_names_file_and_key(tmp_path, case, mutate, key):
    data = copy.deepcopy(FULL)
    mutate(data)
    path = write_world(tmp_path, data, f"{case}.yaml")
    with pytest.raises(WorldError) as caught:
        load_world(path)
    error = caught.value
    assert error.key == key, str(error)
    assert f"{case}.yaml: {key}: " in str(error)
    assert error.reason


RAW_MALFORMED = [
    ("bad_syntax", "version: 1\nname: [unclosed\nroom: {}\n", "line"),
    ("empty", "", "empty"),
    ("only_comment", "# nothing here\n", "empty"),
    ("top_level_list", "- 1\n- 2\n", "mapping"),
    ("duplicate_key", "version: 1\nversion: 1\n", "duplicate"),
]


@pytest.mark.parametrize("case, text, fault", RAW_MALFORMED, ids=[m[0] for m in RAW_MALFORMED])
def test_unparseable_file_is_a_world_error(tmp_path, case, text, fault):
    path = tmp_path / f"{case}.yaml"
    path.write_text(text)
    with pytest.raises(WorldError) as caught:
        load_world(path)
    assert str(caught.value).startswith(f"{path}: ")
    assert fault in caught.value.reason


def test_missing_file_is_a_world_error(tmp_path):
    with pytest.raises(WorldError, match="cannot read"):
        load_world(tmp_path / "nowhere.yaml")


def test_text_that_looks_like_a_number_gets_a_hint():
    data = copy.deepcopy(MINIMAL)
    data["room"]["wall_height"] = "1e3"
    with pytest.raises(WorldError, match="1.0e"):
        parse_world(data, "w.yaml")


def test_touching_the_outline_is_allowed():
    data = copy.deepcopy(MINIMAL)
    data["obstacles"] = [{"shape": "box", "center": [2.0, 2.75], "size": [1.0, 0.5, 0.8]}]  # wardrobe on the wall
    data["bumps"] = [{"polygon": [[3.8, 1.0], [4.0, 1.0], [4.0, 2.0], [3.8, 2.0]], "height": 0.01}]
    spec = parse_world(data, "w.yaml")
    assert len(spec.obstacles) == 1 and len(spec.bumps) == 1


def test_closing_vertex_may_repeat_the_first():
    data = copy.deepcopy(MINIMAL)
    data["room"]["outline"] = [[0, 0], [4, 0], [4, 3], [0, 3], [0, 0]]
    assert len(parse_world(data, "w.yaml").outline) == 4


@pytest.mark.parametrize("reverse", [False, True], ids=["ccw", "cw"])
def test_doorway_outside_area_lies_beyond_the_wall_for_either_winding(reverse):
    data = copy.deepcopy(FULL)
    if reverse:
        data["room"]["outline"] = data["room"]["outline"][::-1]
    spec = parse_world(data, "w.yaml")
    outside = doorway_outside_polygon(spec, spec.doorways[0])
    assert outside.bounds == pytest.approx((5.0, 1.5, 6.2, 2.4))
    assert outside.intersection(outline_polygon(spec)).area == pytest.approx(0.0, abs=1e-9)


def test_doorway_points_are_snapped_onto_their_edge():
    data = copy.deepcopy(FULL)
    data["room"]["doorways"][0]["from"] = [5.0004, 1.5]
    spec = parse_world(data, "w.yaml")
    assert spec.doorways[0].p_from == pytest.approx((5.0, 1.5))


def test_overlapping_doorways_are_rejected():
    data = copy.deepcopy(FULL)
    data["room"]["doorways"].append({"from": [5.0, 2.0], "to": [5.0, 3.0]})
    with pytest.raises(WorldError) as caught:
        parse_world(data, "w.yaml")
    assert caught.value.key == "room.doorways[1]"


def test_wall_segments_leave_the_doorway_open():
    spec = parse_world(FULL, "w.yaml")
    total = sum(math.dist(a, b) for a, b in wall_segments(spec))
    assert total == pytest.approx(18.0 - 0.9)
    door_middle = Point(5.0, 1.95)
    assert all(Point(a).distance(door_middle) > 0.4 or Point(b).distance(door_middle) > 0.4 for a, b in wall_segments(spec))


def test_footprints_and_floor_areas():
    spec = parse_world(FULL, "w.yaml")
    box, cylinder = spec.obstacles
    box_shape = obstacle_footprint(box)
    assert box_shape.area == pytest.approx(0.5 * 0.4)
    assert box_shape.centroid.coords[0] == pytest.approx((1.0, 1.0))
    # rotated by 0.3 rad: the corner (0.25, 0.2) moves to x = 1 + 0.25 cos - 0.2 sin
    assert box_shape.bounds[2] == pytest.approx(1.0 + 0.25 * math.cos(0.3) + 0.2 * math.sin(0.3))
    assert obstacle_footprint(cylinder).area == pytest.approx(math.pi * 0.03**2, rel=0.01)
    assert floor_polygon(spec).area == pytest.approx(20.0 - 0.64)
