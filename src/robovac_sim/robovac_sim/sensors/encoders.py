"""Slotted optical wheel encoders: the seed's "light-based odometers".

An IR gate looks through a slotted disc (``holes_per_rev`` slots) on each wheel
shaft and the firmware counts slots n over a window dt; seed eq 3.59 turns that
into wheel speed, v = r * omega = 2 pi r n / (N dt).

Modelled: quantization (the count is an integer; a slow wheel shows 0, 0, 0, 1
ticks), a count that is the floor of the true angle in slots. Direction: a
single-channel slot sensor cannot tell direction; the seed infers it from the sign
of the duty it commands. Here the count follows the sign of the true rotation, as
a quadrature encoder (or the duty-sign rule away from reversals) would, so
reversing the wheel counts down. Real miscounts at reversals are not modelled.

By default one count per slot (``count_both_edges=False``), which is what eq
3.59's N ("the total amount of holes") means; ``True`` counts rising and falling
edges, doubling the resolution.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


class EncoderConfigError(ValueError):
    """An encoder configuration or input that cannot describe a real encoder."""


@dataclass(frozen=True)
class EncoderConfig:
    """Slotted disc geometry. ``wheel_radius_m`` is the r of eq 3.59."""

    holes_per_rev: int = 20          # slots in the disc (eq 3.59's N when counting one edge)
    count_both_edges: bool = False   # True: 2 counts per slot (rising + falling edge)
    wheel_radius_m: float = 0.035

    def __post_init__(self):
        if isinstance(self.holes_per_rev, bool) or int(self.holes_per_rev) != self.holes_per_rev \
                or self.holes_per_rev < 1:
            raise EncoderConfigError(
                f'holes_per_rev must be a positive integer, got {self.holes_per_rev}')
        if not (self.wheel_radius_m > 0.0 and math.isfinite(self.wheel_radius_m)):
            raise EncoderConfigError(
                f'wheel_radius_m must be positive and finite, got {self.wheel_radius_m}')

    @property
    def counts_per_rev(self) -> int:
        """Ticks per wheel revolution (N in eq 3.59)."""
        return int(self.holes_per_rev) * (2 if self.count_both_edges else 1)


class WheelEncoder:
    """Integer tick count of one wheel from its true (unwrapped) joint angle.

    ticks = floor((angle - initial_angle_rad) * N / (2 pi) + phase_frac): a slot edge
    lies ``phase_frac`` of a slot behind the start angle (0 = exactly at it).
    """

    def __init__(self, config: EncoderConfig, initial_angle_rad: float = 0.0,
                 phase_frac: float = 0.0):
        if not isinstance(config, EncoderConfig):
            raise EncoderConfigError(
                f'config must be an EncoderConfig, got {type(config).__name__}')
        if not (0.0 <= phase_frac < 1.0):
            raise EncoderConfigError(f'phase_frac must be in [0, 1), got {phase_frac}')
        if not math.isfinite(initial_angle_rad):
            raise EncoderConfigError(f'initial_angle_rad must be finite, got {initial_angle_rad}')
        self.config = config
        self._origin = float(initial_angle_rad)
        self._phase = float(phase_frac)
        self.ticks = 0

    def update(self, true_angle_rad: float) -> int:
        """Cumulative ticks for the wheel's current true angle (rad, unwrapped)."""
        if not math.isfinite(true_angle_rad):
            raise EncoderConfigError(f'true wheel angle must be finite, got {true_angle_rad}')
        n = self.config.counts_per_rev
        self.ticks = math.floor((true_angle_rad - self._origin) * n / (2.0 * math.pi)
                                + self._phase + 1e-12)
        return self.ticks

    @property
    def position_rad(self) -> float:
        """Wheel angle as the encoder knows it: ticks * 2 pi / N."""
        return self.ticks * 2.0 * math.pi / self.config.counts_per_rev


def angular_speed_from_ticks(delta_ticks: int, dt: float, config: EncoderConfig) -> float:
    """Wheel angular speed omega = 2 pi n / (N dt), rad/s."""
    if not (dt > 0.0 and math.isfinite(dt)):
        raise EncoderConfigError(f'dt must be positive and finite, got {dt}')
    return 2.0 * math.pi * delta_ticks / (config.counts_per_rev * dt)


def speed_from_ticks(delta_ticks: int, dt: float, config: EncoderConfig) -> float:
    """Seed eq 3.59: wheel rim speed v = 2 pi r n / (N dt), m/s."""
    return config.wheel_radius_m * angular_speed_from_ticks(delta_ticks, dt, config)
