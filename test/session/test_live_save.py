"""``~/save`` of the live session (session/live.py) without DDS, on a simulated drive fed as
the node feeds it: a save writes calibration.yaml and samples.jsonl and freezes the session;
a save failing for any reason (an unwritable directory, a full disk, too few samples, an
implausible result, an internal error) keeps the samples, leaves the session frozen or
collecting as it found it and says what to do, and a later save succeeds; a forced save of
an implausible result is written and says that it is not plausible (so the node does not
publish it)."""
from __future__ import annotations

import errno

import pytest
import yaml
from live_feed import feed, live_session, save, seconds, state

import odom_laser_calib.session.save as save_module
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.io.samples_file import read_samples
from odom_laser_calib.sim import SimConfig, generate
from odom_laser_calib.sim.stream import ScanEvent

DRIVE_S = 30.0
#: Fewest samples the drive gives (about 40 on seed 5).
MIN_DRIVE_SAMPLES = 25
#: |saved − truth| within this many reported σ.
SIGMA_TOL = 4.0
#: Data too short for an estimate (fewer samples than estimator.min_samples) [s].
SHORT_S = 3.0
#: The wheel diameter given as the nominal radius [m]: with joint states (absolute wheel
#: angles) the radii come out about half of it, which the plausibility gate refuses.
DIAMETER_AS_RADIUS_M = 0.1
#: The implausible radii are below this fraction of that nominal (0.49× / 0.51×).
HALF_NOMINAL = 0.6


@pytest.fixture(scope='module')
def stream():
    return generate(DRIVE_S, SimConfig(seed=5, scan_beams=180))


@pytest.fixture
def session(stream):
    session = live_session(stream)
    yield session
    session.stop()


#: No estimate while collecting (the save makes its own): half the time of a feed.
SAVE_ONLY = {'estimator.update_period': 3600.0}


def _implausible_session(stream, **overrides):
    return live_session(stream, **{'odometry.source': 'joint_states',
                                   'odometry.nominal_wheel_radius': DIAMETER_AS_RADIUS_M},
                        **overrides)


def test_a_save_writes_the_files_freezes_and_says_saved(session, stream, tmp_path):
    feed(session, stream)
    status = session.worker_status()
    assert status.n_samples >= MIN_DRIVE_SAMPLES

    saved = save(session, tmp_path)
    assert saved.success, saved.message
    path = tmp_path / 'calibration.yaml'
    assert saved.message == str(path) and saved.plausible
    doc = yaml.safe_load(path.read_text())
    assert [doc[n] for n in PARAM_NAMES] == pytest.approx(list(saved.result.estimate.params),
                                                          rel=1e-9)
    assert doc['samples_used'] == saved.result.n_inliers <= status.n_samples
    for name in PARAM_NAMES:
        assert abs(doc[name] - stream.truth[name]) < SIGMA_TOL * doc['std'][name], name
    samples, meta = read_samples(tmp_path / 'samples.jsonl')
    assert len(samples) == status.n_samples == len(session.samples())
    assert meta['source'] == '/odom_laser_calib ~/save'
    assert saved.stamp_ns == session.worker_status().last_stamp_ns == status.last_stamp_ns
    assert 0 < saved.stamp_ns <= stream.events[-1].stamp_ns

    # Frozen by the save: scans are set aside, and the status names the file.
    assert session.frozen
    state_, advice, values = state(session, tmp_path)
    assert state_ == 'frozen' and advice.startswith(f'saved {path}; ')
    assert values['last_save'] == str(path)
    late = seconds(stream, DRIVE_S - 1.0)
    feed(session, late)
    assert session.ignored('scans_while_frozen') == sum(isinstance(e, ScanEvent) for e in late)
    assert session.worker_status().n_samples == status.n_samples
    session.freeze(True)  # asked for while frozen: the freeze keeps its reason
    assert state(session)[1].startswith(f'saved {path}; ')
    session.freeze(False)
    session.freeze(True)  # a freeze of its own: no longer the save's
    state_, advice, values = state(session)
    assert state_ == 'frozen' and 'saved' not in advice and values['last_save'] == str(path)


def _unwritable(tmp_path):
    blocker = tmp_path / 'not_a_directory'
    blocker.write_text('x')
    return blocker / 'out'


