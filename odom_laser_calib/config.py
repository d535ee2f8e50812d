"""The one place defaults live: frozen dataclasses, one per component.

The ROS node declares its parameters from these (with descriptions and ranges), the command
line reads them from a ROS 2 params file, and the core takes them as plain arguments.
"""
from __future__ import annotations

from dataclasses import dataclass

#: The ``bag`` command re-estimates only once the samples grew by at least this fraction (or
#: by ``estimator.update_min_growth``, if larger): a bag's intermediate estimates steer the
#: first guesses and the deskew but nobody watches them, and the final estimate uses every
#: sample. A 20-minute drive took 152 re-estimates at 0.02 and 46 at 0.1; the whole bag took
#: 18.7-23.4 s against 12.5-16.6 s, with the same final estimate within 0.05σ [-].
BAG_UPDATE_MIN_GROWTH = 0.1


@dataclass(frozen=True)
class EstimatorConfig:
    """Settings of the closed-form solver (Censi et al. 2013, Sec. IV–V).

    Outlier rejection: ``outlier_iterations`` rounds, each dropping the ``outlier_fraction`` of
    the current inliers with the largest χ² residual. The defaults (4 × 2 %, 7.8 % of the
    samples in all) cover the few percent of wheel-slip and mis-matched intervals typical of
    teleop logs while costing a clean data set only about 4 % of its information; the noise
    estimate is corrected for the trimming (consistency factor of a truncated χ²₃).
    """

    #: Rounds of outlier rejection (0 disables it).
    outlier_iterations: int = 4
    #: Fraction of the current inliers dropped per round, by largest χ² [0..0.5).
    outlier_fraction: float = 0.02
    #: After the trimming rounds, samples whose χ² is below this quantile of χ²₃ are
    #: re-admitted (one-step reweighting) so that the covariance matches the actual spread.
    inlier_chi2_quantile: float = 0.999
    #: Fewest samples accepted; below it the solve raises TooFewSamplesError.
    min_samples: int = 10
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
    #: The scan matcher's floor (``core.systematic``): prior 1σ of a bias that every sample's
    #: laser motion shares, whose effect on the estimate is added to the covariance (it does
    #: not average out, and after hours it exceeds the random error's σ). Measured against
    #: the simulator's truth (``benchmarks/matching_floor.py``: 6 × 40 min of teleop per
    #: scanner, 270° × 1081 beams at 20 and 40 Hz and 360° × 360 at 10 Hz, all sweeping and
    #: deskewed), the terms fitted together per keyframe pair, ± the seeds' standard error,
    #: for the three scanners: constant x -0.007 ± 0.003, -0.002 ± 0.003, -0.020 ± 0.008 mm,
    #: y within ±0.008 mm, θ +0.05 ± 0.07, +0.11 ± 0.07, +0.13 ± 0.18 millidegrees; a scale of
    #: the translation -0.34 ± 0.38, -0.56 ± 0.12, +0.65 ± 0.17 (× 1e-4: the matches stop
    #: short or overshoot), its turn within ±0.8e-4; a scale of the rotation +0.04 ± 0.07,
    #: -0.01 ± 0.05, +0.10 ± 0.03 (× 1e-4); x and y per rotation within ±0.04 mm/rad, y
    #: +0.064 ± 0.026 mm/rad with the 360° scanner. Each σ is the RMS over the scanners (and
    #: over x and y, scale and turn) of √(β² + se²), to one significant figure, so that the
    #: measured terms are about 1σ draws of it: along x and y [m], of θ [rad], ...
    matching_floor_translation_m: float = 1.0e-5
    matching_floor_rotation_rad: float = 3.0e-6
    #: ... in proportion to each sample's translation (scale and turn, each) [-] and to its
    #: rotation [-], ...
    matching_floor_translation_fraction: float = 5.0e-5
    matching_floor_rotation_fraction: float = 8.0e-6
    #: ... and of x and y in proportion to its rotation [m/rad].
    matching_floor_translation_per_rotation_m_rad: float = 4.0e-5


