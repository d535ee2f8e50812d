"""Is σ_δ honest? Monte Carlo over simulated drives with a known laser time offset.

Each seed drives the simulated robot (180 beams, scans stamped ``--offset`` late), runs the
node's pipeline (``Calibrator``, unthreaded) and the final estimate, and records
z = (δ − truth) / σ_δ for the σ the result reports and for the two sandwich estimates of
``core.likelihood`` (the one-noise-level chain sandwich and the heteroscedasticity-
consistent one, defined here). An honest σ gives an RMS of z near 1.

    .venv/bin/python benchmarks/time_offset_mc.py --seeds 10-69 --duration 90
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from sim_feed import feed  # noqa: E402

from odom_laser_calib.core.likelihood import chain_covariance  # noqa: E402
from odom_laser_calib.core.samples import MotionSamples  # noqa: E402
from odom_laser_calib.core import time_offset as to  # noqa: E402
from odom_laser_calib.parameters import build_configs  # noqa: E402
from odom_laser_calib.pipeline.calibrator import Calibrator  # noqa: E402
from odom_laser_calib.sim import SimConfig, generate  # noqa: E402


def robust_covariance(jw: NDArray[np.float64], ew: NDArray[np.float64],
                      chained: NDArray[np.bool_]) -> NDArray[np.float64]:
    """The sandwich ``F⁻¹ M F⁻¹`` with the meat from each sample's own score
    ``g_k = J̃_kᵀ ẽ_k`` (Newey–West with one lag, heteroscedasticity-consistent):
    ``M = Σ_k g_k g_kᵀ + Σ_pairs (g_{k−1} g_kᵀ + g_k g_{k−1}ᵀ)``, scaled by N/(N − P).
    Where :func:`chain_covariance` assumes one noise level for all samples, this one holds
    when the noise differs between samples: the samples that inform a parameter most (for a
    time offset, those where the robot accelerates) may be noisier than the average. Noisier
    itself (it rests on the residuals of the informative samples only). Same arguments;
    raises numpy.linalg.LinAlgError when F is singular. Measured here, not adopted: on 60
    drives its RMS z was 1.27 against 1.17 for the chain sandwich."""
    p = jw.shape[2]
    flat = jw.reshape(-1, p)
    f_inv = np.linalg.inv(flat.T @ flat)
    g = np.einsum('nip,ni->np', jw, ew)
    meat = g.T @ g
    k = np.flatnonzero(chained)
    if k.size:
        cross = g[k - 1].T @ g[k]
        meat = meat + cross + cross.T
    n = int(np.count_nonzero(np.any(jw != 0.0, axis=(1, 2))))
    return f_inv @ meat @ f_inv * (n / max(n - p, 1))


def _seeds(text: str) -> list[int]:
    lo, _, hi = text.partition('-')
    return list(range(int(lo), int(hi or lo) + 1))


def one(seed: int, duration_s: float, offset_s: float) -> tuple[float, float, float, float]:
    """(δ error [s], reported σ, chain-sandwich σ, robust σ) of one drive."""
    stream = generate(duration_s, SimConfig(seed=seed, scan_beams=180,
                                            scan_stamp_offset_s=offset_s))
    calibrator = Calibrator(build_configs({}), threaded=False)
    feed(calibrator, stream)
    samples = calibrator.samples()
    result = calibrator.final_estimate(samples, refine=False)
    packed = MotionSamples.pack(samples)
    t = result.time_offset
    sigmas = []
    for f in (chain_covariance, robust_covariance):
        original = to.chain_covariance
        to.chain_covariance = f
        try:
            sigmas.append(float(np.sqrt(to.joint_covariance(result, packed, t.value_s)[-1, -1])))
        finally:
            to.chain_covariance = original
    return t.value_s - offset_s, t.std_s, sigmas[0], sigmas[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', default='10-39', help='seed range, e.g. 10-69')
    parser.add_argument('--duration', type=float, default=90.0, help='drive length [s]')
    parser.add_argument('--offset', type=float, default=0.03, help='true laser offset [s]')
    args = parser.parse_args()
    rows = []
    t0 = time.monotonic()
    for seed in _seeds(args.seeds):
        err, reported, chain, robust = one(seed, args.duration, args.offset)
        rows.append((err, reported, chain, robust))
        print(f'seed {seed}: error {err * 1e3:+.3f} ms, σ reported {reported * 1e3:.3f}, '
              f'chain {chain * 1e3:.3f}, robust {robust * 1e3:.3f} ms', flush=True)
    a = np.array(rows)
    print(f'\n{len(rows)} drives of {args.duration:g} s, δ {args.offset * 1e3:+.0f} ms, '
          f'{time.monotonic() - t0:.0f} s')
    print(f'RMS error {np.sqrt(np.mean(a[:, 0] ** 2)) * 1e3:.3f} ms')
    for i, name in enumerate(('reported', 'chain sandwich', 'robust sandwich'), start=1):
        z = a[:, 0] / a[:, i]
        print(f'{name:>16}: RMS σ {np.sqrt(np.mean(a[:, i] ** 2)) * 1e3:.3f} ms, '
              f'RMS z {np.sqrt(np.mean(z ** 2)):.2f}, |z| > 3: {int(np.sum(np.abs(z) > 3))}')
    z = a[:, 0] / np.maximum(a[:, 2], a[:, 3])
    print(f'{"max of the two":>16}: RMS z {np.sqrt(np.mean(z ** 2)):.2f}')


if __name__ == '__main__':
    main()
