"""Position control (seed eqs 3.64-3.69): polar error, PID terms by hand, the taper, the
step response on a unicycle with the motors' lag, wind-up bounded by the integral
window, path following.

The unicycle: x' = v cos theta, y' = v sin theta, theta' = omega, with (v, omega)
following the command through the motors' first-order lag (0.1 s), integrated in 10
sub-steps per 50 ms control cycle.

Stated step response (goal 1 m straight ahead, default gains): goal reached (within
the 3 cm tolerance, command zero) within 4.5 s (measured 4.05 s), no overshoot beyond
1 cm (measured: it stops 1.3 cm short, never past the goal), speed never above K_c.
"""
import math

import numpy as np
import pytest
from robovac_planning.config_space import PlanningConfigError
from robovac_planning.pid import (
    Pid,
    PidGains,
    PositionControlConfig,
    PositionController,
    alignment,
    polar_error,
    taper,
    wrap_angle,
)

DT = 0.05
TAU = 0.1
CFG = PositionControlConfig()


def simulate(controller, pose=(0.0, 0.0, 0.0), seconds=15.0, hold=None, stop_when_reached=False):
    """Run the controller on the unicycle; ``hold`` = (t0, t1): the robot is held still
    (stuck), whatever it is told. Returns the log rows (t, x, y, theta, v_cmd, w_cmd,
    reached) as an array."""
    x, y, th = pose
    v = w = 0.0
    rows = []
    sub = 10
    a = 1.0 - math.exp(-DT / sub / TAU)
    t = 0.0
    while t < seconds - 1e-9:
        cmd = controller.update((x, y, th), DT)
        held = hold is not None and hold[0] <= t < hold[1]
        for _ in range(sub):
            v += (cmd.v - v) * a
            w += (cmd.omega - w) * a
            if held:
                v = w = 0.0
            th += w * DT / sub
            x += v * DT / sub * math.cos(th)
            y += v * DT / sub * math.sin(th)
        t += DT
        rows.append((t, x, y, th, cmd.v, cmd.omega, cmd.reached))
        if stop_when_reached and cmd.reached:
            break
    return np.array(rows)


def test_polar_error_eq_3_64_by_hand():
    e_r, e_th = polar_error((1.0, 1.0, 0.5), (4.0, 5.0))
    assert e_r == pytest.approx(5.0)
    assert e_th == pytest.approx(math.atan2(4.0, 3.0) - 0.5)
    # wrapped: a target just to the right of a robot facing almost -pi
    e_r, e_th = polar_error((0.0, 0.0, -3.0), (-1.0, 0.1))
    assert e_th == pytest.approx(wrap_angle(math.atan2(0.1, -1.0) + 3.0))
    assert -math.pi < e_th <= math.pi and abs(e_th) < 0.5
    with pytest.raises(PlanningConfigError):
        polar_error((0.0, math.nan, 0.0), (1.0, 1.0))


def test_taper_eq_3_69():
    k_c, k_a = 0.3, 0.2
    assert taper(k_a, k_c, k_a) == pytest.approx(k_c / 2)
    assert taper(0.0, k_c, k_a) == 0.0 and taper(-1.0, k_c, k_a) == 0.0
    us = np.linspace(0, 100, 1001)
    out = np.array([taper(u, k_c, k_a) for u in us])
    assert np.all(np.diff(out) > 0) and out.max() < k_c
    assert taper(1e-3, k_c, k_a) == pytest.approx(k_c / k_a * 1e-3, rel=1e-2)   # slope K_c/K_a


def test_pid_terms_by_hand_eqs_3_65_to_3_67():
    pid = Pid(PidGains(kp=2.0, ki=0.5, kd=0.1, integral_window_s=10.0))
    assert pid.update(1.0, 0.1) == pytest.approx(2.0 + 0.5 * 0.1 + 0.0)     # no rate yet
    u = pid.update(3.0, 0.1)
    assert pid.integral == pytest.approx(0.1 + 0.3)                          # eq 3.65
    assert u == pytest.approx(2.0 * 3.0 + 0.5 * 0.4 + 0.1 * (3.0 - 1.0) / 0.1)
    # an angular error crossing +-pi is a small change, not 2 pi
    ang = Pid(PidGains(kp=0.0, kd=1.0), angular=True)
    ang.update(math.pi - 0.01, 0.1)
    assert ang.update(-math.pi + 0.01, 0.1) == pytest.approx(0.02 / 0.1)
    with pytest.raises(PlanningConfigError):
        pid.update(math.inf, 0.1)
    with pytest.raises(PlanningConfigError):
        pid.update(1.0, 0.0)


