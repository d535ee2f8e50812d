"""What the verbs read from a sample file, with what was dropped or ignored said on stderr."""
from __future__ import annotations

import argparse
import dataclasses
import sys

from odom_laser_calib.config import EstimatorConfig, TimeOffsetConfig
from odom_laser_calib.io.samples_file import (
    SampleFile,
    read_sample_file,
    settings_from_meta,
    truth_from_meta,
)

PROG = 'odom-laser-calib'


def note(message: str) -> None:
    """One line on stderr, prefixed with the program name."""
    print(f'{PROG}: {message}', file=sys.stderr)


def load_samples(path: str) -> SampleFile:
    """Read ``path`` (duplicates dropped); say on stderr how many were dropped and where,
    and any other note. Raises SampleFormatError."""
    sample_file = read_sample_file(path)
    if sample_file.duplicates:
        note(f'{path}: {sample_file.duplicates_summary()}')
    for text in sample_file.notes:
        note(f'{path}: {text}')
    return sample_file


def load_truth(sample_file: SampleFile) -> dict[str, float] | None:
    """The file's ``meta.truth`` if usable; else None, saying on stderr why it is ignored."""
    truth, problem = truth_from_meta(sample_file.meta)
    if problem:
        note(f'{sample_file.path}: {problem}: treated as no ground truth (errors not shown)')
    return truth


def solve_settings(sample_file: SampleFile, args: argparse.Namespace
                   ) -> tuple[EstimatorConfig, TimeOffsetConfig]:
    """The settings the file was saved with (``meta.settings``; the defaults where it has
    none, said on stderr when unusable), with the options given on top
    (``--outlier-iterations``, ``--outlier-fraction``, ``--refine``, ``--both``)."""
    config, time_offset, problem = settings_from_meta(sample_file.meta)
    if problem:
        note(f'{sample_file.path}: {problem}')
    given = {'outlier_iterations': args.outlier_iterations,
             'outlier_fraction': args.outlier_fraction,
             'refine': True if getattr(args, 'both', False) else getattr(args, 'refine', None)}
    return dataclasses.replace(config, **{k: v for k, v in given.items() if v is not None}), \
        time_offset
