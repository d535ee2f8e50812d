"""The public API of ``odom_laser_calib/__init__.py``, as the README shows it."""
from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
from repo import ROOT

import odom_laser_calib as olc

#: The README's example drive gives every parameter within this many σ of the truth.
SIGMA_TOL = 4.0


def _readme_example() -> str:
    readme = (ROOT / 'README.md').read_text()
    section = readme[readme.index('## Python API'):]
    section = section[:section.index('\n## ', 1)]
    return re.search(r'```python\n(.*?)```', section, re.S).group(1)


def test_every_public_name_resolves_and_import_is_lazy():
    for name in olc.__all__:
        assert getattr(olc, name) is not None
    code = 'import sys, odom_laser_calib\nprint(any(m.startswith("numpy") for m in sys.modules))'
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          check=True, timeout=60)
    assert proc.stdout.strip() == 'False'


def test_the_readme_example_runs_and_calibrates_to_the_truth():
    from odom_laser_calib.sim import SimConfig

    scope: dict = {}
    exec(compile(_readme_example() + '\n', 'README.md', 'exec'), scope)  # noqa: S102
    result = scope['result']
    truth = np.array(list(SimConfig().truth().values()))
    err = (result.estimate.params - truth) / result.estimate.std
    assert np.all(np.abs(err) < SIGMA_TOL), err
    assert result.n_samples >= 80
