"""Calibration from recorded bags: simulated drives written as rosbag2 (sqlite3, mcap) and
ROS 1 bags, read back through the node's pipeline, checked against the ground truth; the
errors for unusable bags and params files; the ``bag`` and ``simulate-bag`` verbs."""
from __future__ import annotations

import builtins
import dataclasses
import io
import json
import sys

import numpy as np
import pytest
import yaml

from odom_laser_calib.cli.bag import ProgressBar
from odom_laser_calib.cli.main import EXIT_BAD_INPUT, EXIT_OK, EXIT_UNSOLVABLE, main
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.io.bag import (
    LASER_SCAN_TYPE,
    ODOMETRY_TYPE,
    BagReadError,
    EmptyBagError,
    InputBag,
    MissingTopicError,
    NoBagReaderError,
    TopicInfo,
    UnusableMessagesError,
    WrongMessageTypeError,
    default_output_directory,
)
from odom_laser_calib.io.bag_truth import read_truth, truth_sidecar_path
from odom_laser_calib.io.params_file import (
    ParamsFileError,
    load_params_file,
    parse_params,
)
from odom_laser_calib.io.samples_file import read_samples
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.session.bag import bag_configs, calibrate_bag
from odom_laser_calib.sim import OdomEvent, ScanEvent, SimConfig, generate
from odom_laser_calib.sim.bag import SimBagError, write_sim_bag

#: Every parameter within this many reported σ of the simulator's truth.
SIGMA_TOL = 4.0
#: A bag gives the live pipeline's estimate up to float rounding of the quaternion yaw [σ].
SAME_AS_LIVE_TOL_SIGMA = 1e-6
DRIVE_S = 100.0
SEED = 3
#: Fewest samples a 100 s drive gives (about 1.5 per second).
MIN_SAMPLES = 100
FORMATS = ('sqlite3', 'mcap', 'ros1')


def _bag_name(fmt: str) -> str:
    return f'drive_{fmt}.bag' if fmt == 'ros1' else f'drive_{fmt}'


@pytest.fixture(scope='module')
def stream():
    return generate(DRIVE_S, SimConfig(seed=SEED))


@pytest.fixture(scope='module')
def bags(stream, tmp_path_factory):
    root = tmp_path_factory.mktemp('bags')
    return {fmt: write_sim_bag(root / _bag_name(fmt), stream, fmt=fmt).path for fmt in FORMATS}


def _truth(stream) -> np.ndarray:
    return np.array([stream.truth[n] for n in PARAM_NAMES])


def _assert_within_sigma(result, stream) -> None:
    err = (result.estimate.params - _truth(stream)) / result.estimate.std
    assert np.all(np.abs(err) < SIGMA_TOL), dict(zip(PARAM_NAMES, err.round(2)))
    assert result.n_samples >= MIN_SAMPLES
    assert result.observability.sufficient, result.observability.to_dict()


@pytest.mark.parametrize('fmt', FORMATS)
def test_bag_calibrates_to_the_ground_truth(bags, stream, fmt):
    run = calibrate_bag(bags[fmt], build_configs({}))
    _assert_within_sigma(run.result, stream)
    n_odom, n_scan = len(stream.of_type(OdomEvent)), len(stream.of_type(ScanEvent))
    assert run.messages == {'/odom': n_odom, '/scan': n_scan}
    assert run.counts['samples_collected'] == run.result.n_samples == len(run.samples)
    assert run.context.laser_frame == SimConfig().laser_frame_id
    assert run.result.observability.recorded  # its advice: what to record next time
    assert read_truth(bags[fmt]) == pytest.approx(dict(stream.truth))


