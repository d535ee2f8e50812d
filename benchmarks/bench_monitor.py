"""Benchmark (not a test): the drift monitor's CPU cost and memory (issue 19).

Run: .venv/bin/python benchmarks/bench_monitor.py [--dds-seconds 120] [--hours 1]

1. End to end, everything counted: ``monitor_node`` in a process of its own against a
   calibration.yaml of the simulated robot, fed over DDS at real time by a publisher in this
   process with 40 Hz × 1081-beam 270° scans (best effort) and 100 Hz odometry of
   navigation-like driving; the node process's CPU time (all threads: rclpy, the callbacks,
   the ICP worker, the test) from /proc over the seconds of data, and its resident memory at
   the start and the end.
2. Memory over a long drive: a :class:`~odom_laser_calib.session.monitor.MonitorSession` fed
   ``--hours`` of simulated navigation driving (10 Hz × 360 beams, 50 Hz odometry, in
   chunks); the resident set size every ten minutes of data, and the alarms at the end
   (the robot never changes: any alarm is false).
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_node import rss_mb, run_and_play  # noqa: E402

from odom_laser_calib.core.likelihood import PARAM_NAMES  # noqa: E402
from odom_laser_calib.io.reference_file import read_reference  # noqa: E402
from odom_laser_calib.parameters import build_monitor_configs  # noqa: E402
from odom_laser_calib.session.monitor import MonitorSession  # noqa: E402
from odom_laser_calib.sim import LIDAR_270_40HZ, SimConfig  # noqa: E402
from odom_laser_calib.sim.stream import OdomEvent, ScanEvent, generate, iter_chunks  # noqa: E402

#: The reference's σ (a good calibration) [m, m, m, m, m, rad].
REFERENCE_STD = np.array([5e-5, 5e-5, 3e-4, 1e-3, 1e-3, math.radians(0.05)])


def write_reference(cfg: SimConfig, directory: Path) -> Path:
    doc = {n: float(cfg.truth()[n]) for n in PARAM_NAMES}
    doc['covariance'] = np.diag(REFERENCE_STD ** 2).tolist()
    doc['nominal'] = {'wheel_radius': cfg.nominal_wheel_radius_m,
                      'wheel_base': cfg.nominal_wheel_base_m}
    path = directory / 'calibration.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def _rss_of(pid: int) -> float:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    return float('nan')


def cpu_end_to_end(seconds: float, domain_id: int) -> None:
    cfg = SimConfig(**LIDAR_270_40HZ, odom_rate_hz=100.0, driver='navigation', seed=5)
    events = [e for e in generate(seconds, cfg) if isinstance(e, (OdomEvent, ScanEvent))]
    reference = write_reference(cfg, Path(tempfile.mkdtemp(prefix='bench_monitor_')))
    exe = Path(sys.prefix) / 'lib' / 'odom_laser_calib' / 'monitor_node'
    cmd = [str(exe)] if exe.is_file() else [sys.executable, '-m',
                                            'odom_laser_calib.ros.monitor_node']
    cmd += ['--ros-args', '-p', f'monitor.reference:={reference}']
    rss: list[float] = []  # after start-up, and at the end of the playback
    cpu, wall = run_and_play(cmd, events, domain_id, observe=lambda pid: rss.append(_rss_of(pid)))
    rss0, rss1 = rss
    print(f'end to end over DDS, monitor_node: {len(events)} messages ({seconds:.0f} s of '
          f'40 Hz x 1081-beam scans and 100 Hz odometry, navigation driving, at 1x)')
    print(f'  node process CPU {cpu:.2f} s in {wall:.1f} s: {100 * cpu / seconds:.2f} % of one '
          f'core, everything counted; RSS {rss0:.0f} MB after start-up, {rss1:.0f} MB at the end')


def memory_over(hours: float) -> None:
    cfg = SimConfig(driver='navigation', seed=6)
    with tempfile.TemporaryDirectory() as tmp:
        reference, doc = read_reference(write_reference(cfg, Path(tmp)))
    configs, monitor = build_monitor_configs({})  # the monitor node's defaults
    session = MonitorSession(configs, monitor, reference, doc, threaded=False)
    print(f'memory over {hours:g} h of simulated navigation driving (10 Hz x 360 beams, '
          f'50 Hz odometry), RSS [MB] every 10 min of data:')
    next_report, t0 = 0.0, time.process_time()
    line = []
    for chunk in iter_chunks(hours * 3600.0, cfg):
        for ev in chunk.events:
            if isinstance(ev, OdomEvent):
                session.pipeline.add_odometry_pose(ev.stamp_ns, ev.pose)
            elif isinstance(ev, ScanEvent):
                session.pipeline.add_scan(ev.scan)
        t_s = (chunk.trajectory.times_ns[-1] - chunk.trajectory.times_ns[0]) * 1e-9
        next_report -= t_s
        if next_report <= 0.0:
            line.append(f'{rss_mb():.1f}')
            next_report += 600.0
    state = session.state()
    print('  ' + ' '.join(line))
    print(f'  {state.blocks} blocks, {state.samples} samples tested, '
          f'{len(session.pipeline.samples(wait=False))} kept by the pipeline; '
          f'{time.process_time() - t0:.0f} s CPU (simulator included)')
    # The robot never changed (the reference is its truth): any alarm is a false one.
    worst = max(state.parameters, key=lambda p: abs(p.z))
    print(f'  alarms: {[a.name for a in state.alarms] or "none"}; largest |z| of the drift '
          f'{abs(worst.z):.2f} ({worst.name}), largest CUSUM '
          f'{max(max(p.cusum_fraction) for p in state.parameters):.2f} of its threshold')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--dds-seconds', type=float, default=120.0)
    parser.add_argument('--hours', type=float, default=1.0)
    args = parser.parse_args()
    if args.dds_seconds > 0:
        cpu_end_to_end(args.dds_seconds, domain_id=97)
    if args.hours > 0:
        memory_over(args.hours)


if __name__ == '__main__':
    main()
