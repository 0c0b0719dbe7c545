"""Wheel-speed controller of the seed (section 3.2.3, "Motor control", eqs 3.59-3.62).

State (v, omega) from the wheel encoders (eq 3.59 gives each wheel's speed v_i; the
driver publishes it on /joint_states), desired (v', omega') from the position
controller, output the PWM duties (u_l, u_r) in [-1, 1]. Errors (eq 3.61):

    e_v = v' - (v_r + v_l) / 2        e_omega = omega' - (v_r - v_l) / l

and the seed's proportional law (eq 3.62):

    u_r = K_p (e_v + K_omega e_omega)      u_l = K_p (e_v - K_omega e_omega)

Two additions, both needed on this hardware:

* feed-forward: each wheel first gets the duty that nominally produces its desired
  speed, v_i' / speed_per_duty, lifted over the motor's static-friction deadband, so
  the feedback only corrects the error of the nominal model rather than producing
  the whole command;
* an integral of the same error vector (K_i, same K_omega mixing), clamped. A motor
  gain mismatch is a steady error; a proportional loop leaves 1 / (1 + G) of it,
  and G is small here: the encoders give 20 ticks per turn, so at 20 Hz the measured
  wheel speed moves in steps of 0.22 m/s and a proportional gain large enough to
  matter would turn that quantization into duty noise. The integral of a speed
  error is a distance error, which the tick count measures to one tick (1.1 cm)
  however long the run, so the integral removes the mismatch without amplifying the
  quantization. Wind-up is bounded by clamping the integral's duty and by not
  integrating while a wheel is saturated; a zero command resets it (the robot stops
  and holds no torque).

K_omega defaults to l / 2, the arm that turns a yaw-rate error into the wheel-speed
difference that produces it; with K_i = 0 the controller is the seed's eq 3.62 plus
feed-forward.

A stop brakes (``brake``). Duty 0 lets the wheels coast down through the motor's lag,
about 3 cm from full speed on top of the sensor's and the loop's latency; a stop is
what the safety layer orders at a drop, where the front caster sits beside the cliff
sensors, and each centimetre it rolls on tips the body further into the stairwell
(``benchmarks/drop_stop.py``: from 0.3 m/s, coasting, up to 82 degrees of pitch and a
fall; braked, 28; the tilt corrupts the IMU's heading).
So a stop command drives each wheel that is still turning toward the speed that cancels
its momentum within one period, by the nominal motor model run on the duties sent
(the encoders' 0.22 m/s steps cannot say how fast a wheel is going): full reverse for
a period from full speed, a little for the next, then 0. A wheel whose encoder counted
nothing over the last two periods is taken as stopped (a blocked wheel is not driven
backwards).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .config_space import PlanningConfigError


@dataclass(frozen=True)
class MotorControlConfig:
    """Drive geometry, the nominal duty -> speed model and the loop gains."""

    wheel_base_m: float = 0.235         # l in eqs 3.61-3.62
    speed_per_duty_m_s: float = 0.35    # nominal wheel speed at duty 1 (above the deadband)
    deadband_duty: float = 0.05         # duty below which the motor does not turn
    kp: float = 0.4                     # eq 3.62's K_p, duty per m/s of error: loop gain
                                        # 0.14, kept low against the 0.22 m/s quantization
    k_omega: float = 0.1175             # eq 3.62's K_omega, m per rad (l / 2)
    ki: float = 6.0                     # duty per m of accumulated error: closes the
                                        # wheel-distance loop at ~2 rad/s
    integral_limit_duty: float = 0.3    # |K_i * integral| per wheel at most
    speed_filter_s: float = 0.1         # low-pass of the measured speeds for the P term
    motor_time_constant_s: float = 0.1  # nominal first-order lag of the motors: the errors
                                        # are taken against the command passed through
                                        # it, so a start from rest winds nothing up
    max_duty: float = 1.0
    stop_speed_m_s: float = 1e-3        # |v'| and |omega' l / 2| below this: a stop
    brake: bool = True                  # a stop reverses a turning wheel's momentum out
    #                                     (False: duty 0, the wheels coast down)

    def __post_init__(self):
        for name in ('wheel_base_m', 'speed_per_duty_m_s', 'k_omega', 'max_duty',
                     'stop_speed_m_s'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise PlanningConfigError(f'{name} must be finite and > 0, got {v!r}')
        for name in ('kp', 'ki', 'integral_limit_duty', 'speed_filter_s',
                     'motor_time_constant_s'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0:
                raise PlanningConfigError(f'{name} must be finite and >= 0, got {v!r}')
        if not 0.0 <= self.deadband_duty < 1.0:
            raise PlanningConfigError(f'deadband_duty must be in [0, 1), got {self.deadband_duty}')
        if self.max_duty > 1.0:
            raise PlanningConfigError(f'max_duty must be <= 1, got {self.max_duty}')
        if not isinstance(self.brake, bool):
            raise PlanningConfigError(f'brake must be true or false, got {self.brake!r}')


def _number(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise PlanningConfigError(f'{name} must be a number, got {value!r}') from None
    return v


class MotorController:
    """(v', omega') and the measured wheel speeds -> (duty_left, duty_right)."""

    def __init__(self, config: MotorControlConfig = MotorControlConfig()):
        if not isinstance(config, MotorControlConfig):
            raise PlanningConfigError(
                f'config must be a MotorControlConfig, got {type(config).__name__}')
        self.config = config
        self._nominal = [0.0, 0.0]       # wheel rim speeds the duties sent should give, m/s
        self._moved = [(0.0, 0.0), (0.0, 0.0)]   # the last two measured speeds per wheel
        self._sent = (0.0, 0.0)          # the duties of the last update
        self.reset()

    def reset(self) -> None:
        """Forget the integrals and the reference (a stop, a collision); the nominal
        wheel speeds stay: they describe what the wheels really got."""
        self._int_v = 0.0                # integral of e_v dt, m
        self._int_w = 0.0                # integral of e_omega dt, rad
        self._speed_l = None             # filtered measured speeds, m/s
        self._speed_r = None
        self._ref_v = 0.0                # command through the nominal motor lag
        self._ref_w = 0.0
        self._last = (0.0, 0.0)

    @property
    def last_duty(self) -> tuple[float, float]:
        return self._last

    def feed_forward(self, wheel_speed: float) -> float:
        """Nominal duty for a wheel speed: linear above the deadband."""
        c = self.config
        if wheel_speed == 0.0:
            return 0.0
        mag = c.deadband_duty + (1.0 - c.deadband_duty) * abs(wheel_speed) / c.speed_per_duty_m_s
        return math.copysign(mag, wheel_speed)

    def nominal_speed(self, duty: float) -> float:
        """The nominal model's steady rim speed for a duty: feed_forward's inverse, 0
        inside the deadband."""
        c = self.config
        if abs(duty) <= c.deadband_duty:
            return 0.0
        return math.copysign(c.speed_per_duty_m_s * (abs(duty) - c.deadband_duty)
                             / (1.0 - c.deadband_duty), duty)

    def update(self, v_cmd: float, omega_cmd: float, left_speed_m_s: float,
               right_speed_m_s: float, dt: float) -> tuple[float, float]:
        """One step. Speeds are wheel rim speeds (joint velocity x wheel radius).

        A non-finite command stops the wheels; a non-finite measurement is ignored for
        this step (the feed-forward alone drives). Raises PlanningConfigError for
        dt <= 0."""
        c = self.config
        dt = _number('dt', dt)
        if not (dt > 0 and math.isfinite(dt)):
            raise PlanningConfigError(f'dt must be finite and > 0, got {dt}')
        v_cmd = _number('v_cmd', v_cmd)
        omega_cmd = _number('omega_cmd', omega_cmd)
        vl = _number('left_speed_m_s', left_speed_m_s)
        vr = _number('right_speed_m_s', right_speed_m_s)
        tau = c.motor_time_constant_s
        keep = math.exp(-dt / tau) if tau > 0 else 0.0    # the lag's decay over dt
        self._follow_duties(keep, (vl, vr))
        half = c.wheel_base_m / 2.0
        if not (math.isfinite(v_cmd) and math.isfinite(omega_cmd)) or \
                (abs(v_cmd) < c.stop_speed_m_s and abs(omega_cmd) * half < c.stop_speed_m_s):
            self.reset()
            if c.brake:
                self._last = self._brake(keep)
            self._sent = self._last
            return self._last
        measured = math.isfinite(vl) and math.isfinite(vr)
        # the command through the nominal lag (tau = 0: keep = 0, the command itself)
        self._ref_v += (v_cmd - self._ref_v) * (1.0 - keep)
        self._ref_w += (omega_cmd - self._ref_w) * (1.0 - keep)
        # feed-forward of the desired wheel speeds
        want_r = v_cmd + omega_cmd * half
        want_l = v_cmd - omega_cmd * half
        ff_r = self.feed_forward(want_r)
        ff_l = self.feed_forward(want_l)
        p_r = p_l = 0.0
        if measured:
            if self._speed_l is None or c.speed_filter_s == 0.0:
                self._speed_l, self._speed_r = vl, vr
            else:
                a = 1.0 - math.exp(-dt / c.speed_filter_s)
                self._speed_l += (vl - self._speed_l) * a
                self._speed_r += (vr - self._speed_r) * a
            # eq 3.61, against the reference the wheels can follow, on the filtered
            # speeds for the proportional term
            e_v = self._ref_v - (self._speed_r + self._speed_l) / 2.0
            e_w = self._ref_w - (self._speed_r - self._speed_l) / c.wheel_base_m
            p_r = c.kp * (e_v + c.k_omega * e_w)        # eq 3.62
            p_l = c.kp * (e_v - c.k_omega * e_w)
            # the integral of the raw errors: the tick count, exact to a tick
            raw_v = self._ref_v - (vr + vl) / 2.0
            raw_w = self._ref_w - (vr - vl) / c.wheel_base_m
            i_r_prev, i_l_prev = self._integral_duty()
            sat_r = abs(ff_r + p_r + i_r_prev) >= c.max_duty
            sat_l = abs(ff_l + p_l + i_l_prev) >= c.max_duty
            new_v = self._int_v + raw_v * dt
            new_w = self._int_w + raw_w * dt
            # conditional integration: no growth while a wheel is saturated in the
            # direction the error pushes it
            grow_r = (raw_v + c.k_omega * raw_w) * math.copysign(1.0, ff_r + p_r + i_r_prev)
            grow_l = (raw_v - c.k_omega * raw_w) * math.copysign(1.0, ff_l + p_l + i_l_prev)
            if not ((sat_r and grow_r > 0) or (sat_l and grow_l > 0)):
                self._int_v, self._int_w = new_v, new_w
                self._clamp_integral()
        i_r, i_l = self._integral_duty()
        duty_r = max(-c.max_duty, min(c.max_duty, ff_r + p_r + i_r))
        duty_l = max(-c.max_duty, min(c.max_duty, ff_l + p_l + i_l))
        self._last = (duty_l, duty_r)
        self._sent = self._last
        return self._last

    def _follow_duties(self, keep: float, measured) -> None:
        """Run the nominal motor model over the last period on the duties sent (``keep``:
        e^(-dt/tau)), and keep the last two measured speeds."""
        for i in (0, 1):
            target = self.nominal_speed(self._sent[i])
            self._nominal[i] = target + (self._nominal[i] - target) * keep
            m = measured[i] if math.isfinite(measured[i]) else math.nan
            self._moved[i] = (self._moved[i][1], m)

    def _brake(self, keep: float) -> tuple[float, float]:
        """Duties that bring the nominal wheel speeds to 0 by the end of a period of dt:
        the target speed T with 0 = T + (s - T) keep, keep = e^(-dt/tau), clipped to the
        duty range."""
        c = self.config
        duties = []
        for i in (0, 1):
            s = self._nominal[i]
            turning = any(math.isnan(m) or m * s > 0.0 for m in self._moved[i])
            target = -s * keep / (1.0 - keep) if keep < 1.0 else 0.0
            if not turning or abs(s) < c.stop_speed_m_s:
                duties.append(0.0)
                continue
            duties.append(max(-c.max_duty, min(c.max_duty, self.feed_forward(target))))
        return duties[0], duties[1]

    def _integral_duty(self) -> tuple[float, float]:
        c = self.config
        return (c.ki * (self._int_v + c.k_omega * self._int_w),
                c.ki * (self._int_v - c.k_omega * self._int_w))

    def _clamp_integral(self) -> None:
        """Scale both integrals down so neither wheel's integral duty exceeds the limit."""
        c = self.config
        i_r, i_l = self._integral_duty()
        worst = max(abs(i_r), abs(i_l))
        if worst > c.integral_limit_duty > 0.0 or (c.integral_limit_duty == 0.0 and worst > 0):
            scale = c.integral_limit_duty / worst
            self._int_v *= scale
            self._int_w *= scale
