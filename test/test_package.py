"""The ament_python package layout, the layers of the code and the core's independence from ROS."""
from __future__ import annotations

import ast
import configparser
import subprocess
import sys
import xml.etree.ElementTree as ET

from repo import ROOT, ROS_FACING, ROS_PACKAGES, param_docs

PACKAGE = ROOT / 'odom_laser_calib'
#: Layers, lowest first: a module may import its own layer and the ones before it, never one
#: after it (core ← matching ← pipeline ← io ← session ← ros ← sim ← cli). ``base`` is the
#: top-level config, errors and parameter table; ``api`` the package's ``__init__``.
LAYERS = ('base', 'core', 'matching', 'pipeline', 'io', 'session', 'ros', 'sim', 'cli', 'api')
#: io/ is file formats only: it imports neither of these (though they are below it in name).
NOT_FOR_IO = ('odom_laser_calib.pipeline', 'odom_laser_calib.session')
#: What sim/ may import besides itself: what a user's own code could use, the API of the
#: README "Python API" (``olc.__all__`` and the modules named there); None: the whole module.
PUBLIC_FOR_SIM: dict[str, frozenset[str] | None] = {
    'odom_laser_calib': None,
    'odom_laser_calib.errors': None,
    'odom_laser_calib.parameters': None,
    'odom_laser_calib.matching.scan': frozenset({'LaserScanData'}),
    'odom_laser_calib.io.bag': frozenset({'ODOMETRY_TYPE', 'JOINT_STATE_TYPE',
                                          'LASER_SCAN_TYPE', 'GET_ROSBAGS'}),
    'odom_laser_calib.io.bag_truth': frozenset({'TRUTH_KEY', 'truth_sidecar_path',
                                                'read_truth'}),
    'odom_laser_calib.ros.util': frozenset({'descriptor', 'run_node'}),
}
#: The nodes are thin adapters: at most this many lines each (its helpers live in other ros/ modules).
NODE_MAX_LINES = 300
#: Top-level modules of the base layer.
BASE_MODULES = ('config', 'errors', 'parameters')


def _modules() -> dict[str, ast.Module]:
    """Every module of the package by dotted name, parsed."""
    out = {}
    for path in sorted(PACKAGE.rglob('*.py')):
        parts = list(path.relative_to(ROOT).with_suffix('').parts)
        if parts[-1] == '__init__':
            parts.pop()
        out['.'.join(parts)] = ast.parse(path.read_text(), filename=str(path))
    return out


def _layer(module: str) -> str:
    parts = module.split('.')
    if len(parts) == 1:
        return 'api'
    return 'base' if parts[1] in BASE_MODULES else parts[1]


