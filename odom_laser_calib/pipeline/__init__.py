"""The streaming pipeline: odometry and scans in, motion samples and estimates out.

:mod:`.odom_buffer` (wheel angles over time, on the spline of :mod:`.odom_spline`),
:mod:`.odom_input` (odometry poses to wheel angles, jumps dropped), :mod:`.keyframes` (which
scans end a sample), :mod:`.frontend` (the cheap part run in the input callbacks, its checks
of stamps and rates in :mod:`.input_checks`), :mod:`.collector` (deskew and PL-ICP per
keyframe), :mod:`.worker` (the ICP thread and its bounded queue; its ``_process`` is the
per-keyframe algorithm, the spine), :mod:`.live_estimate` (the policy: what the matching
predicts with, when to re-estimate, when δ is settled, the gate), :mod:`.calibrator` (all of
it, threaded for the node or synchronous for bags and tests) and :mod:`.messages` (input
message fields by duck typing: no message package is imported).
"""
