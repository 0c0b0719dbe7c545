"""crossing.py, the controller's part of a narrow crossing: the jambs' corners fitted
to the side sonars' ranges, the line-up vertex of a straightened path, and the fix
that takes the estimate's lateral drift out near the throat."""
from __future__ import annotations

import math

import numpy as np
import pytest
from robovac_planning.config_space import OCCUPIED, GridGeometry, PlanningConfigError, inflate
from robovac_planning.crossing import (
    CrossingConfig,
    JambFix,
    axis_frame,
    corner_fix,
    first_throat,
    line_up,
)
from robovac_planning.path_smoothing import Throat, straight_through_throats
from jamb_sonar import side_sonar_ranges
from robovac_planning.safety import SafetyConfig

SONARS = SafetyConfig().sonars
LEFT, RIGHT = SONARS['left'], SONARS['right']


def approach(true_start, drift, steps=21, step_m=0.02, heading=0.0):
    """Readings (name, range, estimate pose) driving +x from true_start, the estimate
    ``drift`` (m, +y) off the truth."""
    x, y = true_start
    readings = []
    for k in range(steps):
        truth = (x + k * step_m, y, heading)
        est = (truth[0], truth[1] + drift, heading)
        for name, r in side_sonar_ranges(truth, SONARS).items():
            readings.append((name, r, est))
    return readings


THROAT = Throat((2.0, 1.5), (1.0, 0.0), 0.20, (0, 0))


@pytest.mark.parametrize('drift', [-0.06, -0.03, 0.0, 0.02, 0.05])
@pytest.mark.parametrize('heading', [-0.05, 0.0, 0.05])
def test_corner_fix_finds_the_estimates_lateral_drift(drift, heading):
    """A straight approach from 0.5 m out: the left sonar sees the left jamb's corner
    over part of it, the right sonar the right one's over another; the fit puts the
    corners where the ranges say, which is the drift's size off the map's."""
    readings = approach((1.45, 1.50 - drift), drift, heading=heading)
    fit = corner_fix(readings, THROAT, SONARS)
    assert fit is not None
    face, across, used, rms, across_std = fit
    assert across == pytest.approx(drift, abs=2e-3)
    assert face == pytest.approx(-0.05, abs=2e-3)
    assert used >= 5 and rms < 1e-3 and across_std < 0.005


def test_corner_fix_needs_both_jambs_and_drops_stray_echoes():
    readings = approach((1.45, 1.46), 0.04)
    only_left = [r for r in readings if r[0] == 'left']
    assert corner_fix(only_left, THROAT, SONARS) is None
    assert corner_fix([], THROAT, SONARS) is None
    # two stray echoes (a person's leg, crosstalk) among the corners' ranges
    stray = list(readings)
    finite = [k for k, r in enumerate(stray) if math.isfinite(r[1])]
    for k in finite[2:4]:
        stray[k] = (stray[k][0], stray[k][1] - 0.06, stray[k][2])
    fit = corner_fix(stray, THROAT, SONARS)
    assert fit is not None and fit[1] == pytest.approx(0.04, abs=3e-3)


def _gap_world():
    """A 4 x 3 m map at 5 cm: a wall at x 1.95 .. 2.05 with a 0.40 m gap at y 1.30 .. 1.70."""
    occ = np.zeros((60, 80), dtype=np.int8)
    occ[:, 39:41] = OCCUPIED
    occ[26:34, 39:41] = 0
    geo = GridGeometry(0.05, 0.0, 0.0)
    return occ, geo, inflate(occ, geo)


def straightened(path):
    occ, geo, cs = _gap_world()
    return straight_through_throats(np.array(path), cs.cost, occ >= OCCUPIED, geo,
                                    cs.config.inflation_radius_m, lead_m=(0.35, 0.2)), cs


LINE_UP_RAD = 0.05


def lined_up(path, throat, pose):
    return line_up(path, throat, pose, CrossingConfig(), LINE_UP_RAD)


