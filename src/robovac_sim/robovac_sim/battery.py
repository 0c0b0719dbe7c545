"""3S 18650 Li-ion pack: state of charge, terminal voltage, current, charging.

The seed measures its pack voltage to decide when to go home (12.6 V full, 9.6 V
dead, 3.2-4.2 V per cell). The open-circuit voltage (OCV) follows a typical NMC
18650 discharge curve rather than a straight line: a fast drop in the last 10 %,
a long flat middle, a rise near full. Per cell (SOC: volts):

    0.00: 3.20  0.05: 3.45  0.10: 3.55  0.20: 3.62  0.30: 3.67  0.40: 3.72
    0.50: 3.77  0.60: 3.84  0.70: 3.92  0.80: 4.00  0.90: 4.09  1.00: 4.20

normalised and mapped linearly onto [v_empty, v_full] for the pack, interpolated
linearly (strictly increasing, so invertible). Note 25 % SOC is ~10.9 V for the
pack, not the seed's 10.2 V: decide on ``percentage``, not on a voltage.

Load: the electronics draw ``idle_power_w``, the vacuum ``vacuum_power_w`` when on,
each motor ``motor_power_w_at_full_duty * |duty|``. The pack current solves
P = (OCV - I R) I. Charging is constant-current then a linear taper above
``cv_start_soc`` (the constant-voltage phase); while charging the dock powers the
robot. Current sign follows sensor_msgs/BatteryState: negative while discharging,
positive while charging.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_OCV_SOC = np.array([0.0, 0.05, 0.10, 0.20, 0.30, 0.40, 0.50, 0.60, 0.70, 0.80, 0.90, 1.0])
_OCV_CELL_V = np.array([3.20, 3.45, 3.55, 3.62, 3.67, 3.72, 3.77, 3.84, 3.92, 4.00, 4.09, 4.20])
_OCV_NORM = (_OCV_CELL_V - _OCV_CELL_V[0]) / (_OCV_CELL_V[-1] - _OCV_CELL_V[0])


class BatteryConfigError(ValueError):
    """A battery configuration that cannot describe a real pack."""


@dataclass(frozen=True)
class BatteryConfig:
    """Pack and load parameters. Volts, amps, amp-hours, watts, ohms."""

    cells_series: int = 3
    capacity_ah: float = 2.6                 # Ah, one 18650 cell string
    v_full: float = 12.6                     # V open circuit at SOC 1 (4.2 V/cell)
    v_empty: float = 9.6                     # V open circuit at SOC 0 (3.2 V/cell)
    internal_resistance_ohm: float = 0.15    # ohm, whole pack (3 x 50 mOhm)
    idle_power_w: float = 1.5                # W, MCU, sensors, H-bridge quiescent
    vacuum_power_w: float = 8.0              # W, suction fan and brush when on
    motor_power_w_at_full_duty: float = 4.0  # W per drive motor at |duty| = 1
    charge_current_a: float = 1.3            # A, constant-current phase (0.5 C)
    cv_start_soc: float = 0.8                # SOC where the charge current starts to taper
    initial_soc: float = 1.0

    def __post_init__(self):
        if int(self.cells_series) != self.cells_series or self.cells_series < 1:
            raise BatteryConfigError(f'cells_series must be a positive integer, got '
                                     f'{self.cells_series}')
        if not (0.0 < self.v_empty < self.v_full and math.isfinite(self.v_full)):
            raise BatteryConfigError(
                f'need 0 < v_empty < v_full, got {self.v_empty}, {self.v_full}')
        for name in ('capacity_ah', 'charge_current_a'):
            v = getattr(self, name)
            if not (v > 0.0 and math.isfinite(v)):
                raise BatteryConfigError(f'{name} must be positive and finite, got {v}')
        for name in ('internal_resistance_ohm', 'idle_power_w', 'vacuum_power_w',
                     'motor_power_w_at_full_duty'):
            v = getattr(self, name)
            if not (v >= 0.0 and math.isfinite(v)):
                raise BatteryConfigError(f'{name} must be finite and >= 0, got {v}')
        if not (0.0 <= self.cv_start_soc < 1.0):
            raise BatteryConfigError(f'cv_start_soc must be in [0, 1), got {self.cv_start_soc}')
        if not (0.0 <= self.initial_soc <= 1.0):
            raise BatteryConfigError(f'initial_soc must be in [0, 1], got {self.initial_soc}')


def open_circuit_voltage(soc, config: BatteryConfig):
    """Pack OCV (V) at state of charge ``soc`` in [0, 1] (clipped); vectorised."""
    s = np.clip(np.asarray(soc, dtype=float), 0.0, 1.0)
    v = config.v_empty + (config.v_full - config.v_empty) * np.interp(s, _OCV_SOC, _OCV_NORM)
    return float(v) if np.ndim(v) == 0 else v


def mean_open_circuit_voltage(config: BatteryConfig) -> float:
    """SOC-averaged OCV (V): usable energy = capacity_ah * this (~11.4 V for 3S)."""
    v = open_circuit_voltage(_OCV_SOC, config)           # exact: the curve is piecewise linear
    return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(_OCV_SOC)))


def _duty(d) -> float:
    d = float(d)
    return 0.0 if math.isnan(d) else min(abs(d), 1.0)


class Battery:
    """Coulomb-counting pack: ``step`` it every tick, read soc / voltage / current."""

    def __init__(self, config: BatteryConfig):
        if not isinstance(config, BatteryConfig):
            raise BatteryConfigError(
                f'config must be a BatteryConfig, got {type(config).__name__}')
        self.config = config
        self.soc = float(config.initial_soc)
        self.current = 0.0
        self.power_w = 0.0
        self.charging = False
        self.voltage = open_circuit_voltage(self.soc, config)

    @property
    def depleted(self) -> bool:
        """True when empty: the robot must stop (the world node cuts the motors)."""
        return self.soc <= 0.0

    @property
    def percentage(self) -> float:
        """SOC in [0, 1], as sensor_msgs/BatteryState.percentage."""
        return self.soc

    @property
    def open_circuit_voltage(self) -> float:
        return open_circuit_voltage(self.soc, self.config)

    def load_power_w(self, duty_left: float, duty_right: float, vacuum_on: bool) -> float:
        c = self.config
        return (c.idle_power_w + (c.vacuum_power_w if vacuum_on else 0.0)
                + c.motor_power_w_at_full_duty * (_duty(duty_left) + _duty(duty_right)))

    def step(self, dt: float, duty_left: float, duty_right: float, vacuum_on: bool,
             charging: bool) -> None:
        """Advance ``dt`` seconds. NaN duties count as 0; |duty| is clipped to 1."""
        if not (dt >= 0.0 and math.isfinite(dt)):
            raise BatteryConfigError(f'dt must be finite and >= 0, got {dt}')
        c = self.config
        ocv = open_circuit_voltage(self.soc, c)
        r = c.internal_resistance_ohm
        self.charging = bool(charging)
        if charging:
            # CC, then a linear taper ending at C/20-like termination current.
            taper = 1.0 if self.soc <= c.cv_start_soc else \
                max((1.0 - self.soc) / (1.0 - c.cv_start_soc), 0.05)
            current = c.charge_current_a * taper
            if self.soc >= 1.0:
                current = 0.0
            self.power_w = 0.0
            self.voltage = min(ocv + current * r, c.v_full) if current > 0.0 else ocv
        elif self.depleted:
            # Brown-out: the electronics are off, nothing is drawn.
            current, self.power_w, self.voltage = 0.0, 0.0, ocv
        else:
            p = self.load_power_w(duty_left, duty_right, vacuum_on)
            if r > 0.0:
                disc = max(ocv * ocv - 4.0 * r * p, 0.0)
                i = (ocv - math.sqrt(disc)) / (2.0 * r)
            else:
                i = p / ocv
            current = -i
            self.power_w = p
            self.voltage = ocv - i * r
        self.current = current
        self.soc = min(max(self.soc + current * dt / (c.capacity_ah * 3600.0), 0.0), 1.0)