@dataclass(frozen=True)
class ScanConfig:
    """Settings of scan preprocessing (``scan.preprocess``).

    The sensor's own ``range_min`` / ``range_max`` always apply (REP 117: a reading is valid
    when ``range_min <= r <= range_max``); these settings can only tighten them, e.g. to drop
    returns from the robot's own body or drivers that report ``range_max`` for "no return".
    """

    #: Readings below ``max(range_min, min_range_m)`` are rejected as 'below_min' [m].
    min_range_m: float = 0.0
    #: Readings above ``min(range_max, max_range_m)`` are rejected as 'above_max' [m].
    max_range_m: float = float('inf')
    #: Readings within this margin below the sensor's ``range_max`` count as 'above_max' [m]
    #: (0 keeps readings equal to range_max, as REP 117 says).
    range_max_margin_m: float = 0.0


@dataclass(frozen=True)
class IcpConfig:
    """Settings of the PL-ICP scan matcher (Censi, ICRA 2008; ``plicp.match``).

    Gating, per iteration: a correspondence is kept when its point-to-line distance is below
    ``max_correspondence_dist_m``, below the ``1 - trim_fraction`` quantile of all distances
    and below ``adaptive_mult`` times the ``adaptive_quantile`` quantile (csm's
    "outliers_adaptive_order/mult"), whichever is smallest.
    """

    #: Largest point-to-line distance of a correspondence [m].
    max_correspondence_dist_m: float = 0.5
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
    #: Iterations before giving up with failure 'max_iterations'.
    max_iterations: int = 40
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
    #: Standard deviation of the range noise, for the covariance [m].
    range_noise_std_m: float = 0.01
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
    """Where wheel rotations come from, and how odometry is buffered (node ``odometry.*``)."""

    #: 'odom' (nav_msgs/Odometry poses, turned into wheel rotations with the nominal values)
    #: or 'joint_states' (sensor_msgs/JointState wheel positions).
    source: str = 'odom'
    #: Wheel radius the robot's own odometry uses [m].
    nominal_wheel_radius_m: float = 0.05
    #: Wheel base the robot's own odometry uses [m].
    nominal_wheel_base_m: float = 0.30
    #: JointState names of the wheel joints (source 'joint_states').
    left_wheel_joint: str = 'left_wheel_joint'
    right_wheel_joint: str = 'right_wheel_joint'
    #: Consecutive odometry messages farther apart than this, and than ``max_gap_periods`` of
    #: the stream's median period, are a gap; an interval that spans one is dropped [s].
    max_gap_s: float = 0.25
    #: ... the gap in periods: the messages of a steady slow stream (4 Hz, jittered) are no
    #: gaps, while a lost one is (its interval is twice as long) [-].
    max_gap_periods: float = 1.5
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
    max_period_s: float = 0.25
    #: An odometry message whose wheels would have moved faster than this since the last one
    #: kept (over at least 0.1 s, ``pipeline.odom_buffer.OdometryJumpFilter``) is a glitch of
    #: its publisher, dropped and counted: no differential-drive robot's wheel moves at
    #: 36 km/h, while a pose 100 m off for one message implies 5 km/s [m/s].
    max_wheel_speed_mps: float = 10.0
    #: A scan waits for odometry to cover its sweep until newer scans are this much later;
    #: then it is dropped and counted [s]. Generous, so that data played faster than real
    #: time survives a busy moment (messages then arrive in bursts, odometry behind scans).
    max_wait_s: float = 5.0
    #: Odometry kept in the buffer [s].
    buffer_s: float = 10.0
    #: Consecutive odometry intervals whose wheel-speed ratio differs by less than this
    #: (as an angle in wheel space) become one sub-step of a sample [rad]. Equal ratios
    #: compose exactly; at 0.01 rad the simulated drive's samples shrink from 38 to 10
    #: sub-steps with at most 0.1 mm of model error (0 merges nothing).
    merge_tolerance_rad: float = 0.01


