"""Collision detector of the seed (section 3.2.4, "Collision detection").

The sonars cannot see an object touching the front rim, so a collision is inferred
from motion that does not happen: the robot is told to drive but its wheels do not
turn, or told to turn but the gyro feels no rotation. The seed's pseudo-code:

    if (u_v > R_v and (v_r + v_l) = 0) or (|u_omega| > R_omega and |g_omega| < R_omega / 2)
        collisionCount <- collisionCount + 1
    else
        collisionCount <- 0
    if collisionCount = K_cc: collision occurred, collisionCount <- 0

Only K_cc consecutive suspicious cycles count, so a command from rest, which the
motors take a moment to follow, is not a collision. Two thresholds the pseudo-code
writes as exact comparisons are made explicit here:

* "(v_r + v_l) = 0": the measured forward speed (v_r + v_l) / 2 below
  ``stall_speed_m_s``. The encoders count 20 slots per wheel turn, so a wheel at a few
  cm/s shows 0, 0, 0, 1 ticks per 50 ms; K_cc cycles of zero from both wheels mean a
  speed below about one tick per K_cc cycles (1.1 cm / 0.5 s = 2.2 cm/s at the
  defaults), far under R_v;
* reversing is a stall too: |u_v| > R_v with the wheels still (the seed tests u_v > R_v,
  forward only, since it never reverses; the safety layer backs away from drops).

K_cc = 10 at 20 Hz is 0.5 s: the motors reach 99% of a step in 0.46 s (0.1 s time
constant), and from rest at just over R_v a wheel's first tick (up to one slot of
travel, 1.1 cm) comes after at most ~0.3 s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .config_space import PlanningConfigError


@dataclass(frozen=True)
class CollisionDetectorConfig:
    """Thresholds: R_v (m/s), R_omega (rad/s), K_cc (cycles), the stall speed (m/s)."""

    speed_threshold_m_s: float = 0.05       # R_v: commands slower than this are not judged
    turn_threshold_rad_s: float = 0.4       # R_omega; the gyro must see R_omega / 2
    stall_speed_m_s: float = 0.025          # measured forward speed counted as "= 0"
    consecutive_cycles: int = 10            # K_cc

    def __post_init__(self):
        for name in ('speed_threshold_m_s', 'turn_threshold_rad_s', 'stall_speed_m_s'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise PlanningConfigError(f'{name} must be finite and > 0, got {v!r}')
        k = self.consecutive_cycles
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise PlanningConfigError(f'consecutive_cycles must be an int >= 1, got {k!r}')
        if self.stall_speed_m_s >= self.speed_threshold_m_s:
            raise PlanningConfigError('stall_speed_m_s must be below speed_threshold_m_s: a '
                                      'command the robot follows must not look like a stall')


class CollisionDetector:
    """Feed one cycle at a time; ``update`` returns True on the cycle a collision is
    declared (then counting starts again, as in the seed)."""

    def __init__(self, config: CollisionDetectorConfig = CollisionDetectorConfig()):
        if not isinstance(config, CollisionDetectorConfig):
            raise PlanningConfigError(
                f'config must be a CollisionDetectorConfig, got {type(config).__name__}')
        self.config = config
        self.count = 0
        self.collisions = 0

    def reset(self) -> None:
        self.count = 0

    def suspicious(self, u_v: float, u_omega: float, left_speed_m_s: float,
                   right_speed_m_s: float, gyro_z_rad_s: float) -> bool:
        """The pseudo-code's condition for one cycle. A NaN measurement proves no motion,
        so it counts as suspicious when motion is commanded."""
        c = self.config
        forward = (left_speed_m_s + right_speed_m_s) / 2.0
        stalled = not (abs(forward) >= c.stall_speed_m_s)       # NaN -> stalled
        not_turning = not (abs(gyro_z_rad_s) >= c.turn_threshold_rad_s / 2.0)
        drive = abs(u_v) > c.speed_threshold_m_s
        turn = abs(u_omega) > c.turn_threshold_rad_s
        return (drive and stalled) or (turn and not_turning)

    def update(self, u_v: float, u_omega: float, left_speed_m_s: float,
               right_speed_m_s: float, gyro_z_rad_s: float) -> bool:
        """One cycle: commanded (u_v, u_omega), measured wheel rim speeds, gyro yaw rate."""
        if not (math.isfinite(u_v) and math.isfinite(u_omega)):
            self.count = 0          # no valid command: nothing is expected to move
            return False
        if self.suspicious(u_v, u_omega, left_speed_m_s, right_speed_m_s, gyro_z_rad_s):
            self.count += 1
        else:
            self.count = 0
        if self.count >= self.config.consecutive_cycles:
            self.count = 0
            self.collisions += 1
            return True
        return False
