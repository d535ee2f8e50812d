"""The drift monitor as a running job, without ROS: what the monitor node and the
``monitor`` command adapt.

A :class:`MonitorSession` runs the node's pipeline (input checks, keyframes, deskew,
PL-ICP) with the reference calibration as its prediction and the reference's time offset,
collecting samples without estimating; each new sample goes to a
:class:`~odom_laser_calib.core.drift.DriftMonitor`. Memory is bounded: the pipeline keeps
:data:`MONITOR_MAX_SAMPLES` samples, the monitor its blocks' sums. ``~/accept`` writes the
reference moved by the drift as a new calibration set (the old one stays; in the session's
thread when threaded; refused while not_fitting) and monitors against it from then on. Data
time that jumps back starts a new epoch of the test.
"""
from __future__ import annotations

import dataclasses
import os
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from odom_laser_calib.config import MonitorConfig
from odom_laser_calib.core.drift import DriftMonitor, DriftState, Reference
from odom_laser_calib.core.systematic import MatchingFloor
from odom_laser_calib.core.samples import MotionSample
from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.io.reference_file import (
    ReferenceFileError,
    laser_documents,
    made_from_save_id,
    reference_from_document,
    write_accepted,
)
from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.pipeline.frontend import Logger, no_log
from odom_laser_calib.pipeline.lasers import lanes_received, matching_topics
from odom_laser_calib.pipeline.live_estimate import FixedPrediction
from odom_laser_calib.pipeline.worker import WorkerStatus
from odom_laser_calib.session.jobs import JobThread
from odom_laser_calib.session.monitor_status import (
    does_not_fit,
    monitor_status,
    not_fitting_text,
)
from odom_laser_calib.session.status import CalibrationStatus

#: Samples the pipeline keeps: the monitor takes each as it comes, these only bound memory.
MONITOR_MAX_SAMPLES = 200