def test_bag_gives_the_live_pipelines_estimate(bags, stream):
    """The same Calibrator fed the events directly, with the float32 fields LaserScan has,
    and re-estimating at the bag's cadence (``bag_configs``)."""
    def f32(v: float) -> float:
        return float(np.float32(v))

    calibrator = Calibrator(bag_configs(build_configs({})), threaded=False)
    for ev in stream:
        if isinstance(ev, OdomEvent):
            calibrator.add_odometry_pose(ev.stamp_ns, ev.pose)
        elif isinstance(ev, ScanEvent):
            s = ev.scan
            calibrator.add_scan(dataclasses.replace(
                s, ranges_m=s.ranges_m.astype(np.float32), angle_min_rad=f32(s.angle_min_rad),
                angle_increment_rad=f32(s.angle_increment_rad),
                time_increment_s=f32(s.time_increment_s), scan_time_s=f32(s.scan_time_s),
                range_min_m=f32(s.range_min_m), range_max_m=f32(s.range_max_m)))
    live = calibrator.final_estimate(calibrator.samples(wait=False), refine=True)
    run = calibrate_bag(bags['mcap'], build_configs({}))
    assert run.result.n_samples == live.n_samples
    diff = (run.result.estimate.params - live.estimate.params) / live.estimate.std
    assert np.all(np.abs(diff) < SAME_AS_LIVE_TOL_SIGMA), diff


def _without(monkeypatch, *libraries: str) -> None:
    """Importing ``libraries`` (and their submodules) fails, as where they are not
    installed; the ROS reader module is imported afresh."""
    real_import = builtins.__import__

    def refusing(name, *args, **kwargs):
        if name.split('.')[0] in libraries:
            raise ImportError(f'No module named {name!r} (the test)')
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, '__import__', refusing)
    monkeypatch.delitem(sys.modules, 'odom_laser_calib.io.rosbag2_py_reader', raising=False)


class _StandInReader:
    """In place of rosbag2_py's reader (not installable here): what it was opened with."""

    opened: list = []
    fails = False

    def __init__(self, path):
        if self.fails:
            raise RuntimeError('failed to open the storage (the test)')
        self.opened.append(path)
        self.topics = {'/odom': TopicInfo(frozenset({ODOMETRY_TYPE}), 3),
                       '/scan': TopicInfo(frozenset({LASER_SCAN_TYPE}), 2)}

    def messages(self, names):
        return iter(())

    def close(self):
        pass


def test_without_rosbags_rosbag2_bags_are_read_by_rosbag2_py(bags, monkeypatch):
    module = type(sys)('odom_laser_calib.io.rosbag2_py_reader')
    module.Rosbag2PyReader = _StandInReader
    _without(monkeypatch, 'rosbags')
    monkeypatch.setitem(sys.modules, module.__name__, module)
    monkeypatch.setattr(_StandInReader, 'opened', [])
    storage_file = next(bags['mcap'].glob('*.mcap'))
    with InputBag(storage_file, joint_states=False) as bag:
        assert bag.total == 5 and list(bag.messages()) == []
    assert _StandInReader.opened == [bags['mcap']]  # the bag's directory
    monkeypatch.setattr(_StandInReader, 'fails', True)
    with pytest.raises(BagReadError, match='cannot read bag .*: RuntimeError: failed to open'):
        InputBag(bags['mcap'], joint_states=False).__enter__()


def test_without_a_bag_library_the_bag_verbs_say_in_one_line_how_to_get_one(
        bags, tmp_path, monkeypatch, capsys):
    _without(monkeypatch, 'rosbags', 'rosbag2_py')
    with pytest.raises(NoBagReaderError):
        InputBag(bags['sqlite3'], joint_states=False).__enter__()
    for args, expected in (
            (['bag', str(bags['sqlite3'])], "reading bags needs rosbags (pip install "
             "rosbags==0.11.9 in a venv) or ROS 2's rosbag2_py (sudo apt install "
             'ros-jazzy-rosbag2-py'),
            (['bag', str(bags['ros1'])], 'is a ROS 1 bag: reading it needs rosbags (pip '
             'install rosbags==0.11.9 in a venv)'),
            (['simulate-bag', str(tmp_path / 'new')], 'writing bags needs rosbags (pip '
             'install rosbags==0.11.9 in a venv)')):
        assert main(args) == EXIT_BAD_INPUT
        err = capsys.readouterr().err
        assert expected in err and err.count('\n') == 1, err