def test_integral_window_bounds_the_sum():
    windowed = Pid(PidGains(kp=0.0, ki=1.0, integral_window_s=1.0))
    unbounded = Pid(PidGains(kp=0.0, ki=1.0, integral_window_s=math.inf))
    for _ in range(200):                             # 10 s of a constant error of 0.5
        windowed.update(0.5, DT)
        unbounded.update(0.5, DT)
    assert windowed.integral == pytest.approx(0.5 * 1.0)
    assert unbounded.integral == pytest.approx(0.5 * 10.0)
    for _ in range(20):                              # one window of zero error empties it
        windowed.update(0.0, DT)
    assert windowed.integral == pytest.approx(0.0, abs=1e-12)


def test_step_response_to_a_goal_1_m_ahead():
    pc = PositionController()
    pc.set_path([(1.0, 0.0)])
    log = simulate(pc, seconds=10.0)
    t, x, y, v_cmd, reached = log[:, 0], log[:, 1], log[:, 2], log[:, 4], log[:, 6]
    t_reached = t[np.argmax(reached > 0)]
    assert reached.any() and t_reached <= 4.5
    assert np.all(reached[np.argmax(reached > 0):] > 0)         # latched
    assert x.max() - 1.0 <= 0.01                                 # overshoot
    assert abs(x[-1] - 1.0) <= CFG.goal_tolerance_m and abs(y[-1]) < 1e-9
    assert v_cmd.max() <= CFG.speed_limit_m_s and v_cmd.min() >= 0.0
    assert v_cmd.max() > 0.8 * CFG.speed_limit_m_s               # it does hurry
    assert np.all(np.diff(x) >= -1e-12)                          # never backs up


def test_goal_behind_turns_on_the_spot_first():
    pc = PositionController()
    pc.set_path([(-1.0, 0.0)])
    log = simulate(pc, seconds=10.0, stop_when_reached=True)
    assert log[-1, 6] and math.hypot(log[-1, 1] + 1.0, log[-1, 2]) <= CFG.goal_tolerance_m
    first = log[:5]
    assert np.all(first[:, 4] < 0.05) and np.all(np.abs(first[:, 5]) > 1.0)
    # wheels' budget shared: |v| + |omega| l / 2 <= K_c at every step
    assert np.all(log[:, 4] + np.abs(log[:, 5]) * CFG.wheel_base_m / 2 <= CFG.speed_limit_m_s
                  + 1e-12)


def test_alignment_turns_on_the_spot_beyond_45_degrees_and_is_continuous():
    e_max = CFG.rotate_in_place_rad
    assert alignment(0.0, e_max) == 1.0
    assert alignment(e_max, e_max) == pytest.approx(0.0, abs=1e-12)
    assert alignment(e_max + 0.01, e_max) == 0.0 and alignment(math.pi, e_max) == 0.0
    e = np.linspace(0.0, math.pi, 200)
    f = np.array([alignment(x, e_max) for x in e])
    assert np.all(np.diff(f) <= 1e-12) and np.max(np.abs(np.diff(f))) < 0.05
    # pi / 2 is the rule before: max(0, cos e)
    assert [alignment(x, math.pi / 2) for x in e] == pytest.approx(np.maximum(0.0, np.cos(e)))
    with pytest.raises(PlanningConfigError, match='rotate_in_place_rad'):
        PositionControlConfig(rotate_in_place_rad=2.0)


def test_a_target_far_off_the_heading_is_faced_before_the_robot_drives():
    """A target 100 degrees to the left, a wall 2 cm ahead of the rim: the cos rule
    drove forward while turning (0.065 m/s at 70 degrees off, bench-motion), toward the
    wall; turning on the spot first keeps the body where it was until it faces the
    target, so it drifts at most a few mm forward while lining up."""
    target = (math.cos(math.radians(100)), math.sin(math.radians(100)))
    for e_max, most in ((CFG.rotate_in_place_rad, 0.005), (math.pi / 2, None)):
        pc = PositionController(PositionControlConfig(rotate_in_place_rad=e_max))
        pc.set_path([target])
        log = simulate(pc, seconds=3.0)
        lined_up = np.argmax(np.abs(log[:, 3] - math.radians(100)) < math.radians(10))
        ahead = log[:lined_up + 1, 1].max()         # forward of the start, toward the wall
        if most is not None:
            assert ahead <= most and np.all(log[log[:, 3] < math.radians(55), 4] == 0.0)
        else:
            assert ahead > 0.01                      # the rule before crept 1 cm+ forward


def heading_overshoot_after_being_held(window):
    gains = PidGains(kp=2.5, ki=0.5, kd=0.1, integral_window_s=window)
    pc = PositionController(PositionControlConfig(heading=gains))
    pc.set_path([(0.0, 1.0)])                          # 90 degrees to the left
    log = simulate(pc, seconds=20.0, hold=(0.0, 5.0))  # a blocked wheel for 5 s
    return np.degrees(log[:, 3].max()) - 90.0, pc


