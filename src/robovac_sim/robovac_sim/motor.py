"""Brushed DC gear motor behind an H-bridge, and wheel slip.

The seed: "if both motors receive the same PWM duty cycle ... one of the motors
inevitably turns a little bit faster than the other one, which slowly takes the
robot off course". So the two motors get gains 1 - m/2 and 1 + m/2. Static
friction: below ``deadband_duty`` the wheel does not turn; above it the
steady-state speed grows linearly from 0 to ``gain * free_speed_rad_s`` at
|duty| = 1, i.e. omega_ss = gain * free_speed * sign(d) * (|d| - db) / (1 - db).
The speed follows that target through a first-order lag (exact discretisation,
so any dt is stable). The returned speed is the velocity target for the physics
engine's wheel joint, limited by ``max_torque_nm``, so a blocked wheel stalls.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class MotorConfigError(ValueError):
    """A motor or slip configuration that cannot describe a real drive."""


@dataclass(frozen=True)
class MotorConfig:
    """Drive motor parameters; speeds are wheel-shaft rad/s (after the gearbox)."""

    free_speed_rad_s: float = 10.0   # rad/s at |duty| = 1, no load (0.35 m/s with r = 0.035 m)
    time_constant_s: float = 0.1     # s, first-order speed response
    gain_mismatch: float = 0.04      # m: left gain 1 - m/2, right gain 1 + m/2 (robot drifts)
    deadband_duty: float = 0.05      # |duty| below which static friction wins (no motion)
    stall_torque_nm: float = 0.6     # N m at the wheel at full duty (physics torque limit)

    def __post_init__(self):
        for name in ('free_speed_rad_s', 'time_constant_s', 'stall_torque_nm'):
            v = getattr(self, name)
            if not (v > 0.0 and math.isfinite(v)):
                raise MotorConfigError(f'{name} must be positive and finite, got {v}')
        if not (-1.0 < self.gain_mismatch < 1.0):
            raise MotorConfigError(f'gain_mismatch must be in (-1, 1), got {self.gain_mismatch}')
        if not (0.0 <= self.deadband_duty < 1.0):
            raise MotorConfigError(f'deadband_duty must be in [0, 1), got {self.deadband_duty}')

    @property
    def left_gain(self) -> float:
        return 1.0 - self.gain_mismatch / 2.0

    @property
    def right_gain(self) -> float:
        return 1.0 + self.gain_mismatch / 2.0


class DcMotor:
    """One wheel motor: duty in, wheel speed target (rad/s) out."""

    def __init__(self, config: MotorConfig, gain: float = 1.0):
        if not isinstance(config, MotorConfig):
            raise MotorConfigError(f'config must be a MotorConfig, got {type(config).__name__}')
        if not (gain > 0.0 and math.isfinite(gain)):
            raise MotorConfigError(f'gain must be positive and finite, got {gain}')
        self.config = config
        self.gain = float(gain)
        self.speed_rad_s = 0.0

    @property
    def max_torque_nm(self) -> float:
        """Torque limit for the physics engine's velocity motor (stall torque, scaled by gain)."""
        return self.config.stall_torque_nm * self.gain

    def steady_state_speed(self, duty: float) -> float:
        """Speed the motor settles at for ``duty`` (clipped to [-1, 1], NaN -> 0), rad/s."""
        c = self.config
        d = float(duty)
        d = 0.0 if math.isnan(d) else min(max(d, -1.0), 1.0)
        mag = abs(d)
        if mag < c.deadband_duty or mag == 0.0:
            return 0.0
        return math.copysign(self.gain * c.free_speed_rad_s
                             * (mag - c.deadband_duty) / (1.0 - c.deadband_duty), d)

    def step(self, dt: float, duty: float) -> float:
        """Advance ``dt`` s toward the steady-state speed; returns the wheel speed target."""
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise MotorConfigError(f'dt must be finite and >= 0, got {dt}')
        target = self.steady_state_speed(duty)
        alpha = 1.0 - math.exp(-dt / self.config.time_constant_s)
        self.speed_rad_s += (target - self.speed_rad_s) * alpha
        return self.speed_rad_s


def make_motor_pair(config: MotorConfig):
    """(left, right) motors with the configured gain mismatch."""
    return DcMotor(config, config.left_gain), DcMotor(config, config.right_gain)


@dataclass(frozen=True)
class WheelSlipConfig:
    """Random multiplicative slip on the commanded wheel speed.

    Each step the speed target is multiplied by max(0, 1 + N(0, slip_std^2)). This
    is the small-scale jitter of carpet and dust; real slip (wheel spinning when
    blocked, skidding in turns) comes in addition from the physics friction.
    """

    slip_std: float = 0.02           # dimensionless std of the per-step speed factor

    def __post_init__(self):
        if not (self.slip_std >= 0.0 and math.isfinite(self.slip_std)):
            raise MotorConfigError(f'slip_std must be finite and >= 0, got {self.slip_std}')


class WheelSlip:
    """Per-step random slip factor for one wheel."""

    def __init__(self, config: WheelSlipConfig, rng: np.random.Generator):
        if not isinstance(config, WheelSlipConfig):
            raise MotorConfigError(
                f'config must be a WheelSlipConfig, got {type(config).__name__}')
        self.config = config
        self._rng = rng

    def factor(self) -> float:
        return max(0.0, 1.0 + self.config.slip_std * float(self._rng.standard_normal()))

    def apply(self, speed_rad_s: float) -> float:
        """The speed target after slip."""
        return speed_rad_s * self.factor()
