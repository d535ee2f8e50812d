"""The drift monitor over a recording: what ``odom-laser-calib monitor BAG --reference`` runs.

The bag is fed message by message to a :class:`~odom_laser_calib.session.monitor.MonitorSession`
(not threaded), and every block's :class:`~odom_laser_calib.core.drift.DriftState` is kept:
the drift of each parameter over time, for the table and the picture.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from odom_laser_calib.config import MonitorConfig
from odom_laser_calib.core.drift import DriftState, Reference
from odom_laser_calib.pipeline.frontend import Logger, no_log
from odom_laser_calib.session.bag import Progress, feed_bag
from odom_laser_calib.session.monitor import MonitorSession
from odom_laser_calib.session.status import CalibrationStatus


@dataclass(frozen=True)
class MonitorRun:
    """The monitor over one bag: the state after every block (time order), the final
    status (the diagnostics' words), messages read per topic and the pipeline's counters."""

    bag_path: Path
    reference: Reference
    states: tuple[DriftState, ...]
    status: CalibrationStatus
    messages: dict[str, int]
    counts: dict[str, int]
    #: The first data stamp of the drive [ns] (the time axis starts there).
    start_ns: int


def monitor_bag(path: str | os.PathLike[str], configs: dict[str, Any], monitor: MonitorConfig,
                reference: Reference, reference_doc: Mapping[str, Any] | None = None, *,
                odom_topic: str = '/odom', scan_topic: str = '/scan',
                joint_states_topic: str = '/joint_states', progress: Progress | None = None,
                log: Logger = no_log) -> MonitorRun:
    """Monitor ``path`` against ``reference``. Raises BagError subclasses for unusable
    bags."""
    states: list[DriftState] = []
    session = MonitorSession(configs, monitor, reference, reference_doc, threaded=False,
                             log=log, on_state=states.append)
    p = Path(path)
    feed = feed_bag(p, session.pipeline, odom_topic=odom_topic, scan_topic=scan_topic,
                    joint_states_topic=joint_states_topic, progress=progress,
                    add_message=session.add_message)
    start = session.first_sample_ns or 0
    return MonitorRun(bag_path=p, reference=reference, states=tuple(states),
                      status=session.report(), messages=feed.messages,
                      counts=session.pipeline.all_counts(), start_ns=start)
