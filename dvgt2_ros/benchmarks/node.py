# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""benchmark_node: the node's own per-frame cost, everything except the model.

Stages, timed with the node's real code on synthetic camera frames (smooth JPEGs of the real
sizes): sync (one message per camera through ApproximateTimeSync and the rate sampler),
decode + resize (the pipeline's thread pool, both resize backends), stack (uint8 views -> the
model tensor), cloud (pointmaps -> PointCloud2 buffer), messages (every output message built)
and publish (rclpy publish of all outputs, with a subscriber on each so they are serialised
and delivered). Rigs: 6 cameras 1600x900 (nuScenes) and 8 cameras 1920x1080 (nuPlan).
The model's output is a fixed synthetic FrameResult, so the numbers exclude inference.
Prints a table and, last, one JSON line.
"""

from __future__ import annotations

import argparse
import io
import os
import statistics
import sys
import threading
import time
import types

from dvgt2_ros.benchmarks.common import benchmark_parser, print_record
from dvgt2_ros.cli import run_main
from dvgt2_ros.model.config import DVGT2Config
from dvgt2_ros.model.preprocess import padded_uint8, to_model_tensor
from dvgt2_ros.model.stream import FrameResult, StreamOptions
from dvgt2_ros.runtime.clouds import build_cloud, CloudFilter
from dvgt2_ros.runtime.images import CompressedImage
from dvgt2_ros.runtime.pipeline import FramePipeline, PipelineOptions, PipelineResult
from dvgt2_ros.runtime.sync import SyncedSet
import numpy as np
from PIL import Image
import torch

PROG = 'benchmark_node'
RIGS = {'nuscenes_6x1600x900': (6, 1600, 900), 'nuplan_8x1920x1080': (8, 1920, 1080)}
MODEL_HW = (288, 512)


def camera_jpeg(width: int, height: int, seed: int) -> bytes:
    """Encode a smooth, road-like JPEG (compresses like a real image, ~300 KB at q90)."""
    rng = np.random.default_rng(seed)
    y = np.linspace(0, 1, height)[:, None, None]
    x = np.linspace(0, 1, width)[None, :, None]
    base = 255 * (0.6 * y + 0.2 * np.sin(12 * x + 3 * y) + 0.2)
    noise = rng.normal(0, 12, (height, width, 3))
    image = np.clip(base + noise * (y > 0.45), 0, 255).astype(np.uint8)
    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, 'JPEG', quality=90)
    return buffer.getvalue()


class FakeStream:
    """Stands in for DVGT2Stream: returns a fixed result, so only node code is timed."""

    def __init__(self, views: int, resize_backend: str):
        self.options = StreamOptions(resize_backend=resize_backend)
        self.model = types.SimpleNamespace(config=DVGT2Config.preset('tiny'))
        rng = np.random.default_rng(0)
        h, w = MODEL_HW
        depth = rng.uniform(2, 60, (views, h, w, 1)).astype(np.float32)
        rays = rng.normal(0, 1, (views, h, w, 3)).astype(np.float32)
        rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
        self.result = FrameResult(
            index=1, stamp_ns=0, points=rays * depth, confidence=rng.uniform(
                1, 10, (views, h, w)).astype(np.float32), colors=np.zeros((views, h, w, 3),
                                                                          np.uint8),
            motion=np.eye(4), pose=np.eye(4), trajectory=np.zeros((8, 3)),
            candidates=np.zeros((3, 8, 3)), candidate_scores=np.array([0.9, 0.5, 0.1]),
            candidate_indices=np.arange(3), pose_mode=0)

    def step(self, frame):
        """Return the fixed result (with the frame's colours)."""
        self.result.colors = frame.colors if frame.colors is not None else self.result.colors
        return self.result

    def reset(self):
        """Nothing to reset."""


def time_rig(name: str, views: int, width: int, height: int, backend: str, repeats: int,
             publisher) -> dict:
    """Median ms of every stage for one rig and resize backend."""
    payloads = [CompressedImage('jpeg', camera_jpeg(width, height, i)) for i in range(views)]
    stream = FakeStream(views, backend)
    pipeline = FramePipeline(stream, [f'cam{i}' for i in range(views)],
                             PipelineOptions(model_rate_hz=0.0))
    stages: dict[str, list[float]] = {k: [] for k in (
        'sync', 'decode_resize', 'stack', 'cloud', 'messages', 'publish')}
    from dvgt2_ros.ros import messages as ros_messages
    frames = ros_messages.FrameIds()
    for k in range(repeats + 1):
        t0 = time.perf_counter()
        synced = None
        for i, payload in enumerate(payloads):
            synced = pipeline.add_image(i, (k + 1) * 500_000_000 + i * 1_000_000,
                                        payload) or synced
        t1 = time.perf_counter()
        views_out = [f.result() for f in [pipeline._pool.submit(pipeline._decode_view, i, p)
                                          for i, p in enumerate(synced.items)]]
        t2 = time.perf_counter()
        resized = [image for _, image in views_out]
        colors = padded_uint8(resized)
        tensor = to_model_tensor(colors)
        t3 = time.perf_counter()
        stream.result.colors = colors
        cloud = build_cloud(stream.result.points, stream.result.confidence, colors,
                            CloudFilter())
        t4 = time.perf_counter()
        result = PipelineResult(synced=SyncedSet(synced.stamp_ns, synced.stamps_ns, []),
                                frame=stream.result, cloud=cloud, reset_reason=None,
                                timings_ms={}, warnings=[])
        built = ros_messages.frame_messages(result, frames, 0.5)
        t5 = time.perf_counter()
        if publisher is not None:
            publisher(built)
        t6 = time.perf_counter()
        if k == 0:
            continue            # warm-up (thread pool, first allocations)
        marks = (t0, t1, t2, t3, t4, t5, t6)
        for key, a, b in zip(stages, marks, marks[1:]):
            stages[key].append(1000 * (b - a))
        del tensor
    pipeline.close()
    medians = {key: round(statistics.median(values), 2) for key, values in stages.items()}
    medians['total'] = round(sum(medians.values()), 2)
    medians['points_published'] = int(len(cloud))
    medians['jpeg_kib'] = round(sum(len(p.data) for p in payloads) / views / 1024, 1)
    return medians


def make_publisher():
    """Create rclpy publishers of every output (plus subscribers) in a private context."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from dvgt2_ros.ros import messages as ros_messages
    from dvgt2_ros.ros.dvgt2_node import Dvgt2Node
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(os.environ.get('ROS_DOMAIN_ID', '59')))
    node = rclpy.create_node('benchmark_node', context=context)
    classes = Dvgt2Node._output_classes()
    qos = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {t: node.create_publisher(k, t.replace('~', '/dvgt2'), qos) for t, k in classes.items()}
    received = []
    for t, k in classes.items():
        node.create_subscription(k, t.replace('~', '/dvgt2'), received.append, qos)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinning = threading.Thread(target=executor.spin, daemon=True)
    spinning.start()
    time.sleep(1.0)

    def publish(built):
        for topic, msg in built.items():
            pubs[topic].publish(msg)

    def close():
        executor.shutdown(timeout_sec=2)
        rclpy.try_shutdown(context=context)
        spinning.join(timeout=5)
        node.destroy_node()
    assert set(classes) == set(ros_messages.OUTPUT_TYPES)
    return publish, close, received


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print a table and one JSON line."""
    parser = benchmark_parser(PROG, __doc__)
    parser.add_argument('--repeats', type=int, default=10)
    parser.add_argument('--backends', default='pil,torch')
    parser.add_argument('--no-publish', action='store_true', help='skip the rclpy stage')
    args = parser.parse_args(argv)
    return run_main(PROG, lambda: _run(args))


def _run(args: argparse.Namespace) -> int:
    """Time every rig and backend and print the record."""
    torch.set_num_threads(max(1, os.cpu_count() or 1))
    publish, close, received = (None, None, []) if args.no_publish else make_publisher()
    results = {}
    try:
        for rig, (views, width, height) in RIGS.items():
            for backend in args.backends.split(','):
                key = f'{rig}/{backend}'
                results[key] = time_rig(rig, views, width, height, backend, args.repeats,
                                        publish)
                print(f'{key:>32}: ' + ', '.join(f'{k} {v}' for k, v in results[key].items()),
                      flush=True)
    finally:
        if close:
            close()
    record = {'benchmark': 'node_overhead', 'cpu_count': os.cpu_count(), 'unit': 'ms per frame',
              'goal_ms_6_cameras': 60, 'messages_received': len(received), **results}
    print_record(record)
    return 0


if __name__ == '__main__':
    sys.exit(main())
