"""GoalPlanner (the astar_planner node's core, seed 3.2.4): paths on padded, marked and
inflated maps, start and goal snapping, the replan triggers, the rate limit and the
retry bounds, goal states and the status lines of the motion contract."""
import math
import re

import numpy as np
import pytest
from robovac_planning.astar import Unreachable
from robovac_planning.config_space import (
    OCCUPIED,
    UNKNOWN,
    CSpaceConfig,
    GridGeometry,
    PlanningConfigError,
)
from robovac_planning.path_smoothing import segment_cells
from robovac_planning.planner import (
    EMPTY_PATH,
    PLANNED,
    SUCCEEDED,
    UNREACHABLE,
    WAITING,
    GoalPlanner,
    PlannerConfig,
    parse_status,
)

RES = 0.05
GEO = GridGeometry(RES, 0.0, 0.0)        # a 4 x 3 m room: x 0..4, y 0..3
STATUS = {
    'PLANNED': r'PLANNED goal=-?\d+\.\d{3},-?\d+\.\d{3} length=\d+\.\d+ cost=\d+\.\d+ replans=\d+',
    'UNREACHABLE': r'UNREACHABLE goal=\S+ reason=[a-z_]+',
    'WAITING': r'WAITING goal=-?\d+\.\d{3},-?\d+\.\d{3}',
    'SUCCEEDED': r'SUCCEEDED goal=-?\d+\.\d{3},-?\d+\.\d{3}',
}


def room(w=80, h=60):
    """Free floor with a 10 cm wall round it."""
    occ = np.zeros((h, w), dtype=np.int8)
    occ[:2, :] = occ[-2:, :] = occ[:, :2] = occ[:, -2:] = OCCUPIED
    return occ


def cell(x, y):
    return GEO.world_to_cell(x, y)


def ready(occ=None, pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5), config=None, now=0.0):
    """A planner with map, pose and goal, stepped once."""
    p = GoalPlanner(config or PlannerConfig())
    p.update_map(room() if occ is None else occ, GEO, now)
    p.update_pose(*pose, now)
    p.set_goal(*goal, now)
    return p, p.step(now)


def check_status(line):
    state = line.split()[0]
    assert re.fullmatch(STATUS[state], line), line
    return state


def assert_path_clear(planner, poses, skip_first=False):
    """Every cell the path's segments touch is passable (from the first passable one
    on when the start was snapped)."""
    cs = planner.planning_grid([poses[0, :2], poses[-1, :2]])
    g = cs.geometry
    cells = []
    for a, b in zip(poses[:-1, :2], poses[1:, :2]):
        cells += segment_cells(g.world_to_cell(*a), g.world_to_cell(*b))
    ok = [bool(np.isfinite(cs.cost[c])) for c in cells]
    if skip_first:
        ok = ok[ok.index(True):]
    assert all(ok)


def test_plan_in_open_room_runs_from_the_robot_to_the_goal_point_itself():
    p, u = ready(pose=(0.5, 0.52, 0.3), goal=(3.51, 2.43))
    assert check_status(u.status) == 'PLANNED'
    assert p.state == PLANNED
    poses = u.path
    assert poses[0, :2] == pytest.approx([0.5, 0.52])
    assert poses[-1, :2] == pytest.approx([3.51, 2.43])       # the point, not a cell centre
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert steps.max() <= 0.25 + 1e-9 and steps.min() > 0
    heading = np.arctan2(*np.diff(poses[:, :2], axis=0).T[::-1])
    assert poses[:-1, 2] == pytest.approx(heading)             # each pose faces the next
    assert poses[-1, 2] == pytest.approx(poses[-2, 2])
    # open floor: the smoothed path is the straight line
    assert p.last_result.length_m == pytest.approx(math.dist((0.5, 0.52), (3.51, 2.43)))
    assert_path_clear(p, poses)
    assert f'length={p.last_result.length_m:.2f}' in u.status and 'replans=0' in u.status


def test_path_goes_round_a_wall_through_the_doorway_and_keeps_clear():
    occ = room()
    occ[:, 39:41] = OCCUPIED
    occ[10:20, 39:41] = 0                   # a 50 cm doorway at y 0.5..1.0
    p, u = ready(occ, pose=(0.6, 2.4, 0.0), goal=(3.4, 2.4))
    assert check_status(u.status) == 'PLANNED'
    assert_path_clear(p, u.path)
    assert u.path[:, 1].min() < 1.0         # through the door
    assert p.last_result.length_m > 3.5


def test_start_and_goal_beyond_the_map_are_inside_the_padded_grid():
    occ = np.zeros((40, 40), dtype=np.int8)  # the mapper's small start grid, 2 x 2 m
    p, u = ready(occ, pose=(-0.7, 1.0, 0.0), goal=(3.2, 2.6))
    assert check_status(u.status) == 'PLANNED'
    assert u.path[-1, :2] == pytest.approx([3.2, 2.6])
    cs = p.planning_grid([(-0.7, 1.0), (3.2, 2.6)])
    g = cs.geometry
    for x, y in ((-0.7, 1.0), (3.2, 2.6)):
        iy, ix = g.world_to_cell(x, y)
        margin = p.config.pad_margin_m / RES
        assert margin <= iy < cs.shape[0] - margin and margin <= ix < cs.shape[1] - margin
    # the padding keeps the map's lattice and is unknown (dearer) floor
    assert (g.origin_x / RES) == pytest.approx(round(g.origin_x / RES))
    assert cs.cost[g.world_to_cell(3.2, 2.6)] == pytest.approx(CSpaceConfig().unknown_cost)


def test_unknown_floor_is_passable_but_known_floor_is_preferred():
    occ = room()
    occ[16:44, 30:50] = UNKNOWN             # unexplored: x 1.5..2.5, y 0.8..2.2
    p, u = ready(occ, pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5))
    assert check_status(u.status) == 'PLANNED'
    # straight through costs 2 + 3 * 1 = 5, round the patch about 3.6: it goes round
    dense = np.array([a + (b - a) * t for a, b in zip(u.path[:-1, :2], u.path[1:, :2])
                      for t in np.linspace(0, 1, 11)])
    inside = ((dense[:, 0] > 1.5 + RES) & (dense[:, 0] < 2.5 - RES)
              & (dense[:, 1] > 0.8 + RES) & (dense[:, 1] < 2.2 - RES))
    assert not inside.any()
    assert 3.4 < p.last_result.length_m < 4.0
    # a goal in the unknown is reachable
    p, u = ready(occ, pose=(0.5, 1.5, 0.0), goal=(2.0, 1.5))
    assert check_status(u.status) == 'PLANNED'
    assert u.path[-1, :2] == pytest.approx([2.0, 1.5])


def test_start_in_the_inflated_zone_snaps_within_bound_else_start_blocked():
    # robot centre 10 cm from the wall's face: inside radius + margin (0.185 m)
    p, u = ready(pose=(2.0, 0.2, 0.0), goal=(2.0, 1.5))
    assert check_status(u.status) == 'PLANNED'
    r = p.last_result
    assert 0 < r.start_snap_m <= 0.3
    assert u.path[0, :2] == pytest.approx([2.0, 0.2])           # begins at the robot
    assert 'start in the inflated zone' in u.message and u.warning
    assert_path_clear(p, u.path, skip_first=True)
    # deep inside a 1 m block: nothing passable within 0.3 m
    occ = room()
    occ[10:50, 20:60] = OCCUPIED
    p, u = ready(occ, pose=(2.0, 1.5, 0.0), goal=(0.4, 0.4))
    assert u.status == 'UNREACHABLE goal=0.400,0.400 reason=start_blocked'
    assert u.path is EMPTY_PATH and p.state == UNREACHABLE


def test_a_robot_whose_cliff_sensors_marked_a_hole_ahead_plans_away_from_it():
    """living_room, bench-motion (eb033a6, seed 0): driving at a hole the sonars cannot
    see, the cliff sensors marked it as the robot crept on, two bars of drop cells from
    0.18 m behind its centre to 0.12 m ahead, 0.28 m apart. Grown by radius + margin
    they leave the nearest passable cell 0.3-0.35 m behind the robot: with a 0.3 m snap
    every later goal was start_blocked and the robot never moved again."""
    occ = room()
    x, y = 3.0, 1.5                                   # facing +x, the hole beyond x 3.12
    for side in (-0.14, 0.14):
        iy = cell(x, y + side)[0]
        occ[iy, cell(x - 0.18, 0)[1]:cell(x + 0.12, 0)[1] + 1] = OCCUPIED
    occ[cell(0, 1.1)[0]:cell(0, 1.9)[0], cell(x + 0.13, 0)[1]:cell(x + 0.6, 0)[1]] = OCCUPIED
    p, u = ready(occ, pose=(x, y, 0.0), goal=(0.6, 1.5))
    assert check_status(u.status) == 'PLANNED', u.status
    r = p.last_result
    assert 0.3 < r.start_snap_m <= PlannerConfig().start_snap_m
    # it backs out between the bars: the nearest passable cell alone (0.33 m, to the
    # north-west) lies across one of them
    assert u.path[1, 0] < x - 0.1 and abs(u.path[1, 1] - y) < 0.1
    drops = [c for c in segment_cells(cell(*u.path[0, :2]), cell(*u.path[1, :2]))
             if occ[c] == OCCUPIED]
    assert drops == [] or drops == [cell(x, y)]
    assert_path_clear(p, u.path, skip_first=True)
    # with the former 0.3 m: start_blocked (the contrast)
    p, u = ready(occ, pose=(x, y, 0.0), goal=(0.6, 1.5),
                 config=PlannerConfig(start_snap_m=0.3))
    assert u.status == 'UNREACHABLE goal=0.600,1.500 reason=start_blocked'


