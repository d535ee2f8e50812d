"""Benchmark (not a test): is a per-sample noise model more honest and more precise than the
estimator's single noise per axis?

Run: .venv/bin/python benchmarks/noise_model.py [--real NAMES] [--seeds 1,2,3,4,5,6]
     [--no-sim] [--folds 10] [--models single,motion,speed] [--jobs 1]
(about 6 min with --jobs 2; the simulated samples are cached under /tmp/olc_noise_model;
more seeds cheaply: --real '' --seeds 7,8,...,18 --folds 0).

Today, with no given covariance, ``calibrate`` uses one (σ_x, σ_y, σ_θ) for all samples,
estimated from the residuals. The alternative models here give each sample its own variance
per component c ∈ {x, y, θ}:

- ``motion``: ``σ²_kc = a_c + b_c·|t_k|² + c_c·θ_k²``
- ``speed``:  the same ``+ d_c·v_k² + e_c·ω_k²`` (v = |t|/T, ω = |θ|/T: stamp jitter and slow
  odometry make errors that grow with speed, not with the distance),

with ``t_k, θ_k`` the measured laser motion and ``T_k`` the interval's duration. Feasible
generalised least squares: solve as today, fit the model to the inliers' squared residuals
(non-negative least squares, iteratively reweighted by 1/σ̂⁴ as for a gamma GLM: e² of a
Gaussian has standard deviation √2·σ²), pass it as the samples' ``laser_covariance`` and
re-solve; ``ITERATIONS`` times. The time offset is estimated as ``solve`` does
(``calibrate_with_time_offset``).

Scale. ``calibrate`` treats given covariances as given: it scales the parameter covariance
by the inlier χ²/dof only when that is > 1 (never shrinks), and it does not take the 6 solved
parameters off the degrees of freedom. The model is therefore passed scaled by ``SCALE``
(< 1, so that χ²/dof > 1 and the scaling always applies: the result is then independent of
the scale, σ = √(F⁻¹ · χ²/dof) of the fitted shape), and the covariance is multiplied by
n/(n − 2) per component as the single-noise estimate does (``_DOF_PER_COMPONENT``). The table
shows ``χ²/dof at scale 1``: what the estimator would see with the fitted variances passed
as they are (< 1 there would leave σ pessimistic by 1/√(χ²/dof)).

Measured, per data set and model:

- σ: the reported 1σ of each parameter (all samples);
- folds: K interleaved subsets solved with the same model (each fits its own variance
  model), spread / RMS σ per parameter (``cli.folds.run_folds``), honest within the band;
- halves: the samples split at the median ``start_ns``, each half solved;
  (p₁ − p₂) / √(σ₁² + σ₂²) per parameter (honest: |z| mostly < 2, RMS ≈ 1);
- simulation (pipeline on ``sim.generate``, with and without ±15 ms uniform scan stamp jitter
  as test/pipeline/test_gate.py): z = (estimate − truth) / σ over the seeds (RMS ≈ 1 when
  honest) and the actual error RMS against the truth.
"""
from __future__ import annotations

import argparse
import dataclasses
import pickle
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.optimize import nnls

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))

from odom_laser_calib.cli.folds import run_folds  # noqa: E402
from odom_laser_calib.config import EstimatorConfig, TimeOffsetConfig  # noqa: E402
from odom_laser_calib.core.estimator import CalibrationResult, Estimate  # noqa: E402
from odom_laser_calib.core.likelihood import PARAM_NAMES, residuals  # noqa: E402
from odom_laser_calib.core.samples import MotionSamples  # noqa: E402
from odom_laser_calib.core.time_offset import calibrate_with_time_offset, shifted  # noqa: E402
from odom_laser_calib.errors import CalibrationError  # noqa: E402
from odom_laser_calib.io.report import DISPLAY  # noqa: E402
from odom_laser_calib.io.samples_file import read_samples  # noqa: E402

