"""The ICP worker: one thread owns matching, and runs the per-keyframe algorithm.

Keyframe jobs arrive through a bounded queue (:meth:`CalibrationWorker.submit` returns False
when it is full, and the caller counts the drop). :meth:`CalibrationWorker._process` is the
spine of the method for one keyframe: the policy's prediction, the motion sample
(:class:`~odom_laser_calib.pipeline.collector.SampleCollector`: preprocess, deskew, PL-ICP),
the policy told (:class:`~odom_laser_calib.pipeline.live_estimate.LiveEstimate`
re-estimates when due), and the provisional keyframes settled once δ is. Results are read
with :meth:`CalibrationWorker.status`; nothing here publishes or calls out while holding a
lock.
"""
from __future__ import annotations

import queue
import threading
import time
import traceback
from dataclasses import dataclass

from odom_laser_calib.core.samples import MotionSample
from odom_laser_calib.pipeline.collector import SampleCollector
from odom_laser_calib.pipeline.frontend import KeyframeJob, Logger, no_log
from odom_laser_calib.pipeline.live_estimate import EstimateState, Policy

_STOP = object()


@dataclass(frozen=True)
class WorkerStatus(EstimateState):
    """A consistent snapshot: the policy's estimate and the pipeline's counts."""

    n_samples: int
    counts: dict[str, int]
    queued: int
    last_stamp_ns: int


class CalibrationWorker:
    """Two locks: ``_collector_lock`` is held while a job is processed (the collector is only
    touched under it); ``_state_lock`` guards the small published state (counts snapshot),
    so that readers such as the input callbacks never wait for a PL-ICP match."""

    def __init__(self, collector: SampleCollector, policy: Policy, *, queue_size: int,
                 log: Logger = no_log) -> None:
        self._collector = collector
        self.policy = policy
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._log = log
        self._collector_lock = threading.Lock()
        self._state_lock = threading.Lock()
        #: The last internal error and the estimate's sequence then: a new estimate clears it.
        self._error = ('', 0)
        self._n_samples = 0
        self._counts: dict[str, int] = {}
        self._last_stamp_ns = 0
        self._thread = threading.Thread(target=self._run, name='odom_laser_calib_icp',
                                        daemon=True)

    # -- lifecycle -------------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        if not self._thread.is_alive():
            return
        self._queue.put(_STOP)
        self._thread.join(timeout_s)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    # -- producer side ---------------------------------------------------------------------
    def submit(self, job: KeyframeJob) -> bool:
        try:
            self._queue.put_nowait(job)
        except queue.Full:
            return False
        return True

    def wait_idle(self, timeout_s: float) -> bool:
        """Wait until every queued job is processed; False on timeout."""
        deadline = time.monotonic() + timeout_s
        with self._queue.all_tasks_done:
            while self._queue.unfinished_tasks:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._queue.all_tasks_done.wait(remaining)
        return True

    # -- queries and commands (any thread) -------------------------------------------------
    def samples(self) -> list[MotionSample]:
        with self._collector_lock:
            return list(self._collector.samples)

    def status(self) -> WorkerStatus:
        state = self.policy.state()
        with self._state_lock:
            error, sequence = self._error
            return WorkerStatus(state.sequence, state.result, state.plausibility,
                                state.error or (error if sequence == state.sequence else ''),
                                self._n_samples,
                                dict(self._counts), self._queue.qsize(), self._last_stamp_ns)

    def reset(self) -> None:
        """Drop all samples, the queued keyframes and the estimate; the chain restarts."""
        with self._collector_lock:
            self._discard_queued()
            self._collector.reset(drop_samples=True)
            self._collector.counts.clear()
            self.policy.reset()
            with self._state_lock:
                self._error, self._n_samples, self._counts = ('', 0), 0, {}

    def _discard_queued(self) -> None:
        while True:
            try:
                job = self._queue.get_nowait()
            except queue.Empty:
                return
            if job is _STOP:  # keep a pending stop request
                self._queue.task_done()
                self._queue.put(_STOP)
                return
            self._queue.task_done()

    # -- the thread ------------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            job = self._queue.get()
            try:
                if job is _STOP:
                    return
                self.process(job)
            finally:
                self._queue.task_done()

    def process(self, job: KeyframeJob) -> None:
        """Process one job (the thread's, or the caller's in offline use: bags, tests); one
        that raises is counted and reported, and the next is processed."""
        try:
            self._process(job)
        except Exception as exc:  # noqa: BLE001 - one bad job must not end the pipeline
            self._fail('worker_error', exc)

    def _fail(self, reason: str, exc: BaseException) -> None:
        message = f'{reason}: {type(exc).__name__}: {exc}'
        with self._collector_lock:
            self._collector.counts[reason] += 1
            self._collector.forget_reference()
        with self._state_lock:
            self._counts[reason] = self._counts.get(reason, 0) + 1
            self._error = (message, self.policy.state().sequence)
        self._log('warn', f'keyframe dropped after an internal error ({message}):\n'
                  + ''.join(traceback.format_exception(exc)))

    def _process(self, job: KeyframeJob) -> None:
        """One keyframe through the method: match it with the policy's prediction (the
        current plausible estimate and δ, else the initial guess: Censi et al. 2013, eq. 2),
        deskewed and matched against the previous keyframe into a motion sample; the policy
        told, with every sample when it re-estimates; the provisional keyframes deskewed and
        matched again at the δ it settles."""
        prediction = self.policy.prediction()
        with self._collector_lock:  # a reset waits for this, so the policy's due is of it
            collector = self._collector
            made = collector.process(job, prediction.params, time_offset_s=prediction.offset_s,
                                     provisional=prediction.provisional) == 'sample'
            sample = collector.samples[-1] if made else None
            n, counts = len(collector.samples), dict(collector.counts)
            epoch = self.policy.due(n_samples=n, stamp_ns=job.scan.stamp_ns)
            samples = [] if epoch is None else list(collector.samples)
        with self._state_lock:
            self._n_samples, self._counts = n, counts
            self._last_stamp_ns = job.scan.stamp_ns
        settle_s = self.policy.after(sample, epoch=epoch, samples=samples)
        if settle_s is not None:
            with self._collector_lock:
                self._collector.settle_offset(self.policy.prediction().params, settle_s)
