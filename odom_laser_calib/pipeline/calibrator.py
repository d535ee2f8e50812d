"""The node's pipeline without ROS: odometry and scans in, motion samples and estimates out.

One class serves the node (``threaded=True``: keyframes go through the bounded queue to the
ICP worker thread) and offline use, bags and tests (``threaded=False``: each keyframe is
processed in the caller), so both run the very same input checks, keyframe selection,
deskew, PL-ICP, estimator and plausibility gate. A scan's route: the message checks here,
the :class:`~odom_laser_calib.pipeline.frontend.Frontend` (stamps, odometry, keyframes), then
per keyframe the worker's ``_process`` (the spine: prediction, sample, policy). The policy
(:class:`~odom_laser_calib.pipeline.live_estimate.LiveEstimate`, or the monitor's) is the
one way results leave; the front end is told the estimate's wheels from here. The input side
takes one short lock, never held across a match.

Counters: :attr:`Calibrator.received` (messages per stream), :meth:`Calibrator.all_counts`
(every rejection by reason), :attr:`Calibrator.ignored` (scans while frozen: not a fault)
and :attr:`Calibrator.missing` (messages the stamps say never arrived: neither those set
aside while frozen nor those rejected for their content).
"""
from __future__ import annotations

import dataclasses
import functools
import math
import threading
from collections import Counter
from dataclasses import dataclass
from typing import Any, Callable, TypeVar

import numpy as np

from odom_laser_calib.config import EstimatorConfig, TimeOffsetConfig
from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.plausibility import Plausibility, assess_plausibility
from odom_laser_calib.core.samples import EdgeGrid, MotionSample
from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.matching.scan import LaserScanData
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.pipeline.collector import SampleCollector
from odom_laser_calib.pipeline.frontend import Frontend, KeyframeJob, Logger, no_log
from odom_laser_calib.pipeline.live_estimate import LiveEstimate, Policy, Prediction
from odom_laser_calib.pipeline.messages import (
    MessageError,
    joint_state_wheels,
    laser_scan_to_data,
    odometry_pose,
    stamp_to_ns,
)
from odom_laser_calib.pipeline.worker import CalibrationWorker, WorkerStatus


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
    #: The laser is mounted upside down (``scan.upside_down``): its transform adds roll π.
    upside_down: bool = False
    #: The settings of the final estimate, kept in the sample file's meta so that ``solve``
    #: gives the saved estimate again; None: not recorded.
    settings: tuple[EstimatorConfig, TimeOffsetConfig] | None = None
    #: Several lasers: each laser's frame → its scan topic, the first laser first.
    laser_topics: dict[str, str] | None = None


def edge_grid(config: TimeOffsetConfig) -> EdgeGrid | None:
    """The grid of the odometry kept around the ends of samples: ±``max_s`` when δ is
    estimated, ±|``initial_s``| when it is only applied, none when δ is 0 for good."""
    half_s = config.max_s if config.estimate else abs(config.initial_s)
    if half_s <= 0.0:
        return None
    n_half = int(math.ceil(half_s / config.edge_step_s - 1e-9))
    return EdgeGrid(step_s=config.edge_step_s, n=2 * n_half + 1)


#: How long :meth:`Calibrator.samples` waits for the worker thread's queue [s].
WAIT_IDLE_S = 60.0
#: Counter name prefixes of events that each lose one keyframe interval.
INTERVAL_LOSSES = ('icp_', 'interval_', 'keyframe_', 'scan_too_few_points',
                   'scan_deskew_failed', 'worker_error')


def mirrored_scan(scan: LaserScanData) -> LaserScanData:
    """An upside-down laser's scan in the upright frame: beam i at angle θ in the flipped
    frame is at −θ in the upright one (roll π maps y to −y), so angle_min and
    angle_increment change sign; ranges and beam times stay."""
    return dataclasses.replace(scan, angle_min_rad=-scan.angle_min_rad,
                               angle_increment_rad=-scan.angle_increment_rad)


