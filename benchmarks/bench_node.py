"""Benchmark (not a test): the calibration node's CPU cost and memory.

Run: .venv/bin/python benchmarks/bench_node.py [--seconds 60] [--hour-seconds 3600]

1. CPU time per second of data, 40 Hz × 1081-beam 270° scans and 100 Hz odometry: the node's
   own subscription callbacks (message conversion, odometry buffer, keyframe selection) are
   called with pre-built messages as fast as they go, the ICP worker thread matches and
   re-estimates every ``estimator.update_period``; the process CPU time (all threads) is
   divided by the seconds of data. Below 1.0 means the node keeps up on one core. The rclpy
   executor's own dispatch cost is not included (measured apart: about 0.1 ms per message).
2. Memory after an hour of simulated driving (10 Hz × 360 beams, 50 Hz odometry, generated
   in chunks): resident set size before and after, and the samples kept.
"""
from __future__ import annotations

import argparse
import resource
import time

import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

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
            node._on_odom(odometry_message(ev))
            n_odom += 1
        elif isinstance(ev, ScanEvent):
            node._on_scan(laser_scan_message(ev.scan))
            n_scan += 1
    return n_odom, n_scan


def cpu_per_data_second(seconds: float, context: Context) -> None:
    cfg = SimConfig(**LIDAR_270_40HZ, odom_rate_hz=100.0)
    t = time.perf_counter()
    stream = generate(seconds, cfg)
    messages = [odometry_message(e) if isinstance(e, OdomEvent) else laser_scan_message(e.scan)
                for e in stream if isinstance(e, (OdomEvent, ScanEvent))]
    print(f'generated {seconds:.0f} s of 40 Hz x 1081-beam data in {time.perf_counter() - t:.1f} s')
    node = make_node(context, cfg)
    try:
        cpu0, wall0 = time.process_time(), time.perf_counter()
        for msg in messages:
            (node._on_odom if hasattr(msg, 'twist') else node._on_scan)(msg)
        callbacks_cpu = time.process_time() - cpu0
        node._calibrator.worker.wait_idle(600.0)
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
        status = node._calibrator.worker.status()
        print(f'  {len(messages)} messages, {status.n_samples} samples, '
              f'{status.sequence} estimator runs')
        print(f'  CPU {cpu:.2f} s for {seconds:.0f} s of data: {cpu / seconds:.3f} s per second '
              f'of data (wall {wall:.2f} s; callbacks alone {callbacks_cpu / len(messages) * 1e3:.3f} '
              f'ms per message incl. the worker running beside them)')
    finally:
        node.destroy_node()


def memory_after(seconds: float, context: Context) -> None:
    cfg = SimConfig()
    node = make_node(context, cfg)
    try:
        before = rss_mb()
        t = time.perf_counter()
        n_odom, n_scan = feed(node, iter_events(seconds, cfg))
        node._calibrator.worker.wait_idle(600.0)
        status = node._calibrator.worker.status()
        print(f'{seconds / 3600:.2f} h of 10 Hz x 360 driving: {n_odom} odometry, {n_scan} scans, '
              f'{status.n_samples} samples kept, in {time.perf_counter() - t:.0f} s')
        print(f'  RSS {before:.0f} MB before, {rss_mb():.0f} MB after '
              f'(peak {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB)')
    finally:
        node.destroy_node()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--hour-seconds', type=float, default=3600.0)
    args = parser.parse_args()
    context = Context()
    rclpy.init(context=context, domain_id=99)
    try:
        cpu_per_data_second(args.seconds, context)
        if args.hour_seconds > 0:
            memory_after(args.hour_seconds, context)
    finally:
        rclpy.try_shutdown(context=context)


if __name__ == '__main__':
    main()