@dataclass(frozen=True)
class InputConfig:
    """Validation of the input streams before anything is buffered (node ``input.*``).

    Each stream's stamps must increase. A message stamped 0 (an unset header) is rejected.
    A stamp that goes back is rejected on its own (a stray publisher, another clock);
    only when ``time_jump_messages`` consecutive messages continue from the earlier time, with
    none on the old timeline in between, is it a jump (recorded data looping, a clock reset):
    then odometry and the keyframe chain restart on the new timeline. Likewise forward: a
    stamp more than max(10 s, 100 of the stream's periods) after the last is rejected on its
    own, and ``time_jump_messages`` in a row are a jump forward (a clock step), not messages
    lost (``pipeline.frontend.JUMP_AHEAD_MIN_S``).
    """

    #: Consecutive messages on an earlier (or far later) timeline that make a time jump.
    time_jump_messages: int = 5
    #: A scan whose beams span more than this (``(n − 1) · time_increment``) is rejected: no
    #: 2D scanner sweeps that slowly, so its timing fields are wrong [s].
    max_sweep_s: float = 1.0
    #: A scan stamped more than this after the newest odometry is rejected before its stamp
    #: counts for the scan timeline: a scan from another clock, hours ahead, must not make
    #: every later scan look "behind". Generous: odometry delivered in bursts lags for a
    #: while when data is played faster than real time (scans then wait, see
    #: ``OdometryConfig.max_wait_s``) [s].
    max_scan_lead_s: float = 60.0
    #: Scans with more beams are rejected before any per-beam work (2D scanners give at most
    #: a few thousand) [beams].
    max_beams: int = 100_000
    #: Scans whose |angle_increment| is below this are rejected: no 2D laser resolves finer
    #: than about 0.01° (1.7e-4 rad), and the matcher's bearing table grows as 1/increment
    #: (it is capped, but a finer increment means broken geometry) [rad].
    min_angle_increment_rad: float = 1.0e-4
    #: Odometry orientations whose quaternion norm differs from 1 by more than this are
    #: rejected (a norm of 2 for a whole drive gave an 11σ error) [-].
    quaternion_norm_tolerance: float = 0.01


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


@dataclass(frozen=True)
class TimeOffsetConfig:
    """The time offset δ of the laser stamps against the odometry's clock (node
    ``time_offset.*``; ``core.time_offset``): δ = laser stamp − true capture time.

    Every sample keeps the odometry within ``max_s`` of both its ends, on a grid of
    ``edge_step_s``, so that δ can be searched over ``[−max_s, max_s]`` and applied exactly.
    """

    #: Estimate δ with the six parameters (else ``initial_s`` is used as known).
    estimate: bool = True
    #: δ assumed until estimated, or for good with ``estimate`` off [s].
    initial_s: float = 0.0
    #: The search range is ±this; also the odometry kept around each end of a sample [s].
    max_s: float = 0.3
    #: Grid of the odometry kept around the ends of samples [s].
    edge_step_s: float = 0.005
    #: Grid of the profile search over the range [s] ...
    search_step_s: float = 0.02
    #: ... then Brent's method to this tolerance [s].
    tolerance_s: float = 1.0e-4
    #: A new estimate searches at least ±this around the previous δ [s].
    min_search_width_s: float = 0.02
    #: δ is determined once estimating it inflates no parameter's σ by more than this
    #: fraction over a known δ (from the 7×7 Fisher information), from at least
    #: ``min_samples`` inliers: its uncertainty no longer matters. Otherwise the advice says
    #: what to drive. Only a determined δ steers the deskew [-].
    max_std_inflation: float = 0.05
    #: Once δ's σ is below this, a live re-estimate takes one parabola step of the profile
    #: around the previous δ instead of a search [s].
    target_std_s: float = 0.002
    #: Fewest inlier samples for a determined δ.
    min_samples: int = 50
    #: The final estimate checks δ again on this many consecutive blocks of the drive (each
    #: with at least ``min_samples`` inliers, else not checked; below 2 never) ...
    drift_blocks: int = 4
    #: ... and calls δ drifting when their χ² about the common δ is beyond this quantile [-].
    drift_probability: float = 0.999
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
    """Keyframe selection (node ``keyframes.*``): a scan becomes a keyframe when the robot
    moved or turned enough since the last one, predicted with the current estimate."""

    #: Travel since the last keyframe that makes a keyframe [m].
    min_translation_m: float = 0.2
    #: Rotation since the last keyframe that makes a keyframe [rad] (15°).
    min_rotation_rad: float = 0.26
    #: A keyframe is taken at the latest this long after the last one, if the robot moved [s].
    max_interval_s: float = 2.0
    #: Below this wheel rotation since the last keyframe the robot is stationary: the
    #: reference is renewed without producing a sample [rad].
    stationary_wheel_rad: float = 0.02


