"""Ground-truth evaluator against geometry with known answers."""

import json
import math

import numpy as np
import pytest
import yaml

from robovac_sim.evaluation import (
    METRIC_KEYS,
    EvaluationError,
    FloorRaster,
    RobotGeometry,
    ate_rmse,
    count_falls,
    count_room_exits,
    evaluate_run,
    main,
    min_clearance,
    read_ground_truth_csv,
    swept_mask,
    write_ground_truth_csv,
)
from robovac_sim.world_spec import parse_world

ROBOT = RobotGeometry()
R = ROBOT.radius_m
B = ROBOT.brush_width_m


def room(width=4.0, height=3.0, **extra):
    data = {
        "version": 1,
        "name": "test_room",
        "room": {"outline": [[0, 0], [width, 0], [width, height], [0, height]]},
        "dock": {"pose": [0.2, height / 2, 0.0]},
    }
    data.update(extra)
    return parse_world(data, "test_room.yaml")


def box(cx, cy, sx, sy, sz=0.4, z_min=0.0):
    return {"shape": "box", "center": [cx, cy], "size": [sx, sy, sz], "z_min": z_min}


def straight(x0, y0, x1, y1, speed=0.35, rate_hz=20.0):
    """Samples of a drive along a segment, heading along it, at the given speed and rate."""
    length = math.hypot(x1 - x0, y1 - y0)
    count = int(round(length / speed * rate_hz)) + 1
    fraction = np.linspace(0.0, 1.0, count)
    xs, ys = x0 + fraction * (x1 - x0), y0 + fraction * (y1 - y0)
    yaws = np.full(count, math.atan2(y1 - y0, x1 - x0))
    return xs, ys, yaws


# ---------------------------------------------------------------- raster areas


def test_floor_of_a_rectangle():
    raster = FloorRaster(room())
    assert raster.area_m2(raster.floor) == pytest.approx(12.0, rel=0.005)
    assert raster.area_m2(raster.free) == pytest.approx(12.0, rel=0.005)


def test_hole_removes_floor():
    spec = room(holes=[{"polygon": [[2, 1], [3, 1], [3, 2], [2, 2]]}])
    raster = FloorRaster(spec)
    assert raster.area_m2(raster.floor) == pytest.approx(11.0, rel=0.005)


def test_obstacles_remove_free_floor_only_if_they_reach_below_the_robot_top():
    grounded = FloorRaster(room(obstacles=[box(2.0, 1.5, 1.0, 0.5)]))
    assert grounded.area_m2(grounded.floor) == pytest.approx(12.0, rel=0.005)
    assert grounded.area_m2(grounded.free) == pytest.approx(11.5, rel=0.005)
    low_sofa = FloorRaster(room(obstacles=[box(2.0, 1.5, 1.0, 0.5, z_min=0.05)]))
    assert low_sofa.area_m2(low_sofa.free) == pytest.approx(11.5, rel=0.005)
    high_bed = FloorRaster(room(obstacles=[box(2.0, 1.5, 1.0, 0.5, z_min=0.2)]))
    assert high_bed.area_m2(high_bed.free) == pytest.approx(12.0, rel=0.005)
    pillar = FloorRaster(room(obstacles=[{"shape": "cylinder", "center": [2, 1.5], "radius": 0.2, "height": 0.5}]))
    assert pillar.area_m2(pillar.free) == pytest.approx(12.0 - math.pi * 0.04, rel=0.005)


@pytest.mark.parametrize("resolution", [0.02, 0.01])
def test_reachable_and_cleanable_of_an_empty_rectangle_match_the_eroded_and_dilated_shapes(resolution):
    width, height = 4.0, 3.0
    raster = FloorRaster(room(width, height), resolution)
    reachable = (width - 2 * R) * (height - 2 * R)
    corner_loss = 4 * (1 - math.pi / 4) * (B / 2) ** 2  # the dilated rectangle has round corners
    cleanable = (width - 2 * R + B) * (height - 2 * R + B) - corner_loss
    assert raster.area_m2(raster.reachable) == pytest.approx(reachable, rel=0.02)
    assert raster.area_m2(raster.cleanable) == pytest.approx(cleanable, rel=0.02)
    assert not (raster.cleanable & ~raster.free).any()


