"""The numeric core (numpy and scipy only): planar poses, the differential-drive model,
motion samples, the closed form of Censi et al. (2013), the likelihood with its exact
Jacobian and ML refinement, the estimator and the observability analysis.

Imports nothing else of the package but :mod:`odom_laser_calib.config` and
:mod:`odom_laser_calib.errors`.
"""
