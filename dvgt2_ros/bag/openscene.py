# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Convert OpenScene / NAVSIM logs into rosbag2 bags (``openscene_to_bag``), one bag per log.

Input (datasets.md section 2): ``<data-root>/navsim_logs/<split>/<log>.pkl`` is a time-sorted
list of 2 Hz frame dicts; camera JPEGs live at ``<data-root>/sensor_blobs/<split>/<data_path>``
(``data_path`` = ``<log>/CAM_*/<hex>.jpg``). Keys read per frame: ``token, timestamp`` (us),
``log_name, scene_token, frame_idx, ego2global_translation, ego2global_rotation`` (w, x, y,
z), ``ego_dynamic_state`` ([vx, vy, ax, ay], ego frame), ``driving_command`` (one-hot [left,
forward, right, unknown]), ``lidar2ego_translation, lidar2ego_rotation`` and ``cams{CAM_*:
{data_path, sensor2lidar_rotation (3x3), sensor2lidar_translation, cam_intrinsic (3x3),
distortion (k1 k2 p1 p2 k3)}}`` for all 8 cameras; optional: ``scene_name, log_token,
map_location, roadblock_ids``.

Output topics (log time = header stamp = frame timestamp):

* ``/<cam>/image_raw/compressed`` sensor_msgs/CompressedImage (original JPEG bytes; the images
  are distorted) and ``/<cam>/camera_info`` (K, plumb_bob D from ``distortion``, R = I,
  P = [K | 0], width/height from the JPEG header), frame id = lower-case channel;
* ``/tf_static`` once: base_link -> lidar (lidar2ego) and lidar -> every camera
  (sensor2lidar), which must not change within the log;
* ``/tf`` map -> base_link (ego2global), ``/ego/odom`` (pose in map, twist from
  ego_dynamic_state in base_link; no yaw rate is recorded, so twist.angular is zero),
  ``/ego/accel`` (ego_dynamic_state[2:4]), ``/ego/command`` (argmax of driving_command,
  NAVSIM order = the COMMAND_* constants), ``/ground_truth/ego_future`` (next 8 frames = 4 s
  in the current base_link, fewer at the log end or before a gap), ``/dataset/frame`` JSON.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import json
from pathlib import Path
import pickle
import sys
from typing import Callable, Optional

from dvgt2_ros.bag.builders import make_accel, make_camera_info, make_compressed_image
from dvgt2_ros.bag.builders import make_odometry, make_path, make_string, make_tf_message
from dvgt2_ros.bag.builders import make_transform, make_uint8
from dvgt2_ros.bag.errors import BagError
from dvgt2_ros.bag.topics import BASE_FRAME, camera_frame_id, camera_info_topic
from dvgt2_ros.bag.topics import COMMAND_LEFT, COMMAND_RIGHT, COMMAND_STRAIGHT, COMMAND_UNKNOWN
from dvgt2_ros.bag.topics import DATASET_FRAME, EGO_ACCEL, EGO_COMMAND, EGO_ODOM
from dvgt2_ros.bag.topics import GT_EGO_FUTURE, MAP_FRAME, OPENSCENE_CAMERAS
from dvgt2_ros.bag.topics import openscene_image_topic, TF, TF_STATIC
from dvgt2_ros.bag.writer import add_output_arguments, BagWriter
from dvgt2_ros.cli import run_main
from dvgt2_ros.geometry import matrix_to_quat, quat_to_matrix
from dvgt2_ros.json_io import plain
import numpy as np
from PIL import Image, UnidentifiedImageError
from tqdm import tqdm

LIDAR_FRAME = 'lidar'
FUTURE_STEPS = 8                 # NAVSIM: 8 poses at 0.5 s = 4 s
FRAME_INTERVAL_US = 500_000
FRAME_TOLERANCE_US = 100_000     # a future step must lie within 0.1 s of k * 0.5 s
EXTRINSIC_ATOL = 1e-6
FRAME_KEYS = ('token', 'timestamp', 'log_name', 'scene_token', 'frame_idx',
              'ego2global_translation', 'ego2global_rotation', 'ego_dynamic_state',
              'driving_command', 'lidar2ego_translation', 'lidar2ego_rotation', 'cams')
CAMERA_KEYS = ('data_path', 'sensor2lidar_rotation', 'sensor2lidar_translation',
               'cam_intrinsic', 'distortion')
