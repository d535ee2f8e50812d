"""launch_testing: the package's launch file started twice, in /robot1 and /robot2, as a user
with two robots on one network does. Each instance offers its own services and publishes its
own diagnostics; freezing one leaves the other collecting; both exit cleanly on shutdown.
Runs under ``colcon test`` / ``launch_test`` on a ROS 2 install (``scripts/ros-check``);
skipped where launch_testing is not installed."""
from __future__ import annotations

import os
import tempfile
import time
import unittest

import pytest

pytest.importorskip('launch_testing', reason='launch_testing is not installed (scripts/ros-check '
                                             'runs this on a ROS 2 install)')
import launch_testing  # noqa: E402
import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
import rclpy  # noqa: E402
from ament_index_python.packages import get_package_share_directory  # noqa: E402
from dds_domain import claim_domain_id  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

from launch import LaunchDescription  # noqa: E402
from launch.actions import IncludeLaunchDescription, SetEnvironmentVariable  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402

NAMESPACES = ('/robot1', '/robot2')
NODE_NAME = 'odom_laser_calib'
#: How long the instances may take to offer their services and publish diagnostics [s].
START_TIMEOUT_S = 60.0
#: The ROS_HOME of the launched nodes: their default output directories go under it.
ROS_HOME = tempfile.mkdtemp(prefix='odom_laser_calib_launch_test_')
#: The DDS domain of the launched nodes and of this test's node (claimed for this process).
DOMAIN_ID = claim_domain_id()


@pytest.mark.launch_test
def generate_test_description():
    launch_file = os.path.join(get_package_share_directory('odom_laser_calib'), 'launch',
                               'calibration.launch.py')
    instances = [IncludeLaunchDescription(PythonLaunchDescriptionSource(launch_file),
                                          launch_arguments={'namespace': ns}.items())
                 for ns in NAMESPACES]
    return LaunchDescription([SetEnvironmentVariable('ROS_HOME', ROS_HOME),
                              SetEnvironmentVariable('ROS_DOMAIN_ID', str(DOMAIN_ID)), *instances,
                              launch_testing.actions.ReadyToTest()])


class TestTwoNamespacedInstances(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.context = rclpy.Context()
        rclpy.init(context=cls.context, domain_id=DOMAIN_ID)
        cls.node = rclpy.create_node('launch_test_probe', context=cls.context)
        cls.executor = rclpy.executors.SingleThreadedExecutor(context=cls.context)
        cls.executor.add_node(cls.node)
        cls.statuses = {}
        cls.node.create_subscription(DiagnosticArray, '/diagnostics', cls._on_diagnostics, 50)

    @classmethod
    def tearDownClass(cls):
        cls.executor.shutdown()
        cls.node.destroy_node()
        rclpy.try_shutdown(context=cls.context)

    @classmethod
    def _on_diagnostics(cls, msg):
        for status in msg.status:
            cls.statuses[status.name] = {kv.key: kv.value for kv in status.values}

    def _spin_until(self, condition, what):
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.1)
            if condition():
                return
        self.fail(f'{what} not within {START_TIMEOUT_S:g} s')

    def _call(self, srv_type, name, request):
        client = self.node.create_client(srv_type, name)
        try:
            self._spin_until(client.service_is_ready, f'service {name}')
            future = client.call_async(request)
            self._spin_until(future.done, f'an answer from {name}')
            return future.result()
        finally:
            self.node.destroy_client(client)

    def test_each_instance_has_its_services_and_diagnostics(self):
        names = [f'{ns}/{NODE_NAME}' for ns in NAMESPACES]
        status_names = [f'{n}: calibration' for n in names]
        self._spin_until(lambda: all(s in self.statuses for s in status_names),
                         'diagnostics from both instances')
        frozen = self._call(SetBool, f'{names[0]}/freeze', SetBool.Request(data=True))
        self.assertTrue(frozen.success, frozen.message)
        # robot1 reports frozen, robot2 is still collecting: the two are kept apart
        self.statuses.clear()
        self._spin_until(lambda: all(s in self.statuses for s in status_names),
                         'fresh diagnostics from both instances')
        self.assertEqual(self.statuses[status_names[0]].get('state'), 'frozen',
                         self.statuses[status_names[0]])
        self.assertNotEqual(self.statuses[status_names[1]].get('state'), 'frozen',
                            self.statuses[status_names[1]])
        save = self._call(Trigger, f'{names[1]}/save', Trigger.Request())
        self.assertFalse(save.success)  # no data: refused with the reason, node still up
        self.assertIn('samples', save.message)
        self._spin_until(lambda: set(names) <= {
            f'{ns.rstrip("/")}/{n}' for n, ns in self.node.get_node_names_and_namespaces()},
            'both nodes in the graph after the calls')


@launch_testing.post_shutdown_test()
class TestShutdown(unittest.TestCase):

    def test_both_instances_exit_cleanly(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info)
