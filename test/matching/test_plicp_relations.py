"""PL-ICP on real ACES scans against the manually verified relations of the Kümmerle et al.
2009 SLAM benchmark (../shared/data/aces.relations: ``t1 t2 x y z roll pitch yaw``, the
pose of the robot at t2 in its frame at t1).

Timestamps. The relations' t1 and t2 are the *ipc* timestamps of the raw log's FLASER lines
(aces-raw.clf.bz2): all 1279 relations find both scans within 1 µs (tolerance used:
:data:`STAMP_TOL_S`). The raw logger timestamps are ipc − 70.1797 s (none within 10 ms). The
corrected log's stamps (ipc = logger there) are the raw *logger* stamps: after adding the
70.1797 s only 3 relations have both scans in it within 1 ms (its 440 scans are ~2 s apart).
So the scans are the raw log's, and the first guess is the raw odometry's relative pose
(laser pose = odometry pose in these logs).

The reference itself. The relations are edited odometry: x − odometry x is a multiple of 5 cm
(±1 mm) in 72 % of them, and yaw − odometry yaw is k · 0.25° + 0.041° (±0.0125°) in 87 %. So
the reference x is only good to ±2.5 cm (uniform: median |error| 12.5 mm alone) and the yaw
to ±0.125°, with a possible common 0.04° offset; the tolerances below rest on that.

Selection. PL-ICP is local: pairs less than :data:`LOCAL_M` and :data:`LOCAL_RAD` apart
(1206 of 1279; the others are loop closures, t2 − t1 up to 1100 s, whose odometry guess is
metres off). Measured 2026-12-18 with IcpConfig(): 1147 accepted, 52 refused
degenerate_geometry, 7 too_few_correspondences. Errors (match − relation, x and y in the
t1 frame): mean +0.3 ± 1.2 (SE) mm, +1.8 ± 0.5 mm, +0.033 ± 0.018°; median |error| 18.2 mm,
6.8 mm, 0.212°; 54.1 % within 3 cm and 0.5°. Per distance class the mean x error is ±1.5 cm
(+15 mm below 0.25 m, −8 mm for 0.25–0.5 m): selection on the noisy reference (e_x falls with
the relation's x, slope −0.08; odometry and corrected poses show it more, −0.12 and −0.17),
so the bias is asserted over all local pairs only.

Perturbation check (also run as :func:`test_tolerances_reject_a_biased_matcher`): the results
moved by ±2 cm along x or y, or rotated by ±0.5°, fail the bias bound (by 13 mm or more, 0.36°),
the median bound (x 24.9 mm, y 19.6 mm, yaw 0.489°) and the within bound (45.2 %, 37.3 %,
28.1 % at most) of their axis.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest
from carmen import DATA_DIR, RANGE_MAX_M
from real_logs import carmen_lines

from odom_laser_calib.config import IcpConfig
from odom_laser_calib.core import se2
from odom_laser_calib.matching import plicp
from odom_laser_calib.matching.reference import ReferenceScan
from odom_laser_calib.matching.scan import LaserScanData, preprocess

RELATIONS = 'aces.relations'
RAW_LOG = 'aces-raw.clf.bz2'
#: A relation's stamp finds the FLASER line whose ipc timestamp is this close [s] (measured:
#: 0 for all; the scans are 80–350 ms apart).
STAMP_TOL_S = 1.0e-3
#: Local pairs: closer than this in translation [m] and rotation [rad].
LOCAL_M = 1.0
LOCAL_RAD = math.radians(30.0)
#: Fewest local relations the matcher must accept (measured 1147 of 1206, 95.1 %), and the
#: only reasons it may refuse them for.
MIN_ACCEPTED_FRACTION = 0.9
REFUSALS = {'degenerate_geometry', 'too_few_correspondences'}
#: Bias: |mean error| per axis must be below BIAS_SE_MULT standard errors plus a floor. Floors:
#: 3 mm (the measured +1.8 mm in y is 3.4 SE: the reference's y is mostly the odometry's, and a
#: laser yaw of 0.6° over the mean 0.27 m step, not excluded by the logs' zero laser offset,
#: gives 3 mm); 0.05° (the relations' common 0.041° yaw offset from the odometry).
BIAS_SE_MULT = 3.0
BIAS_FLOOR = np.array([0.003, 0.003, math.radians(0.05)])
#: Median |error| per axis (measured 18.2 mm, 6.8 mm, 0.212°; x has the relations' 5 cm steps,
#: 12.5 mm median by themselves; 2 cm / 0.5° off gives 24.9 mm, 19.6 mm, 0.489°).
MEDIAN_TOL = np.array([0.021, 0.010, math.radians(0.3)])
#: Fraction of accepted pairs within WITHIN_M and WITHIN_RAD of the relation (measured 54.1 %;
#: at most 45.2 % with 2 cm or 0.5° added).
WITHIN_M, WITHIN_RAD = 0.03, math.radians(0.5)
MIN_WITHIN_FRACTION = 0.5
#: Where the odometry guess is farther than this from the relation (604 pairs) ...
GUESS_OFF_M, GUESS_OFF_RAD = 0.05, math.radians(1.0)
#: ... the match must be closer to it (|Δxy| / GUESS_OFF_M + |Δθ| / GUESS_OFF_RAD) in at least
#: this fraction of them (measured 88.7 %; this checks the matcher leaves a wrong guess, not
#: its bias: 2 cm or 0.5° off still gives 79–88 %).
MIN_BEATS_GUESS_FRACTION = 0.85
#: Perturbations of the results that the tolerances must reject.
PERTURBATIONS = [np.array(v) for v in ((0.02, 0, 0), (-0.02, 0, 0), (0, 0.02, 0), (0, -0.02, 0),
                                       (0, 0, math.radians(0.5)), (0, 0, -math.radians(0.5)))]

CONFIG = IcpConfig()


def _scan(w: list[str]) -> LaserScanData:
    n = int(w[1])
    return LaserScanData(stamp_ns=int(round(float(w[8 + n]) * 1e9)), angle_min_rad=-math.pi / 2,
                         angle_increment_rad=math.pi / (n - 1), time_increment_s=0.0,
                         scan_time_s=0.2, range_min_m=0.01, range_max_m=RANGE_MAX_M,
                         ranges_m=np.array(w[2:2 + n], dtype=float))


def _nearest(stamps: np.ndarray, query: np.ndarray) -> np.ndarray:
    i = np.clip(np.searchsorted(stamps, query), 1, stamps.size - 1)
    return np.where(np.abs(stamps[i - 1] - query) < np.abs(stamps[i] - query), i - 1, i)


@lru_cache(maxsize=None)
def _relations() -> tuple[np.ndarray, list[list[str]], np.ndarray, np.ndarray]:
    """Relations, the raw log's FLASER lines, and per relation the indices of its two scans."""
    if not (DATA_DIR / RELATIONS).exists() or not (DATA_DIR / RAW_LOG).exists():
        pytest.skip(f'{DATA_DIR} has no {RELATIONS} and {RAW_LOG}: the real-data logs live in '
                    '../shared/data beside the project')
    rel = np.loadtxt(DATA_DIR / RELATIONS, ndmin=2)
    lines = [w for w in carmen_lines(DATA_DIR / RAW_LOG) if w[0] == 'FLASER']
    ipc = np.array([float(w[8 + int(w[1])]) for w in lines])
    assert np.all(np.diff(ipc) > 0)
    return rel, lines, _nearest(ipc, rel[:, 0]), _nearest(ipc, rel[:, 1])