def test_a_robot_standing_in_the_drop_marks_it_made_backs_out_of_them():
    """living_room, bench-motion (cf9b859, seed 0): backing off the hole's edge with
    both cliff sensors over it, the robot left a block of drop marks that began a cell
    or two behind its estimated centre; every straight line out crossed a marked cell, and
    it was start_blocked for two goals."""
    occ = room()
    x, y = 3.0, 1.5                                   # facing +x, the hole beyond
    occ[cell(0, y - 0.12)[0]:cell(0, y + 0.12)[0] + 1,
        cell(x - 0.075, 0)[1]:cell(x + 0.20, 0)[1] + 1] = OCCUPIED
    p, u = ready(occ, pose=(x, y, 0.0), goal=(0.6, 1.5))
    assert check_status(u.status) == 'PLANNED', u.status
    assert u.path[1, 0] < x - 0.1 and (u.path[1:, 0] < x).all()   # back, off the hole
    # the block under the robot's whole front half: no way out but across it
    occ[cell(0, y - 0.12)[0]:cell(0, y + 0.12)[0] + 1,
        cell(x - 0.12, 0)[1]:cell(x + 0.20, 0)[1] + 1] = OCCUPIED
    p, u = ready(occ, pose=(x, y, 0.0), goal=(0.6, 1.5))
    assert u.status == 'UNREACHABLE goal=0.600,1.500 reason=start_blocked'


def test_a_robot_ringed_by_drop_marks_leaves_the_way_it_came():
    """living_room, bench-motion (1f49a3c, seed 0): tipped onto its caster at the hole's
    edge, the fast filter's estimate swung 0.25 m for a second and the drop marks of
    that second ringed the robot 0.25 m wide. The cells its centre has driven over are
    floor, whatever the map says now: the start snap may cross them."""
    occ = room()
    x, y = 3.0, 1.5
    yy, xx = np.mgrid[0:occ.shape[0], 0:occ.shape[1]]
    ring = np.hypot((xx + 0.5) * RES - x, (yy + 0.5) * RES - y) <= 0.25
    occ[ring] = OCCUPIED
    # no track (a planner that has only this pose): every line out crosses the ring
    p, u = ready(occ, pose=(x, y, 0.0), goal=(0.6, 1.5))
    assert u.status == 'UNREACHABLE goal=0.600,1.500 reason=start_blocked'
    # the same map, the robot having driven in from the west: out along its track
    p = GoalPlanner(PlannerConfig())
    p.update_map(occ, GEO, 0.0)
    for k in range(41):
        p.update_pose(2.0 + k * 0.025, 1.5, 0.0, 0.0)
    p.set_goal(0.6, 1.5, 0.0)
    u = p.step(0.0)
    assert check_status(u.status) == 'PLANNED', u.status
    assert p.last_result.start_snap_m > 0.25 and (u.path[1:, 0] < x).all()
    out = u.path[1, :2] - (x, y)
    assert out[0] < 0 and abs(out[1]) < 0.2 * abs(out[0])           # west, back in
    # driven in from the south, the way out is south, not across the ring to the west
    p = GoalPlanner(PlannerConfig())
    p.update_map(occ, GEO, 0.0)
    for k in range(41):
        p.update_pose(3.0, 0.5 + k * 0.025, 0.0, 0.0)
    p.set_goal(0.6, 1.5, 0.0)
    u = p.step(0.0)
    assert check_status(u.status) == 'PLANNED', u.status
    out = u.path[1, :2] - (x, y)
    assert out[1] < 0 and abs(out[0]) < 0.2 * abs(out[1])           # south, back in


def test_goal_too_close_to_an_obstacle_snaps_within_goal_snap_else_goal_blocked():
    occ = room()
    occ[28:32, 58:62] = OCCUPIED            # a 20 cm box at (2.9..3.1, 1.4..1.6)
    # 0.12 m north of the box's edge: not in the box but in its inflated zone, so
    # the goal moves off the box
    p, u = ready(occ, goal=(3.0, 1.72))
    assert check_status(u.status) == 'PLANNED'
    end = u.path[-1, :2]
    assert 0 < p.last_result.goal_snap_m == pytest.approx(math.dist(end, (3.0, 1.72)))
    assert p.last_result.goal_snap_m <= 0.2
    assert end[1] > 1.72                    # away from the box, not around or through it
    assert 'goal cell impassable' in u.message
    # the goal as received stays in the status line
    assert u.status.startswith('PLANNED goal=3.000,1.720 ')
    # farther off than goal_snap_m from any passable cell: blocked
    _p, u = ready(occ, pose=(2.2, 1.5, 0.0), goal=(3.0, 1.68),
                  config=PlannerConfig(goal_snap_m=0.04))
    assert u.status == 'UNREACHABLE goal=3.000,1.680 reason=goal_blocked'


def test_goal_inside_an_obstacle_is_blocked_however_far_the_snap_reaches():
    occ = room()
    occ[28:32, 58:62] = OCCUPIED            # a 20 cm box at (2.9..3.1, 1.4..1.6)
    for goal_snap_m in (0.2, 0.4, 1.0):
        _p, u = ready(occ, pose=(2.2, 1.5, 0.0), goal=(3.0, 1.5),
                      config=PlannerConfig(goal_snap_m=goal_snap_m))
        assert u.status == 'UNREACHABLE goal=3.000,1.500 reason=goal_blocked'
    # a pillar mapped only on its rim (a sonar never sees inside): the unknown centre
    # is not moved out through the rim to the floor beside it (bench-motion's tb3
    # pillar goal was "reached" that way)
    occ = room()
    yy, xx = np.mgrid[0:occ.shape[0], 0:occ.shape[1]]
    r = np.hypot((xx + 0.5) * 0.05 - 3.0, (yy + 0.5) * 0.05 - 1.5)
    occ[r < 0.2] = UNKNOWN
    occ[(r >= 0.12) & (r < 0.2)] = OCCUPIED
    _p, u = ready(occ, pose=(2.2, 1.5, 0.0), goal=(3.02, 1.5),
                  config=PlannerConfig(goal_snap_m=0.4))
    assert u.status == 'UNREACHABLE goal=3.020,1.500 reason=goal_blocked'


def test_goal_snap_prefers_a_cell_the_robot_can_reach_never_through_a_wall():
    occ = room()
    occ[:, 39:41] = OCCUPIED                # a closed wall at x 1.95..2.05
    cfg = PlannerConfig(goal_snap_m=0.4)
    # just off the wall on the robot's side: snapped onto the robot's side
    _, u = ready(occ, pose=(0.6, 1.5, 0.0), goal=(1.88, 1.5), config=cfg)
    assert check_status(u.status) == 'PLANNED'
    assert u.path[-1, 0] < 1.88
    # just off the wall on the far side: the robot's side is nearer than goal_snap_m
    # but behind the wall, so the goal stays on its own side, in the other room
    _p, u = ready(occ, pose=(0.6, 1.5, 0.0), goal=(2.12, 1.5),
                  config=PlannerConfig(goal_snap_m=0.4, max_probes=0))
    assert u.status == 'UNREACHABLE goal=2.120,1.500 reason=no_path'
    # a passable goal in the other room is simply unreachable (without probing)
    _p, u = ready(occ, pose=(0.6, 1.5, 0.0), goal=(3.0, 1.5),
                  config=PlannerConfig(goal_snap_m=0.4, max_probes=0))
    assert u.status == 'UNREACHABLE goal=3.000,1.500 reason=no_path'


def test_enclosed_goal_is_no_path_on_a_big_map():
    # what the connectivity labels save over searching the robot's region to
    # exhaustion is measured by benchmarks/cycle_costs.py (planner_no_path)
    occ = room(280, 280)
    occ[100:180, 100:102] = occ[100:180, 178:180] = OCCUPIED
    occ[100:102, 100:180] = occ[178:180, 100:180] = OCCUPIED
    _p, u = ready(occ, pose=(1.0, 1.0, 0.0), goal=(7.0, 7.0),
                  config=PlannerConfig(max_probes=0))
    assert u.status == 'UNREACHABLE goal=7.000,7.000 reason=no_path'


def test_collision_marks_are_occupied_discs_the_path_keeps_clear_of():
    p, u = ready(goal=(3.5, 1.5))
    assert u.path[:, 1] == pytest.approx(1.5)               # straight along y = 1.5
    p.add_obstacle_mark(2.0, 1.5, 0.1)
    assert p.needs_replan(5.0) == 'collision_mark'
    u = p.step(5.0)
    assert check_status(u.status) == 'PLANNED' and 'replans=1' in u.status
    cs = p.planning_grid([(0.5, 1.5), (3.5, 1.5)])
    c = cs.geometry.world_to_cell(2.0, 1.5)
    assert not np.isfinite(cs.cost[c])
    # the disc of 0.08 m plus radius + margin: every waypoint segment stays out
    dense = np.array([a + (b - a) * t for a, b in zip(u.path[:-1, :2], u.path[1:, :2])
                      for t in np.linspace(0, 1, 11)])
    clearance = np.hypot(dense[:, 0] - 2.0, dense[:, 1] - 1.5).min()
    assert clearance >= 0.08 + 0.185 - RES
    assert_path_clear(p, u.path)
    assert p.collisions == 1 and p.marks == [(2.0, 1.5)]


def test_mark_lifetime_and_cap():
    p, _ = ready(config=PlannerConfig(mark_lifetime_s=10.0, max_marks=3))
    p.add_obstacle_mark(1.0, 1.0, 0.0)
    p.set_goal(3.0, 1.0, 20.0)              # outlives its goal, but is 20 s old: dropped
    assert p.marks == []
    p.add_obstacle_mark(1.0, 1.0, 21.0)
    p.set_goal(3.0, 2.0, 25.0)              # 4 s old: kept for the next goal
    assert p.marks == [(1.0, 1.0)]
    p.step(25.0)
    p.add_obstacle_mark(1.1, 1.0, 100.0)    # made under the current goal: kept however old
    assert p.planning_grid([(0.5, 1.5)], now=500.0) is not None
    assert p.marks == [(1.1, 1.0)]
    for k in range(5):
        p.add_obstacle_mark(1.0 + 0.1 * k, 2.0, 500.0)
    assert len(p.marks) == 3 and p.marks[-1] == pytest.approx((1.4, 2.0))
    q, _ = ready(config=PlannerConfig(mark_lifetime_s=0.0))
    q.add_obstacle_mark(1.0, 1.0, 0.0)
    q.set_goal(3.0, 1.0, 0.0)               # 0: a mark lives only as long as its goal
    assert q.marks == []


