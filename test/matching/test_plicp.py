"""PL-ICP against ray-cast ground truth: accuracy, basin, failures, deskew, bad input."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from synthetic_scans import (
    SCANNER_270,
    SCANNER_360,
    Scanner,
    corridor_world,
    make_scan,
    other_room_world,
    pose_along_twist,
    random_poses_in_room,
    room_world,
)

from odom_laser_calib.config import IcpConfig
from odom_laser_calib.core import se2
from odom_laser_calib.matching import plicp
from odom_laser_calib.matching.reference import ReferenceScan
from odom_laser_calib.matching.scan import PreparedScan, deskew, preprocess

#: Accuracy over the synthetic pairs (1 cm range noise).
MEDIAN_ERR_TOL_M = 0.002
MEDIAN_ERR_TOL_RAD = math.radians(0.02)
MAX_ERR_TOL_M = 0.05
MAX_ERR_TOL_RAD = math.radians(1.0)
#: The stated basin of convergence: guesses off by up to this.
BASIN_XY_M = 0.3
BASIN_THETA_RAD = math.radians(15.0)
#: Deskew must shrink the match error at least this many times.
DESKEW_GAIN = 5.0
#: The closed-form step against a brute-force minimum.
SOLVER_TOL = 1e-9
#: Mean normalised squared error of the covariance (3 if consistent), accepted range.
NEES_RANGE = (1.0, 9.0)
PAIRS = 25

CONFIG = IcpConfig()


def _pairs(scanner: Scanner, n: int, seed: int, *, xy_m: float, theta_rad: float):
    """(reference, current, true motion, guess) tuples in the room, guesses anywhere in the basin."""
    rng = np.random.default_rng(seed)
    world = room_world()
    out = []
    for p0 in random_poses_in_room(rng, n):
        motion = np.array([rng.normal(0, 0.2), rng.normal(0, 0.2), rng.normal(0, 0.2)])
        ref = preprocess(make_scan(world, p0, rng, scanner=scanner))
        cur = preprocess(make_scan(world, se2.compose(p0, motion), rng, scanner=scanner))
        guess = motion + np.array([rng.uniform(-xy_m, xy_m), rng.uniform(-xy_m, xy_m),
                                   rng.uniform(-theta_rad, theta_rad)])
        out.append((ref, cur, motion, guess))
    return out


def _error(truth: np.ndarray, estimate: np.ndarray) -> tuple[float, float]:
    d = se2.between(truth, estimate)
    return math.hypot(d[0], d[1]), abs(d[2])


@pytest.mark.parametrize('scanner', [SCANNER_360, SCANNER_270], ids=['360-beams', '1081-beams'])
def test_accuracy_from_guesses_anywhere_in_the_basin(scanner):
    errors, rotations = [], []
    for ref, cur, motion, guess in _pairs(scanner, PAIRS, seed=scanner.n_beams,
                                          xy_m=BASIN_XY_M, theta_rad=BASIN_THETA_RAD):
        result = plicp.match(ref, cur, guess, CONFIG)
        assert result.ok, result.message
        assert result.converged and result.iterations <= CONFIG.max_iterations
        e_m, e_rad = _error(motion, result.pose)
        errors.append(e_m)
        rotations.append(e_rad)
        assert result.n_correspondences >= CONFIG.min_correspondence_fraction * cur.n_points
        assert 0.5 * scanner.noise_std_m < result.residual_m < 3.0 * scanner.noise_std_m
    assert np.median(errors) <= MEDIAN_ERR_TOL_M
    assert np.median(rotations) <= MEDIAN_ERR_TOL_RAD
    assert max(errors) <= MAX_ERR_TOL_M
    assert max(rotations) <= MAX_ERR_TOL_RAD


def test_covariance_is_consistent_with_the_errors():
    nees = []
    for ref, cur, motion, guess in _pairs(SCANNER_360, 40, seed=7, xy_m=0.05, theta_rad=0.05):
        result = plicp.match(ref, cur, guess, CONFIG)
        assert result.ok
        np.testing.assert_allclose(result.covariance, result.covariance.T, rtol=1e-9, atol=1e-18)
        assert np.all(np.linalg.eigvalsh(result.covariance) > 0)
        d = result.pose - motion
        nees.append(d @ np.linalg.solve(result.covariance, d))
    assert NEES_RANGE[0] <= np.mean(nees) <= NEES_RANGE[1]


def test_matching_is_symmetric():
    ref, cur, motion, guess = _pairs(SCANNER_360, 1, seed=3, xy_m=0.1, theta_rad=0.1)[0]
    forward = plicp.match(ref, cur, guess, CONFIG)
    backward = plicp.match(cur, ref, se2.inverse(guess), CONFIG)
    e_m, e_rad = _error(forward.pose, se2.inverse(backward.pose))
    assert e_m < 2 * MEDIAN_ERR_TOL_M and e_rad < 2 * MEDIAN_ERR_TOL_RAD


def test_reference_scan_reuse_gives_the_same_result():
    ref, cur, _, guess = _pairs(SCANNER_270, 1, seed=4, xy_m=0.1, theta_rad=0.1)[0]
    direct = plicp.match(ref, cur, guess, CONFIG)
    ref_r, cur_r = ReferenceScan.build(ref, CONFIG), ReferenceScan.build(cur, CONFIG)
    reused = plicp.match(ref_r, cur_r, guess, CONFIG)
    np.testing.assert_array_equal(direct.pose, reused.pose)
    assert direct.iterations == reused.iterations


def test_closed_form_step_is_the_constrained_minimum():
    """solve_point_to_line against a dense search over θ, t solved by least squares per θ."""
    rng = np.random.default_rng(9)
    for _ in range(20):
        a = rng.normal(size=(30, 4))
        b = rng.normal(size=30)
        rows = np.column_stack([a, b])
        tx, ty, c, s = plicp.solve_point_to_line((rows.T @ rows).tolist())
        assert abs(c * c + s * s - 1.0) < SOLVER_TOL
        q, _ = np.linalg.qr(a[:, :2])

        def cost(theta: np.ndarray) -> np.ndarray:
            """Residual after the best t for every θ at once: project out a[:, :2]."""
            rhs = b[:, None] - np.outer(a[:, 2], np.cos(theta)) - np.outer(a[:, 3], np.sin(theta))
            return np.sum((rhs - q @ (q.T @ rhs)) ** 2, axis=0)

        coarse = np.linspace(-np.pi, np.pi, 20_001)
        best = coarse[np.argmin(cost(coarse))]
        fine = np.linspace(best - 2e-3, best + 2e-3, 20_001)
        best = fine[np.argmin(cost(fine))]
        assert abs(math.remainder(math.atan2(s, c) - best, 2 * math.pi)) <= fine[1] - fine[0]
        t_best, *_ = np.linalg.lstsq(a[:, :2], b - a[:, 2] * c - a[:, 3] * s, rcond=None)
        np.testing.assert_allclose([tx, ty], t_best, atol=SOLVER_TOL)


def _sorted_points(scan: PreparedScan) -> tuple[np.ndarray, np.ndarray]:
    z = scan.points_xy_m[:, 0] + 1j * scan.points_xy_m[:, 1]
    order = np.argsort(np.angle(z), kind='stable')
    return z[order], np.angle(z[order])


def _tls_normal(points: np.ndarray) -> np.ndarray:
    """Unit normal (x, y) of the total-least-squares line of complex points, by eigh."""
    xy = np.column_stack([points.real, points.imag])
    _, vectors = np.linalg.eigh(np.cov(xy.T, bias=True))
    return vectors[:, 0]


def _window(zs: np.ndarray, s: int, first: int, last: int, max_gap_m: float,
            full_circle: bool) -> np.ndarray:
    """Points ``first .. last`` (indices around segment s, which joins s and s + 1), one point
    at a time outwards from the segment, without crossing a jump."""
    m = len(zs)
    at = (lambda i: zs[i % m]) if full_circle else (lambda i: zs[i])
    inside = (lambda i: True) if full_circle else (lambda i: 0 <= i < m)
    picked = [at(s), at(s + 1)]
    for lo in range(s, first, -1):            # points s-1, s-2, ... while contiguous
        if not inside(lo - 1) or not 0 < abs(at(lo) - at(lo - 1)) <= max_gap_m:
            break
        picked.append(at(lo - 1))
    for hi in range(s + 1, last):             # points s+2, s+3, ...
        if not inside(hi + 1) or not 0 < abs(at(hi + 1) - at(hi)) <= max_gap_m:
            break
        picked.append(at(hi + 1))
    return np.array(picked)


def _mean_square_residual(points: np.ndarray) -> float:
    """Mean squared distance to the TLS line per degree of freedom; 0 for 4 points or fewer
    (too few to tell a bend from noise: such fits always count as straight)."""
    if len(points) <= 4:
        return 0.0
    xy = np.column_stack([points.real, points.imag])
    return float(np.linalg.eigvalsh(np.cov(xy.T, bias=True))[0] * len(points) / (len(points) - 2))


def _metric_window(zs: np.ndarray, s: int, config: IcpConfig, full_circle: bool) -> np.ndarray | None:
    """The documented choice of segment s's fit (IcpConfig.line_fit_length_m and
    max_line_rms_sigma): of 2k, k/2 and k/4 points, longest first, the centred window if
    straight, else the straighter of the windows ending at s + 1 and starting at s if that is
    straight; None when no window is."""
    m = len(zs)
    step = abs(zs[(s + 1) % m] - zs[s])
    k = max(1, math.ceil(0.5 * config.line_fit_length_m / step))
    limit = (config.max_line_rms_sigma * config.range_noise_std_m) ** 2
    gap = config.max_segment_length_m
    for kk in (k, max(math.ceil(k / 2), min(k, 2)), max(math.ceil(k / 4), min(k, 2))):
        centre = _window(zs, s, s + 1 - kk, s + kk, gap, full_circle)
        if _mean_square_residual(centre) <= limit:
            return centre
        left = _window(zs, s, s + 2 - 2 * kk, s + 1, gap, full_circle)
        right = _window(zs, s, s, s + 2 * kk - 1, gap, full_circle)
        side = min((left, right), key=_mean_square_residual)
        if _mean_square_residual(side) <= limit:
            return side
    return None


def _smooth_window(zs: np.ndarray, s: int, config: IcpConfig, full_circle: bool) -> np.ndarray:
    m = len(zs)
    k = max(1, math.ceil(0.5 * config.degeneracy_fit_length_m / abs(zs[(s + 1) % m] - zs[s])))
    return _window(zs, s, s + 1 - k, s + k, config.max_segment_length_m, full_circle)


@pytest.mark.parametrize('scanner', [SCANNER_360, Scanner(n_beams=361, fov_rad=math.radians(200.0))],
                         ids=['360-deg', '200-deg'])
def test_segment_lines_are_the_total_least_squares_lines_of_their_windows(scanner):
    """The vectorised line fits of ReferenceScan.build against a per-segment loop with eigh."""
    rng = np.random.default_rng(31)
    scan = preprocess(make_scan(room_world(), np.array([1.0, -1.0, 0.3]), rng, scanner=scanner))
    ref = ReferenceScan.build(scan, CONFIG)
    zs, _ = _sorted_points(scan)
    n_seg = len(zs) if scan.full_circle else len(zs) - 1
    assert len(ref.segment_normal) == n_seg + 1 and ref.segment_offset_m[-1] > 1e6
    n_jumps = n_corners = 0
    for s in range(n_seg):
        end = zs[(s + 1) % len(zs)]
        if not 0.0 < abs(end - zs[s]) <= CONFIG.max_segment_length_m:
            n_jumps += 1
            assert ref.segment_offset_m[s] > 1e6 and ref.segment_smooth[s, 2] == 0.0
            continue
        window = _metric_window(zs, s, CONFIG, scan.full_circle)
        if window is None:      # a corner: no straight fit
            n_corners += 1
            assert ref.segment_offset_m[s] > 1e6
            continue
        n = _tls_normal(window)
        got = np.array([ref.segment_normal[s].real, ref.segment_normal[s].imag])
        assert abs(abs(got @ n) - 1.0) < 1e-9
        centroid = window.mean()
        assert ref.segment_offset_m[s] == pytest.approx(got @ [centroid.real, centroid.imag], abs=1e-9)
        smooth = _tls_normal(_smooth_window(zs, s, CONFIG, scan.full_circle))
        sq = complex(smooth[0], smooth[1]) ** 2
        np.testing.assert_allclose(ref.segment_smooth[s], [sq.real, sq.imag, 1.0], atol=1e-9)
    assert n_jumps > 0          # occlusions by the boxes: the fits must not cross them
    assert n_corners < 0.05 * n_seg   # segments across the room's and boxes' corners


@pytest.mark.parametrize('scanner', [SCANNER_360, SCANNER_270], ids=['360-beams', '1081-beams'])
@pytest.mark.parametrize('phase', [0.0, 0.37], ids=['on-bins', 'between-bins'])
def test_bearing_table_gives_the_bracketing_segment(scanner, phase):
    """Exactly the segment whose end points bracket the query, also when the points do not
    sit at the starts of their bins (deskewed scans, scanners whose angle_min is not a whole
    number of bins from -pi): the lookup off by one towards the higher bearings biased the
    rotation of a 270 deg scanner's matches by +2 millidegrees per pair."""
    rng = np.random.default_rng(32)
    scan = preprocess(make_scan(room_world(), np.array([0.5, 0.5, -0.4]), rng, scanner=scanner))
    if phase:   # every point a fraction of a beam spacing further round
        z = (scan.points_xy_m[:, 0] + 1j * scan.points_xy_m[:, 1]) * np.exp(
            1j * phase * scan.angle_increment_rad)
        scan = dataclasses.replace(scan, points_xy_m=np.column_stack([z.real, z.imag]))
    ref = ReferenceScan.build(scan, CONFIG)
    _, bearing = _sorted_points(scan)
    m = len(bearing)
    query = rng.uniform(-np.pi, np.pi, 20000)
    u = (query + np.pi) * ref.bins_per_rad
    bins = u.astype(int)
    seg = ref.bin_to_segment[bins] - (u < ref.bin_threshold[bins])
    inside = (query > bearing[0]) & (query < bearing[-1])
    s = seg[inside]
    assert np.all((s >= 0) & (s < m - 1))
    assert np.all(bearing[s] <= query[inside]) and np.all(bearing[s + 1] > query[inside])
    # Outside the points' span: the wrap-around segment of a full circle, else the invalid
    # sentinel (the last row).
    outside = ~inside & (np.abs(query - bearing[0]) > 1.0 / ref.bins_per_rad)
    rows = ref.segment_offset_m[seg[outside]]
    if scan.full_circle:
        assert np.all(seg[outside] == m - 1)
    else:
        assert np.all(rows > 1e6)


