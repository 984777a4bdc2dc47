# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Tests of dvgt2_ros.bag.openscene on a tiny log built from the documented key list.

navsim is not installable from PyPI, so the fixture follows the frame-dict keys of
datasets.md sections 2.2 / 2.4 (all 8 cameras, numpy arrays as in the real pkl) and the bag is
checked message by message against it, with expected values computed here with scipy.
"""

import json
import pickle

from dvgt2_ros.bag import BagError
from dvgt2_ros.bag import openscene as osc
from dvgt2_ros.bag.topics import OPENSCENE_CAMERAS
import numpy as np
from PIL import Image
import pytest
from scipy.spatial.transform import Rotation


SPLIT = 'mini'
LOG = '2021.05.12.22.00.38_veh-35_01008_01518'
FRAMES = 12
T0_US = 1620857138_000_000
CAM_YAW = {'CAM_F0': 0, 'CAM_B0': 180, 'CAM_L0': 55, 'CAM_L1': 90, 'CAM_L2': 130,
           'CAM_R0': -55, 'CAM_R1': -90, 'CAM_R2': -130}
OPTICAL_TO_FLU = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _wxyz(rot):
    x, y, z, w = rot.as_quat()
    return np.array([w, x, y, z])


def _rot(q_wxyz):
    w, x, y, z = q_wxyz
    return Rotation.from_quat([x, y, z, w])


def _size(i):
    return 40 + 8 * i, 24 + 2 * i        # a different JPEG size per camera


def make_log(root, frames=FRAMES, mutate=None):
    """Write navsim_logs/<split>/<LOG>.pkl and its JPEGs under ``root``; return the frame list.

    ``mutate(frames)`` may edit the frame dicts before they are pickled.
    """
    rng = np.random.default_rng(0)
    lidar2ego_rot = Rotation.from_euler('z', 0.02)
    lidar2ego_t = np.array([1.5, 0.0, 1.8])
    out = []
    for i in range(frames):
        t = i * 0.5
        yaw = 0.8 + 0.1 * t
        pos = np.array([664_000.0 + 6 * t * np.cos(0.8), 3_996_000.0 + 6 * t * np.sin(0.8), 0.3])
        ego_rot = Rotation.from_euler('z', yaw)
        token = f'{i:016x}'
        cams = {}
        for c, cam in enumerate(OPENSCENE_CAMERAS):
            rel = f'{LOG}/{cam}/{rng.integers(1 << 62):016x}.jpg'
            path = root / 'sensor_blobs' / SPLIT / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            w, h = _size(c)
            pixels = (rng.random((h, w, 3)) * 255).astype(np.uint8)
            Image.fromarray(pixels).save(path, 'JPEG', quality=80)
            cam2ego = Rotation.from_euler('z', np.radians(CAM_YAW[cam])).as_matrix() @ \
                OPTICAL_TO_FLU
            cam2lidar = lidar2ego_rot.inv().as_matrix() @ cam2ego
            cam_t_ego = np.array([1.0 + 0.1 * c, 0.2 * (c - 4), 1.6])
            cams[cam] = {
                'data_path': rel,
                'sensor2lidar_rotation': cam2lidar,
                'sensor2lidar_translation': lidar2ego_rot.inv().apply(cam_t_ego - lidar2ego_t),
                'cam_intrinsic': np.array([[w * 0.9, 0, w / 2], [0, w * 0.9, h / 2], [0, 0, 1]]),
                'distortion': np.array([-0.3, 0.1 * (c + 1), 0.001, -0.002, 0.01 * c]),
            }
        command = np.zeros(4)
        command[i % 4] = 1.0
        ego2global = np.eye(4)
        ego2global[:3, :3] = ego_rot.as_matrix()
        ego2global[:3, 3] = pos
        out.append({
            'token': token, 'frame_idx': i, 'timestamp': T0_US + i * 500_000, 'log_name': LOG,
            'log_token': 'a' * 16, 'scene_name': 'log-0001-scene-0001', 'scene_token': 'b' * 16,
            'map_location': 'us-nv-las-vegas-strip', 'roadblock_ids': [1234],
            'vehicle_name': 'veh-35', 'can_bus': np.zeros(18), 'lidar_path': None,
            'lidar2ego_translation': lidar2ego_t, 'lidar2ego_rotation': _wxyz(lidar2ego_rot),
            'ego2global_translation': pos, 'ego2global_rotation': _wxyz(ego_rot),
            'ego_dynamic_state': [6.0 + 0.1 * i, 0.05 * i, 0.2, -0.01 * i],
            'traffic_lights': [], 'driving_command': command, 'cams': cams,
            'sample_prev': f'{i - 1:016x}' if i else None,
            'sample_next': f'{i + 1:016x}' if i + 1 < frames else None,
            'ego2global': ego2global, 'lidar2ego': np.eye(4), 'lidar2global': np.eye(4),
            'anns': {'gt_boxes': np.zeros((0, 7)), 'gt_names': [], 'gt_velocity_3d':
                     np.zeros((0, 3)), 'instance_tokens': [], 'track_tokens': []},
        })
    if mutate is not None:
        mutate(out)
    pkl = root / 'navsim_logs' / SPLIT / f'{LOG}.pkl'
    pkl.parent.mkdir(parents=True, exist_ok=True)
    with open(pkl, 'wb') as f:
        pickle.dump(out, f)
    return out


@pytest.fixture(scope='module')
def converted(tmp_path_factory):
    """Build the fixture log and convert it to MCAP."""
    root = tmp_path_factory.mktemp('openscene')
    frames = make_log(root)
    report = osc.convert_log(root, SPLIT, LOG, root / 'bags')
    return root, frames, report


def test_log_bag_message_by_message(converted, bag_tools):
    root, frames, report = converted
    messages = bag_tools.read(report.path)
    topics = bag_tools.by_topic(messages)
    stamps = [f['timestamp'] * 1000 for f in frames]
    times = [t for _, _, t, _ in messages]
    assert times == sorted(times) and times[0] == stamps[0]
    for topic, _, t_ns, msg in messages:
        if hasattr(msg, 'header'):
            assert bag_tools.stamp_ns(msg.header.stamp) == t_ns, topic

    expected = {t: FRAMES for t in ('/tf', '/dataset/frame', '/ego/odom', '/ego/accel',
                                    '/ego/command', '/ground_truth/ego_future')}
    expected['/tf_static'] = 1
    for cam in OPENSCENE_CAMERAS:
        expected[f'/{cam.lower()}/image_raw/compressed'] = FRAMES
        expected[f'/{cam.lower()}/camera_info'] = FRAMES
    assert {t: len(v) for t, v in topics.items()} == expected == report.messages

    for c, cam in enumerate(OPENSCENE_CAMERAS):
        imgs = topics[f'/{cam.lower()}/image_raw/compressed']
        infos = topics[f'/{cam.lower()}/camera_info']
        for f, (_, t_img, img), (_, t_info, info) in zip(frames, imgs, infos):
            spec = f['cams'][cam]
            assert t_img == t_info == f['timestamp'] * 1000
            assert img.format == 'jpeg' and img.header.frame_id == cam.lower()
            assert bytes(img.data) == (root / 'sensor_blobs' / SPLIT / spec['data_path']
                                       ).read_bytes()
            assert info.header.frame_id == cam.lower()
            assert (info.width, info.height) == _size(c)
            assert info.distortion_model == 'plumb_bob'
            assert np.allclose(info.d, spec['distortion'])
            assert np.allclose(info.k.reshape(3, 3), spec['cam_intrinsic'])
            assert np.allclose(info.p.reshape(3, 4)[:, :3], spec['cam_intrinsic'])
            assert np.allclose(info.r.reshape(3, 3), np.eye(3))

    (_, _, static), = topics['/tf_static']
    pairs = [(x.header.frame_id, x.child_frame_id) for x in static.transforms]
    assert pairs == [('base_link', 'lidar')] + [('lidar', c.lower()) for c in OPENSCENE_CAMERAS]
    first = frames[0]
    l2e = static.transforms[0].transform
    assert np.allclose(bag_tools.vec(l2e.translation), first['lidar2ego_translation'])
    assert bag_tools.same_rotation(bag_tools.ros_quat(l2e.rotation), first['lidar2ego_rotation'])
    for cam, x in zip(OPENSCENE_CAMERAS, static.transforms[1:]):
        spec = first['cams'][cam]
        assert np.allclose(bag_tools.vec(x.transform.translation),
                           spec['sensor2lidar_translation'])
        ref = _wxyz(Rotation.from_matrix(spec['sensor2lidar_rotation']))
        assert bag_tools.same_rotation(bag_tools.ros_quat(x.transform.rotation), ref)
    meta = bag_tools.metadata(report.path)
    latched = [e['topic_metadata']['offered_qos_profiles'] for e in
               meta['topics_with_message_count'] if e['topic_metadata']['name'] == '/tf_static']
    assert latched[0][0]['durability'] == 'transient_local'

    for i, f in enumerate(frames):
        (x,) = topics['/tf'][i][2].transforms
        assert (x.header.frame_id, x.child_frame_id) == ('map', 'base_link')
        assert np.allclose(bag_tools.vec(x.transform.translation), f['ego2global_translation'])
        assert bag_tools.same_rotation(bag_tools.ros_quat(x.transform.rotation),
                                       f['ego2global_rotation'])
        odom = topics['/ego/odom'][i][2]
        vx, vy, ax, ay = f['ego_dynamic_state']
        assert (odom.header.frame_id, odom.child_frame_id) == ('map', 'base_link')
        assert np.allclose(bag_tools.vec(odom.pose.pose.position), f['ego2global_translation'])
        assert np.allclose(bag_tools.vec(odom.twist.twist.linear), [vx, vy, 0])
        acc = topics['/ego/accel'][i][2]
        assert acc.header.frame_id == 'base_link'
        assert np.allclose(bag_tools.vec(acc.accel.linear), [ax, ay, 0])
        assert topics['/ego/command'][i][2].data == i % 4 == int(np.argmax(f['driving_command']))

        path = topics['/ground_truth/ego_future'][i][2]
        futures = list(range(i + 1, min(i + 9, FRAMES)))
        assert path.header.frame_id == 'base_link' and len(path.poses) == len(futures)
        p_i, r_i = f['ego2global_translation'], _rot(f['ego2global_rotation'])
        for j, pose in zip(futures, path.poses):
            g = frames[j]
            assert bag_tools.stamp_ns(pose.header.stamp) == g['timestamp'] * 1000
            assert np.allclose(bag_tools.vec(pose.pose.position),
                               r_i.inv().apply(g['ego2global_translation'] - p_i))
            assert bag_tools.same_rotation(bag_tools.ros_quat(pose.pose.orientation),
                                           _wxyz(r_i.inv() * _rot(g['ego2global_rotation'])))

        info = json.loads(topics['/dataset/frame'][i][2].data)
        assert info['dataset'] == 'openscene' and info['split'] == SPLIT
        assert info['token'] == f['token'] and info['log_name'] == LOG
        assert info['scene_token'] == f['scene_token'] and info['frame_idx'] == i
        assert info['cameras'] == list(OPENSCENE_CAMERAS)
        assert info['valid_future_steps'] == len(futures)
        assert info['command'] == i % 4 and info['command_source'] == 'driving_command'
        assert info['camera_files']['CAM_F0'] == f['cams']['CAM_F0']['data_path']


def test_changing_extrinsic_raises(tmp_path):
    def mutate(frames):
        frames[5]['cams']['CAM_L1']['sensor2lidar_translation'] = (
            frames[5]['cams']['CAM_L1']['sensor2lidar_translation'] + 0.01)
    make_log(tmp_path, frames=7, mutate=mutate)
    with pytest.raises(BagError, match=r'frame 5 .*CAM_L1.*sensor2lidar_translation.*changes'):
        osc.convert_log(tmp_path, SPLIT, LOG, tmp_path / 'bags')
    assert not (tmp_path / 'bags').exists()

    def mutate_lidar(frames):
        frames[2]['lidar2ego_rotation'] = _wxyz(Rotation.from_euler('z', 0.5))
    make_log(tmp_path, frames=4, mutate=mutate_lidar)
    with pytest.raises(BagError, match=r"frame 2 .*'lidar2ego_rotation' changes"):
        osc.convert_log(tmp_path, SPLIT, LOG, tmp_path / 'bags')


def test_invalid_rotation_is_named(tmp_path):
    def zero(frames):
        frames[2]['ego2global_rotation'] = np.zeros(4)
    make_log(tmp_path, frames=4, mutate=zero)
    with pytest.raises(BagError, match=r"frame 2 .*'ego2global_rotation': invalid quaternion"):
        osc.convert_log(tmp_path, SPLIT, LOG, tmp_path / 'bags')

    def mirror(frames):
        frames[0]['cams']['CAM_R1']['sensor2lidar_rotation'] = np.diag([1.0, 1.0, -1.0])
    make_log(tmp_path, frames=2, mutate=mirror)
    with pytest.raises(BagError, match=r"frame 0 .*cams\['CAM_R1'\]\['sensor2lidar_rotation'\]: "
                                       r'not a proper rotation'):
        osc.convert_log(tmp_path, SPLIT, LOG, tmp_path / 'bags')
    assert not (tmp_path / 'bags').exists()


def test_missing_camera_or_key_raises(tmp_path, capsys):
    make_log(tmp_path, frames=4, mutate=lambda frames: frames[3]['cams'].pop('CAM_R2'))
    with pytest.raises(BagError, match=r"frame 3 .*no camera 'CAM_R2'"):
        osc.convert_log(tmp_path, SPLIT, LOG, tmp_path / 'bags')
    make_log(tmp_path, frames=4, mutate=lambda frames: frames[1].pop('ego_dynamic_state'))
    with pytest.raises(BagError, match=r"frame 1 .*no key 'ego_dynamic_state'"):
        osc.convert_log(tmp_path, SPLIT, LOG, tmp_path / 'bags')
    make_log(tmp_path, frames=4,
             mutate=lambda frames: frames[0]['cams']['CAM_B0'].pop('distortion'))
    rc = osc.main(['--data-root', str(tmp_path), '--split', SPLIT, '--out',
                   str(tmp_path / 'bags'), '--no-progress'])
    err = capsys.readouterr().err
    assert rc == 2 and "cams['CAM_B0'] has no key 'distortion'" in err
    assert err.count('\n') == 1
    assert not (tmp_path / 'bags').exists()


def test_missing_jpeg_is_named(tmp_path):
    frames = make_log(tmp_path, frames=3)
    victim = tmp_path / 'sensor_blobs' / SPLIT / frames[2]['cams']['CAM_L0']['data_path']
    victim.unlink()
    with pytest.raises(BagError, match=victim.name):
        osc.convert_log(tmp_path, SPLIT, LOG, tmp_path / 'bags')
    assert not (tmp_path / 'bags').exists()


def test_gap_truncates_the_future(tmp_path, bag_tools):
    def gap(frames):
        for f in frames[4:]:
            f['timestamp'] += 1_500_000      # frames 3 -> 4 are 2 s apart
    make_log(tmp_path, frames=8, mutate=gap)
    report = osc.convert_log(tmp_path, SPLIT, LOG, tmp_path / 'bags')
    topics = bag_tools.by_topic(bag_tools.read(report.path))
    steps = [json.loads(m.data)['valid_future_steps'] for _, _, m in topics['/dataset/frame']]
    assert steps == [3, 2, 1, 0, 3, 2, 1, 0]


def test_cli_sqlite3_and_help(tmp_path, capsys, bag_tools):
    make_log(tmp_path, frames=3)
    rc = osc.main(['--data-root', str(tmp_path), '--split', SPLIT, '--out',
                   str(tmp_path / 'bags'), '--storage', 'sqlite3', '--compress', 'zstd',
                   '--no-progress'])
    assert rc == 0
    assert f'{LOG}: 3 frames, 24 images' in capsys.readouterr().out
    meta = bag_tools.metadata(tmp_path / 'bags' / LOG)
    assert meta['storage_identifier'] == 'sqlite3' and meta['compression_mode'] == 'message'
    assert len(bag_tools.read(tmp_path / 'bags' / LOG)) == 3 * (16 + 6) + 1
    with pytest.raises(SystemExit) as exc:
        osc.main(['--help'])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert all(flag in text for flag in ('--data-root', '--split', '--log', '--storage'))
    with pytest.raises(BagError, match='split folder not found'):
        osc.convert(tmp_path, 'trainval', tmp_path / 'bags')