_F = TypeVar('_F', bound=Callable[..., Any])


def _locked(method: _F) -> _F:
    """A method of the input side, under the calibrator's input lock."""
    @functools.wraps(method)
    def under_lock(self: 'Calibrator', *args: Any, **kwargs: Any) -> Any:
        with self._lock:
            return method(self, *args, **kwargs)
    return under_lock  # type: ignore[return-value]


class Calibrator:
    """``configs`` is :func:`odom_laser_calib.parameters.build_configs`'s mapping (every
    default when None). ``threaded``: matching and solving run in the worker thread (the
    node); otherwise in the caller, message by message (bags, scripts, tests). ``policy``:
    what predicts and takes the samples (a :class:`LiveEstimate` of ``configs`` when
    None; the drift monitor's)."""

    def __init__(self, configs: dict[str, Any] | None = None, *, threaded: bool = False,
                 log: Logger = no_log, policy: Policy | None = None,
                 on_scan: Callable[[LaserScanData], None] | None = None) -> None:
        configs = build_configs({}) if configs is None else configs
        odo, node = configs['odometry'], configs['node']
        self.configs, self.odometry_config, self.node_config = configs, odo, node
        self.estimator_config = est = configs['estimator']
        self._log, offset = log, configs['time_offset']
        grid = edge_grid(offset)
        self._margin_s = 0.0 if grid is None else grid.half_width_s
        self.frontend = self._new_frontend()
        self._gate = functools.partial(
            assess_plausibility, nominal_wheel_radius_m=odo.nominal_wheel_radius_m,
            nominal_wheel_base_m=odo.nominal_wheel_base_m, config=configs['plausibility'])
        if policy is None:
            guess = configs['initial']
            initial = np.array([odo.nominal_wheel_radius_m, odo.nominal_wheel_radius_m,
                                odo.nominal_wheel_base_m, guess.laser_x_m, guess.laser_y_m,
                                guess.laser_yaw_rad])
            policy = LiveEstimate(est, offset, initial_params=initial,
                                  update_period_s=est.update_period_s,
                                  update_min_growth=est.update_min_growth, gate=self._gate)
        self.policy = policy
        collector = SampleCollector(scan_config=configs['scan'], icp_config=configs['icp'],
                                    max_samples=est.max_samples, deskew=configs['scan'].deskew,
                                    use_scan_covariance=est.use_scan_covariance,
                                    edge_grid=grid,
                                    deskew_tolerance_s=offset.deskew_tolerance_s)
        self.worker = CalibrationWorker(collector, policy,
                                        queue_size=configs['worker'].queue_size, log=log)
        self._threaded = threaded
        #: Sees every scan the pipeline takes (upright), e.g. pipeline.cross_check's.
        self._on_scan = on_scan
        #: The input side: messages, freeze, reset (re-entrant: a message method calls the
        #: input method beneath it).
        self._lock = threading.RLock()
        self.frozen = False
        self.counts: Counter[str] = Counter()
        self.received: Counter[str] = Counter()
        self.ignored: Counter[str] = Counter()
        #: The frames the first accepted messages carried: scans and odometry from another
        #: frame later are a second publisher on the topic, and are rejected.
        self._frames: dict[str, str] = {}
        #: (stamp [ns], (x [m], y [m], yaw [rad])) of the last Odometry message accepted.
        self.last_odometry_pose: tuple[int, tuple[float, float, float]] | None = None
        if threaded:
            self.worker.start()

    def stop(self) -> None:
        self.worker.stop()

    # -- messages (rclpy's or rosbags' alike) -----------------------------------------------
    @_locked
    def add_message(self, msg: Any) -> str:
        """A nav_msgs/Odometry, sensor_msgs/JointState or sensor_msgs/LaserScan, told apart by
        their fields; returns '' or why it was ignored (see the add_*_message methods)."""
        if hasattr(msg, 'ranges'):
            return self.add_scan_message(msg)
        if hasattr(msg, 'child_frame_id'):
            return self.add_odometry_message(msg)
        if hasattr(msg, 'position') and hasattr(msg, 'name'):
            return self.add_joint_state_message(msg)
        raise TypeError(f'{type(msg).__name__} is not an Odometry, JointState or LaserScan')

    @_locked
    def add_odometry_message(self, msg: Any) -> str:
        """A nav_msgs/Odometry; returns '' or why it was ignored (and counts the reason)."""
        self.received['odometry'] += 1
        child, base = str(msg.child_frame_id), self.node_config.base_frame
        if child and child != base:
            return self._reject('odom_wrong_frame', f'Odometry child_frame_id {child!r} is '
                                f'not base_frame {base!r}: message ignored (set base_frame)')
        problem = self._frame_changed('odometry', str(msg.header.frame_id), 'header.frame_id')
        if problem:
            return self._reject('odom_frame_changed', problem)
        try:
            stamp_ns, pose = odometry_pose(
                msg, quaternion_norm_tolerance=self.configs['input'].quaternion_norm_tolerance)
        except MessageError as exc:
            self.frontend.arrived('odometry', stamp_to_ns(msg.header.stamp))  # not lost
            return self._reject('odom_invalid', str(exc))
        self.last_odometry_pose = (stamp_ns, pose)
        self.add_odometry_pose(stamp_ns, pose)
        return ''

    @_locked
    def odometry_message_pose(self, msg: Any) -> tuple[str, tuple | None]:
        """:meth:`add_odometry_message`, and the base pose it gave (stamp [ns], (x [m],
        y [m], yaw [rad])), None when it was ignored."""
        problem = self.add_odometry_message(msg)
        return problem, None if problem else self.last_odometry_pose

    @_locked
    def still(self, start_ns: int, end_ns: int) -> bool | None:
        """Whether the wheels stood still over the span (None: the odometry does not cover
        it), :meth:`Frontend.still`."""
        tolerance = self.configs['cross_check'].still_tolerance_rad
        return self.frontend.still(start_ns, end_ns, tolerance_rad=tolerance)

    @_locked
    def received_counts(self) -> dict[str, int]:
        """Messages received per stream ('odometry', 'joint_states', 'scan')."""
        return dict(self.received)

    @_locked
    def add_joint_state_message(self, msg: Any) -> str:
        """A sensor_msgs/JointState with the wheel joints; returns '' or why it was ignored."""
        self.received['joint_states'] += 1
        try:
            stamp_ns, left, right = joint_state_wheels(msg, self.odometry_config.left_wheel_joint,
                                                       self.odometry_config.right_wheel_joint)
        except MessageError as exc:
            odo = self.odometry_config
            if {odo.left_wheel_joint, odo.right_wheel_joint} <= set(msg.name):
                self.frontend.arrived('odometry', stamp_to_ns(msg.header.stamp))  # not lost
            return self._reject('joint_states_invalid', str(exc))
        self.add_wheel_angles(stamp_ns, left, right)
        return ''

    @_locked
    def add_scan_message(self, msg: Any) -> str:
        """A sensor_msgs/LaserScan; returns '' or why it was ignored."""
        self.received['scan'] += 1
        frame, expected = str(msg.header.frame_id), self.node_config.laser_frame
        if expected and frame != expected:
            return self._reject('scan_wrong_frame', f'LaserScan frame_id {frame!r} is not '
                                f"laser_frame {expected!r}: scan ignored (set laser_frame, or "
                                "'' for any)")
        problem = self._frame_changed('scan', frame, 'frame_id')
        if problem:
            return self._reject('scan_frame_changed', problem + " (set laser_frame to choose "
                                'the scanner)')
        self.add_scan(laser_scan_to_data(msg))
        return ''

    @_locked
    def refuse_scan(self, reason: str, message: str) -> str:
        """A LaserScan its caller refuses (e.g. :class:`~odom_laser_calib.pipeline.lasers.
        LaserSet`'s frame of another topic): received, counted under ``reason``; returns
        ``message``."""
        self.received['scan'] += 1
        return self._reject(reason, message)

    def _frame_changed(self, stream: str, frame: str, field_name: str) -> str:
        """'' while a stream keeps the frame of its first message, else why not."""
        first = self._frames.setdefault(stream, frame)
        if frame == first:
            return ''
        return (f'{stream} {field_name} {frame!r} differs from the {first!r} of the first '
                f'messages: two publishers on one topic? {frame!r} messages ignored')

    def _reject(self, reason: str, message: str) -> str:
        self.counts[reason] += 1
        return message

    @property
    def seen_laser_frame(self) -> str:
        """The frame the first accepted scans carried ('' before any)."""
        return self._frames.get('scan', '')

    @property
    def laser_frame(self) -> str:
        """The configured laser frame, else the one the scans carry ('laser' before any)."""
        return self.node_config.laser_frame or self._frames.get('scan') or 'laser'

    # -- inputs ----------------------------------------------------------------------------
    @_locked
    def add_odometry_pose(self, stamp_ns: int, pose: tuple[float, float, float]) -> None:
        """A base pose of the robot's own odometry (x [m], y [m], yaw [rad])."""
        self._submit(self._frontend().add_pose(stamp_ns, pose))

    @_locked
    def add_wheel_angles(self, stamp_ns: int, left_rad: float, right_rad: float) -> None:
        """Cumulative wheel angles [rad] at ``stamp_ns``."""
        self._submit(self._frontend().add_wheels(stamp_ns, left_rad, right_rad))

    @_locked
    def add_scan(self, scan: LaserScanData) -> None:
        """A scan as the laser reports it (mirrored here when ``scan.upside_down``)."""
        if self.frozen:
            self.ignored['scans_while_frozen'] += 1
            return
        if scan.frame_id:
            self._frames.setdefault('scan', scan.frame_id)
        if self.configs['scan'].upside_down:
            scan = mirrored_scan(scan)
        if self._on_scan is not None:
            self._on_scan(scan)
        self._submit(self._frontend().add_scan(scan))

    def _new_frontend(self) -> Frontend:
        self._told: Prediction | None = None  # what the new front end was told: nothing
        c = self.configs
        return Frontend(self.odometry_config, c['keyframes'], c['input'],
                        margin_s=self._margin_s, log=self._log,
                        max_timing_miss=c['time_offset'].max_timing_miss)

    def _frontend(self) -> Frontend:
        """The front end, told the wheels (r_L, r_R, b) [m] of the policy's prediction (the
        plausible estimate, else the initial guess) for the keyframes it may take now."""
        prediction = self.policy.prediction()
        if prediction is not self._told:  # a new estimate (or a new front end)
            self._told = prediction
            r_l, r_r, b = (float(v) for v in prediction.params[:3])
            self.frontend.estimate_wheels = (r_l, r_r, b)
        return self.frontend

    def _submit(self, jobs: list[KeyframeJob]) -> None:
        if not jobs or self.frozen:
            return
        for i, job in enumerate(jobs):
            if not self._threaded:
                self.worker.process(job)
            elif not self.worker.submit(job):
                # The queue is full: this job and the rest of the batch (built on it) are
                # dropped, and handed back to the front end, which owns the chain.
                self.counts['keyframe_queue_full'] += len(jobs) - i
                self.frontend.take_back(job)
                break

    # -- control ---------------------------------------------------------------------------
    @_locked
    def freeze(self, on: bool) -> None:
        """Stop collecting scans; resuming starts a new keyframe chain, and the scans' stamps
        afresh (those set aside were not lost, and the pause is no time jump)."""
        if self.frozen and not on:
            self.frontend.resume_scans()
        self.frozen = on

    def reset(self) -> None:
        """Drop all samples, odometry, counts and the estimate; collect again. Scans are set
        aside meanwhile, and the match in progress is waited for outside the input lock."""
        with self._lock:
            self.frozen = True
        self.worker.reset()
        with self._lock:
            self.frontend = self._new_frontend()
            for counter in (self.counts, self.received, self.ignored):
                counter.clear()
            self._frames.clear()
            self.frozen = False

    # -- what the sessions read (any thread) -----------------------------------------------
    def status(self) -> WorkerStatus:
        """The estimate (the policy's) and the pipeline's counts: a consistent snapshot."""
        return self.worker.status()

    def wait_idle(self, timeout_s: float) -> bool:
        """Wait until the queued keyframes are matched; False on timeout (scripts, tests,
        saves: not an executor)."""
        return self.worker.wait_idle(timeout_s)

    @property
    def alive(self) -> bool:
        """Whether the worker thread runs (threaded)."""
        return self.worker.alive

    @property
    def jumps_back(self) -> int:
        """Jumps back of the data time the front end confirmed (it restarted at each)."""
        counts = self.frontend.counts
        return counts['odometry_time_jump'] + counts['scan_time_jump']

    @property
    def missing(self) -> dict[str, int]:
        """Messages the stamps say never arrived, per stream."""
        return self.frontend.missing

    @_locked
    def all_counts(self) -> dict[str, int]:
        """Every rejection counter of the pipeline: front-end, worker and this class's."""
        merged = Counter(self.frontend.counts) + self.counts
        merged.update(self.worker.status().counts)
        return dict(merged)

    def rejected_intervals(self) -> int:
        """Keyframe intervals lost before the estimator (its outliers are counted apart):
        failed matches, intervals over odometry gaps, dropped keyframes, unusable keyframe
        scans, internal errors. Per-scan and per-message rejections are not intervals."""
        return sum(v for k, v in self.all_counts().items()
                   if k.startswith(INTERVAL_LOSSES))

    def context(self, *, source: str) -> CalibrationContext:
        """What the files record besides the result (see :func:`outputs.save_outputs`)."""
        odo, node, guess = self.odometry_config, self.node_config, self.configs['initial']
        return CalibrationContext(
            nominal_wheel_radius_m=odo.nominal_wheel_radius_m,
            nominal_wheel_base_m=odo.nominal_wheel_base_m, base_frame=node.base_frame,
            laser_frame=self.laser_frame, samples_rejected=self.rejected_intervals(),
            source=source, initial_laser_pose=(guess.laser_x_m, guess.laser_y_m,
                                               guess.laser_yaw_rad),
            upside_down=self.configs['scan'].upside_down,
            settings=(dataclasses.replace(self.estimator_config,
                                          refine=self.estimator_config.refine_on_save),
                      self.configs['time_offset']))

    def plausibility(self, result: CalibrationResult) -> Plausibility:
        """The plausibility gate (:mod:`odom_laser_calib.core.plausibility`) for ``result``."""
        return self._gate(result)

    def samples(self, *, wait: bool = True) -> list[MotionSample]:
        """The motion samples collected so far: after the queued keyframes, when threaded and
        ``wait`` (else as they are, which may wait for the match in progress)."""
        if self._threaded and wait:
            self.worker.wait_idle(WAIT_IDLE_S)
        return self.worker.samples()

    def estimate(self, *, refine: bool | None = None) -> CalibrationResult:
        """The estimate on all samples so far; ``refine`` defaults to
        ``estimator.refine_on_save``. Raises CalibrationError (DegenerateDataError says what
        to drive). Check :meth:`plausibility` before trusting it."""
        refine = self.estimator_config.refine_on_save if refine is None else refine
        return self.final_estimate(self.samples(), refine=refine)

    def final_estimate(self, samples: list[MotionSample], *, refine: bool) -> CalibrationResult:
        """Estimate on ``samples`` (e.g. :meth:`samples`) with the configured outlier
        rejection; it becomes the status's result. Raises CalibrationError (the samples
        stay)."""
        if not isinstance(self.policy, LiveEstimate):
            raise CalibrationError('this pipeline only collects samples (the drift monitor\'s)')
        return self.policy.solve(dataclasses.replace(self.estimator_config, refine=refine),
                                 samples)
