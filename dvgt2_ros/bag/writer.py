# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Atomic rosbag2 writing on ``rosbags``.

:class:`BagWriter` wraps ``rosbags.rosbag2.Writer`` (metadata version 9, what Jazzy's rosbag2
writes and reads) so that a bag only ever appears under its final name once it is complete:
it writes into a hidden staging folder ``<parent>/.<name>.partial/<name>`` and renames the
inner folder to ``<parent>/<name>`` after a successful close. On any exception (including
``KeyboardInterrupt``) the staging folder is removed and the error re-raised, so a failed or
interrupted conversion leaves nothing that looks like a bag.

Messages come from :mod:`dvgt2_ros.bag.builders`. No rclpy import: this runs without a ROS graph.
"""

from __future__ import annotations

import argparse
import contextlib
import os
from pathlib import Path
import shutil
from typing import Optional, Sequence

from dvgt2_ros.bag.errors import BagError
from dvgt2_ros.bag.topics import TF_STATIC
from dvgt2_ros.bag.typestore import typestore
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2 import WriterError

BAG_VERSION = 9
STORAGES = ('mcap', 'sqlite3')
COMPRESSIONS = ('none', 'zstd')
_STORAGE_PLUGINS = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}

# Topics that get a latched (transient-local, depth 1) offered QoS profile in metadata.yaml.
LATCHED_TOPICS = (TF_STATIC,)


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


# -- command line -------------------------------------------------------------------------------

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
