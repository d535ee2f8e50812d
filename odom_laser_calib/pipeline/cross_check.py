"""The lasers' relative pose measured directly, against the joint estimate's.

While the robot stands still, two lasers see the same walls from their two poses; where
their views overlap, PL-ICP of one's scan against the other's (:func:`matching.plicp.match`,
different beam counts and fields of view are fine) measures ``ℓ_a⁻¹ ⊕ ℓ_b`` without the
wheels. The joint estimate (:mod:`odom_laser_calib.core.joint`) implies the same pose from
the motions alone; the two are independent, so their agreement checks the joint estimate,
the frames and the stamps. :class:`StillPairs` collects the scan pairs (both scans within
``max_stamp_gap_s``, the wheels still from ``still_margin_s`` before to after them),
:func:`cross_check` matches them.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.config import CrossCheckConfig, IcpConfig, ScanConfig
from odom_laser_calib.core import se2
from odom_laser_calib.core.joint import JointEstimate
from odom_laser_calib.matching.plicp import match
from odom_laser_calib.matching.reference import ReferenceScan
from odom_laser_calib.matching.scan import LaserScanData, preprocess

#: still(start_ns, end_ns): whether the wheels stood still over the span (None: not known).
Still = Callable[[int, int], 'bool | None']


class StillPairs:
    """Scan pairs of lanes ``i < j`` taken together while the robot stood still: at most
    ``max_pairs`` per pair of lasers, at least ``min_spacing_s`` of data time apart."""

    def __init__(self, n_lanes: int, still: Still, config: CrossCheckConfig = CrossCheckConfig()
                 ) -> None:
        self._still, self._config = still, config
        self._latest: list[LaserScanData | None] = [None] * n_lanes
        self._pending: list[tuple[int, int, LaserScanData, LaserScanData]] = []
        self.pairs: dict[tuple[int, int], list[tuple[LaserScanData, LaserScanData]]] = {}
        self._lock = threading.Lock()

    def snapshot(self) -> dict[tuple[int, int], list[tuple[LaserScanData, LaserScanData]]]:
        with self._lock:
            return {k: list(v) for k, v in self.pairs.items()}

    def add(self, k: int, scan: LaserScanData) -> None:
        """Lane ``k``'s scan, as the pipeline takes it (any thread)."""
        with self._lock:
            self._add(k, scan)

    def _add(self, k: int, scan: LaserScanData) -> None:
        c = self._config
        self._latest[k] = scan
        for j, other in enumerate(self._latest):
            if j == k or other is None or abs(other.stamp_ns - scan.stamp_ns) > \
                    c.max_stamp_gap_s * 1e9:
                continue
            i, jj = min(j, k), max(j, k)
            kept = self.pairs.get((i, jj), [])
            if len(kept) >= c.max_pairs or kept and \
                    scan.stamp_ns - kept[-1][1].stamp_ns < c.min_spacing_s * 1e9 or \
                    any(p[:2] == (i, jj) for p in self._pending):
                continue
            self._pending.append((i, jj, *((other, scan) if j < k else (scan, other))))
        self._settle(scan.stamp_ns)

    def _settle(self, now_ns: int) -> None:
        margin = int(self._config.still_margin_s * 1e9)
        waiting = []
        for i, j, a, b in self._pending:
            t0, t1 = min(a.stamp_ns, b.stamp_ns), max(a.stamp_ns, b.stamp_ns)
            still = self._still(t0 - margin, t1 + margin + _sweep_ns(a, b))
            if still:
                self.pairs.setdefault((i, j), []).append((a, b))
            elif still is None and now_ns - t1 < 10 * margin:
                waiting.append((i, j, a, b))
        self._pending = waiting

    def clear(self) -> None:
        with self._lock:
            self._latest = [None] * len(self._latest)
            self._pending.clear()
            self.pairs.clear()


def _sweep_ns(a: LaserScanData, b: LaserScanData) -> int:
    return int(max(s.n_beams * abs(s.time_increment_s) for s in (a, b)) * 1e9)


