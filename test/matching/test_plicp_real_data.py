"""PL-ICP on real indoor scans: the Intel Research Lab and ACES CARMEN logs.

The logs' poses are SLAM-corrected, so the relative pose of two scans is a ground truth good
to about a centimetre and a few tenths of a degree (../shared/data/README.md); tolerances
against it are set by that, and the matcher's own precision is checked by loop consistency
(i -> i+1 -> i+2 against i -> i+2), which needs no ground truth.
"""
from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest
from carmen import DATA_DIR, alignment_cost, flaser_scans

from odom_laser_calib.config import IcpConfig
from odom_laser_calib.core import se2
from odom_laser_calib.matching import plicp
from odom_laser_calib.matching.reference import ReferenceScan
from odom_laser_calib.matching.scan import preprocess

LOGS = ('intel-corrected.log.gz', 'aces-corrected.log.gz')

#: Against the corrected poses (themselves good to ~1 cm, a few tenths of a degree).
MEDIAN_ERR_TOL_M = 0.04
MEDIAN_ERR_TOL_RAD = math.radians(0.5)
#: Fraction of consecutive pairs that must match (the rest: corridors, reported degenerate).
MIN_SUCCESS_FRACTION = 0.9
#: Loop consistency of three matches, median, per log (measured: Intel 5.5 mm 0.10°,
#: ACES 12.5 mm 0.18°).
LOOP_TOL = {'intel-corrected.log.gz': (0.01, math.radians(0.2)),
            'aces-corrected.log.gz': (0.02, math.radians(0.3))}
#: Guess noise of the odometry-like test.
GUESS_NOISE_XY_M = 0.05
GUESS_NOISE_THETA_RAD = math.radians(3.0)
#: Guesses off by up to this, uniformly: half the basin stated for ordinary indoor scans,
#: as these logs are mostly long corridors with sparse features.
BASIN_XY_M = 0.15
BASIN_THETA_RAD = math.radians(7.5)
#: A result farther than this from the corrected poses counts as wrong.
WRONG_TOL_M = 0.1
#: Per log: fewest matches, most wrong ones, as fractions of the pairs (measured: Intel
#: 94.6 % and 1.7 %, ACES 92.7 % and 5.5 %).
BASIN_RATES = {'intel-corrected.log.gz': (0.9, 0.03), 'aces-corrected.log.gz': (0.88, 0.08)}

#: Restarts of a match from its solution moved this far along its weakest direction, both
#: ways (with the degeneracy test off): a pose the scans determine brings both back together.
RESTART_OFFSET_M = 0.05
#: Restarts that end this close to each other agree: the scans determine the pose.
RESTART_AGREE_M = 0.02
#: Per log, measured 2026-12-17 (restarts agreeing within 2 cm): of the pairs refused as
#: degenerate, fewest that must not agree (Intel 18 of 26, ACES 15 of 21); of the accepted
#: pairs, fewest that must agree (Intel 800 of 880, ACES 374 of 417).
REFUSED_UNDETERMINED_MIN = 0.6
ACCEPTED_DETERMINED_MIN = 0.85

#: Accepted matches this far from the corrected relative pose are put to the scans [m].
DISAGREE_M = 0.05
#: ... which must align the scans better than the corrected pose does, and better than the
#: mean of the match shifted this far along ±x and ±y [m] ...
SHIFT_M = 0.03
#: ... in at least this fraction of those pairs (measured 2026-12-17: Intel 100 of 101, ACES
#: 80 of 85; the matches moved 4 cm, in a direction that varies from pair to pair: Intel 68,
#: ACES 33).
SCANS_SIDE_WITH_US_MIN = 0.9

CONFIG = IcpConfig()
NO_DEGENERACY_TEST = replace(CONFIG, min_normal_spread=0.0)


@lru_cache(maxsize=None)
def _load(name: str) -> tuple[list[ReferenceScan], np.ndarray]:
    path = DATA_DIR / name
    if not path.exists():
        pytest.skip(f'{path} not found: the real-data logs live in ../shared/data beside the project')
    refs, poses = [], []
    for scan, pose in flaser_scans(path):
        refs.append(ReferenceScan.build(preprocess(scan), CONFIG))
        poses.append(pose)
    return refs, np.array(poses)


def _error(truth, estimate) -> tuple[float, float]:
    d = se2.between(truth, estimate)
    return math.hypot(d[0], d[1]), abs(d[2])


@pytest.mark.parametrize('name', LOGS)
def test_consecutive_scans_from_noisy_guesses(name):
    refs, poses = _load(name)
    rng = np.random.default_rng(1)
    errors, failures = [], {}
    for i in range(1, len(refs)):
        truth = se2.between(poses[i - 1], poses[i])
        guess = truth + np.array([rng.normal(0, GUESS_NOISE_XY_M), rng.normal(0, GUESS_NOISE_XY_M),
                                  rng.normal(0, GUESS_NOISE_THETA_RAD)])
        result = plicp.match(refs[i - 1], refs[i], guess, CONFIG)
        if result.ok:
            errors.append(_error(truth, result.pose))
        else:
            failures[result.failure] = failures.get(result.failure, 0) + 1
            assert np.isnan(result.pose).all()
    errors = np.array(errors)
    assert len(errors) >= MIN_SUCCESS_FRACTION * (len(refs) - 1), failures
    assert np.median(errors[:, 0]) <= MEDIAN_ERR_TOL_M
    assert np.median(errors[:, 1]) <= MEDIAN_ERR_TOL_RAD


