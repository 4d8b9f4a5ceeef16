"""The record of a run: rosbag2 folders written by ``recorder_node``, read back without ROS.

Modules
-------
reader
    Open a bag: its topics (times, values, channel names) and metadata (:func:`read_bag`).
align
    The per-step series of a bag aligned by step: the analysis inputs (:func:`bag_series`).
report
    The summary of a recorded run, as ``aeroservo-sim simulate --json`` (:func:`analyze_bag`),
    and the report of ``aeroservo-sim analyze`` (:func:`analyze_bag_report`).
recovery
    Rebuild a complete bag from a recording that ended without its metadata
    (:func:`recover_bag`).

Entry point: :func:`report.analyze_bag_report`. Imports no rclpy (the ``rosbags`` package
reads the files).
"""
