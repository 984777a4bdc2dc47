# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""evaluate: score DVGT-2 on converted bags against the ground truth they carry.

    evaluate BAG_OR_FOLDER [...] --params-file config/nuscenes.yaml [-p NAME:=VALUE ...]
             --out DIR [--results-npz existing.npz]

For every bag (a folder of bags means every sub-folder holding a ``metadata.yaml``) the node's
pipeline is run offline with :func:`dvgt2_ros.ros.runner.run` (point maps kept), or the per-frame
results of an earlier ``run_bag --npz ... --npz-points`` are read, and each scene is scored
against the ground truth the converters wrote (topic names in :mod:`dvgt2_ros.bag.topics`):

* **Planning** -- open-loop L2 of the first 6 predicted waypoints (0.5 s .. 3 s) against
  ``/ground_truth/ego_future``, in both published conventions: ``l2_avg_{N}s`` (ST-P3 /
  OmniDrive, mean over the waypoints up to N s) and ``l2_at_{N}s`` (UniAD, the waypoint at
  exactly N s), metres. A frame is joined to the GT path whose key-frame stamp is nearest to the
  frame's stamp, within :data:`MATCH_S`; only frames whose GT future holds all 6 waypoints are
  scored (the VAD / OmniDrive rule). The GT stays in the key frame's own base_link, as the
  datasets define it. Collision rate: the ego box at each predicted waypoint against the GT
  boxes of vehicles (``ns`` starting with ``vehicle.``) of the future key frame that waypoint
  belongs to (the boxes whose stamp is nearest to the GT waypoint's stamp), each box moved from
  the map into the current ego frame with the GT ego pose of ``/tf`` at the key-frame stamp;
  ``collision_{N}s_pct`` counts a frame that collides at any step up to N s,
  ``collision_avg_{N}s_pct`` is VAD's mean over the steps.
* **Ego pose** -- pairwise rotation error and sign-folded translation-angle error over all
  pairs ``i < j`` inside one stream segment (frames across a stream reset are never paired) of
  the predicted accumulated poses (npz ``pose``) against the ``/tf`` map -> base_link poses at
  the frames' stamps, both taken relative to the segment's first frame; AUC@30 pooled over the
  pairs of all segments of a scene.
* **Depth** (bags with ``/lidar_top/points``) -- for every frame and view: the LiDAR sweep
  nearest to the frame (within :data:`LIDAR_MATCH_S`) is moved into the camera's optical frame
  along ``lidar -> base_link(t_lidar) -> map -> base_link(t_camera) -> camera``, i.e. through
  ``/tf_static`` and the GT ego poses at the sweep's and the image's own stamps (the nuScenes
  devkit's ``map_pointcloud_to_image`` rule; without those poses only ``/tf_static`` is used and
  the frame is counted in ``n_depth_uncompensated``), and projected with the CameraInfo K scaled
  to the model image (:func:`model_intrinsics`). The predicted points, published in base_link
  at the frame's stamp, are moved into the same camera with the same GT motion
  ``base_link(t_frame) -> map -> base_link(t_camera)`` (the frame's stamp is view 0's, so this
  is also DVGT's own nuScenes convention: every camera at its own ego pose, the frame's ego =
  the first view's). Abs Rel and δ < 1.25 of the ray depth
  (``--depth-type z``: z-depth), metric (no scale alignment), GT in (0, 80) m, computed per image
  and averaged over the images with at least one scored pixel. Views of distorted cameras
  (non-zero CameraInfo D) are not scored. Point clouds: the scored pixels of every view, the
  prediction moved into the segment's first frame with the predicted poses and the LiDAR depth
  (back-projected along the pixel ray) with the GT poses; accuracy, completeness and their mean
  (Chamfer), each cloud subsampled to ``--cloud-points`` with a fixed seed.
* **NAVSIM** (OpenScene bags, ``"dataset": "openscene"`` in ``/dataset/frame``) -- the best
  trajectory of every frame with a full 8-pose GT future goes into ``trajectory.json`` keyed by
  NAVSIM token (with the GT as the second entry), and the open-loop L2 / heading-error proxy is
  reported per scene.

Outputs under ``--out``: ``metrics.csv`` (one row per scene and a ``mean`` row: the unweighted
mean over scenes of each metric, the sum of each ``n_*`` count), ``metrics.json`` (the rows,
units, conventions, the summary and the settings, the checkpoint or ``'untrained'``),
``summary.md``, ``<scene>_trajectory.png`` and ``<scene>_depth.png``, ``trajectory.json``.
Without a checkpoint the tiny model runs with random weights: the outputs say so, loudly.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
from pathlib import Path
import sys
import tempfile
from typing import Optional

from dvgt2_ros.bag import topics as bag_topics
from dvgt2_ros.bag.errors import BagError
from dvgt2_ros.bag.typestore import typestore
from dvgt2_ros.evaluation import metrics
from dvgt2_ros.evaluation.errors import EvaluationError
from dvgt2_ros.evaluation.plots import plot_depth_error, plot_trajectory
from dvgt2_ros.geometry import invert_transform, stamp_to_ns, transform_matrix
from dvgt2_ros.model.errors import ModelError
from dvgt2_ros.model.preprocess import TARGET_SIZE, target_size
from dvgt2_ros.ros.runner import parse_overrides
from dvgt2_ros.ros.runner import run as run_bag
from dvgt2_ros.runtime.errors import RuntimeInputError
from dvgt2_ros.runtime.settings import load_params_yaml, Settings, settings_from_mapping
import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from tqdm import tqdm

PROG = 'evaluate'
NS = 1_000_000_000
MATCH_S = 0.25
"""Largest distance (s) between a frame's stamp and the GT key frame (future path, boxes,
dataset frame) it is joined to."""
POSE_TOLERANCE_S = 0.1
"""Largest distance (s) between a stamp and the nearest ``/tf`` map -> base_link pose used for
it (no interpolation: the converters write a pose at every image and sweep stamp)."""
LIDAR_MATCH_S = 0.1
"""Largest distance (s) between a frame's stamp and the LiDAR sweep scored against it."""
HORIZONS_S = (1, 2, 3)
"""Planning horizons, seconds."""
PLANNING_STEPS = 6
"""Waypoints scored by the planning metrics: 3 s at 2 Hz."""
NAVSIM_STEPS = metrics.NAVSIM_NUM_POSES
"""Poses of a NAVSIM trajectory (4 s at 2 Hz)."""
AUC_THRESHOLD_DEG = metrics.POSE_AUC_THRESHOLD_DEG
"""Threshold of the pose AUC, degrees."""
PROJECT_MIN_DEPTH_M = 0.1
"""LiDAR points nearer than this to the image plane (z) are not projected, metres."""
MAX_DEPTH_M = 80.0
"""Ground-truth depths at or beyond this are not scored, metres."""
CLOUD_POINTS = 100_000
"""Default size of each point cloud after subsampling."""
CLOUD_SEED = 0
"""Seed of the point-cloud subsampling."""
OFFSET_NOTE_S = 0.1
"""A frame further than this (s) from its GT key frame is mentioned in the notes."""
VEHICLE_PREFIX = 'vehicle.'
"""Namespace prefix of the GT boxes that count for the collision rate."""

PLANNING_COLUMNS = (
    [f'l2_avg_{h}s' for h in HORIZONS_S] + [f'l2_at_{h}s' for h in HORIZONS_S]
    + ['n_planning_frames'] + [f'collision_{h}s_pct' for h in HORIZONS_S]
    + [f'collision_avg_{h}s_pct' for h in HORIZONS_S] + ['n_collision_frames'])
POSE_COLUMNS = [f'pose_auc{AUC_THRESHOLD_DEG}_pct', 'pose_rot_err_mean_deg',
                'pose_rot_err_median_deg', 'pose_trans_err_mean_deg', 'pose_trans_err_median_deg',
                'n_pose_pairs']
DEPTH_COLUMNS = ['depth_abs_rel', 'depth_delta_1_25_pct', 'n_depth_images', 'n_depth_pixels',
                 'n_depth_uncompensated', 'cloud_accuracy_m', 'cloud_completeness_m',
                 'cloud_chamfer_m', 'n_cloud_pred_points', 'n_cloud_gt_points']
NAVSIM_HORIZONS_S = (1, 2, 3, 4)
NAVSIM_COLUMNS = (
    [f'navsim_l2_avg_{h}s' for h in NAVSIM_HORIZONS_S]
    + [f'navsim_l2_at_{h}s' for h in NAVSIM_HORIZONS_S]
    + [f'navsim_heading_err_avg_{h}s_deg' for h in NAVSIM_HORIZONS_S]
    + [f'navsim_heading_err_at_{h}s_deg' for h in NAVSIM_HORIZONS_S] + ['n_navsim_tokens'])
META_COLUMNS = ['scene', 'dataset', 'frames', 'n_segments']
COLUMNS = META_COLUMNS + PLANNING_COLUMNS + POSE_COLUMNS + DEPTH_COLUMNS + NAVSIM_COLUMNS
"""Columns of ``metrics.csv``, in order (every column in every row; NaN where not computed)."""


def _unit(column: str) -> str:
    """Return the unit of a column, from its name."""
    if column in META_COLUMNS or column.startswith('n_'):
        return 'count' if column not in ('scene', 'dataset') else 'text'
    if column.endswith('_pct'):
        return 'percent'
    if column.endswith('_deg'):
        return 'degrees'
    if column == 'depth_abs_rel':
        return 'ratio'
    return 'metres'


UNITS = {column: _unit(column) for column in COLUMNS}
"""Unit of every column of ``metrics.csv``."""

CONVENTIONS = {
    'frames': 'REP-103 base_link (x forward, y left, z up), metres; predicted trajectories are '
              'waypoints at 0.5 s steps from the frame stamp.',
    'l2_avg_Ns': 'ST-P3 / OmniDrive: mean L2 over the waypoints up to N s (DVGT nuScenes table).',
    'l2_at_Ns': 'UniAD: L2 of the waypoint at exactly N s.',
    'planning_frames': f'frames joined to the GT key frame nearest in stamp within {MATCH_S} s '
                       f'whose GT future holds all {PLANNING_STEPS} waypoints (3 s); GT in that '
                       "key frame's base_link.",
    'collision': 'ego box 4.084 x 1.85 m, centre 1.486 m ahead of the waypoint, heading of the '
                 'path tangent, exact box overlap against GT vehicle boxes (ns vehicle.*) of '
                 'the matching future key frame moved into the current ego frame with the /tf '
                 'pose at the key frame; collision_Ns = any collision up to N s, '
                 'collision_avg_Ns = mean over the steps up to N s (VAD).',
    'pose': f'all pairs i < j inside one stream segment; rotation error and sign-folded '
            f'translation-angle error; AUC@{AUC_THRESHOLD_DEG} of max(rot, trans) (VGGT), in '
            f'percent; GT from /tf map -> base_link at the frame stamps (nearest within '
            f'{POSE_TOLERANCE_S} s).',
    'depth': 'LiDAR sweep moved into each camera through /tf_static and the GT ego poses at the '
             'sweep and image stamps, projected with the CameraInfo K scaled to the model image; '
             'prediction moved from base_link at the frame stamp into the same camera; ray '
             'depth (Euclidean), metric, GT in (0, 80) m; Abs Rel and delta<1.25 per image, '
             'averaged over images.',
    'cloud': "scored pixels only; prediction accumulated into the segment's first frame with "
             'the predicted poses, LiDAR depths back-projected along the pixel rays and '
             'accumulated with the GT poses; accuracy = mean distance pred -> GT, completeness '
             '= mean distance GT -> pred, chamfer = their mean; metres.',
    'navsim': 'OpenScene bags: trajectory.json {token: [pred, gt]} (x, y, heading; 8 poses, '
              '0.5 s .. 4 s) for frames with a full 8-pose GT future; L2 and heading error as '
              'the open-loop proxy of PDMS.',
    'mean_row': 'unweighted mean over scenes of each metric (NaN ignored); frames and n_* '
                'columns summed.',
}
"""What every group of metrics means; written to ``metrics.json`` and ``summary.md``."""

RESULT_KEYS = ('stamp_ns', 'camera_stamps_ns', 'index', 'trajectory', 'pose')
"""Arrays a results npz must hold (``points`` is needed for depth, ``candidates`` is optional)."""


# ----------------------------------------------------------------------------------------------
# Ground truth of one bag
# ----------------------------------------------------------------------------------------------

def _matrix(translation, rotation) -> np.ndarray:
    """Return the 4x4 transform of a ROS translation (Vector3 / Point) and quaternion."""
    return transform_matrix([translation.x, translation.y, translation.z],
                            [rotation.w, rotation.x, rotation.y, rotation.z])


def _frame(frame_id: str) -> str:
    """Return a tf frame id without a leading slash."""
    return frame_id[1:] if frame_id.startswith('/') else frame_id


def _yaw(rotation: np.ndarray) -> np.ndarray:
    """Return the heading (rotation about +z of the x axis, radians) of ``[..., 3, 3]``."""
    return np.arctan2(rotation[..., 1, 0], rotation[..., 0, 0])


def camera_info_topic_of(image_topic: str) -> str:
    """Return the CameraInfo topic beside an image topic (the image_transport convention).

    Args:
        image_topic: e.g. ``'/cam_front/image_rect/compressed'`` or ``'/cam/image_raw'``.

    Returns:
        e.g. ``'/cam_front/camera_info'``.
    """
    base = image_topic[:-len('/compressed')] if image_topic.endswith('/compressed') else (
        image_topic)
    namespace = base.rsplit('/', 1)[0]
    return f'{namespace}/camera_info'


@dataclasses.dataclass
class CameraModel:
    """One CameraInfo: optical frame, image size (pixels), K ``[3, 3]`` and D."""

    frame_id: str
    width: int
    height: int
    k: np.ndarray
    d: np.ndarray


@dataclasses.dataclass
class FuturePath:
    """One ``/ground_truth/ego_future`` message.

    Attributes:
        stamp_ns: the key frame's stamp.
        stamps_ns: ``[S]`` stamps of the future poses.
        xyz: ``[S, 3]`` future positions in the key frame's base_link, metres.
        yaw: ``[S]`` future headings in that frame, radians.
    """

    stamp_ns: int
    stamps_ns: np.ndarray
    xyz: np.ndarray
    yaw: np.ndarray


@dataclasses.dataclass
class Boxes:
    """The GT vehicle boxes of one key frame in the map frame.

    Attributes:
        centres: ``[K, 3]`` box centres, metres.
        rotations: ``[K, 3, 3]`` box orientations (map <- box).
        sizes: ``[K, 2]`` length (along the box x axis) and width, metres.
    """

    centres: np.ndarray
    rotations: np.ndarray
    sizes: np.ndarray

    def in_frame(self, transform: np.ndarray) -> np.ndarray:
        """Return the boxes as ``[K, 5]`` ``(x, y, yaw, length, width)`` in another frame.

        Args:
            transform: ``[4, 4]`` map -> target frame (``T_{target<-map}``).

        Returns:
            ``[K, 5]`` float64 BEV boxes.
        """
        centres = metrics.transform_points(self.centres, transform)
        yaw = _yaw(transform[:3, :3] @ self.rotations)
        return np.column_stack([centres[:, :2], yaw, self.sizes]).reshape(-1, 5)


@dataclasses.dataclass
class Sweep:
    """One LiDAR sweep: stamp, frame id and ``[N, 3]`` points in that frame, metres."""

    stamp_ns: int
    frame_id: str
    points: np.ndarray


def _nearest(stamps: np.ndarray, stamp_ns: int, tolerance_s: Optional[float]) -> Optional[int]:
    """Return the index of the stamp nearest to ``stamp_ns`` (None if none within tolerance)."""
    if stamps.size == 0:
        return None
    j = int(np.searchsorted(stamps, stamp_ns))
    best = min((i for i in (j - 1, j) if 0 <= i < stamps.size),
               key=lambda i: abs(int(stamps[i]) - int(stamp_ns)))
    if tolerance_s is not None and abs(int(stamps[best]) - int(stamp_ns)) > tolerance_s * NS:
        return None
    return best


def _cloud_xyz(msg, where: str) -> np.ndarray:
    """Return the finite x, y, z of a PointCloud2 as float64 ``[N, 3]``."""
    codes = {7: 'f4', 8: 'f8'}
    fields = {f.name: f for f in msg.fields}
    missing = [name for name in 'xyz' if name not in fields]
    if missing:
        raise EvaluationError(f'{where}: PointCloud2 has no field {missing!r}')
    bad = [name for name in 'xyz' if fields[name].datatype not in codes]
    if bad:
        raise EvaluationError(f'{where}: PointCloud2 field {bad[0]!r} is not float32/float64 '
                              f'(datatype {fields[bad[0]].datatype!r})')
    order = '>' if msg.is_bigendian else '<'
    dtype = np.dtype({'names': list('xyz'),
                      'formats': [order + codes[fields[n].datatype] for n in 'xyz'],
                      'offsets': [fields[n].offset for n in 'xyz'],
                      'itemsize': int(msg.point_step)})
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    rows = []
    for row in range(int(msg.height)):
        start = row * int(msg.row_step)
        chunk = data[start:start + int(msg.width) * int(msg.point_step)]
        if chunk.size < int(msg.width) * int(msg.point_step):
            raise EvaluationError(f'{where}: PointCloud2 data holds {data.size} bytes, too few '
                                  f'for {msg.height} x {msg.width} points')
        rows.append(np.frombuffer(chunk.tobytes(), dtype=dtype))
    cloud = np.concatenate(rows) if rows else np.zeros(0, dtype)
    xyz = np.stack([cloud[n].astype(np.float64) for n in 'xyz'], axis=-1).reshape(-1, 3)
    return xyz[np.all(np.isfinite(xyz), axis=1)]


class GroundTruth:
    """Everything a converted bag holds for scoring (see :func:`read_ground_truth`).

    Args:
        bag: the bag path (for messages).
    """

    def __init__(self, bag: Path):
        self.bag = Path(bag)
        self.static: dict[str, tuple[str, np.ndarray]] = {}
        self.ego_stamps = np.zeros(0, np.int64)
        self.ego_poses = np.zeros((0, 4, 4))
        self.futures: list[FuturePath] = []
        self.future_stamps = np.zeros(0, np.int64)
        self.boxes: list[Boxes] = []
        self.box_stamps = np.zeros(0, np.int64)
        self.has_boxes = False
        self.sweeps: list[Sweep] = []
        self.sweep_stamps = np.zeros(0, np.int64)
        self.cameras: dict[str, tuple[np.ndarray, list[CameraModel]]] = {}
        self.frames: list[dict] = []
        self.frame_stamps = np.zeros(0, np.int64)

    @property
    def has_any(self) -> bool:
        """Whether the bag holds any ground truth (future, ego poses or LiDAR)."""
        return bool(self.futures or self.ego_stamps.size or self.sweeps)

    @property
    def dataset(self) -> str:
        """The ``dataset`` of ``/dataset/frame`` ('nuscenes', 'openscene' or '')."""
        return str(self.frames[0].get('dataset', '')) if self.frames else ''

    def ego_pose(self, stamp_ns: int) -> Optional[np.ndarray]:
        """Return ``T_{map<-base_link}`` nearest to ``stamp_ns`` (within POSE_TOLERANCE_S)."""
        i = _nearest(self.ego_stamps, stamp_ns, POSE_TOLERANCE_S)
        return None if i is None else self.ego_poses[i]

    def future(self, stamp_ns: int) -> Optional[FuturePath]:
        """Return the GT future of the key frame nearest to ``stamp_ns`` within :data:`MATCH_S`."""
        i = _nearest(self.future_stamps, stamp_ns, MATCH_S)
        return None if i is None else self.futures[i]

    def vehicle_boxes(self, stamp_ns: int) -> Optional[Boxes]:
        """Return the vehicle boxes of the key frame nearest to ``stamp_ns`` (within MATCH_S)."""
        i = _nearest(self.box_stamps, stamp_ns, MATCH_S)
        return None if i is None else self.boxes[i]

    def sweep(self, stamp_ns: int) -> Optional[Sweep]:
        """Return the LiDAR sweep nearest to ``stamp_ns`` within :data:`LIDAR_MATCH_S`."""
        i = _nearest(self.sweep_stamps, stamp_ns, LIDAR_MATCH_S)
        return None if i is None else self.sweeps[i]

    def camera(self, topic: str, stamp_ns: int) -> Optional[CameraModel]:
        """Return the CameraInfo of ``topic`` nearest to ``stamp_ns`` (None without any)."""
        stamps, models = self.cameras.get(topic, (np.zeros(0, np.int64), []))
        i = _nearest(stamps, stamp_ns, None)
        return None if i is None else models[i]

    def frame_info(self, stamp_ns: int) -> dict:
        """Return the ``/dataset/frame`` JSON nearest to ``stamp_ns`` (within MATCH_S) or {}."""
        i = _nearest(self.frame_stamps, stamp_ns, MATCH_S)
        return {} if i is None else self.frames[i]

    def static_transform(self, target: str, source: str) -> np.ndarray:
        """Return ``T_{target<-source}`` from the ``/tf_static`` tree.

        Args:
            target: frame id the result maps into.
            source: frame id the result maps from.

        Returns:
            ``[4, 4]`` transform.

        Raises:
            EvaluationError: the two frames are not connected in ``/tf_static``.
        """
        def to_root(frame):
            transform = np.eye(4)
            for _ in range(len(self.static) + 1):
                if frame not in self.static:
                    return frame, transform
                parent, parent_child = self.static[frame]
                transform = parent_child @ transform
                frame = parent
            raise EvaluationError(f'{str(self.bag)!r}: /tf_static has a cycle through '
                                  f'{frame!r}')

        root_s, root_source = to_root(_frame(source))
        root_t, root_target = to_root(_frame(target))
        if root_s != root_t:
            raise EvaluationError(f'{str(self.bag)!r}: /tf_static connects no {target!r} to '
                                  f'{source!r} (known frames: {sorted(self.static)!r})')
        return invert_transform(root_target) @ root_source


def read_ground_truth(bag: Path, camera_topics) -> GroundTruth:
    """Read the ground truth of a converted bag (nothing else).

    Args:
        bag: bag folder (or .mcap / .db3 file).
        camera_topics: image topics in the model's view order; their CameraInfo topics are
            read (see :func:`camera_info_topic_of`).

    Returns:
        The :class:`GroundTruth`.

    Raises:
        EvaluationError: the bag does not exist or cannot be read, a message is malformed, or
            the bag holds no ground truth at all (no ego future, no /tf ego pose, no LiDAR).
    """
    bag = Path(bag)
    if not bag.exists():
        raise EvaluationError(f'bag {str(bag)!r} does not exist')
    gt = GroundTruth(bag)
    info_topics = {camera_info_topic_of(t): t for t in camera_topics}
    wanted = {bag_topics.TF, bag_topics.TF_STATIC, bag_topics.GT_EGO_FUTURE,
              bag_topics.GT_BOXES, bag_topics.LIDAR_POINTS, bag_topics.DATASET_FRAME,
              *info_topics}
    marker_cls = typestore().types['visualization_msgs/msg/Marker']
    ego, futures, boxes, sweeps, frames = [], [], [], [], []
    cameras: dict[str, list] = {}
    try:
        with AnyReader([bag], default_typestore=typestore()) as reader:
            connections = [c for c in reader.connections if c.topic in wanted]
            gt.has_boxes = any(c.topic == bag_topics.GT_BOXES for c in connections)
            # an empty list would make rosbags read every connection
            messages = reader.messages(connections=connections) if connections else ()
            for connection, log_ns, raw in messages:
                topic = connection.topic
                msg = reader.deserialize(raw, connection.msgtype)
                where = f'{str(bag)!r} {topic} at {log_ns / NS:.3f} s'
                if topic in (bag_topics.TF, bag_topics.TF_STATIC):
                    for tf in msg.transforms:
                        parent, child = _frame(tf.header.frame_id), _frame(tf.child_frame_id)
                        matrix = _matrix(tf.transform.translation, tf.transform.rotation)
                        if topic == bag_topics.TF_STATIC:
                            gt.static[child] = (parent, matrix)
                        elif (parent, child) == (bag_topics.MAP_FRAME, bag_topics.BASE_FRAME):
                            ego.append((stamp_to_ns(tf.header.stamp), matrix))
                elif topic == bag_topics.GT_EGO_FUTURE:
                    poses = [_matrix(p.pose.position, p.pose.orientation) for p in msg.poses]
                    poses = np.stack(poses) if poses else np.zeros((0, 4, 4))
                    futures.append(FuturePath(
                        stamp_ns=stamp_to_ns(msg.header.stamp),
                        stamps_ns=np.array([stamp_to_ns(p.header.stamp) for p in msg.poses],
                                           dtype=np.int64),
                        xyz=poses[:, :3, 3], yaw=_yaw(poses[:, :3, :3])))
                elif topic == bag_topics.GT_BOXES:
                    cubes = [m for m in msg.markers if m.action == marker_cls.ADD
                             and m.type == marker_cls.CUBE and m.ns.startswith(VEHICLE_PREFIX)]
                    matrices = [_matrix(m.pose.position, m.pose.orientation) for m in cubes]
                    matrices = np.stack(matrices) if matrices else np.zeros((0, 4, 4))
                    stamp = (stamp_to_ns(msg.markers[0].header.stamp) if msg.markers
                             else log_ns)
                    boxes.append((stamp, Boxes(
                        centres=matrices[:, :3, 3], rotations=matrices[:, :3, :3],
                        sizes=np.array([[m.scale.x, m.scale.y] for m in cubes]).reshape(-1, 2))))
                elif topic == bag_topics.LIDAR_POINTS:
                    sweeps.append(Sweep(stamp_to_ns(msg.header.stamp),
                                        _frame(msg.header.frame_id), _cloud_xyz(msg, where)))
                elif topic == bag_topics.DATASET_FRAME:
                    try:
                        info = json.loads(msg.data)
                    except ValueError as exc:
                        raise EvaluationError(f'{where}: not JSON: {exc}') from None
                    frames.append((log_ns, info if isinstance(info, dict) else {}))
                elif topic in info_topics:
                    k = np.asarray(msg.k, dtype=np.float64).reshape(3, 3)
                    model = CameraModel(_frame(msg.header.frame_id), int(msg.width),
                                        int(msg.height), k, np.asarray(msg.d, np.float64))
                    cameras.setdefault(info_topics[topic], []).append(
                        (stamp_to_ns(msg.header.stamp), model))
    except (AnyReaderError, OSError, BagError) as exc:
        raise EvaluationError(f'cannot read bag {str(bag)!r}: {exc}') from None
    except (KeyError, AttributeError, ValueError) as exc:
        raise EvaluationError(f'{str(bag)!r}: malformed ground-truth message: {exc!r}') from None
    ego.sort(key=lambda item: item[0])
    if ego:
        gt.ego_stamps = np.array([s for s, _ in ego], dtype=np.int64)
        gt.ego_poses = np.stack([m for _, m in ego])
    gt.futures = sorted(futures, key=lambda f: f.stamp_ns)
    gt.future_stamps = np.array([f.stamp_ns for f in gt.futures], dtype=np.int64)
    boxes.sort(key=lambda item: item[0])
    gt.boxes = [b for _, b in boxes]
    gt.box_stamps = np.array([s for s, _ in boxes], dtype=np.int64)
    gt.sweeps = sorted(sweeps, key=lambda s: s.stamp_ns)
    gt.sweep_stamps = np.array([s.stamp_ns for s in gt.sweeps], dtype=np.int64)
    for topic, items in cameras.items():
        items.sort(key=lambda item: item[0])
        gt.cameras[topic] = (np.array([s for s, _ in items], dtype=np.int64),
                             [m for _, m in items])
    frames.sort(key=lambda item: item[0])
    gt.frames = [f for _, f in frames]
    gt.frame_stamps = np.array([s for s, _ in frames], dtype=np.int64)
    if not gt.has_any:
        raise EvaluationError(
            f'bag {str(bag)!r} has no ground truth: none of {bag_topics.GT_EGO_FUTURE}, '
            f'{bag_topics.TF} ({bag_topics.MAP_FRAME} -> {bag_topics.BASE_FRAME}) or '
            f'{bag_topics.LIDAR_POINTS} (convert it with nuscenes_to_bag --lidar or '
            'openscene_to_bag)')
    return gt


# ----------------------------------------------------------------------------------------------
# Results of the runner
# ----------------------------------------------------------------------------------------------

def load_results(path: Path, max_frames: int = 0) -> dict:
    """Read a per-frame results npz of :func:`dvgt2_ros.ros.runner.run`.

    Args:
        path: the .npz file.
        max_frames: keep only the first frames (0: all).

    Returns:
        Dict of arrays (``points`` / ``candidates`` only when the file has them).

    Raises:
        EvaluationError: the file cannot be read, lacks one of :data:`RESULT_KEYS`, or its
            arrays disagree in frame count or shape.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            results = {key: npz[key] for key in npz.files}
    except (OSError, ValueError, EOFError) as exc:
        raise EvaluationError(f'cannot read results npz {str(path)!r}: {exc}') from None
    missing = [key for key in RESULT_KEYS if key not in results]
    if missing:
        raise EvaluationError(f'results npz {str(path)!r} lacks {missing!r} (it has '
                              f'{sorted(results)!r}); write it with run_bag --npz')
    frames = int(results['stamp_ns'].shape[0])
    for key, value in results.items():
        if value.ndim == 0 or value.shape[0] != frames:
            raise EvaluationError(f'results npz {str(path)!r}: {key!r} has shape '
                                  f'{value.shape!r}, expected {frames} frames first')
    expected = {'camera_stamps_ns': 2, 'trajectory': 3, 'pose': 3, 'points': 5,
                'candidates': 4}
    for key, ndim in expected.items():
        if key in results and results[key].ndim != ndim:
            raise EvaluationError(f'results npz {str(path)!r}: {key!r} must have {ndim} '
                                  f'dimensions, got shape {results[key].shape!r}')
    if results['trajectory'].shape[1:] != (NAVSIM_STEPS, 3):
        raise EvaluationError(f'results npz {str(path)!r}: trajectory must be [N, '
                              f'{NAVSIM_STEPS}, 3], got {results["trajectory"].shape!r}')
    if results['pose'].shape[1:] != (4, 4):
        raise EvaluationError(f'results npz {str(path)!r}: pose must be [N, 4, 4], got '
                              f'{results["pose"].shape!r}')
    if max_frames:
        results = {key: value[:max_frames] for key, value in results.items()}
    return results


def segments(index: np.ndarray) -> list[list[int]]:
    """Split frames into stream segments: a new one starts wherever ``index`` does not grow.

    Args:
        index: ``[N]`` frames since the last stream reset (0 at a reset).

    Returns:
        Lists of frame numbers, in order.
    """
    out: list[list[int]] = []
    for n, value in enumerate(np.asarray(index).tolist()):
        if not out or value <= index[n - 1]:
            out.append([])
        out[-1].append(n)
    return out


def model_intrinsics(camera: CameraModel, height: int, width: int) -> np.ndarray:
    """Return the K of the model-input image of a camera.

    The model resizes a ``w x h`` image to ``512 x new_h`` (:func:`target_size`, PIL bicubic,
    pixel centres aligned: ``u' = s (u + 0.5) - 0.5``), crops the centre 512 rows when taller
    and centre-pads views of other sizes to the frame's ``height x width`` (floor half on
    top / left); K follows the same map.

    Args:
        camera: the CameraInfo of the original image.
        height: model image height H (the point map's).
        width: model image width W.

    Returns:
        ``[3, 3]`` intrinsics of the model image, pixels.

    Raises:
        EvaluationError: the camera's image size is not positive.
    """
    if camera.width <= 0 or camera.height <= 0:
        raise EvaluationError(f'CameraInfo of {camera.frame_id!r} has image size '
                              f'{camera.width!r}x{camera.height!r}')
    new_h, new_w = target_size(camera.height, camera.width)
    crop_top = (new_h - TARGET_SIZE) // 2 if new_h > TARGET_SIZE else 0
    kept_h = min(new_h, TARGET_SIZE)
    pad_top, pad_left = (height - kept_h) // 2, (width - new_w) // 2
    sx, sy = new_w / camera.width, new_h / camera.height
    scale = np.array([[sx, 0.0, 0.5 * sx - 0.5 + pad_left],
                      [0.0, sy, 0.5 * sy - 0.5 - crop_top + pad_top],
                      [0.0, 0.0, 1.0]])
    return scale @ camera.k


def _back_project(depth: np.ndarray, mask: np.ndarray, k: np.ndarray, depth_type: str):
    """Return the camera-frame points ``[M, 3]`` of the masked pixels of a depth map."""
    rows, cols = np.nonzero(mask)
    rays = np.linalg.solve(k, np.stack([cols, rows, np.ones_like(rows)]).astype(np.float64)).T
    values = depth[rows, cols][:, None]
    if depth_type == 'z':
        return rays / rays[:, 2:3] * values
    return rays / np.linalg.norm(rays, axis=1, keepdims=True) * values


# ----------------------------------------------------------------------------------------------
# Scoring one scene
# ----------------------------------------------------------------------------------------------

@dataclasses.dataclass
class SceneResult:
    """The row of one scene plus what its figures and the NAVSIM export need."""

    row: dict
    notes: list = dataclasses.field(default_factory=list)
    trajectory_plot: Optional[dict] = None
    depth_plot: Optional[dict] = None
    navsim_pred: dict = dataclasses.field(default_factory=dict)
    navsim_gt: dict = dataclasses.field(default_factory=dict)


def _nan_row(columns) -> dict:
    """Return ``{column: nan}`` (``0`` for ``n_*`` counts)."""
    return {c: (0 if c.startswith('n_') else math.nan) for c in columns}


def score_planning(results: dict, gt: GroundTruth, result: SceneResult) -> None:
    """Fill the planning columns of ``result`` (L2 in both conventions, collision rate).

    Args:
        results: the scene's results (see :func:`load_results`).
        gt: its ground truth.
        result: updated in place; also gets the trajectory figure's data.
    """
    row = _nan_row(PLANNING_COLUMNS)
    result.row.update(row)
    stamps, trajectory = results['stamp_ns'], results['trajectory']
    frames = stamps.shape[0]
    if not gt.futures:
        result.notes.append(f'no {bag_topics.GT_EGO_FUTURE}: planning not scored')
        return
    pred = np.full((frames, PLANNING_STEPS, 2), np.nan)
    truth = np.full((frames, PLANNING_STEPS, 2), np.nan)
    valid = np.zeros(frames, dtype=bool)
    empty = np.zeros((0, 5))
    boxes = [[empty] * PLANNING_STEPS for _ in range(frames)]
    boxes_valid = np.zeros(frames, dtype=bool)
    offsets = []
    for n in range(frames):
        future = gt.future(int(stamps[n]))
        if future is None or future.xyz.shape[0] < PLANNING_STEPS:
            continue
        valid[n] = True
        offsets.append(abs(future.stamp_ns - int(stamps[n])) / NS)
        pred[n] = trajectory[n, :PLANNING_STEPS, :2]
        truth[n] = future.xyz[:PLANNING_STEPS, :2]
        result.trajectory_plot = {'frame': n, 'pred': trajectory[n, :, :2],
                                  'gt': future.xyz[:, :2],
                                  'candidates': (results['candidates'][n, 1:, :, :2]
                                                 if 'candidates' in results
                                                 and results['candidates'].shape[1] > 1
                                                 else None)}
        key_pose = gt.ego_pose(future.stamp_ns)
        if not gt.has_boxes or key_pose is None:
            continue
        to_ego = invert_transform(key_pose)
        steps = [gt.vehicle_boxes(int(t)) for t in future.stamps_ns[:PLANNING_STEPS]]
        if all(step is not None for step in steps):
            boxes[n] = [step.in_frame(to_ego) for step in steps]
            boxes_valid[n] = True
    mask = np.repeat(valid[:, None], PLANNING_STEPS, axis=1)
    if offsets and max(offsets) > OFFSET_NOTE_S:
        result.notes.append(f'frames lie up to {max(offsets):.3f} s from their GT key frame (the '
                            'future is not re-timed): evaluate bags of key frames')
    if valid.any():
        l2 = metrics.l2_errors(pred, truth, mask=mask, horizons=HORIZONS_S)
        result.row.update({key: l2[key] for key in PLANNING_COLUMNS if key in l2})
        result.row['n_planning_frames'] = l2['n_valid']
    else:
        result.notes.append(f'no frame has a full {PLANNING_STEPS}-waypoint GT future within '
                            f'{MATCH_S} s: planning not scored')
    if not gt.has_boxes:
        result.notes.append(f'no {bag_topics.GT_BOXES}: collision rate not scored')
    elif boxes_valid.any():
        collision = metrics.collision_rate(
            np.where(boxes_valid[:, None, None], pred, np.nan), boxes,
            mask=np.repeat(boxes_valid[:, None], PLANNING_STEPS, axis=1), horizons=HORIZONS_S)
        for h in HORIZONS_S:
            result.row[f'collision_{h}s_pct'] = 100.0 * collision[f'collision_{h}s']
            result.row[f'collision_avg_{h}s_pct'] = 100.0 * collision[f'collision_avg_{h}s']
        result.row['n_collision_frames'] = collision['n_valid']
    elif valid.any():
        result.notes.append('no planning frame has GT boxes and a /tf pose at every future key '
                            'frame: collision rate not scored')


def score_pose(results: dict, gt: GroundTruth, result: SceneResult) -> None:
    """Fill the ego-pose columns of ``result`` (pairwise errors and AUC, per stream segment).

    Args:
        results: the scene's results.
        gt: its ground truth.
        result: updated in place.
    """
    result.row.update(_nan_row(POSE_COLUMNS))
    stamps, poses = results['stamp_ns'], results['pose']
    rot, trans, missing = [], [], 0
    for segment in segments(results['index']):
        keep, truth = [], []
        for n in segment:
            pose = gt.ego_pose(int(stamps[n]))
            if pose is None:
                missing += 1
                continue
            keep.append(n)
            truth.append(pose)
        if len(keep) < 2:
            continue
        truth = np.stack(truth)
        gt_rel = invert_transform(truth[0]) @ truth
        pred = poses[keep]
        pred_rel = np.linalg.inv(pred[0]) @ pred
        errors = metrics.relative_pose_errors(pred_rel, gt_rel)
        rot.append(errors['rot_err_deg'])
        trans.append(errors['trans_err_deg'])
    if missing:
        result.notes.append(f'{missing} frame(s) without a /tf ego pose within '
                            f'{POSE_TOLERANCE_S} s: left out of the pose metrics')
    if not rot:
        result.notes.append('fewer than 2 frames with a GT pose in every stream segment: ego '
                            'pose not scored')
        return
    rot, trans = np.concatenate(rot), np.concatenate(trans)
    result.row.update({
        f'pose_auc{AUC_THRESHOLD_DEG}_pct': 100.0 * metrics.pose_auc(rot, trans,
                                                                     AUC_THRESHOLD_DEG),
        'pose_rot_err_mean_deg': float(np.mean(rot)),
        'pose_rot_err_median_deg': float(np.median(rot)),
        'pose_trans_err_mean_deg': float(np.mean(trans)),
        'pose_trans_err_median_deg': float(np.median(trans)),
        'n_pose_pairs': int(rot.size),
    })


def score_depth(results: dict, gt: GroundTruth, camera_topics, result: SceneResult, *,
                depth_type: str = 'ray', cloud_points: int = CLOUD_POINTS,
                progress: bool = False) -> None:
    """Fill the depth and point-cloud columns of ``result`` (see the module docstring).

    Args:
        results: the scene's results, with ``points`` ``[N, V, H, W, 3]``.
        gt: its ground truth, with LiDAR sweeps.
        camera_topics: image topics in view order (V of them).
        result: updated in place; also gets the depth figure's data.
        depth_type: ``'ray'`` (DVGT) or ``'z'``.
        cloud_points: size of each cloud after subsampling.
        progress: show a progress bar over the frames.

    Raises:
        EvaluationError: the point maps do not have one view per camera topic, or
            ``/tf_static`` does not connect a camera or the LiDAR to base_link.
    """
    result.row.update(_nan_row(DEPTH_COLUMNS))
    if not gt.sweeps:
        result.notes.append(f'no {bag_topics.LIDAR_POINTS} (convert with --lidar): depth not '
                            'scored')
        return
    if 'points' not in results:
        result.notes.append('the results npz has no point maps (run_bag --npz-points): depth '
                            'not scored')
        return
    points = results['points']
    frames, views, height, width = points.shape[:4]
    stamps, camera_stamps = results['stamp_ns'], results['camera_stamps_ns']
    if views != len(camera_topics) or camera_stamps.shape[1] != views:
        raise EvaluationError(f'the point maps have {views} views and camera_stamps_ns '
                              f'{camera_stamps.shape[1]}, but camera_topics lists '
                              f'{len(camera_topics)}: {list(camera_topics)!r}')
    pred_poses = results['pose']
    base = bag_topics.BASE_FRAME
    frame_of_segment = {n: seg[0] for seg in segments(results['index']) for n in seg}
    abs_rel, delta, pixels, uncompensated = [], [], 0, 0
    clouds: dict[int, tuple[list, list]] = {}
    skipped: dict[str, str] = {}
    best = None
    for n in tqdm(range(frames), desc=f'{gt.bag.name} depth', unit='frame',
                  disable=not progress, leave=False):
        sweep = gt.sweep(int(stamps[n]))
        if sweep is None:
            continue
        base_lidar = gt.static_transform(base, sweep.frame_id)
        pose_frame = gt.ego_pose(int(stamps[n]))
        pose_lidar = gt.ego_pose(sweep.stamp_ns)
        first = frame_of_segment[n]
        pose_first = gt.ego_pose(int(stamps[first]))
        pred_to_first = np.linalg.inv(pred_poses[first]) @ pred_poses[n]
        frame_compensated = True
        for i, topic in enumerate(camera_topics):
            camera = gt.camera(topic, int(camera_stamps[n, i]))
            if camera is None:
                skipped[topic] = 'no CameraInfo'
                continue
            if np.any(np.abs(camera.d) > 0):
                skipped[topic] = 'distorted image (non-zero D)'
                continue
            k = model_intrinsics(camera, height, width)
            cam_base = invert_transform(gt.static_transform(base, camera.frame_id))
            pose_camera = gt.ego_pose(int(camera_stamps[n, i]))
            if pose_camera is not None and pose_frame is not None and pose_lidar is not None:
                camera_from_frame = cam_base @ invert_transform(pose_camera) @ pose_frame
                camera_from_lidar = (cam_base @ invert_transform(pose_camera) @ pose_lidar
                                     @ base_lidar)
            else:
                frame_compensated = False
                camera_from_frame = cam_base
                camera_from_lidar = cam_base @ base_lidar
            truth = metrics.project_points_to_depth(
                metrics.lidar_points_to_camera(sweep.points, camera_from_lidar), k, height,
                width, min_depth=PROJECT_MIN_DEPTH_M, depth_type=depth_type)
            pred_cam = metrics.transform_points(points[n, i], camera_from_frame)
            pred = (metrics.ray_depth_from_points(pred_cam) if depth_type == 'ray'
                    else metrics.z_depth_from_points(pred_cam))
            scored = metrics.depth_metrics(pred, truth, max_depth=MAX_DEPTH_M)
            if not scored['n_valid']:
                continue
            abs_rel.append(scored['abs_rel'])
            delta.append(scored['delta_1_25'])
            pixels += scored['n_valid']
            if best is None or n > best[0] or (n == best[0] and scored['n_valid'] > best[1]):
                best = (n, scored['n_valid'])
                result.depth_plot = {'frame': n, 'view': i, 'topic': topic, 'pred': pred,
                                     'gt': truth}
            if pose_frame is None or pose_first is None:
                continue
            mask = metrics.depth_valid_mask(pred, truth, max_depth=MAX_DEPTH_M)
            gt_first = invert_transform(pose_first) @ pose_frame @ invert_transform(
                camera_from_frame)
            pred_cloud, gt_cloud = clouds.setdefault(first, ([], []))
            pred_cloud.append(metrics.transform_points(points[n, i][mask], pred_to_first))
            gt_cloud.append(metrics.transform_points(
                _back_project(truth, mask, k, depth_type), gt_first))
        uncompensated += 0 if frame_compensated else 1
    for topic, why in skipped.items():
        result.notes.append(f'{topic}: {why}: depth of that view not scored')
    if uncompensated:
        result.notes.append(f'{uncompensated} depth frame(s) without GT ego poses at the sweep '
                            'or image stamps: LiDAR moved with /tf_static only')
    result.row['n_depth_uncompensated'] = uncompensated
    if not abs_rel:
        result.notes.append('no LiDAR point falls into a scored pixel: depth not scored')
        return
    result.row.update({'depth_abs_rel': float(np.mean(abs_rel)),
                       'depth_delta_1_25_pct': 100.0 * float(np.mean(delta)),
                       'n_depth_images': len(abs_rel), 'n_depth_pixels': pixels})
    scores = []
    for pred_cloud, gt_cloud in clouds.values():
        scores.append(metrics.accuracy_completeness(
            np.concatenate(pred_cloud), np.concatenate(gt_cloud), max_points=cloud_points,
            seed=CLOUD_SEED))
    scores = [s for s in scores if s['n_pred'] and s['n_gt']]
    if scores:
        result.row.update({
            'cloud_accuracy_m': float(np.mean([s['accuracy'] for s in scores])),
            'cloud_completeness_m': float(np.mean([s['completeness'] for s in scores])),
            'cloud_chamfer_m': float(np.mean([s['overall'] for s in scores])),
            'n_cloud_pred_points': int(sum(s['n_pred'] for s in scores)),
            'n_cloud_gt_points': int(sum(s['n_gt'] for s in scores)),
        })
    else:
        result.notes.append('no frame with GT ego poses for the point clouds: accuracy / '
                            'completeness not scored')


def score_navsim(results: dict, gt: GroundTruth, result: SceneResult) -> None:
    """Fill the NAVSIM columns and the ``trajectory.json`` entries of an OpenScene scene.

    Args:
        results: the scene's results.
        gt: its ground truth (``dataset`` 'openscene').
        result: updated in place.
    """
    result.row.update(_nan_row(NAVSIM_COLUMNS))
    for n, stamp in enumerate(results['stamp_ns']):
        token = gt.frame_info(int(stamp)).get('token')
        future = gt.future(int(stamp))
        if not token or future is None or future.xyz.shape[0] < NAVSIM_STEPS:
            continue
        result.navsim_pred[str(token)] = results['trajectory'][n]
        result.navsim_gt[str(token)] = np.column_stack(
            [future.xyz[:NAVSIM_STEPS, :2], future.yaw[:NAVSIM_STEPS]])
    if not result.navsim_pred:
        result.notes.append(f'no frame with a NAVSIM token and a full {NAVSIM_STEPS}-pose GT '
                            'future: NAVSIM not scored')
        return
    scored = metrics.navsim_l2_heading_errors(result.navsim_pred, result.navsim_gt,
                                              horizons=NAVSIM_HORIZONS_S)
    result.row.update({f'navsim_{key}': value for key, value in scored.items()
                       if f'navsim_{key}' in NAVSIM_COLUMNS})
    result.row['n_navsim_tokens'] = scored['n_tokens']


def evaluate_scene(name: str, results: dict, gt: GroundTruth, camera_topics, *,
                   depth_type: str = 'ray', cloud_points: int = CLOUD_POINTS,
                   progress: bool = False) -> SceneResult:
    """Score one scene's results against its ground truth.

    Args:
        name: scene name (the row's ``scene``).
        results: per-frame results (see :func:`load_results`).
        gt: the bag's ground truth (see :func:`read_ground_truth`).
        camera_topics: image topics in view order.
        depth_type: ``'ray'`` or ``'z'``.
        cloud_points: size of each point cloud after subsampling.
        progress: show a progress bar over the depth frames.

    Returns:
        The :class:`SceneResult`, its row holding every column of :data:`COLUMNS`.

    Raises:
        EvaluationError: inconsistent results or ground truth (see the score functions).
    """
    result = SceneResult(row={'scene': name, 'dataset': gt.dataset or 'unknown',
                              'frames': int(results['stamp_ns'].shape[0])})
    result.row['n_segments'] = len(segments(results['index']))
    stamps = [int(t) for t in results['stamp_ns']]
    if not stamps:
        result.notes.append('no frame was processed')
    elif not any(gt.future(t) is not None or gt.ego_pose(t) is not None
                 or gt.sweep(t) is not None for t in stamps):
        raise EvaluationError(
            f'none of the {len(stamps)} frames ({stamps[0] / NS:.3f} .. {stamps[-1] / NS:.3f} s) '
            f'lies near the ground truth of bag {str(gt.bag)!r}: results of another bag?')
    score_planning(results, gt, result)
    score_pose(results, gt, result)
    score_depth(results, gt, camera_topics, result, depth_type=depth_type,
                cloud_points=cloud_points, progress=progress)
    if gt.dataset == 'openscene':
        score_navsim(results, gt, result)
    else:
        result.row.update(_nan_row(NAVSIM_COLUMNS))
    return result


# ----------------------------------------------------------------------------------------------
# Outputs
# ----------------------------------------------------------------------------------------------

def _plain(value):
    """Return ``value`` with numpy scalars as Python numbers and NaN / inf as None (JSON)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _mean_row(rows: list[dict]) -> dict:
    """Return the ``mean`` row: means of the metrics over scenes, sums of the counts."""
    summary = metrics.summarise(rows)
    mean = {'scene': 'mean', 'dataset': ''}
    for column in COLUMNS[2:]:
        if column.startswith('n_') or column == 'frames':
            mean[column] = int(sum(int(row.get(column) or 0) for row in rows))
        else:
            mean[column] = summary['mean'].get(column, math.nan)
    return mean


def _csv_value(value) -> str:
    """Format one CSV cell (floats with full precision, NaN as 'nan')."""
    if isinstance(value, float):
        return 'nan' if math.isnan(value) else repr(value)
    return str(value)


def _md_value(value, column: str) -> str:
    """Format one Markdown table cell."""
    if isinstance(value, str):
        return value
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '–'
    if column.startswith('n_') or column == 'frames':
        return str(int(value))
    return f'{value:.3f}' if column != 'depth_abs_rel' else f'{value:.4f}'


_MD_TABLES = (
    ('Planning (open loop, 0.5 s .. 3 s)', [
        (f'l2_avg_{h}s', f'L2 avg {h} s (m)') for h in HORIZONS_S] + [
        (f'l2_at_{h}s', f'L2 @ {h} s (m)') for h in HORIZONS_S] + [
        (f'collision_{h}s_pct', f'Col. {h} s (%)') for h in HORIZONS_S] + [
        ('n_planning_frames', 'frames')]),
    ('Ego pose', [(f'pose_auc{AUC_THRESHOLD_DEG}_pct', f'AUC@{AUC_THRESHOLD_DEG} (%)'),
                  ('pose_rot_err_mean_deg', 'RRE mean (°)'),
                  ('pose_trans_err_mean_deg', 'RTA mean (°)'), ('n_pose_pairs', 'pairs')]),
    ('Depth and point cloud', [('depth_abs_rel', 'Abs Rel'), ('depth_delta_1_25_pct',
                                                              'δ<1.25 (%)'),
                               ('n_depth_images', 'images'), ('cloud_accuracy_m', 'Acc. (m)'),
                               ('cloud_completeness_m', 'Comp. (m)'),
                               ('cloud_chamfer_m', 'Chamfer (m)')]),
    ('NAVSIM open-loop proxy', [
        (f'navsim_l2_avg_{h}s', f'L2 avg {h} s (m)') for h in NAVSIM_HORIZONS_S] + [
        ('navsim_heading_err_avg_4s_deg', 'heading avg 4 s (°)'),
        ('n_navsim_tokens', 'tokens')]),
)


def write_outputs(out: Path, scenes: list[SceneResult], model: dict, settings: Settings,
                  depth_type: str, progress: bool = False) -> dict:
    """Write metrics.csv, metrics.json, summary.md, the figures and trajectory.json.

    Args:
        out: output folder (created).
        scenes: the scored scenes, in order.
        model: description of the predictions (checkpoint, untrained, source).
        settings: the node settings used.
        depth_type: ``'ray'`` or ``'z'``.
        progress: show a progress bar over the figures.

    Returns:
        Dict name -> written path.
    """
    out.mkdir(parents=True, exist_ok=True)
    rows = [s.row for s in scenes]
    mean = _mean_row(rows)
    written = {}
    with open(out / 'metrics.csv', 'w', newline='', encoding='utf-8') as f:
        writer = csv.writer(f)
        writer.writerow(COLUMNS)
        for row in rows + [mean]:
            writer.writerow([_csv_value(row.get(c, math.nan)) for c in COLUMNS])
    written['metrics.csv'] = out / 'metrics.csv'

    navsim_pred = {k: v for s in scenes for k, v in s.navsim_pred.items()}
    navsim_gt = {k: v for s in scenes for k, v in s.navsim_gt.items()}
    if navsim_pred:
        written['trajectory.json'] = metrics.export_navsim_trajectories(
            out / 'trajectory.json', navsim_pred, navsim_gt)
    for scene in tqdm(scenes, desc='figures', unit='scene', disable=not progress, leave=False):
        name = scene.row['scene']
        plot = scene.trajectory_plot
        if plot is not None:
            path = out / f'{name}_trajectory.png'
            written[path.name] = plot_trajectory(
                path, plot['pred'], plot['gt'], candidates=plot['candidates'],
                title=f'{name} frame {plot["frame"]}' + (' (UNTRAINED)' if model['untrained']
                                                         else ''))
        plot = scene.depth_plot
        if plot is not None:
            path = out / f'{name}_depth.png'
            written[path.name] = plot_depth_error(
                path, plot['pred'], plot['gt'], max_depth=MAX_DEPTH_M,
                title=f'{name} frame {plot["frame"]} {plot["topic"]} ({depth_type} depth)'
                      + (' (UNTRAINED)' if model['untrained'] else ''))

    settings_used = {key: (list(value) if isinstance(value, tuple) else value)
                     for key, value in dataclasses.asdict(settings).items()}
    settings_used['checkpoint'] = model['checkpoint']
    payload = {
        'model': model, 'settings': settings_used, 'depth_type': depth_type,
        'units': UNITS, 'conventions': CONVENTIONS,
        'matching': {'gt_key_frame_s': MATCH_S, 'tf_pose_s': POSE_TOLERANCE_S,
                     'lidar_sweep_s': LIDAR_MATCH_S, 'planning_steps': PLANNING_STEPS,
                     'max_depth_m': MAX_DEPTH_M},
        'scenes': [dict(s.row, notes=list(s.notes)) for s in scenes],
        'summary': dict(metrics.summarise(rows), mean_row=mean),
        'files': sorted(written) + ['metrics.json', 'summary.md'],
    }
    (out / 'metrics.json').write_text(json.dumps(_plain(payload), indent=2) + '\n',
                                      encoding='utf-8')
    written['metrics.json'] = out / 'metrics.json'
    (out / 'summary.md').write_text(_summary_markdown(rows, mean, scenes, model, depth_type),
                                    encoding='utf-8')
    written['summary.md'] = out / 'summary.md'
    return written


def _summary_markdown(rows, mean, scenes, model, depth_type) -> str:
    """Return the text of summary.md."""
    lines = ['# DVGT-2 evaluation', '']
    if model['untrained']:
        lines += ['> **WARNING: UNTRAINED MODEL.** No checkpoint was given, so the tiny preset '
                  'ran with random weights. These numbers only show that the pipeline works; '
                  'they say nothing about DVGT-2.', '']
    lines += [f'Predictions: {model["source"]}; checkpoint: `{model["checkpoint"]}`.', '']
    for title, columns in _MD_TABLES:
        if all(all(_is_missing(row.get(c)) for row in rows) for c, _ in columns
               if not c.startswith('n_')):
            continue
        lines += [f'## {title}', '', '| scene | ' + ' | '.join(h for _, h in columns) + ' |',
                  '|---|' + '---:|' * len(columns)]
        for row in rows + [mean]:
            lines.append(f'| {row["scene"]} | '
                         + ' | '.join(_md_value(row.get(c), c) for c, _ in columns) + ' |')
        lines.append('')
    lines += ['## Conventions', '']
    conventions = dict(CONVENTIONS)
    if depth_type == 'z':
        conventions['depth'] = conventions['depth'].replace('ray depth (Euclidean)',
                                                            'z-depth (--depth-type z)')
    lines += [f'* **{key}**: {text}' for key, text in conventions.items()]
    lines += ['* RRE / RTA: relative rotation error / relative translation-angle error.', '']
    notes = [(s.row['scene'], note) for s in scenes for note in s.notes]
    if notes:
        lines += ['## Notes', ''] + [f'* {scene}: {note}' for scene, note in notes] + ['']
    return '\n'.join(lines)


def _is_missing(value) -> bool:
    """Whether a cell holds no number."""
    return value is None or (isinstance(value, float) and math.isnan(value))


# ----------------------------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------------------------

def find_bags(paths) -> list[Path]:
    """Expand the command-line paths into bags.

    A path holding ``metadata.yaml`` (or a .mcap / .db3 file) is a bag; any other folder stands
    for its sub-folders that hold a ``metadata.yaml``, in name order.

    Args:
        paths: bag or folder paths.

    Returns:
        The bag paths, in order, without repeats.

    Raises:
        EvaluationError: a path does not exist, or a folder holds no bag.
    """
    bags: list[Path] = []
    for path in map(Path, paths):
        if not path.exists():
            raise EvaluationError(f'bag {str(path)!r} does not exist')
        if path.is_file() or (path / 'metadata.yaml').is_file():
            found = [path]
        else:
            found = sorted(p for p in path.iterdir()
                           if p.is_dir() and (p / 'metadata.yaml').is_file())
            if not found:
                raise EvaluationError(f'{str(path)!r} is neither a bag (no metadata.yaml) nor a '
                                      'folder of bags')
        bags += [p for p in found if p not in bags]
    return bags


def _scene_names(bags: list[Path]) -> list[str]:
    """Return one unique scene name per bag (the folder name, or the file stem)."""
    names: list[str] = []
    for bag in bags:
        name = bag.stem if bag.is_file() else bag.name
        candidate, k = name, 2
        while candidate in names:
            candidate, k = f'{name}_{k}', k + 1
        names.append(candidate)
    return names


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``evaluate``."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Score DVGT-2 on converted bags (nuscenes_to_bag --lidar, openscene_to_bag) '
                    'against their ground truth: planning L2 (ST-P3 and UniAD conventions) and '
                    'collision rate, ego-pose AUC@30, LiDAR depth Abs Rel / delta<1.25, point '
                    'cloud accuracy / completeness, NAVSIM trajectory.json. Writes metrics.csv, '
                    'metrics.json, summary.md and figures.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        epilog='Example: evaluate bags/ --params-file config/nuscenes.yaml '
               '-p checkpoint:=dvgt2.pt --out results/eval')
    parser.add_argument('bags', nargs='+', type=Path, metavar='BAG_OR_FOLDER',
                        help='bag folder / file, or a folder of bags (its sub-folders with a '
                             'metadata.yaml)')
    parser.add_argument('--params-file', type=Path, required=True,
                        help="the node's ROS parameter file (e.g. config/nuscenes.yaml)")
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='override one parameter, as with --ros-args -p (repeatable)')
    parser.add_argument('--out', type=Path, required=True, help='output folder')
    parser.add_argument('--results-npz', type=Path,
                        help='score these per-frame results (run_bag --npz --npz-points) instead '
                             'of running the model; one bag only')
    parser.add_argument('--depth-type', choices=('ray', 'z'), default='ray',
                        help="depth compared: 'ray' (Euclidean, DVGT) or 'z'")
    parser.add_argument('--cloud-points', type=int, default=CLOUD_POINTS,
                        help='points kept per cloud for accuracy / completeness')
    parser.add_argument('--max-frames', type=int, default=0,
                        help='score only the first model frames of each bag (0: all)')
    parser.add_argument('--save-npz', action='store_true',
                        help='keep the per-frame results as <out>/<scene>_results.npz (large)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bars')
    return parser


def _settings(args) -> Settings:
    """Return the node settings of the parameter file with the overrides applied."""
    values = load_params_yaml(args.params_file)
    values.update(parse_overrides(args.param))
    values.pop('use_sim_time', None)
    return settings_from_mapping(values)


def _evaluate(args, settings: Settings, bags: list[Path]) -> int:
    """Run or load the results of every bag, score them and write the outputs."""
    progress = not args.no_progress
    names = _scene_names(bags)
    untrained = not settings.checkpoint and args.results_npz is None
    model = {
        'source': (f'results npz {str(args.results_npz)!r}' if args.results_npz
                   else 'the node pipeline run offline on each bag (run_bag)'),
        'results_npz': str(args.results_npz) if args.results_npz else None,
        'checkpoint': settings.checkpoint or ('untrained' if args.results_npz is None
                                              else 'not recorded in the results npz'),
        'untrained': untrained, 'preset': settings.preset, 'device': settings.device,
    }
    scenes = []
    with tempfile.TemporaryDirectory(prefix='dvgt2-evaluate-') as tmp:
        for bag, name in tqdm(list(zip(bags, names)), desc='bags', unit='bag',
                              disable=not progress or len(bags) < 2):
            gt = read_ground_truth(bag, settings.camera_topics)
            if args.results_npz is not None:
                results = load_results(args.results_npz, args.max_frames)
            else:
                if untrained and not scenes:
                    tqdm.write(f'{PROG}: WARNING: no checkpoint: the tiny model runs with random '
                               'weights; the numbers are UNTRAINED and mean nothing',
                               file=sys.stderr)
                npz = (args.out / f'{name}_results.npz' if args.save_npz
                       else Path(tmp) / f'{name}.npz')
                run_bag(bag, settings, None, npz, keep_points=True, max_frames=args.max_frames,
                        progress=progress)
                results = load_results(npz)
            try:
                scene = evaluate_scene(name, results, gt, settings.camera_topics,
                                       depth_type=args.depth_type,
                                       cloud_points=args.cloud_points, progress=progress)
            except EvaluationError as exc:
                raise EvaluationError(f'scene {name!r}: {exc}') from None
            scenes.append(scene)
            row = scene.row
            tqdm.write(f'{PROG}: {name}: {row["frames"]} frames; L2 avg 3 s '
                       f'{row["l2_avg_3s"]:.3f} m, AUC@{AUC_THRESHOLD_DEG} '
                       f'{row[f"pose_auc{AUC_THRESHOLD_DEG}_pct"]:.1f} %, Abs Rel '
                       f'{row["depth_abs_rel"]:.3f}' + (' (UNTRAINED)' if untrained else ''))
    written = write_outputs(args.out, scenes, model, settings, args.depth_type, progress)
    print(f'{PROG}: {len(scenes)} scene(s) -> {args.out} ({", ".join(sorted(written))})')
    return 0


def main(argv: Optional[list] = None) -> int:
    """Entry point of ``evaluate``; returns the exit code (0 ok, 1 error, 2 bad arguments)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 2
    if args.cloud_points <= 0 or args.max_frames < 0:
        print(f'{PROG}: error: --cloud-points must be positive and --max-frames >= 0',
              file=sys.stderr)
        return 2
    try:
        parse_overrides(args.param)
    except RuntimeInputError as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return 2
    try:
        bags = find_bags(args.bags)
        if args.results_npz is not None and len(bags) != 1:
            print(f'{PROG}: error: --results-npz needs exactly one bag, got {len(bags)}: '
                  f'{[str(b) for b in bags]!r}', file=sys.stderr)
            return 2
        settings = _settings(args)
        return _evaluate(args, settings, bags)
    except (EvaluationError, BagError, RuntimeInputError, ModelError, OSError) as exc:
        print(f'{PROG}: error: {" ".join(str(exc).split())}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'{PROG}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
