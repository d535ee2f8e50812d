"""The one place defaults live, and the one place each ROS parameter is described: frozen
dataclasses, one per component; one per section of the node's parameters.

A field made with :func:`param` is a ROS parameter: its metadata holds the parameter's name
(``<section>.<…>``, the section being its dataclass in
:data:`odom_laser_calib.parameters.SECTIONS`), description, unit and range, from which the
node declares it, ``build_configs`` and the params-file reader check it, and
``scripts/gen_param_docs.py`` writes config/*.yaml and doc/parameters.md. A comment above a
field says why its default is what it is. The core takes the dataclasses as plain arguments.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: The ``bag`` command re-estimates only once the samples grew by at least this fraction (or
#: by ``estimator.update_min_growth``, if larger): a bag's intermediate estimates steer the
#: first guesses and the deskew but nobody watches them, and the final estimate uses every
#: sample. A 20-minute drive took 152 re-estimates at 0.02 and 46 at 0.1; the whole bag took
#: 18.7-23.4 s against 12.5-16.6 s, with the same final estimate within 0.05σ [-].
BAG_UPDATE_MIN_GROWTH = 0.1


def param(default: Any, name: str, description: str, unit: str = '',
          lo: float | None = None, hi: float | None = None, *,
          choices: tuple[str, ...] = (), mutable: bool = False) -> Any:
    """A field that is the ROS parameter ``name``, with its ``description`` (what
    ``ros2 param describe``, ``--help``, the params files and doc/parameters.md say), its
    ``unit``, the inclusive range ``lo`` .. ``hi`` of a number or the ``choices`` of a
    string; ``mutable``: it may change while the node runs (read-only otherwise)."""
    return field(default=default, metadata={'param': {
        'name': name, 'description': description, 'unit': unit, 'min_value': lo,
        'max_value': hi, 'choices': choices, 'mutable': mutable}})


@dataclass(frozen=True)
class EstimatorConfig:
    """Settings of the closed-form solver (Censi et al. 2013, Sec. IV–V), and how often the
    node re-runs it (``estimator.*``).

    Outlier rejection: ``outlier_iterations`` rounds, each dropping the ``outlier_fraction`` of
    the current inliers with the largest χ² residual. The defaults (4 × 2 %, 7.8 % of the
    samples in all) cover the few percent of wheel-slip and mis-matched intervals typical of
    teleop logs while costing a clean data set only about 4 % of its information; the noise
    estimate is corrected for the trimming (consistency factor of a truncated χ²₃).
    """

    update_period_s: float = param(2.0, 'estimator.update_period',
                                   're-estimate after this much data time', 's', 0.1, 3600.0)
    #: Keeps the cost of re-estimating all N samples about linear in N over a long drive.
    update_min_growth: float = param(
        0.02, 'estimator.update_min_growth', 'and once the samples grew by this fraction since '
        f'the last estimate (the bag command: at least {BAG_UPDATE_MIN_GROWTH:g})', '', 0.0, 1.0)
    max_samples: int = param(20000, 'estimator.max_samples',
                             'motion samples kept (oldest dropped first)', 'samples', 10, 1000000)
    outlier_iterations: int = param(4, 'estimator.outlier_iterations',
                                    'outlier rejection rounds', 'rounds', 0, 20)
    outlier_fraction: float = param(0.02, 'estimator.outlier_fraction',
                                    'fraction of the inliers dropped per round, by largest chi2',
                                    '', 0.0, 0.49)
    #: After the trimming rounds, samples whose χ² is below this quantile of χ²₃ are
    #: re-admitted (one-step reweighting) so that the covariance matches the actual spread.
    inlier_chi2_quantile: float = 0.999
    #: Below it the solve raises TooFewSamplesError.
    min_samples: int = param(10, 'estimator.min_samples', 'fewest samples for an estimate',
                             'samples', 3, 100000)
    use_scan_covariance: bool = param(
        False, 'estimator.use_scan_covariance',
        'use PL-ICP covariances instead of estimating the noise from residuals')
    refine_on_save: bool = param(True, 'estimator.refine_on_save',
                                 'maximum-likelihood refinement for the estimate ~/save writes')
    #: Run the maximum-likelihood refinement after the closed form. Off by default: on our
    #: Monte Carlo runs the closed form already reaches the Cramér–Rao bound within 1 %
    #: and the refinement costs about 2.5 times the solve (benchmarks/bench_solver.py).
    refine: bool = False
    #: Largest condition number of the (whitened) linear step for J21, J22 before the wheel
    #: motions are called a single curvature.
    max_linear_condition: float = 1.0e3
    #: A sample turns when the laser rotated more than this over it [rad] (5.7°).
    min_sample_rotation_rad: float = 0.1
    #: A sample translates when |Δφ_L + Δφ_R| exceeds this fraction of |Δφ_L| + |Δφ_R|.
    min_travel_fraction: float = 0.2
    #: Fewer turning (or translating) samples than this: StraightOnlyError (SpinOnlyError).
    min_informative_samples: int = 3
    #: Floor on the estimated scan-matching noise, per component [m, m, rad].
    min_noise_std_m: float = 1.0e-5
    min_noise_std_rad: float = 1.0e-6
    #: The scan matcher's floor (``core.systematic``): a bias that every sample's laser
    #: motion shares does not average out, and after hours it exceeds the random error's σ.
    #: Measured against the simulator's truth (``benchmarks/matching_floor.py``: 6 × 40 min of
    #: teleop per scanner, 270° × 1081 beams at 20 and 40 Hz and 360° × 360 at 10 Hz, all
    #: sweeping and deskewed), the terms fitted together per keyframe pair, ± the seeds'
    #: standard error, for the three scanners: constant x -0.007 ± 0.003, -0.002 ± 0.003,
    #: -0.020 ± 0.008 mm, y within ±0.008 mm, θ +0.05 ± 0.07, +0.11 ± 0.07, +0.13 ± 0.18
    #: millidegrees; a scale of the translation -0.34 ± 0.38, -0.56 ± 0.12, +0.65 ± 0.17
    #: (× 1e-4: the matches stop short or overshoot), its turn within ±0.8e-4; a scale of the
    #: rotation +0.04 ± 0.07, -0.01 ± 0.05, +0.10 ± 0.03 (× 1e-4); x and y per rotation within
    #: ±0.04 mm/rad, y +0.064 ± 0.026 mm/rad with the 360° scanner. Each σ is the RMS over the
    #: scanners (and over x and y, scale and turn) of √(β² + se²), to one significant figure,
    #: so that the measured terms are about 1σ draws of it.
    matching_floor_translation_m: float = param(
        1.0e-5, 'estimator.matching_floor.translation',
        "prior 1 sigma of a scan-matching bias that every sample's laser motion shares, along "
        'its x and y: its effect on the estimate is added to the covariance (a common bias does '
        'not average out; 0: none)', 'm', 0.0, 0.01)
    matching_floor_rotation_rad: float = param(
        3.0e-6, 'estimator.matching_floor.rotation', '... of its rotation', 'rad', 0.0, 0.01)
    matching_floor_translation_fraction: float = param(
        5.0e-5, 'estimator.matching_floor.translation_fraction',
        "... in proportion to each sample's translation, a scale and a turn of it, each", '',
        0.0, 0.1)
    matching_floor_rotation_fraction: float = param(
        8.0e-6, 'estimator.matching_floor.rotation_fraction',
        "... in proportion to each sample's rotation", '', 0.0, 0.1)
    matching_floor_translation_per_rotation_m_rad: float = param(
        4.0e-5, 'estimator.matching_floor.translation_per_rotation',
        "... of its x and y in proportion to each sample's rotation", 'm/rad', 0.0, 0.01)


@dataclass(frozen=True)
class ScanConfig:
    """Settings of scan preprocessing (``scan.*``, ``scan.preprocess``).

    The sensor's own ``range_min`` / ``range_max`` always apply (REP 117: a reading is valid
    when ``range_min <= r <= range_max``); these settings can only tighten them, e.g. to drop
    returns from the robot's own body or drivers that report ``range_max`` for "no return".
    """

    #: One per laser; the first is the primary laser (``laser_frame``, ``scan.upside_down``
    #: and ``initial.laser_x`` … are its). Relative names, so remapping and namespaces apply.
    topics: tuple[str, ...] = param(
        ('scan',), 'scan.topics', 'the scan topics, one per laser on the robot (each with its '
        'own frame_id): the odometry and every laser are calibrated in one estimate')
    #: ROS has no empty typed list: [false] is "none".
    upside_down_lasers: tuple[bool, ...] = param(
        (False,), 'scan.upside_down_lasers', 'for each laser after the first (scan.topics), '
        'whether it is mounted upside down (false where not given); the first laser\'s is '
        'scan.upside_down')
    deskew: bool = param(True, 'scan.deskew',
                         'motion-compensate scans with odometry over the sweep')
    #: The scans are mirrored where they enter the pipeline (beam angles negated) and the
    #: laser pose is estimated for the upright frame.
    upside_down: bool = param(
        False, 'scan.upside_down', 'the laser is mounted upside down (roll pi, beams sweep '
        'clockwise seen from above): scans are mirrored, the outputs add roll pi')
    #: Rejected readings count as 'below_min' ...
    min_range_m: float = param(0.0, 'scan.min_range',
                               'readings below max(range_min, this) are dropped', 'm',
                               0.0, 1000.0)
    #: ... and 'above_max'.
    max_range_m: float = param(float('inf'), 'scan.max_range',
                               'readings above min(range_max, this) are dropped', 'm',
                               0.0, float('inf'))
    #: Readings within this margin below the sensor's ``range_max`` count as 'above_max' [m]
    #: (0 keeps readings equal to range_max, as REP 117 says).
    range_max_margin_m: float = 0.0


@dataclass(frozen=True)
class IcpConfig:
    """Settings of the PL-ICP scan matcher (Censi, ICRA 2008; ``plicp.match``; ``icp.*``).

    Gating, per iteration: a correspondence is kept when its point-to-line distance is below
    ``max_correspondence_dist_m``, below the ``1 - trim_fraction`` quantile of all distances
    and below ``adaptive_mult`` times the ``adaptive_quantile`` quantile (csm's
    "outliers_adaptive_order/mult"), whichever is smallest.
    """

    max_correspondence_dist_m: float = param(
        0.5, 'icp.max_correspondence_dist',
        'largest point-to-line distance of a correspondence', 'm', 0.001, 5.0)
    #: Fraction of the worst correspondences dropped each iteration [0..0.5).
    trim_fraction: float = 0.05
    #: Quantile of the distances used by the adaptive gate (0 disables it) [0..1].
    adaptive_quantile: float = 0.7
    #: The adaptive gate is this many times the ``adaptive_quantile`` distance [-].
    adaptive_mult: float = 3.0
    #: Converged when the step changes the translation by less than this [m] ...
    epsilon_xy_m: float = 1.0e-4
    #: ... and the rotation by less than this [rad].
    epsilon_theta_rad: float = 3.0e-5
    #: Then the match fails with 'max_iterations'.
    max_iterations: int = param(40, 'icp.max_iterations', 'PL-ICP iterations before giving up',
                                'iterations', 1, 1000)
    #: Fewest valid correspondences for a match; fewer fails 'too_few_correspondences'.
    min_correspondences: int = 30
    #: Fewest correspondences as a fraction of the current scan's points [0..1]; below it
    #: the scans do not overlap enough ('too_few_correspondences').
    min_correspondence_fraction: float = 0.25
    #: Reference segments longer than this are not lines but jumps (occlusions, gaps) [m].
    max_segment_length_m: float = 0.5
    #: Lines of the metric: the total-least-squares line of the 2k contiguous reference points
    #: around the segment between the two bracketing points, k = this length / (2 × the
    #: segment's length), at least 1 (0 = always the line through the two points, Censi 2008).
    #: Dense scans need it: with 1 cm range noise, two points 1 cm apart give a random line [m].
    line_fit_length_m: float = 0.2
    #: A line fit (see ``line_fit_length_m``) is straight when its RMS residual is at most
    #: this many ``range_noise_std_m``: more is not noise but a bend. Else a shorter or
    #: one-sided window is tried, and a segment with no straight fit spans a corner or an edge
    #: and gets no line: a line bent across a corner biases the match. Measured on a 20-minute
    #: drive (270°, 1081 beams, 1 cm noise, instantaneous scans), mean error along the laser's
    #: x per keyframe pair (± 0.018 mm): +0.17 mm with no test, +0.106 mm at 2, +0.050 mm at
    #: 1.5, -0.006 mm at 1.05, -0.031 mm at 0.9; -0.013 mm at 1.05 once fits of 4 points or
    #: fewer always count as straight (as now). Near 1 the bias of bent fits (positive) and
    #: that of short, noisier fits (negative) balance: a value for 1 cm of noise [-].
    max_line_rms_sigma: float = 1.05
    #: The same length for the smoother line fits that the degeneracy test uses [m].
    degeneracy_fit_length_m: float = 0.5
    #: Also the covariance's range noise.
    range_noise_std_m: float = param(
        0.01, 'icp.range_noise_std',
        "the laser's range noise (1 sigma): line fits with more residual are bent (corners)",
        'm', 0.0001, 1.0)
    #: The match is degenerate when the weakest direction of the translation information,
    #: relative to the strongest (from the smooth normals of the matched reference surface),
    #: is below this: a corridor, all normals parallel [-].
    min_normal_spread: float = 0.02
    #: The solution may not move farther than this from the initial guess ('diverged') [m] ...
    max_deviation_xy_m: float = 1.0
    #: ... nor turn more than this away from it [rad].
    max_deviation_theta_rad: float = 0.7
    #: RMS point-to-line residual above which the match fails as 'poor_fit' [m].
    max_residual_m: float = 0.1


@dataclass(frozen=True)
class OdometryConfig:
    """Where wheel rotations come from, and how odometry is buffered (``odometry.*``)."""

    #: 'odom': nav_msgs/Odometry poses, turned into wheel rotations with the nominal values;
    #: 'joint_states': sensor_msgs/JointState wheel positions.
    source: str = param('odom', 'odometry.source',
                        "where wheel rotations come from: 'odom' or 'joint_states'",
                        choices=('odom', 'joint_states'))
    nominal_wheel_radius_m: float = param(0.05, 'odometry.nominal_wheel_radius',
                                          'wheel radius the robot odometry uses', 'm',
                                          0.001, 10.0)
    nominal_wheel_base_m: float = param(0.30, 'odometry.nominal_wheel_base',
                                        'wheel base the robot odometry uses', 'm', 0.01, 20.0)
    left_wheel_joint: str = param(
        'left_wheel_joint', 'odometry.left_wheel_joint',
        'JointState name of the left wheel joint (source joint_states)')
    right_wheel_joint: str = param(
        'right_wheel_joint', 'odometry.right_wheel_joint',
        'JointState name of the right wheel joint (source joint_states)')
    #: A reliable subscription never receives from a best-effort publisher.
    reliability: str = param(
        'auto', 'odometry.reliability',
        "QoS reliability of the odometry subscription: 'auto' (reliable; best effort once a "
        "best-effort publisher appears), 'reliable' or 'best_effort'",
        choices=('auto', 'reliable', 'best_effort'))
    max_gap_s: float = param(
        0.25, 'odometry.max_gap',
        'odometry messages farther apart are a gap; intervals spanning it are dropped', 's',
        0.001, 10.0)
    #: The messages of a steady slow stream (4 Hz, jittered) are no gaps, while a lost one is
    #: (its interval is twice as long).
    max_gap_periods: float = param(
        1.5, 'odometry.max_gap_periods', 'and farther apart than this many of the stream '
        'median periods (a steady slow stream is not all gaps)', 'periods', 1.0, 100.0)
    #: Between messages the wheel angles follow a cubic spline through them
    #: (``pipeline.odom_buffer``); intervals longer than this are cut into equal sub-steps of
    #: at most this along it, so that each is nearly an arc at constant wheel speeds, as the
    #: model takes it (50 Hz odometry is used as it comes). With 5 Hz odometry, linear
    #: interpolation and one arc per interval, the radii were +5σ off after 300 s [s].
    max_substep_s: float = 0.02
    #: Odometry with a median period longer than this (and than the laser's) ends keyframe
    #: intervals only at the scan nearest an odometry message, waiting for it at most one
    #: odometry period: there the wheel angles are read, not interpolated. With 5 Hz odometry
    #: and 40 Hz scans the rotation noise fell from 0.041° to 0.030° and the radii's σ by
    #: 10 %, with 16 % fewer samples; with 10 Hz odometry it gained nothing and cost 6 % of the
    #: samples (``max_period_s`` or more: never) [s].
    keyframe_alignment_period_s: float = 0.15
    max_period_s: float = param(
        0.25, 'odometry.max_period', 'odometry whose median period is longer is refused (scans '
        'dropped, counted and warned about): its wheel speeds cannot be interpolated', 's',
        0.01, 10.0)
    #: ``pipeline.odom_input.OdometryJumpFilter``: no differential-drive robot's wheel moves
    #: at 36 km/h, while a pose 100 m off for one message implies 5 km/s.
    max_wheel_speed_mps: float = param(
        10.0, 'odometry.max_wheel_speed', 'an odometry message whose wheels would have moved '
        'faster since the last one (over at least 0.1 s) is a glitch: dropped and counted '
        '(odometry_jump); input.time_jump_messages in a row restart the odometry there '
        '(odometry_restart)', 'm/s', 0.1, 1000.0)
    #: Then the scan is dropped and counted. Generous, so that data played faster than real
    #: time survives a busy moment (messages then arrive in bursts, odometry behind scans).
    max_wait_s: float = param(
        5.0, 'odometry.max_wait',
        'a scan waits this long (data time) for odometry covering its sweep', 's', 0.0, 60.0)
    buffer_s: float = param(10.0, 'odometry.buffer', 'odometry kept in memory', 's', 1.0, 600.0)
    #: The ratio's difference is an angle in wheel space. Equal ratios compose exactly; at
    #: 0.01 rad the simulated drive's samples shrink from 38 to 10 sub-steps with at most
    #: 0.1 mm of model error (0 merges nothing).
    merge_tolerance_rad: float = param(
        0.01, 'odometry.merge_tolerance',
        'odometry intervals of nearly equal wheel-speed ratio merge into one sub-step', 'rad',
        0.0, 0.5)


@dataclass(frozen=True)
class InputConfig:
    """Validation of the input streams before anything is buffered (``input.*``).

    Each stream's stamps must increase. A message stamped 0 (an unset header) is rejected.
    A stamp that goes back is rejected on its own (a stray publisher, another clock);
    only when ``time_jump_messages`` consecutive messages continue from the earlier time, with
    none on the old timeline in between, is it a jump (recorded data looping, a clock reset):
    then odometry and the keyframe chain restart on the new timeline. Likewise forward: a
    stamp more than max(10 s, 100 of the stream's periods) after the last is rejected on its
    own, and ``time_jump_messages`` in a row are a jump forward (a clock step), not messages
    lost (``pipeline.input_checks.JUMP_AHEAD_MIN_S``).
    """

    time_jump_messages: int = param(
        5, 'input.time_jump_messages', 'consecutive messages stamped before the last one (a bag '
        'looping), or far after it (max(10 s, 100 periods): a clock step), that make a time '
        'jump; fewer are rejected on their own', 'messages', 1, 1000)
    #: The span is ``(n − 1) · time_increment``: no 2D scanner sweeps that slowly.
    max_sweep_s: float = param(
        1.0, 'input.max_sweep',
        'scans whose beams span more time than this are rejected (wrong timing fields)', 's',
        0.0, 10.0)
    #: Rejected before its stamp counts for the scan timeline: a scan from another clock,
    #: hours ahead, must not make every later scan look "behind". Generous: odometry
    #: delivered in bursts lags for a while when data is played faster than real time (scans
    #: then wait, see ``OdometryConfig.max_wait_s``).
    max_scan_lead_s: float = param(
        60.0, 'input.max_scan_lead',
        'scans stamped more than this after the newest odometry are rejected (another clock)',
        's', 0.0, 3600.0)
    #: Rejected before any per-beam work (2D scanners give at most a few thousand).
    max_beams: int = param(100_000, 'input.max_beams', 'scans with more beams are rejected',
                           'beams', 2, 10000000)
    #: No 2D laser resolves finer than about 0.01° (1.7e-4 rad), and the matcher's bearing
    #: table grows as 1/increment (it is capped, but a finer increment means broken geometry).
    min_angle_increment_rad: float = param(
        1.0e-4, 'input.min_angle_increment',
        'scans with a finer angle increment are rejected (broken geometry)', 'rad', 0.0, 0.1)
    #: A norm of 2 for a whole drive gave an 11σ error.
    quaternion_norm_tolerance: float = param(
        0.01, 'input.quaternion_norm_tolerance',
        'odometry quaternions whose norm differs from 1 by more are rejected', '', 0.0, 1.0)
    #: Missing: a warning and WARN diagnostics naming the topic, its publishers and what to
    #: set.
    timeout_s: float = param(
        5.0, 'input.timeout', 'a needed input silent this long (wall time) is reported '
        'missing, with its topic, publishers and what to set', 's', 0.5, 3600.0)


@dataclass(frozen=True)
class PlausibilityConfig:
    """The gate before a result is published or saved (``core.plausibility``): a result that
    fails it is reported with what to check and is saved only when forced.

    The bounds are wide: a calibrated robot differs from its nominal values by a few percent,
    and wheels and laser that measure the same motion agree on most of it, however noisy.
    Results beyond them come from mismatched inputs (rates, stamps, frames, units), not from
    the robot. The noise level itself is no test: it is reported with its likely cause.
    """

    #: Largest ratio of an estimated wheel radius or base to its nominal value (or inverse).
    max_nominal_ratio: float = 1.5
    #: Largest ratio of the left and right wheel radius (or inverse).
    max_left_right_ratio: float = 1.2
    #: Largest fraction of the laser's rotations, or of its translations, that the wheel
    #: motions leave unexplained (``core.fit_quality``: Σ|e|² / Σ|s|² over the inliers).
    #: Honest noise leaves a few percent (simulated robots 0.02-0.07 %, with stamp jitter
    #: too; the Mines rover 0.7-2.3 %, ACES 0.1-0.3 %); laser motions paired with the next or
    #: previous interval leave 9-28 %, another clock or another body most of it [-].
    max_unexplained_fraction: float = 0.1
    #: Largest inlier χ² per degree of freedom when the samples carry covariances [-].
    max_chi2_per_dof: float = 25.0
    #: Fewest inliers as a fraction of the samples [-].
    min_inlier_fraction: float = 0.7
    #: Largest distance of the laser from the robot's origin, in wheel bases [-].
    max_laser_distance_wheel_bases: float = 10.0
    #: Largest χ² (3 dof) of one laser's wheel estimate against the other lasers' joint one
    #: (``core.joint``): χ²₃'s 0.9999 quantile, so that honest σ never trips it [-].
    max_laser_disagreement_chi2: float = 21.1


@dataclass(frozen=True)
class CrossCheckConfig:
    """Several lasers: their relative pose matched directly while the robot stands still,
    against the joint estimate's (``pipeline.cross_check``)."""

    #: Both scans of a pair within this of each other [s].
    max_stamp_gap_s: float = 0.05
    #: The wheels still from this before the pair to this after it [s].
    still_margin_s: float = 0.3
    #: Largest wheel rotation that is still [rad] (0.05 mm of travel on a 5 cm wheel).
    still_tolerance_rad: float = 1e-3
    #: Pairs kept per two lasers, and the least data time between two of them [s].
    max_pairs: int = 30
    min_spacing_s: float = 2.0
    #: A match overlaps when its correspondences are this fraction of the smaller scan.
    min_overlap_fraction: float = 0.15
    #: Fewest overlapping pairs for a verdict.
    min_pairs: int = 3
    #: Systematic error of matching two different scanners (their range biases, beam
    #: widths, mixed pixels), added to the σ of the comparison [m], [rad].
    floor_m: float = 0.003
    floor_rad: float = 0.002
    #: They agree when every component differs by at most this many combined σ.
    agreement_sigma: float = 3.0


@dataclass(frozen=True)
class TimeOffsetConfig:
    """The time offset δ of the laser stamps against the odometry's clock
    (``time_offset.*``; ``core.time_offset``): δ = laser stamp − true capture time.

    Every sample keeps the odometry within ``max_s`` of both its ends, on a grid of
    ``edge_step_s``, so that δ can be searched over ``[−max_s, max_s]`` and applied exactly.
    """

    estimate: bool = param(True, 'time_offset.estimate',
                           'estimate the laser-odometry time offset (laser stamp minus capture '
                           'time) with the six parameters')
    initial_s: float = param(
        0.0, 'time_offset.initial',
        'time offset assumed until estimated (or for good with estimation off)', 's', -1.0, 1.0)
    max_s: float = param(
        0.3, 'time_offset.max', 'the time offset is searched within +/- this; odometry is kept '
        'this long around each keyframe; an estimate at its end is refused', 's', 0.0, 1.0)
    #: Grid of the odometry kept around the ends of samples [s].
    edge_step_s: float = 0.005
    #: Grid of the profile search over the range [s] ...
    search_step_s: float = 0.02
    #: ... then Brent's method to this tolerance [s].
    tolerance_s: float = 1.0e-4
    #: A new estimate searches at least ±this around the previous δ [s].
    min_search_width_s: float = 0.02
    #: From the 7×7 Fisher information, with at least ``min_samples`` inliers: δ's
    #: uncertainty no longer matters. Otherwise the advice says what to drive. Only a
    #: determined δ steers the deskew.
    max_std_inflation: float = param(
        0.05, 'time_offset.max_std_inflation', 'the time offset is determined once estimating '
        'it inflates no parameter sigma by more than this fraction over a known offset', '',
        0.0, 10.0)
    #: Once δ's σ is below this, a live re-estimate takes one parabola step of the profile
    #: around the previous δ instead of a search [s].
    target_std_s: float = 0.002
    #: Fewest inlier samples for a determined δ.
    min_samples: int = 50
    #: Each block needs at least ``min_samples`` inliers, else it is not checked.
    drift_blocks: int = param(
        4, 'time_offset.drift_blocks', 'the final estimate checks the time offset on this many '
        'consecutive blocks of the drive (below 2: never)', 'blocks', 0, 100)
    #: The χ² is the blocks' about the common δ.
    drift_probability: float = param(
        0.999, 'time_offset.drift_probability',
        'the blocks say the time offset drifts when their chi2 is beyond this quantile', '',
        0.5, 0.999999)
    #: Samples whose scans were deskewed with a δ farther than this from the estimate are
    #: left out of it (at 2 ms the deskew error of 0.6 m/s² is 0.1 mm over a 100 ms sweep) [s].
    deskew_tolerance_s: float = 0.002
    #: δ is not estimated when the odometry's stamps are not the times of its readings: the
    #: cubic through a message's neighbours misses it by more than this fraction of the step
    #: (median; ``WheelOdometryBuffer.timing_miss``). Odometry stamped at its readings misses
    #: by 0.1-2 %, ACES' FLASER poses by 13 %; the Intel log's arrival times by 28-47 %, where
    #: δ came out +0.03 ± 0.01 ms "determined": where the scans and their odometry share a
    #: stamp, whatever the motion [-].
    max_timing_miss: float = 0.2


@dataclass(frozen=True)
class KeyframeConfig:
    """Keyframe selection (``keyframes.*``): a scan becomes a keyframe when the robot moved or
    turned enough since the last one, predicted with the current estimate."""

    min_translation_m: float = param(0.2, 'keyframes.min_translation',
                                     'travel since the last keyframe that makes a new one', 'm',
                                     0.01, 5.0)
    #: 15°.
    min_rotation_rad: float = param(0.26, 'keyframes.min_rotation',
                                    'rotation since the last keyframe that makes a new one',
                                    'rad', 0.01, 3.0)
    max_interval_s: float = param(2.0, 'keyframes.max_interval',
                                  'a keyframe at the latest after this time, if the robot moved',
                                  's', 0.05, 60.0)
    #: A stationary robot's reference is renewed without producing a sample.
    stationary_wheel_rad: float = param(
        0.02, 'keyframes.stationary_wheel_rotation',
        'below this wheel rotation within max_interval the robot is stationary', 'rad',
        0.0, 10.0)


@dataclass(frozen=True)
class NodeConfig:
    """The node's parameters without a prefix."""

    #: The laser pose is given in it.
    base_frame: str = param('base_link', 'base_frame',
                            'robot base frame; Odometry child_frame_id')
    laser_frame: str = param('', 'laser_frame', "expected LaserScan frame_id ('' accepts any)")
    #: The rclpy executor main() spins; SingleThreadedExecutor is the fallback.
    executor: str = param('events', 'executor',
                          "rclpy executor of ros2 run: 'events' (EventsExecutor, far less CPU "
                          "per message) or 'single' (SingleThreadedExecutor)",
                          choices=('events', 'single'))


@dataclass(frozen=True)
class WorkerConfig:
    """The ICP worker's queue (``worker.*``)."""

    queue_size: int = param(16, 'worker.queue_size',
                            'keyframes waiting for the ICP worker; more are dropped and counted',
                            'keyframes', 1, 10000)


@dataclass(frozen=True)
class InitialConfig:
    """The laser pose guessed for ICP predictions until the first estimate (``initial.*``)."""

    laser_x_m: float = param(0.0, 'initial.laser_x',
                             'laser x guess for ICP predictions until the first estimate', 'm',
                             -100.0, 100.0)
    laser_y_m: float = param(0.0, 'initial.laser_y',
                             'laser y guess for ICP predictions until the first estimate', 'm',
                             -100.0, 100.0)
    laser_yaw_rad: float = param(0.0, 'initial.laser_yaw',
                                 'laser yaw guess for ICP predictions until the first estimate',
                                 'rad', -3.1416, 3.1416)
    #: ROS has no list of lists: three numbers per laser, e.g. [-0.2, 0.0, 3.14] for a
    #: rear laser (write decimals: a list of integers is another parameter type).
    laser_poses: tuple[float, ...] = param(
        (0.0, 0.0, 0.0), 'initial.laser_poses', 'x [m], y [m], yaw [rad] guesses of the lasers '
        'after the first (scan.topics), three numbers each (0 where not given)', 'm, m, rad',
        -100.0, 100.0)


@dataclass(frozen=True)
class PathsConfig:
    """The ~/paths/* messages (``paths.*``)."""

    frame: str = param('', 'paths.frame',
                       "frame of the ~/paths/* messages; '' is the odometry frame (the Odometry "
                       "header.frame_id, 'odom' with joint states)")


@dataclass(frozen=True)
class TfConfig:
    """The calibrated transform (``tf.*``)."""

    publish_calibrated: bool = param(
        False, 'tf.publish_calibrated', 'publish a static transform base_frame -> '
        '<laser_frame>_calibrated with the estimate (needs tf2_msgs)')


@dataclass(frozen=True)
class ConvergenceConfig:
    """When to stop driving (``convergence.*``, :mod:`odom_laser_calib.core.convergence`):
    the calibration has converged when every parameter's 1σ is below its group's target.
    Every one may change while the node runs.

    The defaults are what a careful calibration of a small indoor robot gives after a few
    minutes of teleop: 0.1 mm on a wheel radius is 0.2 % of distance on 50 mm wheels,
    1 mm on the wheel base is about 1° of heading per full turn on 0.3 m, and a laser known
    to 2 mm and 0.2° places a wall 10 m away within 4 cm.
    """

    wheel_radius_std_m: float = param(
        1.0e-4, 'convergence.target_std.wheel_radius',
        'converged once the 1 sigma of each wheel radius is below this', 'm', 1e-7, 1.0,
        mutable=True)
    wheel_base_std_m: float = param(
        1.0e-3, 'convergence.target_std.wheel_base',
        'converged once the 1 sigma of the wheel base is below this', 'm', 1e-7, 1.0,
        mutable=True)
    laser_position_std_m: float = param(
        2.0e-3, 'convergence.target_std.laser_position',
        'converged once the 1 sigma of the laser x and of its y are below this', 'm', 1e-7, 1.0,
        mutable=True)
    #: 0.2°.
    laser_yaw_std_rad: float = param(
        0.0035, 'convergence.target_std.laser_yaw',
        'converged once the 1 sigma of the laser yaw is below this', 'rad', 1e-7, 1.0,
        mutable=True)
    #: The σ of a few dozen samples rests on a noise estimate from few residuals, and the
    #: outlier rejection has little to go on.
    min_samples: int = param(100, 'convergence.min_samples',
                             'and once the estimate uses at least this many samples', 'samples',
                             10, 1000000, mutable=True)
    auto_save: bool = param(
        False, 'convergence.auto_save',
        'call ~/save by itself once the estimate has converged (and is plausible)', mutable=True)


@dataclass(frozen=True)
class PrecisionConfig:
    """The 1σ a user needs of each parameter (``core.observability``): a parameter above its
    target is weak, and the result says what to drive (for a recording: what to record next
    time) for it; with every 1σ below its target it says so, without driving advice.

    What the robot's users need, not what the data could give: 0.1 % of a wheel radius is
    1 mm per metre of odometry, and a 0.1 % left/right difference turns the heading by 0.2°
    per metre on a 0.3 m base; 0.5 % of the base is 0.5 % of every turn's angle (1.8° per
    full turn); 5 mm of laser position is a tenth of a typical 5 cm map or costmap cell, and
    0.2° of yaw moves a wall 10 m away by 3.5 cm, within such a cell.
    """

    #: Target 1σ of each wheel radius, as a fraction of the radius [-] (0.1 %).
    wheel_radius_std_fraction: float = 0.001
    #: Target 1σ of the wheel base, as a fraction of the base [-] (0.5 %).
    wheel_base_std_fraction: float = 0.005
    #: Target 1σ of the laser's x and of its y [m].
    laser_position_std_m: float = 0.005
    #: Target 1σ of the laser's yaw [rad] (0.2°).
    laser_yaw_std_rad: float = 0.0034907


@dataclass(frozen=True)
class OutputConfig:
    """Where ``~/save`` writes (``output.*``, both may change while the node runs), and how
    the files of ``~/save`` and ``bag`` are written as one set (``io.atomic``)."""

    #: '~' is expanded; the node's own directory is
    #: ``$ROS_HOME/odom_laser_calib/<namespace>/<node name>``, so that several nodes never
    #: overwrite each other's files.
    directory: str = param(
        '', 'output.directory', "~/save writes into this directory; '' is "
        "$ROS_HOME/odom_laser_calib/<namespace>/<node name> ($ROS_HOME defaults to ~/.ros)",
        mutable=True)
    #: The gate is :class:`PlausibilityConfig`.
    save_implausible: bool = param(
        False, 'output.save_implausible',
        '~/save writes a result that fails the plausibility gate (the diagnostics say why)',
        mutable=True)
    #: Hidden directory, inside the output directory, that holds the lock, and while a save
    #: runs or after one was interrupted, its staging directory and journal.
    state_directory: str = '.odom_laser_calib'
    #: A save waits this long for another save into the same directory to finish [s].
    lock_timeout_s: float = 30.0


@dataclass(frozen=True)
class FoldsConfig:
    """``odom-laser-calib solve --folds K``: is the reported σ honest? (``cli.folds``)

    The K fold estimates of a parameter, if its σ is honest, scatter with a sample variance
    s² such that (K−1)·s²/σ² is χ²_{K−1}; the verdict is 'honest' while s/σ lies inside the
    two-sided ``band_probability`` band of that distribution, Bonferroni-corrected over the
    six parameters (so all six are inside with at least that probability when σ is honest).
    """

    #: Probability that all six parameters of honestly computed σ get 'honest' [0..1).
    band_probability: float = 0.95


#: The drift monitor's keyframes (its ``keyframes.*`` defaults): farther apart than the
#: calibration's. The scan-matching error hardly grows with the motion while the signal
#: does, so fewer, longer samples carry more: over 120 s of simulated navigation with the
#: 40 Hz × 1081-beam scanner, 0.2 m (the calibration's) gave 159 samples for 0.80 % of a
#: core, 0.6 m 74 samples for 0.56 %, with σ 15–35 % smaller for every parameter.
MONITOR_KEYFRAMES = KeyframeConfig(min_translation_m=0.5, max_interval_s=5.0)


@dataclass(frozen=True)
class MonitorConfig:
    """The drift monitor (``monitor.*``, :mod:`odom_laser_calib.core.drift`).

    Samples are tested in blocks of ``block_s`` of data time; each parameter is tested for a
    move of its design size (``detect_*``: the change the CUSUMs are tuned to, smaller
    changes are found later, larger ones sooner) at ``false_alarms_per_hour`` by design.
    """

    #: Without one the node refuses to start.
    reference: str = param('', 'monitor.reference', 'the calibration.yaml (or its directory) '
                           'to compare with: a ~/save or bag result')
    block_s: float = param(60.0, 'monitor.block', 'data time of driving per test block', 's',
                           5.0, 3600.0)
    min_block_samples: int = param(10, 'monitor.min_block_samples',
                                   'a block closes only with at least this many samples',
                                   'samples', 3, 100000)
    window_s: float = param(1800.0, 'monitor.window', 'the drift estimate covers this much '
                            'driving, or the time since a change', 's', 60.0, 604800.0)
    #: For the change-time search, the accept service and plots.
    history_blocks: int = param(1440, 'monitor.history_blocks', 'test blocks kept in memory '
                                '(change time, accepted estimate)', 'blocks', 10, 1000000)
    false_alarms_per_hour: float = param(
        0.01, 'monitor.false_alarms_per_hour',
        'design rate of false alarms, all parameters together', '1/h', 1e-6, 10.0)
    #: 0.25 %.
    detect_radius_fraction: float = param(
        0.0025, 'monitor.detect.wheel_radius',
        'change of a wheel radius the test is tuned to, relative to the reference', '',
        1e-4, 0.5)
    #: 0.5 %.
    detect_base_fraction: float = param(
        0.005, 'monitor.detect.wheel_base',
        'change of the wheel base the test is tuned to, relative to the reference', '',
        1e-4, 0.5)
    detect_position_m: float = param(0.01, 'monitor.detect.laser_position',
                                     'change of the laser x or y the test is tuned to', 'm',
                                     1e-4, 1.0)
    #: 0.25°.
    detect_yaw_rad: float = param(0.004363, 'monitor.detect.laser_yaw',
                                  'change of the laser yaw the test is tuned to', 'rad',
                                  1e-5, 1.0)
    error_factor: float = param(
        4.0, 'monitor.error_factor',
        'a change this many times its design size is an ERROR (below: WARN)', '', 1.0, 1000.0)
    #: The χ² (3 dof) of a sample at the current estimate.
    outlier_quantile: float = param(
        0.999, 'monitor.outlier_quantile', "samples beyond this chi2 (3 dof) quantile at their "
        "block's own fit are left out (wheel slip, bad matches)", '', 0.9, 0.999999)
    max_outlier_fraction: float = param(
        0.5, 'monitor.max_outlier_fraction',
        'more outliers than this over the window: the reference does not fit (ERROR)', '',
        0.05, 1.0)
    output_directory: str = param(
        '', 'monitor.output_directory', "where ~/accept writes the new calibration set (a new "
        "<save id>/ directory); '' is the reference's directory")
