"""The streaming pipeline: odometry and scans in, motion samples and estimates out.

:mod:`.odom_buffer` (wheel angles over time), :mod:`.keyframes` (which scans end a sample),
:mod:`.frontend` (the cheap part run in the input callbacks), :mod:`.collector` (deskew and
PL-ICP per keyframe), :mod:`.worker` (the ICP thread and its bounded queue),
:mod:`.calibrator` (all of it, threaded for the node or synchronous for bags and tests) and
:mod:`.messages` (input message fields by duck typing: no message package is imported).
"""
