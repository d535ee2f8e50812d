"""Shared test set-up: make test/ importable (the tests own their data generators), and the
ROS-free run: with ODOM_LASER_CALIB_ROS_FREE=1 (set by scripts/noble-check, whose Python has no
rclpy wheels) each test module that needs rclpy or ROS message packages is skipped, with the
imports that need them as the reason, instead of failing to import; and the long runs: tests
marked ``long`` (the 20-minute accuracy matrix, the halves of the real logs) are deselected
unless ``--long`` is given (``scripts/test --long``; ``--long -m long`` runs only them). Works
with pytest 7.4 and 9."""
from __future__ import annotations

import ast
import os
import sys
from pathlib import Path
from typing import NoReturn

import pytest

TEST_DIR = Path(__file__).resolve().parent
sys.path.insert(0, str(TEST_DIR))
from repo import ROS_FACING, ROS_PACKAGES  # noqa: E402 - test/ is importable from here on

#: The option that also runs the tests marked LONG_MARKER (registered in setup.cfg).
LONG_OPTION, LONG_MARKER = '--long', 'long'
#: Set to 1 to skip the test modules that need ROS 2 instead of failing on them.
ROS_FREE_ENV = 'ODOM_LASER_CALIB_ROS_FREE'
#: Test modules (relative to test/) that need ROS only in a subprocess they start.
ROS_BY_SUBPROCESS = {'cli/test_demo.py': 'its subprocess runs the demo over rclpy'}


def ros_free_run() -> bool:
    """Whether this run skips the tests that need ROS 2 (``ODOM_LASER_CALIB_ROS_FREE=1``)."""
    return os.environ.get(ROS_FREE_ENV, '') not in ('', '0')


def _test_helper(path: Path, name: str) -> Path | None:
    """The helper module of test/ (or of ``path``'s folder) that ``import name`` loads."""
    for folder in (path.parent, TEST_DIR):
        if (folder / f'{name}.py').is_file():
            return folder / f'{name}.py'
    return None


def ros_imports(path: Path, seen: set[Path] | None = None) -> list[str]:
    """The ROS packages, adapters and test helpers needing them that the Python file ``path``
    imports, at any depth (lazy imports too; helpers such as ros_harness followed)."""
    seen = set() if seen is None else seen
    seen.add(path)
    tree = ast.parse(path.read_text(), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.update([node.module] + [f'{node.module}.{a.name}' for a in node.names])
    found = set()
    for name in names:
        top = name.split('.')[0]
        helper = _test_helper(path, top)
        if top in ROS_PACKAGES or (helper is not None and helper not in seen
                                   and ros_imports(helper, seen)):
            found.add(top)
        found.update(m for m in ROS_FACING if name == m or name.startswith(m + '.'))
    return sorted(found)


def ros_skip_reason(path: Path) -> str | None:
    """Why the test module ``path`` needs ROS 2, or None if it does not."""
    relative = path.relative_to(TEST_DIR).as_posix()
    why = ROS_BY_SUBPROCESS.get(relative)
    if why is None:
        imports = ros_imports(path)
        why = f'it imports {", ".join(imports)}' if imports else None
    return None if why is None else f'{relative} needs ROS 2: {why} ({ROS_FREE_ENV}=1)'


class RosSkippedModule(pytest.Module):
    """A test module of a ROS-free run that needs ROS: collected as one skip, never imported."""

    skip_reason = ''

    def collect(self) -> NoReturn:
        pytest.skip(self.skip_reason, allow_module_level=True)


@pytest.hookimpl(tryfirst=True)
def pytest_pycollect_makemodule(module_path: Path,
                                parent: pytest.Collector) -> pytest.Module | None:
    """In a ROS-free run, a module that needs ROS becomes a skip (pytest 7.4 and 9 hook)."""
    if not ros_free_run() or module_path.name in ('conftest.py', '__init__.py'):
        return None
    reason = ros_skip_reason(module_path)
    if reason is None:
        return None
    module = RosSkippedModule.from_parent(parent, path=module_path)
    module.skip_reason = reason
    return module


def pytest_addoption(parser: pytest.Parser) -> None:
    """``--long``: run the tests marked ``long`` too (deselected by default)."""
    parser.addoption(LONG_OPTION, action='store_true', default=False,
                     help=f'also run the tests marked {LONG_MARKER!r} (minutes each: the '
                          'accuracy matrix, the halves of the real logs)')


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Without ``--long``, deselect the tests marked ``long`` (reported as deselected)."""
    if config.getoption(LONG_OPTION):
        return
    long_items = [item for item in items if item.get_closest_marker(LONG_MARKER) is not None]
    if long_items:
        config.hook.pytest_deselected(items=long_items)
        items[:] = [item for item in items if item.get_closest_marker(LONG_MARKER) is None]


def pytest_report_header(config: pytest.Config) -> list[str]:
    """Say at the top of the run when the ROS tests are skipped and whether the long ones run."""
    lines = []
    if ros_free_run():
        lines.append(f'{ROS_FREE_ENV}=1: test modules that need rclpy or ROS messages are skipped')
    if not config.getoption(LONG_OPTION):
        lines.append(f'tests marked {LONG_MARKER!r} are deselected ({LONG_OPTION} runs them too)')
    return lines
