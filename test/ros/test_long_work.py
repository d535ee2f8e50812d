"""Long work off the executor: while ``~/save``'s final solve runs (made slow here), the node
keeps taking scans, publishing /diagnostics and answering its other services, and the save
still answers std_srvs/Trigger with the file it wrote: on the harness's
SingleThreadedExecutor with data (and the same while ``~/reset`` waits for a long match),
and on main()'s EventsExecutor (a node process)."""
from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from repo import ROOT
from ros_harness import DOMAIN_ID, Harness, node_overrides, node_process_env
from std_srvs.srv import SetBool, Trigger

from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.pipeline.worker import CalibrationWorker
from odom_laser_calib.sim.config import SimConfig
from odom_laser_calib.sim.stream import ScanEvent, generate

DRIVE_S = 40.0
#: How long the save's final solve is made to take [s].
SLOW_SOLVE_S = 3.0
#: ~/freeze answers within this while the save solves [s]: well before the solve ends (it
#: does not wait for it), with room for a machine running two other suites.
ANSWER_S = SLOW_SOLVE_S / 2
#: Scans published while the save solves (and while the reset waits), and /diagnostics
#: expected meanwhile (one every 0.5 s: this many come well within the solve).
SCANS_DURING_SAVE = 20
MIN_DIAGNOSTICS_DURING_SAVE = 2


@pytest.fixture(scope='module')
def stream():
    return generate(DRIVE_S, SimConfig(seed=5))


def _answers_and_takes_scans(h: Harness, freeze: bool, scans: list) -> None:
    """~/freeze answers within ANSWER_S, and every one of ``scans`` comes in."""
    received = h.node.session.pipeline.received['scan']
    t0 = time.monotonic()
    answer = h.freeze(freeze)
    freeze_s = time.monotonic() - t0
    assert answer.success and freeze_s < ANSWER_S, freeze_s
    h.play(scans, rate=20.0, keep_up=False)
    assert h.wait_for(lambda: h.node.session.pipeline.received['scan'] >= received + len(scans),
                      ANSWER_S), (received, h.node.session.pipeline.received['scan'])


def test_a_slow_save_and_a_slow_reset_stop_neither_inputs_nor_diagnostics_nor_services(
        tmp_path, stream, monkeypatch):
    """One node: while ~/save's final solve runs (made slow), scans come in, /diagnostics go
    on and ~/freeze answers, and the save answers after with the file it wrote; then while
    ~/reset waits for the match in progress, which a re-deskew can make last seconds (made to
    here), the same, and the reset answers after with no sample left."""
    final_estimate = Calibrator.final_estimate
    worker_reset = CalibrationWorker.reset

    def slow_solve(self, samples, *, refine):
        time.sleep(SLOW_SOLVE_S)
        return final_estimate(self, samples, refine=refine)

    def slow_reset(self):
        time.sleep(SLOW_SOLVE_S)  # the collector lock held by a long match
        worker_reset(self)

    monkeypatch.setattr(Calibrator, 'final_estimate', slow_solve)
    events = list(stream)
    split = int(len(events) * 0.9)
    scans = [e for e in events[split:] if isinstance(e, ScanEvent)]
    with Harness(node_overrides(stream, tmp_path / 'out')) as h:
        h.play(events[:split], rate=10.0)
        save = h.driver.create_client(Trigger, f'{h.fqn}/save')
        assert save.wait_for_service(timeout_sec=10.0)
        saving = save.call_async(Trigger.Request())
        assert h.wait_for(lambda: h.node.session.pipeline.frozen, ANSWER_S)  # the save began
        assert not saving.done()
        diagnostics = len(h.received['diagnostics'])
        _answers_and_takes_scans(h, True, scans[:SCANS_DURING_SAVE])
        assert h.wait_for(lambda: len(h.received['diagnostics']) - diagnostics >=
                          MIN_DIAGNOSTICS_DURING_SAVE, SLOW_SOLVE_S)
        assert not saving.done()  # all the above happened while the save solved
        response = h.wait(saving, 30.0)
        assert response.success, response.message
        assert Path(response.message).name == 'calibration.yaml'
        assert Path(response.message).is_file()

        monkeypatch.setattr(CalibrationWorker, 'reset', slow_reset)
        reset = h.driver.create_client(Trigger, f'{h.fqn}/reset')
        assert reset.wait_for_service(timeout_sec=10.0)
        resetting = reset.call_async(Trigger.Request())
        time.sleep(0.5)  # the reset waits for the match
        assert not resetting.done()
        _answers_and_takes_scans(h, False, scans[-SCANS_DURING_SAVE:])
        assert not resetting.done()  # all the above happened while the reset waited
        response = h.wait(resetting, 30.0)
        assert response.success, response.message
        assert h.node.session.pipeline.status().n_samples == 0


def _wait_until(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


#: The node process, its final solve made slow: ``main()`` spins the executor the
#: ``executor`` parameter names in the main thread (rclpy 7.1's EventsExecutor runs no
#: timers when spun in another thread, so the harness cannot host it).
SLOW_NODE = f'''
import sys, time
from odom_laser_calib.pipeline.calibrator import Calibrator
final_estimate = Calibrator.final_estimate
def slow(self, samples, *, refine):
    time.sleep({SLOW_SOLVE_S!r})
    return final_estimate(self, samples, refine=refine)
Calibrator.final_estimate = slow
from odom_laser_calib.ros.node import main
sys.exit(main(['calibration_node', *sys.argv[1:]]))
'''
PROCESS_TIMEOUT_S = 30.0


def test_on_the_events_executor_a_slow_save_stops_neither_diagnostics_nor_services(tmp_path):
    """main()'s default executor: no data, so the save answers why it did not save, after
    the slow solve; meanwhile /diagnostics come and ~/freeze answers."""
    env = node_process_env(tmp_path)
    node = subprocess.Popen(
        [sys.executable, '-c', SLOW_NODE, '--ros-args', '-r', '__node:=slow_saver',
         '-p', 'executor:=events', '-p', f'output.directory:={tmp_path / "out"}'],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    probe = Node('long_work_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    spin = threading.Thread(target=executor.spin, daemon=True)
    spin.start()
    try:
        diagnostics: list = []
        probe.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
        save = probe.create_client(Trigger, '/slow_saver/save')
        freeze = probe.create_client(SetBool, '/slow_saver/freeze')
        assert save.wait_for_service(timeout_sec=PROCESS_TIMEOUT_S)
        assert freeze.wait_for_service(timeout_sec=PROCESS_TIMEOUT_S)
        assert _wait_until(lambda: diagnostics, PROCESS_TIMEOUT_S)
        saving = save.call_async(Trigger.Request())
        time.sleep(0.5)  # the save is in its final solve
        assert not saving.done()
        before = len(diagnostics)
        t0 = time.monotonic()
        answer = Harness.wait(freeze.call_async(SetBool.Request(data=True)), SLOW_SOLVE_S)
        freeze_s = time.monotonic() - t0
        assert answer.success and freeze_s < ANSWER_S, freeze_s
        assert _wait_until(lambda: len(diagnostics) - before >=
                                  MIN_DIAGNOSTICS_DURING_SAVE, SLOW_SOLVE_S)
        assert not saving.done()
        response = Harness.wait(saving, PROCESS_TIMEOUT_S)
        assert not response.success and 'motion samples' in response.message, response.message
    finally:
        executor.shutdown(timeout_sec=5.0)
        probe.destroy_node()
        rclpy.try_shutdown(context=context)
        node.send_signal(signal.SIGINT)
        try:
            node.communicate(timeout=PROCESS_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            node.kill()
            node.communicate()