def _error(pose, truth) -> np.ndarray:
    e = np.asarray(pose, dtype=float) - truth
    e[2] = math.remainder(e[2], 2.0 * math.pi)
    return e


@lru_cache(maxsize=None)
def _matches() -> tuple[np.ndarray, np.ndarray, dict[str, int], int]:
    """Errors of the accepted matches and of their odometry guesses (n × 3 each), refusals by
    reason, and the number of local relations."""
    rel, lines, i1, i2 = _relations()
    truth = rel[:, [2, 3, 7]]
    local = (np.hypot(truth[:, 0], truth[:, 1]) < LOCAL_M) & (np.abs(truth[:, 2]) < LOCAL_RAD)
    odom = {}
    refs = {}

    def load(i: int) -> ReferenceScan:
        if i not in refs:
            n = int(lines[i][1])
            odom[i] = np.array(lines[i][5 + n:8 + n], dtype=float)
            refs[i] = ReferenceScan.build(preprocess(_scan(lines[i])), CONFIG)
        return refs[i]

    errors, guess_errors, refused = [], [], {}
    for k in np.flatnonzero(local):
        a, b = int(i1[k]), int(i2[k])
        ref, cur = load(a), load(b)
        guess = se2.between(odom[a], odom[b])
        result = plicp.match(ref, cur, guess, CONFIG)
        if result.ok:
            errors.append(_error(result.pose, truth[k]))
            guess_errors.append(_error(guess, truth[k]))
        else:
            refused[result.failure] = refused.get(result.failure, 0) + 1
    return np.array(errors), np.array(guess_errors), refused, int(local.sum())