def test_the_straightened_path_has_a_line_up_vertex_on_the_axis():
    path, cs = straightened([[1.0, 0.9], [3.0, 2.1]])
    throat = first_throat(path, cs)
    assert throat.centre == pytest.approx((2.0, 1.5), abs=1e-9)
    assert throat.axis == pytest.approx((1.0, 0.0), abs=1e-9)
    assert throat.half_width_m == pytest.approx(0.20, abs=1e-9)
    assert throat.thickness_m == pytest.approx(0.10, abs=1e-9)
    new, i = lined_up(path, throat, (1.0, 0.9, 0.5))
    assert np.array_equal(new[:i + 1], path[:3]) and tuple(new[i]) == pytest.approx((1.65, 1.5))
    # on along the axis to the middle every 0.1 m, then the plan's own way on
    assert new[i:i + 5] == pytest.approx(np.array([[1.65 + 0.1 * k, 1.5] for k in range(4)]
                                                  + [[2.0, 1.5]]))
    assert np.array_equal(new[i + 5:], path[3:])
    # a replan 0.54 m out, off the axis, is joined straight to the same vertex
    near, _ = straightened([[1.5, 1.3], [3.0, 2.1]])
    assert tuple(near[1]) == pytest.approx((1.65, 1.5), abs=0.01)
    assert lined_up(near, first_throat(near, cs), (1.5, 1.3, 0.9))[1] == 1
    # the way back has its own, on the other side
    back, _ = straightened([[3.0, 2.1], [1.0, 0.9]])
    t_back = first_throat(back, cs)
    assert t_back.axis == pytest.approx((-1.0, 0.0), abs=1e-9)
    new, i = lined_up(back, t_back, (3.0, 2.1, 3.5))
    assert tuple(new[i]) == pytest.approx((2.35, 1.5))


def test_a_robot_past_the_vertex_lines_up_just_ahead_of_itself():
    """A replan made 0.26 m before the middle, 4 cm beside the axis (the path's axis run
    starts behind the robot): the path is cut to a line-up point 3 cm ahead, on the
    axis, and runs on along it."""
    path, cs = straightened([[1.0, 0.9], [3.0, 2.1]])
    throat = first_throat(path, cs)
    pose = (1.74, 1.46, 0.3)
    new, i = lined_up(np.vstack([[1.74, 1.46], path[2:]]), throat, pose)
    assert i == 1 and tuple(new[1]) == pytest.approx((1.77, 1.5))
    assert tuple(new[0]) == (1.74, 1.46)
    assert np.all(np.diff(new[1:, 0]) > 0)          # on along the axis, nothing behind
    # on the axis and facing along it already: nothing to do; too near: nothing either
    assert lined_up(np.vstack([[1.74, 1.5], path[2:]]), throat, (1.74, 1.5, 0.01)) is None
    assert lined_up(np.vstack([[1.88, 1.46], path[2:]]), throat, (1.88, 1.46, 0.3)) is None


def test_with_the_jambs_unmeasured_a_robot_past_the_vertex_goes_back_out_along_the_axis():
    """The replans of the test above, the jambs not yet ranged (``measure``): the robot
    goes back to approach_max_m (0.45 m) before the middle, on the axis, from beside
    it and from on it facing along it alike, and comes in from there every
    AXIS_STEP_M; too near the middle it still gets nothing."""
    path, cs = straightened([[1.0, 0.9], [3.0, 2.1]])
    throat = first_throat(path, cs)
    for start, heading in (((1.74, 1.46), 0.3), ((1.74, 1.5), 0.01)):
        new, i = line_up(np.vstack([start, path[2:]]), throat, (*start, heading),
                         CrossingConfig(), LINE_UP_RAD, measure=True)
        assert i == 1 and tuple(new[0]) == start
        assert new[1:7] == pytest.approx(np.array([[1.55 + 0.1 * k, 1.5] for k in range(5)]
                                                  + [[2.0, 1.5]]))
    assert line_up(np.vstack([[1.88, 1.46], path[2:]]), throat, (1.88, 1.46, 0.3),
                   CrossingConfig(), LINE_UP_RAD, measure=True) is None


