"""The drift monitor against ground truth in the simulator (issue 19): false alarms without a
change, detection delays of step changes and of a slow ramp.

Each run calibrates the simulated robot as a user would (``--calibration-min`` of teleop
driving through the node's pipeline, the estimate as ~/save takes it), then monitors
navigation-like driving (``SimConfig.driver = 'navigation'``: waypoints, gentle curves) of
another seed against that reference, with the scenario's change of the true robot at
``--change-at-min``. Reported per run: the alarms (parameter, sign, when the change began by
the monitor and when it was found, in minutes of data time), and the final drift against the
true change in σ.

The scan matcher's floor (``core.systematic``) is in the reference's covariance (added to
the time offset's joint covariance as ``bench_bag.joint_with_floor`` does, until
``core.time_offset.joint_covariance`` adds it itself) and in the monitor's blocks;
``--no-floor`` leaves it out of both (as before it was modelled).

    python benchmarks/monitor_sim.py --scenario none --hours 10 --seeds 1
    python benchmarks/monitor_sim.py --scenario step-yaw --hours 1 --seeds 10 --jobs 2
    python benchmarks/monitor_sim.py --scenario none --hours 4 --calibration-min 60
"""
from __future__ import annotations

import argparse
import math
import multiprocessing
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_bag import joint_with_floor  # noqa: E402

from odom_laser_calib.config import MonitorConfig  # noqa: E402
from odom_laser_calib.core.drift import Reference  # noqa: E402
from odom_laser_calib.core.likelihood import PARAM_NAMES  # noqa: E402
from odom_laser_calib.core.samples import MotionSamples  # noqa: E402
from odom_laser_calib.parameters import build_configs, build_monitor_configs  # noqa: E402
from odom_laser_calib.pipeline.calibrator import Calibrator  # noqa: E402
from odom_laser_calib.session.monitor import MonitorSession  # noqa: E402
from odom_laser_calib.sim.config import SimConfig  # noqa: E402
from odom_laser_calib.sim.stream import OdomEvent, ScanEvent, iter_chunks  # noqa: E402

#: The estimator's settings without the matching floor (``--no-floor``).
NO_FLOOR = {'estimator.matching_floor.translation': 0.0,
            'estimator.matching_floor.rotation': 0.0,
            'estimator.matching_floor.translation_fraction': 0.0,
            'estimator.matching_floor.rotation_fraction': 0.0,
            'estimator.matching_floor.translation_per_rotation': 0.0}

#: name -> (parameter, step as a fraction of the true value or absolute, rate per hour).
SCENARIOS = {
    'none': ('', 0.0, 0.0),
    'step-left-radius': ('wheel_radius_left', -0.005, 0.0),
    'step-base': ('wheel_base', 0.01, 0.0),
    'step-yaw': ('laser_yaw', math.radians(0.5), 0.0),
    'step-x': ('laser_x', 0.02, 0.0),
    'ramp-left-radius': ('wheel_radius_left', 0.0, -0.01),
}
RELATIVE = ('wheel_radius_left', 'wheel_radius_right', 'wheel_base')
SCANNERS = {
    '360': {},
    '270': dict(scan_fov_rad=math.radians(270.0), scan_beams=1081, scan_rate_hz=40.0,
                odom_rate_hz=100.0),
}


@dataclass
class RunResult:
    seed: int
    hours: float
    alarms: list
    final_z_true: list
    monitor_cpu_s: float
    sim_cpu_s: float
    blocks: int
    reference_z: list
    ramp_at_alarm: float | None = None
    #: The final window's σ per parameter, in design sizes.
    std_design: list | None = None


def _feed(target, events) -> None:
    for ev in events:
        if isinstance(ev, OdomEvent):
            target.add_odometry_pose(ev.stamp_ns, ev.pose)
        elif isinstance(ev, ScanEvent):
            target.add_scan(ev.scan)


def _change_fields(config: SimConfig, scenario: str, at_s: float) -> dict:
    name, step, rate_h = SCENARIOS[scenario]
    if not name:
        return {}
    truth = config.truth()[name]
    scale = truth if name in RELATIVE else 1.0
    return dict(change_parameter=name, change_at_s=at_s, change_step=step * scale,
                change_rate_per_s=rate_h * scale / 3600.0)