def test_joint_states_source(bags, stream):
    run = calibrate_bag(bags['sqlite3'], build_configs({'odometry.source': 'joint_states'}))
    _assert_within_sigma(run.result, stream)
    assert set(run.messages) == {'/joint_states', '/scan'}
    assert run.counts.get('joint_states_invalid', 0) == 0


def test_wrong_joint_names_say_which_joints_there_are(bags):
    configs = build_configs({'odometry.source': 'joint_states',
                             'odometry.left_wheel_joint': 'wheel_l'})
    with pytest.raises(UnusableMessagesError) as info:
        calibrate_bag(bags['ros1'], configs)
    assert "'wheel_l'" in str(info.value) and 'left_wheel_joint' in str(info.value)


def test_wrong_base_frame_is_explained(bags):
    with pytest.raises(UnusableMessagesError, match="child_frame_id 'base_link' is not "
                                                    "base_frame 'base_footprint'"):
        calibrate_bag(bags['mcap'], build_configs({'base_frame': 'base_footprint'}))


def test_missing_topic_lists_the_topics_in_the_bag(bags):
    with pytest.raises(MissingTopicError) as info:
        calibrate_bag(bags['sqlite3'], build_configs({}), odom_topic='/wheel_odom')
    text = str(info.value)
    assert '/wheel_odom' in text
    for listed in ('/odom', '/joint_states', '/scan', 'nav_msgs/msg/Odometry',
                   'sensor_msgs/msg/JointState', 'sensor_msgs/msg/LaserScan'):
        assert listed in text, text


def test_topic_names_without_a_leading_slash_are_found(bags, stream):
    run = calibrate_bag(bags['ros1'], build_configs({}), odom_topic='odom', scan_topic='scan')
    assert run.messages['/scan'] == len(stream.of_type(ScanEvent))


def test_wrong_message_type_names_expected_and_found(bags):
    with pytest.raises(WrongMessageTypeError) as info:
        calibrate_bag(bags['mcap'], build_configs({}), scan_topic='/odom')
    text = str(info.value)
    assert 'expected sensor_msgs/msg/LaserScan' in text and 'nav_msgs/msg/Odometry' in text


def test_empty_bag(tmp_path):
    path = write_sim_bag(tmp_path / 'empty', [], fmt='sqlite3').path
    with pytest.raises(EmptyBagError, match='no messages'):
        calibrate_bag(path, build_configs({}))


def test_topic_without_messages(stream, tmp_path):
    odom_only = [ev for ev in stream.events[:500] if isinstance(ev, OdomEvent)]
    path = write_sim_bag(tmp_path / 'no_scans.bag', odom_only, fmt='ros1').path
    with pytest.raises(EmptyBagError, match='/scan'):
        calibrate_bag(path, build_configs({}))


def _write(path, data: bytes):
    path.write_bytes(data)
    return path


@pytest.mark.parametrize('make, expected', [
    (lambda d: d / 'nowhere', 'does not exist'),
    (lambda d: d, 'without metadata.yaml'),
    (lambda d: _write(d / 'junk.bag', b'not a bag at all'), 'cannot read bag'),
    (lambda d: _write(d / 'notes.txt', b'hello'), 'is not a bag'),
    (lambda d: _write(d / 'renamed', b'#ROSBAG V2.0\n' + bytes(64)), 'does not end in .bag'),
    (lambda d: (d / 'metadata.yaml').write_text('a: [') and d, 'cannot read bag'),
])
def test_unreadable_paths(tmp_path, make, expected):
    with pytest.raises(BagReadError, match=expected):
        calibrate_bag(make(tmp_path), build_configs({}))


def test_default_output_directory(tmp_path):
    assert default_output_directory(tmp_path / 'run' / 'drive') == tmp_path / 'run' / \
        'drive_calibration'
    assert default_output_directory(tmp_path / 'drive.bag') == tmp_path / 'drive_calibration'