REAL_DIR = Path('/tmp/olc_rl/work')
REAL = ('rover1', 'rover2', 'aces', 'aces_first_half', 'aces_second_half')
#: Pairs of data sets compared like the halves (one robot; the two halves of one log).
PAIRS = (('rover1', 'rover2'), ('aces_first_half', 'aces_second_half'))
CACHE = Path('/tmp/olc_noise_model')
DRIVE_S = 240.0
JITTER_S = 0.015
#: Regressors of each model (besides the constant).
MODELS: dict[str, tuple[str, ...]] = {
    'single': (), 'motion': ('t2', 'th2'), 'speed': ('t2', 'th2', 'v2', 'w2')}
ITERATIONS = 3
SCALE = 0.25
#: A sample's modelled variance is at least this fraction of the mean squared residual (a
#: near-zero intercept must not give still samples unbounded weight).
FLOOR = 0.05


# --- the prototype ---------------------------------------------------------------------------

def regressors(samples: MotionSamples, names: tuple[str, ...]) -> np.ndarray:
    """(N, 1 + len(names)): the constant and the named per-sample quantities, each divided by
    its mean (conditioning; the fit is invariant to it)."""
    s = samples.laser_motion
    dt = np.maximum(samples.duration_s, 1e-3)
    q = {'t2': s[:, 0] ** 2 + s[:, 1] ** 2, 'th2': s[:, 2] ** 2}
    q['v2'], q['w2'] = q['t2'] / dt ** 2, q['th2'] / dt ** 2
    cols = [np.ones(len(samples))] + [q[n] / max(float(np.mean(q[n])), 1e-300) for n in names]
    return np.stack(cols, axis=1)


def fit_variance(e2: np.ndarray, x: np.ndarray, rounds: int = 6) -> np.ndarray:
    """(P,) non-negative coefficients of ``e2 ≈ x @ c``, reweighted by 1/μ² (gamma GLM)."""
    mu = np.full(e2.shape, max(float(np.mean(e2)), 1e-300))
    floor = FLOOR * float(np.mean(e2))
    coef = np.zeros(x.shape[1])
    for _ in range(rounds):
        w = 1.0 / np.maximum(mu, floor)
        coef, _ = nnls(x * w[:, None], e2 * w)
        mu = x @ coef
    return coef