def test_the_jambs_need_measuring_until_ranged_or_the_robot_was_sent_back_once():
    fix = JambFix(CrossingConfig(), LEFT, RIGHT, min_half_width_m=0.165)
    assert not fix.needs_measuring                      # no throat
    fix.set_throat(Throat((3.0, 1.5), (1.0, 0.0), 0.20, (0, 0)))
    assert fix.needs_measuring
    fix.sent_back = True
    assert not fix.needs_measuring
    fix.set_throat(Throat((3.01, 1.5), (1.0, 0.0), 0.20, (0, 0)))   # the same, replanned
    assert not fix.needs_measuring
    fix.set_throat(THROAT)                                          # another
    assert fix.needs_measuring
    for name, r, est in approach((1.45, 1.5), 0.0):
        fix.add_range(name, r, 0.0, est)
    assert not fix.needs_measuring                      # ranged on the way in
    fix.set_throat(Throat((2.0, 1.5), (1.0, 0.0), 0.15, (0, 0)))    # narrower than the robot
    assert not fix.needs_measuring                      # no fit there: nothing to measure


def test_no_line_up_vertex_without_a_straight_approach():
    _, cs = straightened([[1.0, 0.9], [3.0, 2.1]])
    oblique = np.array([[1.0, 0.9], [3.0, 2.1]])      # as the string pulled it
    throat = first_throat(oblique, cs)
    assert throat is not None and lined_up(oblique, throat, (1.0, 0.9, 0.5)) is None
    # a start already in the throat: nothing left to line up on
    near = np.array([[1.9, 1.5], [2.35, 1.5], [3.0, 2.1]])
    assert lined_up(near, first_throat(near, cs), (1.9, 1.5, 0.0)) is None


def test_a_robot_past_the_vertex_beside_the_axis_goes_back_to_it():
    """A robot 0.15 m beside the axis and past the line-up vertex (left beside the
    mouth by a look) stops and turns at the vertex itself: the path from the robot to
    the axis is not cut at the look-ahead."""
    path, cs = straightened([[1.0, 0.9], [3.0, 2.1]])
    throat = first_throat(path, cs)
    new, i = lined_up(np.vstack([[1.72, 1.35], path[2:]]), throat, (1.72, 1.35, 1.5))
    assert i == 1 and tuple(new[0]) == (1.72, 1.35)
    assert tuple(new[1]) == pytest.approx((1.65, 1.5))
    assert new[1:6] == pytest.approx(np.array([[1.65 + 0.1 * k, 1.5] for k in range(4)]
                                              + [[2.0, 1.5]]))
    # 0.11 m beside the axis, 0.28 m out (bench-motion's contact): the same
    new, i = lined_up(np.vstack([[1.72, 1.39], path[2:]]), throat, (1.72, 1.39, 0.8))
    assert i == 1 and tuple(new[1]) == pytest.approx((1.65, 1.5))
    # farther beside it than BACK_MAX_M it is not at the mouth: it follows the path to
    # the run's start and lines up there (here the path goes there straight)
    new, i = lined_up(np.vstack([[1.72, 1.25], path[2:]]), throat, (1.72, 1.25, 1.5))
    assert i == 1 and tuple(new[1]) == pytest.approx((1.65, 1.5))


def test_a_robot_coming_down_beside_the_wall_lines_up_where_the_path_turns_onto_the_axis():
    """A bench-motion path came down beside the inner wall, 0.32 m from its face, and
    turned onto the passage's axis where its straight run began, 0.36 m out. The
    robot, 1.8 m beside the axis but as far out along it as the run's start, counted
    as past the line-up point and 'not at the mouth', so got no line-up: it cut onto
    the axis 8 cm beside it at 0.3 rad, and crossed with 9 mm of rim to spare. It
    lines up where the path turns, after following the path there; the path's points
    along the wall, as far out as that point, are all kept."""
    throat = Throat((2.0, 1.5), (1.0, 0.0), 0.20, (0, 0))
    path = np.array([[1.64, 3.3], [1.645, 2.4], [1.638, 1.9], [1.64, 1.5], [1.75, 1.5],
                     [2.0, 1.5], [2.35, 1.5], [3.0, 1.2]])
    new, i = lined_up(path, throat, (1.64, 3.3, -1.57))
    assert i == 3 and tuple(new[i]) == pytest.approx((1.64, 1.5))
    assert np.array_equal(new[:3], path[:3])
    assert new[i:i + 5] == pytest.approx(np.array([[1.64 + 0.1 * k, 1.5] for k in range(4)]
                                                  + [[2.0, 1.5]]))
    # the same from the path's second point, and from 0.15 m beside the run's start it
    # goes straight back to it as before
    assert lined_up(path[1:], throat, (1.645, 2.4, -1.57))[1] == 2
    new, i = lined_up(np.vstack([[1.66, 1.65], path[3:]]), throat, (1.66, 1.65, -1.57))
    assert i == 1 and tuple(new[1]) == pytest.approx((1.64, 1.5))


