# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""DVGT-2 in PyTorch: configuration, network, checkpoint loading and the streaming session."""

from dvgt2_ros.model.config import config_from_official, DVGT2Config
from dvgt2_ros.model.dvgt2 import DVGT2
from dvgt2_ros.model.errors import ModelError

__all__ = ['DVGT2', 'DVGT2Config', 'ModelError', 'config_from_official']
