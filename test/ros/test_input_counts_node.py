"""The input counts in the node's /diagnostics over real rclpy and DDS: scans set aside by
``~/freeze true`` … ``~/freeze false`` are ``ignored.scans_while_frozen``, not
``missing.scan`` (messages lost in transport)."""
from __future__ import annotations

import pytest
from ros_harness import Harness

from odom_laser_calib.sim.config import SimConfig
from odom_laser_calib.sim.stream import ScanEvent, generate

S = 1_000_000_000
#: Seconds of data before, during and after the freeze.
BEFORE_S, FROZEN_S, AFTER_S = 4.0, 10.0, 4.0
#: Scans the sensor-data QoS (best effort) may really lose on a loaded machine, as a
#: fraction of those published; before the fix, the 10 s freeze alone made 100 "missing".
TRANSPORT_LOSS_FRACTION = 0.05
WAIT_S = 20.0


@pytest.fixture(scope='module')
def stream():
    return generate(BEFORE_S + FROZEN_S + AFTER_S, SimConfig(seed=5, scan_beams=180))


def test_scans_while_frozen_are_ignored_not_missing(tmp_path, stream):
    start = stream.events[0].stamp_ns
    parts = [[ev for ev in stream if lo * S <= ev.stamp_ns - start < hi * S]
             for lo, hi in ((0, BEFORE_S), (BEFORE_S, BEFORE_S + FROZEN_S),
                            (BEFORE_S + FROZEN_S, 1e9))]
    n_scans = sum(isinstance(ev, ScanEvent) for ev in stream)
    n_frozen = sum(isinstance(ev, ScanEvent) for ev in parts[1])
    overrides = {'odometry.nominal_wheel_radius': stream.nominal['wheel_radius'],
                 'odometry.nominal_wheel_base': stream.nominal['wheel_base'],
                 'output.directory': str(tmp_path)}
    with Harness(overrides) as h:
        h.play(parts[0], rate=5.0)
        assert h.freeze(True).success
        h.play(parts[1], rate=5.0)
        assert h.freeze(False).success
        h.play(parts[2], rate=5.0)
        received = h.node.session.received
        assert h.wait_for(lambda: int(h.values().get('received.scan', 0)) == received('scan')
                          and received('scan') >= (1 - TRANSPORT_LOSS_FRACTION) * n_scans,
                          WAIT_S), (h.values(), n_scans)
        values = h.values()
    allowed = TRANSPORT_LOSS_FRACTION * n_scans
    assert int(values.get('ignored.scans_while_frozen', 0)) >= \
        (1 - TRANSPORT_LOSS_FRACTION) * n_frozen, values
    assert int(values.get('missing.scan', 0)) <= allowed, values
    assert int(values.get('missing.odometry', 0)) <= allowed, values
    assert not any(k.startswith('rejected.scan_time') for k in values), values