def test_featureless_corridor_is_degenerate():
    rng = np.random.default_rng(12)
    world = corridor_world()
    for scanner in (SCANNER_360, SCANNER_270):
        p0 = np.array([0.0, 0.2, 0.1])
        motion = np.array([0.3, 0.02, 0.05])
        ref = preprocess(make_scan(world, p0, rng, scanner=scanner))
        cur = preprocess(make_scan(world, se2.compose(p0, motion), rng, scanner=scanner))
        result = plicp.match(ref, cur, motion + [0.05, 0.02, 0.02], CONFIG)
        assert result.failure == 'degenerate_geometry', result.message
        assert not result.ok and np.isnan(result.pose).all() and np.isnan(result.covariance).all()


def test_disjoint_scans_fail():
    rng = np.random.default_rng(13)
    for scanner in (SCANNER_360, SCANNER_270):
        ref = preprocess(make_scan(room_world(), np.array([1.0, -1.0, 0.3]), rng, scanner=scanner))
        for yaw in (-2.0, 0.0, 2.0):
            cur = preprocess(make_scan(other_room_world(), np.array([0.3, 0.2, yaw]), rng, scanner=scanner))
            result = plicp.match(ref, cur, np.array([0.1, 0.0, 0.1]), CONFIG)
            assert result.failure in plicp.FAILURE_REASONS and result.failure != 'max_iterations', result
            assert np.isnan(result.pose).all()


