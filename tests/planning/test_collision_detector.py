"""Collision detector (seed 3.2.4 pseudo-code): fires on a stall within K_cc cycles, not on
a start from rest that the motors take time to follow.

The robot model: wheel rim speeds follow the commanded wheel speeds through a 0.1 s
first-order lag with a 5 % duty deadband's worth of static friction (nothing moves
below 0.0175 m/s of command); the encoders report whole ticks (20 slots, r = 0.035 m)
every 50 ms; the gyro measures the true yaw rate plus 0.01 rad/s noise. A stall
blocks the wheels from a given cycle on (the body pressed against an object); a
slip keeps the wheels turning but the body (and so the gyro) still.
"""
import math

import numpy as np
import pytest
from robovac_planning.collision_detector import (
    CollisionDetector,
    CollisionDetectorConfig,
)
from robovac_planning.config_space import PlanningConfigError

DT = 0.05
L = 0.235
TICK = 2 * math.pi * 0.035 / 20
K_CC = CollisionDetectorConfig().consecutive_cycles


def run(v_cmd, w_cmd, seconds=5.0, stall_at=None, slip_at=None, seed=0, phase=(0.0, 0.0)):
    """Cycle indices at which the detector fired, and the index of the first stalled cycle."""
    rng = np.random.default_rng(seed)
    det = CollisionDetector()
    speed = [0.0, 0.0]
    dist = [0.0, 0.0]
    ticks_last = [0, 0]
    fired = []
    want = (v_cmd - w_cmd * L / 2, v_cmd + w_cmd * L / 2)
    a = 1.0 - math.exp(-DT / 0.1)
    meas = [0.0, 0.0]
    gyro = 0.0
    for k in range(round(seconds / DT)):
        blocked = stall_at is not None and k >= stall_at
        for i in (0, 1):
            target = 0.0 if abs(want[i]) < 0.0175 else want[i]
            speed[i] = 0.0 if blocked else speed[i] + (target - speed[i]) * a
            dist[i] += speed[i] * DT
            ticks = math.floor(dist[i] / TICK + phase[i])
            meas[i] = (ticks - ticks_last[i]) * TICK / DT
            ticks_last[i] = ticks
        body_turning = not blocked and not (slip_at is not None and k >= slip_at)
        gyro = ((speed[1] - speed[0]) / L if body_turning else 0.0) + 0.01 * rng.standard_normal()
        if det.update(v_cmd, w_cmd, meas[0], meas[1], gyro):
            fired.append(k)
    return fired


@pytest.mark.parametrize('v_cmd,w_cmd', [(0.2, 0.0), (0.3, 0.0), (0.06, 0.0), (-0.1, 0.0),
                                         (0.0, 1.0), (0.0, -0.5), (0.15, 0.8)])
@pytest.mark.parametrize('phase', [(0.0, 0.0), (0.5, 0.9), (0.99, 0.99)])
def test_start_from_rest_is_not_a_collision(v_cmd, w_cmd, phase):
    assert run(v_cmd, w_cmd, phase=phase) == []


@pytest.mark.parametrize('v_cmd', [0.1, 0.2, 0.3])
def test_stall_fires_within_k_cc_cycles(v_cmd):
    stall = 40                                       # after 2 s of driving
    fired = run(v_cmd, 0.0, seconds=4.0, stall_at=stall)
    assert fired, 'stall not detected'
    assert stall <= fired[0] <= stall + K_CC         # within K_cc cycles of the stall
    # and it keeps reporting, every K_cc cycles, while the robot stays stuck
    assert np.all(np.diff(fired) == K_CC)


def test_turn_that_the_gyro_does_not_feel_fires():
    fired = run(0.0, 1.0, seconds=4.0, slip_at=40)   # wheels spin, the body is stuck
    assert fired and 40 <= fired[0] <= 40 + K_CC
    fired = run(0.0, 1.0, seconds=4.0, stall_at=40)
    assert fired and 40 <= fired[0] <= 40 + K_CC


def test_pseudo_code_counting():
    det = CollisionDetector(CollisionDetectorConfig(consecutive_cycles=3))
    stuck = (0.2, 0.0, 0.0, 0.0, 0.0)
    moving = (0.2, 0.0, 0.2, 0.2, 0.0)
    assert [det.update(*stuck) for _ in range(2)] == [False, False]
    assert det.update(*moving) is False and det.count == 0          # reset by motion
    assert [det.update(*stuck) for _ in range(3)] == [False, False, True]
    assert det.count == 0 and det.collisions == 1                   # counting restarts
    # slow commands and no commands are never judged
    assert not any(det.update(0.04, 0.3, 0.0, 0.0, 0.0) for _ in range(10))
    assert not any(det.update(math.nan, 0.0, 0.0, 0.0, 0.0) for _ in range(10))
    # a NaN measurement proves no motion
    assert [det.update(0.2, 0.0, math.nan, 0.0, 0.0) for _ in range(3)][-1] is True


def test_config_validation():
    with pytest.raises(PlanningConfigError):
        CollisionDetectorConfig(consecutive_cycles=0)
    with pytest.raises(PlanningConfigError):
        CollisionDetectorConfig(speed_threshold_m_s=0.02, stall_speed_m_s=0.03)
    with pytest.raises(PlanningConfigError):
        CollisionDetectorConfig(turn_threshold_rad_s=math.inf)
