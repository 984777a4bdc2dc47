# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Tests of dvgt2_ros.bag.writer: atomic bag writing, QoS metadata, message builders."""

import os
import signal
import time

from dvgt2_ros.bag import BagError
from dvgt2_ros.bag import writer as w
import numpy as np
import pytest


def _write_two(path, **kwargs):
    with w.BagWriter(path, **kwargs) as bag:
        bag.write('/tf_static', w.make_tf_message([
            w.make_transform(5, 'base_link', 'cam', (1, 2, 3), (1, 0, 0, 0))]), 5)
        bag.write('/chatter', w.make_string('hello'), 7)
    return bag


def test_success_leaves_only_the_final_bag(tmp_path, bag_tools):
    bag = _write_two(tmp_path / 'out' / 'bag1')
    assert sorted(p.name for p in (tmp_path / 'out').iterdir()) == ['bag1']
    assert sorted(p.name for p in (tmp_path / 'out' / 'bag1').iterdir()) == [
        'bag1.mcap', 'metadata.yaml']
    assert bag.counts == {'/tf_static': 1, '/chatter': 1}
    msgs = bag_tools.read(tmp_path / 'out' / 'bag1')
    assert [(tp, t) for tp, _, t, _ in msgs] == [('/tf_static', 5), ('/chatter', 7)]
    assert msgs[1][3].data == 'hello'
    meta = bag_tools.metadata(tmp_path / 'out' / 'bag1')
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    qos = {e['topic_metadata']['name']: e['topic_metadata']['offered_qos_profiles']
           for e in meta['topics_with_message_count']}
    assert qos['/chatter'] == []
    (latched,) = qos['/tf_static']
    assert latched['durability'] == 'transient_local' and latched['depth'] == 1
    assert latched['history'] == 'keep_last' and latched['reliability'] == 'reliable'
    assert latched['liveliness'] == 'automatic'
    assert latched['deadline'] == {'sec': 0, 'nsec': 0}


@pytest.mark.parametrize('error', [RuntimeError('boom'), KeyboardInterrupt()])
def test_exception_removes_everything(tmp_path, error):
    out = tmp_path / 'bags'
    with pytest.raises(type(error)):
        with w.BagWriter(out / 'bag1') as bag:
            bag.write('/chatter', w.make_string('x'), 1)
            assert (out / '.bag1.partial' / 'bag1').is_dir()
            raise error
    assert list(out.iterdir()) == []


def test_refuses_to_overwrite_and_replaces_on_request(tmp_path, bag_tools):
    path = tmp_path / 'bag1'
    _write_two(path)
    with pytest.raises(BagError, match='exists already'):
        _write_two(path)
    with w.BagWriter(path, overwrite=True) as bag:
        bag.write('/other', w.make_uint8(4), 9)
    assert [(tp, t) for tp, _, t, _ in bag_tools.read(path)] == [('/other', 9)]
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bag1']


def test_failed_overwrite_keeps_the_old_bag(tmp_path, bag_tools):
    path = tmp_path / 'bag1'
    _write_two(path)
    with pytest.raises(ValueError):
        with w.BagWriter(path, overwrite=True) as bag:
            bag.write('/other', w.make_uint8(4), 9)
            raise ValueError('stop')
    assert [tp for tp, _, _, _ in bag_tools.read(path)] == ['/tf_static', '/chatter']
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bag1']


def test_stale_staging_folder_is_replaced(tmp_path):
    stale = tmp_path / '.bag1.partial' / 'bag1'
    stale.mkdir(parents=True)
    (stale / 'junk').write_text('left by a killed run')
    _write_two(tmp_path / 'bag1')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bag1']


@pytest.mark.parametrize('storage, compress, mode, suffix', [
    ('sqlite3', 'none', '', '.db3'), ('sqlite3', 'zstd', 'message', '.db3'),
    ('mcap', 'zstd', '', '.mcap')])
def test_storage_and_compression(tmp_path, bag_tools, storage, compress, mode, suffix):
    path = tmp_path / 'bag1'
    _write_two(path, storage=storage, compress=compress)
    meta = bag_tools.metadata(path)
    assert meta['storage_identifier'] == storage and meta['compression_mode'] == mode
    assert meta['compression_format'] == ('zstd' if mode else '')
    assert (path / f'bag1{suffix}').is_file()
    assert [tp for tp, _, _, _ in bag_tools.read(path)] == ['/tf_static', '/chatter']
    latched = [e for e in meta['topics_with_message_count']
               if e['topic_metadata']['name'] == '/tf_static']
    assert latched[0]['topic_metadata']['offered_qos_profiles'][0]['durability'] == (
        'transient_local')