@pytest.mark.parametrize("radius", [0.165, 0.175, 0.183])
def test_reachable_centres_are_exactly_those_a_radius_clear_of_the_walls(radius):
    raster = FloorRaster(room(), geometry=RobotGeometry(radius_m=radius))
    xs, ys = raster.cell_centres()
    wall_distance = np.minimum.reduce([xs, 4.0 - xs, ys, 3.0 - ys])
    assert wall_distance[raster.reachable].min() >= radius - 1e-9
    assert raster.reachable[wall_distance >= radius + 1e-9].all()


def test_cleanable_never_reaches_further_than_half_a_brush_from_reachable_centres():
    raster = FloorRaster(room())
    xs, ys = raster.cell_centres()
    cleaned_x = xs[raster.cleanable]
    assert cleaned_x.min() == pytest.approx(R - B / 2, abs=raster.resolution)
    assert cleaned_x.max() == pytest.approx(4.0 - R + B / 2, abs=raster.resolution)


def two_rooms(gap_m, dock_x=0.2):
    """Rooms [0,2]x[0,2] and [2.1,4]x[0,2] joined only through a gap in a 0.1 m wall."""
    low, high = 1.0 - gap_m / 2, 1.0 + gap_m / 2
    outline = [
        [0, 0], [2, 0], [2, low], [2.1, low], [2.1, 0], [4, 0], [4, 2],
        [2.1, 2], [2.1, high], [2, high], [2, 2], [0, 2],
    ]
    data = {"version": 1, "name": "two_rooms", "room": {"outline": outline}, "dock": {"pose": [dock_x, 1.0, 0.0]}}
    return parse_world(data, "two_rooms.yaml")


def test_room_behind_a_gap_narrower_than_the_robot_is_not_reachable():
    raster = FloorRaster(two_rooms(gap_m=0.25))
    xs, _ = raster.cell_centres()
    assert raster.area_m2(raster.free) == pytest.approx(2 * 2 + 1.9 * 2 + 0.1 * 0.25, rel=0.01)
    assert not (raster.reachable & (xs > 2.0)).any()
    assert raster.area_m2(raster.reachable) == pytest.approx((2 - 2 * R) ** 2, rel=0.02)


def test_room_behind_a_wide_gap_is_reachable():
    raster = FloorRaster(two_rooms(gap_m=0.5))
    xs, _ = raster.cell_centres()
    assert (raster.reachable & (xs > 2.5)).any()
    assert raster.area_m2(raster.reachable) > 2 * (2 - 2 * R) ** 2 * 0.95


def test_reachable_is_the_component_of_the_dock():
    raster = FloorRaster(two_rooms(gap_m=0.25, dock_x=3.8))
    xs, _ = raster.cell_centres()
    assert raster.reachable.any()
    assert not (raster.reachable & (xs < 2.0)).any()


def test_resolution_coarser_than_two_centimetres_is_refused():
    with pytest.raises(EvaluationError):
        FloorRaster(room(), resolution=0.03)


def test_world_to_cell_and_cell_centres_agree():
    raster = FloorRaster(room())
    xs, ys = raster.cell_centres()
    row, col = raster.world_to_cell(1.234, 2.345)
    assert abs(xs[row, col] - 1.234) <= raster.resolution / 2
    assert abs(ys[row, col] - 2.345) <= raster.resolution / 2


# ---------------------------------------------------------------- swept area


def test_straight_sweep_covers_length_times_brush_width():
    raster = FloorRaster(room())
    xs, ys, yaws = straight(1.0, 1.5, 3.0, 1.5)
    swept = swept_mask(raster, xs, ys, yaws, np.ones_like(xs), B)
    assert raster.area_m2(swept) == pytest.approx(2.0 * B, rel=0.02)


def test_diagonal_sweep_covers_length_times_brush_width():
    raster = FloorRaster(room())
    xs, ys, yaws = straight(0.8, 0.6, 3.2, 2.4)  # 3 m at 36.9 degrees
    swept = swept_mask(raster, xs, ys, yaws, np.ones_like(xs), B)
    assert raster.area_m2(swept) == pytest.approx(3.0 * B, rel=0.02)


def test_twenty_hertz_samples_leave_no_gaps():
    raster = FloorRaster(room())
    xs, ys, yaws = straight(1.0, 1.5, 3.0, 1.5)
    swept = swept_mask(raster, xs, ys, yaws, np.ones_like(xs), B)
    centre_x, _ = raster.cell_centres()
    columns = (centre_x[0] > 1.0) & (centre_x[0] < 3.0)
    rows_per_column = swept[:, columns].sum(axis=0)
    assert np.all(rows_per_column == round(B / raster.resolution))


