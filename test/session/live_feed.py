"""A LiveSession fed a simulated drive as the node feeds it, without DDS: duck-typed
Odometry, JointState and LaserScan messages (the pipeline reads fields, not types) through
the session's public methods, and its save and reset waited for as a service waits."""
from __future__ import annotations

import threading
import time
from typing import Any, Callable, Iterable

from odom_laser_calib.parameters import build_configs
from odom_laser_calib.session.live import LiveSaveResult, LiveSession, SaveRequest
from odom_laser_calib.sim.stream import JointEvent, OdomEvent, ScanEvent
from sim_feed import joint_state_message, odometry_message, scan_message

#: How long a save, a reset or the ICP queue may take on a loaded machine [s].
WAIT_S = 30.0
#: The node's fully qualified name that the save advice addresses.
NODE_NAME = '/odom_laser_calib'
#: How often :func:`feed` looks at its ``until`` while a scan is matched [s].
POLL_S = 0.01


#: The sessions' tests' drive [s].
DRIVE_S = 30.0

def live_session(stream, **overrides: Any) -> LiveSession:
    """A session with the node's parameters for ``stream`` (as ``node_overrides``): its
    nominal radius and base, an estimate every 2 s of data, then ``overrides``."""
    values = {'odometry.nominal_wheel_radius': stream.nominal['wheel_radius'],
              'odometry.nominal_wheel_base': stream.nominal['wheel_base'],
              'estimator.update_period': 2.0, **overrides}
    return LiveSession(build_configs(values))


def feed(session: LiveSession, events: Iterable, *, source: str = 'odom',
         until: Callable[[], bool] | None = None) -> int:
    """The odometry of ``source`` ('odom' or 'joint_states') and every scan, in stream order,
    each message's keyframes matched before the next message is given (none dropped for a
    full queue, as in a node keeping up); returns the scans given. Stops once ``until`` is
    true (checked while a keyframe is matched)."""
    scans = 0
    for ev in events:
        if isinstance(ev, OdomEvent) and source == 'odom':
            session.add_odometry_message(odometry_message(ev))
        elif isinstance(ev, JointEvent) and source == 'joint_states':
            session.add_joint_state_message(joint_state_message(ev))
        elif isinstance(ev, ScanEvent):
            session.add_scan_message(scan_message(ev))
            scans += 1
        else:
            continue
        if until is None:
            assert session.pipeline.wait_idle(WAIT_S)
            continue
        deadline = time.monotonic() + WAIT_S
        while not session.pipeline.wait_idle(POLL_S):
            if until():
                return scans
            assert time.monotonic() < deadline
    return scans


def save(session: LiveSession, directory, *, save_implausible: bool = False) -> LiveSaveResult:
    """``~/save`` into ``directory``: the result ``done`` got in the session's thread."""
    got: list[LiveSaveResult] = []
    answered = threading.Event()

    def done(result: LiveSaveResult) -> None:
        got.append(result)
        answered.set()

    session.request_save(SaveRequest(str(directory), name=NODE_NAME,
                                     source=f'{NODE_NAME} ~/save', refine=False,
                                     save_implausible=save_implausible), done)
    assert answered.wait(WAIT_S), 'the save did not answer'
    assert len(got) == 1
    return got[0]


def reset(session: LiveSession) -> None:
    """``~/reset``, waiting for ``done``."""
    answered = threading.Event()
    session.reset(answered.set)
    assert answered.wait(WAIT_S), 'the reset did not call done'


def state(session: LiveSession, directory='') -> tuple[str, str, dict[str, str]]:
    """The status model's state, advice and values (as /diagnostics carries them)."""
    status = session.report(convergence=None, inputs={}, problems=(), mounting='',
                            output_directory=str(directory))
    values = dict(status.values)
    return status.state, values['advice'], values


def seconds(stream, start_s: float, end_s: float = float('inf')) -> list:
    """The events from ``start_s`` to ``end_s`` of the drive [s after its first event]."""
    t0 = stream.events[0].stamp_ns
    return [ev for ev in stream if start_s * 1e9 <= ev.stamp_ns - t0 < end_s * 1e9]
