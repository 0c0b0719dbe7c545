"""Safety layer: stops for a near obstacle (with braking distance), still allows turning
and backing away, stops for a drop (allowing backing / turning away), stops on stale
or missing sensors, turns NaN commands into a stop; the predictive footprint check."""
import math

import numpy as np
import pytest
from robovac_planning.config_space import (
    OCCUPIED,
    GridGeometry,
    PlanningConfigError,
    inflate,
)
from robovac_planning.safety import (
    SafetyConfig,
    SafetyDecision,
    SafetyLayer,
    SonarMount,
    limit_command,
    predict_footprint_collision,
    sonar_speed_limit,
    time_to_collision,
)

CFG = SafetyConfig()
FLOOR = 0.03
NOW = 100.0


def layer(sonar=None, cliff=None, age=0.0):
    """A SafetyLayer fed one reading per stream ``age`` seconds before NOW; sonars see
    nothing (inf) and cliffs see the floor unless told otherwise."""
    s = SafetyLayer()
    sonar = {'left': math.inf, 'center': math.inf, 'right': math.inf, **(sonar or {})}
    cliff = {'left': FLOOR, 'right': FLOOR, **(cliff or {})}
    for name, r in sonar.items():
        s.update_sonar(name, r, NOW - age)
    for name, r in cliff.items():
        s.update_cliff(name, r, NOW - age)
    return s


def rim_gap(sonar_range, mount=CFG.sonars['center']):
    """Distance from the rim to an object on the centre sonar's axis."""
    return mount.x + sonar_range - CFG.robot_radius_m


def test_clear_sensors_pass_the_command_unchanged():
    d = layer().filter(0.3, 0.5, NOW)
    assert (d.v, d.omega, d.reasons) == (0.3, 0.5, ())
    assert not d.stopped


def test_stops_for_a_near_obstacle_and_takes_braking_into_account():
    # object 1 cm in front of the rim: inside the stop distance -> no forward motion
    r = CFG.robot_radius_m - CFG.sonars['center'].x + 0.01
    d = layer({'center': r}).filter(0.3, 0.0, NOW)
    assert d.v == 0.0 and 'obstacle:center' in d.reasons
    # 6 cm: slow enough to stop 2 cm short (react + brake within the 4 cm left), but not 0
    r = CFG.robot_radius_m - CFG.sonars['center'].x + 0.06
    d = layer({'center': r}).filter(0.3, 0.0, NOW)
    time_to_stop = CFG.control_period_s + CFG.approach_time_s
    assert 0.0 < d.v < 0.3
    assert d.v * time_to_stop <= rim_gap(r) - CFG.stop_distance_m + 1e-9
    # a stale-ish reading (0.2 s old, still within the timeout) allows less
    older = layer({'center': r}, age=0.2).filter(0.3, 0.0, NOW)
    assert older.v < d.v
    # a slow command that already stops in time is left alone
    assert layer({'center': r}).filter(0.05, 0.0, NOW).v == 0.05
    # far away: full speed
    assert layer({'center': 1.0}).filter(0.3, 0.0, NOW).v == 0.3


def test_side_sonar_obstacle_and_too_close_readings():
    # an object at the minimum range of the left sonar: forward refused
    d = layer({'left': 0.02}).filter(0.2, 0.0, NOW)
    assert d.v == 0.0 and d.reasons == ('obstacle:left',)
    # REP-117 -inf (closer than min range) and a NaN reading count as an object at min range
    for bad in (-math.inf, math.nan, 0.0):
        assert layer({'right': bad}).filter(0.2, 0.0, NOW).v == 0.0
    # driving past a wall 5 cm to the side (the left cone's edge meets it at 0.145 m) is
    # not refused, barely slowed (the echo might have come from the cone's front edge)
    assert layer({'left': 0.145}).filter(0.3, 0.0, NOW).v > 0.9 * 0.3
    assert layer({'left': 0.25}).filter(0.3, 0.0, NOW).v == 0.3


def test_turning_and_backing_away_from_an_obstacle_are_allowed():
    s = layer({'center': 0.02})
    d = s.filter(0.0, 1.0, NOW)                  # turn on the spot
    assert (d.v, d.omega) == (0.0, 1.0)
    d = s.filter(-0.08, 0.0, NOW)                # back away
    assert (d.v, d.omega) == (-0.08, 0.0)
    d = s.filter(0.2, -0.7, NOW)                 # an arc into it: the turn survives
    assert d.v == 0.0 and d.omega == -0.7
    d = s.filter(-0.3, 0.0, NOW)                 # blind reverse is capped
    assert d.v == -CFG.max_reverse_m_s and 'reverse_limit' in d.reasons


