"""Motion samples: what the estimator eats (Censi et al. 2013, Sec. III).

One sample is one keyframe interval: the wheel rotations over it, as one or more consecutive
constant-speed sub-steps ``(Δφ_L [rad], Δφ_R [rad], Δt [s])``, its duration ``T`` [s], and the
laser's rigid motion ``s = (x [m], y [m], θ [rad])`` over it, expressed in the laser frame at the
start of the interval, optionally with its 3×3 covariance.

Optionally, the odometry around both ends of the interval (``edges``): the cumulative wheel
angles on a regular grid of times around each end, relative to the angles at that end. With
them the wheel motion over the interval shifted by a time offset δ (laser stamps against the
odometry's clock) is known exactly, for :mod:`odom_laser_calib.core.time_offset`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odom_laser_calib.errors import SampleFormatError

#: The optional numbers of a sample (None: unknown), kept by MotionSamples as (N,) arrays
#: with NaN where unknown (or None where all are).
OPTIONAL_NUMBERS = ('deskew_offset_s', 'timing_miss', 'odometry_period_s', 'odometry_offset_s')
#: A sample continues the chain when it starts within this of the previous one's end [ns].
CHAIN_TOLERANCE_NS = 1_000_000


@dataclass(frozen=True)
class EdgeGrid:
    """The times of the ``edges`` of samples: ``−half_width_s + g · step_s`` [s] for
    ``g = 0 .. n − 1`` relative to an end of the interval (``n = 2 · half_width / step + 1``;
    the end itself is the middle point)."""

    step_s: float
    n: int

    @property
    def half_width_s(self) -> float:
        return 0.5 * (self.n - 1) * self.step_s

    @property
    def centre(self) -> int:
        return (self.n - 1) // 2


@dataclass(frozen=True)
class MotionSample:
    """One keyframe interval. ``wheel_steps`` is ``(K, 3)``: Δφ_L [rad], Δφ_R [rad], Δt [s].

    ``edges`` (2, n, 2), optional: the cumulative wheel angles (left, right) [rad] at the times
    of ``edge_grid`` around the start (row 0) and the end (row 1) of the interval, relative to
    the angles at that end (so the middle point is zero)."""

    wheel_steps: NDArray[np.float64]
    laser_motion: NDArray[np.float64]
    laser_covariance: NDArray[np.float64] | None = None
    start_ns: int | None = None
    edges: NDArray[np.float64] | None = None
    edge_grid: EdgeGrid | None = None
    #: The time offset [s] the scans of this sample were deskewed with (None: not deskewed,
    #: or unknown). A sample deskewed with another δ than the final one is excluded.
    deskew_offset_s: float | None = None
    #: How consistent the odometry's stamps were when the sample was made: the median of
    #: how far the cubic through its neighbours misses a message, relative to its step
    #: (``odom_buffer.WheelOdometryBuffer.timing_miss``) [-]; None: unknown.
    timing_miss: float | None = None
    #: The odometry's median period when the sample was made [s]; None: unknown.
    odometry_period_s: float | None = None
    #: The stamp of the odometry message nearest the end of the interval minus the end's [s]
    #: (0: the odometry comes with the scan); None: unknown.
    odometry_offset_s: float | None = None
    #: The frame_id of the laser whose scans gave ``laser_motion`` ('' with one laser).
    laser: str = ''

    @property
    def duration_s(self) -> float:
        return float(self.wheel_steps[:, 2].sum())

    @staticmethod
    def constant_speed(*, duration_s: float, left_rad_s: float, right_rad_s: float,
                       laser_motion: ArrayLike,
                       laser_covariance: ArrayLike | None = None) -> 'MotionSample':
        """The reference implementation's sample: constant wheel speeds over the interval."""
        steps = np.array([[left_rad_s * duration_s, right_rad_s * duration_s, duration_s]])
        cov = None if laser_covariance is None else np.asarray(laser_covariance, dtype=float)
        return MotionSample(steps, np.asarray(laser_motion, dtype=float), cov)