def monitor_configs(configs: dict[str, Any], reference: Reference,
                    reference_doc: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """``configs`` (:func:`~odom_laser_calib.parameters.build_configs`) as the monitor runs
    them: the reference's time offset applied, not estimated; few samples kept; the
    nominal wheel radius and base of the reference (odometry poses are turned into wheel
    rotations with them, so they must be those the reference was calibrated with)."""
    offset = dataclasses.replace(configs['time_offset'], estimate=False,
                                 initial_s=reference.time_offset_s)
    estimator = dataclasses.replace(configs['estimator'], max_samples=MONITOR_MAX_SAMPLES)
    odometry = configs['odometry']
    nominal = (reference_doc or {}).get('nominal')
    if isinstance(nominal, Mapping):
        radius, base = nominal.get('wheel_radius'), nominal.get('wheel_base')
        if isinstance(radius, (int, float)) and isinstance(base, (int, float)) and \
                radius > 0 and base > 0:
            odometry = dataclasses.replace(odometry, nominal_wheel_radius_m=float(radius),
                                           nominal_wheel_base_m=float(base))
    return {**configs, 'time_offset': offset, 'estimator': estimator, 'odometry': odometry}


@dataclass(frozen=True)
class AcceptResult:
    """``success``, ``message`` (the calibration.yaml written, or why not) and its path."""

    success: bool
    message: str
    path: Path | None = None


class MonitorSession:
    """See the module docstring. ``reference_doc`` is the reference's whole calibration.yaml
    (frames, nominal values: the accepted set keeps them). ``on_state`` is called with each
    new :class:`DriftState` (in the worker's thread when ``threaded``)."""

    def __init__(self, configs: dict[str, Any], monitor: MonitorConfig, reference: Reference,
                 reference_doc: Mapping[str, Any] | None = None, *, threaded: bool,
                 log: Logger = no_log,
                 on_state: Callable[[DriftState], None] | None = None) -> None:
        self.config = monitor
        self._lock = threading.Lock()        # the inputs and the epochs
        self._drift_lock = threading.Lock()  # the monitor and the reference
        self._reference, self._reference_doc = reference, dict(reference_doc or {})
        #: The matcher's floor in the monitoring's samples: the estimator's (``configs``).
        self._floor = MatchingFloor.of(configs['estimator'])
        self._drift = DriftMonitor(reference, monitor, self._floor)
        self._on_state = on_state
        self._log = log
        self.accepted: list[Path] = []
        #: New epochs started because the data time jumped back (see
        #: :meth:`_new_epoch_after_a_jump_back`).
        self.restarts = 0
        #: The start of the first sample [ns] (data time; None before it).
        self.first_sample_ns: int | None = None
        #: The pipeline, read through its narrow interface (status, counts, waits).
        self.pipeline = Calibrator(
            monitor_configs(configs, reference, reference_doc), threaded=threaded, log=log,
            policy=FixedPrediction(reference.params, reference.time_offset_s, self._on_sample))
        #: ``~/accept`` runs here (threaded only).
        self._jobs = JobThread('odom_laser_calib_monitor_session', log) if threaded else None

    def stop(self) -> None:
        """End the session's thread (an accept in progress gets
        :data:`~odom_laser_calib.session.jobs.STOP_TIMEOUT_S`) and the pipeline."""
        if self._jobs is not None:
            self._jobs.stop()
        self.pipeline.stop()

    # -- inputs (any thread) ----------------------------------------------------------------
    def add_odometry_message(self, msg: Any) -> tuple[str, tuple | None]:
        """A nav_msgs/Odometry: '' or why it was ignored, and the accepted base pose."""
        with self._lock:
            problem, pose = self.pipeline.odometry_message_pose(msg)
            self._new_epoch_after_a_jump_back()
            return problem, pose

    def add_joint_state_message(self, msg: Any) -> str:
        with self._lock:
            return self._add(self.pipeline.add_joint_state_message, msg)

    def add_scan_message(self, msg: Any) -> str:
        with self._lock:
            return self._add(self.pipeline.add_scan_message, msg)

    def add_message(self, msg: Any) -> str:
        """Any of the three (told apart by their fields, as ``Calibrator.add_message``)."""
        with self._lock:
            return self._add(self.pipeline.add_message, msg)

    def _add(self, add: Callable[[Any], str], msg: Any) -> str:
        problem = add(msg)
        self._new_epoch_after_a_jump_back()
        return problem

    def _new_epoch_after_a_jump_back(self) -> None:
        """Under the input lock, after each message: when the data time jumped back (a
        /clock that restarted, a bag played again), the driving from there is new, but at
        stamps the pipeline has samples of, which it would drop as replayed and the test
        would stop unseen. As tf2 clears its buffer on a jump back, a new epoch starts: the
        pipeline's samples are dropped and the test starts afresh against the reference
        (:attr:`restarts`; the status says so)."""
        if not self.pipeline.jumps_back:
            return
        self.pipeline.reset()  # counts too: the next jump is counted from 0
        with self._drift_lock:
            self._drift = DriftMonitor(self._reference, self.config, self._floor)
            self.restarts += 1
        self._log('warn', 'the monitor starts a new epoch: the data time jumped back, the '
                  'driving from there is tested afresh against the reference')

    def _on_sample(self, sample: MotionSample) -> None:
        if self.first_sample_ns is None:
            self.first_sample_ns = sample.start_ns
        with self._drift_lock:
            state = self._drift.add(sample)
        if state is not None and self._on_state is not None:
            self._on_state(state)

    # -- queries ----------------------------------------------------------------------------
    @property
    def reference(self) -> Reference:
        with self._drift_lock:
            return self._reference

    def state(self) -> DriftState | None:
        with self._drift_lock:
            return self._drift.state()

    def pending_samples(self) -> int:
        with self._drift_lock:
            return self._drift.pending_samples

    def report(self, *, inputs: Mapping[str, str] | None = None,
               problems: Sequence[str] = ()) -> CalibrationStatus:
        """The status model (``/diagnostics``, the command's summary)."""
        with self._drift_lock:
            state, reference = self._drift.state(), self._reference
            pending, restarts = self._drift.pending_samples, self.restarts
        return monitor_status(state, reference, self.config, pending_samples=pending,
                              counts=self.pipeline.all_counts(),
                              received=self.pipeline.received_counts(),
                              inputs=inputs, input_problems=problems,
                              accepted=self.accepted[-1] if self.accepted else None,
                              restarts=restarts)

    # -- commands ---------------------------------------------------------------------------
    def output_directory(self) -> Path:
        """Where accepted sets go: ``monitor.output_directory``, else beside the reference."""
        if self.config.output_directory:
            return Path(os.path.expanduser(self.config.output_directory))
        return Path(self._reference.source).parent if self._reference.source else Path('.')

    def request_accept(self, done: Callable[[AcceptResult], None]) -> None:
        """Queue :meth:`accept` for the session's thread (a threaded session; else it runs
        here); ``done`` is called there with the result. Accepts run one after the other."""
        if self._jobs is None:
            done(self.accept())
        else:
            self._jobs.submit(lambda: done(self.accept()), '~/accept')

    def accept(self) -> AcceptResult:
        """Write the reference moved by the current drift estimate as a new calibration set
        and monitor against it from now on; refused while the samples do not fit the
        reference at all (``not_fitting``: another robot's, or a gross change). The files
        are written without the drift lock (the worker goes on). Nothing is lost on failure:
        the monitor goes on against the old reference."""
        with self._drift_lock:
            state, previous = self._drift.state(), self._reference
            pending = self._drift.pending_samples
            accepted = self._drift.accepted()
        if state is None:
            return AcceptResult(False, 'nothing to accept yet: no block of driving has been '
                                f'tested ({pending} samples pending, a block needs '
                                f'{self.config.block_s:g} s)')
        if does_not_fit(state, self.config):
            return AcceptResult(False, f'not accepted: {not_fitting_text(state, previous)}; '
                                f'still monitoring against {previous.source}')
        try:
            path = write_accepted(self.output_directory(), accepted, previous, state,
                                  self._reference_doc)
        except CalibrationError as exc:
            return AcceptResult(False, f'not accepted: {exc}; still monitoring against '
                                f'{previous.source}')
        accepted = dataclasses.replace(accepted, source=str(path), save_id=path.parent.name,
                                       made=made_from_save_id(path.parent.name))
        with self._drift_lock:
            self._reference = accepted
            self._drift = DriftMonitor(accepted, self.config, self._floor)
            self.accepted.append(path)
        return AcceptResult(True, f'wrote {path} (the previous calibration '
                            f'{previous.source} is kept); monitoring against it now', path)

    def reset(self) -> None:
        """Start the test afresh against the current reference (blocks, CUSUMs, alarms)."""
        with self._drift_lock:
            self._drift = DriftMonitor(self._reference, self.config, self._floor)



@dataclass(frozen=True)
class LaserReference:
    """One laser of a several-laser reference, as its monitor runs it: its ``frame`` and
    scan ``topic`` (as configured), ``configs`` (any frame_id on its topic, upside down as
    its ``static_transform`` says), its :class:`Reference` and one-laser ``document``."""

    frame: str
    topic: str
    configs: dict[str, Any]
    reference: Reference
    document: dict[str, Any]


def laser_references(configs: dict[str, Any], reference_doc: Mapping[str, Any], path: Path,
                     topics: Sequence[str]) -> list[LaserReference]:
    """Each of several scan ``topics`` with its laser in the reference at ``path``
    (matched by :func:`~odom_laser_calib.pipeline.lasers.matching_topics`). Raises
    ReferenceFileError naming the topics when the reference is of one laser, or has no
    laser on one of them."""
    documents = laser_documents(reference_doc, path)
    if not documents:
        raise ReferenceFileError(
            f'scan topics {", ".join(topics)} are {len(topics)} lasers, but {path} calibrates '
            'one: give one scan topic, or calibrate every laser in one drive (calibration_node '
            'or odom-laser-calib bag with these scan topics) and monitor against that')
    known = ', '.join(f"{d['frames']['laser']} on {t}" for t, d in documents.items())
    out = []
    for topic in topics:
        found = [list(documents.values())[i] for i in matching_topics(topic, list(documents))]
        if len(found) != 1:
            raise ReferenceFileError(
                f'{path} has {"no" if not found else "more than one"} calibrated laser on '
                f'{topic} (scan topics {", ".join(topics)}; its lasers: {known})')
        doc = found[0]
        upside_down = float(doc.get('static_transform', {}).get('roll', 0.0)) != 0.0
        laser_configs = {**configs, 'node': dataclasses.replace(configs['node'], laser_frame=''),
                         'scan': dataclasses.replace(configs['scan'], upside_down=upside_down)}
        out.append(LaserReference(str(doc['frames']['laser']), topic, laser_configs,
                                  reference_from_document(doc, path), doc))
    return out


class MonitorPipelines:
    """The pipelines of a :class:`MonitorSet` read as one, through the narrow interface the
    node's inputs and tools read: the first's odometry counts with every laser's scans, the
    queues and samples summed."""

    def __init__(self, pipelines: Sequence[Calibrator]) -> None:
        self._pipelines = list(pipelines)
        self.configs = self._pipelines[0].configs

    def received_counts(self) -> dict[str, int]:
        return dict(lanes_received(self._pipelines))

    def status(self) -> WorkerStatus:
        """The first's status with every pipeline's samples and queued scans."""
        states = [p.status() for p in self._pipelines]
        return dataclasses.replace(states[0], n_samples=sum(s.n_samples for s in states),
                                   queued=sum(s.queued for s in states))

    def wait_idle(self, timeout_s: float) -> bool:
        return all([p.wait_idle(timeout_s) for p in self._pipelines])


class MonitorSet:
    """One :class:`MonitorSession` per scan topic (``topics``, several, in order), each
    against its laser in ``reference_doc`` (the several-laser calibration.yaml at ``path``;
    see :func:`laser_references`: ValueError naming the topics when they do not fit it).
    :attr:`sessions` maps each laser's frame to its session; each odometry message goes to
    every session, each scan to its topic's. ``~/accept`` has no counterpart: one laser's
    accepted set would move the wheels the other lasers share."""

    def __init__(self, configs: dict[str, Any], monitor: MonitorConfig,
                 reference_doc: Mapping[str, Any], path: Path, *, topics: Sequence[str],
                 threaded: bool, log: Logger = no_log) -> None:
        try:
            lasers = laser_references(configs, reference_doc, path, topics)
        except ReferenceFileError as exc:
            raise ValueError(str(exc)) from exc
        self.topics = tuple(topics)
        self.lasers = lasers
        self.sessions: dict[str, MonitorSession] = {}
        for laser in lasers:
            self.sessions[laser.frame] = MonitorSession(
                laser.configs, monitor, laser.reference, laser.document, threaded=threaded,
                log=lambda level, text, frame=laser.frame: log(level, f'laser {frame}: {text}'))
        self._by_topic = dict(zip(self.topics, self.sessions.values()))
        first = lasers[0]
        self.reference = first.reference  # the first laser's: where accepted sets would go
        self.pipeline = MonitorPipelines([s.pipeline for s in self.sessions.values()])

    def stop(self) -> None:
        for session in self.sessions.values():
            session.stop()

    def output_directory(self) -> Path:
        return next(iter(self.sessions.values())).output_directory()

    # -- inputs (any thread) ----------------------------------------------------------------
    def add_odometry_message(self, msg: Any) -> tuple[str, tuple | None]:
        """To every session: the first's answer."""
        answers = [s.add_odometry_message(msg) for s in self.sessions.values()]
        return answers[0]

    def add_joint_state_message(self, msg: Any) -> str:
        return [s.add_joint_state_message(msg) for s in self.sessions.values()][0]

    def add_scan_message(self, msg: Any, topic: str) -> str:
        """A scan of ``topic`` (one of :attr:`topics`, or it under a namespace)."""
        found = matching_topics(topic, self.topics)
        if not found:
            return f'scan from {topic!r}, which is none of the scan topics {list(self.topics)}'
        return self._by_topic[self.topics[found[0]]].add_scan_message(msg)

    # -- queries and commands ---------------------------------------------------------------
    def states(self) -> dict[str, DriftState | None]:
        """Each laser's drift state, by frame."""
        return {frame: s.state() for frame, s in self.sessions.items()}

    def reset(self) -> None:
        """Every laser's test starts afresh."""
        for session in self.sessions.values():
            session.reset()
