"""One description of every parameter (odom_laser_calib.parameters.ParamSpec), and the same
refusals everywhere: build_configs and the params-file reader refuse unknown names (naming the
closest valid ones, as the node does) and wrong types, as the simulator does for its own
(test/sim/test_sim_node.py runs its node). ROS-free."""
from __future__ import annotations

import dataclasses
import math

import pytest

from odom_laser_calib.io.params_file import ParamsFileError, parse_params
from odom_laser_calib.parameters import (
    CALIBRATION_ONLY_PARAMETERS,
    MONITOR_INPUT_PARAMETERS,
    MONITOR_PARAMETERS,
    PARAMETERS,
    ParamSpec,
    build_configs,
)
from odom_laser_calib.sim.config import SIM_PARAMETERS, SimConfig


def _params_file(params: dict) -> dict:
    return {'odom_laser_calib': {'ros__parameters': params}}


# -- build_configs -------------------------------------------------------------------------
def test_build_configs_refuses_a_misspelt_name_naming_the_right_one():
    with pytest.raises(ValueError, match=r'odometry\.nominal_wheelbase \(did you mean '
                                         r'odometry\.nominal_wheel_base'):
        build_configs({'odometry.nominal_wheelbase': 0.31})


@pytest.mark.parametrize('name, value, expected', [
    ('odometry.nominal_wheel_radius', '0.05', r'odometry\.nominal_wheel_radius must be a number'),
    ('icp.max_iterations', True, r'icp\.max_iterations must be an integer'),
    ('icp.max_iterations', 2.5, r'icp\.max_iterations must be an integer'),
    ('scan.deskew', 1, r'scan\.deskew must be true or false'),
    ('base_frame', 3, r'base_frame must be a string'),
    ('odometry.source', 'imu', r'odometry\.source is .imu.; expected one of odom, joint_states'),
    ('icp.max_iterations', 0, r'icp\.max_iterations = 0 is outside \[1, 1000\]'),
    ('odometry.max_gap', math.nan, r'odometry\.max_gap must not be NaN'),
])
def test_build_configs_refuses_a_wrong_type_or_value(name, value, expected):
    with pytest.raises(ValueError, match=expected):
        build_configs({name: value})


def test_build_configs_takes_an_int_for_a_float_as_that_float():
    configs = build_configs({'odometry.nominal_wheel_base': 1, 'icp.max_iterations': 7})
    assert type(configs['odometry'].nominal_wheel_base_m) is float
    assert configs['odometry'].nominal_wheel_base_m == 1.0
    assert configs['icp'].max_iterations == 7


def test_build_configs_of_nothing_is_every_default():
    configs = build_configs({})
    for spec in PARAMETERS:
        assert getattr(configs[spec.section], spec.field) == spec.default, spec.name


def test_a_parameters_ros_prefix_is_its_config_section():
    for spec in PARAMETERS + MONITOR_PARAMETERS:
        prefix, dot, _ = spec.name.partition('.')
        assert (prefix if dot else 'node') == spec.section, spec.name


def test_the_monitor_leaves_out_the_solver_the_saves_and_the_outputs():
    assert {p.section for p in CALIBRATION_ONLY_PARAMETERS} == {
        'estimator', 'time_offset', 'output', 'convergence', 'paths', 'tf', 'initial'}
    assert {p.name for p in MONITOR_INPUT_PARAMETERS}.isdisjoint(
        p.name for p in CALIBRATION_ONLY_PARAMETERS)
    assert len(MONITOR_INPUT_PARAMETERS) + len(CALIBRATION_ONLY_PARAMETERS) == len(PARAMETERS)


# -- the params-file reader ----------------------------------------------------------------
def test_params_file_refuses_a_misspelt_name_naming_the_right_one():
    with pytest.raises(ParamsFileError, match=r'odometry\.nominal_wheelbase \(did you mean '
                                              r'odometry\.nominal_wheel_base'):
        parse_params(_params_file({'odometry.nominal_wheelbase': 0.31}))


def test_params_file_refuses_a_string_for_a_number_and_takes_an_int():
    with pytest.raises(ParamsFileError, match=r'odometry\.nominal_wheel_radius must be a number, '
                                              r"got '0\.05'"):
        parse_params(_params_file({'odometry.nominal_wheel_radius': '0.05'}))
    values = parse_params(_params_file({'odometry.nominal_wheel_base': 1}))
    assert values == {'odometry.nominal_wheel_base': 1.0}
    assert type(values['odometry.nominal_wheel_base']) is float


# -- one description -----------------------------------------------------------------------
def test_the_simulator_is_described_with_the_same_spec_type():
    assert all(isinstance(s, ParamSpec) for s in PARAMETERS + SIM_PARAMETERS)
    assert [s.name for s in SIM_PARAMETERS] == [f.name for f in dataclasses.fields(SimConfig)
                                                if f.name != 'extra_lasers']  # no parameter
    default = SimConfig()
    for spec in SIM_PARAMETERS:
        assert getattr(default, spec.name) == spec.default, spec.name
        assert '[' not in spec.description, f'{spec.name}: the unit belongs in spec.unit'
    radius = next(s for s in SIM_PARAMETERS if s.name == 'true_wheel_radius_left_m')
    assert (radius.unit, radius.min_value, radius.max_value) == ('m', 0.005, 1.0)


def test_simconfig_refuses_the_same_way():
    with pytest.raises(ValueError, match=r'scan_beams must be an integer'):
        SimConfig(scan_beams=360.0)
    with pytest.raises(ValueError, match=r'odom_rate_hz must be a number'):
        SimConfig(odom_rate_hz='50')
    assert SimConfig(odom_rate_hz=50).odom_rate_hz == 50.0

