# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Metrics of the DVGT-2 paper in numpy/scipy (no ROS; the pose chaining is the model's own).

Tracks (see ``shared/docs/datasets.md`` §1.5, §2.5, §3 and ``dvgt2_architecture.md`` §8):

* **Ray depth** -- Abs Rel and δ < 1.25 between a predicted and a ground-truth depth map; LiDAR
  points projected into a camera give the sparse ground truth (z-buffered); the prediction's ray
  depth is the Euclidean norm of its per-pixel point (DVGT's convention).
* **Point clouds** -- accuracy / completeness (mean nearest-neighbour distances), and the official
  accumulation of per-frame local point maps into the first frame's ego frame.
* **Ego pose** -- pairwise relative rotation error and (sign-folded) translation-angle error over
  all pairs ``i < j`` of a clip, and VGGT's AUC@30.
* **Planning** (nuScenes open loop) -- L2 in both published conventions and the ego-box collision
  rate.
* **NAVSIM** -- DVGT's ``trajectory.json`` export/import and the open-loop L2 / heading-error
  proxy.
* :func:`summarise` averages per-scene metric dicts.

Units: every function works in the units of its inputs unless stated; planning and collision
functions expect **metres** (the model's outputs are in model units of 10 m: divide them by 0.1
first). Angles are returned in **degrees** where the key or the docstring says ``deg``; NAVSIM
headings are radians. Bad inputs raise :class:`~dvgt2_ros.evaluation.errors.EvaluationError` naming
the offending value; an input that is well formed but leaves nothing to score gives ``nan`` metrics
with a zero count, so that one empty scene does not stop a whole evaluation.
"""

import json
import math
import numbers
from pathlib import Path

from dvgt2_ros.evaluation.errors import EvaluationError
from dvgt2_ros.model.postprocess import accumulate_poses
import numpy as np
from scipy.spatial import cKDTree
import torch

# Ego footprint of the ST-P3 / UniAD / OmniDrive collision check (nuScenes Renault Zoe).
EGO_LENGTH_M = 4.084
"""Ego box length along its heading, metres."""
EGO_WIDTH_M = 1.85
"""Ego box width, metres."""
EGO_CENTRE_OFFSET_M = 1.485793
"""Distance of the ego box centre ahead of the rear axle (the ego origin), metres.

OmniDrive's script works in the ego (rear-axle) frame and shifts UniAD's 0.5 m lidar-frame offset
by the 0.985793 m between LIDAR_TOP and the rear axle: 0.5 + 0.985793 = 1.485793 m (``≈ 1.49 m``).
"""
PLANNING_STEP_HZ = 2.0
"""Rate of the future waypoints of both planning tracks (nuScenes key frames, NAVSIM poses), Hz."""
NAVSIM_NUM_POSES = 8
"""Number of future poses of a NAVSIM trajectory (0.5 s ... 4.0 s)."""
POSE_AUC_THRESHOLD_DEG = 30
"""Default threshold of the pose AUC, degrees (the paper's AUC@30)."""

_MIN_STEP_FOR_HEADING_M = 1e-3
_TINY_NORM = 1e-12


# ----------------------------------------------------------------------------------------------
# Input helpers
# ----------------------------------------------------------------------------------------------

def _array(value, name, ndim=None, last=None):
    """Return ``value`` as a float64 array after checking its rank and last dimension."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise EvaluationError(
            f'{name} must be numeric, got {type(value).__name__!r}: {exc}') from None
    if ndim is not None:
        allowed = (ndim,) if isinstance(ndim, int) else tuple(ndim)
        if array.ndim not in allowed:
            raise EvaluationError(
                f'{name} must have {" or ".join(str(n) for n in allowed)} dimensions, '
                f'got shape {array.shape!r}')
    if last is not None and (array.ndim == 0 or array.shape[-1] != last):
        raise EvaluationError(f'{name} must have last dimension {last}, got shape {array.shape!r}')
    return array


def _finite(array, name):
    """Raise when ``array`` holds NaN or infinity."""
    if not np.all(np.isfinite(array)):
        raise EvaluationError(f'{name} must be finite, got {int(np.sum(~np.isfinite(array)))} '
                              f'non-finite values in shape {array.shape!r}')
    return array


def _positive(value, name):
    """Return ``value`` as a float after checking it is a finite positive number."""
    if (not isinstance(value, numbers.Real) or isinstance(value, bool) or not math.isfinite(value)
            or value <= 0):
        raise EvaluationError(f'{name} must be a positive number, got {value!r}')
    return float(value)


def _poses(value, name):
    """Return poses ``[T, 4, 4]`` (a ``[T, 3, 4]`` input gets the row ``[0, 0, 0, 1]``)."""
    poses = _finite(_array(value, name, ndim=3), name)
    if poses.shape[1:] == (3, 4):
        bottom = np.broadcast_to(np.array([0.0, 0.0, 0.0, 1.0]), (poses.shape[0], 1, 4))
        poses = np.concatenate([poses, bottom], axis=1)
    if poses.shape[1:] != (4, 4):
        raise EvaluationError(
            f'{name} must have shape [T, 4, 4] or [T, 3, 4], got {poses.shape!r}')
    return poses


# ----------------------------------------------------------------------------------------------
# Depth
# ----------------------------------------------------------------------------------------------

def transform_points(points, transform):
    """Apply a rigid (or any affine) 4x4 transform to 3-D points.

    Args:
        points: ``[..., 3]`` points in the source frame.
        transform: ``[4, 4]`` matrix ``T_{target<-source}``.

    Returns:
        ``[..., 3]`` float64 points ``R p + t`` in the target frame.

    Raises:
        EvaluationError: ``points`` is not numeric with last dimension 3, or ``transform`` is not a
            finite ``[4, 4]`` matrix.
    """
    points = _array(points, 'points', last=3)
    transform = _finite(_array(transform, 'transform', ndim=2), 'transform')
    if transform.shape != (4, 4):
        raise EvaluationError(f'transform must have shape [4, 4], got {transform.shape!r}')
    return points @ transform[:3, :3].T + transform[:3, 3]


def lidar_points_to_camera(points_lidar, T_cam_lidar):
    """Take LiDAR points from the LiDAR frame into a camera's OpenCV optical frame.

    Args:
        points_lidar: ``[N, C]`` with ``C >= 3``; columns 0..2 are x, y, z in the LiDAR frame
            (metres), further columns (intensity, ring, ...) are dropped, so a raw nuScenes
            ``.pcd.bin`` array ``[N, 5]`` can be passed as is.
        T_cam_lidar: ``[4, 4]`` transform ``T_{cam<-lidar}``; for nuScenes key frames this is
            ``inv(T_ego_cam) @ inv(T_world_ego_cam) @ T_world_ego_lidar @ T_ego_lidar``.

    Returns:
        ``[N, 3]`` points in the camera frame (x right, y down, z forward), metres.

    Raises:
        EvaluationError: ``points_lidar`` is not a numeric ``[N, >=3]`` array, or ``T_cam_lidar``
            is not a finite ``[4, 4]`` matrix.
    """
    points_lidar = _array(points_lidar, 'points_lidar', ndim=2)
    if points_lidar.shape[1] < 3:
        raise EvaluationError(f'points_lidar must have shape [N, >=3], got {points_lidar.shape!r}')
    return transform_points(points_lidar[:, :3], T_cam_lidar)


def project_points_to_depth(points_cam, K, height, width, min_depth=0.1, depth_type='z'):
    """Project camera-frame points to a sparse depth map with a z-buffer.

    Pixel convention (OpenCV): pixel ``(row, col)`` is centred on the integer coordinates
    ``(v, u) = (row, col)`` and covers ``[col - 0.5, col + 0.5)``, i.e. ``col = floor(u + 0.5)``.
    When several points fall into one pixel the nearest one wins (smallest value of
    ``depth_type``).
    Points with ``z <= min_depth`` (behind or too close to the camera), non-finite points and
    points outside the image are ignored.

    Args:
        points_cam: ``[N, 3]`` points in the OpenCV optical frame (x right, y down, z forward).
        K: ``[3, 3]`` pinhole intrinsics of the image, last row ``[0, 0, 1]``.
        height: image height H in pixels.
        width: image width W in pixels.
        min_depth: smallest z kept, same unit as the points (0.1 m by default).
        depth_type: ``'z'`` stores the z-depth (what LiDAR-projected depth maps hold), ``'ray'``
            the Euclidean distance to the camera centre (DVGT's ray depth).

    Returns:
        ``[H, W]`` float64 depth map, NaN where no point projects.

    Raises:
        EvaluationError: ``points_cam`` is not a numeric ``[N, 3]`` array, ``K`` is not a finite
            ``[3, 3]`` matrix with last row ``[0, 0, 1]``, ``height`` or ``width`` is not a
            positive integer, or ``depth_type`` is neither ``'z'`` nor ``'ray'``.
    """
    points_cam = _array(points_cam, 'points_cam', ndim=2, last=3)
    K = _finite(_array(K, 'K', ndim=2), 'K')
    if K.shape != (3, 3) or not np.allclose(K[2], [0.0, 0.0, 1.0]):
        raise EvaluationError(f'K must be [3, 3] with last row [0, 0, 1], got {K.tolist()!r}')
    for name, value in (('height', height), ('width', width)):
        if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value <= 0:
            raise EvaluationError(f'{name} must be a positive integer, got {value!r}')
    if depth_type not in ('z', 'ray'):
        raise EvaluationError(f"depth_type must be 'z' or 'ray', got {depth_type!r}")
    min_depth = float(min_depth)
    keep = np.all(np.isfinite(points_cam), axis=1) & (points_cam[:, 2] > min_depth)
    points = points_cam[keep]
    uvw = points @ K.T
    col = np.floor(uvw[:, 0] / uvw[:, 2] + 0.5)
    row = np.floor(uvw[:, 1] / uvw[:, 2] + 0.5)
    inside = (col >= 0) & (col < width) & (row >= 0) & (row < height)
    points, col, row = points[inside], col[inside].astype(np.int64), row[inside].astype(np.int64)
    values = points[:, 2] if depth_type == 'z' else np.linalg.norm(points, axis=1)
    depth = np.full(int(height) * int(width), np.inf)
    np.minimum.at(depth, row * int(width) + col, values)
    depth[np.isinf(depth)] = np.nan
    return depth.reshape(int(height), int(width))


def ray_depth_from_points(points):
    """Return DVGT's ray depth: the Euclidean norm of each point of a point map.

    Args:
        points: ``[..., 3]`` points in the camera (or ego) frame whose origin is the ray origin,
            e.g. ``[H, W, 3]``; NaN points give NaN.

    Returns:
        ``[...]`` ray depth, same unit as the points.

    Raises:
        EvaluationError: ``points`` is not numeric with last dimension 3.
    """
    return np.linalg.norm(_array(points, 'points', last=3), axis=-1)


def z_depth_from_points(points):
    """Return the z-depth (third coordinate) of camera-frame points.

    Args:
        points: ``[..., 3]`` points in the OpenCV optical frame (z forward), e.g. ``[H, W, 3]``.

    Returns:
        ``[...]`` z-depth, same unit as the points.

    Raises:
        EvaluationError: ``points`` is not numeric with last dimension 3.
    """
    return _array(points, 'points', last=3)[..., 2].copy()


def depth_valid_mask(pred, gt, valid=None, min_depth=1e-3, max_depth=80.0):
    """Return the pixels scored by :func:`depth_metrics`.

    A pixel is valid when the ground truth is finite with ``min_depth < gt < max_depth``, the
    prediction is finite, and ``valid`` (if given) is true there.

    Args:
        pred: ``[H, W]`` or ``[N]`` predicted depth.
        gt: ground-truth depth, same shape as ``pred``; NaN or 0 where unknown.
        valid: optional boolean mask, same shape.
        min_depth: exclusive lower bound on ``gt`` (same unit as the depths).
        max_depth: exclusive upper bound on ``gt`` (80 m by default).

    Returns:
        Boolean array, same shape as ``pred``.

    Raises:
        EvaluationError: ``pred`` and ``gt`` are not numeric 1-D or 2-D arrays of the same shape,
            ``0 <= min_depth < max_depth`` does not hold, or ``valid`` is not a boolean array of
            that shape.
    """
    pred = _array(pred, 'pred', ndim=(1, 2))
    gt = _array(gt, 'gt', ndim=(1, 2))
    if pred.shape != gt.shape:
        raise EvaluationError(f'pred and gt must have the same shape, got {pred.shape!r} and '
                              f'{gt.shape!r}')
    min_depth, max_depth = float(min_depth), float(max_depth)
    if not 0.0 <= min_depth < max_depth:
        raise EvaluationError(f'need 0 <= min_depth < max_depth, got {min_depth!r}, {max_depth!r}')
    with np.errstate(invalid='ignore'):
        mask = np.isfinite(gt) & np.isfinite(pred) & (gt > min_depth) & (gt < max_depth)
    if valid is not None:
        valid = np.asarray(valid)
        if valid.shape != pred.shape or valid.dtype != np.bool_:
            raise EvaluationError(f'valid must be a boolean array of shape {pred.shape!r}, got '
                                  f'{valid.dtype} {valid.shape!r}')
        mask &= valid
    return mask


def depth_metrics(pred, gt, valid=None, min_depth=1e-3, max_depth=80.0, align=None,
                  clip_pred=True):
    """Compute Abs Rel and δ < 1.25 between a predicted and a ground-truth depth map.

    Steps: select the pixels of :func:`depth_valid_mask`; with ``align='median'`` multiply the
    prediction by ``median(gt) / median(pred)`` over those pixels (scale-only alignment); with
    ``clip_pred`` clip the prediction to ``[min_depth, max_depth]`` (Monodepth convention, keeps
    the ratios defined); then ``abs_rel = mean(|pred - gt| / gt)`` and
    ``delta_1_25 = mean(max(pred / gt, gt / pred) < 1.25)``.

    Args:
        pred: ``[H, W]`` or ``[N]`` predicted depth (ray depth for DVGT's track).
        gt: ground-truth depth, same shape, same kind and unit; NaN or 0 where unknown.
        valid: optional boolean mask, same shape (e.g. ``use_lidar_proj_depth`` views).
        min_depth: exclusive lower bound on ``gt``.
        max_depth: exclusive upper bound on ``gt`` (80 m by default).
        align: ``None`` (the prediction is metric) or ``'median'``.
        clip_pred: clip the (aligned) prediction to ``[min_depth, max_depth]``.

    Returns:
        Dict with ``abs_rel`` (float), ``delta_1_25`` (fraction in [0, 1]), ``n_valid`` (int,
        pixels scored) and ``scale`` (the median scale applied, 1.0 without alignment). With no
        valid pixel the metrics are NaN and ``n_valid`` is 0.

    Raises:
        EvaluationError: an input rejected by :func:`depth_valid_mask`, ``align`` is neither None
            nor ``'median'``, the median prediction is not positive with ``align='median'``, or a
            valid pixel has a non-positive prediction without ``clip_pred``.
    """
    if align not in (None, 'median'):
        raise EvaluationError(f"align must be None or 'median', got {align!r}")
    mask = depth_valid_mask(pred, gt, valid=valid, min_depth=min_depth, max_depth=max_depth)
    p = np.asarray(pred, dtype=np.float64)[mask]
    g = np.asarray(gt, dtype=np.float64)[mask]
    if p.size == 0:
        return {'abs_rel': math.nan, 'delta_1_25': math.nan, 'n_valid': 0, 'scale': math.nan}
    scale = 1.0
    if align == 'median':
        median_pred = float(np.median(p))
        if median_pred <= 0.0:
            raise EvaluationError(f'median alignment needs a positive median prediction, got '
                                  f'{median_pred!r}')
        scale = float(np.median(g)) / median_pred
        p = p * scale
    if clip_pred:
        p = np.clip(p, float(min_depth), float(max_depth))
    elif np.any(p <= 0.0):
        raise EvaluationError(f'pred must be positive on valid pixels without clip_pred, got '
                              f'min {float(p.min())!r}')
    ratio = np.maximum(p / g, g / p)
    return {
        'abs_rel': float(np.mean(np.abs(p - g) / g)),
        'delta_1_25': float(np.mean(ratio < 1.25)),
        'n_valid': int(p.size),
        'scale': scale,
    }


# ----------------------------------------------------------------------------------------------
# Point clouds
# ----------------------------------------------------------------------------------------------

def _subsample(points, max_points, rng):
    """Return at most ``max_points`` rows of ``points``, drawn without replacement, in order."""
    if max_points is None or points.shape[0] <= max_points:
        return points
    return points[np.sort(rng.choice(points.shape[0], size=max_points, replace=False))]


def accuracy_completeness(pred, gt, max_points=None, seed=0, workers=1):
    """Compute accuracy and completeness between a predicted and a ground-truth point cloud.

    ``accuracy`` = mean over predicted points of the distance to the nearest ground-truth point;
    ``completeness`` = mean over ground-truth points of the distance to the nearest predicted point
    (both with scipy's ``cKDTree``, Euclidean). Rows with a non-finite coordinate are dropped
    first. With ``max_points`` each cloud is then reduced independently to at most that many points
    by a draw without replacement from ``numpy.random.default_rng(seed)`` (deterministic for a
    given seed and size).

    Args:
        pred: ``[N, 3]`` predicted points (e.g. valid pixels of the point maps of a clip, in the
            first frame's ego frame).
        gt: ``[M, 3]`` ground-truth points, same frame and unit.
        max_points: optional positive int, the most points kept per cloud.
        seed: seed of the subsampling generator.
        workers: parallel workers of the KD-tree queries (-1 = all cores).

    Returns:
        Dict with ``accuracy``, ``accuracy_median``, ``completeness``,
        ``completeness_median``, ``overall`` (= (accuracy + completeness) / 2, the symmetric
        Chamfer distance), all in the unit of the points, and the counts ``n_pred``, ``n_gt``
        actually used. If either cloud is empty after filtering the distances are NaN.

    Raises:
        EvaluationError: ``pred`` or ``gt`` is not a numeric ``[N, 3]`` array, or ``max_points`` is
            neither None nor a positive integer.
    """
    pred = _array(pred, 'pred', ndim=2, last=3)
    gt = _array(gt, 'gt', ndim=2, last=3)
    if max_points is not None and (not isinstance(max_points, numbers.Integral)
                                   or isinstance(max_points, bool) or max_points <= 0):
        raise EvaluationError(f'max_points must be None or a positive integer, got {max_points!r}')
    rng = np.random.default_rng(seed)
    pred = _subsample(pred[np.all(np.isfinite(pred), axis=1)], max_points, rng)
    gt = _subsample(gt[np.all(np.isfinite(gt), axis=1)], max_points, rng)
    result = {'n_pred': int(pred.shape[0]), 'n_gt': int(gt.shape[0])}
    if pred.shape[0] == 0 or gt.shape[0] == 0:
        result.update(accuracy=math.nan, accuracy_median=math.nan, completeness=math.nan,
                      completeness_median=math.nan, overall=math.nan)
        return result
    to_gt, _ = cKDTree(gt).query(pred, k=1, workers=workers)
    to_pred, _ = cKDTree(pred).query(gt, k=1, workers=workers)
    result.update(
        accuracy=float(np.mean(to_gt)), accuracy_median=float(np.median(to_gt)),
        completeness=float(np.mean(to_pred)), completeness_median=float(np.median(to_pred)))
    result['overall'] = 0.5 * (result['accuracy'] + result['completeness'])
    return result


def accumulate_poses_to_first_frame(rel_poses):
    """Chain relative ego poses into poses relative to the first frame (official DVGT rule).

    ``T_{0<-0} = I`` and ``T_{0<-t} = T_{0<-t-1} @ inv(T_{t<-t-1})``; the relative pose predicted
    for frame 0 is ignored. ``inv`` is the general matrix inverse, as in the official code.

    Args:
        rel_poses: ``[T, 4, 4]`` relative poses ``T_{t<-t-1}`` (map frame t-1 coordinates into
            frame t), any translation unit.

    Returns:
        ``[T, 4, 4]`` float64 poses ``T_{0<-t}`` (map frame t coordinates into frame 0).

    Raises:
        EvaluationError: ``rel_poses`` is not a finite ``[T, 4, 4]`` (or ``[T, 3, 4]``) array with
            ``T >= 1``, or one of its poses is singular.
    """
    rel = _poses(rel_poses, 'rel_poses')
    if rel.shape[0] == 0:
        raise EvaluationError('rel_poses must hold at least one frame, got shape (0, 4, 4)')
    try:
        return accumulate_poses(torch.from_numpy(rel)).numpy()   # the model's own rule
    except torch.linalg.LinAlgError:
        t = next(t for t in range(1, rel.shape[0]) if np.linalg.matrix_rank(rel[t]) < 4)
        raise EvaluationError(f'rel_poses[{t}] is singular: {rel[t].tolist()!r}') from None


def accumulate_to_first_frame(rel_poses, local_points):
    """Express per-frame local point maps in the first frame's ego frame (official DVGT rule).

    Poses as in :func:`accumulate_poses_to_first_frame`; then for every frame t
    ``points_in_first = R_{0<-t} p + t_{0<-t}``. NaN points stay NaN.

    Args:
        rel_poses: ``[T, 4, 4]`` relative poses ``T_{t<-t-1}``.
        local_points: ``[T, ..., 3]`` points in the ego frame of their own frame t, e.g.
            ``[T, V, H, W, 3]``, same unit as the translations (model units of 10 m or metres).

    Returns:
        Tuple ``(poses_to_first [T, 4, 4], points [T, ..., 3])``, both float64.

    Raises:
        EvaluationError: bad ``rel_poses`` (see :func:`accumulate_poses_to_first_frame`), or
            ``local_points`` is not a numeric ``[T, ..., 3]`` array with the same T.
    """
    poses = accumulate_poses_to_first_frame(rel_poses)
    points = _array(local_points, 'local_points', last=3)
    if points.ndim < 2 or points.shape[0] != poses.shape[0]:
        raise EvaluationError(f'local_points must have shape [T, ..., 3] with '
                              f'T = {poses.shape[0]}, got {points.shape!r}')
    flat = points.reshape(points.shape[0], -1, 3)
    moved = flat @ np.transpose(poses[:, :3, :3], (0, 2, 1)) + poses[:, None, :3, 3]
    return poses, moved.reshape(points.shape)


# ----------------------------------------------------------------------------------------------
# Ego pose
# ----------------------------------------------------------------------------------------------

def rotation_angle_deg(rot_a, rot_b):
    """Return the geodesic angle between rotations: the angle of ``R_a^T R_b`` in degrees.

    ``angle = arccos(clip((trace(R_a^T R_b) - 1) / 2, -1, 1))``; the clipping keeps round-off from
    producing NaN.

    Args:
        rot_a: ``[..., 3, 3]`` rotation matrices (e.g. ground truth).
        rot_b: ``[..., 3, 3]`` rotation matrices (e.g. prediction), broadcastable with
            ``rot_a``.

    Returns:
        ``[...]`` angles in degrees, in [0, 180].

    Raises:
        EvaluationError: ``rot_a`` or ``rot_b`` is not a numeric ``[..., 3, 3]`` array.
    """
    rot_a = _array(rot_a, 'rot_a')
    rot_b = _array(rot_b, 'rot_b')
    if rot_a.shape[-2:] != (3, 3) or rot_b.shape[-2:] != (3, 3):
        raise EvaluationError(f'rotations must have shape [..., 3, 3], got {rot_a.shape!r} and '
                              f'{rot_b.shape!r}')
    trace = np.einsum('...ij,...ij->...', rot_a, rot_b)  # trace(R_a^T R_b)
    return np.degrees(np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0)))


def translation_angle_deg(t_a, t_b, fold_sign=True):
    """Return the angle between translation directions in degrees.

    ``cos = <t_a, t_b> / (|t_a| |t_b|)``; with ``fold_sign`` (the VGGT/DVGT evaluation's scale and
    sign ambiguity) the error is ``arccos(|cos|)`` in [0, 90], otherwise ``arccos(cos)`` in
    [0, 180]. A zero vector (norm below 1e-12) has no direction: its cosine is taken as 0, i.e. 90°
    (the same limit as VGGT's epsilon-normalised formula).

    Args:
        t_a: ``[..., 3]`` translations (e.g. ground truth).
        t_b: ``[..., 3]`` translations (e.g. prediction), same shape.
        fold_sign: fold the sign ambiguity.

    Returns:
        ``[...]`` angles in degrees.

    Raises:
        EvaluationError: ``t_a`` or ``t_b`` is not numeric with last dimension 3.
    """
    t_a = _array(t_a, 't_a', last=3)
    t_b = _array(t_b, 't_b', last=3)
    norm = np.linalg.norm(t_a, axis=-1) * np.linalg.norm(t_b, axis=-1)
    dot = np.sum(t_a * t_b, axis=-1)
    cos = np.where(norm > _TINY_NORM, dot / np.maximum(norm, _TINY_NORM), 0.0)
    if fold_sign:
        cos = np.abs(cos)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def relative_pose_errors(pred_poses, gt_poses, min_translation=1e-3, degenerate='worst'):
    """Compute pairwise relative-pose errors over all pairs ``i < j`` of a clip.

    Poses are body-to-reference matrices (``T_{0<-t}`` ego-to-first, or ego/camera-to-world); pass
    ``inv(E)`` for world-to-camera extrinsics ``E``. For each pair the relative pose is
    ``T_ij = inv(T_i) @ T_j`` (frame j in frame i, independent of the reference frame), for the
    prediction and the ground truth alike. Rotation error = :func:`rotation_angle_deg` of
    ``R_gt^T R_pred``; translation error = :func:`translation_angle_deg` between the two relative
    translations, sign-folded to [0, 90].

    Pairs whose ground-truth relative translation is shorter than ``min_translation`` (the ego did
    not move between them) have no reliable direction. ``degenerate='worst'`` scores their
    translation error as 90° (what VGGT's formula gives for a zero translation); ``'exclude'``
    drops those pairs from every returned array (they are only counted in ``n_degenerate``).

    Args:
        pred_poses: ``[T, 4, 4]`` (or ``[T, 3, 4]``) predicted poses.
        gt_poses: ground-truth poses, same shape and translation unit.
        min_translation: near-zero threshold on the GT relative translation, in the poses' unit
            (1e-3: 1 mm in metres, 1 cm in model units).
        degenerate: ``'worst'`` or ``'exclude'``.

    Returns:
        Dict with ``rot_err_deg`` ``[P]``, ``trans_err_deg`` ``[P]``, ``pairs`` ``[P, 2]``
        (int, i < j, row-major order), ``degenerate`` ``[P]`` (bool, GT translation below the
        threshold) and ``n_degenerate`` (int, over all pairs before any exclusion).

    Raises:
        EvaluationError: the poses are not finite ``[T, 4, 4]`` (or ``[T, 3, 4]``) arrays of the
            same shape, ``degenerate`` is neither ``'worst'`` nor ``'exclude'``, or a pose matrix
            is singular.
    """
    pred = _poses(pred_poses, 'pred_poses')
    gt = _poses(gt_poses, 'gt_poses')
    if pred.shape != gt.shape:
        raise EvaluationError(f'pred_poses and gt_poses must have the same shape, got '
                              f'{pred.shape!r} and {gt.shape!r}')
    if degenerate not in ('worst', 'exclude'):
        raise EvaluationError(f"degenerate must be 'worst' or 'exclude', got {degenerate!r}")
    min_translation = float(min_translation)
    i, j = np.triu_indices(pred.shape[0], k=1)
    try:
        rel_pred = np.linalg.inv(pred[i]) @ pred[j]
        rel_gt = np.linalg.inv(gt[i]) @ gt[j]
    except np.linalg.LinAlgError:
        raise EvaluationError('a pose matrix is singular') from None
    rot_err = rotation_angle_deg(rel_gt[:, :3, :3], rel_pred[:, :3, :3])
    trans_err = translation_angle_deg(rel_gt[:, :3, 3], rel_pred[:, :3, 3])
    is_degenerate = np.linalg.norm(rel_gt[:, :3, 3], axis=1) < min_translation
    trans_err = np.where(is_degenerate, 90.0, trans_err)
    keep = ~is_degenerate if degenerate == 'exclude' else np.ones_like(is_degenerate)
    return {
        'rot_err_deg': rot_err[keep],
        'trans_err_deg': trans_err[keep],
        'pairs': np.stack([i, j], axis=1)[keep],
        'degenerate': is_degenerate[keep],
        'n_degenerate': int(np.sum(is_degenerate)),
    }


def pose_auc(rot_err_deg, trans_err_deg, threshold=POSE_AUC_THRESHOLD_DEG):
    """Return the pose AUC at an integer threshold, computed as VGGT's ``calculate_auc_np``.

    Per pair ``e = max(rot_err, trans_err)``; histogram of ``e`` over the integer bins
    ``np.arange(threshold + 1)`` (bins ``[k, k+1)``, the last one closed, so ``e == threshold``
    counts and larger errors do not), divided by the number of pairs; the AUC is the mean of the
    cumulative sum of that histogram, a number in [0, 1].

    Args:
        rot_err_deg: ``[P]`` rotation errors, degrees.
        trans_err_deg: ``[P]`` translation-angle errors, degrees.
        threshold: positive integer, degrees (30 for AUC@30).

    Returns:
        The AUC (float).

    Raises:
        EvaluationError: the errors are not finite 1-D arrays of the same non-empty shape, or
            ``threshold`` is not a positive integer.
    """
    rot = _finite(_array(rot_err_deg, 'rot_err_deg', ndim=1), 'rot_err_deg')
    trans = _finite(_array(trans_err_deg, 'trans_err_deg', ndim=1), 'trans_err_deg')
    if rot.shape != trans.shape or rot.size == 0:
        raise EvaluationError(f'rot_err_deg and trans_err_deg must have the same non-empty shape, '
                              f'got {rot.shape!r} and {trans.shape!r}')
    if (not isinstance(threshold, numbers.Integral) or isinstance(threshold, bool)
            or threshold <= 0):
        raise EvaluationError(f'threshold must be a positive integer, got {threshold!r}')
    worst = np.maximum(rot, trans)
    histogram, _ = np.histogram(worst, bins=np.arange(int(threshold) + 1))
    return float(np.mean(np.cumsum(histogram / float(worst.size))))


def pose_metrics(pred_poses, gt_poses, thresholds=(POSE_AUC_THRESHOLD_DEG,), min_translation=1e-3,
                 degenerate='worst'):
    """Compute the ego-pose track of one clip: AUC at each threshold plus mean/median errors.

    Args:
        pred_poses: ``[T, 4, 4]`` predicted poses (see :func:`relative_pose_errors`).
        gt_poses: ground-truth poses, same shape.
        thresholds: integer AUC thresholds in degrees, e.g. ``(3, 5, 15, 30)``.
        min_translation: see :func:`relative_pose_errors`.
        degenerate: see :func:`relative_pose_errors`.

    Returns:
        Dict with ``auc_{N}`` for each threshold, ``rot_err_mean_deg``,
        ``rot_err_median_deg``, ``trans_err_mean_deg``, ``trans_err_median_deg``, ``n_pairs``
        (pairs scored) and ``n_degenerate``. With no pair to score (T < 2, or all excluded) the
        metrics are NaN.

    Raises:
        EvaluationError: a threshold is not a positive integer, or an input rejected by
            :func:`relative_pose_errors`.
    """
    for threshold in thresholds:
        if (not isinstance(threshold, numbers.Integral) or isinstance(threshold, bool)
                or threshold <= 0):
            raise EvaluationError(f'thresholds must be positive integers, got {threshold!r}')
    errors = relative_pose_errors(pred_poses, gt_poses, min_translation=min_translation,
                                  degenerate=degenerate)
    rot, trans = errors['rot_err_deg'], errors['trans_err_deg']
    scored = rot.size > 0
    result = {}
    for threshold in thresholds:
        result[f'auc_{threshold}'] = pose_auc(rot, trans, threshold) if scored else math.nan
    for name, values in (('rot', rot), ('trans', trans)):
        result[f'{name}_err_mean_deg'] = float(np.mean(values)) if scored else math.nan
        result[f'{name}_err_median_deg'] = float(np.median(values)) if scored else math.nan
    result['n_pairs'] = int(rot.size)
    result['n_degenerate'] = errors['n_degenerate']
    return result


# ----------------------------------------------------------------------------------------------
# Planning: L2 and collision
# ----------------------------------------------------------------------------------------------

def _horizon_label(horizon):
    """Return the key fragment of a horizon in seconds: 1 -> '1', 1.5 -> '1.5'."""
    return f'{float(horizon):g}'


def _horizon_steps(horizons, step_hz, num_steps):
    """Return ``[(label, k)]``: the number of waypoints ``k`` covering each horizon in seconds."""
    step_hz = _positive(step_hz, 'step_hz')
    if len(horizons) == 0:
        raise EvaluationError('horizons must not be empty')
    steps = []
    for horizon in horizons:
        horizon = _positive(horizon, 'horizon')
        k = horizon * step_hz
        if abs(k - round(k)) > 1e-9 or round(k) < 1:
            raise EvaluationError(f'horizon {horizon!r} s is not a whole number of steps at '
                                  f'{step_hz!r} Hz')
        if round(k) > num_steps:
            raise EvaluationError(f'horizon {horizon!r} s needs {round(k)} steps at '
                                  f'{step_hz!r} Hz, the trajectories have {num_steps}')
        steps.append((_horizon_label(horizon), int(round(k))))
    return steps


def _trajectories(pred, gt, mask):
    """Return ``(pred [B, S, 2], gt [B, S, 2] or None, sample_valid [B], single)``, validated.

    A sample is valid when all S steps are valid in ``mask``; values of valid samples must be
    finite.

    Args:
        pred: ``[S, 2]`` or ``[B, S, 2]`` predicted (x, y) waypoints.
        gt: ground-truth waypoints of the same shape, or None.
        mask: optional boolean ``[S]`` or ``[B, S]`` validity of the steps.

    Returns:
        Tuple ``(pred, gt, sample_valid, single)``: the trajectories as ``[B, S, 2]`` float64
        (``gt`` None if not given), the boolean ``[B]`` validity of each sample, and whether the
        input was a single ``[S, 2]`` trajectory (then B = 1).

    Raises:
        EvaluationError: the shapes, ``mask`` or the values of valid samples are bad (see
            :func:`l2_errors`).
    """
    pred = _array(pred, 'pred', ndim=(2, 3), last=2)
    single = pred.ndim == 2
    if single:
        pred = pred[None]
    if gt is not None:
        gt = _array(gt, 'gt', ndim=(2, 3), last=2)
        if single:
            gt = gt[None]
        if gt.shape != pred.shape:
            raise EvaluationError(
                f'gt must have the shape of pred {pred.shape!r}, got {gt.shape!r}')
    if pred.shape[1] == 0:
        raise EvaluationError(f'pred must hold at least one step, got shape {pred.shape!r}')
    if mask is None:
        sample_valid = np.ones(pred.shape[0], dtype=bool)
    else:
        mask = np.asarray(mask)
        if single:
            mask = mask[None]
        if mask.shape != pred.shape[:2] or mask.dtype != np.bool_:
            raise EvaluationError(f'mask must be a boolean array of shape {pred.shape[:-1]!r} '
                                  f'([S] or [B, S]), got {mask.dtype} {mask.shape!r}')
        sample_valid = np.all(mask, axis=1)
    for name, array in (('pred', pred), ('gt', gt)):
        if array is not None:
            _finite(array[sample_valid], f'{name} (samples with a fully valid future)')
    return pred, gt, sample_valid, single


def l2_errors(pred, gt, mask=None, step_hz=PLANNING_STEP_HZ, horizons=(1, 2, 3)):
    """Compute the open-loop L2 displacement error in both published conventions.

    Per step ``d_s = ||pred_s - gt_s||_2`` (metres); for a horizon of N seconds covering
    ``k = N * step_hz`` waypoints:

    * ``l2_avg_{N}s`` = mean of ``d_1 .. d_k`` (ST-P3 / OmniDrive ``l2_Ns``; DVGT's nuScenes
      table),
    * ``l2_at_{N}s`` = ``d_k``, the error at exactly N s (UniAD ``l2_Ns_single``),

    each averaged over the scored samples. ``l2_avg_mean`` and ``l2_at_mean`` are the means over
    the horizons (a table's "Avg." column). Samples whose future is not fully valid (any False in
    their ``mask`` row, all S steps) are excluded from every horizon, as in the VAD/OmniDrive
    scripts.

    Args:
        pred: ``[S, 2]`` or ``[B, S, 2]`` predicted (x, y) waypoints, metres, FLU ego frame at
            time 0; waypoint s is at ``(s + 1) / step_hz`` seconds.
        gt: ground-truth waypoints, same shape and frame.
        mask: optional boolean ``[S]`` or ``[B, S]`` validity of the ground-truth steps.
        step_hz: waypoint rate (2 Hz for nuScenes and NAVSIM).
        horizons: horizons in seconds, each a whole number of steps.

    Returns:
        Dict of floats (NaN when no sample is scored) plus ``n_valid`` and ``n_excluded``
        (ints).

    Raises:
        EvaluationError: ``pred`` and ``gt`` are not numeric ``[S, 2]`` or ``[B, S, 2]`` arrays of
            the same shape with ``S >= 1``, ``mask`` is not a boolean array of shape ``[S]`` or
            ``[B, S]``, a sample with a fully valid future holds a non-finite value, ``step_hz`` is
            not a positive number, or ``horizons`` is empty or holds a horizon that is not
            positive, not a whole number of steps or longer than the trajectories.
    """
    pred, gt, sample_valid, _ = _trajectories(pred, gt, mask)
    steps = _horizon_steps(horizons, step_hz, pred.shape[1])
    dist = np.linalg.norm(pred[sample_valid] - gt[sample_valid], axis=-1)  # [B', S]
    result = {}
    for label, k in steps:
        scored = dist.shape[0] > 0
        result[f'l2_avg_{label}s'] = float(np.mean(dist[:, :k])) if scored else math.nan
        result[f'l2_at_{label}s'] = float(np.mean(dist[:, k - 1])) if scored else math.nan
    result['l2_avg_mean'] = float(np.mean([result[f'l2_avg_{label}s'] for label, _ in steps]))
    result['l2_at_mean'] = float(np.mean([result[f'l2_at_{label}s'] for label, _ in steps]))
    result['n_valid'] = int(np.sum(sample_valid))
    result['n_excluded'] = int(sample_valid.size - np.sum(sample_valid))
    return result


def box_corners(boxes):
    """Return the corners of oriented BEV boxes.

    Args:
        boxes: ``[..., 5]`` boxes ``(x, y, yaw, length, width)``: centre (metres), heading
            (radians, counter-clockwise from +x), extent along / across the heading (metres).

    Returns:
        ``[..., 4, 2]`` corners, counter-clockwise: front-left, rear-left, rear-right,
        front-right.

    Raises:
        EvaluationError: ``boxes`` is not numeric with last dimension 5.
    """
    boxes = _array(boxes, 'boxes', last=5)
    x, y, yaw, length, width = np.moveaxis(boxes, -1, 0)
    cos, sin = np.cos(yaw), np.sin(yaw)
    local = np.array([[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]])  # (along, across)
    along = local[:, 0] * length[..., None]
    across = local[:, 1] * width[..., None]
    cx = x[..., None] + along * cos[..., None] - across * sin[..., None]
    cy = y[..., None] + along * sin[..., None] + across * cos[..., None]
    return np.stack([cx, cy], axis=-1)


def boxes_overlap(box, others):
    """Test one oriented box against many with the exact separating-axis theorem.

    Two convex polygons are disjoint iff their projections are disjoint on one of the edge normals;
    a rectangle has two, so four axes are tested. Boxes are closed sets: touching edges count as an
    overlap.

    Args:
        box: ``[5]`` box ``(x, y, yaw, length, width)``.
        others: ``[K, 5]`` boxes in the same frame.

    Returns:
        ``[K]`` boolean, True where ``others[k]`` overlaps ``box``.

    Raises:
        EvaluationError: ``box`` is not a finite ``[5]`` array or ``others`` not a finite
            ``[K, 5]`` array.
    """
    box = _finite(_array(box, 'box', ndim=1, last=5), 'box')
    others = _finite(_array(others, 'others', ndim=2, last=5), 'others')
    corners_a = box_corners(box)  # [4, 2]
    corners_b = box_corners(others)  # [K, 4, 2]

    def normals(yaw):
        cos, sin = np.cos(yaw), np.sin(yaw)
        return np.stack([np.stack([cos, sin], -1), np.stack([-sin, cos], -1)], -2)  # [..., 2, 2]

    axes = np.concatenate(
        [np.broadcast_to(normals(box[2]), (others.shape[0], 2, 2)), normals(others[:, 2])], axis=1)
    proj_a = np.einsum('kad,cd->kac', axes, corners_a)  # [K, 4 axes, 4 corners]
    proj_b = np.einsum('kad,kcd->kac', axes, corners_b)
    separated = ((proj_a.max(-1) < proj_b.min(-1)) | (proj_b.max(-1) < proj_a.min(-1))).any(-1)
    return ~separated


def trajectory_headings(traj):
    """Return the heading of each waypoint from the path tangent.

    Heading ``s`` = ``atan2`` of the segment from waypoint ``s - 1`` to waypoint ``s``, the first
    segment starting at the origin (the ego at time 0). A segment shorter than 1 mm keeps the
    previous heading (0, straight ahead, before the first real segment), so a stopped ego does not
    spin.

    Args:
        traj: ``[S, 2]`` or ``[B, S, 2]`` waypoints (x, y), metres, FLU ego frame at time 0.

    Returns:
        ``[S]`` or ``[B, S]`` headings in radians, counter-clockwise from +x.

    Raises:
        EvaluationError: ``traj`` is not a finite ``[S, 2]`` or ``[B, S, 2]`` array.
    """
    traj = _finite(_array(traj, 'traj', ndim=(2, 3), last=2), 'traj')
    single = traj.ndim == 2
    if single:
        traj = traj[None]
    start = np.concatenate([np.zeros_like(traj[:, :1]), traj[:, :-1]], axis=1)
    seg = traj - start
    heading = np.zeros(traj.shape[:2])
    previous = np.zeros(traj.shape[0])
    for s in range(traj.shape[1]):
        moved = np.linalg.norm(seg[:, s], axis=-1) >= _MIN_STEP_FOR_HEADING_M
        previous = np.where(moved, np.arctan2(seg[:, s, 1], seg[:, s, 0]), previous)
        heading[:, s] = previous
    return heading[0] if single else heading


def ego_boxes_along_trajectory(traj):
    """Place the ego box at each waypoint of a trajectory.

    The waypoints are rear-axle positions (the ego origin); the box centre lies
    :data:`EGO_CENTRE_OFFSET_M` ahead along the heading of :func:`trajectory_headings`.

    Args:
        traj: ``[S, 2]`` waypoints (x, y), metres, FLU ego frame at time 0.

    Returns:
        ``[S, 5]`` boxes ``(x, y, yaw, EGO_LENGTH_M, EGO_WIDTH_M)``.

    Raises:
        EvaluationError: ``traj`` is not a finite ``[S, 2]`` array.
    """
    traj = _finite(_array(traj, 'traj', ndim=2, last=2), 'traj')
    yaw = trajectory_headings(traj)
    centre = traj + EGO_CENTRE_OFFSET_M * np.stack([np.cos(yaw), np.sin(yaw)], axis=-1)
    size = np.broadcast_to([EGO_LENGTH_M, EGO_WIDTH_M], (traj.shape[0], 2))
    return np.concatenate([centre, yaw[:, None], size], axis=1)


def _step_boxes(value, name):
    """Return the finite rows of one step's boxes as ``[K, 5]`` (NaN rows are padding)."""
    try:
        boxes = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise EvaluationError(f'{name} must be a numeric array [K, 5]: {exc}') from None
    if boxes.size == 0:
        boxes = boxes.reshape(0, 5)
    if boxes.ndim != 2 or boxes.shape[1] != 5:
        raise EvaluationError(f'{name} must have shape [K, 5] (x, y, yaw, length, width), got '
                              f'{boxes.shape!r}')
    boxes = boxes[np.all(np.isfinite(boxes), axis=1)]
    if np.any(boxes[:, 3:] < 0):
        raise EvaluationError(f'{name} has a negative length or width: {boxes[:, 3:].min()!r}')
    return boxes


def ego_collisions(pred_traj, boxes_per_step):
    """Return, per sample and step, whether the ego box hits a ground-truth box of that step.

    Args:
        pred_traj: ``[S, 2]`` or ``[B, S, 2]`` predicted waypoints, metres, FLU ego frame at
            time 0.
        boxes_per_step: for ``[S, 2]`` a sequence of S arrays ``[K_s, 5]``; for ``[B, S, 2]`` a
            sequence of B such sequences (a dense ``[B, S, K, 5]`` array works too). Boxes are
            ``(x, y, yaw, length, width)`` of the other agents at the same future step, in the same
            frame; rows with a non-finite value are padding and ignored; K may be 0.

    Returns:
        ``[S]`` or ``[B, S]`` boolean; a sample with a non-finite waypoint is not tested (all
        False), which is how :func:`collision_rate` skips samples without a fully valid future.

    Raises:
        EvaluationError: ``pred_traj`` is not a numeric ``[S, 2]`` or ``[B, S, 2]`` array,
            ``boxes_per_step`` does not hold one entry per sample and step, or a step's boxes are
            not a numeric ``[K, 5]`` array or have a negative length or width.
    """
    pred = _array(pred_traj, 'pred_traj', ndim=(2, 3), last=2)
    single = pred.ndim == 2
    if single:
        pred, boxes_per_step = pred[None], [boxes_per_step]
    if len(boxes_per_step) != pred.shape[0]:
        raise EvaluationError(f'boxes_per_step must hold {pred.shape[0]} samples, got '
                              f'{len(boxes_per_step)}')
    hits = np.zeros(pred.shape[:2], dtype=bool)
    for b, sample_boxes in enumerate(boxes_per_step):
        if len(sample_boxes) != pred.shape[1]:
            raise EvaluationError(f'boxes_per_step[{b}] must hold {pred.shape[1]} steps, got '
                                  f'{len(sample_boxes)}')
        if not np.all(np.isfinite(pred[b])):
            continue  # only samples with a fully valid future are scored; see collision_rate
        ego = ego_boxes_along_trajectory(pred[b])
        for s, step_boxes in enumerate(sample_boxes):
            boxes = _step_boxes(step_boxes, f'boxes_per_step[{b}][{s}]')
            hits[b, s] = bool(boxes.shape[0]) and bool(np.any(boxes_overlap(ego[s], boxes)))
    return hits[0] if single else hits


def collision_rate(pred_traj, boxes_per_step, mask=None, step_hz=PLANNING_STEP_HZ,
                   horizons=(1, 2, 3)):
    """Compute the ego-box collision rate of predicted trajectories against ground-truth boxes.

    The ego box (:data:`EGO_LENGTH_M` x :data:`EGO_WIDTH_M`, centre :data:`EGO_CENTRE_OFFSET_M`
    ahead of the rear axle) is placed at each predicted waypoint with the heading of the path
    tangent (:func:`trajectory_headings`) and tested against the boxes of the same future step with
    the exact separating-axis test (:func:`boxes_overlap`). This differs from ST-P3 / OmniDrive,
    which rasterise the boxes on a 0.1 m BEV grid: the raster can report a hit up to about one cell
    (0.1 m) earlier or later at grazing contacts; filtering boxes by class (vehicles) and moving
    them along their GT futures is the caller's job.

    * ``collision_{N}s``: fraction of samples with a collision at **any** step up to N s (the
      definition of datasets.md §1.5),
    * ``collision_avg_{N}s``: mean over samples of the fraction of colliding steps up to N s (VAD's
      ``plan_obj_box_col_Ns = obj_box_coll[:k].mean()``), reported for comparison.

    Samples whose future is not fully valid (``mask``) are excluded, as in :func:`l2_errors`.

    Args:
        pred_traj: ``[S, 2]`` or ``[B, S, 2]`` predicted waypoints, metres, FLU ego frame at
            time 0.
        boxes_per_step: ground-truth boxes per sample and step, see :func:`ego_collisions`.
        mask: optional boolean ``[S]`` or ``[B, S]`` validity of the future steps.
        step_hz: waypoint rate in Hz.
        horizons: horizons in seconds.

    Returns:
        Dict of rates in [0, 1] (NaN when no sample is scored) plus ``n_valid`` and
        ``n_excluded``.

    Raises:
        EvaluationError: an input rejected by :func:`l2_errors` (``pred_traj``, ``mask``,
            ``step_hz``, ``horizons``) or by :func:`ego_collisions` (``boxes_per_step``).
    """
    pred, _, sample_valid, single = _trajectories(pred_traj, None, mask)
    if single:
        boxes_per_step = [boxes_per_step]
    steps = _horizon_steps(horizons, step_hz, pred.shape[1])
    pred = np.where(sample_valid[:, None, None], pred, np.nan)
    hits = ego_collisions(pred, boxes_per_step)[sample_valid]
    result = {}
    for label, k in steps:
        scored = hits.shape[0] > 0
        result[f'collision_{label}s'] = float(np.mean(hits[:, :k].any(1))) if scored else math.nan
        result[f'collision_avg_{label}s'] = float(np.mean(hits[:, :k])) if scored else math.nan
    result['n_valid'] = int(np.sum(sample_valid))
    result['n_excluded'] = int(sample_valid.size - np.sum(sample_valid))
    return result


# ----------------------------------------------------------------------------------------------
# NAVSIM
# ----------------------------------------------------------------------------------------------

def _navsim_trajectory(value, name):
    """Return a NAVSIM trajectory as a finite float64 ``[8, 3]`` array."""
    array = _finite(_array(value, name, ndim=2), name)
    if array.shape != (NAVSIM_NUM_POSES, 3):
        raise EvaluationError(f'{name} must have shape [{NAVSIM_NUM_POSES}, 3] (x, y, heading), '
                              f'got {array.shape!r}')
    return array


def _navsim_dict(trajectories, name):
    """Validate a ``{token: [8, 3]}`` mapping; return it with float64 arrays."""
    if not isinstance(trajectories, dict) or not trajectories:
        raise EvaluationError(f'{name} must be a non-empty dict token -> [8, 3], got '
                              f'{type(trajectories).__name__!r}')
    out = {}
    for token, value in trajectories.items():
        if not isinstance(token, str) or not token:
            raise EvaluationError(f'{name} keys must be non-empty token strings, got {token!r}')
        out[token] = _navsim_trajectory(value, f'{name}[{token!r}]')
    return out


def export_navsim_trajectories(path, predictions, ground_truth=None):
    """Write DVGT's NAVSIM ``trajectory.json``.

    Format: a JSON object ``{token: [pred, gt]}`` where ``pred`` and ``gt`` are 8 x 3 nested lists
    of ``(x, y, heading)`` -- FLU ego frame of the current frame, metres and radians, poses at
    0.5 s .. 4.0 s -- which is what DVGT's ``gen_json_traj.py`` writes and
    ``run_pdm_score_json.py`` reads (the prediction is entry 0). Without ``ground_truth`` each
    value is ``[pred]`` (one entry), so readers that take entry 0 still work. Tokens are written in
    sorted order; parent directories are created.

    Args:
        path: output file.
        predictions: dict NAVSIM token -> ``[8, 3]`` predicted trajectory.
        ground_truth: optional dict token -> ``[8, 3]`` human trajectory, with the same tokens.

    Returns:
        The written :class:`pathlib.Path`.

    Raises:
        EvaluationError: ``predictions`` or ``ground_truth`` is not a non-empty dict of non-empty
            token strings to finite ``[8, 3]`` arrays, or the two do not have the same tokens.
    """
    predictions = _navsim_dict(predictions, 'predictions')
    if ground_truth is not None:
        ground_truth = _navsim_dict(ground_truth, 'ground_truth')
        if set(ground_truth) != set(predictions):
            missing = sorted(set(predictions) ^ set(ground_truth))
            raise EvaluationError(f'predictions and ground_truth must have the same tokens; '
                                  f'unmatched: {missing[:5]!r} ({len(missing)} in all)')
    payload = {}
    for token in sorted(predictions):
        entry = [predictions[token].tolist()]
        if ground_truth is not None:
            entry.append(ground_truth[token].tolist())
        payload[token] = entry
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload), encoding='utf-8')
    return path


def read_navsim_trajectories(path):
    """Read a ``trajectory.json`` written by :func:`export_navsim_trajectories` (or DVGT).

    Args:
        path: the JSON file.

    Returns:
        Tuple ``(predictions, ground_truth)``: dicts token -> float64 ``[8, 3]``;
        ``ground_truth`` is None when the file holds predictions only. A file mixing both kinds of
        entries is rejected.

    Raises:
        EvaluationError: the file cannot be read or is not JSON, is not a non-empty object, has an
            entry that is not ``[pred]`` or ``[pred, gt]`` of finite ``[8, 3]`` trajectories, or
            mixes entries with and without ground truth.
    """
    path = Path(path)
    try:
        payload = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError) as exc:
        raise EvaluationError(
            f'cannot read NAVSIM trajectories from {str(path)!r}: {exc}') from None
    if not isinstance(payload, dict) or not payload:
        raise EvaluationError(
            f'{str(path)!r} must hold a non-empty JSON object token -> [pred, gt]')
    predictions, ground_truth = {}, {}
    for token, entry in payload.items():
        if not isinstance(entry, list) or len(entry) not in (1, 2):
            raise EvaluationError(f'{str(path)!r}: entry {token!r} must be [pred] or [pred, gt]')
        predictions[token] = _navsim_trajectory(entry[0], f'{token!r} pred')
        if len(entry) == 2:
            ground_truth[token] = _navsim_trajectory(entry[1], f'{token!r} gt')
    if ground_truth and len(ground_truth) != len(predictions):
        raise EvaluationError(f'{str(path)!r} mixes entries with and without ground truth '
                              f'({len(ground_truth)} of {len(predictions)} have it)')
    return predictions, (ground_truth or None)


def navsim_l2_heading_errors(predictions, ground_truth, horizons=(1, 2, 3, 4)):
    """Compute the open-loop NAVSIM proxy: L2 and heading error against the human trajectory.

    PDMS needs the nuPlan maps and the metric cache (datasets.md §2.5), so this is the local
    stand-in. Positions: as :func:`l2_errors` at 2 Hz (``l2_avg_{N}s``, ``l2_at_{N}s``, metres).
    Headings: per pose ``|wrap(theta_pred - theta_gt)|`` with ``wrap`` into [-pi, pi), reported in
    degrees as ``heading_err_avg_{N}s_deg`` (mean over the poses up to N s) and
    ``heading_err_at_{N}s_deg``.

    Args:
        predictions: dict token -> ``[8, 3]`` (x, y, heading), FLU, metres / radians, 0.5 s
            steps.
        ground_truth: dict token -> ``[8, 3]`` human trajectory; must contain every predicted
            token (extra tokens are ignored).
        horizons: horizons in seconds (whole multiples of 0.5 s, at most 4 s).

    Returns:
        Dict of floats averaged over tokens, plus ``n_tokens``.

    Raises:
        EvaluationError: a dict rejected by :func:`export_navsim_trajectories`, ``ground_truth``
            lacks a predicted token, or a horizon is not a whole multiple of 0.5 s of at most 4 s.
    """
    predictions = _navsim_dict(predictions, 'predictions')
    ground_truth = _navsim_dict(ground_truth, 'ground_truth')
    missing = sorted(set(predictions) - set(ground_truth))
    if missing:
        raise EvaluationError(f'ground_truth lacks predicted tokens {missing[:5]!r} '
                              f'({len(missing)} in all)')
    tokens = sorted(predictions)
    pred = np.stack([predictions[t] for t in tokens])
    gt = np.stack([ground_truth[t] for t in tokens])
    l2 = l2_errors(pred[..., :2], gt[..., :2], step_hz=PLANNING_STEP_HZ, horizons=horizons)
    heading = np.degrees(np.abs((pred[..., 2] - gt[..., 2] + np.pi) % (2.0 * np.pi) - np.pi))
    result = {key: value for key, value in l2.items() if key.startswith('l2_')}
    for label, k in _horizon_steps(horizons, PLANNING_STEP_HZ, NAVSIM_NUM_POSES):
        result[f'heading_err_avg_{label}s_deg'] = float(np.mean(heading[:, :k]))
        result[f'heading_err_at_{label}s_deg'] = float(np.mean(heading[:, k - 1]))
    result['n_tokens'] = len(tokens)
    return result


# ----------------------------------------------------------------------------------------------
# Summary
# ----------------------------------------------------------------------------------------------

def summarise(rows):
    """Average per-scene metric dicts, ignoring NaN.

    Numeric values (int, float, bool, numpy scalars) are averaged per key over the rows where they
    are finite; ``None`` counts as missing; string values (scene names, tokens) are skipped. Any
    other value type is rejected.

    Args:
        rows: iterable of dicts metric name -> value, e.g. one :func:`depth_metrics` result per
            scene.

    Returns:
        Dict with ``mean`` (key -> mean over finite values, NaN if none), ``count`` (key ->
        number of finite values) and ``n_rows``; keys keep their first-seen order.

    Raises:
        EvaluationError: a row is not a dict, or a value is not a number, a bool, None or a string.
    """
    sums, counts, n_rows = {}, {}, 0
    for index, row in enumerate(rows):
        if not isinstance(row, dict):
            raise EvaluationError(f'rows[{index}] must be a dict, got {type(row).__name__!r}')
        n_rows += 1
        for key, value in row.items():
            if isinstance(value, str):
                continue
            if value is not None and not isinstance(value, (numbers.Real, np.bool_)):
                raise EvaluationError(f'rows[{index}][{key!r}] must be a number, got {value!r}')
            sums.setdefault(key, 0.0)
            counts.setdefault(key, 0)
            if value is not None and math.isfinite(float(value)):
                sums[key] += float(value)
                counts[key] += 1
    mean = {key: (sums[key] / counts[key] if counts[key] else math.nan) for key in sums}
    return {'mean': mean, 'count': dict(counts), 'n_rows': n_rows}
