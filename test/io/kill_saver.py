"""A fork server for the kill tests of the file set (test_outputs.py), run as a subprocess.

``python kill_saver.py OUTPUT REFERENCE N_VARIANTS``: imports and solves once, writes each
variant's file set into ``REFERENCE/<n>/`` (n = its sample count), prints ``ready <ms per
save>``; then per line on stdin:

- ``go [START]`` forks a child that saves the variants (from START) into OUTPUT in a loop
  until it is killed, and prints the child's pid;
- ``step K [START]`` forks a child that saves variant START into OUTPUT once, but dies
  (``os._exit``, which runs no cleanup, as a kill) just before its K-th file system change
  (:data:`STEPS`), exiting with :data:`KILLED_AT_STEP`, or with 0 when the save needs fewer;
- ``reap`` waits for the child and prints its wait status.

End of input exits. Forking keeps a trial at a few milliseconds instead of the seconds of a
fresh interpreter.
"""
from __future__ import annotations

import dataclasses
import itertools
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # test/: sim_samples

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from sim_samples import draw  # noqa: E402

from odom_laser_calib.config import EstimatorConfig  # noqa: E402
from odom_laser_calib.core.estimator import calibrate  # noqa: E402
from odom_laser_calib.io.outputs import save_outputs  # noqa: E402
from odom_laser_calib.pipeline.calibrator import CalibrationContext  # noqa: E402

#: Samples of the first variant; variant v has FIRST_SIZE + v (outlier rejection off, so
#: calibration.yaml's samples_used names the variant).
FIRST_SIZE = 40
#: A child that was not killed stops after this long, or when the server is gone [s].
CHILD_MAX_S = 20.0
#: The os functions that change the file system (or make a change durable) in a save: a
#: ``step`` child dies before one of them.
STEPS = ('open', 'mkdir', 'rmdir', 'unlink', 'replace', 'rename', 'chmod', 'fsync', 'link')
#: Exit status of a ``step`` child that died at its step.
KILLED_AT_STEP = 99


def _save_until_killed(out: Path, variants: list, context: CalibrationContext, *,
                       server: int) -> None:
    deadline = time.monotonic() + CHILD_MAX_S
    for result, items in itertools.cycle(variants):
        if time.monotonic() > deadline or os.getppid() != server:
            os._exit(0)
        save_outputs(out, result, items, context)


def _save_dying_at_step(out: Path, variant: tuple, context: CalibrationContext,
                        step: int) -> None:
    """Save ``variant`` once, dying just before the ``step``-th (1-based) file system change;
    opening a file counts only when it creates or truncates."""
    count = 0

    def dying(function):
        def wrapper(*args, **kwargs):
            nonlocal count
            creates = function is not original['open'] or len(args) > 1 and \
                args[1] & (os.O_CREAT | os.O_TRUNC | os.O_WRONLY | os.O_RDWR)
            if creates:
                count += 1
                if count == step:
                    os._exit(KILLED_AT_STEP)
            return function(*args, **kwargs)
        return wrapper

    original = {name: getattr(os, name) for name in STEPS}
    for name in STEPS:
        setattr(os, name, dying(original[name]))
    save_outputs(out, *variant, context)
    os._exit(0)


def main() -> int:
    out, reference, n_variants = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
    cv2.setNumThreads(0)  # no OpenCV worker threads across fork()
    base = draw(np.random.default_rng(7), FIRST_SIZE + n_variants).samples
    config = dataclasses.replace(EstimatorConfig(), outlier_iterations=0)
    context = CalibrationContext(0.05, 0.30, 'base_link', 'laser', 0, 'kill test')
    variants = []
    for v in range(n_variants):
        samples = base.subset(np.arange(FIRST_SIZE + v))
        variants.append((calibrate(samples, config), samples.to_list()))
    t0 = time.perf_counter()
    for result, items in variants:
        save_outputs(reference / str(len(items)), result, items, context)
    print(f'ready {(time.perf_counter() - t0) / n_variants * 1e3:.1f}', flush=True)
    pid = 0
    for line in sys.stdin:
        command, *rest = line.split()
        if command == 'go':
            start = int(rest[0]) if rest else 0
            pid = os.fork()
            if pid == 0:
                _save_until_killed(out, variants[start:] + variants[:start], context,
                                   server=os.getppid())
            print(pid, flush=True)
        elif command == 'step':
            step, start = int(rest[0]), int(rest[1]) if len(rest) > 1 else 0
            pid = os.fork()
            if pid == 0:
                _save_dying_at_step(out, variants[start], context, step)
            print(pid, flush=True)
        elif command == 'reap':
            _, status = os.waitpid(pid, 0)
            print(status, flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
