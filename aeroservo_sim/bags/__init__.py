"""The record of a run: rosbag2 folders written by ``recorder_node``, read back without ROS.

Modules
-------
reader
    Read a bag's topics and metadata, align them by step, analyze and recover a bag whose
    metadata is missing.

Entry point: :func:`reader.analyze_bag_report`. Imports no rclpy (the ``rosbags`` package
reads the files).
"""