def test_turning_on_the_spot_sweeps_a_disc_of_half_the_brush():
    raster = FloorRaster(room())
    count = 200
    yaws = np.linspace(0.0, 2 * math.pi, count)
    swept = swept_mask(raster, np.full(count, 2.0), np.full(count, 1.5), yaws, np.ones(count), B)
    assert raster.area_m2(swept) == pytest.approx(math.pi * (B / 2) ** 2, rel=0.05)


def test_nothing_is_swept_with_the_vacuum_off():
    raster = FloorRaster(room())
    xs, ys, yaws = straight(1.0, 1.5, 3.0, 1.5)
    vacuum = (xs < 2.0).astype(float)
    assert not swept_mask(raster, xs, ys, yaws, np.zeros_like(xs), B).any()
    half = swept_mask(raster, xs, ys, yaws, vacuum, B)
    assert raster.area_m2(half) == pytest.approx(1.0 * B, rel=0.03)


def test_hundred_thousand_samples_sweep_the_floor():
    # their cost is measured by benchmarks/cycle_costs.py (evaluator_swept)
    raster = FloorRaster(room())
    t = np.arange(100_000) / 20.0
    xs = 2.0 + 1.5 * np.cos(0.2 * t)
    ys = 1.5 + 1.2 * np.sin(0.23 * t)
    yaws = np.arctan2(np.gradient(ys), np.gradient(xs))
    swept = swept_mask(raster, xs, ys, yaws, np.ones_like(xs), B)
    assert swept.any()


# ---------------------------------------------------------------- clearance, falls, exits


def test_min_clearance_to_walls_and_obstacles():
    xs, ys, _ = straight(1.0, 1.0, 3.0, 1.0)
    assert min_clearance(room(), xs, ys, R) == pytest.approx(1.0 - R, abs=1e-9)
    pillar = {"shape": "cylinder", "center": [2.0, 1.5], "radius": 0.2, "height": 0.5}
    with_pillar = room(obstacles=[pillar])
    assert min_clearance(with_pillar, xs, ys, R) == pytest.approx(0.3 - R, abs=0.002)
    high_bed = room(obstacles=[box(2.0, 1.0, 1.0, 1.0, z_min=0.2)])
    assert min_clearance(high_bed, xs, ys, R) == pytest.approx(1.0 - R, abs=1e-9)


def test_min_clearance_is_negative_inside_an_obstacle_or_a_wall():
    xs = np.array([2.0, 2.0])
    spec = room(obstacles=[box(2.0, 1.5, 1.0, 1.0)])
    assert min_clearance(spec, xs, np.array([0.6, 1.5]), R) == pytest.approx(-0.5 - R)
    assert min_clearance(room(), np.array([2.0, 2.0]), np.array([1.0, -0.1]), R) == pytest.approx(-0.1 - R)
    assert min_clearance(room(), np.array([]), np.array([]), R) is None


def test_falls_count_wheel_onsets_over_holes():
    spec = room(holes=[{"polygon": [[2, 1], [2.5, 1], [2.5, 2], [2, 2]]}])
    xs, ys, yaws = straight(1.0, 1.5, 3.0, 1.5)
    assert count_falls(spec, xs, ys, yaws, ROBOT) == 1
    there_and_back = np.concatenate([xs, xs[::-1]])
    assert count_falls(spec, there_and_back, np.concatenate([ys, ys]), np.concatenate([yaws, yaws]), ROBOT) == 2
    # centre beside the hole: a wheel is over it only when the axle points at the hole
    beside_x = np.full(10, 2.25)
    beside_y = np.full(10, 0.9)
    assert count_falls(spec, beside_x, beside_y, np.zeros(10), ROBOT) == 1
    assert count_falls(spec, beside_x, beside_y, np.full(10, math.pi / 2), ROBOT) == 0
    assert count_falls(room(), xs, ys, yaws, ROBOT) == 0