COMMAND_NAMES = {COMMAND_LEFT: 'left', COMMAND_STRAIGHT: 'straight', COMMAND_RIGHT: 'right',
                 COMMAND_UNKNOWN: 'unknown'}
_RANK = {TF_STATIC: 0, TF: 1, DATASET_FRAME: 2, EGO_ODOM: 3, EGO_ACCEL: 4, EGO_COMMAND: 5,
         GT_EGO_FUTURE: 6}


class _Log:
    """One log's frames with the checks and conversions shared by the message builders."""

    def __init__(self, pkl: Path):
        self.pkl = pkl
        try:
            with open(pkl, 'rb') as f:
                frames = pickle.load(f)  # trusted dataset file
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError,
                ModuleNotFoundError) as err:
            raise BagError(f'{str(pkl)!r}: cannot unpickle the log: {err}') from err
        if not isinstance(frames, list) or not frames:
            raise BagError(f'{str(pkl)!r}: expected a non-empty list of frame dicts')
        self.frames = frames
        for i, frame in enumerate(frames):
            self._check_keys(i, frame)
        times = [int(self.value(i, 'timestamp')) for i in range(len(frames))]
        for i in range(1, len(times)):
            if times[i] <= times[i - 1]:
                raise BagError(f'{str(pkl)!r}: frame {i} (token {frames[i]["token"]!r}) '
                               f'timestamp {times[i]!r} is not after frame {i - 1} '
                               f'({times[i - 1]!r})')
        self.times_us = times

    def where(self, i: int) -> str:
        """Describe frame ``i`` for error messages."""
        return f'{str(self.pkl)!r}: frame {i} (token {self.frames[i].get("token")!r})'

    def _check_keys(self, i: int, frame) -> None:
        if not isinstance(frame, dict):
            raise BagError(f'{str(self.pkl)!r}: frame {i} is a {type(frame).__name__}, '
                           'not a dict')
        for key in FRAME_KEYS:
            if key not in frame:
                raise BagError(f'{self.where(i)} has no key {key!r}')
        cams = frame['cams']
        if not isinstance(cams, dict):
            raise BagError(f'{self.where(i)} key {"cams"!r} is not a dict')
        for cam in OPENSCENE_CAMERAS:
            if cam not in cams:
                raise BagError(f'{self.where(i)} key {"cams"!r} has no camera {cam!r} '
                               f'(all 8 are required: {list(OPENSCENE_CAMERAS)})')
            for key in CAMERA_KEYS:
                if key not in cams[cam]:
                    raise BagError(f'{self.where(i)} cams[{cam!r}] has no key {key!r}')

    def value(self, i: int, key: str):
        """Return frame ``i``'s value of ``key`` (present by construction)."""
        return self.frames[i][key]

    def array(self, i: int, key: str, shape: tuple, cam: Optional[str] = None) -> np.ndarray:
        """Return a float64 array of a frame (or camera) key, checked against ``shape``.

        Raises:
            BagError: naming the frame and key for a wrong shape or non-numbers.
        """
        raw = self.frames[i]['cams'][cam][key] if cam else self.frames[i][key]
        name = f'cams[{cam!r}][{key!r}]' if cam else repr(key)
        try:
            arr = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError):
            raise BagError(f'{self.where(i)} key {name} is not numeric: {raw!r}') from None
        if arr.shape != shape or not np.all(np.isfinite(arr)):
            raise BagError(f'{self.where(i)} key {name} must be finite with shape {shape}, '
                           f'got {arr.tolist()!r}')
        return arr

    def pose(self, i: int) -> tuple:
        """Return (translation [3], rotation [3, 3]) of ego -> map (ego2global)."""
        return (self.array(i, 'ego2global_translation', (3,)),
                self._rot(i, 'ego2global_rotation'))

    def _rot(self, i: int, key: str) -> np.ndarray:
        try:
            return quat_to_matrix(self.array(i, key, (4,)))
        except BagError as err:
            raise BagError(f'{self.where(i)} key {key!r}: {err}') from None

    def lidar2ego(self, i: int) -> tuple:
        """Return (translation [3], rotation [3, 3]) of lidar -> base_link."""
        return self.array(i, 'lidar2ego_translation', (3,)), self._rot(i, 'lidar2ego_rotation')

    def sensor2lidar(self, i: int, cam: str) -> tuple:
        """Return (translation [3], rotation [3, 3]) of camera (optical) -> lidar."""
        rot = self.array(i, 'sensor2lidar_rotation', (3, 3), cam)
        try:
            matrix_to_quat(rot)
        except BagError as err:
            raise BagError(f'{self.where(i)} cams[{cam!r}][{"sensor2lidar_rotation"!r}]: '
                           f'{err}') from None
        return self.array(i, 'sensor2lidar_translation', (3,), cam), rot

    def command(self, i: int) -> int:
        """Return the NAVSIM command index: argmax of the one-hot, unknown when all are zero."""
        onehot = self.array(i, 'driving_command', (4,))
        if not np.any(onehot > 0):
            return COMMAND_UNKNOWN
        return int(np.argmax(onehot))


