"""Keyframe selection: which scans become the ends of motion samples.

A scan becomes a keyframe when the robot travelled ``min_translation_m`` or turned
``min_rotation_rad`` since the last keyframe (predicted from the wheel rotations with the
current estimate), or when ``max_interval_s`` passed and the robot moved at all. A robot that
stood still for ``max_interval_s`` renews the reference without a sample, so that stationary
periods produce nothing. The selector only decides; :meth:`KeyframeSelector.accept` moves the
reference, so that a keyframe the ICP queue had no room for does not break the chain.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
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
