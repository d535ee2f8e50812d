"""The joint estimate of several lasers (core.joint) against ground truth: every parameter
within its σ, the wheels sharper than the best single laser's, σ honest over repeated draws,
a wrong laser named and left out, the relative pose and its σ."""
from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from odom_laser_calib.core import se2
from odom_laser_calib.core.estimator import calibrate
from odom_laser_calib.core.joint import LaserOutcome, calibrate_lasers, combine
from odom_laser_calib.core.plausibility import assess_plausibility
from odom_laser_calib.core.samples import MotionSamples
from sim_samples import TRUE_PARAMS, draw

#: The wheels and three lasers: front, rear (facing back), top (turned).
WHEELS = TRUE_PARAMS[:3]
POSES = {'front': TRUE_PARAMS[3:], 'rear': np.array([-0.20, 0.05, np.pi - 0.03]),
         'top': np.array([0.02, 0.0, -0.5])}
#: |error| / σ allowed for any one parameter of one draw.
MAX_Z = 4.0
#: The RMS of error / σ over the Monte Carlo draws must lie in this band (1: honest).
RMS_Z_BAND = (0.7, 1.35)
gate = functools.partial(assess_plausibility, nominal_wheel_radius_m=0.05,
                         nominal_wheel_base_m=0.30)


def _groups(rng: np.random.Generator, n: int, frames=('front', 'rear', 'top'), *,
            wheels: dict[str, np.ndarray] | None = None, mirrored: str = ''):
    out = []
    for f in frames:
        params = np.concatenate([(wheels or {}).get(f, WHEELS), POSES[f]])
        samples = draw(rng, n, params=params).samples
        if f == mirrored:  # an upside-down laser: y and the rotation negated
            samples = MotionSamples(samples.steps, samples.offsets,
                                    samples.laser_motion * np.array([1.0, -1.0, -1.0]))
        out.append((f, f'/scan_{f}', samples))
    return out


def _solve(groups):
    return calibrate_lasers([(LaserOutcome(f, t, None), s) for f, t, s in groups],
                            lambda k, s: calibrate(s), gate)


def test_three_lasers_agree_with_the_truth_and_sharpen_the_wheels() -> None:
    groups = _groups(np.random.default_rng(1), 300)
    result = _solve(groups)
    joint = result.joint
    assert joint is not None and joint.used == ('front', 'rear', 'top')
    truth = np.concatenate([WHEELS, *POSES.values()])
    err = joint.params - truth
    err[5::3] = se2.wrap_angle(err[5::3])
    z = err / np.sqrt(np.diag(joint.covariance))
    assert np.all(np.abs(z) < MAX_Z), z
    singles = [calibrate(s).estimate.std[:3] for _, _, s in groups]
    best = np.min(singles, axis=0)
    # Three equally good lasers: about 1/sqrt(3) of one laser's σ.
    assert np.all(np.sqrt(np.diag(joint.covariance))[:3] < 0.75 * best)
    # The top-level (first laser's) estimate is the joint one.
    np.testing.assert_allclose(result.estimate.params, joint.params[:6])


def test_joint_sigma_is_honest_over_repeated_draws() -> None:
    rng = np.random.default_rng(2)
    truth = np.concatenate([WHEELS, POSES['front'], POSES['rear']])
    zs = []
    for _ in range(30):
        joint = _solve(_groups(rng, 120, ('front', 'rear'))).joint
        err = joint.params - truth
        err[5::3] = se2.wrap_angle(err[5::3])
        zs.append(err / np.sqrt(np.diag(joint.covariance)))
    rms = np.sqrt(np.mean(np.square(zs), axis=0))
    assert np.all((RMS_Z_BAND[0] < rms) & (rms < RMS_Z_BAND[1])), rms


def test_relative_pose_and_its_sigma() -> None:
    rng = np.random.default_rng(3)
    joint = _solve(_groups(rng, 300, ('front', 'rear'))).joint
    rel, cov = joint.relative_pose('front', 'rear')
    true_rel = se2.compose(se2.inverse(POSES['front']), POSES['rear'])
    err = rel - true_rel
    err[2] = se2.wrap_angle(err[2])
    assert np.all(np.abs(err) < MAX_Z * np.sqrt(np.diag(cov))), (err, np.sqrt(np.diag(cov)))
    # The covariance is the first-order propagation: check the Jacobian numerically.
    eps = 1e-7
    base = joint.params.copy()
    jac = np.zeros((3, base.size))
    for i in range(base.size):
        shifted = base.copy()
        shifted[i] += eps
        moved = type(joint)(joint.lasers, joint.used, shifted, joint.covariance)
        jac[:, i] = (moved.relative_pose('front', 'rear')[0] - rel) / eps
    np.testing.assert_allclose(cov, jac @ joint.covariance @ jac.T, rtol=1e-4, atol=1e-14)


def test_another_robots_laser_is_named_and_left_out() -> None:
    rng = np.random.default_rng(4)
    other = {'top': np.array([0.060, 0.062, 0.42])}  # scans that move with other wheels
    result = _solve(_groups(rng, 300, wheels=other))
    joint = result.joint
    assert joint.used == ('front', 'rear')
    why = joint.outcome('top').left_out
    assert 'disagree' in why or 'implausible' in why, why
    z = (joint.params[:3] - WHEELS) / np.sqrt(np.diag(joint.covariance)[:3])
    assert np.all(np.abs(z) < MAX_Z)


def test_an_upside_down_laser_is_named_and_the_others_calibrate() -> None:
    rng = np.random.default_rng(5)
    result = _solve(_groups(rng, 300, mirrored='rear'))
    joint = result.joint
    assert joint.used == ('front', 'top')
    assert 'upside down' in joint.outcome('rear').left_out


def test_two_disagreeing_lasers_leave_out_the_one_the_wheels_explain_worse() -> None:
    rng = np.random.default_rng(6)
    # Within the plausibility gate, but 10 % off: only the agreement test can catch it.
    groups = _groups(rng, 300, ('front', 'rear'), wheels={'rear': WHEELS * 1.1})
    outcomes = [LaserOutcome(f, t, calibrate(s), None) for f, t, s in groups]
    joint = combine(outcomes)
    assert joint.used in (('front',), ('rear',))
    left = 'rear' if joint.used == ('front',) else 'front'
    assert 'disagree' in joint.outcome(left).left_out


def test_one_laser_is_its_own_estimate() -> None:
    groups = _groups(np.random.default_rng(7), 200, ('front',))
    result = _solve(groups)
    single = calibrate(groups[0][2])
    np.testing.assert_allclose(result.estimate.params, single.estimate.params, rtol=1e-9)
    np.testing.assert_allclose(result.estimate.covariance, single.estimate.covariance,
                               rtol=1e-9)


@pytest.mark.parametrize('n_bad', [1, 3])
def test_no_laser_calibrates_raises_the_first_ones_error(n_bad: int) -> None:
    from odom_laser_calib.errors import CalibrationError

    groups = _groups(np.random.default_rng(8), 5, ('front', 'rear', 'top')[:n_bad])
    with pytest.raises(CalibrationError) as info:
        _solve(groups)
    assert len(getattr(info.value, '__notes__', [])) == n_bad - 1


def test_calibrate_refuses_the_samples_of_several_lasers() -> None:
    from odom_laser_calib.errors import SampleFormatError

    groups = _groups(np.random.default_rng(9), 50, ('front', 'rear'))
    items = [dataclasses.replace(s, laser=f) for f, _, g in groups for s in g.to_list()]
    with pytest.raises(SampleFormatError, match='front, rear'):
        calibrate(MotionSamples.pack(items))