def _check_static(log: _Log) -> tuple:
    """Return the log's lidar2ego and per-camera sensor2lidar, checked constant over frames.

    Raises:
        BagError: naming the frame and key where an extrinsic changes.
    """
    l2e = log.lidar2ego(0)
    s2l = {cam: log.sensor2lidar(0, cam) for cam in OPENSCENE_CAMERAS}
    for i in range(1, len(log.frames)):
        t, r = log.lidar2ego(i)
        for key, a, b in (('lidar2ego_translation', t, l2e[0]),
                          ('lidar2ego_rotation', r, l2e[1])):
            if not np.allclose(a, b, atol=EXTRINSIC_ATOL):
                raise BagError(f'{log.where(i)} key {key!r} changes within the log '
                               f'(/tf_static needs a constant extrinsic)')
        for cam in OPENSCENE_CAMERAS:
            t, r = log.sensor2lidar(i, cam)
            for key, a, b in (('sensor2lidar_translation', t, s2l[cam][0]),
                              ('sensor2lidar_rotation', r, s2l[cam][1])):
                if not np.allclose(a, b, atol=EXTRINSIC_ATOL):
                    raise BagError(f'{log.where(i)} cams[{cam!r}][{key!r}] changes within '
                                   f'the log (/tf_static needs a constant extrinsic)')
    return l2e, s2l


def jpeg_size(path: Path) -> tuple:
    """Return (width, height) from a JPEG header (the pixels are not decoded).

    Raises:
        BagError: for a missing file or one that is not a JPEG.
    """
    try:
        with Image.open(path) as img:
            if img.format != 'JPEG':
                raise BagError(f'{str(path)!r}: not a JPEG (found {img.format!r})')
            return img.size
    except FileNotFoundError:
        raise BagError(f'{str(path)!r}: missing image') from None
    except (OSError, UnidentifiedImageError) as err:
        raise BagError(f'{str(path)!r}: cannot read the JPEG header: {err}') from err


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as err:
        raise BagError(f'{str(path)!r}: cannot read image: {err.strerror}') from err


def _future(log: _Log, i: int, poses: list) -> list:
    """Next up to 8 frames of frame ``i`` in its base_link, stopping at a gap in the log."""
    t0, r0 = poses[i]
    out = []
    for step in range(1, FUTURE_STEPS + 1):
        j = i + step
        if j >= len(poses):
            break
        if abs(log.times_us[j] - log.times_us[i] - step * FRAME_INTERVAL_US) > FRAME_TOLERANCE_US:
            break
        tj, rj = poses[j]
        out.append((log.times_us[j], r0.T @ (tj - t0), matrix_to_quat(r0.T @ rj)))
    return out


@dataclass
class LogReport:
    """Summary of one converted log."""

    log_name: str
    path: Path
    frames: int
    images: int
    messages: dict = field(default_factory=dict)