def test_new_map_closing_the_path_asks_for_a_replan_and_one_beside_it_does_not():
    p, u = ready(goal=(3.5, 1.5))
    occ = room()
    occ[50:54, 10:14] = OCCUPIED            # far from the path
    p.update_map(occ, GEO, 2.0)
    assert p.needs_replan(2.0) is None
    occ[28:32, 50:54] = OCCUPIED            # on the path at x 2.5..2.7
    p.update_map(occ, GEO, 3.0)
    assert p.needs_replan(3.0) == 'path_blocked'
    u = p.step(3.0)
    assert check_status(u.status) == 'PLANNED'
    assert_path_clear(p, u.path)
    # an obstacle on the part already driven does not count
    p.update_pose(*u.path[-3, :2], 0.0, 4.0)
    occ[28:32, 10:14] = OCCUPIED            # behind the robot at x 0.5..0.7
    p.update_map(occ, GEO, 5.0)
    assert p.needs_replan(5.0) is None


def test_robot_escaping_the_inflated_zone_does_not_trigger_replans():
    p, _u = ready(pose=(2.0, 0.2, 0.0), goal=(2.0, 1.5))
    assert p.last_result.start_snap_m > 0
    p.update_map(room(), GEO, 2.0)          # the same map again
    assert p.needs_replan(2.0) is None


def test_deviation_from_the_path_triggers_a_replan():
    p, u = ready(goal=(3.5, 1.5))
    p.update_pose(2.0, 1.8, 0.0, 1.5)       # 0.30 m off: within deviation_m
    assert p.needs_replan(1.5) is None
    p.update_pose(2.0, 1.9, 0.0, 1.6)       # 0.40 m off
    assert p.needs_replan(1.6) == 'deviation'
    u = p.step(1.6)
    assert u.path[0, :2] == pytest.approx([2.0, 1.9])


def test_replans_are_rate_limited_in_sim_time():
    p, _u = ready(goal=(3.5, 1.5), now=10.0)
    p.update_pose(2.0, 2.0, 0.0, 10.2)
    assert p.needs_replan(10.5) is None     # the reason waits for the period's end
    assert p.step(10.5) is None
    assert p.needs_replan(11.0) == 'deviation'
    assert check_status(p.step(11.0).status) == 'PLANNED' and p.replans == 1
    p.update_pose(0.5, 1.0, 0.0, 11.1)
    assert p.needs_replan(11.5) is None
    assert p.needs_replan(5.0) == 'deviation'   # the clock went back: a restarted sim


def test_retries_are_bounded_and_end_in_an_empty_plan():
    p, _ = ready(goal=(3.5, 1.5), config=PlannerConfig(max_replans=2, min_replan_period_s=0.0))
    updates = []
    for k in range(1, 6):
        p.update_pose(2.0, 1.0 if k % 2 else 2.0, 0.0, float(k))
        updates.append(p.step(float(k)))
    assert [check_status(u.status) for u in updates[:2]] == ['PLANNED', 'PLANNED']
    assert updates[2].status == 'UNREACHABLE goal=3.500,1.500 reason=retries'
    assert updates[2].path is EMPTY_PATH and updates[2].warning
    assert updates[3:] == [None, None]      # never spins on an unreachable goal


def block_path_at(occ, path, x_lo, x_hi):
    """Occupy a 5 x 5 cell block on the path's first waypoint with x in [x_lo, x_hi]."""
    x, y = next(pose[:2] for pose in path if x_lo <= pose[0] <= x_hi)
    cy, cx = cell(x, y)
    occ[cy - 2:cy + 3, cx - 2:cx + 3] = OCCUPIED


# the band x 1.5..2.5 is costed unknown: never seen, or walls not confirmed from near
@pytest.mark.parametrize('band', [UNKNOWN, 60])
def test_walls_found_in_unknown_cells_on_the_path_are_exploration_not_retries(band):
    occ = room()
    occ[2:-2, 30:50] = band
    p, u = ready(occ.copy(), goal=(3.5, 1.5),
                 config=PlannerConfig(max_replans=1, min_replan_period_s=0.0))
    for k in range(1, 6):                   # each new map finds a wall on the path there
        block_path_at(occ, u.path, 1.7, 2.3)
        p.update_map(occ.copy(), GEO, float(k))
        u = p.step(float(k))
        assert check_status(u.status) == 'PLANNED', u.status
    assert p.replans == 5 == p.diagnostics()['exploring_replans']
    # the same blocks on floor the path was planned across as free: retries
    occ = room()
    p, u = ready(occ.copy(), goal=(3.5, 1.5),
                 config=PlannerConfig(max_replans=1, min_replan_period_s=0.0))
    states = []
    for k in range(1, 3):
        block_path_at(occ, u.path, 1.7, 2.3)
        p.update_map(occ.copy(), GEO, float(k))
        u = p.step(float(k))
        states.append(u.status)
    assert check_status(states[0]) == 'PLANNED'
    assert states[1] == 'UNREACHABLE goal=3.500,1.500 reason=retries'


def test_a_wall_cell_excuses_one_replan_only():
    occ = room()
    occ[2:-2, 30:50] = UNKNOWN
    p, u = ready(occ.copy(), goal=(3.5, 1.5),
                 config=PlannerConfig(max_replans=1, min_replan_period_s=0.0))
    straight = u.path
    found = occ.copy()
    block_path_at(found, straight, 1.7, 2.3)
    p.update_map(found.copy(), GEO, 1.0)    # found: a detour, not counted
    assert p.needs_replan(1.0) == 'path_blocked' and check_status(p.step(1.0).status) == \
        'PLANNED'
    p.update_map(occ.copy(), GEO, 2.0)      # the block fades to unknown, and the
    p.on_controller_status(f'BLOCKED goal={end_of(p.path)}', 2.0)  # one retry allowed
    u = p.step(2.0)
    assert check_status(u.status) == 'PLANNED' and np.array_equal(u.path, straight)
    p.update_map(found.copy(), GEO, 3.0)    # found again: nothing new, so a retry
    assert p.step(3.0).status == 'UNREACHABLE goal=3.500,1.500 reason=retries'
    assert p.diagnostics()['exploring_replans'] == 1


def test_a_goal_not_reached_in_max_goal_time_s_times_out():
    p, u = ready(goal=(3.5, 1.5), config=PlannerConfig(max_goal_time_s=60.0), now=10.0)
    assert check_status(u.status) == 'PLANNED'
    p.update_pose(1.0, 1.5, 0.0, 69.0)
    assert p.step(69.0) is None and p.state == PLANNED
    u = p.step(70.5)
    assert u.status == 'UNREACHABLE goal=3.500,1.500 reason=timeout'
    assert u.path is EMPTY_PATH and u.warning and p.step(71.0) is None
    p.set_goal(3.5, 2.0, 71.0)                      # the next goal has its own time
    assert check_status(p.step(71.0).status) == 'PLANNED'
    assert p.step(130.0) is None and p.state == PLANNED
    p, _ = ready(config=PlannerConfig(max_goal_time_s=0.0))         # 0: no limit
    assert p.step(1e6) is None and p.state == PLANNED


def test_a_goal_s_time_budget_grows_with_its_distance_up_to_max_goal_time_s():
    """goal_time_base_s + goal_time_per_m_s per metre from the robot when the goal was
    set: a goal 1 m away (inside furniture, say) is given up after 30 + 30 s, one 3 m
    away after 120 s, and one farther at the 140 s cap."""
    near, u = ready(pose=(2.5, 1.5, 0.0), goal=(3.5, 1.5))
    assert check_status(u.status) == 'PLANNED' and near.goal_time_budget() == 60.0
    near.update_pose(2.6, 1.5, 0.0, 59.0)           # the budget stays that of the start
    assert near.step(59.0) is None and near.goal_time_budget() == 60.0
    u = near.step(60.5)
    assert u.status == 'UNREACHABLE goal=3.500,1.500 reason=timeout'
    assert u.warning and '60 s (1.00 m away' in u.message
    far, _ = ready(pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5))          # 30 + 90
    assert far.goal_time_budget() == 120.0
    assert far.step(119.0) is None and far.state == PLANNED
    assert far.step(120.5).status.endswith('reason=timeout')
    farther, _ = ready(pose=(0.5, 0.5, 0.0), goal=(3.5, 2.5),        # 3.6 m at 40 s/m:
                       config=PlannerConfig(goal_time_per_m_s=40.0))  # 30 + 144, capped
    assert farther.goal_time_budget() == 140.0
    # the pose comes after the goal: the distance is measured from the first pose
    late = GoalPlanner(PlannerConfig(goal_time_per_m_s=10.0))
    late.update_map(room(), GEO, 0.0)
    late.set_goal(3.5, 1.5, 0.0)
    assert late.goal_time_budget() is None
    assert check_status(late.step(0.0).status) == 'WAITING'
    late.update_pose(1.5, 1.5, 0.0, 0.5)
    assert check_status(late.step(0.5).status) == 'PLANNED'
    assert late.goal_time_budget() == 50.0


@pytest.mark.parametrize('name', ['goal_time_base_s', 'goal_time_per_m_s'])
def test_time_budget_parameters_must_be_finite_and_not_negative(name):
    for bad in (-1.0, math.inf, math.nan):
        with pytest.raises(PlanningConfigError, match=name):
            PlannerConfig(**{name: bad})


def test_collisions_are_bounded():
    p, _ = ready(goal=(3.5, 1.5), config=PlannerConfig(max_collisions=2,
                                                       min_replan_period_s=0.0))
    p.add_obstacle_mark(3.0, 0.6, 1.0)
    assert check_status(p.step(1.0).status) == 'PLANNED'
    p.add_obstacle_mark(3.0, 2.4, 2.0)
    u = p.step(2.0)
    assert u.status == 'UNREACHABLE goal=3.500,1.500 reason=collisions'
    assert u.path is EMPTY_PATH
    p.add_obstacle_mark(3.0, 2.0, 3.0)      # a mark still, but no longer a collision
    assert p.step(3.0) is None and p.collisions == 2 and len(p.marks) == 3


