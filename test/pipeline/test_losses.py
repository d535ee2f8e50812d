"""What the lost scans say (``pipeline.losses``): the dominant reason with its count and fix,
stamp problems first, and driving advice only where driving helps."""
from __future__ import annotations

from odom_laser_calib.pipeline.losses import LOSS_FRACTION, explain_losses

#: The Intel log's counts through the bag path with its ODOM lines.
INTEL = {'odometry_time_backwards': 1969, 'odometry_time_jump': 340, 'scan_odometry_gap': 10947,
         'scan_older_than_odometry': 418, 'scan_time_backwards': 1239, 'scan_time_jump': 1,
         'samples_collected': 0, 'beams_below_min': 5000}


def test_stamps_that_go_back_are_named_first_and_driving_is_not_advised():
    report = explain_losses(INTEL, scans_received=13631)
    assert not report.driving_helps
    assert report.sentences[0].startswith('odometry stamps go back 1969 times and jump to a '
                                          'new timeline 340 times and scan stamps go back 1239')
    assert report.sentences[1].startswith('10947 of 13631 scans lost as scan_odometry_gap')
    assert 'beams' not in report.summary() and 'samples_collected' not in report.summary()


def test_little_lost_says_nothing():
    lost = int(LOSS_FRACTION * 1000) - 1
    assert explain_losses({'scan_odometry_gap': lost}, scans_received=1000).sentences == ()


def test_failed_matches_leave_driving_advice_on():
    report = explain_losses({'icp_degenerate_geometry': 600, 'scan_odometry_gap': 100},
                            scans_received=1000)
    assert report.driving_helps
    assert 'walls run in more than one direction' in report.sentences[0]
