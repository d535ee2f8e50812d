"""Each sample's wheel motion and laser motion cover the same interval, whatever the rates and
the order in which odometry and scans arrive: the rate matrix through the bag path (one drive
per bag format recorded and read back, the others fed as the bag path feeds them), bursts and
scans released together, a full ICP queue. Checked against the simulator's truth."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sim_feed import feed, laser_motion_errors_m, z_scores

from odom_laser_calib.session.bag import bag_configs, calibrate_bag
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.sim import OdomEvent, ScanEvent, SimConfig, generate
from odom_laser_calib.sim.bag import write_sim_bag

#: Every parameter within this many reported σ of the truth.
SIGMA_TOL = 3.0
#: A sample whose laser motion is this far from the true laser motion over its wheel
#: interval is mispaired (matching noise is a few mm; a sub-interval is tens of cm off) [m].
MISPAIRED_ERROR_M = 0.05
#: At most this fraction of the samples may be that far off (bad matches happen).
MAX_MISPAIRED_FRACTION = 0.02
#: The median laser-motion error of correctly paired samples stays below this [m].
MEDIAN_ERROR_M = 0.005
#: A correctly paired drive of DRIVE_S keeps at least this many samples per second.
MIN_SAMPLES_PER_S = 1.2
DRIVE_S = 60.0
#: A cheaper scanner than the default (ray casting dominates the simulation).
BEAMS = 180


def _check(result, samples, stream) -> None:
    err = laser_motion_errors_m(samples, stream)
    assert np.mean(err > MISPAIRED_ERROR_M) <= MAX_MISPAIRED_FRACTION, np.sort(err)[-10:]
    assert np.median(err) < MEDIAN_ERROR_M
    z = z_scores(result, stream)
    assert np.all(np.abs(z) < SIGMA_TOL), z.round(2)


#: The rates of the matrix, each with the bag format its drive is recorded in and read back
#: from (one round trip per format), or None: fed to the pipeline as the bag path feeds it.
RATE_MATRIX = {(10, 40): 'mcap', (20, 40): None, (30, 40): 'ros1', (10, 20): 'sqlite3',
               (50, 5): None, (100, 10): None, (100, 40): None, (30, 5): None}


def _bag_path_run(stream, fmt: str | None, tmp_path):
    """The samples and final estimate of ``stream`` through the bag path: written into a bag
    of format ``fmt`` and read back, or (``fmt`` None) fed in stream order to a Calibrator
    configured as the bag path configures it."""
    if fmt is not None:
        name = 'drive.bag' if fmt == 'ros1' else 'drive'
        run = calibrate_bag(write_sim_bag(tmp_path / name, stream, fmt=fmt).path,
                            build_configs({}))
        return run.samples, run.result
    calibrator = Calibrator(bag_configs(build_configs({})), threaded=False)
    feed(calibrator, stream)
    return calibrator.samples(), calibrator.estimate()  # refined as the bag path refines


@pytest.mark.parametrize('odom_hz, scan_hz', list(RATE_MATRIX))
def test_rate_matrix_through_the_bag_path(tmp_path, odom_hz, scan_hz):
    """Odometry slower than the laser releases two to four scans per message: each is
    judged against the keyframe before it (at 20 Hz / 40 Hz this was −11.8σ)."""
    config = SimConfig(seed=3, odom_rate_hz=odom_hz, scan_rate_hz=scan_hz, scan_beams=BEAMS)
    stream = generate(DRIVE_S, config)
    samples, result = _bag_path_run(stream, RATE_MATRIX[odom_hz, scan_hz], tmp_path)
    assert len(samples) >= MIN_SAMPLES_PER_S * DRIVE_S
    _check(result, samples, stream)


@pytest.fixture(scope='module')
def stream():
    return generate(DRIVE_S, SimConfig(seed=4, scan_rate_hz=20.0, scan_beams=BEAMS))


def _bursts(events, period_s: float):
    """Odometry held back and delivered in bursts every ``period_s`` of data time, after the
    scans of that period (as a busy network or a slow subscriber delivers them)."""
    held: list = []
    next_release = None
    for ev in events:
        if isinstance(ev, OdomEvent):
            held.append(ev)
            if next_release is None:
                next_release = ev.stamp_ns + int(period_s * 1e9)
        elif isinstance(ev, ScanEvent):
            yield ev
        if next_release is not None and ev.stamp_ns >= next_release:
            yield from held
            held.clear()
            next_release = None
    yield from held


def _feed(calibrator, events) -> None:
    for ev in events:
        if isinstance(ev, OdomEvent):
            calibrator.add_odometry_pose(ev.stamp_ns, ev.pose)
        elif isinstance(ev, ScanEvent):
            calibrator.add_scan(ev.scan)


@pytest.mark.parametrize('period_s', [0.3, 2.0])
def test_odometry_in_bursts_after_the_scans(stream, period_s):
    calibrator = Calibrator(build_configs({}))
    _feed(calibrator, _bursts(stream, period_s))
    samples = calibrator.samples()
    assert len(samples) >= MIN_SAMPLES_PER_S * DRIVE_S
    _check(calibrator.estimate(), samples, stream)


def test_a_scan_with_impossible_timing_is_rejected_and_holds_no_one_back(stream):
    """One scan in 40 claims 1 s between beams (its sweep would end 6 minutes later): it is
    rejected at once instead of waiting for odometry that never comes."""
    calibrator = Calibrator(build_configs({}))
    n_scans = n_bad = 0
    for ev in stream:
        if isinstance(ev, OdomEvent):
            calibrator.add_odometry_pose(ev.stamp_ns, ev.pose)
        elif isinstance(ev, ScanEvent):
            n_scans += 1
            bad = n_scans % 40 == 0
            n_bad += bad
            calibrator.add_scan(dataclasses.replace(ev.scan, time_increment_s=1.0) if bad
                                else ev.scan)
    counts = calibrator.all_counts()
    assert counts['scan_invalid_geometry'] == n_bad > 0
    assert counts.get('scan_odometry_timeout', 0) == 0
    _check(calibrator.estimate(), calibrator.samples(), stream)


def test_a_full_icp_queue_drops_keyframes_without_mispairing(stream):
    """The threaded node with a queue of one keyframe, fed in bursts of 5 s of data faster
    than it matches: dropped keyframes are counted, and the samples that remain (from each
    burst's first keyframes) are still correctly paired."""
    calibrator = Calibrator(build_configs({'worker.queue_size': 1}), threaded=True)
    burst_ns = 5 * 10**9
    next_pause = stream.start_ns + burst_ns
    try:
        for ev in stream:
            _feed(calibrator, [ev])
            if ev.stamp_ns >= next_pause:  # let the worker catch up between bursts
                assert calibrator.wait_idle(30.0)
                next_pause += burst_ns
        samples = calibrator.samples()
        counts = calibrator.all_counts()
    finally:
        calibrator.stop()
    assert counts['keyframe_queue_full'] > 0
    assert len(samples) >= DRIVE_S / (burst_ns * 1e-9)  # one or more per burst
    err = laser_motion_errors_m(samples, stream)
    assert np.all(err < MISPAIRED_ERROR_M), np.sort(err)[-10:]
