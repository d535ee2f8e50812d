"""package.xml declares what the code imports, with the right kind, and nothing it does not use.

Every import (at any depth, lazy ones too, and the module names given to
``pytest.importorskip`` or ``importlib.import_module``) of the installed code
(``odom_laser_calib/``, ``launch/``) and of the tests (``test/``) is mapped from its top-level
module to a rosdep key by :data:`MODULE_KEYS`. Installed code needs an ``exec_depend`` (or
``depend``); tests need one of those or a ``test_depend``. A declared key that no import uses
fails too, unless :data:`NOT_IMPORTED` gives the reason. The bag libraries are optional
(:data:`OPTIONAL`): not declared (rosdep has rosbags only as a pip key, which Ubuntu 24.04
refuses), imported only by the bag modules, which say how to get one. ``setup.py`` (built by
the ament_python build type) and ``scripts/`` (developer tools, not installed) are not walked.
"""
from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from repo import ROOT

#: Where the installed code lives: its imports need an exec_depend.
CODE_DIRS = ('odom_laser_calib', 'launch')
#: The tests: their imports need an exec_depend or a test_depend.
TEST_DIR = 'test'
#: Top-level module -> rosdep key (ROS packages by their package name, Python libraries by the
#: key of ros/rosdistro rosdep/python.yaml or base.yaml).
MODULE_KEYS = {
    'rclpy': 'rclpy',
    'launch': 'launch',
    'launch_ros': 'launch_ros',
    'launch_testing': 'launch_testing',
    'ament_index_python': 'ament_index_python',
    'builtin_interfaces': 'builtin_interfaces',
    'diagnostic_msgs': 'diagnostic_msgs',
    'geometry_msgs': 'geometry_msgs',
    'nav_msgs': 'nav_msgs',
    'rcl_interfaces': 'rcl_interfaces',
    'rosgraph_msgs': 'rosgraph_msgs',
    'sensor_msgs': 'sensor_msgs',
    'std_msgs': 'std_msgs',
    'std_srvs': 'std_srvs',
    'tf2_msgs': 'tf2_msgs',
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'cv2': 'python3-opencv',
    'yaml': 'python3-yaml',
    'pytest': 'python3-pytest',
}
#: Optional imports: not declared; the installed files that may import them (the tests run
#: in the venv, which has rosbags: requirements.txt).
OPTIONAL = {
    'rosbags': {'odom_laser_calib/io/bag.py', 'odom_laser_calib/sim/bag.py'},
    'rosbag2_py': {'odom_laser_calib/io/rosbag2_py_reader.py'},
}
#: Declared dependencies that no Python import uses, and why they are declared.
NOT_IMPORTED = {
    'rviz2': 'an executable: launch/calibration.launch.py starts it with rviz:=true',
}
#: Dependency tags that make a key available when the code runs, and when the tests run.
EXEC_TAGS = ('depend', 'exec_depend', 'run_depend')
TEST_TAGS = EXEC_TAGS + ('test_depend',)
#: Functions whose first (string) argument is a module imported by name.
IMPORT_BY_NAME = ('importorskip', 'import_module')


def _imported_modules(tree: ast.Module) -> set[str]:
    """Top-level names of the absolute imports of ``tree``, at any depth."""
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Call) and node.args and \
                isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', '')
            if name in IMPORT_BY_NAME:
                names.add(node.args[0].value)
    return {n.split('.')[0] for n in names}


def _local_modules() -> set[str]:
    """The package and the tests' own helper modules and folders, at any depth of test/
    (imported by their name, from test/ on the path or a folder a test puts there)."""
    test_dir = ROOT / TEST_DIR
    return {'odom_laser_calib'} | {p.stem for p in test_dir.rglob('*.py')} | \
        {p.name for p in test_dir.rglob('*') if p.is_dir() and any(p.glob('*.py'))}


