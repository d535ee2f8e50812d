"""Start-up as a ROS 2 user meets it: the params file for any node name, results and typos in
it, output.directory checks, --help and bad arguments, the launch file and the RViz file."""
from __future__ import annotations

import math
import subprocess
import sys
import types

import pytest
import rclpy
import yaml
from rclpy.context import Context
from rclpy.parameter import Parameter
from repo import ROOT
from ros_harness import DOMAIN_ID, node_process_env

from odom_laser_calib.parameters import PARAMETERS
from odom_laser_calib.ros.node import CalibrationNode
from odom_laser_calib.ros.results import PATH_TOPICS

#: A node process imports numpy, scipy and cv2: slow on a loaded machine [s].
PROCESS_TIMEOUT_S = 120


def _node(tmp_path, text: str | None = None, ros_args: tuple[str, ...] = (), **overrides):
    """A CalibrationNode in its own context, from a params file ``text`` and ``ros_args``."""
    args = ['--ros-args', *ros_args]
    if text is not None:
        params = tmp_path / 'params.yaml'
        params.write_text(text)
        args += ['--params-file', str(params)]
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID, args=args)
    try:
        return CalibrationNode(context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in overrides.items()]), context
    except Exception:
        rclpy.try_shutdown(context=context)
        raise


def _close(node, context) -> None:
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def test_the_params_file_applies_to_a_renamed_node_in_a_namespace(tmp_path, capfd):
    """Keyed /**: applied with -r __node:=calib -r __ns:=/robot1; a calibration.* value in it
    (a `ros2 param dump` of an earlier run) is ignored with a warning."""
    text = (ROOT / 'config' / 'calibration.yaml').read_text()
    assert text.count('odometry.nominal_wheel_base: 0.3 ') == 1
    text = text.replace('odometry.nominal_wheel_base: 0.3 ', 'odometry.nominal_wheel_base: 0.31 ')
    text += '    calibration.wheel_base: 0.297\n    calibration.samples: 812\n'
    node, context = _node(tmp_path, text, ('-r', '__node:=calib', '-r', '__ns:=/robot1'),
                          **{'output.directory': str(tmp_path / 'out')})
    try:
        assert node.get_fully_qualified_name() == '/robot1/calib'
        assert node.get_parameter('odometry.nominal_wheel_base').value == 0.31
        assert math.isnan(node.get_parameter('calibration.wheel_base').value)
        assert node.get_parameter('calibration.samples').value == 0
    finally:
        _close(node, context)
    err = capfd.readouterr().err
    assert 'ignored the values given for calibration.wheel_base, calibration.samples' in err


def test_a_misspelt_parameter_is_an_error_naming_the_right_one(tmp_path):
    with pytest.raises(ValueError, match=r'odometry\.nominal_wheelbase \(did you mean '
                                         r'odometry\.nominal_wheel_base'):
        _node(tmp_path, '/**:\n  ros__parameters:\n    odometry.nominal_wheelbase: 0.31\n')
    with pytest.raises(ValueError, match=r'odom\.source \(did you mean odometry\.source\?\)'):
        _node(tmp_path, **{'odom.source': 'odom'})


def test_a_wrong_type_is_an_error_in_the_words_of_build_configs_and_an_int_is_a_float(
        tmp_path):
    """The node checks the given values with the one description of its parameters
    (parameters.check_values), as build_configs and the params-file reader do."""
    out = str(tmp_path / 'out')
    with pytest.raises(ValueError, match=r'odometry\.nominal_wheel_radius must be a number, '
                                         r"got '0\.05'"):
        _node(tmp_path, **{'odometry.nominal_wheel_radius': '0.05', 'output.directory': out})
    with pytest.raises(ValueError, match=r'odometry\.source is .imu.; expected one of'):
        _node(tmp_path, **{'odometry.source': 'imu', 'output.directory': out})
    node, context = _node(tmp_path, **{'odometry.nominal_wheel_base': 1,
                                       'output.directory': out})
    try:
        value = node.get_parameter('odometry.nominal_wheel_base').value
        assert value == 1.0 and isinstance(value, float)
    finally:
        _close(node, context)


