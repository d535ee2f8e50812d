"""Benchmark of the PL-ICP scan matcher: time per matched pair, iterations and accuracy.

Run: ``.venv/bin/python benchmarks/bench_plicp.py [--pairs N] [--profile]``

(a) 1081-beam 270° scans and (b) 360-beam 360° scans, ray-cast along a figure-eight through
the synthetic room of the tests (1 cm range noise, 3 % invalid beams), scans at 10 Hz, the
initial guess from noisy odometry (the true motion ⊕ N(0, 2 cm) per axis, N(0, 1°)); then
the real Intel Research Lab log (CARMEN, 180 beams) when ../shared/data is present, with the
SLAM-corrected poses as ground truth and their relative pose as the guess.

A pair's time is what the node spends per keyframe: ``preprocess`` of the new scan,
``ReferenceScan.build`` of it (reused when it becomes the next reference) and ``match``.
The reference C implementation (csm, release build) takes about 2.7 ms median on (a) and
0.4 ms on (b) on this kind of machine (ICP loop and its per-scan preprocessing).
"""
from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / 'test'))

from carmen import DATA_DIR, flaser_scans  # noqa: E402
from synthetic_scans import SCANNER_270, SCANNER_360, Scanner, make_scan, room_world  # noqa: E402

from odom_laser_calib.config import IcpConfig, ScanConfig  # noqa: E402
from odom_laser_calib.core import se2
from odom_laser_calib.matching import plicp
from odom_laser_calib.matching.reference import ReferenceScan
from odom_laser_calib.matching.scan import LaserScanData, preprocess  # noqa: E402

REAL_LOGS = ('intel-corrected.log.gz', 'aces-corrected.log.gz')
#: The poor first guess of the real-data runs: off by this much in a random direction, and
#: by this angle, either sign (issue 9).
POOR_GUESS_XY_M = 0.10
POOR_GUESS_THETA_RAD = np.radians(5.0)
ODOM_NOISE_XY_M = 0.02
ODOM_NOISE_THETA_RAD = np.radians(1.0)
RATE_HZ = 10.0


def figure_eight(n: int) -> np.ndarray:
    """Sensor poses (n, 3) at 10 Hz on a figure-eight in the open part of the room (up to 0.3 m/s)."""
    t = np.arange(n) / RATE_HZ
    phase = 2.0 * np.pi * t / 60.0                       # one loop per minute
    x = -0.5 + 2.6 * np.sin(phase)
    y = -0.3 + 1.2 * np.sin(2.0 * phase)
    heading = np.arctan2(np.gradient(y), np.gradient(x)) + 0.3 * np.sin(7.0 * phase)
    return np.column_stack([x, y, heading])


def synthetic_scans(scanner: Scanner, n: int, rng: np.random.Generator) -> tuple[list[LaserScanData], np.ndarray]:
    poses = figure_eight(n)
    world = room_world()
    scans = [make_scan(world, p, rng, scanner=scanner, stamp_ns=int(1e9 + i * 1e8))
             for i, p in enumerate(poses)]
    return scans, poses


def real_scans(name: str, limit: int) -> tuple[list[LaserScanData], np.ndarray] | None:
    if not (DATA_DIR / name).exists():
        return None
    pairs = list(flaser_scans(DATA_DIR / name, limit + 1))
    scans = [scan for scan, _ in pairs]
    poses = [pose for _, pose in pairs]
    return scans, np.array(poses)