def test_deskew_improves_the_match_five_fold():
    """100 ms sweeps at 1 rad/s (and 0.3 m/s): about 6° of rotation inside each scan."""
    rng = np.random.default_rng(21)
    world = room_world()
    scanner = Scanner(n_beams=360, sweep_time_s=0.1)
    twist = (0.3, 0.0, 1.0)
    raw_errors, fixed_errors = [], []
    for p0 in random_poses_in_room(rng, 6):
        stamp0, stamp1 = 1_000_000_000, 1_150_000_000
        p1 = pose_along_twist(p0, twist, 0.15)
        truth = se2.between(p0, p1)
        scans = [make_scan(world, p, rng, scanner=scanner, twist=twist, stamp_ns=t)
                 for p, t in ((p0, stamp0), (p1, stamp1))]
        times = np.arange(stamp0 - 50_000_000, stamp1 + 200_000_001, 10_000_000)
        sensor = pose_along_twist(p0, twist, (times - stamp0) * 1e-9)
        raw = [preprocess(s) for s in scans]
        fixed = [deskew(r, times, sensor) for r in raw]
        r_raw = plicp.match(raw[0], raw[1], truth, CONFIG)
        r_fixed = plicp.match(fixed[0], fixed[1], truth, CONFIG)
        assert r_fixed.ok
        raw_errors.append(_error(truth, r_raw.pose)[1] if r_raw.ok else math.pi)
        fixed_errors.append(_error(truth, r_fixed.pose)[1])
    assert np.median(raw_errors) >= DESKEW_GAIN * np.median(fixed_errors)
    assert np.median(fixed_errors) <= MEDIAN_ERR_TOL_RAD * 2


