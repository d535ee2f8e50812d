"""The keyframe chain has one owner, the front end: a job the worker has no room for is handed
back and the chain goes on from the last one taken; a freeze starts a new chain with no
restart on the worker's side; the front end reads the current estimate's wheel parameters
itself when it takes a keyframe; and scans on alternating angle grids keep the chain."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sim_feed import laser_motion_errors_m

from odom_laser_calib.matching.scan import LaserScanData
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.pipeline.frontend import Frontend
from odom_laser_calib.pipeline.keyframes import Decision
from odom_laser_calib.pipeline.losses import explain_losses
from odom_laser_calib.sim.config import SimConfig
from odom_laser_calib.sim.stream import OdomEvent, ScanEvent, generate

DRIVE_S = 20.0
#: Every this many keyframes the (stand-in) queue is full.
REFUSE_EVERY = 4
#: With the wheel radii doubled the predicted motion doubles, and so does the keyframe rate,
#: within this fraction (thresholds are crossed between scans).
RATE_TOLERANCE = 0.2
#: Scan k keeps the beams ``first::step`` of GRIDS[k % 3] (first, step) of the simulated
#: 360 at 1°: the even ones, the odd ones (1° later), all: the start angle changes, then all
#: three of beam count, start angle and increment, then count and increment.
GRIDS = ((0, 2), (1, 2), (0, 1))
#: Median distance of those samples' laser motions from the true ones [m] (measured 2.3 mm;
#: 1.9 mm with every scan on the full grid).
GRIDS_MOTION_TOL_M = 0.004


@pytest.fixture(scope='module')
def stream():
    return generate(DRIVE_S, SimConfig(seed=3))


def _configs(stream):
    return build_configs({'odometry.nominal_wheel_radius': stream.nominal['wheel_radius'],
                          'odometry.nominal_wheel_base': stream.nominal['wheel_base']})


def _feed_frontend(frontend: Frontend, stream, on_jobs=None) -> list:
    jobs = []
    for ev in stream:
        if isinstance(ev, OdomEvent):
            new = frontend.add_pose(ev.stamp_ns, ev.pose)
        elif isinstance(ev, ScanEvent):
            new = frontend.add_scan(ev.scan)
        else:
            continue
        jobs += new if on_jobs is None else on_jobs(new)
    return jobs


def test_a_job_taken_back_leaves_the_chain_at_the_last_one_taken(stream):
    configs = _configs(stream)
    frontend = Frontend(configs['odometry'], configs['keyframes'], configs['input'])
    taken_back = []

    def take(batch):
        kept = []
        for job in batch:
            if job.decision is Decision.KEYFRAME and len(kept) == 0 and \
                    len(taken_back) < 3 and job.scan.stamp_ns % 3 == 0:
                frontend.take_back(job)
                taken_back.append(job)
                break
            kept.append(job)
        return kept

    kept = _feed_frontend(frontend, stream, take)
    assert len(taken_back) == 3
    stamps = [job.scan.stamp_ns for job in kept]
    for job in kept:
        if job.decision is Decision.KEYFRAME:  # every interval starts at a keyframe taken
            assert job.reference_stamp_ns in stamps[:stamps.index(job.scan.stamp_ns)]
    for dropped in taken_back:
        later = [j for j in kept if j.scan.stamp_ns > dropped.scan.stamp_ns][0]
        assert later.reference_stamp_ns == dropped.reference_stamp_ns


def test_a_full_queue_loses_only_the_dropped_intervals(stream):
    """Every REFUSE_EVERY-th keyframe is refused by the queue: the chain goes on from the
    last one taken, so no interval is paired wrongly and every other keyframe makes a
    sample."""
    calibrator = Calibrator(_configs(stream), threaded=True)
    offered = []

    def submit(job):  # the worker's queue, processed at once; full now and then
        offered.append(job)
        if len(offered) % REFUSE_EVERY == 0:
            return False
        calibrator.worker.process(job)
        return True

    calibrator.worker.submit = submit
    counts, samples = _feed_and_stop(calibrator, stream)
    refused = len(offered) // REFUSE_EVERY
    assert counts['keyframe_queue_full'] == refused > 0
    assert counts.get('interval_chain_mismatch', 0) == 0
    # One sample per keyframe taken, but the first.
    assert len(samples) == counts['samples_collected'] == len(offered) - refused - 1
    refused_stamps = {j.scan.stamp_ns for k, j in enumerate(offered, 1) if k % REFUSE_EVERY == 0}
    assert not refused_stamps & {s.start_ns for s in samples}


def test_a_freeze_starts_a_new_chain_and_no_interval_spans_it(stream):
    calibrator = Calibrator(_configs(stream))
    events = list(stream)
    third = len(events) // 3
    try:
        _feed_calibrator(calibrator, events[:third])
        calibrator.freeze(True)
        _feed_calibrator(calibrator, events[third:2 * third])
        frozen = [ev.scan.stamp_ns for ev in events[third:2 * third] if isinstance(ev, ScanEvent)]
        frozen_ns = (frozen[0], frozen[-1])
        calibrator.freeze(False)
        _feed_calibrator(calibrator, events[2 * third:])
        counts = calibrator.all_counts()
        samples = calibrator.samples(wait=False)
    finally:
        calibrator.stop()
    assert counts.get('interval_chain_mismatch', 0) == 0
    before = [s for s in samples if s.start_ns < frozen_ns[0]]
    after = [s for s in samples if s.start_ns > frozen_ns[1]]
    assert before and after and len(before) + len(after) == len(samples)
    ends = [s.start_ns + int(s.duration_s * 1e9) for s in before]
    assert max(ends) < frozen_ns[1]


def test_the_front_end_takes_keyframes_with_the_estimate_it_is_told(stream):
    """Keyframes are spaced by the motion under the wheels the owner keeps the front end at
    (``estimate_wheels``): doubled radii, twice the motion, twice the keyframes."""
    configs = _configs(stream)
    odo = configs['odometry']
    plain = _feed_frontend(Frontend(odo, configs['keyframes'], configs['input']), stream)
    doubled = Frontend(odo, configs['keyframes'], configs['input'])
    doubled.estimate_wheels = (2.0 * odo.nominal_wheel_radius_m, 2.0 * odo.nominal_wheel_radius_m,
                               odo.nominal_wheel_base_m)
    fast = _feed_frontend(doubled, stream)
    assert len(fast) / len(plain) == pytest.approx(2.0, rel=RATE_TOLERANCE)


def _feed_calibrator(calibrator: Calibrator, events) -> None:
    for ev in events:
        if isinstance(ev, OdomEvent):
            calibrator.add_odometry_pose(ev.stamp_ns, ev.pose)
        elif isinstance(ev, ScanEvent):
            calibrator.add_scan(ev.scan)


def _feed_and_stop(calibrator: Calibrator, events) -> tuple[dict, list]:
    """Feed ``events``, then the counts and the samples; the worker stopped either way."""
    try:
        _feed_calibrator(calibrator, events)
        return calibrator.all_counts(), calibrator.samples(wait=False)
    finally:
        calibrator.stop()


def _on_grid(scan: LaserScanData, k: int) -> LaserScanData:
    """``scan`` with only the beams ``first::step`` of ``GRIDS[k % 3]``, stamped at the first
    one kept (each beam keeps its angle and its time)."""
    first, step = GRIDS[k % len(GRIDS)]
    return dataclasses.replace(
        scan, stamp_ns=scan.stamp_ns + int(round(first * scan.time_increment_s * 1e9)),
        angle_min_rad=scan.angle_min_rad + first * scan.angle_increment_rad,
        angle_increment_rad=step * scan.angle_increment_rad,
        time_increment_s=step * scan.time_increment_s, ranges_m=scan.ranges_m[first::step])


def test_scans_on_alternating_grids_make_a_sample_per_keyframe(stream):
    events, beams = [], []
    for ev in stream:
        if isinstance(ev, ScanEvent):
            ev = dataclasses.replace(ev, scan=_on_grid(ev.scan, len(beams)))
            beams.append(ev.scan.n_beams)
        events.append(ev)
    calibrator = Calibrator(_configs(stream))
    jobs, process = [], calibrator.worker.process

    def process_and_keep(job):
        jobs.append(job)
        return process(job)

    calibrator.worker.process = process_and_keep
    counts, samples = _feed_and_stop(calibrator, events)
    keyframes = sum(job.decision is Decision.KEYFRAME for job in jobs)
    assert [job.decision for job in jobs].count(Decision.FIRST) == 1
    assert len(samples) == counts['samples_collected'] == keyframes > 20
    assert counts['scan_grid_changed'] == len(beams) - 1
    assert counts['scan_beam_count_changed'] == sum(a != b for a, b in zip(beams, beams[1:]))
    assert explain_losses(counts, scans_received=len(beams)).sentences == ()
    assert np.median(laser_motion_errors_m(samples, stream)) <= GRIDS_MOTION_TOL_M
