# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Atomic rosbag2 writing on ``rosbags`` plus small builders for Jazzy messages.

:class:`BagWriter` wraps ``rosbags.rosbag2.Writer`` (metadata version 9, what Jazzy's rosbag2
writes and reads) so that a bag only ever appears under its final name once it is complete:
it writes into a hidden staging folder ``<parent>/.<name>.partial/<name>`` and renames the
inner folder to ``<parent>/<name>`` after a successful close. On any exception (including
``KeyboardInterrupt``) the staging folder is removed and the error re-raised, so a failed or
interrupted conversion leaves nothing that looks like a bag.

The ``make_*`` builders return rosbags dataclasses of ``get_typestore(Stores.ROS2_JAZZY)``;
rotations are passed as quaternions in the datasets' (w, x, y, z) order and converted to the
ROS (x, y, z, w) order here. Times are integer nanoseconds. The module also holds the few
rigid-transform helpers the converters share (quaternion <-> rotation matrix).

No rclpy import: this runs without a ROS graph.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import os
from pathlib import Path
import shutil
import signal
import sys
from typing import Callable, Iterable, Mapping, Optional, Sequence

from dvgt2_ros.bag.errors import BagError
from dvgt2_ros.bag.topics import TF_STATIC
import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2 import WriterError
from rosbags.typesys import get_typestore, Stores

BAG_VERSION = 9
STORAGES = ('mcap', 'sqlite3')
COMPRESSIONS = ('none', 'zstd')
_STORAGE_PLUGINS = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}

# Topics that get a latched (transient-local, depth 1) offered QoS profile in metadata.yaml.
LATCHED_TOPICS = (TF_STATIC,)

IDENTITY_WXYZ = (1.0, 0.0, 0.0, 0.0)


@functools.lru_cache(maxsize=1)
def typestore():
    """Return the shared ROS 2 Jazzy typestore of rosbags (built once, ~0.2 s)."""
    return get_typestore(Stores.ROS2_JAZZY)


def latched_qos() -> Qos:
    """Return the offered QoS of a latched topic: reliable, transient local, keep last 1."""
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