def test_replan_failure_is_reported_once_and_stops():
    p, _ = ready(goal=(3.5, 1.5), config=PlannerConfig(min_replan_period_s=0.0,
                                                       max_probes=0))
    occ = room()
    occ[:, 50:52] = OCCUPIED                # the map now shows a closed wall
    p.update_map(occ, GEO, 1.0)
    u = p.step(1.0)
    assert u.status == 'UNREACHABLE goal=3.500,1.500 reason=no_path'
    assert u.path is EMPTY_PATH and p.replans == 1
    p.update_map(room(), GEO, 2.0)          # even if it opens again: wait for a new goal
    p.update_pose(1.0, 2.5, 0.0, 2.0)
    assert p.step(2.0) is None


def test_controller_reports():
    cfg = PlannerConfig(min_replan_period_s=1.0)
    p, u = ready(goal=(3.5, 1.5), config=cfg)
    p.on_controller_status('FOLLOWING goal=3.500,1.500', 0.1)
    p.on_controller_status('BLOCKED goal=1.000,1.000', 0.2)          # another plan's
    assert p.needs_replan(5.0) is None
    p.on_controller_status('GOAL_REACHED goal=1.000,1.000', 0.3)
    assert p.state == PLANNED
    p.on_controller_status('BLOCKED goal=3.500,1.500', 2.0)
    assert p.needs_replan(2.0) == 'controller_blocked'
    assert check_status(p.step(2.0).status) == 'PLANNED'
    # the same BLOCKED line once more, in flight before the new plan: stale
    p.on_controller_status('BLOCKED goal=3.500,1.500', 2.1)
    assert p.needs_replan(9.0) is None
    p.on_controller_status('FOLLOWING goal=3.500,1.500', 2.2)
    p.on_controller_status('COLLISION goal=3.500,1.500 count=1', 2.5)
    assert p.needs_replan(3.0) == 'controller_collision'
    p.step(3.0)
    p.on_controller_status('FAILED goal=3.500,1.500 reason=stuck', 4.5)
    assert p.needs_replan(4.5) == 'controller_failed'
    p.step(4.5)
    p.on_controller_status('GOAL_REACHED goal=3.500,1.500', 6.0)
    assert p.state == SUCCEEDED
    u = p.step(6.0)
    assert u.status == 'SUCCEEDED goal=3.500,1.500' and u.path is None
    # idle: nothing more, whatever comes in
    p.update_pose(0.5, 0.5, 0.0, 7.0)
    p.add_obstacle_mark(1.0, 1.0, 7.0)
    p.on_controller_status('BLOCKED goal=3.500,1.500', 7.0)
    assert p.step(8.0) is None and p.state == SUCCEEDED


def test_goal_reached_matches_the_snapped_end_of_the_path():
    occ = room()
    occ[28:32, 58:62] = OCCUPIED
    p, u = ready(occ, goal=(3.0, 1.72))
    end = u.path[-1]
    p.on_controller_status('GOAL_REACHED goal=3.000,1.720', 1.0)     # not the path's end
    assert p.state == PLANNED
    p.on_controller_status(f'GOAL_REACHED goal={end[0]:.3f},{end[1]:.3f}', 1.0)
    assert p.state == SUCCEEDED
    assert p.step(1.0).status == 'SUCCEEDED goal=3.000,1.720'


def test_waiting_for_map_and_pose_then_planning():
    p = GoalPlanner()
    assert p.status_line() == 'IDLE' and p.step(0.0) is None
    p.set_goal(3.5, 1.5, 0.0)
    u = p.step(0.0)
    assert u.status == 'WAITING goal=3.500,1.500' and u.path is EMPTY_PATH
    assert p.step(0.1) is None
    p.update_map(room(), GEO, 0.2)
    assert p.step(0.2) is None and p.state == WAITING      # no pose yet
    p.update_pose(0.5, 1.5, 0.0, 0.3)
    u = p.step(0.3)
    assert check_status(u.status) == 'PLANNED' and 'replans=0' in u.status


def test_new_goal_replaces_the_old_at_once_and_resets_the_counters():
    p, _ = ready(goal=(3.5, 1.5), config=PlannerConfig(min_replan_period_s=5.0))
    p.add_obstacle_mark(3.0, 0.5, 0.1)
    p.step(6.0)
    assert p.replans == 1 and p.collisions == 1
    p.set_goal(1.0, 2.5, 6.1)               # inside the rate limit: planned at once
    u = p.step(6.1)
    assert u.status.startswith('PLANNED goal=1.000,2.500 ') and 'replans=0' in u.status
    assert u.path[-1, :2] == pytest.approx([1.0, 2.5])
    assert p.collisions == 0


@pytest.mark.parametrize('goal, frame', [((math.nan, 1.0), 'odom'), ((1.0, math.inf), ''),
                                         ((1.0, 1.0), 'map')])
def test_invalid_goal_is_rejected(goal, frame):
    p, _ = ready(goal=(3.5, 1.5))
    problem = p.set_goal(*goal, 1.0, frame)
    assert problem
    u = p.step(1.0)
    assert u.status == f'UNREACHABLE goal={goal[0]:.3f},{goal[1]:.3f} reason=invalid_goal'
    assert u.path is EMPTY_PATH and p.path is None
    assert p.step(2.0) is None
    assert p.set_goal(1.0, 1.0, 1.0, 'odom', extra=(0.0, 0.0, 0.0, math.nan))  # quaternion
    assert p.set_goal(1.0, 1.0, 1.0, '') is None                         # '' means odom


def test_bad_inputs_and_parameters_raise_clear_errors():
    with pytest.raises(PlanningConfigError, match='deviation_m'):
        PlannerConfig(deviation_m=-1.0)
    with pytest.raises(PlanningConfigError, match='max_replans'):
        PlannerConfig(max_replans=1.5)
    with pytest.raises(PlanningConfigError, match='search_factor'):
        PlannerConfig(search_factor=6)
    with pytest.raises(PlanningConfigError, match='min_replan_period_s'):
        PlannerConfig(min_replan_period_s=math.nan)
    with pytest.raises(PlanningConfigError, match='max_grid_m'):
        PlannerConfig(max_grid_m=1.0)
    p = GoalPlanner()
    with pytest.raises(PlanningConfigError, match='-1..100'):
        p.update_map(np.full((4, 4), 101, dtype=np.int16), GEO, 0.0)
    with pytest.raises(PlanningConfigError, match='2-D'):
        p.update_map(np.zeros(4, dtype=np.int8), GEO, 0.0)
    with pytest.raises(PlanningConfigError, match='a goal and a map'):
        p.plan((0.0, 0.0))
    assert not p.add_obstacle_mark(math.nan, 0.0, 0.0)
    p.update_pose(math.nan, 0.0, 0.0, 0.0)
    assert p.pose is None


def test_goal_too_far_for_the_grid_is_goal_outside():
    _p, u = ready(goal=(100.0, 1.5))
    assert u.status == 'UNREACHABLE goal=100.000,1.500 reason=goal_outside'


def test_big_map_is_cropped_round_start_and_goal():
    occ = np.zeros((1000, 1000), dtype=np.int8)          # 50 m x 50 m, over max_grid_m
    p, u = ready(occ, pose=(10.0, 10.0, 0.0), goal=(14.0, 12.0))
    assert check_status(u.status) == 'PLANNED'
    assert max(p.last_result.grid_shape) <= 40.0 / RES


def test_parse_status():
    assert parse_status('COLLISION goal=1.000,2.000 count=3') == \
        ('COLLISION', {'goal': '1.000,2.000', 'count': '3'})
    assert parse_status('  ') == ('', {})
    assert parse_status('IDLE') == ('IDLE', {})


def furnished_14m(rng):
    """A 14 x 14 m flat at 5 cm: outer walls, partitions with doorways, furniture, an
    unexplored corner."""
    n = 280
    occ = np.zeros((n, n), dtype=np.int8)
    occ[:2, :] = occ[-2:, :] = occ[:, :2] = occ[:, -2:] = OCCUPIED
    for x in (90, 190):
        occ[:, x:x + 2] = OCCUPIED
        gap = int(rng.integers(10, 250))
        occ[gap:gap + 18, x:x + 2] = 0
    occ[140:142, :90] = OCCUPIED
    occ[140:142, 30:48] = 0
    for _ in range(25):
        fh, fw = rng.integers(8, 40, 2)
        y, x = rng.integers(2, n - fh - 2), rng.integers(2, n - fw - 2)
        occ[y:y + fh, x:x + fw] = OCCUPIED
    corner = occ[200:260, 200:260]
    corner[corner == 0] = UNKNOWN
    return occ


def test_plans_on_a_furnished_14_m_square_map_keep_clear():
    """200 m^2 at 5 cm, furniture and an unexplored corner: the whole plan (padding,
    inflation, coarse-to-fine A*, smoothing) finds the way and keeps clear of every
    obstacle (its time is benchmarks/cycle_costs.py's planner_plan)."""
    geo = GridGeometry(RES, -7.0, -7.0)
    for seed in (1, 2, 4):                  # furniture leaves start and goal connected
        occ = furnished_14m(np.random.default_rng(seed))
        occ[8:22, 8:22] = occ[258:272, 258:272] = 0       # keep start and goal clear
        p = GoalPlanner()
        p.update_map(occ, geo, 0.0)
        p.update_pose(-6.3, -6.3, 0.0, 0.0)
        p.set_goal(6.3, 6.3, 0.0)
        u = p.step(0.0)
        assert check_status(u.status) == 'PLANNED'
        assert_path_clear(p, u.path)


# ------------------------------------------------------------------------ probing
# A passage the sonar map closed from afar (a 30 degree cone is wider than the gap
# beyond ~0.8 m): strict no_path, then a probe path across the believed-occupied cells.

GAP = slice(26, 35)                         # rows: y 1.30..1.75, a 0.45 m gap


def walled(gap_open=False):
    """The room split by a wall at x 1.95..2.05 whose 0.45 m gap at y 1.30..1.75 the map
    holds occupied (or, gap_open, free)."""
    occ = room()
    occ[:, 39:41] = OCCUPIED
    if gap_open:
        occ[GAP, 39:41] = 0
    return occ


