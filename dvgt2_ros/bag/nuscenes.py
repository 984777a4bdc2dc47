# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Convert nuScenes scenes into rosbag2 bags (``nuscenes_to_bag``), one bag folder per scene.

Reads the 13 JSON tables of ``<dataroot>/<version>/`` directly (the nuscenes-devkit is not a
dependency) and writes, with log time = header stamp everywhere (topic names from
:mod:`dvgt2_ros.bag.topics`):

* ``/<cam>/image_rect/compressed`` sensor_msgs/CompressedImage, the original JPEG bytes
  (format 'jpeg'), stamp = that sample_data's own timestamp, frame id = lower-case channel;
  key frames only, or every ~12 Hz sweep with ``sweeps=True``;
* ``/<cam>/camera_info`` sensor_msgs/CameraInfo with each image (K from calibrated_sensor,
  plumb_bob D = 0, R = I, P = [K | 0]);
* ``/tf_static`` tf2_msgs/TFMessage once (base_link -> every camera and lidar_top), offered
  as transient local, depth 1;
* ``/tf`` map -> base_link at the ego_pose of every written sample_data (and of the key
  frame's reference sample_data, LIDAR_TOP, that the per-frame messages below use);
* per key frame (stamp = sample.timestamp): ``/ego/odom`` nav_msgs/Odometry (pose in map,
  twist in base_link), ``/ego/accel`` geometry_msgs/AccelStamped (base_link), from the
  nearest CAN bus ``pose`` message where the scene has CAN data, otherwise from finite
  differences of the key-frame ego poses; ``/ego/command`` std_msgs/UInt8 (NAVSIM order) by
  the VAD rule (GT-derived); ``/ground_truth/ego_future`` nav_msgs/Path (next 6 key frames,
  3 s, in base_link); ``/ground_truth/boxes`` visualization_msgs/MarkerArray (map frame);
  ``/dataset/frame`` std_msgs/String JSON with tokens and the sources used;
* with ``lidar=True``: ``/lidar_top/points`` sensor_msgs/PointCloud2 (x y z intensity ring,
  float32) at key frames.

Every problem with the dataset raises :class:`BagError` naming the file and the field.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import json
from pathlib import Path
import re
import sys
from typing import Callable, Optional

from dvgt2_ros.bag.builders import make_accel, make_camera_info, make_compressed_image
from dvgt2_ros.bag.builders import make_delete_all_marker, make_marker, make_marker_array
from dvgt2_ros.bag.builders import make_odometry, make_path, make_point_cloud, make_string
from dvgt2_ros.bag.builders import make_tf_message, make_transform, make_uint8
from dvgt2_ros.bag.errors import BagError
from dvgt2_ros.bag.topics import BASE_FRAME, camera_frame_id, camera_info_topic
from dvgt2_ros.bag.topics import COMMAND_LEFT, COMMAND_RIGHT, COMMAND_STRAIGHT, COMMAND_UNKNOWN
from dvgt2_ros.bag.topics import DATASET_FRAME, EGO_ACCEL, EGO_COMMAND, EGO_ODOM, GT_BOXES
from dvgt2_ros.bag.topics import GT_EGO_FUTURE, LIDAR_POINTS, MAP_FRAME, NUSCENES_CAMERAS
from dvgt2_ros.bag.topics import nuscenes_image_topic, TF, TF_STATIC
from dvgt2_ros.bag.writer import add_output_arguments, BagWriter
from dvgt2_ros.cli import run_main
from dvgt2_ros.geometry import matrix_to_quat, quat_to_matrix
from dvgt2_ros.json_io import plain
import numpy as np
from tqdm import tqdm

TABLE_NAMES = ('category', 'attribute', 'visibility', 'instance', 'sensor', 'calibrated_sensor',
               'ego_pose', 'log', 'scene', 'sample', 'sample_data', 'sample_annotation', 'map')
LIDAR_CHANNEL = 'LIDAR_TOP'
FUTURE_STEPS = 6                   # 3 s at 2 Hz (UniAD / VAD / DVGT planning horizon)
COMMAND_LATERAL_M = 2.0            # VAD rule threshold on the lateral offset in LIDAR_TOP
CAN_MAX_OFFSET_US = 100_000        # nearest CAN pose message must be within 0.1 s
# Scenes without CAN bus data (datasets.md section 1.4: 161-176 except 169, and 309-314).
CAN_BLACKLIST = frozenset([*range(161, 169), *range(170, 177), *range(309, 315)])
COMMAND_NAMES = {COMMAND_LEFT: 'left', COMMAND_STRAIGHT: 'straight', COMMAND_RIGHT: 'right',
                 COMMAND_UNKNOWN: 'unknown'}
LIDAR_DTYPE = np.dtype([('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('intensity', '<f4'),
                        ('ring', '<f4')])
_CATEGORY_COLOURS = {'vehicle': (1.0, 0.55, 0.0), 'human': (0.1, 0.55, 1.0),
                     'movable_object': (0.9, 0.85, 0.1), 'animal': (0.6, 0.3, 0.85),
                     'static_object': (0.6, 0.6, 0.6)}

# Order of messages that share a stamp: transforms first, then frame-level messages, images.
_RANK = {TF_STATIC: 0, TF: 1, DATASET_FRAME: 2, EGO_ODOM: 3, EGO_ACCEL: 4, EGO_COMMAND: 5,
         GT_EGO_FUTURE: 6, GT_BOXES: 7, LIDAR_POINTS: 9}


def read_json_list(path: Path, what: str) -> list:
    """Load a JSON file that must hold a list; BagError names the file and what it is."""
    try:
        with open(path, encoding='utf-8') as f:
            rows = json.load(f)
    except (OSError, ValueError) as err:
        raise BagError(f'{str(path)!r}: cannot read {what}: {err}') from err
    if not isinstance(rows, list):
        raise BagError(f'{str(path)!r}: {what} is not a JSON list')
    return rows


class NuScenesTables:
    """The 13 JSON tables of one nuScenes version, indexed by token.

    Args:
        dataroot: nuScenes root (holds ``<version>/``, ``samples/``, ``sweeps/``, ...).
        version: table folder, e.g. 'v1.0-mini'.

    Raises:
        BagError: for a missing folder or table, invalid JSON, or a record without token.
    """

    def __init__(self, dataroot, version: str):
        self.dataroot = Path(dataroot)
        self.version = version
        table_dir = self.dataroot / version
        if not table_dir.is_dir():
            raise BagError(f'{str(table_dir)!r}: nuScenes table folder not found '
                           f'(check --dataroot and --version)')
        self.rows: dict[str, list] = {}
        self.index: dict[str, dict] = {}
        for name in TABLE_NAMES:
            path = table_dir / f'{name}.json'
            if not path.is_file():
                raise BagError(f'{str(path)!r}: missing table {name!r}')
            rows = read_json_list(path, f'table {name!r}')
            index = {}
            for i, rec in enumerate(rows):
                if not isinstance(rec, dict) or 'token' not in rec:
                    raise BagError(f"{str(path)!r}: record {i} has no field 'token'")
                index[rec['token']] = rec
            self.rows[name] = rows
            self.index[name] = index
        self._sd_by_sample: Optional[dict] = None
        self._ann_by_sample: Optional[dict] = None

    def file(self, table: str) -> str:
        """Path of a table file relative to the dataroot, for messages."""
        return f'{self.version}/{table}.json'

    def field(self, table: str, rec: dict, key: str):
        """Return ``rec[key]``.

        Raises:
            BagError: naming the table file, record and field when it is missing.
        """
        try:
            return rec[key]
        except KeyError:
            raise BagError(f'{self.file(table)}: {table} {rec.get("token")!r} has no field '
                           f'{key!r}') from None

    def ref(self, table: str, rec: dict, key: str, target: str) -> dict:
        """Follow the token in ``rec[key]`` into table ``target``.

        Raises:
            BagError: naming both files and the field when the token is missing.
        """
        token = self.field(table, rec, key)
        found = self.index[target].get(token)
        if found is None:
            raise BagError(f'{self.file(table)}: {table} {rec.get("token")!r} field {key!r} '
                           f'points at {target} {token!r}, which is not in '
                           f'{self.file(target)}')
        return found

    def scene(self, name: str) -> dict:
        """Return the scene record called ``name``.

        Raises:
            BagError: listing the known scene names.
        """
        for rec in self.rows['scene']:
            if rec.get('name') == name:
                return rec
        names = sorted(str(r.get('name')) for r in self.rows['scene'])
        shown = ', '.join(names[:12]) + (', ...' if len(names) > 12 else '')
        raise BagError(f'{self.file("scene")}: no scene named {name!r} (known: {shown})')

    def sample_data_of(self, sample_token: str) -> list:
        """Return every sample_data record (key frame or sweep) of a sample."""
        if self._sd_by_sample is None:
            groups: dict[str, list] = {}
            for rec in self.rows['sample_data']:
                groups.setdefault(self.field('sample_data', rec, 'sample_token'), []).append(rec)
            self._sd_by_sample = groups
        return self._sd_by_sample.get(sample_token, [])

    def annotations_of(self, sample_token: str) -> list:
        """Return the sample_annotation records of a sample."""
        if self._ann_by_sample is None:
            groups: dict[str, list] = {}
            for rec in self.rows['sample_annotation']:
                key = self.field('sample_annotation', rec, 'sample_token')
                groups.setdefault(key, []).append(rec)
            self._ann_by_sample = groups
        return self._ann_by_sample.get(sample_token, [])

    def channel(self, sd: dict) -> str:
        """Sensor channel of a sample_data record (through calibrated_sensor and sensor)."""
        cs = self.ref('sample_data', sd, 'calibrated_sensor_token', 'calibrated_sensor')
        sensor = self.ref('calibrated_sensor', cs, 'sensor_token', 'sensor')
        return self.field('sensor', sensor, 'channel')

    def ego_pose(self, sd: dict) -> tuple:
        """Return (translation [3], rotation [3, 3]) of a sample_data's ego pose (ego -> map)."""
        pose = self.ref('sample_data', sd, 'ego_pose_token', 'ego_pose')
        return self.rigid('ego_pose', pose)

    def calibration(self, sd: dict) -> tuple:
        """Return (translation [3], rotation [3, 3], record) of a sample_data's sensor -> ego."""
        cs = self.ref('sample_data', sd, 'calibrated_sensor_token', 'calibrated_sensor')
        t, r = self.rigid('calibrated_sensor', cs)
        return t, r, cs

    def rigid(self, table: str, rec: dict) -> tuple:
        """Return (translation [3], rotation [3, 3]) of a record with translation + rotation."""
        trans = np.asarray(self.field(table, rec, 'translation'), dtype=np.float64)
        quat = self.field(table, rec, 'rotation')
        if trans.shape != (3,) or np.asarray(quat).shape != (4,):
            raise BagError(f'{self.file(table)}: {table} {rec.get("token")!r} needs translation '
                           f'[3] and rotation [4] (w, x, y, z), got {trans.tolist()!r}, '
                           f'{quat!r}')
        try:
            rot = quat_to_matrix(quat)
        except BagError as err:
            raise BagError(f'{self.file(table)}: {table} {rec.get("token")!r} field '
                           f'{"rotation"!r}: {err}') from None
        return trans, rot


@dataclass
class SceneReport:
    """Summary of one converted scene."""

    scene_name: str
    path: Path
    key_frames: int
    images: int
    messages: dict = field(default_factory=dict)
    ego_motion_source: str = ''
    ego_motion_detail: str = ''
    command_source: str = ''


@dataclass
class _KeyFrame:
    """One sample of the scene with what its messages need."""

    index: int
    sample: dict
    t_us: int
    cameras: dict            # channel -> key-frame sample_data
    lidar: Optional[dict]    # LIDAR_TOP key-frame sample_data
    ref: dict                # sample_data whose ego pose is "the" key-frame pose
    translation: np.ndarray  # [3] ego in map
    rotation: np.ndarray     # [3, 3] map <- ego


def _scene_samples(tables: NuScenesTables, scene: dict) -> list:
    """Walk the scene's samples from first_sample_token along ``next``."""
    samples = []
    seen = set()
    token = tables.field('scene', scene, 'first_sample_token')
    field_name = 'first_sample_token'
    prev = scene
    prev_table = 'scene'
    while token:
        if token in seen:
            raise BagError(f'{tables.file("sample")}: sample {token!r} repeats in the '
                           f'next-chain of scene {scene.get("name")!r}')
        seen.add(token)
        rec = tables.index['sample'].get(token)
        if rec is None:
            raise BagError(f'{tables.file(prev_table)}: {prev_table} {prev.get("token")!r} '
                           f'field {field_name!r} points at sample {token!r}, which is not in '
                           f'{tables.file("sample")}')
        if tables.field('sample', rec, 'scene_token') != scene['token']:
            raise BagError(f'{tables.file("sample")}: sample {token!r} field {"scene_token"!r} '
                           f'is not scene {scene["token"]!r} ({scene.get("name")!r})')
        samples.append(rec)
        prev, prev_table, field_name = rec, 'sample', 'next'
        token = tables.field('sample', rec, 'next')
    if not samples:
        raise BagError(f'{tables.file("scene")}: scene {scene.get("name")!r} has no samples')
    return samples


def _key_frames(tables: NuScenesTables, scene: dict) -> tuple:
    """Return (key frames, camera sweeps) of a scene.

    Sweeps are the non-key camera sample_data whose sample belongs to the scene.
    """
    frames = []
    sweeps = []
    for i, sample in enumerate(_scene_samples(tables, scene)):
        cams: dict = {}
        lidar = None
        for sd in tables.sample_data_of(sample['token']):
            channel = tables.channel(sd)
            key = tables.field('sample_data', sd, 'is_key_frame')
            if channel in NUSCENES_CAMERAS:
                if key:
                    if channel in cams:
                        raise BagError(f'{tables.file("sample_data")}: sample '
                                       f'{sample["token"]!r} has two key-frame {channel} '
                                       f'records ({cams[channel]["token"]!r}, {sd["token"]!r})')
                    cams[channel] = sd
                else:
                    sweeps.append((channel, sd))
            elif channel == LIDAR_CHANNEL and key:
                lidar = sd
        missing = [ch for ch in NUSCENES_CAMERAS if ch not in cams]
        if missing:
            raise BagError(f'{tables.file("sample_data")}: sample {sample["token"]!r} (frame {i} '
                           f'of {scene.get("name")!r}) has no key-frame sample_data for '
                           f'{missing!r}')
        ref = lidar if lidar is not None else cams[NUSCENES_CAMERAS[0]]
        trans, rot = tables.ego_pose(ref)
        frames.append(_KeyFrame(index=i, sample=sample,
                                t_us=int(tables.field('sample', sample, 'timestamp')),
                                cameras=cams, lidar=lidar, ref=ref, translation=trans,
                                rotation=rot))
    sweeps.sort(key=lambda item: (int(tables.field('sample_data', item[1], 'timestamp')),
                                  NUSCENES_CAMERAS.index(item[0])))
    return frames, sweeps


def load_can_pose(dataroot, scene_name: str) -> tuple:
    """Read ``can_bus/<scene>_pose.json`` if the scene has CAN bus data.

    Returns:
        (messages sorted by utime or None, a sentence saying why there are none).

    Raises:
        BagError: for a CAN file that exists but is malformed (names file and field).
    """
    if not re.fullmatch(r'scene-\d{4}', scene_name):
        return None, f'scene name {scene_name!r} is not scene-XXXX, so it has no CAN files'
    if int(scene_name[-4:]) in CAN_BLACKLIST:
        return None, f'{scene_name} is one of the nuScenes scenes without CAN bus data'
    path = Path(dataroot) / 'can_bus' / f'{scene_name}_pose.json'
    if not path.is_file():
        return None, f'{str(path)!r} does not exist'
    messages = read_json_list(path, 'CAN pose messages')
    for i, msg in enumerate(messages):
        for key, size in (('utime', None), ('vel', 3), ('accel', 3), ('rotation_rate', 3)):
            if not isinstance(msg, dict) or key not in msg:
                raise BagError(f'{str(path)!r}: message {i} has no field {key!r}')
            if size is not None and np.asarray(msg[key]).shape != (size,):
                raise BagError(f'{str(path)!r}: message {i} field {key!r} is not {size} '
                               f'numbers: {msg[key]!r}')
    if not messages:
        return None, f'{str(path)!r} holds no messages'
    return sorted(messages, key=lambda m: m['utime']), f'{str(path)!r}'


def _central_difference(values: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """(v[k+1] - v[k-1]) / (t[k+1] - t[k-1]), one-sided at the ends, zeros for one sample."""
    out = np.zeros_like(values)
    n = len(values)
    for k in range(n if n > 1 else 0):
        lo, hi = max(k - 1, 0), min(k + 1, n - 1)
        dt = t_s[hi] - t_s[lo]
        if dt > 0:
            out[k] = (values[hi] - values[lo]) / dt
    return out


def finite_difference_motion(frames: list) -> tuple:
    """Ego velocity, yaw rate and acceleration from the key-frame ego poses.

    v_k = (p_{k+1} - p_{k-1}) / (t_{k+1} - t_{k-1}) in map (one-sided at the ends), the same
    difference of v for the acceleration and of the unwrapped yaw for the yaw rate; v and a
    are rotated into each frame's base_link.

    Returns:
        (linear velocity [K, 3] m/s, angular velocity [K, 3] rad/s, linear
        acceleration [K, 3] m/s^2), all in base_link.
    """
    t_s = np.array([f.t_us for f in frames], dtype=np.float64) / 1e6
    pos = np.stack([f.translation for f in frames])
    yaw = np.unwrap(np.array([np.arctan2(f.rotation[1, 0], f.rotation[0, 0]) for f in frames]))
    vel = _central_difference(pos, t_s)
    acc = _central_difference(vel, t_s)
    yaw_rate = _central_difference(yaw, t_s)
    rots = np.stack([f.rotation for f in frames])
    lin = np.einsum('kji,kj->ki', rots, vel)
    lin_acc = np.einsum('kji,kj->ki', rots, acc)
    ang = np.zeros_like(lin)
    ang[:, 2] = yaw_rate
    return lin, ang, lin_acc


def _future(frames: list, k: int) -> list:
    """Future key frames of frame ``k`` (up to FUTURE_STEPS), each as (t_us, xyz, q_wxyz)."""
    cur = frames[k]
    out = []
    for fut in frames[k + 1:k + 1 + FUTURE_STEPS]:
        xyz = cur.rotation.T @ (fut.translation - cur.translation)
        quat = matrix_to_quat(cur.rotation.T @ fut.rotation)
        out.append((fut.t_us, xyz, quat))
    return out


def vad_command(frames: list, k: int, lidar_t: np.ndarray, lidar_r: np.ndarray) -> tuple:
    """Driving command of key frame ``k`` by the VAD converter rule (derived from the GT future).

    The LIDAR_TOP origin at the last available of the next 6 key frames is expressed in the
    current LIDAR_TOP frame (x right, y forward); x >= +2 m -> right, x <= -2 m -> left,
    otherwise straight. Near the scene end the last available future frame is used (VAD
    repeats it); with no future at all the command is unknown.

    Returns:
        (command in NAVSIM order, offset [x, y] metres or None).
    """
    futures = frames[k + 1:k + 1 + FUTURE_STEPS]
    if not futures:
        return COMMAND_UNKNOWN, None
    cur, last = frames[k], futures[-1]
    origin_map = last.translation + last.rotation @ lidar_t
    in_ego = cur.rotation.T @ (origin_map - cur.translation)
    in_lidar = lidar_r.T @ (in_ego - lidar_t)
    lateral = float(in_lidar[0])
    if lateral >= COMMAND_LATERAL_M:
        cmd = COMMAND_RIGHT
    elif lateral <= -COMMAND_LATERAL_M:
        cmd = COMMAND_LEFT
    else:
        cmd = COMMAND_STRAIGHT
    return cmd, [lateral, float(in_lidar[1])]


def _static_calibration(tables: NuScenesTables, frames: list, sweeps: list) -> dict:
    """Channel -> (translation, rotation, calibrated_sensor) of the scene, checked constant.

    Raises:
        BagError: if a channel's calibration changes within the scene.
    """
    calib: dict = {}
    records = [(ch, sd) for f in frames for ch, sd in f.cameras.items()]
    records += [(LIDAR_CHANNEL, f.lidar) for f in frames if f.lidar is not None]
    records += sweeps
    for channel, sd in records:
        t, r, cs = tables.calibration(sd)
        if channel not in calib:
            calib[channel] = (t, r, cs)
            continue
        t0, r0, cs0 = calib[channel]
        if cs['token'] != cs0['token'] and not (np.allclose(t, t0, atol=1e-6)
                                                and np.allclose(r, r0, atol=1e-6)):
            raise BagError(f'{tables.file("calibrated_sensor")}: the calibration of {channel} '
                           f'changes within the scene ({cs0["token"]!r} vs {cs["token"]!r}, '
                           f'sample_data {sd["token"]!r} field {"calibrated_sensor_token"!r})')
    return calib


def _intrinsics(tables: NuScenesTables, cs: dict, channel: str) -> np.ndarray:
    k = np.asarray(tables.field('calibrated_sensor', cs, 'camera_intrinsic'), dtype=np.float64)
    if k.shape != (3, 3):
        raise BagError(f'{tables.file("calibrated_sensor")}: calibrated_sensor '
                       f'{cs["token"]!r} ({channel}) field {"camera_intrinsic"!r} is not 3x3: '
                       f'{k.tolist()!r}')
    return k


def _read_bytes(path: Path, what: str) -> bytes:
    try:
        return path.read_bytes()
    except OSError as err:
        raise BagError(f'{str(path)!r}: cannot read {what}: {err.strerror}') from err


def _read_lidar(path: Path) -> np.ndarray:
    raw = _read_bytes(path, 'LIDAR_TOP point cloud')
    if len(raw) % LIDAR_DTYPE.itemsize:
        raise BagError(f'{str(path)!r}: size {len(raw)} is not a multiple of 5 float32 '
                       '(x y z intensity ring)')
    return np.frombuffer(raw, dtype=LIDAR_DTYPE)


def _colour(category: str) -> tuple:
    r, g, b = _CATEGORY_COLOURS.get(category.split('.')[0], (0.8, 0.8, 0.8))
    return (r, g, b, 0.5)


class _Plan:
    """Time-ordered list of (t_ns, rank, seq, topic, build) with lazy message builders."""

    def __init__(self):
        self.events: list = []

    def add(self, t_ns: int, topic: str, build: Callable, rank: Optional[int] = None) -> None:
        rank = _RANK.get(topic, 8) if rank is None else rank
        self.events.append((int(t_ns), rank, len(self.events), topic, build))

    def ordered(self) -> list:
        return sorted(self.events, key=lambda e: e[:3])


def plan_scene(tables: NuScenesTables, scene_name: str, *, sweeps: bool = False,
               lidar: bool = False) -> tuple:
    """Build the message plan of one scene without writing anything.

    Checks every referenced record and blob file first, so that a bad dataset fails before
    a bag is opened.

    Returns:
        (events sorted by time, SceneReport without path/messages, frame JSON list).

    Raises:
        BagError: for any missing or malformed record or file.
    """
    scene = tables.scene(scene_name)
    frames, sweep_list = _key_frames(tables, scene)
    calib = _static_calibration(tables, frames, sweep_list if sweeps else [])
    root = tables.dataroot
    plan = _Plan()
    tf_poses: dict = {}  # t_us -> (translation, rotation)

    def add_tf(sd: dict) -> None:
        t_us = int(tables.field('sample_data', sd, 'timestamp'))
        if t_us not in tf_poses:
            tf_poses[t_us] = tables.ego_pose(sd)

    # -- images and camera infos -----------------------------------------------------------
    images = [(ch, sd) for f in frames for ch, sd in sorted(
        f.cameras.items(), key=lambda item: NUSCENES_CAMERAS.index(item[0]))]
    if sweeps:
        images += sweep_list
    for channel, sd in images:
        path = root / tables.field('sample_data', sd, 'filename')
        if not path.is_file():
            raise BagError(f'{str(path)!r}: missing image of sample_data {sd["token"]!r} '
                           f'({channel}, field {"filename"!r})')
        t_ns = int(tables.field('sample_data', sd, 'timestamp')) * 1000
        width = int(tables.field('sample_data', sd, 'width'))
        height = int(tables.field('sample_data', sd, 'height'))
        k = _intrinsics(tables, calib[channel][2], channel)
        frame_id = camera_frame_id(channel)
        plan.add(t_ns, camera_info_topic(channel),
                 lambda t=t_ns, f=frame_id, w=width, h=height, k=k:
                 make_camera_info(t, f, w, h, k), rank=10)
        plan.add(t_ns, nuscenes_image_topic(channel),
                 lambda t=t_ns, f=frame_id, p=path:
                 make_compressed_image(t, f, _read_bytes(p, 'image'), 'jpeg'), rank=11)
        add_tf(sd)

    # -- lidar -------------------------------------------------------------------------------
    if lidar:
        for f in frames:
            if f.lidar is None:
                raise BagError(f'{tables.file("sample_data")}: sample {f.sample["token"]!r} has '
                               f'no {LIDAR_CHANNEL} key frame (needed with --lidar)')
            path = root / tables.field('sample_data', f.lidar, 'filename')
            if not path.is_file():
                raise BagError(f'{str(path)!r}: missing point cloud of sample_data '
                               f'{f.lidar["token"]!r} ({LIDAR_CHANNEL}, field {"filename"!r})')
            t_ns = int(tables.field('sample_data', f.lidar, 'timestamp')) * 1000
            frame_id = camera_frame_id(LIDAR_CHANNEL)
            plan.add(t_ns, LIDAR_POINTS,
                     lambda t=t_ns, fid=frame_id, p=path: make_point_cloud(t, fid, _read_lidar(p)))
            add_tf(f.lidar)
    for f in frames:
        add_tf(f.ref)

    # -- ego motion --------------------------------------------------------------------------
    can, can_why = load_can_pose(root, scene_name)
    fd_lin, fd_ang, fd_acc = finite_difference_motion(frames)
    can_times = np.array([m['utime'] for m in can], dtype=np.int64) if can else None
    motion = []
    for f in frames:
        source, offset = 'finite_difference', None
        if can is not None:
            j = int(np.clip(np.searchsorted(can_times, f.t_us), 0, len(can) - 1))
            if j > 0 and abs(can_times[j - 1] - f.t_us) <= abs(can_times[j] - f.t_us):
                j -= 1
            offset = int(can_times[j] - f.t_us)
            if abs(offset) <= CAN_MAX_OFFSET_US:
                msg = can[j]
                motion.append(('can_bus', offset, np.asarray(msg['vel'], float),
                               np.asarray(msg['rotation_rate'], float),
                               np.asarray(msg['accel'], float)))
                continue
        motion.append((source, offset, fd_lin[f.index], fd_ang[f.index], fd_acc[f.index]))
    sources = {m[0] for m in motion}
    if sources == {'can_bus'}:
        ego_source = 'can_bus'
        detail = f'CAN bus pose messages ({can_why}, nearest in time)'
    elif sources == {'finite_difference'}:
        ego_source = 'finite_difference'
        reason = can_why if can is None else (
            f'no CAN pose message within {CAN_MAX_OFFSET_US / 1e6:.1f} s of any key frame')
        detail = f'finite differences of the key-frame ego poses ({reason})'
    else:
        ego_source = 'mixed'
        n_can = sum(m[0] == 'can_bus' for m in motion)
        detail = (f'CAN bus pose for {n_can}/{len(frames)} key frames, finite differences '
                  f'where no CAN message lies within {CAN_MAX_OFFSET_US / 1e6:.1f} s')

    # -- per key frame -------------------------------------------------------------------------
    lidar_calib = calib.get(LIDAR_CHANNEL)
    if lidar_calib is None:
        # LIDAR_TOP only in some samples is handled below; a missing channel means unknown.
        command_source = f'unavailable (no {LIDAR_CHANNEL} key frames)'
    else:
        command_source = 'gt_future_vad_rule'
    instance_ids: dict = {}
    frame_infos = []
    for f in frames:
        t_ns = f.t_us * 1000
        futures = _future(frames, f.index)
        if lidar_calib is not None and f.lidar is not None and all(
                g.lidar is not None for g in frames[f.index + 1:f.index + 1 + FUTURE_STEPS]):
            cmd, offset_m = vad_command(frames, f.index, lidar_calib[0], lidar_calib[1])
            cmd_source = command_source if offset_m else 'unavailable (no future key frame)'
        else:
            cmd, offset_m = COMMAND_UNKNOWN, None
            cmd_source = f'unavailable (no {LIDAR_CHANNEL} key frames)'
        src, can_offset, lin, ang, acc = motion[f.index]
        anns = sorted(tables.annotations_of(f.sample['token']), key=lambda a: a['token'])
        markers_src = []
        for ann in anns:
            inst = tables.ref('sample_annotation', ann, 'instance_token', 'instance')
            cat = tables.ref('instance', inst, 'category_token', 'category')
            name = tables.field('category', cat, 'name')
            size = np.asarray(tables.field('sample_annotation', ann, 'size'), dtype=float)
            trans, _ = tables.rigid('sample_annotation', ann)
            if size.shape != (3,):
                raise BagError(f'{tables.file("sample_annotation")}: sample_annotation '
                               f'{ann["token"]!r} field {"size"!r} is not [w, l, h]: '
                               f'{size.tolist()!r}')
            marker_id = instance_ids.setdefault(inst['token'], len(instance_ids))
            markers_src.append((name, marker_id, trans, list(ann['rotation']),
                                (size[1], size[0], size[2]), inst['token']))
        info = {
            'dataset': 'nuscenes', 'version': tables.version, 'scene_name': scene_name,
            'scene_token': scene['token'], 'log_token': scene.get('log_token'),
            'sample_token': f.sample['token'], 'frame_idx': f.index, 'is_key_frame': True,
            'timestamp_us': f.t_us, 'cameras': list(NUSCENES_CAMERAS),
            'camera_sample_data': {ch: f.cameras[ch]['token'] for ch in NUSCENES_CAMERAS},
            'camera_timestamps_us': {ch: int(f.cameras[ch]['timestamp'])
                                     for ch in NUSCENES_CAMERAS},
            'lidar_sample_data': f.lidar['token'] if f.lidar is not None else None,
            'ego_pose_sample_data': f.ref['token'],
            'ego_motion_source': src, 'can_time_offset_us': can_offset if src == 'can_bus'
            else None,
            'command': cmd, 'command_name': COMMAND_NAMES[cmd], 'command_source': cmd_source,
            'command_is_gt_derived': cmd_source == 'gt_future_vad_rule',
            'command_lateral_offset_m': offset_m[0] if offset_m else None,
            'future_steps': FUTURE_STEPS, 'valid_future_steps': len(futures),
            'future_sample_tokens': [g.sample['token']
                                     for g in frames[f.index + 1:f.index + 1 + FUTURE_STEPS]],
            'annotations': len(anns),
        }
        frame_infos.append(info)
        text = json.dumps(plain(info), sort_keys=True)
        plan.add(t_ns, DATASET_FRAME, lambda s=text: make_string(s))
        plan.add(t_ns, EGO_ODOM, lambda t=t_ns, f=f, lin=lin, ang=ang: make_odometry(
            t, MAP_FRAME, BASE_FRAME, f.translation, matrix_to_quat(f.rotation), lin, ang))
        plan.add(t_ns, EGO_ACCEL, lambda t=t_ns, acc=acc: make_accel(t, BASE_FRAME, acc))
        plan.add(t_ns, EGO_COMMAND, lambda c=cmd: make_uint8(c))
        plan.add(t_ns, GT_EGO_FUTURE, lambda t=t_ns, fut=futures: make_path(
            t, BASE_FRAME, [(tu * 1000, xyz, q) for tu, xyz, q in fut]))
        plan.add(t_ns, GT_BOXES, lambda t=t_ns, src=markers_src: make_marker_array(
            [make_delete_all_marker(t, MAP_FRAME)] + [
                make_marker(t, MAP_FRAME, ns=name, marker_id=mid, translation=trans,
                            q_wxyz=rot, scale=scale, rgba=_colour(name), text=inst)
                for name, mid, trans, rot, scale, inst in src]))

    # -- transforms ----------------------------------------------------------------------------
    for t_us, (trans, rot) in tf_poses.items():
        t_ns = t_us * 1000
        plan.add(t_ns, TF, lambda t=t_ns, tr=trans, r=rot: make_tf_message([make_transform(
            t, MAP_FRAME, BASE_FRAME, tr, matrix_to_quat(r))]))
    t0 = min(e[0] for e in plan.events)
    statics = []
    for channel in (*NUSCENES_CAMERAS, LIDAR_CHANNEL):
        if channel in calib:
            trans, rot, _ = calib[channel]
            statics.append((camera_frame_id(channel), trans, matrix_to_quat(rot)))
    plan.add(t0, TF_STATIC, lambda: make_tf_message(
        [make_transform(t0, BASE_FRAME, child, tr, q) for child, tr, q in statics]))

    report = SceneReport(scene_name=scene_name, path=Path(), key_frames=len(frames),
                         images=len(images), ego_motion_source=ego_source,
                         ego_motion_detail=detail, command_source=command_source)
    return plan.ordered(), report, frame_infos


def convert_scene(tables: NuScenesTables, scene_name: str, out, *, storage: str = 'mcap',
                  compress: str = 'none', sweeps: bool = False, lidar: bool = False,
                  overwrite: bool = False, progress: bool = False) -> SceneReport:
    """Convert one scene into the bag folder ``<out>/<scene_name>`` (atomically).

    Args:
        tables: loaded tables.
        scene_name: e.g. 'scene-0103'.
        out: folder that receives the bag folder.
        storage: 'mcap' or 'sqlite3'.
        compress: 'none' or 'zstd'.
        sweeps: write every camera sweep, not only key frames.
        lidar: write LIDAR_TOP point clouds at key frames.
        overwrite: replace an existing bag.
        progress: tqdm bar over the messages.

    Returns:
        the scene's :class:`SceneReport`.

    Raises:
        BagError: for dataset problems (before anything is written) or write errors;
            a failed conversion leaves no bag folder.
    """
    events, report, _ = plan_scene(tables, scene_name, sweeps=sweeps, lidar=lidar)
    path = Path(out) / scene_name
    with BagWriter(path, storage=storage, compress=compress, overwrite=overwrite) as bag:
        for t_ns, _, _, topic, build in tqdm(events, desc=scene_name, unit='msg',
                                             disable=not progress, leave=False):
            bag.write(topic, build(), t_ns)
    report.path = path
    report.messages = dict(bag.counts)
    return report


def convert(dataroot, version: str, out, *, scenes=None, storage: str = 'mcap',
            compress: str = 'none', sweeps: bool = False, lidar: bool = False,
            overwrite: bool = False, progress: bool = False,
            on_scene: Optional[Callable] = None) -> list:
    """Convert several scenes (default: every scene of the version), one bag each.

    Args:
        dataroot: nuScenes root.
        version: table folder, e.g. 'v1.0-mini'.
        out: folder that receives one bag folder per scene.
        scenes: scene names; None or empty converts every scene of the version.
        storage: 'mcap' or 'sqlite3'.
        compress: 'none' or 'zstd'.
        sweeps: write every camera sweep, not only key frames.
        lidar: write LIDAR_TOP point clouds at key frames.
        overwrite: replace existing bags.
        progress: tqdm bars over scenes and messages.
        on_scene: called with each :class:`SceneReport` as soon as its bag is complete.

    Returns:
        list of :class:`SceneReport`.
    """
    tables = NuScenesTables(dataroot, version)
    names = list(scenes) if scenes else [r['name'] for r in tables.rows['scene']]
    for name in names:
        tables.scene(name)  # fail early on an unknown name
    reports = []
    for name in tqdm(names, desc='scenes', unit='scene', disable=not progress or len(names) < 2):
        report = convert_scene(tables, name, out, storage=storage, compress=compress,
                               sweeps=sweeps, lidar=lidar, overwrite=overwrite,
                               progress=progress)
        reports.append(report)
        if on_scene is not None:
            on_scene(report)
    return reports


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``nuscenes_to_bag``."""
    parser = argparse.ArgumentParser(
        prog='nuscenes_to_bag',
        description='Convert nuScenes scenes into rosbag2 bags (one folder per scene, named '
                    'after it) with camera images, camera infos, /tf, /tf_static, ego '
                    'odometry/acceleration (CAN bus, else finite differences), the GT-derived '
                    'driving command, the 3 s ego future, GT boxes and frame tokens. Reads '
                    'the JSON tables directly; the nuscenes-devkit is not needed.',
        epilog='Example: nuscenes_to_bag --dataroot /data/nuscenes --version v1.0-mini '
               '--out bags --scene scene-0103 --sweeps')
    parser.add_argument('--dataroot', required=True, type=Path,
                        help='nuScenes root holding <version>/, samples/, sweeps/, can_bus/')
    parser.add_argument('--version', default='v1.0-mini',
                        help='table folder (default: %(default)s)')
    parser.add_argument('--out', required=True, type=Path,
                        help='folder that receives one bag folder per scene')
    parser.add_argument('--scene', nargs='+', metavar='NAME',
                        help='scene names to convert (default: every scene of the version)')
    parser.add_argument('--sweeps', action='store_true',
                        help='write every ~12 Hz camera sweep, not only the 2 Hz key frames')
    parser.add_argument('--lidar', action='store_true',
                        help='also write LIDAR_TOP point clouds at key frames')
    add_output_arguments(parser)
    return parser


def main(argv: Optional[list] = None) -> int:
    """Command-line entry point of ``nuscenes_to_bag``; returns the exit code."""
    args = build_parser().parse_args(argv)

    def report(rep: SceneReport) -> None:
        total = sum(rep.messages.values())
        print(f'{rep.scene_name}: {rep.key_frames} key frames, {rep.images} images, '
              f'{total} messages -> {rep.path}')
        print(f'{rep.scene_name}: ego motion ({rep.ego_motion_source}) from '
              f'{rep.ego_motion_detail}')
        print(f'{rep.scene_name}: driving command: {rep.command_source} (derived from the GT '
              'future, not available to a live system)')
        sys.stdout.flush()

    def body() -> int:
        reports = convert(args.dataroot, args.version, args.out, scenes=args.scene,
                          storage=args.storage, compress=args.compress, sweeps=args.sweeps,
                          lidar=args.lidar, overwrite=args.overwrite,
                          progress=not args.no_progress, on_scene=report)
        print(f'converted {len(reports)} scene(s) into {args.out}')
        return 0

    return run_main('nuscenes_to_bag', body)


if __name__ == '__main__':
    sys.exit(main())
