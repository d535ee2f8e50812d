"""Benchmark (not a test): our PL-ICP against csm's on identical real-log pairs, side by side.

Run, in two steps (csm is built from its public source outside the project):

1. ``.venv/bin/python benchmarks/compare_csm.py write DIR`` writes, per log (Intel, ACES) and
   first guess (``truth``: the corrected relative pose; ``poor``: that, off by 10 cm in a
   random direction and 5°, as bench_plicp's), ``DIR/pairs_LOG_GUESS.txt``: the number of
   pairs, then per pair ``n angle_min angle_increment``, the reference ranges, the current
   ranges and ``x y θ`` of the guess, a line each.
2. Feed each file to a driver of csm's ``sm_icp`` (its default options, the guess as
   ``first_guess``) that prints a line per pair, ``valid x y θ iterations n_valid error
   time_us [time_total_us]``, into ``DIR/csm_LOG_GUESS.txt``; then
   ``.venv/bin/python benchmarks/compare_csm.py table DIR`` matches the same pairs with ours
   and prints the table: failures, the 95th percentile and the count over 10 cm of the
   distance to the corrected relative pose, and the time per pair (ours: preprocess,
   reference build and match, the fastest of three; csm: its last column).

The corrected poses are not exact: along the logs' corridors the SLAM that made them is as
weakly constrained as a scan matcher. So the table also asks the scans themselves: where
both matchers return a pose and the two differ by more than 5 cm, which of them (or the
corrected pose) aligns the scans best by a point-to-point cost that is not PL-ICP's
(``carmen.alignment_cost``); and, of the pairs we refuse as degenerate, on how many csm's
pose is within 3 cm of the corrected one along the weakest direction.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'benchmarks'))
sys.path.insert(0, str(ROOT / 'test'))

from bench_plicp import REAL_LOGS, poor_guess, real_scans  # noqa: E402
from carmen import alignment_cost  # noqa: E402

from odom_laser_calib.config import IcpConfig  # noqa: E402
from odom_laser_calib.core import se2  # noqa: E402
from odom_laser_calib.matching import plicp  # noqa: E402
from odom_laser_calib.matching.reference import ReferenceScan  # noqa: E402
from odom_laser_calib.matching.scan import preprocess  # noqa: E402

GUESSES = ('truth', 'poor')
#: A match farther than this from the corrected relative pose is counted as wrong [m].
WRONG_M = 0.1
#: Poses this far apart disagree [m].
DISAGREE_M = 0.05
#: Along the weakest direction, this close to the corrected pose counts as found [m].
WEAK_CLOSE_M = 0.03
TIMING_REPEATS = 3


def pairs(name: str, guess_kind: str):
    """The log's scans, and per consecutive pair (index, true relative pose, first guess)."""
    scans, poses = real_scans(name, 10 ** 6)
    rng = np.random.default_rng(10)
    out = []
    for i in range(1, len(scans)):
        truth = se2.between(poses[i - 1], poses[i])
        out.append((i, truth, truth if guess_kind == 'truth' else poor_guess(truth, rng)))
    return scans, out


def _stem(name: str, guess_kind: str) -> str:
    return f'{name.split("-")[0]}_{guess_kind}'


