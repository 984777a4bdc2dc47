# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The ROS 2 Jazzy typestore of rosbags, built once per process and shared by every bag tool."""

import functools

from rosbags.typesys import get_typestore, Stores


@functools.lru_cache(maxsize=1)
def typestore():
    """Return the shared ROS 2 Jazzy typestore: message classes and CDR codecs (~0.2 s once)."""
    return get_typestore(Stores.ROS2_JAZZY)
