"""The save policy that ``~/save``, ``convergence.auto_save`` and ``bag`` share: the
plausibility gate, then the files.

:func:`gate_and_save` decides and writes; it never phrases advice, since what to do next
differs between a node (``ros2 param set … output.save_implausible true``) and the command
line (``--force``): the caller words the :class:`SaveOutcome`.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.plausibility import Plausibility
from odom_laser_calib.core.samples import MotionSample
from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.io.outputs import FileContext, save_outputs

SAVED, IMPLAUSIBLE, OUTPUT_FAILED = 'saved', 'implausible', 'output_failed'


@dataclass(frozen=True)
class SaveOutcome:
    """``kind`` is SAVED (``paths`` by name: 'calibration', 'samples', 'picture'),
    IMPLAUSIBLE (the gate refused it: nothing written) or OUTPUT_FAILED (``reason``: why the
    files could not be written, ``error`` the exception that said so; nothing lost)."""

    kind: str
    plausibility: Plausibility
    paths: dict[str, Path] = field(default_factory=dict)
    reason: str = ''
    error: BaseException | None = None

    @property
    def saved(self) -> bool:
        return self.kind == SAVED


def gate_and_save(directory: str | os.PathLike[str], result: CalibrationResult,
                  samples: Sequence[MotionSample], context: FileContext, *,
                  plausibility: Plausibility, save_implausible: bool) -> SaveOutcome:
    """Write the file set of ``result`` (the estimate from exactly ``samples``) into
    ``directory`` unless ``plausibility`` failed it and ``save_implausible`` is false.
    Never raises for the files: an OutputPathError or OSError (a disk that filled up) is
    an OUTPUT_FAILED outcome with the reason."""
    if not plausibility.ok and not save_implausible:
        return SaveOutcome(IMPLAUSIBLE, plausibility)
    try:
        paths = save_outputs(directory, result, samples, context)
    except (CalibrationError, OSError) as exc:  # OutputPathError; a disk that filled up
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        return SaveOutcome(OUTPUT_FAILED, plausibility, reason=reason, error=exc)
    return SaveOutcome(SAVED, plausibility, paths=paths)