def poor_guess(truth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    a = rng.uniform(0.0, 2.0 * np.pi)
    return truth + [POOR_GUESS_XY_M * np.cos(a), POOR_GUESS_XY_M * np.sin(a),
                    POOR_GUESS_THETA_RAD * rng.choice([-1.0, 1.0])]


def run(name: str, scans: list[LaserScanData], poses: np.ndarray, rng: np.random.Generator | None,
        icp: IcpConfig, scan_config: ScanConfig = ScanConfig(), repeat: int = 1,
        poor: bool = False) -> None:
    prep_ms, build_ms, match_ms, total_ms, iters, err_m, err_rad, fails = [], [], [], [], [], [], [], {}
    prev = ReferenceScan.build(preprocess(scans[0], scan_config), icp)
    for i in range(1, len(scans)):
        truth = se2.between(poses[i - 1], poses[i])
        if poor:
            guess = poor_guess(truth, rng)
        elif rng is None:
            guess = truth
        else:
            guess = truth + np.array([rng.normal(0, ODOM_NOISE_XY_M), rng.normal(0, ODOM_NOISE_XY_M),
                                      rng.normal(0, ODOM_NOISE_THETA_RAD)])
        best = None
        for _ in range(repeat):   # the minimum of a few repeats filters out scheduler noise
            t0 = time.perf_counter()
            prepared = preprocess(scans[i], scan_config)
            t1 = time.perf_counter()
            cur = ReferenceScan.build(prepared, icp)
            t2 = time.perf_counter()
            result = plicp.match(prev, cur, guess, icp)
            t3 = time.perf_counter()
            if best is None or t3 - t0 < best[3] - best[0]:
                best = (t0, t1, t2, t3)
        t0, t1, t2, t3 = best
        prep_ms.append((t1 - t0) * 1e3)
        build_ms.append((t2 - t1) * 1e3)
        match_ms.append((t3 - t2) * 1e3)
        total_ms.append((t3 - t0) * 1e3)
        prev = cur
        if not result.ok:
            fails[result.failure] = fails.get(result.failure, 0) + 1
            continue
        iters.append(result.iterations)
        d = se2.between(truth, result.pose)
        err_m.append(np.hypot(d[0], d[1]))
        err_rad.append(abs(d[2]))
    err_mm, err_deg = np.array(err_m) * 1e3, np.degrees(err_rad)
    n_failed = sum(fails.values())
    print(f'\n{name}: {len(total_ms)} pairs, {n_failed} failed ({100.0 * n_failed / len(total_ms):.1f} %) '
          f'{fails or ""}')
    print(f'  ms per pair   median {np.median(total_ms):6.3f}   mean {np.mean(total_ms):6.3f}   '
          f'p95 {np.percentile(total_ms, 95):6.3f}')
    print(f'    preprocess  median {np.median(prep_ms):6.3f}   build reference {np.median(build_ms):6.3f}'
          f'   match {np.median(match_ms):6.3f} (mean {np.mean(match_ms):.3f})')
    print(f'  iterations    median {np.median(iters):4.1f}   mean {np.mean(iters):4.1f}   max {np.max(iters)}')
    print(f'  error         median {np.median(err_mm):6.2f} mm {np.median(err_deg):7.4f} deg   '
          f'p95 {np.percentile(err_mm, 95):6.1f} mm   max {np.max(err_mm):6.1f} mm {np.max(err_deg):6.3f} deg')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--pairs', type=int, default=1000)
    parser.add_argument('--repeat', type=int, default=3, help='time each pair this many times, keep the fastest')
    parser.add_argument('--profile', action='store_true', help='cProfile the 1081-beam case')
    args = parser.parse_args()
    icp = IcpConfig()
    rng = np.random.default_rng(2008)
    print(f'numpy {np.__version__}, {args.pairs} consecutive pairs, guess noise '
          f'{ODOM_NOISE_XY_M * 100:.0f} cm / {np.degrees(ODOM_NOISE_THETA_RAD):.0f} deg, '
          f'timing = min of {args.repeat} runs per pair')
    cases = [('(a) 1081 beams, 270 deg', SCANNER_270), ('(b) 360 beams, 360 deg', SCANNER_360)]
    for name, scanner in cases:
        scans, poses = synthetic_scans(scanner, args.pairs + 1, rng)
        if args.profile:
            prof = cProfile.Profile()
            prof.enable()
            run(name, scans, poses, rng, icp, repeat=1)
            prof.disable()
            pstats.Stats(prof).sort_stats('tottime').print_stats(15)
        else:
            run(name, scans, poses, rng, icp, repeat=args.repeat)
    for name in REAL_LOGS:
        real = real_scans(name, args.pairs)
        if real is None:
            print(f'\n(real data: {DATA_DIR / name} absent, skipped)')
            continue
        scans, poses = real
        run(f'(c) {name}, 180 beams, 180 deg, guess = corrected poses', scans, poses, None, icp,
            repeat=args.repeat)
        run(f'(d) {name}, guess off by {POOR_GUESS_XY_M * 100:.0f} cm and '
            f'{np.degrees(POOR_GUESS_THETA_RAD):.0f} deg', scans, poses, np.random.default_rng(10),
            icp, repeat=args.repeat, poor=True)


if __name__ == '__main__':
    main()
