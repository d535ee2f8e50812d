"""Benchmark (not a test): the systematic error of scan matching, per keyframe pair.

Run: .venv/bin/python benchmarks/matching_floor.py [--scanners 270-20,270-40,360]
     [--seeds 1,2,3,4,5,6] [--minutes 40] [--cache /tmp/olc_matching_floor] [--jobs 1]
(the simulated drives are cached per scanner, seed and length; a second run with the same
options only prints the table; on an idle core about 4 min per 40-minute drive of the 270°
scanner at 20 Hz, twice that at 40 Hz).

Each drive goes through the node's pipeline as ``odom-laser-calib bag`` takes it (a
Calibrator fed in stream order: keyframes, deskew, PL-ICP, the periodic estimates steering
predictions and deskew), teleop driving in the default room, 50 Hz odometry. For every
sample clear of a wheel-slip episode (within a sweep of it: its deskew used the slipping
odometry) the error is its scan-matched laser motion minus the TRUE laser motion over the
interval of its wheel steps (the simulator's trajectory, as ``test/sim_feed.py``
``laser_motion_errors_m``), in the laser frame at the start of the interval: (x [m], y [m],
θ [rad]). Samples whose error is beyond ``OUTLIER_MADS`` robust σ on any axis (mismatches,
which the estimator's outlier rejection drops) are left out of the means.

Printed per scanner, over all seeds: the number of samples and two models of the bias,
each with its standard error from the scatter of the seeds (``std / √seeds``, so that the
correlation of consecutive samples and any seed-to-seed difference are in it):

- constant: the mean error per keyframe pair along x, y, θ, with the per-sample spread;
- the eight terms of ``core.systematic`` fitted together per drive (``e_k = D_k β``, D from
  the true motion, each axis weighted by its spread): constant x, y, θ, and in proportion
  to the sample's motion, a scale and a turn of its translation, a scale of its rotation,
  and x and y in proportion to its rotation;

and, per term, ``√(β² + se²)`` averaged over the scanners: a prior σ of which the measured
terms are about 1σ draws (what ``EstimatorConfig.matching_floor_*`` take).

Scanners: ``270-20`` and ``270-40`` are ``LIDAR_270_40HZ`` (270°, 1081 beams, 30 m) at
20 and 40 Hz, ``360`` the simulator's default (360°, 360 beams, 10 Hz, 12 m); every sweep
spins at the mirror's rate (``sweep_time_fraction`` 1: the beams of a sweep span the
scan period's share of the field of view; deskewed).
"""
from __future__ import annotations

import argparse
import math
import multiprocessing
import sys
from collections import deque
from pathlib import Path

import numpy as np

from odom_laser_calib.core import se2
from odom_laser_calib.core.systematic import BIAS_TERMS, bias_design
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.sim.config import LIDAR_270_40HZ, SimConfig
from odom_laser_calib.sim.stream import (
    OdomEvent,
    ScanEvent,
    iter_chunks,
    join_trajectories,
    laser_poses,
)

SCANNERS = {
    '270-20': dict(LIDAR_270_40HZ, scan_rate_hz=20.0),
    '270-40': dict(LIDAR_270_40HZ),
    '360': {},
}
#: Errors beyond this many robust σ (1.4826 MAD) on any axis are mismatches, not the floor.
OUTLIER_MADS = 5.0
#: The bag command's re-estimation cadence (the drives are long; the estimate barely moves).
UPDATE_MIN_GROWTH = 0.1
CACHE = Path('/tmp/olc_matching_floor')
#: Chunks of true trajectory kept for the samples still to come (a sample spans at most
#: ``keyframes.max_interval`` and waits for its scan's odometry) [chunks of about 1 s].
KEPT_CHUNKS = 12


def _cache_path(cache: Path, scanner: str, seed: int, minutes: float) -> Path:
    return cache / f'{scanner}_seed{seed}_{minutes:g}min.npz'


