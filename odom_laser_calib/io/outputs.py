"""The files a calibration produces, written the same way by ``~/save`` and ``bag``.

``calibration.yaml``, ``samples.jsonl`` and ``calibration.png`` are plain files written as
one save (:func:`odom_laser_calib.io.atomic.write_file_set`), each carrying the save's id:
the ``save_id`` key of the YAML, the ``save_id`` of the samples file's header, and a PNG
``tEXt`` chunk (keyword :data:`PNG_SAVE_ID_KEYWORD`) and the title of the picture. A reader
tells that the three belong together by their ids (:func:`save_ids`,
:func:`describe_mixed_set`); :func:`complete_saved_set` is what ``solve`` and ``report``
run before reading a set's samples file.
"""
from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any, Mapping, Protocol, Sequence

import yaml

from odom_laser_calib.config import EstimatorConfig, OutputConfig, TimeOffsetConfig
from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.samples import MotionSample, MotionSamples
from odom_laser_calib.io.atomic import (
    OutputPathError,
    check_file_set_targets,
    expand_path,
    new_save_id,
    read_journal,
    recover_file_set,
    write_file_set,
    write_text_atomic,
)
from odom_laser_calib.io.calibration_file import calibration_document, calibration_yaml
from odom_laser_calib.io.picture import render_report, write_report
from odom_laser_calib.io.png_text import png_text
from odom_laser_calib.io.samples_file import header_save_id, settings_meta, write_samples

CALIBRATION_FILE = 'calibration.yaml'
SAMPLES_FILE = 'samples.jsonl'
PICTURE_FILE = 'calibration.png'
#: The files of one save, in the order they are written and renamed into place.
OUTPUT_FILES = (SAMPLES_FILE, CALIBRATION_FILE, PICTURE_FILE)
_KEYS = {SAMPLES_FILE: 'samples', CALIBRATION_FILE: 'calibration', PICTURE_FILE: 'picture'}
#: The key of the save id in calibration.yaml (and in the samples file's header).
SAVE_ID_KEY = 'save_id'
#: The keyword of the PNG tEXt chunk that holds the save id.
PNG_SAVE_ID_KEYWORD = 'odom_laser_calib.save_id'
#: The top-level ``save_id:`` line of calibration.yaml.
_YAML_SAVE_ID = re.compile(rf'^{SAVE_ID_KEY}:.*$', re.MULTILINE)


class FileContext(Protocol):
    """What the files record besides the result, as plain values (e.g. the pipeline's
    ``CalibrationContext``): nominal values [m], frames, rejected intervals, the source, the
    initial laser pose (x [m], y [m], yaw [rad]), the ground truth of a simulated drive (the
    six parameter names; None for real data), whether the laser is upside down, and the
    settings of the estimate (estimator, time offset; None: not recorded)."""

    @property
    def nominal_wheel_radius_m(self) -> float: ...
    @property
    def nominal_wheel_base_m(self) -> float: ...
    @property
    def base_frame(self) -> str: ...
    @property
    def laser_frame(self) -> str: ...
    @property
    def samples_rejected(self) -> int: ...
    @property
    def source(self) -> str: ...
    @property
    def initial_laser_pose(self) -> tuple[float, float, float]: ...
    @property
    def truth(self) -> Mapping[str, float] | None: ...
    @property
    def upside_down(self) -> bool: ...
    @property
    def settings(self) -> tuple[EstimatorConfig, TimeOffsetConfig] | None: ...


def check_output_directory(directory: str | os.PathLike[str], *,
                           config: OutputConfig = OutputConfig()) -> Path:
    """The expanded output directory, if :func:`save_outputs` can write there; checked
    without writing anything (e.g. when ``output.directory`` is set). Raises OutputPathError
    for an empty path, an unknown ``~user``, a file instead of a directory, a directory that
    cannot be created (its nearest existing ancestor not a writable directory on a disk: a
    file, read-only, under /proc or /sys, a name too long), or a directory where one of the
    files goes."""
    return check_file_set_targets(directory, OUTPUT_FILES, config=config)


