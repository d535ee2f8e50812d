"""Benchmark (not a test): the calibration node's CPU cost and memory.

Run: .venv/bin/python benchmarks/bench_node.py [--seconds 60] [--hour-seconds 3600]
                                              [--dds-seconds 60] [--floor]

1. End to end, honestly counted: ``calibration_node`` in a process of its own, fed over DDS
   at real time by a publisher in this process (40 Hz × 1081-beam 270° scans, best effort,
   and 100 Hz odometry); the node process's CPU time (all its threads: rclpy's executor and
   deserialisation, the callbacks, the ICP worker, the re-estimations) from /proc, divided
   by the seconds of data. This is what a robot's computer pays. ``--floor`` adds the same
   for a node that only subscribes (taking the bytes, then rclpy's messages): the part no
   Python node can avoid.
2. The pipeline alone: the node's subscription callbacks called with messages deserialised
   from pre-serialised bytes as fast as they go, the ICP worker matching and re-estimating
   beside them; process CPU time divided by the seconds of data (the rclpy executor's
   dispatch is not in it).
3. Memory after an hour of simulated driving (10 Hz × 360 beams, 50 Hz odometry, generated
   in chunks): resident set size before and after, and the samples kept.
"""
from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import rclpy
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import LaserScan

from odom_laser_calib.ros.node import CalibrationNode
from odom_laser_calib.sim import LIDAR_270_40HZ, SimConfig
from odom_laser_calib.sim.node import laser_scan_message, odometry_message
from odom_laser_calib.sim.stream import OdomEvent, ScanEvent, generate, iter_events


def rss_mb() -> float:
    with open('/proc/self/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    return float('nan')


def make_node(context: Context, cfg: SimConfig) -> CalibrationNode:
    overrides = [Parameter('odometry.nominal_wheel_radius', value=cfg.nominal_wheel_radius_m),
                 Parameter('odometry.nominal_wheel_base', value=cfg.nominal_wheel_base_m),
                 Parameter('worker.queue_size', value=10000)]
    return CalibrationNode(context=context, parameter_overrides=overrides)


def feed(node: CalibrationNode, events) -> tuple[int, int]:
    n_odom = n_scan = 0
    for ev in events:
        if isinstance(ev, OdomEvent):
            node._inputs.take_odometry(odometry_message(ev))
            n_odom += 1
        elif isinstance(ev, ScanEvent):
            node._inputs.take_scan(laser_scan_message(ev.scan))
            n_scan += 1
    return n_odom, n_scan


def cpu_per_data_second(seconds: float, context: Context) -> None:
    cfg = SimConfig(**LIDAR_270_40HZ, odom_rate_hz=100.0)
    t = time.perf_counter()
    stream = generate(seconds, cfg)
    # Serialised, as DDS delivers them: rclpy's deserialisation is counted.
    messages = [(True, serialize_message(odometry_message(e))) if isinstance(e, OdomEvent)
                else (False, serialize_message(laser_scan_message(e.scan)))
                for e in stream if isinstance(e, (OdomEvent, ScanEvent))]
    print(f'generated {seconds:.0f} s of 40 Hz x 1081-beam data in {time.perf_counter() - t:.1f} s')
    node = make_node(context, cfg)
    try:
        cpu0, wall0 = time.process_time(), time.perf_counter()
        inputs = node._inputs
        for is_odometry, data in messages:
            if is_odometry:
                inputs.take_odometry(deserialize_message(data, Odometry))
            else:
                inputs.take_scan(deserialize_message(data, LaserScan))
        callbacks_cpu = time.process_time() - cpu0
        node.session.pipeline.wait_idle(600.0)
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
        status = node.session.pipeline.status()
        print(f'  {len(messages)} messages, {status.n_samples} samples, '
              f'{status.sequence} estimator runs')
        print(f'  CPU {cpu:.2f} s for {seconds:.0f} s of data: {cpu / seconds:.3f} s per second '
              f'of data (wall {wall:.2f} s; callbacks alone {callbacks_cpu / len(messages) * 1e3:.3f} '
              f'ms per message incl. the worker running beside them)')
    finally:
        node.destroy_node()


def _process_cpu_s(pid: int) -> float:
    """utime + stime of a process (all threads) [s], from /proc."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def serve_floor(kind: str) -> None:
    """The floor of any Python node: one that subscribes to the same topics, with the same
    QoS and executor as calibration_node, and does nothing with the messages. ``kind``
    'raw': the serialised bytes; 'objects': rclpy's deserialised messages (as
    calibration_node takes them)."""
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node

    from odom_laser_calib.ros.inputs import ODOMETRY_QUEUE_DEPTH, SCAN_QOS

    rclpy.init()
    node = Node('bench_floor')
    raw = kind == 'raw'
    node.create_subscription(Odometry, 'odom', lambda msg: None, ODOMETRY_QUEUE_DEPTH, raw=raw)
    node.create_subscription(LaserScan, 'scan', lambda msg: None, SCAN_QOS, raw=raw)
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():  # as calibration_node's main() spins
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def dds_events(seconds: float) -> list:
    """The odometry and scan events of ``seconds`` of 40 Hz × 1081-beam, 100 Hz driving."""
    stream = generate(seconds, SimConfig(**LIDAR_270_40HZ, odom_rate_hz=100.0))
    return [e for e in stream if isinstance(e, (OdomEvent, ScanEvent))]


def play_at_real_time(publisher, executor, events: list, pid: int, *,
                      started=None) -> tuple[float, float]:
    """Wait for the node (process ``pid``) to subscribe, publish ``events`` at their data
    pace, let it drain for 2 s; its CPU time [s] and the wall time [s] over the playback.
    ``started()`` runs just before the playback."""
    deadline = time.monotonic() + 30.0
    while not publisher.subscribed():
        executor.spin_once(timeout_sec=0.1)
        if time.monotonic() > deadline:
            raise TimeoutError('the node never subscribed')
    time.sleep(1.0)
    if started is not None:
        started()
    cpu0, wall0 = _process_cpu_s(pid), time.monotonic()
    t0_ns = events[0].available_ns
    for ev in events:
        delay = wall0 + (ev.available_ns - t0_ns) * 1e-9 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        publisher.publish(ev)
    time.sleep(2.0)  # the queue drains, the last re-estimation runs
    return _process_cpu_s(pid) - cpu0, time.monotonic() - wall0


def run_and_play(cmd: list[str], events: list, domain_id: int, *,
                 observe=None) -> tuple[float, float]:
    """Start the node ``cmd`` in a process of its own on ``domain_id``, play ``events`` to
    it from a driver node in this process (:func:`play_at_real_time`), stop both; the node
    process's CPU time [s] and the wall time [s] over the playback. ``observe(pid)`` runs
    just before and just after the playback."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from odom_laser_calib.sim.node import StreamPublisher

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    node = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    driver = Node('bench_driver', context=context)
    publisher = StreamPublisher(driver, odometry_source='odom')
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(driver)
    try:
        played = play_at_real_time(
            publisher, executor, events, node.pid,
            started=None if observe is None else lambda: observe(node.pid))
        if observe is not None:
            observe(node.pid)
        return played
    finally:
        node.terminate()
        try:
            node.wait(10)
        except subprocess.TimeoutExpired:
            node.kill()
            node.wait()
        driver.destroy_node()
        rclpy.try_shutdown(context=context)


