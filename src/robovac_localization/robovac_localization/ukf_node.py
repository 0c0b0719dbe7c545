"""ukf node: the double UKF on /imu/data, /imu/mag and /joint_states ->
/odometry/filtered, and plain wheel dead reckoning -> /odometry/wheel (the baseline it
must beat).

Both streams go through MeasurementSync, so samples are fused in stamp order however
DDS interleaves the two topics; a message older than the last one on its topic is
dropped with a warning, NaN/Inf values are dropped and counted, and the filter's
health is on /diagnostics.
"""
from __future__ import annotations

from dataclasses import fields

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import Imu, JointState, MagneticField

from robovac_sim.ros_params import Param, declare_parameters, finite, positive, run_node

from .conversions import imu_sample, mag_sample, odometry_msg, stamp_s, time_msg, wheel_sample
from .localizer import Localizer, MeasurementSync
from .models import LocalizationConfig, LocalizationConfigError

# Sensor-data QoS (best effort, as the drivers publish) with a deeper queue: a node that
# falls behind under load for a moment must not lose the samples the filter needs.
SENSOR_QOS = QoSProfile(history=qos_profile_sensor_data.history, depth=50,
                        reliability=qos_profile_sensor_data.reliability,
                        durability=qos_profile_sensor_data.durability)
_DEFAULTS = LocalizationConfig()
# Every field of LocalizationConfig is a parameter; the dataclass checks the ranges.
PARAMS = [Param(f.name, getattr(_DEFAULTS, f.name), f'LocalizationConfig.{f.name} (see models.py)',
                *((lambda v: isinstance(v, bool), 'true or false')
                  if isinstance(getattr(_DEFAULTS, f.name), bool) else (finite, 'a finite number')))
          for f in fields(LocalizationConfig)]
PARAMS += [Param('diagnostics_period_s', 1.0, 'wall seconds between /diagnostics', positive,
                 '> 0')]


class UkfNode(Node):
    def __init__(self, **kwargs):
        super().__init__('ukf', **kwargs)
        self.p = declare_parameters(self, PARAMS)
        try:
            self.config = LocalizationConfig(**{f.name: self.p[f.name]
                                                for f in fields(LocalizationConfig)})
        except LocalizationConfigError as err:
            raise SystemExit(f'ukf: {err}') from None
        self.localizer = Localizer(self.config, 'double')
        self.sync = MeasurementSync()
        self.last_stamp = {'imu': -1.0, 'wheels': -1.0, 'mag': -1.0}
        self.out_of_order = 0
        self.bad_messages = 0
        self.filtered_pub = self.create_publisher(Odometry, '/odometry/filtered', 10)
        self.wheel_pub = self.create_publisher(Odometry, '/odometry/wheel', 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(Imu, '/imu/data', self._on_imu, SENSOR_QOS)
        if self.localizer.config.use_magnetometer:
            self.create_subscription(MagneticField, '/imu/mag', self._on_mag, SENSOR_QOS)
        self.create_subscription(JointState, '/joint_states', self._on_joints, SENSOR_QOS)
        self.create_timer(self.p['diagnostics_period_s'], self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _accept(self, stream: str, t: float) -> bool:
        if t <= self.last_stamp[stream]:
            self.out_of_order += 1
            self.get_logger().warn(f'{stream} message at {t:.3f} s is not newer than the last '
                                   f'({self.last_stamp[stream]:.3f} s): ignored',
                                   throttle_duration_sec=5.0)
            return False
        self.last_stamp[stream] = t
        return True

    def _on_imu(self, msg: Imu) -> None:
        t = stamp_s(msg.header.stamp)
        if self._accept('imu', t):
            self.sync.push('imu', t, imu_sample(msg))
            self._fuse()

    def _on_mag(self, msg: MagneticField) -> None:
        t = stamp_s(msg.header.stamp)
        if self._accept('mag', t):
            self.sync.push('mag', t, mag_sample(msg))

    def _on_joints(self, msg: JointState) -> None:
        t = stamp_s(msg.header.stamp)
        wheels = wheel_sample(msg)
        if wheels is None:
            self.bad_messages += 1
            self.get_logger().warn('/joint_states lacks left_wheel_joint/right_wheel_joint '
                                   'positions: ignored', throttle_duration_sec=5.0)
            return
        if self._accept('wheels', t):
            self.sync.push('wheels', t, wheels)
            self._fuse()

    def _fuse(self) -> None:
        for sample in self.sync.pop():
            changed = self.localizer.step(sample)
            if sample.wheels is not None:
                self.wheel_pub.publish(odometry_msg(sample.t, self.localizer.wheel.state, None))
            if changed:
                self.filtered_pub.publish(odometry_msg(sample.t, self.localizer.estimate,
                                                       self.localizer.covariance))

    def _publish_diagnostics(self) -> None:
        health = self.localizer.filter.health
        status = DiagnosticStatus(name='ukf: double UKF', hardware_id='robovac')
        trouble = health.resets or health.nan_dropped or self.out_of_order or self.bad_messages
        status.level = DiagnosticStatus.WARN if trouble else DiagnosticStatus.OK
        status.message = health.last_reset or ('dropped bad input' if trouble else 'ok')
        values = {'fast_steps': health.fast_steps, 'slow_steps': health.slow_steps,
                  'nan_dropped': health.nan_dropped, 'gated': health.gated,
                  'resets': health.resets, 'standstill_updates': health.standstill_updates,
                  'heading_slips': health.heading_slips,
                  'out_of_order': self.out_of_order,
                  'stale_samples': self.sync.stale, 'bad_messages': self.bad_messages}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = time_msg(self.localizer.t or 0.0)
        self.diag_pub.publish(msg)


NODE_CLASS = UkfNode


def main(args=None):
    run_node(UkfNode, args)


if __name__ == '__main__':
    main()