def _imports(module: str, tree: ast.Module) -> list[tuple[int, str]]:
    """(line, absolute dotted module) of every import, at any depth (lazy imports too)."""
    package = module if tree_is_package(module) else module.rpartition('.')[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                anchor = package.split('.')[:len(package.split('.')) - node.level + 1]
                base = '.'.join(anchor + ([base] if base else []))
            found.append((node.lineno, base))
            found += [(node.lineno, f'{base}.{a.name}') for a in node.names]
    return found


def tree_is_package(module: str) -> bool:
    return (ROOT / module.replace('.', '/') / '__init__.py').is_file()


def test_layers_are_folders_and_imports_only_go_down():
    modules = _modules()
    assert {m.split('.')[1] for m in modules if m.count('.') >= 1 and tree_is_package(m)} == \
        set(LAYERS) - {'base', 'api'}
    wrong = []
    for module, tree in modules.items():
        rank = LAYERS.index(_layer(module))
        for line, name in _imports(module, tree):
            if name.split('.')[0] != 'odom_laser_calib' or name not in modules and \
                    name.rpartition('.')[0] not in modules:
                continue
            target = name if name in modules else name.rpartition('.')[0]
            if LAYERS.index(_layer(target)) > rank:
                wrong.append(f'{module}:{line} imports {target} ({_layer(target)} is above '
                             f'{_layer(module)})')
    assert wrong == []


def test_io_imports_neither_the_pipeline_nor_the_session():
    wrong = [f'{module}:{line} imports {name}' for module, tree in _modules().items()
             if _layer(module) == 'io' for line, name in _imports(module, tree)
             if name.startswith(NOT_FOR_IO)]
    assert wrong == []


def test_sim_uses_only_the_public_api():
    import odom_laser_calib

    public = dict(PUBLIC_FOR_SIM)
    public['odom_laser_calib'] = frozenset(odom_laser_calib.__all__)
    wrong = []
    for module, tree in _modules().items():
        if _layer(module) != 'sim':
            continue
        for node in ast.walk(tree):
            if not isinstance(node, ast.ImportFrom) or node.level or \
                    not (node.module or '').startswith('odom_laser_calib') or \
                    (node.module or '').startswith('odom_laser_calib.sim'):
                continue
            allowed = public.get(node.module, frozenset())
            names = {a.name for a in node.names}
            if node.module not in public or (allowed is not None and not names <= allowed):
                wrong.append(f'{module}:{node.lineno} imports {node.module} '
                             f'{sorted(names - (allowed or frozenset()))}')
        assert not any(isinstance(n, ast.Import) and any(
            a.name.startswith('odom_laser_calib.') and not a.name.startswith(
                'odom_laser_calib.sim') for a in n.names) for n in ast.walk(tree)), module
    assert wrong == []


def test_the_nodes_are_thin_adapters():
    for name in ('node.py', 'monitor_node.py'):
        lines = (PACKAGE / 'ros' / name).read_text().count('\n')
        assert lines <= NODE_MAX_LINES, (name, lines)


def test_only_the_adapters_import_rclpy_or_message_packages():
    wrong = []
    for module, tree in _modules().items():
        if module.startswith(ROS_FACING):
            continue
        for line, name in _imports(module, tree):
            if name.split('.')[0] in ROS_PACKAGES:
                wrong.append(f'{module}:{line} imports {name}')
    assert wrong == []


def test_importing_everything_but_the_adapters_loads_no_ros_and_no_matplotlib():
    """At run time too (an import inside a function of a pure module would hide from the
    parse above only if it were dynamic): import all of them, build the CLI parser."""
    names = [m for m in _modules()
             if not m.startswith(ROS_FACING) and not m.endswith('__main__')]
    code = ('import sys\n' + ''.join(f'import {m}\n' for m in names)
            + 'from odom_laser_calib.cli.main import build_parser\nbuild_parser()\n'
            f'bad = {sorted(ROS_PACKAGES | {"matplotlib"})!r}\n'
            'print(",".join(m for m in sys.modules if m.split(".")[0] in bad))\n')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          cwd=ROOT, check=True, timeout=60)
    assert proc.stdout.strip() == ''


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


def test_the_parameter_docs_and_params_files_are_what_the_generator_writes():
    """README.md's and doc/parameters.md's tables and config/*.yaml, from the one description
    of each parameter (scripts/gen_param_docs.py write; doc/simulator.md's table needs rclpy:
    test/sim/test_sim_node.py)."""
    docs = param_docs()
    names = tuple(n for n in (*docs.BLOCKS, *docs.FILES) if n != 'sim')
    for path, text in docs.expected(names).items():
        assert (ROOT / path).read_text() == text, \
            f'{path} is not what scripts/gen_param_docs.py writes: run it with "write"'


def test_the_params_files_read_back_as_every_default():
    import math

    import yaml

    from odom_laser_calib.parameters import (
        MONITOR_INPUT_PARAMETERS,
        MONITOR_PARAMETERS,
        PARAMETERS,
    )

    for file, specs in (('calibration.yaml', PARAMETERS),
                        ('monitor.yaml', MONITOR_INPUT_PARAMETERS + MONITOR_PARAMETERS)):
        values = yaml.safe_load((ROOT / 'config' / file).read_text())['/**']['ros__parameters']
        assert list(values) == [p.name for p in specs], file
        for p in specs:
            default = values[p.name]
            if isinstance(p.default, tuple):  # a YAML list is a list parameter
                default = tuple(default)
            assert type(default) is type(p.default), (file, p.name)
            assert default == p.default or math.isinf(default) and math.isinf(p.default), \
                (file, p.name)
        if file == 'monitor.yaml':
            assert values['keyframes.min_translation'] == 0.5  # the monitor's own default


def test_launch_file_and_entry_points_are_installed():
    setup = (ROOT / 'setup.py').read_text()
    for entry in ("'calibration_node = odom_laser_calib.ros.node:main'",
                  "'monitor_node = odom_laser_calib.ros.monitor_node:main'",
                  "'simulated_robot = odom_laser_calib.sim.node:main'",
                  "'odom-laser-calib = odom_laser_calib.cli.main:main'"):
        assert entry in setup
    assert "glob('launch/*.launch.py')" in setup
    compile((ROOT / 'launch' / 'calibration.launch.py').read_text(), 'launch', 'exec')


def test_test_files_have_unique_names():
    """pytest imports test files by their base name (no packages under test/): a second
    test_x.py in another folder is an error at collection."""
    from collections import Counter

    names = Counter(p.name for p in (ROOT / 'test').rglob('test_*.py'))
    assert not [n for n, k in names.items() if k > 1]
