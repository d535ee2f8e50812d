"""Benchmark (not a test): calibration of the real robot recordings of ../shared/data, end to end
through the command line, as a user would run it.

Run: .venv/bin/python benchmarks/real_logs.py [--logs rover1,rover2,aces,intel] [--halves]
     [--workdir DIR] [--force] [--folds 10]

Each recording is converted into a rosbag2 bag (test/real_logs.py), then calibrated with
``odom-laser-calib bag BAG --params-file P --output OUT --no-progress [--force]`` in a
subprocess (its exit status, output and wall time are kept), and its saved samples are
checked with ``solve OUT/samples.jsonl --folds K --json``. ``--halves`` does the same for the
first and the second half of each recording and prints, per parameter, the difference of the
two estimates in their combined σ; the two rover drives (one robot) are compared likewise.
One summary table at the end.
"""
from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))  # ahead of benchmarks/, which holds a real_logs.py too

from real_logs import REAL_LOGS, params_file, skip_reason  # noqa: E402

from odom_laser_calib.core.likelihood import PARAM_NAMES  # noqa: E402
from odom_laser_calib.io.report import DISPLAY  # noqa: E402

#: Recordings of one robot, compared drive against drive.
SAME_ROBOT = (('rover1', 'rover2'),)
#: Automatic fold count: at most 10 folds, each of at least this many samples.
MIN_FOLD_SAMPLES = 40
NUMBER = r'([-+]?\d+(?:\.\d+)?)'


@dataclass
class Run:
    """One calibration: a recording or a half of it."""

    log: str
    part: str  # 'all', 'first half', 'second half'
    convert_s: float = 0.0
    bag_s: float = 0.0
    solve_s: float = 0.0
    exit_status: int | None = None
    stdout: str = ''
    stderr: str = ''
    #: Per parameter (value, 1σ) in display units (mm, deg), from the printed table.
    table: dict[str, tuple[float, float]] = field(default_factory=dict)
    samples: str = ''
    noise: str = ''
    time_offset: str = ''
    folds_status: int | None = None
    folds: dict[str, Any] | None = None
    folds_error: str = ''

    @property
    def label(self) -> str:
        return self.log if self.part == 'all' else f'{self.log} {self.part}'


def parse_bag_output(run: Run) -> None:
    """The result table and the summary lines of ``bag`` (stdout, or stderr when refused)."""
    text = run.stdout + '\n' + run.stderr
    for name in PARAM_NAMES:
        label, unit, _ = DISPLAY[name]
        m = re.search(rf'^{re.escape(label)}\s+{NUMBER}\s+{NUMBER}\s+{unit}\s*$', text, re.M)
        if m:
            run.table[name] = (float(m.group(1)), float(m.group(2)))
    m = re.search(rf'^time offset \(laser stamp[^:]*: {NUMBER} ± {NUMBER} ms', text, re.M)
    if m:
        run.table['time_offset'] = (float(m.group(1)), float(m.group(2)))
    for attr, pattern in (('samples', r'^samples: (.*)$'),
                          ('noise', r'^scan-matching noise [^:]*: (.*)$'),
                          ('time_offset', r'^(time offset.*)$')):
        m = re.search(pattern, text, re.M)
        if m:
            setattr(run, attr, m.group(1))


def cli(*args: str) -> tuple[int, str, str, float]:
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, '-m', 'odom_laser_calib.cli', *args], cwd=ROOT,
                          capture_output=True, text=True)
    return proc.returncode, proc.stdout, proc.stderr, time.perf_counter() - t


