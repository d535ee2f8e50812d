"""The drift monitor's sequential test (core/drift.py) on ground-truth motion samples.

Samples come one per second of data time from test/sim_samples.py (its own motion model),
navigation-like: straight runs and arcs, no turns in place, 2 % with wheel slip. The reference
is the truth moved by a draw of its own covariance (a calibration is never exact)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from sim_samples import TRUE_PARAMS, draw

from odom_laser_calib.config import MonitorConfig
from odom_laser_calib.core.drift import (
    N_TESTS,
    DriftMonitor,
    Reference,
    alarm_threshold,
    design_sizes,
)
from odom_laser_calib.core.samples import MotionSample
from odom_laser_calib.core.systematic import BIAS_TERMS, MatchingFloor, bias_design

CONFIG = MonitorConfig()
DESIGN = design_sizes(TRUE_PARAMS, CONFIG)
#: Scan-matching noise of the samples [m, m, rad].
NOISE = np.array([0.003, 0.003, 0.002])
#: The reference's σ, in design sizes (a calibration drive's precision).
REFERENCE_STD_DESIGN = 0.2
NAVIGATION = ('straight', 'arc', 'arc')
#: Samples per drawn chunk [samples = s of data time].
CHUNK = 300
#: A step is found within this much driving after it [s].
MAX_DELAY_S = 30 * 60
#: The drift estimate is within this many σ of the true change.
Z_TOLERANCE = 4.0


def _reference(rng: np.random.Generator, *, std_design: float = REFERENCE_STD_DESIGN,
               params: np.ndarray = TRUE_PARAMS) -> Reference:
    cov = np.diag((std_design * DESIGN) ** 2)
    return Reference(params + rng.normal(0.0, 1.0, 6) * np.sqrt(np.diag(cov)), cov,
                     source='test', made='2026-12-01 10:00 UTC')


def _feed(monitor: DriftMonitor, samples, start_s: int) -> list:
    """``samples`` (a draw) into ``monitor``, shifted to start at ``start_s`` of data time;
    the states of the blocks they closed."""
    states = []
    for s in samples.to_list():
        state = monitor.add(MotionSample(s.wheel_steps, s.laser_motion,
                                         start_ns=start_s * 1_000_000_000 + s.start_ns))
        if state is not None:
            states.append(state)
    return states


def _run(seed: int, duration_s: float, *, change: tuple[int, float] | None = None,
         at_s: float = 0.0, kinds: tuple[str, ...] = NAVIGATION,
         reference: Reference | None = None, config: MonitorConfig = CONFIG,
         bias: np.ndarray | None = None, floor: MatchingFloor | None = None):
    """The monitor over ``duration_s`` of samples; the states of every block. ``bias``
    (of core.systematic's terms) is added to every sample's laser motion; ``floor`` is the
    monitor's (default: the estimator's)."""
    rng = np.random.default_rng(seed)
    monitor = DriftMonitor(reference or _reference(rng), config) if floor is None else \
        DriftMonitor(reference or _reference(rng), config, floor)
    states = []
    for t0 in range(0, int(duration_s), CHUNK):
        params = TRUE_PARAMS.copy()
        if change is not None and t0 >= at_s:
            params[change[0]] += change[1]
        chunk = draw(rng, CHUNK, params=params, kinds=kinds, noise_std=NOISE,
                     outlier_fraction=0.02).samples
        if bias is not None:
            chunk = dataclasses.replace(chunk, laser_motion=chunk.laser_motion + np.einsum(
                'nij,j->ni', bias_design(chunk.laser_motion), bias))
        states += _feed(monitor, chunk, t0)
    return monitor, states


def test_the_threshold_keeps_the_design_false_alarm_rate():
    blocks_per_hour = 3600.0 / CONFIG.block_s
    h = alarm_threshold(CONFIG)
    assert N_TESTS * blocks_per_hour * math.exp(-h) == pytest.approx(CONFIG.false_alarms_per_hour)


@pytest.fixture(scope='module')
def unchanged():
    return [_run(seed, 3600.0) for seed in range(4)]


def test_no_change_raises_no_alarm_and_the_drift_is_within_its_sigma(unchanged):
    for monitor, states in unchanged:
        assert not any(s.alarms for s in states)
        last = states[-1]
        ref = monitor.reference.params
        for p, truth, ref_value in zip(last.parameters, TRUE_PARAMS, ref):
            assert p.observable, p.name
            # The drift estimates the truth minus the reference (the reference's error).
            error = p.change - (truth - ref_value)
            assert abs(error) < Z_TOLERANCE * p.std, (p.name, error / p.std)
            assert abs(p.z) < Z_TOLERANCE, (p.name, p.z)


def test_the_noise_level_is_estimated_despite_the_slipping_samples(unchanged):
    for _, states in unchanged:
        assert np.allclose(states[-1].noise_std, NOISE, rtol=0.15)
        assert 0.01 < states[-1].window_outlier_fraction < 0.04


def test_memory_is_bounded_by_the_history():
    config = MonitorConfig(history_blocks=20)
    monitor, states = _run(7, 1800.0, config=config)
    assert len(monitor._blocks) == 20
    assert monitor.pending_samples < 2 * config.block_s
    assert states[-1].blocks == len(states) >= 1800.0 / (config.block_s + 3.0)


STEPS = {
    'wheel_radius_left': (0, -0.005 * TRUE_PARAMS[0]),
    'wheel_base': (2, 0.01 * TRUE_PARAMS[2]),
    'laser_yaw': (5, math.radians(0.5)),
    'laser_x': (3, 0.02),
}


@pytest.mark.parametrize('name', list(STEPS))
def test_a_step_is_found_with_its_parameter_sign_and_size(name):
    index, size = STEPS[name]
    at_s = 1200.0
    _, states = _run(11, at_s + MAX_DELAY_S, change=(index, size), at_s=at_s)
    alarmed = [s for s in states if s.alarms]
    assert alarmed, f'{name} step not found within {MAX_DELAY_S / 60:.0f} min'
    first = alarmed[0]
    assert all(s.stamp_ns > at_s * 1e9 for s in alarmed)
    alarm = first.alarms[0]
    assert alarm.name == name and alarm.sign == np.sign(size)
    # The change began about when it did (the CUSUM left zero then).
    assert abs(alarm.since_ns * 1e-9 - at_s) < 5 * CONFIG.block_s
    drift = states[-1].parameters[index]
    truth = TRUE_PARAMS[index] + size - drift.reference
    assert abs(drift.change - truth) < Z_TOLERANCE * drift.std


def test_a_parameter_straight_driving_cannot_see_is_not_observable_and_no_alarm():
    # Straight runs only: the laser position is seen only through rotation (here only the
    # steering wobble's).
    _, states = _run(5, 3600.0, kinds=('straight',))
    by_name = {p.name: p for p in states[-1].parameters}
    assert not by_name['laser_x'].observable and not by_name['laser_y'].observable
    assert by_name['laser_yaw'].observable
    assert not any(s.alarms for s in states)


def test_a_large_change_the_driving_barely_sees_is_named_among_the_suspects():
    # 5 cm on laser x in straight driving: found late, if at all; an alarm given to another
    # parameter names laser x beside it (straight runs barely tell it from the yaw).
    _, states = _run(5, 1800.0, change=(3, 0.05), at_s=0.0, kinds=('straight',))
    for alarm in {a for s in states for a in s.alarms}:
        assert 'laser_x' in (alarm.name,) + alarm.alternatives, alarm


def test_an_uncertain_reference_is_no_alarm_by_itself():
    # The reference is off by 2 of its σ, and that σ is 3 design sizes: not a change.
    rng = np.random.default_rng(3)
    cov = np.diag((3.0 * DESIGN) ** 2)
    reference = Reference(TRUE_PARAMS + 2.0 * np.sqrt(np.diag(cov)), cov)
    _, states = _run(3, 3600.0, reference=reference)
    assert not any(s.alarms for s in states)
    assert all(abs(p.z) < Z_TOLERANCE for p in states[-1].parameters)
    del rng


def test_accepting_moves_the_observed_parameters_and_keeps_the_others():
    rng = np.random.default_rng(9)
    reference = _reference(rng)
    monitor, states = _run(9, 2400.0, change=(5, math.radians(1.0)), at_s=0.0,
                           kinds=('straight',), reference=reference)
    accepted = monitor.accepted()
    last = states[-1]
    for k, p in enumerate(last.parameters):
        if p.observable:
            assert abs(accepted.params[k] - (reference.params[k] + p.change)) < 1e-12
        else:
            assert accepted.params[k] == reference.params[k]
            assert accepted.covariance[k, k] == reference.covariance[k, k]
    assert abs(accepted.params[5] - (TRUE_PARAMS[5] + math.radians(1.0))) < \
        Z_TOLERANCE * math.sqrt(accepted.covariance[5, 5])


def test_invalid_samples_are_counted_and_time_going_back_keeps_the_blocks_in_order():
    rng = np.random.default_rng(2)
    monitor = DriftMonitor(_reference(rng), MonitorConfig(block_s=30.0))
    chunk = draw(rng, 200, kinds=NAVIGATION, noise_std=NOISE).samples.to_list()
    bad = MotionSample(chunk[0].wheel_steps, np.array([np.nan, 0.0, 0.0]), start_ns=0)
    assert monitor.add(bad) is None and monitor.n_invalid == 1
    states = [monitor.add(s) for s in chunk + chunk]  # the same stamps again: a bag replayed
    stamps = [s.stamp_ns for s in states if s is not None]
    assert monitor.n_time_jumps == 1 and len(stamps) >= 10
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    assert all(np.all(np.isfinite(s.change)) for s in states if s is not None)


@pytest.mark.parametrize('index, size', [(5, math.radians(2.0)), (5, math.radians(-5.0)),
                                         (0, -0.03 * TRUE_PARAMS[0])])
def test_a_large_change_is_found_at_least_as_soon_as_a_small_one(index, size):
    # The noise level is judged at each block's own fit: a large change must not pass
    # for noise (at the reference, a 2° yaw error had inflated σ_y threefold and hid).
    at_s = 600.0
    _, small = _run(12, at_s + 900.0, change=(index, 0.25 * size), at_s=at_s)
    _, large = _run(12, at_s + 900.0, change=(index, size), at_s=at_s)

    def delay(states):
        found = [s.stamp_ns for s in states if s.alarms]
        return (found[0] * 1e-9 - at_s) if found else math.inf
    assert delay(large) <= min(delay(small), 4 * CONFIG.block_s)
    assert large[-1].noise_std[1] < 1.3 * NOISE[1]


def test_samples_of_a_changed_robot_are_not_taken_for_outliers():
    # A 1 % left radius change on long samples at 0.5 mm noise: every sample with travel is
    # many σ off at the reference. The block's own fit must take them in, not drop them as
    # wheel slip (cut at the known noise level first, they were: 5 times the outliers).
    rng = np.random.default_rng(4)
    quiet = np.array([0.0005, 0.0005, 0.0001])
    monitor = DriftMonitor(_reference(rng), CONFIG)
    states = []
    for t0, size in ((0, 0.0), (CHUNK, -0.01), (2 * CHUNK, -0.01)):
        params = TRUE_PARAMS.copy()
        params[0] *= 1.0 + size
        chunk = draw(rng, CHUNK, params=params, kinds=NAVIGATION, noise_std=quiet,
                     max_sub_steps=8)
        states += _feed(monitor, chunk.samples, t0)
    before = next(s.outliers for s in states if s.stamp_ns * 1e-9 > CHUNK - CONFIG.block_s)
    assert states[-1].outliers - before < 0.02 * (states[-1].samples - CHUNK)
    assert [a.name for a in states[-1].alarms] == ['wheel_radius_left']
    assert states[-1].alarms[0].detected_ns * 1e-9 < CHUNK + 2.5 * CONFIG.block_s


def test_a_slow_ramp_is_found_early_and_blamed_on_its_parameter_alone():
    # −1 %/h on the left radius from 10 min on (issue 19: found before 0.5 %); the ramp goes
    # on after the alarm. (These samples do not show the second alarm on the wheel base that
    # the simulated drives did before the ramp term of the attribution; the benchmark does.)
    rng = np.random.default_rng(8)
    monitor = DriftMonitor(_reference(rng), CONFIG)
    ramp_start_s, rate_per_s = 600.0, -0.01 / 3600.0
    # Half this file's noise: about the simulated robot's (its full drives, in
    # benchmarks/monitor_sim.py, find the ramp at 0.1 %).
    noise = 0.5 * NOISE
    states = []
    for t0 in range(0, 6300, 60):
        params = TRUE_PARAMS.copy()
        params[0] *= 1.0 + rate_per_s * max(0.0, t0 - ramp_start_s)
        chunk = draw(rng, 60, params=params, kinds=NAVIGATION, noise_std=noise,
                     outlier_fraction=0.02)
        states += _feed(monitor, chunk.samples, t0)
    alarms = {a.name: a for s in states for a in s.alarms}
    assert set(alarms) == {'wheel_radius_left'}
    reached = -rate_per_s * (alarms['wheel_radius_left'].detected_ns * 1e-9 - ramp_start_s)
    assert reached < 0.005


#: A matcher that turns every translation by 0.8 of the yaw's design size: the laser yaw
#: looks off by as much (CUSUMs tuned to a step of one design size drift up at more than
#: half of it).
TURNED_MATCHES = np.array([0.8 * DESIGN[5] if t == 'translation_turn' else 0.0
                           for t in BIAS_TERMS])
#: A monitor that knows the matcher may be off so much (1σ).
TURNED_FLOOR = MatchingFloor(translation_fraction=0.8 * DESIGN[5])


def test_a_common_matcher_bias_within_the_floor_is_no_alarm():
    """The floor's β in the anchor's state: a bias common to every block is learnt, not
    accumulated by the CUSUMs. Without it the same bias alarms (the test can fail)."""
    # A reference from a long calibration drive: its σ (0.02 design sizes) far below the
    # bias's effect, which it therefore cannot take up.
    reference = _reference(np.random.default_rng(31), std_design=0.02)
    _, with_floor = _run(31, 3600.0, reference=reference, bias=TURNED_MATCHES,
                         floor=TURNED_FLOOR)
    assert not any(s.alarms for s in with_floor)
    assert all(abs(p.z) < Z_TOLERANCE for p in with_floor[-1].parameters)
    _, without = _run(31, 3600.0, reference=reference, bias=TURNED_MATCHES,
                      floor=MatchingFloor())
    assert any(s.alarms for s in without)
