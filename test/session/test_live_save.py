"""``~/save`` of the live session (session/live.py) without DDS, on a simulated drive fed as
the node feeds it: a save writes calibration.yaml and samples.jsonl and freezes the session;
a save failing for any reason (an unwritable directory, a full disk, an internal error,
too few samples, an implausible result) keeps the samples, leaves the session frozen or
collecting as it found it and says what to do, and a later save succeeds; a forced save of
an implausible result is written and says that it is not plausible (so the node does not
publish it)."""
from __future__ import annotations

import errno

import pytest
import yaml
from live_feed import DRIVE_S, feed, live_session, save, seconds, state

import odom_laser_calib.session.save as save_module
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.io.samples_file import read_samples
from odom_laser_calib.sim.stream import ScanEvent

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



#: No estimate while collecting (the save makes its own): half the time of a feed.
SAVE_ONLY = {'estimator.update_period': 3600.0}


def _implausible_session(stream):
    return live_session(stream, **{'odometry.source': 'joint_states',
                                   'odometry.nominal_wheel_radius': DIAMETER_AS_RADIUS_M})


def test_a_save_writes_the_files_freezes_and_says_saved(session, stream, tmp_path):
    feed(session, stream)
    status = session.pipeline.status()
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
    assert len(samples) == status.n_samples == len(session.pipeline.samples(wait=False))
    assert meta['source'] == '/odom_laser_calib ~/save'
    assert saved.stamp_ns == session.pipeline.status().last_stamp_ns == status.last_stamp_ns
    assert 0 < saved.stamp_ns <= stream.events[-1].stamp_ns

    # Frozen by the save: scans are set aside, and the status names the file.
    assert session.pipeline.frozen
    state_, advice, values = state(session, tmp_path)
    assert state_ == 'frozen' and advice.startswith(f'saved {path}; ')
    assert values['last_save'] == str(path)
    late = seconds(stream, DRIVE_S - 1.0)
    feed(session, late)
    assert session.pipeline.ignored['scans_while_frozen'] == \
        sum(isinstance(e, ScanEvent) for e in late)
    assert session.pipeline.status().n_samples == status.n_samples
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


def _fails_as_it_found_it(session, directory, says: str) -> None:
    """A save into ``directory`` fails, saying ``says`` and what to do, while collecting and
    while frozen: the samples stay, the session is left as it was, nothing is written."""
    n = session.pipeline.status().n_samples
    assert n > 0
    for frozen in (False, True):
        session.freeze(frozen)
        failed = save(session, directory)
        assert not failed.success and failed.result is None and not failed.plausible
        assert failed.message.startswith('not saved: ') and says in failed.message, \
            failed.message
        assert f'{n} samples are kept' in failed.message, failed.message
        assert session.pipeline.frozen == frozen
        assert ('stays frozen' in failed.message and '~/freeze false' in failed.message) \
            if frozen else ('collects again' in failed.message), failed.message
        assert session.pipeline.status().n_samples == len(session.pipeline.samples(wait=False)) == n
        assert not (directory / 'calibration.yaml').exists()
        state_, advice, _ = state(session)
        assert (state_ == 'frozen') == frozen and not advice.startswith('saved')


def _saves_every_sample(session, directory, **kwargs):
    saved = save(session, directory, **kwargs)
    assert saved.success and saved.message.startswith(str(directory / 'calibration.yaml'))
    assert session.pipeline.frozen
    samples, _ = read_samples(directory / 'samples.jsonl')
    assert len(samples) == session.pipeline.status().n_samples >= saved.result.n_inliers
    return saved


def test_a_save_failing_to_write_keeps_the_samples_and_the_freeze_state(
        stream, tmp_path, monkeypatch):
    """An unwritable directory, a disk that fills up while writing, an error nobody
    expected; then a save that can write has every sample."""
    session = live_session(stream, **SAVE_ONLY)
    try:
        feed(session, stream)
        _fails_as_it_found_it(session, _unwritable(tmp_path), 'output.directory')
        for writer, says in ((_disk_full, 'No space left on device'),
                             (_broken, 'internal error RuntimeError: unexpected in the writer')):
            monkeypatch.setattr(save_module, 'save_outputs', writer)
            _fails_as_it_found_it(session, tmp_path / 'out', says)
        monkeypatch.undo()
        assert _saves_every_sample(session, tmp_path / 'out').plausible
    finally:
        session.stop()


def test_a_save_of_too_few_samples_keeps_them_and_the_freeze_state(stream, tmp_path):
    session = live_session(stream, **SAVE_ONLY)
    try:
        feed(session, seconds(stream, 0.0, SHORT_S))
        _fails_as_it_found_it(session, tmp_path, 'motion samples')
        session.freeze(False)  # keep driving, as the answer says
        feed(session, seconds(stream, SHORT_S))
        assert _saves_every_sample(session, tmp_path).plausible
    finally:
        session.stop()


def test_an_implausible_result_is_refused_then_forced_written_and_not_plausible(
        stream, tmp_path):
    """Refused as the other failures are; with save_implausible the files are the user's
    to inspect, and ``plausible`` false is what keeps the node from publishing the result
    on the latched ~/calibration; the answer says so."""
    session = _implausible_session(stream)
    try:
        feed(session, stream, source='joint_states')
        status = session.pipeline.status()
        assert status.plausibility is not None and not status.plausibility.ok
        assert state(session)[0] == 'implausible'
        _fails_as_it_found_it(
            session, tmp_path, 'ros2 param set /odom_laser_calib output.save_implausible true')

        saved = _saves_every_sample(session, tmp_path, save_implausible=True)
        assert not saved.plausible
        path = tmp_path / 'calibration.yaml'
        assert saved.message.startswith(f'{path}: saved although implausible: ')
        assert 'not the diameter' in saved.message and 'not published' in saved.message
        doc = yaml.safe_load(path.read_text())
        assert doc['wheel_radius_left'] < HALF_NOMINAL * DIAMETER_AS_RADIUS_M
        assert doc['wheel_radius_right'] < HALF_NOMINAL * DIAMETER_AS_RADIUS_M
        assert doc['wheel_radius_left'] == pytest.approx(saved.result.estimate.params[0],
                                                         rel=1e-9)
        assert state(session)[1].startswith(f'saved {path}; ')
    finally:
        session.stop()
