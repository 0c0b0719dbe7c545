"""ament_python package robovac_planning: builds with colcon on ROS 2 Jazzy and installs with pip."""
import os

from setuptools import find_packages, setup

PACKAGE = 'robovac_planning'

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
    install_requires=['numpy', 'scipy', 'numba'],
    zip_safe=True,
    maintainer='robovac developers',
    maintainer_email='robovac-dev@example.com',
    description='Frontier exploration, A*, the PID controller and the mission of robovac.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'astar_planner = robovac_planning.astar_planner_node:main',
            'pid_controller = robovac_planning.pid_controller_node:main',
        ],
    },
)
