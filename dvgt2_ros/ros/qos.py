# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""QoS of the node's outputs, and the form a recording of them stores (for results bags).

All outputs are reliable and volatile (points depth 2, the rest depth 10): the node publishes
them with exactly these profiles, and run_bag writes `offered_qos_profiles` as `ros2 bag record`
of the live node would store them, so `ros2 bag play` of a results bag offers the same QoS.
"""

from __future__ import annotations

from dvgt2_ros.bag.writer import offered_qos
from dvgt2_ros.ros import messages
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos


def _reliable(depth: int) -> QoSProfile:
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST, depth=depth)


#: Relative output topic -> the profile the node publishes it with.
OUTPUT_QOS: dict[str, QoSProfile] = {topic: _reliable(2 if topic == messages.POINTS else 10)
                                     for topic in messages.OUTPUT_TYPES}


def as_recorded(profile: QoSProfile) -> Qos:
    """Return the bag-metadata form of a profile: what discovery reports to a recorder."""
    return offered_qos(durability=profile.durability.name.lower(),
                       reliability=profile.reliability.name.lower())
