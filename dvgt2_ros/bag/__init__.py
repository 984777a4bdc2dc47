# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Bag tools on rosbags: dataset converters, a player, an offline runner, a sample scene."""

from dvgt2_ros.bag.errors import BagError

__all__ = ['BagError']
