"""Scan preprocessing, per-beam times and deskew, against ray-cast ground truth."""
from __future__ import annotations

import numpy as np
import pytest
from synthetic_scans import (
    SCANNER_270,
    SCANNER_360,
    Scanner,
    make_scan,
    pose_along_twist,
    room_world,
)

from odom_laser_calib.config import ScanConfig
from odom_laser_calib.core import se2
from odom_laser_calib.errors import DeskewError
from odom_laser_calib.matching.scan import (
    REJECTION_REASONS,
    LaserScanData,
    beam_times_ns,
    deskew,
    interpolate_poses,
    preprocess,
    scan_problem,
)

#: Deskewed points of a noise-free sweep must lie on the walls to this [m].
DESKEW_ON_WALL_TOL_M = 1e-6
#: Without deskew, a 1 rad/s sweep of 100 ms puts some points at least this far off [m].
SKEW_MIN_OFF_WALL_M = 0.05
POINT_TOL_M = 1e-12


def _scan(ranges, *, angle_min=-np.pi, inc=np.pi / 180, time_inc=1e-4, rmin=0.1, rmax=20.0, stamp=5_000):
    return LaserScanData(stamp_ns=stamp, angle_min_rad=angle_min, angle_increment_rad=inc,
                         time_increment_s=time_inc, scan_time_s=0.1, range_min_m=rmin,
                         range_max_m=rmax, ranges_m=np.asarray(ranges, dtype=float))


