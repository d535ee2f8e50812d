"""Parameter descriptors for the package's nodes (ROS-facing)."""
from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor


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