def plan_log(data_root, split: str, log_name: str) -> tuple:
    """Build the time-ordered message plan of one log without writing anything.

    Every key, extrinsic and JPEG header is checked first.

    Returns:
        (events [(t_ns, rank, seq, topic, build)], LogReport without path/messages,
        frame JSON list).

    Raises:
        BagError: naming the pkl, frame and key (or the image file) of any problem.
    """
    root = Path(data_root)
    pkl = root / 'navsim_logs' / split / f'{log_name}.pkl'
    if not pkl.is_file():
        raise BagError(f'{str(pkl)!r}: log not found (check --data-root, --split, --log)')
    log = _Log(pkl)
    blobs = root / 'sensor_blobs' / split
    l2e, s2l = _check_static(log)
    poses = [log.pose(i) for i in range(len(log.frames))]
    events: list = []

    def add(t_ns: int, topic: str, build: Callable, rank: Optional[int] = None) -> None:
        events.append((int(t_ns), _RANK.get(topic, 8) if rank is None else rank, len(events),
                       topic, build))

    images = 0
    infos = []
    for i, frame in enumerate(log.frames):
        t_ns = log.times_us[i] * 1000
        trans, rot = poses[i]
        quat = matrix_to_quat(rot)
        for cam in OPENSCENE_CAMERAS:
            spec = frame['cams'][cam]
            path = blobs / str(spec['data_path'])
            width, height = jpeg_size(path)
            k = log.array(i, 'cam_intrinsic', (3, 3), cam)
            d = log.array(i, 'distortion', (5,), cam)
            fid = camera_frame_id(cam)
            add(t_ns, camera_info_topic(cam), lambda t=t_ns, f=fid, w=width, h=height, k=k, d=d:
                make_camera_info(t, f, w, h, k, d), rank=10)
            add(t_ns, openscene_image_topic(cam), lambda t=t_ns, f=fid, p=path:
                make_compressed_image(t, f, _read_bytes(p), 'jpeg'), rank=11)
            images += 1
        dyn = log.array(i, 'ego_dynamic_state', (4,))
        cmd = log.command(i)
        futures = _future(log, i, poses)
        info = {
            'dataset': 'openscene', 'split': split, 'log_name': str(frame['log_name']),
            'log_token': frame.get('log_token'), 'scene_name': frame.get('scene_name'),
            'scene_token': frame['scene_token'], 'token': frame['token'],
            'frame_idx': frame['frame_idx'], 'index_in_log': i, 'is_key_frame': True,
            'timestamp_us': log.times_us[i], 'map_location': frame.get('map_location'),
            'cameras': list(OPENSCENE_CAMERAS),
            'camera_files': {cam: str(frame['cams'][cam]['data_path'])
                             for cam in OPENSCENE_CAMERAS},
            'ego_motion_source': 'ego_dynamic_state', 'command': cmd,
            'command_name': COMMAND_NAMES[cmd], 'command_source': 'driving_command',
            'command_is_gt_derived': False, 'future_steps': FUTURE_STEPS,
            'valid_future_steps': len(futures),
            'future_tokens': [log.frames[i + s + 1]['token'] for s in range(len(futures))],
        }
        infos.append(info)
        text = json.dumps(plain(info), sort_keys=True)
        add(t_ns, TF, lambda t=t_ns, tr=trans, q=quat: make_tf_message(
            [make_transform(t, MAP_FRAME, BASE_FRAME, tr, q)]))
        add(t_ns, DATASET_FRAME, lambda s=text: make_string(s))
        add(t_ns, EGO_ODOM, lambda t=t_ns, tr=trans, q=quat, v=dyn: make_odometry(
            t, MAP_FRAME, BASE_FRAME, tr, q, (v[0], v[1], 0.0), (0.0, 0.0, 0.0)))
        add(t_ns, EGO_ACCEL, lambda t=t_ns, v=dyn: make_accel(t, BASE_FRAME, (v[2], v[3], 0.0)))
        add(t_ns, EGO_COMMAND, lambda c=cmd: make_uint8(c))
        add(t_ns, GT_EGO_FUTURE, lambda t=t_ns, fut=futures: make_path(
            t, BASE_FRAME, [(tu * 1000, xyz, q) for tu, xyz, q in fut]))

    t0 = log.times_us[0] * 1000
    statics = [(BASE_FRAME, LIDAR_FRAME, l2e[0], matrix_to_quat(l2e[1]))]
    statics += [(LIDAR_FRAME, camera_frame_id(cam), s2l[cam][0], matrix_to_quat(s2l[cam][1]))
                for cam in OPENSCENE_CAMERAS]
    add(t0, TF_STATIC, lambda: make_tf_message(
        [make_transform(t0, parent, child, tr, q) for parent, child, tr, q in statics]))
    events.sort(key=lambda e: e[:3])
    report = LogReport(log_name=log_name, path=Path(), frames=len(log.frames), images=images)
    return events, report, infos


