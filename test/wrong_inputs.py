"""Wrong inputs as a user's mistakes make them, from the samples of one honest drive through
the pipeline: for the plausibility gate's tests and its table (benchmarks/gate_cases.py)."""
from __future__ import annotations

import dataclasses
from typing import Callable, Iterable, Iterator

import numpy as np
from sim_feed import feed

from odom_laser_calib.core.samples import MotionSamples
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.sim import ScanEvent

#: A wrong case: (honest samples, nominal values) → (wrong samples, nominal values).
Case = Callable[[MotionSamples, dict], tuple[MotionSamples, dict]]


def pipeline_samples(events: Iterable) -> MotionSamples:
    """The motion samples of a stream of simulator events through the node's pipeline."""
    calibrator = Calibrator(build_configs({}), threaded=False)
    feed(calibrator, events)
    return MotionSamples.pack(calibrator.samples())


def scan_stamps_moved(events: Iterable, shift_ns: Callable[[int], int]) -> Iterator:
    """The events with every scan stamp moved by ``shift_ns(stamp)``."""
    for ev in events:
        if isinstance(ev, ScanEvent):
            ev = dataclasses.replace(ev, scan=dataclasses.replace(
                ev.scan, stamp_ns=ev.scan.stamp_ns + shift_ns(ev.scan.stamp_ns)))
        yield ev


def _laser(f) -> Case:
    return lambda s, nominal: (dataclasses.replace(s, laser_motion=f(s.laser_motion)), nominal)


def _wheels(f) -> Case:
    def case(s: MotionSamples, nominal: dict) -> tuple[MotionSamples, dict]:
        steps = s.steps.copy()
        steps[:, :2] = f(steps[:, :2])
        edges = None if s.edges is None else f(s.edges.copy())
        return dataclasses.replace(s, steps=steps, edges=edges), nominal
    return case


def _nominal_base_doubled(s: MotionSamples, nominal: dict) -> tuple[MotionSamples, dict]:
    return s, dict(nominal, nominal_wheel_base_m=2.0 * nominal['nominal_wheel_base_m'])


#: Each wrong input, and a word of the reason it must be refused for.
WRONG_CASES: dict[str, tuple[Case, str]] = {
    'laser motions of the next interval': (_laser(lambda m: np.roll(m, -1, 0)), 'unexplained'),
    'laser motions of the previous interval': (_laser(lambda m: np.roll(m, 1, 0)),
                                               'end of its search range'),
    'laser of another body': (_laser(lambda m: np.roll(m, len(m) // 2, 0)), 'negative'),
    'wheel values x2': (_wheels(lambda w: 2.0 * w), 'not the diameter'),
    'wheel values x0.5': (_wheels(lambda w: 0.5 * w), 'not the diameter'),
    'wheels swapped': (_wheels(lambda w: w[..., ::-1]), 'negative'),
    'laser upside down': (_laser(lambda m: m * [1.0, -1.0, -1.0]), 'negative'),
    'nominal base twice the true': (_nominal_base_doubled, 'nominal_wheel_base'),
}
