# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Multi-head attention on `torch.nn.functional.scaled_dot_product_attention`."""

from __future__ import annotations

from typing import Callable

from dvgt2_ros.model.layers.rope import Rotary
import torch
from torch import nn
import torch.nn.functional as F

#: A cache hook: given this call's K and V [B, heads, N, D], return the K and V to attend to.
KVHook = Callable[[torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor]]


class MaskedKBiasLinear(nn.Linear):
    """The DINOv3 qkv projection: its bias is multiplied by the persistent buffer `bias_mask`.

    The checkpoint's mask is 1 on the Q and V rows and 0 on the K rows, so K gets no bias.
    """

    def __init__(self, in_features: int, out_features: int):
        super().__init__(in_features, out_features, bias=True)
        mask = torch.ones(out_features)
        mask[out_features // 3: 2 * out_features // 3] = 0.0
        self.register_buffer('bias_mask', mask, persistent=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """[..., in] -> [..., out]."""
        return F.linear(x, self.weight, self.bias * self.bias_mask.to(self.bias.dtype))


class Attention(nn.Module):
    """Self-attention with optional QK-LayerNorm, rotary embedding and K/V cache hook.

    Args:
        dim: token width C.
        num_heads: heads; head dim = C / heads.
        qk_norm: LayerNorm(head dim) on q and k after the head split (aggregator blocks).
        mask_k_bias: DINOv3's K-masked qkv bias.
    """

    def __init__(self, dim: int, num_heads: int, qk_norm: bool = False, mask_k_bias: bool = False):
        super().__init__()
        self.num_heads = num_heads
        self.head_dim = dim // num_heads
        self.qkv = MaskedKBiasLinear(dim, 3 * dim) if mask_k_bias else nn.Linear(dim, 3 * dim)
        self.q_norm = nn.LayerNorm(self.head_dim) if qk_norm else nn.Identity()
        self.k_norm = nn.LayerNorm(self.head_dim) if qk_norm else nn.Identity()
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor, rotary: Rotary | None = None,
                attn_mask: torch.Tensor | None = None, kv_hook: KVHook | None = None
                ) -> torch.Tensor:
        """Attend x to itself (and to whatever the cache hook adds).

        Args:
            x: [B, N, C].
            rotary: rotation applied to q and k after the QK-norm.
            attn_mask: bool [N, N_keys], True = may attend.
            kv_hook: receives this call's K, V [B, heads, N, D] (K after norm and rotation,
                V raw) and returns the K, V to attend to.

        Returns:
            [B, N, C].
        """
        batch, tokens, dim = x.shape
        qkv = self.qkv(x).reshape(batch, tokens, 3, self.num_heads, self.head_dim)
        q, k, v = qkv.permute(2, 0, 3, 1, 4).unbind(0)                # each [B, h, N, D]
        q, k = self.q_norm(q), self.k_norm(k)
        if rotary is not None:
            q, k = rotary(q), rotary(k)
        if kv_hook is not None:
            k, v = kv_hook(k, v)
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=attn_mask)
        return self.proj(out.transpose(1, 2).reshape(batch, tokens, dim))


class CrossAttention(nn.Module):
    """Queries attend to a separate key/value sequence (keys `q_proj`, `kv_proj`, `proj`)."""

    def __init__(self, dim: int, num_heads: int):
        super().__init__()
        self.num_heads = num_heads
        self.head_dim = dim // num_heads
        self.q_proj = nn.Linear(dim, dim)
        self.kv_proj = nn.Linear(dim, 2 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, query: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        """Attend query [B, Nq, C] to context [B, Nk, C] -> [B, Nq, C]."""
        batch, n_q, dim = query.shape
        q = self.q_proj(query).reshape(batch, n_q, self.num_heads, self.head_dim).transpose(1, 2)
        kv = self.kv_proj(context).reshape(batch, context.shape[1], 2, self.num_heads,
                                           self.head_dim)
        k, v = kv.permute(2, 0, 3, 1, 4).unbind(0)
        out = F.scaled_dot_product_attention(q, k, v)
        return self.proj(out.transpose(1, 2).reshape(batch, n_q, dim))
