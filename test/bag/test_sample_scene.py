# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Tests of dvgt2_ros.bag.sample_scene: table integrity, calibrations, timing, images, CLI.

That the output is genuine nuScenes is proven by the devkit in test_nuscenes.py; here the
tables are checked for internal consistency and for the properties the module promises.
"""

import hashlib
import json

from dvgt2_ros.bag import BagError
from dvgt2_ros.bag import sample_scene as ss
from dvgt2_ros.bag.topics import NUSCENES_CAMERAS
import numpy as np
from PIL import Image
import pytest
from scipy.spatial.transform import Rotation


FRAMES = 4


def _tables(root):
    out = {}
    for name in ss.TABLES:
        out[name] = json.loads((root / ss.VERSION / f'{name}.json').read_text())
    return out


def _rot(q_wxyz):
    w, x, y, z = q_wxyz
    return Rotation.from_quat([x, y, z, w])


def _digest(root):
    h = hashlib.sha256()
    for path in sorted(p for p in root.rglob('*') if p.is_file()):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


@pytest.fixture(scope='module')
def scene(tmp_path_factory):
    """Generate a 4-key-frame scene with sweeps and 160x90 images."""
    root = tmp_path_factory.mktemp('sample') / 'data'
    info = ss.make_sample_scene(root, frames=FRAMES, sweeps=True, width=160, height=90,
                                seed=1, lidar_points=128)
    return info, _tables(root)


def test_layout_and_references(scene):
    info, t = scene
    root = info.dataroot
    assert info.scene_name == 'scene-0103' and info.version == 'v1.0-mini'
    assert sorted(p.name for p in (root / ss.VERSION).iterdir()) == sorted(
        f'{n}.json' for n in ss.TABLES)
    by = {name: {r['token']: r for r in rows} for name, rows in t.items()}
    (scene_rec,) = t['scene']
    assert scene_rec['name'] == 'scene-0103' and scene_rec['nbr_samples'] == FRAMES
    assert by['log'][scene_rec['log_token']]['location'] == 'boston-seaport'
    assert t['map'][0]['log_tokens'] == [scene_rec['log_token']]
    assert (root / t['map'][0]['filename']).is_file()
    for sd in t['sample_data']:
        assert sd['ego_pose_token'] in by['ego_pose']
        assert sd['calibrated_sensor_token'] in by['calibrated_sensor']
        assert sd['sample_token'] in by['sample']
        assert by['ego_pose'][sd['ego_pose_token']]['timestamp'] == sd['timestamp']
        assert (root / sd['filename']).is_file()
        for link in ('prev', 'next'):
            assert sd[link] == '' or sd[link] in by['sample_data']
    for ann in t['sample_annotation']:
        inst = by['instance'][ann['instance_token']]
        assert inst['category_token'] in by['category']
        assert ann['visibility_token'] in by['visibility']
        assert all(a in by['attribute'] for a in ann['attribute_tokens'])
    assert len(t['instance']) == 3 and len(t['sample_annotation']) == 3 * FRAMES
    for kind in ('pose', 'route', 'vehicle_monitor'):
        assert (root / 'can_bus' / f'scene-0103_{kind}.json').is_file()


def test_channels_chains_sweeps_and_stagger(scene):
    info, t = scene
    sensors = {s['token']: s for s in t['sensor']}
    calib = {c['token']: sensors[c['sensor_token']]['channel'] for c in t['calibrated_sensor']}
    samples = sorted(t['sample'], key=lambda s: s['timestamp'])
    assert np.all(np.diff([s['timestamp'] for s in samples]) == 500_000)
    for ch in (*NUSCENES_CAMERAS, 'LIDAR_TOP'):
        rows = [sd for sd in t['sample_data'] if calib[sd['calibrated_sensor_token']] == ch]
        chain = {sd['token']: sd for sd in rows}
        first = [sd for sd in rows if sd['prev'] == '']
        assert len(first) == 1
        walk, cur = [], first[0]
        while cur:
            walk.append(cur)
            cur = chain.get(cur['next'])
        assert len(walk) == len(rows)
        assert [sd['timestamp'] for sd in walk] == sorted(sd['timestamp'] for sd in rows)
        keys = [sd for sd in rows if sd['is_key_frame']]
        assert [sd['sample_token'] for sd in keys] == [s['token'] for s in samples]
        if ch == 'LIDAR_TOP':
            assert [sd['timestamp'] for sd in keys] == [s['timestamp'] for s in samples]
            assert all(sd['filename'].endswith('.pcd.bin') for sd in rows)
            continue
        sweeps = [sd for sd in rows if not sd['is_key_frame']]
        assert len(sweeps) == (FRAMES - 1) * ss.SWEEPS_PER_GAP
        for sd in sweeps:   # a sweep points to the next sample
            nxt = [s for s in samples if s['token'] == sd['sample_token']][0]
            assert 0 < nxt['timestamp'] - sd['timestamp'] < 500_000
            assert sd['filename'].startswith(f'sweeps/{ch}/')
        gaps = np.diff([sd['timestamp'] for sd in walk])
        assert np.all((gaps > 80_000) & (gaps < 90_000))    # ~12 Hz
    offsets = {}
    for sd in t['sample_data']:
        ch = calib[sd['calibrated_sensor_token']]
        if sd['is_key_frame'] and ch != 'LIDAR_TOP' and sd['sample_token'] == samples[0]['token']:
            offsets[ch] = sd['timestamp'] - samples[0]['timestamp']
    assert len(set(offsets.values())) == 6
    assert all(0 <= v <= 60_000 for v in offsets.values()) and max(offsets.values()) > 30_000


def test_calibrations_are_realistic(scene):
    info, t = scene
    sensors = {s['token']: s['channel'] for s in t['sensor']}
    cams = {sensors[c['sensor_token']]: c for c in t['calibrated_sensor']}
    axes = {'CAM_FRONT': 0, 'CAM_FRONT_LEFT': 55, 'CAM_FRONT_RIGHT': -55, 'CAM_BACK': 180,
            'CAM_BACK_LEFT': 110, 'CAM_BACK_RIGHT': -110}
    for ch, yaw in axes.items():
        rot = _rot(cams[ch]['rotation'])
        forward = rot.apply([0, 0, 1])          # optical z
        down = rot.apply([0, 1, 0])             # optical y
        assert np.allclose(forward, [np.cos(np.radians(yaw)), np.sin(np.radians(yaw)), 0],
                           atol=1e-9)
        assert np.allclose(down, [0, 0, -1], atol=1e-9)
        k = np.array(cams[ch]['camera_intrinsic'])
        full_fx = k[0, 0] * 1600 / info.width
        assert (800 < full_fx < 820) if ch == 'CAM_BACK' else (1250 < full_fx < 1280)
        assert abs(k[0, 2] - info.width / 2) < 0.05 * info.width
        assert 1.4 < cams[ch]['translation'][2] < 1.7
    assert np.allclose(_rot(cams['CAM_FRONT']['rotation']).as_quat()[[3, 0, 1, 2]] *
                       np.sign(cams['CAM_FRONT']['rotation'][0]), [0.5, -0.5, 0.5, -0.5])
    lidar = _rot(cams['LIDAR_TOP']['rotation'])
    assert np.allclose(lidar.apply([0, 1, 0]), [1, 0, 0], atol=1e-9)   # lidar y = forward
    assert cams['LIDAR_TOP']['camera_intrinsic'] == []


def test_ego_motion_and_can_bus(scene):
    info, t = scene
    poses = sorted(t['ego_pose'], key=lambda p: p['timestamp'])
    ts = np.array([p['timestamp'] for p in poses]) / 1e6
    xy = np.array([p['translation'][:2] for p in poses])
    assert all(p['translation'][2] == 0 for p in poses)
    speed = np.linalg.norm(np.diff(xy, axis=0), axis=1) / np.diff(ts)
    assert np.all((speed > 4.8) & (speed < 6.0))
    yaw = np.unwrap([_rot(p['rotation']).as_euler('zyx')[0] for p in poses])
    assert 0.0 < yaw[-1] - yaw[0] < 0.5                      # a gentle left turn
    can = json.loads((info.dataroot / 'can_bus' / 'scene-0103_pose.json').read_text())
    utimes = np.array([m['utime'] for m in can])
    assert np.all(np.diff(utimes) == 20_000)                  # 50 Hz
    assert utimes[0] < poses[0]['timestamp'] and utimes[-1] > poses[-1]['timestamp']
    for p in poses[::7]:
        m = can[int(np.argmin(np.abs(utimes - p['timestamp'])))]
        assert np.allclose(m['pos'][:2], p['translation'][:2], atol=0.2)
        assert m['vel'][0] == pytest.approx(5.0 + 0.25 * (m['utime'] - poses[0]['timestamp'])
                                            / 1e6, abs=0.1)


def test_images_and_lidar(scene):
    info, t = scene
    front = sorted(sd['filename'] for sd in t['sample_data']
                   if sd['filename'].startswith('samples/CAM_FRONT/'))
    assert len(front) == FRAMES
    imgs = [np.asarray(Image.open(info.dataroot / f).convert('RGB'), dtype=float)
            for f in front]
    for img in imgs:
        assert img.shape == (90, 160, 3)
        sky, road = img[:10].mean(axis=(0, 1)), img[-10:, 60:100].mean(axis=(0, 1))
        assert sky[2] > sky[0] + 20                          # bluish sky
        assert abs(road[0] - road[2]) < 20 and road.mean() < sky.mean()   # grey road
    assert np.abs(imgs[0] - imgs[1]).mean() > 2.0             # texture moves with the ego
    lidar = sorted(sd['filename'] for sd in t['sample_data'] if 'LIDAR_TOP' in sd['filename'])
    pts = np.fromfile(info.dataroot / lidar[0], dtype=np.float32).reshape(-1, 5)
    assert pts.shape[0] >= 128 and np.all(np.isfinite(pts))
    assert set(np.unique(pts[:, 4])) <= set(range(32))


def test_deterministic_and_seeded(tmp_path):
    a = ss.make_sample_scene(tmp_path / 'a', frames=2, width=32, height=18, seed=7,
                             lidar_points=64)
    b = ss.make_sample_scene(tmp_path / 'b', frames=2, width=32, height=18, seed=7,
                             lidar_points=64)
    c = ss.make_sample_scene(tmp_path / 'c', frames=2, width=32, height=18, seed=8,
                             lidar_points=64)
    assert _digest(a.dataroot) == _digest(b.dataroot) != _digest(c.dataroot)
    assert a.images == 12 and a.sweeps_per_gap == 0
    assert not (a.dataroot / 'sweeps').exists()


def test_refuses_non_empty_folders_and_cleans_up(tmp_path, monkeypatch):
    out = tmp_path / 'data'
    out.mkdir()
    (out / 'precious.txt').write_text('keep me')
    with pytest.raises(BagError, match='not empty'):
        ss.make_sample_scene(out, frames=1, width=16, height=16)
    with pytest.raises(BagError, match='does not look like a sample scene'):
        ss.make_sample_scene(out, frames=1, width=16, height=16, overwrite=True)
    assert (out / 'precious.txt').read_text() == 'keep me'
    with pytest.raises(BagError, match='frames'):
        ss.make_sample_scene(tmp_path / 'x', frames=0)
    with pytest.raises(BagError, match='scene_name'):
        ss.make_sample_scene(tmp_path / 'x', scene_name='my-scene')

    def broken(*args, **kwargs):
        raise RuntimeError('disk full')
    monkeypatch.setattr(ss, '_write_can_bus', broken)
    with pytest.raises(RuntimeError):
        ss.make_sample_scene(tmp_path / 'y', frames=1, width=16, height=16)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['data']


def test_cli(tmp_path, capsys):
    out = tmp_path / 'data'
    args = ['--out', str(out), '--frames', '2', '--width', '32', '--height', '18',
            '--no-progress', '--no-can-bus']
    assert ss.main(args) == 0
    text = capsys.readouterr().out
    assert 'scene-0103: 2 key frames, 12 images (32x18), CAN bus: no' in text
    assert not (out / 'can_bus').exists()
    assert ss.main(args) == 2
    assert 'not empty' in capsys.readouterr().err
    assert ss.main(args + ['--overwrite', '--sweeps']) == 0
    assert len(list((out / 'sweeps' / 'CAM_FRONT').glob('*.jpg'))) == ss.SWEEPS_PER_GAP
    with pytest.raises(SystemExit) as exc:
        ss.main(['--help'])
    assert exc.value.code == 0
    assert '--sweeps' in capsys.readouterr().out
