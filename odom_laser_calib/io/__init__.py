"""Files in and out: sample files, ``calibration.yaml``, the report text and picture, params
files and recorded bags (read with ``rosbags``). No rclpy, no message packages, but for
``rosbag2_py_reader``: ROS 2's own bag reader, where rosbags is not installed."""
