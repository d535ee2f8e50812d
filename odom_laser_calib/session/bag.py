"""Calibration from a recorded bag, without ROS: the messages go, in bag order (log time),
into the node's very pipeline, a :class:`~odom_laser_calib.pipeline.calibrator.Calibrator`
run in the caller's thread (``threaded=False``): the same input checks (frames, finite
values, counted by the same reasons), keyframe selection, deskew, PL-ICP and estimator. The
pipeline times everything by header stamps, so a bag gives what the live node would have
given, only as fast as the machine allows. The bag is read by
:class:`odom_laser_calib.io.bag.InputBag`.

Entry points: :func:`calibrate_bag` (read, feed, final estimate) and :func:`save_bag_outputs`
(the files ``~/save`` writes); ``bag`` gates and saves with the save policy the node uses
(:func:`odom_laser_calib.session.save.gate_and_save`). Bags raise
:class:`~odom_laser_calib.io.bag.BagError`; degenerate data the estimator's
DegenerateDataError.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

from odom_laser_calib.config import BAG_UPDATE_MIN_GROWTH
from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.plausibility import Plausibility
from odom_laser_calib.core.samples import MotionSample
from odom_laser_calib.errors import CalibrationError, TooFewSamplesError
from odom_laser_calib.io.bag import InputBag, UnusableMessagesError
from odom_laser_calib.io.outputs import save_outputs
from odom_laser_calib.pipeline.calibrator import CalibrationContext, Calibrator
from odom_laser_calib.pipeline.frontend import Logger, no_log
from odom_laser_calib.pipeline.lasers import LaserSet
from odom_laser_calib.pipeline.losses import LossReport, explain_losses

#: Progress callback: (messages read, messages in total on the topics read, samples so far).
Progress = Callable[[int, int, int], None]
#: Messages between progress callbacks.
PROGRESS_EVERY = 500


@dataclass
class BagTimings:
    """Wall time [s] of a run, split: reading and deserialising (and converting), the
    pipeline (keyframes, deskew, PL-ICP and the periodic re-estimates), the final estimate."""

    read_s: float = 0.0
    pipeline_s: float = 0.0
    final_estimate_s: float = 0.0

    @property
    def total_s(self) -> float:
        return self.read_s + self.pipeline_s + self.final_estimate_s


@dataclass
class BagCalibration:
    """What :func:`calibrate_bag` produced; :func:`save_bag_outputs` writes it."""

    bag_path: Path
    result: CalibrationResult
    samples: list[MotionSample]
    #: Every counter of the pipeline (rejections by reason, beams, samples).
    counts: dict[str, int]
    context: CalibrationContext
    #: Messages read per topic.
    messages: dict[str, int]
    timings: BagTimings = field(default_factory=BagTimings)
    #: The plausibility gate's verdict on ``result`` (see ``core.plausibility``).
    plausibility: Plausibility = Plausibility(())
    #: Messages the stamps say never reached the bag, per stream.
    missing: dict[str, int] = field(default_factory=dict)
    #: The dominant losses of scans and intervals, with their causes (``pipeline.losses``).
    losses: LossReport = LossReport(())


@dataclass
class BagFeed:
    messages: dict[str, int]
    timings: BagTimings


def feed_bag(path: Path, calibrator: Calibrator | LaserSet, *, odom_topic: str,
             scan_topic: str | Sequence[str], joint_states_topic: str,
             progress: Progress | None,
             add_message: Callable[[Any], str] | None = None) -> BagFeed:
    """The bag's input topics, message by message, into ``calibrator`` (or ``add_message``:
    a session's, which may act on what the pipeline says); several scan topics go to a
    LaserSet's lanes. Raises UnusableMessagesError when no message of the wheels' topic, or
    of every scan topic, is usable."""
    use_joints = calibrator.odometry_config.source == 'joint_states'
    timings = BagTimings()
    t_start = time.perf_counter()
    with InputBag(path, joint_states=use_joints, odom_topic=odom_topic, scan_topic=scan_topic,
                  joint_states_topic=joint_states_topic) as bag:
        wheel_topic, laser_topics, total = bag.wheel_topic, bag.scan_topics, bag.total
        messages = dict.fromkeys((wheel_topic, *laser_topics), 0)
        used = dict(messages)
        #: The first rejection's explanation per topic, for UnusableMessagesError.
        why: dict[str, str] = {}
        n = 0
        pipeline_s = 0.0
        clock = time.perf_counter
        add_wheels = calibrator.add_joint_state_message if use_joints else \
            calibrator.add_odometry_message
        for topic, msg in bag.messages():
            n += 1
            messages[topic] += 1
            t0 = clock()
            if add_message is not None:
                problem = add_message(msg)
            elif topic == wheel_topic:
                problem = add_wheels(msg)
            elif len(laser_topics) > 1:
                problem = calibrator.add_scan_message(msg, topic)  # type: ignore[call-arg]
            else:
                problem = calibrator.add_scan_message(msg)
            pipeline_s += clock() - t0
            if problem:
                why.setdefault(topic, problem)
            else:
                used[topic] += 1
            if progress is not None and n % PROGRESS_EVERY == 0:
                progress(n, total, calibrator.status().n_samples)
        if progress is not None:
            progress(n, total, calibrator.status().n_samples)
    unusable = [t for t, n_used in used.items() if n_used == 0]
    if len(laser_topics) > 1 and wheel_topic not in unusable and \
            len(unusable) < len(laser_topics):
        unusable = []  # a laser without usable scans is left out of the estimate, named
    for topic in unusable:
        raise UnusableMessagesError(
            f'none of the {messages[topic]} messages on {topic} in bag {path} is usable: '
            f'{why.get(topic, "rejected")}')
    timings.pipeline_s = pipeline_s
    timings.read_s = time.perf_counter() - t_start - pipeline_s
    return BagFeed(messages, timings)


def bag_configs(configs: dict[str, Any], *,
                update_min_growth: float = BAG_UPDATE_MIN_GROWTH) -> dict[str, Any]:
    """``configs`` as a bag is calibrated with: re-estimating once the samples grew by
    ``update_min_growth`` or ``estimator.update_min_growth``, whichever is larger (see
    :data:`~odom_laser_calib.config.BAG_UPDATE_MIN_GROWTH`)."""
    estimator = configs['estimator']
    growth = max(estimator.update_min_growth, update_min_growth)
    return {**configs, 'estimator': replace(estimator, update_min_growth=growth)}


def calibrate_bag(path: str | os.PathLike[str], configs: dict[str, Any], *,
                  odom_topic: str = '/odom', scan_topic: str | Sequence[str] = '/scan',
                  joint_states_topic: str = '/joint_states', progress: Progress | None = None,
                  log: Logger = no_log,
                  update_min_growth: float = BAG_UPDATE_MIN_GROWTH) -> BagCalibration:
    """Run the node's pipeline over a bag and take the final estimate.

    ``configs`` is :func:`~odom_laser_calib.parameters.build_configs`'s mapping; its
    ``odometry.source`` says whether ``odom_topic`` (nav_msgs/Odometry) or
    ``joint_states_topic`` (sensor_msgs/JointState, with the configured wheel joint names) is
    read, with ``scan_topic`` (sensor_msgs/LaserScan; several: one per laser, calibrated
    jointly, see :mod:`odom_laser_calib.pipeline.lasers`). The final estimate is refined when
    ``estimator.refine_on_save`` is true, as ``~/save`` does. The pipeline re-estimates as
    :func:`bag_configs` says. ``progress`` is called every
    :data:`PROGRESS_EVERY` messages and at the end. Raises BagError subclasses for unusable
    bags and the estimator's CalibrationError (e.g. DegenerateDataError) when the data
    cannot be calibrated.
    """
    p = Path(path)
    topics = (scan_topic,) if isinstance(scan_topic, str) else tuple(scan_topic)
    calibrator = LaserSet(bag_configs(configs, update_min_growth=update_min_growth),
                          topics=topics, threaded=False, log=log)
    feed = feed_bag(p, calibrator, odom_topic=odom_topic, scan_topic=scan_topic,
                 joint_states_topic=joint_states_topic, progress=progress)
    t0 = time.perf_counter()
    samples = calibrator.samples()
    losses = explain_losses(calibrator.all_counts(), scans_received=calibrator.received['scan'])
    try:
        result = calibrator.final_estimate(
            samples, refine=calibrator.estimator_config.refine_on_save).recorded()
    except TooFewSamplesError as exc:
        if losses.driving_helps:
            exc.add_note(_summary(feed, calibrator))
            raise
        # More driving would not help: say what lost the data instead.
        error = TooFewSamplesError(
            f'{len(samples)} motion samples, at least '
            f'{calibrator.estimator_config.min_samples} needed.',
            advice=f'Most of the input was lost: {losses.summary()}.')
        error.add_note(_summary(feed, calibrator))
        raise error from exc
    except CalibrationError as exc:
        exc.add_note(_summary(feed, calibrator))
        if losses.sentences:
            exc.add_note(f'most of the input was lost: {losses.summary()}')
        raise
    feed.timings.final_estimate_s = time.perf_counter() - t0
    context = calibrator.context(source=f'odom-laser-calib bag {p}')
    return BagCalibration(bag_path=p, result=result, samples=samples,
                          counts=calibrator.all_counts(), context=context,
                          messages=feed.messages, timings=feed.timings,
                          plausibility=calibrator.status().plausibility,
                          missing=calibrator.missing, losses=losses)


def _summary(feed: BagFeed, calibrator: Calibrator) -> str:
    """Messages read, samples collected and rejections by reason (beams apart)."""
    counts = calibrator.all_counts()
    read = ', '.join(f'{topic} {n}' for topic, n in feed.messages.items())
    rejected = ', '.join(f'{k} {v}' for k, v in sorted(counts.items())
                         if v and k != 'samples_collected' and not k.startswith('beams_'))
    return (f'messages read: {read}; samples collected: {counts.get("samples_collected", 0)}; '
            f'rejected: {rejected or "none"}')


def save_bag_outputs(directory: str | os.PathLike[str], run: BagCalibration) -> dict[str, Path]:
    """Write ``calibration.yaml`` and ``samples.jsonl`` (the files of ``~/save``) into
    ``directory``; returns their paths by name. Raises OutputPathError."""
    return save_outputs(directory, run.result, run.samples, run.context)