@pytest.mark.parametrize('reading', [math.inf, 0.09, math.nan])
def test_stops_for_a_drop_and_allows_backing_or_turning_away(reading):
    s = layer(cliff={'left': reading})
    d = s.filter(0.2, 0.0, NOW)
    assert d.v == 0.0 and d.omega == 0.0 and 'drop:left' in d.reasons
    # turning clockwise would swing the left sensor (and wheel) forward over the drop
    d = s.filter(0.0, -1.0, NOW)
    assert d.omega == 0.0
    # counter-clockwise swings it back: allowed; so is backing away
    assert s.filter(0.0, 1.0, NOW).omega == 1.0
    assert s.filter(-0.1, 0.0, NOW).v == -0.1
    # backing while turning clockwise: only as much turn as keeps the sensor moving back
    d = s.filter(-0.05, -2.0, NOW)
    left = CFG.cliffs['left']
    assert d.v == -0.05 and d.v - d.omega * left.y <= 1e-12 and d.omega < 0.0
    # fast reverse with a hard clockwise turn: capped, and the turn still keeps it back
    d = s.filter(-0.3, -5.0, NOW)
    assert d.v == -CFG.max_reverse_m_s and d.v - d.omega * left.y <= 1e-12
    # both sensors over a drop (a stair edge straight ahead): only backing
    both = layer(cliff={'left': reading, 'right': reading})
    for v, w in ((0.0, 1.0), (0.0, -1.0), (0.1, 0.0)):
        d = both.filter(v, w, NOW)
        assert d.v == 0.0 and d.omega == 0.0
    d = both.filter(-0.1, 0.0, NOW)
    assert d.v == -0.1 and d.omega == 0.0


def test_floor_within_the_threshold_is_not_a_drop():
    for floor in (0.02, 0.03, 0.05, -math.inf):
        assert layer(cliff={'left': floor, 'right': floor}).filter(0.2, 0.1, NOW).reasons == ()


def test_stale_or_missing_sensors_stop_everything():
    assert layer(age=0.4).filter(0.2, 0.3, NOW).reasons == ()
    d = layer(age=0.6).filter(0.2, 0.3, NOW)
    assert d.stopped and all(r.startswith('stale:') for r in d.reasons) and len(d.reasons) == 5
    # one silent stream is enough
    s = layer()
    s.update_cliff('right', FLOOR, NOW - 2.0)
    d = s.filter(-0.1, 1.0, NOW)
    assert d.stopped and d.reasons == ('stale:cliff/right',)
    # a stream never heard from
    s = SafetyLayer()
    for name in ('left', 'center', 'right'):
        s.update_sonar(name, 1.0, NOW)
    s.update_cliff('left', FLOOR, NOW)
    d = s.filter(0.1, 0.0, NOW)
    assert d.stopped and d.reasons == ('stale:cliff/right',)
    # a stamp far in the future (a clock jump) is not trusted either
    assert layer(age=-5.0).filter(0.1, 0.0, NOW).stopped


@pytest.mark.parametrize('v,w', [(math.nan, 0.0), (0.1, math.nan), (math.inf, 0.0),
                                 (0.0, -math.inf), ('fast', 0.0), (None, 0.0)])
def test_nan_or_inf_command_is_a_stop(v, w):
    d = layer().filter(v, w, NOW)
    assert d == SafetyDecision(0.0, 0.0, ('invalid_command',))
    assert layer().filter(0.1, 0.0, math.nan).stopped


def test_limit_command_pure_function_and_speed_limit():
    ranges = {'left': math.inf, 'center': 0.3, 'right': math.inf}
    ages = {k: 0.0 for k in ranges}
    cliffs = {'left': FLOOR, 'right': FLOOR}
    cliff_ages = {'left': 0.0, 'right': 0.0}
    d = limit_command(0.3, 0.0, ranges, ages, cliffs, cliff_ages)
    limit = sonar_speed_limit(CFG.sonars['center'], 0.3, 0.0, CFG)
    assert d.v == pytest.approx(min(0.3, limit))
    assert sonar_speed_limit(CFG.sonars['center'], math.inf, 0.0, CFG) == math.inf
    assert sonar_speed_limit(CFG.sonars['center'], 4.5, 0.0, CFG) == math.inf
    # a sonar looking backward never limits forward motion
    rear = SonarMount(-0.15, 0.0, math.pi)
    assert sonar_speed_limit(rear, 0.02, 0.0, CFG) == math.inf
    with pytest.raises(PlanningConfigError):
        SafetyConfig(stop_distance_m=0.005)
    with pytest.raises(PlanningConfigError):
        SafetyConfig(sensor_timeout_s=0.0)
    with pytest.raises(PlanningConfigError):
        layer().update_sonar('rear', 1.0, NOW)


