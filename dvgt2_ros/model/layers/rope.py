# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Rotary position embeddings: the rotate-half application and DINOv3's axial 2-D table."""

from __future__ import annotations

import math

import torch
from torch import nn


def rotate_half(x: torch.Tensor) -> torch.Tensor:
    """[x1, x2] -> [-x2, x1] over the last dimension (pairs (d, d + D/2))."""
    x1, x2 = x.chunk(2, dim=-1)
    return torch.cat((-x2, x1), dim=-1)


class Rotary:
    """A precomputed rotation: x -> x * cos + rotate_half(x) * sin.

    Args:
        cos, sin: tables broadcastable to the rotated part of x, [..., L, D].
        num_prefix: leading tokens (dim -2) left unrotated (DINOv3's cls + storage tokens).
        in_fp32: rotate in float32 and cast back (DINOv3); otherwise the tables are cast to the
            input dtype (MRoPE-I), as the official code does.
        batch_shape: split dim 0 of x into these sizes before broadcasting against the tables
            (e.g. (B, T, V) so that per-frame tables [T, 1, 1, L, D] need no copy per view).
    """

    def __init__(self, cos: torch.Tensor, sin: torch.Tensor, num_prefix: int = 0,
                 in_fp32: bool = False, batch_shape: tuple[int, ...] | None = None):
        self.cos, self.sin = cos, sin
        self.num_prefix = num_prefix
        self.in_fp32 = in_fp32
        self.batch_shape = batch_shape

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """Rotate [..., L, D]; the first num_prefix of the L tokens pass through."""
        if self.batch_shape is not None:
            return self._rotate(x.unflatten(0, self.batch_shape)).flatten(
                0, len(self.batch_shape) - 1)
        return self._rotate(x)

    def _rotate(self, x: torch.Tensor) -> torch.Tensor:
        dtype = x.dtype
        if self.in_fp32:
            x = x.float()
            cos, sin = self.cos, self.sin
        else:
            cos, sin = self.cos.to(dtype), self.sin.to(dtype)
        if self.num_prefix:
            prefix, rest = x[..., :self.num_prefix, :], x[..., self.num_prefix:, :]
            x = torch.cat((prefix, rest * cos + rotate_half(rest) * sin), dim=-2)
        else:
            x = x * cos + rotate_half(x) * sin
        return x.to(dtype)


class AxialRoPE(nn.Module):
    """DINOv3's axial RoPE over the patch grid ("separate" coordinate normalisation).

    Patch (i, j) of an h x w grid sits at (2(i + 0.5)/h - 1, 2(j + 0.5)/w - 1); angles are
    2 pi * coord / periods[k] for the row coordinate then the column coordinate (D/4 each),
    tiled twice to D. `periods` (D/4 values, base ** (2k / (D/2))) is a persistent buffer.
    """

    def __init__(self, head_dim: int, base: float = 100.0):
        super().__init__()
        quarter = head_dim // 4
        periods = base ** (2 * torch.arange(quarter, dtype=torch.float32) / (head_dim // 2))
        self.register_buffer('periods', periods, persistent=True)

    def forward(self, grid_h: int, grid_w: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Return (cos, sin), each [h*w, D] float32, on the device of `periods`."""
        device = self.periods.device
        rows = (torch.arange(grid_h, dtype=torch.float32, device=device) + 0.5) / grid_h
        cols = (torch.arange(grid_w, dtype=torch.float32, device=device) + 0.5) / grid_w
        coords = torch.stack(torch.meshgrid(rows, cols, indexing='ij'), dim=-1).flatten(0, 1)
        coords = 2.0 * coords - 1.0                                            # [hw, 2]
        angles = 2 * math.pi * coords[:, :, None] / self.periods.float()[None, None, :]
        angles = angles.flatten(1).tile(2)                                     # [hw, D]
        return torch.cos(angles), torch.sin(angles)