def test_different_beam_counts_match_correctly():
    rng = np.random.default_rng(14)
    world = room_world()
    p0 = random_poses_in_room(rng, 1)[0]
    motion = np.array([0.1, -0.05, 0.08])
    ref = preprocess(make_scan(world, p0, rng, scanner=Scanner(n_beams=360)))
    cur = preprocess(make_scan(world, se2.compose(p0, motion), rng, scanner=Scanner(n_beams=720)))
    result = plicp.match(ref, cur, motion + [0.05, 0.05, 0.05], CONFIG)
    assert result.ok
    e_m, e_rad = _error(motion, result.pose)
    assert e_m < 2 * MEDIAN_ERR_TOL_M and e_rad < 2 * MEDIAN_ERR_TOL_RAD


#: An interlacing scanner (a SICK LMS at 0.25°): sweeps of 181 beams from −90° and of 180
#: from −89.75°, 1° apart; pairs across the two grids match within these (a 181-beam 180°
#: scan is sparser than SCANNER_360: medians 1.5–2.1 mm and 0.011–0.016° over four seeds,
#: 1.7–2.4 mm and 0.017–0.032° with both scans on the first grid).
INTERLACED_SCANNERS = (Scanner(n_beams=181, fov_rad=np.pi),
                       Scanner(n_beams=180, fov_rad=np.deg2rad(179.0),
                               angle_offset_rad=np.deg2rad(-0.25)))
