"""The ``env`` fixture of the real-install tests: the sourced ROS 2 on a private localhost DDS
domain per test module, ROS_HOME under the test's tmp_path, and the ros2 daemon that the CLI
starts for that domain stopped afterwards (it would outlive the test run)."""
from __future__ import annotations

import os
import zlib

import pytest
from ros_install.ros_cli import ros2, ros_env


@pytest.fixture
def env(request, tmp_path):
    domain_id = 120 + (os.getpid() + zlib.crc32(request.module.__name__.encode())) % 80
    environment = ros_env(tmp_path, domain_id)
    yield environment
    ros2(environment, 'daemon', 'stop', check=False)
