"""The ICP worker: one thread owns matching and solving.

Keyframe jobs arrive through a bounded queue (:meth:`CalibrationWorker.submit` returns False
when it is full, and the caller counts the drop). For each job the thread runs the
:class:`~odom_laser_calib.pipeline.SampleCollector`, and every ``update_period_s`` of data
time (once the samples grew by ``update_min_growth`` since) it re-runs the estimator on all
samples so far. Results are read with
:meth:`CalibrationWorker.status`; nothing here publishes or calls out while holding a lock.
"""
from __future__ import annotations

import math
import queue
import threading
import time
import traceback
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.config import EstimatorConfig, TimeOffsetConfig
from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.plausibility import Plausibility
from odom_laser_calib.core.samples import MotionSample, MotionSamples
from odom_laser_calib.core.time_offset import TimeOffsetEstimate, calibrate_with_time_offset
from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.pipeline.collector import SampleCollector
from odom_laser_calib.pipeline.frontend import KeyframeJob, Logger, no_log

_STOP = object()


@dataclass(frozen=True)
class WorkerStatus:
    """A consistent snapshot. ``sequence`` increases with every *successful* estimate (and
    with a reset); ``error`` is the last estimator or worker failure since ('' if none), so a
    failed re-estimation never looks like a new result."""

    sequence: int
    result: CalibrationResult | None
    #: The plausibility gate's verdict on ``result`` (None without a result or a gate).
    plausibility: Plausibility | None
    error: str
    n_samples: int
    counts: dict[str, int]
    queued: int
    last_stamp_ns: int