def convert_log(data_root, split: str, log_name: str, out, *, storage: str = 'mcap',
                compress: str = 'none', overwrite: bool = False,
                progress: bool = False) -> LogReport:
    """Convert one log into the bag folder ``<out>/<log_name>`` (atomically).

    Args:
        data_root: folder holding navsim_logs/ and sensor_blobs/.
        split: split name, e.g. 'mini'.
        log_name: pkl stem, also the bag folder name.
        out: folder that receives the bag folder.
        storage: 'mcap' or 'sqlite3'.
        compress: 'none' or 'zstd'.
        overwrite: replace an existing bag.
        progress: tqdm bar over the messages.

    Returns:
        the log's :class:`LogReport`.

    Raises:
        BagError: for dataset problems (before anything is written) or write errors;
            a failed conversion leaves no bag folder.
    """
    events, report, _ = plan_log(data_root, split, log_name)
    path = Path(out) / log_name
    with BagWriter(path, storage=storage, compress=compress, overwrite=overwrite) as bag:
        for t_ns, _, _, topic, build in tqdm(events, desc=log_name, unit='msg',
                                             disable=not progress, leave=False):
            bag.write(topic, build(), t_ns)
    report.path = path
    report.messages = dict(bag.counts)
    return report


def list_logs(data_root, split: str) -> list:
    """Names of the logs of a split (the pkl stems, sorted).

    Raises:
        BagError: if the split folder does not exist or holds no pkl.
    """
    folder = Path(data_root) / 'navsim_logs' / split
    if not folder.is_dir():
        raise BagError(f'{str(folder)!r}: split folder not found (check --data-root, --split)')
    names = sorted(p.stem for p in folder.glob('*.pkl'))
    if not names:
        raise BagError(f'{str(folder)!r}: no .pkl logs')
    return names


def convert(data_root, split: str, out, *, logs=None, storage: str = 'mcap',
            compress: str = 'none', overwrite: bool = False, progress: bool = False,
            on_log: Optional[Callable] = None) -> list:
    """Convert several logs of a split (default: all), one bag each.

    Args:
        data_root: folder holding navsim_logs/ and sensor_blobs/.
        split: split name, e.g. 'mini'.
        out: folder that receives one bag folder per log.
        logs: log names; None or empty converts every pkl of the split.
        storage: 'mcap' or 'sqlite3'.
        compress: 'none' or 'zstd'.
        overwrite: replace existing bags.
        progress: tqdm bars over logs and messages.
        on_log: called with each :class:`LogReport` as soon as its bag is complete.

    Returns:
        list of :class:`LogReport`.
    """
    names = list(logs) if logs else list_logs(data_root, split)
    reports = []
    for name in tqdm(names, desc='logs', unit='log', disable=not progress or len(names) < 2):
        report = convert_log(data_root, split, name, out, storage=storage, compress=compress,
                             overwrite=overwrite, progress=progress)
        reports.append(report)
        if on_log is not None:
            on_log(report)
    return reports


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``openscene_to_bag``."""
    parser = argparse.ArgumentParser(
        prog='openscene_to_bag',
        description='Convert OpenScene / NAVSIM logs (navsim_logs/<split>/<log>.pkl + '
                    'sensor_blobs/<split>/) into rosbag2 bags, one folder per log named after '
                    'it: 8 distorted camera JPEGs with CameraInfo (plumb_bob), /tf_static '
                    '(lidar2ego, sensor2lidar), /tf, ego odometry/acceleration, the NAVSIM '
                    'driving command, the 4 s ego future and frame tokens.',
        epilog='Example: openscene_to_bag --data-root $OPENSCENE_DATA_ROOT --split mini '
               '--out bags --log 2021.05.12.22.00.38_veh-35_01008_01518')
    parser.add_argument('--data-root', required=True, type=Path,
                        help='folder holding navsim_logs/ and sensor_blobs/')
    parser.add_argument('--split', required=True, help='split name, e.g. mini, trainval, test')
    parser.add_argument('--out', required=True, type=Path,
                        help='folder that receives one bag folder per log')
    parser.add_argument('--log', nargs='+', metavar='NAME',
                        help='log names (pkl stems) to convert (default: every log of the split)')
    add_output_arguments(parser)
    return parser


def main(argv: Optional[list] = None) -> int:
    """Command-line entry point of ``openscene_to_bag``; returns the exit code."""
    args = build_parser().parse_args(argv)

    def report(rep: LogReport) -> None:
        print(f'{rep.log_name}: {rep.frames} frames, {rep.images} images, '
              f'{sum(rep.messages.values())} messages -> {rep.path}')
        sys.stdout.flush()

    def body() -> int:
        reports = convert(args.data_root, args.split, args.out, logs=args.log,
                          storage=args.storage, compress=args.compress,
                          overwrite=args.overwrite, progress=not args.no_progress, on_log=report)
        print(f'converted {len(reports)} log(s) into {args.out}')
        return 0

    return run_main('openscene_to_bag', body)


if __name__ == '__main__':
    sys.exit(main())
