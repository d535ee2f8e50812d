"""What the package's nodes share (ROS-facing): parameter descriptors and ``main()``."""
from __future__ import annotations

import signal
import threading
from typing import Any, Callable

import rclpy
import rclpy.logging
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


def descriptor(name: str, description: str, *, default: Any, lo: float | None = None,
               hi: float | None = None, read_only: bool = True) -> ParameterDescriptor:
    """A descriptor with the description and, for numbers, the inclusive range [lo, hi]."""
    d = ParameterDescriptor(name=name, description=description, read_only=read_only)
    if lo is not None and isinstance(default, float):
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                     step=0.0)]
    elif lo is not None and isinstance(default, int) and not isinstance(default, bool):
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    return d


#: The executors a node may spin on (its ``executor`` parameter, when it declares one).
EXECUTORS = ('events', 'single')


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


def run_node(make_node: Callable[[], Node], *, name: str, args: list[str] | None = None,
             done: Callable[[Node], bool] | None = None) -> int:
    """The Jazzy ``main()`` idiom: ``rclpy.init``, spin the node's executor (its ``executor``
    parameter, else a SingleThreadedExecutor) until shutdown (or until ``done(node)``), and
    always destroy the node and ``try_shutdown``.
    Bad parameters are logged under ``name`` and give exit status 2."""
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = make_node()
        except (ValueError, ParameterException) as exc:
            rclpy.logging.get_logger(name).error(f'bad parameters: {exc}')
            return 2
        executor = make_executor(executor_kind(node))
        executor.add_node(node)
        while rclpy.ok() and (done is None or not done(node)):
            executor.spin_once(timeout_sec=0.1)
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
    return 0
