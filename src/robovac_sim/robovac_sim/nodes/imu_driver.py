"""IMU driver: an MPU9250-like accelerometer, gyro and magnetometer read from the robot
body in the shared world, with bias, bias random walk and white noise (ImuModel).

/imu/data_raw is what the chip measures. /imu/data is published once the seed's
start-up calibration is done (3 s standstill, >= 30 samples, mean bias removed) and
has that bias subtracted; /imu/calibrate repeats the calibration while standing still.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu, MagneticField
from std_srvs.srv import Trigger

from ..ros_params import Param, positive
from ..sensors.imu import ImuCalibrator, ImuConfig, ImuModel
from .conversions import imu_msg, mag_msg
from .lockstep_driver import LockstepDriver, run_driver

NOISELESS_IMU = replace(
    ImuConfig(), gyro_noise_std=0.0, gyro_bias_std=0.0, gyro_bias_walk=0.0, gyro_scale_std=0.0,
    accel_noise_std=0.0, accel_bias_std=0.0, accel_bias_walk=0.0, accel_scale_std=0.0,
    mounting_tilt_std_rad=0.0, mag_noise_std_t=0.0, mag_hard_iron_std_t=0.0,
    mag_disturbance_std_t=0.0)
STANDSTILL_GYRO_RAD_S = 0.1   # raw gyro norm above this: not standing still
GRAVITY = np.array([0.0, 0.0, -9.81])
PARAMS = [
    Param('rate_hz', 20.0, 'sample rate of accelerometer, gyro and magnetometer', positive,
          '> 0'),
    Param('calibration_duration_s', 3.0, 'standstill needed by the start-up calibration',
          positive, '> 0'),
    Param('calibration_min_samples', 30, 'samples needed by the start-up calibration',
          lambda v: v >= 2, '>= 2'),
]


class ImuDriver(LockstepDriver):
    def __init__(self, world_view=None, **kwargs):
        super().__init__('imu_driver', PARAMS, world_view, **kwargs)
        self.config = ImuConfig() if self.p['noise'] else NOISELESS_IMU
        self.model = ImuModel(self.config, self.rng)
        self.calibrator = self._new_calibrator()
        self.bias = None
        self.raw_pub = self.create_publisher(Imu, '/imu/data_raw', qos_profile_sensor_data)
        self.data_pub = self.create_publisher(Imu, '/imu/data', qos_profile_sensor_data)
        self.mag_pub = self.create_publisher(MagneticField, '/imu/mag', qos_profile_sensor_data)
        self.create_service(Trigger, '/imu/calibrate', self._on_calibrate)
        self.last_sample = None
        self.prev = None        # (t, world linear velocity) for the acceleration
        self.accel_var = self.config.accel_noise_std ** 2
        self.gyro_var = self.config.gyro_noise_std ** 2

    def _new_calibrator(self) -> ImuCalibrator:
        return ImuCalibrator(min_duration_s=self.p['calibration_duration_s'],
                             min_samples=self.p['calibration_min_samples'])

    def on_tick(self, t: float) -> None:
        if not self.due(t, self.p['rate_hz']):
            return
        pose = self.view.base_pose()
        lin, ang = self.view.base_velocity()
        if self.prev is None:
            accel_world = np.zeros(3)
            dt = 1.0 / self.p['rate_hz']
        else:
            dt = max(t - self.prev[0], 1e-6)
            accel_world = (lin - self.prev[1]) / dt
        self.prev = (t, lin)
        rot = pose.rotation()
        specific_force = rot.T @ (accel_world - GRAVITY)
        sample = self.model.sample(dt, specific_force, rot.T @ ang, pose.yaw,
                                   np.array([pose.x, pose.y]))
        self.raw_pub.publish(imu_msg(t, sample.accel, sample.gyro, self.accel_var, self.gyro_var))
        self.mag_pub.publish(mag_msg(t, sample.mag, self.config.mag_noise_std_t ** 2))
        self.last_sample = sample
        if self.calibrator is not None and self.calibrator.add(t, sample):
            self.bias = self.calibrator
            b = self.bias.bias()
            self.get_logger().info(
                f'IMU calibrated on {self.calibrator.n_samples} samples over '
                f'{self.calibrator.elapsed_s:.1f} s: gyro bias {np.round(b.gyro, 4)} rad/s, '
                f'accel bias {np.round(b.accel, 3)} m/s^2')
            self.calibrator = None
        if self.bias is not None:
            fixed = self.bias.apply(sample)
            self.data_pub.publish(imu_msg(t, fixed.accel, fixed.gyro, self.accel_var,
                                          self.gyro_var))

    def _on_calibrate(self, request, response):
        moving = self.last_sample is not None and \
            np.linalg.norm(self.last_sample.gyro) > STANDSTILL_GYRO_RAD_S
        if self.calibrator is not None:
            response.success = False
            response.message = 'a calibration is already running'
        elif moving:
            response.success = False
            response.message = 'the robot is turning: stop it before calibrating'
        else:
            self.calibrator = self._new_calibrator()
            response.success = True
            response.message = (f"calibrating: keep still for {self.p['calibration_duration_s']}"
                                ' s; /imu/data keeps the old bias until it is done')
        return response


NODE_CLASS = ImuDriver


def main(args=None):
    run_driver(ImuDriver, args)


if __name__ == '__main__':
    main()
