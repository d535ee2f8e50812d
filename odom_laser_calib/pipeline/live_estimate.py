"""The live estimate's policy: what the matching predicts with, when to re-estimate, when
the time offset δ is settled, and the plausibility gate.

The sample pipeline (:class:`~odom_laser_calib.pipeline.worker.CalibrationWorker`) asks a
policy for its :class:`Prediction` before each keyframe and tells it each keyframe's
outcome; it never reads an estimate itself. :class:`LiveEstimate` is the calibration's
policy; the drift monitor has its own (the reference, never re-estimated:
:class:`~odom_laser_calib.session.monitor.MonitorSession`).
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.config import EstimatorConfig, TimeOffsetConfig
from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.plausibility import Plausibility
from odom_laser_calib.core.samples import MotionSample, MotionSamples
from odom_laser_calib.core.time_offset import calibrate_with_time_offset
from odom_laser_calib.errors import CalibrationError


@dataclass(frozen=True)
class Prediction:
    """What a keyframe is matched and deskewed with: ``params`` (r_L, r_R, b, ℓ_x, ℓ_y, ℓ_θ)
    for the prediction ``⊖ℓ ⊕ r(wheels) ⊕ ℓ`` (Censi et al. 2013, eq. 2), the time offset
    δ [s] for the deskew, and whether δ is ``provisional`` (not determined yet: the keyframe
    is kept to be deskewed again)."""

    params: NDArray[np.float64]
    offset_s: float
    provisional: bool = False


@dataclass(frozen=True)
class EstimateState:
    """A consistent snapshot of the estimate. ``sequence`` increases with every
    *successful* estimate (and with a reset); ``error`` is the last estimator failure since
    ('' if none), so a failed re-estimation never looks like a new result."""

    sequence: int
    result: CalibrationResult | None
    #: The plausibility gate's verdict on ``result`` (None without a result).
    plausibility: Plausibility | None
    error: str


class Policy(Protocol):
    """The pipeline's one way out: a policy predicts, is told every keyframe, and holds
    the estimate the status shows."""

    def prediction(self) -> Prediction: ...

    def state(self) -> EstimateState: ...

    def due(self, *, n_samples: int, stamp_ns: int) -> int | None:
        """After a keyframe stamped ``stamp_ns``, with ``n_samples`` kept, under the
        pipeline's lock (so no reset comes between the two): the epoch of an estimate due
        now, else None."""

    def after(self, sample: MotionSample | None, *, epoch: int | None,
              samples: list[MotionSample]) -> float | None:
        """After that keyframe, outside the lock: the ``sample`` it gave (or None), and
        every sample when :meth:`due` said ``epoch``; returns a δ [s] to settle the
        provisional keyframes at, or None."""

    def reset(self) -> None: ...


class LiveEstimate:
    """The calibration's policy. Every ``update_period_s`` of data time, once the samples
    grew by ``update_min_growth`` since the last estimate, the closed form with δ runs on
    all samples (the last δ narrows the search: one step from it); the ``gate`` judges each
    result, and only a plausible one steers the matching. Once δ is determined, the
    keyframes deskewed with a provisional δ are settled. Thread-safe: one small lock, never
    held across a solve."""

    def __init__(self, estimator: EstimatorConfig, time_offset: TimeOffsetConfig, *,
                 initial_params: NDArray[np.float64], update_period_s: float,
                 update_min_growth: float,
                 gate: Callable[[CalibrationResult], Plausibility]) -> None:
        self._estimator, self._time_offset = estimator, time_offset
        self._initial = np.asarray(initial_params, dtype=float)
        self._update_period_ns = int(update_period_s * 1e9)
        self._update_min_growth = update_min_growth
        self._gate = gate
        self._lock = threading.Lock()
        self._state = EstimateState(0, None, None, '')
        #: What the matching uses, derived from the state whenever it changes (it is read
        #: for every input message).
        self._prediction = self._predict(self._state)
        self._epoch = 0  # increases with every reset: estimates of older samples are dropped
        self._last_solve_ns: int | None = None
        self._solved_n = 0  # samples at the last estimate

    # -- what the matching uses ------------------------------------------------------------
    def state(self) -> EstimateState:
        with self._lock:
            return self._state

    def prediction(self) -> Prediction:
        return self._prediction

    def _predict(self, state: EstimateState) -> Prediction:
        """The plausible estimate (an implausible one must not steer the predictions or the
        deskew), else the initial guess; its δ once determined (estimating it no longer
        inflates the six's σ: an early, uncertain δ would deskew scans with a wrong one), else
        the initial δ, provisional when estimated. On the Mines rover (σ_δ about 3 ms after
        75 s) deskewing with the determined δ makes the folds honest for the laser's x, where
        the initial δ left them optimistic."""
        result = state.result
        if result is None or state.plausibility is not None and not state.plausibility.ok:
            return Prediction(self._initial, self._time_offset.initial_s,
                              provisional=self._time_offset.estimate)
        offset = result.time_offset
        determined = offset is not None and offset.estimated and offset.determined
        return Prediction(result.estimate.params,
                          offset.value_s if determined else self._time_offset.initial_s,
                          provisional=self._time_offset.estimate and not determined)

    # -- after each keyframe ---------------------------------------------------------------
    def due(self, *, n_samples: int, stamp_ns: int) -> int | None:
        """Every update period of data time (data time going back, a bag looping, starts
        the period again), once the samples grew enough since the last estimate."""
        last = self._last_solve_ns
        if not ((last is None or stamp_ns < last or stamp_ns - last >= self._update_period_ns)
                and n_samples - self._solved_n >= self._update_min_growth * self._solved_n):
            return None
        self._last_solve_ns, self._solved_n = stamp_ns, n_samples
        with self._lock:
            return self._epoch

    def after(self, sample: MotionSample | None, *, epoch: int | None,
              samples: list[MotionSample]) -> float | None:
        """Re-estimates when due (the last δ narrows the search: one step from it); returns
        the δ to settle at once it is determined."""
        if epoch is None or len(samples) < self._estimator.min_samples:
            return None
        try:
            result = self._calibrate(samples, self._estimator, quick=True)
        except CalibrationError as exc:
            self._publish(epoch, error=str(exc))
            return None
        self._publish(epoch, result)
        prediction = self._prediction
        return None if prediction.provisional or not self._time_offset.estimate \
            else prediction.offset_s

    # -- commands --------------------------------------------------------------------------
    def solve(self, config: EstimatorConfig, samples: list[MotionSample]) -> CalibrationResult:
        """The final estimate (in the caller's thread): it depends on the samples and the
        settings alone, as ``solve`` on the saved samples. Raises CalibrationError."""
        with self._lock:
            epoch = self._epoch
        result = self._calibrate(samples, config, final=True)
        self._publish(epoch, result)
        return result

    def reset(self) -> None:
        with self._lock:
            self._state = EstimateState(self._state.sequence + 1, None, None, '')
            self._prediction = self._predict(self._state)
            self._epoch += 1
            self._last_solve_ns, self._solved_n = None, 0

    def _calibrate(self, samples: list[MotionSample], config: EstimatorConfig, *,
                   quick: bool = False, final: bool = False) -> CalibrationResult:
        """The estimator with the time offset: for the periodic re-estimates the last
        estimate's δ narrows the search (``quick``: one step from it)."""
        last = self.state().result
        last = None if last is None else last.time_offset
        known = not final and last is not None and last.estimated
        return calibrate_with_time_offset(
            MotionSamples.pack(samples, validate=False), config, self._time_offset,
            previous_s=last.value_s if known else None,
            previous_std_s=last.std_s if known else None, quick=quick)

    def _publish(self, epoch: int, result: CalibrationResult | None = None, *,
                 error: str = '') -> None:
        """A new result (judged by the gate), or a failure that keeps the last result; not
        when a reset dropped the samples it was computed from."""
        plausibility = None if result is None else self._gate(result)
        with self._lock:
            if epoch != self._epoch:
                return
            s = self._state
            self._state = EstimateState(s.sequence + 1, result, plausibility, '') \
                if result is not None else EstimateState(s.sequence, s.result, s.plausibility,
                                                         error)
            self._prediction = self._predict(self._state)


class FixedPrediction:
    """The drift monitor's policy: fixed parameters and δ (the reference's), never
    re-estimated; each new sample goes to ``on_sample`` (in the worker's thread)."""

    def __init__(self, params: NDArray[np.float64], offset_s: float,
                 on_sample: Callable[[MotionSample], None]) -> None:
        self._prediction = Prediction(np.asarray(params, dtype=float), offset_s)
        self._on_sample = on_sample

    def prediction(self) -> Prediction:
        return self._prediction

    def state(self) -> EstimateState:
        return EstimateState(0, None, None, '')

    def due(self, **_: int) -> None:
        return None

    def after(self, sample: MotionSample | None, **_: object) -> None:
        if sample is not None:
            self._on_sample(sample)

    def reset(self) -> None:
        pass