def simulate(args: tuple) -> Path:
    """One drive: ``(N, 3)`` errors and ``(N, 3)`` true laser motions of the samples clear of
    slip, with the samples' durations [s], cached as npz."""
    scanner, seed, minutes, cache = args
    path = _cache_path(cache, scanner, seed, minutes)
    if path.exists():
        return path
    config = SimConfig(seed=seed, **SCANNERS[scanner])
    calibrator = Calibrator(build_configs({
        'odometry.nominal_wheel_radius': config.nominal_wheel_radius_m,
        'odometry.nominal_wheel_base': config.nominal_wheel_base_m,
        'estimator.update_min_growth': UPDATE_MIN_GROWTH}))
    sweep_ns = int(config.scan_beams * config.time_increment_s * 1e9)
    errors, truths, durations = [], [], []
    slips: list = []
    recent: deque = deque(maxlen=KEPT_CHUNKS)  # the last chunks' true trajectories
    done = 0  # samples measured so far
    for chunk in iter_chunks(minutes * 60.0, config):
        recent.append(chunk.trajectory)
        slips = [ep for ep in slips if ep.end_ns > recent[0].times_ns[0]] + chunk.slip_episodes
        for ev in chunk.events:
            if isinstance(ev, OdomEvent):
                calibrator.add_odometry_pose(ev.stamp_ns, ev.pose)
            elif isinstance(ev, ScanEvent):
                calibrator.add_scan(ev.scan)
        samples = calibrator.samples(wait=False)
        if len(samples) == done:
            continue
        traj = join_trajectories(list(recent))
        for s in samples[done:]:
            end_ns = s.start_ns + int(round(float(np.sum(s.wheel_steps[:, 2])) * 1e9))
            if any(ep.start_ns <= end_ns + sweep_ns and s.start_ns <= ep.end_ns for ep in slips):
                continue
            a, b = laser_poses(traj.pose_at(np.array([s.start_ns, end_ns])), config)
            truth = se2.between(a, b)
            error = np.asarray(s.laser_motion, dtype=float) - truth
            error[2] = math.remainder(error[2], 2.0 * math.pi)
            errors.append(error)
            truths.append(truth)
            durations.append(s.duration_s)
        done = len(samples)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix('.partial.npz')
    np.savez(partial, errors=np.array(errors), truths=np.array(truths),
             durations=np.array(durations))
    partial.rename(path)
    return path


def _inliers(errors: np.ndarray) -> np.ndarray:
    med = np.median(errors, axis=0)
    robust = 1.4826 * np.median(np.abs(errors - med), axis=0)
    return np.all(np.abs(errors - med) <= OUTLIER_MADS * robust, axis=1)


def fit_terms(errors: np.ndarray, truths: np.ndarray) -> np.ndarray:
    """The terms of ``core.systematic.BIAS_TERMS`` (constant x [m], y [m], θ [rad];
    translation scale, turn, rotation scale [-]; x, y per rotation [m/rad]) fitted together to one drive's errors
    (N, 3), each axis weighted by its spread: ``e_k = D_k β``, D from the true motions."""
    d = bias_design(truths) / errors.std(axis=0)[None, :, None]
    y = errors / errors.std(axis=0)
    return np.linalg.lstsq(d.reshape(-1, len(BIAS_TERMS)), y.ravel(), rcond=None)[0]


def analyse(paths: list[Path]) -> dict:
    """Pooled over the drives: the number of samples, the per-sample spread; per drive the
    mean error (the constant model) and the terms fitted together; their means over the
    drives and standard errors (the drives' scatter / √drives)."""
    means, terms, spread, n = [], [], [], 0
    for p in paths:
        d = np.load(p)
        keep = _inliers(d['errors'])
        e, s = d['errors'][keep], d['truths'][keep]
        means.append(e.mean(axis=0))
        terms.append(fit_terms(e, s))
        spread.append(e.std(axis=0))
        n += len(e)
    means, terms = np.array(means), np.array(terms)
    k = len(paths)

    def se(x: np.ndarray) -> np.ndarray:
        return x.std(axis=0, ddof=1) / math.sqrt(k) if k > 1 else np.full(x.shape[1], np.nan)
    return {'n': n, 'drives': k, 'mean': means.mean(axis=0), 'mean_se': se(means),
            'terms': terms.mean(axis=0), 'terms_se': se(terms),
            'std': np.mean(spread, axis=0), 'seed_means': means}


