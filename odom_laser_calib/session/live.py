"""The live calibration as a running job, without ROS: what the node adapts to topics,
services and parameters.

A :class:`LiveSession` owns the threaded :class:`~odom_laser_calib.pipeline.Calibrator`
(inputs under one short lock), the freeze state, the last save, the save policy and the
status model. Long work runs in the session's own thread, never in the caller's: the save
(drain the ICP queue, final solve, gate, files) and the copy of the samples that the paths
and the mounting check read (:meth:`LiveSession.samples_snapshot`), so that no caller (the
node's executor) waits for a match or a solve.
"""
from __future__ import annotations

import dataclasses
import threading
import traceback
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from odom_laser_calib.core.convergence import Convergence
from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.mounting import rotation_signs, upside_down_advice
from odom_laser_calib.core.samples import MotionSample, MotionSamples
from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.pipeline.lasers import LaserSet
from odom_laser_calib.pipeline.frontend import Logger, no_log
from odom_laser_calib.pipeline.losses import explain_losses
from odom_laser_calib.session.jobs import JobThread
from odom_laser_calib.session.save import IMPLAUSIBLE, gate_and_save
from odom_laser_calib.session.status import CalibrationStatus, calibration_status

#: How long a save waits for the ICP queue to drain [s].
SAVE_DRAIN_TIMEOUT_S = 30.0
#: The upside-down check looks at the first this many samples.
MOUNTING_CHECK_SAMPLES = 200


@dataclass(frozen=True)
class SaveRequest:
    """A save of the live session: into ``directory``, refined or not, implausible results
    written only with ``save_implausible``. ``name`` is who the advice addresses (the
    node's fully qualified name: ``ros2 param set <name> …``), ``source`` what the files
    record as their origin."""

    directory: str
    name: str
    source: str
    refine: bool
    save_implausible: bool


@dataclass(frozen=True)
class LiveSaveResult:
    """``success`` and ``message`` (the calibration.yaml written, or why not and what to
    do, as ``~/save`` answers); the saved ``result``, the data stamp it is of, and whether
    it passed the plausibility gate (``save_implausible`` writes one that did not: it is
    the user's to inspect, never to publish)."""

    success: bool
    message: str
    result: CalibrationResult | None = None
    stamp_ns: int = 0
    plausible: bool = False