def model_covariance(samples: MotionSamples, result: CalibrationResult,
                     names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3, 3) diagonal covariances of the model fitted to ``result``'s inlier residuals,
    and the (3, P) coefficients."""
    delta = 0.0 if result.time_offset is None else result.time_offset.value_s
    moved = shifted(samples, delta) if delta else samples
    e = residuals(result.estimate.params, moved)
    inl = result.inlier_mask
    x = regressors(samples, names)
    cov = np.zeros((len(samples), 3, 3))
    coefs = []
    for c in range(3):
        e2 = e[inl, c] ** 2
        coef = fit_variance(e2, x[inl])
        cov[:, c, c] = np.maximum(x @ coef, FLOOR * float(np.mean(e2)))
        coefs.append(coef)
    return cov, np.array(coefs)


def base_solve(samples: MotionSamples) -> CalibrationResult:
    """``solve``'s solve (the time offset estimated within the samples' odometry edges)."""
    return calibrate_with_time_offset(samples, EstimatorConfig(), TimeOffsetConfig())


@dataclasses.dataclass
class Solved:
    result: CalibrationResult
    chi2_scale1: float = float('nan')   # inlier χ²/dof the fitted variances give as they are
    coefs: np.ndarray | None = None


def solve_model(samples: MotionSamples, model: str) -> Solved:
    """Today's solve ('single'), or the FGLS with the model's per-sample variances."""
    result = base_solve(samples)
    names = MODELS[model]
    if not names:
        return Solved(result)
    coefs = None
    for _ in range(ITERATIONS):
        cov, coefs = model_covariance(samples, result, names)
        result = base_solve(dataclasses.replace(samples, laser_covariance=SCALE * cov))
    chi2 = result.noise.chi2_per_dof * SCALE
    if result.noise.chi2_per_dof <= 1.0:
        raise RuntimeError('χ²/dof at the scale is not > 1: SCALE too large')
    n = result.n_inliers
    dof = n / max(n - 2, 1)
    cov6 = result.estimate.covariance * dof
    result = dataclasses.replace(result, estimate=Estimate(result.estimate.params, cov6))
    return Solved(result, chi2, coefs)


def solver(model: str) -> Callable[[MotionSamples], CalibrationResult]:
    return lambda s: solve_model(s, model).result


# --- measurements ----------------------------------------------------------------------------

def halves(samples: MotionSamples, model: str) -> np.ndarray:
    """(6,) (p₁ − p₂) / √(σ₁² + σ₂²) of the halves split at the median start stamp."""
    order = np.argsort(samples.start_ns, kind='stable')
    a, b = np.sort(order[:len(order) // 2]), np.sort(order[len(order) // 2:])
    return pair_z(solve_model(samples.subset(a), model).result,
                  solve_model(samples.subset(b), model).result)


def pair_z(r1: CalibrationResult, r2: CalibrationResult) -> np.ndarray:
    return (r1.estimate.params - r2.estimate.params) / np.hypot(r1.estimate.std,
                                                                 r2.estimate.std)


def measure(samples: MotionSamples, model: str, folds: int) -> dict:
    t0 = time.time()
    solved = solve_model(samples, model)
    out = {'params': solved.result.estimate.params, 'std': solved.result.estimate.std,
           'chi2_scale1': solved.chi2_scale1, 'coefs': solved.coefs,
           'inliers': solved.result.n_inliers, 'n': len(samples),
           'delta': solved.result.time_offset.value_s if solved.result.time_offset else 0.0}
    if folds:
        rep = run_folds(samples, folds, solver(model))
        out['fold_ratio'] = np.array([d.ratio for d in rep.dispersion])
        out['fold_spread'] = np.array([d.spread for d in rep.dispersion])
        out['fold_band'] = rep.dispersion[0].band
        out['fold_verdict'] = '; '.join(sorted({d.verdict for d in rep.dispersion}))
        out['fold_solved'] = len(rep.solved)
    if samples.start_ns is not None:
        try:
            out['halves'] = halves(samples, model)
        except CalibrationError as exc:
            out['halves_error'] = str(exc)
    out['seconds'] = time.time() - t0
    return out


def sim_samples(seed: int, jitter: bool) -> tuple[MotionSamples, np.ndarray]:
    """The pipeline's samples of a simulated 240 s drive (cached under /tmp), and the truth."""
    path = CACHE / f'sim_{seed}_{"jitter" if jitter else "clean"}.pkl'
    if path.exists():
        return pickle.loads(path.read_bytes())
    from sim_feed import feed, truth_array

    from odom_laser_calib.parameters import build_configs
    from odom_laser_calib.pipeline.calibrator import Calibrator
    from odom_laser_calib.sim import ScanEvent, SimConfig, generate
    stream = generate(DRIVE_S, SimConfig(seed=seed, scan_beams=180))
    events = stream
    if jitter:
        rng = np.random.default_rng(1000 + seed)

        def jittered(evs):
            for ev in evs:
                if isinstance(ev, ScanEvent):
                    ev = dataclasses.replace(ev, scan=dataclasses.replace(
                        ev.scan, stamp_ns=ev.scan.stamp_ns
                        + int(rng.uniform(-JITTER_S, JITTER_S) * 1e9)))
                yield ev
        events = jittered(stream)
    calibrator = Calibrator(build_configs({}), threaded=False)
    feed(calibrator, events)
    out = (MotionSamples.pack(calibrator.samples()), truth_array(stream))
    CACHE.mkdir(parents=True, exist_ok=True)
    path.write_bytes(pickle.dumps(out))
    return out


def real_samples(name: str) -> MotionSamples:
    path = REAL_DIR / f'{name}_calibration' / 'samples.jsonl'
    if not path.exists():
        raise SystemExit(f'{path} missing: regenerate with benchmarks/real_logs.py '
                         '--logs rover1,rover2,aces --halves --workdir /tmp/olc_rl/work')
    return read_samples(path)[0]


def job(spec: tuple) -> tuple:
    kind, key, model, folds = spec
    if kind == 'real':
        samples = real_samples(key)
        return spec, measure(samples, model, folds)
    seed, jitter = key
    samples, truth = sim_samples(seed, jitter)
    out = measure(samples, model, folds)
    out['truth'] = truth
    return spec, out