def write(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for name in REAL_LOGS:
        for kind in GUESSES:
            scans, todo = pairs(name, kind)
            lines = [str(len(todo))]
            for i, _, guess in todo:
                ref, cur = scans[i - 1], scans[i]
                lines.append(f'{ref.ranges_m.shape[0]} {ref.angle_min_rad!r} {ref.angle_increment_rad!r}')
                lines += [' '.join(repr(float(r)) for r in s.ranges_m) for s in (ref, cur)]
                lines.append(' '.join(repr(float(g)) for g in guess))
            path = folder / f'pairs_{_stem(name, kind)}.txt'
            path.write_text('\n'.join(lines) + '\n')
            print(f'wrote {path} ({len(todo)} pairs)')


class Run(NamedTuple):
    """One matcher on one list of pairs, per pair."""

    ok: np.ndarray
    #: The pose found (NaN where not ok).
    pose: np.ndarray
    #: Distance to the corrected relative pose [m] (NaN where not ok).
    dist: np.ndarray
    micros: np.ndarray
    #: Our failure reasons ('' where ok, and for csm, which gives none).
    failure: np.ndarray


def _distances(todo, poses: np.ndarray) -> np.ndarray:
    return np.array([math.hypot(*se2.between(truth, pose)[:2]) for (_, truth, _), pose in zip(todo, poses)])


def ours(scans, todo) -> Run:
    icp = IcpConfig()
    prev = ReferenceScan.build(preprocess(scans[0]), icp)
    ok, poses, micros, failure = [], [], [], []
    for i, _, guess in todo:
        best = math.inf
        for _ in range(TIMING_REPEATS):
            t0 = time.perf_counter()
            cur = ReferenceScan.build(preprocess(scans[i]), icp)
            result = plicp.match(prev, cur, guess, icp)
            best = min(best, time.perf_counter() - t0)
        prev = cur
        ok.append(result.ok)
        poses.append(result.pose)
        micros.append(best * 1e6)
        failure.append(result.failure or '')
    return Run(np.array(ok), np.array(poses), _distances(todo, np.array(poses)), np.array(micros),
               np.array(failure))


def theirs(path: Path, todo) -> Run:
    rows = np.atleast_2d(np.loadtxt(path))
    if rows.shape[0] != len(todo):
        raise SystemExit(f'{path}: {rows.shape[0]} lines for {len(todo)} pairs')
    ok = rows[:, 0] == 1
    poses = np.where(ok[:, None], rows[:, 1:4], np.nan)
    return Run(ok, poses, _distances(todo, poses), rows[:, -1], np.full(len(ok), ''))


def arbitrate(scans, todo, a: Run, b: Run) -> tuple[int, dict[str, int]]:
    """Pairs where both matched and disagree by more than :data:`DISAGREE_M`, and how often
    each of a, b and the corrected pose aligns the scans best (lowest
    :func:`carmen.alignment_cost`)."""
    wins = {'ours': 0, 'csm': 0, 'corrected': 0}
    n = 0
    for k, (i, truth, _) in enumerate(todo):
        if not (a.ok[k] and b.ok[k]) or math.hypot(*se2.between(a.pose[k], b.pose[k])[:2]) < DISAGREE_M:
            continue
        n += 1
        ref, cur = preprocess(scans[i - 1]), preprocess(scans[i])
        costs = {key: alignment_cost(ref, cur, pose)
                 for key, pose in (('ours', a.pose[k]), ('csm', b.pose[k]), ('corrected', truth))}
        wins[min(costs, key=costs.get)] += 1
    return n, wins


def refused_along_weak(scans, todo, a: Run, b: Run) -> tuple[int, int]:
    """Of the pairs a (ours) refuses as degenerate_geometry and that can be measured: how
    many, and on how many b (csm) ends within :data:`WEAK_CLOSE_M` of the corrected pose
    along the weakest direction (from our match without the degeneracy test, started at
    the corrected pose)."""
    icp = replace(IcpConfig(), min_normal_spread=0.0)
    measured = close = 0
    for k, (i, truth, _) in enumerate(todo):
        if a.failure[k] != 'degenerate_geometry' or not b.ok[k]:
            continue
        ref = ReferenceScan.build(preprocess(scans[i - 1]), icp)
        cur = ReferenceScan.build(preprocess(scans[i]), icp)
        unchecked = plicp.match(ref, cur, truth, icp)
        if not unchecked.ok:
            continue
        weakest = np.linalg.eigh(unchecked.covariance[:2, :2])[1][:, 1]
        measured += 1
        close += abs(float(weakest @ (b.pose[k][:2] - truth[:2]))) < WEAK_CLOSE_M
    return measured, close


def table(folder: Path) -> None:
    print('| log | guess | matcher | failed | p95 distance [mm] | > 10 cm | median / mean time [µs] |')
    print('|---|---|---|---|---|---|---|')
    verdicts = []
    for name in REAL_LOGS:
        for kind in GUESSES:
            scans, todo = pairs(name, kind)
            runs = {'ours': ours(scans, todo)}
            csm_path = folder / f'csm_{_stem(name, kind)}.txt'
            if csm_path.exists():
                runs['csm'] = theirs(csm_path, todo)
                verdicts.append((name, kind, *arbitrate(scans, todo, runs['ours'], runs['csm']),
                                 *refused_along_weak(scans, todo, runs['ours'], runs['csm'])))
            for matcher, run in runs.items():
                good = run.dist[run.ok]
                print(f'| {name.split("-")[0]} | {kind} | {matcher} | {100.0 * (1.0 - run.ok.mean()):.1f} % '
                      f'| {1e3 * np.percentile(good, 95):.1f} | {int(np.sum(good > WRONG_M))} '
                      f'| {np.median(run.micros):.0f} / {np.mean(run.micros):.0f} |')
    if verdicts:
        print(f'\n| log | guess | pairs where both match, > {DISAGREE_M * 100:.0f} cm apart '
              f'| best aligned: ours / csm / corrected pose | we refuse as degenerate (measured) '
              f'| of those, csm within {WEAK_CLOSE_M * 100:.0f} cm along the weakest direction |')
        print('|---|---|---|---|---|---|')
        for name, kind, n, wins, refused, close in verdicts:
            print(f'| {name.split("-")[0]} | {kind} | {n} | {wins["ours"]} / {wins["csm"]} / '
                  f'{wins["corrected"]} | {refused} | {close} |')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('step', choices=('write', 'table'))
    parser.add_argument('folder', type=Path)
    args = parser.parse_args()
    if real_scans(REAL_LOGS[0], 1) is None:
        raise SystemExit('the real-data logs are not in ../shared/data')
    (write if args.step == 'write' else table)(args.folder)


if __name__ == '__main__':
    main()
