# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Pre-norm transformer blocks with LayerScale (keys norm1, attn, ls1, norm2, mlp, ls2)."""

from __future__ import annotations

from dvgt2_ros.model.layers.attention import Attention, CrossAttention, KVHook
from dvgt2_ros.model.layers.layer_scale import LayerScale
from dvgt2_ros.model.layers.mlp import Mlp
from dvgt2_ros.model.layers.rope import Rotary
import torch
from torch import nn


class Block(nn.Module):
    """x += ls1 * Attn(LN1(x)); x += ls2 * MLP(LN2(x)). LayerNorm eps 1e-5, exact GELU."""

    def __init__(self, dim: int, num_heads: int, mlp_ratio: float, layerscale_init: float,
                 qk_norm: bool = False, mask_k_bias: bool = False):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim)
        self.attn = Attention(dim, num_heads, qk_norm=qk_norm, mask_k_bias=mask_k_bias)
        self.ls1 = LayerScale(dim, layerscale_init)
        self.norm2 = nn.LayerNorm(dim)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))
        self.ls2 = LayerScale(dim, layerscale_init)

    def forward(self, x: torch.Tensor, rotary: Rotary | None = None,
                attn_mask: torch.Tensor | None = None, kv_hook: KVHook | None = None
                ) -> torch.Tensor:
        """[B, N, C] -> [B, N, C]; see Attention.forward for the optional arguments."""
        x = x + self.ls1(self.attn(self.norm1(x), rotary, attn_mask, kv_hook))
        return x + self.ls2(self.mlp(self.norm2(x)))


class CrossAttentionBlock(nn.Module):
    """q += ls1 * CrossAttn(LN1(q), context); q += ls2 * MLP(LN2(q)); the context is not normed."""

    def __init__(self, dim: int, num_heads: int, mlp_ratio: float, layerscale_init: float):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim)
        self.attn = CrossAttention(dim, num_heads)
        self.ls1 = LayerScale(dim, layerscale_init)
        self.norm2 = nn.LayerNorm(dim)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))
        self.ls2 = LayerScale(dim, layerscale_init)

    def forward(self, query: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        """Update query [B, Nq, C] from context [B, Nk, C] -> [B, Nq, C]."""
        query = query + self.ls1(self.attn(self.norm1(query), context))
        return query + self.ls2(self.mlp(self.norm2(query)))