# --- tables ----------------------------------------------------------------------------------

def _u(i: int) -> float:
    return DISPLAY[PARAM_NAMES[i]][2]


def _label(i: int) -> str:
    label, unit, _ = DISPLAY[PARAM_NAMES[i]]
    return f'{label} [{unit}]'


def _rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x[np.isfinite(x)] ** 2)))


def print_real(name: str, res: dict[str, dict], models: list[str]) -> None:
    first = res[models[0]]
    print(f'\n== {name}: {first["n"]} samples ==')
    head = f'{"parameter":<24}' + ''.join(f'{"σ " + m:>12}' for m in models)
    if 'fold_ratio' in first:
        head += ''.join(f'{"fold " + m:>12}' for m in models)
        head += ''.join(f'{"spread " + m:>14}' for m in models[1:])
    if 'halves' in first:
        head += ''.join(f'{"halves " + m:>14}' for m in models)
    print(head)
    for i in range(6):
        line = f'{_label(i):<24}' + ''.join(f'{res[m]["std"][i] * _u(i):>12.4f}' for m in models)
        if 'fold_ratio' in first:
            line += ''.join(f'{res[m]["fold_ratio"][i]:>12.2f}' for m in models)
            line += ''.join(f'{res[m]["fold_spread"][i] / first["fold_spread"][i]:>14.2f}'
                            for m in models[1:])
        if 'halves' in first:
            line += ''.join(f'{res[m].get("halves", [np.nan] * 6)[i]:>+14.2f}' for m in models)
        print(line)
    if 'fold_ratio' in first:
        lo, hi = first['fold_band']
        print(f'fold: spread/σ of the folds; spread {models[1]}...: the folds\' spread over '
              f'{models[0]}\'s (< 1: more precise in fact)')
        print(f'folds ({first["fold_solved"]} solved, band '
              f'[{lo:.2f}, {hi:.2f}]): ' + ', '.join(
                  f'{m} {res[m]["fold_verdict"]} (ratio RMS {_rms(res[m]["fold_ratio"]):.2f})'
                  for m in models))
    if 'halves' in first:
        print('halves z RMS: ' + ', '.join(f'{m} {_rms(res[m].get("halves", [np.nan])):.2f}'
                                           for m in models))
    print('inliers: ' + ', '.join(f'{m} {res[m]["inliers"]}' for m in models)
          + '; δ [ms]: ' + ', '.join(f'{m} {res[m]["delta"] * 1e3:.1f}' for m in models)
          + '; χ²/dof at scale 1: ' + ', '.join(f'{m} {res[m]["chi2_scale1"]:.2f}'
                                                for m in models[1:]))
    for m in models[1:]:
        coefs = res[m]['coefs']
        shares = coefs / coefs.sum(axis=1, keepdims=True)   # regressors have mean 1
        names = ('const',) + MODELS[m]
        print(f'{m} variance shares (x; y; θ) of ' + '/'.join(names) + ': ' + '; '.join(
            '/'.join(f'{v:.2f}' for v in row) for row in shares))


