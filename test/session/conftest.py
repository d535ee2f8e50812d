"""The sessions' tests share one short simulated drive (seed 5, 180 beams)."""
from __future__ import annotations

import pytest
from live_feed import DRIVE_S, live_session

from odom_laser_calib.sim import SimConfig, generate


@pytest.fixture(scope='module')
def stream():
    return generate(DRIVE_S, SimConfig(seed=5, scan_beams=180))


@pytest.fixture
def session(stream):
    session = live_session(stream)
    yield session
    session.stop()
