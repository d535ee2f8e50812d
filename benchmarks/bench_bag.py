"""Benchmark (not a test): calibration from a bag, the ``odom-laser-calib bag`` verb's work.

Run: .venv/bin/python benchmarks/bench_bag.py [--duration 600] [--format sqlite3|mcap|ros1]
     [--source odom|joint_states] [--seed 0] [--scanner 360|270 [--scan-rate 20]] [--keep DIR]
     [--samples-out FILE]
     .venv/bin/python benchmarks/bench_bag.py --samples-in FILE [--set NAME=VALUE ...]

Records a simulated drive (default 10 minutes: 10 Hz × 360-beam 360° scans, 50 Hz odometry
and joint states) into a bag in a temporary directory, then calibrates it with
:func:`odom_laser_calib.bag.calibrate_bag` (the node's pipeline in one thread) and prints the
wall time split:

- reading: rosbags reading and deserialising the messages, and converting them;
- pipeline: keyframe selection, deskew, PL-ICP (everything the Calibrator does), *less* the
  periodic re-estimates it runs every ``estimator.update_period`` of data time;
- estimator: those periodic re-estimates, and the final (ML-refined) estimate;
- and the error of the estimate against the ground truth in σ;
- the matching floor (``core.systematic``): the error in σ without and with it, and how
  much it widens each σ (:func:`joint_with_floor`).

The estimator time inside the pipeline is measured by wrapping the worker's
``calibrate_with_time_offset``.
Wall and process CPU time are both printed: on a loaded machine wall time exceeds CPU time.
Target: a 10-minute drive in under 30 s.
"""
from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

import odom_laser_calib.pipeline.worker as worker_module
from odom_laser_calib.config import BAG_UPDATE_MIN_GROWTH
from odom_laser_calib.core import time_offset
from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.likelihood import N_PARAMS, PARAM_NAMES, jacobian
from odom_laser_calib.core.noise import SampleNoise
from odom_laser_calib.core.samples import MotionSamples
from odom_laser_calib.core.systematic import systematic_covariance
from odom_laser_calib.io.samples_file import read_samples, write_samples
from odom_laser_calib.io.bag_truth import truth_sidecar_path
from odom_laser_calib.io.params_file import parse_params
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.session.bag import calibrate_bag
from odom_laser_calib.sim import SimConfig, iter_events
from odom_laser_calib.sim.bag import write_sim_bag
from odom_laser_calib.sim.config import LIDAR_270_40HZ

TARGET_S = 30.0


