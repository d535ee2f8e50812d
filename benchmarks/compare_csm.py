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
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'benchmarks'))
sys.path.insert(0, str(ROOT / 'test'))

from bench_plicp import REAL_LOGS, poor_guess, real_scans  # noqa: E402

from odom_laser_calib.config import IcpConfig  # noqa: E402
from odom_laser_calib.core import se2  # noqa: E402
from odom_laser_calib.matching import plicp  # noqa: E402
from odom_laser_calib.matching.scan import preprocess  # noqa: E402

GUESSES = ('truth', 'poor')
#: A match farther than this from the corrected relative pose is counted as wrong [m].
WRONG_M = 0.1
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


def ours(name: str, kind: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pair: matched?, distance to the corrected relative pose [m], time [µs]."""
    icp = IcpConfig()
    scans, todo = pairs(name, kind)
    prev = plicp.ReferenceScan.build(preprocess(scans[0]), icp)
    ok, dist, micros = [], [], []
    for i, truth, guess in todo:
        best = math.inf
        for _ in range(TIMING_REPEATS):
            t0 = time.perf_counter()
            cur = plicp.ReferenceScan.build(preprocess(scans[i]), icp)
            result = plicp.match(prev, cur, guess, icp)
            best = min(best, time.perf_counter() - t0)
        prev = cur
        ok.append(result.ok)
        dist.append(math.hypot(*se2.between(truth, result.pose)[:2]) if result.ok else math.nan)
        micros.append(best * 1e6)
    return np.array(ok), np.array(dist), np.array(micros)


def theirs(path: Path, todo) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows = np.atleast_2d(np.loadtxt(path))
    if rows.shape[0] != len(todo):
        raise SystemExit(f'{path}: {rows.shape[0]} lines for {len(todo)} pairs')
    dist = np.array([math.hypot(*se2.between(truth, row[1:4])[:2]) for (_, truth, _), row in zip(todo, rows)])
    return rows[:, 0] == 1, dist, rows[:, -1]


def table(folder: Path) -> None:
    print('| log | guess | matcher | failed | p95 distance [mm] | > 10 cm | median / mean time [µs] |')
    print('|---|---|---|---|---|---|---|')
    for name in REAL_LOGS:
        for kind in GUESSES:
            _, todo = pairs(name, kind)
            runs = {'ours': ours(name, kind)}
            csm_path = folder / f'csm_{_stem(name, kind)}.txt'
            if csm_path.exists():
                runs['csm'] = theirs(csm_path, todo)
            for matcher, (ok, dist, micros) in runs.items():
                good = dist[ok]
                print(f'| {name.split("-")[0]} | {kind} | {matcher} | {100.0 * (1.0 - ok.mean()):.1f} % '
                      f'| {1e3 * np.percentile(good, 95):.1f} | {int(np.sum(good > WRONG_M))} '
                      f'| {np.median(micros):.0f} / {np.mean(micros):.0f} |')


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