@dataclass(frozen=True)
class MotionSamples:
    """Samples packed into flat arrays for vectorised solving.

    ``steps`` is ``(M, 3)`` for all sub-steps of all samples; sample k owns
    ``steps[offsets[k]:offsets[k + 1]]``. ``laser_motion`` is ``(N, 3)``;
    ``laser_covariance`` is ``(N, 3, 3)`` or None when no sample carries one.
    """

    steps: NDArray[np.float64]
    offsets: NDArray[np.int64]
    laser_motion: NDArray[np.float64]
    laser_covariance: NDArray[np.float64] | None = None
    start_ns: NDArray[np.int64] | None = field(default=None)
    #: ``(N, 2, n, 2)`` edges of every sample (see :class:`MotionSample`), or None.
    edges: NDArray[np.float64] | None = None
    edge_grid: EdgeGrid | None = None
    #: ``(N,)`` each sample's :data:`OPTIONAL_NUMBERS` (see :class:`MotionSample`), NaN where
    #: unknown; or None.
    deskew_offset_s: NDArray[np.float64] | None = None
    timing_miss: NDArray[np.float64] | None = None
    odometry_period_s: NDArray[np.float64] | None = None
    odometry_offset_s: NDArray[np.float64] | None = None
    #: ``(N,)`` each sample's laser frame (see :class:`MotionSample`), or None when no
    #: sample names one.
    laser: NDArray[np.str_] | None = None

    def __len__(self) -> int:
        return int(self.laser_motion.shape[0])

    @cached_property
    def wheel_totals_rad(self) -> NDArray[np.float64]:
        """``(N, 2)``: total Δφ_L, Δφ_R of each sample."""
        return np.add.reduceat(self.steps[:, :2], self.offsets[:-1], axis=0)

    @property
    def duration_s(self) -> NDArray[np.float64]:
        return np.add.reduceat(self.steps[:, 2], self.offsets[:-1])

    def continues_previous(self, tolerance_ns: int = CHAIN_TOLERANCE_NS) -> NDArray[np.bool_]:
        """``(N,)``: True where a sample starts where the one before it ended (within
        ``tolerance_ns``): the two share a keyframe scan. False for the first sample and for
        samples without stamps (the reference format)."""
        out = np.zeros(len(self), dtype=bool)
        if self.start_ns is None or len(self) < 2:
            return out
        start = np.asarray(self.start_ns, dtype=np.int64)
        expected = start[:-1] + np.round(self.duration_s[:-1] * 1e9).astype(np.int64)
        out[1:] = np.abs(start[1:] - expected) <= tolerance_ns
        return out

    def subset(self, mask_or_index: ArrayLike) -> 'MotionSamples':
        """The samples selected by a boolean mask or an index array, in order."""
        idx = np.asarray(mask_or_index)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        counts = np.diff(self.offsets)[idx]
        step_idx = (np.repeat(self.offsets[idx] - np.concatenate([[0], np.cumsum(counts)[:-1]]),
                              counts) + np.arange(counts.sum()))
        return MotionSamples(
            steps=self.steps[step_idx],
            offsets=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
            laser_motion=self.laser_motion[idx],
            laser_covariance=None if self.laser_covariance is None else self.laser_covariance[idx],
            start_ns=None if self.start_ns is None else self.start_ns[idx],
            edges=None if self.edges is None else self.edges[idx],
            edge_grid=self.edge_grid,
            **{name: None if getattr(self, name) is None else getattr(self, name)[idx]
               for name in (*OPTIONAL_NUMBERS, 'laser')},
        )

    def by_laser(self) -> list[tuple[str, 'MotionSamples']]:
        """Each laser's samples, the lasers in the order they first appear (one group,
        named '', when no sample names a laser)."""
        if self.laser is None:
            return [('', self)]
        return [(str(name), self.subset(self.laser == name))
                for name in dict.fromkeys(self.laser.tolist())]

    def to_list(self) -> list[MotionSample]:
        out = []
        for k in range(len(self)):
            cov = None if self.laser_covariance is None else self.laser_covariance[k]
            start = None if self.start_ns is None else int(self.start_ns[k])
            edges = None if self.edges is None else self.edges[k]
            numbers = {name: _number_at(getattr(self, name), k) for name in OPTIONAL_NUMBERS}
            out.append(MotionSample(self.steps[self.offsets[k]:self.offsets[k + 1]],
                                    self.laser_motion[k], cov, start, edges,
                                    None if edges is None else self.edge_grid, **numbers,
                                    laser='' if self.laser is None else str(self.laser[k])))
        return out

    @staticmethod
    def pack(samples: Iterable[MotionSample], *, validate: bool = True) -> 'MotionSamples':
        """Pack samples; all or none must carry a covariance. Raises SampleFormatError.
        ``validate=False`` skips the per-sample checks, for samples the pipeline made."""
        items: Sequence[MotionSample] = list(samples)
        if not items:
            return MotionSamples(np.zeros((0, 3)), np.zeros(1, dtype=np.int64), np.zeros((0, 3)))
        if validate:
            for k, s in enumerate(items):
                validate_sample(s, label=f'sample {k}: ')
        with_cov = [s.laser_covariance is not None for s in items]
        if any(with_cov) and not all(with_cov):
            raise SampleFormatError(
                f'{with_cov.count(True)} of {len(items)} samples carry a laser covariance: '
                'give it for all samples or for none')
        grids = {s.edge_grid for s in items}
        with_edges = grids != {None}
        if with_edges and (len(grids) != 1 or any(s.edges is None for s in items)):
            raise SampleFormatError('samples with odometry edges must all have them, on one '
                                    f'grid (found {len(grids)} grids)')
        counts = [s.wheel_steps.shape[0] for s in items]
        starts = [s.start_ns for s in items]
        return MotionSamples(
            steps=np.concatenate([s.wheel_steps for s in items]).astype(float),
            offsets=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
            laser_motion=np.stack([s.laser_motion for s in items]).astype(float),
            laser_covariance=(np.stack([s.laser_covariance for s in items]).astype(float)
                              if all(with_cov) else None),
            start_ns=(np.array(starts, dtype=np.int64) if all(t is not None for t in starts)
                      else None),
            edges=np.stack([s.edges for s in items]).astype(float) if with_edges else None,
            edge_grid=items[0].edge_grid if with_edges else None,
            **{name: _optional([getattr(s, name) for s in items]) for name in OPTIONAL_NUMBERS},
            laser=np.array([s.laser for s in items]) if any(s.laser for s in items) else None,
        )