def test_output_directory_default_per_node_and_unusable_values_refused(tmp_path, monkeypatch):
    monkeypatch.setenv('ROS_HOME', str(tmp_path / 'home'))
    node, context = _node(tmp_path, None, ('-r', '__ns:=/robot2'))
    try:
        assert node.output_directory() == str(tmp_path / 'home' / 'odom_laser_calib' / 'robot2'
                                              / 'odom_laser_calib')
        result = node.set_parameters([Parameter('output.directory', value='~nosuchuser/x')])[0]
        assert not result.successful and 'nosuchuser' in result.reason
        (tmp_path / 'a_file').write_text('x')
        result = node.set_parameters([Parameter('output.directory',
                                                value=str(tmp_path / 'a_file'))])[0]
        assert not result.successful and 'a_file' in result.reason
        assert node.get_parameter('output.directory').value == ''
        assert node.set_parameters([Parameter('output.directory',
                                              value=str(tmp_path / 'x'))])[0].successful
        assert node.output_directory() == str(tmp_path / 'x')
    finally:
        _close(node, context)
    with pytest.raises(ValueError, match='output.directory'):
        _node(tmp_path, **{'output.directory': '~nosuchuser/calib'})


def test_the_calibrated_transform_needs_tf2_msgs(tmp_path):
    try:
        import tf2_msgs  # noqa: F401
    except ImportError:
        with pytest.raises(ValueError, match='tf2_msgs'):
            _node(tmp_path, **{'tf.publish_calibrated': True})
    else:
        node, context = _node(tmp_path, **{'tf.publish_calibrated': True})
        _close(node, context)


def _run(home, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'odom_laser_calib.ros.node', *args],
                          capture_output=True, text=True, timeout=PROCESS_TIMEOUT_S, cwd=ROOT,
                          env=node_process_env(home))


def test_help_prints_the_usage_and_bad_arguments_exit_2_without_a_traceback(tmp_path):
    for args in (('--help',), ('--ros-args', '--help'), ('--ros-args', '-p', 'executor:=single',
                                                          '--help')):
        proc = _run(tmp_path, *args)
        assert proc.returncode == 0, (args, proc.stderr)
        assert proc.stdout.startswith('usage: ros2 run odom_laser_calib calibration_node')
        assert all(f'  {p.name} = ' in proc.stdout for p in PARAMETERS)
    for args, says in ((('--ros-args', '-p'), 'bad ROS arguments'),
                       (('--verbose',), 'unknown argument --verbose'),
                       (('--ros-args', '-p', 'odometry.nominal_wheelbase:=0.31'),
                        'did you mean odometry.nominal_wheel_base')):
        proc = _run(tmp_path, *args)
        assert proc.returncode == 2, (args, proc.stdout, proc.stderr)
        assert says in proc.stderr and 'Traceback' not in proc.stderr, (args, proc.stderr)


