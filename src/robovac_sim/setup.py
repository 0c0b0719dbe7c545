"""ament_python package robovac_sim: builds with colcon on ROS 2 Jazzy and installs with pip."""
import os

from setuptools import find_packages, setup

PACKAGE = 'robovac_sim'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        (os.path.join('share', PACKAGE), ['package.xml']),
    ],
    # ROS 2 itself (rclpy, the message packages) is deliberately absent: on a real
    # install it comes from apt, in the venv from requirements-ros.txt.
    install_requires=['numpy', 'scipy', 'pyyaml', 'shapely', 'pybullet'],
    zip_safe=True,
    maintainer='robovac developers',
    maintainer_email='robovac-dev@example.com',
    description='The pybullet world, the sensor drivers and the ground-truth evaluator of robovac.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'world = robovac_sim.nodes.world_node:main',
            'sonar_driver = robovac_sim.nodes.sonar_driver:main',
            'imu_driver = robovac_sim.nodes.imu_driver:main',
            'wheel_encoder_driver = robovac_sim.nodes.wheel_encoder_driver:main',
            'cliff_driver = robovac_sim.nodes.cliff_driver:main',
            'evaluator = robovac_sim.nodes.evaluator:main',
            'scripted_driver = robovac_sim.nodes.scripted_driver:main',
            'goal_sequencer = robovac_sim.nodes.goal_sequencer:main',
            'robovac-evaluate = robovac_sim.evaluation:main'
        ],
    },
)