# -- params files --------------------------------------------------------------------------
def test_params_file_of_the_package_loads(request):
    root = request.config.rootpath
    values = load_params_file(root / 'config' / 'calibration.yaml')
    assert values['odometry.source'] == 'odom' and values['scan.max_range'] == float('inf')
    assert build_configs(values)['odometry'].nominal_wheel_radius_m == 0.05


def test_params_wildcard_nested_and_node_section_override():
    values = parse_params({'/**': {'ros__parameters': {'use_sim_time': True,
                                                      'odometry': {'nominal_wheel_base': 0.4},
                                                      'icp.max_iterations': 10}},
                           'odom_laser_calib': {'ros__parameters': {'icp.max_iterations': 20}},
                           'simulated_robot': {'ros__parameters': {'duration_s': 5.0}}})
    assert values == {'odometry.nominal_wheel_base': 0.4, 'icp.max_iterations': 20}


def test_unknown_parameters_are_named(tmp_path):
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump({'odom_laser_calib': {'ros__parameters': {
        'odometry.nominal_wheel_radius': 0.05, 'odometry.wheel_radius': 0.05,
        'keyframes.min_distance': 0.3}}}))
    with pytest.raises(ParamsFileError) as info:
        load_params_file(path)
    assert ('of odom_laser_calib: keyframes.min_distance (did you mean keyframes.min_rotation, '
            'keyframes.min_translation?); odometry.wheel_radius (did you mean '
            'odometry.nominal_wheel_radius') in str(info.value)
    assert '; odometry.nominal_wheel_radius' not in str(info.value)


@pytest.mark.parametrize('params, expected', [
    ({'icp.max_iterations': 0}, 'outside'),
    ({'icp.max_iterations': 2.5}, 'integer'),
    ({'odometry.source': 'imu'}, 'one of odom, joint_states'),
    ({'scan.deskew': 'yes'}, 'true or false'),
    ({'calibration.wheel_base': 0.3}, 'results the node sets'),
])
def test_invalid_parameter_values(params, expected):
    with pytest.raises(ParamsFileError, match=expected):
        parse_params({'odom_laser_calib': {'ros__parameters': params}})


def test_params_file_for_another_node():
    with pytest.raises(ParamsFileError, match='no section for node odom_laser_calib'):
        parse_params({'simulated_robot': {'ros__parameters': {'duration_s': 5.0}}})


# -- the command line ----------------------------------------------------------------------
def test_cli_simulate_bag_then_bag(tmp_path, capsys):
    path = tmp_path / 'sim'
    assert main(['simulate-bag', str(path), '--duration', '90', '--format', 'mcap',
                 '--seed', '5']) == EXIT_OK
    assert (path / 'metadata.yaml').is_file()
    assert 'ground truth' in capsys.readouterr().out
    # Recording over an existing bag is refused.
    assert main(['simulate-bag', str(path), '--duration', '5']) == EXIT_BAD_INPUT
    assert 'exists' in capsys.readouterr().err

    params = tmp_path / 'params.yaml'
    params.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'odometry.nominal_wheel_radius': 0.05, 'estimator.refine_on_save': True}}}))
    assert main(['bag', str(path), '--params-file', str(params)]) == EXIT_OK
    captured = capsys.readouterr()
    assert 'err/σ' in captured.out  # the truth recorded with the bag gives the errors
    out = tmp_path / 'sim_calibration'
    assert f'wrote {out / "calibration.yaml"}' in captured.out
    assert '100.0 %' in captured.err  # final progress line (not a terminal: only that one)
    doc = yaml.safe_load((out / 'calibration.yaml').read_text())
    truth = SimConfig(seed=5).truth()
    for name in PARAM_NAMES:
        assert abs(doc[name] - truth[name]) < SIGMA_TOL * doc['std'][name], name
    samples, meta = read_samples(out / 'samples.jsonl')
    assert len(samples) >= doc['samples_used'] >= 0.8 * MIN_SAMPLES
    assert meta['source'].startswith('odom-laser-calib bag')


