"""The files a calibration produces, written the same way by ``~/save`` and ``bag``."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.samples import MotionSample, MotionSamples
from odom_laser_calib.io.atomic import write_text_atomic
from odom_laser_calib.io.calibration_file import calibration_document, calibration_yaml
from odom_laser_calib.io.picture import render_report, write_report
from odom_laser_calib.io.samples_file import write_samples
from odom_laser_calib.pipeline.calibrator import CalibrationContext

CALIBRATION_FILE = 'calibration.yaml'
SAMPLES_FILE = 'samples.jsonl'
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
    out = Path(directory).expanduser()
    paths = {'samples': write_samples(out / SAMPLES_FILE, list(samples), meta=meta),
             'calibration': write_text_atomic(out / CALIBRATION_FILE,
                                              calibration_yaml(document))}
    image = render_report(MotionSamples.pack(samples), result,
                          nominal_wheel_radius_m=context.nominal_wheel_radius_m,
                          nominal_wheel_base_m=context.nominal_wheel_base_m,
                          initial_laser_pose=context.initial_laser_pose, truth=context.truth,
                          title=f'Calibration report: {context.source}')
    paths['picture'] = write_report(out / PICTURE_FILE, image)
    return paths