def drive_at_wall(delay_cycles, v_request=0.3, wall_x=1.0):
    """Drive at a wall with the layer in the loop: the centre sonar reads the wall every
    cycle (20 Hz), the decision acts ``delay_cycles`` after the cycle that made it,
    through the motors' 0.1 s lag. Returns the rim's closest gap to the wall."""
    x, v = 0.0, 0.0
    s = SafetyLayer()
    a = 1.0 - math.exp(-0.005 / 0.1)
    t = 0.0
    pending = [0.0] * (delay_cycles + 1)
    closest = math.inf
    for _ in range(400):                            # 20 s
        reading = wall_x - (x + CFG.sonars['center'].x)
        for name in ('left', 'center', 'right'):
            s.update_sonar(name, reading if name == 'center' else math.inf, t)
        for name in ('left', 'right'):
            s.update_cliff(name, FLOOR, t)
        t += 0.05
        decision = s.filter(v_request, 0.0, t)     # the reading is one cycle old
        cmd = pending[0]
        for _ in range(10):
            v += (cmd - v) * a
            x += v * 0.005
            closest = min(closest, wall_x - (x + CFG.robot_radius_m))
        pending = pending[1:] + [decision.v]
    return closest


@pytest.mark.parametrize('delay_cycles', [0, 1])
def test_robot_stops_at_least_1_cm_before_a_wall_in_closed_loop(delay_cycles):
    """Full speed at a wall: the rim comes to rest >= 1 cm short (seed requirement), also
    with an extra cycle of delay, and not absurdly far."""
    gap = drive_at_wall(delay_cycles)
    assert 0.01 <= gap <= 0.03


def room(cells=60):
    occ = np.zeros((cells, cells), dtype=np.int8)
    occ[:, -3:] = OCCUPIED                           # a wall at x = 2.85 m
    return inflate(occ, GridGeometry(0.05))


def test_predictive_footprint_check():
    cs = room()
    wall = 2.85
    # far from the wall: free for the whole second
    assert predict_footprint_collision((1.0, 1.5, 0.0), 0.3, 0.0, cs) == 1.0
    # contact (disc + 2 cm) about 0.5 s ahead: a reduced speed
    x = wall - CFG.robot_radius_m - 0.02 - 0.3 * 0.5
    t = time_to_collision((x, 1.5, 0.0), 0.3, 0.0, cs)
    assert 0.4 <= t <= 0.6
    scale = predict_footprint_collision((x, 1.5, 0.0), 0.3, 0.0, cs)
    assert 0.0 < scale < 1.0
    # contact within 0.25 s: stop
    x = wall - CFG.robot_radius_m - 0.02 - 0.3 * 0.15
    assert predict_footprint_collision((x, 1.5, 0.0), 0.3, 0.0, cs) == 0.0
    # the same spot, driving away or along the wall, or turning: free
    assert predict_footprint_collision((x, 1.5, math.pi), 0.3, 0.0, cs) == 1.0
    assert predict_footprint_collision((x, 1.5, math.pi / 2), 0.3, 0.0, cs) == 1.0
    assert predict_footprint_collision((x, 1.5, 0.0), 0.0, 1.0, cs) == 1.0
    # an arc that curves away from the wall in time stays free; one into it does not
    x = wall - CFG.robot_radius_m - 0.25
    assert predict_footprint_collision((x, 1.5, 0.0), 0.3, 2.0, cs) == 1.0
    assert predict_footprint_collision((x, 1.5, 0.0), 0.3, 0.0, cs) < 1.0
    # already too close but backing out: allowed
    x = wall - CFG.robot_radius_m - 0.005
    assert predict_footprint_collision((x, 1.5, 0.0), -0.1, 0.0, cs) == 1.0
    assert predict_footprint_collision((x, 1.5, 0.0), 0.1, 0.0, cs) == 0.0
    # off the map: nothing known there
    assert predict_footprint_collision((-5.0, -5.0, 0.0), 0.3, 0.0, cs) == 1.0
    # NaN pose or speed: no motion is safe to predict
    assert predict_footprint_collision((x, math.nan, 0.0), 0.1, 0.0, cs) == 0.0
    with pytest.raises(PlanningConfigError):
        predict_footprint_collision((1.0, 1.0, 0.0), 0.1, 0.0, cs, min_time_s=2.0)
    with pytest.raises(PlanningConfigError):
        time_to_collision((1.0, 1.0, 0.0), 0.1, 0.0, np.zeros((3, 3)))


