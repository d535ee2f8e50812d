"""Where the tests find the repository's own files."""
from pathlib import Path

#: The checkout: README.md, config/, data/, package.xml, setup.py ...
ROOT = Path(__file__).resolve().parents[1]


def installed_executable(name: str) -> Path | None:
    """The package's executable ``name`` where ``ros2 run`` finds it,
    ``<prefix>/lib/odom_laser_calib/<name>``: under this Python's prefix (scripts/test installs
    it into .venv) or under an AMENT_PREFIX_PATH entry (colcon build's install/); None if
    neither has it."""
    import os
    import sys
    prefixes = [sys.prefix, *filter(None, os.environ.get('AMENT_PREFIX_PATH', '').split(':'))]
    for prefix in prefixes:
        path = Path(prefix) / 'lib' / 'odom_laser_calib' / name
        if path.is_file() and os.access(path, os.X_OK):
            return path
    return None
