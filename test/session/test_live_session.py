"""The live session (session/live.py) without DDS, fed a simulated drive as the node feeds
it: a freeze sets scans aside and counts them, and resuming starts a new keyframe chain; a
reset drops everything, an estimate in flight included; the automatic save is due once per
reset."""
from __future__ import annotations

import sys
import threading

import pytest
from live_feed import WAIT_S, feed, live_session, reset, seconds, state

from odom_laser_calib.core.time_offset import calibrate_with_time_offset
from odom_laser_calib.sim.stream import ScanEvent

#: The drive's parts: collecting until FREEZE_S, frozen until RESUME_S, collecting after
#: [s]. The pause is shorter than frontend.JUMP_AHEAD_MIN_S (a longer one is a jump of the
#: scans' timeline), so that scans counted missing over it would show.
FREEZE_S, RESUME_S = 10.0, 16.0
#: Fewest samples a 10 s part of the drive gives (about 11 on seed 5).
MIN_PART_SAMPLES = 5



def _scans(events) -> list[ScanEvent]:
    return [ev for ev in events if isinstance(ev, ScanEvent)]


def test_scans_while_frozen_are_ignored_and_counted_and_resuming_starts_a_new_chain(
        session, stream):
    before, frozen, after = (seconds(stream, 0.0, FREEZE_S), seconds(stream, FREEZE_S, RESUME_S),
                             seconds(stream, RESUME_S))
    feed(session, before)
    n_before = session.pipeline.status().n_samples
    assert n_before >= MIN_PART_SAMPLES

    session.freeze(True)
    assert session.pipeline.frozen
    feed(session, frozen)
    assert session.pipeline.ignored['scans_while_frozen'] == len(_scans(frozen))
    assert session.pipeline.status().n_samples == n_before
    assert state(session)[0] == 'frozen'

    session.freeze(False)
    feed(session, after)
    assert session.pipeline.status().n_samples >= n_before + MIN_PART_SAMPLES
    assert session.pipeline.received['scan'] == len(_scans(stream))
    # Set aside on purpose, not lost: no scan missing, no stamp jump and no interval over
    # an odometry gap across the pause.
    _, _, values = state(session)
    assert values['ignored.scans_while_frozen'] == str(len(_scans(frozen)))
    assert not [k for k in values if k.startswith('missing.') or 'jump' in k or 'gap' in k], \
        values
    # A new chain: no sample's interval spans the pause.
    paused = _scans(frozen)[0].stamp_ns, _scans(after)[0].stamp_ns
    spanning = [s for s in session.pipeline.samples(wait=False)
                if s.start_ns < paused[1] and s.start_ns + s.duration_s * 1e9 > paused[0]]
    assert spanning == []


@pytest.fixture
def estimate_held(monkeypatch):
    """The first estimate (a periodic one, in the ICP worker's thread) waits in the solver
    until ``release`` is set: ``started`` and ``finished`` say where it is. Patched wherever
    the package calls the solver from."""
    started, release, finished = threading.Event(), threading.Event(), threading.Event()

    def held(*args, **kwargs):
        if not started.is_set():
            started.set()
            assert release.wait(WAIT_S)
            try:
                return calibrate_with_time_offset(*args, **kwargs)
            finally:
                finished.set()
        return calibrate_with_time_offset(*args, **kwargs)

    patched = 0
    for name, module in list(sys.modules.items()):
        if name.startswith('odom_laser_calib.') and \
                getattr(module, 'calibrate_with_time_offset', None) is calibrate_with_time_offset:
            monkeypatch.setattr(module, 'calibrate_with_time_offset', held)
            patched += 1
    assert patched
    yield started, release, finished
    release.set()


def test_a_reset_drops_the_estimate_in_flight_and_every_count_and_sample(
        stream, estimate_held):
    started, release, finished = estimate_held
    session = live_session(stream)
    try:
        # wait_idle would wait for the held estimate: feed until it has started.
        scans = feed(session, stream, until=started.is_set)
        assert started.wait(WAIT_S) and scans < len(_scans(stream))
        assert session.pipeline.status().result is None
        session.freeze(True)
        reset(session)  # done is called while the estimate is still in the solver
        assert not finished.is_set()
        assert session.epoch == 1 and not session.pipeline.frozen
        pipeline = session.pipeline
        assert pipeline.status().n_samples == 0 and pipeline.samples(wait=False) == []
        assert pipeline.all_counts() == {} and sum(pipeline.received_counts().values()) == 0
        assert session.pipeline.ignored['scans_while_frozen'] == 0

        release.set()
        assert finished.wait(WAIT_S) and session.pipeline.wait_idle(WAIT_S)
        status = session.pipeline.status()
        assert status.result is None and status.n_samples == 0, 'a pre-reset estimate shows'
        assert state(session)[0] == 'collecting'

        feed(session, seconds(stream, FREEZE_S))  # collects again, and estimates
        status = session.pipeline.status()
        assert status.n_samples >= MIN_PART_SAMPLES and status.result is not None
        assert status.result.n_samples <= status.n_samples
    finally:
        release.set()
        session.stop()


def test_the_automatic_save_is_due_once_per_reset_and_never_while_frozen(session):
    assert not session.auto_save_due(False)
    session.freeze(True)
    assert not session.auto_save_due(True)  # frozen: not due, and not used up
    session.freeze(False)
    assert session.auto_save_due(True)
    assert not session.auto_save_due(True)
    session.freeze(True)
    session.freeze(False)
    assert not session.auto_save_due(True), 'once per epoch, not once per freeze'
    reset(session)
    assert session.epoch == 1
    assert not session.auto_save_due(False)  # disabled: not used up either
    assert session.auto_save_due(True)
    assert not session.auto_save_due(True)
