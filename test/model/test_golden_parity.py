# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Numerical parity with the official code's outputs (shared/golden, tiny random weights).

Tolerance: float32, atol = rtol = 1e-4 (the golden README: fp32 vs fp64 of the official code
differ by up to 1e-5; a re-implementation that orders operations differently should match within
1e-4). Streaming is compared against the *corrected* references, whose ego-head semantics are the
ones this package implements (README, "Deliberate differences from the official code").
"""

import dataclasses

from dvgt2_ros.geometry import trajectory_rdf_to_flu
from dvgt2_ros.model import config_from_official, DVGT2
from dvgt2_ros.model.cache import EgoTokenWindow, FrameRingCache, StreamState
from dvgt2_ros.model.dvgt2 import DIFF_KEYS
from dvgt2_ros.model.postprocess import (best_pose_encoding, points_in_first_frame,
                                         pose_encoding_to_matrix, top_trajectories)
from dvgt2_ros.model.preprocess import load_and_preprocess_images, preprocess_frame
import numpy as np
from PIL import Image
import pytest
from safetensors.torch import load_file
import torch

pytestmark = pytest.mark.golden
ATOL = RTOL = 1e-4
FRAMES = 5


def assert_close(actual, expected, name):
    actual = actual.detach().cpu().numpy() if isinstance(actual, torch.Tensor) else actual
    np.testing.assert_allclose(actual, expected, atol=ATOL, rtol=RTOL, err_msg=name)


def flat_outputs(out):
    """{'points': ..., 'diff_traj_reg_list.0': ...} from a model output dict."""
    flat = {'points': out['points'], 'points_conf': out['points_conf']}
    for key in DIFF_KEYS:
        for layer, value in enumerate(out[key]):
            flat[f'{key}.{layer}'] = value
    return flat


def build(golden, ego_status=False):
    config = config_from_official(golden / 'tiny_config.json')
    if ego_status:
        config = config.replace(ego_head=dataclasses.replace(config.ego_head,
                                                             enable_ego_status=True))
    model = DVGT2(config).eval()
    state = load_file(str(golden / 'tiny_state_dict.safetensors'))
    if ego_status:
        state.update(load_file(str(golden / 'tiny_state_dict_ego_status_extra.safetensors')))
    model.load_state_dict(state, strict=True)
    return model


@pytest.fixture(scope='module')
def model(golden):
    return build(golden)


@pytest.fixture(scope='module')
def inputs(golden):
    data = np.load(golden / 'inputs.npz')
    return torch.from_numpy(data['images']), torch.from_numpy(data['ego_status'])


def load(golden, name):
    return dict(np.load(golden / f'{name}.npz'))


def stream(model, images, window, noise=None, ego_status=None):
    """Corrected streaming, replaying the recorded noise rows of the newest frame."""
    state = StreamState(FrameRingCache(model.config.aggregator.depth, window),
                        EgoTokenWindow(window))
    steps = []
    for t in range(images.shape[1]):
        traj = pose = None
        if noise is not None:
            width = min(t + 1, window)
            traj = torch.from_numpy(noise[f'noise.{2 * t}']).view(2, width, 20, 8, 2)[:, -1]
            pose = torch.from_numpy(noise[f'noise.{2 * t + 1}']).view(2, width, 20, 3)[:, -1]
        status = None if ego_status is None else ego_status[:, t]
        with torch.no_grad():
            steps.append(flat_outputs(model.stream_step(images[:, t], state, status, traj, pose)))
    merged = {key: torch.stack([s[key] for s in steps], dim=1) for key in steps[0]}
    return merged, state


# -- batch -------------------------------------------------------------------------------------
def test_batch_forward_with_recorded_noise(golden, model, inputs):
    gold = load(golden, 'batch_forward')
    with torch.no_grad():
        out = model(inputs[0], traj_noise=torch.from_numpy(gold['noise.0']),
                    pose_noise=torch.from_numpy(gold['noise.1']))
    for key, value in flat_outputs(out).items():
        assert_close(value, gold[key], key)


def test_batch_forward_zero_noise(golden, model, inputs):
    gold = load(golden, 'batch_forward_zero_noise')
    with torch.no_grad():
        out = flat_outputs(model(inputs[0]))
    assert set(gold) <= set(out)
    for key in gold:
        assert_close(out[key], gold[key], key)


def test_encoder_and_group_intermediates(golden, model, inputs):
    gold = load(golden, 'batch_intermediates_b0')
    images = inputs[0][:1]
    with torch.no_grad():
        mean = torch.tensor((0.485, 0.456, 0.406)).view(3, 1, 1)
        std = torch.tensor((0.229, 0.224, 0.225)).view(3, 1, 1)
        flat = ((images - mean) / std).reshape(-1, 3, 32, 48)
        encoded = model.aggregator.patch_embed(flat).reshape(FRAMES, 2, 6, -1)
        groups = model.aggregator(images)
        latents = model.ego_pose_head.latents(groups[-1][:, :, :, :9])
    assert_close(encoded, gold['dino_x_norm_patchtokens'], 'encoder')
    assert_close(groups[0][0], gold['aggregated_tokens.0'], 'group 0')
    assert_close(groups[3][0], gold['aggregated_tokens.3'], 'group 3')
    assert_close(latents[0], gold['ego_head_decoder_input'], 'ego head decoder input')


def test_postprocessing(golden):
    raw = {k: torch.from_numpy(v) for k, v in load(golden, 'batch_forward').items()}
    gold = load(golden, 'postprocess_batch_forward')
    best = best_pose_encoding(raw['diff_poses_reg_list.1'], raw['diff_poses_cls_list.1'])
    curr_prev = pose_encoding_to_matrix(best)
    to_first, points = points_in_first_frame(curr_prev, raw['points'])
    top, _, index = top_trajectories(raw['diff_traj_reg_list.1'][:, -1],
                                     raw['diff_traj_cls_list.1'][:, -1], k=3)
    assert_close(best, gold['best_pose_enc'], 'best pose encoding')
    assert_close(curr_prev, gold['T_ego_curr_ego_past'], 'relative pose')
    assert_close(to_first, gold['ego_n_to_ego_first'], 'accumulated pose')
    assert_close(points, gold['points_in_ego_first'], 'points in first frame')
    assert np.array_equal(index.numpy(), gold['top3_traj_idxs'])
    assert_close(trajectory_rdf_to_flu(top), gold['top3_traj_flu'], 'top-3 FLU')
    assert_close(trajectory_rdf_to_flu(top[:, 0]), gold['trajectory_flu_best'], 'best FLU')


def test_preprocessing_file_loader_and_decoded_frames(golden, tmp_path):
    gold = load(golden, 'preprocess')
    (tmp_path / 'frame_0').mkdir()
    Image.fromarray(gold['src_frame_0_CAM_A']).save(tmp_path / 'frame_0' / 'CAM_A.png')
    Image.fromarray(gold['src_frame_0_CAM_B']).save(tmp_path / 'frame_0' / 'CAM_B.png')
    expected = gold['output_uint8_BTVHWC'].astype(np.float32) / 255.0
    from_files = load_and_preprocess_images(tmp_path)
    assert from_files.shape == (1, 1, 2, 3, 512, 512)
    assert np.array_equal(from_files.permute(0, 1, 2, 4, 5, 3).numpy(), expected)
    from_frames = preprocess_frame([gold['src_frame_0_CAM_A'], gold['src_frame_0_CAM_B']])
    assert np.array_equal(from_frames.permute(0, 2, 3, 1).numpy(), expected[0, 0])


def test_ego_status_variant_batch(golden, inputs):
    model = build(golden, ego_status=True)
    gold = load(golden, 'ego_status_batch_forward')
    with torch.no_grad():
        out = flat_outputs(model(inputs[0], inputs[1], torch.from_numpy(gold['noise.0']),
                                 torch.from_numpy(gold['noise.1'])))
    for key in gold:
        if not key.startswith('noise'):
            assert_close(out[key], gold[key], key)


# -- streaming ---------------------------------------------------------------------------------
@pytest.mark.parametrize('window', [5, 3, 1])
def test_corrected_streaming(golden, model, inputs, window):
    gold = load(golden, f'stream_W{window}_corrected')
    merged, state = stream(model, inputs[0], window, noise=gold)
    for key, value in merged.items():
        assert_close(value, gold[key], key)
    keys, values = state.kv.ordered(0)       # oldest frame first, like the official cache
    assert_close(keys, gold['kv_cache_after_last_step.layer0.k'], 'cached K of group 0')
    assert_close(values, gold['kv_cache_after_last_step.layer0.v'], 'cached V of group 0')


@pytest.mark.parametrize('window', [5, 3, 1])
def test_corrected_streaming_zero_noise(golden, model, inputs, window):
    gold = load(golden, f'stream_W{window}_corrected_zero_noise')
    merged, _ = stream(model, inputs[0], window)
    for key in gold:
        assert_close(merged[key], gold[key], key)


def test_corrected_streaming_with_ego_status(golden, inputs):
    model = build(golden, ego_status=True)
    gold = load(golden, 'ego_status_stream_W3_corrected')
    merged, _ = stream(model, inputs[0], 3, noise=gold, ego_status=inputs[1])
    for key in gold:
        if not key.startswith('noise'):
            assert_close(merged[key], gold[key], key)


def test_window_at_least_clip_length_equals_the_batch_forward(golden, model, inputs):
    batch = load(golden, 'batch_forward_zero_noise')
    merged, _ = stream(model, inputs[0], window=FRAMES)
    for key in batch:
        assert_close(merged[key], batch[key], key)
    points = load(golden, 'batch_forward')['points']
    assert_close(merged['points'], points, 'points')


def test_official_quirk_is_not_reproduced(golden, model, inputs):
    """The official inference() accumulates the ego head's embedding; ours differs there only."""
    official = load(golden, 'stream_W3_zero_noise')
    merged, _ = stream(model, inputs[0], 3)
    first = np.abs(merged['diff_poses_reg_list.1'][:, 0].numpy()
                   - official['diff_poses_reg_list.1'][:, 0]).max()
    later = np.abs(merged['diff_poses_reg_list.1'][:, 1:].numpy()
                   - official['diff_poses_reg_list.1'][:, 1:]).max()
    assert first < ATOL < 0.05 < later
