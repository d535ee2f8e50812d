"""The files a calibration produces, written the same way by ``~/save`` and ``bag``.

``calibration.yaml``, ``samples.jsonl`` and ``calibration.png`` are written as one set
(:func:`odom_laser_calib.io.atomic.write_file_set`): after a crash at any instant the output
directory holds the complete old set or the complete new one. Each of
``<output>/calibration.yaml`` etc. is a symbolic link into the hidden
``<output>/.odom_laser_calib/current/``; to read a consistent set while another save may be
running, resolve that directory once (``os.path.realpath``) and read the files from there.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

from odom_laser_calib.config import OutputConfig
from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.samples import MotionSample, MotionSamples
from odom_laser_calib.io.atomic import check_file_set_targets, write_file_set, write_text_atomic
from odom_laser_calib.io.calibration_file import calibration_document, calibration_yaml
from odom_laser_calib.io.picture import render_report, write_report
from odom_laser_calib.io.samples_file import write_samples
from odom_laser_calib.pipeline.calibrator import CalibrationContext

CALIBRATION_FILE = 'calibration.yaml'
SAMPLES_FILE = 'samples.jsonl'
PICTURE_FILE = 'calibration.png'
#: The files of one save, in the order they are written.
OUTPUT_FILES = (SAMPLES_FILE, CALIBRATION_FILE, PICTURE_FILE)
_KEYS = {SAMPLES_FILE: 'samples', CALIBRATION_FILE: 'calibration', PICTURE_FILE: 'picture'}


def check_output_directory(directory: str | os.PathLike[str], *,
                           config: OutputConfig = OutputConfig()) -> Path:
    """The expanded output directory, if :func:`save_outputs` can write there; checked
    without writing anything (e.g. when ``output.directory`` is set). Raises OutputPathError
    for an empty path, an unknown ``~user``, a file instead of a directory, or a directory
    where one of the files goes."""
    return check_file_set_targets(directory, OUTPUT_FILES, config=config)


def save_outputs(directory: str | os.PathLike[str], result: CalibrationResult,
                 samples: Sequence[MotionSample], context: CalibrationContext, *,
                 config: OutputConfig = OutputConfig()) -> dict[str, Path]:
    """Write ``calibration.yaml``, ``samples.jsonl`` and ``calibration.png`` (the report
    picture) into ``directory`` as one set; returns their paths by name ('calibration',
    'samples', 'picture'). ``result`` must be the estimate from exactly these ``samples``.
    Raises OutputPathError, before writing anything when a path is in the way; nothing is
    lost (the caller keeps the samples, the old set stays complete)."""
    check_output_directory(directory, config=config)
    document = calibration_document(
        result, nominal_wheel_radius_m=context.nominal_wheel_radius_m,
        nominal_wheel_base_m=context.nominal_wheel_base_m, base_frame=context.base_frame,
        laser_frame=context.laser_frame, samples_rejected=context.samples_rejected,
        upside_down=context.upside_down)
    meta: dict[str, Any] = {'nominal': document['nominal'], 'frames': document['frames'],
                            'initial_laser_pose': [float(v) for v in context.initial_laser_pose],
                            'source': context.source}
    if context.truth is not None:
        meta['truth'] = {k: float(v) for k, v in context.truth.items()}
    items = list(samples)
    image = render_report(MotionSamples.pack(items), result,
                          nominal_wheel_radius_m=context.nominal_wheel_radius_m,
                          nominal_wheel_base_m=context.nominal_wheel_base_m,
                          initial_laser_pose=context.initial_laser_pose, truth=context.truth,
                          title=f'Calibration report: {context.source}')

    def write(staging: Path) -> None:
        write_samples(staging / SAMPLES_FILE, items, meta=meta)
        write_text_atomic(staging / CALIBRATION_FILE, calibration_yaml(document))
        write_report(staging / PICTURE_FILE, image)

    paths = write_file_set(directory, OUTPUT_FILES, write, config=config)
    return {_KEYS[name]: path for name, path in paths.items()}