def test_room_exits_count_inside_to_outside_crossings_of_a_doorway():
    spec = room(room={"outline": [[0, 0], [4, 0], [4, 3], [0, 3]], "doorways": [{"from": [4, 1], "to": [4, 2]}]})
    out_xs = np.linspace(3.0, 5.0, 41)
    assert count_room_exits(spec, out_xs, np.full(41, 1.5)) == 1
    assert count_room_exits(spec, out_xs[::-1], np.full(41, 1.5)) == 0
    out_in_out = np.concatenate([out_xs, out_xs[::-1], out_xs])
    assert count_room_exits(spec, out_in_out, np.full(len(out_in_out), 1.5)) == 2
    through_the_wall = np.full(41, 2.5)
    assert count_room_exits(spec, out_xs, through_the_wall) == 0
    assert min_clearance(spec, out_xs, np.full(41, 1.5), R) == pytest.approx(0.5 - R)


# ---------------------------------------------------------------- ATE


def test_ate_rmse_of_known_offsets():
    t = np.arange(0.0, 10.0, 0.05)
    gt_xy = np.column_stack([0.3 * t, np.sin(t)])
    assert ate_rmse(t, gt_xy, t, gt_xy + [0.3, 0.4]) == pytest.approx(0.5)
    # estimate at other times: ground truth is interpolated, a linear path has no interpolation error
    line_xy = np.column_stack([0.3 * t, 0.1 * t])
    est_t = np.arange(0.025, 9.9, 0.1)
    est_xy = np.column_stack([0.3 * est_t + 0.1, 0.1 * est_t])
    assert ate_rmse(t, line_xy, est_t, est_xy) == pytest.approx(0.1)
    offsets = np.where(np.arange(len(t)) % 2 == 0, 0.1, 0.3)
    assert ate_rmse(t, gt_xy, t, gt_xy + np.column_stack([offsets, 0 * offsets])) == pytest.approx(
        math.sqrt((0.01 + 0.09) / 2)
    )


def test_ate_rmse_is_none_without_an_overlapping_estimate():
    t = np.arange(0.0, 1.0, 0.1)
    xy = np.zeros((len(t), 2))
    assert ate_rmse(t, xy, None, None) is None
    assert ate_rmse(t, xy, np.array([]), np.zeros((0, 2))) is None
    assert ate_rmse(t, xy, np.array([5.0]), np.zeros((1, 2))) is None


# ---------------------------------------------------------------- evaluate_run, files, CLI


def run_arrays():
    xs, ys, yaws = straight(0.5, 1.5, 3.5, 1.5)
    t = np.arange(len(xs)) / 20.0
    return {"t": t, "x": xs, "y": ys, "yaw": yaws, "vacuum": np.ones_like(xs)}


def test_metrics_have_every_key_and_none_where_nothing_is_known():
    metrics = evaluate_run(room(), run_arrays())
    assert set(METRIC_KEYS) <= set(metrics)
    for unknown in ("seed", "completed", "final_state", "wall_time_s", "rtf", "collisions", "ate_rmse_m",
                    "battery_min_pct", "battery_depleted", "docked_at_end"):
        assert metrics[unknown] is None, unknown
    assert metrics["world"] == "test_room"
    assert metrics["falls"] == 0 and metrics["room_exits"] == 0
    assert metrics["dirt_grains_total"] == 0 and metrics["dirt_grains_removed"] == 0
    assert metrics["sim_time_s"] == pytest.approx(3.0 / 0.35, rel=0.01)
    assert metrics["cleaned_area_m2"] == pytest.approx(3.0 * B, rel=0.02)
    assert metrics["coverage"] == pytest.approx(metrics["cleaned_area_m2"] / metrics["cleanable_area_m2"])
    assert metrics["min_clearance_m"] == pytest.approx(0.5 - R)
    json.dumps(metrics, allow_nan=False)


def test_metrics_from_events_estimate_and_battery():
    spec = room(dirt=[{"polygon": [[1, 1], [1.5, 1], [1.5, 1.5], [1, 1.5]], "grains": 40}])
    gt = run_arrays()
    gt["battery_pct"] = np.linspace(100.0, 80.0, len(gt["t"]))
    est = {"t": gt["t"], "x": gt["x"] + 0.05, "y": gt["y"]}
    events = {"collisions": 2, "completed": True, "final_state": "DOCKED", "docked_at_end": True,
              "dirt_grains_removed": 31}
    metrics = evaluate_run(spec, gt, est, events, extras={"seed": 7, "wall_time_s": 4.0})
    assert metrics["collisions"] == 2 and metrics["completed"] is True
    assert metrics["final_state"] == "DOCKED" and metrics["docked_at_end"] is True
    assert metrics["seed"] == 7
    assert metrics["rtf"] == pytest.approx(metrics["sim_time_s"] / 4.0)
    assert metrics["ate_rmse_m"] == pytest.approx(0.05)
    assert metrics["battery_min_pct"] == pytest.approx(80.0) and metrics["battery_depleted"] is False
    assert (metrics["dirt_grains_total"], metrics["dirt_grains_removed"]) == (40, 31)


