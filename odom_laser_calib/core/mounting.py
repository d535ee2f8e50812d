"""Is the laser mounted upside down? The sign of its rotation against the wheels'.

A rigid laser turns with the robot by the same angle about the vertical, whatever its yaw or
position; mounted upside down (roll π), its own z axis points down, so it reports every turn
with the opposite sign: its scans are the mirror image of an upright laser's. Counted over
the samples that turn clearly in both measurements (the wheel rotation predicted with the
nominal values), a laser that turns the other way in nearly all of them is upside down — or
the wheels are (left and right swapped, both signs inverted), which the wheel data alone
cannot tell apart; with odometry poses as input the robot's own odometry would then turn
the wrong way, so the laser is the likely one.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from odom_laser_calib.core.likelihood import predict_robot_motion
from odom_laser_calib.core.samples import MotionSamples

#: A sample counts when both the laser and the wheels turned more than this [rad] (8.6°).
MIN_TURN_RAD = 0.15
#: Fewest such samples before a verdict.
MIN_TURNING_SAMPLES = 5
#: Fraction of them turning the other way that makes the laser "opposite" [-].
OPPOSITE_FRACTION = 0.8


@dataclass(frozen=True)
class RotationSigns:
    """``turning``: samples where both turned clearly; ``opposite``: those of them where the
    laser turned the other way."""

    turning: int
    opposite: int

    @property
    def decided(self) -> bool:
        return self.turning >= MIN_TURNING_SAMPLES

    @property
    def laser_opposite(self) -> bool:
        """The laser turns against the wheels in nearly all clear turns."""
        return self.decided and self.opposite >= OPPOSITE_FRACTION * self.turning


def rotation_signs(samples: MotionSamples, *, wheel_radius_m: float,
                   wheel_base_m: float) -> RotationSigns:
    """Count the clear turns and those the laser made the other way, with the wheel rotation
    predicted from the nominal radius [m] and base [m]."""
    if len(samples) == 0:
        return RotationSigns(0, 0)
    params = np.array([wheel_radius_m, wheel_radius_m, wheel_base_m, 0.0, 0.0, 0.0])
    wheels = predict_robot_motion(params, samples)[:, 2]
    laser = samples.laser_motion[:, 2]
    clear = (np.abs(wheels) > MIN_TURN_RAD) & (np.abs(laser) > MIN_TURN_RAD)
    opposite = clear & (np.sign(wheels) != np.sign(laser))
    return RotationSigns(int(clear.sum()), int(opposite.sum()))


def upside_down_advice(signs: RotationSigns, *, upside_down: bool, source: str) -> str:
    """What to set when the laser turns against the wheels ('' when it does not), given the
    current ``scan.upside_down`` and ``odometry.source``."""
    if not signs.laser_opposite:
        return ''
    seen = (f'the laser turned opposite to the wheels in {signs.opposite} of {signs.turning} '
            'clear turns')
    if upside_down:
        return (f'{seen}, with scan.upside_down true: the laser is probably upright; set '
                'scan.upside_down false')
    wheels = (' (or the wheel joints are swapped or both inverted: check '
              'odometry.left_wheel_joint / right_wheel_joint)' if source == 'joint_states'
              else '')
    return (f'{seen}: the laser is probably mounted upside down (its beams sweep clockwise '
            f'seen from above); set scan.upside_down true{wheels}, call ~/reset and drive again')