def _distance_to_walls(world: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance of each point (N, 2) to the nearest wall segment."""
    a, b = world[None, :, :2], world[None, :, 2:]
    p = points[:, None, :]
    ab = b - a
    u = np.clip(np.sum((p - a) * ab, -1) / np.sum(ab * ab, -1), 0.0, 1.0)
    return np.linalg.norm(a + u[..., None] * ab - p, axis=-1).min(axis=1)


def test_each_rejection_reason_is_counted_and_valid_points_are_exact():
    ranges = [1.0, np.nan, np.inf, -np.inf, 0.0, 0.05, 25.0, 2.0, 20.0, 0.1, np.nan]
    prepared = preprocess(_scan(ranges))
    assert dict(prepared.rejected) == {'nan': 2, 'inf': 2, 'zero': 1, 'below_min': 1, 'above_max': 1}
    np.testing.assert_array_equal(prepared.beam_index, [0, 7, 8, 9])
    angles = -np.pi + np.array([0, 7, 8, 9]) * np.pi / 180
    r = np.array([1.0, 2.0, 20.0, 0.1])
    np.testing.assert_allclose(prepared.points_xy_m, np.column_stack([r * np.cos(angles), r * np.sin(angles)]),
                               atol=POINT_TOL_M)
    np.testing.assert_allclose(prepared.angle_rad, angles, atol=POINT_TOL_M)
    np.testing.assert_array_equal(prepared.time_offset_ns, [0, 700_000, 800_000, 900_000])
    assert prepared.n_beams == len(ranges)


def test_config_tightens_the_sensor_limits():
    prepared = preprocess(_scan([0.2, 0.5, 5.0, 19.95, 20.0]),
                          ScanConfig(min_range_m=0.3, max_range_m=10.0))
    assert prepared.rejected['below_min'] == 1 and prepared.rejected['above_max'] == 2
    margin = preprocess(_scan([5.0, 19.95, 20.0]), ScanConfig(range_max_margin_m=0.1))
    assert margin.rejected['above_max'] == 2


@pytest.mark.parametrize('ranges', [[], [np.nan] * 360, [0.0] * 10])
def test_empty_or_all_invalid_scans_give_no_points_and_counts(ranges):
    prepared = preprocess(_scan(ranges))
    assert prepared.n_points == 0 and prepared.points_xy_m.shape == (0, 2)
    assert sum(prepared.rejected.values()) == len(ranges)
    assert set(prepared.rejected) == set(REJECTION_REASONS)


@pytest.mark.parametrize('scanner', [SCANNER_360, SCANNER_270], ids=['360', '1081'])
def test_ray_cast_scans_give_points_on_the_walls(scanner):
    rng = np.random.default_rng(11)
    world = room_world()
    pose = np.array([0.5, -1.0, 0.4])
    scan = make_scan(world, pose, rng, scanner=Scanner(n_beams=scanner.n_beams, fov_rad=scanner.fov_rad,
                                                       noise_std_m=0.0))
    prepared = preprocess(scan)
    n_bad = int(round(scanner.invalid_fraction * scanner.n_beams))
    assert prepared.n_points == scanner.n_beams - n_bad
    assert prepared.rejected['nan'] + prepared.rejected['inf'] + prepared.rejected['zero'] == n_bad
    world_points = se2.transform_points(pose, prepared.points_xy_m)
    assert _distance_to_walls(world, world_points).max() < DESKEW_ON_WALL_TOL_M
    assert prepared.full_circle == scanner.full_circle


def test_beam_times():
    scan = _scan(np.ones(5), time_inc=2.5e-4, stamp=1_000_000_000_000)
    np.testing.assert_array_equal(beam_times_ns(scan), 1_000_000_000_000 + np.array([0, 250_000, 500_000,
                                                                                    750_000, 1_000_000]))


def test_interpolation_is_linear_in_the_unwrapped_angle():
    times = np.array([0, 100, 200])
    poses = np.array([[0.0, 0.0, 3.0], [1.0, 2.0, -3.0], [2.0, 4.0, -2.5]])   # crosses ±π
    got = interpolate_poses(times, poses, [50, 150])
    step = (2 * np.pi - 6.0)                                                 # 3 -> -3 the short way
    np.testing.assert_allclose(got, [[0.5, 1.0, 3.0 + step / 2], [1.5, 3.0, 3.0 + step + 0.25]])


def test_deskew_puts_a_moving_sweep_back_on_the_walls():
    rng = np.random.default_rng(5)
    world = room_world()
    scanner = Scanner(n_beams=360, noise_std_m=0.0, sweep_time_s=0.1)
    pose0, twist = np.array([0.0, -1.0, 0.2]), (0.5, 0.0, 1.0)            # 0.5 m/s, 1 rad/s
    scan = make_scan(world, pose0, rng, scanner=scanner, twist=twist, stamp_ns=7_000_000_000)
    prepared = preprocess(scan)
    times = scan.stamp_ns + np.arange(0, 120_000_001, 10_000_000)
    sensor = pose_along_twist(pose0, twist, (times - scan.stamp_ns) * 1e-9)
    raw_off = _distance_to_walls(world, se2.transform_points(pose0, prepared.points_xy_m))
    fixed = deskew(prepared, times, sensor)
    off = _distance_to_walls(world, se2.transform_points(pose0, fixed.points_xy_m))
    assert raw_off.max() > SKEW_MIN_OFF_WALL_M
    # Linear interpolation of a constant-twist arc between 10 ms samples: sub-millimetre.
    assert off.max() < 5e-4
    assert fixed.deskewed and not prepared.deskewed
    np.testing.assert_array_equal(fixed.beam_index, prepared.beam_index)


def test_deskew_with_exact_per_beam_poses_is_exact():
    rng = np.random.default_rng(6)
    world = room_world()
    scan = make_scan(world, np.array([1.0, 0.0, -0.5]), rng,
                     scanner=Scanner(n_beams=360, noise_std_m=0.0), twist=(0.3, 0.1, -1.0))
    prepared = preprocess(scan)
    times = beam_times_ns(scan)
    sensor = pose_along_twist(np.array([1.0, 0.0, -0.5]), (0.3, 0.1, -1.0), (times - scan.stamp_ns) * 1e-9)
    fixed = deskew(prepared, times, sensor)
    off = _distance_to_walls(world, se2.transform_points([1.0, 0.0, -0.5], fixed.points_xy_m))
    assert off.max() < DESKEW_ON_WALL_TOL_M


def test_deskew_refuses_poses_that_do_not_cover_the_sweep():
    prepared = preprocess(_scan(np.ones(100), time_inc=1e-3, stamp=1_000_000))
    with pytest.raises(DeskewError, match='wait for more odometry'):
        deskew(prepared, [1_000_000, 50_000_000], np.zeros((2, 3)))
    with pytest.raises(DeskewError, match='K >= 2'):
        deskew(prepared, [1_000_000], np.zeros((1, 3)))
    with pytest.raises(DeskewError, match='increasing'):
        deskew(prepared, [0, 0, 200_000_000], np.zeros((3, 3)))
    done = deskew(prepared, [0, 200_000_000], np.zeros((2, 3)))
    with pytest.raises(DeskewError, match='already'):
        deskew(done, [0, 200_000_000], np.zeros((2, 3)))


def test_prepared_scans_are_immutable():
    prepared = preprocess(_scan([1.0, 2.0]))
    with pytest.raises(ValueError):
        prepared.points_xy_m[0, 0] = 3.0
    with pytest.raises(TypeError):
        prepared.rejected['nan'] = 3


#: Peak memory of preprocessing and building the matcher's reference of one 1081-beam scan,
#: whatever its declared angle_increment (the lookup table is capped at 8 MB) [bytes].
MAX_REFERENCE_BYTES = 32 * 2 ** 20


@pytest.mark.parametrize('increment_rad', [1e-6, 1e-7, 1e-12])
def test_a_hostile_angle_increment_is_refused_and_bounded(increment_rad):
    """A driver that declares an absurdly fine increment: scan_problem refuses the scan, and
    even a caller that ignores it allocates a bounded lookup table (it grew as 1 / increment:
    0.57 GB at 1e-6 rad, 4.1 GB at 1e-7)."""
    import tracemalloc

    from odom_laser_calib.matching.reference import ReferenceScan
    scan = _scan(np.full(1081, 3.0), angle_min=-0.1, inc=increment_rad)
    assert 'angle_increment' in scan_problem(scan, max_beams=100_000,
                                             min_angle_increment_rad=1e-4)
    tracemalloc.start()
    try:
        ref = ReferenceScan.build(preprocess(scan))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < MAX_REFERENCE_BYTES
    assert ref.bin_to_segment.nbytes <= 8 * 2 ** 20


def test_too_many_beams_or_too_fine_an_increment_are_refused_before_any_work():
    limits = dict(max_beams=1000, min_angle_increment_rad=1e-4)
    assert scan_problem(_scan(np.full(1000, 3.0)), **limits) == ''
    assert 'beams' in scan_problem(_scan(np.full(1001, 3.0)), **limits)
    assert scan_problem(_scan(np.full(100, 3.0), inc=np.nan), **limits) != ''
    assert 'finer' in scan_problem(_scan(np.full(100, 3.0), inc=1e-7), **limits)


def test_the_frontend_counts_an_unusable_scan():
    from odom_laser_calib.config import KeyframeConfig, OdometryConfig
    from odom_laser_calib.pipeline.frontend import Frontend
    frontend = Frontend(OdometryConfig(), KeyframeConfig())
    assert frontend.add_scan(_scan(np.full(1081, 3.0), inc=1e-7)) == []
    assert frontend.counts['scan_invalid_geometry'] == 1