def pen():
    """A closed 1 x 1 m pen (10 cm walls) at x 2.5..3.5, y 1.0..2.0 in the room."""
    occ = room()
    occ[20:22, 50:70] = occ[38:40, 50:70] = occ[20:40, 50:52] = occ[20:40, 68:70] = OCCUPIED
    return occ


def end_of(path):
    return f'{path[-1, 0]:.3f},{path[-1, 1]:.3f}'


def stop_before_obstacle(path, occ, rim_m=0.02):
    """Where the controller's predictive check stops a robot driving along ``path``: the
    last point (1 cm steps) before its rim comes within rim_m of an occupied cell's face."""
    iy, ix = np.nonzero(occ >= CSpaceConfig().occupied_threshold)
    cx, cy = (ix + 0.5) * RES, (iy + 0.5) * RES
    limit = CSpaceConfig().robot_radius_m + rim_m
    here = path[0, :2]
    for a, b in zip(path[:-1, :2], path[1:, :2]):
        for t in np.linspace(0.0, 1.0, max(2, int(np.hypot(*(b - a)) / 0.01) + 1)):
            q = a + (b - a) * t
            if np.hypot(cx - q[0], cy - q[1]).min() - RES / 2 < limit:
                return here
            here = q
    return here


def crossing(path, x0, x1):
    """The path's points (densified to 1 cm) with x0 <= x <= x1."""
    dense = np.array([a + (b - a) * t for a, b in zip(path[:-1, :2], path[1:, :2])
                      for t in np.linspace(0, 1, 26)])
    return dense[(dense[:, 0] >= x0) & (dense[:, 0] <= x1)]


def test_a_passage_narrowing_by_the_margin_does_not_block_the_path_through_it():
    p, u = ready(walled(gap_open=True), pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5),
                 config=PlannerConfig(min_replan_period_s=0.0))
    assert check_status(u.status) == 'PLANNED' and not p.probing
    # the next map shows the 0.45 m gap as 7 free cells: the best clearance 0.175 m is
    # under radius + margin (0.185 m), but the 0.165 m body still fits
    occ = walled()
    occ[27:34, 39:41] = 0
    cs = p.planning_grid([(0.5, 1.5), (3.5, 1.5)])
    p.update_map(occ, GEO, 1.0)
    gap = cs.geometry.world_to_cell(2.0, 1.525)
    assert not np.isfinite(p.planning_grid([(0.5, 1.5), (3.5, 1.5)]).cost[gap])
    assert p.needs_replan(1.0) is None and p.step(1.0) is None
    # 6 cells (0.15 m): the body no longer fits by the map, the path is blocked
    occ[27, 39:41] = OCCUPIED
    p.update_map(occ, GEO, 2.0)
    assert p.needs_replan(2.0) == 'path_blocked'
    # without the hysteresis the 7-cell map had blocked it already
    p, _ = ready(walled(gap_open=True), pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5),
                 config=PlannerConfig(min_replan_period_s=0.0, path_hysteresis_m=0.0))
    occ[27, 39:41] = 0
    p.update_map(occ, GEO, 1.0)
    assert p.needs_replan(1.0) == 'path_blocked'


def test_a_strict_path_goes_straight_through_the_middle_of_a_throat(monkeypatch):
    # a gap mapped 8 cells (0.40 m) wide, as bench-motion's 0.43 m passage is: the
    # string-pulled path crossed it obliquely, and a disc crossing at an angle keeps
    # less from the jambs' corners; through the middle, on the gap's axis, for
    # PROBE_LEAD_M either side of it
    from robovac_planning.planner import PROBE_LEAD_M
    occ = room()
    occ[:, 39:41] = OCCUPIED
    occ[26:34, 39:41] = 0                           # y 1.30 .. 1.70
    for pose, goal in (((1.0, 0.5, 0.0), (3.0, 2.5)), ((1.0, 2.6, 0.0), (3.2, 0.6)),
                       ((0.5, 1.45, 0.0), (3.5, 1.45))):
        p, u = ready(occ, pose=pose, goal=goal)
        assert check_status(u.status) == 'PLANNED' and not p.probing
        assert_path_clear(p, u.path)
        straight = crossing(u.path, 2.0 - PROBE_LEAD_M + 0.03, 2.0 + PROBE_LEAD_M - 0.03)
        assert np.abs(straight[:, 1] - 1.50).max() < 1e-6, pose
    # the same diagonal without the straightening grazes impassable cells
    from robovac_planning import planner as planner_module
    monkeypatch.setattr(planner_module, 'THROAT_SLACK_M', -1.0)    # nothing is a throat
    p, u = ready(occ, pose=(1.0, 0.5, 0.0), goal=(3.0, 2.5))
    with pytest.raises(AssertionError):
        assert_path_clear(p, u.path)


def test_probe_crosses_the_closed_gap_straight_when_the_goal_lies_beyond():
    occ = walled()
    p, u = ready(occ, pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5))
    strict, _ = ready(occ, pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5),
                      config=PlannerConfig(max_probes=0))
    with pytest.raises(Unreachable, match='no_path'):        # the strict plan fails
        strict.plan()
    assert u.status.startswith('PLANNED goal=3.500,1.500 length=')
    assert u.status.endswith(' replans=0 probe=1')
    assert 'probe 1/6' in u.message
    assert p.probing and p.probes == 1 and p.last_result.probe
    assert u.path[0, :2] == pytest.approx([0.5, 1.5])
    assert u.path[-1, :2] == pytest.approx([3.5, 1.5])
    # it crosses the wall inside the gap's region, perpendicular: one y across the
    # whole believed-occupied band (wall +- radius + margin)
    r = CSpaceConfig().inflation_radius_m
    across = crossing(u.path, 1.95 - r + 0.01, 2.05 + r - 0.01)
    assert len(across) > 5
    assert np.ptp(across[:, 1]) < 1e-9
    assert 1.30 + r <= across[0, 1] <= 1.75 - r              # where the robot would fit
    # the crossing is the probe's dear stretch: 3 m of floor plus at least the wall's two
    # occupied cells at probe_cost (their inflation less, falling to the floor's cost)
    probe_cost = PlannerConfig().probe_cost
    assert 3.0 + 2 * probe_cost * RES < p.last_result.cost < 3.0 + 10 * probe_cost * RES
    # the relaxed grid: the wall passable at probe_cost, the strict grid closed
    grid = p.probe_grid([(0.5, 1.5), (3.5, 1.5)])
    cs = p.planning_grid([(0.5, 1.5), (3.5, 1.5)])
    wall = cs.geometry.world_to_cell(2.0, 2.5)
    assert not np.isfinite(cs.cost[wall]) and grid[wall] == probe_cost
    assert p.diagnostics()['probes'] == 1 and p.diagnostics()['probing'] == 1


def test_a_probe_path_meets_its_crossing_straight():
    # approaching from the side, the floor stretches join the crossing on its own line
    # for PROBE_LEAD_M before and after the inflated band, so the robot enters and
    # leaves the wall straight (a turn at the band's edge entered a passage obliquely)
    from robovac_planning.planner import PROBE_LEAD_M
    _p, u = ready(walled(), pose=(1.0, 0.5, 0.0), goal=(3.0, 2.5))
    assert u.status.endswith('probe=1')
    # the band: cells within radius + margin of the wall's cells, centres 1.825 .. 2.175
    band = (1.95 - 0.125, 2.05 + 0.125)
    lead = crossing(u.path, band[0] - PROBE_LEAD_M, band[1] + PROBE_LEAD_M)
    assert np.ptp(lead[:, 1]) < 1e-9
    assert lead[:, 0].min() < band[0] - PROBE_LEAD_M + 0.01
    assert lead[:, 0].max() > band[1] + PROBE_LEAD_M - 0.01
    # where the floor leaves no room for the lead (the start beside the band), none
    _p, u = ready(walled(), pose=(1.70, 0.5, 0.0), goal=(3.0, 2.5))
    assert u.status.endswith('probe=1') and u.path[0, :2] == pytest.approx([1.70, 0.5])


def test_a_probe_through_a_gap_mapped_too_narrow_goes_straight_through_its_middle():
    # the sonars' arcs leave 6 cells (0.30 m) of the gap: too narrow for the strict
    # plan, but a throat. From the side, the probe's crossing as A* found it ran
    # obliquely through the gap; it now runs on the gap's axis through its middle as a
    # strict path does, so the controller lines up on it (crossing.line_up) before it
    # looks (a bench-motion probe entered at 25 degrees and was stopped by the jamb)
    from robovac_planning.planner import PROBE_LEAD_M
    occ = walled()
    occ[26:32, 39:41] = 0                   # y 1.30 .. 1.60
    for pose, goal in (((1.0, 0.5, 0.0), (3.0, 2.5)), ((1.0, 2.6, 0.0), (3.2, 0.6))):
        p, u = ready(occ, pose=pose, goal=goal)
        assert u.status.endswith('probe=1'), pose
        straight = crossing(u.path, 2.0 - PROBE_LEAD_M + 0.03, 2.0 + PROBE_LEAD_M - 0.03)
        assert np.abs(straight[:, 1] - 1.45).max() < 1e-6, pose


def test_a_probe_through_an_uneven_gap_goes_through_the_middle_of_its_pinch():
    # the gap is 8 cells (0.40 m) in the wall, but the sonars' arcs mapped a cell in
    # front of the south jamb's face: there it is 7 (0.35 m, y 1.35 .. 1.70), too narrow
    # for the strict plan, wide enough for the 0.33 m body. The straightened probe runs
    # through the pinch's middle, 1 cm from the cells a side, so the controller's check
    # at a passage's margin lets it through; through the middle of the jambs' faces it
    # ran 1.2 cm south of that, and the check held the robot at the jamb (bench-motion,
    # motion_passages seed 0: five times, then the goal timed out)
    occ = walled()
    occ[26:34, 39:41] = 0                   # y 1.30 .. 1.70
    occ[26, 38] = OCCUPIED                  # x 1.90 .. 1.95, y 1.30 .. 1.35
    for pose, goal in (((0.5, 1.5, 0.0), (3.5, 1.5)), ((1.0, 0.9, 0.0), (3.0, 2.1))):
        p, u = ready(occ, pose=pose, goal=goal)
        assert u.status.endswith('probe=1'), pose
        pinch = crossing(u.path, 1.90, 1.95)
        assert np.abs(pinch[:, 1] - 1.525).max() < 0.003, pose
        # a predictive check keeping 5 mm of rim clearance drives it through the wall
        assert stop_before_obstacle(u.path, occ, rim_m=0.005)[0] > 2.3, pose