class CalibrationWorker:
    """Two locks: ``_collector_lock`` is held while a job is processed (the collector is only
    touched under it); ``_state_lock`` guards the small published state (estimate, counts
    snapshot), so that readers such as the input callbacks never wait for a PL-ICP match."""

    def __init__(self, collector: SampleCollector, estimator: EstimatorConfig, *,
                 time_offset: TimeOffsetConfig = TimeOffsetConfig(),
                 queue_size: int, update_period_s: float,
                 initial_params: NDArray[np.float64], update_min_growth: float = 0.0,
                 plausibility: Callable[[CalibrationResult], Plausibility] | None = None,
                 on_sample: Callable[[MotionSample], None] | None = None,
                 log: Logger = no_log) -> None:
        self._collector = collector
        self._estimator = estimator
        self._time_offset = time_offset
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        # inf: never (the monitor only collects).
        self._update_period_ns = int(update_period_s * 1e9) if math.isfinite(update_period_s) \
            else None
        self._on_sample = on_sample
        self._update_min_growth = update_min_growth
        self._solved_n = 0  # samples at the last estimate
        self._initial = np.asarray(initial_params, dtype=float)
        self._log = log
        self._collector_lock = threading.Lock()
        self._state_lock = threading.Lock()
        self._result: CalibrationResult | None = None
        self._check = plausibility
        self._plausibility: Plausibility | None = None
        self._error = ''
        self._sequence = 0
        self._epoch = 0  # increases with every reset: estimates of older samples are dropped
        self._n_samples = 0
        self._counts: dict[str, int] = {}
        self._last_solve_ns: int | None = None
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
    def _plausible_result(self) -> CalibrationResult | None:
        """The current estimate unless the plausibility gate failed it: an implausible
        estimate must not steer the matching (predictions, deskew)."""
        with self._state_lock:
            result, plausibility = self._result, self._plausibility
        return None if plausibility is not None and not plausibility.ok else result

    def _determined_offset(self) -> TimeOffsetEstimate | None:
        """δ of the plausible estimate once it is determined (estimating it no longer
        inflates the six's σ: an early, uncertain δ would deskew scans with a wrong one), else
        None. On the Mines rover (σ_δ about 3 ms after 75 s) deskewing with it makes the folds
        honest for the laser's x, where the initial δ left them optimistic."""
        result = self._plausible_result()
        offset = None if result is None else result.time_offset
        return offset if offset is not None and offset.estimated and offset.determined else None

    def prediction_params(self) -> NDArray[np.float64]:
        """The current plausible estimate, else the initial guess."""
        result = self._plausible_result()
        return self._initial if result is None else result.estimate.params

    def _verdict(self, result: CalibrationResult) -> Plausibility | None:
        """The plausibility gate's verdict on ``result`` (None without a gate)."""
        return None if self._check is None else self._check(result)

    def _calibrate(self, samples: list[MotionSample], config: EstimatorConfig, *,
                   quick: bool = False, final: bool = False) -> CalibrationResult:
        """The estimator with the time offset: for the periodic re-estimates the last
        estimate's δ narrows the search (``quick``: one step from it); the ``final`` one
        depends on the samples and the settings alone, as ``solve`` on the saved samples."""
        with self._state_lock:
            last = None if self._result is None else self._result.time_offset
        known = not final and last is not None and last.estimated
        return calibrate_with_time_offset(
            MotionSamples.pack(samples, validate=False), config, self._time_offset,
            previous_s=last.value_s if known else None,
            previous_std_s=last.std_s if known else None, quick=quick)

    def samples(self) -> list[MotionSample]:
        with self._collector_lock:
            return list(self._collector.samples)

    def status(self) -> WorkerStatus:
        with self._state_lock:
            return WorkerStatus(self._sequence, self._result, self._plausibility, self._error,
                                self._n_samples,
                                dict(self._counts), self._queue.qsize(), self._last_stamp_ns)

    def reset(self) -> None:
        """Drop all samples, the queued keyframes and the estimate; the chain restarts."""
        with self._collector_lock:
            self._discard_queued()
            self._collector.reset(drop_samples=True)
            self._collector.counts.clear()
            with self._state_lock:
                self._result, self._error, self._last_solve_ns = None, '', None
                self._plausibility = None
                self._solved_n = 0
                self._n_samples, self._counts = 0, {}
                self._sequence += 1
                self._epoch += 1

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

    def solve(self, config: EstimatorConfig | None = None,
              samples: list[MotionSample] | None = None) -> CalibrationResult:
        """Estimate now (in the caller's thread) on ``samples``, by default all collected.
        Raises CalibrationError."""
        samples = self.samples() if samples is None else samples
        result = self._calibrate(samples, config or self._estimator, final=True)
        plausibility = self._verdict(result)
        with self._state_lock:
            self._result, self._plausibility, self._error = result, plausibility, ''
            self._sequence += 1
        return result

    # -- the thread ------------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            job = self._queue.get()
            try:
                if job is _STOP:
                    return
                self._process(job)
            except Exception as exc:  # noqa: BLE001 - one bad job must not end the thread
                self._fail('worker_error', exc)
            finally:
                self._queue.task_done()

    def process(self, job: KeyframeJob) -> None:
        """Process one job in the caller's thread (offline use: bags, tests; no start())."""
        try:
            self._process(job)
        except Exception as exc:  # noqa: BLE001 - counted and reported, as in the thread
            self._fail('worker_error', exc)

    def _fail(self, reason: str, exc: BaseException) -> None:
        message = f'{reason}: {type(exc).__name__}: {exc}'
        with self._collector_lock:
            self._collector.counts[reason] += 1
            self._collector.forget_reference()
        with self._state_lock:
            self._counts[reason] = self._counts.get(reason, 0) + 1
            self._error = message
        self._log('warn', f'keyframe dropped after an internal error ({message}):\n'
                  + ''.join(traceback.format_exception(exc)))

    def _process(self, job: KeyframeJob) -> None:
        params = self.prediction_params()
        determined = self._determined_offset()
        offset = self._time_offset.initial_s if determined is None else determined.value_s
        provisional = self._time_offset.estimate and determined is None
        with self._collector_lock:
            before = self._collector.samples[-1] if self._collector.samples else None
            self._collector.process(job, params, time_offset_s=offset, provisional=provisional)
            n, counts = len(self._collector.samples), dict(self._collector.counts)
            last_sample = self._collector.samples[-1] if self._collector.samples else None
            new = None if last_sample is before else last_sample  # this job's sample
            stamp, last = job.scan.stamp_ns, self._last_solve_ns
            # Data time going back (a bag looping) starts the period again.
            due = self._update_period_ns is not None and (
                (last is None or stamp < last or stamp - last >= self._update_period_ns)
                and n - self._solved_n >= self._update_min_growth * self._solved_n)
            samples = list(self._collector.samples) if due else []
        with self._state_lock:
            self._n_samples, self._counts = n, counts
            self._last_stamp_ns = job.scan.stamp_ns
            if due:
                self._last_solve_ns, self._solved_n = job.scan.stamp_ns, n
            epoch = self._epoch
        if new is not None and self._on_sample is not None:
            self._on_sample(new)
        if due and len(samples) >= self._estimator.min_samples:
            self._estimate(samples, epoch)

    def _estimate(self, samples: list[MotionSample], epoch: int) -> None:
        try:
            result = self._calibrate(samples, self._estimator, quick=True)
        except CalibrationError as exc:
            with self._state_lock:
                self._error = str(exc)
            return
        plausibility = self._verdict(result)
        with self._state_lock:
            if epoch == self._epoch:  # not computed from samples a reset has dropped
                self._result, self._plausibility, self._error = result, plausibility, ''
                self._sequence += 1
        self._redeskew_if_known()

    def _redeskew_if_known(self) -> None:
        """Once δ is determined, the keyframes deskewed with a provisional δ are settled
        (:class:`~odom_laser_calib.core.provisional_deskew.ProvisionalDeskew`)."""
        offset = self._determined_offset()
        if offset is None:
            return
        with self._collector_lock:
            self._collector.settle_offset(self.prediction_params(), offset.value_s,
                                          tolerance_s=self._time_offset.deskew_tolerance_s)
