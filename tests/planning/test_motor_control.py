"""Wheel-speed control (seed eqs 3.61-3.62 with feed-forward): it must cancel a 4 % motor
gain mismatch in closed loop.

The drive model: each motor turns duty into a steady-state rim speed
gain * 0.35 m/s * (|d| - 0.05) / 0.95 (a 5 % static-friction deadband), reached through
a 0.1 s first-order lag; gains 0.98 (left) and 1.02 (right), the simulator's 4 %
mismatch. The encoders (20 slots, r = 0.035 m) are read every 50 ms as whole ticks,
as the driver publishes them, or exactly, to see the loop without quantization.
"""
import math
from dataclasses import replace

import numpy as np
import pytest
from robovac_planning.config_space import PlanningConfigError
from robovac_planning.motor_control import MotorControlConfig, MotorController

DT = 0.05
WHEEL_BASE = 0.235
TICK = 2 * math.pi * 0.035 / 20


def drive(controller, v_cmd, w_cmd, seconds=20.0, mismatch=0.04, quantized=True):
    """Returns rows (t, v_true, omega_true, duty_l, duty_r, dist_l, dist_r)."""
    gains = (1 - mismatch / 2, 1 + mismatch / 2)
    speed = [0.0, 0.0]
    dist = [0.0, 0.0]
    phase = (0.3, 0.7)
    last_ticks = [0, 0]
    measured = [0.0, 0.0]
    rows = []
    sub = 12
    a = 1.0 - math.exp(-DT / sub / 0.1)
    for k in range(round(seconds / DT)):
        duty = controller.update(v_cmd, w_cmd, measured[0], measured[1], DT)
        assert all(-1.0 <= d <= 1.0 for d in duty)
        for _ in range(sub):
            for i in (0, 1):
                d = duty[i]
                target = 0.0 if abs(d) < 0.05 else math.copysign(
                    gains[i] * 0.35 * (abs(d) - 0.05) / 0.95, d)
                speed[i] += (target - speed[i]) * a
                dist[i] += speed[i] * DT / sub
        for i in (0, 1):
            if quantized:
                ticks = math.floor(dist[i] / TICK + phase[i])
                measured[i] = (ticks - last_ticks[i]) * TICK / DT
                last_ticks[i] = ticks
            else:
                measured[i] = speed[i]
        rows.append(((k + 1) * DT, (speed[0] + speed[1]) / 2, (speed[1] - speed[0]) / WHEEL_BASE,
                     duty[0], duty[1], dist[0], dist[1]))
    return np.array(rows)


def mean_omega(log, after=10.0):
    """Mean true yaw rate after ``after`` s: the heading change over the time."""
    i = round(after / DT) - 1
    heading = (log[:, 6] - log[:, 5]) / WHEEL_BASE
    return (heading[-1] - heading[i]) / (log[-1, 0] - log[i, 0])


OPEN_LOOP_DRIFT = 0.04 * 0.2 / WHEEL_BASE      # 0.034 rad/s at 0.2 m/s, ~2 deg/s


@pytest.mark.parametrize('quantized', [False, True])
def test_closed_loop_cancels_a_4_percent_gain_mismatch(quantized):
    log = drive(MotorController(), 0.2, 0.0, quantized=quantized)
    omega = mean_omega(log)
    assert abs(omega) < 0.05 * OPEN_LOOP_DRIFT          # measured: 0 exact, 3 % quantized
    v = log[log[:, 0] > 10.0, 1].mean()
    assert v == pytest.approx(0.2, abs=0.005)
    # the mismatch shows in the duties: the weaker left motor gets more
    steady = log[log[:, 0] > 10.0]
    assert steady[:, 3].mean() > steady[:, 4].mean() + 0.01
    # and a start from rest overshoots the speed by little (the integral runs against
    # the command through the motors' nominal lag, so the lag winds nothing up; the
    # first ticks still arrive late: measured 4.5 % exact, 11 % quantized)
    assert log[:, 1].max() < 0.2 * 1.15


def test_without_feedback_the_robot_drifts_and_p_alone_leaves_most_of_it():
    """The check above can fail: feed-forward alone drifts at the full 0.034 rad/s, and the
    seed's pure proportional law at a gain the quantized encoders allow removes little."""
    open_loop = MotorController(replace(MotorControlConfig(), kp=0.0, ki=0.0))
    omega = mean_omega(drive(open_loop, 0.2, 0.0, quantized=False))
    assert omega == pytest.approx(OPEN_LOOP_DRIFT, rel=0.02)
    p_only = MotorController(replace(MotorControlConfig(), ki=0.0))
    omega_p = mean_omega(drive(p_only, 0.2, 0.0, quantized=False))
    assert 0.5 * OPEN_LOOP_DRIFT < omega_p < OPEN_LOOP_DRIFT


