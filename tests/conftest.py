"""Fixtures shared by the suite's in-process node tests."""
from __future__ import annotations

import os
import random
import time

import pytest


@pytest.fixture(scope='module')
def context():
    """One rclpy context per test module on a random ROS domain, discovery kept on this
    host, so in-process node tests never cross each other or a parallel run."""
    rclpy = pytest.importorskip('rclpy')
    domain = random.Random(os.getpid() ^ time.time_ns()).randint(100, 200)
    saved = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    yield ctx
    rclpy.shutdown(context=ctx)
    if saved is None:
        os.environ.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
    else:
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = saved
