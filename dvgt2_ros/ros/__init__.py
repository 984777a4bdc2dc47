# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The rclpy layer: the dvgt2 node, its parameters and the message builders."""
