"""The drift picture (``monitor --picture``) from made-up monitor states: display units,
where the alarm markers go, a parameter that was never observable."""
from __future__ import annotations

import math

import numpy as np
import pytest

from odom_laser_calib.core.drift import Alarm, DriftState, ParameterDrift, Reference
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.io.picture import DRIFT_IMAGE_SIZE, drift_series, render_drift
from odom_laser_calib.io.picture.drift import (
    BAND_COLOR,
    DESIGN_COLOR,
    DETECTED_COLOR,
    DRIFT_COLOR,
    DRIFT_PANELS,
    SINCE_COLOR,
)

START_NS = 5_000_000_000
#: Blocks of one minute each [ns].
BLOCK_NS = 60_000_000_000
N_BLOCKS = 12
REFERENCE = np.array([0.05, 0.051, 0.3, 0.1, -0.02, 0.01])
DESIGN = np.array([1.25e-4, 1.275e-4, 1.5e-3, 0.01, 0.01, 0.004363])
#: The drift of each parameter in SI units: the left radius -0.5 % (an alarm), the others
#: a tenth of their design size.
DRIFT = np.array([-0.005 * 0.05, *(0.1 * DESIGN[1:])])
#: The left radius's change began after block 3 and was found at block 7 (0-based).
SINCE_BLOCK, DETECTED_BLOCK = 3, 7
#: Pixel tolerance of a marker's place [px] (rounding and the line's width).
MARKER_TOL_PX = 1.5
#: Fewest pixels of an element's colour for it to count as drawn.
MIN_COLOUR_PIXELS = 40
#: Display units: %, %, %, cm, cm, deg per SI unit.
FACTORS = np.array([100 / 0.05, 100 / 0.051, 100 / 0.3, 100.0, 100.0, math.degrees(1.0)])


def _states() -> list[DriftState]:
    """Twelve blocks; the laser y is never observable, the base only from block 4 on."""
    alarm = Alarm(0, -1, START_NS + SINCE_BLOCK * BLOCK_NS,
                  START_NS + (DETECTED_BLOCK + 1) * BLOCK_NS, DRIFT[0], 0.2 * DESIGN[0])
    states = []
    for i in range(N_BLOCKS):
        stamp = START_NS + (i + 1) * BLOCK_NS
        params = []
        for k, name in enumerate(PARAM_NAMES):
            observable = name != 'laser_y' and (name != 'wheel_base' or i >= 4)
            std = (0.3 if observable else 3.0) * DESIGN[k]
            params.append(ParameterDrift(
                name=name, reference=REFERENCE[k], change=DRIFT[k], std=std, z=DRIFT[k] / std,
                observable=observable, design_size=DESIGN[k], cusum_fraction=(0.0, 0.0),
                alarm=alarm if k == 0 and i >= DETECTED_BLOCK else None))
        states.append(DriftState(stamp_ns=stamp, blocks=i + 1, samples=10 * (i + 1),
                                 outliers=0, window_outlier_fraction=0.0, window_s=60.0 * (i + 1),
                                 parameters=tuple(params), change=DRIFT.copy(),
                                 covariance=np.eye(6), threshold=12.0,
                                 noise_std=(1e-3, 1e-3, 1e-3)))
    return states


def _count(panel: np.ndarray, bgr: tuple[int, int, int]) -> int:
    return int(np.all(panel == np.array(bgr, np.uint8), axis=-1).sum())


def test_series_are_in_display_units_with_the_alarm_times():
    series = drift_series(_states(), start_ns=START_NS)
    assert [s.name for s in series] == list(PARAM_NAMES)
    np.testing.assert_allclose(series[0].t_min, np.arange(1, N_BLOCKS + 1))
    for k, s in enumerate(series):
        np.testing.assert_allclose(s.change, DRIFT[k] * FACTORS[k])
        assert s.design_size == pytest.approx(DESIGN[k] * FACTORS[k])
    assert series[0].change[0] == pytest.approx(-0.5)  # % of the reference
    assert series[5].design_size == pytest.approx(0.25, abs=1e-4)  # degrees
    assert series[0].alarm_since_min == pytest.approx(SINCE_BLOCK)
    assert series[0].alarm_detected_min == pytest.approx(DETECTED_BLOCK + 1)
    assert series[1].alarm_since_min is None
    assert not series[4].ever_observable and series[2].observable.sum() == N_BLOCKS - 4


def test_picture_marks_the_alarm_where_it_happened_and_says_what_is_not_observable():
    img = render_drift(_states(), Reference(params=REFERENCE, covariance=np.eye(6),
                                            source='/robots/r1/calibration.yaml',
                                            made='2026-12-01 10:00 UTC'), start_ns=START_NS)
    assert (img.shape[1], img.shape[0]) == DRIFT_IMAGE_SIZE
    t_max = float(N_BLOCKS)
    for k, (x0, y0, x1, y1) in enumerate(DRIFT_PANELS):
        panel = img[y0:y1 + 1, x0:x1 + 1]
        assert _count(panel, DESIGN_COLOR) >= MIN_COLOUR_PIXELS, PARAM_NAMES[k]
        drawn = PARAM_NAMES[k] != 'laser_y'
        assert (_count(panel, BAND_COLOR) >= MIN_COLOUR_PIXELS) == drawn, PARAM_NAMES[k]
        assert (_count(panel, DRIFT_COLOR) > 0) == drawn, PARAM_NAMES[k]
        for colour, minutes in ((SINCE_COLOR, SINCE_BLOCK), (DETECTED_COLOR, DETECTED_BLOCK + 1)):
            columns = np.flatnonzero(np.all(panel == np.array(colour, np.uint8), axis=-1)
                                     .sum(axis=0) > 0.8 * (y1 - y0))
            if k != 0:
                assert columns.size == 0, PARAM_NAMES[k]
                continue
            expected = minutes / t_max * (x1 - x0)
            assert columns.size and np.all(np.abs(columns - expected) <= MARKER_TOL_PX), \
                (columns, expected)
    # The base is drawn only where it is observable: nothing of it left of block 5's end.
    x0, y0, x1, y1 = DRIFT_PANELS[2]
    left = img[y0:y1 + 1, x0 + 2:x0 + int(4.5 / t_max * (x1 - x0))]
    assert _count(left, BAND_COLOR) == 0 and _count(left, DRIFT_COLOR) == 0


def test_no_state_is_an_error():
    with pytest.raises(ValueError, match='no block'):
        drift_series([], start_ns=0)
