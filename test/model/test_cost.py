# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The analytic FLOP count against torch's FlopCounterMode on real forward passes."""

from dvgt2_ros.model import DVGT2Config
from dvgt2_ros.model.cache import EgoTokenWindow, FrameRingCache, GrowingKVCache, StreamState
from dvgt2_ros.model.cost import estimate_frame_flops
from dvgt2_ros.model.weights import load_model
import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode

VIEWS, HEIGHT, WIDTH = 2, 32, 64


def sdpa_flops(query_shape, key_shape, *args, **kwargs):
    """Count 4 * B * H * Nq * Nk * D: FlopCounterMode misses the CPU flash-attention kernel."""
    batch, heads, queries, dim = query_shape
    return 4 * batch * heads * queries * key_shape[-2] * dim


def counted(fn):
    mapping = {torch.ops.aten._scaled_dot_product_flash_attention_for_cpu: sdpa_flops}
    counter = FlopCounterMode(display=False, custom_mapping=mapping)
    with torch.no_grad(), counter:
        fn()
    return counter.get_total_flops()


@pytest.fixture(scope='module', params=['tiny', 'small'])
def model(request):
    return load_model(DVGT2Config.preset(request.param))


def test_streaming_frame_flops_are_exact(model):
    state = StreamState(FrameRingCache(model.config.aggregator.depth, 4), EgoTokenWindow(4))
    image = torch.rand(1, VIEWS, 3, HEIGHT, WIDTH)
    for frames_cached in range(6):
        flops = counted(lambda: model.stream_step(image, state))
        attended = min(frames_cached + 1, 4)
        assert flops == estimate_frame_flops(model.config, VIEWS, HEIGHT, WIDTH, attended)['total']


def test_full_history_flops_grow_by_the_attention_of_one_frame(model):
    state = StreamState(GrowingKVCache(model.config.aggregator.depth), EgoTokenWindow(48))
    image = torch.rand(1, VIEWS, 3, HEIGHT, WIDTH)
    counts = [counted(lambda: model.stream_step(image, state)) for _ in range(6)]
    for t, flops in enumerate(counts):
        assert flops == estimate_frame_flops(model.config, VIEWS, HEIGHT, WIDTH, t + 1)['total']


def test_batch_recompute_flops_are_exact(model):
    clip = torch.rand(1, 5, VIEWS, 3, HEIGHT, WIDTH)
    flops = counted(lambda: model(clip, decode_last=True))
    assert flops == estimate_frame_flops(model.config, VIEWS, HEIGHT, WIDTH, attended_frames=5,
                                         recomputed_frames=5)['total']
