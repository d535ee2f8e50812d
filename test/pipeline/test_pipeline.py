"""The whole pure pipeline on the simulated robot: front-end, ICP worker thread, estimator."""
from __future__ import annotations

import numpy as np
import pytest
from sim_feed import feed

from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.sim.config import SimConfig
from odom_laser_calib.sim.stream import generate

#: Every parameter within this many reported σ of the simulator's truth.
SIGMA_TOL = 4.0
DRIVE_S = 120.0


def run_pipeline(stream, *, source: str = 'odom', threaded: bool = False):
    """Feed the stream to a Calibrator (the node's pipeline) and take the final estimate."""
    configs = build_configs({'odometry.source': source,
                             'odometry.nominal_wheel_radius': stream.nominal['wheel_radius'],
                             'odometry.nominal_wheel_base': stream.nominal['wheel_base'],
                             'worker.queue_size': 10_000})
    calibrator = Calibrator(configs, threaded=threaded)
    try:
        feed(calibrator, stream, source=source)
        assert calibrator.wait_idle(60.0)
        result = calibrator.final_estimate(calibrator.samples(wait=False), refine=True)
    finally:
        calibrator.stop()
    return result, calibrator


@pytest.fixture(scope='module')
def stream():
    return generate(DRIVE_S, SimConfig(seed=3))


@pytest.mark.parametrize('source, threaded', [('odom', False), ('joint_states', False),
                                              ('odom', True)])
def test_pipeline_recovers_the_simulated_robot(stream, source, threaded):
    result, calibrator = run_pipeline(stream, source=source, threaded=threaded)
    counts = calibrator.all_counts()
    truth = np.array([stream.truth[n] for n in PARAM_NAMES])
    err = (result.estimate.params - truth) / result.estimate.std
    assert np.all(np.abs(err) < SIGMA_TOL), err
    assert result.n_samples >= 100
    assert counts.get('samples_collected', 0) == result.n_samples
    assert result.observability.sufficient, result.observability.to_dict()
    # The simulated laser drops a few % of beams as NaN/inf/0: counted, not fatal.
    assert sum(v for k, v in counts.items() if k.startswith('beams_')) > 0


def test_worker_survives_an_internal_error_and_says_so(stream):
    """A job that breaks the collector is counted and reported; the thread keeps working."""
    configs = build_configs({'odometry.nominal_wheel_radius': stream.nominal['wheel_radius'],
                             'odometry.nominal_wheel_base': stream.nominal['wheel_base']})
    calibrator = Calibrator(configs, threaded=True)
    collector = calibrator.worker._collector
    original, calls = collector.process, []

    def broken_once(job, params, **kwargs):
        calls.append(job)
        if len(calls) == 3:
            raise IndexError('simulated defect')
        return original(job, params, **kwargs)

    collector.process = broken_once
    try:
        feed(calibrator, stream, after_scan=lambda: calibrator.wait_idle(10.0))
        assert calibrator.wait_idle(30.0)
        status = calibrator.status()
    finally:
        calibrator.stop()
    assert calibrator.alive is False  # stopped by us, not by the error
    assert status.counts['worker_error'] == 1
    assert status.n_samples > 100 and status.result is not None