def _bias_ok(e: np.ndarray) -> np.ndarray:
    se = e.std(axis=0, ddof=1) / math.sqrt(len(e))
    return np.abs(e.mean(axis=0)) < BIAS_SE_MULT * se + BIAS_FLOOR


def _median_ok(e: np.ndarray) -> np.ndarray:
    return np.median(np.abs(e), axis=0) < MEDIAN_TOL


def _within_fraction(e: np.ndarray) -> float:
    return float(np.mean((np.hypot(e[:, 0], e[:, 1]) < WITHIN_M) & (np.abs(e[:, 2]) < WITHIN_RAD)))


def test_relation_stamps_are_the_raw_scans_ipc_timestamps():
    rel, lines, i1, i2 = _relations()
    ipc = np.array([float(w[8 + int(w[1])]) for w in lines])
    assert np.abs(ipc[i1] - rel[:, 0]).max() < STAMP_TOL_S
    assert np.abs(ipc[i2] - rel[:, 1]).max() < STAMP_TOL_S


def test_local_relations_are_accepted():
    errors, _, refused, n_local = _matches()
    assert len(errors) >= MIN_ACCEPTED_FRACTION * n_local, refused
    assert set(refused) <= REFUSALS, refused


def test_no_bias():
    errors, *_ = _matches()
    assert _bias_ok(errors).all(), (errors.mean(axis=0), errors.std(axis=0, ddof=1) / math.sqrt(len(errors)))


def test_median_error():
    errors, *_ = _matches()
    assert _median_ok(errors).all(), np.median(np.abs(errors), axis=0)


def test_most_matches_are_close_to_the_relation():
    errors, *_ = _matches()
    assert _within_fraction(errors) >= MIN_WITHIN_FRACTION


def test_matches_beat_a_wrong_odometry_guess():
    errors, guess_errors, *_ = _matches()
    scale = np.array([GUESS_OFF_M, GUESS_OFF_RAD])

    def badness(e):
        return np.hypot(e[:, 0], e[:, 1]) / scale[0] + np.abs(e[:, 2]) / scale[1]

    off = (np.hypot(guess_errors[:, 0], guess_errors[:, 1]) > GUESS_OFF_M) | (np.abs(guess_errors[:, 2]) > GUESS_OFF_RAD)
    assert off.sum() >= 100
    beats = float(np.mean(badness(errors[off]) < badness(guess_errors[off])))
    assert beats >= MIN_BEATS_GUESS_FRACTION, f'{beats:.1%} of {off.sum()}'


def test_tolerances_reject_a_biased_matcher():
    """Each perturbation fails, on its axis, the bias, median and within checks."""
    errors, *_ = _matches()
    for shift in PERTURBATIONS:
        moved = errors + shift
        axis = int(np.flatnonzero(shift)[0])
        assert not _bias_ok(moved)[axis], shift
        assert not _median_ok(moved)[axis], shift
        assert _within_fraction(moved) < MIN_WITHIN_FRACTION, shift
