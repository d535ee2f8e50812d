"""Slow odometry (issue 16): the wheel speeds change between messages, so the wheel angles
follow a cubic spline through them, long intervals are cut into sub-steps along it,
keyframes wait for a scan near a message, a gap is judged against the stream's own period,
and odometry too slow to deskew with is refused with its cause.

Checked against the simulator's truth over the rate matrix (odometry at 2, 5, 10 and 50 Hz,
scans at 5, 10 and 40 Hz), stage by stage (the wheel travel of each keyframe interval, the
laser motion it predicts with the true parameters, the deskew; front end only, so long drives
are cheap) and end to end (every parameter within 3σ). With linear interpolation and one arc
per odometry interval, 5 Hz odometry gave radii +5σ off after 300 s; its stage errors here,
with 40 Hz scans: wheel travel −0.28 mm along the travel per interval (RMS 1.2 mm), model
error 1.1 mm and 0.14° RMS; with 5 Hz scans the deskew 1.2 mm RMS. The end-to-end runs here
are too short to show that bias (it took 300 s); the stage errors show it at once.
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from sim_feed import feed, z_scores

from odom_laser_calib.config import OdometryConfig
from odom_laser_calib.core import se2
from odom_laser_calib.core.odometry import arc_motion, compose_segments, integrate_path
from odom_laser_calib.errors import TooFewSamplesError
from odom_laser_calib.session.bag import bag_configs
from odom_laser_calib.matching.scan import LaserScanData, interpolate_poses
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.pipeline.frontend import Frontend
from odom_laser_calib.pipeline.keyframes import Decision
from odom_laser_calib.pipeline.odom_buffer import (
    OdometryGapError,
    WheelOdometryBuffer,
    path_steps,
    sub_path,
)
from odom_laser_calib.sim import OdomEvent, ScanEvent, SimConfig, generate
from odom_laser_calib.sim.robot import encoder_gain
from odom_laser_calib.sim.stream import laser_poses

MS = 1_000_000
T0 = 1_700_000_000_000_000_000
SEED = 3
#: One drive per odometry rate, shared by the stage and the end-to-end tests [s].
DRIVE_S = 120.0
#: A cheaper scanner than the default (ray casting dominates the simulation); its 40 Hz
#: sweeps, every 4th or 8th, are also the 10 Hz and 5 Hz scans of the end-to-end tests.
BEAMS = 180
SCAN_HZ = 40.0
#: Beams of the stand-in scans of the stage tests (only their stamps and timing count).
STAGE_BEAMS = 16
ODOM_RATES_HZ = (5.0, 10.0, 50.0)
SCAN_RATES_HZ = (5.0, 10.0, 40.0)

#: The end-to-end runs re-estimate once the samples grew by half (the estimates steer the
#: keyframes and the deskew; the bag's 10 % would cost twice the time).
UPDATE_MIN_GROWTH = 0.5
#: Every parameter within this many reported σ of the truth.
SIGMA_TOL = 3.0
#: The wheel travel of a keyframe interval (r · Δφ of each wheel) against the true
#: encoders': along the travel, its mean within this (plus 3 standard errors) [m] ...
WHEEL_BIAS_M = 2.0e-5
#: ... and its RMS below this [m].
WHEEL_RMS_M = 1.5e-4
#: The laser motion the interval's wheel steps predict with the true parameters against the
#: true laser motion (no slip): RMS of x and y below this [m] ...
MODEL_RMS_M = 1.5e-4
#: ... and of θ below this [rad] (0.02°).
MODEL_RMS_RAD = math.radians(0.02)
#: The deskew, with the true parameters: the laser's pose at mid-sweep, relative to its
#: first beam, against the truth; along the travel, its mean within this (plus 3 standard
#: errors) [m] ...
DESKEW_BIAS_M = 2.0e-5
#: ... its RMS below this [m] ...
DESKEW_RMS_M = 4.0e-4
#: ... and the RMS of its heading at the end of the sweep below this [rad] (0.05°).
DESKEW_RMS_RAD = math.radians(0.05)
#: At most this fraction of the scans may be lost before the keyframes (the first ones,
#: while the buffer fills and the periods are learnt).
MAX_LOST_SCAN_FRACTION = 0.01


# -- the spline, the sub-steps, the gaps --------------------------------------------------
def _buffer(times_ms, wheels, **kwargs) -> WheelOdometryBuffer:
    buffer = WheelOdometryBuffer(max_gap_s=0.25, buffer_s=60.0, **kwargs)
    for t, (left, right) in zip(times_ms, wheels):
        assert buffer.append(T0 + int(round(t * MS)), left, right).accepted
    return buffer


def _jittered_ms(rate_hz: float, n: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    return np.arange(n) * 1e3 / rate_hz + rng.uniform(-10.0, 10.0, n)


def test_the_spline_is_exact_for_constant_wheel_accelerations():
    """Linear interpolation of 5 Hz odometry is off by up to a·h²/8 (here 2.5 mrad)."""
    t_ms = _jittered_ms(5.0, 30)
    t_s = t_ms * 1e-3
    angles = np.column_stack([1.0 * t_s ** 2 + 2.0 * t_s, -0.5 * t_s ** 2])
    buffer = _buffer(t_ms, angles)
    query_s = np.linspace(t_s[8], t_s[-8], 97)
    got = np.array([buffer.at(T0 + int(round(q * 1e9))) for q in query_s])
    assert np.allclose(got, np.column_stack([query_s ** 2 + 2.0 * query_s, -0.5 * query_s ** 2]),
                       atol=1e-6)


def test_a_standing_wheel_does_not_roll_back_before_it_starts():
    t_ms = np.arange(20) * 200.0
    left = np.where(t_ms < 2000.0, 0.0, ((t_ms - 2000.0) * 1e-3) ** 2)
    buffer = _buffer(t_ms, np.column_stack([left, 0.3 * left]))
    standing = [buffer.at(T0 + int(t * MS)) for t in np.linspace(0.0, 2000.0, 41)]
    assert np.all(np.array(standing) == 0.0)


def test_long_intervals_are_cut_into_sub_steps_that_keep_the_message_increments():
    t_ms = _jittered_ms(5.0, 30)
    rng = np.random.default_rng(1)
    angles = np.cumsum(rng.uniform(0.0, 2.0, (30, 2)), axis=0)
    buffer = _buffer(t_ms, angles, max_substep_s=0.02)
    start, end = T0 + int(t_ms[10] * MS) + 37 * MS, T0 + int(t_ms[20] * MS)
    steps = buffer.steps(start, end)
    assert steps[:, 2].max() <= 0.02 + 1e-9
    assert steps[:, 2].sum() == pytest.approx((end - start) * 1e-9)
    assert steps[:, :2].sum(axis=0) == pytest.approx(np.subtract(buffer.at(end), buffer.at(start)))
    assert steps.shape[0] >= (end - start) / (20 * MS)  # not one per 200 ms message interval


def test_a_steady_slow_stream_has_no_gaps_but_a_lost_message_is_one():
    t_ms = _jittered_ms(4.0, 40)  # 250 ms ± 10 ms: beyond odometry.max_gap 0.25 s at times
    angles = np.column_stack([t_ms * 1e-3, t_ms * 2e-3])
    steady = _buffer(t_ms, angles)
    assert steady.steps(T0 + int(t_ms[5] * MS), T0 + int(t_ms[-5] * MS)).shape[0] > 0
    lost = _buffer(np.delete(t_ms, 20), np.delete(angles, 20, axis=0))
    with pytest.raises(OdometryGapError, match=r'max_gap_periods 1.5 × the median period 0\.2'):
        lost.steps(T0 + int(t_ms[15] * MS), T0 + int(t_ms[25] * MS))


# -- shared drives --------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def _drive(odom_hz: float):
    """The drive with odometry at ``odom_hz`` and 40 Hz scans (one per odometry rate)."""
    return generate(DRIVE_S, SimConfig(seed=SEED, odom_rate_hz=odom_hz, scan_rate_hz=SCAN_HZ,
                                       scan_beams=BEAMS))


class Truth:
    """The simulator's true encoder angles (slip included, not quantised) and laser poses."""

    def __init__(self, stream) -> None:
        c, traj = stream.config, stream.trajectory
        ds, dth = traj.steps[:, 0], traj.steps[:, 1]
        half_b = 0.5 * c.true_wheel_base_m
        ground = np.column_stack([(ds - half_b * dth) / c.true_wheel_radius_left_m,
                                  (ds + half_b * dth) / c.true_wheel_radius_right_m])
        step_ns = int(traj.times_ns[1] - traj.times_ns[0])
        gain = encoder_gain(traj.times_ns[:-1] + step_ns // 2, list(stream.slip_episodes))
        self._encoder = np.vstack([np.zeros((1, 2)), np.cumsum(ground * gain, axis=0)])
        self._rel_s = (traj.times_ns - traj.times_ns[0]) * 1e-9
        self.stream = stream
        self.params = np.array([c.true_wheel_radius_left_m, c.true_wheel_radius_right_m,
                                c.true_wheel_base_m, *c.laser_pose])

    def wheels(self, t_ns) -> np.ndarray:
        rel = (np.asarray(t_ns, dtype=np.int64) - self.stream.trajectory.times_ns[0]) * 1e-9
        return np.stack([np.interp(rel, self._rel_s, self._encoder[:, k]) for k in (0, 1)], -1)

    def laser_pose(self, t_ns) -> np.ndarray:
        return laser_poses(self.stream.trajectory.pose_at(t_ns), self.stream.config)

    def slipping(self, start_ns: int, end_ns: int) -> bool:
        return any(ep.start_ns < end_ns and ep.end_ns > start_ns
                   for ep in self.stream.slip_episodes)


@functools.lru_cache(maxsize=None)
def _truth(odom_hz: float) -> Truth:
    return Truth(_drive(odom_hz))


def _stand_in_scan(stamp_ns: int, scan_hz: float) -> LaserScanData:
    """A 360° sweep of STAGE_BEAMS at ``scan_hz`` (its beams spread over the period)."""
    return LaserScanData(stamp_ns=stamp_ns, angle_min_rad=-math.pi,
                         angle_increment_rad=2.0 * math.pi / STAGE_BEAMS,
                         time_increment_s=1.0 / (scan_hz * STAGE_BEAMS), scan_time_s=1.0 / scan_hz,
                         range_min_m=0.05, range_max_m=12.0, ranges_m=np.full(STAGE_BEAMS, 3.0))


def _stage_jobs(odom_hz: float, scan_hz: float):
    """The front end's keyframe jobs for the drive's odometry and stand-in scans at
    ``scan_hz`` (each released when its last beam fired), and the front end."""
    stream = _drive(odom_hz)
    c = stream.config
    configs = bag_configs(build_configs({}))
    frontend = Frontend(configs['odometry'], configs['keyframes'], configs['input'],
                        margin_s=configs['time_offset'].max_s)
    first = stream.start_ns + int(round(c.scan_start_offset_s * 1e9))
    period_ns = int(round(1e9 / scan_hz))
    sweep_ns = int(round((STAGE_BEAMS - 1) / (scan_hz * STAGE_BEAMS) * 1e9))
    scans = [(t + sweep_ns, 1, t) for t in range(first, stream.end_ns - sweep_ns, period_ns)]
    odometry = [(ev.stamp_ns, 0, ev) for ev in stream.of_type(OdomEvent)]
    jobs = []
    for _, kind, item in sorted(scans + odometry, key=lambda e: e[:2]):
        jobs += (frontend.add_pose(item.stamp_ns, item.pose) if kind == 0
                 else frontend.add_scan(_stand_in_scan(item, scan_hz)))
    return jobs, frontend, len(scans)


def _predicted_laser_motion(steps: np.ndarray, params: np.ndarray) -> np.ndarray:
    robot = compose_segments(arc_motion(steps[:, 0], steps[:, 1], radius_left_m=params[0],
                                        radius_right_m=params[1], wheel_base_m=params[2]),
                             np.array([0, steps.shape[0]]))[0]
    return se2.conjugate(params[3:6], robot)


def _interval_errors(jobs, truth: Truth) -> tuple[np.ndarray, np.ndarray]:
    """Per keyframe interval: the wheel travel error along the travel (2,) [m], and (where
    no wheel slips) the model error of the predicted laser motion (3,) [m, m, rad]."""
    travel, model = [], []
    radii = truth.params[:2]
    for job in jobs:
        if job.decision is not Decision.KEYFRAME:
            continue
        start, end = job.reference_stamp_ns, job.scan.stamp_ns
        true_rad = truth.wheels(end) - truth.wheels(start)
        travel.append((job.steps[:, :2].sum(axis=0) - true_rad) * radii * np.sign(true_rad))
        if not truth.slipping(start, end):
            error = _predicted_laser_motion(job.steps, truth.params) - \
                se2.between(truth.laser_pose(start), truth.laser_pose(end))
            model.append([error[0], error[1], se2.wrap_angle(error[2])])
    return np.array(travel), np.array(model)


def _deskew_errors(jobs, truth: Truth) -> np.ndarray:
    """Per keyframe scan (no slip): the deskew's laser pose at mid-sweep relative to the
    first beam, its error along the travel [m], and its heading error at the end [rad]."""
    out = []
    params = truth.params
    for job in jobs:
        start = job.scan.stamp_ns
        end = start + int(round((job.scan.n_beams - 1) * job.scan.time_increment_s * 1e9))
        if truth.slipping(start, end):
            continue
        times, wheels = sub_path(job.odometry_times_ns, job.odometry_wheels_rad, start, end)
        robot = integrate_path(path_steps(times, wheels), radius_left_m=params[0],
                               radius_right_m=params[1], wheel_base_m=params[2])
        sensor = se2.compose(robot, np.broadcast_to(params[3:6], robot.shape))
        at = np.array([(start + end) // 2, end])
        got = se2.between(sensor[0], interpolate_poses(times, sensor, at))
        true = se2.between(truth.laser_pose(np.array([start]))[0], truth.laser_pose(at))
        along = np.sign(true[0, 0]) or 1.0
        out.append([(got[0, 0] - true[0, 0]) * along, se2.wrap_angle(got[1, 2] - true[1, 2])])
    return np.array(out)


def _assert_unbiased(errors: np.ndarray, tolerance: float, what: str) -> None:
    """Each column's mean within ``tolerance`` plus 3 standard errors of 0."""
    mean = errors.mean(axis=0)
    se = errors.std(axis=0) / math.sqrt(errors.shape[0])
    assert np.all(np.abs(mean) <= tolerance + 3.0 * se), f'{what}: mean {mean} ± {se}'


def _rms(errors: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(errors ** 2, axis=0))


# -- stage by stage -------------------------------------------------------------------------
@pytest.mark.parametrize('scan_hz', SCAN_RATES_HZ)
@pytest.mark.parametrize('odom_hz', ODOM_RATES_HZ)
def test_stage_errors_against_the_truth(odom_hz, scan_hz):
    jobs, frontend, n_scans = _stage_jobs(odom_hz, scan_hz)
    truth = _truth(odom_hz)
    lost = sum(v for k, v in frontend.counts.items() if k.startswith('scan_'))
    assert lost <= MAX_LOST_SCAN_FRACTION * n_scans, dict(frontend.counts)
    travel, model = _interval_errors(jobs, truth)
    assert travel.shape[0] >= DRIVE_S  # about a keyframe interval per second, or more
    _assert_unbiased(travel, WHEEL_BIAS_M, 'wheel travel along the travel')
    assert np.all(_rms(travel) < WHEEL_RMS_M), _rms(travel)
    rms = _rms(model)
    assert np.all(rms[:2] < MODEL_RMS_M) and rms[2] < MODEL_RMS_RAD, rms
    deskew = _deskew_errors(jobs, truth)
    _assert_unbiased(deskew[:, :1], DESKEW_BIAS_M, 'deskew along the travel')
    rms = _rms(deskew)
    assert rms[0] < DESKEW_RMS_M and rms[1] < DESKEW_RMS_RAD, rms


@pytest.mark.parametrize('scan_hz', SCAN_RATES_HZ)
def test_keyframes_of_slow_odometry_end_near_its_messages(scan_hz):
    """With 5 Hz odometry an interval ends at the scan nearest a message (within half a
    scan period), where the wheel angles are read rather than interpolated."""
    jobs, _, _ = _stage_jobs(5.0, scan_hz)
    messages = np.array([ev.stamp_ns for ev in _drive(5.0).of_type(OdomEvent)])
    stamps = np.array([j.scan.stamp_ns for j in jobs if j.decision is Decision.KEYFRAME])
    i = np.clip(np.searchsorted(messages, stamps), 1, messages.size - 1)
    distance_ns = np.minimum(np.abs(messages[i] - stamps), np.abs(messages[i - 1] - stamps))
    assert np.mean(distance_ns <= 0.5e9 / scan_hz + 1) >= 0.98


# -- end to end -----------------------------------------------------------------------------
def _every_nth_scan(stream, n: int):
    """The drive with only every n-th of its 40 Hz sweeps (a slower laser, 25 ms sweeps)."""
    scans = 0
    for ev in stream:
        if isinstance(ev, ScanEvent):
            scans += 1
            if (scans - 1) % n:
                continue
        yield ev


@pytest.mark.parametrize('scan_hz', SCAN_RATES_HZ)
@pytest.mark.parametrize('odom_hz', ODOM_RATES_HZ)
def test_every_parameter_within_three_sigma(odom_hz, scan_hz):
    stream = _drive(odom_hz)
    calibrator = Calibrator(bag_configs(build_configs({}), update_min_growth=UPDATE_MIN_GROWTH))
    feed(calibrator, _every_nth_scan(stream, int(round(SCAN_HZ / scan_hz))))
    z = z_scores(calibrator.estimate(), stream)
    assert np.all(np.abs(z) < SIGMA_TOL), z.round(2)


@pytest.mark.parametrize('scan_hz', SCAN_RATES_HZ)
def test_too_slow_odometry_is_refused_with_its_cause(scan_hz):
    """2 Hz odometry: its steady period is no gap, but it is slower than
    odometry.max_period, so every scan is dropped as 'scan_odometry_too_slow' with a warning
    that says what to do (over 300 s the radii came out −1.8σ on average, 3 of 12 runs beyond
    3σ)."""
    assert OdometryConfig().max_period_s < 0.5
    stream = generate(60.0, SimConfig(seed=SEED, odom_rate_hz=2.0, scan_rate_hz=scan_hz,
                                      scan_beams=STAGE_BEAMS))
    logs: list[str] = []
    calibrator = Calibrator(bag_configs(build_configs({})), log=lambda _, m: logs.append(m))
    feed(calibrator, stream)
    counts = calibrator.all_counts()
    n_scans = len(stream.of_type(ScanEvent))
    assert counts['scan_odometry_too_slow'] >= 0.95 * n_scans, counts
    assert not any(k.endswith('odometry_gap') for k in counts), counts
    assert any('odometry.max_period' in m and 'Publish odometry at 4 Hz' in m for m in logs), logs
    with pytest.raises(TooFewSamplesError):
        calibrator.estimate()