@pytest.mark.parametrize('name', LOGS)
def test_three_matches_close_a_loop(name):
    refs, poses = _load(name)
    gaps = []
    for i in range(0, len(refs) - 2, 3):
        r01, r12, r02 = (plicp.match(refs[i + a], refs[i + b], se2.between(poses[i + a], poses[i + b]), CONFIG)
                         for a, b in ((0, 1), (1, 2), (0, 2)))
        if r01.ok and r12.ok and r02.ok:
            gaps.append(_error(r02.pose, se2.compose(r01.pose, r12.pose)))
    gaps = np.array(gaps)
    assert len(gaps) >= 0.5 * (len(refs) // 3)
    tol_m, tol_rad = LOOP_TOL[name]
    assert np.median(gaps[:, 0]) <= tol_m
    assert np.median(gaps[:, 1]) <= tol_rad


@pytest.mark.parametrize('name', LOGS)
def test_poor_guesses(name):
    refs, poses = _load(name)
    rng = np.random.default_rng(2)
    ok = wrong = 0
    for i in range(1, len(refs)):
        truth = se2.between(poses[i - 1], poses[i])
        guess = truth + np.array([rng.uniform(-BASIN_XY_M, BASIN_XY_M), rng.uniform(-BASIN_XY_M, BASIN_XY_M),
                                  rng.uniform(-BASIN_THETA_RAD, BASIN_THETA_RAD)])
        result = plicp.match(refs[i - 1], refs[i], guess, CONFIG)
        if result.ok:
            ok += 1
            wrong += _error(truth, result.pose)[0] > WRONG_TOL_M
    min_ok, max_wrong = BASIN_RATES[name]
    assert ok >= min_ok * (len(refs) - 1)
    assert wrong <= max_wrong * (len(refs) - 1)


def _restarts_agree(ref, cur, solution: plicp.MatchResult) -> bool | None:
    """Whether matches restarted from ``solution`` ± :data:`RESTART_OFFSET_M` along its weakest
    direction (the largest eigenvector of its translation covariance) end within
    :data:`RESTART_AGREE_M` of each other: the scans pull the pose back, so they determine it.
    None when a restart fails (the pair then says nothing either way)."""
    _, vectors = np.linalg.eigh(solution.covariance[:2, :2])
    ends = []
    for sign in (1.0, -1.0):
        start = np.array(solution.pose)
        start[:2] += sign * RESTART_OFFSET_M * vectors[:, 1]
        result = plicp.match(ref, cur, start, NO_DEGENERACY_TEST)
        if not result.ok:
            return None
        ends.append(result.pose)
    return math.hypot(*(ends[0][:2] - ends[1][:2])) < RESTART_AGREE_M


@pytest.mark.parametrize('name', LOGS)
def test_pairs_refused_as_degenerate_are_undetermined(name):
    """"degenerate_geometry" means the scans do not fix the pose: matches of the refused
    pairs (the test off) do not come back together from restarts 5 cm either side along the
    weakest direction, while those of the accepted pairs do (pairs where a restart fails
    are left out). So the refusals are not a matter of taste, and a looser test would accept
    poses the scans leave open."""
    refs, poses = _load(name)
    refused, accepted = [], []
    for i in range(1, len(refs)):
        truth = se2.between(poses[i - 1], poses[i])
        result = plicp.match(refs[i - 1], refs[i], truth, CONFIG)
        if result.ok:
            accepted.append(_restarts_agree(refs[i - 1], refs[i], result))
        elif result.failure == 'degenerate_geometry':
            unchecked = plicp.match(refs[i - 1], refs[i], truth, NO_DEGENERACY_TEST)
            if unchecked.ok:
                refused.append(_restarts_agree(refs[i - 1], refs[i], unchecked))
    refused = [agree for agree in refused if agree is not None]
    accepted = [agree for agree in accepted if agree is not None]
    assert len(refused) >= 10 and len(accepted) >= 0.9 * (len(refs) - 1)
    undetermined = 1.0 - float(np.mean(refused))
    assert undetermined >= REFUSED_UNDETERMINED_MIN, f'{undetermined:.0%} of {len(refused)}'
    assert float(np.mean(accepted)) >= ACCEPTED_DETERMINED_MIN


@pytest.mark.parametrize('name', LOGS)
def test_where_we_leave_the_corrected_poses_the_scans_side_with_us(name):
    """The corrected poses are a SLAM's, as weakly constrained along a corridor as a scan
    matcher. Where an accepted match is more than 5 cm from them, the scans must side with
    the match: by a point-to-point cost that is not PL-ICP's, it aligns them better than the
    corrected pose, and it is a minimum (shifted 3 cm either way along x and y, it aligns
    them worse on average). A match 4 cm off fails this on most of those pairs."""
    refs, poses = _load(name)
    disagree = sided = 0
    shifts = [np.array(v) for v in ((SHIFT_M, 0, 0), (-SHIFT_M, 0, 0), (0, SHIFT_M, 0), (0, -SHIFT_M, 0))]
    for i in range(1, len(refs)):
        truth = se2.between(poses[i - 1], poses[i])
        result = plicp.match(refs[i - 1], refs[i], truth, CONFIG)
        if not result.ok or _error(truth, result.pose)[0] <= DISAGREE_M:
            continue
        disagree += 1
        ref, cur = refs[i - 1].scan, refs[i].scan
        cost = alignment_cost(ref, cur, result.pose)
        around = np.mean([alignment_cost(ref, cur, result.pose + shift) for shift in shifts])
        sided += cost <= alignment_cost(ref, cur, truth) and cost <= around
    assert disagree > 0
    assert sided >= SCANS_SIDE_WITH_US_MIN * disagree, f'{sided} of {disagree}'