def save_outputs(directory: str | os.PathLike[str], result: CalibrationResult,
                 samples: Sequence[MotionSample], context: FileContext, *,
                 config: OutputConfig = OutputConfig(),
                 save_id: str | None = None) -> dict[str, Path]:
    """Write ``calibration.yaml``, ``samples.jsonl`` and ``calibration.png`` (the report
    picture) into ``directory`` as one save with the id ``save_id`` (default: a new one);
    returns their paths by name ('calibration', 'samples', 'picture'). ``result`` must be
    the estimate from exactly these ``samples``. Raises OutputPathError, before writing
    anything when a path is in the way; nothing is lost (the caller keeps the samples, the
    old set stays complete, a partial staging directory is removed)."""
    check_output_directory(directory, config=config)
    save_id = save_id or new_save_id()
    laser_frame, upside_down = context.laser_frame, context.upside_down
    if result.joint is not None and result.joint.used[0] != laser_frame:
        # The first laser was left out: the top level is the first laser in the estimate.
        laser_frame, upside_down = result.joint.used[0], False
    document = {SAVE_ID_KEY: save_id, **calibration_document(
        result, nominal_wheel_radius_m=context.nominal_wheel_radius_m,
        nominal_wheel_base_m=context.nominal_wheel_base_m, base_frame=context.base_frame,
        laser_frame=laser_frame, samples_rejected=context.samples_rejected,
        upside_down=upside_down)}
    meta: dict[str, Any] = {'nominal': document['nominal'], 'frames': document['frames'],
                            'initial_laser_pose': [float(v) for v in context.initial_laser_pose],
                            'source': context.source}
    if context.truth is not None:
        meta['truth'] = {k: float(v) for k, v in context.truth.items()}
    if context.laser_topics:
        meta['lasers'] = dict(context.laser_topics)
    if context.settings is not None:
        meta['settings'] = settings_meta(*context.settings)
    items = list(samples)
    packed = MotionSamples.pack(items)
    if result.joint is not None:  # the picture of the first laser's samples
        packed = dict(packed.by_laser())[result.joint.used[0]]
        document['lasers'] = {f: dict(v, topic=(context.laser_topics or {}).get(f, v['topic']))
                              for f, v in document['lasers'].items()}
    image = render_report(packed, result,
                          nominal_wheel_radius_m=context.nominal_wheel_radius_m,
                          nominal_wheel_base_m=context.nominal_wheel_base_m,
                          initial_laser_pose=context.initial_laser_pose, truth=context.truth,
                          title=f'Calibration report: {context.source} (save {save_id})')

    def write(staging: Path) -> None:
        write_samples(staging / SAMPLES_FILE, items, meta=meta, save_id=save_id)
        write_text_atomic(staging / CALIBRATION_FILE, calibration_yaml(document))
        write_report(staging / PICTURE_FILE, image, text={PNG_SAVE_ID_KEYWORD: save_id})

    paths = write_file_set(directory, OUTPUT_FILES, write, save_id=save_id, config=config)
    return {_KEYS[name]: path for name, path in paths.items()}


def save_ids(directory: str | os.PathLike[str]) -> dict[str, str | None]:
    """The save id of each file of the set present in ``directory`` (None: the file has
    none, e.g. of an older version, or cannot be read)."""
    out = expand_path(directory)
    ids: dict[str, str | None] = {}
    for name in OUTPUT_FILES:
        path = out / name
        if not path.is_file():
            continue
        try:
            ids[name] = _save_id_of(path)
        except (OSError, ValueError, yaml.YAMLError):
            ids[name] = None
    return ids


def _save_id_of(path: Path) -> str | None:
    if path.name == SAMPLES_FILE:
        return header_save_id(path)
    if path.name == CALIBRATION_FILE:  # its top-level line only: parsing it all is slow
        line = _YAML_SAVE_ID.search(path.read_text(encoding='utf-8'))
        value = yaml.safe_load(line.group(0)).get(SAVE_ID_KEY) if line else None
        return value if isinstance(value, str) else None
    return png_text(path.read_bytes()).get(PNG_SAVE_ID_KEYWORD)


def describe_mixed_set(directory: str | os.PathLike[str], *,
                       config: OutputConfig = OutputConfig()) -> str:
    """'' when the set's files present in ``directory`` are of one save (or none has an id);
    else a sentence naming which file is of which save, and why that can be."""
    ids = save_ids(directory)
    if len(set(ids.values())) <= 1:
        return ''
    groups: dict[str | None, list[str]] = {}
    for name, save_id in ids.items():
        groups.setdefault(save_id, []).append(name)
    parts = [f'{" and ".join(names)} of ' + (f'save {save_id}' if save_id else 'no save '
                                             '(no save id: an older version or by hand)')
             for save_id, names in groups.items()]
    try:
        journal = read_journal(directory, OUTPUT_FILES, config=config)
    except OutputPathError as exc:
        why = str(exc)
    else:
        why = (f'save {journal.save_id} was interrupted (or is still running) while renaming '
               'its files into place; the next save there, or solve or report of its '
               'samples.jsonl, completes it'
               if journal else 'copied together from different saves?')
    return (f'{expand_path(directory)} holds files of different saves: {", ".join(parts)} '
            f'({why})')


def complete_saved_set(samples_path: str | os.PathLike[str], *,
                       config: OutputConfig = OutputConfig()) -> list[str]:
    """What a reader of ``samples_path`` does first when it is the samples file of a saved
    set: complete a save interrupted during its renames (if no save is running there and
    the directory is writable), then name files of different saves. Returns the notes to
    show ([] when there is nothing to say); never raises for the set."""
    path = Path(samples_path)
    if path.name != SAMPLES_FILE:
        return []
    notes = []
    try:
        if read_journal(path.parent, OUTPUT_FILES, config=config) is not None:
            done = recover_file_set(path.parent, OUTPUT_FILES, config=config, timeout_s=0.0)
            if done:
                notes.append(f'{path.parent}: completed the interrupted save {done} (it was '
                             'stopped while renaming its files into place)')
    except OutputPathError as exc:
        notes.append(f'{path.parent}: an interrupted save is not completed: {exc}')
    mixed = describe_mixed_set(path.parent, config=config)
    return notes + ([mixed] if mixed else [])