def test_ate_moves_ground_truth_into_the_odom_frame():
    gt = run_arrays()
    start_x, start_y = gt["x"][0], gt["y"][0]
    # the estimator starts at zero in a frame placed at the start pose, rotated by 90 degrees
    est = {"t": gt["t"], "x": np.zeros_like(gt["t"]), "y": -(gt["x"] - start_x)}
    metrics = evaluate_run(room(), gt, est, odom_origin=(start_x, start_y, math.pi / 2))
    assert metrics["ate_rmse_m"] == pytest.approx(0.0, abs=1e-9)


def test_empty_ground_truth_gives_none_for_trajectory_metrics():
    empty = {k: np.array([]) for k in ("t", "x", "y", "yaw", "vacuum")}
    metrics = evaluate_run(room(), empty)
    for key in ("cleaned_area_m2", "coverage", "min_clearance_m", "falls", "room_exits", "sim_time_s"):
        assert metrics[key] is None, key
    assert metrics["cleanable_area_m2"] > 0


def test_ground_truth_csv_round_trip(tmp_path):
    gt = run_arrays()
    path = tmp_path / "ground_truth.csv"
    write_ground_truth_csv(path, gt["t"], gt["x"], gt["y"], gt["yaw"], gt["vacuum"], {"battery_pct": gt["t"] * 0 + 50})
    assert path.read_text().splitlines()[0] == "t,x,y,yaw,vacuum,battery_pct"
    back = read_ground_truth_csv(path)
    for key in ("t", "x", "y", "yaw", "vacuum"):
        np.testing.assert_allclose(back[key], gt[key], atol=1e-6)
    assert np.all(back["battery_pct"] == 50)


def test_csv_without_required_columns_is_refused(tmp_path):
    path = tmp_path / "ground_truth.csv"
    path.write_text("t,x,y\n0,0,0\n")
    with pytest.raises(EvaluationError, match="yaw"):
        read_ground_truth_csv(path)


def test_cli_writes_metrics_json(tmp_path):
    world_path = tmp_path / "test_room.yaml"
    world_path.write_text(yaml.safe_dump({
        "version": 1, "name": "test_room",
        "room": {"outline": [[0, 0], [4, 0], [4, 3], [0, 3]]},
        "dock": {"pose": [0.2, 1.5, 0.0]},
    }))
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    gt = run_arrays()
    write_ground_truth_csv(run_dir / "ground_truth.csv", gt["t"], gt["x"], gt["y"], gt["yaw"], gt["vacuum"])
    # The estimate lives in the odom frame, whose origin is the first ground-truth pose.
    x0, y0 = gt["x"][0], gt["y"][0]
    assert gt["yaw"][0] == 0.0
    (run_dir / "estimate.csv").write_text(
        "t,x,y,yaw\n" + "".join(f"{t},{x - x0 + 0.1},{y - y0},0\n"
                                for t, x, y in zip(gt["t"], gt["x"], gt["y"])))
    (run_dir / "events.jsonl").write_text("")
    (run_dir / "run.json").write_text(json.dumps({"seed": 3}))
    assert main(["--world", str(world_path), "--run-dir", str(run_dir)]) == 0
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert set(METRIC_KEYS) <= set(metrics)
    assert metrics["collisions"] == 0 and metrics["seed"] == 3
    assert metrics["ate_rmse_m"] == pytest.approx(0.1, abs=1e-5)
    assert metrics["cleaned_area_m2"] == pytest.approx(3.0 * B, rel=0.02)


def test_cli_reports_a_bad_world_without_a_traceback(tmp_path, capsys):
    world_path = tmp_path / "broken.yaml"
    world_path.write_text("version: 2\n")
    assert main(["--world", str(world_path), "--run-dir", str(tmp_path)]) == 2
    assert "broken.yaml" in capsys.readouterr().err
