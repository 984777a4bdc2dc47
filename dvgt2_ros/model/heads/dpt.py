# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""DPT point head: four aggregator groups -> per-pixel 3-D points and confidence.

Each level: shared LayerNorm(3C) on the patch tokens, 1x1 projection, a sin/cos position
embedding (x0.1), resampling to 4x / 2x / 1x / 0.5x the patch grid; then RefineNet-style fusion
(bilinear, align_corners=True), upsampling to the image size, the position embedding again, and
a small conv head. Activations: points = sign(y) * (exp|y| - 1) ("inv_log"), confidence =
1 + exp(c) ("expp1"). Points are in the ego frame of their frame (RDF), model units (10 m).
"""

from __future__ import annotations

import torch
from torch import nn
import torch.nn.functional as F


def uv_embedding(channels: int, grid_h: int, grid_w: int, aspect: float,
                 omega_0: float = 100.0) -> torch.Tensor:
    """Sin/cos embedding [channels, h, w] of a centred uv grid spanning the image diagonal.

    u runs over +-sx (w - 1)/w with sx = r / sqrt(r^2 + 1), v over +-sy (h - 1)/h with
    sy = 1 / sqrt(r^2 + 1), r = W/H of the image. Channels: [sin(u w_k), cos(u w_k), sin(v w_k),
    cos(v w_k)], C/4 each, w_k = omega_0^(-k / (C/4)); computed in float64, returned float32.
    """
    diag = (aspect ** 2 + 1.0) ** 0.5
    span_x, span_y = aspect / diag, 1.0 / diag
    u = torch.linspace(-span_x * (grid_w - 1) / grid_w, span_x * (grid_w - 1) / grid_w, grid_w,
                       dtype=torch.float32, device='cpu')
    v = torch.linspace(-span_y * (grid_h - 1) / grid_h, span_y * (grid_h - 1) / grid_h, grid_h,
                       dtype=torch.float32, device='cpu')
    uu, vv = torch.meshgrid(u, v, indexing='xy')                          # [h, w]
    quarter = channels // 4
    omega = 1.0 / omega_0 ** (torch.arange(quarter, dtype=torch.float64, device='cpu') / quarter)

    def sincos(coord: torch.Tensor) -> torch.Tensor:
        angles = coord.reshape(-1).double()[:, None] * omega[None]
        return torch.cat((angles.sin(), angles.cos()), dim=1)

    emb = torch.cat((sincos(uu), sincos(vv)), dim=1).float()              # [h*w, C]
    return emb.view(grid_h, grid_w, channels).permute(2, 0, 1)


class ResidualConvUnit(nn.Module):
    """relu -> conv3x3 -> relu -> conv3x3, plus a skip that adds relu(x).

    The official unit applies an in-place ReLU to its input before the skip, so the skip carries
    relu(x), not x; we reproduce that (without mutating the caller's tensor).
    """

    def __init__(self, features: int):
        super().__init__()
        self.conv1 = nn.Conv2d(features, features, 3, padding=1)
        self.conv2 = nn.Conv2d(features, features, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """[N, F, h, w] -> [N, F, h, w]."""
        x = F.relu(x)
        return self.conv2(F.relu(self.conv1(x))) + x


class FeatureFusionBlock(nn.Module):
    """y = RCU2(a + RCU1(b)) (RCU1 absent on the coarsest level), resized, then 1x1 conv."""

    def __init__(self, features: int, has_residual: bool = True):
        super().__init__()
        if has_residual:
            self.resConfUnit1 = ResidualConvUnit(features)
        self.resConfUnit2 = ResidualConvUnit(features)
        self.out_conv = nn.Conv2d(features, features, 1)

    def forward(self, x: torch.Tensor, skip: torch.Tensor | None = None,
                size: tuple[int, int] | None = None) -> torch.Tensor:
        """Fuse, then resize to `size` (default: 2x) with bilinear, align_corners=True."""
        if skip is not None:
            x = x + self.resConfUnit1(skip)
        x = self.resConfUnit2(x)
        if size is None:
            x = F.interpolate(x, scale_factor=2, mode='bilinear', align_corners=True)
        else:
            x = F.interpolate(x, size=size, mode='bilinear', align_corners=True)
        return self.out_conv(x)


class Scratch(nn.Module):
    """The fusion trunk (key `scratch`): layer{1..4}_rn, refinenet{1..4}, output_conv1/2."""

    def __init__(self, in_channels: tuple[int, ...], features: int, output_dim: int = 4):
        super().__init__()
        for i, channels in enumerate(in_channels, start=1):
            setattr(self, f'layer{i}_rn', nn.Conv2d(channels, features, 3, padding=1, bias=False))
        self.refinenet1 = FeatureFusionBlock(features)
        self.refinenet2 = FeatureFusionBlock(features)
        self.refinenet3 = FeatureFusionBlock(features)
        self.refinenet4 = FeatureFusionBlock(features, has_residual=False)
        self.output_conv1 = nn.Conv2d(features, features // 2, 3, padding=1)
        self.output_conv2 = nn.Sequential(nn.Conv2d(features // 2, 32, 3, padding=1), nn.ReLU(),
                                          nn.Conv2d(32, output_dim, 1))

    def fuse(self, levels: list[torch.Tensor]) -> torch.Tensor:
        """Four resampled levels (4x, 2x, 1x, 0.5x grid) -> features at 8x the patch grid."""
        l1, l2, l3, l4 = (getattr(self, f'layer{i}_rn')(x) for i, x in enumerate(levels, 1))
        x = self.refinenet4(l4, size=l3.shape[2:])
        x = self.refinenet3(x, l3, size=l2.shape[2:])
        x = self.refinenet2(x, l2, size=l1.shape[2:])
        x = self.refinenet1(x, l1)
        return self.output_conv1(x)


class DPTHead(nn.Module):
    """Key prefix `point_head.`.

    Args:
        dim_in: width of a group output (3C).
        patch_size: 16.
        features: fusion width (256).
        out_channels: per-level projection widths (256, 512, 1024, 1024).
        layer_indices: the aggregator groups read (4, 11, 17, 23).
    """

    def __init__(self, dim_in: int, patch_size: int, features: int,
                 out_channels: tuple[int, int, int, int],
                 layer_indices: tuple[int, int, int, int]):
        super().__init__()
        self.patch_size = patch_size
        self.layer_indices = tuple(layer_indices)
        self.norm = nn.LayerNorm(dim_in)
        self.projects = nn.ModuleList(nn.Conv2d(dim_in, c, 1) for c in out_channels)
        self.resize_layers = nn.ModuleList([
            nn.ConvTranspose2d(out_channels[0], out_channels[0], 4, stride=4),
            nn.ConvTranspose2d(out_channels[1], out_channels[1], 2, stride=2),
            nn.Identity(),
            nn.Conv2d(out_channels[3], out_channels[3], 3, stride=2, padding=1),
        ])
        self.scratch = Scratch(tuple(out_channels), features)
        # The embeddings depend only on the map size: built once per size, kept on the device
        # (at full size they are 5 maps, up to 128 x 288 x 512, ~0.27 s of fp64 CPU work).
        self._embeddings: dict[tuple, torch.Tensor] = {}

    def _add_position(self, x: torch.Tensor, aspect: float) -> torch.Tensor:
        key = (*x.shape[1:], aspect, x.device, x.dtype)
        emb = self._embeddings.get(key)
        if emb is None:
            if len(self._embeddings) > 32:
                self._embeddings.clear()
            emb = 0.1 * uv_embedding(x.shape[1], x.shape[2], x.shape[3], aspect).to(
                device=x.device, dtype=x.dtype)[None]
            self._embeddings[key] = emb
        return x + emb

    def forward(self, group_outputs: list[torch.Tensor | None], image_hw: tuple[int, int],
                patch_start_idx: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Pointmaps from the kept aggregator groups.

        Args:
            group_outputs: aggregator outputs; entries at `layer_indices` are [B, T, V, P, 3C].
            image_hw: (H, W) of the input images.
            patch_start_idx: first patch token (13).

        Returns:
            points [B, T, V, H, W, 3] (RDF, model units) and conf [B, T, V, H, W] (>= 1).
        """
        height, width = image_hw
        grid_h, grid_w = height // self.patch_size, width // self.patch_size
        lead = group_outputs[self.layer_indices[0]].shape[:3]
        aspect = width / height
        levels = []
        for level, index in enumerate(self.layer_indices):
            tokens = group_outputs[index][:, :, :, patch_start_idx:]
            tokens = self.norm(tokens.reshape(-1, grid_h * grid_w, tokens.shape[-1]))
            x = tokens.transpose(1, 2).reshape(tokens.shape[0], -1, grid_h, grid_w)
            x = self._add_position(self.projects[level](x), aspect)
            levels.append(self.resize_layers[level](x))
        x = self.scratch.fuse(levels)
        x = F.interpolate(x, size=(height, width), mode='bilinear', align_corners=True)
        x = self.scratch.output_conv2(self._add_position(x, aspect))
        x = x.permute(0, 2, 3, 1)                                           # [N, H, W, 4]
        xyz = x[..., :3]
        points = torch.sign(xyz) * torch.expm1(xyz.abs())
        conf = 1.0 + torch.exp(x[..., 3])
        return points.reshape(*lead, height, width, 3), conf.reshape(*lead, height, width)
