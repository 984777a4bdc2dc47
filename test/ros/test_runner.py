# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""run_bag: offline results equal the live node's for the same bag."""

import os
from pathlib import Path
import threading
import time

from dvgt2_ros.bag import nuscenes
from dvgt2_ros.bag.sample_scene import make_sample_scene
from dvgt2_ros.bag.topics import NUSCENES_CAMERAS, nuscenes_image_topic
from dvgt2_ros.geometry import stamp_to_ns
from dvgt2_ros.ros.dvgt2_node import Dvgt2Node
from dvgt2_ros.ros.player import BagPlayer, PlayOptions
from dvgt2_ros.ros.runner import main as run_bag_main
from dvgt2_ros.ros.runner import output_topic, run
from dvgt2_ros.runtime.settings import load_params_yaml, settings_from_mapping
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path as PathMsg
import numpy as np
import pytest
import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import MarkerArray

ROOT = Path(__file__).resolve().parents[2]
FRAMES = 3
DOMAIN = 48
CLASSES = {'/dvgt2/points': PointCloud2, '/dvgt2/ego_motion': PoseStamped,
           '/dvgt2/odom': Odometry, '/dvgt2/trajectory': PathMsg,
           '/dvgt2/trajectory_candidates': MarkerArray}
OVERRIDES = {'device': 'cpu', 'warmup': False, 'points_stride': 8, 'camera_timeout': 30.0}


@pytest.fixture(scope='module')
def scene_bag(tmp_path_factory):
    root = tmp_path_factory.mktemp('runner')
    make_sample_scene(root / 'nuscenes', frames=FRAMES, width=160, height=90)
    nuscenes.convert(root / 'nuscenes', 'v1.0-mini', root / 'bags')
    return root / 'bags' / 'scene-0103'


def settings():
    values = load_params_yaml(ROOT / 'config' / 'nuscenes.yaml')
    values.update(OVERRIDES)
    return settings_from_mapping(values)


def read_outputs(bag):
    out = {topic: [] for topic in CLASSES}
    with AnyReader([bag]) as reader:
        for connection, t_ns, raw in reader.messages():
            msg = deserialize_message(bytes(raw), CLASSES[connection.topic])
            header = msg.markers[0].header if isinstance(msg, MarkerArray) else msg.header
            assert stamp_to_ns(header.stamp) == t_ns
            out[connection.topic].append(msg)
    return out


def camera_stamps(bag):
    with AnyReader([bag]) as reader:
        front = [c for c in reader.connections
                 if c.topic == nuscenes_image_topic(NUSCENES_CAMERAS[0])]
        return [t for _, t, _ in reader.messages(connections=front)]


def test_runner_writes_every_frame_of_the_node_topics(scene_bag, tmp_path):
    counts = run(scene_bag, settings(), tmp_path / 'out', tmp_path / 'run.npz', progress=False)
    assert counts['frames'] == FRAMES and counts['rejected'] == 0
    outputs = read_outputs(tmp_path / 'out')
    assert output_topic('~/points') == '/dvgt2/points'
    stamps = camera_stamps(scene_bag)
    for topic, msgs in outputs.items():
        headers = [m.markers[0].header if topic.endswith('candidates') else m.header
                   for m in msgs]
        assert [stamp_to_ns(h.stamp) for h in headers] == stamps, topic
    results = np.load(tmp_path / 'run.npz')
    assert results['trajectory'].shape == (FRAMES, 8, 3)
    assert results['stamp_ns'].tolist() == stamps
    assert all('"sample_token"' in text for text in results['dataset_frame'])
    np.testing.assert_allclose(results['trajectory'][-1][:, :2], [
        [p.pose.position.x, p.pose.position.y] for p in outputs['/dvgt2/trajectory'][-1].poses],
        atol=1e-5)


def test_runner_output_equals_the_node_output(scene_bag, tmp_path):
    run(scene_bag, settings(), tmp_path / 'offline', progress=False)
    offline = read_outputs(tmp_path / 'offline')

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    executor = MultiThreadedExecutor(num_threads=3, context=context)
    spin = threading.Thread(target=executor.spin, daemon=True)
    spin.start()
    try:
        params = load_params_yaml(ROOT / 'config' / 'nuscenes.yaml')
        params.update(OVERRIDES, use_sim_time=True, warmup=True)
        node = Dvgt2Node(context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in params.items()])
        # a keep-latest node drops a set that arrives while it is busy: play slowly enough that
        # every 0.5 s frame gets at least four times what one frame takes here
        frame_s = node.session.warm_up() / 1000.0
        rate = min(0.3, 0.5 / (4.0 * frame_s))
        probe = Node('probe', context=context)
        live = {topic: [] for topic in CLASSES}
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        for topic, kind in CLASSES.items():
            probe.create_subscription(kind, topic, lambda m, t=topic: live[t].append(m),
                                      reliable)
        player_node = Node('player', context=context)
        for n in (node, probe, player_node):
            executor.add_node(n)
        cameras = [nuscenes_image_topic(c) for c in NUSCENES_CAMERAS]
        player = BagPlayer(player_node, scene_bag, PlayOptions(
            rate=rate, topics=cameras + ['/ego/odom', '/ego/accel', '/ego/command'],
            wait_for_subscribers=1, wait_timeout=20, wait_acked=5))
        deadline = time.monotonic() + 20
        while not all(node.count_publishers(t) for t in cameras) and time.monotonic() < deadline:
            time.sleep(0.05)
        player.play()
        deadline = time.monotonic() + 120
        while len(live['/dvgt2/trajectory']) < FRAMES and time.monotonic() < deadline:
            time.sleep(0.1)
        assert node.slot.replaced == 0, 'the node dropped a frame; the comparison needs all'
        time.sleep(1.0)
    finally:
        executor.shutdown(timeout_sec=5)
        rclpy.try_shutdown(context=context)
    for topic in CLASSES:
        assert len(live[topic]) == len(offline[topic]) == FRAMES, topic
    for a, b in zip(live['/dvgt2/points'], offline['/dvgt2/points']):
        assert a.header == b.header and a.fields == b.fields and bytes(a.data) == bytes(b.data)
    for topic in ('/dvgt2/ego_motion', '/dvgt2/trajectory', '/dvgt2/trajectory_candidates'):
        assert live[topic] == offline[topic], topic
    for a, b in zip(live['/dvgt2/odom'], offline['/dvgt2/odom']):
        assert a.header == b.header and a.pose == b.pose


def test_cli_errors(scene_bag, tmp_path, capsys):
    params = str(ROOT / 'config' / 'nuscenes.yaml')
    assert run_bag_main([str(scene_bag), '--params-file', params]) == 2
    code = run_bag_main([str(scene_bag), '--params-file', params, '-p', 'device:=cpu',
                         '-p', 'camera_topics:=[/nope/image/compressed]', '--out',
                         str(tmp_path / 'x')])
    assert code == 2 and "'/nope/image/compressed'" in capsys.readouterr().err
    assert not (tmp_path / 'x').exists() and not any(p.name.startswith('.x')
                                                     for p in tmp_path.iterdir())
    assert os.listdir(tmp_path) == []