def test_probe_prefers_a_partly_reopened_gap_to_solid_wall():
    # the robot looked at the gap from the side: its middle four cells are no longer
    # occupied (uncertain), only the jambs' inflation still closes it for the strict plan
    occ = walled()
    occ[28:33, 39:41] = 50                  # y 1.40..1.65 of the gap 1.30..1.75
    _p, u = ready(occ, pose=(0.5, 0.9, 0.0), goal=(3.5, 0.9))
    assert u.status.endswith('probe=1')
    across = crossing(u.path, 1.95, 2.05)
    assert (across[:, 1] > 1.35).all() and (across[:, 1] < 1.70).all()
    # ... while a solid wall is crossed on the straight line
    _, u = ready(walled(), pose=(0.5, 0.9, 0.0), goal=(3.5, 0.9))
    assert crossing(u.path, 1.95, 2.05)[:, 1] == pytest.approx(0.925)


def test_a_passage_the_arcs_narrowed_is_probed_before_a_detour_through_unknown_cells():
    # bench-motion's passage world: the jambs' arcs leave 0.30 m of a real 0.43 m gap
    # (6 cells; radius + margin needs 0.37), and the wall ends 2.2 m up in unknown cells,
    # a strict way round. The crossing asks the jambs to stand 3.5 cm farther apart than
    # mapped: with probe_cost falling as depth^2 it costs little more than floor, so the
    # robot looks at the passage (the strict detour costs 1.36x); falling linearly (the
    # rule before) it cost enough that the detour won (1.18x < probe_detour_factor).
    occ = room()
    occ[:44, 39:41] = OCCUPIED
    occ[20:26, 39:41] = 0                   # y 1.00 .. 1.30
    occ[44:58, 30:50] = -1                  # the wall's end and the floor round it: unknown
    p, u = ready(occ, pose=(0.5, 1.15, 0.0), goal=(3.5, 1.15))
    assert u.status.endswith('probe=1') and p.last_result.detour_cost > 0
    across = crossing(u.path, 1.95, 2.05)
    assert (across[:, 1] > 1.0).all() and (across[:, 1] < 1.3).all()
    linear = PlannerConfig(probe_cost=30.0, probe_depth_power=1.0)
    p, u = ready(occ, pose=(0.5, 1.15, 0.0), goal=(3.5, 1.15), config=linear)
    assert not p.probing and crossing(u.path, 1.95, 2.05)[:, 1].min() > 2.2


def test_a_map_that_opens_the_gap_is_taken_at_once_as_a_strict_plan():
    p, u = ready(walled(), pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5),
                 config=PlannerConfig(min_replan_period_s=5.0))
    assert u.status.endswith('probe=1')
    stop = stop_before_obstacle(u.path, walled())
    assert 1.6 < stop[0] < 1.8
    p.update_pose(*stop, 0.0, 1.0)
    # the robot looks, the map does not open yet: the probe path stays, nothing is sent
    p.update_map(walled(), GEO, 1.5)
    assert p.step(1.5) is None and p.probing and p.probes == 1
    # the next map opens the gap: the strict plan, at once (no rate limit: the robot is
    # standing at the wall), probe=0
    p.update_map(walled(gap_open=True), GEO, 2.0)
    u = p.step(2.0)
    assert u.status.startswith('PLANNED goal=3.500,1.500 ')
    assert u.status.endswith(' replans=1 probe=0')
    assert 'probe_opened' in u.message and p.last_replan_reason == 'probe_opened'
    assert not p.probing and not p.last_result.probe and p.probes == 1
    assert u.path[0, :2] == pytest.approx(stop) and u.path[-1, :2] == pytest.approx([3.5, 1.5])
    assert_path_clear(p, u.path)
    through = crossing(u.path, 1.95, 2.05)
    assert (through[:, 1] > 1.30).all() and (through[:, 1] < 1.75).all()
    # a strict plan again: maps are path checks as usual, no more strict re-tries
    p.update_map(walled(gap_open=True), GEO, 3.0)
    assert p.step(3.0) is None
    p.on_controller_status(f'GOAL_REACHED goal={end_of(u.path)}', 30.0)
    assert p.step(30.0).status == 'SUCCEEDED goal=3.500,1.500'


def test_a_robot_looking_at_the_crossing_finishes_the_look_before_a_strict_plan_elsewhere():
    # bench-motion: at the passage's mouth, a map that had cleared a stretch of the wall
    # from afar gave a cheaper strict plan through it, and the robot turned back to a
    # wall it had been stopped at. Within probe_commit_m of the crossing it stays.
    cfg = PlannerConfig(min_replan_period_s=0.0)
    elsewhere = walled()
    elsewhere[6:15, 39:41] = 0                 # y 0.30 .. 0.75 reads as a gap
    p, u = ready(walled(), pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5), config=cfg)
    assert u.status.endswith('probe=1')
    stop = stop_before_obstacle(u.path, walled())
    p.update_pose(*stop, 0.0, 1.0)
    p.update_map(elsewhere, GEO, 1.5)
    assert p.step(1.5) is None and p.probing          # the probe path stays
    # the look ends: the controller stops the robot, a probe mark, the strict plan
    p.on_controller_status(f'BLOCKED goal={end_of(u.path)}', 4.0)
    u = p.step(4.0)
    assert u.status.endswith('probe=0') and not p.probing
    assert (crossing(u.path, 1.95, 2.05)[:, 1] < 0.75).all()
    # the same map while the robot is still far from the crossing: taken at once
    p, u = ready(walled(), pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5), config=cfg)
    p.update_map(elsewhere, GEO, 1.0)
    u = p.step(1.0)
    assert 'probe_opened' in u.message and not p.probing
    # ... and with probe_commit_m 0 (off) even at the crossing
    p, u = ready(walled(), pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5),
                 config=PlannerConfig(min_replan_period_s=0.0, probe_commit_m=0.0))
    p.update_pose(*stop, 0.0, 1.0)
    p.update_map(elsewhere, GEO, 1.5)
    assert 'probe_opened' in p.step(1.5).message


def test_a_robot_looking_at_the_crossing_takes_no_detour_round_the_wall():
    # a 4 x 5 m room, the wall's north end (y 4.5) and the floor round it unknown: the
    # way round costs 1.95x the probe, which is taken. Looking at the crossing, a map
    # that shows the way round as floor makes it cheaper than the probe, through cells
    # that were passable all along, but it is a detour (7 m against the probe's 1.7 m
    # left): the look goes on
    occ = room(80, 100)
    occ[:90, 39:41] = OCCUPIED                      # x 1.95 .. 2.05, y 0 .. 4.5
    occ[38:98, 2:78] = UNKNOWN                      # y 1.9 .. 4.9 not seen ...
    occ[38:90, 39:41] = OCCUPIED                    # ... but the wall
    known = room(80, 100)
    known[:90, 39:41] = OCCUPIED
    cfg = PlannerConfig(min_replan_period_s=0.0)
    p, u = ready(occ, pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5), config=cfg)
    assert u.status.endswith('probe=1') and p.last_result.detour_cost > 0
    stop = stop_before_obstacle(u.path, occ)
    strict, _ = ready(known, pose=(*stop, 0.0), goal=(3.5, 1.5),
                      config=PlannerConfig(max_probes=0))
    assert strict.last_result.cost < p.last_result.cost          # cheaper, yet
    assert strict.last_result.length_m > 3.0                     # a detour
    p.update_pose(*stop, 0.0, 1.0)
    p.update_map(known, GEO, 1.5)
    assert p.step(1.5) is None and p.probing
    # with probe_commit_m 0 (off) the detour is taken
    q, u = ready(occ, pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5),
                 config=PlannerConfig(min_replan_period_s=0.0, probe_commit_m=0.0))
    q.update_pose(*stop, 0.0, 1.0)
    q.update_map(known, GEO, 1.5)
    assert 'probe_opened' in q.step(1.5).message


@pytest.mark.parametrize('report', ['BLOCKED goal={}', 'COLLISION goal={} count=1'])
def test_blocked_on_probe_plans_max_probes_times_ends_unreachable(report):
    occ = walled()
    p, u = ready(occ, pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5),
                 config=PlannerConfig(min_replan_period_s=1.0, max_probes=4))
    crossings, statuses = [], [u.status]
    t = 0.0
    while len(u.path):
        crossings.append(crossing(u.path, 1.95, 2.05)[0, 1])
        stop = stop_before_obstacle(u.path, occ)
        t += 4.0                                # ~3 s held before BLOCKED
        p.update_pose(*stop, 0.0, t - 0.5)
        p.on_controller_status(report.format(end_of(u.path)), t)
        u = p.step(t)
        statuses.append(u.status)
    assert p.probes == p.config.max_probes == 4
    assert [s.endswith('probe=1') for s in statuses[:-1]] == [True] * 4
    assert statuses[-1] == 'UNREACHABLE goal=3.500,1.500 reason=no_path'
    assert u.path is EMPTY_PATH and u.warning and 'probes allowed per goal are used up' \
        in u.message
    assert p.path is None and not p.probing
    # each probe marked where it looked and crossed elsewhere, clear of every stretch
    # looked at before (mark disc + radius + margin = 0.335 m), so the probes step
    # along the wall: each to the nearest stretch not looked at from where the robot
    # stood (on the last crossing's line: the path meets a crossing straight)
    assert len(p.probe_marks) == 4
    assert all(1.95 <= x <= 2.05 for x, _ in p.probe_marks)
    for k, y in enumerate(crossings[1:], 1):
        assert min(abs(y - my) for _, my in p.probe_marks[:k]) >= 0.335 - RES
    assert all(abs(b - a) < 0.4 for a, b in zip(crossings, crossings[1:]))
    # never spins: nothing more, whatever comes
    p.update_map(occ, GEO, t + 1.0)
    p.on_controller_status(report.format('3.500,1.500'), t + 2.0)
    assert p.step(t + 5.0) is None
    # probe marks belong to their goal
    p.set_goal(1.0, 1.0, t + 6.0)
    assert p.probe_marks == [] and p.probes == 0


