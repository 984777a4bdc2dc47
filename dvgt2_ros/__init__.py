# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""DVGT-2 for ROS 2 Jazzy.

Sub-packages:
    model       the DVGT-2 network, checkpoint loading, streaming session (pure PyTorch)
    runtime     camera synchronisation, image decoding, point-cloud building (no ROS imports)
    ros         the rclpy node and message builders
    bag         rosbags-based converters, player and offline runner
    evaluation  metrics, evaluation command and benchmarks
"""

__version__ = '0.1.0'