def test_cli_bag_joint_states_and_output(bags, tmp_path, capsys):
    out = tmp_path / 'out'
    assert main(['bag', str(bags['ros1']), '--joint-states-topic', '/joint_states',
                 '--output', str(out), '--no-progress']) == EXIT_OK
    captured = capsys.readouterr()
    assert 'odometry from joint_states' in captured.out and captured.err == ''
    assert (out / 'calibration.yaml').is_file() and (out / 'samples.jsonl').is_file()


def test_cli_bad_input_exits_2(bags, tmp_path, capsys):
    assert main(['bag', str(bags['sqlite3']), '--odom-topic', '/wheel/odom']) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert '/wheel/odom' in err and '/scan' in err and 'sensor_msgs/msg/LaserScan' in err
    params = tmp_path / 'p.yaml'
    params.write_text('odom_laser_calib:\n  ros__parameters:\n    odometry.radius: 1.0\n')
    assert main(['bag', str(bags['sqlite3']), '--params-file', str(params)]) == EXIT_BAD_INPUT
    assert 'odometry.radius' in capsys.readouterr().err
    assert main(['bag', str(tmp_path / 'missing')]) == EXIT_BAD_INPUT
    assert 'does not exist' in capsys.readouterr().err


def test_cli_degenerate_drive_exits_1(tmp_path, capsys):
    path = tmp_path / 'short.bag'
    assert main(['simulate-bag', str(path), '--duration', '3', '--format', 'ros1']) == EXIT_OK
    assert truth_sidecar_path(path).is_file()
    capsys.readouterr()
    assert main(['bag', str(path)]) == EXIT_UNSOLVABLE
    err = capsys.readouterr().err
    assert 'cannot calibrate' in err and 'samples collected' in err
    assert not default_output_directory(path).exists()


def test_write_sim_bag_refuses_bad_paths(tmp_path, stream):
    with pytest.raises(SimBagError, match='end in .bag'):
        write_sim_bag(tmp_path / 'x', stream, fmt='ros1')
    with pytest.raises(SimBagError, match='one of'):
        write_sim_bag(tmp_path / 'x', stream, fmt='db3')  # type: ignore[arg-type]


def test_truth_document_of_a_rosbag2_bag_is_json_in_custom_data(bags):
    meta = yaml.safe_load((bags['sqlite3'] / 'metadata.yaml').read_text())
    custom = meta['rosbag2_bagfile_information']['custom_data']
    assert json.loads(custom['odom_laser_calib.truth'])['truth']['wheel_base'] == \
        SimConfig().true_wheel_base_m


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize('stream_cls, live', [(io.StringIO, False), (_Terminal, True)])
def test_progress_bar(stream_cls, live):
    out = stream_cls()
    bar = ProgressBar('reading x', stream=out)
    for done in (500, 1000):
        bar.update(done, 1000, 7)
    bar.finish()
    text = out.getvalue()
    assert '100.0 % of 1000 messages, 7 samples' in text
    assert text.count('\n') == 1
    assert ('\r' in text) == live
    assert ('50.0 %' in text) == live


def test_cli_refuses_an_implausible_result_unless_forced(bags, tmp_path, capsys):
    """The wheel diameter given as the radius (joint states give absolute wheel angles): the
    gate names the parameter, nothing is written; --force writes it anyway, printing the
    result table once."""
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    odometry.nominal_wheel_radius: 0.1\n')
    out = tmp_path / 'out'
    args = ['bag', str(bags['mcap']), '--joint-states-topic', '/joint_states', '--params-file',
            str(params), '--output', str(out), '--no-progress']
    assert main(args) == EXIT_UNSOLVABLE
    err = capsys.readouterr().err
    assert 'implausible' in err and 'odometry.nominal_wheel_radius' in err
    assert 'not the diameter' in err and '--force' in err
    assert not out.exists()
    assert main(args + ['--force']) == EXIT_OK
    got = capsys.readouterr()
    assert 'written anyway' in got.err
    assert (out / 'calibration.yaml').is_file()
    # One policy, one print: the table once (it was printed twice, to stderr and stdout).
    assert (got.out + got.err).count('scan-matching noise') == 1, got
