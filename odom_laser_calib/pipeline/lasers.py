"""Several lasers on one robot: one :class:`Calibrator` per scan topic, one estimate.

Each laser is a lane: its own :class:`~odom_laser_calib.pipeline.calibrator.Calibrator`
(front end, keyframes, PL-ICP worker, live estimate with its own δ), fed every odometry
message and its own topic's scans. The lanes' estimates are combined by
:mod:`odom_laser_calib.core.joint`: the wheels shared, each laser's pose its own. With one
topic, :class:`LaserSet` is its one Calibrator, unchanged. Lasers are known by the scans'
frame_id; a topic whose scans carry a frame another topic has is refused.
"""
from __future__ import annotations

import dataclasses
import functools
import threading
from collections import Counter
from typing import Any, Sequence

from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.joint import LaserOutcome, calibrate_lasers, combine, joint_result
from odom_laser_calib.core.plausibility import Plausibility
from odom_laser_calib.core.samples import MotionSample
from odom_laser_calib.errors import UpsideDownError
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.pipeline.calibrator import CalibrationContext, Calibrator
from odom_laser_calib.pipeline.cross_check import StillPairs, cross_check
from odom_laser_calib.pipeline.frontend import Logger, no_log
from odom_laser_calib.pipeline.worker import WorkerStatus

#: Counters of the odometry stream: every lane counts them, the first lane's are reported.
_ODOMETRY_COUNTS = ('odom', 'joint_states')


def lane_configs(configs: dict[str, Any], k: int) -> dict[str, Any]:
    """The configs of laser ``k`` (0: the first, as configured): the others take any frame,
    are upside down as ``scan.upside_down_lasers`` says, and start from their
    ``initial.laser_poses`` guess (0 where not given)."""
    if k == 0:
        return configs
    guess, scan = configs['initial'], configs['scan']
    pose = (list(guess.laser_poses[3 * (k - 1):3 * k]) + [0.0, 0.0, 0.0])[:3]
    flipped = k - 1 < len(scan.upside_down_lasers) and scan.upside_down_lasers[k - 1]
    return {**configs, 'node': dataclasses.replace(configs['node'], laser_frame=''),
            'scan': dataclasses.replace(scan, upside_down=flipped),
            'initial': dataclasses.replace(guess, laser_x_m=pose[0], laser_y_m=pose[1],
                                           laser_yaw_rad=pose[2])}


def same_topic(a: str, b: str) -> bool:
    """Whether two topic names are one: equal without a leading '/', or one is the other
    under a namespace ('/robot1/scan' and 'scan')."""
    a, b = a.lstrip('/'), b.lstrip('/')
    return a == b or a.endswith('/' + b) or b.endswith('/' + a)


def lanes_received(lanes: Sequence[Calibrator]) -> Counter[str]:
    """Messages received by pipelines fed one odometry stream and a scan topic each: the
    first's odometry counts (every lane counts the same), every lane's scans."""
    out = Counter(lanes[0].received_counts())
    for lane in lanes[1:]:
        out['scan'] += lane.received_counts().get('scan', 0)
    return out


def matching_topics(topic: str, topics: Sequence[str]) -> list[int]:
    """The indices of the ``topics`` that are ``topic``: those equal to it without a
    leading '/', else those :func:`same_topic` says (one under a namespace)."""
    exact = [k for k, t in enumerate(topics) if t.lstrip('/') == topic.lstrip('/')]
    return exact or [k for k, t in enumerate(topics) if same_topic(topic, t)]


