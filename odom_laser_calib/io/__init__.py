"""Files in and out: sample files, ``calibration.yaml``, the report text and picture, params
files and recorded bags (read with ``rosbags``). No rclpy, no message packages."""