def test_turn_and_arc_commands_are_tracked():
    for v_cmd, w_cmd in ((0.0, 1.0), (0.15, -0.5), (-0.1, 0.0)):
        log = drive(MotorController(), v_cmd, w_cmd, seconds=10.0)
        steady = log[log[:, 0] > 5.0]
        assert steady[:, 1].mean() == pytest.approx(v_cmd, abs=0.01)
        assert mean_omega(log, 5.0) == pytest.approx(w_cmd, abs=0.02)


def test_feed_forward_eq_and_stop():
    mc = MotorController()
    c = mc.config
    # eq 3.62's mixing and the nominal model: at rest measuring nothing, the first step
    # is feed-forward plus K_p on the (lagged) reference
    assert mc.feed_forward(0.35) == pytest.approx(1.0)
    assert mc.feed_forward(-0.175) == pytest.approx(-(0.05 + 0.95 * 0.5))
    assert mc.feed_forward(0.0) == 0.0
    duty_l, duty_r = mc.update(0.1, 0.5, 0.0, 0.0, DT)
    assert duty_r > duty_l > 0.0
    want_r = 0.1 + 0.5 * c.wheel_base_m / 2
    assert duty_r >= mc.feed_forward(want_r)
    # zero command: zero duty and the integral forgotten
    for _ in range(20):
        mc.update(0.2, 0.0, 0.0, 0.0, DT)          # wheels blocked: integral grows
    assert mc.update(0.0, 0.0, 0.0, 0.0, DT) == (0.0, 0.0)
    assert mc.update(0.2, 0.0, 0.2, 0.2, DT)[0] < 0.8


def test_wind_up_is_bounded_and_bad_inputs_are_safe():
    mc = MotorController()
    for _ in range(400):                            # 20 s with both wheels blocked
        duty = mc.update(0.2, 0.0, 0.0, 0.0, DT)
    ff = mc.feed_forward(0.2)
    assert duty[0] <= ff + mc.config.kp * 0.2 + mc.config.integral_limit_duty + 1e-9
    # released: the duty falls back toward the feed-forward within a second or so
    log = drive(mc, 0.2, 0.0, seconds=3.0, quantized=False)
    assert log[-1, 1] == pytest.approx(0.2, abs=0.02)
    # NaN command: stop; NaN measurement: feed-forward alone
    assert MotorController().update(math.nan, 0.0, 0.0, 0.0, DT) == (0.0, 0.0)
    assert MotorController().update(0.2, math.inf, 0.0, 0.0, DT) == (0.0, 0.0)
    duty = MotorController().update(0.35, 0.0, math.nan, 0.0, DT)
    assert all(0.0 < d <= 1.0 for d in duty)
    with pytest.raises(PlanningConfigError):
        MotorController().update(0.1, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(PlanningConfigError):
        MotorControlConfig(speed_per_duty_m_s=0.0)
    with pytest.raises(PlanningConfigError):
        MotorControlConfig(deadband_duty=1.0)
    with pytest.raises(PlanningConfigError):
        MotorControlConfig(max_duty=1.5)


class StopAfter:
    """The command (v, 0) for ``n`` cycles, then a stop."""

    def __init__(self, controller, n):
        self.controller, self.n, self.k = controller, n, 0
        self.config = controller.config

    def update(self, v, w, left, right, dt):
        self.k += 1
        return self.controller.update(v if self.k <= self.n else 0.0, w, left, right, dt)


@pytest.mark.parametrize('speed', [0.3, 0.2])
def test_a_stop_brakes_the_wheels_instead_of_letting_them_coast(speed):
    """At a drop every centimetre rolled tips the body over the edge: from full speed the
    wheels coast 3 cm through the motor's lag, braked on the nominal model under 1 cm, and
    the controller then holds no torque (and does not reverse the robot)."""
    rolled = {}
    for brake in (False, True):
        log = drive(StopAfter(MotorController(MotorControlConfig(brake=brake)), 40),
                    speed, 0.0, seconds=4.0)
        distance = (log[:, 5] + log[:, 6]) / 2
        rolled[brake] = distance[-1] - distance[39]
        assert log[40:, 1].min() > -0.01                  # never driven backwards
        assert np.all(log[44:, 3:5] == 0.0)              # no torque held after 4 cycles
    assert rolled[False] == pytest.approx(speed * 0.1, rel=0.1)     # v tau: the coast
    assert rolled[True] < 0.35 * rolled[False]


def test_a_stopped_or_blocked_wheel_is_not_braked():
    mc = MotorController()
    for _ in range(20):
        mc.update(0.2, 0.0, 0.0, 0.0, DT)          # commanded, but the encoders count nothing
    assert mc.update(0.0, 0.0, 0.0, 0.0, DT) == (0.0, 0.0)
    with pytest.raises(PlanningConfigError, match='brake'):
        MotorControlConfig(brake='yes')
