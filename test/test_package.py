"""The ament_python package layout, and the pure core's independence from ROS."""
from __future__ import annotations

import configparser
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORE_MODULES = ['se2', 'odometry', 'samples', 'noise', 'closed_form', 'likelihood', 'scan',
                'plicp', 'odom_buffer', 'keyframes', 'pipeline', 'worker', 'parameters',
                'sim', 'sim.config', 'sim.world', 'sim.robot', 'sim.driver', 'sim.laser',
                'sim.stream', 'messages', 'outputs', 'calibrator', 'picture', 'bag', 'sim_bag',
                'cli_bag', 'cli_report', 'cli_args', 'demo',
                'observability', 'estimator', 'persistence', 'report', 'config', 'errors', 'cli']


def test_package_xml_is_format_3_ament_python_with_dependencies():
    root = ET.parse(ROOT / 'package.xml').getroot()
    assert root.tag == 'package' and root.get('format') == '3'
    assert root.findtext('name') == 'odom_laser_calib'
    assert root.find('export').findtext('build_type') == 'ament_python'
    exec_deps = {e.text for e in root.findall('exec_depend')}
    assert {'rclpy', 'nav_msgs', 'sensor_msgs', 'geometry_msgs', 'std_msgs', 'std_srvs',
            'diagnostic_msgs', 'python3-numpy', 'python3-scipy', 'python3-opencv'} <= exec_deps
    assert 'python3-pytest' in {e.text for e in root.findall('test_depend')}


def test_setup_cfg_installs_scripts_where_ros2_run_finds_them():
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / 'setup.cfg')
    assert cfg['develop']['script_dir'] == '$base/lib/odom_laser_calib'
    assert cfg['install']['install_scripts'] == '$base/lib/odom_laser_calib'
    assert (ROOT / 'resource' / 'odom_laser_calib').is_file()


def test_core_modules_do_not_import_rclpy_or_messages():
    code = ('import sys\n'
            + ''.join(f'import odom_laser_calib.{m}\n' for m in CORE_MODULES)
            + 'bad = [m for m in sys.modules if m.split(".")[0] in {"rclpy", "sensor_msgs",'
              ' "nav_msgs", "geometry_msgs", "std_msgs", "std_srvs", "diagnostic_msgs"}]\n'
              'print(",".join(bad))\n')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          cwd=ROOT, check=True, timeout=60)
    assert proc.stdout.strip() == ''


def test_every_parameter_is_documented_in_the_readme_and_the_params_file():
    import math

    import yaml

    from odom_laser_calib.parameters import PARAMETERS, RESULT_PARAMETERS

    readme = (ROOT / 'README.md').read_text()
    params = yaml.safe_load((ROOT / 'config' / 'calibration.yaml').read_text())
    values = params['odom_laser_calib']['ros__parameters']
    assert set(values) == {p.name for p in PARAMETERS}
    for p in PARAMETERS:
        row = next((line for line in readme.splitlines() if line.startswith(f'| `{p.name}` |')),
                   None)
        assert row is not None, f'{p.name} missing from the README parameter table'
        assert p.unit in row and p.description in row
        default = values[p.name]
        assert default == p.default or (isinstance(default, float) and math.isinf(default)
                                        and math.isinf(p.default)), p.name
    for name, _ in RESULT_PARAMETERS:
        assert f'`{name}`' in readme


def test_launch_file_and_node_entry_point_are_installed():
    setup = (ROOT / 'setup.py').read_text()
    assert "'calibration_node = odom_laser_calib.node:main'" in setup
    assert "glob('launch/*.launch.py')" in setup
    compile((ROOT / 'launch' / 'calibration.launch.py').read_text(), 'launch', 'exec')
