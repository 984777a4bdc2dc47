# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""DINOv3 ViT image encoder (ViT-L/16 in the released model), state-dict compatible.

Tokens per image: [cls, 4 storage tokens, h*w patches]. Pre-norm blocks with LayerScale, a
K-masked qkv bias, and DINOv3's axial RoPE on the patch tokens only (the 5 prefix tokens are not
rotated). DVGT-2 uses the final-normed patch tokens. `mask_token` exists for checkpoint
compatibility; at inference it contributes only 0 * mask_token.
"""

from __future__ import annotations

from dvgt2_ros.model.config import EncoderConfig
from dvgt2_ros.model.layers import AxialRoPE, Block, Rotary
import torch
from torch import nn


class PatchEmbed(nn.Module):
    """Conv2d(3, C, p, stride p) + row-major flatten (key `proj`)."""

    def __init__(self, patch_size: int, embed_dim: int):
        super().__init__()
        self.proj = nn.Conv2d(3, embed_dim, kernel_size=patch_size, stride=patch_size)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """[N, 3, H, W] -> [N, h*w, C]."""
        return self.proj(images).flatten(2).transpose(1, 2)


class DINOv3Encoder(nn.Module):
    """The encoder; key prefix in the DVGT-2 checkpoint: `aggregator.patch_embed.`."""

    def __init__(self, config: EncoderConfig, patch_size: int):
        super().__init__()
        dim = config.embed_dim
        self.num_prefix_tokens = 1 + config.num_storage_tokens
        self.cls_token = nn.Parameter(torch.zeros(1, 1, dim))
        self.storage_tokens = nn.Parameter(torch.zeros(1, config.num_storage_tokens, dim))
        self.mask_token = nn.Parameter(torch.zeros(1, dim))
        self.patch_embed = PatchEmbed(patch_size, dim)
        self.rope_embed = AxialRoPE(config.head_dim, config.rope_base)
        self.blocks = nn.ModuleList(
            Block(dim, config.num_heads, config.ffn_ratio, config.layerscale_init,
                  mask_k_bias=True)
            for _ in range(config.depth))
        self.norm = nn.LayerNorm(dim)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """Normalised images [N, 3, H, W] -> final-normed patch tokens [N, h*w, C]."""
        patches = self.patch_embed(images)
        batch = patches.shape[0]
        grid_h = images.shape[-2] // self.patch_embed.proj.stride[0]
        grid_w = images.shape[-1] // self.patch_embed.proj.stride[1]
        prefix = torch.cat((self.cls_token, self.storage_tokens), dim=1).expand(batch, -1, -1)
        x = torch.cat((prefix.to(patches.dtype), patches), dim=1)
        cos, sin = self.rope_embed(grid_h, grid_w)
        rotary = Rotary(cos, sin, num_prefix=self.num_prefix_tokens, in_fp32=True)
        for block in self.blocks:
            x = block(x, rotary)
        return self.norm(x)[:, self.num_prefix_tokens:]
