"""The installed node under load, on each executor: services called in a loop while a
simulated drive flows in, the odometry subscription re-created best effort by
``odometry.reliability: auto`` (the simulated driver publishes best effort), and a shutdown by
Ctrl-C (SIGINT) or by a service manager (SIGTERM) that exits 0 with nothing on stderr but the
node's own log. The EventsExecutor stays the default only while this passes on it.
Skipped unless a ROS 2 install with this package is sourced (``scripts/ros-check``)."""
from __future__ import annotations

import os
import signal
import time

import pytest
from ros_install.ros_cli import Started, needs_ros_install, ros2, wait_for_services

pytestmark = needs_ros_install

NODE = '/stress/calib'
#: Wall time the service loop runs while data flows [s], and each call's answer timeout [s]
#: (answers take 0.1-0.5 s at most on a 2-core machine running two other suites).
LOOP_S, CALL_TIMEOUT_S = 20.0, 30.0
#: After a call is not answered in CALL_TIMEOUT_S, how much longer the test waits to tell a
#: late answer (a node that fell behind) from none (a lost request or answer) [s].
LATE_S = 60.0
#: Service calls the loop must have answered at least (about 20 a second on an idle machine).
MIN_CALLS = 40


def _unanswered(executor, client, request, future, name: str) -> str:
    """Why the call ``future`` of ``name`` has no answer: a late one or none, and whether
    the node answers the same request again."""
    start = time.monotonic()
    executor.spin_until_future_complete(future, timeout_sec=LATE_S)
    late = f'it came {CALL_TIMEOUT_S + time.monotonic() - start:.1f} s after the call' \
        if future.done() else f'none within {CALL_TIMEOUT_S + LATE_S:g} s'
    again = client.call_async(request)
    executor.spin_until_future_complete(again, timeout_sec=CALL_TIMEOUT_S)
    return (f'{name} did not answer within {CALL_TIMEOUT_S} s ({late}); the same request '
            f'again: {"answered" if again.done() else "not answered either"}')


def _call_in_a_loop(domain_id: int, seconds: float) -> dict[str, int]:
    """Freeze, unfreeze, save and parameter reads as fast as they are answered."""
    import rclpy
    from rcl_interfaces.srv import GetParameters
    from std_srvs.srv import SetBool, Trigger

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node('stress_caller', context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    clients = {'freeze': (node.create_client(SetBool, f'{NODE}/freeze'), SetBool),
               'save': (node.create_client(Trigger, f'{NODE}/save'), Trigger),
               'get_parameters': (node.create_client(GetParameters,
                                                     f'{NODE}/get_parameters'), GetParameters)}
    answered = {name: 0 for name in clients}
    try:
        for client, _ in clients.values():
            assert client.wait_for_service(timeout_sec=CALL_TIMEOUT_S)
        deadline, i = time.monotonic() + seconds, 0
        while time.monotonic() < deadline:
            name = ('freeze', 'freeze', 'get_parameters', 'save')[i % 4]
            client, srv = clients[name]
            request = srv.Request()
            if name == 'freeze':
                request.data = i % 8 == 0
            elif name == 'get_parameters':
                request.names = ['convergence.min_samples', 'calibration.samples']
            future = client.call_async(request)
            executor.spin_until_future_complete(future, timeout_sec=CALL_TIMEOUT_S)
            if not future.done():
                raise AssertionError(_unanswered(executor, client, request, future, name))
            answered[name] += 1
            i += 1
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return answered


@pytest.mark.parametrize('executor,stop_signal', [('events', signal.SIGINT),
                                                  ('events', signal.SIGTERM),
                                                  ('single', signal.SIGINT)])
def test_services_in_a_loop_while_data_flows_then_shutdown(env, tmp_path, executor, stop_signal):
    prefix = ros2(env, 'pkg', 'prefix', 'odom_laser_calib').stdout.strip()
    node = Started(env, [os.path.join(prefix, 'lib', 'odom_laser_calib', 'calibration_node'),
                         '--ros-args', '-r', '__ns:=/stress', '-r', '__node:=calib',
                         '-p', f'executor:={executor}', '-p', 'odometry.reliability:=auto',
                         '-p', f'output.directory:={tmp_path / "out"}'], tmp_path, 'node')
    sim = None
    try:
        wait_for_services(env, [f'{NODE}/save'], node)
        sim = Started(env, [os.path.join(prefix, 'lib', 'odom_laser_calib', 'simulated_robot'),
                            '--ros-args', '-r', '__ns:=/stress', '-p', 'duration_s:=120.0',
                            '-p', 'rate_factor:=3.0', '-p', 'odometry_source:=odom',
                            '-p', 'odom_best_effort:=true'], tmp_path, 'sim')
        try:
            answered = _call_in_a_loop(int(env['ROS_DOMAIN_ID']), LOOP_S)
        except AssertionError as exc:
            raise AssertionError(f'{exc}\n{node.output()[-3000:]}') from exc
        assert sum(answered.values()) >= MIN_CALLS, answered
        assert node.proc.poll() is None, node.output()[-3000:]
    finally:
        if sim is not None:
            sim.stop(signal.SIGINT)
        status = node.stop(stop_signal)
    out = node.output()
    assert status == 0, out[-3000:]
    assert 'subscribed best effort' in out, out[-3000:]
    assert 'Traceback' not in out and 'terminate called' not in out, out[-3000:]
    assert node.err_path.read_text().strip() == '' or all(
        line.startswith('[') for line in node.err_path.read_text().splitlines()), \
        node.err_path.read_text()[-3000:]
