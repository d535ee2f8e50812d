"""Keyframe selection: which scans become the ends of motion samples.

A scan becomes a keyframe when the robot travelled ``min_translation_m`` or turned
``min_rotation_rad`` since the last keyframe (predicted from the wheel rotations with the
current estimate), or when ``max_interval_s`` passed and the robot moved at all. A robot that
stood still for ``max_interval_s`` renews the reference without a sample, so that stationary
periods produce nothing. The selector only decides; :meth:`KeyframeSelector.accept` moves the
reference (and :meth:`KeyframeSelector.restore` moves it back), so that a keyframe the ICP
queue had no room for does not break the chain.

With odometry slower than the laser, :class:`MessageAlignment` holds a keyframe back to the
scan nearest an odometry message: there the wheel angles are read, not interpolated.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

from odom_laser_calib.config import KeyframeConfig


class Decision(Enum):
    FIRST = 'first'            #: no reference yet: this scan becomes it
    KEYFRAME = 'keyframe'      #: enough motion: a motion sample ends here
    STATIONARY = 'stationary'  #: no motion for max_interval: renew the reference, no sample
    SKIP = 'skip'              #: not yet


@dataclass(frozen=True)
class Reference:
    stamp_ns: int
    wheels_rad: tuple[float, float]


class KeyframeSelector:
    def __init__(self, config: KeyframeConfig) -> None:
        self._config = config
        self._reference: Reference | None = None

    @property
    def reference(self) -> Reference | None:
        return self._reference

    def reset(self) -> None:
        self._reference = None

    def consider(self, stamp_ns: int, wheels_rad: tuple[float, float], *,
                 radius_left_m: float, radius_right_m: float, wheel_base_m: float) -> Decision:
        ref = self._reference
        if ref is None:
            return Decision.FIRST
        dl = wheels_rad[0] - ref.wheels_rad[0]
        dr = wheels_rad[1] - ref.wheels_rad[1]
        # The arc of constant wheel speeds (eq. 4): its chord is |ds| sinc(θ/2). Plain floats:
        # this runs for every scan.
        ds = 0.5 * (radius_left_m * dl + radius_right_m * dr)
        th = (radius_right_m * dr - radius_left_m * dl) / wheel_base_m
        half = 0.5 * th
        chord = abs(ds) if half == 0.0 else abs(ds * math.sin(half) / half)
        cfg = self._config
        if chord >= cfg.min_translation_m or abs(th) >= cfg.min_rotation_rad:
            return Decision.KEYFRAME
        if (stamp_ns - ref.stamp_ns) * 1e-9 >= cfg.max_interval_s:
            moving = max(abs(dl), abs(dr)) >= cfg.stationary_wheel_rad
            return Decision.KEYFRAME if moving else Decision.STATIONARY
        return Decision.SKIP

    def accept(self, stamp_ns: int, wheels_rad: tuple[float, float]) -> None:
        self._reference = Reference(int(stamp_ns), (float(wheels_rad[0]), float(wheels_rad[1])))

    def restore(self, reference: Reference | None) -> None:
        """Go back to an earlier reference (a keyframe taken back), or to none."""
        self._reference = reference


@dataclass
class MessageAlignment:
    """Which scans may end a keyframe interval when odometry is slower than the laser.

    Between odometry messages the wheel angles are interpolated (the simulated 5 Hz
    odometry's spline is off by 0.25 mm RMS at a random time, 4 Hz by 0.4 mm); at a message
    they are read. So a scan that would be a keyframe waits for the scan within half a scan
    period of a message (the one nearest it), for at most one odometry period.
    """

    _waiting_since_ns: int | None = field(default=None)

    def allows(self, stamp_ns: int, *, message_distance_ns: int, scan_period_ns: float | None,
               odometry_period_ns: float | None) -> bool:
        """Whether the scan stamped ``stamp_ns``, ``message_distance_ns`` from the nearest
        odometry message, may be a keyframe (periods None: not known yet, any scan may)."""
        if scan_period_ns is None or odometry_period_ns is None or \
                odometry_period_ns <= scan_period_ns or message_distance_ns <= 0.5 * scan_period_ns:
            return True
        if self._waiting_since_ns is None:
            self._waiting_since_ns = stamp_ns
        return stamp_ns - self._waiting_since_ns >= odometry_period_ns

    def reset(self) -> None:
        """A keyframe was taken (or the chain restarts): the next one waits afresh."""
        self._waiting_since_ns = None
