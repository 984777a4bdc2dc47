# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Tests of dvgt2_ros.evaluation.metrics on small cases with hand-computed answers.

Every expected number is derived in a comment next to the assertion.
"""

import json
import math

from dvgt2_ros.evaluation import EvaluationError
from dvgt2_ros.evaluation import metrics
import numpy as np
import pytest


def rot_z(deg):
    """Return the 3x3 rotation by ``deg`` degrees about +z."""
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pose(rotation=None, translation=(0.0, 0.0, 0.0)):
    """Return a 4x4 pose from a rotation (identity by default) and a translation."""
    out = np.eye(4)
    if rotation is not None:
        out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


# ------------------------------------------------------------------------------------------------
# Depth
# ------------------------------------------------------------------------------------------------

K = np.array([[100.0, 0.0, 50.0], [0.0, 100.0, 40.0], [0.0, 0.0, 1.0]])


def test_project_points_z_buffer_and_culling():
    points = np.array([
        [0.0, 0.0, 10.0],    # u = 50, v = 40 -> pixel (40, 50), z 10
        [0.0, 0.0, 5.0],     # same pixel, nearer: the z-buffer keeps 5
        [0.1, 0.0, 10.0],    # u = 100 * 0.01 + 50 = 51 -> pixel (40, 51)
        [0.244, 0.0, 10.0],  # u = 52.44 -> rounds to column 52
        [0.256, 0.0, 10.0],  # u = 52.56 -> rounds to column 53
        [0.0, 0.0, -3.0],    # behind the camera
        [0.0, 0.0, 0.05],    # closer than min_depth = 0.1
        [1.0, 0.0, 1.0],     # u = 150 >= W = 100: outside
        [np.nan, 0.0, 4.0],  # not finite
    ])
    depth = metrics.project_points_to_depth(points, K, height=80, width=100)
    assert depth.shape == (80, 100)
    rows, cols = np.nonzero(np.isfinite(depth))
    filled = {(int(r), int(c)): depth[r, c] for r, c in zip(rows, cols)}
    assert filled == {(40, 50): 5.0, (40, 51): 10.0, (40, 52): 10.0, (40, 53): 10.0}


def test_project_points_ray_depth():
    # (0.3, 0.4, 1.2): u = 100 * 0.25 + 50 = 75, v = 100 * 0.3333 + 40 = 73.33 -> (73, 75);
    # z = 1.2 and ray = sqrt(0.09 + 0.16 + 1.44) = sqrt(1.69) = 1.3.
    points = [[0.3, 0.4, 1.2]]
    z_map = metrics.project_points_to_depth(points, K, 80, 100, depth_type='z')
    ray_map = metrics.project_points_to_depth(points, K, 80, 100, depth_type='ray')
    assert z_map[73, 75] == pytest.approx(1.2)
    assert ray_map[73, 75] == pytest.approx(1.3)
    assert np.sum(np.isfinite(ray_map)) == 1


@pytest.mark.parametrize('kwargs, match', [
    ({'points_cam': np.zeros((3, 2))}, 'points_cam'),
    ({'K': np.eye(4)}, 'K'),
    ({'K': np.ones((3, 3))}, 'last row'),
    ({'height': 0}, 'height'),
    ({'width': 2.5}, 'width'),
    ({'depth_type': 'disparity'}, 'depth_type'),
])
def test_project_points_rejects(kwargs, match):
    args = {'points_cam': np.zeros((1, 3)), 'K': K, 'height': 8, 'width': 8}
    args.update(kwargs)
    with pytest.raises(EvaluationError, match=match):
        metrics.project_points_to_depth(**args)


def test_lidar_points_to_camera():
    # Rotation +90 deg about z and translation (1, 2, 3): (1, 0, 0) -> (0, 1, 0) + t = (1, 3, 3).
    transform = pose(rot_z(90.0), (1.0, 2.0, 3.0))
    lidar = np.array([[1.0, 0.0, 0.0, 7.0, 0.0]])  # x, y, z, intensity, ring (nuScenes layout)
    np.testing.assert_allclose(metrics.lidar_points_to_camera(lidar, transform), [[1.0, 3.0, 3.0]],
                               atol=1e-12)
    with pytest.raises(EvaluationError, match='points_lidar'):
        metrics.lidar_points_to_camera(np.zeros((4, 2)), transform)
    with pytest.raises(EvaluationError, match='transform'):
        metrics.lidar_points_to_camera(lidar, np.eye(3))


def test_ray_and_z_depth_from_points():
    points = np.array([[[3.0, 4.0, 12.0], [0.0, 0.0, 2.0]]])  # [H=1, W=2, 3]
    np.testing.assert_allclose(metrics.ray_depth_from_points(points), [[13.0, 2.0]])  # 3-4-12-13
    np.testing.assert_allclose(metrics.z_depth_from_points(points), [[12.0, 2.0]])
    with pytest.raises(EvaluationError, match='last dimension 3'):
        metrics.ray_depth_from_points(np.zeros((2, 2)))


def test_depth_metrics_2x2():
    # |pred - gt| / gt = 1/2, 0, 0, 4/4 -> abs_rel = 1.5 / 4 = 0.375;
    # max(p/g, g/p) = 2, 1, 1, 2 -> delta_1_25 = 2 / 4 = 0.5.
    result = metrics.depth_metrics([[1.0, 2.0], [4.0, 8.0]], [[2.0, 2.0], [4.0, 4.0]])
    assert result == {'abs_rel': pytest.approx(0.375), 'delta_1_25': 0.5, 'n_valid': 4,
                      'scale': 1.0}


def test_depth_metrics_median_alignment():
    # pred = 2 * gt: raw abs_rel = 1 and no pixel within 1.25; median(gt) = 3, median(pred) = 6, so
    # scale = 0.5 and the aligned prediction is exact.
    pred, gt = [[4.0, 4.0], [8.0, 8.0]], [[2.0, 2.0], [4.0, 4.0]]
    raw = metrics.depth_metrics(pred, gt)
    assert raw['abs_rel'] == pytest.approx(1.0) and raw['delta_1_25'] == 0.0
    aligned = metrics.depth_metrics(pred, gt, align='median')
    assert aligned['scale'] == pytest.approx(0.5)
    assert aligned['abs_rel'] == pytest.approx(0.0) and aligned['delta_1_25'] == 1.0


def test_depth_metrics_validity_rules():
    # gt NaN, gt 0 (<= min_depth) and gt 100 (>= max_depth 80) are dropped; only (0, 0) remains:
    # |3 - 2| / 2 = 0.5 and 3 / 2 = 1.5 >= 1.25.
    pred = np.array([[3.0, 1.0], [1.0, 1.0]])
    gt = np.array([[2.0, np.nan], [0.0, 100.0]])
    result = metrics.depth_metrics(pred, gt)
    assert result['n_valid'] == 1
    assert result['abs_rel'] == pytest.approx(0.5) and result['delta_1_25'] == 0.0
    # The same on a flat [N] input, and an explicit mask removing the last valid pixel.
    assert metrics.depth_metrics(pred.ravel(), gt.ravel())['n_valid'] == 1
    none = metrics.depth_metrics(pred, gt, valid=np.zeros((2, 2), dtype=bool))
    assert none['n_valid'] == 0 and math.isnan(none['abs_rel']) and math.isnan(none['delta_1_25'])


def test_depth_metrics_clips_prediction():
    # pred -1 is clipped to min_depth 0.5: |0.5 - 1| / 1 = 0.5; without clipping it is rejected.
    assert metrics.depth_metrics([-1.0], [1.0], min_depth=0.5)['abs_rel'] == pytest.approx(0.5)
    with pytest.raises(EvaluationError, match='positive'):
        metrics.depth_metrics([-1.0], [1.0], clip_pred=False)


@pytest.mark.parametrize('kwargs, match', [
    ({'gt': np.ones((2, 3))}, 'same shape'),
    ({'pred': np.ones((1, 2, 2)), 'gt': np.ones((1, 2, 2))}, 'dimensions'),
    ({'align': 'mean'}, 'align'),
    ({'valid': np.ones((2, 2))}, 'valid'),
    ({'min_depth': 5.0, 'max_depth': 1.0}, 'min_depth'),
])
def test_depth_metrics_rejects(kwargs, match):
    args = {'pred': np.ones((2, 2)), 'gt': np.ones((2, 2))}
    args.update(kwargs)
    with pytest.raises(EvaluationError, match=match):
        metrics.depth_metrics(**args)


# ------------------------------------------------------------------------------------------------
# Point clouds and accumulation
# ------------------------------------------------------------------------------------------------

def test_accuracy_completeness_hand_case():
    # pred -> nearest gt: (0,0,0) -> 0, (1,0,0) -> 1: accuracy = median = 0.5.
    # gt -> nearest pred: (0,0,0) -> 0, (0,0,3) -> min(3, sqrt(10)) = 3: completeness = 1.5.
    pred = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [np.nan, 0.0, 0.0]])  # NaN row dropped
    gt = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 3.0]])
    result = metrics.accuracy_completeness(pred, gt)
    assert result == {
        'n_pred': 2, 'n_gt': 2, 'accuracy': pytest.approx(0.5), 'accuracy_median': 0.5,
        'completeness': pytest.approx(1.5), 'completeness_median': 1.5, 'overall': 1.0}


def test_accuracy_completeness_subsampling_is_deterministic():
    rng = np.random.default_rng(1)
    pred, gt = rng.normal(size=(200, 3)), rng.normal(size=(150, 3))
    first = metrics.accuracy_completeness(pred, gt, max_points=20, seed=3)
    again = metrics.accuracy_completeness(pred, gt, max_points=20, seed=3)
    assert first == again
    assert (first['n_pred'], first['n_gt']) == (20, 20)
    full = metrics.accuracy_completeness(pred, gt, max_points=1000)
    assert (full['n_pred'], full['n_gt']) == (200, 150)


def test_accuracy_completeness_empty_and_errors():
    empty = metrics.accuracy_completeness(np.zeros((0, 3)), np.zeros((1, 3)))
    assert empty['n_pred'] == 0 and math.isnan(empty['accuracy'])
    with pytest.raises(EvaluationError, match='pred'):
        metrics.accuracy_completeness(np.zeros((2, 2)), np.zeros((2, 3)))
    with pytest.raises(EvaluationError, match='max_points'):
        metrics.accuracy_completeness(np.zeros((2, 3)), np.zeros((2, 3)), max_points=0)


def test_accumulate_straight_drive():
    # The ego drives 1 m per frame along +x: frame t sits at (t, 0, 0) in frame 0, so the relative
    # pose T_{t<-t-1} maps p to p - (1, 0, 0). rel[0] is junk: it must be ignored.
    steps = 4
    rel = np.stack([pose(translation=(-1.0, 0.0, 0.0)) for _ in range(steps)])
    rel[0] = np.full((4, 4), 7.0)
    # A static landmark at (10, 2, 0) in frame 0 is seen at (10 - t, 2, 0) in frame t.
    local = np.array([[[10.0 - t, 2.0, 0.0]] for t in range(steps)])  # [T, 1, 3]
    poses, points = metrics.accumulate_to_first_frame(rel, local)
    for t in range(steps):
        np.testing.assert_allclose(poses[t], pose(translation=(t, 0.0, 0.0)), atol=1e-12)
    np.testing.assert_allclose(points, np.tile([[[10.0, 2.0, 0.0]]], (steps, 1, 1)), atol=1e-12)


def test_accumulate_with_turn():
    # Frame 1 = frame 0 turned +90 deg about z and moved to (1, 0, 0):
    # T_{0<-1} = [Rz(90) | (1, 0, 0)], so T_{1<-0} = inv(T_{0<-1}); the local point (1, 0, 0) of
    # frame 1 is Rz(90) (1, 0, 0) + (1, 0, 0) = (0, 1, 0) + (1, 0, 0) = (1, 1, 0) in frame 0.
    t01 = pose(rot_z(90.0), (1.0, 0.0, 0.0))
    rel = np.stack([np.eye(4), np.linalg.inv(t01)])
    local = np.array([[[[1.0, 0.0, 0.0]]], [[[1.0, 0.0, 0.0]]]])  # [T, H=1, W=1, 3]
    poses, points = metrics.accumulate_to_first_frame(rel, local)
    np.testing.assert_allclose(poses[1], t01, atol=1e-12)
    np.testing.assert_allclose(points[:, 0, 0], [[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]], atol=1e-12)


def test_accumulate_rejects():
    with pytest.raises(EvaluationError, match='rel_poses'):
        metrics.accumulate_poses_to_first_frame(np.eye(4))
    with pytest.raises(EvaluationError, match='local_points'):
        metrics.accumulate_to_first_frame(np.stack([np.eye(4)] * 2), np.zeros((3, 5, 3)))
    with pytest.raises(EvaluationError, match='singular'):
        metrics.accumulate_poses_to_first_frame(np.zeros((2, 4, 4)))


@pytest.mark.golden
def test_accumulate_matches_official_postprocessing(golden):
    post = np.load(golden / 'postprocess_batch_forward.npz')
    forward = np.load(golden / 'batch_forward.npz')
    for b in range(post['T_ego_curr_ego_past'].shape[0]):
        poses, points = metrics.accumulate_to_first_frame(post['T_ego_curr_ego_past'][b],
                                                          forward['points'][b])
        np.testing.assert_allclose(poses, post['ego_n_to_ego_first'][b], atol=1e-5)
        np.testing.assert_allclose(points, post['points_in_ego_first'][b], atol=1e-4)


# ------------------------------------------------------------------------------------------------
# Ego pose
# ------------------------------------------------------------------------------------------------

def test_rotation_angle():
    assert metrics.rotation_angle_deg(np.eye(3), rot_z(90.0)) == pytest.approx(90.0)
    # R_a^T R_b = Rz(-30) Rz(60) = Rz(30).
    assert metrics.rotation_angle_deg(rot_z(30.0), rot_z(60.0)) == pytest.approx(30.0)
    flip_x = np.diag([1.0, -1.0, -1.0])  # 180 deg about x: trace -1 -> arccos(-1)
    assert metrics.rotation_angle_deg(np.eye(3), flip_x) == pytest.approx(180.0)
    assert metrics.rotation_angle_deg(rot_z(10.0), rot_z(10.0)) == pytest.approx(0.0, abs=1e-5)


def test_translation_angle_folding():
    x = [1.0, 0.0, 0.0]
    assert metrics.translation_angle_deg(x, [-2.0, 0.0, 0.0]) == pytest.approx(0.0, abs=1e-6)
    assert metrics.translation_angle_deg(x, [-2.0, 0.0, 0.0], fold_sign=False) \
        == pytest.approx(180.0)
    assert metrics.translation_angle_deg(x, [1.0, 1.0, 0.0]) == pytest.approx(45.0)
    # 135 deg unfolded -> 180 - 135 = 45 folded.
    assert metrics.translation_angle_deg(x, [-1.0, 1.0, 0.0], fold_sign=False) \
        == pytest.approx(135.0)
    assert metrics.translation_angle_deg(x, [-1.0, 1.0, 0.0]) == pytest.approx(45.0)
    assert metrics.translation_angle_deg(x, [0.0, 0.0, 0.0]) == pytest.approx(90.0)


def three_pose_clip():
    """Return (pred, gt) poses of a 3-frame clip with known pairwise errors.

    GT: the ego moves along +x: identity, (1, 0, 0), (2, 0, 0).
    Pred: identity; [Rz(90) | (1, 0, 0)]; [I | (-2, 0, 0)].
    Pair (0, 1): R = Rz(90) -> rot 90; t = (1, 0, 0) vs (1, 0, 0) -> trans 0.
    Pair (0, 2): R = I -> rot 0; t = (-2, 0, 0) vs (2, 0, 0) -> folded trans 0.
    Pair (1, 2): inv(P1) P2 = [Rz(-90) | Rz(-90)(-2, 0, 0) + (0, 1, 0)] = [Rz(-90) | (0, 3, 0)]
    -> rot 90; (0, 3, 0) vs GT (1, 0, 0) -> trans 90.
    """
    gt = np.stack([pose(), pose(translation=(1, 0, 0)), pose(translation=(2, 0, 0))])
    pred = np.stack([pose(), pose(rot_z(90.0), (1, 0, 0)), pose(translation=(-2, 0, 0))])
    return pred, gt


def test_relative_pose_errors_hand_case():
    pred, gt = three_pose_clip()
    errors = metrics.relative_pose_errors(pred, gt)
    np.testing.assert_array_equal(errors['pairs'], [[0, 1], [0, 2], [1, 2]])
    np.testing.assert_allclose(errors['rot_err_deg'], [90.0, 0.0, 90.0], atol=1e-5)
    np.testing.assert_allclose(errors['trans_err_deg'], [0.0, 0.0, 90.0], atol=1e-5)
    assert errors['n_degenerate'] == 0
    # The errors do not depend on the reference frame: move both clips by different rigid maps.
    moved = metrics.relative_pose_errors(pose(rot_z(33.0), (5, 6, 7)) @ pred,
                                         pose(rot_z(-71.0), (1, 2, 3)) @ gt)
    np.testing.assert_allclose(moved['rot_err_deg'], errors['rot_err_deg'], atol=1e-5)
    np.testing.assert_allclose(moved['trans_err_deg'], errors['trans_err_deg'], atol=1e-5)


def test_relative_pose_errors_degenerate_pairs():
    # GT never moves: every pair is degenerate. 'worst' scores 90 deg, 'exclude' drops them all.
    gt = np.stack([np.eye(4)] * 3)
    pred = np.stack([pose(translation=(t, 0, 0)) for t in range(3)])
    worst = metrics.relative_pose_errors(pred, gt)
    np.testing.assert_allclose(worst['trans_err_deg'], [90.0, 90.0, 90.0])
    assert worst['n_degenerate'] == 3 and worst['degenerate'].all()
    excluded = metrics.relative_pose_errors(pred, gt, degenerate='exclude')
    assert excluded['rot_err_deg'].shape == (0,) and excluded['n_degenerate'] == 3
    summary = metrics.pose_metrics(pred, gt, degenerate='exclude')
    assert summary['n_pairs'] == 0 and math.isnan(summary['auc_30'])


def test_pose_auc_known_errors():
    # max errors 0.5, 10.5, 45 over 3 pairs: bin 0 and bin 10 get 1/3 each, 45 is beyond 30.
    # cumsum = 1/3 for bins 0..9 (10 bins), 2/3 for bins 10..29 (20 bins):
    # AUC = (10/3 + 40/3) / 30 = 5/9.
    assert metrics.pose_auc([0.5, 10.5, 45.0], [0.0, 0.0, 0.0]) == pytest.approx(5.0 / 9.0)
    # The max of the two errors is used: the same with the errors in the translation column.
    assert metrics.pose_auc([0.0, 0.0, 0.0], [0.5, 10.5, 45.0]) == pytest.approx(5.0 / 9.0)
    # AUC@5: only 0.5 is below 5 -> cumsum 1/3 in all 5 bins -> 1/3.
    assert metrics.pose_auc([0.5, 10.5, 45.0], [0, 0, 0], threshold=5) == pytest.approx(1.0 / 3.0)
    # np.histogram closes its last bin: an error of exactly 30 counts, in bin 29 only -> 1/30.
    assert metrics.pose_auc([30.0], [0.0]) == pytest.approx(1.0 / 30.0)
    assert metrics.pose_auc([0.0, 0.0], [0.0, 0.0]) == pytest.approx(1.0)


@pytest.mark.parametrize('rot, trans, threshold, match', [
    ([], [], 30, 'non-empty'),
    ([1.0, 2.0], [1.0], 30, 'same'),
    ([np.nan], [1.0], 30, 'finite'),
    ([1.0], [1.0], 0, 'threshold'),
    ([1.0], [1.0], 2.5, 'threshold'),
])
def test_pose_auc_rejects(rot, trans, threshold, match):
    with pytest.raises(EvaluationError, match=match):
        metrics.pose_auc(rot, trans, threshold)


def test_pose_metrics_summary():
    pred, gt = three_pose_clip()
    # max errors 90, 0, 90: only the second pair is below any threshold -> AUC = 1/3 at 5 and 30.
    summary = metrics.pose_metrics(pred[:, :3, :], gt[:, :3, :], thresholds=(5, 30))  # [T, 3, 4]
    assert summary['auc_5'] == pytest.approx(1.0 / 3.0)
    assert summary['auc_30'] == pytest.approx(1.0 / 3.0)
    assert summary['rot_err_mean_deg'] == pytest.approx(60.0)
    assert summary['rot_err_median_deg'] == pytest.approx(90.0)
    assert summary['trans_err_mean_deg'] == pytest.approx(30.0)
    assert summary['n_pairs'] == 3 and summary['n_degenerate'] == 0
    with pytest.raises(EvaluationError, match='same shape'):
        metrics.pose_metrics(pred, gt[:2])
    with pytest.raises(EvaluationError, match='thresholds'):
        metrics.pose_metrics(pred, gt, thresholds=(-1,))
    with pytest.raises(EvaluationError, match='gt_poses'):
        metrics.pose_metrics(pred, np.zeros((3, 4, 3)))


# ------------------------------------------------------------------------------------------------
# Planning: L2
# ------------------------------------------------------------------------------------------------

def test_l2_constant_offset():
    # A constant (3, 4) offset is 5 m at every step, in both conventions.
    gt = np.cumsum(np.full((6, 2), 2.0), axis=0)
    result = metrics.l2_errors(gt + [3.0, 4.0], gt)
    for horizon in ('1', '2', '3'):
        assert result[f'l2_avg_{horizon}s'] == pytest.approx(5.0)
        assert result[f'l2_at_{horizon}s'] == pytest.approx(5.0)
    assert (result['n_valid'], result['n_excluded']) == (1, 0)


def test_l2_growing_error_both_conventions():
    # d_s = s + 1 for s = 0..5 (steps at 0.5 s): 1 s = 2 steps, 2 s = 4 steps, 3 s = 6 steps.
    # avg: mean(1, 2) = 1.5, mean(1..4) = 2.5, mean(1..6) = 3.5; at: d_2 = 2, d_4 = 4, d_6 = 6.
    pred = np.stack([np.arange(1.0, 7.0), np.zeros(6)], axis=1)
    result = metrics.l2_errors(pred, np.zeros((6, 2)))
    assert [result[f'l2_avg_{h}s'] for h in (1, 2, 3)] == pytest.approx([1.5, 2.5, 3.5])
    assert [result[f'l2_at_{h}s'] for h in (1, 2, 3)] == pytest.approx([2.0, 4.0, 6.0])
    assert result['l2_avg_mean'] == pytest.approx(2.5)   # (1.5 + 2.5 + 3.5) / 3
    assert result['l2_at_mean'] == pytest.approx(4.0)    # (2 + 4 + 6) / 3
    half = metrics.l2_errors(pred, np.zeros((6, 2)), horizons=(0.5, 1.5))
    assert half['l2_at_0.5s'] == pytest.approx(1.0) and half['l2_avg_1.5s'] == pytest.approx(2.0)


def test_l2_excludes_samples_without_full_future():
    # Sample 0: 1 m error everywhere. Sample 1: last GT step invalid (NaN padding): excluded.
    gt = np.zeros((2, 6, 2))
    pred = np.zeros((2, 6, 2))
    pred[0, :, 0] = 1.0
    pred[1] = 100.0
    gt[1, 5] = np.nan
    mask = np.ones((2, 6), dtype=bool)
    mask[1, 5] = False
    result = metrics.l2_errors(pred, gt, mask=mask)
    assert result['l2_avg_3s'] == pytest.approx(1.0) and result['l2_at_1s'] == pytest.approx(1.0)
    assert (result['n_valid'], result['n_excluded']) == (1, 1)
    nothing = metrics.l2_errors(pred[1:], gt[1:], mask=mask[1:])
    assert nothing['n_valid'] == 0 and math.isnan(nothing['l2_avg_1s'])


@pytest.mark.parametrize('kwargs, match', [
    ({'gt': np.zeros((5, 2))}, 'shape of pred'),
    ({'pred': np.zeros((6, 3)), 'gt': np.zeros((6, 3))}, 'last dimension 2'),
    ({'horizons': (4,)}, 'needs 8 steps'),
    ({'horizons': (0.75,)}, 'whole number'),
    ({'horizons': ()}, 'empty'),
    ({'step_hz': 0.0}, 'step_hz'),
    ({'mask': np.ones(6)}, 'mask'),
    ({'gt': np.full((6, 2), np.nan)}, 'finite'),
])
def test_l2_rejects(kwargs, match):
    args = {'pred': np.zeros((6, 2)), 'gt': np.zeros((6, 2))}
    args.update(kwargs)
    with pytest.raises(EvaluationError, match=match):
        metrics.l2_errors(**args)


# ------------------------------------------------------------------------------------------------
# Planning: boxes and collision
# ------------------------------------------------------------------------------------------------

def test_box_corners():
    # Centre (1, 2), heading +90 deg (along +y), length 4, width 2: the front is at y = 2 + 2 = 4,
    # the left side (towards -x) at x = 1 - 1 = 0.
    corners = metrics.box_corners([1.0, 2.0, math.pi / 2, 4.0, 2.0])
    np.testing.assert_allclose(corners, [[0, 4], [0, 0], [2, 0], [2, 4]], atol=1e-12)


def test_boxes_overlap_unit_squares():
    unit = [0.0, 0.0, 0.0, 1.0, 1.0]
    others = np.array([
        [0.5, 0.0, 0.0, 1.0, 1.0],               # overlap of 0.5 along x
        [1.5, 0.0, 0.0, 1.0, 1.0],               # 0.5 m gap
        [1.0, 0.0, 0.0, 1.0, 1.0],               # edges touch exactly at x = 0.5: closed sets
        [1.0, 1.0, math.pi / 4, 1.0, 1.0],       # see below: separated
        [0.8, 0.8, math.pi / 4, 1.0, 1.0],       # see below: overlap
    ])
    # Square rotated 45 deg at (c, c): on the axis (1, 1)/sqrt(2) the unit square spans
    # +-sqrt(2)/2 = +-0.707 and the rotated one c*sqrt(2) +- 0.5.
    # c = 1: [0.914, 1.914] vs [-0.707, 0.707] -> separating axis, although the axis-aligned
    # bounding boxes overlap ([0.293, 1.707] vs [-0.5, 0.5]). c = 0.8: [0.631, ...] -> overlap,
    # and the x/y axes ([0.8 - 0.707, ...] vs [-0.5, 0.5]) and the other diagonal (centred at 0)
    # overlap too.
    np.testing.assert_array_equal(metrics.boxes_overlap(unit, others),
                                  [True, False, True, False, True])
    with pytest.raises(EvaluationError, match='others'):
        metrics.boxes_overlap(unit, np.zeros((2, 4)))


def test_trajectory_headings_from_tangent():
    # Segments from the origin: (1, 0) -> 0; (0, 1) -> pi/2; (0, 0) -> keep pi/2; (-1, 0) -> pi.
    traj = [[1.0, 0.0], [1.0, 1.0], [1.0, 1.0], [0.0, 1.0]]
    np.testing.assert_allclose(metrics.trajectory_headings(traj), [0, math.pi / 2, math.pi / 2,
                                                                   math.pi])
    # A stopped ego keeps heading 0 (straight ahead).
    np.testing.assert_allclose(metrics.trajectory_headings(np.zeros((1, 3, 2))), [[0, 0, 0]])


def test_ego_box_is_ahead_of_rear_axle():
    boxes = metrics.ego_boxes_along_trajectory([[2.0, 0.0]])
    np.testing.assert_allclose(boxes, [[2.0 + metrics.EGO_CENTRE_OFFSET_M, 0.0, 0.0,
                                        metrics.EGO_LENGTH_M, metrics.EGO_WIDTH_M]])
    assert metrics.EGO_CENTRE_OFFSET_M == pytest.approx(0.5 + 0.985793)


def straight_drive(batch):
    """Return ``[batch, 6, 2]`` waypoints of an ego driving 2 m per 0.5 s step along +x."""
    traj = np.stack([2.0 * np.arange(1, 7), np.zeros(6)], axis=1)
    return np.repeat(traj[None], batch, axis=0)


def test_collision_rate_hand_case():
    # Ego at x_s = 2 (s + 1) (s = 0..5); its box spans x_s - 0.556 .. x_s + 3.528
    # (centre x_s + 1.486, half length 2.042) and |y| <= 0.925.
    # Sample A: a 1 x 1 box at (13, 0) (x 12.5..13.5), all steps: s = 3 front 11.53 < 12.5; s = 4
    #   spans 9.44..13.53 and s = 5 spans 11.44..15.53 -> hits at s = 4, 5 only (within 3 s). The
    #   box is reached at s = 4 only thanks to the 1.486 m offset (centred at x_4 = 10 it would end
    #   at 12.04).
    # Sample B: a 1 x 1 box at (6, 3) (y 2.5..3.5) beside the path -> never.
    # Sample C: a 1 x 1 box at (4, 0) at step 0 only (s = 0 spans 1.44..5.53) -> hit at s = 0.
    # Sample D: would collide, but its last step is invalid -> excluded.
    a = [[[13.0, 0.0, 0.0, 1.0, 1.0]]] * 6
    b = [[[6.0, 3.0, 0.0, 1.0, 1.0]]] * 6
    c = [[[4.0, 0.0, 0.0, 1.0, 1.0]]] + [np.zeros((0, 5))] * 5
    d = [[[4.0, 0.0, 0.0, 1.0, 1.0]]] * 6
    mask = np.ones((4, 6), dtype=bool)
    mask[3, 5] = False
    pred = straight_drive(4)
    hits = metrics.ego_collisions(pred[:3], [a, b, c])
    np.testing.assert_array_equal(hits, [[0, 0, 0, 0, 1, 1], [0] * 6, [1, 0, 0, 0, 0, 0]])
    result = metrics.collision_rate(pred, [a, b, c, d], mask=mask)
    # Any step up to N s over the 3 scored samples: 1 s {C}, 2 s {C}, 3 s {A, C}.
    assert result['collision_1s'] == pytest.approx(1 / 3)
    assert result['collision_2s'] == pytest.approx(1 / 3)
    assert result['collision_3s'] == pytest.approx(2 / 3)
    # Step-averaged (VAD): 1 s (0 + 0 + 1/2) / 3; 2 s (0 + 0 + 1/4) / 3; 3 s (2/6 + 0 + 1/6) / 3.
    assert result['collision_avg_1s'] == pytest.approx(1 / 6)
    assert result['collision_avg_2s'] == pytest.approx(1 / 12)
    assert result['collision_avg_3s'] == pytest.approx(1 / 6)
    assert (result['n_valid'], result['n_excluded']) == (3, 1)


def test_collision_uses_path_heading():
    # Driving left along +y: waypoints (0, 2), (0, 4); heading pi/2, so the box at step 1 spans
    # y 3.44..7.53 and |x| <= 0.925, hitting a 1 x 1 box at (0, 7) (y 6.5..7.5). With heading 0
    # the box would lie across the path (|y - 4| <= 0.925) and miss it.
    traj = np.array([[0.0, 2.0], [0.0, 4.0]])
    boxes = [np.zeros((0, 5)), [[0.0, 7.0, 0.0, 1.0, 1.0]]]
    np.testing.assert_array_equal(metrics.ego_collisions(traj, boxes), [False, True])
    result = metrics.collision_rate(traj, boxes, horizons=(0.5, 1))
    assert result['collision_0.5s'] == 0.0 and result['collision_1s'] == 1.0


def test_collision_dense_padded_boxes():
    # [B, S, K, 5] with NaN rows as padding gives the same answer as the ragged lists.
    dense = np.full((1, 6, 2, 5), np.nan)
    dense[0, :, 0] = [13.0, 0.0, 0.0, 1.0, 1.0]
    result = metrics.collision_rate(straight_drive(1), dense)
    assert (result['collision_2s'], result['collision_3s']) == (0.0, 1.0)


@pytest.mark.parametrize('boxes, match', [
    ([[np.zeros((0, 5))] * 6] * 2, 'samples'),
    ([[np.zeros((0, 5))] * 5], 'steps'),
    ([[np.zeros((1, 4))] * 6], r'\[K, 5\]'),
    ([[[[0.0, 0.0, 0.0, -1.0, 1.0]]] * 6], 'negative'),
])
def test_collision_rejects(boxes, match):
    with pytest.raises(EvaluationError, match=match):
        metrics.collision_rate(straight_drive(1), boxes)


# ------------------------------------------------------------------------------------------------
# NAVSIM
# ------------------------------------------------------------------------------------------------

def navsim_pair():
    """Return (pred, gt) dicts of two tokens with a (3, 4) offset and a 0.1 rad heading error."""
    xy = np.stack([np.arange(1.0, 9.0), np.zeros(8)], axis=1)
    gt = {'tok_a': np.concatenate([xy, np.zeros((8, 1))], axis=1),
          'tok_b': np.concatenate([xy, np.full((8, 1), math.pi - 0.05)], axis=1)}
    pred = {'tok_a': gt['tok_a'] + [3.0, 4.0, 0.1],
            'tok_b': np.concatenate([xy + [3.0, 4.0], np.full((8, 1), -math.pi + 0.05)], axis=1)}
    return pred, gt


def test_navsim_export_roundtrip(tmp_path):
    pred, gt = navsim_pair()
    path = metrics.export_navsim_trajectories(tmp_path / 'out' / 'trajectory.json', pred, gt)
    payload = json.loads(path.read_text())
    assert sorted(payload) == ['tok_a', 'tok_b']
    assert len(payload['tok_a']) == 2 and np.shape(payload['tok_a'][0]) == (8, 3)
    np.testing.assert_array_equal(payload['tok_b'][1], gt['tok_b'])
    read_pred, read_gt = metrics.read_navsim_trajectories(path)
    for token in pred:
        np.testing.assert_array_equal(read_pred[token], pred[token])
        np.testing.assert_array_equal(read_gt[token], gt[token])


def test_navsim_export_predictions_only(tmp_path):
    pred, _ = navsim_pair()
    path = metrics.export_navsim_trajectories(tmp_path / 'trajectory.json', pred)
    payload = json.loads(path.read_text())
    assert [len(v) for v in payload.values()] == [1, 1]
    read_pred, read_gt = metrics.read_navsim_trajectories(path)
    assert read_gt is None and sorted(read_pred) == ['tok_a', 'tok_b']


def test_navsim_export_rejects(tmp_path):
    pred, gt = navsim_pair()
    with pytest.raises(EvaluationError, match=r'\[8, 3\]'):
        metrics.export_navsim_trajectories(tmp_path / 't.json', {'tok_a': np.zeros((6, 3))})
    with pytest.raises(EvaluationError, match='same tokens'):
        metrics.export_navsim_trajectories(tmp_path / 't.json', pred, {'tok_a': gt['tok_a']})
    with pytest.raises(EvaluationError, match='keys'):
        metrics.export_navsim_trajectories(tmp_path / 't.json', {3: gt['tok_a']})
    with pytest.raises(EvaluationError, match='finite'):
        metrics.export_navsim_trajectories(tmp_path / 't.json', {'x': np.full((8, 3), np.nan)})


def test_navsim_read_rejects(tmp_path):
    bad_json = tmp_path / 'bad.json'
    bad_json.write_text('{not json')
    with pytest.raises(EvaluationError, match='cannot read'):
        metrics.read_navsim_trajectories(bad_json)
    mixed = tmp_path / 'mixed.json'
    row = np.zeros((8, 3)).tolist()
    mixed.write_text(json.dumps({'a': [row, row], 'b': [row]}))
    with pytest.raises(EvaluationError, match='mixes'):
        metrics.read_navsim_trajectories(mixed)
    short = tmp_path / 'short.json'
    short.write_text(json.dumps({'a': [np.zeros((4, 3)).tolist()]}))
    with pytest.raises(EvaluationError, match=r'\[8, 3\]'):
        metrics.read_navsim_trajectories(short)


def test_navsim_l2_heading_errors():
    # L2 = |(3, 4)| = 5 at every pose; heading error 0.1 rad for tok_a and, across the +-pi wrap,
    # |(-pi + 0.05) - (pi - 0.05)| = 2 pi - 0.1 -> wrapped 0.1 rad for tok_b.
    pred, gt = navsim_pair()
    gt['extra'] = gt['tok_a']  # extra GT tokens are ignored
    result = metrics.navsim_l2_heading_errors(pred, gt)
    assert result['n_tokens'] == 2
    for horizon in ('1', '2', '3', '4'):
        assert result[f'l2_avg_{horizon}s'] == pytest.approx(5.0)
        assert result[f'l2_at_{horizon}s'] == pytest.approx(5.0)
        assert result[f'heading_err_avg_{horizon}s_deg'] == pytest.approx(math.degrees(0.1))
        assert result[f'heading_err_at_{horizon}s_deg'] == pytest.approx(math.degrees(0.1))
    with pytest.raises(EvaluationError, match='lacks'):
        metrics.navsim_l2_heading_errors(pred, {'tok_a': gt['tok_a']})


# ------------------------------------------------------------------------------------------------
# Summary
# ------------------------------------------------------------------------------------------------

def test_summarise_ignores_nan_and_counts():
    rows = [
        {'scene': 'scene-0103', 'abs_rel': 0.1, 'auc_30': math.nan, 'ok': True},
        {'scene': 'scene-0916', 'abs_rel': 0.3, 'auc_30': 0.5, 'ok': np.bool_(False)},
        {'abs_rel': None, 'auc_30': np.float32(0.7)},
    ]
    summary = metrics.summarise(rows)
    assert summary['n_rows'] == 3
    assert summary['mean'] == {'abs_rel': pytest.approx(0.2), 'auc_30': pytest.approx(0.6),
                               'ok': 0.5}
    assert summary['count'] == {'abs_rel': 2, 'auc_30': 2, 'ok': 2}
    only_nan = metrics.summarise([{'x': math.nan}])
    assert math.isnan(only_nan['mean']['x']) and only_nan['count']['x'] == 0
    assert metrics.summarise([]) == {'mean': {}, 'count': {}, 'n_rows': 0}


def test_summarise_rejects():
    with pytest.raises(EvaluationError, match=r"rows\[0\]\['x'\]"):
        metrics.summarise([{'x': [1.0, 2.0]}])
    with pytest.raises(EvaluationError, match=r'rows\[1\]'):
        metrics.summarise([{}, 3.0])