def run(args: tuple) -> RunResult:
    seed, scenario, hours, scanner, calibration_min, change_at_min, floor = args
    base = SimConfig(seed=seed, **SCANNERS[scanner])
    configs = build_configs({'odometry.nominal_wheel_radius': base.nominal_wheel_radius_m,
                             'odometry.nominal_wheel_base': base.nominal_wheel_base_m,
                             **({} if floor else NO_FLOOR)})
    calibrator = Calibrator(configs)
    for chunk in iter_chunks(calibration_min * 60.0, base):
        _feed(calibrator, chunk.events)
    result = calibrator.estimate()
    _, covariance = joint_with_floor(result, MotionSamples.pack(calibrator.samples()))
    truth0 = np.array([base.truth()[n] for n in PARAM_NAMES])
    reference = Reference(result.estimate.params, covariance,
                          result.noise.std, 0.0, f'sim seed {seed}', 'calibration drive')
    ref_z = ((result.estimate.params - truth0) / np.sqrt(np.diag(covariance))).tolist()
    drive = base.replace(seed=seed + 10_000, driver='navigation',
                         **_change_fields(base, scenario, change_at_min * 60.0))
    states = []
    # The monitor node's defaults (its keyframes.* differ from the calibration's).
    monitor_configs, monitor = build_monitor_configs({
        'odometry.nominal_wheel_radius': base.nominal_wheel_radius_m,
        'odometry.nominal_wheel_base': base.nominal_wheel_base_m})
    monitor_configs['estimator'] = configs['estimator']  # the floor, or none
    session = MonitorSession(monitor_configs, monitor, reference, {
        'nominal': {'wheel_radius': base.nominal_wheel_radius_m,
                    'wheel_base': base.nominal_wheel_base_m}},
        threaded=False, on_state=states.append)
    monitor_cpu = sim_cpu = 0.0
    t0 = time.process_time()
    for chunk in iter_chunks(hours * 3600.0, drive):
        t1 = time.process_time()
        sim_cpu += t1 - t0
        _feed(session.pipeline, chunk.events)
        t0 = time.process_time()
        monitor_cpu += t0 - t1
    start = session.first_sample_ns or 0
    alarms, seen = [], set()
    ramp_at = None
    for state in states:
        for a in state.alarms:
            if a.index in seen:
                continue
            seen.add(a.index)
            alarms.append((a.name, a.sign, round((a.since_ns - start) * 1e-9 / 60.0, 1),
                           round((a.detected_ns - start) * 1e-9 / 60.0, 1), a.alternatives))
            name, _, rate_h = SCENARIOS[scenario]
            if rate_h and ramp_at is None and a.name == name:
                t_s = (a.detected_ns - start) * 1e-9 - change_at_min * 60.0
                ramp_at = rate_h * max(t_s, 0.0) / 3600.0
    final = states[-1] if states else None
    z_true, std_design = [], []
    if final is not None:
        std_design = [round(p.std / p.design_size, 2) for p in final.parameters]
        t_end = (final.stamp_ns - start) * 1e-9
        truth_now = np.array([drive.truth_at(t_end)[n] for n in PARAM_NAMES])
        for p, truth in zip(final.parameters, truth_now):
            z_true.append(round(float((p.change - (truth - p.reference)) / p.std), 2))
    return RunResult(seed, hours, alarms, z_true, monitor_cpu, sim_cpu,
                     len(states), [round(z, 2) for z in ref_z], ramp_at, std_design)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--scenario', choices=list(SCENARIOS), default='none')
    ap.add_argument('--hours', type=float, default=1.0)
    ap.add_argument('--seeds', type=int, default=1)
    ap.add_argument('--first-seed', type=int, default=1)
    ap.add_argument('--scanner', choices=list(SCANNERS), default='360')
    ap.add_argument('--calibration-min', type=float, default=10.0)
    ap.add_argument('--change-at-min', type=float, default=20.0)
    ap.add_argument('--jobs', type=int, default=1)
    ap.add_argument('--no-floor', action='store_true',
                    help='leave the matching floor out of the reference and the monitor')
    a = ap.parse_args(argv)
    jobs = [(s, a.scenario, a.hours, a.scanner, a.calibration_min, a.change_at_min,
             not a.no_floor) for s in range(a.first_seed, a.first_seed + a.seeds)]
    if a.jobs > 1:
        with multiprocessing.Pool(a.jobs) as pool:
            results = pool.map(run, jobs)
    else:
        results = [run(j) for j in jobs]
    design = MonitorConfig().false_alarms_per_hour
    print(f'scenario {a.scenario}, scanner {a.scanner}, {a.hours:g} h of navigation driving '
          f'per seed, reference from {a.calibration_min:g} min of teleop, change at '
          f'{a.change_at_min:g} min; matching floor {"off" if a.no_floor else "on"}')
    delays = []
    false_alarms = 0
    for r in results:
        target = SCENARIOS[a.scenario][0]
        wrong = [x for x in r.alarms if x[0] != target]
        false_alarms += len(wrong)
        right = [x for x in r.alarms if x[0] == target]
        if right:
            delays.append(right[0][3] - a.change_at_min)
        print(f'seed {r.seed}: blocks {r.blocks}, alarms {r.alarms}, final z vs truth '
              f'{r.final_z_true}, window σ / design size {r.std_design}, '
              f'reference z {r.reference_z}, monitor CPU '
              f'{r.monitor_cpu_s:.0f} s ({100 * r.monitor_cpu_s / (3600 * r.hours):.2f} % of a '
              f'core), sim CPU {r.sim_cpu_s:.0f} s'
              + (f', ramp at alarm {100 * r.ramp_at_alarm:.2f} %' if r.ramp_at_alarm is not None
                 else ''))
    hours = sum(r.hours for r in results)
    print(f'alarms on other parameters than the changed one (false): {false_alarms} in '
          f'{hours:g} h = {false_alarms / hours:.3f}/h (design {design:g}/h)')
    if SCENARIOS[a.scenario][0]:
        found = len(delays)
        print(f'detected in {found} of {len(results)} seeds; delay [min of driving]: '
              + (f'median {np.median(delays):.1f}, max {max(delays):.1f}, all {delays}'
                 if delays else 'none'))
    return 0


if __name__ == '__main__':
    sys.exit(main())