def test_a_probe_stopped_far_short_of_its_crossing_leaves_no_probe_mark():
    # the controller stopped the robot 1.4 m before the wall (something the map found
    # on the way): it did not look at the crossing, so the crossing is not marked and
    # the next probe may cross there again (a bench-motion mark 2.05 m ahead of the
    # robot sat in the passage's middle and closed it for the goal)
    occ = walled()
    p, u = ready(occ, pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5),
                 config=PlannerConfig(min_replan_period_s=0.0))
    first = crossing(u.path, 1.95, 2.05)[0, 1]
    p.update_pose(0.5, 1.5, 0.0, 1.0)
    p.on_controller_status(f'BLOCKED goal={end_of(u.path)}', 4.0)
    u = p.step(4.0)
    assert p.probe_marks == []
    assert 'no probe mark' in u.message and 'probe_mark_reach_m' in u.message
    assert u.status.endswith('probe=1')
    assert crossing(u.path, 1.95, 2.05)[0, 1] == pytest.approx(first)
    # nor from 0.7 m: the marks made where the robot stood and looked at the crossing
    # were 0.24-0.42 m from it in bench-motion runs; one 0.71 m off, the robot held
    # beside its approach by a cell the map had grown there, marked the passage's middle
    p.update_pose(1.27, 1.5, 0.0, 4.5)
    p.on_controller_status(f'BLOCKED goal={end_of(u.path)}', 4.6)
    u = p.step(4.6)
    assert p.probe_marks == [] and 'no probe mark' in u.message
    # from 0.3 m (in front of the wall's inflation) the same report marks it
    p.update_pose(*stop_before_obstacle(u.path, occ), 0.0, 5.0)
    p.on_controller_status(f'BLOCKED goal={end_of(u.path)}', 8.0)
    p.step(8.0)
    assert len(p.probe_marks) == 1


def test_a_gap_mapped_narrow_at_its_jambs_gets_one_jamb_mark_not_two():
    # the line through the gap is free on the map, but the arcs narrowed it to 0.30 m
    # at its jambs: held in the mouth, the first BLOCKED marks a jamb (the next probe
    # looks from beside it); the other jamb holding it again is not marked, or the two
    # marks close the passage for the goal (bench-motion timeouts, never across)
    occ = walled()
    occ[26:32, 39:41] = 0                   # y 1.30 .. 1.60, 6 cells
    p, u = ready(occ, pose=(0.5, 1.45, 0.0), goal=(3.5, 1.45),
                 config=PlannerConfig(min_replan_period_s=0.0))
    assert u.status.endswith('probe=1')
    t = 0.0
    for k in range(3):
        t += 4.0
        p.update_pose(1.62, float(crossing(u.path, 1.6, 1.65)[0, 1]), 0.0, t - 0.5)
        p.on_controller_status(f'BLOCKED goal={end_of(u.path)}', t)
        u = p.step(t)
        assert u.status.endswith('probe=1'), k
        assert 1.30 < crossing(u.path, 1.95, 2.05)[0, 1] < 1.60, k   # still the gap
    assert len(p.probe_marks) == 1
    assert 'no second mark there' in u.message


def test_the_jamb_a_gap_s_width_from_the_first_mark_is_beside_it(monkeypatch):
    """The other jamb of a gap counts as beside the first mark up to the widest gap
    find_throats calls a throat (0.45 m), on cell centres as they come out in floats:
    in a bench-motion run (motion_passages seed 0, dbc0b30) the two jambs' cells,
    nine 5 cm cells apart, were 0.45000000000000007 m apart, the second got a mark,
    and the two closed the passage for the goal (no_path)."""
    p, u = ready(walled(), pose=(1.6, 1.85, 0.0), goal=(3.5, 1.85))
    assert u.status.endswith('probe=1')
    first, other = GEO.cell_to_world(41, 39), GEO.cell_to_world(32, 39)   # y 2.075, 1.625
    p._probe_marks.append(first)
    monkeypatch.setattr(p, '_probe_target', lambda now: (other, False))
    assert math.dist(first, other) > 0.45
    assert 'no second mark there' in p._mark_probe(0.0)
    assert p.probe_marks == [first]


def test_a_gap_reopened_beside_a_probe_mark_stays_open_to_the_next_probe():
    occ = walled()
    p, u = ready(occ, pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5),
                 config=PlannerConfig(min_replan_period_s=0.0))
    assert crossing(u.path, 1.95, 2.05)[0, 1] == pytest.approx(1.525)
    p.update_pose(*stop_before_obstacle(u.path, occ), 0.0, 1.0)
    # looking from there reopened the wall just north of the crossing (y 1.55..1.85),
    # not enough for the strict plan
    occ[31:37, 39:41] = 50
    p.update_map(occ, GEO, 2.0)
    assert p.step(2.0) is None
    p.on_controller_status(f'BLOCKED goal={end_of(u.path)}', 4.0)
    u = p.step(4.0)
    assert p.probe_marks == [pytest.approx((1.975, 1.525))]
    # the mark confirms the cells still occupied near it (y <= 1.525), not the reopened
    # ones: the next probe crosses the reopened stretch (a whole disc of 0.15 m grown by
    # radius + margin would have closed it up to y 1.86)
    assert u.status.endswith('replans=1 probe=1')
    assert 1.55 < crossing(u.path, 1.95, 2.05)[0, 1] < 1.85


def test_probe_replans_count_against_max_probes_not_max_replans():
    occ = walled()
    p, u = ready(occ, pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5),
                 config=PlannerConfig(min_replan_period_s=0.0, max_replans=2, max_probes=4))
    t = 0.0
    while len(u.path):
        t += 4.0
        p.update_pose(*stop_before_obstacle(u.path, occ), 0.0, t - 1.0)
        p.on_controller_status(f'BLOCKED goal={end_of(u.path)}', t)
        u = p.step(t)
    assert p.replans == 4 and p.probes == 4
    assert u.status == 'UNREACHABLE goal=3.500,1.500 reason=no_path'


def test_a_probe_replanned_through_its_crossing_before_the_look_is_the_same_probe():
    # a new map blocks the probe path's floor stretch before the robot has looked at the
    # crossing: the replan's probe crosses where the last one did, and is the same probe
    # (a retry, in max_replans), not one more of max_probes; a bench-motion goal used up
    # its six probes that way, four of them through one crossing, and timed out
    occ = walled()
    p, u = ready(occ, pose=(0.5, 1.5, 0.0), goal=(3.5, 1.5),
                 config=PlannerConfig(min_replan_period_s=0.0))
    assert u.status.endswith('replans=0 probe=1') and p.probes == 1
    first = crossing(u.path, 1.95, 2.05)[:, 1].mean()
    occ[29:31, 22:24] = OCCUPIED            # a box on the floor at x 1.1 .. 1.2
    p.update_map(occ, GEO, 1.0)
    u = p.step(1.0)
    assert u.status.endswith('replans=1 probe=1')
    assert abs(crossing(u.path, 1.95, 2.05)[:, 1].mean() - first) < 0.45
    assert p.probes == 1 and 'again, through the crossing not yet looked at' in u.message
    # looked at and held there (BLOCKED): the next probe crosses elsewhere and counts
    p.update_pose(*stop_before_obstacle(u.path, occ), 0.0, 2.0)
    p.on_controller_status(f'BLOCKED goal={end_of(u.path)}', 5.0)
    u = p.step(5.0)
    assert u.status.endswith('replans=2 probe=1') and p.probes == 2


def test_goal_in_a_closed_pen_ends_unreachable_after_at_most_max_probes():
    occ = pen()
    cfg = PlannerConfig(max_probes=3, min_replan_period_s=0.0)
    p, u = ready(occ, pose=(0.5, 1.5, 0.0), goal=(3.0, 1.5), config=cfg)
    plans = 0
    t = 0.0
    while len(u.path) and plans < 10:
        plans += 1
        assert u.status.endswith('probe=1')
        p.update_pose(*stop_before_obstacle(u.path, occ), 0.0, t + 1.0)
        t += 4.0
        p.on_controller_status(f'BLOCKED goal={end_of(u.path)}', t)
        u = p.step(t)
    assert plans == 3 == p.probes
    assert u.status == 'UNREACHABLE goal=3.000,1.500 reason=no_path'
    assert u.path is EMPTY_PATH
    assert len(p.probe_marks) == 3


def long_wall():
    """A 4 x 10 m room split at x 1.95..2.05 up to y 9.5, everything above y 5 unknown:
    from one side to the other the strict plan goes round the wall's end, a 16 m detour
    mostly through unknown cells."""
    occ = room(80, 200)
    occ[100:198, 2:-2] = UNKNOWN
    occ[:190, 39:41] = OCCUPIED             # its far end unknown, with the wall drawn on
    return occ


def test_a_long_detour_through_unknown_cells_is_probed_first():
    occ = long_wall()
    p, u = ready(occ, goal=(3.5, 1.5), config=PlannerConfig())
    assert u.status.endswith('probe=1') and p.probing
    through = crossing(u.path, 1.95, 2.05)
    assert (abs(through[:, 1] - 1.5) < 0.3).all()       # across the wall, near the line
    # the strict detour costs more than 1.3 times as much: off, it is taken
    p, u = ready(occ, goal=(3.5, 1.5), config=PlannerConfig(probe_detour_factor=math.inf))
    assert check_status(u.status) == 'PLANNED' and not p.probing
    assert u.path[:, 1].max() > 9.5
    strict = p.last_result.cost
    p, u = ready(occ, goal=(3.5, 1.5), config=PlannerConfig(probe_detour_factor=1.0))
    assert p.last_result.cost * 1.3 < strict
    # a new map that changes nothing keeps the probe (the detour is still dearer)
    p.update_map(occ, GEO, 1.0)
    assert p.step(1.0) is None and p.probing


