"""The plausibility gate's table: honest, noisy and wrong inputs from one simulated drive
through the pipeline, each with what the gate (or the solver) says.

    .venv/bin/python benchmarks/gate_cases.py [--duration 240] [--seed 3]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from wrong_inputs import WRONG_CASES, pipeline_samples, scan_stamps_moved  # noqa: E402

from odom_laser_calib.config import EstimatorConfig, TimeOffsetConfig  # noqa: E402
from odom_laser_calib.core.plausibility import assess_plausibility  # noqa: E402
from odom_laser_calib.core.time_offset import calibrate_with_time_offset  # noqa: E402
from odom_laser_calib.errors import CalibrationError  # noqa: E402
from odom_laser_calib.sim import SimConfig, generate  # noqa: E402


def _row(name: str, samples, nominal: dict) -> str:
    try:
        result = calibrate_with_time_offset(samples, EstimatorConfig(), TimeOffsetConfig())
    except CalibrationError as exc:
        return f'| {name} | refused by the solver: {exc} |'
    verdict = assess_plausibility(result, **nominal)
    fit, noise = result.fit, result.noise
    numbers = (f'unexplained {fit.unexplained_rotation:.2%} / {fit.unexplained_translation:.2%}, '
               f'σ {noise.std[0] * 1e3:.1f} / {noise.std[1] * 1e3:.1f} mm, '
               f'{np.rad2deg(noise.std[2]):.2f}°, δ {result.time_offset.value_s * 1e3:+.1f} ms')
    return f'| {name} | {numbers} | {verdict.summary()} |'


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=240.0, help='drive [s]')
    parser.add_argument('--seed', type=int, default=3)
    args = parser.parse_args()
    config = SimConfig(seed=args.seed, scan_beams=180)
    nominal = {'nominal_wheel_radius_m': config.nominal_wheel_radius_m,
               'nominal_wheel_base_m': config.nominal_wheel_base_m}
    stream = generate(args.duration, config)
    honest = pipeline_samples(stream)
    print(_row('honest', honest, nominal))
    rng = np.random.default_rng(5)
    print(_row('scan stamps ±15 ms jitter', pipeline_samples(scan_stamps_moved(
        stream, lambda _: int(rng.uniform(-0.015, 0.015) * 1e9))), nominal))
    for name, (make, _) in WRONG_CASES.items():
        print(_row(name, *make(honest, nominal)))
    for ahead_s in (0.5, 2.0):
        print(_row(f'scans on a clock {ahead_s:g} s ahead', pipeline_samples(
            scan_stamps_moved(stream, lambda _: int(ahead_s * 1e9))), nominal))


if __name__ == '__main__':
    main()
