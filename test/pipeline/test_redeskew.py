"""The provisional-δ re-deskew at its limits (core.provisional_deskew): the keyframe cap at
cap − 1, cap and cap + 1 keyframes, and the 50 % rule that decides which samples count."""
from __future__ import annotations

import numpy as np
import pytest

from odom_laser_calib.core.provisional_deskew import (
    MAX_KEYFRAMES,
    MAX_LEFT_OUT,
    ProvisionalDeskew,
    deskewed_otherwise,
)
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.pipeline.calibrator import edge_grid
from odom_laser_calib.pipeline.collector import SampleCollector
from odom_laser_calib.pipeline.frontend import Frontend
from odom_laser_calib.pipeline.keyframes import Decision
from odom_laser_calib.sim.config import SimConfig
from odom_laser_calib.sim.stream import OdomEvent, ScanEvent, generate

#: δ the scans are deskewed with before it is known, and the one it is determined at [s].
PROVISIONAL_S, DETERMINED_S = 0.0, 0.020
TOLERANCE_S = 0.002
#: A small cap for the collector tests (the real one is checked on the policy alone).
CAP = 5
DRIVE_S = 12.0


def test_the_cap_keeps_cap_keyframes_and_turns_away_the_next():
    for n in (MAX_KEYFRAMES - 1, MAX_KEYFRAMES, MAX_KEYFRAMES + 1):
        policy: ProvisionalDeskew[int] = ProvisionalDeskew()
        kept = [policy.keep(k, offset_s=PROVISIONAL_S, provisional=True) for k in range(n)]
        assert sum(kept) == len(policy) == min(n, MAX_KEYFRAMES), n
        assert kept[-1] is (n <= MAX_KEYFRAMES)
        assert policy.beyond_cap == max(n - MAX_KEYFRAMES, 0)
        assert policy.settle(DETERMINED_S, TOLERANCE_S) == list(range(min(n, MAX_KEYFRAMES)))
        assert len(policy) == 0 and policy.offset_s is None


def test_keyframes_are_kept_from_the_first_provisional_one_and_settled_beyond_the_tolerance():
    policy: ProvisionalDeskew[str] = ProvisionalDeskew()
    assert not policy.keep('determined before', offset_s=0.0, provisional=False)
    assert policy.keep('first', offset_s=PROVISIONAL_S, provisional=True)
    assert policy.keep('then determined', offset_s=DETERMINED_S, provisional=False)
    assert policy.offset_s == PROVISIONAL_S  # the first kept one's
    # Exactly the tolerance away: close enough, let go.
    assert policy.settle(PROVISIONAL_S + TOLERANCE_S, TOLERANCE_S) == []
    assert len(policy) == 0
    policy.keep('first', offset_s=PROVISIONAL_S, provisional=True)
    assert policy.settle(PROVISIONAL_S + 1.05 * TOLERANCE_S, TOLERANCE_S) == ['first']


@pytest.mark.parametrize('n_off', [4, 5, 6])
def test_samples_deskewed_otherwise_are_left_out_up_to_half(n_off):
    """10 samples: 4 (below half) and 5 (half) are left out, 6 (above) are not."""
    n = 10
    assert MAX_LEFT_OUT * n == 5
    offsets = np.full(n, DETERMINED_S)
    offsets[:n_off] = PROVISIONAL_S
    offsets[-1] = np.nan if n_off < n - 1 else offsets[-1]  # unknown: counts as not otherwise
    mask = deskewed_otherwise(offsets, DETERMINED_S, TOLERANCE_S)
    if n_off <= 5:
        assert mask is not None and mask.sum() == n_off and mask[:n_off].all()
    else:
        assert mask is None


def test_the_tolerance_decides_which_samples_were_deskewed_otherwise():
    offsets = np.array([0.0, TOLERANCE_S, -TOLERANCE_S, 1.05 * TOLERANCE_S, 0.0, 0.0])
    mask = deskewed_otherwise(offsets, 0.0, TOLERANCE_S)
    assert mask is not None and mask.tolist() == [False, False, False, True, False, False]
    assert deskewed_otherwise(None, 0.0, TOLERANCE_S) is None
    assert deskewed_otherwise(np.zeros(6), 0.0, TOLERANCE_S) is None  # none: nothing out


@pytest.fixture(scope='module')
def chain():
    """Consecutive keyframe jobs of a short simulated drive, and the configs."""
    stream = generate(DRIVE_S, SimConfig(seed=3))
    configs = build_configs({'odometry.nominal_wheel_radius': stream.nominal['wheel_radius'],
                             'odometry.nominal_wheel_base': stream.nominal['wheel_base']})
    grid = edge_grid(configs['time_offset'])  # odometry around each scan, as the node keeps
    frontend = Frontend(configs['odometry'], configs['keyframes'], configs['input'],
                        margin_s=grid.half_width_s)
    jobs = []
    for ev in stream:
        if isinstance(ev, OdomEvent):
            jobs += frontend.add_pose(ev.stamp_ns, ev.pose)
        elif isinstance(ev, ScanEvent):
            jobs += frontend.add_scan(ev.scan)
    jobs = jobs[1:]
    assert len(jobs) >= CAP + 2
    assert all(j.decision is Decision.KEYFRAME for j in jobs)
    for before, after in zip(jobs, jobs[1:]):
        assert after.reference_stamp_ns == before.scan.stamp_ns
    params = np.array([stream.truth[k] for k in PARAM_NAMES])
    return jobs, configs, params, grid


@pytest.mark.parametrize('n', [CAP - 1, CAP, CAP + 1])
def test_the_collector_redeskews_up_to_the_cap_and_the_chain_goes_on(chain, n):
    """n provisional keyframes, then δ determined, then one more keyframe: the first
    min(n, cap) are deskewed again, the rest keep the provisional δ, and the next keyframe
    still makes a sample (the chain goes on from the last keyframe, not the cap's)."""
    jobs, configs, params, grid = chain
    collector = SampleCollector(scan_config=configs['scan'], icp_config=configs['icp'],
                                edge_grid=grid, provisional=ProvisionalDeskew(max_keyframes=CAP),
                                deskew_tolerance_s=TOLERANCE_S)
    outcomes = [collector.process(job, params, time_offset_s=PROVISIONAL_S, provisional=True)
                for job in jobs[:n]]
    assert outcomes == ['reference'] + ['sample'] * (n - 1)
    redone = collector.settle_offset(params, DETERMINED_S)
    assert redone == min(n, CAP) - 1 == collector.counts['samples_redeskewed']
    assert collector.process(jobs[n], params, time_offset_s=DETERMINED_S) == 'sample'
    assert collector.counts['interval_chain_mismatch'] == 0
    offsets = [s.deskew_offset_s for s in collector.samples]
    assert [s.start_ns for s in collector.samples] == [j.scan.stamp_ns for j in jobs[:n]]
    # Each sample records its older scan's δ: redone up to the cap's last keyframe.
    expected = [DETERMINED_S] * (min(n, CAP) - 1) + [PROVISIONAL_S] * (n - min(n, CAP)) + \
        [DETERMINED_S if n <= CAP else PROVISIONAL_S]
    assert offsets == pytest.approx(expected)