def print_sim(jitter: bool, res: dict[int, dict[str, dict]], models: list[str]) -> None:
    seeds = sorted(res)
    print(f'\n== simulation {"with ±15 ms scan stamp jitter" if jitter else "clean stamps"}: '
          f'seeds {",".join(map(str, seeds))}, {DRIVE_S:.0f} s, '
          f'{np.mean([res[s][models[0]]["n"] for s in seeds]):.0f} samples on average ==')
    print(f'{"parameter":<24}' + ''.join(f'{"σ " + m:>11}' for m in models)
          + ''.join(f'{"err " + m:>11}' for m in models)
          + ''.join(f'{"zRMS " + m:>11}' for m in models))
    z = {m: np.array([(res[s][m]['params'] - res[s][m]['truth']) / res[s][m]['std']
                      for s in seeds]) for m in models}
    err = {m: np.array([res[s][m]['params'] - res[s][m]['truth'] for s in seeds])
           for m in models}
    std = {m: np.array([res[s][m]['std'] for s in seeds]) for m in models}
    for i in range(6):
        print(f'{_label(i):<24}'
              + ''.join(f'{_rms(std[m][:, i]) * _u(i):>11.4f}' for m in models)
              + ''.join(f'{_rms(err[m][:, i]) * _u(i):>11.4f}' for m in models)
              + ''.join(f'{_rms(z[m][:, i]):>11.2f}' for m in models))
    # Actual errors in units of the single model's σ, pooled over parameters and seeds.
    unit = std[models[0]]
    print(f'error RMS over {models[0]}\'s per parameter: ' + '; '.join(
        f'{m} ' + ' '.join(f'{_rms(err[m][:, i]) / _rms(err[models[0]][:, i]):.2f}'
                           for i in range(6))
        + f' (pooled in {models[0]}\'s σ: {_rms(err[m] / unit) / _rms(err[models[0]] / unit):.2f})'
        for m in models[1:]))
    print('all: z RMS ' + ', '.join(f'{m} {_rms(z[m]):.2f} (max |z| {np.max(np.abs(z[m])):.1f})'
                                    for m in models)
          + '; error RMS / σ RMS, mean over parameters: ' + ', '.join(
              f'{m} {np.mean([_rms(err[m][:, i]) / _rms(std[m][:, i]) for i in range(6)]):.2f}'
              for m in models))
    if 'fold_ratio' in res[seeds[0]][models[0]]:
        print('fold ratio RMS: ' + ', '.join(
            f'{m} {_rms(np.concatenate([res[s][m]["fold_ratio"] for s in seeds])):.2f}'
            for m in models) + '; fold verdicts honest: ' + ', '.join(
            f'{m} {sum(res[s][m]["fold_verdict"] == "honest" for s in seeds)}/{len(seeds)}'
            for m in models))
    if 'halves' in res[seeds[0]][models[0]]:
        print('halves z RMS: ' + ', '.join(
            f'{m} {_rms(np.concatenate([res[s][m].get("halves", [np.nan]) for s in seeds])):.2f}'
            for m in models))
    print('inliers: ' + ', '.join(
        f'{m} {np.mean([res[s][m]["inliers"] for s in seeds]):.0f}' for m in models))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--real', default=','.join(REAL))
    ap.add_argument('--seeds', default='1,2,3,4,5,6')
    ap.add_argument('--no-sim', action='store_true')
    ap.add_argument('--folds', type=int, default=10)
    ap.add_argument('--models', default='single,motion,speed')
    ap.add_argument('--jobs', type=int, default=1)
    args = ap.parse_args()
    models = args.models.split(',')
    real = [r for r in args.real.split(',') if r]
    seeds = [] if args.no_sim else [int(s) for s in args.seeds.split(',') if s]
    if seeds:   # generate (and cache) the sim samples first, in order
        for seed in seeds:
            for jitter in (False, True):
                sim_samples(seed, jitter)
    specs = [('real', r, m, args.folds) for r in real for m in models]
    specs += [('sim', (s, j), m, args.folds) for j in (False, True) for s in seeds
              for m in models]
    t0 = time.time()
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            done = dict(pool.map(job, specs))
    else:
        done = dict(job(s) for s in specs)
    CACHE.mkdir(parents=True, exist_ok=True)
    (CACHE / 'results.pkl').write_bytes(pickle.dumps(done))
    for r in real:
        print_real(r, {m: done[('real', r, m, args.folds)] for m in models}, models)
    for a, b in PAIRS:
        if a in real and b in real:
            line = []
            for m in models:
                ra = solve_model(real_samples(a), m).result
                rb = solve_model(real_samples(b), m).result
                z = pair_z(ra, rb)
                line.append(f'{m} ' + ' '.join(f'{v:+.2f}' for v in z) + f' (RMS {_rms(z):.2f})')
            print(f'\n{a} vs {b}, (p₁ − p₂)/σ per parameter: ' + '; '.join(line))
    for jitter in (False, True):
        if seeds:
            print_sim(jitter, {s: {m: done[('sim', (s, jitter), m, args.folds)] for m in models}
                               for s in seeds}, models)
    print(f'\n{time.time() - t0:.0f} s')


if __name__ == '__main__':
    main()
