"""A session's own thread: long work (a save, a reset, an accept) runs there, one job after
the other, never in the caller's thread (a ROS executor must not wait for a match or a
solve). A job that raises is logged; the thread serves the next."""
from __future__ import annotations

import queue
import threading
import traceback
from typing import Callable

from odom_laser_calib.pipeline.frontend import Logger

#: How long :meth:`JobThread.stop` waits for a job in progress [s].
STOP_TIMEOUT_S = 5.0


class JobThread:
    def __init__(self, name: str, log: Logger) -> None:
        self._jobs: queue.Queue = queue.Queue()
        self._log = log
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, job: Callable[[], None], what: str) -> None:
        """Run ``job`` in the thread; ``what`` names it in the log if it raises."""
        self._jobs.put((job, what))

    def stop(self) -> None:
        """End the thread after the queued jobs (a job in progress gets
        :data:`STOP_TIMEOUT_S`)."""
        self._jobs.put(None)
        self._thread.join(STOP_TIMEOUT_S)

    def _run(self) -> None:
        while (item := self._jobs.get()) is not None:
            job, what = item
            try:
                job()
            except Exception as exc:  # noqa: BLE001 - the thread serves the next job
                self._log('warn', f'after {what}: {exc!r}\n{traceback.format_exc()}')
