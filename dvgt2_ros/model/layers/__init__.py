# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Transformer building blocks shared by the encoder, the aggregator and the heads."""

from dvgt2_ros.model.layers.attention import Attention, CrossAttention
from dvgt2_ros.model.layers.block import Block, CrossAttentionBlock
from dvgt2_ros.model.layers.layer_scale import LayerScale
from dvgt2_ros.model.layers.mlp import Mlp
from dvgt2_ros.model.layers.mrope import MRoPE
from dvgt2_ros.model.layers.rope import AxialRoPE, Rotary, rotate_half

__all__ = ['Attention', 'AxialRoPE', 'Block', 'CrossAttention', 'CrossAttentionBlock',
           'LayerScale', 'MRoPE', 'Mlp', 'Rotary', 'rotate_half']
