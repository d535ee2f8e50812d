"""The monitor node's outputs as ROS messages: ``~/drift`` (a 4 × 6 array of the drift, its
σ, z and the alarms) and which alarms are new (one warning each)."""
from __future__ import annotations

import numpy as np
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from odom_laser_calib.core.drift import Alarm, DriftState
from odom_laser_calib.core.likelihood import N_PARAMS, PARAM_NAMES

#: ``~/drift``: reliable and transient local, so that a subscriber that joins late (a
#: dashboard, ``ros2 topic echo``) gets the current drift at once.
DRIFT_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: The rows of ``~/drift``: the change from the reference (m, rad), its σ, z against the
#: reference (the reference's σ included) and the alarm direction (+1, −1, 0).
DRIFT_ROWS = ('change', 'std', 'z', 'alarm')
DRIFT_ROW_LABEL = ','.join(DRIFT_ROWS)
DRIFT_COLUMN_LABEL = ','.join(PARAM_NAMES)


def drift_array(state: DriftState | None) -> Float64MultiArray:
    """4 × 6 row-major (:data:`DRIFT_ROWS` by PARAM_NAMES); all NaN for None (no block
    tested: after ~/reset or ~/accept)."""
    data = np.full((len(DRIFT_ROWS), N_PARAMS), np.nan)
    if state is not None:
        for k, p in enumerate(state.parameters):
            data[:, k] = (p.change, p.std, p.z, 0 if p.alarm is None else p.alarm.sign)
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label=DRIFT_ROW_LABEL, size=len(DRIFT_ROWS),
                            stride=len(DRIFT_ROWS) * N_PARAMS),
        MultiArrayDimension(label=DRIFT_COLUMN_LABEL, size=N_PARAMS, stride=N_PARAMS)]
    msg.layout.data_offset = 0
    msg.data = [float(v) for v in data.ravel()]
    return msg


class AlarmLog:
    """Which alarms were already told: :meth:`new` returns those of a state not seen before
    (an alarm is one parameter, sign and detection time)."""

    def __init__(self) -> None:
        self._told: set[tuple[int, int, int]] = set()

    def new(self, state: DriftState | None) -> list[Alarm]:
        if state is None:
            return []
        fresh = [a for a in state.alarms if (a.index, a.sign, a.detected_ns) not in self._told]
        self._told.update((a.index, a.sign, a.detected_ns) for a in fresh)
        return fresh
