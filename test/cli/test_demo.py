"""The README's main command, shortened: simulated robot and calibration node as separate
processes over DDS, ~/save, and the printed table of truth, estimate, 1σ and error."""
from __future__ import annotations

import re
import subprocess
import sys

from dds_domain import claim_domain_id
from repo import ROOT

from odom_laser_calib.io.report import DISPLAY

#: Shortened drive: fewer samples, so the limit is looser than the demo's 3σ.
SIGMA_LIMIT = 4.0
ROW = re.compile(r'^(?P<label>[a-z ]+?)\s+(?P<true>-?\d+\.\d+)\s+(?P<est>-?\d+\.\d+)\s+'
                 r'(?P<std>\d+\.\d+)\s+(?P<err>-?\d+\.\d+)\s+(?P<z>-?\d+\.\d+)\s+(?P<unit>mm|deg)$')


def test_demo_runs_end_to_end_and_its_table_parses(tmp_path):
    domain = str(claim_domain_id())
    proc = subprocess.run(
        [sys.executable, '-m', 'odom_laser_calib.cli', 'demo', '--duration', '45', '--rate', '4',
         '--sigma-limit', str(SIGMA_LIMIT), '--domain-id', domain, '--output', str(tmp_path),
         '--progress-period', '3'],
        capture_output=True, text=True, timeout=180, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = {m['label']: m for m in map(ROW.match, proc.stdout.splitlines()) if m}
    assert set(rows) == {label for label, _, _ in DISPLAY.values()}, proc.stdout
    for label, unit, k in DISPLAY.values():
        row = rows[label]
        assert row['unit'] == unit
        err = float(row['est']) - float(row['true'])
        assert abs(err - float(row['err'])) < 2e-3
        assert abs(err) <= SIGMA_LIMIT * float(row['std'])
    assert 'advice:' in proc.stdout and 'samples' in proc.stdout
    assert (tmp_path / 'calibration.yaml').is_file() and (tmp_path / 'samples.jsonl').is_file()
    assert 'PASS' in proc.stdout