def test_running_along_a_wall_inside_the_margin_is_not_a_collision():
    from robovac_planning.safety import time_to_collision
    res = 0.05
    occ = np.zeros((80, 60), np.int8)
    occ[:, 40:] = OCCUPIED                         # wall face at x = 2.0
    cspace = inflate(occ, GridGeometry(res, 0.0, -2.0))
    x = 2.0 - 0.165 - 0.01                          # rim 1 cm from the face
    assert time_to_collision((x, -1.0, math.pi / 2), 0.3, 0.0, cspace) == math.inf
    assert time_to_collision((x, -1.0, math.pi / 2 - 0.3), 0.3, 0.0, cspace) < 1.0
    assert time_to_collision((x, -1.0, math.pi / 2 + 0.3), 0.3, 0.0, cspace) == math.inf


# --- echo memory ------------------------------------------------------------------------

def feed(s, t, pose, **sonar):
    """Every stream of SafetyLayer ``s`` reports at t (sonars inf unless given), after
    the pose of that stamp (x, y, theta in odom)."""
    s.update_pose(*pose, t)
    for name in ('left', 'center', 'right'):
        s.update_sonar(name, sonar.get(name, math.inf), t)
    for name in ('left', 'right'):
        s.update_cliff(name, FLOOR, t)


def seen_on_the_right(config=CFG):
    """The right sonar sees something 0.10 m off twice, from the origin facing +x:
    about 0.25 m from the centre at -40 degrees."""
    s = SafetyLayer(config)
    feed(s, 0.0, (0.0, 0.0, 0.0), right=0.10)
    feed(s, 0.05, (0.0, 0.0, 0.0), right=0.10)
    return s


def test_an_echo_left_behind_in_a_blind_wedge_still_limits_the_speed():
    """Rounding a box's corner: the robot turns right 20 degrees, so what the right sonar
    saw lies between the right and centre cones, and no sonar sees it now. The memory
    slows the approach and stops it short of the rim; without it the command passes."""
    s = seen_on_the_right()
    feed(s, 0.5, (0.0, 0.0, -0.35))
    d = s.filter(0.3, 0.0, 0.5)
    assert 0.05 < d.v < 0.3 and d.reasons == ('obstacle:memory',)
    # it stays where it was seen while the robot drives at it
    feed(s, 0.8, (0.08 * math.cos(-0.35), 0.08 * math.sin(-0.35), -0.35))
    assert s.filter(0.3, 0.0, 0.8).v == 0.0
    # turning and backing away stay allowed
    assert s.filter(0.0, 1.0, 0.8).omega == 1.0
    assert s.filter(-0.05, 0.0, 0.8).v == -0.05
    # off: only what the sonars see now counts
    off = seen_on_the_right(SafetyConfig(echo_memory_s=0.0))
    feed(off, 0.5, (0.0, 0.0, -0.35))
    assert off.filter(0.3, 0.0, 0.5).v == 0.3


def test_a_lone_outlier_is_not_remembered():
    """One random short reading, never repeated, does not hold the robot once it has
    turned away, and is gone after echo_memory_confirm_s."""
    s = SafetyLayer()
    feed(s, 0.0, (0.0, 0.0, 0.0), right=0.10)
    feed(s, 0.05, (0.0, 0.0, 0.0), right=3.0, center=3.0)    # it was not there? no: it
    feed(s, 0.3, (0.0, 0.0, -0.35))                           # was carved or unconfirmed
    assert s.filter(0.3, 0.0, 0.3).v == 0.3
    s = SafetyLayer()
    feed(s, 0.0, (0.0, 0.0, 0.0), right=0.10)
    feed(s, 0.3, (0.0, 0.0, -0.35))
    assert s.filter(0.3, 0.0, 0.3).v == 0.3 and len(s.memory) > 0
    feed(s, 1.0, (0.0, 0.0, -0.35), left=0.4)
    per_echo = len(seen_on_the_right().memory) // 2
    assert s.filter(0.3, 0.0, 1.0).v == 0.3 and len(s.memory) == per_echo  # the new one


