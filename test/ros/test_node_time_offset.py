"""The time offset live over real DDS: scans stamped 30 ms late reach the node; its saved
calibration.yaml and its calibration.time_offset parameter give the offset."""
from __future__ import annotations

import pytest
import yaml
from ros_harness import Harness

from odom_laser_calib.sim.config import SimConfig
from odom_laser_calib.sim.stream import generate

DRIVE_S = 90.0
SCAN_OFFSET_S = 0.030
#: δ within max(this, DELTA_SIGMA_TOL σ) of the truth [s] (transport may lose some scans).
DELTA_ABS_TOL_S = 0.002
DELTA_SIGMA_TOL = 3.0
SIGMA_TOL = 3.0


def test_a_lagging_laser_is_found_live_and_saved(tmp_path):
    stream = generate(DRIVE_S, SimConfig(seed=8, scan_stamp_offset_s=SCAN_OFFSET_S))
    overrides = {'odometry.nominal_wheel_radius': stream.nominal['wheel_radius'],
                 'odometry.nominal_wheel_base': stream.nominal['wheel_base'],
                 'output.directory': str(tmp_path)}
    with Harness(overrides) as h:
        h.play(stream, rate=5.0)
        response = h.save()
        assert response.success, response.message
        doc = yaml.safe_load(open(response.message))
        offset = doc['time_offset']
        assert offset['estimated']
        assert abs(offset['value'] - SCAN_OFFSET_S) <= max(DELTA_ABS_TOL_S,
                                                          DELTA_SIGMA_TOL * offset['std'])
        for name, true in stream.truth.items():
            assert abs(doc[name] - true) < SIGMA_TOL * doc['std'][name], name
        values = h.get_parameters(['calibration.time_offset', 'calibration.time_offset_std'])
        assert values['calibration.time_offset'] == pytest.approx(offset['value'])
        assert values['calibration.time_offset_std'] == pytest.approx(offset['std'])
