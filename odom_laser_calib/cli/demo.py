"""``odom-laser-calib demo``: the simulated robot calibrated live over ROS 2 topics.

Starts ``simulated_robot`` and ``calibration_node`` as separate processes on a private,
localhost-only DDS domain; shows progress from ``/diagnostics`` while the robot drives;
calls ``~/save`` when the drive ends; prints true value, estimate, 1σ and error for the six
parameters and where the files are. Exit status 0 only if every error is within
``--sigma-limit`` σ (3 by default).
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.io.report import format_table
from odom_laser_calib.parameters import NODE_NAME

EXIT_OK, EXIT_OUT_OF_TOLERANCE, EXIT_FAILED = 0, 1, 2
#: The demo's own DDS domain, so that it never talks to a real robot on the default one.
DEFAULT_DOMAIN_ID = 73
#: The calibration node's diagnostics status (named after its fully qualified name).
DIAGNOSTICS_NAME = f'/{NODE_NAME}: calibration'


def add_arguments(subparsers: Any) -> None:
    p = subparsers.add_parser('demo', help='calibrate the simulated robot live over ROS 2')
    p.add_argument('--duration', type=float, default=150.0,
                   help='seconds of simulated driving (default 150)')
    p.add_argument('--rate', type=float, default=3.0,
                   help='simulated seconds per wall second (default 3)')
    p.add_argument('--seed', type=int, default=7, help='simulation seed (default 7)')
    p.add_argument('--lasers', type=int, choices=(1, 2, 3), default=1,
                   help='lasers on the simulated robot (default 1): 2 adds a rear 270° '
                        'scanner at 15 Hz, 3 also a 360° one; all calibrated in one estimate')
    p.add_argument('--output', default='',
                   help='directory for the files (default: a new temporary directory)')
    p.add_argument('--sigma-limit', type=float, default=3.0,
                   help='exit 0 only if every |error| is within this many σ (default 3)')
    p.add_argument('--domain-id', type=int, default=DEFAULT_DOMAIN_ID,
                   help=f'ROS_DOMAIN_ID of the demo (default {DEFAULT_DOMAIN_ID})')
    p.add_argument('--progress-period', type=float, default=5.0,
                   help='wall seconds between progress lines (default 5)')
    p.set_defaults(run=run)


def _truth(seed: int, lasers: int = 1) -> tuple[dict[str, float], dict[str, float],
                                                dict[str, dict[str, Any]]]:
    """The six true values, the nominal ones and every laser's true pose (main first)."""
    from odom_laser_calib.sim.config import SimConfig, with_lasers
    config = with_lasers(SimConfig(seed=seed), lasers)
    return config.truth(), config.nominal(), config.laser_truths()


def _laser_parameters(lasers: dict[str, dict[str, Any]]) -> dict[str, str]:
    """The calibration node's ``scan.topics`` and ``initial.laser_poses`` for the lasers:
    the guesses are the true poses rounded to 0.1 m and 0.1 rad, as a user measures them."""
    if len(lasers) == 1:
        return {}
    topics = [t['topic'].lstrip('/') for t in lasers.values()]
    guesses = [round(t[k], 1) for t in list(lasers.values())[1:]
               for k in ('laser_x', 'laser_y', 'laser_yaw')]
    return {'scan.topics': '[' + ','.join(topics) + ']',
            'initial.laser_poses': '[' + ','.join(f'{g:.1f}' for g in guesses) + ']'}


def _environment(domain_id: int, log_dir: Path) -> dict[str, str]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_LOG_DIR=str(log_dir),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    env.pop('ROS_LOCALHOST_ONLY', None)
    return env


def _start(module: str, params: dict[str, Any], env: dict[str, str], log: Path
           ) -> subprocess.Popen:
    args = [sys.executable, '-m', module, '--ros-args']
    for name, value in params.items():
        args += ['-p', f'{name}:={value}']
    return subprocess.Popen(args, env=env, stdout=log.open('w'), stderr=subprocess.STDOUT)


