# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Prediction heads: DPT pointmaps and the ego-pose / trajectory head."""

from dvgt2_ros.model.heads.dpt import DPTHead
from dvgt2_ros.model.heads.ego_pose import EgoPoseHead
from dvgt2_ros.model.heads.trajectory_decoder import TrajectoryPoseDecoder

__all__ = ['DPTHead', 'EgoPoseHead', 'TrajectoryPoseDecoder']