class LaserSet:
    """The pipeline of ``topics`` (one lane each, in order; the first is the primary laser,
    whose frame and pose the one-laser outputs show). ``configs`` as for
    :class:`Calibrator`."""

    def __init__(self, configs: dict[str, Any] | None = None, *,
                 topics: Sequence[str] = ('scan',), threaded: bool = False,
                 log: Logger = no_log) -> None:
        configs = build_configs({}) if configs is None else configs
        self.topics = tuple(topics)
        if len(set(self.topics)) != len(self.topics):
            raise ValueError(f'scan topics {list(self.topics)} name a topic twice')
        several = len(self.topics) > 1
        #: Scans of two lasers taken standing still, for the cross-check.
        self.still_pairs = StillPairs(len(self.topics), self._still, configs['cross_check'])
        self.lanes = [Calibrator(lane_configs(configs, k), threaded=threaded, log=log,
                                 on_scan=functools.partial(self.still_pairs.add, k)
                                 if several else None)
                      for k in range(len(self.topics))]
        first = self.lanes[0]
        self.configs, self.odometry_config = first.configs, first.odometry_config
        self.node_config, self.estimator_config = first.node_config, first.estimator_config
        self._lock = threading.Lock()
        self._joint: tuple[tuple[int, ...], WorkerStatus] | None = None
        #: Lane → the frame of another lane its scans carried (refused).
        self._clash: dict[int, str] = {}

    def _still(self, start_ns: int, end_ns: int) -> bool | None:
        return self.lanes[0].still(start_ns, end_ns)

    @property
    def several(self) -> bool:
        return len(self.lanes) > 1

    def stop(self) -> None:
        for lane in self.lanes:
            lane.stop()

    # -- messages --------------------------------------------------------------------------
    def add_message(self, msg: Any, topic: str = '') -> str:
        """As :meth:`Calibrator.add_message`; a scan goes to ``topic``'s lane."""
        if hasattr(msg, 'ranges'):
            return self.add_scan_message(msg, topic)
        problems = [lane.add_message(msg) for lane in self.lanes]
        return problems[0]

    def add_odometry_message(self, msg: Any) -> str:
        return self.odometry_message_pose(msg)[0]

    def odometry_message_pose(self, msg: Any) -> tuple[str, tuple | None]:
        out = self.lanes[0].odometry_message_pose(msg)
        for lane in self.lanes[1:]:
            lane.add_odometry_message(msg)
        return out

    def add_joint_state_message(self, msg: Any) -> str:
        problems = [lane.add_joint_state_message(msg) for lane in self.lanes]
        return problems[0]

    def add_scan_message(self, msg: Any, topic: str = '') -> str:
        """A sensor_msgs/LaserScan of ``topic`` (any with one lane); '' or why ignored."""
        k = self._lane_of(topic)
        if k is None:
            return f'scan from {topic!r}, which is none of the scan topics {list(self.topics)}'
        frame = str(msg.header.frame_id)
        if self.several:
            other = next((j for j, lane in enumerate(self.lanes)
                          if j != k and lane.seen_laser_frame == frame), None)
            if other is not None:
                self._clash[k] = frame
                return self.lanes[k].refuse_scan('scan_frame_of_other_topic', (
                    f'LaserScan on {self.topics[k]} has frame_id {frame!r}, the frame of the '
                    f'scans on {self.topics[other]}: each laser needs its own frame_id (two '
                    'topics of one laser, or a driver\'s default frame): scan ignored'))
        return self.lanes[k].add_scan_message(msg)

    def _laser(self, k: int, frame: str) -> LaserOutcome:
        """Lane ``k``'s laser, before its estimate: its frame, topic and mounting."""
        return LaserOutcome(frame, self.topics[k], None,
                            upside_down=self.lanes[k].configs['scan'].upside_down)

    def _clash_text(self, k: int) -> str:
        """Why lane ``k`` has no laser of its own ('' when it has): its scans carry another
        topic's frame."""
        frame = self._clash.get(k)
        if frame is None or self.lanes[k].seen_laser_frame:
            return ''
        return f'its scans carry frame {frame!r}, that of another scan topic\'s laser'

    def _lane_of(self, topic: str) -> int | None:
        """The lane of ``topic`` (:func:`matching_topics`' first)."""
        if not self.several:
            return 0
        found = matching_topics(topic, self.topics)
        return found[0] if found else None

    # -- control ---------------------------------------------------------------------------
    @property
    def frozen(self) -> bool:
        return self.lanes[0].frozen

    def freeze(self, on: bool) -> None:
        for lane in self.lanes:
            lane.freeze(on)

    def reset(self) -> None:
        for lane in self.lanes:
            lane.reset()
        with self._lock:
            self._joint = None
            self._clash.clear()
        self.still_pairs.clear()

    # -- what the sessions read ------------------------------------------------------------
    def lane_frames(self) -> list[str]:
        """Each lane's laser frame (its topic until a scan came)."""
        if not self.several:
            return [self.lanes[0].laser_frame]
        return [lane.seen_laser_frame or topic for lane, topic in zip(self.lanes, self.topics)]

    @property
    def laser_frame(self) -> str:
        return self.lanes[0].laser_frame

    def status(self) -> WorkerStatus:
        """The lanes' joint estimate (:func:`core.joint.combine`) and summed counts."""
        if not self.several:
            return self.lanes[0].status()
        states = [lane.status() for lane in self.lanes]
        key = tuple(s.sequence for s in states)
        with self._lock:
            if self._joint is not None and self._joint[0] == key:
                cached = self._joint[1]
                return dataclasses.replace(
                    cached, n_samples=sum(s.n_samples for s in states),
                    queued=sum(s.queued for s in states),
                    last_stamp_ns=max(s.last_stamp_ns for s in states))
        frames = self.lane_frames()
        outcomes = [dataclasses.replace(self._laser(k, f), result=s.result,
                                        plausibility=s.plausibility,
                                        left_out=self._clash_text(k)
                                        or ('' if s.result is not None else s.error))
                    for k, (f, s) in enumerate(zip(frames, states))]
        joint = combine(outcomes, self.configs['plausibility'])
        result = None if joint is None else joint_result(joint)
        errors = '; '.join(f'laser {f}: {s.error}' for f, s in zip(frames, states) if s.error)
        counts: Counter[str] = Counter()
        for s in states:
            counts.update(s.counts)
        status = WorkerStatus(sum(key), result, None if result is None else
                              self.plausibility(result), errors,
                              sum(s.n_samples for s in states), dict(counts),
                              sum(s.queued for s in states),
                              max(s.last_stamp_ns for s in states))
        with self._lock:
            self._joint = (key, status)
        return status

    def wait_idle(self, timeout_s: float) -> bool:
        return all([lane.wait_idle(timeout_s) for lane in self.lanes])

    @property
    def alive(self) -> bool:
        return all(lane.alive for lane in self.lanes)

    @property
    def jumps_back(self) -> int:
        return self.lanes[0].jumps_back

    @property
    def missing(self) -> dict[str, int]:
        out = dict(self.lanes[0].missing)
        for frame, lane in zip(self.lane_frames()[1:], self.lanes[1:]):
            if lane.missing.get('scan'):
                out[f'scan {frame}'] = lane.missing['scan']
        return out

    @property
    def received(self) -> Counter[str]:
        return lanes_received(self.lanes)

    def received_counts(self) -> dict[str, int]:
        return dict(self.received)

    @property
    def ignored(self) -> Counter[str]:
        return sum((lane.ignored for lane in self.lanes[1:]), Counter(self.lanes[0].ignored))

    def all_counts(self) -> dict[str, int]:
        """Every counter: the first lane's, and the other lanes' scan and interval counters
        (their odometry counters repeat the first lane's)."""
        merged = Counter(self.lanes[0].all_counts())
        for lane in self.lanes[1:]:
            merged.update({k: v for k, v in lane.all_counts().items()
                           if not k.startswith(_ODOMETRY_COUNTS)})
        return dict(merged)

    def context(self, *, source: str) -> CalibrationContext:
        context = self.lanes[0].context(source=source)
        rejected = sum(lane.rejected_intervals() for lane in self.lanes)
        return dataclasses.replace(context, samples_rejected=rejected,
                                   laser_topics=dict(zip(self.lane_frames(), self.topics)))

    def plausibility(self, result: CalibrationResult) -> Plausibility:
        return self.lanes[0].plausibility(result)

    def samples(self, *, wait: bool = True) -> list[MotionSample]:
        """Every lane's samples, lane after lane, each tagged with its laser's frame when
        there are several."""
        if not self.several:
            return self.lanes[0].samples(wait=wait)
        out: list[MotionSample] = []
        for frame, lane in zip(self.lane_frames(), self.lanes):
            out += [dataclasses.replace(s, laser=frame) for s in lane.samples(wait=wait)]
        return out

    def estimate(self, *, refine: bool | None = None) -> CalibrationResult:
        refine = self.estimator_config.refine_on_save if refine is None else refine
        return self.final_estimate(self.samples(), refine=refine)

    def final_estimate(self, samples: list[MotionSample], *, refine: bool) -> CalibrationResult:
        """Each laser's final estimate on its samples, combined (:mod:`core.joint`). Raises
        the first laser's CalibrationError when no laser calibrates."""
        if not self.several:
            return self.lanes[0].final_estimate(samples, refine=refine)
        frames = self.lane_frames()
        lasers = [(self._laser(k, f), [s for s in samples if s.laser == f])
                  for k, f in enumerate(frames)]

        def solve(k: int, mine: list[MotionSample]) -> CalibrationResult:
            try:
                return self.lanes[k].final_estimate(mine, refine=refine)
            except UpsideDownError as exc:
                if k == 0:
                    raise
                raise UpsideDownError(
                    f'{exc} For the laser on {self.topics[k]} that is '
                    f'scan.upside_down_lasers[{k - 1}]: true.') from exc

        result = calibrate_lasers(lasers, solve, self.plausibility,
                                  self.configs['plausibility'])
        if result.joint is None:
            return result
        checks = cross_check(self.still_pairs, frames, result.joint, icp=self.configs['icp'],
                             scan=self.configs['scan'], config=self.configs['cross_check'])
        return dataclasses.replace(result, joint=dataclasses.replace(result.joint,
                                                                     cross_checks=checks))

