"""Benchmark (not a test): ms per calibrate() with the default outlier rounds.

Run: .venv/bin/python benchmarks/bench_solver.py [--repeats R]
Samples are synthetic (test/sim_samples.py, 4 % wheel-slip outliers); the sample set of each
size is generated once, then solved R times; the median and the best are printed.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from sim_samples import draw  # noqa: E402

from odom_laser_calib.config import EstimatorConfig  # noqa: E402
from odom_laser_calib.core.estimator import calibrate  # noqa: E402
from odom_laser_calib.core.samples import MotionSamples  # noqa: E402


def tile(samples: MotionSamples, n: int) -> MotionSamples:
    """n samples by repeating a smaller synthetic set (generation is the slow part)."""
    idx = np.arange(n) % len(samples)
    return samples.subset(idx)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--repeats', type=int, default=7)
    parser.add_argument('--max-sub-steps', type=int, default=4,
                        help='sub-steps per sample drawn from 1..N (the node merges to ~10)')
    args = parser.parse_args()
    base = draw(np.random.default_rng(0), 5000, outlier_fraction=0.04,
                max_sub_steps=args.max_sub_steps).samples
    print(f'{np.diff(base.offsets).mean():.1f} sub-steps per sample on average')
    print(f'{"samples":>8} {"config":<22} {"median ms":>10} {"best ms":>9}')
    for n in (1_000, 10_000, 100_000):
        samples = tile(base, n) if n > len(base) else base.subset(np.arange(n))
        for label, cfg in (('outliers, refine', EstimatorConfig(refine=True)),
                           ('outliers, closed form', EstimatorConfig(refine=False))):
            times = []
            for _ in range(args.repeats if n < 100_000 else 3):
                t0 = time.perf_counter()
                calibrate(samples, cfg)
                times.append(1e3 * (time.perf_counter() - t0))
            print(f'{n:>8} {label:<22} {np.median(times):>10.1f} {min(times):>9.1f}')


if __name__ == '__main__':
    main()
