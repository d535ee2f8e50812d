"""Drive the package through a real ROS 2 install: the ``ros2`` command line, ``ros2 run`` and
``ros2 launch``, as a user does. These tests run where ``ros2`` is on PATH and the package is
installed in the ament index (``scripts/ros-check``, or ``colcon test`` on a Jazzy machine),
and are skipped with that reason elsewhere.

Processes are started in a session of their own (``setsid``) and stopped with SIGINT to the
whole group, which is what Ctrl-C in a terminal does (a process started with ``&`` by a
script ignores SIGINT; a new session does not inherit that)."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path
from typing import Callable, Sequence

import pytest

#: How long one ``ros2`` CLI call may take (the first one starts the daemon) [s].
CLI_TIMEOUT_S = 60.0
#: How long a node or launch may take to come up (services listed) [s].
START_TIMEOUT_S = 60.0
#: How long a Ctrl-C'd or SIGTERM'd process group may take to be gone [s].
STOP_TIMEOUT_S = 20.0
PACKAGE = 'odom_laser_calib'


def package_installed() -> bool:
    """The package is in the ament index of the sourced ROS 2."""
    if shutil.which('ros2') is None:
        return False
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    except ImportError:
        return False
    try:
        get_package_prefix(PACKAGE)
    except PackageNotFoundError:
        return False
    return True


#: Module mark of every real-install test.
needs_ros_install = pytest.mark.skipif(
    not package_installed(),
    reason='needs a sourced ROS 2 with the ros2 command line and this package installed '
           '(scripts/ros-check builds and runs these; on Jazzy: colcon build && colcon test)')


def ros_env(home: Path, domain_id: int) -> dict[str, str]:
    """The caller's environment (the sourced ROS 2) on a private localhost DDS domain, with
    ROS_HOME (logs, the node's default output directory) under ``home``."""
    return dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                ROS_HOME=str(home / 'ros'), ROS_LOG_DIR=str(home / 'ros' / 'log'),
                PYTHONUNBUFFERED='1')


def ros2(env: dict[str, str], *args: str, check: bool = True,
         timeout_s: float = CLI_TIMEOUT_S) -> subprocess.CompletedProcess:
    """Run ``ros2 ARGS`` and return it (stdout and stderr as text)."""
    proc = subprocess.run(['ros2', *args], capture_output=True, text=True, env=env,
                          timeout=timeout_s, stdin=subprocess.DEVNULL)
    if check and proc.returncode != 0:
        raise AssertionError(f'ros2 {" ".join(args)} exited {proc.returncode}:\n'
                             f'{proc.stdout}\n{proc.stderr}')
    return proc


class Started:
    """A command in a session of its own, its output in ``log_dir/<name>.out|.err``."""

    def __init__(self, env: dict[str, str], command: Sequence[str], log_dir: Path,
                 name: str) -> None:
        self.command = list(command)
        self.out_path, self.err_path = log_dir / f'{name}.out', log_dir / f'{name}.err'
        with open(self.out_path, 'wb') as out, open(self.err_path, 'wb') as err:
            self.proc = subprocess.Popen(self.command, env=env, stdout=out, stderr=err,
                                         stdin=subprocess.DEVNULL, start_new_session=True)

    def output(self) -> str:
        return self.out_path.read_text(errors='replace') + self.err_path.read_text(
            errors='replace')

    def group_alive(self) -> bool:
        """Any process of its group is still running (zombies of the leader excepted)."""
        try:
            os.killpg(self.proc.pid, 0)
        except ProcessLookupError:
            return False
        pids = subprocess.run(['pgrep', '-g', str(self.proc.pid)], capture_output=True,
                              text=True).stdout.split()
        return any(int(p) != self.proc.pid or self.proc.poll() is None for p in pids)

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = STOP_TIMEOUT_S) -> int:
        """Send ``sig`` to the whole group (Ctrl-C) and wait until every process is gone.
        Returns the leader's exit status; AssertionError if the group outlives the timeout."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, sig)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None and not self.group_alive():
                return self.proc.returncode
            time.sleep(0.1)
        left = subprocess.run(['pgrep', '-a', '-g', str(self.proc.pid)], capture_output=True,
                              text=True).stdout
        self.kill()
        raise AssertionError(f'{" ".join(self.command)}: still running {timeout_s:g} s after '
                             f'signal {sig}:\n{left}\n{self.output()[-3000:]}')

    def kill(self) -> None:
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait(timeout=10)


def wait_until(condition: Callable[[], bool], *, timeout_s: float, what: str,
               started: Started | None = None, period_s: float = 0.5) -> None:
    """Poll ``condition`` until it holds; AssertionError naming ``what`` (and the started
    process's output) otherwise, or as soon as that process has exited."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        if started is not None and started.proc.poll() is not None:
            raise AssertionError(f'{what}: {" ".join(started.command)} exited '
                                 f'{started.proc.returncode}:\n{started.output()[-3000:]}')
        time.sleep(period_s)
    tail = f':\n{started.output()[-3000:]}' if started is not None else ''
    raise AssertionError(f'{what} not within {timeout_s:g} s{tail}')


def services(env: dict[str, str]) -> set[str]:
    return set(ros2(env, 'service', 'list', check=False).stdout.split())


def wait_for_services(env: dict[str, str], names: Sequence[str], started: Started) -> None:
    wait_until(lambda: set(names) <= services(env), timeout_s=START_TIMEOUT_S,
               what=f'services {", ".join(names)}', started=started)