@dataclass(frozen=True)
class NodeConfig:
    """Everything else the node needs (node parameters without a prefix, and ``estimator.*``
    beyond :class:`EstimatorConfig`, ``output.*``, ``worker.*``, ``initial.*``)."""

    #: The robot's base frame: the laser pose is given in it; Odometry child_frame_id.
    base_frame: str = 'base_link'
    #: Expected LaserScan frame_id ('' accepts any).
    laser_frame: str = ''
    #: Re-run the estimator after this much data time [s] ...
    update_period_s: float = 2.0
    #: ... and once the samples grew by this fraction since the last estimate, so that the
    #: cost of re-estimating all N samples stays about linear in N over a long drive.
    update_min_growth: float = 0.02
    #: At most this many motion samples are kept (oldest dropped first).
    max_samples: int = 20000
    #: Give the estimator PL-ICP's covariances instead of estimating the noise from residuals.
    use_scan_covariance: bool = False
    #: Run the maximum-likelihood refinement for the estimate that ~/save writes.
    refine_on_save: bool = True
    #: Motion-compensate each scan with the odometry over its sweep.
    deskew: bool = True
    #: The laser is mounted upside down (roll π: its beams sweep clockwise seen from above).
    #: Its scans are mirrored where they enter the pipeline (beam angles negated), the laser
    #: pose is estimated for the upright frame, and the outputs add roll π.
    upside_down: bool = False
    #: QoS reliability of the odometry (or joint-state) subscription: 'auto' subscribes
    #: reliable and switches to best effort when a best-effort publisher appears (a reliable
    #: subscription never receives from one); 'reliable' or 'best_effort' fix it.
    odometry_reliability: str = 'auto'
    #: A needed input (odometry or scans) from which nothing arrived for this long, in wall
    #: time, is reported missing: a warning and WARN diagnostics naming the topic, its
    #: publishers and what to set [s].
    input_timeout_s: float = 5.0
    #: Frame of the ~/paths/* messages; '' is the odometry frame (the Odometry messages'
    #: header.frame_id; 'odom' with joint states).
    paths_frame: str = ''
    #: Publish a static transform base_frame → ``<laser_frame>_calibrated`` with the estimate
    #: (needs the tf2_msgs package).
    publish_calibrated_tf: bool = False
    #: Keyframes waiting for the ICP worker; more are dropped and counted.
    queue_size: int = 16
    #: The rclpy executor main() spins: 'events' (EventsExecutor, the cheaper by far) or
    #: 'single' (SingleThreadedExecutor, the fallback).
    executor: str = 'events'
    #: Directory ~/save writes into ('~' is expanded); '' is the node's own directory,
    #: ``$ROS_HOME/odom_laser_calib/<namespace>/<node name>`` ($ROS_HOME defaults to ~/.ros),
    #: so that several nodes never overwrite each other's files.
    output_directory: str = ''
    #: Let ~/save write a result that fails the plausibility gate (PlausibilityConfig).
    save_implausible: bool = False
    #: Laser pose guess used for ICP predictions until the first estimate [m, m, rad].
    initial_laser_x_m: float = 0.0
    initial_laser_y_m: float = 0.0
    initial_laser_yaw_rad: float = 0.0