def _third_party_imports(directory: str) -> dict[str, list[str]]:
    """Third-party top-level module -> the files (relative) that import it."""
    local = _local_modules()
    found: dict[str, list[str]] = {}
    for path in sorted((ROOT / directory).rglob('*.py')):
        tree = ast.parse(path.read_text(), filename=str(path))
        for module in _imported_modules(tree):
            if module in sys.stdlib_module_names or module in local:
                continue
            found.setdefault(module, []).append(str(path.relative_to(ROOT)))
    return found


def _declared() -> dict[str, set[str]]:
    """rosdep key -> the dependency tags package.xml declares it with."""
    root = ET.parse(ROOT / 'package.xml').getroot()
    out: dict[str, set[str]] = {}
    for tag in TEST_TAGS + ('build_depend', 'buildtool_depend', 'build_export_depend'):
        for element in root.findall(tag):
            out.setdefault(element.text.strip(), set()).add(tag)
    return out


def test_every_import_has_a_declared_dependency_of_the_right_kind():
    declared = _declared()
    code = {m: files for d in CODE_DIRS for m, files in _third_party_imports(d).items()}
    tests = _third_party_imports(TEST_DIR)
    unmapped = sorted((set(code) | set(tests)) - set(MODULE_KEYS) - set(OPTIONAL))
    assert not unmapped, f'add these imports to MODULE_KEYS with their rosdep key: {unmapped}'
    wrong = [f'{module} (optional) imported in {sorted(set(files) - OPTIONAL[module])}'
             for module, files in sorted(code.items())
             if module in OPTIONAL and not set(files) <= OPTIONAL[module]]
    code = {m: files for m, files in code.items() if m not in OPTIONAL}
    tests = {m: files for m, files in tests.items() if m not in OPTIONAL}
    for module, files in sorted(code.items()):
        key = MODULE_KEYS[module]
        if not declared.get(key, set()) & set(EXEC_TAGS):
            wrong.append(f'{key} (import {module} in {files[0]}) needs <exec_depend>, '
                         f'declared as {sorted(declared.get(key, ())) or "nothing"}')
    for module, files in sorted(tests.items()):
        key = MODULE_KEYS[module]
        if module not in code and not declared.get(key, set()) & set(TEST_TAGS):
            wrong.append(f'{key} (import {module} in {files[0]}) needs <test_depend>')
    assert not wrong, '\n'.join(wrong)


def test_every_declared_dependency_is_used():
    used = {MODULE_KEYS[m] for d in CODE_DIRS + (TEST_DIR,) for m in _third_party_imports(d)
            if m in MODULE_KEYS}
    pip_keys = sorted(key for key in _declared() if key.endswith('-pip'))
    assert not pip_keys, f'{pip_keys}: rosdep would call pip, refused on Ubuntu 24.04 (PEP 668)'
    unused = sorted(set(_declared()) - used - set(NOT_IMPORTED))
    assert not unused, f'declared in package.xml but never imported: {unused} (drop them, or ' \
        'say in NOT_IMPORTED why they are needed)'
    stale = sorted(set(NOT_IMPORTED) - set(_declared()))
    assert not stale, f'NOT_IMPORTED lists what package.xml does not declare: {stale}'


def test_the_table_sees_the_imports_it_maps():
    """The walk is not blind: the package's own imports of numpy, rclpy, cv2 and the bag
    libraries and the launch file's of launch_ros are found, in the files that make them."""
    code = _third_party_imports('odom_laser_calib')
    assert {'numpy', 'rclpy', 'cv2', 'yaml', 'sensor_msgs'} | set(OPTIONAL) <= set(code)
    assert {module: set(files) for module, files in code.items() if module in OPTIONAL} == \
        OPTIONAL  # the lazy imports inside functions too
    assert 'launch/calibration.launch.py' in _third_party_imports('launch')['launch_ros']
    assert {'pytest', 'rosbags'} <= set(_third_party_imports(TEST_DIR))
    tree = ast.parse("import a.b\nfrom c.d import e\ndef f():\n    import g\n"
                     "pytest.importorskip('h.i')\nimportlib.import_module('j')\n")
    assert _imported_modules(tree) == {'a', 'c', 'g', 'h', 'j'}
    assert Path(ROOT / 'package.xml').is_file()