@dataclass(frozen=True)
class CrossCheck:
    """Laser ``b`` in laser ``a``'s frame: matched directly (the median of ``matched``
    pairs, with the standard error of that median) and implied by the joint estimate (with
    its σ); ``agree`` None when too few pairs overlapped to tell."""

    a: str
    b: str
    tried: int
    matched: int
    pose: NDArray[np.float64] | None
    pose_se: NDArray[np.float64] | None
    implied: NDArray[np.float64]
    implied_std: NDArray[np.float64]
    agree: bool | None

    def summary(self) -> str:
        if self.pose is None:
            return (f'{self.b} in {self.a}: no verdict, {self.matched} of {self.tried} scan '
                    'pairs taken standing still overlapped (stop where both see the same walls)')
        d = self.difference
        verdict = 'agrees with' if self.agree else 'DISAGREES with'
        return (f'{self.b} in {self.a}: matched directly ({self.matched} of {self.tried} pairs) '
                f'x {self.pose[0] * 1e3:.1f} y {self.pose[1] * 1e3:.1f} mm yaw '
                f'{np.degrees(self.pose[2]):.2f}°, {verdict} the joint estimate (difference '
                f'{d[0] * 1e3:+.1f}, {d[1] * 1e3:+.1f} mm, {np.degrees(d[2]):+.2f}°)')

    @property
    def difference(self) -> NDArray[np.float64]:
        d = np.asarray(self.pose) - self.implied
        d[2] = se2.wrap_angle(d[2])
        return d

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {'lasers': [self.a, self.b], 'pairs_tried': self.tried,
                               'pairs_matched': self.matched, 'agree': self.agree,
                               'implied': _pose_dict(self.implied),
                               'implied_std': _pose_dict(self.implied_std)}
        if self.pose is not None:
            out.update(matched=_pose_dict(self.pose), matched_se=_pose_dict(self.pose_se),
                       difference=_pose_dict(self.difference))
        return out


def _pose_dict(p: Any) -> dict[str, float]:
    return {k: float(v) for k, v in zip(('x', 'y', 'yaw'), p)}


def cross_check(pairs: StillPairs, frames: list[str], joint: JointEstimate, *,
                icp: IcpConfig = IcpConfig(), scan: ScanConfig = ScanConfig(),
                config: CrossCheckConfig = CrossCheckConfig()) -> tuple[CrossCheck, ...]:
    """Match every collected pair of two lasers in the joint estimate, from the pose it
    implies; they agree when each component's difference is within ``agreement_sigma`` of
    the combined σ (the match's standard error, the joint σ and the matching floor)."""
    out = []
    for (i, j), found in sorted(pairs.snapshot().items()):
        a, b = frames[i], frames[j]
        if a not in joint.used or b not in joint.used:
            continue
        implied, cov = joint.relative_pose(a, b)
        poses = []
        for sa, sb in found:
            pa, pb = preprocess(sa, scan), preprocess(sb, scan)
            result = match(ReferenceScan.build(pa, icp), pb, implied, icp)
            if result.ok and result.n_correspondences >= config.min_overlap_fraction * \
                    min(pa.n_points, pb.n_points):
                poses.append(result.pose)
        std = np.sqrt(np.diag(cov))
        if len(poses) < config.min_pairs:
            out.append(CrossCheck(a, b, len(found), len(poses), None, None, implied, std, None))
            continue
        p = np.array(poses)
        p[:, 2] = implied[2] + se2.wrap_angle(p[:, 2] - implied[2])
        median = np.median(p, axis=0)
        se = 1.4826 * np.median(np.abs(p - median), axis=0) * 1.2533 / np.sqrt(len(p))
        floor = np.array([config.floor_m, config.floor_m, config.floor_rad])
        d = median - implied
        agree = bool(np.all(np.abs(d) <= config.agreement_sigma *
                            np.sqrt(se ** 2 + std ** 2 + floor ** 2)))
        out.append(CrossCheck(a, b, len(found), len(poses), median, se, implied, std, agree))
    return tuple(out)