def test_a_farther_echo_through_a_remembered_point_drops_it_a_missing_echo_does_not():
    s = seen_on_the_right()
    feed(s, 0.1, (0.0, 0.0, 0.0))                 # no echo: proves nothing
    feed(s, 0.5, (0.0, 0.0, -0.35))
    assert s.filter(0.3, 0.0, 0.5).v < 0.3
    s = seen_on_the_right()
    feed(s, 0.1, (0.0, 0.0, 0.0), right=1.0)      # the right sonar sees past it
    feed(s, 0.5, (0.0, 0.0, -0.35))
    assert s.filter(0.3, 0.0, 0.5).v == 0.3


def test_remembered_echoes_expire_and_far_echoes_are_not_kept():
    s = seen_on_the_right()
    t = 0.05 + CFG.echo_memory_s + 0.1
    feed(s, t, (0.0, 0.0, -0.35))
    assert s.filter(0.3, 0.0, t).v == 0.3 and len(s.memory) == 0
    s = SafetyLayer()
    far = CFG.echo_memory_range_m + 0.05
    feed(s, 0.0, (0.0, 0.0, 0.0), right=far)
    feed(s, 0.05, (0.0, 0.0, 0.0), right=far)
    assert len(s.memory) == 0


def test_a_reading_waits_for_the_pose_of_its_stamp():
    """A sonar message that arrives before the pose of its stamp is placed at that pose,
    not at the older one: turning at 2 rad/s, 50 ms moves it 2.5 cm."""
    s = SafetyLayer()
    s.update_pose(0.0, 0.0, 0.0, 0.0)
    s.update_sonar('right', 0.10, 0.05)           # the robot has turned on by then
    s.update_pose(0.0, 0.0, -0.1, 0.05)
    s.update_pose(0.0, 0.0, -0.1, 0.10)
    s.update_sonar('right', 0.10, 0.10)           # the next one, placed at once
    pts = s.memory.points_in_base(0.10)
    n = len(pts) // 2
    assert n > 0 and np.allclose(pts[:n], pts[n:])


def test_bad_poses_and_readings_leave_the_memory_alone():
    s = seen_on_the_right()
    n = len(s.memory)
    s.update_pose(math.nan, 0.0, 0.0, 0.1)
    s.update_pose(0.0, 0.0, 0.0, math.inf)
    for bad in (math.nan, -math.inf, 'x'):
        s.update_sonar('right', bad, 0.1)
    s.update_sonar('right', 0.1, math.nan)
    assert len(s.memory) >= n
    assert s.filter(0.3, 0.0, 0.1).stopped or s.filter(0.3, 0.0, 0.1).v < 0.3


@pytest.mark.parametrize('field,value', [
    ('echo_memory_s', -1.0), ('echo_memory_s', math.nan), ('echo_memory_range_m', 0.0),
    ('echo_memory_cone_fraction', 1.5), ('echo_memory_carve_m', -0.01),
    ('echo_memory_confirm_m', 0.0), ('echo_memory_confirm_s', math.inf),
    ('echo_memory_max_points', 0), ('echo_memory_max_points', 2.5)])
def test_echo_memory_parameters_are_validated_by_name(field, value):
    with pytest.raises(PlanningConfigError, match=field):
        SafetyConfig(**{field: value})


def test_the_nearest_echo_reads_the_ranges_as_the_speed_limit_does():
    """nearest_echo_m: the nearest point of a fresh reading's arc less the radius; a
    reading closer than min range (-inf, REP-117) or broken (NaN) is an object at min
    range, +inf no echo, and a stale reading nothing."""
    config = SafetyConfig(echo_memory_s=0.0)
    layer = SafetyLayer(config)
    assert layer.nearest_echo_m(1.0) == math.inf
    layer.update_sonar('center', math.inf, 1.0)
    assert layer.nearest_echo_m(1.0) == math.inf
    centre = config.sonars['center']

    def rim_gap(r):                                 # the arc's ends lie nearest the centre
        half = centre.field_of_view / 2.0
        return math.hypot(centre.x + r * math.cos(half), r * math.sin(half)) \
            - config.robot_radius_m

    layer.update_sonar('center', 0.10, 1.0)
    assert layer.nearest_echo_m(1.0) == pytest.approx(rim_gap(0.10))
    for broken in (-math.inf, math.nan):
        layer.update_sonar('center', broken, 1.0)
        assert layer.nearest_echo_m(1.0) == pytest.approx(rim_gap(centre.min_range))
    assert layer.nearest_echo_m(1.0 + 2 * config.sensor_timeout_s) == math.inf