INTERLACED_MEDIAN_ERR_TOL_M = 0.003
INTERLACED_MEDIAN_ERR_TOL_RAD = math.radians(0.03)


def test_scans_on_an_interlacing_scanners_grids_match_the_true_motion():
    first, later = INTERLACED_SCANNERS
    assert math.degrees(later.angle_min_rad) == pytest.approx(-89.75)
    rng = np.random.default_rng(31)
    world = room_world()
    errors, rotations = [], []
    for p0 in random_poses_in_room(rng, PAIRS):
        motion = rng.normal(0.0, 0.2, 3)
        ref = preprocess(make_scan(world, p0, rng, scanner=first))
        cur = preprocess(make_scan(world, se2.compose(p0, motion), rng, scanner=later))
        guess = motion + rng.uniform(-1.0, 1.0, 3) * [BASIN_XY_M, BASIN_XY_M, BASIN_THETA_RAD]
        result = plicp.match(ref, cur, guess, CONFIG)
        assert result.ok, result.message
        e_m, e_rad = _error(motion, result.pose)
        errors.append(e_m)
        rotations.append(e_rad)
    assert np.median(errors) <= INTERLACED_MEDIAN_ERR_TOL_M
    assert np.median(rotations) <= INTERLACED_MEDIAN_ERR_TOL_RAD
    assert max(errors) <= MAX_ERR_TOL_M and max(rotations) <= MAX_ERR_TOL_RAD


