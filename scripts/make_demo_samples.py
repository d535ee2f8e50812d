"""Regenerate data/demo_samples.jsonl, the sample file the README's first command solves.

Run: .venv/bin/python scripts/make_demo_samples.py
Uses the tests' ground-truth generator (test/sim_samples.py): 400 keyframe intervals of mixed
teleop-like driving, 2 mm / 0.11° scan-matching noise, 4 % wheel-slip outliers. The header's
``meta.truth`` holds the true parameters so that ``solve`` prints the errors.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))
from sim_samples import TRUE_PARAMS, draw  # noqa: E402

from odom_laser_calib.core.likelihood import PARAM_NAMES  # noqa: E402
from odom_laser_calib.io.samples_file import write_samples  # noqa: E402


def main() -> None:
    d = draw(np.random.default_rng(2013), 400, outlier_fraction=0.04)
    meta = {'source': 'scripts/make_demo_samples.py (simulated, seed 2013)',
            'truth': {n: float(v) for n, v in zip(PARAM_NAMES, TRUE_PARAMS)},
            'injected_outliers': int(d.outlier.sum())}
    path = write_samples(ROOT / 'data' / 'demo_samples.jsonl', d.samples.to_list(), meta=meta)
    print(f'wrote {path}')


if __name__ == '__main__':
    main()