class _Monitor:
    """An in-process node that watches /diagnostics and calls ~/save."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from std_srvs.srv import Trigger

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('odom_laser_calib_demo', context=self.context)
        self.latest: dict[str, str] = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self._save = self.node.create_client(Trigger, f'/{NODE_NAME}/save')
        self._trigger = Trigger
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.name == DIAGNOSTICS_NAME:
                self.latest = {kv.key: kv.value for kv in status.values}

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.1, max(deadline - time.monotonic(), 0)))

    def save(self, timeout_s: float = 60.0) -> Any:
        if not self._save.wait_for_service(timeout_sec=20.0):
            raise RuntimeError('the calibration node offers no ~/save service')
        future = self._save.call_async(self._trigger.Request())
        self.executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        if not future.done():
            raise RuntimeError('~/save did not answer')
        return future.result()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def _progress_line(elapsed_s: float, values: dict[str, str]) -> str:
    if not values:
        return f'[{elapsed_s:5.1f} s] waiting for the calibration node ...'
    est = '  '.join(f'{n}={values[n]}' for n in ('wheel_radius_left', 'wheel_radius_right',
                                                  'wheel_base', 'laser_x', 'laser_y',
                                                  'laser_yaw') if n in values)
    line = (f'[{elapsed_s:5.1f} s] {values.get("state", "?")}: '
            f'{values.get("samples_collected", "0")} samples, '
            f'{values.get("samples_used", "0")} used')
    if est:
        line += '\n          ' + est
    return line + f'\n          advice: {values.get("advice", "")}'


def run(args: argparse.Namespace) -> int:
    truth, nominal, lasers = _truth(args.seed, args.lasers)
    out = Path(args.output) if args.output else Path(tempfile.mkdtemp(prefix='odom_laser_calib_demo_'))
    out.mkdir(parents=True, exist_ok=True)
    env = _environment(args.domain_id, out / 'ros_logs')
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    print(f'odom-laser-calib demo: {args.duration:.0f} s of simulated teleop driving at '
          f'{args.rate:g}x real time, calibrated live over ROS 2 (domain {args.domain_id})')
    print(f'  nominal odometry: wheel radius {nominal["wheel_radius"] * 1e3:.1f} mm, wheel base '
          f'{nominal["wheel_base"] * 1e3:.1f} mm; the truth is hidden from the calibration node')
    node = _start('odom_laser_calib.ros.node', {
        'odometry.nominal_wheel_radius': nominal['wheel_radius'],
        'odometry.nominal_wheel_base': nominal['wheel_base'], 'output.directory': str(out),
        **_laser_parameters(lasers)}, env, out / 'calibration_node.log')
    monitor = _Monitor(args.domain_id)
    sim = None
    try:
        monitor.spin_for(2.0)  # let the node come up and subscribe before the drive starts
        sim = _start('odom_laser_calib.sim.node', {
            'duration_s': float(args.duration), 'rate_factor': float(args.rate),
            'seed': int(args.seed), 'odometry_source': 'odom', 'wait_for_subscribers': True,
            'lasers': int(args.lasers)},
            env, out / 'simulated_robot.log')
        t0 = time.monotonic()
        next_print = t0
        while sim.poll() is None:
            monitor.spin_for(0.2)
            if time.monotonic() >= next_print:
                print(_progress_line(time.monotonic() - t0, monitor.latest), flush=True)
                next_print += args.progress_period
            if node.poll() is not None:
                raise RuntimeError(f'the calibration node exited ({node.returncode}); see '
                                   f'{out / "calibration_node.log"}')
        if sim.returncode != 0:
            raise RuntimeError(f'the simulated robot failed; see {out / "simulated_robot.log"}')
        monitor.spin_for(1.0)  # the last keyframes reach the worker
        print(_progress_line(time.monotonic() - t0, monitor.latest))
        print('calling ~/save ...')
        response = monitor.save()
    except RuntimeError as exc:
        print(f'odom-laser-calib demo: {exc}', file=sys.stderr)
        return EXIT_FAILED
    finally:
        monitor.close()
        for proc in (sim, node):
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
    if not response.success:
        print(f'~/save failed: {response.message}', file=sys.stderr)
        return EXIT_FAILED
    return _report(Path(response.message), truth, args.sigma_limit,
                   lasers if args.lasers > 1 else None)


def _report(yaml_path: Path, truth: dict[str, float], sigma_limit: float,
            lasers: dict[str, dict[str, Any]] | None = None) -> int:
    doc = yaml.safe_load(yaml_path.read_text())
    est = [doc[n] for n in PARAM_NAMES]
    std = [doc['std'][n] for n in PARAM_NAMES]
    true = [truth[n] for n in PARAM_NAMES]
    print()
    print(format_table(est, std, truth=true))
    z = [abs(e - t) / s for e, t, s in zip(est, true, std)]
    for frame, t in (lasers or {}).items():
        entry = doc.get('lasers', {}).get(frame, {})
        if 'laser_x' not in entry:
            print(f'laser {frame}: not calibrated: {entry.get("left_out", "no samples")}')
            z.append(math.inf)
            continue
        errors = []
        for name in ('laser_x', 'laser_y', 'laser_yaw'):
            err = entry[name] - t[name]
            if name == 'laser_yaw':
                err = (err + math.pi) % (2 * math.pi) - math.pi
            errors.append(err / entry['std'][name])
        z += [abs(e) for e in errors]
        print(f'{frame} ({entry["topic"]}): x {entry["laser_x"] * 1e3:.1f} mm, y '
              f'{entry["laser_y"] * 1e3:.1f} mm, yaw {math.degrees(entry["laser_yaw"]):.2f}°; '
              'err/σ ' + ' '.join(f'{e:+.2f}' for e in errors))
    print(f'\nsamples used {doc["samples_used"]}, rejected {doc["samples_rejected"]}; '
          f'observability: {doc["observability"]}')
    print(f'files: {yaml_path}')
    for p in sorted(yaml_path.parent.iterdir()):
        if p != yaml_path and p.is_file() and not p.name.endswith('.log'):
            print(f'       {p}')
    worst = max(z)
    verdict = 'PASS' if worst <= sigma_limit else 'FAIL'
    print(f'{verdict}: largest error {worst:.2f} σ (limit {sigma_limit:g} σ)')
    return EXIT_OK if worst <= sigma_limit else EXIT_OUT_OF_TOLERANCE