def test_the_fix_takes_the_estimates_lateral_drift_out_near_the_throat():
    fix = JambFix(CrossingConfig(), LEFT, RIGHT)
    fix.set_throat(THROAT)
    assert fix.fix((1.70, 1.55, 0.0)) == 0.0            # nothing measured yet
    for name, r, est in approach((1.45, 1.45), 0.05):
        fix.add_range(name, r, 0.0, est)
    assert fix.fits > 0
    assert fix.fix((1.70, 1.55, 0.0)) == pytest.approx(0.05, abs=2e-3)
    corrected = fix.corrected((1.72, 1.55, 0.0))
    assert corrected == pytest.approx((1.72, 1.50, 0.0), abs=2e-3)
    # not applied away from the throat, nor far across it
    assert fix.fix((1.2, 1.55, 0.0)) == 0.0 and fix.fix((2.5, 1.55, 0.0)) == 0.0
    assert fix.fix((1.7, 1.75, 0.0)) == 0.0
    # a replan with the same throat keeps the measurement; another throat drops it, and
    # so does leaving the throat's surroundings
    kept = JambFix(CrossingConfig(), LEFT, RIGHT)
    kept.set_throat(THROAT)
    for name, r, est in approach((1.45, 1.45), 0.05):
        kept.add_range(name, r, 0.0, est)
    assert kept.corrected((1.2, 1.55, 0.0)) == (1.2, 1.55, 0.0)
    assert kept.fix((1.70, 1.55, 0.0)) == 0.0
    fix.set_throat(Throat((2.01, 1.5), (1.0, 0.01), 0.19, (3, 5)))
    assert fix.fix((1.70, 1.55, 0.0)) != 0.0
    fix.set_throat(Throat((2.0, 3.5), (1.0, 0.0), 0.20, (0, 0)))
    assert fix.fix((1.70, 3.55, 0.0)) == 0.0


def test_the_fix_needs_ranges_from_a_moving_robot_on_a_throat_as_wide_as_it():
    """Ranges from one place (the robot stopped to look, a probe) leave the half width to
    the map, whose error then goes into the shift: bench-motion replays with the map's
    throat had fits 4-8 cm off there. So one place gives no fit however long the robot
    stands; nor does a throat the map makes narrower than the robot."""
    fix = JambFix(CrossingConfig(), LEFT, RIGHT, 0.165)
    fix.set_throat(THROAT)
    standing = approach((1.62, 1.45), 0.05, steps=1) * 30
    for name, r, est in standing:
        fix.add_range(name, r, 0.0, est)
    assert fix.fits == 0 and fix.fix((1.62, 1.5, 0.0)) == 0.0
    # without the rule the same ranges give a fit, unless the shift's standard error
    # is tested too (test_a_fit_whose_shift_only_the_maps_half_width_decides_is_no_fix)
    import robovac_planning.crossing as crossing_module
    span, place = crossing_module.MIN_SPAN_M, crossing_module.SAME_PLACE_M
    fits = {}
    try:
        crossing_module.MIN_SPAN_M = crossing_module.SAME_PLACE_M = 0.0
        for std in (1.0, CrossingConfig().max_shift_std_m):
            free = JambFix(CrossingConfig(max_shift_std_m=std), LEFT, RIGHT)
            free.set_throat(THROAT)
            for name, r, est in standing:
                free.add_range(name, r, 0.0, est)
            fits[std] = free.fits
    finally:
        crossing_module.MIN_SPAN_M, crossing_module.SAME_PLACE_M = span, place
    assert fits[1.0] > 0 and fits[CrossingConfig().max_shift_std_m] == 0
    # driving on from there, it measures
    for name, r, est in approach((1.45, 1.45), 0.05):
        fix.add_range(name, r, 0.0, est)
    assert fix.fix((1.70, 1.55, 0.0)) == pytest.approx(0.05, abs=2e-3)
    # the map's gap narrower than the robot (0.15 m half width, the robot 0.165 m)
    narrow = JambFix(CrossingConfig(), LEFT, RIGHT, 0.165)
    narrow.set_throat(Throat((2.0, 1.5), (1.0, 0.0), 0.15, (0, 0)))
    for name, r, est in approach((1.45, 1.45), 0.05):
        narrow.add_range(name, r, 0.0, est)
    assert narrow.fits == 0 and narrow.fix((1.70, 1.55, 0.0)) == 0.0


