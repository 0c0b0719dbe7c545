"""ament_python package robovac_bringup: builds with colcon on ROS 2 Jazzy and installs with pip."""
import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'robovac_bringup'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['config/*.yaml', 'worlds/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        (os.path.join('share', PACKAGE), ['package.xml']),
        (os.path.join('share', PACKAGE, 'config'), glob('robovac_bringup/config/*.yaml')),
        (os.path.join('share', PACKAGE, 'worlds'), glob('robovac_bringup/worlds/*.yaml')),
    ],
    # ROS 2 itself (rclpy, the message packages) is deliberately absent: on a real
    # install it comes from apt, in the venv from requirements-ros.txt.
    install_requires=['pyyaml', 'rosbags'],
    zip_safe=True,
    maintainer='robovac developers',
    maintainer_email='robovac-dev@example.com',
    description='The Python bringup script, the parameter file and the recording tools of robovac.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'bringup = robovac_bringup.bringup:main',
            'robovac-bringup = robovac_bringup.bringup:main',
            'bag_recorder = robovac_bringup.bag_recorder:main',
            'robovac-record = robovac_bringup.bag_recorder:main',
            'robovac-topic = robovac_bringup.topic_tool:main',
            'robovac-bag = robovac_bringup.bag_tools:main'
        ],
    },
)