def cpu_end_to_end(events: list, seconds: float, domain_id: int, *, floor: str = '') -> None:
    exe = Path(sys.prefix) / 'lib' / 'odom_laser_calib' / 'calibration_node'
    cmd = [str(exe)] if exe.is_file() else [sys.executable, '-m', 'odom_laser_calib.ros.node']
    if os.environ.get('OLC_BENCH_NODE'):
        cmd = os.environ['OLC_BENCH_NODE'].split()
    cmd += ['--ros-args', '-p', f'output.directory:={tempfile.mkdtemp(prefix="bench_node_")}']
    if floor:
        cmd = [sys.executable, __file__, '--serve-floor', floor]
    cpu, wall = run_and_play(cmd, events, domain_id)
    what = f'a node that only subscribes ({floor})' if floor else 'calibration_node'
    print(f'end to end over DDS, {what}: {len(events)} messages ({seconds:.0f} s of data at 1x)')
    print(f'  node process CPU {cpu:.2f} s in {wall:.1f} s: {cpu / seconds:.3f} s per second of '
          f'data ({100 * cpu / seconds:.1f} % of one core), rclpy dispatch included')


def memory_after(seconds: float, context: Context) -> None:
    cfg = SimConfig()
    node = make_node(context, cfg)
    try:
        before = rss_mb()
        t = time.perf_counter()
        n_odom, n_scan = feed(node, iter_events(seconds, cfg))
        node.session.pipeline.wait_idle(600.0)
        status = node.session.pipeline.status()
        print(f'{seconds / 3600:.2f} h of 10 Hz x 360 driving: {n_odom} odometry, {n_scan} scans, '
              f'{status.n_samples} samples kept, in {time.perf_counter() - t:.0f} s')
        print(f'  RSS {before:.0f} MB before, {rss_mb():.0f} MB after '
              f'(peak {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB)')
    finally:
        node.destroy_node()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--seconds', type=float, default=60.0,
                        help='data for the pipeline-alone measurement (0 skips it) [s]')
    parser.add_argument('--hour-seconds', type=float, default=3600.0,
                        help='drive for the memory measurement (0 skips it) [s]')
    parser.add_argument('--dds-seconds', type=float, default=60.0,
                        help='data for the end-to-end measurement over DDS (0 skips it) [s]')
    parser.add_argument('--floor', action='store_true',
                        help='with --dds-seconds: also measure a node that only subscribes, '
                        'taking the bytes and taking rclpy messages (the floor)')
    parser.add_argument('--serve-floor', choices=('raw', 'objects'), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.serve_floor:
        serve_floor(args.serve_floor)
        return
    if args.dds_seconds > 0:
        events = dds_events(args.dds_seconds)
        cpu_end_to_end(events, args.dds_seconds, domain_id=98)
        if args.floor:
            for kind in ('raw', 'objects'):
                cpu_end_to_end(events, args.dds_seconds, domain_id=98, floor=kind)
    context = Context()
    rclpy.init(context=context, domain_id=99)
    try:
        if args.seconds > 0:
            cpu_per_data_second(args.seconds, context)
        if args.hour_seconds > 0:
            memory_after(args.hour_seconds, context)
    finally:
        rclpy.try_shutdown(context=context)


if __name__ == '__main__':
    main()
