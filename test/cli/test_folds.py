"""solve --folds K: the band of the spread/σ ratio, the verdicts against known truth (honest
σ, deflated, inflated, duplicated samples), folds that cannot be solved, text and JSON."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from repo import ROOT
from scipy.stats import chi2
from sim_samples import NOISE_STD, draw

from odom_laser_calib.cli.folds import (
    HONEST,
    OPTIMISTIC,
    PESSIMISTIC,
    dispersion,
    fold_indices,
    overall_verdict,
    ratio_band,
    run_folds,
)
from odom_laser_calib.cli.main import EXIT_OK, main, solve_samples
from odom_laser_calib.config import EstimatorConfig, FoldsConfig
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.core.samples import MotionSample, MotionSamples

K = 10
#: Monte Carlo trials of the band test, and how far (in binomial standard errors) the
#: fraction of all-honest trials may fall below the band probability.
BAND_TRIALS = 1000
BAND_SE_TOL = 3.0
#: Factor by which σ is misreported in the synthetic and simulated cases.
MISREPORT = 10.0
#: Deflated given covariances, rescaled by χ²/dof, give the true covariances' spread/σ
#: within this fraction (each fold's χ²/dof has about 10 % noise at 60 samples).
RESCALE_TOL = 0.1
#: Samples of the simulated sets (K folds of 60).
N_SIM = 600
#: Copies of each sample when duplicates are not dropped.
COPIES = 10


def _solve(samples):
    return solve_samples(samples, EstimatorConfig())


def test_folds_interleave_the_samples():
    folds = fold_indices(23, 4)
    assert [f.tolist()[:3] for f in folds] == [[0, 4, 8], [1, 5, 9], [2, 6, 10], [3, 7, 11]]
    assert sorted(np.concatenate(folds).tolist()) == list(range(23))


def test_band_is_the_bonferroni_chi2_band():
    lo, hi = ratio_band(K)
    tail = (1 - FoldsConfig().band_probability) / (2 * len(PARAM_NAMES))
    assert lo == pytest.approx(np.sqrt(chi2.ppf(tail, K - 1) / (K - 1)))
    assert hi == pytest.approx(np.sqrt(chi2.ppf(1 - tail, K - 1) / (K - 1)))
    assert 0.4 < lo < 0.45 and 1.6 < hi < 1.7  # K = 10: [0.43, 1.64]
    with pytest.raises(ValueError):
        ratio_band(1)


def test_verdicts_on_synthetic_spreads():
    """Gaussian estimates with known σ: honest in at least the band probability of trials
    (all six at once), optimistic when σ is reported 10× too small, pessimistic 10× too big."""
    rng = np.random.default_rng(0)
    sigma = np.array([1e-4, 2e-4, 5e-4, 3e-4, 3e-4, 2e-3])
    honest = 0
    for _ in range(BAND_TRIALS):
        estimates = rng.normal(0.0, 1.0, (K, 6)) * sigma
        reported = np.tile(sigma, (K, 1)) * rng.uniform(0.9, 1.1, (K, 6))
        honest += overall_verdict(dispersion(estimates, reported)) == HONEST
    p = FoldsConfig().band_probability
    assert honest / BAND_TRIALS > p - BAND_SE_TOL * np.sqrt(p * (1 - p) / BAND_TRIALS)
    estimates = rng.normal(0.0, 1.0, (K, 6)) * sigma
    assert {d.verdict for d in dispersion(estimates, np.tile(sigma / MISREPORT, (K, 1)))} == \
        {OPTIMISTIC}
    assert {d.verdict for d in dispersion(estimates, np.tile(sigma * MISREPORT, (K, 1)))} == \
        {PESSIMISTIC}


def _with_covariance_scale(samples: MotionSamples, factor: float) -> MotionSamples:
    return dataclasses.replace(samples, laser_covariance=samples.laser_covariance * factor)


def test_simulated_samples_are_honest():
    samples = draw(np.random.default_rng(11), N_SIM, outlier_fraction=0.03).samples
    report = run_folds(samples, K, _solve)
    assert len(report.solved) == K
    assert overall_verdict(report.dispersion) == HONEST


def test_given_covariances_too_large_are_pessimistic_too_small_are_rescaled():
    """σ of given covariances 10× too large: never shrunk, so pessimistic. 10× too small:
    the estimator scales the covariance by χ²/dof, so the ratios are those of the true
    covariances (within the noise of χ²/dof per fold) and nothing is optimistic."""
    samples = draw(np.random.default_rng(13), N_SIM, with_covariance=True).samples
    assert np.allclose(samples.laser_covariance[0], np.diag(NOISE_STD ** 2))
    true = run_folds(samples, K, _solve)
    assert overall_verdict(true.dispersion) == HONEST
    inflated = run_folds(_with_covariance_scale(samples, MISREPORT ** 2), K, _solve)
    assert {d.verdict for d in inflated.dispersion} == {PESSIMISTIC}
    deflated = run_folds(_with_covariance_scale(samples, MISREPORT ** -2), K, _solve)
    assert OPTIMISTIC not in {d.verdict for d in deflated.dispersion}
    ratios = np.array([[d.ratio for d in r.dispersion] for r in (deflated, true)])
    assert np.allclose(ratios[0], ratios[1], rtol=RESCALE_TOL)


def test_duplicated_samples_kept_make_sigma_optimistic():
    """A file written ten times over, read without dropping duplicates: every fold holds ten
    copies of its samples, its σ shrinks by √10 and the spread does not."""
    once = draw(np.random.default_rng(13), N_SIM // COPIES * K).samples.to_list()
    repeated = MotionSamples.pack(once * COPIES)
    report = run_folds(repeated, K, _solve)
    assert {d.verdict for d in report.dispersion} == {OPTIMISTIC}
    ratio = np.array([d.ratio for d in report.dispersion])
    assert np.all(ratio > ratio_band(K)[1])


def _kind_only(rng: np.random.Generator, n: int, kind: str) -> list[MotionSample]:
    return draw(rng, n, kinds=(kind,)).samples.to_list()


def test_a_fold_that_cannot_be_solved_is_reported():
    """Every third sample drives straight: fold 0 of 3 never turns."""
    rng = np.random.default_rng(14)
    straight, mixed = _kind_only(rng, 100, 'straight'), draw(rng, 200).samples.to_list()
    items = [straight[i // 3] if i % 3 == 0 else mixed[i - i // 3 - 1] for i in range(300)]
    report = run_folds(MotionSamples.pack(items), 3, _solve)
    assert [f.params is None for f in report.folds] == [True, False, False]
    assert 'never turned' in report.folds[0].error
    assert len(report.dispersion) == len(PARAM_NAMES)  # two solved folds give a spread


def test_cli_folds_on_the_demo_file_text_and_json(capsys):
    path = str(ROOT / 'data' / 'demo_samples.jsonl')
    assert main(['solve', path, '--folds', str(K)]) == EXIT_OK
    text = capsys.readouterr().out
    assert f'folds: {K} interleaved subsets' in text and f'{K} of {K} solved' in text
    assert 'verdict: reported σ honest' in text
    assert main(['solve', path, '--folds', str(K), '--json']) == EXIT_OK
    out = json.loads(capsys.readouterr().out)['folds']
    assert out['k'] == K and out['solved'] == K and out['verdict'] == HONEST
    assert set(out['parameters']) == set(PARAM_NAMES)
    row = out['parameters']['wheel_base']
    assert row['ratio'] == pytest.approx(row['spread'] / row['sigma'])
    assert row['band'][0] < row['ratio'] < row['band'][1] and row['verdict'] == HONEST
    assert len(out['folds']) == K and all(f['solved'] for f in out['folds'])


def test_cli_folds_too_small_to_solve_report_no_verdict(tmp_path, capsys):
    from odom_laser_calib.io.samples_file import write_samples

    path = write_samples(tmp_path / 's.jsonl', draw(np.random.default_rng(15), 60).samples
                         .to_list())
    assert main(['solve', str(path), '--folds', '7']) == EXIT_OK
    text = capsys.readouterr().out
    assert 'fold 0: cannot calibrate: 9 motion samples, at least 10 needed' in text
    assert 'no verdict: the spread needs at least 2 solved folds' in text
    assert main(['solve', str(path), '--folds', '7', '--json']) == EXIT_OK
    out = json.loads(capsys.readouterr().out)['folds']
    assert out['solved'] == 0 and out['verdict'] is None and out['parameters'] == {}
    with pytest.raises(SystemExit):
        main(['solve', str(path), '--folds', '1'])