def calibrate(run: Run, workdir: Path, *, window: dict[str, float | None], force: bool,
              k: int) -> Run:
    log = REAL_LOGS[run.log]
    stem = run.label.replace(' ', '_')
    bag = workdir / stem
    if bag.exists():
        print(f'[{run.label}] bag {bag} kept from an earlier run')
    else:
        partial = workdir / (stem + '.partial')  # an interrupted run leaves no whole-looking bag
        shutil.rmtree(partial, ignore_errors=True)
        t = time.perf_counter()
        log.write_bag(partial, **window)
        run.convert_s = time.perf_counter() - t
        partial.rename(bag)
    params = params_file(log.robot, workdir / f'{log.robot}.params.yaml')
    out = workdir / f'{stem}_calibration'
    shutil.rmtree(out, ignore_errors=True)  # no samples of an earlier run
    args = ['bag', str(bag), '--params-file', str(params), '--output', str(out), '--no-progress']
    run.exit_status, run.stdout, run.stderr, run.bag_s = cli(*args, *(['--force'] if force else []))
    parse_bag_output(run)
    samples = out / 'samples.jsonl'
    if samples.is_file():
        if k <= 0:
            n = sum(1 for line in samples.open() if line.startswith('{"start_ns"'))
            k = max(2, min(10, n // MIN_FOLD_SAMPLES))
        status, stdout, stderr, run.solve_s = cli('solve', str(samples), '--folds', str(k),
                                                  '--json', *(['--force'] if force else []))
        run.folds_status = status
        if status == 0:
            run.folds = json.loads(stdout).get('folds')
        else:
            run.folds_error = stderr.strip().splitlines()[-1] if stderr.strip() else stdout
    return run


def print_run(run: Run) -> None:
    print(f'\n===== {run.label}: bag exit status {run.exit_status}, conversion '
          f'{run.convert_s:.1f} s, bag {run.bag_s:.1f} s, solve --folds {run.solve_s:.1f} s')
    if run.stdout.strip():
        print(run.stdout.rstrip())
    if run.stderr.strip():
        print('--- stderr:\n' + run.stderr.rstrip())
    if run.folds is None:
        print(f'--- folds: {run.folds_error or "not run (no samples.jsonl)"}')
        return
    f = run.folds
    print(f'--- folds: {f["solved"]} of {f["k"]} solved; verdict: {f["verdict"]}')
    for fold in f['folds']:
        if not fold['solved']:
            print(f'  fold {fold["index"]}: {fold["error"]}')
    print(f'  {"parameter":<20}{"mean":>10}{"spread":>9}{"fold σ":>9}{"ratio":>7}  verdict')
    for name, d in f['parameters'].items():
        label, unit, k = DISPLAY[name]
        print(f'  {label:<20}{d["mean"] * k:>10.3f}{d["spread"] * k:>9.4f}{d["sigma"] * k:>9.4f}'
              f'{d["ratio"]:>7.2f}  {d["verdict"]} ({unit}; band {d["band"][0]:.2f}–'
              f'{d["band"][1]:.2f})')


def difference_line(a: Run, b: Run) -> str:
    """Per parameter (a − b) / √(σa² + σb²)."""
    if any(n not in a.table or n not in b.table for n in PARAM_NAMES):
        return f'{a.label} − {b.label}: no table for both'
    parts = []
    for name in PARAM_NAMES + ('time_offset',):
        if name not in a.table or name not in b.table:
            continue
        (va, sa), (vb, sb) = a.table[name], b.table[name]
        label = DISPLAY[name][0] if name in DISPLAY else 'δ'
        parts.append(f'{label} {(va - vb) / math.hypot(sa, sb):+.1f}')
    return f'{a.label} − {b.label} [combined σ]: ' + ', '.join(parts)


def summary(runs: list[Run]) -> str:
    short = {'wheel_radius_left': 'r_L mm', 'wheel_radius_right': 'r_R mm',
             'wheel_base': 'b mm', 'laser_x': 'l_x mm', 'laser_y': 'l_y mm',
             'laser_yaw': 'yaw deg'}
    head = (f'{"run":<20}{"exit":>5}{"conv s":>7}{"bag s":>7}  '
            + ''.join(f'{short[n]:>19}' for n in PARAM_NAMES) + '  folds verdict')
    lines = [head]
    for r in runs:
        cells = ''.join(f'{r.table[n][0]:>11.3f} ±{r.table[n][1]:>6.3f}' if n in r.table
                        else f'{"—":>19}' for n in PARAM_NAMES)
        verdict = (r.folds or {}).get('verdict') or r.folds_error[:40] or '—'
        lines.append(f'{r.label:<20}{r.exit_status!s:>5}{r.convert_s:>7.1f}{r.bag_s:>7.1f}  '
                     f'{cells}  {verdict}')
    lines.append('')
    for r in runs:
        lines.append(f'{r.label}: samples {r.samples or "—"}; noise {r.noise or "—"}; '
                     f'{r.time_offset or "time offset —"}')
    return '\n'.join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--logs', default='rover1,rover2,aces,intel',
                    help=f'comma-separated, of {", ".join(REAL_LOGS)} (default all)')
    ap.add_argument('--halves', action='store_true',
                    help='also calibrate each half of each recording and compare them')
    ap.add_argument('--workdir', default=None, metavar='DIR',
                    help='write the bags and outputs here and keep them (bags are reused)')
    ap.add_argument('--force', action='store_true',
                    help='pass --force to bag and solve (write/print implausible results)')
    ap.add_argument('--folds', type=int, default=0, metavar='K',
                    help='solve --folds K (default: min(10, samples // 40), so that each fold '
                         'has the samples its own σ needs, as test/test_real_robots.py does)')
    args = ap.parse_args()
    names = [n.strip() for n in args.logs.split(',') if n.strip()]
    unknown = [n for n in names if n not in REAL_LOGS]
    if unknown:
        ap.error(f'unknown recording(s) {", ".join(unknown)}; known: {", ".join(REAL_LOGS)}')
    runs: list[Run] = []
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(args.workdir) if args.workdir else Path(tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        for name in names:
            if reason := skip_reason(name):
                print(f'[{name}] skipped: {reason}')
                continue
            parts: list[tuple[str, dict[str, float | None]]] = [('all', {})]
            if args.halves:
                half = 0.5 * REAL_LOGS[name].duration_s
                parts += [('first half', {'end_s': half}), ('second half', {'start_s': half})]
            for part, window in parts:
                run = calibrate(Run(name, part), workdir, window=window, force=args.force,
                                k=args.folds)
                print_run(run)
                runs.append(run)
    by_label = {r.label: r for r in runs}
    print('\n===== summary (value ± 1σ as printed by bag)')
    print(summary(runs))
    diffs = [(by_label[f'{n} first half'], by_label[f'{n} second half']) for n in names
             if f'{n} first half' in by_label]
    diffs += [(by_label[a], by_label[b]) for a, b in SAME_ROBOT if a in by_label and b in by_label]
    if diffs:
        print()
        for a, b in diffs:
            print(difference_line(a, b))


if __name__ == '__main__':
    main()