class BagWriter:
    """Write one rosbag2 bag atomically (version 9; MCAP or sqlite3; optional zstd).

    Use as a context manager (or :meth:`start`, then :meth:`close` / :meth:`abort`)::

        with BagWriter(out / 'scene-0103', storage='mcap') as bag:
            bag.write('/tf', msg, t_ns)

    Connections are created on first use of a topic (message type from the message itself);
    topics in ``latched_topics`` get :func:`latched_qos` as offered QoS profile, every other
    topic none (``ros2 bag play`` then uses its default).

    ``compress='zstd'`` selects rosbag2 STORAGE compression for MCAP (zstd chunks, readable by
    every MCAP reader). The sqlite3 plug-in has no storage-side compression, so there it falls
    back to rosbag2's per-MESSAGE zstd mode (which ``ros2 bag play`` also reads).

    Args:
        path: final bag folder; its parent is created if needed.
        storage: 'mcap' (default) or 'sqlite3'.
        compress: 'none' (default) or 'zstd'.
        overwrite: replace an existing bag at ``path`` (only after the new one is complete).
        latched_topics: topics offered as transient local, depth 1.

    Raises:
        BagError: on a bad option, an existing bag without ``overwrite``, or a write error.
    """

    def __init__(self, path, *, storage: str = 'mcap', compress: str = 'none',
                 overwrite: bool = False, latched_topics: Sequence[str] = LATCHED_TOPICS):
        if storage not in STORAGES:
            raise BagError(f'unknown storage {storage!r}; expected one of {STORAGES}')
        if compress not in COMPRESSIONS:
            raise BagError(f'unknown compression {compress!r}; expected one of {COMPRESSIONS}')
        self.path = Path(path)
        if not self.path.name or self.path.name.startswith('.'):
            raise BagError(f'bag path {str(self.path)!r} needs a plain (non-hidden) folder name')
        self.storage = storage
        self.compress = compress
        self.overwrite = overwrite
        self.latched_topics = frozenset(latched_topics)
        self.staging = self.path.parent / f'.{self.path.name}.partial'
        self.counts: dict[str, int] = {}
        self._writer: Optional[Writer] = None
        self._connections: dict[str, object] = {}

    # -- life cycle ---------------------------------------------------------------------------

    def start(self) -> 'BagWriter':
        """Create the staging folder and open the rosbags writer.

        Returns:
            self.

        Raises:
            BagError: if the bag exists and ``overwrite`` is false, or opening fails.
        """
        if self._writer is not None:
            raise BagError(f'bag {str(self.path)!r} is already open')
        if self.path.exists() and not self.overwrite:
            raise BagError(f'{str(self.path)!r} exists already; pass overwrite=True '
                           '(--overwrite) to replace it')
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if self.staging.exists():  # left over from an interrupted run of ours
                shutil.rmtree(self.staging)
            self.staging.mkdir()
            writer = Writer(self.staging / self.path.name, version=BAG_VERSION,
                            storage_plugin=_STORAGE_PLUGINS[self.storage])
            if self.compress == 'zstd':
                mode = CompressionMode.MESSAGE
                if self.storage == 'mcap':
                    mode = CompressionMode.STORAGE
                writer.set_compression(mode, CompressionFormat.ZSTD)
            writer.open()
        except (OSError, WriterError) as err:
            shutil.rmtree(self.staging, ignore_errors=True)
            raise BagError(f'cannot open bag {str(self.path)!r}: {err}') from err
        self._writer = writer
        return self

    def close(self) -> Path:
        """Finish the bag (writes metadata.yaml) and move it to its final name.

        Returns:
            the final bag folder.

        Raises:
            BagError: if closing or renaming fails (the staging folder is then removed).
        """
        writer, self._writer = self._writer, None
        if writer is None:
            raise BagError(f'bag {str(self.path)!r} is not open')
        try:
            writer.close()
            built = self.staging / self.path.name
            if self.path.exists():
                if not self.overwrite:  # appeared while we were writing
                    raise BagError(f'{str(self.path)!r} appeared while writing; not overwriting')
                old = self.path.parent / f'.{self.path.name}.old'
                shutil.rmtree(old, ignore_errors=True)
                os.replace(self.path, old)
                os.replace(built, self.path)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(built, self.path)
            self.staging.rmdir()
        except BaseException as err:
            shutil.rmtree(self.staging, ignore_errors=True)
            if isinstance(err, (OSError, WriterError)):
                raise BagError(f'cannot finish bag {str(self.path)!r}: {err}') from err
            raise
        return self.path

    def abort(self) -> None:
        """Drop everything written so far (the final path is left untouched)."""
        writer, self._writer = self._writer, None
        if writer is not None:
            with contextlib.suppress(Exception):  # best effort: the folder goes anyway
                writer.abort()
        shutil.rmtree(self.staging, ignore_errors=True)

    def __enter__(self) -> 'BagWriter':
        """Open the bag."""
        return self.start()

    def __exit__(self, exc_type, exc, tb) -> bool:
        """Close the bag on success; remove the staging folder on any exception."""
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False

    # -- writing ------------------------------------------------------------------------------

    def add_topic(self, topic: str, msgtype: str):
        """Create the connection of ``topic`` (idempotent).

        Args:
            topic: topic name.
            msgtype: 'pkg/msg/Type' of the Jazzy typestore.

        Returns:
            the rosbags connection.

        Raises:
            BagError: if the bag is not open or the topic was added with another type.
        """
        if self._writer is None:
            raise BagError(f'bag {str(self.path)!r} is not open')
        conn = self._connections.get(topic)
        if conn is not None:
            if conn.msgtype != msgtype:
                raise BagError(f'topic {topic!r} has type {conn.msgtype!r}, not {msgtype!r}')
            return conn
        qos = [latched_qos()] if topic in self.latched_topics else []
        try:
            conn = self._writer.add_connection(topic, msgtype, typestore=typestore(),
                                               offered_qos_profiles=qos)
        except (KeyError, WriterError) as err:
            raise BagError(f'cannot add topic {topic!r} of type {msgtype!r}: {err}') from err
        self._connections[topic] = conn
        self.counts[topic] = 0
        return conn

    def write(self, topic: str, msg, t_ns: int) -> None:
        """Serialise ``msg`` (a typestore dataclass) to CDR and write it at log time ``t_ns``.

        Args:
            topic: topic name.
            msg: rosbags message dataclass; its ``__msgtype__`` selects the type.
            t_ns: log time in nanoseconds (the converters pass the header stamp).
        """
        msgtype = msg.__msgtype__
        data = typestore().serialize_cdr(msg, msgtype)
        self.write_raw(topic, msgtype, data, t_ns)

    def write_raw(self, topic: str, msgtype: str, data, t_ns: int) -> None:
        """Write already serialised CDR bytes.

        Args:
            topic: topic name.
            msgtype: 'pkg/msg/Type'.
            data: CDR bytes.
            t_ns: log time in nanoseconds.
        """
        conn = self.add_topic(topic, msgtype)
        if t_ns < 0:
            raise BagError(f'negative log time {t_ns!r} on topic {topic!r}')
        try:
            self._writer.write(conn, int(t_ns), data)
        except WriterError as err:
            raise BagError(f'cannot write to {topic!r} in {str(self.path)!r}: {err}') from err
        self.counts[topic] += 1


