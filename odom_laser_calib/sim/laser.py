"""The simulated 2D laser: one beam at a time from wherever the robot is when it fires.

Beam ``i`` of a sweep stamped ``t0`` fires at ``t0 + i · time_increment`` from the true laser
pose at that instant, in the direction ``angle_min + i · angle_increment`` of the laser frame
(``sensor_msgs/LaserScan`` conventions), so a moving robot produces the skew of a real sweep.
Ranges get Gaussian noise; walls beyond ``range_max`` give +inf (no return); and a fraction of
the beams are replaced by NaN, +inf or 0, as real drivers report dropouts.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.matching.scan import LaserScanData
from odom_laser_calib.sim import world as world_mod
from odom_laser_calib.sim.config import SimConfig

#: The invalid readings sprinkled in, chosen with equal probability.
INVALID_VALUES = np.array([np.nan, np.inf, 0.0])
#: Beams ray-cast per batch (bounds the beams × walls temporaries to a few MB).
RAYCAST_BATCH_BEAMS = 2048


def beam_angles_rad(config: SimConfig) -> NDArray[np.float64]:
    """Angle of every beam in the laser frame [rad], shape (n_beams,)."""
    return config.angle_min_rad + np.arange(config.scan_beams) * config.angle_increment_rad


def beam_offsets_ns(config: SimConfig) -> NDArray[np.int64]:
    """Firing time of every beam after the stamp [ns], rounded as ``scan.beam_times_ns`` does."""
    return np.rint(np.arange(config.scan_beams) * (config.time_increment_s * 1e9)).astype(np.int64)


def true_ranges_m(world: NDArray[np.float64], laser_poses: NDArray[np.float64],
                  angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
    """Noise-free range of each beam fired from the laser poses ``(B, 3)`` at angles ``(B,)``."""
    out = np.empty(laser_poses.shape[0])
    for lo in range(0, laser_poses.shape[0], RAYCAST_BATCH_BEAMS):
        hi = lo + RAYCAST_BATCH_BEAMS
        out[lo:hi] = world_mod.raycast(world, laser_poses[lo:hi, :2],
                                       laser_poses[lo:hi, 2] + angles_rad[lo:hi])
    return out


def corrupt(ranges_m: NDArray[np.float64], config: SimConfig,
            rng: np.random.Generator) -> NDArray[np.float64]:
    """What the driver reports for the true ranges of one sweep: noise, no-returns, dropouts."""
    n = ranges_m.shape[0]
    measured = ranges_m + rng.normal(0.0, config.range_noise_std_m, n)
    measured[~(ranges_m <= config.range_max_m)] = np.inf
    dropout = rng.random(n) < config.invalid_beam_fraction
    kind = rng.integers(0, INVALID_VALUES.size, n)
    measured[dropout] = INVALID_VALUES[kind[dropout]]
    return measured


def make_scan(stamp_ns: int, ranges_m: NDArray[np.float64], config: SimConfig) -> LaserScanData:
    """Wrap one sweep's reported ranges in the LaserScan fields."""
    return LaserScanData(stamp_ns=int(stamp_ns), angle_min_rad=config.angle_min_rad,
                         angle_increment_rad=config.angle_increment_rad,
                         time_increment_s=config.time_increment_s,
                         scan_time_s=1.0 / config.scan_rate_hz, range_min_m=config.range_min_m,
                         range_max_m=config.range_max_m, ranges_m=ranges_m,
                         frame_id=config.laser_frame_id)
