# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""LayerScale: a learned per-channel gain on a residual branch."""

import torch
from torch import nn


class LayerScale(nn.Module):
    """x -> x * gamma, gamma of shape [C] (state-dict key `gamma`)."""

    def __init__(self, dim: int, init_value: float):
        super().__init__()
        self.gamma = nn.Parameter(torch.full((dim,), float(init_value)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """[..., C] -> [..., C]."""
        return x * self.gamma