def test_integral_window_bounds_wind_up_while_stuck():
    """Held for 5 s with the target 90 degrees off: with the 1 s window the integral holds
    at most 1 s of error and the turn barely overshoots; the unbounded integral holds
    5 s of it and swings the robot far past the target."""
    bounded, pc = heading_overshoot_after_being_held(1.0)
    unbounded, _ = heading_overshoot_after_being_held(math.inf)
    assert bounded < 10.0
    assert unbounded > 45.0
    assert pc.reached
    # while held, the heading integral stays at error x window
    pc = PositionController()
    pc.set_path([(0.0, 1.0)])
    for _ in range(100):
        pc.update((0.0, 0.0, 0.0), DT)
    assert pc.heading_pid.integral == pytest.approx(math.pi / 2 * 1.0)
    assert pc.distance_pid.integral == pytest.approx(1.0 * 1.0)


def test_follows_an_l_shaped_path_and_reports_the_goal():
    path = [(0.5, 0.0), (1.0, 0.0), (1.5, 0.0), (1.5, 0.5), (1.5, 1.0)]
    pc = PositionController()
    pc.set_path(path)
    log = simulate(pc, seconds=20.0, stop_when_reached=True)
    assert log[-1, 6], 'goal not reached'
    assert math.hypot(log[-1, 1] - 1.5, log[-1, 2] - 1.0) <= CFG.goal_tolerance_m
    assert log[-1, 0] < 10.0
    # it cuts the corner a little but stays near the path
    x, y = log[:, 1], log[:, 2]
    first_leg = x < 1.3
    assert np.abs(y[first_leg]).max() < 0.05
    assert np.all(x < 1.6)
    # no slow-down at the intermediate waypoints of the straight leg
    mid = (x > 0.3) & (x < 1.2)
    assert log[mid, 4].min() > 0.2
    cmd = pc.update((1.5, 1.0, 0.0), DT)
    assert cmd.reached and cmd.v == 0.0 and cmd.omega == 0.0


def test_a_precise_waypoint_is_stopped_on_and_the_next_leg_faced_before_driving():
    """The start of a passage's straight approach (crossing.py): the robot slows into it
    as into a goal, moves on only within goal_tolerance_m of it, and turns on the spot
    until it faces the next waypoint within line_up_rad before it drives on; without
    the mark it cuts the corner 10 cm early, onto the next leg at an angle."""
    path = [(0.5, 0.0), (1.0, 0.0), (1.0, 0.4), (1.0, 0.8)]
    cuts = {}
    for precise in ((), (1,)):
        pc = PositionController()
        pc.set_path(path, precise)
        log = simulate(pc, seconds=20.0, stop_when_reached=True)
        assert log[-1, 6], 'goal not reached'
        x, y, th, v = log[:, 1], log[:, 2], log[:, 3], log[:, 4]
        near = np.hypot(x - 1.0, y)
        cuts[precise] = near.min()
        if precise:
            i = int(np.argmin(near))
            assert near[i] <= CFG.goal_tolerance_m
            # from there: no forward command until it faces (1.0, 0.4) within line_up_rad
            after = np.arange(len(log)) > i
            first = int(np.flatnonzero(after & (v > 1e-6))[0])
            bearing = math.atan2(0.4 - y[first - 1], 1.0 - x[first - 1])
            # within line_up_rad, plus what the motors' lag turns on after the command
            assert abs(wrap_angle(th[first - 1] - bearing)) <= CFG.line_up_rad + 0.05
            assert log[i:first, 4].max() == 0.0
            # and it then drives up the leg on it, not beside it
            leg = y > 0.1
            assert np.abs(x[leg] - 1.0).max() < 0.03
    assert cuts[()] > 0.06                     # the plain path cuts the corner


def test_controller_interface_and_errors():
    pc = PositionController()
    assert pc.update((0, 0, 0), DT).reached          # no path: nothing to do
    pc.set_path((2.0, 0.0))                          # a single goal
    cmd = pc.update((0.0, 0.0, 0.0), DT)
    assert not cmd.reached and cmd.v > 0 and cmd.waypoint == 0
    lost = pc.update((math.nan, 0.0, 0.0), DT)          # a lost estimate: stand still
    assert (lost.v, lost.omega, lost.reached) == (0.0, 0.0, False)
    assert pc.update((0.0, 0.0, 0.0), DT).v > 0
    pc.stop()
    assert pc.update((0, 0, 0), DT).v == 0.0
    with pytest.raises(PlanningConfigError):
        pc.set_path([])
    with pytest.raises(PlanningConfigError):
        pc.set_path([(0.0, math.nan)])
    with pytest.raises(PlanningConfigError):
        PidGains(kp=-1.0)
    with pytest.raises(PlanningConfigError):
        PidGains(kp=1.0, integral_window_s=0.0)
    with pytest.raises(PlanningConfigError):
        PositionControlConfig(goal_tolerance_m=0.2, waypoint_tolerance_m=0.1)
    with pytest.raises(PlanningConfigError, match='precise'):
        pc.set_path([(0.0, 0.0), (1.0, 0.0)], precise=(2,))
    with pytest.raises(PlanningConfigError):
        PositionControlConfig(line_up_rad=0.0)