def test_launch_arguments_all_described_with_namespace_and_node_name(monkeypatch):
    """The launch file against stand-ins for launch and launch_ros (not installed here): what
    it declares and hands to the node."""
    made: dict[str, list] = {'args': [], 'nodes': []}

    class Recorder:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    class Argument(Recorder):
        def __init__(self, name, **kwargs):
            super().__init__(name, **kwargs)
            made['args'].append((name, kwargs))

    class Node(Recorder):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            made['nodes'].append(kwargs)

    class Config(Recorder):
        def __eq__(self, other):
            return isinstance(other, Config) and self.args == other.args

        def perform(self, context):  # the launch configurations of a stand-in context
            return context[self.args[0]]

    modules = {'launch': types.SimpleNamespace(LaunchDescription=Recorder,
                                               LaunchContext=Recorder),
               'launch.actions': types.SimpleNamespace(DeclareLaunchArgument=Argument,
                                                       OpaqueFunction=Recorder),
               'launch.conditions': types.SimpleNamespace(IfCondition=Recorder),
               'launch.substitutions': types.SimpleNamespace(LaunchConfiguration=Config,
                                                             EqualsSubstitution=Recorder,
                                                             IfElseSubstitution=Recorder),
               'launch_ros': types.SimpleNamespace(), 'launch_ros.actions':
               types.SimpleNamespace(Node=Node), 'ament_index_python.packages':
               types.SimpleNamespace(get_package_share_directory=lambda p: f'/share/{p}',
                                     get_package_prefix=lambda p: f'/prefix/{p}',
                                     PackageNotFoundError=LookupError)}
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)
    code = compile((ROOT / 'launch' / 'calibration.launch.py').read_text(), 'launch', 'exec')
    scope: dict = {}
    exec(code, scope)  # noqa: S102 - the repository's own launch file
    scope['generate_launch_description']()
    names = [name for name, _ in made['args']]
    assert {'mode', 'reference', 'namespace', 'node_name', 'params_file', 'odom_topic',
            'scan_topic', 'joint_states_topic', 'use_sim_time', 'rviz'} == set(names)
    assert all(kw.get('description') for _, kw in made['args']), made['args']
    node = next(n for n in made['nodes'] if n['executable'] == 'calibration_node')
    assert node['name'] == Config('node_name') and node['namespace'] == Config('namespace')
    monitor = next(n for n in made['nodes'] if n['executable'] == 'monitor_node')
    assert monitor['name'] == node['name'] and monitor['remappings'] == node['remappings']
    assert monitor['parameters'][1]['monitor.reference'] == Config('reference')
    assert [n['condition'].args[0].args[1] for n in (node, monitor)] == ['calibrate', 'monitor']
    # A wrong mode, and mode:=monitor without a reference, are refused before anything starts.
    assert scope['check_mode']({'mode': 'monitor', 'reference': '/r/calibration.yaml'}) == []
    for context, says in (({'mode': 'monitr', 'reference': ''}, "mode:='monitr': expected "
                           'calibrate or monitor; nothing was started'),
                          ({'mode': 'monitor', 'reference': ' '}, 'needs reference:=PATH')):
        with pytest.raises(RuntimeError, match=says):
            scope['check_mode'](context)
    defaults = {name: kw['default_value'] for name, kw in made['args']}
    # params_file:='' (the default) is each mode's own file; another is given to both.
    assert defaults['params_file'] == ''
    for started, file in ((node, 'calibration.yaml'), (monitor, 'monitor.yaml')):
        chosen = started['parameters'][0]
        assert chosen.args[0].args == (Config('params_file'), '')
        assert chosen.kwargs['if_value'] == f'/share/odom_laser_calib/config/{file}'
        assert chosen.kwargs['else_value'] == Config('params_file')
    assert defaults['odom_topic'] == 'odom', 'relative: resolved in the namespace'


def test_the_rviz_file_shows_what_the_node_publishes():
    doc = yaml.safe_load((ROOT / 'config' / 'calibration.rviz').read_text())
    manager = doc['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == 'odom'
    topics = {d['Topic']['Value']: d for d in manager['Displays'] if 'Topic' in d}
    published = {f'/odom_laser_calib/{t[2:]}' for t in PATH_TOPICS.values()} | {
        '/odom_laser_calib/scan_calibrated', '/odom_laser_calib/laser_pose', '/scan'}
    assert set(topics) == published
    for topic in PATH_TOPICS.values():
        display = topics[f'/odom_laser_calib/{topic[2:]}']
        assert display['Class'] == 'rviz_default_plugins/Path'
        assert display['Topic']['Durability Policy'] == 'Transient Local'
    assert "glob('config/*.rviz')" in (ROOT / 'setup.py').read_text()
