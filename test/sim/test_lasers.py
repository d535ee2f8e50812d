"""Several lasers on the simulated robot (SimConfig.extra_lasers, with_lasers): each at its own
rate with its own beams, frame, topic and noise; one laser exactly as before; bags per topic.

Ranges are checked against the test-owned ray-caster of ``synthetic_scans`` from each laser's
true pose, composed here from the true base trajectory.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import replace

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from synthetic_scans import raycast as reference_raycast

from odom_laser_calib.cli.main import main
from odom_laser_calib.io.bag_truth import read_laser_truths, read_truth
from odom_laser_calib.sim import (
    JointEvent,
    OdomEvent,
    ScanEvent,
    SimConfig,
    SimLaser,
    generate,
    iter_events,
    with_lasers,
)
from odom_laser_calib.sim.bag import write_sim_bag
from odom_laser_calib.sim.config import REAR_LASER, TOP_LASER

DRIVE_S = 30.0
#: sha256 (first 16 hex digits) of every event of a 30 s drive, seed 5, one laser, from the
#: code before extra lasers (main at 091b213, the same function): it must not change.
ONE_LASER_STREAM_SHA = '081553f19b93ea37'
#: Noisy minus true range over the finite returns: std within this ratio of the 1 cm noise ...
NOISE_STD_RATIO_TOL = 0.1
#: ... and no return farther from the truth than this many noise sigmas.
MAX_RESIDUAL_SIGMAS = 6.0
#: Sweeps checked per laser against the reference ray-caster.
CHECKED_SWEEPS = 25


def stream_sha(events) -> str:
    """A digest of every event's kind, stamps and content (the scans' ranges bit for bit)."""
    digest = hashlib.sha256()
    for e in events:
        digest.update(type(e).__name__.encode())
        digest.update(np.array([e.stamp_ns, e.available_ns], dtype=np.int64).tobytes())
        if isinstance(e, ScanEvent):
            s = e.scan
            digest.update(np.ascontiguousarray(s.ranges_m).tobytes() + s.frame_id.encode())
            digest.update(np.array([s.angle_min_rad, s.angle_increment_rad, s.time_increment_s,
                                    s.scan_time_s, s.range_min_m, s.range_max_m]).tobytes())
        elif isinstance(e, OdomEvent):
            digest.update(np.array(e.pose + e.twist).tobytes())
        else:
            digest.update(np.array(e.positions_rad + e.velocities_rad_s).tobytes())
    return digest.hexdigest()[:16]


@pytest.fixture(scope='module')
def one():
    return generate(DRIVE_S, SimConfig(seed=5))


@pytest.fixture(scope='module')
def three():
    return generate(DRIVE_S, with_lasers(SimConfig(seed=5), 3))


def _scans(stream, topic: str) -> list[ScanEvent]:
    return [e for e in stream.of_type(ScanEvent) if e.topic == topic]


def test_one_laser_gives_the_stream_of_before(one):
    assert stream_sha(one) == ONE_LASER_STREAM_SHA
    assert {e.topic for e in one.of_type(ScanEvent)} == {'/scan'}


def test_more_lasers_change_no_other_event(one, three):
    """Each laser draws from its own generator: the odometry and the main laser's scans are
    those of the one-laser robot, bit for bit."""
    assert stream_sha(e for e in three if not isinstance(e, ScanEvent) or e.topic == '/scan') \
        == ONE_LASER_STREAM_SHA
    two = generate(DRIVE_S, with_lasers(SimConfig(seed=5), 2))
    rear_2, rear_3 = _scans(two, '/scan_rear'), _scans(three, '/scan_rear')
    assert stream_sha(rear_2) == stream_sha(rear_3) and len(rear_3) > 0


def test_each_laser_sweeps_at_its_rate_with_its_beams_frame_and_start(three):
    start_ns = three.start_ns
    for i, (frame, truth) in enumerate(three.config.laser_truths().items()):
        c = three.config.laser_config(i)
        scans = _scans(three, truth['topic'])
        first_ns = start_ns + round(c.scan_start_offset_s * 1e9) + c.scan_stamp_offset_ns
        stamps = np.array([e.stamp_ns for e in scans])
        assert stamps[0] == first_ns, frame
        assert np.all(np.diff(stamps) == round(1e9 / c.scan_rate_hz)), frame
        # Every sweep whose last beam fired within the drive.
        sweep_ns = round((c.scan_beams - 1) * c.time_increment_s * 1e9)
        assert len(scans) == (three.end_ns - sweep_ns - first_ns) // round(1e9 / c.scan_rate_hz) + 1
        s = scans[0].scan
        assert (s.frame_id, s.n_beams) == (frame, c.scan_beams)
        assert s.scan_time_s == pytest.approx(1.0 / c.scan_rate_hz)
        assert s.angle_increment_rad * (s.n_beams if c.full_circle else s.n_beams - 1) == \
            pytest.approx(c.scan_fov_rad)
    rear, top = (three.config.laser_config(i) for i in (1, 2))
    assert (rear.scan_rate_hz, rear.scan_beams, rear.scan_fov_rad) == (15.0, 811, math.radians(270))
    assert (top.scan_rate_hz, top.scan_beams, top.full_circle) == (12.0, 720, True)
    # The whole stream in availability order, as iter_events gives it.
    available = [e.available_ns for e in three]
    assert available == sorted(available)


def test_each_laser_measures_the_walls_from_its_true_pose(three):
    """Beam k of a sweep fires at stamp − stamp offset + k · time_increment from base ⊕ the
    laser's true pose (the truth document's), along its yaw + angle_min + k · increment."""
    base_of = three.trajectory.pose_at
    for frame, truth in three.config.laser_truths().items():
        scans = _scans(three, truth['topic'])[::3][:CHECKED_SWEEPS]
        residuals = []
        for event in scans:
            s = event.scan
            k = np.arange(s.n_beams)
            base = base_of(event.stamp_ns - event.stamp_offset_ns
                           + np.rint(k * s.time_increment_s * 1e9).astype(np.int64))
            c, sn = np.cos(base[:, 2]), np.sin(base[:, 2])
            origin = np.column_stack([
                base[:, 0] + c * truth['laser_x'] - sn * truth['laser_y'],
                base[:, 1] + sn * truth['laser_x'] + c * truth['laser_y']])
            direction = base[:, 2] + truth['laser_yaw'] + s.angle_min_rad + k * s.angle_increment_rad
            expected = reference_raycast(three.world, origin, direction)
            returned = np.isfinite(s.ranges_m) & (s.ranges_m > 0.0)
            assert np.all(expected[returned] <= s.range_max_m), frame
            residuals.append(s.ranges_m[returned] - expected[returned])
        r = np.concatenate(residuals)
        sigma = three.config.range_noise_std_m
        assert r.size > CHECKED_SWEEPS * 100, frame
        assert abs(r.std() / sigma - 1.0) < NOISE_STD_RATIO_TOL, frame
        assert np.abs(r).max() < MAX_RESIDUAL_SIGMAS * sigma, frame


def test_each_laser_draws_its_own_noise():
    """A twin of the main laser (same pose and timing, another frame): the same true ranges,
    independent noise (the difference has sqrt(2) times the noise) and dropouts."""
    main_laser = SimConfig()
    twin = SimLaser(frame_id='laser_twin', topic='/scan_twin', x_m=main_laser.laser_x_m,
                    y_m=main_laser.laser_y_m, yaw_rad=main_laser.laser_yaw_rad,
                    rate_hz=main_laser.scan_rate_hz, beams=main_laser.scan_beams,
                    fov_rad=main_laser.scan_fov_rad,
                    start_offset_s=main_laser.scan_start_offset_s)
    stream = generate(5.0, main_laser.replace(extra_lasers=(twin,)))
    a, b = (np.concatenate([e.scan.ranges_m for e in _scans(stream, t)])
            for t in ('/scan', '/scan_twin'))
    both = np.isfinite(a) & np.isfinite(b) & (a > 0.0) & (b > 0.0)
    diff_std = (a[both] - b[both]).std()
    assert abs(diff_std / (math.sqrt(2.0) * main_laser.range_noise_std_m) - 1.0) < \
        NOISE_STD_RATIO_TOL
    assert not np.array_equal(np.isnan(a), np.isnan(b))


def test_a_config_refuses_lasers_that_clash_or_are_invalid():
    with pytest.raises(ValueError, match=r"frame_id 'laser' is another laser's"):
        SimConfig(extra_lasers=(replace(REAR_LASER, frame_id='laser'),))
    with pytest.raises(ValueError, match=r"topic '/scan_rear' is another laser's"):
        SimConfig(extra_lasers=(REAR_LASER, replace(TOP_LASER, topic='/scan_rear')))
    with pytest.raises(ValueError, match=r"extra_lasers\[0\] \('laser_top'\).*scan_rate_hz"):
        SimConfig(extra_lasers=(replace(TOP_LASER, rate_hz=0.0),))
    with pytest.raises(ValueError, match='absolute topic'):
        replace(TOP_LASER, topic='scan_top')
    with pytest.raises(ValueError, match='1 to 3 lasers'):
        with_lasers(SimConfig(), 4)
    assert with_lasers(SimConfig(), 1) == SimConfig()


def _bag_messages(path) -> dict[str, list]:
    out: dict[str, list] = {}
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


@pytest.mark.parametrize('fmt', ['sqlite3', 'ros1'])
def test_the_bag_has_every_laser_on_its_topic_and_their_truth(three, tmp_path, fmt):
    path = tmp_path / ('drive.bag' if fmt == 'ros1' else 'drive')
    info = write_sim_bag(path, three, fmt=fmt)
    expected = {'/odom': len(three.of_type(OdomEvent)),
                '/joint_states': len(three.of_type(JointEvent)),
                **{t: len(_scans(three, t)) for t in ('/scan', '/scan_rear', '/scan_top')}}
    assert info.counts == expected
    messages = _bag_messages(path)
    assert {t: len(m) for t, m in messages.items()} == expected
    for frame, truth in three.config.laser_truths().items():
        scans = messages[truth['topic']]
        assert {m.header.frame_id for m in scans} == {frame}
        first = _scans(three, truth['topic'])[0]
        assert np.array_equal(scans[0].ranges, first.scan.ranges_m.astype(np.float32),
                              equal_nan=True)
    assert read_truth(path) == three.config.truth()
    lasers = read_laser_truths(path)
    assert lasers == three.config.laser_truths()
    assert list(lasers) == ['laser', 'laser_rear', 'laser_top']


def test_a_one_laser_bag_records_no_lasers(one, tmp_path):
    write_sim_bag(tmp_path / 'one', one)
    assert read_truth(tmp_path / 'one') == one.config.truth()
    assert read_laser_truths(tmp_path / 'one') is None


def test_simulate_bag_records_the_lasers_asked_for(tmp_path, capsys):
    path = tmp_path / 'two'
    assert main(['simulate-bag', str(path), '--duration', '2', '--lasers', '2']) == 0
    out = capsys.readouterr().out
    assert '/scan_rear 29' in out and 'laser_rear on /scan_rear' in out
    assert list(read_laser_truths(path)) == ['laser', 'laser_rear']
    # The lazily iterated events are those of generate.
    config = with_lasers(SimConfig(), 2)
    assert stream_sha(iter_events(2.0, config)) == stream_sha(generate(2.0, config))