class LiveSession:
    """The live job: see the module docstring. ``configs`` is
    :func:`~odom_laser_calib.parameters.build_configs`'s mapping."""

    def __init__(self, configs: dict[str, Any], *, log: Logger = no_log) -> None:
        # Guards the session's small state; never held across a match or a solve.
        self._lock = threading.Lock()
        #: The pipeline, read through its narrow interface (status, samples, counts, waits).
        self.pipeline = self._calibrator = LaserSet(configs, topics=configs['scan'].topics,
                                                    threaded=True, log=log)
        self._log = log
        self.epoch = 0  # increases with every reset
        self._last_save = ''
        self._save_froze = False  # the current freeze is that of the last save
        self._auto_save_epoch = -1
        self._snapshot: tuple[int, list[MotionSample]] = (0, [])
        self._mounting: tuple[int, int, str] = (0, -1, '')  # epoch, samples seen, advice
        self._refresh_pending = False
        self._jobs = JobThread('odom_laser_calib_session', log)

    def stop(self) -> None:
        """End the session's thread (a save in progress gets
        :data:`~odom_laser_calib.session.jobs.STOP_TIMEOUT_S`) and the worker."""
        self._jobs.stop()
        self._calibrator.stop()

    # -- inputs (any thread) ------------------------------------------------------------
    def add_odometry_message(self, msg: Any) -> tuple[str, tuple | None]:
        """A nav_msgs/Odometry: '' or why it was ignored, and the accepted base pose
        (stamp [ns], (x [m], y [m], yaw [rad])) or None."""
        return self._calibrator.odometry_message_pose(msg)

    def add_joint_state_message(self, msg: Any) -> str:
        return self._calibrator.add_joint_state_message(msg)

    def add_scan_message(self, msg: Any, topic: str = '') -> str:
        """A sensor_msgs/LaserScan of ``topic`` (one of ``scan.topics``; any with one)."""
        return self._calibrator.add_scan_message(msg, topic)

    # -- queries (any thread; none waits for a match) -------------------------------------
    def samples_snapshot(self) -> list[MotionSample]:
        """The samples as last copied by the session's thread (this epoch's; possibly fewer
        than the status counts); asks for a fresh copy when they are behind."""
        status = self._calibrator.status()
        with self._lock:
            epoch, samples = self._snapshot
            if epoch != self.epoch:
                samples = []
            if len(samples) != status.n_samples and not self._refresh_pending:
                self._refresh_pending = True
                self._jobs.submit(self._refresh, 'a copy of the samples')
        return samples

    def mounting_advice(self, result: CalibrationResult | None) -> tuple[str, bool]:
        """The upside-down diagnosis from the first samples ('' when the laser turns with
        the wheels, or a plausible ``result`` exists), and whether it is new (to warn)."""
        if result is not None:
            return '', False
        first = self._calibrator.lane_frames()[0]  # scan.upside_down is the first laser's
        samples = [s for s in self.samples_snapshot() if s.laser in ('', first)]
        samples = samples[:MOUNTING_CHECK_SAMPLES]
        epoch, seen, advice = self._mounting
        if epoch == self.epoch and seen == len(samples):
            return advice, False
        odo, scan = self._calibrator.odometry_config, self._calibrator.configs['scan']
        signs = rotation_signs(MotionSamples.pack(samples, validate=False),
                               wheel_radius_m=odo.nominal_wheel_radius_m,
                               wheel_base_m=odo.nominal_wheel_base_m) if samples else None
        new = '' if signs is None else upside_down_advice(
            signs, upside_down=scan.upside_down, source=odo.source)
        self._mounting = (self.epoch, len(samples), new)
        return new, bool(new) and (new != advice or epoch != self.epoch)

    def report(self, *, convergence: Convergence | None, inputs: dict[str, str],
               problems: Sequence[str], mounting: str,
               output_directory: str) -> CalibrationStatus:
        """The status model (``/diagnostics``): "saved <file>" only for the freeze of that
        save, not for a later freeze; the last save is listed all the same."""
        status = self._calibrator.status()
        c = self._calibrator
        counts, received = c.all_counts(), c.received_counts()
        with self._lock:
            return calibration_status(
                status, frozen=c.frozen, counts=counts, received=received,
                missing=c.missing, ignored=dict(c.ignored),
                worker_alive=c.alive, inputs=inputs, input_problems=problems,
                convergence=convergence, mounting=mounting,
                output_directory=output_directory, last_save=self._last_save,
                frozen_by_save=self._save_froze,
                losses=explain_losses(counts, scans_received=c.received['scan']).sentences)

    # -- control --------------------------------------------------------------------------
    def freeze(self, on: bool) -> None:
        """Stop (or resume) collecting; a freeze asked for while frozen keeps its reason."""
        with self._lock:
            if not (on and self._calibrator.frozen):
                self._save_froze = False
            self._calibrator.freeze(on)

    def reset(self, done: Callable[[], None]) -> None:
        """Queue a reset for the session's thread (drop every sample, count and estimate;
        collect again); ``done`` is called there once it is done. The caller never waits for
        the match in progress, which a re-deskew can make last seconds."""
        self._jobs.submit(lambda: (self._reset(), done()), '~/reset')

    def _reset(self) -> None:
        with self._lock:  # the paths forget
            self.epoch += 1
            self._save_froze = False
            self._snapshot = (self.epoch, [])
        self._calibrator.reset()

    def auto_save_due(self, enabled: bool) -> bool:
        """True once per epoch while ``enabled`` and collecting (convergence.auto_save):
        the caller then requests the save."""
        with self._lock:
            if not enabled or self._auto_save_epoch == self.epoch or self._calibrator.frozen:
                return False
            self._auto_save_epoch = self.epoch
            return True

    def request_save(self, request: SaveRequest,
                     done: Callable[[LiveSaveResult], None]) -> None:
        """Queue a save for the session's thread; ``done`` is called there with the result
        (never with an exception). Saves run one after the other."""
        self._jobs.submit(lambda: done(self._save(request)), '~/save')

    # -- the session's thread -----------------------------------------------------------
    def _refresh(self) -> None:
        epoch = self.epoch
        samples = self._calibrator.samples(wait=False)  # may wait for a match: not the caller
        with self._lock:
            self._refresh_pending = False
            if epoch == self.epoch:
                self._snapshot = (epoch, samples)

    def _save(self, request: SaveRequest) -> LiveSaveResult:
        """Freeze, final estimate, gate, files. Never raises: a failure, expected or not, is
        a result with success false and what to do; the samples stay for the next call, and
        the session is frozen or collects as it was before the call."""
        with self._lock:
            before = (self._calibrator.frozen, self._save_froze)
            self._calibrator.freeze(True)
        try:
            result = self._save_frozen(request)
        except Exception as exc:  # noqa: BLE001 - a save must answer, and keep the samples
            self._log('error', f'~/save failed: {exc!r}\n{traceback.format_exc()}')
            result = LiveSaveResult(False, (
                f'not saved: internal error {type(exc).__name__}: {exc}. The '
                f'{self._calibrator.status().n_samples} samples are kept; the log has the '
                'details; call ~/save again.'))
        if result.success:
            return result
        with self._lock:
            self._calibrator.freeze(before[0])
            self._save_froze = before[1]
        return dataclasses.replace(result, message=result.message + (
            ' The node stays frozen, as before this call (~/freeze false collects again).'
            if before[0] else ' The node collects again, as before this call.'))

    def _save_frozen(self, request: SaveRequest) -> LiveSaveResult:
        calibrator = self._calibrator
        if not calibrator.wait_idle(SAVE_DRAIN_TIMEOUT_S):
            return LiveSaveResult(False, (
                f'not saved: the ICP worker still has {calibrator.status().queued} keyframes '
                f'queued after {SAVE_DRAIN_TIMEOUT_S:.0f} s; call ~/save again.'))
        samples = calibrator.samples(wait=False)
        try:
            result = self._calibrator.final_estimate(samples, refine=request.refine)
        except CalibrationError as exc:
            return LiveSaveResult(False, (
                f'not saved: {exc} The {len(samples)} samples are kept: keep driving, then '
                'call ~/save again.'))
        status = calibrator.status()
        context = calibrator.context(source=request.source)
        outcome = gate_and_save(request.directory, result, samples, context,
                                plausibility=self._calibrator.plausibility(result),
                                save_implausible=request.save_implausible)
        if outcome.kind == IMPLAUSIBLE:
            return LiveSaveResult(False, (
                f'not saved: the result is {outcome.plausibility.summary()}. The '
                f'{len(samples)} samples are kept. To save it anyway: ros2 param set '
                f'{request.name} output.save_implausible true, then ~/save again.'))
        if not outcome.saved:
            return LiveSaveResult(False, (
                f'not saved: {outcome.reason}. Set a writable output.directory (ros2 param '
                f'set {request.name} output.directory /some/dir) and call ~/save again; the '
                f'{len(samples)} samples are kept.'))
        calibration = str(outcome.paths['calibration'])
        with self._lock:
            self._last_save, self._save_froze = calibration, True
        self._log('info', f'saved {calibration} and {outcome.paths["samples"]} '
                  f'({result.n_inliers} of {result.n_samples} samples used)')
        plausible = outcome.plausibility.ok
        message = calibration if plausible else (
            f'{calibration}: saved although implausible: {outcome.plausibility.summary()}; '
            'not published')
        return LiveSaveResult(True, message, result, status.last_stamp_ns, plausible)
