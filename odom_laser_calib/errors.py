"""Exception hierarchy. Every error says what is wrong and, where a driver can act, what to do."""
from __future__ import annotations


class CalibrationError(Exception):
    """Base class of every error raised by odom_laser_calib."""


class DegenerateDataError(CalibrationError):
    """The motion samples cannot determine the parameters; the message says what to drive."""

    advice: str = ''

    def __init__(self, message: str, *, advice: str = '') -> None:
        self.advice = advice or self.advice
        super().__init__(f'{message} {self.advice}'.strip())


class TooFewSamplesError(DegenerateDataError):
    advice = 'Keep driving: mix straight segments, turns in place and arcs of different curvature.'


class StraightOnlyError(DegenerateDataError):
    advice = ('The robot never turned: turn in place (both directions) and drive arcs of '
              'different curvature.')


class SpinOnlyError(DegenerateDataError):
    advice = 'The robot only turned in place: drive straight, forwards and backwards, and in arcs.'


class SingleCurvatureError(DegenerateDataError):
    advice = ('Every motion had the same left/right wheel speed ratio: drive arcs of different '
              'curvature, straight segments and turns in place.')


class SingularLinearStepError(DegenerateDataError):
    advice = 'Drive straight segments, turns in place and arcs of different curvature.'


class NoTranslationError(DegenerateDataError):
    advice = 'The robot hardly moved: drive straight segments and arcs.'


class ImplausibleResultError(CalibrationError):
    """The solve finished but gave a physically impossible result (e.g. a negative radius)."""


class UpsideDownError(ImplausibleResultError):
    """Both wheel radii came out negative: the laser turns opposite to the wheels (mounted
    upside down, or the wheels swapped or both inverted)."""


class SampleFormatError(CalibrationError):
    """A sample file or record is malformed; the message names the line."""


class DeskewError(CalibrationError):
    """Motion compensation of a scan is impossible: the sensor's motion does not cover the sweep."""
