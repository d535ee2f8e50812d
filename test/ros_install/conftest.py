"""The ``env`` fixture of the real-install tests: the sourced ROS 2 on a private localhost DDS
domain per test module (claimed: no other test process on the machine has it), ROS_HOME
under the test's tmp_path, and the ros2 daemon that the CLI starts for that domain stopped
afterwards (it would outlive the test run)."""
from __future__ import annotations

import pytest
from dds_domain import claim_domain_id
from ros_install.ros_cli import ros2, ros_env

_domains: dict[str, int] = {}  # test module → its domain


@pytest.fixture
def env(request, tmp_path):
    module = request.module.__name__
    if module not in _domains:
        _domains[module] = claim_domain_id()
    domain_id = _domains[module]
    environment = ros_env(tmp_path, domain_id)
    yield environment
    ros2(environment, 'daemon', 'stop', check=False)
