# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The full-size model on the meta device: keys, shapes and sizes of the official checkpoint."""

import dataclasses
import json

from dvgt2_ros.model import DVGT2, DVGT2Config
from dvgt2_ros.model.weights import expected_shapes
import pytest
import torch

# Counted from the official code (shared/docs/dvgt2_architecture.md section 1).
OFFICIAL_PARAMETERS = 1_709_991_782
OFFICIAL_STATE_TENSORS = 1951
OFFICIAL_STATE_ELEMENTS = 1_710_065_916
OFFICIAL_COMPONENTS = {'aggregator.patch_embed': 303_154_176, 'point_head': 35_540_260,
                       'ego_pose_head': 464_190_018}


@pytest.fixture(scope='module')
def full_model():
    with torch.device('meta'):
        return DVGT2(DVGT2Config.preset('dvgt2'))


def test_full_model_sizes_equal_the_official_counts(full_model):
    state = full_model.state_dict()
    assert sum(p.numel() for p in full_model.parameters()) == OFFICIAL_PARAMETERS
    assert len(state) == OFFICIAL_STATE_TENSORS
    assert sum(t.numel() for t in state.values()) == OFFICIAL_STATE_ELEMENTS
    for prefix, count in OFFICIAL_COMPONENTS.items():
        assert sum(p.numel() for n, p in full_model.named_parameters()
                   if n.startswith(prefix + '.')) == count, prefix


@pytest.mark.golden
def test_full_model_keys_and_shapes_equal_the_official_list(golden, full_model):
    official = json.loads((golden / 'full_model_state_dict_shapes.json').read_text())
    want = {key: tuple(shape) for key, shape, _ in official['state_dict']}
    have = {key: tuple(t.shape) for key, t in full_model.state_dict().items()}
    assert len(want) == 1951
    assert sorted(set(want) - set(have)) == []
    assert sorted(set(have) - set(want)) == []
    assert {k: v for k, v in have.items() if want[k] != v} == {}
    extra = {key: tuple(shape) for key, shape, _ in official['extra_keys_if_enable_ego_status']}
    config = DVGT2Config.preset('dvgt2')
    with_status = config.replace(ego_head=dataclasses.replace(config.ego_head,
                                                              enable_ego_status=True))
    shapes = expected_shapes(with_status)
    assert {k: shapes[k] for k in extra} == extra
    assert set(shapes) - set(have) == set(extra)


def test_estimated_flops_and_cache_match_the_performance_notes(full_model):
    flops = full_model.estimate_frame_flops(views=8, height=288, width=512, window=4)
    # shared/docs/performance.md section 2.2: 16.47 TFLOP, of which the measured DPT is 1.050
    assert flops['total'] / 1e12 == pytest.approx(16.47, rel=0.002)
    assert flops['point_head'] / 1e12 == pytest.approx(1.050, rel=0.001)
    assert flops['aggregator_linear'] / 1e12 == pytest.approx(8.538, rel=0.001)
    assert flops['cross_view_attention'] / 1e12 == pytest.approx(2.183, rel=0.001)
    assert flops['cross_frame_attention'] / 1e12 == pytest.approx(1.091, rel=0.001)
    # one extra attended frame costs 0.273 TFLOP
    more = full_model.estimate_frame_flops(views=8, height=288, width=512, window=5)
    delta = more['cross_frame_attention'] - flops['cross_frame_attention']
    assert delta / 1e12 == pytest.approx(0.273, rel=0.001)
    # 463 MB of bf16 K/V per 8-view frame: 24 x 2 x 8 x 589 x 1024 x 2 bytes
    assert full_model.kv_cache_bytes(8, 288, 512, frames=1) == 463_208_448
    assert full_model.kv_cache_bytes(8, 288, 512, frames=4, dtype=torch.float32) == \
        4 * 2 * 463_208_448