@pytest.mark.parametrize('near', [True, False])
def test_a_probe_the_map_interrupts_at_its_crossing_gives_way_only_to_a_cheaper_plan(near):
    """A probe across the long wall (probe_detour_factor 3.3: the strict detour costs
    3.46 times as much), then a new map with a box on its floor beyond the wall
    (path_blocked, away from the crossing): going round it makes the probe dearer, so
    that a fresh decision takes the detour (3.14 times, under the factor). With the
    robot 0.4 m from the crossing the probe is kept, as a new map keeps it
    (_strict_while_probing): the detour still costs more. 1.5 m away (farther than
    probe_commit_m) it is a fresh decision. In bench-motion (motion_passages seed 1,
    5fa0121) such a replan at the passage's mouth took a detour out through the unknown
    beyond the room's wall, and the goal timed out."""
    occ = long_wall()
    p, u = ready(occ, goal=(3.5, 1.5),
                 config=PlannerConfig(probe_detour_factor=3.3, min_replan_period_s=0.0))
    assert u.status.endswith('probe=1')
    p.update_pose(*((1.6, 1.5) if near else (0.5, 1.5)), 0.0, 1.0)
    p.step(1.0)
    occ[10:50, 52:54] = OCCUPIED            # a box at x 2.6..2.7, y 0.5..2.5
    p.update_map(occ, GEO, 2.0)
    assert p.needs_replan(2.0) == 'path_blocked'
    u = p.step(2.0)
    if near:
        assert u.status.endswith('probe=1') and p.probing
        assert p.last_result.detour_cost > 3.0 * p.last_result.cost
        assert len(crossing(u.path, 1.95, 2.05)) and u.path[:, 1].max() < 3.0  # across
    else:
        assert u.status.endswith('probe=0') and not p.probing
        assert u.path[:, 1].max() > 9.5                 # round the wall's end
    with pytest.raises(PlanningConfigError, match='detour_factor'):
        p.plan(now=3.0, allow_probe=True, detour_factor=0.5)


@pytest.mark.parametrize('near', [True, False])
def test_a_strict_path_the_map_closes_beside_the_robot_is_looked_at_before_a_detour(near):
    """A strict path through a 0.5 m gap in the long wall; a new map narrows the gap to
    a 0.2 m slit (path_blocked). Through a second gap 2 m along the wall the strict
    plan costs 1.0-1.3 times the probe through the slit: under probe_detour_factor, so a
    fresh decision takes it. With the robot 0.4 m from the cells the map closed (within
    probe_commit_m), it looks at them first: the probe through the slit. In
    bench-motion (motion_passages seed 1, 3c0c8a9) the map closed the passage as the
    robot came to its mouth, the detour went through a stretch of wall cleared from
    afar, and the goal timed out. 1.3 m away it is a fresh decision."""
    def wall(gap):
        occ = long_wall()
        occ[26:36, 39:41] = 0 if gap == 'open' else OCCUPIED    # y 1.3..1.8 ...
        if gap == 'slit':
            occ[29:33, 39:41] = 0                           # ... or 1.45..1.65
        occ[72:82, 39:41] = 0                               # the second gap, y 3.6..4.1
        return occ

    start = (1.6, 1.55, 0.0) if near else (0.5, 1.55, 0.0)
    p, u = ready(wall('open'), pose=start, config=PlannerConfig(min_replan_period_s=0.0))
    assert u.status.endswith('replans=0') and not p.probing
    assert (abs(crossing(u.path, 1.95, 2.05)[:, 1] - 1.55) < 0.1).all()
    # the decision a fresh planner makes on the new map: the strict plan, which costs
    # 1.0-1.3 times the probe
    fresh, f = ready(wall('slit'), pose=start)
    assert not fresh.probing and f.path[:, 1].max() > 3.5
    looking, _ = ready(wall('slit'), pose=start, config=PlannerConfig(probe_detour_factor=1.0))
    assert looking.probing
    assert 1.0 < fresh.last_result.cost / looking.last_result.cost < 1.3
    p.update_map(wall('slit'), GEO, 1.0)
    assert p.needs_replan(1.0) == 'path_blocked'
    u = p.step(1.0)
    if near:
        assert u.status.endswith('probe=1') and p.probing
        assert (abs(crossing(u.path, 1.95, 2.05)[:, 1] - 1.55) < 0.1).all()
    else:
        assert check_status(u.status) == 'PLANNED' and not p.probing
        assert u.path[:, 1].max() > 3.5                  # through the second gap


def test_a_short_detour_is_not_probed():
    occ = long_wall()
    occ[100:198, 2:-2] = 0                  # all seen: free floor round the wall's end
    occ[70:190, 39:41] = 0                  # which is at y 3.5: a 5 m detour
    p, u = ready(occ, goal=(3.5, 1.5), config=PlannerConfig())
    assert check_status(u.status) == 'PLANNED' and not p.probing


def test_probe_path_is_blocked_only_by_cells_closed_off_its_crossing():
    p, u = ready(walled(), goal=(3.5, 1.5), config=PlannerConfig(min_replan_period_s=0.0))
    assert u.status.endswith('probe=1')
    occ = walled()
    occ[:, 41:43] = OCCUPIED                # the mapper thickens the wall it crosses
    p.update_map(occ, GEO, 1.0)
    assert p.needs_replan(1.0) is None and p.step(1.0) is None
    occ[28:32, 20:24] = OCCUPIED            # a box on the floor before the wall
    p.update_map(occ, GEO, 2.0)
    assert p.needs_replan(2.0) == 'path_blocked'
    u = p.step(2.0)
    # through the same crossing, not yet looked at: the same probe
    assert u.status.endswith('replans=1 probe=1') and p.probes == 1
    dense = np.array([a + (b - a) * t for a, b in zip(u.path[:-1, :2], u.path[1:, :2])
                      for t in np.linspace(0, 1, 26)])
    assert np.hypot(dense[:, 0] - 1.1, dense[:, 1] - 1.5).min() > 0.1 + 0.185 - RES


def test_goal_and_start_blocked_and_probing_off_do_not_probe():
    occ = walled()
    occ[28:32, 58:62] = OCCUPIED            # a 20 cm box beyond the wall at (3.0, 1.5)
    p, u = ready(occ, goal=(3.0, 1.5), config=PlannerConfig(goal_confirm_m=3.0))
    assert u.status == 'UNREACHABLE goal=3.000,1.500 reason=goal_blocked'
    assert p.probes == 0 and 'probe' not in u.message
    occ = walled()
    occ[10:50, 4:36] = OCCUPIED             # the robot inside a block
    p, u = ready(occ, pose=(1.0, 1.5, 0.0), goal=(3.5, 1.5))
    assert u.status == 'UNREACHABLE goal=3.500,1.500 reason=start_blocked'
    assert p.probes == 0
    p, u = ready(walled(), goal=(3.5, 1.5), config=PlannerConfig(max_probes=0))
    assert u.status == 'UNREACHABLE goal=3.500,1.500 reason=no_path' and p.probes == 0


def test_collision_marks_stay_impassable_for_probes():
    # a contact point in front of the straight crossing: the probe crosses beside it
    p, u = ready(walled(), goal=(3.5, 1.5), config=PlannerConfig(min_replan_period_s=0.0))
    p.add_obstacle_mark(1.90, 1.525, 1.0)
    u = p.step(1.0)
    assert u.status.endswith('probe=1') and p.probes == 1     # beside it: the same probe
    dense = np.array([a + (b - a) * t for a, b in zip(u.path[:-1, :2], u.path[1:, :2])
                      for t in np.linspace(0, 1, 26)])
    assert np.hypot(dense[:, 0] - 1.90, dense[:, 1] - 1.525).min() >= 0.08 + 0.185 - RES
    # a closed ring of marks round the robot: not even a probe gets out
    q = GoalPlanner()
    q.update_map(walled(), GEO, 0.0)
    q.update_pose(0.5, 1.5, 0.0, 0.0)
    for a in np.linspace(0, 2 * math.pi, 24, endpoint=False):   # from an earlier goal
        q.add_obstacle_mark(0.5 + 0.4 * math.cos(a), 1.5 + 0.4 * math.sin(a), 0.0)
    q.set_goal(3.5, 1.5, 1.0)
    u = q.step(1.0)
    assert u.status == 'UNREACHABLE goal=3.500,1.500 reason=no_path'
    assert 'no probe path' in u.message


def test_probe_parameters_are_checked():
    with pytest.raises(PlanningConfigError, match='max_probes'):
        PlannerConfig(max_probes=-1)
    with pytest.raises(PlanningConfigError, match='probe_cost must exceed'):
        PlannerConfig(probe_cost=4.0)       # unknown 3 + soft 2 would be dearer
    with pytest.raises(PlanningConfigError, match='probe_mark_radius_m'):
        PlannerConfig(probe_mark_radius_m=math.inf)
    with pytest.raises(PlanningConfigError, match='probe_commit_m'):
        PlannerConfig(probe_commit_m=-0.1)
    for bad in (0.5, math.nan, math.inf):      # below 1 a shallow crossing would cost more
        with pytest.raises(PlanningConfigError, match='probe_depth_power'):
            PlannerConfig(probe_depth_power=bad)
    PlannerConfig(probe_cost=4.0, cspace=CSpaceConfig(unknown_cost=math.inf))


def test_a_goal_blocked_on_a_map_seen_from_afar_is_probed_then_confirmed_close_by():
    # A table's legs seen from 2.5 m smear over the goal: go and look (probe); from
    # within goal_confirm_m the same blocked goal is given up as goal_blocked.
    occ = room()
    occ[28:32, 58:62] = OCCUPIED            # believed occupied round (3.0, 1.5)
    p, u = ready(occ, pose=(0.5, 1.5, 0.0), goal=(3.0, 1.5))
    assert u.status.startswith('PLANNED goal=3.000,1.500 ') and u.status.endswith('probe=1')
    assert math.dist(u.path[-1, :2], (3.0, 1.5)) < 0.05
    p.update_pose(2.3, 1.5, 0.0, 1.0)       # close by now, and the controller is held
    p.on_controller_status('BLOCKED goal=3.000,1.500', 1.0)
    u = p.step(2.0)
    assert u.status == 'UNREACHABLE goal=3.000,1.500 reason=goal_blocked'
    assert len(u.path) == 0