# -- rigid transforms ---------------------------------------------------------------------------

def quat_to_matrix(q_wxyz) -> np.ndarray:
    """Rotation matrix of a quaternion (normalised first).

    Args:
        q_wxyz: [4] quaternion, (w, x, y, z).

    Returns:
        [3, 3] rotation matrix.

    Raises:
        BagError: for a zero or non-finite quaternion.
    """
    q = np.asarray(q_wxyz, dtype=np.float64).reshape(4)
    norm = np.linalg.norm(q)
    if not np.isfinite(norm) or norm < 1e-9:
        raise BagError(f'invalid quaternion {q.tolist()!r}')
    w, x, y, z = q / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(rot) -> np.ndarray:
    """Quaternion of a rotation matrix, with w >= 0.

    Args:
        rot: [3, 3] rotation matrix (orthonormal within 1e-3).

    Returns:
        [4] quaternion, (w, x, y, z).

    Raises:
        BagError: if ``rot`` is not a proper rotation.
    """
    m = np.asarray(rot, dtype=np.float64)
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise BagError(f'not a 3x3 rotation matrix: {m.tolist()!r}')
    if not np.allclose(m @ m.T, np.eye(3), atol=1e-3) or np.linalg.det(m) < 0:
        raise BagError(f'not a proper rotation matrix: {m.tolist()!r}')
    # Pick the numerically largest of w, x, y, z to divide by.
    diag = np.array([m.trace(), m[0, 0], m[1, 1], m[2, 2]])
    k = int(np.argmax(diag))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + m.trace())
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def yaw_to_quat(yaw: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of a rotation by ``yaw`` radians about +z."""
    return np.array([np.cos(yaw / 2.0), 0.0, 0.0, np.sin(yaw / 2.0)])


def quat_yaw(q_wxyz) -> float:
    """Heading (rotation about +z, radians) of a quaternion (w, x, y, z)."""
    rot = quat_to_matrix(q_wxyz)
    return float(np.arctan2(rot[1, 0], rot[0, 0]))


def transform_matrix(translation, q_wxyz) -> np.ndarray:
    """Homogeneous transform of a translation and rotation (parent <- child).

    Args:
        translation: [3] metres.
        q_wxyz: [4] quaternion (w, x, y, z).

    Returns:
        [4, 4] matrix.
    """
    out = np.eye(4)
    out[:3, :3] = quat_to_matrix(q_wxyz)
    out[:3, 3] = np.asarray(translation, dtype=np.float64).reshape(3)
    return out


def invert_transform(mat) -> np.ndarray:
    """Inverse of a rigid [4, 4] transform."""
    mat = np.asarray(mat, dtype=np.float64)
    out = np.eye(4)
    out[:3, :3] = mat[:3, :3].T
    out[:3, 3] = -mat[:3, :3].T @ mat[:3, 3]
    return out


# -- message builders ---------------------------------------------------------------------------

def _msg(name: str):
    return typestore().types[name]


def make_time(t_ns: int):
    """Return a builtin_interfaces/msg/Time of a nanosecond stamp."""
    t_ns = int(t_ns)
    return _msg('builtin_interfaces/msg/Time')(sec=t_ns // 1_000_000_000,
                                               nanosec=t_ns % 1_000_000_000)


def time_to_ns(stamp) -> int:
    """Nanoseconds of a builtin_interfaces/msg/Time."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def make_header(t_ns: int, frame_id: str):
    """Return a std_msgs/msg/Header."""
    return _msg('std_msgs/msg/Header')(stamp=make_time(t_ns), frame_id=frame_id)


def make_vector3(xyz=(0.0, 0.0, 0.0)):
    """Return a geometry_msgs/msg/Vector3."""
    x, y, z = (float(v) for v in xyz)
    return _msg('geometry_msgs/msg/Vector3')(x=x, y=y, z=z)


def make_quaternion(q_wxyz=IDENTITY_WXYZ):
    """Return a geometry_msgs/msg/Quaternion from (w, x, y, z)."""
    w, x, y, z = (float(v) for v in q_wxyz)
    return _msg('geometry_msgs/msg/Quaternion')(x=x, y=y, z=z, w=w)


def make_pose(translation=(0.0, 0.0, 0.0), q_wxyz=IDENTITY_WXYZ):
    """Return a geometry_msgs/msg/Pose."""
    x, y, z = (float(v) for v in translation)
    point = _msg('geometry_msgs/msg/Point')(x=x, y=y, z=z)
    return _msg('geometry_msgs/msg/Pose')(position=point, orientation=make_quaternion(q_wxyz))


def make_transform(t_ns: int, parent: str, child: str, translation, q_wxyz):
    """Return a geometry_msgs/msg/TransformStamped (``child`` expressed in ``parent``).

    Args:
        t_ns: stamp in nanoseconds.
        parent: header.frame_id.
        child: child_frame_id.
        translation: [3] metres, child origin in the parent frame.
        q_wxyz: [4] rotation parent <- child, (w, x, y, z).
    """
    transform = _msg('geometry_msgs/msg/Transform')(translation=make_vector3(translation),
                                                    rotation=make_quaternion(q_wxyz))
    return _msg('geometry_msgs/msg/TransformStamped')(header=make_header(t_ns, parent),
                                                      child_frame_id=child, transform=transform)


def make_tf_message(transforms: Iterable):
    """Return a tf2_msgs/msg/TFMessage.

    Raises:
        BagError: if a child frame appears twice (tf would see conflicting parents).
    """
    transforms = list(transforms)
    children = [t.child_frame_id for t in transforms]
    duplicates = sorted({c for c in children if children.count(c) > 1})
    if duplicates:
        raise BagError(f'duplicate child frames in one TFMessage: {duplicates!r}')
    return _msg('tf2_msgs/msg/TFMessage')(transforms=transforms)


def make_compressed_image(t_ns: int, frame_id: str, data: bytes, fmt: str = 'jpeg'):
    """Return a sensor_msgs/msg/CompressedImage holding ``data`` unchanged."""
    return _msg('sensor_msgs/msg/CompressedImage')(
        header=make_header(t_ns, frame_id), format=fmt,
        data=np.frombuffer(bytes(data), dtype=np.uint8))


def make_camera_info(t_ns: int, frame_id: str, width: int, height: int, k, d=None,
                     distortion_model: str = 'plumb_bob'):
    """Return a sensor_msgs/msg/CameraInfo with R = I and P = [K | 0].

    Args:
        t_ns: stamp in nanoseconds.
        frame_id: the camera's optical frame.
        width: image width, pixels.
        height: image height, pixels.
        k: [3, 3] intrinsic matrix, pixels.
        d: distortion coefficients (plumb_bob: k1 k2 p1 p2 k3); zeros when None.
        distortion_model: CameraInfo distortion model name.
    """
    k = np.asarray(k, dtype=np.float64).reshape(3, 3)
    d = np.zeros(5) if d is None else np.asarray(d, dtype=np.float64).reshape(-1)
    p = np.zeros((3, 4))
    p[:, :3] = k
    roi = _msg('sensor_msgs/msg/RegionOfInterest')(x_offset=0, y_offset=0, height=0, width=0,
                                                   do_rectify=False)
    return _msg('sensor_msgs/msg/CameraInfo')(
        header=make_header(t_ns, frame_id), height=int(height), width=int(width),
        distortion_model=distortion_model, d=d, k=k.reshape(9).copy(),
        r=np.eye(3).reshape(9), p=p.reshape(12), binning_x=0, binning_y=0, roi=roi)


def make_pose_stamped(t_ns: int, frame_id: str, translation, q_wxyz):
    """Return a geometry_msgs/msg/PoseStamped."""
    return _msg('geometry_msgs/msg/PoseStamped')(header=make_header(t_ns, frame_id),
                                                 pose=make_pose(translation, q_wxyz))


def make_path(t_ns: int, frame_id: str, poses: Iterable):
    """Return a nav_msgs/msg/Path.

    Args:
        t_ns: stamp of the path, nanoseconds.
        frame_id: frame of the path and of every pose.
        poses: iterable of (t_ns, translation [3], q_wxyz [4]); each pose keeps its own
            stamp and ``frame_id``.
    """
    items = [make_pose_stamped(t, frame_id, xyz, q) for t, xyz, q in poses]
    return _msg('nav_msgs/msg/Path')(header=make_header(t_ns, frame_id), poses=items)


def make_odometry(t_ns: int, frame_id: str, child_frame_id: str, translation, q_wxyz,
                  linear=(0.0, 0.0, 0.0), angular=(0.0, 0.0, 0.0)):
    """Return a nav_msgs/msg/Odometry: pose in ``frame_id``, twist in ``child_frame_id``.

    Covariances are zero (unknown).
    """
    pose = _msg('geometry_msgs/msg/PoseWithCovariance')(pose=make_pose(translation, q_wxyz),
                                                        covariance=np.zeros(36))
    twist = _msg('geometry_msgs/msg/Twist')(linear=make_vector3(linear),
                                            angular=make_vector3(angular))
    twist_cov = _msg('geometry_msgs/msg/TwistWithCovariance')(twist=twist,
                                                              covariance=np.zeros(36))
    return _msg('nav_msgs/msg/Odometry')(header=make_header(t_ns, frame_id),
                                         child_frame_id=child_frame_id, pose=pose,
                                         twist=twist_cov)


def make_accel(t_ns: int, frame_id: str, linear=(0.0, 0.0, 0.0), angular=(0.0, 0.0, 0.0)):
    """Return a geometry_msgs/msg/AccelStamped."""
    accel = _msg('geometry_msgs/msg/Accel')(linear=make_vector3(linear),
                                            angular=make_vector3(angular))
    return _msg('geometry_msgs/msg/AccelStamped')(header=make_header(t_ns, frame_id),
                                                  accel=accel)


def make_uint8(value: int):
    """Return a std_msgs/msg/UInt8."""
    value = int(value)
    if not 0 <= value <= 255:
        raise BagError(f'UInt8 value out of range: {value!r}')
    return _msg('std_msgs/msg/UInt8')(data=value)


def make_string(text: str):
    """Return a std_msgs/msg/String."""
    return _msg('std_msgs/msg/String')(data=str(text))


def make_color(rgba):
    """Return a std_msgs/msg/ColorRGBA from 4 floats in [0, 1]."""
    r, g, b, a = (float(v) for v in rgba)
    return _msg('std_msgs/msg/ColorRGBA')(r=r, g=g, b=b, a=a)


def make_marker(t_ns: int, frame_id: str, *, ns: str = '', marker_id: int = 0,
                marker_type: Optional[int] = None, action: Optional[int] = None,
                translation=(0.0, 0.0, 0.0), q_wxyz=IDENTITY_WXYZ, scale=(1.0, 1.0, 1.0),
                rgba=(1.0, 1.0, 1.0, 1.0), text: str = ''):
    """Return a visualization_msgs/msg/Marker (default: an ADDed CUBE, lifetime 0 = forever).

    Args:
        t_ns: stamp in nanoseconds.
        frame_id: frame of the pose.
        ns: marker namespace.
        marker_id: id, unique within the namespace.
        marker_type: Marker type constant (default CUBE).
        action: Marker action constant (default ADD).
        translation: [3] centre, metres.
        q_wxyz: [4] orientation (w, x, y, z).
        scale: [3] box size along the marker's x, y, z axes, metres.
        rgba: [4] colour in [0, 1].
        text: free text (the converters put the instance token there).
    """
    cls = _msg('visualization_msgs/msg/Marker')
    dur = _msg('builtin_interfaces/msg/Duration')(sec=0, nanosec=0)
    texture = make_compressed_image(0, '', b'', fmt='')
    mesh = _msg('visualization_msgs/msg/MeshFile')(filename='', data=np.zeros(0, np.uint8))
    return cls(header=make_header(t_ns, frame_id), ns=ns, id=int(marker_id),
               type=cls.CUBE if marker_type is None else int(marker_type),
               action=cls.ADD if action is None else int(action),
               pose=make_pose(translation, q_wxyz), scale=make_vector3(scale),
               color=make_color(rgba), lifetime=dur, frame_locked=False, points=[], colors=[],
               texture_resource='', texture=texture, uv_coordinates=[], text=text,
               mesh_resource='', mesh_file=mesh, mesh_use_embedded_materials=False)


def make_delete_all_marker(t_ns: int, frame_id: str):
    """Return a DELETEALL marker (clears the markers of the previous array in RViz)."""
    cls = _msg('visualization_msgs/msg/Marker')
    return make_marker(t_ns, frame_id, action=cls.DELETEALL, scale=(0.0, 0.0, 0.0),
                       rgba=(0.0, 0.0, 0.0, 0.0))


def make_marker_array(markers: Iterable):
    """Return a visualization_msgs/msg/MarkerArray."""
    return _msg('visualization_msgs/msg/MarkerArray')(markers=list(markers))


_POINT_FIELD_TYPES = {np.dtype(np.float32): 7, np.dtype(np.float64): 8, np.dtype(np.uint32): 6,
                      np.dtype(np.int32): 5, np.dtype(np.uint16): 4, np.dtype(np.uint8): 2}


def make_point_cloud(t_ns: int, frame_id: str, points: np.ndarray):
    """Return an unorganised sensor_msgs/msg/PointCloud2 (height 1) from a structured array.

    Args:
        points: [N] structured little-endian array, e.g. fields x y z intensity ring
            (float32); every field becomes a PointField with count 1.

    Raises:
        BagError: for a plain (unstructured) array or an unsupported field type.
    """
    if points.dtype.names is None:
        raise BagError('make_point_cloud needs a structured array (named fields)')
    pf = _msg('sensor_msgs/msg/PointField')
    fields = []
    for name in points.dtype.names:
        dtype, offset = points.dtype.fields[name][:2]
        code = _POINT_FIELD_TYPES.get(dtype.newbyteorder('='))
        if code is None or dtype.byteorder == '>':
            raise BagError(f'unsupported point field {name!r} of type {dtype!r}')
        fields.append(pf(name=name, offset=int(offset), datatype=code, count=1))
    points = np.ascontiguousarray(points).reshape(-1)
    step = points.dtype.itemsize
    return _msg('sensor_msgs/msg/PointCloud2')(
        header=make_header(t_ns, frame_id), height=1, width=int(points.shape[0]),
        fields=fields, is_bigendian=False, point_step=step, row_step=step * points.shape[0],
        data=np.frombuffer(points.tobytes(), dtype=np.uint8), is_dense=True)


# -- shared command-line plumbing ---------------------------------------------------------------

def add_output_arguments(parser: argparse.ArgumentParser) -> None:
    """Add --storage, --compress, --overwrite and --no-progress to a converter's parser."""
    parser.add_argument('--storage', choices=STORAGES, default='mcap',
                        help='rosbag2 storage plug-in (default: %(default)s)')
    parser.add_argument('--compress', choices=COMPRESSIONS, default='none',
                        help='zstd: MCAP chunk (storage) compression; with sqlite3 the '
                             'per-message zstd mode (default: %(default)s)')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace existing bags of the same name (the old bag is only '
                             'removed once the new one is complete)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bars')


class _Terminated(BaseException):
    """Raised from the SIGTERM handler of :func:`run_cli` (a BaseException, like Ctrl-C)."""


def _on_sigterm(signum, frame):
    raise _Terminated()


def run_cli(prog: str, body: Callable[[], int]) -> int:
    """Run a command-line body with one-line errors and clean interruption.

    SIGTERM is turned into an exception (while the body runs) so that open bags and partial
    outputs are removed exactly as on Ctrl-C.

    Args:
        prog: program name for the messages.
        body: the work; returns the exit code.

    Returns:
        the body's exit code; 1 on :class:`BagError`; 130 on Ctrl-C; 143 on SIGTERM.
    """
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread: leave signals alone
        previous = None
    try:
        return body()
    except BagError as err:
        print(f'{prog}: error: {err}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'{prog}: interrupted; incomplete output was removed', file=sys.stderr)
        return 130
    except _Terminated:
        print(f'{prog}: terminated; incomplete output was removed', file=sys.stderr)
        return 143
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def json_ready(value):
    """Convert numpy scalars/arrays inside ``value`` to plain Python for ``json.dumps``."""
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value
