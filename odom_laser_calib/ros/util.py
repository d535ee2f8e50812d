"""What the package's nodes share (ROS-facing): parameter descriptors and ``main()``."""
from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import rclpy
import rclpy.logging
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from odom_laser_calib.parameters import ParamSpec


def descriptor(name: str | ParamSpec, description: str = '', *, default: Any = None,
               lo: float | None = None, hi: float | None = None,
               read_only: bool = True) -> ParameterDescriptor:
    """A descriptor with the description and, for numbers, the inclusive range [lo, hi]
    (for a list, in ``additional_constraints``: the node checks it at start-up).

    Given a :class:`~odom_laser_calib.parameters.ParamSpec` instead of a name, all of it
    comes from the spec: the description with its unit and choices, the range, and
    ``read_only`` unless the spec is ``mutable``."""
    if isinstance(name, ParamSpec):
        spec = name
        unit = f' [{spec.unit}]' if spec.unit else ''
        choices = f" (one of {', '.join(spec.choices)})" if spec.choices else ''
        return descriptor(spec.name, spec.description + unit + choices, default=spec.default,
                          lo=spec.min_value, hi=spec.max_value, read_only=not spec.mutable)
    d = ParameterDescriptor(name=name, description=description, read_only=read_only)
    if lo is not None and isinstance(default, float):
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                     step=0.0)]
    elif lo is not None and isinstance(default, int) and not isinstance(default, bool):
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    elif lo is not None and isinstance(default, tuple):  # rclpy checks no range of an array
        d.additional_constraints = f'each element in [{lo:g}, {hi:g}]'
    return d


def ros_home(environ: Mapping[str, str]) -> Path:
    """``$ROS_HOME``, or ``~/.ros`` when it is unset or empty (as rcl and ros2 use it)."""
    return Path(environ.get('ROS_HOME') or '~/.ros').expanduser()


def node_output_directory(fully_qualified_name: str, environ: Mapping[str, str]) -> Path:
    """A node's own output directory: ``$ROS_HOME/odom_laser_calib/<namespace>/<name>``
    (``/robot1/calib`` → ``~/.ros/odom_laser_calib/robot1/calib``)."""
    return ros_home(environ) / 'odom_laser_calib' / fully_qualified_name.strip('/')


def executor_kind(node: Node) -> str:
    """The node's ``executor`` parameter, 'single' when it has none."""
    return str(node.get_parameter('executor').value) if node.has_parameter('executor') \
        else 'single'


def make_executor(kind: str) -> Executor:
    """'events': rclpy's EventsExecutor (C++ event queue; in Jazzy since rclpy 7.1.4 under
    rclpy.experimental): measured here at well under half the CPU per message of 'single',
    the SingleThreadedExecutor, which rebuilds its wait set for every callback."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


HELP_FLAGS = ('-h', '--help')
EXIT_OK, EXIT_USAGE = 0, 2


def split_arguments(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """``(user arguments, ROS arguments)`` of a command line without its program name: ROS
    arguments are those between ``--ros-args`` and ``--`` (or the end), as rcl reads them."""
    user: list[str] = []
    ros: list[str] = []
    inside = False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
        elif arg == '--' and inside:
            inside = False
        else:
            (ros if inside else user).append(arg)
    return user, ros


def generic_usage(name: str) -> str:
    return (f'usage: {name} [--help] [--ros-args [-p NAME:=VALUE] [--params-file FILE] '
            '[-r FROM:=TO] ...]\nWith the node running: ros2 param list / ros2 param describe '
            'show its parameters.')


def _argument_problem(argv: Sequence[str], *, name: str,
                      usage: Callable[[], str]) -> int | None:
    """Handle ``--help`` (anywhere, also after ``--ros-args``) and unknown plain arguments
    before rclpy sees them: print the usage and return the exit status; None to go on."""
    rest = list(argv[1:]) if argv and not str(argv[0]).startswith('-') else list(argv)
    user, ros = split_arguments(rest)
    if any(a in HELP_FLAGS for a in user + ros):
        print(usage())
        return EXIT_OK
    if user:
        print(f'{name}: unknown argument{"s" if len(user) > 1 else ""} {" ".join(user)}; ROS '
              'arguments (parameters, remappings) go after --ros-args\n\n' + usage(),
              file=sys.stderr)
        return EXIT_USAGE
    return None


def run_node(make_node: Callable[[], Node], *, name: str, args: list[str] | None = None,
             done: Callable[[Node], bool] | None = None,
             usage: Callable[[], str] | None = None) -> int:
    """The Jazzy ``main()`` idiom: ``rclpy.init``, spin the node's executor (its ``executor``
    parameter, else a SingleThreadedExecutor) until shutdown (or until ``done(node)``), and
    always destroy the node and ``try_shutdown``.

    ``args`` is a command line like ``sys.argv`` (the default). ``--help`` (also after
    ``--ros-args``) prints ``usage()`` and exits 0 without starting anything; plain arguments
    that are not ROS arguments, and ROS arguments rcl cannot parse, print why and exit 2.
    Bad parameters are logged under ``name`` and give exit status 2."""
    argv = list(sys.argv if args is None else args)
    if usage is None:
        def usage() -> str:
            return generic_usage(name)
    status = _argument_problem(argv, name=name, usage=usage)
    if status is not None:
        return status
    try:
        rclpy.init(args=argv)
    except RuntimeError as exc:  # rcl's RCLError / UnknownROSArgsError: bad ROS arguments
        reason = str(exc).split(', at ')[0]
        print(f'{name}: bad ROS arguments: {reason}\n\n' + usage(), file=sys.stderr)
        return EXIT_USAGE
    node = None
    try:
        try:
            node = make_node()
        except (ValueError, ParameterException) as exc:
            rclpy.logging.get_logger(name).error(f'bad parameters: {exc}')
            return EXIT_USAGE
        executor = make_executor(executor_kind(node))
        executor.add_node(node)
        while rclpy.ok() and (done is None or not done(node)):
            try:
                executor.spin_once(timeout_sec=0.1)
            except Exception:  # rclpy's RCLError, which it does not export
                if rclpy.ok():
                    raise
                break  # SIGTERM shut the context down under a running callback: a clean stop
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # A second Ctrl-C (the terminal and ros2 launch both send one) must not interrupt
        # the clean-up: with the EventsExecutor it would abort the process inside C++.
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return EXIT_OK
