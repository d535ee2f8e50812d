"""Reader for the CARMEN logs in ../shared/data (see its README): FLASER lines only."""
from __future__ import annotations

import gzip
import math
from pathlib import Path
from typing import Iterator

import numpy as np

from odom_laser_calib.matching.scan import LaserScanData


def _data_dir() -> Path:
    """``shared/data`` beside the project root, or beside one of its ancestors (a git worktree
    such as ``/work/wt/NAME`` finds ``/work/shared/data``)."""
    root = Path(__file__).resolve().parents[1]
    for folder in root.parents:
        if (folder / 'shared' / 'data').is_dir():
            return folder / 'shared' / 'data'
    return root.parent / 'shared' / 'data'


#: Where the real-data logs live, relative to the project root (absent in a user's clone).
DATA_DIR = _data_dir()
#: Readings at the logs' 81.83 m "no return" are dropped by this range limit [m].
RANGE_MAX_M = 50.0


def flaser_scans(path: Path, limit: int | None = None
                 ) -> Iterator[tuple[LaserScanData, np.ndarray]]:
    """``(scan, laser pose (x, y, θ) in the world)`` per FLASER line: n beams evenly spaced
    from −90° to +90°, the SLAM-corrected laser pose, the timestamp."""
    count = 0
    with gzip.open(path, 'rt') as f:
        for line in f:
            if not line.startswith('FLASER'):
                continue
            w = line.split()
            n = int(w[1])
            scan = LaserScanData(stamp_ns=int(float(w[8 + n]) * 1e9), angle_min_rad=-math.pi / 2,
                                 angle_increment_rad=math.pi / (n - 1), time_increment_s=0.0,
                                 scan_time_s=0.2, range_min_m=0.01, range_max_m=RANGE_MAX_M,
                                 ranges_m=np.array(w[2:2 + n], dtype=float))
            yield scan, np.array([float(v) for v in w[2 + n:5 + n]])
            count += 1
            if limit is not None and count >= limit:
                return


#: Point-to-point distances are truncated at this in :func:`alignment_cost` [m].
ALIGNMENT_TRUNCATION_M = 0.05


def alignment_cost(reference, current, pose) -> float:
    """Mean of min(d, :data:`ALIGNMENT_TRUNCATION_M`)² over ``current``'s points, d the
    distance of a point moved by ``pose`` (x, y, θ of current in reference's frame) to the
    nearest point of ``reference`` (both PreparedScans) [m²]: what the scans themselves say
    of a pose, independently of PL-ICP's metric, where the corrected poses are in doubt."""
    ref = reference.points_xy_m[:, 0] + 1j * reference.points_xy_m[:, 1]
    cur = current.points_xy_m[:, 0] + 1j * current.points_xy_m[:, 1]
    moved = cur * complex(math.cos(pose[2]), math.sin(pose[2])) + complex(pose[0], pose[1])
    nearest = np.min(np.abs(moved[:, None] - ref[None, :]), axis=1)
    return float(np.mean(np.minimum(nearest, ALIGNMENT_TRUNCATION_M) ** 2))
