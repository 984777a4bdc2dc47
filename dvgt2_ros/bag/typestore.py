# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The ROS 2 Jazzy typestore of rosbags (built once per process, shared) and canonical CDR."""

import functools

from rosbags.typesys import get_typestore, Stores


@functools.lru_cache(maxsize=1)
def typestore():
    """Return the shared ROS 2 Jazzy typestore: message classes and CDR codecs (~0.2 s once)."""
    return get_typestore(Stores.ROS2_JAZZY)


def canonical_cdr(data: bytes, msgtype: str) -> bytes:
    """Re-serialise CDR bytes with zeroed alignment padding (byte-reproducible bags).

    rclpy's serialiser leaves whatever was in memory in the padding between fields, so the
    same message serialised twice can differ in those bytes; rosbags writes zeros.
    """
    store = typestore()
    return store.serialize_cdr(store.deserialize_cdr(data, msgtype), msgtype)