def _empty_like(scan: PreparedScan) -> PreparedScan:
    from dataclasses import replace
    return replace(scan, points_xy_m=np.zeros((0, 2)), beam_index=np.zeros(0, int),
                   angle_rad=np.zeros(0), time_offset_ns=np.zeros(0, np.int64))


def test_bad_input_gives_a_specific_failure():
    rng = np.random.default_rng(15)
    scan = make_scan(room_world(), np.array([0.0, -1.0, 0.0]), rng)
    good = preprocess(scan)
    all_nan = preprocess(type(scan)(**{**scan.__dict__, 'ranges_m': np.full(scan.n_beams, np.nan)}))
    assert all_nan.n_points == 0
    for ref, cur in ((good, all_nan), (all_nan, good), (_empty_like(good), _empty_like(good))):
        result = plicp.match(ref, cur, np.zeros(3), CONFIG)
        assert result.failure == 'too_few_points' and np.isnan(result.pose).all()
    for guess in ([np.nan, 0, 0], [0, 0], [np.inf, 0, 0]):
        assert plicp.match(good, good, guess, CONFIG).failure == 'invalid_guess'


def test_a_few_points_are_too_few():
    rng = np.random.default_rng(16)
    scanner = Scanner(n_beams=20)
    ref = preprocess(make_scan(room_world(), np.array([0.0, -1.0, 0.0]), rng, scanner=scanner))
    result = plicp.match(ref, ref, np.zeros(3), CONFIG)
    assert result.failure == 'too_few_points'


def test_guess_far_outside_the_basin_does_not_return_a_wrong_pose_silently():
    """From 1 m / 60° off, the match either fails or is right; it is never plausibly wrong."""
    wrong = 0
    for ref, cur, motion, guess in _pairs(SCANNER_360, 10, seed=17, xy_m=0.0, theta_rad=0.0):
        result = plicp.match(ref, cur, guess + [1.0, 0.0, math.radians(60.0)], CONFIG)
        if result.ok:
            e_m, e_rad = _error(motion, result.pose)
            wrong += e_m > MAX_ERR_TOL_M or e_rad > MAX_ERR_TOL_RAD
        else:
            assert np.isnan(result.pose).all()
    assert wrong == 0


def test_failed_result_cannot_be_mistaken_for_a_pose():
    result = plicp.MatchResult.failed('diverged', 'test')
    assert not result.ok and not result.converged
    assert np.isnan(result.pose).all() and np.isnan(result.covariance).all()
    with pytest.raises(ValueError):
        result.pose[0] = 0.0