class TimedEstimator:
    """Wraps the worker's calibrate_with_time_offset: counts the periodic re-estimates and
    their wall time."""

    def __init__(self) -> None:
        self.calls, self.seconds = 0, 0.0
        self._inner = worker_module.calibrate_with_time_offset

    def __call__(self, *args, **kwargs):
        t = time.perf_counter()
        try:
            return self._inner(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - t
            self.calls += 1


def joint_with_floor(result: CalibrationResult, samples: MotionSamples
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The six's covariance without and with the matching floor: the estimate's (which has
    it: the estimator's 6×6, or with δ estimated the marginal of
    ``time_offset.joint_covariance``'s 7×7) less the floor's share, and as it is."""
    offset = result.time_offset
    params, inliers = result.estimate.params, result.inlier_mask
    delta = offset.value_s if offset is not None else 0.0
    moved = time_offset.shifted(samples, delta) if delta else samples
    noise = SampleNoise.diagonal(np.asarray(result.noise.std), len(samples)) \
        if samples.laser_covariance is None else \
        SampleNoise.from_covariance(samples.laser_covariance)   # as joint_covariance's
    if offset is not None and offset.estimated:
        j = np.concatenate([jacobian(params, moved),
                            time_offset.offset_jacobian(params, samples, delta)[..., None]],
                           axis=2)
        joint = time_offset.joint_covariance(result, samples, delta)
        jw = noise.whiten(j) * inliers[:, None, None]
        added = systematic_covariance(jw, noise, moved.laser_motion, result.matching_floor)
        return (joint - added)[:N_PARAMS, :N_PARAMS], joint[:N_PARAMS, :N_PARAMS]
    jw = noise.whiten(jacobian(params, moved)) * inliers[:, None, None]
    added = systematic_covariance(jw, noise, moved.laser_motion, result.matching_floor)
    return result.estimate.covariance - added, result.estimate.covariance


def print_floor(result: CalibrationResult, samples: MotionSamples, truth: np.ndarray) -> None:
    """The error [mm, °] and in σ without and with the matching floor, and how much the
    floor widens each σ."""
    plain, floored = joint_with_floor(result, samples)
    error = result.estimate.params - truth
    shown = np.array([1e3, 1e3, 1e3, 1e3, 1e3, np.degrees(1.0)])
    print('error [mm, °]:  ' + ', '.join(f'{n} {e:+.4f}' for n, e in zip(PARAM_NAMES, error * shown)))
    for name, cov in (('without the floor', plain), ('with the floor', floored)):
        std = np.sqrt(np.diag(cov))
        print(f'{name:18s} σ [mm, °]: ' + ', '.join(f'{s:.4f}' for s in std * shown)
              + '; error / σ: ' + ', '.join(f'{e:+.2f}' for e in error / std))
    widen = np.sqrt(np.diag(floored) / np.diag(plain)) - 1.0
    print('the floor widens σ by ' + ', '.join(f'{n} {100 * w:.1f} %'
                                               for n, w in zip(PARAM_NAMES, widen)))


def solve_saved(path: str, configs: dict) -> None:
    """``--samples-in``: the final estimate on a samples file that ``--samples-out`` wrote
    (its ``meta.truth``), as ``calibrate_bag`` takes it, and the floor's report."""
    samples, meta = read_samples(path)
    packed = samples if isinstance(samples, MotionSamples) else MotionSamples.pack(samples)
    estimator = dataclasses.replace(configs['estimator'],
                                    refine=configs['estimator'].refine_on_save)
    t = time.perf_counter()
    result = time_offset.calibrate_with_time_offset(packed, estimator, configs['time_offset'])
    truth = np.array([meta['truth'][n] for n in PARAM_NAMES])
    print(f'{path}: {result.n_samples} samples ({result.n_inliers} inliers), solved in '
          f'{time.perf_counter() - t:.1f} s; time offset {result.time_offset.value_s * 1e3:+.2f}'
          f' ± {result.time_offset.std_s * 1e3:.2f} ms')
    print_floor(result, packed, truth)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=600.0, help='simulated drive [s]')
    ap.add_argument('--format', choices=('sqlite3', 'mcap', 'ros1'), default='sqlite3')
    ap.add_argument('--source', choices=('odom', 'joint_states'), default='odom')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--scanner', choices=('360', '270'), default='360',
                    help='360: 10 Hz x 360 beams; 270: LIDAR_270_40HZ at --scan-rate')
    ap.add_argument('--scan-rate', type=float, default=20.0, help='scan rate of --scanner 270 [Hz]')
    ap.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                    help='a node parameter for the calibration (a YAML value, checked as in a '
                    'params file), e.g. estimator.update_period=6')
    ap.add_argument('--bag-growth', type=float, default=BAG_UPDATE_MIN_GROWTH,
                    help='re-estimate once the samples grew by this fraction, at least '
                    '(the bag command: %(default)s)')
    ap.add_argument('--samples-out', default=None, help='write the motion samples to this '
                    'file (odom-laser-calib solve reads it)')
    ap.add_argument('--samples-in', default=None, help='no drive: solve the samples of this '
                    'file (written by --samples-out) with the --set parameters, and report')
    ap.add_argument('--keep', default=None, help='write the bag into this directory and keep '
                    'it (a later run with the same options reuses it)')
    args = ap.parse_args()
    if args.samples_in:
        overrides = {name: yaml.safe_load(value)
                     for name, value in (item.split('=', 1) for item in args.set)}
        solve_saved(args.samples_in, build_configs(parse_params(
            {'/**': {'ros__parameters': overrides}}, source='--set')))
        return

    scanner = {} if args.scanner == '360' else {**LIDAR_270_40HZ, 'scan_rate_hz': args.scan_rate}
    config = SimConfig(seed=args.seed, **scanner)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.keep) if args.keep else Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        rate = '' if args.scanner == '360' else f'_{args.scan_rate:g}hz'
        stem = f'drive_{args.format}_{args.scanner}{rate}_{args.duration:g}s_seed{args.seed}'
        suffix = '.bag' if args.format == 'ros1' else ''
        path = root / (stem + suffix)
        if path.exists():
            print(f'bag: {path}, kept from an earlier run with the same options')
        else:
            # Written under another name first, so that an interrupted run leaves no bag
            # that a later run would take for a whole one.
            partial = root / (stem + '.partial' + suffix)
            t = time.perf_counter()
            info = write_sim_bag(partial, iter_events(args.duration, config), fmt=args.format,
                                 config=config)
            record_s = time.perf_counter() - t
            partial.rename(path)
            if truth_sidecar_path(partial).exists():
                truth_sidecar_path(partial).rename(truth_sidecar_path(path))
            size_mb = sum(f.stat().st_size for f in ([path] if path.is_file() else path.iterdir())
                          ) / 2**20
            print(f'bag: {path.name}, {args.duration:g} s simulated, {sum(info.counts.values())} '
                  f'messages ({", ".join(f"{k} {v}" for k, v in info.counts.items())}), '
                  f'{size_mb:.1f} MiB; recorded in {record_s:.1f} s')

        timed = TimedEstimator()
        worker_module.calibrate_with_time_offset = timed
        try:
            overrides = {name: yaml.safe_load(value)
                         for name, value in (item.split('=', 1) for item in args.set)}
            values = parse_params({'/**': {'ros__parameters': overrides}}, source='--set')
            configs = build_configs({'odometry.source': args.source, **values})
            t, c = time.perf_counter(), time.process_time()
            run = calibrate_bag(path, configs, update_min_growth=args.bag_growth)
            wall_s, cpu_s = time.perf_counter() - t, time.process_time() - c
        finally:
            worker_module.calibrate_with_time_offset = timed._inner

    tm = run.timings
    pipeline_only = tm.pipeline_s - timed.seconds
    estimator = timed.seconds + tm.final_estimate_s
    truth = np.array([config.truth()[n] for n in PARAM_NAMES])
    err_sigma = (run.result.estimate.params - truth) / run.result.estimate.std
    icp_failures = sum(v for k, v in run.counts.items() if k.startswith('icp_'))
    print(f'calibrated from {args.source}: {run.result.n_samples} samples '
          f'({run.result.n_inliers} inliers), {icp_failures} ICP failures')
    print(f'wall time {wall_s:.2f} s, CPU {cpu_s:.2f} s (target < {TARGET_S:g} s: '
          f'{"met" if wall_s < TARGET_S else "MISSED"})')
    print(f'  reading + deserialising + converting   {tm.read_s:7.2f} s')
    print(f'  pipeline (keyframes, deskew, PL-ICP)    {pipeline_only:7.2f} s')
    print(f'  estimator, periodic ({timed.calls:4d} runs)       {timed.seconds:7.2f} s')
    print(f'  estimator, final (refined)              {tm.final_estimate_s:7.2f} s')
    print(f'  estimator total                         {estimator:7.2f} s')
    print('error / σ: ' + ', '.join(f'{n} {e:+.2f}' for n, e in zip(PARAM_NAMES, err_sigma)))
    print_floor(run.result, MotionSamples.pack(run.samples), truth)
    if args.samples_out:
        write_samples(args.samples_out, run.samples, meta={'truth': config.truth()})
        print(f'samples: {args.samples_out}')


if __name__ == '__main__':
    main()
