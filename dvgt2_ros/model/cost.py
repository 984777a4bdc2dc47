# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Analytic cost of one frame: FLOPs per component and the bytes of the K/V cache.

FLOPs count 2 per multiply-accumulate of every matmul and convolution, and 4 * Nq * Nk * D for
an attention (QK^T and AV), with masked attention counted in full, as SDPA computes it; norms,
activations and resampling are not counted. This is what `torch.utils.flop_counter` reports
(once SDPA on CPU is mapped), so the two can be compared in tests. For the released model at
8 views of 512x288 and W = 4 it gives the 16.5 TFLOP per frame of shared/docs/performance.md.
"""

from __future__ import annotations

import math

from dvgt2_ros.model.config import DVGT2Config
import torch


def _attention(queries: int, keys: int, dim: int) -> float:
    return 4.0 * queries * keys * dim


def _linear(tokens: int, fan_in: int, fan_out: int) -> float:
    return 2.0 * tokens * fan_in * fan_out


def _block_linear(tokens: int, dim: int, mlp_ratio: float) -> float:
    hidden = int(dim * mlp_ratio)
    return (_linear(tokens, dim, 3 * dim) + _linear(tokens, dim, dim)
            + _linear(tokens, dim, hidden) + _linear(tokens, hidden, dim))


def _conv(out_pixels: int, c_in: int, c_out: int, kernel: int) -> float:
    return 2.0 * out_pixels * c_in * c_out * kernel * kernel


def dpt_flops(config: DVGT2Config, height: int, width: int) -> float:
    """Count the FLOPs of the DPT head for one view."""
    p = config.patch_size
    h, w = height // p, width // p
    feat = config.point_head.features
    oc = config.point_head.out_channels
    dim_in = config.head_dim_in
    sizes = [(4 * h, 4 * w), (2 * h, 2 * w), (h, w), (math.ceil(h / 2), math.ceil(w / 2))]
    area = [a * b for a, b in sizes]
    total = sum(_conv(h * w, dim_in, c, 1) for c in oc)                   # projections
    total += _conv(h * w, oc[0], oc[0], 4) + _conv(h * w, oc[1], oc[1], 2)  # transposed convs
    total += _conv(area[3], oc[3], oc[3], 3)                               # stride-2 conv
    total += sum(_conv(a, c, feat, 3) for a, c in zip(area, oc))           # layer*_rn
    rcu = [2 * _conv(a, feat, feat, 3) for a in area]
    total += rcu[3] + _conv(area[2], feat, feat, 1)                        # refinenet4
    total += 2 * rcu[2] + _conv(area[1], feat, feat, 1)                    # refinenet3
    total += 2 * rcu[1] + _conv(area[0], feat, feat, 1)                    # refinenet2
    total += 2 * rcu[0] + _conv(4 * area[0], feat, feat, 1)                # refinenet1 (x2)
    total += _conv(4 * area[0], feat, feat // 2, 3)                        # output_conv1
    total += _conv(height * width, feat // 2, 32, 3) + _conv(height * width, 32, 4, 1)
    return total


def decoder_flops(config: DVGT2Config, views: int, rows: int = 1) -> float:
    """Count the FLOPs of the diffusion decoder for `rows` decoded frames (all steps)."""
    ego = config.ego_head
    d, a, f = ego.diffusion_dim, ego.num_anchors, config.future_frames
    hidden = int(d * ego.decoder_mlp_ratio)
    per_step = (_linear(a, 2 * f * (d // 8), d) + _linear(a, d, d)     # trajectory features
                + _linear(a, 3 * d, d) + _linear(a, d, d)              # pose features
                + _linear(1, d, 4 * d) + _linear(1, 4 * d, d))         # time MLP
    if ego.enable_ego_status:
        per_step += _linear(1, ego.ego_status_dim, d)
    per_layer = 0.0
    for keys, reg_out in ((f * views, 3 * f), (views, 7)):
        per_layer += (_linear(a, d, d) + _linear(keys, d, 2 * d) + _attention(a, keys, d)
                      + _linear(a, d, d) + _linear(a, d, hidden) + _linear(a, hidden, d)
                      + _linear(1, d, 2 * d)                             # time modulation
                      + 2 * _linear(a, d, d) + _linear(a, d, 1)          # cls branch
                      + 2 * _linear(a, d, d) + _linear(a, d, reg_out))   # reg branch
    steps = len(ego.denoise_timesteps)
    return rows * steps * (per_step + ego.decoder_layers * per_layer)


def estimate_frame_flops(config: DVGT2Config, views: int, height: int, width: int,
                         attended_frames: int = 4, recomputed_frames: int = 1,
                         ego_frames: int | None = None, decoded_frames: int = 1
                         ) -> dict[str, float]:
    """Count the FLOPs that produce one frame's outputs, per component.

    Args:
        config: the model.
        views: cameras V.
        height, width: model input size (multiples of the patch size).
        attended_frames: frames each query frame's cross-frame attention sees (W in window mode,
            t + 1 for full history at frame t, T in batch mode).
        recomputed_frames: frames pushed through the encoder, aggregator and DPT (1 when
            streaming, T in batch mode).
        ego_frames: frames the ego-head trunk runs over (default: attended_frames, capped at
            the head's max_frames).
        decoded_frames: decoder rows (1: the newest frame).

    Returns:
        FLOPs of 'encoder', 'aggregator_linear', 'intra_view_attention', 'cross_view_attention',
        'cross_frame_attention', 'point_head', 'ego_head' and their 'total'.
    """
    enc, agg = config.encoder, config.aggregator
    p = config.patch_size
    patches = (height // p) * (width // p)
    per_view = config.tokens_per_view(height, width)
    images = views * recomputed_frames
    enc_tokens = patches + 1 + enc.num_storage_tokens
    encoder = images * (_conv(patches, 3, enc.embed_dim, p) + enc.depth * (
        _block_linear(enc_tokens, enc.embed_dim, enc.ffn_ratio)
        + _attention(enc_tokens, enc_tokens, enc.embed_dim)))
    d = agg.embed_dim
    aggregator_linear = 3 * agg.depth * _block_linear(images * per_view, d, agg.mlp_ratio)
    intra = agg.depth * images * _attention(per_view, per_view, d)
    cross_view = agg.depth * recomputed_frames * _attention(views * per_view, views * per_view, d)
    cross_frame = agg.depth * views * _attention(recomputed_frames * per_view,
                                                 attended_frames * per_view, d)
    point_head = images * dpt_flops(config, height, width)

    ego = config.ego_head
    frames = min(attended_frames if ego_frames is None else ego_frames, ego.max_frames)
    tokens = frames * views * config.num_ego_tokens
    dim_in = config.head_dim_in
    ego_head = (ego.trunk_depth * (_block_linear(tokens, dim_in, ego.mlp_ratio)
                                   + _attention(tokens, tokens, dim_in))
                + _linear(tokens, dim_in, dim_in // 2) + _linear(tokens, dim_in // 2,
                                                                 ego.diffusion_dim)
                + decoder_flops(config, views, decoded_frames))
    parts = {'encoder': encoder, 'aggregator_linear': aggregator_linear,
             'intra_view_attention': intra, 'cross_view_attention': cross_view,
             'cross_frame_attention': cross_frame, 'point_head': point_head,
             'ego_head': ego_head}
    parts['total'] = sum(parts.values())
    return parts


def kv_cache_bytes(config: DVGT2Config, views: int, height: int, width: int, frames: int,
                   dtype: torch.dtype = torch.bfloat16, batch: int = 1) -> int:
    """Bytes of the cross-frame K and V cache holding `frames` frames.

    Per frame: layers x 2 (K, V) x B*V x P x C x itemsize; 463,208,448 B for the released
    model at 8 views of 512x288 in bf16.
    """
    agg = config.aggregator
    itemsize = torch.empty((), dtype=dtype, device='meta').element_size()
    per_view = config.tokens_per_view(height, width)
    return agg.depth * 2 * batch * views * frames * per_view * agg.embed_dim * itemsize
