"""The files a calibration produces, written the same way by ``~/save`` and ``bag``."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from .estimator import CalibrationResult
from .persistence import calibration_document, write_calibration
from .samples import MotionSample


@dataclass(frozen=True)
class CalibrationContext:
    """What the files record besides the result: nominal values [m], frames, rejections."""

    nominal_wheel_radius_m: float
    nominal_wheel_base_m: float
    base_frame: str
    laser_frame: str
    samples_rejected: int
    source: str


def save_outputs(directory: str | os.PathLike[str], result: CalibrationResult,
                 samples: Sequence[MotionSample], context: CalibrationContext
                 ) -> dict[str, Path]:
    """Write ``calibration.yaml`` and ``samples.jsonl`` into ``directory``; returns their
    paths by name. Raises OutputPathError; nothing is lost (the caller keeps the samples)."""
    document = calibration_document(
        result, nominal_wheel_radius_m=context.nominal_wheel_radius_m,
        nominal_wheel_base_m=context.nominal_wheel_base_m, base_frame=context.base_frame,
        laser_frame=context.laser_frame, samples_rejected=context.samples_rejected)
    meta: dict[str, Any] = {'nominal': document['nominal'], 'frames': document['frames'],
                            'source': context.source}
    return write_calibration(directory, document, samples, meta=meta)