#: How the terms are shown: unit name and factor from SI.
SHOWN = (('mm', 1e3), ('mm', 1e3), ('mdeg', math.degrees(1.0) * 1e3),
         ('1e-4', 1e4), ('1e-4', 1e4), ('1e-4', 1e4), ('mm/rad', 1e3), ('mm/rad', 1e3))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0],
                                 epilog='See the module docstring for the method.')
    ap.add_argument('--scanners', default='270-20,270-40,360',
                    help=f'comma-separated, of {", ".join(SCANNERS)}')
    ap.add_argument('--seeds', default='1,2,3,4,5,6', help='comma-separated simulator seeds')
    ap.add_argument('--minutes', type=float, default=40.0, help='simulated drive per seed [min]')
    ap.add_argument('--cache', type=Path, default=CACHE, help='where the drives are cached')
    ap.add_argument('--jobs', type=int, default=1, help='drives simulated in parallel')
    a = ap.parse_args(argv)
    scanners = [x for x in a.scanners.split(',') if x]
    seeds = [int(x) for x in a.seeds.split(',') if x]
    jobs = [(sc, seed, a.minutes, a.cache) for sc in scanners for seed in seeds]
    if a.jobs > 1:
        with multiprocessing.Pool(a.jobs) as pool:
            paths = pool.map(simulate, jobs)
    else:
        paths = [simulate(j) for j in jobs]
    print(f'{a.minutes:g} min of teleop per seed, seeds {seeds}; samples clear of slip and '
          f'within {OUTLIER_MADS:g} robust σ; mean ± standard error over the seeds')
    print('constant model, the mean error per keyframe pair, and per-sample spread:')
    print(f'  {"scanner":8s} {"N":>6s}  {"x [mm]":>17s} {"y [mm]":>17s} {"θ [mdeg]":>15s}'
          f'    {"σ_x [mm]":>8s} {"σ_y [mm]":>8s} {"σ_θ [mdeg]":>10s}')
    results = {sc: analyse([p for p, j in zip(paths, jobs) if j[0] == sc]) for sc in scanners}
    for sc, r in results.items():
        m, se, sd = r['mean'], r['mean_se'], r['std']
        f = np.array([u for _, u in SHOWN[:3]])
        print(f'  {sc:8s} {r["n"]:6d}  ' + ' '.join(
            f'{m[c] * f[c]:+8.4f} ± {se[c] * f[c]:6.4f}' for c in range(3))
            + '    ' + ' '.join(f'{sd[c] * f[c]:8.3f}' for c in range(3)))
    print('the terms of core.systematic fitted together (e = D β):')
    print('  ' + f'{"scanner":8s} ' + ' '.join(f'{f"{t} [{u}]":>22s}'
                                               for t, (u, _) in zip(BIAS_TERMS, SHOWN)))
    for sc, r in results.items():
        print(f'  {sc:8s} ' + ' '.join(f'{r["terms"][q] * u:+11.4f} ± {r["terms_se"][q] * u:7.4f}'
                                       for q, (_, u) in enumerate(SHOWN)))
    if len(seeds) < 2:
        return 0  # no standard errors from one seed
    rms = np.sqrt(np.mean([r['terms'] ** 2 + r['terms_se'] ** 2 for r in results.values()],
                          axis=0))
    print('  ' + f'{"√(β²+se²)":8s} ' + ' '.join(f'{rms[q] * u:21.4f} '
                                                for q, (_, u) in enumerate(SHOWN))
          + '   (RMS over the scanners: a prior σ the measurements are 1σ draws of)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