def test_bad_options_and_misuse(tmp_path):
    with pytest.raises(BagError, match='unknown storage'):
        w.BagWriter(tmp_path / 'b', storage='rosbag1')
    with pytest.raises(BagError, match='unknown compression'):
        w.BagWriter(tmp_path / 'b', compress='lz4')
    with pytest.raises(BagError, match='plain'):
        w.BagWriter(tmp_path / '.hidden')
    bag = w.BagWriter(tmp_path / 'b')
    with pytest.raises(BagError, match='not open'):
        bag.write('/x', w.make_uint8(1), 0)
    with bag:
        bag.write('/x', w.make_uint8(1), 0)
        with pytest.raises(BagError, match="has type 'std_msgs/msg/UInt8'"):
            bag.write('/x', w.make_string('a'), 1)
        with pytest.raises(BagError, match='negative log time'):
            bag.write('/x', w.make_uint8(1), -1)


def test_message_builders():
    t = w.make_time(1_533_151_603_512_404_123)
    assert (t.sec, t.nanosec) == (1_533_151_603, 512_404_123)
    assert w.time_to_ns(t) == 1_533_151_603_512_404_123
    tf = w.make_transform(10, 'map', 'base_link', (1, 2, 3), (0.5, 0.5, 0.5, 0.5))
    q = tf.transform.rotation
    assert (q.w, q.x, q.y, q.z) == (0.5, 0.5, 0.5, 0.5)     # ROS order inside, wxyz outside
    with pytest.raises(BagError, match="duplicate child frames.*'base_link'"):
        w.make_tf_message([tf, tf])
    k = np.array([[100.0, 0, 50], [0, 100, 25], [0, 0, 1]])
    info = w.make_camera_info(3, 'cam', 100, 50, k, d=[0.1, 0.2, 0.0, 0.0, 0.3])
    assert np.array_equal(info.p.reshape(3, 4)[:, :3], k) and np.all(info.p[3::4] == 0)
    assert list(info.d) == [0.1, 0.2, 0.0, 0.0, 0.3] and info.distortion_model == 'plumb_bob'
    pts = np.zeros(4, dtype=[('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('ring', '<u2')])
    pts['x'] = [1, 2, 3, 4]
    cloud = w.make_point_cloud(1, 'lidar', pts)
    assert [(f.name, f.offset, f.datatype) for f in cloud.fields] == [
        ('x', 0, 7), ('y', 4, 7), ('z', 8, 7), ('ring', 12, 4)]
    assert cloud.point_step == 14 and cloud.row_step == 56 and cloud.width == 4
    assert np.array_equal(np.frombuffer(bytes(cloud.data), pts.dtype), pts)
    with pytest.raises(BagError, match='structured'):
        w.make_point_cloud(1, 'lidar', np.zeros((4, 3), np.float32))
    with pytest.raises(BagError, match='out of range'):
        w.make_uint8(256)
    poses = [(6, (1, 0, 0), (1, 0, 0, 0)), (7, (2, 0, 0), (1, 0, 0, 0))]
    path = w.make_path(5, 'base_link', poses)
    assert [w.time_to_ns(p.header.stamp) for p in path.poses] == [6, 7]
    odom = w.make_odometry(5, 'map', 'base_link', (1, 2, 0), (1, 0, 0, 0), (3, 0, 0), (0, 0, 1))
    assert odom.child_frame_id == 'base_link' and odom.twist.twist.angular.z == 1.0
    marker = w.make_marker(1, 'map', ns='vehicle.car', marker_id=4, scale=(4, 2, 1.5))
    assert marker.type == marker.CUBE and marker.action == marker.ADD and marker.id == 4
    assert w.make_delete_all_marker(1, 'map').action == marker.DELETEALL
    for msg in (info, cloud, path, odom, marker, w.make_accel(1, 'base_link', (1, 2, 3))):
        raw = w.typestore().serialize_cdr(msg, msg.__msgtype__)
        assert w.typestore().deserialize_cdr(raw, msg.__msgtype__).header.frame_id


def test_run_cli_turns_errors_into_one_line(capsys):
    def fail():
        raise BagError('bad thing in file.json')
    assert w.run_cli('tool', fail) == 1
    assert capsys.readouterr().err == 'tool: error: bad thing in file.json\n'

    def interrupt():
        raise KeyboardInterrupt
    assert w.run_cli('tool', interrupt) == 130
    assert w.run_cli('tool', lambda: 0) == 0


def test_sigterm_removes_the_open_bag(tmp_path, capsys):
    before = signal.getsignal(signal.SIGTERM)

    def body():
        with w.BagWriter(tmp_path / 'bag1') as bag:
            bag.write('/x', w.make_uint8(1), 0)
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)            # interrupted by the handler
        return 0

    assert w.run_cli('tool', body) == 143
    assert list(tmp_path.iterdir()) == []
    assert capsys.readouterr().err == 'tool: terminated; incomplete output was removed\n'
    assert signal.getsignal(signal.SIGTERM) == before