@dataclass(frozen=True)
class ConvergenceConfig:
    """When to stop driving (node ``convergence.*``, :mod:`odom_laser_calib.core.convergence`):
    the calibration has converged when every parameter's 1σ is below its group's target.

    The defaults are what a careful calibration of a small indoor robot gives after a few
    minutes of teleop: 0.1 mm on a wheel radius is 0.2 % of distance on 50 mm wheels,
    1 mm on the wheel base is about 1° of heading per full turn on 0.3 m, and a laser known
    to 2 mm and 0.2° places a wall 10 m away within 4 cm.
    """

    #: Target 1σ of each wheel radius [m].
    wheel_radius_std_m: float = 1.0e-4
    #: Target 1σ of the wheel base [m].
    wheel_base_std_m: float = 1.0e-3
    #: Target 1σ of the laser's x and of its y [m].
    laser_position_std_m: float = 2.0e-3
    #: Target 1σ of the laser's yaw [rad] (0.2°).
    laser_yaw_std_rad: float = 0.0035
    #: Fewest samples (inliers) of a converged estimate: the σ of a few dozen samples rests
    #: on a noise estimate from few residuals, and the outlier rejection has little to go on.
    min_samples: int = 100
    #: Call ~/save by itself, once, when the estimate has converged (and is plausible).
    auto_save: bool = False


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
    """How the files of ``~/save`` and ``bag`` are written as one set (``io.atomic``)."""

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
    """The drift monitor (node ``monitor.*``, :mod:`odom_laser_calib.core.drift`).

    Samples are tested in blocks of ``block_s`` of data time; each parameter is tested for a
    move of its design size (``detect_*``: the change the CUSUMs are tuned to, smaller
    changes are found later, larger ones sooner) at ``false_alarms_per_hour`` by design.
    """

    #: Path of the reference calibration.yaml ('' : none; the node refuses to start).
    reference: str = ''
    #: Data time per test block [s].
    block_s: float = 60.0
    #: A block closes only with at least this many samples [samples].
    min_block_samples: int = 10
    #: The drift estimate covers this much data time, or the time since a change [s].
    window_s: float = 1800.0
    #: Blocks kept for the change-time search, the accept service and plots [blocks].
    history_blocks: int = 1440
    #: Design rate of false alarms per hour of driving, all parameters together [1/h].
    false_alarms_per_hour: float = 0.01
    #: Design change of a wheel radius, relative to the reference [-] (0.25 %).
    detect_radius_fraction: float = 0.0025
    #: Design change of the wheel base, relative to the reference [-] (0.5 %).
    detect_base_fraction: float = 0.005
    #: Design change of the laser position, each axis [m].
    detect_position_m: float = 0.01
    #: Design change of the laser yaw [rad] (0.25°).
    detect_yaw_rad: float = 0.004363
    #: A change at least this many times its design size is an ERROR, below a WARN [-].
    error_factor: float = 4.0
    #: A sample whose χ² (3 dof) at the current estimate exceeds this quantile is an
    #: outlier (wheel slip, a bad match) and is left out [-].
    outlier_quantile: float = 0.999
    #: The fraction of outliers over the window above which the reference does not fit the
    #: robot at all (an ERROR) [-].
    max_outlier_fraction: float = 0.5
    #: Where ~/accept writes the new calibration set ('' : beside the reference) [path].
    output_directory: str = ''