def test_a_fit_whose_shift_only_the_maps_half_width_decides_is_no_fix():
    """The first ranges of an approach, 0.38-0.30 m out, see mostly the wall's front
    face: the fit's shift then rests on the half width the map gives. A bench-motion
    probe's map had the 0.43 m passage at 0.35 m, and the fix from such ranges, 6-7 cm
    off, steered the robot to 4 mm from the jamb; later fits started from it and kept it.
    Here the map's gap (half width 0.175, middle y 1.5) is narrowed 2.5 cm on one side
    and 5.5 cm on the other, so the true middle is 1.5 cm to the left: a fit with the
    shift's standard error above max_shift_std_m is not taken, and the nearer ranges
    then fix it within a millimetre."""
    mapped = Throat((2.0, 1.5), (1.0, 0.0), 0.175, (0, 0))

    def drive(config, to_x):
        fix = JambFix(config, LEFT, RIGHT, 0.165)
        fix.set_throat(mapped)
        for k in range(int(round((to_x - 1.62) / 0.025)) + 1):
            pose = (1.62 + 0.025 * k, 1.5, 0.0)
            for name, r in side_sonar_ranges(pose, SONARS, y_left=1.73, y_right=1.30).items():
                fix.add_range(name, r, 0.0, pose)
        return fix

    far = drive(CrossingConfig(), 1.70)
    readings = list(far._readings)
    first = next(f for f in (corner_fix(readings[:k], mapped, SONARS, 0.08)
                             for k in range(4, len(readings) + 1)) if f is not None)
    assert first[1] - 0.015 > 0.03 and first[4] > CrossingConfig().max_shift_std_m
    assert far.fix((1.70, 1.5, 0.0)) == 0.0
    near = drive(CrossingConfig(), 1.76)
    assert near.fix((1.76, 1.5, 0.0)) == pytest.approx(0.015, abs=1e-3)
    # without the test the far fit is taken, and the nearer ranges keep it
    for to_x in (1.70, 1.76):
        off = drive(CrossingConfig(max_shift_std_m=1.0), to_x).fix((to_x, 1.5, 0.0))
        assert off - 0.015 > 0.02


def test_the_fix_takes_ranges_only_on_a_straight_approach():
    for kwargs in ({'heading': 0.4}, {}):               # facing away; or ...
        fix = JambFix(CrossingConfig(), LEFT, RIGHT)
        fix.set_throat(THROAT)
        readings = approach((1.45, 1.45), 0.05, **kwargs)
        if not kwargs:                                  # ... inside the throat already
            readings = [(n, r, (p[0] + 0.45, p[1], p[2])) for n, r, p in readings]
        for name, r, est in readings:
            fix.add_range(name, r, 0.0, est)
        assert fix.fits == 0 and fix.fix((1.7, 1.5, 0.0)) == 0.0
    # a drift beyond max_fix_m is no drift: the fit refuses it
    fix = JambFix(CrossingConfig(), LEFT, RIGHT)
    fix.set_throat(THROAT)
    for name, r, est in approach((1.45, 1.38), 0.12):
        fix.add_range(name, r, 0.0, est)
    assert fix.fix((1.7, 1.5, 0.0)) == 0.0


def test_axis_frame_and_config_checks():
    along, across, psi = axis_frame(THROAT, 1.7, 1.55, 0.1)
    assert (along, across, psi) == pytest.approx((-0.3, 0.05, 0.1))
    back = Throat((2.0, 1.5), (-1.0, 0.0), 0.2, (0, 0))
    assert axis_frame(back, 2.3, 1.55, math.pi) == pytest.approx((-0.3, -0.05, 0.0))
    for bad in ({'approach_min_m': 0.5}, {'min_readings': 30}, {'window_readings': 0},
                {'max_fix_m': -1.0}, {'enabled': 1}, {'max_rms_m': math.nan},
                {'max_shift_std_m': 0.0}):
        with pytest.raises(PlanningConfigError):
            CrossingConfig(**bad)