def _disk_full(*args, **kwargs):
    raise OSError(errno.ENOSPC, 'No space left on device')


def _broken(*args, **kwargs):
    raise RuntimeError('unexpected in the writer')


#: Each failure, and what its answer says of it.
FAILURES = {
    'unwritable_directory': 'output.directory',
    'disk_full': 'No space left on device',
    'internal_error': 'internal error RuntimeError: unexpected in the writer',
    'too_few_samples': 'motion samples',
    'implausible': 'ros2 param set /odom_laser_calib output.save_implausible true',
}


@pytest.mark.parametrize('failure', list(FAILURES))
def test_a_failed_save_keeps_the_samples_and_the_freeze_state_and_a_later_save_succeeds(
        failure, stream, tmp_path, monkeypatch):
    session = _implausible_session(stream, **SAVE_ONLY) if failure == 'implausible' else \
        live_session(stream, **SAVE_ONLY)
    directory = _unwritable(tmp_path) if failure == 'unwritable_directory' else tmp_path
    writer = {'disk_full': _disk_full, 'internal_error': _broken}.get(failure)
    if writer is not None:
        monkeypatch.setattr(save_module, 'save_outputs', writer)
    try:
        feed(session, seconds(stream, 0.0, SHORT_S) if failure == 'too_few_samples' else stream,
             source='joint_states' if failure == 'implausible' else 'odom')
        n = session.worker_status().n_samples
        assert n > 0
        for frozen in (False, True):
            session.freeze(frozen)
            failed = save(session, directory)
            assert not failed.success and failed.result is None and not failed.plausible
            assert failed.message.startswith('not saved: ')
            assert FAILURES[failure] in failed.message, failed.message
            assert f'{n} samples are kept' in failed.message, failed.message
            assert session.frozen == frozen
            assert ('stays frozen' in failed.message and '~/freeze false' in failed.message) \
                if frozen else ('collects again' in failed.message), failed.message
            assert session.worker_status().n_samples == len(session.samples()) == n
            assert not list(tmp_path.rglob('calibration.yaml'))
            state_, advice, _ = state(session)
            assert (state_ == 'frozen') == frozen and not advice.startswith('saved')

        # What the message says to do, done: the next save writes every sample.
        monkeypatch.undo()
        if failure == 'too_few_samples':
            session.freeze(False)
            feed(session, seconds(stream, SHORT_S))
            n = session.worker_status().n_samples
        saved = save(session, tmp_path, save_implausible=failure == 'implausible')
        assert saved.success and saved.message.startswith(str(tmp_path / 'calibration.yaml'))
        assert session.frozen and saved.plausible == (failure != 'implausible')
        samples, _ = read_samples(tmp_path / 'samples.jsonl')
        assert len(samples) == n >= saved.result.n_inliers
    finally:
        session.stop()


def test_a_forced_implausible_save_is_written_and_says_it_is_not_plausible(stream, tmp_path):
    """The files are the user's to inspect; ``plausible`` false is what keeps the node from
    publishing the result on the latched ~/calibration, and the answer says so."""
    session = _implausible_session(stream)
    try:
        feed(session, stream, source='joint_states')
        status = session.worker_status()
        assert status.plausibility is not None and not status.plausibility.ok
        assert state(session)[0] == 'implausible'

        saved = save(session, tmp_path, save_implausible=True)
        assert saved.success and not saved.plausible
        path = tmp_path / 'calibration.yaml'
        assert saved.message.startswith(f'{path}: saved although implausible: ')
        assert 'not the diameter' in saved.message and 'not published' in saved.message
        doc = yaml.safe_load(path.read_text())
        assert doc['wheel_radius_left'] < HALF_NOMINAL * DIAMETER_AS_RADIUS_M
        assert doc['wheel_radius_right'] < HALF_NOMINAL * DIAMETER_AS_RADIUS_M
        assert doc['wheel_radius_left'] == pytest.approx(saved.result.estimate.params[0],
                                                         rel=1e-9)
        samples, _ = read_samples(tmp_path / 'samples.jsonl')
        assert len(samples) == status.n_samples
        assert session.frozen and state(session)[1].startswith(f'saved {path}; ')
    finally:
        session.stop()
