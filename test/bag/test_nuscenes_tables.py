# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Tests of dvgt2_ros.bag.nuscenes_tables: indexing, token following and the error messages."""

import json

from dvgt2_ros.bag import BagError
from dvgt2_ros.bag.nuscenes_tables import NuScenesTables, read_json_list, TABLE_NAMES
from dvgt2_ros.bag.sample_scene import make_sample_scene
import numpy as np
import pytest

VERSION = 'v1.0-mini'
FRAMES = 3


@pytest.fixture(scope='module')
def dataroot(tmp_path_factory):
    """Generate a 3-key-frame scene with tiny images (the tables are what matters here)."""
    root = tmp_path_factory.mktemp('tables') / 'data'
    make_sample_scene(root, frames=FRAMES, width=16, height=16, seed=4, lidar_points=64)
    return root


def _edit(root, table, change):
    path = root / VERSION / f'{table}.json'
    rows = json.loads(path.read_text())
    change(rows)
    path.write_text(json.dumps(rows))


def test_tables_are_indexed_and_followed(dataroot):
    tables = NuScenesTables(dataroot, VERSION)
    assert sorted(tables.rows) == sorted(TABLE_NAMES)
    scene = tables.scene('scene-0103')
    samples = tables.scene_samples(scene)
    assert len(samples) == FRAMES and samples[0]['token'] == scene['first_sample_token']
    assert [s['next'] for s in samples[:-1]] == [s['token'] for s in samples[1:]]
    sds = tables.sample_data_of(samples[0]['token'])
    assert sorted(tables.channel(sd) for sd in sds) == sorted(
        ['CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_FRONT_LEFT', 'CAM_BACK', 'CAM_BACK_RIGHT',
         'CAM_BACK_LEFT', 'LIDAR_TOP'])
    assert len(tables.annotations_of(samples[0]['token'])) == 3
    assert tables.sample_data_of('no such sample') == []
    trans, rot = tables.ego_pose(sds[0])
    assert trans.shape == (3,) and np.allclose(rot @ rot.T, np.eye(3))
    t, r, cs = tables.calibration(sds[0])
    assert cs['token'] == sds[0]['calibrated_sensor_token'] and r.shape == (3, 3)
    assert tables.file('sample') == 'v1.0-mini/sample.json'


def test_missing_folder_field_and_token_are_named(dataroot, tmp_path):
    with pytest.raises(BagError, match='table folder not found'):
        NuScenesTables(dataroot, 'v1.0-trainval')
    tables = NuScenesTables(dataroot, VERSION)
    sd = tables.rows['sample_data'][0]
    with pytest.raises(BagError, match=rf"sample_data\.json: sample_data '{sd['token']}' has "
                                       r"no field 'nope'"):
        tables.field('sample_data', sd, 'nope')
    bad = dict(sd, ego_pose_token='f' * 32)
    with pytest.raises(BagError, match=r"sample_data\.json.*'ego_pose_token' points at "
                                       r"ego_pose 'f{32}'.*ego_pose\.json"):
        tables.ego_pose(bad)
    with pytest.raises(BagError, match=r"no scene named 'scene-0001' \(known: scene-0103\)"):
        tables.scene('scene-0001')


def test_broken_next_chain_is_named(dataroot, tmp_path):
    root = tmp_path / 'data'
    make_sample_scene(root, frames=FRAMES, width=16, height=16, seed=4, lidar_points=64)
    first = json.loads((root / VERSION / 'sample.json').read_text())[0]['token']
    _edit(root, 'sample', lambda rows: rows[1].update(next=first))
    tables = NuScenesTables(root, VERSION)
    with pytest.raises(BagError, match=f"sample '{first}' repeats in the next-chain"):
        tables.scene_samples(tables.scene('scene-0103'))
    _edit(root, 'sample', lambda rows: rows[1].update(next='e' * 32))
    tables = NuScenesTables(root, VERSION)
    with pytest.raises(BagError, match=r"sample .* field 'next' points at sample 'e{32}'"):
        tables.scene_samples(tables.scene('scene-0103'))


def test_zero_rotation_is_named_with_its_table(tmp_path):
    root = tmp_path / 'data'
    make_sample_scene(root, frames=1, width=16, height=16, seed=4, lidar_points=64)
    _edit(root, 'ego_pose', lambda rows: rows[0].update(rotation=[0.0, 0.0, 0.0, 0.0]))
    tables = NuScenesTables(root, VERSION)
    sd = [s for s in tables.rows['sample_data']
          if s['ego_pose_token'] == tables.rows['ego_pose'][0]['token']][0]
    with pytest.raises(BagError, match=r"ego_pose\.json: ego_pose '.*' field 'rotation': "
                                       r'invalid quaternion'):
        tables.ego_pose(sd)


def test_read_json_list(tmp_path):
    path = tmp_path / 'x.json'
    path.write_text('[1, 2]')
    assert read_json_list(path, 'numbers') == [1, 2]
    path.write_text('{"a": 1}')
    with pytest.raises(BagError, match=r"x\.json': numbers is not a JSON list"):
        read_json_list(path, 'numbers')
    path.write_text('[1,')
    with pytest.raises(BagError, match=r"x\.json': cannot read numbers"):
        read_json_list(path, 'numbers')
