# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""ROS parameters of dvgt2_node, declared from runtime.settings with descriptors.

Parameters that shape the model, the cache or the subscriptions are read-only (changing them
needs a restart; rclpy rejects the set with "read-only"); the point-cloud filters and the sync
tolerance can be changed at run time and are validated on set.
"""

from __future__ import annotations

from dvgt2_ros.runtime.settings import DECLARATIONS, Settings, settings_from_mapping
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node


def descriptor(name: str) -> ParameterDescriptor:
    """Build the descriptor of one parameter (description, read-only flag, range)."""
    default, description, read_only, bounds = DECLARATIONS[name]
    extra = {}
    if bounds is not None and isinstance(default, int) and not isinstance(default, bool):
        extra['integer_range'] = [IntegerRange(from_value=bounds[0], to_value=bounds[1],
                                               step=1)]
    elif bounds is not None:
        extra['floating_point_range'] = [FloatingPointRange(
            from_value=float(bounds[0]), to_value=float(bounds[1]), step=0.0)]
    return ParameterDescriptor(name=name, description=description, read_only=read_only,
                               **extra)


def declare(node: Node) -> None:
    """Declare every parameter with its default and descriptor."""
    for name, (default, _, _, _) in DECLARATIONS.items():
        node.declare_parameter(name, default, descriptor(name))


def read(node: Node) -> Settings:
    """Read and validate the declared parameters (RuntimeInputError names a bad value)."""
    return settings_from_mapping({name: node.get_parameter(name).value
                                  for name in DECLARATIONS})