def _number_at(values: NDArray[np.float64] | None, k: int) -> float | None:
    """Sample k's optional number from its (N,) array (None: unknown)."""
    return None if values is None or np.isnan(values[k]) else float(values[k])


def _optional(values: list[float | None]) -> NDArray[np.float64] | None:
    """``(N,)`` of optional per-sample numbers, NaN where None; None when all are."""
    if all(v is None for v in values):
        return None
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def validate_sample(s: MotionSample, *, label: str = '') -> None:
    """Raise SampleFormatError (prefixed with ``label``) for shapes, non-finite values,
    non-positive durations, or a covariance that is not symmetric positive definite."""
    steps = np.asarray(s.wheel_steps)
    if steps.ndim != 2 or steps.shape[1] != 3 or steps.shape[0] == 0:
        raise SampleFormatError(f'{label}wheel_steps must be (K>=1, 3), got {steps.shape}')
    if np.asarray(s.laser_motion).shape != (3,):
        raise SampleFormatError(f'{label}laser_motion must have 3 elements')
    if not (np.all(np.isfinite(steps)) and np.all(np.isfinite(s.laser_motion))):
        raise SampleFormatError(f'{label}non-finite wheel rotation or laser motion')
    if np.any(steps[:, 2] <= 0.0):
        raise SampleFormatError(f'{label}every sub-step needs a duration > 0 s')
    if s.edges is not None:
        grid = s.edge_grid
        edges = np.asarray(s.edges)
        if grid is None or edges.shape != (2, grid.n, 2) or not np.all(np.isfinite(edges)):
            raise SampleFormatError(f'{label}edges must be finite, (2, n, 2) on an edge grid')
    for value, name in ((s.timing_miss, 'odometry_timing'), (s.odometry_period_s,
                                                              'odometry_period')):
        if value is not None and not (math.isfinite(value) and value >= 0.0):
            raise SampleFormatError(f'{label}{name} must be a number >= 0')
    if s.odometry_offset_s is not None and not math.isfinite(s.odometry_offset_s):
        raise SampleFormatError(f'{label}odometry_offset must be a finite number')
    if s.laser_covariance is not None:
        cov = np.asarray(s.laser_covariance)
        if cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
            raise SampleFormatError(f'{label}laser covariance must be a finite 3x3 matrix')
        if not np.allclose(cov, cov.T, rtol=1e-9, atol=1e-15) or \
                np.any(np.linalg.eigvalsh(0.5 * (cov + cov.T)) <= 0.0):
            raise SampleFormatError(f'{label}laser covariance is not symmetric positive definite')
