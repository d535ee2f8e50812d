"""The node's input messages from their serialised bytes: :mod:`odom_laser_calib.io.cdr`'s
parsers, else rclpy's own deserialisation."""
from __future__ import annotations

from typing import Any

from rclpy.serialization import deserialize_message

from odom_laser_calib.io.cdr import PARSERS, CdrError

#: io/cdr.py's parsers by the class name of rclpy's message types (``LaserScan``).
_BY_CLASS_NAME = {name.rsplit('/', 1)[-1]: parse for name, parse in PARSERS.items()}

__all__ = ['CdrError', 'read_message']


def read_message(data: bytes, msg_type: type) -> Any:
    """The message ``data`` serialises, read by :mod:`odom_laser_calib.io.cdr`'s parser for
    ``msg_type`` (LaserScan, Odometry, JointState), else by rclpy's ``deserialize_message``
    (another encapsulation, another type). Raises CdrError when neither can read it."""
    parse = _BY_CLASS_NAME.get(msg_type.__name__)
    if parse is not None:
        try:
            return parse(data)
        except CdrError:
            pass
    try:
        return deserialize_message(data, msg_type)
    except Exception as exc:  # noqa: BLE001 - rclpy raises plain exceptions of its own
        raise CdrError(f'{len(data)} bytes are not a {msg_type.__name__}: {exc}') from exc
