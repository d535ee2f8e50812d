"""The files a calibration produces, written the same way by ``~/save`` and ``bag``."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from .estimator import CalibrationResult
from .persistence import calibration_document, write_calibration
from .picture import render_report, write_report
from .samples import MotionSample, MotionSamples


@dataclass(frozen=True)
class CalibrationContext:
    """What the files record besides the result: nominal values [m], frames, rejections."""

    nominal_wheel_radius_m: float
    nominal_wheel_base_m: float
    base_frame: str
    laser_frame: str
    samples_rejected: int
    source: str
    #: The laser pose guess (x [m], y [m], yaw [rad]) before calibration, for the picture.
    initial_laser_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: Ground truth of a simulated drive (the six parameter names), kept in the sample
    #: file's meta so that ``solve`` and ``report`` show the errors; None for real data.
    truth: dict[str, float] | None = None


PICTURE_FILE = 'calibration.png'


def save_outputs(directory: str | os.PathLike[str], result: CalibrationResult,
                 samples: Sequence[MotionSample], context: CalibrationContext
                 ) -> dict[str, Path]:
    """Write ``calibration.yaml``, ``samples.jsonl`` and ``calibration.png`` (the report
    picture) into ``directory``; returns their paths by name. ``result`` must be the estimate
    from exactly these ``samples``. Raises OutputPathError; nothing is lost (the caller keeps
    the samples)."""
    document = calibration_document(
        result, nominal_wheel_radius_m=context.nominal_wheel_radius_m,
        nominal_wheel_base_m=context.nominal_wheel_base_m, base_frame=context.base_frame,
        laser_frame=context.laser_frame, samples_rejected=context.samples_rejected)
    meta: dict[str, Any] = {'nominal': document['nominal'], 'frames': document['frames'],
                            'initial_laser_pose': [float(v) for v in context.initial_laser_pose],
                            'source': context.source}
    if context.truth is not None:
        meta['truth'] = {k: float(v) for k, v in context.truth.items()}
    paths = write_calibration(directory, document, samples, meta=meta)
    image = render_report(MotionSamples.pack(samples), result,
                          nominal_wheel_radius_m=context.nominal_wheel_radius_m,
                          nominal_wheel_base_m=context.nominal_wheel_base_m,
                          initial_laser_pose=context.initial_laser_pose, truth=context.truth,
                          title=f'Calibration report: {context.source}')
    paths['picture'] = write_report(Path(directory).expanduser() / PICTURE_FILE, image)
    return paths
