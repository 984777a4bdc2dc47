# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Pose decoding and accumulation on hand-made cases."""

import math

from dvgt2_ros.model.postprocess import (accumulate_poses, best_pose_encoding,
                                         points_in_first_frame, pose_encoding_to_matrix,
                                         top_trajectories)
import torch


def test_quaternion_decoding_normalises_and_is_scalar_last():
    half = math.sqrt(0.5)
    # 90 degrees about +z, given with |q| = 2 (the decoding divides by |q|^2)
    encoding = torch.tensor([1.0, 2.0, 3.0, 0.0, 0.0, 2 * half, 2 * half])
    matrix = pose_encoding_to_matrix(encoding)
    expected = torch.tensor([[0.0, -1.0, 0.0, 1.0], [1.0, 0.0, 0.0, 2.0],
                             [0.0, 0.0, 1.0, 3.0], [0.0, 0.0, 0.0, 1.0]])
    torch.testing.assert_close(matrix, expected, atol=1e-6, rtol=0)
    identity = pose_encoding_to_matrix(torch.tensor([0.0, 0, 0, 0, 0, 0, 5.0]))
    torch.testing.assert_close(identity, torch.eye(4))


def test_mode_selection():
    reg = torch.arange(3 * 7, dtype=torch.float32).view(3, 7)
    assert torch.equal(best_pose_encoding(reg, torch.tensor([0.1, 0.9, 0.2])), reg[1])
    traj = torch.arange(4 * 8 * 3, dtype=torch.float32).view(4, 8, 3)
    top, logits, index = top_trajectories(traj, torch.tensor([0.0, 3.0, 1.0, 2.0]), k=2)
    assert index.tolist() == [1, 3] and torch.equal(top[0], traj[1])
    assert logits.tolist() == [3.0, 2.0]


def test_accumulation_of_a_straight_drive():
    # each frame the ego moves 1 unit forward (RDF +z): previous origin is at z = -1 now
    step = torch.eye(4)
    step[2, 3] = -1.0
    relative = torch.stack([torch.full((4, 4), float('nan'))] + [step] * 3)   # t=0 ignored
    to_first = accumulate_poses(relative)
    assert torch.equal(to_first[0], torch.eye(4))
    assert to_first[:, 2, 3].tolist() == [0.0, 1.0, 2.0, 3.0]
    points = torch.zeros(4, 2, 3)
    _, in_first = points_in_first_frame(relative[None], points[None])
    assert in_first[0, :, 0, 2].tolist() == [0.0, 1.0, 2.0, 3.0]
