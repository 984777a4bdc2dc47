# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""From raw head outputs to geometry: mode selection, pose decoding and accumulation.

The frame conventions (RDF model frame, FLU base_link) and their conversions live in
`dvgt2_ros.geometry`. Model units are 10 m (targets were scaled by gt_scale_factor = 0.1);
divide by it for metres. Poses are 4x4 homogeneous matrices; `T_a_b` maps coordinates in
frame b into frame a.
"""

from __future__ import annotations

from dvgt2_ros.geometry import transform_points
import torch


def pose_encoding_to_matrix(encoding: torch.Tensor) -> torch.Tensor:
    """absT_quaR [..., 7] = (tx, ty, tz, qx, qy, qz, qw) -> [..., 4, 4].

    The quaternion need not be unit: the rotation uses the 2/|q|^2 normalisation (PyTorch3D's
    formula), as the official decoding does.
    """
    t, q = encoding[..., :3], encoding[..., 3:7]
    i, j, k, r = q.unbind(-1)
    two_s = 2.0 / (q * q).sum(-1)
    rot = torch.stack((
        1 - two_s * (j * j + k * k), two_s * (i * j - k * r), two_s * (i * k + j * r),
        two_s * (i * j + k * r), 1 - two_s * (i * i + k * k), two_s * (j * k - i * r),
        two_s * (i * k - j * r), two_s * (j * k + i * r), 1 - two_s * (i * i + j * j),
    ), dim=-1).reshape(*q.shape[:-1], 3, 3)
    matrix = torch.zeros(*q.shape[:-1], 4, 4, dtype=encoding.dtype, device=encoding.device)
    matrix[..., :3, :3] = rot
    matrix[..., :3, 3] = t
    matrix[..., 3, 3] = 1.0
    return matrix


def best_pose_encoding(poses_reg: torch.Tensor, poses_cls: torch.Tensor) -> torch.Tensor:
    """Pick the pose mode with the largest logit: [..., A, 7], [..., A] -> [..., 7]."""
    index = poses_cls.argmax(-1)
    return poses_reg.gather(-2, index[..., None, None].expand(*index.shape, 1, 7)).squeeze(-2)


def top_trajectories(traj_reg: torch.Tensor, traj_cls: torch.Tensor, k: int = 3
                     ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Pick the top-k trajectory modes: [..., A, F, 3], [..., A] -> [..., k, F, 3], logits, idx."""
    logits, index = traj_cls.topk(k, dim=-1)
    shape = (*index.shape, *traj_reg.shape[-2:])
    return traj_reg.gather(-3, index[..., None, None].expand(shape)), logits, index


def accumulate_poses(relative: torch.Tensor) -> torch.Tensor:
    """T_{t<-t-1} [..., T, 4, 4] -> T_{0<-t} [..., T, 4, 4] (the official accumulation).

    T_{0<-0} = I and T_{0<-t} = T_{0<-t-1} inv(T_{t<-t-1}); the prediction at t = 0 is ignored.
    """
    frames = relative.shape[-3]
    out = [torch.eye(4, dtype=relative.dtype, device=relative.device).expand(
        relative.shape[:-3] + (4, 4))]
    for t in range(1, frames):
        out.append(out[-1] @ torch.linalg.inv(relative[..., t, :, :]))
    return torch.stack(out, dim=-3)


def points_in_first_frame(relative: torch.Tensor, points: torch.Tensor
                          ) -> tuple[torch.Tensor, torch.Tensor]:
    """Local pointmaps [B, T, ..., 3] into frame 0 with the accumulated poses [B, T, 4, 4]."""
    to_first = accumulate_poses(relative)
    return to_first, transform_points(points, to_first)
