"""Scans deskewed with a provisional time offset, and what becomes of them: the one place.

The deskew (:func:`odom_laser_calib.matching.scan.deskew`) reads the laser's poses over a
sweep from the odometry at the capture times ``stamp − δ``, so it needs the time offset δ
(:mod:`odom_laser_calib.core.time_offset`). Until δ is determined (estimating it no longer
inflates the six parameters' σ: ``TimeOffsetEstimate.determined``) the scans are deskewed
with a provisional δ (``time_offset.initial``). A sample's laser motion then carries the
deskew error of the wrong δ, which is largest where δ shows (the robot accelerating): left
in, it would pull δ and the six towards the provisional value. Two rules take it out:

1. :class:`ProvisionalDeskew` keeps the keyframes deskewed with a provisional δ, from the
   first such keyframe on, at most :data:`MAX_KEYFRAMES` (each holds a scan and the odometry
   around it: the cap bounds the memory). Once δ is determined they are deskewed and matched
   again (:meth:`ProvisionalDeskew.settle`) when their δ is more than
   ``time_offset.deskew_tolerance`` from it, else let go.
2. :func:`deskewed_otherwise`: samples still deskewed with another δ (keyframes beyond the
   cap, a samples file collected before δ was known) are left out of the estimate at δ, but
   only while they are at most :data:`MAX_LEFT_OUT` of all samples: before that the
   estimate needs them (δ cannot be determined without them).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

#: Keyframes kept for a re-deskew, at most [keyframes].
MAX_KEYFRAMES = 1000
#: Samples deskewed with another δ are left out only while they are at most this fraction [-].
MAX_LEFT_OUT = 0.5

KeyframeT = TypeVar('KeyframeT')


@dataclass
class ProvisionalDeskew(Generic[KeyframeT]):
    """The keyframes to deskew again once δ is determined (see the module docstring)."""

    max_keyframes: int = MAX_KEYFRAMES
    _kept: list[KeyframeT] = field(default_factory=list)
    _offset_s: float = 0.0
    #: Keyframes since the first kept one that the cap turned away.
    beyond_cap: int = 0

    def __len__(self) -> int:
        return len(self._kept)

    @property
    def offset_s(self) -> float | None:
        """The δ [s] the kept keyframes were deskewed with (None: none kept)."""
        return self._offset_s if self._kept else None

    def keep(self, keyframe: KeyframeT, *, offset_s: float, provisional: bool) -> bool:
        """Offer a keyframe just deskewed with ``offset_s`` [s]; ``provisional``: that δ is
        not determined yet. From the first provisional keyframe on, every keyframe is kept
        (those after it may still be deskewed with an undetermined δ) until
        :data:`max_keyframes`; returns whether this one was."""
        if not (provisional or self._kept):
            return False
        if len(self._kept) >= self.max_keyframes:
            self.beyond_cap += 1
            return False
        if not self._kept:
            self._offset_s = float(offset_s)
        self._kept.append(keyframe)
        return True

    def settle(self, determined_s: float, tolerance_s: float) -> list[KeyframeT]:
        """δ is determined at ``determined_s`` [s]: the kept keyframes to deskew and match
        again, in order (none when they were deskewed within ``tolerance_s`` [s] of it).
        Forgets them either way."""
        kept, offset_s = self._kept, self._offset_s
        self.clear()
        return kept if kept and abs(offset_s - determined_s) > tolerance_s else []

    def clear(self) -> None:
        self._kept = []
        self.beyond_cap = 0


def deskewed_otherwise(deskew_offset_s: NDArray[np.float64] | None, delta_s: float,
                       tolerance_s: float) -> NDArray[np.bool_] | None:
    """``(N,)`` the samples whose scans were deskewed with a δ more than ``tolerance_s`` [s]
    from ``delta_s`` [s] (``deskew_offset_s``: per sample [s], NaN where unknown), to leave
    out — when they are at most :data:`MAX_LEFT_OUT` of the samples; None when none is left
    out (none deskewed otherwise, or too many)."""
    if deskew_offset_s is None:
        return None
    with np.errstate(invalid='ignore'):
        mask = np.abs(np.asarray(deskew_offset_s) - delta_s) > tolerance_s
    return mask if 0 < mask.sum() <= MAX_LEFT_OUT * mask.size else None
