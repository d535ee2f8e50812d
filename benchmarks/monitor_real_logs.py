"""Benchmark (not a test): the drift monitor over the real robot recordings of ../shared/data,
each against its own calibration from an earlier part of the same drive, end to end through
the command line as a user would run it.

Run: .venv/bin/python benchmarks/monitor_real_logs.py [--logs rover1,rover2,aces,intel-flaser]
     [--split 0.5] [--block 30] [--workdir DIR]

For each recording: the first ``--split`` of it is calibrated with
``odom-laser-calib bag PART1 --params-file P --output OUT`` (as a user makes the reference),
and the rest is monitored with ``odom-laser-calib monitor PART2 --reference
OUT/calibration.yaml --params-file P2`` (P plus ``monitor.block``: the recordings are minutes
long, not hours). Printed: each command's exit status and the monitor's output (drift over
time, alarms, the final status). Nothing changed on these robots between the parts, so an
alarm here is either a false alarm or a real change within the drive (e.g. the ACES odometry
is known to drift).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))  # ahead of benchmarks/, which holds a real_logs.py too

from real_logs import REAL_LOGS, params_file, skip_reason  # noqa: E402


def cli(*args: str) -> tuple[int, str, str, float]:
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, '-m', 'odom_laser_calib.cli', *args],
                          capture_output=True, text=True)
    return proc.returncode, proc.stdout, proc.stderr, time.perf_counter() - t


def monitor_params(base: Path, out: Path, *, block_s: float) -> Path:
    doc = yaml.safe_load(base.read_text())
    doc['/**']['ros__parameters'].update({'monitor.block': block_s,
                                          'monitor.min_block_samples': 5})
    out.write_text(yaml.safe_dump(doc, sort_keys=False))
    return out


def run(name: str, workdir: Path, *, split: float, block_s: float) -> int:
    log = REAL_LOGS[name]
    cut = split * log.duration_s
    first, rest = workdir / f'{name}_first', workdir / f'{name}_rest'
    for bag, window in ((first, {'end_s': cut}), (rest, {'start_s': cut})):
        if not bag.exists():
            log.write_bag(bag, **window)
    params = params_file(log.robot, workdir / f'{log.robot}.params.yaml')
    out = workdir / f'{name}_reference'
    status, stdout, stderr, secs = cli('bag', str(first), '--params-file', str(params),
                                       '--output', str(out), '--no-progress')
    print(f'\n===== {name}: reference from the first {cut / 60:.1f} min '
          f'(bag exit {status}, {secs:.0f} s)')
    print(stdout.strip()[-2500:])
    if status != 0:
        print(stderr.strip()[-1500:])
        return status
    mparams = monitor_params(params, workdir / f'{name}.monitor.yaml', block_s=block_s)
    status, stdout, stderr, secs = cli('monitor', str(rest), '--reference',
                                       str(out / 'calibration.yaml'), '--params-file',
                                       str(mparams), '--no-progress',
                                       '--picture', str(workdir / f'{name}_drift.png'))
    print(f'----- {name}: monitoring the remaining {(log.duration_s - cut) / 60:.1f} min '
          f'(monitor exit {status}, {secs:.0f} s)')
    print(stdout.strip())
    if stderr.strip():
        print(stderr.strip()[-1500:])
    return status


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--logs', default='rover1,rover2,aces,intel-flaser')
    ap.add_argument('--split', type=float, default=0.5,
                    help='fraction of each recording that makes the reference')
    ap.add_argument('--block', type=float, default=30.0, help='monitor.block [s]')
    ap.add_argument('--workdir', default=None, metavar='DIR')
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(args.workdir) if args.workdir else Path(tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        for name in [n.strip() for n in args.logs.split(',') if n.strip()]:
            if reason := skip_reason(name):
                print(f'[{name}] skipped: {reason}')
                continue
            run(name, workdir, split=args.split, block_s=args.block)


if __name__ == '__main__':
    main()
